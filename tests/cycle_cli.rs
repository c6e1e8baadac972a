//! `lumpkit cycle`: the shipped spec (shortened) writes a CSV the excavator circuit can read; a
//! bad spec is an error naming the file and the field, with a non-zero exit and no output file.

use std::path::Path;
use std::process::Command;

fn lumpkit() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lumpkit"))
}

fn shipped_spec() -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/excavator/cycle.toml");
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn a_shortened_shipped_cycle_writes_every_column() {
    let dir = std::env::temp_dir().join(format!("lumpkit_cycle_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("short.toml");
    let text = shipped_spec()
        .replace("duration_s = 2700.0", "duration_s = 40.0")
        .replace("sample_rate_hz = 100.0", "sample_rate_hz = 10.0");
    std::fs::write(&spec, text).unwrap();
    let out = dir.join("short.csv");
    let o = lumpkit()
        .args([
            "cycle",
            spec.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // 40 s at 10 Hz: 401 rows (both ends); 18 s cycles (+-10 %): 3 started
    assert_eq!(v["rows"], 401);
    assert_eq!(v["cycles"], 3);
    let csv = std::fs::read_to_string(&out).unwrap();
    let header = csv.lines().find(|l| !l.starts_with('#')).unwrap();
    for c in [
        "time [s]",
        "engine_speed [rad/s]",
        "boom_position [m]",
        "stick_swash",
        "bucket_port_a [bar]",
        "swing_motor_speed [rad/s]",
        "swing_low_side_b",
    ] {
        assert!(header.contains(c), "no column {c} in {header}");
    }
    assert_eq!(csv.lines().filter(|l| !l.starts_with('#')).count(), 402);
}

#[test]
fn a_spec_missing_a_field_names_it_and_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("lumpkit_cycle_bad_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("bad.toml");
    std::fs::write(&spec, shipped_spec().replace("bore_m = 0.085", "")).unwrap();
    let out = dir.join("bad.csv");
    let o = lumpkit()
        .args(["cycle", spec.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("bad.toml") && e.contains("actuator[1].bore_m") && e.contains("missing"),
        "{e}"
    );
    assert!(!out.exists());
}
