//! Case-drain regression of a pump (PHYSICS.md 7.4, [T] TPA): the case-drain flow against the
//! absolute fluid temperature and the main discharge flow, and the share of the pump's loss heat
//! that leaves by the case drain.
//!
//! Model, with `T` absolute (K; degR, degC and degF headers are converted; a K or degR column
//! that holds °C- or °F-like values is refused):
//!
//! ```text
//! Q_cd = Q_ref · (T / T_ref)^n · g(Q_d),   g(Q_d) = 1 + k_Q · Q_d / Q_d,max,   k_Q ≥ 0
//! ln Q_cd = ln Q_ref + n ln(T/T_ref) + ln(1 + k_Q Q_d/Q_d,max)         (fitted in logs)
//! ```
//!
//! `g` is the form of PHYSICS.md 6.4 item 5 (the TVC model, which the simulator evaluates):
//! linear in the discharge flow, equal to 1 at zero discharge, so `Q_ref` is the flow at
//! `T_ref` and zero discharge. Without a discharge column `g = 1`. `Q_d,max` is
//! `--max-discharge-flow` or, by default, the largest discharge flow in the data.
//! `T_ref` is `--reference-temperature` or, by default, the geometric mean of the data's
//! temperatures (which makes `ln Q_ref` and `n` nearly uncorrelated; the law is the same for
//! any `T_ref`).
//!
//! Fit: for fixed `k_Q` the model is linear in `(ln Q_ref, n)` (closed-form least squares);
//! `k_Q` is found by a bounded 1-D search on that profile (a log grid on [0, 1000], then golden
//! section), so the bound `k_Q ≥ 0` holds exactly and an optimum on it is reported as such.
//! The intervals come from the full 3-parameter covariance `s² (JᵀJ)⁻¹` at the optimum (with
//! `k_Q` fixed when it sits on its bound), Student-t with `m − p` degrees of freedom; the
//! coverage of the exponent's interval is tested over 200 noisy draws (`tests/fit_case_drain.rs`).
//!
//! Loss-heat share (with `--case-temperature`, `--inlet-temperature` and a fluid):
//!
//! ```text
//! share = Σ ρ c_p Q_cd (T_case − T_in) / Σ P_loss
//! P_loss = P_sh − Q_d (p_d − p_in)     shaft power and discharge pressure given
//!        = (1 − η) P_sh                shaft power and --efficiency η
//!        = Q_d (p_d − p_in) (1/η − 1)  discharge pressure and --efficiency η
//! ```
//!
//! `P_loss` is all the power the pump turns into heat: shaft power minus the hydraulic power
//! delivered at the discharge port (the case-drain flow's own throttling from `p_d` to the case
//! is part of it, counted once, PHYSICS.md 6.4 energy note). `ρ` and `c_p` are evaluated at
//! the mean of inlet and case temperature; `p_in` is `--inlet-pressure` (absolute) or one
//! standard atmosphere.

use super::csv::{read, Request, Table};
use super::fluids::Fluid;
use super::stats::{covariance, r_squared, rmse, t95, ResidualCheck};
use super::{check_absolute_temperature, Convergence, Estimate, FitError, Quality};
use crate::units::{Dimension, STANDARD_ATMOSPHERE_PA};
use serde::Serialize;
use std::path::PathBuf;

/// Loss-heat share inputs.
#[derive(Debug, Clone)]
pub struct LossConfig {
    /// Case (drain) temperature column.
    pub case_temperature: String,
    /// Pump inlet temperature column.
    pub inlet_temperature: String,
    /// Shaft power column.
    pub shaft_power: Option<String>,
    /// Discharge pressure column.
    pub discharge_pressure: Option<String>,
    /// Inlet pressure, absolute (Pa); default one standard atmosphere.
    pub inlet_pressure_pa: Option<f64>,
    /// Overall efficiency (0..1), when shaft power or discharge pressure is missing.
    pub efficiency: Option<f64>,
    /// Fluid properties.
    pub fluid: Fluid,
}

