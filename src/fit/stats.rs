//! Statistics of a least-squares fit: the linearised covariance at the optimum, Student-t
//! intervals, R², RMSE and residual checks.
//!
//! With residuals `r` (m of them) and Jacobian `J` (m x p) at the optimum, the covariance of the
//! parameters is `s² (JᵀJ)⁻¹` with `s² = ‖r‖²/(m − p)`, and a 95 % interval is
//! `θ ± t(0.975, m − p) σ_θ`. Parameters fitted as logarithms get `exp` of the interval, which
//! stays positive. The t quantile is computed from the regularised incomplete beta function
//! (continued fraction), not a normal approximation, so small samples get honest intervals.
//!
//! ```
//! let t = lumpkit::fit::stats::student_t_quantile(0.975, 10.0);
//! assert!((t - 2.228_138_85).abs() < 1e-7);
//! ```

use crate::linalg;
use faer::Mat;
use serde::Serialize;

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error below 1e-14).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(π x).
        let s = (std::f64::consts::PI * x).sin();
        return std::f64::consts::PI.ln() - s.abs().ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..500 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// Regularised incomplete beta function I_x(a, b).
pub fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// Student-t cumulative distribution function with `nu` degrees of freedom.
pub fn student_t_cdf(t: f64, nu: f64) -> f64 {
    let x = nu / (nu + t * t);
    let tail = 0.5 * incomplete_beta(0.5 * nu, 0.5, x);
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// Quantile of the Student-t distribution (`p` in (0, 1)), by bisection on the CDF to 1e-12.
pub fn student_t_quantile(p: f64, nu: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && nu > 0.0) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, nu);
    }
    let mut hi = 1.0;
    while student_t_cdf(hi, nu) < p && hi < 1e12 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, nu) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The two-sided 95 % t factor for `dof` degrees of freedom.
pub fn t95(dof: usize) -> f64 {
    student_t_quantile(0.975, dof.max(1) as f64)
}

/// Linearised covariance `s² (JᵀJ)⁻¹`; `None` when JᵀJ is singular (a parameter the data do
/// not determine).
pub fn covariance(jacobian: &Mat<f64>, residuals: &[f64]) -> Option<Mat<f64>> {
    let (m, p) = (jacobian.nrows(), jacobian.ncols());
    if m <= p {
        return None;
    }
    let s2 = residuals.iter().map(|r| r * r).sum::<f64>() / (m - p) as f64;
    let jtj = jacobian.transpose() * jacobian;
    // Scale to unit diagonal before inverting, so that parameters of very different size do
    // not look singular.
    let d: Vec<f64> = (0..p).map(|j| jtj[(j, j)].sqrt()).collect();
    if d.iter().any(|x| !(*x > 0.0)) {
        return None;
    }
    let scaled = Mat::from_fn(p, p, |i, j| jtj[(i, j)] / (d[i] * d[j]));
    let inv = linalg::inverse(&scaled).ok()?;
    let cov = Mat::from_fn(p, p, |i, j| s2 * inv[(i, j)] / (d[i] * d[j]));
    if (0..p).any(|j| !(cov[(j, j)] >= 0.0) || !cov[(j, j)].is_finite()) {
        return None;
    }
    Some(cov)
}

/// Coefficient of determination `1 − SSR/SST` (SST about the mean of `y`).
pub fn r_squared(y: &[f64], fitted: &[f64]) -> f64 {
    let n = y.len().max(1) as f64;
    let mean = y.iter().sum::<f64>() / n;
    let sst: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    let ssr: f64 = y.iter().zip(fitted).map(|(a, b)| (a - b).powi(2)).sum();
    if sst > 0.0 {
        1.0 - ssr / sst
    } else {
        f64::NAN
    }
}

/// Root mean square of residuals.
pub fn rmse(residuals: &[f64]) -> f64 {
    (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len().max(1) as f64).sqrt()
}

