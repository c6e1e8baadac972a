//! The transient responses of the reduction by rational Krylov projection of the FEM system,
//! solved exactly in time (the default `[step] method = "krylov"`; PHYSICS.md 7.2).
//!
//! The body is linear (constant properties at the reference temperature), so its semi-discrete
//! FEM system with every terminal's film is
//!
//! ```text
//! M u' = −A u + B T(t),   A = K + Σ_m h_m ∫ N Nᵀ dA_m,   B = [b_1 … b_N],  b_m = h_m ∫ N dA_m
//! q_m(t) = h_m A_m T_m(t) − b_mᵀ u          (heat into the body through terminal m)
//! ```
//!
//! with `u` and `T` deviations from the uniform reference temperature (a steady state). The
//! responses live in a small subspace: `V` spans, for every input column, the steady field
//! `A⁻¹B` and its moments `(A⁻¹M)ᵏA⁻¹B` (the long times), and the shifted solves
//! `(A + sM)⁻¹B`, `(A + sM)⁻¹M(A + sM)⁻¹B` at `s = 1/τ` for three `τ` from the record's end
//! down to 1e-3 of it (the short times), M-orthonormalised. Galerkin projection
//! keeps the reduced operators symmetric positive definite (stable, no spurious modes), and
//! because `A⁻¹B` is in the span, the reduced steady response is the FEM one exactly and the
//! constant field (`A⁻¹B·1 = 1`) is too, so the reduced model conserves energy to round-off.
//! The reduced system `Λ, P` (Ritz values and input weights) is then integrated exactly for
//! piecewise-linear terminal temperatures: no time-step error at all, where Crank–Nicolson's
//! 30 steps a decade err by about 1e-3.
//!
//! Cost: three numeric factorizations (Crank–Nicolson's graded stretches take five) and 2 block
//! solves per shift (instead of 30 steps per stretch); the film factorization serves `s = 0`. The error of the
//! projection is estimated by comparing the result with that of the basis without its second
//! shifted blocks (a poorer model); the estimate is reported and checked in the tests against
//! Crank–Nicolson refined in time.

use super::network::Input;
use super::response::{Body, FilmSystem, Transient};
use super::ReduceError;
use crate::fem::linsolve::Solver;
use crate::fem::{FemError, Progress};
use faer::Mat;
use std::time::Instant;

/// Shifts `s = 1/τ`, `τ` log-spaced from the record's end down to [`SHIFT_SPAN_DECADES`]
/// decades below it (the PHYSICS.md 7.2 metric's range). Measured on the shipped manifold
/// (5,632 nodes, 9 terminals): 3 shifts over 3 decades differ from 5 over 4 by 3.8e-6 of the
/// largest absorbed heat, 4 over 3 by 1.9e-6; Crank–Nicolson's 30 steps a decade by 5e-3.
const SHIFTS: usize = 3;
/// See [`SHIFTS`].
const SHIFT_SPAN_DECADES: f64 = 3.0;
/// Moments of the steady (`s = 0`) solve kept: the field and two moments.
const STEADY_MOMENTS: usize = 3;
/// Block solves per shift: `(A + sM)⁻¹B` and `(A + sM)⁻¹M(A + sM)⁻¹B`.
const SHIFT_DEPTH: usize = 2;
/// A vector whose M-norm falls below this share of its norm before orthogonalisation is
/// already in the span (deflated).
const DEFLATION: f64 = 1e-9;

/// The reduced model: Ritz values `λ_k` (1/s) and, per Ritz vector, the weights `P[k][m]` of
/// terminal m (W/K per unit of the modal coordinate) and of the stored energy.
struct Reduced {
    lambda: Vec<f64>,
    p: Vec<Vec<f64>>,
    stored: Vec<f64>,
}

/// The M-orthonormal basis, in the order its vectors were added (a leading part of it is a
/// basis of its own).
struct Basis {
    v: Vec<Vec<f64>>,
    /// How many of the leading vectors make the coarser model of the error estimate.
    coarse: usize,
}