/// What `lumpkit fit case-drain` fits.
#[derive(Debug, Clone)]
pub struct CaseDrainConfig {
    /// CSV file.
    pub data: PathBuf,
    /// Temperature column (absolute once converted).
    pub temperature: String,
    /// Case-drain flow column.
    pub flow: String,
    /// Main discharge flow column.
    pub discharge_flow: Option<String>,
    /// Time column (checked increasing; plots against time).
    pub time: Option<String>,
    /// T_ref (K); default the geometric mean of the data.
    pub reference_temperature_k: Option<f64>,
    /// Q_d,max (m³/s); default the largest discharge flow in the data.
    pub max_discharge_flow_m3_per_s: Option<f64>,
    /// Loss-heat share.
    pub loss: Option<LossConfig>,
}

impl CaseDrainConfig {
    /// The minimal configuration.
    pub fn new(data: PathBuf, temperature: &str, flow: &str) -> Self {
        Self {
            data,
            temperature: temperature.into(),
            flow: flow.into(),
            discharge_flow: None,
            time: None,
            reference_temperature_k: None,
            max_discharge_flow_m3_per_s: None,
            loss: None,
        }
    }
}

/// Data of the regression in SI.
#[derive(Debug, Clone, Default)]
pub struct CaseDrainData {
    /// File (for messages).
    pub file: PathBuf,
    /// Absolute temperature (K).
    pub temperature_k: Vec<f64>,
    /// Case-drain flow (m³/s), > 0.
    pub flow_m3_per_s: Vec<f64>,
    /// Discharge flow (m³/s), ≥ 0.
    pub discharge_flow_m3_per_s: Option<Vec<f64>>,
    /// Time or row index for plots.
    pub x: Vec<f64>,
    /// Label of `x`.
    pub x_label: String,
}

/// Result of the profile search.
#[derive(Debug, Clone)]
pub struct ProfileFit {
    /// ln Q_ref.
    pub ln_reference_flow: f64,
    /// n.
    pub exponent: f64,
    /// k_Q.
    pub discharge_coefficient: f64,
    /// Sum of squared log residuals.
    pub ssr: f64,
    /// k_Q on its bound 0.
    pub at_bound: bool,
    /// How it ended.
    pub convergence: Convergence,
}

/// Upper end of the k_Q search.
pub const MAX_DISCHARGE_COEFFICIENT: f64 = 1000.0;

/// The profile at fixed `k`: least squares of `y − ln(1 + k z)` on `[1, x]`, closed form;
/// returns (ln Q_ref, n, sum of squared residuals).
pub fn profile_at(x: &[f64], y: &[f64], z: Option<&[f64]>, k: f64) -> (f64, f64, f64) {
    let m = x.len() as f64;
    let w: Vec<f64> = match z {
        Some(z) => y.iter().zip(z).map(|(y, z)| y - (k * z).ln_1p()).collect(),
        None => y.to_vec(),
    };
    let mx = x.iter().sum::<f64>() / m;
    let mw = w.iter().sum::<f64>() / m;
    let (mut sxx, mut sxw) = (0.0, 0.0);
    for (xi, wi) in x.iter().zip(&w) {
        let dx = xi - mx;
        sxx += dx * dx;
        sxw += dx * (wi - mw);
    }
    let n = sxw / sxx;
    let a = mw - n * mx;
    let ssr = x.iter().zip(&w).map(|(xi, wi)| (wi - a - n * xi).powi(2)).sum();
    (a, n, ssr)
}

