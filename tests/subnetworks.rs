//! Independent subnetworks (`lumpkit::network::partition`): loops that share only boundary
//! nodes and time-only inputs are integrated separately, and the merged run must be the whole
//! run within the integration tolerance, with the same columns and a closed ledger; loops that
//! a node or a controller couples must run as one network.

use lumpkit::network::circuit;
use lumpkit::network::partition::{run_circuit, try_split};
use lumpkit::network::run::{run, RunResult};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

/// `loops` closed loops of three lumps, each with a pump on its own duty cycle (different lags,
/// so the loops switch at different times), tubes, a wall per lump tied to it, radiation to a
/// shared `space` boundary, a conductor to a shared `air` boundary whose temperature follows a
/// shared table, and a heater under a PID on the loop's first lump. `extra` is appended.
fn loops(n: usize, extra: &str) -> String {
    let mut s = String::from(
        "[circuit]\nname = \"loops\"\nfluid = \"hlp32\"\n\n[simulation]\nuntil_s = 600.0\noutput_interval_s = 20.0\nrtol = 1e-6\n\n\
         [[signal]]\nname = \"air_t\"\ntype = \"table\"\ntime_s = [0.0, 600.0]\nvalues = [300.0, 310.0]\n\n\
         [[node]]\nname = \"space\"\ntype = \"boundary\"\ntemperature_k = 250.0\n\n\
         [[node]]\nname = \"air\"\ntype = \"boundary\"\ntemperature_k = \"air_t\"\n\n",
    );
    for i in 0..n {
        let _ = writeln!(
            s,
            "[[signal]]\nname = \"duty{i}\"\ntype = \"duty-cycle\"\nperiod_s = 120.0\nlag_s = {}\nduty = 0.5\n\n\
             [[signal]]\nname = \"speed{i}\"\ntype = \"gain\"\ninput = \"duty{i}\"\ngain = 150.0\noffset = 30.0\n\n\
             [[signal]]\nname = \"pid{i}\"\ntype = \"pid\"\nmeasure = \"l{i}_0.temperature_k\"\nsetpoint = 305.0\nkp = 0.1\nti_s = 300.0\noutput_min = 0.0\noutput_max = 1.0\n\n\
             [[signal]]\nname = \"heat{i}\"\ntype = \"gain\"\ninput = \"pid{i}\"\ngain = 300.0\n",
            20.0 * i as f64
        );
        for k in 0..3 {
            let _ = writeln!(
                s,
                "[[lump]]\nname = \"l{i}_{k}\"\ntype = \"tank\"\nvolume_m3 = 5e-4\npressure_pa = 2e6\ntemperature_k = 300.0\n\n\
                 [[node]]\nname = \"w{i}_{k}\"\ntype = \"diffusion\"\ncapacitance_j_per_k = 2000.0\ntemperature_k = 300.0\n\n\
                 [[component]]\nname = \"tie{i}_{k}\"\ntype = \"tie\"\nlump = \"l{i}_{k}\"\nnode = \"w{i}_{k}\"\nua_w_per_k = 20.0\n\n\
                 [[component]]\nname = \"rad{i}_{k}\"\ntype = \"radiation\"\na = \"w{i}_{k}\"\nb = \"space\"\ngr_m2 = 0.02\n\n\
                 [[component]]\nname = \"cond{i}_{k}\"\ntype = \"conductor\"\na = \"w{i}_{k}\"\nb = \"air\"\nconductance_w_per_k = 0.5\n"
            );
            if k < 2 {
                let _ = writeln!(
                    s,
                    "[[component]]\nname = \"t{i}_{k}\"\ntype = \"stube\"\nfrom = \"l{i}_{k}\"\nto = \"l{i}_{}\"\nlength_m = 1.0\ndiameter_m = 0.012\nk_factor = 1.0\n",
                    k + 1
                );
            }
        }
        let _ = writeln!(
            s,
            "[[component]]\nname = \"pump{i}\"\ntype = \"pump\"\ninlet = \"l{i}_2\"\noutlet = \"l{i}_0\"\ndisplacement_m3_per_rev = 2e-6\nspeed_rad_per_s = \"speed{i}\"\ntorque_loss = \"efficiency\"\nhydromechanical_efficiency = 0.85\n\n\
             [[component]]\nname = \"heater{i}\"\ntype = \"heater\"\nto = \"w{i}_0\"\npower_w = \"heat{i}\"\n"
        );
    }
    s.push_str(extra);
    s
}

