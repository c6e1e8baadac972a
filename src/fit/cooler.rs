//! The excavator cooler regression (PHYSICS.md 4.4, 7.5; [E §4.7, Eq 26]).
//!
//! From idling tests (no actuator use), each row gives the measured conductance
//!
//! ```text
//! k_i = ρ c_p Q_i (T_hot,i − T_cool,i) / (T_hot,i − T_amb,i)            (W/K)
//! k   = a · Δp_fan / Δp_ref + b · Q / Q_ref,   a, b ≥ 0, no intercept
//! ```
//!
//! with `Δp_ref = 15 bar` and `Q_ref = 5.54e-4 m³/s` by default (both configurable), `Δp_fan`
//! one column or the difference of two pressure columns (`p_cp − p_lp`), and `ρ`, `c_p` at the
//! mean of hot and cool temperature. `(a, b)` come from non-negative least squares
//! ([`crate::optim::nnls`]) on residuals relative to the measured `k_i` (the heat-balance error
//! scales with the heat rejected; with absolute residuals the high-`k` points' larger scatter
//! made the intervals of `a` cover the truth only 90 % of the time in the 200-draw test); the
//! intervals from `s² (XᵀX)⁻¹` of the weighted rows on the free parameters, Student-t
//! with `m − p` degrees of freedom (a parameter held at 0 by its bound is reported as such, with
//! a one-sided interval). `r2` is `1 − SSR/SST` about the mean of `k` (not the inflated
//! uncentred R² of a regression through the origin). With fan Δp and flow varied together
//! (idle speed only: Δp ∝ ω², Q ∝ ω) `a` and `b` are poorly separated; the fit reports the
//! design correlation and warns (PHYSICS.md V4).

use super::csv::{read, Request};
use super::fluids::Fluid;
use super::stats::{covariance, r_squared, rmse, t95, ResidualCheck};
use super::{Convergence, Estimate, FitError, Quality};
use crate::optim::nnls;
use crate::units::Dimension;
use serde::Serialize;
use std::path::PathBuf;

/// Fan pressure-drop source.
#[derive(Debug, Clone)]
pub enum FanPressure {
    /// One Δp column.
    Drop(String),
    /// Upstream (`p_cp`) and downstream (`p_lp`) pressure columns.
    Pair {
        /// upstream
        high: String,
        /// downstream
        low: String,
    },
}

/// What `lumpkit fit cooler` fits.
#[derive(Debug, Clone)]
pub struct CoolerConfig {
    /// CSV file.
    pub data: PathBuf,
    /// Fan Δp.
    pub fan: FanPressure,
    /// Cooler flow column.
    pub flow: String,
    /// Cooler inlet temperature column.
    pub hot: String,
    /// Cooler outlet temperature column.
    pub cool: String,
    /// Ambient temperature column.
    pub ambient: String,
    /// Oil.
    pub fluid: Fluid,
    /// Δp normalisation (Pa).
    pub pressure_reference_pa: f64,
    /// Flow normalisation (m³/s).
    pub flow_reference_m3_per_s: f64,
    /// Cooler area (m²) for the mean k_con.
    pub area_m2: Option<f64>,
}

/// Regression inputs in SI.
#[derive(Debug, Clone, Default)]
pub struct CoolerRows {
    /// File.
    pub file: PathBuf,
    /// Δp_fan (Pa).
    pub fan_dp_pa: Vec<f64>,
    /// Flow (m³/s).
    pub flow_m3_per_s: Vec<f64>,
    /// k_i (W/K).
    pub conductance_w_per_k: Vec<f64>,
}

