//! Writes the shipped example data of `lumpkit fit` into `fits/data/` (all synthetic, each file
//! labelled so in its `#` header with its truth and noise):
//!
//! - `case_drain.csv`: PHYSICS.md V15, a TPA breadboard-style log in degF, gpm, psig and hp:
//!   `Q_cd = Q_ref (T/T_ref)^4.4 (1 + 0.3 Q_d/Q_max)`, Q_ref = 0.25 gpm at 60 °F, Q_max = 25 gpm,
//!   200 samples from 60 to 250 °F, 3 % log-normal flow noise, ±0.5 K temperature noise; 77 %
//!   of the loss heat (η = 0.85 at 3250 psig) leaves by the case drain (MIL-PRF-83282).
//! - `cooler.csv`: PHYSICS.md V4, a = 34.1 W/K, b = 96.9 W/K, 6 idle speeds x 5 fan-valve
//!   settings (fan Δp and flow varied independently), 1 % noise on the heat rejected, HLP32,
//!   in barg, L/min and degC.
//! - `lump_ramp_v17.csv`: PHYSICS.md V17, one lump C = 1.972 kJ/K, UA = 20 W/K under the
//!   60 → 250 °F ramp over 480 s, absorbed heat in kJ with 0.2 % noise.
//! - `actuator_ramp.csv`: the model-form-error case: lumpkit's own FEM (Crank–Nicolson, 2 s
//!   steps) of the shipped actuator mesh `meshes/actuator.msh` (CRES with constant
//!   k = 16 W/(m K), ρ = 7800 kg/m³, c = 460 J/(kg K)), servo-valve passages at
//!   h = 1500 W/(m² K) (meshes/actuator.toml) under the 60 → 250 °F fluid ramp over 480 s, every
//!   other wall adiabatic: heat absorbed in kJ, no added noise. A single lump cannot follow a
//!   conducting body exactly, so its fit reports a model-form error.
//! - `reservoir.csv`: a two-lump truth (83 % of 35 lb CRES with τ = 60 s, 17 % with
//!   τ = 4000 s) under 60 → 120 °F over 600 s, plus the c_p-off heat through the shell
//!   (1.5 W/K to 80 °F) in its own column; total and c_p-off heat in BTU, 0.3 % noise.
//!
//! Run from the repository root: `cargo run --release --example make_fit_data`
//! (`-- --no-fem` skips the FEM run, a few seconds).

use lumpkit::fit::synthetic::{self, Rng, GPM, T_250F_K, T_60F_K};
use std::fmt::Write as _;
use std::path::Path;

const PSI: f64 = 6_894.757_293_168;
const HP: f64 = 745.699_871_582_270_2;
const BTU: f64 = 1_055.055_852_62;

fn f_of_k(t: f64) -> f64 {
    (t - 273.15) * 9.0 / 5.0 + 32.0
}

fn write(path: &str, comments: &[String], header: &str, rows: &[String]) -> std::io::Result<()> {
    let mut s = String::new();
    for c in comments {
        let _ = writeln!(s, "# {c}");
    }
    let _ = writeln!(s, "{header}");
    for r in rows {
        let _ = writeln!(s, "{r}");
    }
    lumpkit::io::write_string_atomic(Path::new(path), &s)?;
    println!("wrote {path} ({} rows)", rows.len());
    Ok(())
}