impl<'m> Body<'m> {
    /// Transient absorbed heat of `inputs` with the given films, as [`Body::transient`] but by
    /// the rational Krylov projection of this module, recorded at `times` (s, increasing,
    /// starting at 0). `film` is the factorized film operator when `films` are the terminals'
    /// own films (its factorization then serves the steady moments).
    pub fn transient_krylov(
        &self,
        inputs: &[Input],
        films: &[f64],
        fluid: &[Vec<f64>],
        times: &[f64],
        film: Option<FilmSystem>,
        progress: &mut dyn Progress,
    ) -> Result<Transient, ReduceError> {
        let t0 = Instant::now();
        let t_end = times.last().copied().unwrap_or(0.0);
        if !(t_end > 0.0) || times[0] != 0.0 || times.windows(2).any(|w| !(w[1] > w[0])) {
            return Err(ReduceError::Fit(
                "the transient record must start at 0 s and increase".into(),
            ));
        }
        let nt = self.terminals.len();
        let active: Vec<usize> = (0..nt).filter(|&m| films[m] > 0.0).collect();
        if active.is_empty() {
            return Err(ReduceError::Fit(
                "no terminal has a film: the body has no transient".into(),
            ));
        }
        let before = self.numeric_factorizations.get();
        let ops = self.operators(films);
        let n = self.disc.mesh.nodes.len();
        // film loads b_m of the active terminals: the block of right-hand sides (n x nb)
        let mut b = vec![0.0; n * active.len()];
        for (j, &m) in active.iter().enumerate() {
            self.disc
                .add_surface_load(self.terminals[m].group, films[m], &mut b[j * n..(j + 1) * n]);
        }
        let basis = self.krylov_basis(&b, active.len(), t_end, &ops, film, progress)?;
        let (a, mass) = ops;
        let projection = self.projection(&basis.v, &a, &mass, &b, active.len());
        let full = projection.model(basis.v.len())?;
        let coarse = projection.model(basis.coarse)?;
        let mut absorbed = Vec::with_capacity(inputs.len());
        let mut tails = Vec::with_capacity(inputs.len());
        let mut residual: f64 = 0.0;
        let mut estimate: f64 = 0.0;
        for inp in inputs {
            let r = march(&full, inp, &active, nt, fluid, times);
            let c = march(&coarse, inp, &active, nt, fluid, times);
            let scale = r.absorbed.iter().flatten().fold(0.0f64, |x, v| x.max(v.abs()));
            if scale > 0.0 {
                let diff = r
                    .absorbed
                    .iter()
                    .flatten()
                    .zip(c.absorbed.iter().flatten())
                    .fold(0.0f64, |x, (p, q)| x.max((p - q).abs()));
                estimate = estimate.max(diff / scale);
            }
            residual = residual.max(r.energy_residual_relative);
            absorbed.push(r.absorbed);
            tails.push(r.tail);
        }
        let lambda_min = full.lambda.iter().copied().fold(f64::INFINITY, f64::min);
        progress.end();
        Ok(Transient {
            time_s: times.to_vec(),
            absorbed_j: absorbed,
            tail_j: tails,
            tail_time_constant_s: vec![1.0 / lambda_min; inputs.len()],
            energy_residual_relative: residual,
            numeric_factorizations: self.numeric_factorizations.get() - before,
            wall_s: t0.elapsed().as_secs_f64(),
            reduction_error_estimate: Some(estimate),
            basis_size: Some(basis.v.len()),
        })
    }

