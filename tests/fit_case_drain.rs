//! `lumpkit fit case-drain`: recovery of the TVC pump's case-drain law from synthetic data with
//! known truth (PHYSICS.md V15, V16), the coverage of its 95 % intervals over 200 noisy draws,
//! the loss-heat share, and refusing °C/°F data labelled as absolute temperature.

use lumpkit::fit::case_drain::{fit_data, fit_file, flow_ratio, CaseDrainConfig, CaseDrainData, LossConfig};
use lumpkit::fit::fluids::Fluid;
use lumpkit::fit::synthetic::{self, case_drain_v15, Rng, GPM, T_60F_K, V15};
use lumpkit::fit::FitError;
use std::process::Command;

fn data_of(d: &synthetic::CaseDrainData, discharge: bool) -> CaseDrainData {
    CaseDrainData {
        file: "synthetic V15".into(),
        temperature_k: d.temperature_k.clone(),
        flow_m3_per_s: d.flow_m3_per_s.clone(),
        discharge_flow_m3_per_s: discharge.then(|| d.discharge_flow_m3_per_s.clone()),
        x: d.time_s.clone(),
        x_label: "t [s]".into(),
    }
}

#[test]
fn v15_recovers_the_exponent_and_the_discharge_dependence() {
    // PHYSICS.md V15: n = 4.4, T 289-394 K, 200 samples, 3 % noise, ±0.5 K: n̂ = 4.4 ± 0.1 and
    // the 95 % interval contains 4.4.
    let d = case_drain_v15(&mut Rng::new(1), 200);
    let f = fit_data(&data_of(&d, true), Some(T_60F_K), None).unwrap();
    assert!(f.convergence.converged);
    assert!(
        (f.case_drain_exponent - 4.4).abs() <= 0.1,
        "{}",
        f.case_drain_exponent
    );
    assert!(f.case_drain_exponent_ci95[0] <= 4.4 && 4.4 <= f.case_drain_exponent_ci95[1]);
    // Truth of the generator (PHYSICS.md 6.4 item 5): k_Q = 0.3, Q_ref = 0.25 gpm at 60 °F, Q_max
    // = 25 gpm (the data's largest discharge flow).
    assert!(
        (f.discharge_flow_coefficient - 0.3).abs() < 0.05,
        "{}",
        f.discharge_flow_coefficient
    );
    assert!((f.reference_flow_m3_per_s / (0.25 * GPM) - 1.0).abs() < 0.03);
    assert!((f.max_discharge_flow_m3_per_s.unwrap() / V15.max_discharge_flow_m3_per_s - 1.0).abs() < 1e-12);
    assert!(f.r2 > 0.99 && f.quality.residual_check.passed, "{:?}", f.quality);
    // Pinned cost: 1 grid of 25 + golden section to 1e-10.
    assert!(f.convergence.evaluations < 120, "{}", f.convergence.evaluations);
}

#[test]
fn v16_case_drain_ratio_between_60_and_250_f() {
    // PHYSICS.md V16: (709.67/519.67)^4.4 = 3.9396 (1e-4 rel.), in K or degR alike.
    let r = flow_ratio(4.4, 519.67, 709.67);
    assert!((r / 3.9396 - 1.0).abs() < 1e-4, "{r}");
    let rk = flow_ratio(4.4, 519.67 * 5.0 / 9.0, 709.67 * 5.0 / 9.0);
    assert!((rk / r - 1.0).abs() < 1e-12);
}