fn case_drain() -> std::io::Result<()> {
    let d = synthetic::case_drain_v15(&mut Rng::new(15), 200);
    let rows: Vec<String> = (0..d.time_s.len())
        .map(|i| {
            format!(
                "{:.1},{:.3},{:.3},{:.6},{:.4},{:.2},{:.4}",
                d.time_s[i],
                f_of_k(d.temperature_k[i]),
                f_of_k(d.case_temperature_k[i]),
                d.flow_m3_per_s[i] / GPM,
                d.discharge_flow_m3_per_s[i] / GPM,
                d.discharge_pressure_gauge_pa[i] / PSI,
                d.shaft_power_w[i] / HP
            )
        })
        .collect();
    write(
        "fits/data/case_drain.csv",
        &[
            "synthetic (examples/make_fit_data.rs, seed 15): PHYSICS.md V15 truth Q_cd = Q_ref (T_in/T_ref)^4.4 (1 + 0.3 Q_d/Q_max)".into(),
            "truth: Q_ref = 0.25 gpm at T_ref = 60 degF and zero discharge, Q_max = 25 gpm; T_in 60 -> 250 degF over the log".into(),
            "noise: 3 % log-normal on Q_cd, uniform +-0.5 K on T_in and T_case, 1 % on P_shaft, 0.5 % on p_d".into(),
            "truth: 77 % of the loss heat P_shaft - Q_d p_d (eta = 0.85) leaves by the case drain, MIL-PRF-83282 rho c_p at the mean of T_in and T_case".into(),
        ],
        "t [s],T_in [degF],T_case [degF],Q_cd [gpm],Q_d [gpm],p_d [psig],P_shaft [hp]",
        &rows,
    )
}

fn cooler() -> std::io::Result<()> {
    let d = synthetic::cooler_points(&mut Rng::new(4), &synthetic::cooler_v4_design(), 0.01);
    let c = |t: f64| t - 273.15;
    let rows: Vec<String> = (0..d.flow_m3_per_s.len())
        .map(|i| {
            format!(
                "{:.5},{:.5},{:.4},{:.4},{:.4},{:.4}",
                d.p_cp_gauge_pa[i] / 1e5,
                d.p_lp_gauge_pa[i] / 1e5,
                d.flow_m3_per_s[i] * 6e4,
                c(d.hot_k[i]),
                c(d.cool_k[i]),
                c(d.ambient_k[i])
            )
        })
        .collect();
    write(
        "fits/data/cooler.csv",
        &[
            "synthetic (examples/make_fit_data.rs, seed 4): PHYSICS.md V4 truth k = a (p_cp - p_lp)/15 bar + b Q/5.54e-4 m3/s".into(),
            "truth: a = 34.1 W/K, b = 96.9 W/K; 6 idle speeds (0.5..1.0, Q ~ speed) x 5 fan-valve settings (0.2..2.2, dp ~ setting speed^2)".into(),
            "noise: 1 % normal on the heat rejected; HLP32 rho c_p at the mean of T_hot and T_cool".into(),
        ],
        "p_cp [barg],p_lp [barg],Q_cooler [L/min],T_hot [degC],T_cool [degC],T_amb [degC]",
        &rows,
    )
}

fn lump_v17() -> std::io::Result<()> {
    let d = synthetic::lump_ramp_v17(&mut Rng::new(17), 4.0, 480.0, 0.002);
    let rows: Vec<String> = (0..d.time_s.len())
        .map(|i| {
            format!(
                "{:.1},{:.4},{:.6}",
                d.time_s[i],
                f_of_k(d.fluid_k[i]),
                d.heat_j[i] / 1e3
            )
        })
        .collect();
    write(
        "fits/data/lump_ramp_v17.csv",
        &[
            "synthetic (examples/make_fit_data.rs, seed 17): PHYSICS.md V17, one lump C dT/dt = UA (T_f - T) solved exactly".into(),
            "truth: C = 1972 J/K (9.45 lb CRES), UA = 20 W/K; T_f 60 -> 250 degF over 480 s; equilibrated heat C dT = 208.1 kJ".into(),
            "noise: normal, 0.2 % of the largest absorbed heat".into(),
        ],
        "t [s],T_fluid [degF],E_abs [kJ]",
        &rows,
    )
}