    /// The M-orthonormal rational Krylov basis (see the module documentation), coarse part
    /// first: the steady moments and the first shifted block of every shift, then the second
    /// shifted blocks.
    fn krylov_basis(
        &self,
        b: &[f64],
        nb: usize,
        t_end: f64,
        (a, mass): &(Vec<f64>, Vec<f64>),
        film: Option<FilmSystem>,
        progress: &mut dyn Progress,
    ) -> Result<Basis, ReduceError> {
        let n = self.disc.mesh.nodes.len();
        progress.begin(
            "transient (Krylov)",
            (STEADY_MOMENTS + SHIFTS * SHIFT_DEPTH) as u64,
        );
        let (mut solver, steady) = match film {
            Some(f) => (f.solver, f.factor),
            None => {
                let mut s =
                    Solver::new(self.disc.pattern.clone(), self.linear.clone()).map_err(FemError::from)?;
                let f = s.factor(a).map_err(FemError::from)?;
                self.count(1);
                (s, f)
            }
        };
        let mut basis = Basis {
            v: Vec::new(),
            coarse: 0,
        };
        let mut mv = vec![0.0; n];
        // s = 0: the steady fields and their moments
        let mut x = b.to_vec();
        solver.solve(&steady, &mut x, nb, None).map_err(FemError::from)?;
        progress.advance(1);
        self.add_block(&mut basis, &x, nb, mass, &mut mv);
        for _ in 1..STEADY_MOMENTS {
            let mut y = self.mass_times(mass, &x, nb);
            solver.solve(&steady, &mut y, nb, None).map_err(FemError::from)?;
            progress.advance(1);
            self.add_block(&mut basis, &y, nb, mass, &mut mv);
            x = y;
        }
        // the film factor is done with: free it before the shifted ones
        drop(steady);
        // shifted solves, one factorization per decade
        let mut second = Vec::new();
        let mut shifted = a.to_vec();
        for d in 0..SHIFTS {
            let tau = t_end * 10f64.powf(-SHIFT_SPAN_DECADES * d as f64 / (SHIFTS - 1) as f64);
            let s = 1.0 / tau;
            for k in 0..a.len() {
                shifted[k] = a[k] + s * mass[k];
            }
            let f = solver.factor(&shifted).map_err(FemError::from)?;
            self.count(1);
            let mut x = b.to_vec();
            solver.solve(&f, &mut x, nb, None).map_err(FemError::from)?;
            progress.advance(1);
            self.add_block(&mut basis, &x, nb, mass, &mut mv);
            let mut y = self.mass_times(mass, &x, nb);
            solver.solve(&f, &mut y, nb, None).map_err(FemError::from)?;
            progress.advance(1);
            second.push(y);
        }
        basis.coarse = basis.v.len();
        for y in &second {
            self.add_block(&mut basis, y, nb, mass, &mut mv);
        }
        Ok(basis)
    }

    /// `M X` for a block of `nb` columns (column-major).
    fn mass_times(&self, mass: &[f64], x: &[f64], nb: usize) -> Vec<f64> {
        let n = self.disc.mesh.nodes.len();
        let mut y = vec![0.0; n * nb];
        for j in 0..nb {
            self.disc
                .pattern
                .matvec(mass, &x[j * n..(j + 1) * n], &mut y[j * n..(j + 1) * n]);
        }
        y
    }

    /// M-orthonormalise the columns of `block` (n x nb, column-major) against the basis and
    /// each other (classical Gram–Schmidt, twice), dropping those already in the span.
    fn add_block(&self, basis: &mut Basis, block: &[f64], nb: usize, mass: &[f64], mv: &mut [f64]) {
        let n = self.disc.mesh.nodes.len();
        for j in 0..nb {
            let mut v = block[j * n..(j + 1) * n].to_vec();
            self.disc.pattern.matvec(mass, &v, mv);
            let norm0 = dot(&v, mv).max(0.0).sqrt();
            if !(norm0 > 0.0) {
                continue;
            }
            for _pass in 0..2 {
                self.disc.pattern.matvec(mass, &v, mv);
                let coef: Vec<f64> = basis.v.iter().map(|q| dot(q, mv)).collect();
                for (q, c) in basis.v.iter().zip(&coef) {
                    for (vi, qi) in v.iter_mut().zip(q) {
                        *vi -= c * qi;
                    }
                }
            }
            self.disc.pattern.matvec(mass, &v, mv);
            let norm = dot(&v, mv).max(0.0).sqrt();
            if norm > DEFLATION * norm0 {
                v.iter_mut().for_each(|x| *x /= norm);
                basis.v.push(v);
            }
        }
    }

