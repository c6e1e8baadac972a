//! Effective thermal mass and tie conductance of a single lump from a transient (PHYSICS.md 7.2
//! "two different masses", 7.3 ramp fitting; [T] actuator 10 % / 25 %, reservoir 83 %).
//!
//! Model: one lump of capacitance `C` tied by `UA` to a fluid temperature history `T_f(t)`
//! (a CSV column, piecewise linear between rows, or a step or ramp given by flags):
//!
//! ```text
//! C dT/dt = UA (T_f − T),   T(t0) = the fluid's value at t0 before any step there
//!                            (or the first metal temperature when one is given)
//! on a segment where T_f = T_f,k + r (t − t_k), with τ = C/UA, exactly (no time stepping):
//! T(t) = T_f(t) − r τ + (T(t_k) − T_f,k + r τ) e^{−(t − t_k)/τ}
//! ```
//!
//! The observation is one of: heat absorbed (a cumulative energy column, J/kJ/BTU, compared
//! relative to its first row as `C (T − T(t0))`), heat rate (a power column, W or BTU/hr,
//! compared as `UA (T_f − T)`; the unit tells them apart), or the metal temperature (which
//! fixes only `τ = C/UA`; `C` and `UA` need a heat observation). A c_p-off heat (the
//! quasi-steady heat that passes through the body to other walls, from another FEM/CFD run) is
//! subtracted from the heat column first. Rows after `t0 + window_s` are ignored: the fitted
//! mass is an *effective* mass over that window, not the body's (PHYSICS.md 7.2).
//!
//! `ln C` and `ln UA` are fitted by Levenberg–Marquardt ([`crate::optim`]) from the best point
//! of a log grid in `τ` (where `C` is linear), so both stay positive; intervals are
//! `exp(ln θ ± t σ)` from the covariance at the optimum. Reported besides: the effective mass
//! fraction `C/(m c_p)` (with `--mass` and `--cp`), the asymptotic ramp lag `r C/UA`, the
//! equilibrated heat `C ΔT_f`, and the 7.2 error `max|E_fit − E_data| / max|E_data|`.

use super::csv::{read, Request};
use super::stats::{covariance, r_squared, rmse, t95, ResidualCheck};
use super::{Convergence, Estimate, FitError, Quality};
use crate::optim::{levenberg_marquardt, LmOptions};
use crate::units::Dimension;
use serde::Serialize;
use std::path::PathBuf;

/// Metal temperature of a lump with time constant `tau` at `times`, driven by the fluid
/// temperature `tf` (piecewise linear between the same times; two equal times make a step),
/// starting from `t0_k`. Exact.
pub fn metal_temperature(times: &[f64], tf: &[f64], tau: f64, t0_k: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(times.len());
    let mut t = t0_k;
    out.push(t);
    for k in 1..times.len() {
        let dt = times[k] - times[k - 1];
        if dt <= 0.0 {
            // A step of the fluid (two grid points at one time): the metal does not jump.
            out.push(t);
            continue;
        }
        let r = (tf[k] - tf[k - 1]) / dt;
        let e = (-dt / tau).exp();
        t = tf[k] - r * tau + (t - tf[k - 1] + r * tau) * e;
        out.push(t);
    }
    out
}

/// The fluid temperature.
#[derive(Debug, Clone)]
pub enum FluidInput {
    /// A CSV column.
    Column(String),
    /// `from` until `start_s`, linear to `to` over `duration_s` (0: a step), then held.
    Ramp {
        /// Start value (K).
        from_k: f64,
        /// End value (K).
        to_k: f64,
        /// Ramp duration (s); 0 for a step.
        duration_s: f64,
        /// Ramp start (s, in the data's time).
        start_s: f64,
    },
}

/// What the lump is compared with.
#[derive(Debug, Clone)]
pub enum Observation {
    /// A heat column: cumulative (energy unit) or rate (power unit).
    Heat(String),
    /// A metal temperature column.
    MetalTemperature(String),
}