/// Fit `y = a + n x + ln(1 + k z)` with `k ∈ [0, 1000]` by the profile search.
pub fn fit_profile(x: &[f64], y: &[f64], z: Option<&[f64]>) -> ProfileFit {
    let mut evaluations = 0;
    let mut eval = |k: f64| {
        evaluations += 1;
        profile_at(x, y, z, k)
    };
    if z.is_none() {
        let (a, n, ssr) = eval(0.0);
        return ProfileFit {
            ln_reference_flow: a,
            exponent: n,
            discharge_coefficient: 0.0,
            ssr,
            at_bound: false,
            convergence: Convergence {
                converged: ssr.is_finite(),
                method: "linear least squares (closed form)".into(),
                reason: "exact".into(),
                iterations: 1,
                evaluations: 1,
            },
        };
    }
    // Coarse grid: 0 and 1e-3 .. 1e3 in 24 log steps.
    let mut grid = vec![0.0];
    grid.extend((0..=24).map(|j| 10f64.powf(-3.0 + 6.0 * j as f64 / 24.0)));
    let ssr: Vec<f64> = grid.iter().map(|&k| eval(k).2).collect();
    let best = (0..grid.len())
        .min_by(|&i, &j| ssr[i].total_cmp(&ssr[j]))
        .unwrap_or(0);
    let mut lo = if best == 0 { 0.0 } else { grid[best - 1] };
    let mut hi = grid[(best + 1).min(grid.len() - 1)];
    // Golden section in [lo, hi].
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = hi - phi * (hi - lo);
    let mut d = lo + phi * (hi - lo);
    let mut fc = eval(c).2;
    let mut fd = eval(d).2;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < 300 {
        iterations += 1;
        if (hi - lo) <= 1e-10 * (1.0 + 0.5 * (hi + lo)) {
            converged = true;
            break;
        }
        if fc < fd {
            hi = d;
            d = c;
            fd = fc;
            c = hi - phi * (hi - lo);
            fc = eval(c).2;
        } else {
            lo = c;
            c = d;
            fc = fd;
            d = lo + phi * (hi - lo);
            fd = eval(d).2;
        }
    }
    let mut k = 0.5 * (lo + hi);
    let (mut a, mut n, mut s) = eval(k);
    let (a0, n0, s0) = eval(0.0);
    let mut at_bound = false;
    if s0 <= s {
        (k, a, n, s) = (0.0, a0, n0, s0);
        at_bound = true;
    }
    let mut reason = if converged {
        "bracket below 1e-10".to_string()
    } else {
        "iteration limit".to_string()
    };
    if k >= 0.999 * MAX_DISCHARGE_COEFFICIENT {
        converged = false;
        reason = format!(
            "k_Q ran to the upper search bound {MAX_DISCHARGE_COEFFICIENT}: the discharge dependence is not of the form 1 + k_Q Q_d/Q_d,max"
        );
    }
    ProfileFit {
        ln_reference_flow: a,
        exponent: n,
        discharge_coefficient: k,
        ssr: s,
        at_bound,
        convergence: Convergence {
            converged,
            method:
                "profile least squares: closed form in (ln Q_ref, n), bounded golden-section search in k_Q"
                    .into(),
            reason,
            iterations,
            evaluations,
        },
    }
}

/// Share of the loss heat leaving by the case drain.
#[derive(Debug, Clone, Serialize)]
pub struct LossHeat {
    /// Σ ρ c_p Q_cd (T_case − T_in) / Σ P_loss.
    pub loss_heat_share: f64,
    /// 95 % interval (ratio estimator, Student-t).
    pub loss_heat_share_ci95: [f64; 2],
    /// What P_loss is in this run.
    pub loss_power_definition: String,
    /// Fluid used for ρ c_p.
    pub fluid: String,
    /// Mean P_loss (W).
    pub mean_loss_power_w: f64,
    /// Mean heat carried by the case drain (W).
    pub mean_case_drain_heat_w: f64,
}

