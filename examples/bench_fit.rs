//! Benchmark of `lumpkit fit`: prints its figures, asserts nothing (STYLE.md).
//!
//! 1. Parse and fit a 100,000-row case-drain CSV (degF, gpm, from the PHYSICS.md V15 truth):
//!    the target is under 1 s for both together.
//! 2. The optimizers measured against each other on the shipped cases: lumpkit's own methods
//!    (the case-drain profile search, Levenberg–Marquardt on faer) against argmin's Brent
//!    (1-D, on the same profile) and Nelder–Mead (derivative-free, on the full objective).
//!    argmin has no Levenberg–Marquardt and no bounds, which is why lumpkit keeps its own.
//!
//! Run: `cargo run --release --example bench_fit`

use argmin::core::{CostFunction, Error, Executor, State};
use argmin::solver::brent::BrentOpt;
use argmin::solver::neldermead::NelderMead;
use lumpkit::fit::case_drain::{self, fit_profile, profile_at};
use lumpkit::fit::synthetic::{self, Rng, GPM, T_60F_K};
use lumpkit::fit::thermal_mass::{fit_series, metal_temperature, series_from_arrays, ObservationKind};
use lumpkit::optim::{levenberg_marquardt, LmOptions};
use std::fmt::Write as _;
use std::time::Instant;

struct Profile<'a> {
    x: &'a [f64],
    y: &'a [f64],
    z: &'a [f64],
}
impl CostFunction for Profile<'_> {
    type Param = f64;
    type Output = f64;
    fn cost(&self, k: &f64) -> Result<f64, Error> {
        Ok(profile_at(self.x, self.y, Some(self.z), *k).2)
    }
}

struct Full<'a> {
    x: &'a [f64],
    y: &'a [f64],
    z: &'a [f64],
}
impl CostFunction for Full<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, Error> {
        // k = s² keeps the bound k ≥ 0 for an unconstrained method.
        let k = p[2] * p[2];
        Ok((0..self.x.len())
            .map(|i| (self.y[i] - p[0] - p[1] * self.x[i] - (k * self.z[i]).ln_1p()).powi(2))
            .sum())
    }
}

struct Lump<'a> {
    t: &'a [f64],
    tf: &'a [f64],
    e: &'a [f64],
}
impl CostFunction for Lump<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, Error> {
        let (c, ua) = (p[0].exp(), p[1].exp());
        let tm = metal_temperature(self.t, self.tf, c / ua, self.tf[0]);
        Ok((0..self.t.len())
            .map(|i| (c * (tm[i] - self.tf[0]) - self.e[i]).powi(2))
            .sum())
    }
}

fn ms(t: Instant) -> f64 {
    1e3 * t.elapsed().as_secs_f64()
}