/// The cooler fit.
#[derive(Debug, Clone, Serialize)]
pub struct CoolerFit {
    /// Data file.
    pub file: PathBuf,
    /// Model.
    pub model: String,
    /// a (W/K).
    pub a_w_per_k: f64,
    /// 95 % interval of a.
    pub a_w_per_k_ci95: [f64; 2],
    /// Standard error of a.
    pub a_w_per_k_standard_error: f64,
    /// a on its bound 0.
    pub a_at_bound: bool,
    /// b (W/K).
    pub b_w_per_k: f64,
    /// 95 % interval of b.
    pub b_w_per_k_ci95: [f64; 2],
    /// Standard error of b.
    pub b_w_per_k_standard_error: f64,
    /// b on its bound 0.
    pub b_at_bound: bool,
    /// k at the reference point (Δp_ref, Q_ref) = a + b (W/K).
    pub nominal_conductance_w_per_k: f64,
    /// Its 95 % interval.
    pub nominal_conductance_w_per_k_ci95: [f64; 2],
    /// Δp normalisation (Pa).
    pub pressure_reference_pa: f64,
    /// Flow normalisation (m³/s).
    pub flow_reference_m3_per_s: f64,
    /// Correlation of the two regressors over the design.
    pub design_correlation: f64,
    /// Mean k (W/K).
    pub mean_conductance_w_per_k: f64,
    /// Mean k / area (W/(m² K)), with `--area`.
    pub mean_k_con_w_per_m2_k: Option<f64>,
    /// Area (m²).
    pub area_m2: Option<f64>,
    /// Fluid.
    pub fluid: String,
    /// R² about the mean.
    pub r2: f64,
    /// RMSE (W/K).
    pub rmse_w_per_k: f64,
    /// Points, residual check.
    pub quality: Quality,
    /// Optimizer.
    pub convergence: Convergence,
    /// Comment lines of the data file (its "synthetic" label, for example).
    pub data_comments: Vec<String>,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Measured k (plots).
    #[serde(skip)]
    pub plot_measured: Vec<f64>,
    /// Fitted k (plots).
    #[serde(skip)]
    pub plot_fitted: Vec<f64>,
}

/// Read the CSV and fit.
pub fn fit_file(cfg: &CoolerConfig) -> Result<CoolerFit, FitError> {
    let mut req = Vec::new();
    match &cfg.fan {
        FanPressure::Drop(c) => req.push(Request::new(c, "fan pressure drop", &[Dimension::PRESSURE])),
        FanPressure::Pair { high, low } => {
            req.push(Request::new(
                high,
                "fan upstream pressure",
                &[Dimension::PRESSURE],
            ));
            req.push(Request::new(
                low,
                "fan downstream pressure",
                &[Dimension::PRESSURE],
            ));
        }
    }
    req.push(Request::new(&cfg.flow, "cooler flow", &[Dimension::VOLUME_FLOW]));
    for (c, w) in [
        (&cfg.hot, "cooler inlet temperature"),
        (&cfg.cool, "cooler outlet temperature"),
        (&cfg.ambient, "ambient temperature"),
    ] {
        req.push(Request::new(c, w, &[Dimension::TEMPERATURE]));
    }
    let table = read(&cfg.data, &req)?;
    let get = |n: &str| table.column(n).map(|c| c.values.clone()).unwrap_or_default();
    let mut warnings = Vec::new();
    for c in [&cfg.hot, &cfg.cool, &cfg.ambient] {
        if let Some(col) = table.column(c) {
            warnings.extend(super::check_absolute_temperature(&table, col)?);
        }
    }
    let dp = match &cfg.fan {
        FanPressure::Drop(c) => {
            let col = table.column(c);
            if col.map(|c| c.is_affine()).unwrap_or(false) {
                warnings.push(format!(
                    "fan pressure drop '{c}' is in a gauge unit: a difference should be psi or bar (the 1 atm offset was added)"
                ));
            }
            get(c)
        }
        FanPressure::Pair { high, low } => {
            let (h, l) = (get(high), get(low));
            h.iter().zip(&l).map(|(a, b)| a - b).collect()
        }
    };
    let q = get(&cfg.flow);
    let (hot, cool, amb) = (get(&cfg.hot), get(&cfg.cool), get(&cfg.ambient));
    let mut k = Vec::with_capacity(q.len());
    for i in 0..q.len() {
        let line = table.lines[i];
        let bad = |name: &str, why: String| FitError::BadValue {
            file: table.file.clone(),
            line,
            column: table.column(name).map(|c| c.index).unwrap_or(0),
            name: name.to_string(),
            why,
        };
        if !(hot[i] - amb[i] > 0.5) {
            return Err(bad(
                &cfg.hot,
                format!(
                    "the cooler inlet must be hotter than ambient (by more than 0.5 K) to measure k, got {:.2} K vs {:.2} K",
                    hot[i], amb[i]
                ),
            ));
        }
        if !(q[i] > 0.0) {
            return Err(bad(
                &cfg.flow,
                format!("the cooler flow must be > 0, got {} m3/s", q[i]),
            ));
        }
        if !(dp[i] >= 0.0) {
            let name = match &cfg.fan {
                FanPressure::Drop(c) => c.clone(),
                FanPressure::Pair { high, .. } => high.clone(),
            };
            return Err(bad(
                &name,
                format!("the fan pressure drop must be >= 0, got {} Pa", dp[i]),
            ));
        }
        let tm = 0.5 * (hot[i] + cool[i]);
        let rho_cp = cfg.fluid.density(tm) * cfg.fluid.specific_heat(tm);
        k.push(rho_cp * q[i] * (hot[i] - cool[i]) / (hot[i] - amb[i]));
    }
    let rows = CoolerRows {
        file: cfg.data.clone(),
        fan_dp_pa: dp,
        flow_m3_per_s: q,
        conductance_w_per_k: k,
    };
    let mut fit = fit_rows(
        &rows,
        cfg.pressure_reference_pa,
        cfg.flow_reference_m3_per_s,
        cfg.area_m2,
    )?;
    fit.fluid = cfg.fluid.description.clone();
    warnings.append(&mut fit.warnings);
    fit.warnings = warnings;
    fit.data_comments = table.comments.clone();
    Ok(fit)
}

