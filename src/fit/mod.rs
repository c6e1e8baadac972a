//! `lumpkit fit`: lumped parameters from CFD and test transients in CSV (PHYSICS.md 4.4,
//! 7.3–7.5).
//!
//! - [`csv`]: the CSV reader (units in the header, converted once to SI; errors with file,
//!   line and column).
//! - [`case_drain`]: a pump's case-drain law `Q_cd = Q_ref (T/T_ref)^n (1 + k_Q Q_d/Q_d,max)`
//!   and the share of its loss heat that leaves by the case drain (PHYSICS.md 7.4).
//! - [`thermal_mass`]: a single lump's effective capacitance `C` and tie `UA` from a step or
//!   ramp transient, `C dT/dt = UA (T_f − T)` solved exactly (PHYSICS.md 7.3).
//! - [`cooler`]: the excavator cooler's `k = a Δp_fan/15 bar + b Q/Q_ref`, non-negative least
//!   squares without intercept (PHYSICS.md 7.5).
//! - [`stats`]: covariance, Student-t intervals, R², RMSE, residual checks.
//! - [`report`]: human summaries, plots and lump-file fragments (kept at the edge).
//! - [`fluids`], [`synthetic`]: fluid properties; synthetic data with known truth.
//!
//! Every fit reports its parameters with 95 % intervals from the linearised covariance
//! `s² (JᵀJ)⁻¹` at the optimum, R², RMSE and a residual check, and says whether it converged.
//! Positive parameters are fitted as logarithms (or bounded), so they stay positive.
//!
//! ```no_run
//! use lumpkit::fit::case_drain::{fit_file, CaseDrainConfig};
//! let cfg = CaseDrainConfig::new("fits/data/case_drain.csv".into(), "T_in", "Q_cd");
//! let fit = fit_file(&cfg).unwrap();
//! println!("n = {:.2} in {:?}", fit.case_drain_exponent, fit.case_drain_exponent_ci95);
//! ```

// The errors carry file, line, column, column name and the offending text, built once on a cold
// path: their size (under 200 bytes) costs nothing, and boxing would hide the variants from `matches!`.
#![allow(clippy::result_large_err)]

pub mod case_drain;
pub mod cooler;
pub mod csv;
pub mod fluids;
pub mod report;
pub mod stats;
pub mod synthetic;
pub mod thermal_mass;

use serde::Serialize;
use std::path::PathBuf;

/// Errors of the fits.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// Reading the CSV.
    #[error(transparent)]
    Csv(#[from] csv::CsvError),
    /// The fluid table.
    #[error(transparent)]
    Fluid(#[from] crate::io::FileError),
    /// A value in the data the model cannot take (named with its line and column).
    #[error("{file}: line {line}, column {column} ('{name}'): {why}")]
    BadValue {
        /// file
        file: PathBuf,
        /// line
        line: usize,
        /// column
        column: usize,
        /// column name
        name: String,
        /// what is wrong
        why: String,
    },
    /// A temperature that must be absolute does not look absolute.
    #[error("{file}: column {column} ('{name} [{unit}]'): {why}")]
    NotAbsoluteTemperature {
        /// file
        file: PathBuf,
        /// column
        column: usize,
        /// column name
        name: String,
        /// header unit
        unit: String,
        /// explanation
        why: String,
    },
    /// Too few data points for the parameters.
    #[error("{file}: too few points: {points} rows (in the window) for {parameters} parameters; need at least {needed}")]
    TooFewPoints {
        /// file
        file: PathBuf,
        /// rows used
        points: usize,
        /// parameters
        parameters: usize,
        /// rows needed
        needed: usize,
    },
    /// The data cannot determine the parameters.
    #[error("{file}: {why}")]
    Degenerate {
        /// file
        file: PathBuf,
        /// what is wrong
        why: String,
    },
    /// A bad configuration value (a flag).
    #[error("{what}: {why}")]
    Config {
        /// which setting
        what: String,
        /// what is wrong
        why: String,
    },
}

/// An estimated parameter with its 95 % interval.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Estimate {
    /// Value.
    pub value: f64,
    /// Standard error (linearised; for log-fitted parameters, value x σ of the log).
    pub standard_error: f64,
    /// 95 % interval.
    pub ci95: [f64; 2],
    /// True when the value sits on a bound (the interval is then one-sided from the bound).
    pub at_bound: bool,
}