fn case_drain_comparison(label: &str, d: &synthetic::CaseDrainData) -> Result<(), Error> {
    let t_ref = T_60F_K;
    let x: Vec<f64> = d.temperature_k.iter().map(|t| (t / t_ref).ln()).collect();
    let y: Vec<f64> = d.flow_m3_per_s.iter().map(|q| q.ln()).collect();
    let qm = d.discharge_flow_m3_per_s.iter().cloned().fold(0.0, f64::max);
    let z: Vec<f64> = d.discharge_flow_m3_per_s.iter().map(|q| q / qm).collect();
    println!(
        "\ncase drain, {label} ({} rows; truth n = 4.4, k_Q = 0.3):",
        x.len()
    );
    println!(
        "  {:<44} {:>9} {:>9} {:>14} {:>7} {:>9}",
        "method", "n", "k_Q", "SSR", "evals*", "ms"
    );
    let t = Instant::now();
    let p = fit_profile(&x, &y, Some(&z));
    println!(
        "  {:<44} {:>9.5} {:>9.5} {:>14.8e} {:>7} {:>9.3}",
        "lumpkit profile: closed form + golden section",
        p.exponent,
        p.discharge_coefficient,
        p.ssr,
        p.convergence.evaluations,
        ms(t)
    );
    let t = Instant::now();
    let r = Executor::new(Profile { x: &x, y: &y, z: &z }, BrentOpt::new(0.0, 1000.0))
        .configure(|s| s.max_iters(500))
        .run()?;
    let k = r.state().get_best_param().copied().unwrap_or(f64::NAN);
    let (_, n, ssr) = profile_at(&x, &y, Some(&z), k);
    println!(
        "  {:<44} {:>9.5} {:>9.5} {:>14.8e} {:>7} {:>9.3}",
        "argmin BrentOpt on the same profile, [0, 1000]",
        n,
        k,
        ssr,
        r.state().get_iter(),
        ms(t)
    );
    let t = Instant::now();
    let mut evals = 0usize;
    let lm = levenberg_marquardt(
        |p: &[f64], out: &mut [f64]| {
            evals += 1;
            let k = p[2] * p[2];
            for i in 0..x.len() {
                out[i] = y[i] - p[0] - p[1] * x[i] - (k * z[i]).ln_1p();
            }
            Ok::<(), ()>(())
        },
        &[y.iter().sum::<f64>() / y.len() as f64, 1.0, 0.5],
        x.len(),
        &LmOptions::default(),
    )
    .map_err(|_| Error::msg("LM failed"))?;
    println!(
        "  {:<44} {:>9.5} {:>9.5} {:>14.8e} {:>7} {:>9.3}",
        "lumpkit LM (faer), k = s^2, all 3 parameters",
        lm.x[1],
        lm.x[2] * lm.x[2],
        2.0 * lm.cost,
        lm.evaluations,
        ms(t)
    );
    let t = Instant::now();
    let y0 = y.iter().sum::<f64>() / y.len() as f64;
    let simplex = vec![
        vec![y0, 1.0, 0.5],
        vec![y0 + 0.5, 1.0, 0.5],
        vec![y0, 3.0, 0.5],
        vec![y0, 1.0, 1.0],
    ];
    let r = Executor::new(
        Full { x: &x, y: &y, z: &z },
        NelderMead::new(simplex).with_sd_tolerance(1e-14)?,
    )
    .configure(|s| s.max_iters(5000))
    .run()?;
    let bp = r.state().get_best_param().cloned().unwrap_or_default();
    println!(
        "  {:<44} {:>9.5} {:>9.5} {:>14.8e} {:>7} {:>9.3}",
        "argmin Nelder-Mead, k = s^2, all 3 parameters",
        bp.get(1).copied().unwrap_or(f64::NAN),
        bp.get(2).map(|s| s * s).unwrap_or(f64::NAN),
        r.state().get_best_cost(),
        r.state().get_iter(),
        ms(t)
    );
    Ok(())
}

fn lump_comparison() -> Result<(), Error> {
    let d = synthetic::lump_ramp_v17(&mut Rng::new(17), 4.0, 480.0, 0.002);
    println!(
        "\nthermal mass, V17 ({} rows; truth C = 1972 J/K, UA = 20 W/K):",
        d.time_s.len()
    );
    println!(
        "  {:<44} {:>9} {:>9} {:>14} {:>7} {:>9}",
        "method", "C", "UA", "SSR", "evals*", "ms"
    );
    let t = Instant::now();
    let s = series_from_arrays(&d.time_s, &d.fluid_k, &d.heat_j, ObservationKind::CumulativeHeat);
    let f = fit_series(&s, None).map_err(|e| Error::msg(e.to_string()))?;
    let ssr = f.rmse * f.rmse * f.quality.points as f64;
    println!(
        "  {:<44} {:>9.2} {:>9.4} {:>14.8e} {:>7} {:>9.3}",
        "lumpkit tau grid + LM on (ln C, ln UA)",
        f.capacitance_j_per_k.unwrap_or(f64::NAN),
        f.conductance_w_per_k.unwrap_or(f64::NAN),
        ssr,
        f.convergence.evaluations,
        ms(t)
    );
    let t = Instant::now();
    let c0 = 1000f64.ln();
    let u0 = 10f64.ln();
    let simplex = vec![vec![c0, u0], vec![c0 + 0.5, u0], vec![c0, u0 + 0.5]];
    let r = Executor::new(
        Lump {
            t: &d.time_s,
            tf: &d.fluid_k,
            e: &d.heat_j,
        },
        NelderMead::new(simplex).with_sd_tolerance(1e-6)?,
    )
    .configure(|s| s.max_iters(5000))
    .run()?;
    let bp = r.state().get_best_param().cloned().unwrap_or_default();
    println!(
        "  {:<44} {:>9.2} {:>9.4} {:>14.8e} {:>7} {:>9.3}",
        "argmin Nelder-Mead on (ln C, ln UA), from 1 kJ/K, 10 W/K",
        bp[0].exp(),
        bp[1].exp(),
        r.state().get_best_cost(),
        r.state().get_iter(),
        ms(t)
    );
    Ok(())
}

