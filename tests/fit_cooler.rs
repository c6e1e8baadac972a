//! `lumpkit fit cooler`: the excavator cooler regression (PHYSICS.md V1, V3, V4) and the
//! coverage of its intervals.

use lumpkit::fit::cooler::{conductance, fit_file, fit_rows, CoolerConfig, CoolerRows, FanPressure};
use lumpkit::fit::fluids::Fluid;
use lumpkit::fit::synthetic::{self, Rng, COOLER_A_W_PER_K as A, COOLER_B_W_PER_K as B};
use std::process::Command;

/// Rows from synthetic points, through the same ρ c_p the CLI uses (HLP32 at the mean oil T).
fn rows(d: &synthetic::CoolerData) -> CoolerRows {
    let f = Fluid::builtin("hlp32").unwrap();
    let k = (0..d.flow_m3_per_s.len())
        .map(|i| {
            let tm = 0.5 * (d.hot_k[i] + d.cool_k[i]);
            f.density(tm) * f.specific_heat(tm) * d.flow_m3_per_s[i] * (d.hot_k[i] - d.cool_k[i])
                / (d.hot_k[i] - d.ambient_k[i])
        })
        .collect();
    CoolerRows {
        file: "synthetic".into(),
        fan_dp_pa: (0..d.flow_m3_per_s.len())
            .map(|i| d.p_cp_gauge_pa[i] - d.p_lp_gauge_pa[i])
            .collect(),
        flow_m3_per_s: d.flow_m3_per_s.clone(),
        conductance_w_per_k: k,
    }
}

#[test]
fn v1_nominal_conductance_and_v3_flow_sensitivity() {
    // PHYSICS.md V1: a + b = 131.0 W/K at (15 bar, 5.54e-4 m3/s); k_con = 131/3.46 = 37.861272.
    let k = conductance(A, B, 15e5, 5.54e-4, 15e5, 5.54e-4);
    assert!((k / 131.0 - 1.0).abs() < 1e-12);
    assert!((k / 3.46 / 37.861_272 - 1.0).abs() < 1e-6);
    // V3: b/(A Q_ref) = 5.055e4 vs the printed 4.95e4, within 3 %.
    let s = B / (3.46 * 5.54e-4);
    assert!((s / 5.055e4 - 1.0).abs() < 1e-3 && (s / 4.95e4 - 1.0).abs() < 0.03);
}

#[test]
fn v4_decorrelated_design_recovers_a_and_b_within_2_percent() {
    // PHYSICS.md V4: a = 34.1, b = 96.9, fan Δp and flow varied independently, ≥ 16 points,
    // 1 % noise: ±2 % each.
    let d = synthetic::cooler_points(&mut Rng::new(4), &synthetic::cooler_v4_design(), 0.01);
    let f = fit_rows(&rows(&d), 15e5, 5.54e-4, Some(3.46)).unwrap();
    assert!((f.a_w_per_k / A - 1.0).abs() <= 0.02, "a = {}", f.a_w_per_k);
    assert!((f.b_w_per_k / B - 1.0).abs() <= 0.02, "b = {}", f.b_w_per_k);
    assert!(f.a_w_per_k_ci95[0] <= A && A <= f.a_w_per_k_ci95[1]);
    assert!(f.b_w_per_k_ci95[0] <= B && B <= f.b_w_per_k_ci95[1]);
    assert!(f.r2 > 0.99 && !f.a_at_bound && !f.b_at_bound);
    assert!(f.quality.points >= 16 && f.design_correlation.abs() < 0.8);
    // The same through the CSV (barg pairs, L/min, degC) as shipped.
    let cfg = CoolerConfig {
        data: "fits/data/cooler.csv".into(),
        fan: FanPressure::Pair {
            high: "p_cp".into(),
            low: "p_lp".into(),
        },
        flow: "Q_cooler".into(),
        hot: "T_hot".into(),
        cool: "T_cool".into(),
        ambient: "T_amb".into(),
        fluid: Fluid::builtin("hlp32").unwrap(),
        pressure_reference_pa: 15e5,
        flow_reference_m3_per_s: 5.54e-4,
        area_m2: None,
    };
    let g = fit_file(&cfg).unwrap();
    assert!((g.a_w_per_k / A - 1.0).abs() <= 0.02 && (g.b_w_per_k / B - 1.0).abs() <= 0.02);
}

