//! Golden run of the TVC circuit (issue 6): `examples/tvc/golden.toml`, the nominal mission on
//! a shortened timeline (conditioning, gimbal check, liftoff, TPA on GHe then GH2), against
//! values recorded from this very circuit.
//!
//! Provenance of the golden values: `lumpkit simulate examples/tvc/golden.toml` at the commit
//! that added this test (session 14), release build, `rtol = 1e-5` from mission.toml.
//!
//! Tolerances: two runs of the same physics that differ only in the integrator's step-size
//! heuristics (with and without the Newton step ceiling of `bdf.rs`) moved these values by up
//! to 0.0084 K and 1 Pa. The bounds are six times that (0.05 K, 1e4 Pa on 23 MPa): an
//! integrator change passes, a physics change (a film, a mass, a loss share) does not. The
//! two power circuits are identical, so side a and side b must agree to round-off.

use lumpkit::network::circuit;
use lumpkit::network::run::run;
use std::path::Path;

/// (column, time in s, golden value).
const GOLDEN: &[(&str, f64, f64)] = &[
    // conditioning: the reservoir cooling under the PID's duty
    ("a_res.temperature_k", 720.0, 288.24633378),
    ("a_res.temperature_k", 800.0, 287.98277505),
    ("a_rock_sv.temperature_k", 800.0, 275.35800705),
    ("blanket.temperature_k", 800.0, 264.24005552),
    // end of the gimbal check: the TPA charged the accumulator, throttling heated the actuators
    ("a_rock_sv.temperature_k", 830.0, 302.4589964),
    ("a_tilt_sv.temperature_k", 830.0, 302.43072011),
    ("a_acc.pressure_pa", 830.0, 22806190.157),
    // ascent on GH2: the TPA's loss heat, the blanket falling towards the cone once the purge stops
    ("a_res.temperature_k", 1000.0, 308.74155908),
    ("a_rock_sv.temperature_k", 1000.0, 313.34630216),
    ("a_tilt_sv.temperature_k", 1000.0, 313.40021782),
    ("a_tpa_body.temperature_k", 1000.0, 294.20439699),
    ("a_case.temperature_k", 1000.0, 314.86974175),
    ("blanket.temperature_k", 1000.0, 157.186058),
    ("a_acc.pressure_pa", 1000.0, 22887383.625),
];

#[test]
fn the_tvc_golden_run_reproduces_its_recorded_values() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/tvc/golden.toml");
    let mut c = circuit::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let r = run(&mut c.system, &c.run, |_| {});
    assert!(r.error.is_none(), "{:?}", r.error);
    assert!(
        r.ledger.energy_residual_relative.abs() < 1e-6,
        "energy residual {}",
        r.ledger.energy_residual_relative
    );
    let col = |name: &str| r.column(name).unwrap_or_else(|| panic!("no column {name}"));
    let at = |name: &str, t: f64| {
        r.rows
            .iter()
            .find(|row| (row[0] - t).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no row at {t} s"))[col(name)]
    };
    let mut failures = Vec::new();
    for &(name, t, golden) in GOLDEN {
        let tol = if name.ends_with("_pa") { 1e4 } else { 0.05 };
        let v = at(name, t);
        if (v - golden).abs() > tol {
            failures.push(format!("{name} at {t} s: {v} against {golden} (tolerance {tol})"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // the two identical power circuits stay identical at every output
    for side_a in [
        "a_res.temperature_k",
        "a_rock_sv.temperature_k",
        "a_hp.pressure_pa",
    ] {
        let side_b = side_a.replacen("a_", "b_", 1);
        let (ka, kb) = (col(side_a), col(&side_b));
        let tol = if side_a.ends_with("_pa") { 1.0 } else { 1e-4 };
        for row in &r.rows {
            assert!(
                (row[ka] - row[kb]).abs() < tol,
                "t = {} s: {side_a} {} vs {side_b} {}",
                row[0],
                row[ka],
                row[kb]
            );
        }
    }
}
