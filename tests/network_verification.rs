//! Verification of the network simulator against exact answers (PHYSICS.md V5.1–V5.5, V7, V9,
//! V19, lumped RC, radiation equilibrium, closed pump loop, accumulator cycle), convergence under
//! tolerance refinement, and independence of the output interval.

use lumpkit::network::circuit;
use lumpkit::network::fluid::{Fluid, LinearLiquid};
use lumpkit::network::run::{run, RunResult};
use lumpkit::network::system::VolumeLaw;
use std::collections::BTreeMap;
use std::path::Path;

fn simulate(text: &str) -> RunResult {
    simulate_with(text, &BTreeMap::new())
}

fn simulate_with(text: &str, overrides: &BTreeMap<String, f64>) -> RunResult {
    let mut c = circuit::parse(text, Path::new("test.toml"), overrides).unwrap_or_else(|e| panic!("{e}"));
    let r = run(&mut c.system, &c.run, |_| {});
    if let Some(e) = &r.error {
        panic!("run failed: {e}");
    }
    r
}

fn last(r: &RunResult, col: &str) -> f64 {
    *r.series(col)
        .unwrap_or_else(|| panic!("no column {col}"))
        .last()
        .unwrap()
}

fn at(r: &RunResult, col: &str, t: f64) -> f64 {
    let k = r.column(col).unwrap();
    let row = r
        .rows
        .iter()
        .find(|row| (row[0] - t).abs() < 1e-9)
        .unwrap_or_else(|| panic!("no row at {t}"));
    row[k]
}

const RC: &str = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 500.0
output_interval_s = 10.0
rtol = RTOL
atol_temperature_k = ATOL
[[node]]
name = "mass"
type = "diffusion"
capacitance_j_per_k = 1000.0
temperature_k = 400.0
[[node]]
name = "ambient"
type = "boundary"
temperature_k = 300.0
[[component]]
name = "link"
type = "conductor"
a = "mass"
b = "ambient"
conductance_w_per_k = 10.0
"#;