#[test]
fn the_95_percent_interval_of_the_exponent_covers_the_truth_92_to_98_percent_of_the_time() {
    // Issue 4 acceptance: over 200 noisy V15 draws the 95 % intervals cover 4.4 between 92 % and
    // 98 % of the time (with and without the discharge term).
    for discharge in [true, false] {
        let mut covered = 0;
        let mut within = 0;
        for seed in 0..200 {
            let d = case_drain_v15(&mut Rng::new(1000 + seed), 200);
            let mut dd = data_of(&d, discharge);
            if !discharge {
                // Without the discharge term the truth must not have one: divide it out.
                for (q, qd) in dd.flow_m3_per_s.iter_mut().zip(&d.discharge_flow_m3_per_s) {
                    *q /= 1.0 + V15.discharge_coefficient * qd / V15.max_discharge_flow_m3_per_s;
                }
            }
            let f = fit_data(&dd, None, None).unwrap();
            assert!(f.convergence.converged);
            if f.case_drain_exponent_ci95[0] <= 4.4 && 4.4 <= f.case_drain_exponent_ci95[1] {
                covered += 1;
            }
            if (f.case_drain_exponent - 4.4).abs() <= 0.1 {
                within += 1;
            }
        }
        let pct = covered as f64 / 2.0;
        println!("discharge term {discharge}: coverage {pct} %, |n - 4.4| <= 0.1 in {within}/200");
        assert!((92.0..=98.0).contains(&pct), "coverage {pct} %");
        assert!(within >= 196, "{within}");
    }
}

#[test]
fn shipped_csv_in_degf_gpm_psig_hp_recovers_v15_and_the_77_percent_share() {
    let mut cfg = CaseDrainConfig::new("fits/data/case_drain.csv".into(), "T_in", "Q_cd");
    cfg.discharge_flow = Some("Q_d".into());
    cfg.time = Some("t".into());
    cfg.reference_temperature_k = Some(T_60F_K);
    cfg.max_discharge_flow_m3_per_s = Some(25.0 * GPM);
    cfg.loss = Some(LossConfig {
        case_temperature: "T_case".into(),
        inlet_temperature: "T_in".into(),
        shaft_power: Some("P_shaft".into()),
        discharge_pressure: Some("p_d".into()),
        inlet_pressure_pa: None,
        efficiency: None,
        fluid: Fluid::builtin("mil-prf-83282").unwrap(),
    });
    let f = fit_file(&cfg).unwrap();
    // V15 tolerance; the file's header says its truth (n = 4.4, share 0.77, [T] TPA).
    assert!((f.case_drain_exponent - 4.4).abs() <= 0.1);
    assert!(f.case_drain_exponent_ci95[0] <= 4.4 && 4.4 <= f.case_drain_exponent_ci95[1]);
    let l = f.loss_heat.as_ref().unwrap();
    assert!((l.loss_heat_share - 0.77).abs() < 0.02, "{}", l.loss_heat_share);
    assert!(f.data_comments[0].starts_with("synthetic"));
    // The same share with the efficiency instead of the shaft power (P_loss = Q_d Δp (1/η − 1)).
    let mut c2 = cfg.clone();
    if let Some(l) = c2.loss.as_mut() {
        l.shaft_power = None;
        l.efficiency = Some(V15.efficiency);
    }
    let f2 = fit_file(&c2).unwrap();
    assert!((f2.loss_heat.unwrap().loss_heat_share - 0.77).abs() < 0.02);
}