fn big_csv() -> Result<(), Box<dyn std::error::Error>> {
    let n = 100_000;
    let d = synthetic::case_drain_v15(&mut Rng::new(100), n);
    let mut s = String::with_capacity(n * 48);
    s += "# synthetic: PHYSICS.md V15 truth, 100,000 rows (examples/bench_fit.rs)\n";
    s += "t [s],T_in [degF],Q_cd [gpm],Q_d [gpm]\n";
    for i in 0..n {
        let _ = writeln!(
            s,
            "{:.1},{:.4},{:.6},{:.4}",
            d.time_s[i],
            (d.temperature_k[i] - 273.15) * 1.8 + 32.0,
            d.flow_m3_per_s[i] / GPM,
            d.discharge_flow_m3_per_s[i] / GPM
        );
    }
    let dir = std::env::temp_dir().join(format!("lumpkit-bench-fit-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("case_drain_100k.csv");
    std::fs::write(&path, &s)?;
    let mut cfg = case_drain::CaseDrainConfig::new(path.clone(), "T_in", "Q_cd");
    cfg.discharge_flow = Some("Q_d".into());
    cfg.time = Some("t".into());
    // Best of 3 (first run warms the file cache).
    let mut best = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut fit = None;
    for _ in 0..3 {
        let t0 = Instant::now();
        let table = lumpkit::fit::csv::read(
            &path,
            &[
                lumpkit::fit::csv::Request::time("t"),
                lumpkit::fit::csv::Request::new("T_in", "T", &[lumpkit::units::Dimension::TEMPERATURE]),
                lumpkit::fit::csv::Request::new("Q_cd", "Q", &[lumpkit::units::Dimension::VOLUME_FLOW]),
                lumpkit::fit::csv::Request::new("Q_d", "Q_d", &[lumpkit::units::Dimension::VOLUME_FLOW]),
            ],
        )?;
        let parse = t0.elapsed().as_secs_f64();
        assert_eq!(table.rows(), n);
        let t1 = Instant::now();
        let f = case_drain::fit_file(&cfg)?;
        let total = t1.elapsed().as_secs_f64();
        if total < best.2 {
            best = (parse, total - parse, total);
        }
        fit = Some(f);
    }
    let f = fit.ok_or("no fit")?;
    println!(
        "100,000-row case-drain CSV ({:.1} MB): parse {:.1} ms, fit {:.1} ms, parse + fit {:.1} ms (target < 1000 ms)",
        s.len() as f64 / 1e6,
        1e3 * best.0,
        1e3 * best.1,
        1e3 * best.2
    );
    println!(
        "  n = {:.4} 95 % [{:.4}, {:.4}], k_Q = {:.4}, {} profile evaluations",
        f.case_drain_exponent,
        f.case_drain_exponent_ci95[0],
        f.case_drain_exponent_ci95[1],
        f.discharge_flow_coefficient,
        f.convergence.evaluations
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    big_csv()?;
    println!(
        "\n* lumpkit columns count objective (residual-vector) evaluations; argmin's count its iterations."
    );
    case_drain_comparison(
        "V15 draw, seed 1",
        &synthetic::case_drain_v15(&mut Rng::new(1), 200),
    )?;
    case_drain_comparison(
        "100,000 rows",
        &synthetic::case_drain_v15(&mut Rng::new(100), 100_000),
    )?;
    lump_comparison()?;
    Ok(())
}
