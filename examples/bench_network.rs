//! Benchmark of the network simulator (issue 5, "Speed"): prints wall time, steps, Jacobian
//! evaluations and the real-time factor of
//!
//! 1. a generated network of 1,000 fluid lumps: 50 closed loops of 20 lumps (own pressure and
//!    temperature), each with a pump switched by a duty cycle every minute, quasi-steady tubes,
//!    a wall node per lump with a tie, radiation to space and a conductor to air, and a heater
//!    under a PID controller on the loop temperature; over 1 simulated hour (target < 1 s);
//! 2. a 20-lump stiff loop (one pump, pressure time constants of milliseconds, thermal ones of
//!    hours) over 10 hours (target < 0.2 s).
//!
//! `cargo run --release --example bench_network`

use lumpkit::network::circuit;
use lumpkit::network::partition::{available_threads, run_circuit};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

fn circuit_text(loops: usize, lumps: usize, hours: f64, switching: bool) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "[circuit]\nname = \"bench {loops} x {lumps}\"\nfluid = \"hlp32\"\n\n[simulation]\nuntil_s = {}\noutput_interval_s = 60.0\nrtol = 1e-5\natol_pressure_pa = 100.0\n",
        hours * 3600.0
    );
    let _ = writeln!(
        s,
        "[[node]]\nname = \"space\"\ntype = \"boundary\"\ntemperature_k = 250.0\n"
    );
    let _ = writeln!(
        s,
        "[[node]]\nname = \"air\"\ntype = \"boundary\"\ntemperature_k = 300.0\n"
    );
    for i in 0..loops {
        if switching {
            let _ = writeln!(
                s,
                "[[signal]]\nname = \"duty{i}\"\ntype = \"duty-cycle\"\nperiod_s = 120.0\nlag_s = {}\nduty = 0.5\n",
                (i % 4) as f64 * 15.0
            );
            let _ = writeln!(s, "[[signal]]\nname = \"speed{i}\"\ntype = \"gain\"\ninput = \"duty{i}\"\ngain = 150.0\noffset = 30.0\n");
        } else {
            let _ = writeln!(
                s,
                "[[signal]]\nname = \"speed{i}\"\ntype = \"constant\"\nvalue = 150.0\n"
            );
        }
        let _ = writeln!(
            s,
            "[[signal]]\nname = \"pid{i}\"\ntype = \"pid\"\nmeasure = \"l{i}_0.temperature_k\"\nsetpoint = 320.0\nkp = 0.1\nti_s = 600.0\noutput_min = 0.0\noutput_max = 1.0\n"
        );
        let _ = writeln!(
            s,
            "[[signal]]\nname = \"heat{i}\"\ntype = \"gain\"\ninput = \"pid{i}\"\ngain = 500.0\n"
        );
        for k in 0..lumps {
            let _ = writeln!(
                s,
                "[[lump]]\nname = \"l{i}_{k}\"\ntype = \"tank\"\nvolume_m3 = 5e-4\npressure_pa = 2e6\ntemperature_k = 300.0\n"
            );
            let _ = writeln!(s, "[[node]]\nname = \"w{i}_{k}\"\ntype = \"diffusion\"\ncapacitance_j_per_k = 2000.0\ntemperature_k = 300.0\n");
            let _ = writeln!(s, "[[component]]\nname = \"tie{i}_{k}\"\ntype = \"tie\"\nlump = \"l{i}_{k}\"\nnode = \"w{i}_{k}\"\nua_w_per_k = 20.0\n");
            let _ = writeln!(s, "[[component]]\nname = \"rad{i}_{k}\"\ntype = \"radiation\"\na = \"w{i}_{k}\"\nb = \"space\"\ngr_m2 = 0.02\n");
            let _ = writeln!(s, "[[component]]\nname = \"cond{i}_{k}\"\ntype = \"conductor\"\na = \"w{i}_{k}\"\nb = \"air\"\nconductance_w_per_k = 0.5\n");
            if k + 1 < lumps {
                let _ = writeln!(
                    s,
                    "[[component]]\nname = \"t{i}_{k}\"\ntype = \"stube\"\nfrom = \"l{i}_{k}\"\nto = \"l{i}_{}\"\nlength_m = 1.0\ndiameter_m = 0.012\nk_factor = 1.0\n",
                    k + 1
                );
            }
        }
        let _ = writeln!(
            s,
            "[[component]]\nname = \"pump{i}\"\ntype = \"pump\"\ninlet = \"l{i}_{}\"\noutlet = \"l{i}_0\"\ndisplacement_m3_per_rev = 2e-6\nspeed_rad_per_s = \"speed{i}\"\ntorque_loss = \"efficiency\"\nhydromechanical_efficiency = 0.85\n",
            lumps - 1
        );
        let _ = writeln!(s, "[[component]]\nname = \"heater{i}\"\ntype = \"heater\"\nto = \"w{i}_0\"\npower_w = \"heat{i}\"\n");
    }
    s
}

fn bench(label: &str, text: &str, target_s: f64) {
    let t0 = std::time::Instant::now();
    let mut c = match circuit::parse(text, Path::new("bench.toml"), &BTreeMap::new()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{label}: {e}");
            std::process::exit(1);
        }
    };
    let build = t0.elapsed().as_secs_f64();
    let r = run_circuit(&mut c, available_threads(), |_| {});
    if let Some(e) = &r.error {
        eprintln!("{label}: run failed: {e}");
        std::process::exit(1);
    }
    println!(
        "{label}: {} unknowns; build {:.3} s; run {:.3} s wall for {:.0} s simulated (real-time factor {:.0}); {} steps ({} rejected, {} by Newton), {} Jacobians, {} factorizations, {} RHS evaluations, {} restarts; {} independent subnetworks on {} threads; energy residual {:.2e}; target < {target_s} s: {}",
        c.system.len(),
        build,
        r.wall_time_s,
        r.simulated_time_s,
        r.simulated_time_s / r.wall_time_s,
        r.stats.steps,
        r.stats.rejected_steps,
        r.stats.newton_failures,
        r.stats.jacobian_evaluations,
        r.stats.factorizations,
        r.stats.rhs_evaluations,
        r.stats.restarts,
        r.subnetworks,
        available_threads().min(r.subnetworks),
        r.ledger.energy_residual_relative,
        if r.wall_time_s < target_s { "met" } else { "NOT met" }
    );
}

fn main() {
    // `bench_network LOOPS HOURS` runs only the switching network of LOOPS x 20 lumps;
    // `bench_network --write LOOPS HOURS` prints that circuit (for `lumpkit simulate`).
    let args: Vec<String> = std::env::args().collect();
    if args.len() == 2 && args[1] == "--write-stiff-loop" {
        print!("{}", circuit_text(1, 20, 10.0, false));
        return;
    }
    if args.len() == 4 && args[1] == "--write" {
        let loops: usize = args[2].parse().unwrap_or(50);
        let hours: f64 = args[3].parse().unwrap_or(1.0);
        print!("{}", circuit_text(loops, 20, hours, true));
        return;
    }
    if args.len() == 3 {
        let loops: usize = args[1].parse().unwrap_or(50);
        let hours: f64 = args[2].parse().unwrap_or(1.0);
        bench(
            &format!("{} lumps, {hours} h", loops * 20),
            &circuit_text(loops, 20, hours, true),
            f64::INFINITY,
        );
        return;
    }
    bench(
        "1000 lumps, switching every minute, 1 h",
        &circuit_text(50, 20, 1.0, true),
        1.0,
    );
    bench("20-lump stiff loop, 10 h", &circuit_text(1, 20, 10.0, false), 0.2);
}
