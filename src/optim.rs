//! Optimizers for the reductions and fits: non-negative least squares (Lawson–Hanson) and a
//! Levenberg–Marquardt solver for small nonlinear least-squares problems.
//!
//! LM minimises `½‖r(x)‖²` with steps `(JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr` (Marquardt scaling), with
//! a forward-difference Jacobian. Positive parameters are handled by the caller, by fitting
//! their logarithms. A run that stops on the iteration limit reports `converged = false`;
//! callers treat that as an error, never as a result.
//!
//! ```
//! // Fit y = a exp(b t) to exact data.
//! let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.1).collect();
//! let y: Vec<f64> = t.iter().map(|t| 2.0 * (-1.5 * t).exp()).collect();
//! let r = lumpkit::optim::levenberg_marquardt(
//!     |p: &[f64], out: &mut [f64]| { for i in 0..t.len() { out[i] = p[0] * (p[1] * t[i]).exp() - y[i]; } Ok::<(), ()>(()) },
//!     &[1.0, -1.0], t.len(), &Default::default()).unwrap();
//! assert!(r.converged && (r.x[0] - 2.0).abs() < 1e-8 && (r.x[1] + 1.5).abs() < 1e-8);
//! ```

use crate::linalg;
use faer::Mat;

/// Options of Levenberg–Marquardt.
#[derive(Debug, Clone)]
pub struct LmOptions {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when the relative cost reduction of an accepted step is below this.
    pub cost_tolerance: f64,
    /// Stop when the step is below this relative to the parameters.
    pub step_tolerance: f64,
    /// Stop when the RMS residual is below this (an exact fit).
    pub residual_tolerance: f64,
    /// Stop when the scaled gradient is below this.
    pub gradient_tolerance: f64,
    /// Initial damping.
    pub initial_damping: f64,
    /// Relative forward-difference step.
    pub difference_step: f64,
    /// Stagnation test (0 = off): stop, as converged, when the cost fell by less than
    /// `stall_tolerance` (relative) over the last `stall_window` iterations. For large
    /// problems whose last digits cost hundreds of iterations and change nothing that matters.
    pub stall_window: usize,
    /// Relative cost decrease of the stagnation test.
    pub stall_tolerance: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 300,
            cost_tolerance: 1e-12,
            step_tolerance: 1e-10,
            residual_tolerance: 1e-9,
            gradient_tolerance: 1e-12,
            initial_damping: 1e-3,
            difference_step: 1e-7,
            stall_window: 0,
            stall_tolerance: 1e-4,
        }
    }
}

/// Result of Levenberg–Marquardt.
#[derive(Debug, Clone)]
pub struct LmResult {
    /// Parameters at the end.
    pub x: Vec<f64>,
    /// Residuals at `x`.
    pub residuals: Vec<f64>,
    /// ½‖r‖².
    pub cost: f64,
    /// Jacobian at `x` (m x n).
    pub jacobian: Mat<f64>,
    /// Iterations.
    pub iterations: usize,
    /// Residual evaluations.
    pub evaluations: usize,
    /// True when a convergence test was met (not the iteration limit).
    pub converged: bool,
    /// Which test stopped it.
    pub reason: &'static str,
}

fn cost(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|x| x * x).sum::<f64>()
}

/// Forward-difference Jacobian of `f` at `x` (residuals `r` there) into `jac`; returns the
/// number of evaluations.
fn forward_jacobian<E, F>(
    f: &mut F,
    x: &[f64],
    r: &[f64],
    rp: &mut [f64],
    jac: &mut Mat<f64>,
    step: f64,
) -> Result<usize, E>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), E>,
{
    let mut xp = x.to_vec();
    for j in 0..x.len() {
        let h = step * x[j].abs().max(1e-3);
        xp[j] = x[j] + h;
        f(&xp, rp)?;
        xp[j] = x[j];
        for i in 0..r.len() {
            jac[(i, j)] = (rp[i] - r[i]) / h;
        }
    }
    Ok(x.len())
}

/// Minimise `½‖r(x)‖²`; `f(x, r)` fills the `m` residuals.
pub fn levenberg_marquardt<E, F>(mut f: F, x0: &[f64], m: usize, opts: &LmOptions) -> Result<LmResult, E>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), E>,
{
    let step = opts.difference_step;
    let mut rp = vec![0.0; m];
    // The Jacobian and the trial points share `f`: route both through one cell.
    let f = std::cell::RefCell::new(&mut f);
    lm_core(
        |x: &[f64], r: &mut [f64]| (f.borrow_mut())(x, r),
        |x: &[f64], r: &[f64], jac: &mut Mat<f64>| {
            forward_jacobian(&mut *f.borrow_mut(), x, r, &mut rp, jac, step)
        },
        x0,
        m,
        opts,
    )
}