/// Checks that the residuals look like independent noise, in the order of the data (time).
#[derive(Debug, Clone, Serialize)]
pub struct ResidualCheck {
    /// Durbin–Watson statistic (2 for independent residuals; near 0 for a systematic misfit).
    pub durbin_watson: f64,
    /// Lag-1 autocorrelation of the residuals.
    pub lag1_autocorrelation: f64,
    /// Number of sign runs.
    pub runs: usize,
    /// Expected runs for random signs.
    pub runs_expected: f64,
    /// Wald–Wolfowitz z score (|z| > 3: the signs are not random).
    pub runs_z: f64,
    /// True when |runs z| ≤ 3 and 1 ≤ DW ≤ 3.
    pub passed: bool,
}

impl ResidualCheck {
    /// Compute from residuals in data order.
    pub fn of(r: &[f64]) -> Self {
        let n = r.len();
        let ss: f64 = r.iter().map(|x| x * x).sum();
        let dw_num: f64 = r.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum();
        let mean = r.iter().sum::<f64>() / n.max(1) as f64;
        let var: f64 = r.iter().map(|x| (x - mean).powi(2)).sum();
        let lag: f64 = r.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
        let durbin_watson = if ss > 0.0 { dw_num / ss } else { f64::NAN };
        let lag1_autocorrelation = if var > 0.0 { lag / var } else { f64::NAN };
        let signs: Vec<bool> = r.iter().filter(|x| **x != 0.0).map(|x| *x > 0.0).collect();
        let n1 = signs.iter().filter(|s| **s).count() as f64;
        let n2 = signs.len() as f64 - n1;
        let runs = if signs.is_empty() {
            0
        } else {
            1 + signs.windows(2).filter(|w| w[0] != w[1]).count()
        };
        let nn = n1 + n2;
        let runs_expected = if nn > 0.0 { 2.0 * n1 * n2 / nn + 1.0 } else { 0.0 };
        let v = if nn > 1.0 {
            2.0 * n1 * n2 * (2.0 * n1 * n2 - nn) / (nn * nn * (nn - 1.0))
        } else {
            0.0
        };
        let runs_z = if v > 0.0 {
            (runs as f64 - runs_expected) / v.sqrt()
        } else {
            0.0
        };
        let passed = runs_z.abs() <= 3.0 && (1.0..=3.0).contains(&durbin_watson);
        Self {
            durbin_watson,
            lag1_autocorrelation,
            runs,
            runs_expected,
            runs_z,
            passed,
        }
    }

    /// The warning to report when the check fails.
    pub fn warning(&self) -> Option<String> {
        (!self.passed).then(|| {
            format!(
                "residuals are not independent noise (Durbin-Watson {:.2}, lag-1 autocorrelation {:.2}, runs z {:.1}): \
                 the model does not follow the data in shape (model-form error), and the 95 % intervals, which assume \
                 independent noise, understate the uncertainty",
                self.durbin_watson, self.lag1_autocorrelation, self.runs_z
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_tables() {
        // Standard t tables (e.g. NIST/SEMATECH e-Handbook 1.3.6.7.2), two-sided 95 %.
        for (nu, t) in [
            (1.0, 12.706_204_7),
            (2.0, 4.302_652_7),
            (5.0, 2.570_581_8),
            (30.0, 2.042_272_5),
        ] {
            assert!((student_t_quantile(0.975, nu) - t).abs() < 1e-6, "{nu}");
        }
        // Large nu: the normal quantile 1.959964.
        assert!((student_t_quantile(0.975, 1e7) - 1.959_964).abs() < 1e-5);
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
    }

    #[test]
    fn residual_checks_tell_noise_from_shape() {
        let mut rng = crate::fit::synthetic::Rng::new(7);
        let noise: Vec<f64> = (0..400).map(|_| rng.normal()).collect();
        assert!(ResidualCheck::of(&noise).passed);
        let shape: Vec<f64> = (0..400).map(|i| (i as f64 / 60.0).sin()).collect();
        let c = ResidualCheck::of(&shape);
        assert!(!c.passed && c.durbin_watson < 0.1 && c.warning().is_some());
    }
}
