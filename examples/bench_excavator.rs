//! Benchmark of the excavator circuit (issue 7, "Speed"): the full 45-minute digging cycle of
//! `examples/excavator/circuit.toml` with its 100 Hz inputs (the integrator steps across the
//! samples, PHYSICS.md 1.6). Prints the time to read the circuit and its 270,000-row input file,
//! the run's wall time, steps, Jacobians, factorizations, the real-time factor and the energy
//! residual, against the target of 5 s.
//!
//! `cargo run --release --example bench_excavator [UNTIL_S]`

use lumpkit::network::circuit;
use lumpkit::network::partition::{available_threads, run_circuit};
use std::path::Path;

fn main() {
    let until: Option<f64> = std::env::args().nth(1).and_then(|a| a.parse().ok());
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/excavator/circuit.toml");
    let t0 = std::time::Instant::now();
    let mut c = match circuit::load(&path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    if let Some(u) = until {
        c.run.until_s = u;
    }
    let load = t0.elapsed().as_secs_f64();
    let r = run_circuit(&mut c, available_threads(), |_| {});
    if let Some(e) = &r.error {
        eprintln!("run failed: {e}");
        std::process::exit(1);
    }
    let target = 5.0 * r.simulated_time_s / 2700.0;
    println!(
        "excavator: {} unknowns; load {load:.2} s (circuit and inputs); run {:.2} s wall for {:.0} s simulated (real-time factor {:.1}); {} steps ({} rejected), {} Jacobians, {} factorizations, {} RHS evaluations; energy residual {:.2e}; target < {target:.2} s: {}",
        c.system.len(),
        r.wall_time_s,
        r.simulated_time_s,
        r.simulated_time_s / r.wall_time_s,
        r.stats.steps,
        r.stats.rejected_steps,
        r.stats.jacobian_evaluations,
        r.stats.factorizations,
        r.stats.rhs_evaluations,
        r.ledger.energy_residual_relative,
        if r.wall_time_s < target { "met" } else { "NOT met" }
    );
}