/// Jacobian columns computed by one thread: (column index, values).
type Columns = Vec<(usize, Vec<f64>)>;

/// As [`levenberg_marquardt`], with the Jacobian's columns evaluated on `threads` threads
/// (`f` must then be shareable between threads).
pub fn levenberg_marquardt_parallel<E, F>(
    f: F,
    x0: &[f64],
    m: usize,
    opts: &LmOptions,
    threads: usize,
) -> Result<LmResult, E>
where
    F: Fn(&[f64], &mut [f64]) -> Result<(), E> + Sync,
    E: Send,
{
    let step = opts.difference_step;
    let threads = threads.max(1);
    let jac_fn = |x: &[f64], r: &[f64], jac: &mut Mat<f64>| -> Result<usize, E> {
        let n = x.len();
        let cols: Vec<Result<Columns, E>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    let f = &f;
                    s.spawn(move || {
                        let mut out = Vec::new();
                        let mut xp = x.to_vec();
                        let mut rp = vec![0.0; r.len()];
                        for j in (t..n).step_by(threads) {
                            let h = step * x[j].abs().max(1e-3);
                            xp[j] = x[j] + h;
                            f(&xp, &mut rp)?;
                            xp[j] = x[j];
                            out.push((j, rp.iter().zip(r).map(|(a, b)| (a - b) / h).collect()));
                        }
                        Ok(out)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect()
        });
        for c in cols {
            for (j, col) in c? {
                for (i, v) in col.into_iter().enumerate() {
                    jac[(i, j)] = v;
                }
            }
        }
        Ok(n)
    };
    lm_core(&f, jac_fn, x0, m, opts)
}

fn lm_core<E, F, J>(mut f: F, mut jacobian: J, x0: &[f64], m: usize, opts: &LmOptions) -> Result<LmResult, E>
where
    F: FnMut(&[f64], &mut [f64]) -> Result<(), E>,
    J: FnMut(&[f64], &[f64], &mut Mat<f64>) -> Result<usize, E>,
{
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut r = vec![0.0; m];
    f(&x, &mut r)?;
    let mut evaluations = 1;
    let mut c = cost(&r);
    let mut lambda = opts.initial_damping;
    let mut jac = Mat::<f64>::zeros(m, n);
    let mut rp = vec![0.0; m];
    let mut reason = "iteration limit";
    let mut converged = false;
    let mut iterations = 0;
    let mut need_jacobian = true;
    let mut small_steps = 0;
    let mut history: Vec<f64> = Vec::new();
    while iterations < opts.max_iterations {
        iterations += 1;
        history.push(c);
        if opts.stall_window > 0 && history.len() > opts.stall_window {
            let old = history[history.len() - 1 - opts.stall_window];
            if old - c <= opts.stall_tolerance * old {
                reason = "stalled";
                converged = true;
                break;
            }
        }
        if need_jacobian {
            evaluations += jacobian(&x, &r, &mut jac)?;
            need_jacobian = false;
        }
        let jtj = jac.transpose() * &jac;
        let rv = Mat::from_fn(m, 1, |i, _| r[i]);
        let g = jac.transpose() * &rv;
        let gmax = (0..n).map(|j| g[(j, 0)].abs()).fold(0.0, f64::max);
        if gmax <= opts.gradient_tolerance * (1.0 + c) {
            reason = "gradient";
            converged = true;
            break;
        }
        if (2.0 * c / m.max(1) as f64).sqrt() <= opts.residual_tolerance {
            reason = "residual";
            converged = true;
            break;
        }
        let mut accepted = false;
        let dmax = (0..n).map(|j| jtj[(j, j)]).fold(0.0, f64::max);
        for _ in 0..30 {
            let mut a = jtj.clone();
            for j in 0..n {
                // Marquardt scaling, floored so that parameters the residuals ignore stay put.
                a[(j, j)] += lambda * jtj[(j, j)].max(1e-9 * dmax).max(1e-300);
            }
            let neg_g = Mat::from_fn(n, 1, |j, _| -g[(j, 0)]);
            let Ok(delta) = linalg::solve(&a, &neg_g) else {
                lambda *= 10.0;
                continue;
            };
            let xn: Vec<f64> = (0..n).map(|j| x[j] + delta[(j, 0)]).collect();
            evaluations += 1;
            // A trial point where the model cannot be evaluated is a rejected step, not a result.
            let cn = match f(&xn, &mut rp) {
                Ok(()) => cost(&rp),
                Err(_) => f64::INFINITY,
            };
            if cn.is_finite() && cn < c {
                let step = (0..n)
                    .map(|j| delta[(j, 0)].abs() / (x[j].abs() + 1e-12))
                    .fold(0.0, f64::max);
                let rel = (c - cn) / c.max(1e-300);
                x = xn;
                std::mem::swap(&mut r, &mut rp);
                c = cn;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                need_jacobian = true;
                // Three accepted steps in a row that barely lower the cost, at moderate damping:
                // a single tiny step after heavy damping is not convergence.
                if rel < opts.cost_tolerance && lambda < 1.0 {
                    small_steps += 1;
                } else {
                    small_steps = 0;
                }
                if small_steps >= 3 {
                    reason = "cost change";
                    converged = true;
                }
                if step < opts.step_tolerance && lambda < 1.0 {
                    reason = "step size";
                    converged = true;
                }
                break;
            }
            lambda *= 4.0;
            if lambda > 1e16 {
                break;
            }
        }
        if converged {
            break;
        }
        if !accepted {
            // No downhill step at any damping: a (local) minimum to working precision.
            reason = "no further decrease";
            converged = true;
            break;
        }
    }
    if need_jacobian {
        evaluations += jacobian(&x, &r, &mut jac)?;
    }
    Ok(LmResult {
        x,
        residuals: r,
        cost: c,
        jacobian: jac,
        iterations,
        evaluations,
        converged,
        reason,
    })
}