/// The c_p-off heat to subtract.
#[derive(Debug, Clone)]
pub enum CpOff {
    /// A column of the same file (same dimension as the heat column).
    Column(String),
    /// Another CSV: its time column and heat column, interpolated onto the data's times.
    File {
        /// File.
        path: PathBuf,
        /// Time column.
        time: String,
        /// Heat column.
        column: String,
    },
}

/// What `lumpkit fit thermal-mass` fits.
#[derive(Debug, Clone)]
pub struct ThermalMassConfig {
    /// CSV file.
    pub data: PathBuf,
    /// Time column.
    pub time: String,
    /// Observation.
    pub observation: Observation,
    /// Fluid temperature.
    pub fluid: FluidInput,
    /// Body mass (kg), for the fraction.
    pub mass_kg: Option<f64>,
    /// Body specific heat (J/(kg K)), for the fraction.
    pub specific_heat_j_per_kg_k: Option<f64>,
    /// Window (s) from the first row; default the whole record.
    pub window_s: Option<f64>,
    /// c_p-off heat.
    pub cp_off: Option<CpOff>,
    /// Operating state name for the lump fragment.
    pub state: String,
    /// Flowing terminals of that state.
    pub flowing: Vec<String>,
}

/// Kind of observation after reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObservationKind {
    /// Heat absorbed since the first row (J).
    CumulativeHeat,
    /// Heat rate into the body (W).
    HeatRate,
    /// Metal temperature (K).
    MetalTemperature,
}

/// A lump transient in SI, ready to fit.
#[derive(Debug, Clone)]
pub struct LumpSeries {
    /// File (messages).
    pub file: PathBuf,
    /// Times of the rows (s).
    pub time_s: Vec<f64>,
    /// Observation at the rows.
    pub observed: Vec<f64>,
    /// Kind.
    pub kind: ObservationKind,
    /// Integration grid: the rows' times plus ramp corners (s).
    pub grid_s: Vec<f64>,
    /// Fluid temperature on the grid (K).
    pub grid_fluid_k: Vec<f64>,
    /// Grid index of each row.
    pub row_in_grid: Vec<usize>,
    /// Ramp rate for the asymptotic lag (K/s), if the input is a ramp.
    pub ramp_rate_k_per_s: Option<f64>,
    /// Metal temperature at the first row (K): the fluid's before any step, or the first
    /// measured metal temperature.
    pub initial_k: f64,
}

/// The thermal-mass fit.
#[derive(Debug, Clone, Serialize)]
pub struct ThermalMassFit {
    /// Data file.
    pub file: PathBuf,
    /// Operating state.
    pub state: String,
    /// Observation used.
    pub observation: ObservationKind,
    /// C (J/K); null when only τ is identifiable.
    pub capacitance_j_per_k: Option<f64>,
    /// 95 % interval of C.
    pub capacitance_j_per_k_ci95: Option<[f64; 2]>,
    /// UA (W/K).
    pub conductance_w_per_k: Option<f64>,
    /// 95 % interval of UA.
    pub conductance_w_per_k_ci95: Option<[f64; 2]>,
    /// τ = C/UA (s).
    pub time_constant_s: f64,
    /// 95 % interval of τ.
    pub time_constant_s_ci95: [f64; 2],
    /// C / (m c_p).
    pub effective_mass_fraction: Option<f64>,
    /// 95 % interval of the fraction.
    pub effective_mass_fraction_ci95: Option<[f64; 2]>,
    /// m c_p (J/K).
    pub body_capacitance_j_per_k: Option<f64>,
    /// Window used (s).
    pub window_s: f64,
    /// First time in the window (s).
    pub window_start_s: f64,
    /// Fluid rate for the lag (K/s): the ramp's, or the mean over the window.
    pub fluid_rate_k_per_s: f64,
    /// r C/UA (K).
    pub asymptotic_lag_k: f64,
    /// C (T_f,end − T_0) (J).
    pub equilibrated_heat_j: Option<f64>,
    /// max |fit − data| / max |data| over the window (PHYSICS.md 7.2 metric).
    pub lag_error_relative: f64,
    /// R².
    pub r2: f64,
    /// RMSE in the observation's unit.
    pub rmse: f64,
    /// Points, residual check.
    pub quality: Quality,
    /// The c_p-off heat that was subtracted.
    pub cp_off_subtracted: Option<String>,
    /// Optimizer.
    pub convergence: Convergence,
    /// Comment lines of the data file (its "synthetic" label, for example).
    pub data_comments: Vec<String>,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Flowing terminals (lump fragment).
    pub flowing: Vec<String>,
    /// Rows' times (plots).
    #[serde(skip)]
    pub plot_time_s: Vec<f64>,
    /// Observed (plots).
    #[serde(skip)]
    pub plot_observed: Vec<f64>,
    /// Fitted (plots).
    #[serde(skip)]
    pub plot_fitted: Vec<f64>,
}