/// The case-drain fit.
#[derive(Debug, Clone, Serialize)]
pub struct CaseDrainFit {
    /// Data file.
    pub file: PathBuf,
    /// The fitted law.
    pub model: String,
    /// n.
    pub case_drain_exponent: f64,
    /// 95 % interval of n.
    pub case_drain_exponent_ci95: [f64; 2],
    /// Standard error of n.
    pub case_drain_exponent_standard_error: f64,
    /// T_ref (K).
    pub reference_temperature_k: f64,
    /// How T_ref was chosen.
    pub reference_temperature_choice: String,
    /// Q_ref (m³/s): flow at T_ref and zero discharge.
    pub reference_flow_m3_per_s: f64,
    /// 95 % interval of Q_ref.
    pub reference_flow_m3_per_s_ci95: [f64; 2],
    /// g(Q_d) used.
    pub discharge_model: String,
    /// k_Q (0 without a discharge column).
    pub discharge_flow_coefficient: f64,
    /// 95 % interval of k_Q.
    pub discharge_flow_coefficient_ci95: [f64; 2],
    /// k_Q on its bound 0.
    pub discharge_flow_coefficient_at_bound: bool,
    /// Q_d,max (m³/s).
    pub max_discharge_flow_m3_per_s: Option<f64>,
    /// R² of ln Q_cd.
    pub r2: f64,
    /// R² of Q_cd itself.
    pub r2_flow: f64,
    /// RMS of the log residuals (≈ relative error).
    pub rmse_relative: f64,
    /// RMS of the flow residuals (m³/s).
    pub rmse_m3_per_s: f64,
    /// Points, parameters, residual check.
    pub quality: Quality,
    /// Loss-heat share, when asked.
    pub loss_heat: Option<LossHeat>,
    /// Optimizer.
    pub convergence: Convergence,
    /// Comment lines of the data file (its "synthetic" label, for example).
    pub data_comments: Vec<String>,
    /// Warnings (also printed on stderr).
    pub warnings: Vec<String>,
    /// x of the plots (time or row).
    #[serde(skip)]
    pub plot_x: Vec<f64>,
    /// Label of x.
    #[serde(skip)]
    pub plot_x_label: String,
    /// Measured flow.
    #[serde(skip)]
    pub observed_m3_per_s: Vec<f64>,
    /// Fitted flow.
    #[serde(skip)]
    pub fitted_m3_per_s: Vec<f64>,
    /// ln residuals.
    #[serde(skip)]
    pub log_residuals: Vec<f64>,
}

/// `Q_cd(T2)/Q_cd(T1)` at constant discharge flow (PHYSICS.md V16).
pub fn flow_ratio(exponent: f64, t1_k: f64, t2_k: f64) -> f64 {
    (t2_k / t1_k).powf(exponent)
}

/// Read the CSV and fit.
pub fn fit_file(cfg: &CaseDrainConfig) -> Result<CaseDrainFit, FitError> {
    let mut req = vec![
        Request::new(
            &cfg.temperature,
            "absolute fluid temperature",
            &[Dimension::TEMPERATURE],
        ),
        Request::new(&cfg.flow, "case-drain flow", &[Dimension::VOLUME_FLOW]),
    ];
    if let Some(d) = &cfg.discharge_flow {
        req.push(Request::new(d, "discharge flow", &[Dimension::VOLUME_FLOW]));
    }
    if let Some(t) = &cfg.time {
        req.push(Request::time(t));
    }
    if let Some(l) = &cfg.loss {
        req.push(Request::new(
            &l.case_temperature,
            "case temperature",
            &[Dimension::TEMPERATURE],
        ));
        req.push(Request::new(
            &l.inlet_temperature,
            "inlet temperature",
            &[Dimension::TEMPERATURE],
        ));
        if let Some(p) = &l.shaft_power {
            req.push(Request::new(p, "shaft power", &[Dimension::POWER]));
        }
        if let Some(p) = &l.discharge_pressure {
            req.push(Request::new(p, "discharge pressure", &[Dimension::PRESSURE]));
        }
    }
    let table = read(&cfg.data, &req)?;
    let col = |n: &str| table.column(n).map(|c| c.values.clone()).unwrap_or_default();
    let tcol = table.column(&cfg.temperature).cloned();
    let mut warnings = Vec::new();
    if let Some(c) = &tcol {
        warnings.extend(check_absolute_temperature(&table, c)?);
    }
    // Positive flows, non-negative discharge flows.
    let q = col(&cfg.flow);
    positive(&table, &cfg.flow, &q, false)?;
    let qd = match &cfg.discharge_flow {
        Some(d) => {
            let v = col(d);
            positive(&table, d, &v, true)?;
            Some(v)
        }
        None => None,
    };
    let (x, x_label) = match &cfg.time {
        Some(t) => (col(t), format!("{t} [s]")),
        None => ((0..table.rows()).map(|i| i as f64).collect(), "row".to_string()),
    };
    let data = CaseDrainData {
        file: cfg.data.clone(),
        temperature_k: col(&cfg.temperature),
        flow_m3_per_s: q,
        discharge_flow_m3_per_s: qd,
        x,
        x_label,
    };
    let mut fit = fit_data(
        &data,
        cfg.reference_temperature_k,
        cfg.max_discharge_flow_m3_per_s,
    )?;
    if let Some(l) = &cfg.loss {
        fit.loss_heat = Some(loss_heat(&table, cfg, l, &data, &mut warnings)?);
    }
    warnings.append(&mut fit.warnings);
    fit.warnings = warnings;
    fit.data_comments = table.comments.clone();
    Ok(fit)
}