/// Non-negative least squares: minimise ‖A x − b‖ subject to x ≥ 0 (Lawson–Hanson active set).
/// `a` is m x n. Returns x and the residual norm.
pub fn nnls(a: &Mat<f64>, b: &[f64]) -> (Vec<f64>, f64) {
    let (m, n) = (a.nrows(), a.ncols());
    let mut x = vec![0.0; n];
    let mut passive = vec![false; n];
    let tol = 1e-12 * (0..m).map(|i| b[i].abs()).fold(1.0, f64::max);
    let resid = |x: &[f64]| -> Vec<f64> {
        (0..m)
            .map(|i| b[i] - (0..n).map(|j| a[(i, j)] * x[j]).sum::<f64>())
            .collect()
    };
    for _outer in 0..3 * n + 10 {
        let r = resid(&x);
        let w: Vec<f64> = (0..n).map(|j| (0..m).map(|i| a[(i, j)] * r[i]).sum()).collect();
        let cand = (0..n)
            .filter(|&j| !passive[j] && w[j] > tol)
            .max_by(|&p, &q| w[p].total_cmp(&w[q]));
        let Some(jmax) = cand else { break };
        passive[jmax] = true;
        for _inner in 0..3 * n + 10 {
            let idx: Vec<usize> = (0..n).filter(|&j| passive[j]).collect();
            let ap = Mat::from_fn(m, idx.len(), |i, k| a[(i, idx[k])]);
            let atb = ap.transpose() * Mat::from_fn(m, 1, |i, _| b[i]);
            let ata = ap.transpose() * &ap;
            let Ok(z) = linalg::solve(&ata, &atb) else { break };
            if (0..idx.len()).all(|k| z[(k, 0)] > 0.0) {
                for (k, &j) in idx.iter().enumerate() {
                    x[j] = z[(k, 0)];
                }
                break;
            }
            // Step back to the feasible boundary.
            let mut alpha = 1.0f64;
            for (k, &j) in idx.iter().enumerate() {
                if z[(k, 0)] <= 0.0 {
                    alpha = alpha.min(x[j] / (x[j] - z[(k, 0)]));
                }
            }
            for (k, &j) in idx.iter().enumerate() {
                x[j] += alpha * (z[(k, 0)] - x[j]);
                if x[j] <= 1e-15 {
                    x[j] = 0.0;
                    passive[j] = false;
                }
            }
        }
    }
    let r = resid(&x);
    (x, r.iter().map(|v| v * v).sum::<f64>().sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nnls_matches_unconstrained_when_interior_and_clips_otherwise() {
        // x = [1, 2] fits exactly.
        let a = linalg::from_rows(&[vec![1.0, 0.0], vec![0.0, 1.0], vec![1.0, 1.0]]);
        let (x, r) = nnls(&a, &[1.0, 2.0, 3.0]);
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12 && r < 1e-12);
        // Unconstrained optimum has x1 < 0: NNLS sets it to 0 (Lawson & Hanson, ch. 23).
        let (x, _) = nnls(&a, &[1.0, -2.0, -1.0]);
        assert!(x[1] == 0.0 && (x[0] - 0.0).abs() < 1e-12, "{x:?}");
    }

    #[test]
    fn lm_fits_rosenbrock_residuals() {
        let r = levenberg_marquardt(
            |p: &[f64], out: &mut [f64]| {
                out[0] = 10.0 * (p[1] - p[0] * p[0]);
                out[1] = 1.0 - p[0];
                Ok::<(), ()>(())
            },
            &[-1.2, 1.0],
            2,
            &LmOptions::default(),
        )
        .unwrap();
        assert!(r.converged);
        assert!(
            (r.x[0] - 1.0).abs() < 1e-6 && (r.x[1] - 1.0).abs() < 1e-6,
            "{:?}",
            r.x
        );
    }
}