    /// The projection of the operators on the basis: `VᵀAV`, the film loads `b_mᵀV` (the `nb`
    /// columns of `b`) and `(M1)ᵀV` (the stored energy).
    fn projection(&self, v: &[Vec<f64>], a: &[f64], mass: &[f64], b: &[f64], nb: usize) -> Projection {
        let n = self.disc.mesh.nodes.len();
        let r = v.len();
        let mut av = vec![0.0; n];
        let mut ar = Mat::<f64>::zeros(r, r);
        for j in 0..r {
            self.disc.pattern.matvec(a, &v[j], &mut av);
            for i in 0..=j {
                let x = dot(&v[i], &av);
                ar[(i, j)] = x;
                ar[(j, i)] = x;
            }
        }
        let bv = (0..nb)
            .map(|j| {
                let load = &b[j * n..(j + 1) * n];
                v.iter().map(|q| dot(load, q)).collect()
            })
            .collect();
        let mut m1 = vec![0.0; n];
        self.disc.pattern.matvec(mass, &vec![1.0; n], &mut m1);
        let ev = v.iter().map(|q| dot(&m1, q)).collect();
        Projection { ar, bv, ev }
    }
}

/// [`Body::projection`]'s result.
struct Projection {
    ar: Mat<f64>,
    bv: Vec<Vec<f64>>,
    ev: Vec<f64>,
}