fn positive(table: &Table, name: &str, v: &[f64], zero_ok: bool) -> Result<(), FitError> {
    for (i, x) in v.iter().enumerate() {
        if !(*x > 0.0 || (zero_ok && *x == 0.0)) {
            let c = table.column(name);
            return Err(FitError::BadValue {
                file: table.file.clone(),
                line: table.lines[i],
                column: c.map(|c| c.index).unwrap_or(0),
                name: name.to_string(),
                why: format!(
                    "{} {} must be {} (the law is fitted in logarithms)",
                    c.map(|c| c.unit.from_si(*x)).unwrap_or(*x),
                    c.map(|c| c.unit_text.as_str()).unwrap_or(""),
                    if zero_ok { ">= 0" } else { "> 0" }
                ),
            });
        }
    }
    Ok(())
}

/// Fit the law to data in SI.
pub fn fit_data(
    data: &CaseDrainData,
    reference_temperature_k: Option<f64>,
    max_discharge_flow_m3_per_s: Option<f64>,
) -> Result<CaseDrainFit, FitError> {
    let m = data.temperature_k.len();
    let parameters = if data.discharge_flow_m3_per_s.is_some() {
        3
    } else {
        2
    };
    if m < parameters + 1 {
        return Err(FitError::TooFewPoints {
            file: data.file.clone(),
            points: m,
            parameters,
            needed: parameters + 1,
        });
    }
    let mut warnings = Vec::new();
    let t_ref = match reference_temperature_k {
        Some(t) => {
            if !(t >= super::MIN_PLAUSIBLE_FLUID_K) {
                return Err(FitError::Config {
                    what: "--reference-temperature".into(),
                    why: format!(
                        "{t} K is not a plausible absolute fluid temperature (a bare number is K: write e.g. 60degF)"
                    ),
                });
            }
            t
        }
        None => (data.temperature_k.iter().map(|t| t.ln()).sum::<f64>() / m as f64).exp(),
    };
    let x: Vec<f64> = data.temperature_k.iter().map(|t| (t / t_ref).ln()).collect();
    let y: Vec<f64> = data.flow_m3_per_s.iter().map(|q| q.ln()).collect();
    let spread =
        x.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - x.iter().cloned().fold(f64::INFINITY, f64::min);
    if !(spread > 1e-6) {
        return Err(FitError::Degenerate {
            file: data.file.clone(),
            why: "the temperature does not vary, so the exponent is not determined".into(),
        });
    }
    let q_max = match (&data.discharge_flow_m3_per_s, max_discharge_flow_m3_per_s) {
        (None, _) => None,
        (Some(_), Some(q)) if q > 0.0 => Some(q),
        (Some(_), Some(q)) => {
            return Err(FitError::Config {
                what: "--max-discharge-flow".into(),
                why: format!("must be > 0, got {q}"),
            })
        }
        (Some(d), None) => {
            let mx = d.iter().cloned().fold(0.0, f64::max);
            if !(mx > 0.0) {
                return Err(FitError::Degenerate {
                    file: data.file.clone(),
                    why: "the discharge flow is zero everywhere, so g(Q_d) is not determined; drop --discharge-flow".into(),
                });
            }
            Some(mx)
        }
    };
    let z: Option<Vec<f64>> = data
        .discharge_flow_m3_per_s
        .as_ref()
        .zip(q_max)
        .map(|(d, qm)| d.iter().map(|v| v / qm).collect());
    let p = fit_profile(&x, &y, z.as_deref());
    let k = p.discharge_coefficient;
    let g = |i: usize| z.as_ref().map(|z| (k * z[i]).ln_1p()).unwrap_or(0.0);
    let residuals: Vec<f64> = (0..m)
        .map(|i| y[i] - p.ln_reference_flow - p.exponent * x[i] - g(i))
        .collect();
    // Covariance: all free parameters; k_Q fixed when on its bound.
    let jac = |with_k: bool| {
        let cols = if with_k { 3 } else { 2 };
        faer::Mat::from_fn(m, cols, |i, j| match j {
            0 => 1.0,
            1 => x[i],
            _ => z.as_ref().map(|z| z[i] / (1.0 + k * z[i])).unwrap_or(0.0),
        })
    };
    let free_k = z.is_some() && !p.at_bound;
    let cov = covariance(&jac(free_k), &residuals).ok_or_else(|| FitError::Degenerate {
        file: data.file.clone(),
        why: "the data do not determine the parameters (singular normal matrix)".into(),
    })?;
    let dof = m - if free_k { 3 } else { 2 };
    let t = t95(dof);
    let a = Estimate::log(p.ln_reference_flow, cov[(0, 0)].sqrt(), t);
    let n = Estimate::linear(p.exponent, cov[(1, 1)].sqrt(), t, None);
    let kq = if free_k {
        Estimate::linear(k, cov[(2, 2)].sqrt(), t, Some(0.0))
    } else if z.is_some() {
        // On the bound: one-sided upper limit from the 3-parameter covariance at k = 0.
        let s = covariance(&jac(true), &residuals)
            .map(|c| c[(2, 2)].sqrt())
            .unwrap_or(f64::NAN);
        warnings.push(
            "the discharge-flow coefficient k_Q sits on its bound 0: the data show no increase of Q_cd with Q_d".into(),
        );
        Estimate {
            value: 0.0,
            standard_error: s,
            ci95: [0.0, t * s],
            at_bound: true,
        }
    } else {
        Estimate {
            value: 0.0,
            standard_error: 0.0,
            ci95: [0.0, 0.0],
            at_bound: false,
        }
    };
    let fitted: Vec<f64> = (0..m).map(|i| (y[i] - residuals[i]).exp()).collect();
    let qres: Vec<f64> = (0..m).map(|i| data.flow_m3_per_s[i] - fitted[i]).collect();
    let check = ResidualCheck::of(&residuals);
    if let Some(w) = check.warning() {
        warnings.push(w);
    }
    if !p.convergence.converged {
        warnings.push(format!("the fit did not converge: {}", p.convergence.reason));
    }
    Ok(CaseDrainFit {
        file: data.file.clone(),
        model: "Q_cd = Q_ref (T/T_ref)^n g(Q_d), T absolute".into(),
        case_drain_exponent: n.value,
        case_drain_exponent_ci95: n.ci95,
        case_drain_exponent_standard_error: n.standard_error,
        reference_temperature_k: t_ref,
        reference_temperature_choice: if reference_temperature_k.is_some() {
            "given".into()
        } else {
            "geometric mean of the data".into()
        },
        reference_flow_m3_per_s: a.value,
        reference_flow_m3_per_s_ci95: a.ci95,
        discharge_model: if z.is_some() {
            "g = 1 + k_Q Q_d/Q_d,max".into()
        } else {
            "g = 1 (no discharge-flow column)".into()
        },
        discharge_flow_coefficient: kq.value,
        discharge_flow_coefficient_ci95: kq.ci95,
        discharge_flow_coefficient_at_bound: kq.at_bound,
        max_discharge_flow_m3_per_s: q_max,
        r2: r_squared(&y, &(0..m).map(|i| y[i] - residuals[i]).collect::<Vec<_>>()),
        r2_flow: r_squared(&data.flow_m3_per_s, &fitted),
        rmse_relative: rmse(&residuals),
        rmse_m3_per_s: rmse(&qres),
        quality: Quality {
            points: m,
            parameters: if free_k { 3 } else { 2 },
            r2: r_squared(&y, &(0..m).map(|i| y[i] - residuals[i]).collect::<Vec<_>>()),
            rmse: rmse(&residuals),
            residual_unit: "ln(m3/s)".into(),
            residual_check: check,
        },
        loss_heat: None,
        convergence: p.convergence,
        warnings,
        data_comments: Vec::new(),
        plot_x: data.x.clone(),
        plot_x_label: data.x_label.clone(),
        observed_m3_per_s: data.flow_m3_per_s.clone(),
        fitted_m3_per_s: fitted,
        log_residuals: residuals,
    })
}