fn ramp_value(f: &FluidInput, t: f64) -> f64 {
    match *f {
        FluidInput::Column(_) => f64::NAN,
        FluidInput::Ramp {
            from_k,
            to_k,
            duration_s,
            start_s,
        } => {
            if t < start_s {
                from_k
            } else if duration_s <= 0.0 || t >= start_s + duration_s {
                to_k
            } else {
                from_k + (to_k - from_k) * (t - start_s) / duration_s
            }
        }
    }
}

/// Interpolate `(xs, ys)` at `x` (xs increasing); `None` outside.
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> Option<f64> {
    let tol = 1e-9 * (1.0 + x.abs());
    if xs.is_empty() || x < xs[0] - tol || x > xs[xs.len() - 1] + tol {
        return None;
    }
    let j = xs.partition_point(|v| *v < x);
    if j == 0 {
        return Some(ys[0]);
    }
    if j >= xs.len() {
        return Some(ys[xs.len() - 1]);
    }
    let f = (x - xs[j - 1]) / (xs[j] - xs[j - 1]);
    Some(ys[j - 1] + f * (ys[j] - ys[j - 1]))
}

/// Read the CSV and fit.
pub fn fit_file(cfg: &ThermalMassConfig) -> Result<ThermalMassFit, FitError> {
    let mut req = vec![Request::time(&cfg.time)];
    let obs_name = match &cfg.observation {
        Observation::Heat(h) => {
            req.push(Request::new(
                h,
                "heat (rate or cumulative)",
                &[Dimension::POWER, Dimension::ENERGY],
            ));
            h.clone()
        }
        Observation::MetalTemperature(m) => {
            req.push(Request::new(m, "metal temperature", &[Dimension::TEMPERATURE]));
            m.clone()
        }
    };
    if let FluidInput::Column(c) = &cfg.fluid {
        req.push(Request::new(c, "fluid temperature", &[Dimension::TEMPERATURE]));
    }
    // The c_p-off column must have the heat column's dimension: read the heat column's unit
    // first via a permissive request, then check.
    if let Some(CpOff::Column(c)) = &cfg.cp_off {
        req.push(Request::new(
            c,
            "c_p-off heat",
            &[Dimension::POWER, Dimension::ENERGY],
        ));
    }
    let table = read(&cfg.data, &req)?;
    let get = |n: &str| table.column(n).map(|c| c.values.clone()).unwrap_or_default();
    let time = get(&cfg.time);
    let mut observed = get(&obs_name);
    let obs_col = table.column(&obs_name).cloned();
    let kind = match (&cfg.observation, obs_col.as_ref().map(|c| c.unit.dimension)) {
        (Observation::MetalTemperature(_), _) => ObservationKind::MetalTemperature,
        (Observation::Heat(_), Some(d)) if d == Dimension::POWER => ObservationKind::HeatRate,
        _ => ObservationKind::CumulativeHeat,
    };
    let mut warnings = Vec::new();
    let mut cp_off_subtracted = None;
    if let Some(cp) = &cfg.cp_off {
        if kind == ObservationKind::MetalTemperature {
            return Err(FitError::Config {
                what: "--cp-off-heat/--cp-off-file".into(),
                why: "a c_p-off heat is subtracted from a heat column; the observation here is a metal temperature".into(),
            });
        }
        let heat_dim = obs_col
            .as_ref()
            .map(|c| c.unit.dimension)
            .unwrap_or(Dimension::ENERGY);
        let (values, label) = match cp {
            CpOff::Column(c) => {
                let col = table.column(c).cloned();
                if let Some(col) = &col {
                    if col.unit.dimension != heat_dim {
                        return Err(FitError::Config {
                            what: format!("--cp-off-heat {c}"),
                            why: format!(
                                "its unit '{}' is a {}, the heat column's '{}' is a {}: both must be rates or both energies",
                                col.unit_text,
                                super::csv::dimension_name(col.unit.dimension),
                                obs_col.as_ref().map(|c| c.unit_text.clone()).unwrap_or_default(),
                                super::csv::dimension_name(heat_dim)
                            ),
                        });
                    }
                }
                (get(c), format!("column '{c}'"))
            }
            CpOff::File {
                path,
                time: tn,
                column,
            } => {
                let other = read(
                    path,
                    &[
                        Request::time(tn),
                        Request::new(column, "c_p-off heat", &[heat_dim]),
                    ],
                )?;
                let ot = other.column(tn).map(|c| c.values.clone()).unwrap_or_default();
                let ov = other.column(column).map(|c| c.values.clone()).unwrap_or_default();
                let mut v = Vec::with_capacity(time.len());
                for (i, t) in time.iter().enumerate() {
                    let Some(x) = interpolate(&ot, &ov, *t) else {
                        return Err(FitError::BadValue {
                            file: table.file.clone(),
                            line: table.lines[i],
                            column: table.column(&cfg.time).map(|c| c.index).unwrap_or(0),
                            name: cfg.time.clone(),
                            why: format!(
                                "time {t} s is outside the c_p-off file {} ({} to {} s)",
                                path.display(),
                                ot.first().copied().unwrap_or(f64::NAN),
                                ot.last().copied().unwrap_or(f64::NAN)
                            ),
                        });
                    };
                    v.push(x);
                }
                (
                    v,
                    format!("column '{column}' of {} (interpolated)", path.display()),
                )
            }
        };
        for (o, c) in observed.iter_mut().zip(&values) {
            *o -= c;
        }
        cp_off_subtracted = Some(label);
    }
    if let Some(c) = table.column(&obs_name) {
        if kind == ObservationKind::MetalTemperature {
            warnings.extend(super::check_absolute_temperature(&table, c)?);
        }
    }
    let fluid_at_rows = match &cfg.fluid {
        FluidInput::Column(c) => {
            if let Some(col) = table.column(c) {
                warnings.extend(super::check_absolute_temperature(&table, col)?);
            }
            get(c)
        }
        f => time.iter().map(|t| ramp_value(f, *t)).collect(),
    };
    // Window.
    let t0 = time[0];
    let window = cfg.window_s.unwrap_or(time[time.len() - 1] - t0);
    if !(window > 0.0) {
        return Err(FitError::Config {
            what: "--window-s".into(),
            why: format!("must be > 0, got {window}"),
        });
    }
    let keep = time
        .iter()
        .take_while(|t| **t - t0 <= window * (1.0 + 1e-12))
        .count();
    if cfg.window_s.is_some() && time[time.len() - 1] - t0 < window * (1.0 - 1e-9) {
        warnings.push(format!(
            "the record ({} s) is shorter than the window {window} s",
            time[time.len() - 1] - t0
        ));
    }
    let time = &time[..keep];
    let observed = &observed[..keep];
    // Integration grid: the rows plus the ramp's corners inside the window; a step is two grid
    // points at its time (before, after), and a row at that time sees the value after.
    let (grid, grid_fluid, row_in_grid, ramp_rate, initial) = match &cfg.fluid {
        FluidInput::Column(_) => (
            time.to_vec(),
            fluid_at_rows[..keep].to_vec(),
            (0..keep).collect::<Vec<_>>(),
            None,
            fluid_at_rows[0],
        ),
        f @ FluidInput::Ramp {
            from_k,
            to_k,
            duration_s,
            start_s,
        } => {
            // (time, 0 = before a step / 1 = at or after, value)
            let mut g: Vec<(f64, u8, f64)> = time.iter().map(|t| (*t, 1, ramp_value(f, *t))).collect();
            let (t_first, t_last) = (time[0], time[keep - 1]);
            if *duration_s > 0.0 {
                for c in [*start_s, start_s + duration_s] {
                    if c > t_first && c < t_last {
                        g.push((c, 1, ramp_value(f, c)));
                    }
                }
            } else if *start_s >= t_first && *start_s <= t_last {
                if *start_s > t_first {
                    g.push((*start_s, 0, *from_k));
                }
                g.push((*start_s, 1, *to_k));
            }
            g.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            g.dedup_by(|a, b| a.0 == b.0 && a.1 == b.1);
            let idx: Vec<usize> = time
                .iter()
                .map(|t| g.partition_point(|x| x.0 <= *t).saturating_sub(1))
                .collect();
            let rate = if *duration_s > 0.0 {
                Some((to_k - from_k) / duration_s)
            } else {
                None
            };
            let initial = if *start_s >= t_first {
                *from_k
            } else {
                ramp_value(f, t_first)
            };
            (
                g.iter().map(|x| x.0).collect::<Vec<_>>(),
                g.iter().map(|x| x.2).collect::<Vec<_>>(),
                idx,
                rate,
                initial,
            )
        }
    };
    let series = LumpSeries {
        file: cfg.data.clone(),
        time_s: time.to_vec(),
        observed: observed.to_vec(),
        kind,
        grid_s: grid,
        grid_fluid_k: grid_fluid,
        row_in_grid,
        ramp_rate_k_per_s: ramp_rate,
        initial_k: if kind == ObservationKind::MetalTemperature {
            observed[0]
        } else {
            initial
        },
    };
    let body = match (cfg.mass_kg, cfg.specific_heat_j_per_kg_k) {
        (Some(m), Some(c)) => {
            if !(m > 0.0 && c > 0.0) {
                return Err(FitError::Config {
                    what: "--mass/--cp".into(),
                    why: format!("must be > 0, got {m} kg and {c} J/(kg K)"),
                });
            }
            Some(m * c)
        }
        (None, None) => None,
        _ => {
            return Err(FitError::Config {
                what: "--mass/--cp".into(),
                why: "the effective mass fraction needs both --mass and --cp".into(),
            })
        }
    };
    let mut fit = fit_series(&series, body)?;
    fit.window_s = window;
    fit.state = cfg.state.clone();
    fit.flowing = cfg.flowing.clone();
    fit.cp_off_subtracted = cp_off_subtracted;
    warnings.append(&mut fit.warnings);
    fit.warnings = warnings;
    fit.data_comments = table.comments.clone();
    Ok(fit)
}