impl Projection {
    /// The reduced model on the first `r` basis vectors (a leading part of the basis is a basis
    /// of its own): the eigenpairs of `A_r`, and the terminal and stored-energy weights in the
    /// Ritz coordinates.
    fn model(&self, r: usize) -> Result<Reduced, ReduceError> {
        let ar = self.ar.submatrix(0, 0, r, r).to_owned();
        let (lambda, w) = crate::linalg::sym_eigen(&ar).map_err(|e| ReduceError::Fit(e.to_string()))?;
        if lambda.iter().any(|&l| !(l > 0.0)) {
            return Err(ReduceError::Fit(format!(
                "the reduced film operator is not positive definite (smallest Ritz value {:e})",
                lambda[0]
            )));
        }
        let p = (0..r)
            .map(|k| {
                self.bv
                    .iter()
                    .map(|b| (0..r).map(|i| w[(i, k)] * b[i]).sum())
                    .collect()
            })
            .collect();
        let stored = (0..r)
            .map(|k| (0..r).map(|i| w[(i, k)] * self.ev[i]).sum())
            .collect();
        Ok(Reduced { lambda, p, stored })
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// One input's response of a reduced model on `times`.
struct Response {
    /// `[terminal][k]` cumulative absorbed heat (J).
    absorbed: Vec<Vec<f64>>,
    /// Heat still to be absorbed after the record, per terminal (J).
    tail: Vec<f64>,
    energy_residual_relative: f64,
}

/// Terminal m's temperature deviation just after `t` (its steps act at their time).
fn right_value(inp: &Input, m: usize, t: f64) -> f64 {
    inp.value(m, t)
}

/// ... and just before `t`.
fn left_value(inp: &Input, m: usize, t: f64) -> f64 {
    match inp.per_terminal[m].first() {
        Some(&(t0, _)) if t <= t0 => 0.0,
        _ => inp.value(m, t),
    }
}

/// `(1 − e^{−x})/x` and `(x − (1 − e^{−x}))/x²` for x ≥ 0, without cancellation.
fn phi(x: f64) -> (f64, f64) {
    if x < 1e-4 {
        (1.0 - x / 2.0 + x * x / 6.0, 0.5 - x / 6.0 + x * x / 24.0)
    } else {
        let e = -(-x).exp_m1();
        (e / x, (x - e) / (x * x))
    }
}

/// The exact response of the reduced model to an input whose terminal temperatures are
/// piecewise linear (steps at their first points): per Ritz mode, the deviation from the
/// quasi-steady state `d = z − g/λ` obeys `d' = −λd − g'/λ` and is integrated exactly between
/// breakpoints; `E_m = −Σ_k P_km ∫d_k`.
fn march(
    red: &Reduced,
    inp: &Input,
    active: &[usize],
    nt: usize,
    fluid: &[Vec<f64>],
    times: &[f64],
) -> Response {
    let r = red.lambda.len();
    let mut events: Vec<f64> = times.to_vec();
    for p in &inp.per_terminal {
        events.extend(
            p.iter()
                .map(|q| q.0)
                .filter(|&t| t >= 0.0 && t <= times[times.len() - 1]),
        );
    }
    events.sort_by(f64::total_cmp);
    events.dedup();
    let g_of = |temps: &dyn Fn(usize) -> f64| -> Vec<f64> {
        (0..r)
            .map(|k| {
                active
                    .iter()
                    .enumerate()
                    .map(|(j, &m)| red.p[k][j] * temps(m))
                    .sum()
            })
            .collect()
    };
    let mut d = vec![0.0; r];
    let mut integral = vec![0.0; r];
    let mut q0_integral = vec![0.0; nt];
    let mut throughput = 0.0;
    let mut absorbed = vec![Vec::with_capacity(times.len()); nt];
    let mut next_out = 0;
    let record = |integral: &[f64], absorbed: &mut Vec<Vec<f64>>| {
        for (j, &m) in active.iter().enumerate() {
            absorbed[m].push(-(0..r).map(|k| red.p[k][j] * integral[k]).sum::<f64>());
        }
        for (m, col) in absorbed.iter_mut().enumerate() {
            if !active.contains(&m) {
                col.push(0.0);
            }
        }
    };
    for (e, &t) in events.iter().enumerate() {
        // jumps at t: z is continuous, g jumps, so d jumps by −Δg/λ
        let jump = g_of(&|m| right_value(inp, m, t) - left_value(inp, m, t));
        for k in 0..r {
            d[k] -= jump[k] / red.lambda[k];
        }
        if next_out < times.len() && times[next_out] == t {
            record(&integral, &mut absorbed);
            next_out += 1;
        }
        let Some(&t1) = events.get(e + 1) else {
            break;
        };
        let tau = t1 - t;
        let slope = g_of(&|m| (left_value(inp, m, t1) - right_value(inp, m, t)) / tau);
        for k in 0..r {
            let l = red.lambda[k];
            let x = l * tau;
            let (p1, p2) = phi(x);
            let s = slope[k] / l;
            // ∫_0^τ d = d0 τ φ1 − (s/λ) τ² φ2;  d(τ) = d0 e^{−x} − (s/λ) x φ1
            integral[k] += d[k] * tau * p1 - s / l * x * tau * p2;
            d[k] = d[k] * (-x).exp() - s / l * x * p1;
        }
        // the quasi-steady heat flows are linear in the temperatures: exact trapezoid
        for m in 0..nt {
            let qa: f64 = (0..nt).map(|i| fluid[m][i] * right_value(inp, i, t)).sum();
            let qb: f64 = (0..nt).map(|i| fluid[m][i] * left_value(inp, i, t1)).sum();
            q0_integral[m] += 0.5 * (qa + qb) * tau;
            throughput += 0.5 * (qa.abs() + qb.abs()) * tau;
        }
    }
    let tail: Vec<f64> = (0..nt)
        .map(|m| match active.iter().position(|&x| x == m) {
            Some(j) => -(0..r).map(|k| red.p[k][j] * d[k] / red.lambda[k]).sum::<f64>(),
            None => 0.0,
        })
        .collect();
    // energy: stored = Σ_k s_k z_k with z = d + g/λ, against the heat in, Σ_m ∫q_m
    let t_last = times[times.len() - 1];
    let g_end = g_of(&|m| right_value(inp, m, t_last));
    let stored: f64 = (0..r)
        .map(|k| red.stored[k] * (d[k] + g_end[k] / red.lambda[k]))
        .sum();
    let heat_in: f64 = (0..nt)
        .map(|m| q0_integral[m] + absorbed[m].last().copied().unwrap_or(0.0))
        .sum();
    let scale = throughput.max(stored.abs()).max(heat_in.abs());
    let energy_residual_relative = if scale > 0.0 {
        (stored - heat_in).abs() / scale
    } else {
        0.0
    };
    Response {
        absorbed,
        tail,
        energy_residual_relative,
    }
}
