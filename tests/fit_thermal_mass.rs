//! `lumpkit fit thermal-mass`: single-lump C and UA from ramp transients (PHYSICS.md 7.3, V17),
//! a two-lump truth and lumpkit's own FEM of the shipped actuator (model-form error reported),
//! the c_p-off subtraction and the window.

use lumpkit::fit::synthetic::{self, Rng, T_250F_K, T_60F_K};
use lumpkit::fit::thermal_mass::{
    fit_file, fit_series, metal_temperature, series_from_arrays, CpOff, FluidInput, Observation,
    ObservationKind, ThermalMassConfig,
};
use std::process::Command;

#[test]
fn exact_lump_response_matches_the_closed_form_ramp() {
    // C dT/dt = UA (T_f − T) with T_f = r t: T = r (t − τ (1 − e^{−t/τ})) (analytic).
    let tau = 98.6;
    let t: Vec<f64> = (0..=48).map(|i| i as f64 * 10.0).collect();
    let tf: Vec<f64> = t.iter().map(|x| 0.22 * x).collect();
    let tm = metal_temperature(&t, &tf, tau, 0.0);
    for (x, m) in t.iter().zip(&tm) {
        let exact = 0.22 * (x - tau * (1.0 - (-x / tau).exp()));
        assert!((m - exact).abs() < 1e-10, "{x}: {m} vs {exact}");
    }
}

#[test]
fn v17_recovers_c_and_ua() {
    // PHYSICS.md V17: C = 1.972 kJ/K, UA = 20 W/K under 60 -> 250 °F over 480 s: C ± 2 %,
    // UA ± 5 %; equilibrated heat C ΔT = 208.1 kJ.
    let d = synthetic::lump_ramp_v17(&mut Rng::new(17), 4.0, 480.0, 0.002);
    let s = series_from_arrays(&d.time_s, &d.fluid_k, &d.heat_j, ObservationKind::CumulativeHeat);
    // 9.45 lb of CRES at 460 J/(kg K) (PHYSICS.md 6.1, 6.4) is the lump itself: fraction 1.
    let f = fit_series(&s, Some(9.45 * 0.453_592_37 * 460.0)).unwrap();
    assert!(f.convergence.converged);
    let c = f.capacitance_j_per_k.unwrap();
    let ua = f.conductance_w_per_k.unwrap();
    assert!((c / 1972.0 - 1.0).abs() <= 0.02, "C = {c}");
    assert!((ua / 20.0 - 1.0).abs() <= 0.05, "UA = {ua}");
    let ci = f.capacitance_j_per_k_ci95.unwrap();
    assert!(ci[0] <= 1972.0 && 1972.0 <= ci[1], "{ci:?}");
    assert!((f.equilibrated_heat_j.unwrap() / 208.1e3 - 1.0).abs() <= 0.02);
    assert!((f.effective_mass_fraction.unwrap() - 1.0).abs() <= 0.02);
    // Asymptotic lag r C/UA = (105.56 K / 480 s) x 98.6 s = 21.7 K (PHYSICS.md 7.3).
    assert!(
        (f.asymptotic_lag_k / 21.68 - 1.0).abs() < 0.03,
        "{}",
        f.asymptotic_lag_k
    );
    assert!(f.quality.residual_check.passed);
    // A pinned cost: LM from the τ-grid start needs few iterations.
    assert!(f.convergence.iterations <= 20, "{}", f.convergence.iterations);
}

#[test]
fn heat_rate_and_metal_temperature_observations() {
    // Same V17 truth observed as a heat rate (W) and as a metal temperature (which fixes τ only).
    let tau = synthetic::V17_CAPACITANCE_J_PER_K / synthetic::V17_CONDUCTANCE_W_PER_K;
    let t: Vec<f64> = (0..=120).map(|i| i as f64 * 4.0).collect();
    let tf: Vec<f64> = t
        .iter()
        .map(|x| synthetic::ramp(*x, T_60F_K, T_250F_K, 480.0))
        .collect();
    let tm = metal_temperature(&t, &tf, tau, T_60F_K);
    let q: Vec<f64> = (0..t.len()).map(|i| 20.0 * (tf[i] - tm[i])).collect();
    let f = fit_series(&series_from_arrays(&t, &tf, &q, ObservationKind::HeatRate), None).unwrap();
    assert!((f.capacitance_j_per_k.unwrap() / 1972.0 - 1.0).abs() < 1e-4);
    assert!((f.conductance_w_per_k.unwrap() / 20.0 - 1.0).abs() < 1e-4);
    let g = fit_series(
        &series_from_arrays(&t, &tf, &tm, ObservationKind::MetalTemperature),
        None,
    )
    .unwrap();
    assert!((g.time_constant_s / tau - 1.0).abs() < 1e-4 && g.capacitance_j_per_k.is_none());
    assert!(g.warnings.iter().any(|w| w.contains("only the time constant")));
}

fn cfg(data: &str, heat: &str) -> ThermalMassConfig {
    ThermalMassConfig {
        data: data.into(),
        time: "t".into(),
        observation: Observation::Heat(heat.into()),
        fluid: FluidInput::Column("T_fluid".into()),
        mass_kg: None,
        specific_heat_j_per_kg_k: None,
        window_s: None,
        cp_off: None,
        state: "static".into(),
        flowing: vec![],
    }
}