fn loss_heat(
    table: &Table,
    cfg: &CaseDrainConfig,
    l: &LossConfig,
    data: &CaseDrainData,
    warnings: &mut Vec<String>,
) -> Result<LossHeat, FitError> {
    let col = |n: &str| table.column(n).map(|c| c.values.clone()).unwrap_or_default();
    for name in [&l.case_temperature, &l.inlet_temperature] {
        if let Some(c) = table.column(name) {
            warnings.extend(check_absolute_temperature(table, c)?);
        }
    }
    let t_case = col(&l.case_temperature);
    let t_in = col(&l.inlet_temperature);
    let p_in = l.inlet_pressure_pa.unwrap_or(STANDARD_ATMOSPHERE_PA);
    if let Some(e) = l.efficiency {
        if !(e > 0.0 && e < 1.0) {
            return Err(FitError::Config {
                what: "--efficiency".into(),
                why: format!("must be in (0, 1), got {e}"),
            });
        }
    }
    let hydraulic = |qd: &[f64]| -> Result<Vec<f64>, FitError> {
        let pd = col(l.discharge_pressure.as_deref().unwrap_or_default());
        Ok((0..qd.len()).map(|i| qd[i] * (pd[i] - p_in)).collect())
    };
    let need_qd = || {
        data.discharge_flow_m3_per_s
            .clone()
            .ok_or_else(|| FitError::Config {
                what: "--discharge-pressure".into(),
                why: "the hydraulic power Q_d (p_d - p_in) needs --discharge-flow".into(),
            })
    };
    let (p_loss, definition): (Vec<f64>, String) = match (&l.shaft_power, &l.discharge_pressure, l.efficiency)
    {
        (Some(s), Some(_), eff) => {
            if eff.is_some() {
                warnings.push(
                    "--efficiency ignored: shaft power and discharge pressure give the loss directly".into(),
                );
            }
            let ph = hydraulic(&need_qd()?)?;
            let ps = col(s);
            (
                (0..ps.len()).map(|i| ps[i] - ph[i]).collect(),
                "P_loss = P_shaft - Q_d (p_d - p_in)".into(),
            )
        }
        (Some(s), None, Some(e)) => (
            col(s).iter().map(|p| (1.0 - e) * p).collect(),
            format!("P_loss = (1 - eta) P_shaft, eta = {e}"),
        ),
        (None, Some(_), Some(e)) => (
            hydraulic(&need_qd()?)?
                .iter()
                .map(|p| p * (1.0 / e - 1.0))
                .collect(),
            format!("P_loss = Q_d (p_d - p_in) (1/eta - 1), eta = {e}"),
        ),
        _ => {
            return Err(FitError::Config {
                what: "loss-heat share".into(),
                why: "give --shaft-power and --discharge-pressure, or one of them with --efficiency".into(),
            })
        }
    };
    let m = p_loss.len();
    let heat: Vec<f64> = (0..m)
        .map(|i| {
            let tm = 0.5 * (t_case[i] + t_in[i]);
            l.fluid.density(tm) * l.fluid.specific_heat(tm) * data.flow_m3_per_s[i] * (t_case[i] - t_in[i])
        })
        .collect();
    let bad = p_loss.iter().filter(|p| !(**p > 0.0)).count();
    if bad > 0 {
        warnings.push(format!(
            "{bad} rows have a loss power <= 0 (check the power and pressure columns)"
        ));
    }
    let sp: f64 = p_loss.iter().sum();
    let sh: f64 = heat.iter().sum();
    if !(sp > 0.0) {
        return Err(FitError::Degenerate {
            file: cfg.data.clone(),
            why: "the total loss power is not positive, so the case-drain share is not defined".into(),
        });
    }
    let share = sh / sp;
    let e2: f64 = (0..m).map(|i| (heat[i] - share * p_loss[i]).powi(2)).sum();
    let var = e2 / (sp * sp) * m as f64 / (m as f64 - 1.0).max(1.0);
    let t = t95(m.saturating_sub(1));
    Ok(LossHeat {
        loss_heat_share: share,
        loss_heat_share_ci95: [share - t * var.sqrt(), share + t * var.sqrt()],
        loss_power_definition: definition,
        fluid: l.fluid.description.clone(),
        mean_loss_power_w: sp / m as f64,
        mean_case_drain_heat_w: sh / m as f64,
    })
}