fn tmp(name: &str, text: &str) -> std::path::PathBuf {
    let p = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn celsius_data_labelled_kelvin_is_refused_and_celsius_labelled_celsius_is_converted() {
    // Issue 4 acceptance: °C or °F fed where an absolute temperature belongs is caught.
    let d = case_drain_v15(&mut Rng::new(3), 60);
    let mut as_k = String::from("T [K],Q [gpm]\n");
    let mut as_c = String::from("T [degC],Q [gpm]\n");
    for i in 0..d.temperature_k.len() {
        let c = d.temperature_k[i] - 273.15;
        let q = d.flow_m3_per_s[i] / GPM;
        as_k += &format!("{c:.4},{q:.6}\n");
        as_c += &format!("{c:.4},{q:.6}\n");
    }
    let bad = tmp("celsius_as_kelvin.csv", &as_k);
    let e = fit_file(&CaseDrainConfig::new(bad.clone(), "T", "Q")).unwrap_err();
    assert!(matches!(e, FitError::NotAbsoluteTemperature { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("celsius_as_kelvin.csv") && msg.contains("degC"),
        "{msg}"
    );
    let good = tmp("celsius_as_celsius.csv", &as_c);
    let f = fit_file(&CaseDrainConfig::new(good, "T", "Q")).unwrap();
    // Without the discharge column the truth's (1 + 0.3 Q_d/Q_max) factor is noise-like
    // scatter, so only check the exponent loosely here; the point is the unit conversion.
    assert!(
        (f.case_drain_exponent - 4.4).abs() < 0.6,
        "{}",
        f.case_drain_exponent
    );
    // A bare-number reference temperature is K: 60 is refused.
    let e = fit_data(&data_of(&d, false), Some(60.0), None).unwrap_err();
    assert!(e.to_string().contains("60degF"), "{e}");
    // The CLI exits non-zero and names the file and column.
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .args(["fit", "case-drain"])
        .arg(&bad)
        .args(["--temperature", "T", "--flow", "Q"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0));
    assert!(
        err.contains("celsius_as_kelvin.csv") && err.contains("column 1"),
        "{err}"
    );
}

#[test]
fn cli_json_has_the_issue_keys_and_out_writes_a_readable_fragment() {
    let out_file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("case_drain.lump.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .args([
            "fit",
            "case-drain",
            "fits/data/case_drain.csv",
            "--temperature",
            "T_in",
            "--flow",
            "Q_cd",
            "--discharge-flow",
            "Q_d",
            "--time",
            "t",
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
        "case_drain_exponent",
        "case_drain_exponent_ci95",
        "reference_temperature_k",
        "reference_flow_m3_per_s",
        "discharge_flow_coefficient",
        "max_discharge_flow_m3_per_s",
        "r2",
        "warnings",
    ] {
        assert!(!v[key].is_null(), "{key} missing");
    }
    assert_eq!(v["case_drain_exponent_ci95"].as_array().unwrap().len(), 2);
    let frag = lumpkit::lumpfile::LumpFragment::read(&out_file).unwrap();
    let law = frag.case_drain.unwrap();
    // The fragment's law reproduces V16's ratio with the fitted exponent.
    let r = law.flow(synthetic::T_250F_K, 0.0) / law.flow(T_60F_K, 0.0);
    assert!((r / flow_ratio(law.exponent, T_60F_K, synthetic::T_250F_K) - 1.0).abs() < 1e-12);
}

#[test]
fn a_fit_that_does_not_converge_says_so_and_exits_non_zero() {
    // Case-drain flow proportional to the discharge flow: g = 1 + k_Q Q_d/Q_max wants k_Q -> inf,
    // which runs into the search bound: not converged, no fragment, exit 1.
    let mut text = String::from("T [K],Q [gpm],Qd [gpm]\n");
    for i in 0..50 {
        let t = 300.0 + 2.0 * i as f64;
        let qd = 0.001 + (i % 10) as f64 * 2.0;
        text += &format!("{t},{},{qd}\n", 1e-3 * (t / 300.0f64).powf(4.0) * qd);
    }
    let p = tmp("proportional_to_discharge.csv", &text);
    let mut cfg = CaseDrainConfig::new(p.clone(), "T", "Q");
    cfg.discharge_flow = Some("Qd".into());
    let f = fit_file(&cfg).unwrap();
    assert!(!f.convergence.converged && f.warnings.iter().any(|w| w.contains("did not converge")));
    let frag = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("never_written.lump.toml");
    let _ = std::fs::remove_file(&frag);
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .args(["fit", "case-drain"])
        .arg(&p)
        .args([
            "--temperature",
            "T",
            "--flow",
            "Q",
            "--discharge-flow",
            "Qd",
            "--out",
        ])
        .arg(&frag)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("did not converge"));
    assert!(!frag.exists());
}