/// Fit `k = a x1 + b x2` (NNLS) to rows in SI.
pub fn fit_rows(
    rows: &CoolerRows,
    dp_ref: f64,
    q_ref: f64,
    area_m2: Option<f64>,
) -> Result<CoolerFit, FitError> {
    for (what, v) in [("--pressure-reference", dp_ref), ("--flow-reference", q_ref)] {
        if !(v > 0.0) {
            return Err(FitError::Config {
                what: what.into(),
                why: format!("must be > 0, got {v}"),
            });
        }
    }
    let m = rows.conductance_w_per_k.len();
    if m < 3 {
        return Err(FitError::TooFewPoints {
            file: rows.file.clone(),
            points: m,
            parameters: 2,
            needed: 3,
        });
    }
    let x1: Vec<f64> = rows.fan_dp_pa.iter().map(|v| v / dp_ref).collect();
    let x2: Vec<f64> = rows.flow_m3_per_s.iter().map(|v| v / q_ref).collect();
    let y = &rows.conductance_w_per_k;
    if let Some(i) = (0..m).find(|&i| !(y[i] > 0.0)) {
        return Err(FitError::Degenerate {
            file: rows.file.clone(),
            why: format!(
                "row {} has a measured conductance {} W/K <= 0 (T_cool above T_hot?)",
                i + 1,
                y[i]
            ),
        });
    }
    // Relative residuals (k_i − k̂_i)/k_i: the heat-balance error scales with the heat rejected.
    let a_mat = faer::Mat::from_fn(m, 2, |i, j| if j == 0 { x1[i] } else { x2[i] } / y[i]);
    let ones = vec![1.0; m];
    let (coef, _) = nnls(&a_mat, &ones);
    let fitted: Vec<f64> = (0..m).map(|i| coef[0] * x1[i] + coef[1] * x2[i]).collect();
    let abs_residuals: Vec<f64> = (0..m).map(|i| y[i] - fitted[i]).collect();
    let residuals: Vec<f64> = (0..m).map(|i| abs_residuals[i] / y[i]).collect();
    let free: Vec<usize> = (0..2).filter(|&j| coef[j] > 0.0).collect();
    if free.is_empty() {
        return Err(FitError::Degenerate {
            file: rows.file.clone(),
            why: "both coefficients are held at 0: the measured conductances do not grow with fan pressure or flow".into(),
        });
    }
    let mut warnings = Vec::new();
    let dof = m - free.len();
    let t = t95(dof);
    // Covariance on the free set; a bound-held parameter gets the 2-parameter σ for its one-sided bound.
    let full = covariance(&a_mat, &residuals);
    let jf = faer::Mat::from_fn(m, free.len(), |i, k| a_mat[(i, free[k])]);
    let cf = covariance(&jf, &residuals).ok_or_else(|| FitError::Degenerate {
        file: rows.file.clone(),
        why: "the design does not determine a and b (singular normal matrix)".into(),
    })?;
    let mut est = [Estimate::linear(0.0, 0.0, t, Some(0.0)); 2];
    for j in 0..2 {
        if let Some(kf) = free.iter().position(|&f| f == j) {
            est[j] = Estimate::linear(coef[j], cf[(kf, kf)].sqrt(), t, None);
        } else {
            let s = full.as_ref().map(|c| c[(j, j)].sqrt()).unwrap_or(f64::NAN);
            est[j] = Estimate {
                value: 0.0,
                standard_error: s,
                ci95: [0.0, t * s],
                at_bound: true,
            };
            warnings.push(format!(
                "{} is held at its bound 0 by the non-negativity constraint",
                if j == 0 { "a" } else { "b" }
            ));
        }
    }
    // a + b at the reference point.
    let var_sum = match full.as_ref() {
        Some(c) if free.len() == 2 => c[(0, 0)] + c[(1, 1)] + 2.0 * c[(0, 1)],
        _ => free.iter().map(|&j| est[j].standard_error.powi(2)).sum(),
    };
    let nominal = coef[0] + coef[1];
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (m1, m2) = (mean(&x1), mean(&x2));
    let cov12: f64 = (0..m).map(|i| (x1[i] - m1) * (x2[i] - m2)).sum();
    let v1: f64 = x1.iter().map(|v| (v - m1).powi(2)).sum();
    let v2: f64 = x2.iter().map(|v| (v - m2).powi(2)).sum();
    let corr = cov12 / (v1 * v2).sqrt();
    if corr.abs() > 0.95 {
        warnings.push(format!(
            "fan pressure drop and cooler flow are correlated over the data (r = {corr:.3}): a and b are poorly separated \
             (sigma(a) = {:.1} %); vary the fan valve setting independently of idle speed (PHYSICS.md V4)",
            100.0 * est[0].standard_error / est[0].value.max(1e-300)
        ));
    }
    let check = ResidualCheck::of(&residuals);
    if let Some(w) = check.warning() {
        warnings.push(w);
    }
    let mean_k = mean(y);
    Ok(CoolerFit {
        file: rows.file.clone(),
        model: format!(
            "k = a dp_fan/{dp_ref} Pa + b Q/{q_ref} m3/s (NNLS on relative residuals, no intercept)"
        ),
        a_w_per_k: est[0].value,
        a_w_per_k_ci95: est[0].ci95,
        a_w_per_k_standard_error: est[0].standard_error,
        a_at_bound: est[0].at_bound,
        b_w_per_k: est[1].value,
        b_w_per_k_ci95: est[1].ci95,
        b_w_per_k_standard_error: est[1].standard_error,
        b_at_bound: est[1].at_bound,
        nominal_conductance_w_per_k: nominal,
        nominal_conductance_w_per_k_ci95: [nominal - t * var_sum.sqrt(), nominal + t * var_sum.sqrt()],
        pressure_reference_pa: dp_ref,
        flow_reference_m3_per_s: q_ref,
        design_correlation: corr,
        mean_conductance_w_per_k: mean_k,
        mean_k_con_w_per_m2_k: area_m2.map(|a| mean_k / a),
        area_m2,
        fluid: String::new(),
        r2: r_squared(y, &fitted),
        rmse_w_per_k: rmse(&abs_residuals),
        quality: Quality {
            points: m,
            parameters: free.len(),
            r2: r_squared(y, &fitted),
            rmse: rmse(&abs_residuals),
            residual_unit: "W/K".into(),
            residual_check: check,
        },
        convergence: Convergence {
            converged: true,
            method: "non-negative least squares (Lawson-Hanson active set)".into(),
            reason: "exact (finite active-set method)".into(),
            iterations: 1,
            evaluations: 1,
        },
        warnings,
        data_comments: Vec::new(),
        plot_measured: y.clone(),
        plot_fitted: fitted,
    })
}

/// k at a point (W/K), [E Eq 26] with the given normalisations.
pub fn conductance(a: f64, b: f64, fan_dp_pa: f64, flow_m3_per_s: f64, dp_ref: f64, q_ref: f64) -> f64 {
    a * fan_dp_pa / dp_ref + b * flow_m3_per_s / q_ref
}