fn parse(text: &str) -> circuit::Circuit {
    circuit::parse(text, Path::new("loops.toml"), &BTreeMap::new()).unwrap_or_else(|e| panic!("{e}"))
}

/// The circuit run whole (one integration) and split (on 2 threads), both without error.
fn whole_and_split(text: &str) -> (RunResult, RunResult) {
    let mut whole = parse(text);
    let w = run(&mut whole.system, &whole.run, |_| {});
    assert!(w.error.is_none(), "{:?}", w.error);
    let mut split = parse(text);
    let s = run_circuit(&mut split, 2, |_| {});
    assert!(s.error.is_none(), "{:?}", s.error);
    (w, s)
}

/// The largest difference of column `name` between the two runs, relative to `scale`.
fn worst(a: &RunResult, b: &RunResult, name: &str, scale: f64) -> f64 {
    let (ka, kb) = (a.column(name).unwrap(), b.column(name).unwrap());
    a.rows
        .iter()
        .zip(&b.rows)
        .map(|(ra, rb)| (ra[ka] - rb[kb]).abs() / scale)
        .fold(0.0, f64::max)
}

#[test]
fn independent_loops_run_separately_and_match_the_whole_run() {
    let text = loops(3, "");
    let (w, s) = whole_and_split(&text);
    // three loops, the shared boundaries and the shared table copied into each
    assert_eq!(s.subnetworks, 3);
    assert_eq!(w.subnetworks, 1);
    assert_eq!(
        s.columns, w.columns,
        "the merged run keeps the whole circuit's columns"
    );
    assert_eq!(s.rows.len(), w.rows.len());
    for (rs, rw) in s.rows.iter().zip(&w.rows) {
        assert_eq!(rs[0], rw[0], "output times");
    }
    // each loop switches at its own times; the merged steps are the three loops' own
    assert!(s.stats.restarts > w.stats.restarts / 3);
    // both runs are within their tolerance (rtol 1e-6, atol 1 Pa and 1 mK by default) of the
    // same solution; a BDF's global error is some hundreds of its local tolerance
    for name in &w.columns {
        let scale = if name.ends_with("temperature_k") {
            1e-3 * 300.0
        } else if name.ends_with("pressure_pa") {
            1e-3 * 2e6
        } else if name.ends_with("mass_kg") {
            1e-5 * 0.43
        } else {
            continue;
        };
        let d = worst(&w, &s, name, scale);
        assert!(d < 1.0, "{name}: split and whole runs differ by {d} x {scale}");
    }
    // the air boundary follows the shared table in every loop: 300 K -> 310 K over 600 s
    let air = s.series("air.temperature_k").unwrap();
    assert!((air[air.len() - 1] - 310.0).abs() < 1e-9);
    // the merged ledger: the stored energy at the start is the whole network's (the same
    // initial states), and the merged run closes its balance like the whole one
    let rel = (s.ledger.stored_energy_start_j - w.ledger.stored_energy_start_j).abs()
        / w.ledger.stored_energy_start_j.abs();
    assert!(rel < 1e-12, "stored energy at start differs by {rel}");
    assert!(
        s.ledger.energy_residual_relative < 1e-6,
        "{}",
        s.ledger.energy_residual_relative
    );
    let dthr = (s.ledger.throughput_j - w.ledger.throughput_j).abs() / w.ledger.throughput_j;
    assert!(dthr < 1e-4, "throughput differs by {dthr}");
    let names_s: Vec<&str> = s.ledger.elements.iter().map(|e| e.name.as_str()).collect();
    let names_w: Vec<&str> = w.ledger.elements.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names_s, names_w, "ledger elements in the whole circuit's order");
    for (a, b) in s.ledger.elements.iter().zip(&w.ledger.elements) {
        let tol = 1e-3 * b.heat_in_j.abs().max(1.0);
        assert!(
            (a.heat_in_j - b.heat_in_j).abs() < tol,
            "{}: heat {} vs {}",
            a.name,
            a.heat_in_j,
            b.heat_in_j
        );
    }
}