fn reservoir() -> std::io::Result<()> {
    let tr = synthetic::RESERVOIR;
    let d = synthetic::two_lump(&mut Rng::new(83), &tr, 5.0, 600.0, 0.003);
    let rows: Vec<String> = (0..d.time_s.len())
        .map(|i| {
            format!(
                "{:.1},{:.4},{:.5},{:.5}",
                d.time_s[i],
                f_of_k(d.fluid_k[i]),
                d.heat_j[i] / BTU,
                d.cp_off_heat_j[i] / BTU
            )
        })
        .collect();
    write(
        "fits/data/reservoir.csv",
        &[
            "synthetic (examples/make_fit_data.rs, seed 83): a two-lump truth, fitted by one lump (model-form error on purpose)".into(),
            format!(
                "truth: total C = {:.1} J/K (35 lb CRES, c = 0.11 BTU/(lb degF)); 83 % with tau = 60 s, 17 % with tau = 4000 s",
                tr.total_j_per_k
            ),
            "truth: T_fluid 60 -> 120 degF over 600 s; shell 1.5 W/K to 80 degF purge: E_cp_off = integral of 1.5 W/K (T_fluid - T_purge) dt, included in E_total".into(),
            "noise: normal, 0.3 % of the largest absorbed heat, on E_total only".into(),
        ],
        "t [s],T_fluid [degF],E_total [BTU],E_cp_off [BTU]",
        &rows,
    )
}

fn actuator_fem() -> Result<(), Box<dyn std::error::Error>> {
    let mesh_path = Path::new("meshes/actuator.msh");
    let mesh = lumpkit::mesh::read_gmsh(mesh_path, 1e-3)?;
    let spec_text = format!(
        r#"length_unit = "mm"
[materials]
cres = {{ conductivity_w_per_m_k = 16, density_kg_per_m3 = 7800, specific_heat_j_per_kg_k = 460 }}
[boundary.servo_valve]
type = "convection"
h_w_per_m2_k = 1500
fluid_temperature_k = {{ t_s = [0, 480], value = [{T_60F_K}, {T_250F_K}] }}
[initial]
temperature_k = {T_60F_K}
[time]
scheme = "crank-nicolson"
end_s = 480
step_s = 2
"#
    );
    let spec =
        lumpkit::spec::SolveSpec::parse(&spec_text, Path::new("examples/make_fit_data.rs (actuator ramp)"))?;
    let lib = lumpkit::materials::Library::builtin()?;
    let bound = spec.bind(&mesh, &lib)?;
    let t = std::time::Instant::now();
    let out = lumpkit::pipeline::solve_bound(&mesh, &bound, &mut lumpkit::fem::NoProgress)?;
    let Some(tr) = out.transient else {
        return Err("the actuator run is not a transient".into());
    };
    let volume = mesh.summary().volume_m3;
    let mass = 7800.0 * volume;
    println!(
        "actuator FEM: {} steps in {:.2} s, energy residual {:.1e}, body mass {:.3} kg",
        tr.time_s.len() - 1,
        t.elapsed().as_secs_f64(),
        tr.energy_residual_relative,
        mass
    );
    let rows: Vec<String> = (0..tr.time_s.len())
        .map(|k| {
            let tt = tr.time_s[k];
            let tf = synthetic::ramp(tt, T_60F_K, T_250F_K, 480.0);
            format!(
                "{:.1},{:.4},{:.6}",
                tt,
                f_of_k(tf),
                tr.stored_energy_j[0][k] / 1e3
            )
        })
        .collect();
    write(
        "fits/data/actuator_ramp.csv",
        &[
            "synthetic (examples/make_fit_data.rs): lumpkit's own FEM of meshes/actuator.msh (P1, Crank-Nicolson, 2 s steps), not a lump: model-form error on purpose".into(),
            "model: CRES k = 16 W/(m K), rho = 7800 kg/m3, c = 460 J/(kg K); servo_valve film h = 1500 W/(m2 K) [A]; all other walls adiabatic".into(),
            format!(
                "body: V = {volume:.6e} m3, mass rho V = {mass:.4} kg ({:.3} lb), rho c V = {:.1} J/K",
                mass / 0.453_592_37,
                mass * 460.0
            ),
            "input: fluid 60 -> 250 degF over 480 s; E_abs = heat absorbed through servo_valve = stored energy; no added noise".into(),
        ],
        "t [s],T_fluid [degF],E_abs [kJ]",
        &rows,
    )?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    case_drain()?;
    cooler()?;
    lump_v17()?;
    reservoir()?;
    if !std::env::args().any(|a| a == "--no-fem") {
        actuator_fem()?;
    }
    Ok(())
}
