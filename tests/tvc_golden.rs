//! Golden run of the TVC circuit (issue 6): `examples/tvc/golden.toml`, the nominal mission on
//! a shortened timeline (conditioning, gimbal check, liftoff, TPA on GHe then GH2), against
//! values recorded from this very circuit.
//!
//! Provenance of the golden values: `lumpkit simulate examples/tvc/golden.toml`, release build,
//! `rtol = 1e-5` from mission.toml; recorded in session 14, re-recorded in session 15 when the
//! circulation duty became a cone-temperature feed-forward plus a PID trim (the reservoir and
//! the actuator inlets of the shortened conditioning are warmer by 1 to 17 K).
//!
//! Tolerances: two runs of the same physics that differ only in the integrator's step-size
//! heuristics (with and without the Newton step ceiling of `bdf.rs`) moved these values by up
//! to 0.0084 K and 1 Pa. The bounds are six times that (0.05 K, 1e4 Pa on 23 MPa): an
//! integrator change passes, a physics change (a film, a mass, a loss share) does not. The
//! two power circuits are identical, so side a and side b must agree to round-off.

mod common;

use lumpkit::network::circuit;
use lumpkit::network::run::run;
use std::path::Path;

/// (column, time in s, golden value).
const GOLDEN: &[(&str, f64, f64)] = &[
    // conditioning: the reservoir under the feed-forward duty and its PID trim
    ("a_res.temperature_k", 720.0, 289.18641589),
    ("a_res.temperature_k", 800.0, 289.48024674),
    ("a_rock_sv.temperature_k", 800.0, 292.12962793),
    ("blanket.temperature_k", 800.0, 264.40566315),
    // end of the gimbal check: the TPA charged the accumulator, throttling heated the actuators
    ("a_rock_sv.temperature_k", 830.0, 306.74040411),
    ("a_tilt_sv.temperature_k", 830.0, 306.71410689),
    ("a_acc.pressure_pa", 830.0, 22805903.863),
    // ascent on GH2: the TPA's loss heat, the blanket falling towards the cone once the purge stops
    ("a_res.temperature_k", 1000.0, 312.44913108),
    ("a_rock_sv.temperature_k", 1000.0, 317.48608520),
    ("a_tilt_sv.temperature_k", 1000.0, 317.53876475),
    ("a_tpa_body.temperature_k", 1000.0, 295.43930671),
    ("a_case.temperature_k", 1000.0, 317.72313488),
    ("blanket.temperature_k", 1000.0, 158.79874275),
    ("a_acc.pressure_pa", 1000.0, 22887002.545),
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
    let misses = common::golden_misses(&r, GOLDEN, 0.05, 1e4);
    assert!(misses.is_empty(), "{}", misses.join("\n"));
    let col = |name: &str| r.column(name).unwrap_or_else(|| panic!("no column {name}"));
    // the throughput, ∫ Σ (|Q| + |P|) dt, never decreases: it is the residual's denominator.
    // Until stop 27 the linearised quadratures (bdf.rs, `linear`) corrected it over the last
    // Newton correction too, whose quasi-steady tube flows the convergence test does not
    // control: on this run it fell at 43 of 101 output rows and ended at 1.10e7 J against the
    // 9.10e6 J it now ends at (on the whole mission 5.87670e7 J, and 5.87672e7 J with
    // `LUMPKIT_QUADRATURE=solution`, the quadratures from an evaluation at the solution)
    let thr = col("ledger.throughput_j");
    for w in r.rows.windows(2) {
        assert!(
            w[1][thr] >= w[0][thr],
            "throughput falls from {} to {} J",
            w[0][thr],
            w[1][thr]
        );
    }
    // The two power circuits are identical and see the same cone, purge and TPA: they agree to
    // round-off until the first circulation pump runs. Pump 2 (circuit b) lags pump 1 by 180 s,
    // so from then on they differ, and must (the lag is real).
    let (p1, p2) = (col("pump1.value"), col("pump2.value"));
    let first_pump = r
        .rows
        .iter()
        .position(|row| row[p1] > 0.5 || row[p2] > 0.5)
        .expect("a circulation pump runs in the golden timeline");
    assert!(
        first_pump >= 10,
        "the pumps start at row {first_pump}: too early to compare the sides"
    );
    let mut differ = false;
    for side_a in [
        "a_res.temperature_k",
        "a_rock_sv.temperature_k",
        "a_hp.pressure_pa",
    ] {
        let side_b = side_a.replacen("a_", "b_", 1);
        let (ka, kb) = (col(side_a), col(&side_b));
        let tol = if side_a.ends_with("_pa") { 1.0 } else { 1e-4 };
        for (i, row) in r.rows.iter().enumerate() {
            let d = (row[ka] - row[kb]).abs();
            if i < first_pump {
                assert!(
                    d < tol,
                    "t = {} s: {side_a} {} vs {side_b} {}",
                    row[0],
                    row[ka],
                    row[kb]
                );
            } else if d > 100.0 * tol {
                differ = true;
            }
        }
    }
    assert!(
        differ,
        "the sides never differ although their pumps run 180 s apart"
    );
}