#[test]
fn loops_that_a_node_or_a_controller_couples_run_together() {
    // a shared wall node couples loops 0 and 1; loop 2 stays independent
    let shared_node = "[[node]]\nname = \"frame\"\ntype = \"diffusion\"\ncapacitance_j_per_k = 5000.0\ntemperature_k = 300.0\n\n\
        [[component]]\nname = \"f0\"\ntype = \"conductor\"\na = \"w0_1\"\nb = \"frame\"\nconductance_w_per_k = 1.0\n\n\
        [[component]]\nname = \"f1\"\ntype = \"conductor\"\na = \"w1_1\"\nb = \"frame\"\nconductance_w_per_k = 1.0\n";
    let c = parse(&loops(3, shared_node));
    assert_eq!(try_split(&c).map(|s| s.len()), Ok(2));
    // a controller of loop 2 measuring loop 0 couples them through a signal only
    let text = loops(3, "").replace(
        "measure = \"l2_0.temperature_k\"",
        "measure = \"l0_1.temperature_k\"",
    );
    let c = parse(&text);
    let groups = try_split(&c).unwrap();
    assert_eq!(groups.len(), 2);
    assert!(groups.iter().any(|g| g
        .circuit
        .system
        .state_names
        .iter()
        .any(|n| n.starts_with("pid2."))
        && g.circuit
            .system
            .state_names
            .iter()
            .any(|n| n.starts_with("l0_1."))));
    // a single loop is one network
    let c = parse(&loops(1, ""));
    assert_eq!(try_split(&c).err().as_deref(), Some("one network"));
}

#[test]
fn a_failing_subnetwork_stops_the_merged_run_with_its_name_and_time() {
    // loop 1's pump is 500 times larger: it pulls its inlet lump below the vapour pressure
    let text = loops(2, "").replacen(
        "displacement_m3_per_rev = 2e-6\nspeed_rad_per_s = \"speed1\"",
        "displacement_m3_per_rev = 1e-3\nspeed_rad_per_s = \"speed1\"",
        1,
    );
    assert_ne!(text, loops(2, ""));
    let mut c = parse(&text);
    let r = run_circuit(&mut c, 2, |_| {});
    assert_eq!(r.subnetworks, 2);
    let e = r.error.expect("loop 1 fails");
    assert!(
        e.message.contains("in the subnetwork of 'l1_0'") && e.message.contains("'l1_2'"),
        "{e}"
    );
    // the rows kept are those both loops reached, up to the failure
    assert!(r.simulated_time_s < 600.0);
    let last = r.rows.last().map_or(0.0, |row| row[0]);
    assert!(
        last <= e.time_s + 1e-9,
        "last row {last} after the failure at {}",
        e.time_s
    );
    // the energy totals are the last row's (the other loop ran on to the end)
    let k = r.columns.len();
    if let Some(row) = r.rows.last() {
        assert_eq!(r.ledger.energy_residual_j, row[k - 4] - row[k - 3]);
        assert_eq!(r.ledger.throughput_j, row[k - 1]);
    }
    assert!(
        r.warnings.iter().any(|w| w.contains("a subnetwork failed")),
        "{:?}",
        r.warnings
    );
}