fn rc_error(rtol: f64) -> f64 {
    let text = RC
        .replace("RTOL", &format!("{rtol:e}"))
        .replace("ATOL", &format!("{:e}", rtol * 10.0));
    let r = simulate(&text);
    // exact: T = 300 + 100 exp(−t/τ), τ = C/G = 100 s
    r.rows
        .iter()
        .map(|row| {
            (row[r.column("mass.temperature_k").unwrap()] - (300.0 + 100.0 * (-row[0] / 100.0).exp())).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn lumped_rc_matches_exp_and_converges_with_tolerance() {
    let errors: Vec<f64> = [1e-4, 1e-6, 1e-8].iter().map(|&t| rc_error(t)).collect();
    eprintln!("RC max errors (K) at rtol 1e-4, 1e-6, 1e-8: {errors:?}");
    assert!(errors[2] < 1e-5, "{errors:?}");
    assert!(errors[1] < errors[0] && errors[2] < errors[1], "{errors:?}");
    // each 100× tighter tolerance gains at least 10× accuracy
    assert!(
        errors[0] / errors[1] > 10.0 && errors[1] / errors[2] > 10.0,
        "{errors:?}"
    );
}

#[test]
fn output_interval_does_not_change_the_solution() {
    let text = RC.replace("RTOL", "1e-6").replace("ATOL", "1e-5");
    let a = simulate(&text);
    let b = simulate(&text.replace("output_interval_s = 10.0", "output_interval_s = 50.0"));
    for t in [50.0, 100.0, 250.0, 500.0] {
        let (x, y) = (at(&a, "mass.temperature_k", t), at(&b, "mass.temperature_k", t));
        assert_eq!(x, y, "t = {t}");
    }
    assert_eq!(a.stats.steps, b.stats.steps);
}

#[test]
fn two_node_radiation_equilibrium() {
    // A heater of 100 W on node a; a radiates to b (GR = 0.5 m²), b radiates to a 300 K
    // boundary (GR = 1 m²). Equilibrium: σ·1·(T_b⁴ − 300⁴) = 100, σ·0.5·(T_a⁴ − T_b⁴) = 100.
    let text = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 200000.0
rtol = 1e-8
atol_temperature_k = 1e-7
[[node]]
name = "a"
type = "diffusion"
capacitance_j_per_k = 2000.0
temperature_k = 300.0
[[node]]
name = "b"
type = "diffusion"
capacitance_j_per_k = 1000.0
temperature_k = 300.0
[[node]]
name = "space"
type = "boundary"
temperature_k = 300.0
[[component]]
name = "power"
type = "heater"
to = "a"
power_w = 100.0
[[component]]
name = "ab"
type = "radiation"
a = "a"
b = "b"
gr_m2 = 0.5
[[component]]
name = "bs"
type = "radiation"
a = "b"
b = "space"
emissivity = 0.5
area_m2 = 2.0
"#;
    let r = simulate(text);
    let s = 5.670374e-8;
    let tb = (100.0 / s + 300f64.powi(4)).powf(0.25);
    let ta = (100.0 / (0.5 * s) + tb.powi(4)).powf(0.25);
    let (a, b) = (last(&r, "a.temperature_k"), last(&r, "b.temperature_k"));
    eprintln!("radiation equilibrium: a {a} (exact {ta}), b {b} (exact {tb})");
    assert!((a - ta).abs() < 1e-4 && (b - tb).abs() < 1e-4);
    assert!(
        r.ledger.energy_residual_relative < 1e-9,
        "{}",
        r.ledger.energy_residual_relative
    );
}

#[test]
fn v5_1_cv_identity_and_v7_accumulator_volume() {
    // PHYSICS.md V5.1: c_p − c_v = β0² T K0/ρ0 = 242.76307 J/(kg K) at 40 °C (1e-6)
    let f = LinearLiquid::builtin("hlp32").unwrap();
    let d = f.specific_heat(101325.0, 313.15) - f.specific_heat_cv(101325.0, 313.15);
    assert!((d / 242.76307 - 1.0).abs() < 1e-6, "{d}");
    // PHYSICS.md V7: 4 L, precharge 7 bar g (absolute treatment), n = 1.25: V_oil(20 bar g) = 2.1502529 L
    let atm = 101325.0;
    let law = VolumeLaw::GasCharged {
        gas_volume_m3: 4e-3,
        precharge_pa: 7e5 + atm,
        polytropic_exponent: 1.25,
        minimum_volume_m3: 1e-9,
        neck_volume_m3: 0.0,
    };
    let v = law.gas_volume(20e5 + atm).0;
    assert!((v * 1e3 / 2.1502529 - 1.0).abs() < 1e-6, "{}", v * 1e3);
}

const COMPRESSION: &str = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 1.0
output_interval_s = 0.01
rtol = 1e-9
atol_temperature_k = 1e-9
atol_pressure_pa = 1e-3
[[signal]]
name = "x"
type = "table"
time_s = [0.0, 1.0]
values = [0.1, STROKE_END]
[[lump]]
name = "a"
type = "tank"
volume_m3 = "driven"
pressure_pa = 101325.0
temperature_k = 313.15
[[lump]]
name = "b"
type = "tank"
volume_m3 = "driven"
pressure_pa = 101325.0
temperature_k = 313.15
[[lump]]
name = "vent"
type = "plenum"
pressure_pa = 101325.0
temperature_k = 313.15
[[component]]
name = "breather"
type = "orifice"
from = "vent"
to = "a"
cda_m2 = 1e-5
[[component]]
name = "cyl"
type = "cylinder"
chamber_a = "a"
chamber_b = "b"
bore_m = 0.05
rod_m = 0.02
stroke_m = 0.2
dead_volume_a_m3 = 1e-4
dead_volume_b_m3 = 1e-4
position_m = "x"
minimum_volume_m3 = 1e-6
"#;

#[test]
fn v5_2_isentropic_compression_of_a_closed_chamber() {
    // Closed chamber B compressed by the piston (x rises, V_B falls): dT/dp = β T v / c_p with
    // no separate work term (PHYSICS.md 1.3, V5.2: 1.182 K per 100 bar at 40 °C, 0.5 %).
    let r = simulate(&COMPRESSION.replace("STROKE_END", "0.10050"));
    let (p, t) = (last(&r, "b.pressure_pa"), last(&r, "b.temperature_k"));
    let dp = p - 101325.0;
    let slope = (t - 313.15) / dp * 1e7; // K per 100 bar
    eprintln!(
        "isentropic: Δp = {:.4e} Pa, ΔT = {:.6} K, {slope:.5} K/100 bar",
        dp,
        t - 313.15
    );
    assert!(dp > 5e6, "compress by at least 50 bar, got {dp}");
    assert!((slope / 1.182 - 1.0).abs() < 5e-3, "{slope}");
    // exact with this EOS along the isentrope: integrate dT/dp = β0 v0 T / c_p(T)
    let f = LinearLiquid::builtin("hlp32").unwrap();
    let (mut tt, n) = (313.15, 10000);
    let h = dp / n as f64;
    for _ in 0..n {
        tt += h * 6.5e-4 / 872.0 * tt / f.specific_heat(1e5, tt);
    }
    assert!((t - tt).abs() < 1e-3 * (tt - 313.15), "{t} vs {tt}");
    // PHYSICS.md 1.6: residual under 1e-6 (the breather's plenum exchange closes to Newton accuracy)
    assert!(
        r.ledger.energy_residual_relative < 1e-6,
        "{}",
        r.ledger.energy_residual_relative
    );
}

const THROTTLE: &str = r#"
[circuit]
fluid = "hlp32"
enthalpy_datum_j_per_kg = DATUM
[simulation]
until_s = 20.0
output_interval_s = 1.0
rtol = 1e-9
atol_temperature_k = 1e-10
[[lump]]
name = "supply"
type = "plenum"
pressure_pa = 1101325.0
temperature_k = 313.15
[[lump]]
name = "down"
type = "imposed"
pressure_pa = 101325.0
volume_m3 = 1e-5
temperature_k = 313.15
[[lump]]
name = "drain"
type = "plenum"
pressure_pa = 51325.0
temperature_k = 313.15
[[component]]
name = "valve"
type = "orifice"
from = "supply"
to = "down"
cda_m2 = 1e-6
[[component]]
name = "out"
type = "orifice"
from = "down"
to = "drain"
cda_m2 = 3e-6
"#;

#[test]
fn v5_3_throttling_temperature_rise() {
    // Orifice from 10 bar g into an imposed-pressure lump at 0 bar g, 40 °C: h is conserved, so the
    // lump settles at ΔT = 0.47138 K (PHYSICS.md V5.3, 0.5 %).
    let r = simulate(&THROTTLE.replace("DATUM", "0.0"));
    let dt = last(&r, "down.temperature_k") - 313.15;
    eprintln!("throttling ΔT = {dt:.6} K");
    assert!((dt / 0.47138 - 1.0).abs() < 5e-3, "{dt}");
    // exact isenthalpic state of this EOS
    let f = LinearLiquid::builtin("hlp32").unwrap();
    let h = f.enthalpy(1101325.0, 313.15);
    let t_exact = f.temperature_from_enthalpy(101325.0, h, 313.0).unwrap();
    assert!((last(&r, "down.temperature_k") - t_exact).abs() < 1e-6);
}

const FILLING: &str = r#"
[circuit]
fluid = "hlp32"
enthalpy_datum_j_per_kg = DATUM
[simulation]
until_s = 5.0
output_interval_s = 0.5
rtol = 1e-10
atol_temperature_k = 1e-11
atol_pressure_pa = 1e-4
[[lump]]
name = "supply"
type = "plenum"
pressure_pa = 5e6
temperature_k = 350.0
[[lump]]
name = "vessel"
type = "tank"
volume_m3 = 1e-3
pressure_pa = 1e6
temperature_k = 300.0
[[node]]
name = "wall"
type = "diffusion"
capacitance_j_per_k = 300.0
temperature_k = 300.0
[[component]]
name = "inlet"
type = "orifice"
from = "supply"
to = "vessel"
cda_m2 = 2e-9
[[component]]
name = "film"
type = "tie"
lump = "vessel"
node = "wall"
ua_w_per_k = 2.0
"#;

#[test]
fn v5_5_enthalpy_datum_does_not_change_temperatures() {
    // A vessel filling from a hot supply (ṁ_in ≠ ṁ_out): the printed [E Eq 12] would depend on
    // the enthalpy datum. With a datum shift of 1e5 J/kg every temperature agrees to 1e-9 K.
    let a = simulate(&FILLING.replace("DATUM", "0.0"));
    let b = simulate(&FILLING.replace("DATUM", "1e5"));
    let ka = a.column("vessel.temperature_k").unwrap();
    let mut worst = 0.0f64;
    for (ra, rb) in a.rows.iter().zip(&b.rows) {
        worst = worst.max((ra[ka] - rb[ka]).abs());
    }
    eprintln!(
        "datum shift: worst temperature difference {worst:.3e} K; vessel ΔT {:.4} K",
        last(&a, "vessel.temperature_k") - 300.0
    );
    assert!(last(&a, "vessel.temperature_k") > 300.1, "the vessel must warm");
    assert!(worst < 1e-9, "{worst}");
    assert!(a.ledger.energy_residual_relative < 1e-8 && b.ledger.energy_residual_relative < 1e-8);
    assert!(a.ledger.mass_residual_relative < 1e-12);
}

#[test]
fn v5_4_closed_adiabatic_pump_loop_stores_its_shaft_work() {
    // examples/network/closed_loop.toml: Qdot = 0, so ∫P_sh dt = ΔU of the oil (PHYSICS.md V5.4, 1e-4)
    let text = std::fs::read_to_string("examples/network/closed_loop.toml").unwrap();
    let r = simulate(&text);
    let shaft: f64 = r.ledger.elements.iter().map(|e| e.shaft_work_in_j).sum();
    let du = r.ledger.stored_energy_end_j - r.ledger.stored_energy_start_j;
    eprintln!(
        "closed loop: shaft work {shaft:.6e} J, ΔU {du:.6e} J, residual {:.3e}",
        r.ledger.energy_residual_relative
    );
    assert!(shaft > 1e5);
    assert!(((du - shaft) / shaft).abs() < 1e-4);
    assert!(r.ledger.energy_residual_relative < 1e-6);
    // no heat and no mass cross the boundary
    assert!(r
        .ledger
        .elements
        .iter()
        .all(|e| e.heat_in_j == 0.0 && e.advected_energy_in_j == 0.0));
    assert!(r.ledger.mass_residual_relative < 1e-12);
    // the temperature rise, with ρVc_v ~ m c ΔT: every lump heats
    for l in ["low", "high", "mid"] {
        assert!(last(&r, &format!("{l}.temperature_k")) > 330.0);
    }
}

#[test]
fn accumulator_cycle_returns_to_its_start() {
    // Charge an accumulator (4 L, 7 bar g, n = 1.25) from a flow source for 10 s and discharge
    // it for 10 s at the same rate: it returns to its initial mass, and its oil volume follows
    // the gas law at every output (PHYSICS.md 4.7).
    let text = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 20.0
output_interval_s = 0.5
rtol = 1e-9
atol_pressure_pa = 1e-3
[[signal]]
name = "q"
type = "table"
time_s = [0.0, 10.0, 10.0000001, 20.0]
values = [1e-4, 1e-4, -1e-4, -1e-4]
interpolation = "step"
[[lump]]
name = "source"
type = "plenum"
pressure_pa = 2e6
temperature_k = 313.15
[[lump]]
name = "acc"
type = "accumulator"
gas_volume_m3 = 4e-3
precharge_gauge_pa = 7e5
polytropic_exponent = 1.25
minimum_volume_m3 = 8e-5
neck_volume_m3 = 5e-5
pressure_pa = 1.2e6
temperature_k = 313.15
[[component]]
name = "charge"
type = "volume-flow"
from = "source"
to = "acc"
volume_flow_m3_per_s = "q"
"#;
    let r = simulate(text);
    let p = r.series("acc.pressure_pa").unwrap();
    let v = r.series("acc.volume_m3").unwrap();
    let m = r.series("acc.mass_kg").unwrap();
    let pmax = p.iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "accumulator: p0 {:.4e}, p_max {:.4e}, p_end {:.4e} Pa",
        p[0],
        pmax,
        p.last().unwrap()
    );
    assert!(pmax > 2e6);
    let law = VolumeLaw::GasCharged {
        gas_volume_m3: 4e-3,
        precharge_pa: 7e5 + 101325.0,
        polytropic_exponent: 1.25,
        minimum_volume_m3: 8e-5,
        neck_volume_m3: 5e-5,
    };
    for (pi, vi) in p.iter().zip(&v) {
        assert!((law.gas_volume(*pi).0 - vi).abs() < 1e-12);
    }
    // mass added then removed at the same volume rate: equal within the density change of the charge
    assert!(
        (m.last().unwrap() - m[0]).abs() / m[0] < 1e-3,
        "{} {}",
        m[0],
        m.last().unwrap()
    );
    assert!((p.last().unwrap() - p[0]).abs() / p[0] < 2e-2);
    assert!(
        r.ledger.energy_residual_relative < 1e-8,
        "{}",
        r.ledger.energy_residual_relative
    );
    assert!(r.ledger.mass_residual_relative < 1e-10);
}

#[test]
fn v19_duty_cycle_pattern_and_lag() {
    // Two duty cycles, P = 360 s, lag 0 and 180 s: at d = 0.6 both are on for 2d − 1 = 0.2 of
    // the time (72 s per period); at d = 0.4 never together (PHYSICS.md V19).
    for (d, both_expected) in [(0.6, 72.0), (0.4, 0.0)] {
        let text = format!(
            r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 1440.0
output_interval_s = 1.0
[[signal]]
name = "duty"
type = "constant"
value = {d}
[[signal]]
name = "pump1"
type = "duty-cycle"
period_s = 360.0
duty = "duty"
[[signal]]
name = "pump2"
type = "duty-cycle"
period_s = 360.0
lag_s = 180.0
duty = "duty"
[[signal]]
name = "heat1"
type = "gain"
input = "pump1"
gain = 750.0
[[node]]
name = "oil"
type = "diffusion"
capacitance_j_per_k = 1e6
temperature_k = 288.7
[[component]]
name = "h1"
type = "heater"
to = "oil"
power_w = "heat1"
"#
        );
        let r = simulate(&text);
        let (p1, p2) = (r.series("pump1.value").unwrap(), r.series("pump2.value").unwrap());
        let t = r.series("time_s").unwrap();
        // over the 3rd period of pump 1 (720–1080 s), count seconds with both on
        let both: f64 = (0..t.len())
            .filter(|&i| t[i] >= 720.0 && t[i] < 1080.0 && p1[i] > 0.5 && p2[i] > 0.5)
            .count() as f64;
        assert!((both - both_expected).abs() <= 1.0, "d = {d}: both on {both} s");
        // pump 2 rises 180 s after pump 1
        let rise = |s: &[f64]| {
            (1..s.len())
                .find(|&i| s[i] > 0.5 && s[i - 1] < 0.5 && t[i] > 300.0)
                .map(|i| t[i])
                .unwrap()
        };
        let r1 = (1..p1.len())
            .find(|&i| p1[i] > 0.5 && p1[i - 1] < 0.5)
            .map(|i| t[i])
            .unwrap();
        assert_eq!(r1, 360.0);
        assert_eq!(rise(&p2), 540.0);
        // energy: heater on d·P per period exactly (breakpoints at every switch)
        let e = r
            .ledger
            .elements
            .iter()
            .find(|e| e.name == "h1")
            .unwrap()
            .heat_in_j;
        assert!((e - 750.0 * 4.0 * d * 360.0).abs() < 1e-6 * e, "{e}");
    }
}

#[test]
fn pid_with_anti_windup_holds_a_setpoint_and_threshold_switches() {
    // A 2 kW heater under PID control warms a 20 kJ/K node losing heat to 250 K through 10 W/K;
    // the setpoint 300 K needs 500 W. The controller must settle there, and a threshold on the
    // temperature switches on at 295 K.
    let text = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 20000.0
output_interval_s = 10.0
rtol = 1e-7
[[node]]
name = "body"
type = "diffusion"
capacitance_j_per_k = 20000.0
temperature_k = 250.0
[[node]]
name = "cold"
type = "boundary"
temperature_k = 250.0
[[signal]]
name = "ctrl"
type = "pid"
measure = "body.temperature_k"
setpoint = 300.0
kp = 0.2
ti_s = 400.0
output_min = 0.0
output_max = 1.0
[[signal]]
name = "power"
type = "gain"
input = "ctrl"
gain = 2000.0
[[signal]]
name = "warm"
type = "threshold"
measure = "body.temperature_k"
on_above = 295.0
off_below = 290.0
[[component]]
name = "heater"
type = "heater"
to = "body"
power_w = "power"
[[component]]
name = "loss"
type = "conductor"
a = "body"
b = "cold"
conductance_w_per_k = 10.0
"#;
    let r = simulate(text);
    let t_end = last(&r, "body.temperature_k");
    assert!((t_end - 300.0).abs() < 0.01, "{t_end}");
    assert!((last(&r, "ctrl.value") - 0.25).abs() < 1e-3);
    // saturated at the start (output 1) without winding up: overshoot stays small
    let tmax = r
        .series("body.temperature_k")
        .unwrap()
        .into_iter()
        .fold(0.0, f64::max);
    assert!(tmax < 303.0, "overshoot {tmax}");
    assert_eq!(last(&r, "warm.value"), 1.0);
    let t = r.series("time_s").unwrap();
    let w = r.series("warm.value").unwrap();
    let temp = r.series("body.temperature_k").unwrap();
    let first_on = (0..w.len()).find(|&i| w[i] > 0.5).unwrap();
    assert!(
        temp[first_on] >= 295.0 - 1e-6 && temp[first_on - 1] < 295.0,
        "switched at {} K (t = {})",
        temp[first_on],
        t[first_on]
    );
}

#[test]
fn bad_circuits_name_the_file_and_field() {
    let good = std::fs::read_to_string("examples/network/closed_loop.toml").unwrap();
    let cases: Vec<(String, &str)> = vec![
        (good.replace("type = \"orifice\"", "type = \"orafice\""), "unknown component type 'orafice'"),
        (good.replace("to = \"low\"", "to = \"nowhere\""), "dangling port: no lump 'nowhere'"),
        (good.replace("cda_m2 = 2e-6", ""), "cda_m2: missing"),
        (good.replace("volume_m3 = 2e-4", "volume_m3 = -2e-4"), "volume_m3: must be > 0, got -0.0002"),
        (good.replace("to = \"low\"", "to = \"mid\""), "doubly connected"),
        (good.replace("diameter_m = 0.008", "diameter_m = \"8 kg\""), "diameter_m: '8 kg'"),
        (good.replace("length_m = 2.0", "length_m = 2.0\nlenght_m = 3.0"), "lenght_m: unknown field"),
        (
            good.replace("[simulation]\n", "[simulation]\nnewton_tolerance = 1.5\n"),
            "newton_tolerance: must be in [10 eps/rtol, 1) = [2.2e-9, 1), got 1.5",
        ),
        (
            good.replace("[simulation]\n", "[simulation]\nnewton_tolerance = 1e-12\n"),
            "newton_tolerance: must be in [10 eps/rtol, 1) = [2.2e-9, 1), got 0.000000000001",
        ),
        (
            good.clone() + "\n[[lump]]\nname = \"spare\"\ntype = \"tank\"\nvolume_m3 = 1e-3\npressure_pa = 1e5\ntemperature_k = 300.0\n",
            "lump 'spare': dangling",
        ),
    ];
    for (text, expected) in cases {
        let e = match circuit::parse(&text, Path::new("bad.toml"), &BTreeMap::new()) {
            Ok(_) => panic!("accepted a bad circuit (expected '{expected}')"),
            Err(e) => e.to_string(),
        };
        assert!(
            e.contains("bad.toml") && e.contains(expected),
            "{e}\n(expected '{expected}')"
        );
    }
    // PHYSICS.md V23: the line guard rejects d_i >= d_o (the printed 2 cm / 11.7 cm)
    let wall = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 1.0
[[node]]
name = "in"
type = "diffusion"
capacitance_j_per_k = 1.0
temperature_k = 300.0
[[node]]
name = "out"
type = "boundary"
temperature_k = 300.0
[[component]]
name = "line-wall"
type = "pipe-wall"
a = "in"
b = "out"
inner_diameter_m = 0.117
outer_diameter_m = 0.020
length_m = 1.0
conductivity_w_per_m_k = 43.0
"#;
    let e = circuit::parse(wall, Path::new("line.toml"), &BTreeMap::new())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("line-wall")
            && e.contains("inner diameter 0.117 m must be less than the outer diameter 0.02 m"),
        "{e}"
    );
}

#[test]
fn failures_report_time_component_and_state_and_keep_results() {
    // The pump empties its suction tank: the run stops with the lump, the pressure and the time,
    // and the rows up to then are kept.
    let text = std::fs::read_to_string("examples/network/closed_loop.toml")
        .unwrap()
        .replace("pressure_pa = 60e5", "pressure_pa = 5e5");
    let mut c = circuit::parse(&text, Path::new("c.toml"), &BTreeMap::new()).unwrap();
    let r = run(&mut c.system, &c.run, |_| {});
    let e = r.error.expect("must fail");
    assert!(
        e.message.contains("fluid lump 'low'") && e.message.contains("below the vapour pressure"),
        "{e}"
    );
    assert!(e.time_s > 0.0 && e.time_s < 1.0, "{e}");
    assert!(!r.rows.is_empty());
}

#[test]
fn effective_mass_from_the_actuator_lump_file_lags_a_ramp_exactly() {
    // The static effective mass of fits/actuator.lump.toml (C, UA from `lumpkit reduce`) tied to
    // oil whose temperature ramps at r: C dT/dt = UA (T_f − T) gives the lag
    // r τ (1 − e^{−t/τ}), τ = C/UA, whose limit r τ is the file's asymptotic_lag_k for the
    // 60 → 250 °F in 480 s ramp. The moving state's extra mass stays put while `moving` is 0.
    let lf = lumpkit::lumpfile::LumpFile::read(Path::new("fits/actuator.lump.toml")).unwrap();
    let st = lf.effective_mass.iter().find(|e| e.state == "static").unwrap();
    let (c, ua) = (st.capacitance_j_per_k, st.conductance_w_per_k);
    let r = (394.2611 - 288.7056) / 480.0;
    let text = format!(
        r#"
[circuit]
fluid = "mil-prf-83282"
[simulation]
until_s = 2000.0
output_interval_s = 100.0
rtol = 1e-9
atol_temperature_k = 1e-8
[[signal]]
name = "oil_t"
type = "table"
time_s = [0.0, 4000.0]
values = [288.7056, {}]
[[signal]]
name = "moving"
type = "constant"
value = 0.0
[[lump]]
name = "oil"
type = "plenum"
pressure_pa = 1e6
temperature_k = "oil_t"
[[component]]
name = "act"
type = "effective-mass"
file = "../../fits/actuator.lump.toml"
lump = "oil"
temperature_k = 288.7056
moving_state = "moving"
moving = "moving"
temperature_dependent = false
"#,
        288.7056 + r * 4000.0
    );
    let mut circ = circuit::parse(&text, Path::new("examples/network/x.toml"), &BTreeMap::new()).unwrap();
    let res = run(&mut circ.system, &circ.run, |_| {});
    assert!(res.error.is_none());
    let tau = c / ua;
    for t in [500.0, 1000.0, 2000.0] {
        let lag = 288.7056 + r * t - at(&res, "act.static.temperature_k", t);
        let exact = r * tau * (1.0 - (-t / tau).exp());
        assert!((lag - exact).abs() < 1e-5, "t = {t}: lag {lag} vs {exact}");
    }
    assert!(
        (r * tau / st.asymptotic_lag_k - 1.0).abs() < 1e-3,
        "{} vs {}",
        r * tau,
        st.asymptotic_lag_k
    );
    assert_eq!(last(&res, "act.moving.temperature_k"), 288.7056);
}

#[test]
fn lump_file_component_conserves_energy_and_reaches_its_steady_state() {
    // examples/network/manifold_soak.toml: the reduced manifold between hot passages and a cold
    // cone. The ledger closes, and the oil in each passage ends between the cone and supply
    // temperatures.
    let text = std::fs::read_to_string("examples/network/manifold_soak.toml").unwrap();
    let mut c = circuit::parse(
        &text,
        Path::new("examples/network/manifold_soak.toml"),
        &BTreeMap::new(),
    )
    .unwrap();
    let r = run(&mut c.system, &c.run, |_| {});
    assert!(r.error.is_none(), "{:?}", r.error);
    assert!(
        r.ledger.energy_residual_relative < 1e-6,
        "{}",
        r.ledger.energy_residual_relative
    );
    for p in ["p1_3", "p4_7", "p8_9", "p10_15"] {
        let t = last(&r, &format!("{p}.temperature_k"));
        assert!(t > 300.0 && t < 320.0, "{p}: {t}");
    }
    // a terminal left unconnected is a dangling port
    let bad = text.replace(", exterior = \"cone\"", "");
    let e = circuit::parse(
        &bad,
        Path::new("examples/network/manifold_soak.toml"),
        &BTreeMap::new(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains("terminal 'exterior'") && e.contains("not connected"),
        "{e}"
    );
}

#[test]
fn steady_start_solves_the_network_at_rest() {
    // initial = "steady" (SINDA STEADY): a 100 W heater on a node with 10 W/K to 300 K settles at
    // 310 K exactly; a tank between two orifices (equal C_d A, 11 and 1 bar abs) sits where both
    // mass flows agree, and nothing moves afterwards.
    let text = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 100.0
output_interval_s = 10.0
initial = "steady"
rtol = 1e-8
[[node]]
name = "body"
type = "diffusion"
capacitance_j_per_k = 5000.0
temperature_k = 350.0
[[node]]
name = "ambient"
type = "boundary"
temperature_k = 300.0
[[component]]
name = "heat"
type = "heater"
to = "body"
power_w = 100.0
[[component]]
name = "loss"
type = "conductor"
a = "body"
b = "ambient"
conductance_w_per_k = 10.0
[[lump]]
name = "supply"
type = "plenum"
pressure_pa = 11e5
temperature_k = 313.15
[[lump]]
name = "mid"
type = "tank"
volume_m3 = 1e-4
pressure_pa = 2e5
temperature_k = 330.0
[[lump]]
name = "drain"
type = "plenum"
pressure_pa = 1e5
temperature_k = 313.15
[[component]]
name = "in"
type = "orifice"
from = "supply"
to = "mid"
cda_m2 = 1e-6
[[component]]
name = "out"
type = "orifice"
from = "mid"
to = "drain"
cda_m2 = 1e-6
"#;
    let r = simulate(text);
    let t = r.series("body.temperature_k").unwrap();
    // exact 310 K; the steady solve stops within the tolerance (atol_temperature_k = 1e-5 K)
    assert!(
        (t[0] - 310.0).abs() < 1e-5 && (t.last().unwrap() - 310.0).abs() < 1e-5,
        "{t:?}"
    );
    let p = r.series("mid.pressure_pa").unwrap();
    let (m_in, m_out) = (
        last(&r, "in.mass_flow_kg_per_s"),
        last(&r, "out.mass_flow_kg_per_s"),
    );
    assert!(((m_in - m_out) / m_in).abs() < 1e-8, "{m_in} {m_out}");
    assert!(
        (p[0] - p.last().unwrap()).abs() < 1.0 && (p[0] - 6e5).abs() < 0.02e5,
        "{p:?}"
    );
    // the throttled oil in the tank is hotter than the supply, as the isenthalpic drop says
    assert!(last(&r, "mid.temperature_k") > 313.15 && last(&r, "mid.temperature_k") < 313.7);
}

#[test]
fn paper_compat_line_form_shortens_the_time_constant_by_cv_over_cp() {
    // A through-flow line lump at imposed pressure, fed by a step in inlet temperature: with
    // (T1) the time constant is ρV/ṁ; the printed [E Eq 27] form with c_v makes it c_v/c_p of
    // that, about 12 % shorter for HLP32 (PHYSICS.md 1.4, E24).
    let base = r#"
[circuit]
fluid = "hlp32"
[simulation]
until_s = 20.0
output_interval_s = 0.05
rtol = 1e-9
atol_temperature_k = 1e-9
[[lump]]
name = "hot"
type = "plenum"
pressure_pa = 3e5
temperature_k = 330.0
[[lump]]
name = "line"
type = "imposed"
pressure_pa = 2e5
volume_m3 = 1e-4
temperature_k = 310.0
COMPAT
[[lump]]
name = "out"
type = "plenum"
pressure_pa = 1e5
temperature_k = 310.0
[[component]]
name = "feed"
type = "mass-flow"
from = "hot"
to = "line"
mass_flow_kg_per_s = 0.02
[[component]]
name = "drain"
type = "mass-flow"
from = "line"
to = "out"
mass_flow_kg_per_s = 0.02
"#;
    let tau_at = |r: &RunResult| {
        // time to reach 1 − 1/e of the (throttling-shifted) final rise
        let t = r.series("time_s").unwrap();
        let y = r.series("line.temperature_k").unwrap();
        let (y0, y1) = (y[0], *y.last().unwrap());
        let target = y0 + (1.0 - (-1.0f64).exp()) * (y1 - y0);
        let k = y.iter().position(|&v| v >= target).unwrap();
        t[k - 1] + (target - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1])
    };
    let a = simulate(&base.replace("COMPAT", ""));
    let b = simulate(&base.replace("COMPAT", "paper_compat = true"));
    let (ta, tb) = (tau_at(&a), tau_at(&b));
    let f = LinearLiquid::builtin("hlp32").unwrap();
    let ratio = f.specific_heat_cv(2e5, 325.0) / f.specific_heat(2e5, 325.0);
    eprintln!(
        "line time constant: (T1) {ta:.4} s, paper form {tb:.4} s, ratio {:.4} (c_v/c_p {ratio:.4})",
        tb / ta
    );
    // c_v/c_p evaluated at one temperature while it varies over the step: 2 %
    assert!((tb / ta / ratio - 1.0).abs() < 0.02);
    // (T1) with constant mass flow: τ = ρV/ṁ, within the 5 % that ρ and c_p vary over 310–330 K
    let rho = f.density(2e5, 320.0);
    assert!((ta / (rho * 1e-4 / 0.02) - 1.0).abs() < 0.05, "{ta}");
}

#[test]
fn temperature_dependent_capacitance_of_a_lump_file_cools_as_the_quadrature_says() {
    // The static mass of fits/actuator.lump.toml with its CRES c(T) table (C = C_ref c(T)/c(T_ref))
    // tied to a 90 K boundary (a body on the -300 F cone): C(T) dT/dt = UA (T_b − T), so the time
    // to cool from T0 to T is t(T) = ∫_T^T0 C(T')/(UA (T' − T_b)) dT', integrated here by
    // composite Simpson on the file's table independently of the simulator. The ledger closes
    // because the node's unknown is its energy ∫C dT.
    let lf = lumpkit::lumpfile::LumpFile::read(Path::new("fits/actuator.lump.toml")).unwrap();
    let st = lf.effective_mass.iter().find(|e| e.state == "static").unwrap();
    let tab = lf.component.specific_heat_j_per_kg_k.clone().unwrap();
    let c_ref = tab.at(lf.component.reference_temperature_k);
    let (c0, ua) = (st.capacitance_j_per_k, 10.0 * st.conductance_w_per_k);
    let (t0, tb) = (290.0, 90.0);
    let text = format!(
        r#"
[circuit]
fluid = "mil-prf-83282"
[simulation]
until_s = 100.0
output_interval_s = 1.0
rtol = 1e-9
atol_temperature_k = 1e-8
[[node]]
name = "cone"
type = "boundary"
temperature_k = {tb}
[[lump]]
name = "dummy"
type = "plenum"
pressure_pa = 1e6
temperature_k = 290.0
[[component]]
name = "act"
type = "effective-mass"
file = "../../fits/actuator.lump.toml"
lump = "dummy"
temperature_k = {t0}
[[component]]
name = "leak"
type = "conductor"
a = "act.static"
b = "cone"
conductance_w_per_k = {ua}
"#
    );
    let mut circ = circuit::parse(&text, Path::new("examples/network/x.toml"), &BTreeMap::new()).unwrap();
    let res = run(&mut circ.system, &circ.run, |_| {});
    assert!(res.error.is_none(), "{:?}", res.error);
    // the tie to the plenum at 290 K is there too: T_b,eff and UA_eff of the two in parallel
    let ua_tie = st.conductance_w_per_k;
    let ua_tot = ua + ua_tie;
    let tb_eff = (ua * tb + ua_tie * 290.0) / ua_tot;
    let cap = |t: f64| c0 * tab.at(t) / c_ref;
    let tau = c0 / ua_tot;
    for t_check in [(0.5 * tau).round(), tau.round(), (2.0 * tau).round()] {
        let t_sim = at(&res, "act.static.temperature_k", t_check);
        assert!(t_sim > tb_eff + 10.0, "{t_sim}");
        // time to reach t_sim from t0 by Simpson (2000 intervals)
        let n = 2000;
        let h = (t0 - t_sim) / n as f64;
        let g = |t: f64| cap(t) / (ua_tot * (t - tb_eff));
        let mut sum = g(t_sim) + g(t0);
        for i in 1..n {
            sum += g(t_sim + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        let time = sum * h / 3.0;
        assert!(
            (time / t_check - 1.0).abs() < 1e-5,
            "at {t_check} s: T = {t_sim} K is reached after {time} s"
        );
    }
    assert!(
        res.ledger.energy_residual_relative.abs() < 1e-9,
        "{}",
        res.ledger.energy_residual_relative
    );
    // and the capacitance really varies: c(200 K)/c(290 K) of CRES is below 0.92
    assert!(tab.at(200.0) / tab.at(290.0) < 0.92);
}

#[test]
fn the_linearised_ledger_closes_to_round_off_without_broyden() {
    // The ledger's quadratures are g at the last Newton iterate carried over the last
    // correction by the element-wise Jacobian's g columns, weighted by the factorization's c
    // over the step's (src/network/bdf.rs module docs, the default LUMPKIT_QUADRATURE=linear).
    // Without Broyden's update of the iteration matrix the accepted state solves the BDF
    // equations with f linearised exactly so, and the energy balance closes to round-off.
    // Measured on examples/network/closed_loop.toml: 1.4e-14; without the c_f/c weight
    // 5.6e-10; with the quadratures in an evaluation of their own (`solution`) 5.8e-10, the
    // Newton error of the energy rows; with Broyden (the default run) 7.5e-11.
    let text = std::fs::read_to_string("examples/network/closed_loop.toml").unwrap();
    let mut c = circuit::parse(&text, Path::new("closed_loop.toml"), &BTreeMap::new())
        .unwrap_or_else(|e| panic!("{e}"));
    c.run.bdf.broyden = false;
    let r = run(&mut c.system, &c.run, |_| {});
    assert!(r.error.is_none(), "{:?}", r.error);
    let res = r.ledger.energy_residual_relative.abs();
    assert!(res < 1e-12, "energy residual {res:e}");
}

#[test]
fn a_looser_newton_tolerance_saves_iterations_not_accuracy() {
    // `newton_tolerance` (the [simulation] setting, a share of the local error that fails a
    // step) reaches the integrator: on examples/network/closed_loop.toml at rtol = 1e-6 the
    // default is 1e-3; at 1e-2 the run takes fewer evaluations (measured 429 against 512) and
    // every final temperature stays within 1e-4 K of the default run's (measured 2.2e-5 K),
    // below the local tolerance's atol + rtol T = 3e-4 K (residual measured 1.5e-9)
    let text = std::fs::read_to_string("examples/network/closed_loop.toml").unwrap();
    let parse = |t: &str| {
        circuit::parse(t, Path::new("closed_loop.toml"), &BTreeMap::new()).unwrap_or_else(|e| panic!("{e}"))
    };
    let mut a = parse(&text);
    let mut b = parse(&text.replace("[simulation]\n", "[simulation]\nnewton_tolerance = 1e-2\n"));
    assert_eq!(b.run.bdf.newton_tol, Some(1e-2));
    let ra = run(&mut a.system, &a.run, |_| {});
    let rb = run(&mut b.system, &b.run, |_| {});
    assert!(ra.error.is_none() && rb.error.is_none());
    assert!(
        rb.stats.rhs_evaluations < ra.stats.rhs_evaluations,
        "{} against {}",
        rb.stats.rhs_evaluations,
        ra.stats.rhs_evaluations
    );
    let mut worst = 0.0f64;
    for (k, name) in ra
        .columns
        .iter()
        .enumerate()
        .filter(|(_, n)| n.ends_with("temperature_k"))
    {
        let kb = rb.columns.iter().position(|n| n == name).unwrap();
        let (ta, tb) = (ra.rows.last().unwrap()[k], rb.rows.last().unwrap()[kb]);
        worst = worst.max((ta - tb).abs());
    }
    assert!(worst < 1e-4, "largest final temperature change {worst:e} K");
    assert!(rb.ledger.energy_residual_relative.abs() < 1e-6);
}
