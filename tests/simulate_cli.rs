//! `lumpkit simulate` and `lumpkit sweep` through the binary: the JSON keys the issue names,
//! the files written, and bad input.

use std::path::Path;
use std::process::Command;

fn lumpkit(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lumpkit"))
        .args(args)
        .output()
        .expect("run lumpkit");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn simulate_writes_results_and_prints_the_json_summary() {
    let dir = std::env::temp_dir().join(format!("lumpkit-sim-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    let (ok, stdout, stderr) = lumpkit(&[
        "simulate",
        "examples/network/rc.toml",
        "--out",
        d,
        "--json",
        "--until-s",
        "300",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    for key in [
        "energy_residual_relative",
        "simulated_time_s",
        "wall_time_s",
        "steps",
        "variables",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["simulated_time_s"].as_f64().unwrap(), 300.0);
    let t = &v["variables"]["mass.temperature_k"];
    // exact: 300 + 100 exp(−3) = 304.9787 K at 300 s; max at the start, 400 K
    assert!((t["final"].as_f64().unwrap() - (300.0 + 100.0 * (-3f64).exp())).abs() < 1e-3);
    assert_eq!(t["max"].as_f64().unwrap(), 400.0);
    for f in [
        "results.csv",
        "ledger.json",
        "summary.json",
        "summary.md",
        "plots/temperature.png",
        "plots/temperature.svg",
    ] {
        assert!(dir.join(f).exists(), "{f} not written");
    }
    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert!(csv.starts_with("time_s,"));
    assert_eq!(csv.lines().count(), 1 + 31); // header + 0, 10, ..., 300 s
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulate_rejects_bad_files_with_the_field_and_a_nonzero_exit() {
    let dir = std::env::temp_dir().join(format!("lumpkit-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string("examples/network/rc.toml")
        .unwrap()
        .replace("capacitance_j_per_k = 1000.0", "capacitance_j_per_k = -5.0");
    std::fs::write(&bad, text).unwrap();
    let (ok, _, stderr) = lumpkit(&[
        "simulate",
        bad.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("bad.toml") && stderr.contains("node 'mass'") && stderr.contains("-5"),
        "{stderr}"
    );
    let (ok, _, stderr) = lumpkit(&["simulate", "no/such/circuit.toml"]);
    assert!(!ok && stderr.contains("no/such/circuit.toml"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sweep_one_at_a_time_ranks_the_parameters() {
    let dir = std::env::temp_dir().join(format!("lumpkit-sweep-{}", std::process::id()));
    let (ok, stdout, stderr) = lumpkit(&[
        "sweep",
        "examples/network/closed_loop_study.toml",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["runs"].as_u64(), Some(7)); // nominal + 2 per parameter
    assert_eq!(v["failed"].as_u64(), Some(0));
    assert!(v["worst_energy_residual_relative"].as_f64().unwrap() < 1e-6);
    // a smaller throttle raises the loop pressure and so the shaft work: it ranks first
    let first = &v["sensitivities"][0]["ranking"][0];
    assert_eq!(first["parameter"].as_str(), Some("throttle.cda_m2"));
    assert!(first["low_delta"].as_f64().unwrap() > 0.0);
    for f in ["sweep.csv", "tornado_0.png", "tornado_0.svg"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // the Monte-Carlo design is reproducible with its seed
    let study = lumpkit::network::sweep::load(Path::new("examples/network/closed_loop_study.toml")).unwrap();
    let mut mc = study.clone();
    mc.method = lumpkit::network::sweep::Method::MonteCarlo;
    mc.samples = 5;
    let (a, b) = (
        lumpkit::network::sweep::design(&mc),
        lumpkit::network::sweep::design(&mc),
    );
    assert_eq!(a, b);
    assert!(a.iter().all(|s| s[0] >= 0.8 && s[0] <= 0.95));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulate_writes_a_trace_of_chosen_columns_at_its_own_interval() {
    // `--columns` keeps the time and the named columns (a trace another run reads, e.g. the
    // excavator's measured LP pressure); `--output-interval-s` replaces the circuit's interval.
    let dir = std::env::temp_dir().join(format!("lumpkit-trace-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    let (ok, _, stderr) = lumpkit(&[
        "simulate",
        "examples/network/rc.toml",
        "--out",
        d,
        "--until-s",
        "300",
        "--output-interval-s",
        "2.5",
        "--columns",
        "mass.temperature_k",
    ]);
    assert!(ok, "{stderr}");
    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("time_s,mass.temperature_k"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 121); // 0, 2.5, ..., 300 s
                                 // exact: 300 + 100 exp(−t/100 s) (examples/network/rc.toml)
    let (t, temp) = (rows[40][0], rows[40][1]);
    assert_eq!(t, 100.0);
    assert!((temp - (300.0 + 100.0 * (-1f64).exp())).abs() < 1e-3, "{temp}");
    // a column that does not exist: the flag, the name and the circuit, non-zero exit
    let (ok, _, stderr) = lumpkit(&[
        "simulate",
        "examples/network/rc.toml",
        "--out",
        d,
        "--columns",
        "mass.pressure_pa,nothing.temperature_k",
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("--columns") && stderr.contains("'mass.pressure_pa'") && stderr.contains("rc.toml"),
        "{stderr}"
    );
    let (ok, _, stderr) = lumpkit(&[
        "simulate",
        "examples/network/rc.toml",
        "--out",
        d,
        "--output-interval-s",
        "0",
    ]);
    assert!(!ok && stderr.contains("--output-interval-s 0"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