#[test]
fn a_plenum_shared_by_two_loops_sums_their_exchanges() {
    // each loop's middle lump bleeds to one supply plenum at a lower pressure
    let mut extra = String::from(
        "[[lump]]\nname = \"supply\"\ntype = \"plenum\"\npressure_pa = 1.9e6\ntemperature_k = 310.0\n\n",
    );
    for i in 0..2 {
        extra.push_str(&format!(
            "[[component]]\nname = \"bleed{i}\"\ntype = \"stube\"\nfrom = \"l{i}_1\"\nto = \"supply\"\nlength_m = 2.0\ndiameter_m = 0.002\nk_factor = 1.0\n\n"
        ));
    }
    let text = loops(2, &extra);
    let (w, s) = whole_and_split(&text);
    assert_eq!(s.subnetworks, 2, "the plenum joins nothing");
    // the plenum's net inflow is both loops' bleeds (each group holds one of them)
    let (ws, ss) = (
        w.series("supply.net_inflow_kg_per_s").unwrap(),
        s.series("supply.net_inflow_kg_per_s").unwrap(),
    );
    // each group holds one bleed: the merged inflow is their sum, and the whole run's
    let flow = |n: &str| {
        s.series(&format!("{n}.mass_flow_kg_per_s"))
            .unwrap_or_else(|| panic!("no {n} flow"))
    };
    let (b0, b1) = (flow("bleed0"), flow("bleed1"));
    for k in 1..ss.len() {
        assert!(b0[k] > 1e-6 && b1[k] > 1e-6, "both loops bleed into the supply");
        assert!(
            (ss[k] - b0[k] - b1[k]).abs() < 1e-9 * ss[k],
            "{} vs {} + {}",
            ss[k],
            b0[k],
            b1[k]
        );
        assert!(
            (ws[k] - ss[k]).abs() < 1e-2 * ws[k],
            "whole {} vs split {}",
            ws[k],
            ss[k]
        );
    }
    // the ledger books each exchange with the plenum on its path: the merged ledger has both
    let mass_in = |r: &RunResult, n: &str| {
        r.ledger
            .elements
            .iter()
            .find(|e| e.name == n)
            .map_or(0.0, |e| e.mass_in_kg)
    };
    for n in ["bleed0", "bleed1"] {
        let (mw, ms) = (mass_in(&w, n), mass_in(&s, n));
        assert!(mw < 0.0, "{n} takes mass out of the system: {mw}");
        assert!((mw - ms).abs() < 1e-2 * mw.abs(), "{n}: whole {mw} vs split {ms}");
    }
    let dm = (s.ledger.mass_in_kg - w.ledger.mass_in_kg).abs() / w.ledger.mass_in_kg.abs();
    assert!(dm < 1e-2, "mass out of the loops: split and whole differ by {dm}");
    assert!(
        s.ledger.mass_residual_relative < 1e-6,
        "{}",
        s.ledger.mass_residual_relative
    );
    assert!(
        s.ledger.energy_residual_relative < 1e-6,
        "{}",
        s.ledger.energy_residual_relative
    );
}

#[test]
fn a_correlation_tie_on_a_plenum_keeps_every_path_through_it_in_its_group() {
    // the duct film at plenum P reads the through-flow of P (orifice pq); a tank draining to
    // the other plenum Q stays apart. Found by review: before P was kept out of the shared
    // entries, the film's group lost pq and w ended at 336.0 K instead of 349.97 K.
    let text = "[circuit]\nname = \"tie on a plenum\"\nfluid = \"hlp32\"\n\n[simulation]\nuntil_s = 100.0\noutput_interval_s = 10.0\n\n\
        [[lump]]\nname = \"a\"\ntype = \"tank\"\nvolume_m3 = 1e-3\npressure_pa = 2e5\ntemperature_k = 300.0\n\n\
        [[lump]]\nname = \"P\"\ntype = \"plenum\"\npressure_pa = 3e5\ntemperature_k = 350.0\n\n\
        [[lump]]\nname = \"Q\"\ntype = \"plenum\"\npressure_pa = 1e5\ntemperature_k = 300.0\n\n\
        [[node]]\nname = \"w\"\ntype = \"diffusion\"\ncapacitance_j_per_k = 100.0\ntemperature_k = 300.0\n\n\
        [[component]]\nname = \"oa\"\ntype = \"orifice\"\nfrom = \"a\"\nto = \"Q\"\ncda_m2 = 1e-7\n\n\
        [[component]]\nname = \"pq\"\ntype = \"orifice\"\nfrom = \"P\"\nto = \"Q\"\ncda_m2 = 1e-5\n\n\
        [[component]]\nname = \"film\"\ntype = \"tie\"\nlump = \"P\"\nnode = \"w\"\ncorrelation = \"duct\"\ndiameter_m = 0.01\nlength_m = 1.0\nwetted_area_m2 = 0.03\n";
    let (w, s) = whole_and_split(text);
    assert_eq!(s.subnetworks, 2, "{{a, oa}} and {{P, pq, film, w}}");
    let (tw, ts) = (
        w.series("w.temperature_k").unwrap(),
        s.series("w.temperature_k").unwrap(),
    );
    for (a, b) in tw.iter().zip(&ts) {
        assert!((a - b).abs() < 1e-3, "w: whole {a} K vs split {b} K");
    }
    let ua = s.series("film.ua_w_per_k").unwrap();
    let ua_w = w.series("film.ua_w_per_k").unwrap();
    assert!((ua[ua.len() - 1] - ua_w[ua_w.len() - 1]).abs() < 1e-6 * ua_w[ua_w.len() - 1]);
}