/// Model prediction at the rows for (C, UA) (or τ alone for a metal temperature).
fn predict(s: &LumpSeries, c: f64, ua: f64, tau: f64) -> Vec<f64> {
    let t_start = s.initial_k;
    let tm = metal_temperature(&s.grid_s, &s.grid_fluid_k, tau, t_start);
    s.row_in_grid
        .iter()
        .map(|&g| match s.kind {
            ObservationKind::CumulativeHeat => c * (tm[g] - t_start),
            ObservationKind::HeatRate => ua * (s.grid_fluid_k[g] - tm[g]),
            ObservationKind::MetalTemperature => tm[g],
        })
        .collect()
}

/// Fit a series; `body_j_per_k` = m c_p for the fraction.
pub fn fit_series(s: &LumpSeries, body_j_per_k: Option<f64>) -> Result<ThermalMassFit, FitError> {
    let m = s.time_s.len();
    let temperature_only = s.kind == ObservationKind::MetalTemperature;
    let np = if temperature_only { 1 } else { 2 };
    if m < np + 1 {
        return Err(FitError::TooFewPoints {
            file: s.file.clone(),
            points: m,
            parameters: np,
            needed: np + 1,
        });
    }
    // Observation relative to the first row for cumulative heat.
    let y: Vec<f64> = match s.kind {
        ObservationKind::CumulativeHeat => s.observed.iter().map(|v| v - s.observed[0]).collect(),
        _ => s.observed.clone(),
    };
    let span = s.time_s[m - 1] - s.time_s[0];
    let fluid_swing = s.grid_fluid_k.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - s.grid_fluid_k.iter().cloned().fold(f64::INFINITY, f64::min);
    let fluid_swing = fluid_swing.max((s.grid_fluid_k[0] - s.initial_k).abs());
    if !(fluid_swing > 0.0) {
        return Err(FitError::Degenerate {
            file: s.file.clone(),
            why: "the fluid temperature does not change in the window, so nothing drives the lump".into(),
        });
    }
    let dt_min = s
        .time_s
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    // Grid in τ: C is linear for fixed τ (heat observations).
    let (lo, hi) = ((0.1 * dt_min).max(1e-6 * span).ln(), (100.0 * span).ln());
    let mut best = (f64::INFINITY, 1.0, 1.0);
    for j in 0..=60 {
        let tau = (lo + (hi - lo) * j as f64 / 60.0).exp();
        let basis = predict(s, 1.0, 1.0 / tau, tau);
        let (c, ssr) = if temperature_only {
            (
                1.0,
                basis.iter().zip(&y).map(|(b, v)| (b - v).powi(2)).sum::<f64>(),
            )
        } else {
            let bb: f64 = basis.iter().map(|b| b * b).sum();
            let by: f64 = basis.iter().zip(&y).map(|(b, v)| b * v).sum();
            let c = if bb > 0.0 { by / bb } else { 0.0 };
            (
                c,
                y.iter()
                    .zip(&basis)
                    .map(|(v, b)| (v - c * b).powi(2))
                    .sum::<f64>(),
            )
        };
        if ssr < best.0 && (temperature_only || c > 0.0) {
            best = (ssr, tau, c);
        }
    }
    let (_, tau0, c0) = best;
    if !temperature_only && !(c0 > 0.0) {
        return Err(FitError::Degenerate {
            file: s.file.clone(),
            why: "no positive capacitance fits the heat data (is the heat's sign 'into the body'?)".into(),
        });
    }
    let x0 = if temperature_only {
        vec![tau0.ln()]
    } else {
        vec![c0.ln(), (c0 / tau0).ln()]
    };
    let model = |p: &[f64]| -> Option<Vec<f64>> {
        let (c, ua, tau) = if temperature_only {
            (1.0, 1.0, p[0].exp())
        } else {
            let (c, ua) = (p[0].exp(), p[1].exp());
            (c, ua, c / ua)
        };
        if !(tau.is_finite() && tau > 0.0 && c.is_finite() && ua.is_finite()) {
            return None;
        }
        let v = predict(s, c, ua, tau);
        v.iter().all(|x| x.is_finite()).then_some(v)
    };
    let opts = LmOptions::default();
    let lm = levenberg_marquardt(
        |p: &[f64], out: &mut [f64]| {
            let v = model(p).ok_or(())?;
            for i in 0..m {
                out[i] = v[i] - y[i];
            }
            Ok::<(), ()>(())
        },
        &x0,
        m,
        &opts,
    )
    .map_err(|_| FitError::Degenerate {
        file: s.file.clone(),
        why: "the lump model cannot be evaluated at the starting point".into(),
    })?;
    let fitted = model(&lm.x).unwrap_or_else(|| vec![f64::NAN; m]);
    let residuals: Vec<f64> = (0..m).map(|i| y[i] - fitted[i]).collect();
    let cov = covariance(&lm.jacobian, &lm.residuals);
    let mut warnings = Vec::new();
    let t = t95(m - np);
    let sd = |j: usize| cov.as_ref().map(|c| c[(j, j)].sqrt()).unwrap_or(f64::NAN);
    if cov.is_none() {
        warnings.push("the covariance is singular: the data do not determine the parameters".into());
    }
    let (c_est, ua_est, tau_est) = if temperature_only {
        (None, None, Estimate::log(lm.x[0], sd(0), t))
    } else {
        let c = Estimate::log(lm.x[0], sd(0), t);
        let ua = Estimate::log(lm.x[1], sd(1), t);
        // τ = C/UA: var(ln τ) = var(ln C) + var(ln UA) − 2 cov.
        let v = cov
            .as_ref()
            .map(|c| c[(0, 0)] + c[(1, 1)] - 2.0 * c[(0, 1)])
            .unwrap_or(f64::NAN);
        (
            Some(c),
            Some(ua),
            Estimate::log(lm.x[0] - lm.x[1], v.max(0.0).sqrt(), t),
        )
    };
    if temperature_only {
        warnings.push(
            "a metal temperature alone fixes only the time constant C/UA; give a heat column for C and UA"
                .into(),
        );
    }
    if tau_est.value > 10.0 * span {
        warnings.push(format!(
            "the time constant {:.0} s is far beyond the window {span:.0} s: C and UA are poorly separated",
            tau_est.value
        ));
    }
    let rate = s.ramp_rate_k_per_s.unwrap_or_else(|| {
        let g = &s.grid_fluid_k;
        (g[g.len() - 1] - g[0]) / span.max(1e-300)
    });
    let ymax = y.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let emax = residuals.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let check = ResidualCheck::of(&residuals);
    if let Some(w) = check.warning() {
        warnings.push(w);
    }
    let unit = match s.kind {
        ObservationKind::CumulativeHeat => "J",
        ObservationKind::HeatRate => "W",
        ObservationKind::MetalTemperature => "K",
    };
    let frac = |e: &Estimate| body_j_per_k.map(|b| (e.value / b, [e.ci95[0] / b, e.ci95[1] / b]));
    let t_start = s.initial_k;
    let fluid_end = s.grid_fluid_k[s.grid_fluid_k.len() - 1];
    if !lm.converged {
        warnings.push(format!("the fit did not converge: {}", lm.reason));
    }
    Ok(ThermalMassFit {
        file: s.file.clone(),
        state: String::new(),
        observation: s.kind,
        capacitance_j_per_k: c_est.map(|e| e.value),
        capacitance_j_per_k_ci95: c_est.map(|e| e.ci95),
        conductance_w_per_k: ua_est.map(|e| e.value),
        conductance_w_per_k_ci95: ua_est.map(|e| e.ci95),
        time_constant_s: tau_est.value,
        time_constant_s_ci95: tau_est.ci95,
        effective_mass_fraction: c_est.as_ref().and_then(frac).map(|f| f.0),
        effective_mass_fraction_ci95: c_est.as_ref().and_then(frac).map(|f| f.1),
        body_capacitance_j_per_k: body_j_per_k,
        window_s: span,
        window_start_s: s.time_s[0],
        fluid_rate_k_per_s: rate,
        asymptotic_lag_k: rate * tau_est.value,
        equilibrated_heat_j: c_est.map(|c| c.value * (fluid_end - t_start)),
        lag_error_relative: if ymax > 0.0 { emax / ymax } else { f64::NAN },
        r2: r_squared(&y, &fitted),
        rmse: rmse(&residuals),
        quality: Quality {
            points: m,
            parameters: np,
            r2: r_squared(&y, &fitted),
            rmse: rmse(&residuals),
            residual_unit: unit.into(),
            residual_check: check,
        },
        cp_off_subtracted: None,
        convergence: Convergence {
            converged: lm.converged,
            method: "Levenberg-Marquardt on (ln C, ln UA) from a log grid in tau".into(),
            reason: lm.reason.into(),
            iterations: lm.iterations,
            evaluations: lm.evaluations + 61,
        },
        warnings,
        data_comments: Vec::new(),
        flowing: Vec::new(),
        plot_time_s: s.time_s.clone(),
        plot_observed: y,
        plot_fitted: fitted,
    })
}

/// Build a [`LumpSeries`] from arrays (time, fluid temperature at the rows, observation).
pub fn series_from_arrays(
    time_s: &[f64],
    fluid_k: &[f64],
    observed: &[f64],
    kind: ObservationKind,
) -> LumpSeries {
    LumpSeries {
        file: PathBuf::from("<arrays>"),
        time_s: time_s.to_vec(),
        observed: observed.to_vec(),
        kind,
        grid_s: time_s.to_vec(),
        grid_fluid_k: fluid_k.to_vec(),
        row_in_grid: (0..time_s.len()).collect(),
        ramp_rate_k_per_s: None,
        initial_k: if kind == ObservationKind::MetalTemperature {
            observed[0]
        } else {
            fluid_k[0]
        },
    }
}