#[test]
fn reservoir_two_lump_truth_cp_off_subtraction_and_window() {
    // fits/data/reservoir.csv: 83 % of the capacitance in a fast lump (τ = 60 s), 17 % in a
    // slow one (τ = 4000 s), over a 600 s window: a single lump sees roughly the fast part
    // (the [T] reservoir's 83 %, PHYSICS.md V18), not the whole body.
    let mut c = cfg("fits/data/reservoir.csv", "E_total");
    c.cp_off = Some(CpOff::Column("E_cp_off".into()));
    c.mass_kg = Some(35.0 * 0.453_592_37);
    c.specific_heat_j_per_kg_k = Some(460.548);
    let f = fit_file(&c).unwrap();
    let frac = f.effective_mass_fraction.unwrap();
    assert!((0.80..0.90).contains(&frac), "{frac}");
    assert_eq!(f.window_s, 600.0);
    // Without subtracting the c_p-off heat the shell's through-flow is taken for storage.
    let mut n = c.clone();
    n.cp_off = None;
    let g = fit_file(&n).unwrap();
    assert!(g.capacitance_j_per_k.unwrap() > 1.02 * f.capacitance_j_per_k.unwrap());
    // The c_p-off heat from another file (a CFD/FEM export in kJ on its own time grid).
    let data = std::fs::read_to_string("fits/data/reservoir.csv").unwrap();
    let mut other = String::from("# c_p-off run\ntime [min],q0 [kJ]\n");
    for l in data.lines().filter(|l| !l.starts_with('#')).skip(1) {
        let cells: Vec<&str> = l.split(',').collect();
        let t: f64 = cells[0].parse().unwrap();
        let e: f64 = cells[3].parse().unwrap();
        other += &format!("{},{}\n", t / 60.0, e * 1.055_055_852_62);
    }
    let p = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("reservoir_cp_off.csv");
    std::fs::write(&p, other).unwrap();
    let mut h = c.clone();
    h.cp_off = Some(CpOff::File {
        path: p,
        time: "time".into(),
        column: "q0".into(),
    });
    let hf = fit_file(&h).unwrap();
    assert!((hf.capacitance_j_per_k.unwrap() / f.capacitance_j_per_k.unwrap() - 1.0).abs() < 1e-3);
    // A shorter window sees less of the body.
    let mut w = c.clone();
    w.window_s = Some(200.0);
    let wf = fit_file(&w).unwrap();
    assert!(
        wf.window_s == 200.0 && wf.quality.points == 41,
        "{}",
        wf.quality.points
    );
}

#[test]
fn actuator_fem_ramp_reports_model_form_error() {
    // fits/data/actuator_ramp.csv comes from lumpkit's FEM of meshes/actuator.msh, not from a
    // lump: the fit must say that its residuals are systematic.
    let mut c = cfg("fits/data/actuator_ramp.csv", "E_abs");
    c.fluid = FluidInput::Ramp {
        from_k: T_60F_K,
        to_k: T_250F_K,
        duration_s: 480.0,
        start_s: 0.0,
    };
    c.window_s = Some(480.0);
    let f = fit_file(&c).unwrap();
    assert!(f.convergence.converged && !f.quality.residual_check.passed);
    assert!(f.warnings.iter().any(|w| w.contains("model-form")));
    assert!(
        f.lag_error_relative > 0.001 && f.lag_error_relative < 0.05,
        "{}",
        f.lag_error_relative
    );
}

#[test]
fn cli_thermal_mass_json_and_fragment() {
    let out_file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("v17.lump.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .args([
            "fit",
            "thermal-mass",
            "fits/data/lump_ramp_v17.csv",
            "--time",
            "t",
            "--heat",
            "E_abs",
            "--ramp-from",
            "60degF",
            "--ramp-to",
            "250degF",
            "--ramp-duration",
            "8min",
            "--mass",
            "9.45lb",
            "--cp",
            "0.11BTU/lb/degF",
            "--window-s",
            "480",
            "--json",
            "--out",
        ])
        .arg(&out_file)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "effective_mass_fraction",
        "capacitance_j_per_k",
        "conductance_w_per_k",
        "window_s",
    ] {
        assert!(v[key].is_number(), "{key}");
    }
    // V17 tolerances on the shipped file.
    assert!((v["capacitance_j_per_k"].as_f64().unwrap() / 1972.0 - 1.0).abs() <= 0.02);
    assert!((v["conductance_w_per_k"].as_f64().unwrap() / 20.0 - 1.0).abs() <= 0.05);
    let frag = lumpkit::lumpfile::LumpFragment::read(&out_file).unwrap();
    assert_eq!(frag.effective_mass[0].window_s, 480.0);
}

#[test]
fn a_step_given_by_flags_is_a_step() {
    // Fluid steps 60 -> 250 °F at t = 0 (and, second case, at t = 100 s): the lump's heat is
    // C ΔT (1 − e^{−(t − t_s)/τ}) (analytic), with the V17 lump.
    let (c, ua) = (1972.0, 20.0);
    let dt = T_250F_K - T_60F_K;
    for start in [0.0, 100.0] {
        let mut text = String::from("t [s],E [J]\n");
        for i in 0..=120 {
            let t = 5.0 * i as f64;
            let e = if t >= start {
                c * dt * (1.0 - (-(t - start) * ua / c).exp())
            } else {
                0.0
            };
            text += &format!("{t},{e}\n");
        }
        let p = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("step_{start}.csv"));
        std::fs::write(&p, text).unwrap();
        let mut k = cfg(p.to_str().unwrap(), "E");
        k.fluid = FluidInput::Ramp {
            from_k: T_60F_K,
            to_k: T_250F_K,
            duration_s: 0.0,
            start_s: start,
        };
        let f = fit_file(&k).unwrap();
        assert!(
            (f.capacitance_j_per_k.unwrap() / c - 1.0).abs() < 1e-5,
            "{start}: {:?}",
            f.capacitance_j_per_k
        );
        assert!(
            (f.conductance_w_per_k.unwrap() / ua - 1.0).abs() < 1e-5,
            "{start}"
        );
    }
}