#[test]
fn v4_idle_speed_only_data_give_a_wide_interval_on_a_and_a_warning() {
    // PHYSICS.md V4: with idle speed only (Δp ∝ ω², Q ∝ ω), speeds 0.6-1.0, σ(a) ≈ 7.5 %
    // (≈ 5.7 % for 0.4-1.0); 16 points, 1 % noise. Mean over 50 draws of the reported σ.
    // PHYSICS.md's figures are for unweighted least squares; the fit's relative residuals are
    // a little more efficient where k varies most (0.4-1.0: about 4.9 %), hence 15 % / 20 %.
    for (lo, expect, tol) in [(0.6, 0.075, 0.10), (0.4, 0.057, 0.20)] {
        let mut sum = 0.0;
        let mut warned = true;
        for seed in 0..50 {
            let d = synthetic::cooler_points(
                &mut Rng::new(seed),
                &synthetic::cooler_idle_only_design(lo, 16),
                0.01,
            );
            let f = fit_rows(&rows(&d), 15e5, 5.54e-4, None).unwrap();
            sum += f.a_w_per_k_standard_error / A;
            warned &= f.warnings.iter().any(|w| w.contains("correlated"));
        }
        let sigma = sum / 50.0;
        println!(
            "idle speeds {lo}-1.0: mean reported sigma(a) = {:.2} %",
            100.0 * sigma
        );
        assert!((sigma / expect - 1.0).abs() < tol, "{sigma}");
        assert!(warned);
    }
}

#[test]
fn cooler_intervals_cover_the_truth_over_200_draws() {
    let mut cov = [0; 2];
    for seed in 0..200 {
        let d = synthetic::cooler_points(&mut Rng::new(500 + seed), &synthetic::cooler_v4_design(), 0.01);
        let f = fit_rows(&rows(&d), 15e5, 5.54e-4, None).unwrap();
        cov[0] += (f.a_w_per_k_ci95[0] <= A && A <= f.a_w_per_k_ci95[1]) as usize;
        cov[1] += (f.b_w_per_k_ci95[0] <= B && B <= f.b_w_per_k_ci95[1]) as usize;
    }
    println!(
        "cooler coverage: a {} %, b {} %",
        cov[0] as f64 / 2.0,
        cov[1] as f64 / 2.0
    );
    for c in cov {
        assert!((184..=196).contains(&c), "{cov:?}");
    }
}

#[test]
fn cli_cooler_json_keys() {
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .args([
            "fit",
            "cooler",
            "fits/data/cooler.csv",
            "--fan-pressure-high",
            "p_cp",
            "--fan-pressure-low",
            "p_lp",
            "--json",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["a_w_per_k", "a_w_per_k_ci95", "b_w_per_k", "b_w_per_k_ci95", "r2"] {
        assert!(!v[key].is_null(), "{key}");
    }
}

#[test]
fn shipped_fragments_read_back_and_merge_into_a_lump_file() {
    use lumpkit::lumpfile::{LumpFile, LumpFragment};
    let mut frags = Vec::new();
    for name in [
        "case_drain",
        "cooler",
        "lump_ramp_v17",
        "actuator_static",
        "reservoir",
    ] {
        let p = format!("fits/{name}.lump.toml");
        frags.push(LumpFragment::read(std::path::Path::new(&p)).unwrap_or_else(|e| panic!("{p}: {e}")));
    }
    // The cooler fragment holds the V4 recovery of the shipped data (±2 %, PHYSICS.md V4).
    let c = frags[1].cooler.as_ref().unwrap();
    assert!((c.a_w_per_k / A - 1.0).abs() <= 0.02 && (c.b_w_per_k / B - 1.0).abs() <= 0.02);
    // A minimal component lump file takes every fragment's sections.
    let text = r#"
schema = "lumpkit-lump-1"
nodes = []
links = []
ties = []
[component]
name = "pump"
material = "aluminium-6061"
reference_temperature_k = 288.7
body_capacitance_j_per_k = 8100.0
mass_kg = 9.0
capacitance_scaling = "none"
[provenance]
lumpkit_version = "0.1.0"
mesh = "none"
mesh_hash = "none"
spec = "none"
max_error_fitted = 0.0
max_error_held_out = 0.0
energy_residual_relative = 0.0
"#;
    let mut lf: LumpFile = toml::from_str(text).unwrap();
    for f in &frags {
        lf.merge(f);
    }
    assert!(lf.case_drain.is_some() && lf.cooler.is_some());
    assert_eq!(
        lf.effective_mass.len(),
        2,
        "states 'static' (twice: replaced) and 'flight'"
    );
    let back: LumpFile = toml::from_str(&toml::to_string(&lf).unwrap()).unwrap();
    assert_eq!(back, lf);
}