impl Estimate {
    /// From a value fitted directly: `value ± t σ`, clipped at `lower`.
    pub fn linear(value: f64, sigma: f64, t: f64, lower: Option<f64>) -> Self {
        let mut lo = value - t * sigma;
        if let Some(l) = lower {
            lo = lo.max(l);
        }
        Self {
            value,
            standard_error: sigma,
            ci95: [lo, value + t * sigma],
            at_bound: false,
        }
    }
    /// From a value fitted as its logarithm `ln v ± t σ_ln`.
    pub fn log(ln_value: f64, sigma_ln: f64, t: f64) -> Self {
        let v = ln_value.exp();
        Self {
            value: v,
            standard_error: v * sigma_ln,
            ci95: [(ln_value - t * sigma_ln).exp(), (ln_value + t * sigma_ln).exp()],
            at_bound: false,
        }
    }
    /// True when `x` is inside the interval.
    pub fn covers(&self, x: f64) -> bool {
        self.ci95[0] <= x && x <= self.ci95[1]
    }
}

/// Lowest absolute temperature (K) accepted for fluid data: below about −73 °C no hydraulic
/// fluid flows, so such values in a K or degR column are °C or °F mislabelled.
pub const MIN_PLAUSIBLE_FLUID_K: f64 = 200.0;
/// Highest plausible fluid temperature (K, 427 °C).
pub const MAX_PLAUSIBLE_FLUID_K: f64 = 700.0;

/// Check a temperature column that must hold absolute fluid temperatures: values below
/// [`MIN_PLAUSIBLE_FLUID_K`] are an error (°C or °F data labelled K or degR give a meaningless
/// case-drain exponent, PHYSICS.md 7.4); above [`MAX_PLAUSIBLE_FLUID_K`] a warning.
pub fn check_absolute_temperature(table: &csv::Table, col: &csv::Column) -> Result<Vec<String>, FitError> {
    let (lo, hi) = col
        .values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let raw_lo = col.unit.from_si(lo);
    let raw_hi = col.unit.from_si(hi);
    if lo < MIN_PLAUSIBLE_FLUID_K {
        let hint = if col.is_affine() {
            "the values are below -73 degC once converted; check the data".to_string()
        } else {
            format!(
                "values from {raw_lo:.4} to {raw_hi:.4} {} are {lo:.1} to {hi:.1} K, colder than any flowing hydraulic fluid \
                 ({MIN_PLAUSIBLE_FLUID_K} K): these look like degC or degF labelled as an absolute unit. Relabel the \
                 header ('{} [degC]' or '{} [degF]'); the parser then converts to K",
                col.unit_text, col.name, col.name
            )
        };
        return Err(FitError::NotAbsoluteTemperature {
            file: table.file.clone(),
            column: col.index,
            name: col.name.clone(),
            unit: col.unit_text.clone(),
            why: hint,
        });
    }
    let mut w = Vec::new();
    if hi > MAX_PLAUSIBLE_FLUID_K {
        w.push(format!(
            "column '{}' [{}] reaches {hi:.1} K ({:.0} degC), hotter than a hydraulic fluid survives: check the unit",
            col.name,
            col.unit_text,
            hi - 273.15
        ));
    }
    Ok(w)
}

/// Goodness of fit shared by every fit.
#[derive(Debug, Clone, Serialize)]
pub struct Quality {
    /// Points used.
    pub points: usize,
    /// Parameters fitted.
    pub parameters: usize,
    /// R² of the fitted quantity.
    pub r2: f64,
    /// RMS residual, in the unit named by `residual_unit`.
    pub rmse: f64,
    /// The unit of residuals and RMSE.
    pub residual_unit: String,
    /// Residual independence checks.
    pub residual_check: stats::ResidualCheck,
}

/// How the optimizer ended.
#[derive(Debug, Clone, Serialize)]
pub struct Convergence {
    /// Converged (a convergence test was met).
    pub converged: bool,
    /// Method.
    pub method: String,
    /// Which test stopped it.
    pub reason: String,
    /// Iterations.
    pub iterations: usize,
    /// Objective evaluations.
    pub evaluations: usize,
}
