//! Variable-order, variable-step BDF integrator (orders 1–5) for stiff systems with algebraic
//! equations and quadratures:
//!
//! ```text
//! M y' = f(t, y)      M = diag(m_i), m_i ∈ {0, 1}   (0: an algebraic equation 0 = f_i)
//! q'   = g(t, y)      quadratures (ledger terms): integrated with the same formula, never in the
//!                     Newton system and never in the error test
//! ```
//!
//! The method is the quasi-constant-step BDF of Shampine and Reichelt (the MATLAB `ode15s` /
//! SciPy `BDF` family) with κ = 0 (plain BDF): the history is a table of backward differences
//! `D`, rescaled when the step changes; each step solves `M (ψ + d) = c f(t, y_pred + d)`,
//! `c = h/α_k`, by a simplified Newton iteration with a finite-difference Jacobian (column
//! groups from the system's sparsity pattern) that is re-evaluated only when Newton stalls; the
//! local error is `C_k d`. Order and step follow the usual `k − 1, k, k + 1` comparison.
//!
//! Within one Newton attempt the iteration matrix gets Broyden's secant update along every
//! correction so far (`Bdf::broyden_correction`): the Jacobian is taken at the predictor, and
//! where a flow law bends inside one correction (a compensated pump's stroke, a tube near its
//! laminar-turbulent transition) the plain iteration stalls at rates of 0.5-1 although the
//! Jacobian was right where it was taken. Measured with `perf stat -e instructions`: TVC
//! golden 12.3 -> 11.6 G (4,635 -> 4,338 steps), bench_excavator 104.7 -> 97.4 G, TVC mission
//! with the tubes' flows as unknowns 42.7 -> 40.7 G; bench_network 172.4 -> 181.8 G before the
//! tubes' flows were unknowns (its Newton rarely fails). `LUMPKIT_BROYDEN=0` turns it off.
//!
//! Because the update of every component is the same linear combination of its history and
//! `c f`, any linear invariant of `f` (a conserved total mass or energy, whose rate is the sum of
//! quadratures) is kept by the discrete solution up to Newton's convergence: that is how the
//! energy ledger closes (PHYSICS.md 1.6). Where the quadratures are taken at an accepted step
//! `y = y_k + δ` (the last Newton iterate `y_k` and its correction δ), `LUMPKIT_QUADRATURE`:
//! - `linear` (the default): `g(y_k)` from the evaluation that gave `f(y_k)`, plus
//!   `∂g/∂z · E⁻¹δ` with the columns of `∂g/∂z` that the element-wise Jacobian takes with those
//!   of `∂f/∂z` ([`OdeSystem::column_quadrature`]). Newton's accepted `y` solves the BDF
//!   equations with `f` replaced by `f(y_k) + J δ`; with g linearised by the same finite
//!   differences the ledger closes on that model, and the quadratures' own evaluation is saved.
//!   Energy residuals: TVC mission 9.1e-9 -> 4.4e-10, excavator cycle 4.5e-8 -> 1.1e-9, one
//!   `bench_network` loop 3.3e-8 -> 1.3e-7 (Broyden's share, below);
//!   RHS evaluations -22 % (mission), instructions -5 % (mission) to -11 % (loop).
//!   Where the last Jacobian was coloured (no g columns) the step falls back to `solution`.
//!   The correction is weighted by `c_f/c` (the factorization's c over the step's, as the
//!   Newton matrix `M − c_f J` is reused while c moves by up to 30 %): excavator golden
//!   residual 8.5e-8 -> 5.0e-10 with the weight. Broyden's update bends the iteration matrix
//!   along the corrections but leaves `∂g/∂z` as it was: `bench_network` closes to 1.3e-13
//!   with `LUMPKIT_BROYDEN=0` and to 1.3e-7 with it (4.1e-8 with `solution`). The cost of
//!   this mode: the residual no longer measures Newton's error in the energy rows (it closes
//!   on the linearised model whatever that error is); `solution` still does.
//! - `solution`: an evaluation of their own at `y`, which leaves the second-order remainder
//!   of the simplified Newton step in the residual (the previous default).
//! - `iterate` (also `LUMPKIT_QUAD_ITERATE=1`, an earlier default): `g(y_k)` alone, which
//!   misses `c ∇G·δ`, first order in δ: on the excavator golden run the residual became a
//!   random walk of about 0.2 J per output interval (0.02 J at the solution) whose end landed
//!   anywhere from 4e-8 to 1.7e-6 of the throughput as round-off moved the steps (PHYSICS.md
//!   1.6's bound is 1e-6).
//!
//! Dense output (the interpolating polynomial of the last step) gives results at any time, so
//! the output interval never changes the solution, and locates state events.

use crate::network::static_lu::StaticLu;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu as SparseLu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::Mat;

/// Newton corrections below this share of the tolerance count as converged even when they stop
/// shrinking (round-off floor).
const NEWTON_FLOOR: f64 = 0.05;
/// Highest BDF order.
pub const MAX_ORDER: usize = 5;
/// Newton iterations per attempt. The rate test stops a diverging or slowly contracting
/// iteration long before this (it predicts the correction after the remaining iterations), so
/// the limit only decides how long a steadily contracting one may go on before the step is
/// given up and h halved; 4 gave up on rates of 0.5-0.7 that the TVC's stagnant return lines
/// and compensated pumps produce (session 22). Measured with `perf stat -e instructions`, 4 ->
/// 8 (with the cheaper viscosity and roots of the same commit): TVC nominal mission 80.9 ->
/// 75.1 G (31,172 -> 29,066 steps), TVC golden 13.9 -> 12.3 G, bench_network 181.5 -> 172.6
/// G, bench_excavator 108.5 -> 108.4 G; 6 gave 79.7 G on the mission and 104.5 G on the
/// excavator, 12 no gain over 8 on the golden run.
const NEWTON_MAX_ITER: usize = 8;
/// The iteration count the step-size safety factor is scaled by (see `step_with`): scaled by
/// the new limit instead, it grew from 0.81 to 0.85 at two iterations, and the abs-kink and
/// sine-stop tests of `tests/circuit_features.rs` missed their bounds (2.0e-4 K against
/// 5.2e-5 K).
const SAFETY_ITER: usize = 4;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
/// Bound on the first step after a restart, as a share of `1/d1` (`d1 = ‖M f‖` in error
/// scales per second): the step moves the solution by at most this many error scales (rms).
/// The order-1 error estimate of a step over stiff modes is about `0.32 h d1` (measured at a
/// TVC circulation-pump switch: 0.8 at h = 1.86e-7 s, d1 = 1.34e7 /s), so 0.5 starts near an
/// error of 0.15. Hairer's `h² d2` estimate alone gave 8.3e-6 s there, and six failed
/// attempts with four Jacobians before 1.86e-7 s was accepted. TVC mission 29.23 → 28.36 G
/// instructions (1,672 → 1,368 rejected steps), one `bench_network` loop 0.906 → 0.852 G;
/// shares of 0.25 to 4 measured alike within noise.
const STIFF_FIRST_STEP_SHARE: f64 = 0.5;
/// Largest relative change of `c = h/α` a factorization of `M − cJ` is reused for.
const MAX_FACTOR_C_CHANGE: f64 = 0.3;
/// Above this size the Newton matrix is factored as a sparse matrix.
const DENSE_LIMIT: usize = 160;
/// Largest finite-difference increment of a Jacobian column, as a share of the unknown's error
/// scale. The usual `√ε·|y_j|` can be many error scales: for the mass of a stiff liquid lump it
/// moves the pressure by `√ε·K ≈ 20 Pa` whatever the lump's size, against an error scale of a
/// few Pa, and across the Pa-wide upwind smoothing bands and the `K ṁ|ṁ|` losses of the flow
/// laws (drops of mPa in a still circuit). The secant columns are then off by 1e-4 to 3e-3,
/// which the very stiff Newton matrix (entries ~1e7 in scaled units) turns into a simplified
/// Newton iteration that diverges even with a fresh Jacobian. An increment well inside the
/// scale keeps the columns to the local derivative; the floor keeps it clear of round-off. The
/// columns of a coordinate block ([`OdeSystem::coordinate_map`]) step exactly this share of
/// each coordinate's scale.
const FD_MAX_SCALE_SHARE: f64 = 0.01;
/// Smallest increment, in units of `ε·|y_j|` (round-off floor of the difference quotient).
const FD_MIN_ULPS: f64 = 1e3;

/// A failure inside a right-hand side evaluation (non-physical state, inversion failure).
#[derive(Debug, Clone, PartialEq)]
pub struct EvalError {
    /// What failed, naming the component and the state.
    pub message: String,
}

/// The system the integrator advances.
pub trait OdeSystem {
    /// Number of implicit unknowns (differential and algebraic).
    fn n(&self) -> usize;
    /// Number of quadratures.
    fn n_quadrature(&self) -> usize;
    /// `m_i` of the diagonal mass matrix: 1 for a differential, 0 for an algebraic unknown.
    fn mass(&self) -> &[f64];
    /// Unknowns left out of the local error test and of Newton's convergence test (algebraic
    /// unknowns that follow others, such as a quasi-steady tube's flow; default none). The
    /// finite-difference steps still use their error scales.
    fn error_test_excluded(&self) -> &[usize] {
        &[]
    }
    /// Sparsity of `∂f/∂y`, column by column: `pattern[j]` lists the rows that depend on `y_j`
    /// (the diagonal is always included by the integrator).
    fn pattern(&self) -> &[Vec<usize>];
    /// Error weights: the scale `atol_i + rtol·|y_i|` of each unknown (the system may measure
    /// `|y_i|` in a datum-free way, for example an internal energy by `m c_p T`).
    fn error_scale(&self, y: &[f64], rtol: f64, scale: &mut [f64]);
    /// Map a change `dy` of the unknowns at `y` into the coordinates the error scale measures,
    /// in place: the maps of [`OdeSystem::error_maps`] applied. A liquid lump whose unknowns
    /// are its mass and internal energy measures a change by the pressure and temperature
    /// change it makes: a cooling lump's mass change that keeps its pressure is no error of the
    /// pressure.
    fn error_coordinates(&self, y: &[f64], dy: &mut [f64]) {
        let mut maps = Vec::new();
        self.error_maps(y, &mut maps);
        apply_maps(&maps, dy);
    }
    /// The maps [`OdeSystem::error_coordinates`] applies at `y`, as (first unknown of the
    /// pair, 2×2 map) into `out` (default: none, the unknowns themselves). The integrator takes
    /// them once per Newton attempt and once per accepted step, where the norms of a step
    /// would otherwise each recompute them.
    fn error_maps(&self, _y: &[f64], out: &mut Vec<ErrorMap>) {
        out.clear();
    }
    /// Pairs of unknowns `(j, j + 1)` whose Jacobian is taken along their error coordinates
    /// instead of along the unknowns (default: none). See [`OdeSystem::coordinate_map`].
    fn coordinate_blocks(&self) -> Vec<usize> {
        Vec::new()
    }
    /// The 2×2 map `A` from a change of the pair of unknowns starting at `j` to the change of
    /// its error coordinates at `y` (the map [`OdeSystem::error_coordinates`] applies), or
    /// `None` where it is not defined (the pair then uses its own unknowns).
    ///
    /// Why: a liquid lump of mass m and internal energy U has a pressure `p(m, U)` with
    /// `∂p/∂m ≈ K/m` and `∂p/∂U ≈ αK/(m c_v)`, so every flow it drives has columns of size
    /// `G K/m` in m and in U which cancel to the small `G dp` of a real change. A secant or a
    /// reused column that is off by 0.1 % (a viscosity that moved with the temperature) is then
    /// off by more than the whole change, and the simplified Newton iteration diverges. Columns
    /// taken along `dp` and `dT` carry the flow's real sensitivity, and their errors scale with
    /// the change they describe.
    fn coordinate_map(&self, _y: &[f64], _j: usize) -> Option<[[f64; 2]; 2]> {
        None
    }
    /// `f(t, y)`.
    fn rhs(&mut self, t: f64, y: &[f64], f: &mut [f64]) -> Result<(), EvalError>;
    /// Element-wise finite differences (optional): keep what `f(t, y)` is made of, so that
    /// [`OdeSystem::column_difference`] can answer one column at a time by re-evaluating
    /// only what reads it. Returns false (the default) where the system cannot; the
    /// integrator then perturbs coloured groups of columns through whole evaluations of `f`.
    fn prepare_columns(&mut self, _t: f64, _y: &[f64]) -> Result<bool, EvalError> {
        Ok(false)
    }
    /// After [`OdeSystem::prepare_columns`] returned true: `f` at its `(t, y)`, the value
    /// [`OdeSystem::rhs`] gives there (default: not kept).
    fn prepared_rhs(&self) -> Option<&[f64]> {
        None
    }
    /// After [`OdeSystem::prepare_columns`] returned true: the change of `f` (pairs of row
    /// and change) when the unknowns of one column move by `delta` (pairs of unknown and
    /// change; several only for a coordinate block).
    fn column_difference(
        &mut self,
        _delta: &[(usize, f64)],
        df: &mut Vec<(usize, f64)>,
    ) -> Result<(), EvalError> {
        df.clear();
        Ok(())
    }
    /// After [`OdeSystem::column_difference`]: the same column's change of `g` (pairs of
    /// quadrature and change, a quadrature possibly more than once), where the system keeps
    /// it (default: not).
    fn column_quadrature(&self) -> Option<&[(usize, f64)]> {
        None
    }
    /// Quadratures that `linear` leaves at the last Newton iterate, without the first-order
    /// correction over the last correction (default: none). For sums of magnitudes (a
    /// ledger's throughput): they need no closure, and their columns do not cancel between
    /// the ends of an internal flow, so they multiply the corrections of unknowns outside the
    /// convergence test (a quasi-steady tube's flow) into large errors.
    fn uncorrected_quadratures(&self) -> Vec<usize> {
        Vec::new()
    }
    /// `g(t, y)`.
    fn quadrature(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> Result<(), EvalError>;
    /// `f` and `g` at once (default: [`OdeSystem::rhs`] then [`OdeSystem::quadrature`]).
    fn rhs_with_quadrature(
        &mut self,
        t: f64,
        y: &[f64],
        f: &mut [f64],
        g: &mut [f64],
    ) -> Result<(), EvalError> {
        self.rhs(t, y, f)?;
        self.quadrature(t, y, g)
    }
    /// Debug output (`LUMPKIT_DEBUG_BDF=steps`, after a Newton failure): what the system knows
    /// about where `f` bends along the correction `dy` from `y` (none by default).
    fn debug_bend(&mut self, _t: f64, _y: &[f64], _dy: &[f64]) {}
    /// Keep the warm starts and caches that evaluations update (the EOS inversion's guesses),
    /// so that debug evaluations at other points can be undone by [`OdeSystem::restore_caches`]
    /// and a debug run follows the trajectory of the plain one (default: nothing to keep).
    fn save_caches(&mut self) {}
    /// Put back what [`OdeSystem::save_caches`] kept.
    fn restore_caches(&mut self) {}
}

/// Integrator settings (numerical knobs; every one has a default).
#[derive(Debug, Clone, PartialEq)]
pub struct BdfSettings {
    /// Relative tolerance.
    pub rtol: f64,
    /// Largest step (s).
    pub max_step_s: f64,
    /// First step (s); `None` picks one from the initial derivative.
    pub first_step_s: Option<f64>,
    /// Highest order used (1–5).
    pub max_order: usize,
    /// Broyden's secant update of the Newton iteration matrix within a Newton attempt
    /// (default: on, unless `LUMPKIT_BROYDEN=0`).
    pub broyden: bool,
    /// Newton's convergence tolerance: the estimated remaining error of the iteration
    /// (`r/(1 − r) |δ|` at contraction rate r) in the weighted norm of the error test, where a
    /// local error of 1 fails a step. `None`: [`default_newton_tol`] (1e-3 at rtol = 1e-6).
    pub newton_tol: Option<f64>,
}

impl Default for BdfSettings {
    fn default() -> Self {
        Self {
            rtol: 1e-6,
            max_step_s: f64::INFINITY,
            first_step_s: None,
            max_order: MAX_ORDER,
            broyden: broyden_on(),
            newton_tol: None,
        }
    }
}

/// Work counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BdfStats {
    /// Accepted steps.
    pub steps: usize,
    /// Rejected steps (error test or Newton failure).
    pub rejected_steps: usize,
    /// Of those, Newton failures.
    pub newton_failures: usize,
    /// Right-hand side evaluations (including those of the Jacobian and those that take the
    /// ledger's quadratures at an accepted solution).
    pub rhs_evaluations: usize,
    /// Jacobian evaluations.
    pub jacobian_evaluations: usize,
    /// Factorizations of the Newton matrix.
    pub factorizations: usize,
    /// Restarts (at discontinuities and events).
    pub restarts: usize,
}

/// Why a step failed for good.
#[derive(Debug, Clone, PartialEq)]
pub enum StepError {
    /// The step fell below the round-off limit at this time.
    StepTooSmall {
        /// Time (s).
        time_s: f64,
        /// Step (s).
        step_s: f64,
    },
    /// The right-hand side failed and no smaller step helped.
    Eval {
        /// Time (s).
        time_s: f64,
        /// The evaluation error.
        error: EvalError,
    },
    /// The Newton matrix is singular.
    Singular {
        /// Time (s).
        time_s: f64,
    },
}

enum Factor {
    /// In [`Jacobian::static_lu`].
    Static,
    Dense(DenseLu),
    Sparse(Box<SparseLu<usize, f64>>),
}

/// A dense LU with partial pivoting, factored and solved on the calling thread: at the sizes
/// of a lumped network (about a hundred unknowns) faer's default all-core parallelism spent a
/// fifth of the excavator's run in thread hand-offs (`sched_yield`), and a sweep's runs, one
/// per core, would contend for the same pool.
struct DenseLu {
    /// `L` (strictly lower, unit diagonal implied) and `U` (upper) in one matrix.
    lu: Mat<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
}

impl DenseLu {
    fn new(mut a: Mat<f64>) -> Self {
        use faer::linalg::lu::partial_pivoting::factor;
        let n = a.nrows();
        let mut perm = vec![0usize; n];
        let mut perm_inv = vec![0usize; n];
        let req = factor::lu_in_place_scratch::<usize, f64>(n, n, faer::Par::Seq, Default::default());
        let mut scratch = faer::dyn_stack::MemBuffer::new(req);
        factor::lu_in_place(
            a.as_mut(),
            &mut perm,
            &mut perm_inv,
            faer::Par::Seq,
            faer::dyn_stack::MemStack::new(&mut scratch),
            Default::default(),
        );
        Self {
            lu: a,
            perm,
            perm_inv,
        }
    }

    fn solve_in_place(&self, b: faer::MatMut<'_, f64>) {
        use faer::linalg::lu::partial_pivoting::solve;
        let n = self.perm.len();
        let perm = faer::perm::PermRef::new_checked(&self.perm, &self.perm_inv, n);
        let mut scratch = faer::dyn_stack::MemBuffer::new(solve::solve_in_place_scratch::<usize, f64>(
            n,
            1,
            faer::Par::Seq,
        ));
        // `solve_in_place` reads only the strict lower part of its `L` and the upper of its `U`
        solve::solve_in_place(
            self.lu.as_ref(),
            self.lu.as_ref(),
            perm,
            b,
            faer::Par::Seq,
            faer::dyn_stack::MemStack::new(&mut scratch),
        );
    }
}

struct Jacobian {
    /// CSC of `J` with the diagonal: column pointers, rows, values.
    col_ptr: Vec<usize>,
    rows: Vec<usize>,
    values: Vec<f64>,
    /// Column groups whose row sets are disjoint (evaluated together).
    colors: Vec<Vec<usize>>,
    symbolic: Option<SymbolicLu<usize>>,
    symbolic_matrix: Option<SymbolicSparseColMat<usize>>,
    /// The fixed-order LU tried first ([`crate::network::static_lu`]); the pivoting LUs above
    /// take a matrix it cannot pivot on its diagonal.
    static_lu: StaticLu,
    /// The values of the last Newton matrix `M E − c J E` (a buffer kept between
    /// factorizations).
    newton_values: Vec<f64>,
    /// First unknown of each coordinate block (see [`OdeSystem::coordinate_map`]).
    blocks: Vec<usize>,
    /// `block_of[j]`: the block that unknown `j` starts or ends, and which of the two it is.
    block_of: Vec<Option<(usize, usize)>>,
    /// Per block, the basis `E = A⁻¹` the columns were taken along (`None`: along the
    /// unknowns, where `A` was not defined): `dy = E dz` for a change `dz` of the coordinates.
    basis: Vec<Option<[[f64; 2]; 2]>>,
}

impl Jacobian {
    fn new(pattern: &[Vec<usize>], n: usize, blocks: Vec<usize>) -> Self {
        let mut block_of = vec![None; n];
        for (b, &j) in blocks.iter().enumerate() {
            block_of[j] = Some((b, 0));
            block_of[j + 1] = Some((b, 1));
        }
        let mut col_ptr = vec![0usize];
        let mut rows = Vec::new();
        for j in 0..n {
            let mut col: Vec<usize> = if dense_debug() {
                (0..n).collect()
            } else {
                // a block's columns are directions that move both of its unknowns
                let own = |k: usize| pattern[k].iter().copied().filter(|&r| r < n);
                match block_of[j] {
                    Some((b, _)) => own(blocks[b])
                        .chain(own(blocks[b] + 1))
                        .chain([blocks[b], blocks[b] + 1])
                        .collect(),
                    None => own(j).collect(),
                }
            };
            col.push(j);
            col.sort_unstable();
            col.dedup();
            rows.extend_from_slice(&col);
            col_ptr.push(rows.len());
        }
        // Greedy colouring: columns that share no row can be perturbed together.
        let mut row_color: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut colors: Vec<Vec<usize>> = Vec::new();
        for j in 0..n {
            let col = &rows[col_ptr[j]..col_ptr[j + 1]];
            let mut c = 0;
            loop {
                if col.iter().all(|&r| !row_color[r].contains(&c)) {
                    break;
                }
                c += 1;
            }
            if c == colors.len() {
                colors.push(Vec::new());
            }
            colors[c].push(j);
            for &r in col {
                row_color[r].push(c);
            }
        }
        let nnz = rows.len();
        let (symbolic, symbolic_matrix) = if n > DENSE_LIMIT {
            let s = SymbolicSparseColMat::new_checked(n, n, col_ptr.clone(), None, rows.clone());
            (SymbolicLu::try_new(s.as_ref()).ok(), Some(s))
        } else {
            (None, None)
        };
        let basis = vec![None; blocks.len()];
        let static_lu = StaticLu::new(n, &col_ptr, &rows);
        Self {
            col_ptr,
            rows,
            values: vec![0.0; nnz],
            colors,
            symbolic,
            symbolic_matrix,
            static_lu,
            newton_values: Vec::new(),
            blocks,
            block_of,
            basis,
        }
    }

    /// `dz -> dy = E dz` in place (block by block).
    fn to_unknowns(&self, v: &mut [f64]) {
        for (&j, e) in self.blocks.iter().zip(&self.basis) {
            let Some(e) = e else { continue };
            let (z0, z1) = (v[j], v[j + 1]);
            v[j] = e[0][0] * z0 + e[0][1] * z1;
            v[j + 1] = e[1][0] * z0 + e[1][1] * z1;
        }
    }

    /// `dy -> dz = E⁻¹ dy` in place.
    fn to_coordinates(&self, v: &mut [f64]) {
        for (&j, e) in self.blocks.iter().zip(&self.basis) {
            let Some(e) = e else { continue };
            let det = e[0][0] * e[1][1] - e[0][1] * e[1][0];
            let (y0, y1) = (v[j], v[j + 1]);
            v[j] = (e[1][1] * y0 - e[0][1] * y1) / det;
            v[j + 1] = (e[0][0] * y1 - e[1][0] * y0) / det;
        }
    }

    /// `J dy` of the stored Jacobian (columns along the basis) for a change `dy` of the unknowns.
    fn times(&self, dy: &[f64]) -> Vec<f64> {
        let mut dz = dy.to_vec();
        self.to_coordinates(&mut dz);
        let mut out = vec![0.0; dz.len()];
        for (j, z) in dz.iter().enumerate() {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                out[self.rows[k]] += self.values[k] * z;
            }
        }
        out
    }

    /// Entry `(r, j)` of `M E`: the mass matrix in the basis the columns were taken along.
    /// The direction column `j` is taken along, where it is a coordinate block's: the block's
    /// first unknown, its basis `E` and which of its columns `j` is.
    fn direction(&self, j: usize) -> Option<(usize, [[f64; 2]; 2], usize)> {
        self.block_of[j].and_then(|(b, c)| Some((self.blocks[b], self.basis[b]?, c)))
    }

    /// The finite-difference perturbation of column `j` at `y`: the unknowns it moves and by
    /// how much (into `delta`), and the step `dz` the change of f is divided by. A block's
    /// column moves both of its unknowns along its basis by `dz` = the step; any other column
    /// moves its unknown by the representable `(y + step) − y`.
    fn perturbation(&self, j: usize, y: &[f64], steps: &[f64], delta: &mut Vec<(usize, f64)>) -> f64 {
        delta.clear();
        match self.direction(j) {
            Some((first, e, c)) => {
                let dz = steps[j].max(1e-300);
                delta.extend((0..2).map(|r| (first + r, dz * e[r][c])));
                dz
            }
            None => {
                let step = steps[j].max(FD_MIN_ULPS * f64::EPSILON * y[j].abs()).max(1e-300);
                let d = (y[j] + step) - y[j];
                delta.push((j, d));
                d
            }
        }
    }

    fn mass_in_basis(&self, mass: &[f64], r: usize, j: usize) -> f64 {
        match self.direction(j) {
            Some((first, e, c)) if r == first || r == first + 1 => mass[r] * e[r - first][c],
            Some(_) => 0.0,
            None if r == j => mass[j],
            None => 0.0,
        }
    }
}

/// The integrator state.
pub struct Bdf {
    n: usize,
    nq: usize,
    settings: BdfSettings,
    t: f64,
    h_abs: f64,
    order: usize,
    n_equal_steps: usize,
    /// Backward differences, `MAX_ORDER + 3` rows of length `n + nq`.
    d: Vec<Vec<f64>>,
    /// A copy of the table's rows while [`change_d`] rescales them (a buffer).
    d_old: Vec<Vec<f64>>,
    jac: Jacobian,
    jac_current: bool,
    need_jacobian: bool,
    /// A ceiling on step growth where Newton last failed (s): the error test alone grows h
    /// ninefold into a step Newton cannot converge, and each failure costs a Jacobian.
    newton_ceiling_s: f64,
    factor: Option<Factor>,
    factor_c: f64,
    gamma: [f64; MAX_ORDER + 2],
    alpha: [f64; MAX_ORDER + 2],
    error_const: [f64; MAX_ORDER + 2],
    /// The last accepted step: start time and step, and the difference table after it.
    last: Option<(f64, f64, usize)>,
    /// Counters.
    pub stats: BdfStats,
    // scratch
    work: Vec<Vec<f64>>,
    /// The system's mass diagonal, copied at each step (a buffer).
    mass: Vec<f64>,
    f: Vec<f64>,
    /// `f` at the point of the last Jacobian (its finite differences' base point), and
    /// whether it holds one: the first Newton iteration after a Jacobian at the predictor
    /// starts from it instead of evaluating `f` there again.
    f_jacobian: Vec<f64>,
    f_jacobian_valid: bool,
    g: Vec<f64>,
    /// `∂g/∂z` of the last element-wise Jacobian (columns along the basis, as `jac`), in
    /// compressed columns, and whether it is complete (the coloured scheme takes none).
    jg_ptr: Vec<usize>,
    jg: Vec<(usize, f64)>,
    jg_valid: bool,
    /// Per quadrature, whether `linear` corrects it ([`OdeSystem::uncorrected_quadratures`]).
    jg_keep: Vec<bool>,
    scale: Vec<f64>,
    norm_scratch: Vec<f64>,
    dz_scratch: Vec<f64>,
    /// The error-coordinate maps of the current Newton attempt (at its predictor) or of the
    /// last accepted step (at its solution).
    maps: Vec<ErrorMap>,
    /// Broyden memory of the current Newton attempt: the corrections, their scaled error
    /// coordinates, and the squares of their norms.
    broyden: Broyden,
}

/// The steps of a Newton attempt for Broyden's update of the iteration matrix (see
/// `Bdf::broyden_correction`).
#[derive(Default)]
struct Broyden {
    s: Vec<Vec<f64>>,
    w: Vec<Vec<f64>>,
    norm2: Vec<f64>,
    len: usize,
    off: bool,
    z_w: Vec<f64>,
}

impl Broyden {
    fn reset(&mut self) {
        self.len = 0;
        self.off = false;
    }
}

/// How fast the Newton ceiling relaxes after a step whose Newton converged in at most two
/// iterations (10 % after a harder one): at 10 % a step, a ceiling set by a failure in the
/// microsecond steps right after a pump switch took some 150 steps to let h back to seconds
/// although the error norms were 1e-5 to 1e-3. TVC mission (perf stat): 18,863 -> 15,226
/// steps, 40.8 -> 37.6 G instructions; golden 8.8 -> 8.45 G; 1.5, 4 and no ceiling after an
/// easy step the same within 0.3 %; bench_excavator and bench_network unchanged (97.7 G, 145.0 G).
const CEILING_RELAX_EASY: f64 = 2.0;

/// Smallest `1 − ⟨s_k, z⟩/|s_k|²` Broyden's update divides by: below it the last correction
/// left the residual along itself about unchanged, and the secant it implies is not trusted.
/// 0.5 instead: TVC golden 4,448 steps against 4,338; 0.05 the same as 0.2.
const BROYDEN_MIN_DENOMINATOR: f64 = 0.2;

/// `LUMPKIT_BROYDEN=0` turns Broyden's update of the Newton iteration off (the plain
/// simplified Newton iteration, for comparison).
fn broyden_on() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var("LUMPKIT_BROYDEN").map(|v| v != "0").unwrap_or(true))
}
/// An infinite scale for the unknowns the error and convergence tests leave out
/// ([`OdeSystem::error_test_excluded`]): [`rms`] then neither measures nor counts them.
fn exclude_from_tests(system: &dyn OdeSystem, scale: &mut [f64]) {
    for &j in system.error_test_excluded() {
        scale[j] = f64::INFINITY;
    }
}

/// Apply error-coordinate maps ([`OdeSystem::error_maps`]) to a change, in place.
fn apply_maps(maps: &[ErrorMap], dy: &mut [f64]) {
    for &(s, a) in maps {
        let (dm, de) = (dy[s], dy[s + 1]);
        dy[s] = a[0][0] * dm + a[0][1] * de;
        dy[s + 1] = a[1][0] * dm + a[1][1] * de;
    }
}

/// One pair's error-coordinate map: its first unknown and the 2×2 map.
pub type ErrorMap = (usize, [[f64; 2]; 2]);

/// The weighted RMS norm of a change `dy`, measured in the error coordinates of `maps`.
fn change_norm(maps: &[ErrorMap], dy: &[f64], scale: &[f64], scratch: &mut Vec<f64>) -> f64 {
    scratch.clear();
    scratch.extend_from_slice(dy);
    apply_maps(maps, scratch);
    rms(scratch, scale)
}

/// Root mean square of `x/scale` over the unknowns with a finite scale (an infinite one marks
/// an unknown the tests leave out).
fn rms(x: &[f64], scale: &[f64]) -> f64 {
    let (mut sum, mut count) = (0.0, 0usize);
    for (a, s) in x.iter().zip(scale) {
        if s.is_finite() {
            sum += (a / s) * (a / s);
            count += 1;
        }
    }
    if count == 0 {
        return 0.0;
    }
    (sum / count as f64).sqrt()
}

/// Rescale the first `order + 1` rows of `d` for a step ratio `factor` (Shampine & Reichelt).
fn change_d(d: &mut [Vec<f64>], old: &mut Vec<Vec<f64>>, order: usize, factor: f64) {
    let r = r_matrix(order, factor);
    let u = r_matrix(order, 1.0);
    let k = order + 1;
    // RU = R · U, new D[i] = Σ_j RU[j][i] D[j]
    let mut ru = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    for i in 0..k {
        for j in 0..k {
            ru[i][j] = (0..k).map(|l| r[i][l] * u[l][j]).sum();
        }
    }
    // from a copy of the rows (in a buffer kept between calls)
    if old.len() < k {
        old.resize_with(k, Vec::new);
    }
    for (o, row) in old.iter_mut().zip(&d[..k]) {
        o.clone_from(row);
    }
    for i in 0..k {
        let row = &mut d[i];
        for x in row.iter_mut() {
            *x = 0.0;
        }
        for j in 0..k {
            let w = ru[j][i];
            if w != 0.0 {
                row.iter_mut().zip(&old[j]).for_each(|(x, o)| *x += w * o);
            }
        }
    }
}

fn r_matrix(order: usize, factor: f64) -> [[f64; MAX_ORDER + 1]; MAX_ORDER + 1] {
    let k = order + 1;
    let mut m = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    for j in 0..k {
        m[0][j] = 1.0;
    }
    for i in 1..k {
        for j in 1..k {
            m[i][j] = (i as f64 - 1.0 - factor * j as f64) / i as f64;
        }
    }
    // cumulative product down the columns
    for i in 1..k {
        for j in 0..k {
            m[i][j] *= m[i - 1][j];
        }
    }
    m
}

impl Bdf {
    /// Start at `(t0, y0)`; algebraic unknowns of `y0` should be consistent (see
    /// [`Bdf::consistent_algebraic`]). Quadratures start at `q0`.
    pub fn new(
        system: &mut dyn OdeSystem,
        t0: f64,
        y0: &[f64],
        q0: &[f64],
        settings: BdfSettings,
        t_bound: f64,
    ) -> Result<Self, StepError> {
        let n = system.n();
        let nq = system.n_quadrature();
        let mut gamma = [0.0; MAX_ORDER + 2];
        let mut alpha = [0.0; MAX_ORDER + 2];
        let mut error_const = [0.0; MAX_ORDER + 2];
        for k in 1..MAX_ORDER + 2 {
            gamma[k] = gamma[k - 1] + 1.0 / k as f64;
            alpha[k] = gamma[k];
            error_const[k] = 1.0 / (k as f64 + 1.0);
        }
        error_const[0] = 1.0;
        let jac = Jacobian::new(system.pattern(), n, system.coordinate_blocks());
        let mut bdf = Self {
            n,
            nq,
            settings,
            t: t0,
            h_abs: 0.0,
            order: 1,
            n_equal_steps: 0,
            d: vec![vec![0.0; n + nq]; MAX_ORDER + 3],
            d_old: Vec::new(),
            jac,
            jac_current: false,
            need_jacobian: true,
            newton_ceiling_s: f64::INFINITY,
            factor: None,
            factor_c: f64::NAN,
            gamma,
            alpha,
            error_const,
            last: None,
            stats: BdfStats::default(),
            work: vec![
                vec![0.0; n + nq],
                vec![0.0; n + nq],
                vec![0.0; n],
                vec![0.0; n],
                vec![0.0; n],
                vec![0.0; n],
                vec![0.0; n + nq],
            ],
            mass: Vec::with_capacity(n),
            f: vec![0.0; n],
            f_jacobian: vec![0.0; n],
            f_jacobian_valid: false,
            g: vec![0.0; nq],
            jg_ptr: Vec::new(),
            jg: Vec::new(),
            jg_valid: false,
            jg_keep: {
                let mut keep = vec![true; nq];
                for s in system.uncorrected_quadratures() {
                    if let Some(k) = keep.get_mut(s) {
                        *k = false;
                    }
                }
                keep
            },
            scale: vec![0.0; n],
            norm_scratch: Vec::with_capacity(n),
            dz_scratch: Vec::with_capacity(n),
            maps: Vec::new(),
            broyden: Broyden::default(),
        };
        bdf.restart(system, t0, y0, q0, t_bound)?;
        Ok(bdf)
    }

    /// Current time (s).
    pub fn t(&self) -> f64 {
        self.t
    }

    /// Current unknowns.
    pub fn y(&self) -> &[f64] {
        &self.d[0][..self.n]
    }

    /// Current quadratures.
    pub fn q(&self) -> &[f64] {
        &self.d[0][self.n..]
    }

    /// Number of column groups of the finite-difference Jacobian (RHS evaluations per Jacobian).
    pub fn jacobian_colors(&self) -> usize {
        self.jac.colors.len()
    }

    /// Entries of the Newton matrix's pattern and of its fixed-order factors `L` and `U`
    /// (see [`StaticLu::fill`]).
    pub fn factor_fill(&self) -> (usize, usize, usize) {
        self.jac.static_lu.fill()
    }

    /// Current order.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Current step size (s).
    pub fn step_size(&self) -> f64 {
        self.h_abs
    }

    /// Forget the history and start again at `(t, y)` with order 1 (after a discontinuity).
    pub fn restart(
        &mut self,
        system: &mut dyn OdeSystem,
        t: f64,
        y: &[f64],
        q: &[f64],
        t_bound: f64,
    ) -> Result<(), StepError> {
        self.restart_with(system, t, y, q, t_bound, None)
    }

    /// Restart after a kink of the solution (a sign change of the input of `|x|`, found at the
    /// end of the accepted step that holds it): the state and its Jacobian are continuous
    /// across it, so the order-1 restart keeps the last step size and the Jacobian. The
    /// generic first-step estimate's
    /// explicit probe would see the stiff pressure modes and start 1e4 times too short
    /// (measured at a TVC gimbal reversal: 1.7e-6 s against 1e-2 s accepted after it).
    /// `first_step_s`, where given, is the first step instead (the run's memory of the step
    /// accepted after the same signal's last kink).
    pub fn restart_at_kink(
        &mut self,
        system: &mut dyn OdeSystem,
        t: f64,
        y: &[f64],
        q: &[f64],
        t_bound: f64,
        first_step_s: Option<f64>,
    ) -> Result<(), StepError> {
        let (had_jacobian, ceiling) = (!self.need_jacobian, self.newton_ceiling_s);
        let h = self.h_abs;
        // the slope on the left, from the last step's polynomial (Newton's backward form:
        // h y'(t) = Σ_j ∇^j y / j), not f(y): f holds the stiff modes' share of the Newton
        // residual, which an order-1 predictor carries a whole step (at a TVC gimbal
        // reversal stopped on exactly: a first correction of 1.6e3 and eleven halvings).
        // TVC mission 32,551 -> 31,172 steps; golden run unchanged (5,281 / 5,280)
        let len = self.n + self.nq;
        let slope = self.last.is_some().then(|| {
            let mut slope = vec![0.0; len];
            for j in 1..=self.order {
                let w = 1.0 / j as f64;
                slope.iter_mut().zip(&self.d[j]).for_each(|(s, d)| *s += w * d);
            }
            slope
        });
        self.restart_with(system, t, y, q, t_bound, Some(first_step_s.unwrap_or(h)))?;
        if let Some(slope) = slope {
            let scale = self.h_abs / h;
            self.d[1][..len]
                .iter_mut()
                .zip(&slope)
                .for_each(|(d, s)| *d = s * scale);
        }
        self.need_jacobian = !had_jacobian;
        self.newton_ceiling_s = ceiling;
        Ok(())
    }

    fn restart_with(
        &mut self,
        system: &mut dyn OdeSystem,
        t: f64,
        y: &[f64],
        q: &[f64],
        t_bound: f64,
        h_hint: Option<f64>,
    ) -> Result<(), StepError> {
        let (n, nq) = (self.n, self.nq);
        self.t = t;
        system
            .rhs(t, y, &mut self.f)
            .map_err(|error| StepError::Eval { time_s: t, error })?;
        system
            .quadrature(t, y, &mut self.g)
            .map_err(|error| StepError::Eval { time_s: t, error })?;
        self.stats.rhs_evaluations += 2;
        let mass = system.mass().to_vec();
        system.error_scale(y, self.settings.rtol, &mut self.scale);
        // Initial step from the differential rows (Hairer, Nørsett & Wanner II.4): the first
        // estimate 0.01 d0/d1, then the second-derivative estimate from an explicit Euler probe,
        // so a restart into a fast transient does not start with a step many times too large;
        // then the stiff bound of STIFF_FIRST_STEP_SHARE.
        let span = (t_bound - t).abs();
        let h = match h_hint.or(self.settings.first_step_s) {
            Some(h) => h,
            None => {
                system.error_maps(y, &mut self.maps);
                let d0: f64 = rms(y, &self.scale);
                let fd: Vec<f64> = (0..n).map(|i| self.f[i] * mass[i]).collect();
                let d1: f64 = change_norm(&self.maps, &fd, &self.scale, &mut self.norm_scratch);
                let h0 = if d0 < 1e-5 || d1 < 1e-5 {
                    1e-6
                } else {
                    0.01 * d0 / d1
                }
                .min(span.max(1e-12));
                // and at most half an error scale (rms) of movement: in a stiff transient (a
                // pump switching on) the order-1 error estimate grows like h d1 (the
                // predictor's overshoot of the fast modes' equilibrium), not like h² d2, whose
                // explicit probe holds the algebraic unknowns (the tube flows) and misses those
                // modes (see STIFF_FIRST_STEP_SHARE)
                let hs = if stiff_first_step() {
                    STIFF_FIRST_STEP_SHARE / d1
                } else {
                    f64::INFINITY
                };
                let y1: Vec<f64> = (0..n).map(|i| y[i] + h0 * fd[i]).collect();
                let mut f1 = vec![0.0; n];
                let h = match system.rhs(t + h0, &y1, &mut f1) {
                    Ok(()) => {
                        self.stats.rhs_evaluations += 1;
                        let df: Vec<f64> = (0..n).map(|i| (f1[i] - self.f[i]) * mass[i]).collect();
                        let d2 = change_norm(&self.maps, &df, &self.scale, &mut self.norm_scratch) / h0;
                        let h1 = if d1.max(d2) <= 1e-15 {
                            (h0 * 1e-3).max(1e-6)
                        } else {
                            (0.01 / d1.max(d2)).sqrt()
                        };
                        if debug_mode().is_some() {
                            eprintln!("bdf first step t={t:.6e}: d0 {d0:.3e} d1 {d1:.3e} h0 {h0:.3e} d2 {d2:.3e} h1 {h1:.3e} hs {hs:.3e}");
                        }
                        (100.0 * h0).min(h1)
                    }
                    // the probe left the physical states: be cautious
                    Err(_) => h0 * 1e-3,
                };
                h.min(hs)
            }
        };
        self.h_abs = h.min(self.settings.max_step_s).min(span.max(1e-12)).max(1e-12);
        for row in self.d.iter_mut() {
            row.iter_mut().for_each(|x| *x = 0.0);
        }
        self.d[0][..n].copy_from_slice(y);
        self.d[0][n..].copy_from_slice(q);
        for i in 0..n {
            self.d[1][i] = if mass[i] != 0.0 {
                self.f[i] * self.h_abs
            } else {
                0.0
            };
        }
        for i in 0..nq {
            self.d[1][n + i] = self.g[i] * self.h_abs;
        }
        self.order = 1;
        self.n_equal_steps = 0;
        self.factor = None;
        self.jac_current = false;
        self.need_jacobian = true;
        self.newton_ceiling_s = f64::INFINITY;
        self.last = None;
        self.stats.restarts += 1;
        Ok(())
    }

    /// Verification: the largest difference between the element-wise and the coloured
    /// finite-difference Jacobian at `(t, y)`, each column weighted by its step, relative to
    /// the largest weighted entry of its row; `None` where the system offers no element-wise
    /// columns. Leaves the integrator's Jacobian as the element-wise one.
    pub fn jacobian_agreement(
        &mut self,
        system: &mut dyn OdeSystem,
        t: f64,
        y: &[f64],
    ) -> Result<Option<f64>, StepError> {
        let eval_error = |error| StepError::Eval { time_s: t, error };
        // this Jacobian is not the predictor's: the next step's Newton must not reuse its f
        self.f_jacobian_valid = false;
        let steps = self.finite_difference_steps(system, y);
        if !system.prepare_columns(t, y).map_err(eval_error)? {
            return Ok(None);
        }
        self.element_wise_columns(system, y, &steps).map_err(eval_error)?;
        let element_wise = self.jac.values.clone();
        self.coloured_columns(system, t, y, &steps).map_err(eval_error)?;
        let (worst, _, _) = self.weighted_difference(&element_wise, &steps);
        self.jac.values = element_wise;
        self.jac_current = true;
        self.factor = None;
        Ok(Some(worst))
    }

    /// The finite-difference step of each column (along the coordinate blocks' bases, which
    /// it sets).
    fn finite_difference_steps(&mut self, system: &mut dyn OdeSystem, y: &[f64]) -> Vec<f64> {
        let n = self.n;
        let mut scale = vec![0.0; n];
        system.error_scale(y, self.settings.rtol, &mut scale);
        let mut steps: Vec<f64> = (0..n)
            .map(|j| (f64::EPSILON.sqrt() * y[j].abs().max(scale[j])).min(FD_MAX_SCALE_SHARE * scale[j]))
            .collect();
        // blocks: columns along E = A⁻¹, a step of `share` of each error coordinate's scale
        let blocks = std::mem::take(&mut self.jac.blocks);
        for (b, &j) in blocks.iter().enumerate() {
            self.jac.basis[b] = system.coordinate_map(y, j).and_then(|a| {
                let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
                let e = [[a[1][1] / det, -a[0][1] / det], [-a[1][0] / det, a[0][0] / det]];
                (det != 0.0 && e.iter().flatten().all(|x| x.is_finite())).then_some(e)
            });
            if self.jac.basis[b].is_some() {
                steps[j] = FD_MAX_SCALE_SHARE * scale[j];
                steps[j + 1] = FD_MAX_SCALE_SHARE * scale[j + 1];
            }
        }
        self.jac.blocks = blocks;
        steps
    }

    fn evaluate_jacobian(&mut self, system: &mut dyn OdeSystem, t: f64, y: &[f64]) -> Result<(), StepError> {
        let n = self.n;
        self.f_jacobian_valid = false;
        let steps = self.finite_difference_steps(system, y);
        let eval_error = |error| StepError::Eval { time_s: t, error };
        if !colouring_forced() && system.prepare_columns(t, y).map_err(eval_error)? {
            self.stats.rhs_evaluations += 1;
            let base = system.prepared_rhs().filter(|f0| f0.len() == n);
            if let Some(f0) = base {
                self.f_jacobian.copy_from_slice(f0);
            }
            let have_base = base.is_some();
            self.element_wise_columns(system, y, &steps).map_err(eval_error)?;
            if debug_mode() == Some("jacobian") {
                let element_wise = self.jac.values.clone();
                self.coloured_columns(system, t, y, &steps).map_err(eval_error)?;
                let (r, j) = self.report_jacobian_difference(t, &element_wise, &steps);
                // the truth for that entry: column j alone through whole evaluations
                let mut yp = y.to_vec();
                let mut delta = Vec::with_capacity(2);
                let dz = self.jac.perturbation(j, y, &steps, &mut delta);
                for (q, d) in delta {
                    yp[q] += d;
                }
                let (mut f0, mut f1) = (vec![0.0; n], vec![0.0; n]);
                if system.rhs(t, y, &mut f0).is_ok() && system.rhs(t, &yp, &mut f1).is_ok() {
                    eprintln!("jacobian   single column: {:.6e}", (f1[r] - f0[r]) / dz);
                }
                self.jac.values = element_wise;
            }
            self.f_jacobian_valid = have_base && debug_mode() != Some("jacobian");
        } else {
            self.jg_valid = false;
            self.coloured_columns(system, t, y, &steps).map_err(eval_error)?;
            self.f_jacobian_valid = true;
        }
        self.stats.jacobian_evaluations += 1;
        self.jac_current = true;
        self.factor = None;
        Ok(())
    }

    /// Columns one at a time from [`OdeSystem::column_difference`].
    fn element_wise_columns(
        &mut self,
        system: &mut dyn OdeSystem,
        y: &[f64],
        steps: &[f64],
    ) -> Result<(), EvalError> {
        let mut df = Vec::new();
        let mut delta = Vec::with_capacity(2);
        self.jg_ptr.clear();
        self.jg_ptr.push(0);
        self.jg.clear();
        self.jg_valid = false;
        let mut complete = self.nq > 0;
        for j in 0..self.n {
            let dz = self.jac.perturbation(j, y, steps, &mut delta);
            system.column_difference(&delta, &mut df)?;
            match system.column_quadrature() {
                Some(dq) => {
                    let keep = &self.jg_keep;
                    self.jg
                        .extend(dq.iter().filter(|&&(s, _)| keep[s]).map(|&(s, d)| (s, d / dz)))
                }
                None => complete = false,
            }
            self.jg_ptr.push(self.jg.len());
            let (a, b) = (self.jac.col_ptr[j], self.jac.col_ptr[j + 1]);
            self.jac.values[a..b].iter_mut().for_each(|v| *v = 0.0);
            for &(r, d) in &df {
                // a change outside the pattern is a dependency the pattern does not claim (a
                // later-phase reader's through-flow): left out, as the colouring leaves it out
                if let Ok(k) = self.jac.rows[a..b].binary_search(&r) {
                    self.jac.values[a + k] += d / dz;
                }
            }
        }
        self.jg_valid = complete;
        Ok(())
    }

    /// Columns by groups of columns that share no row, each group through one evaluation of
    /// `f` with all of its columns perturbed.
    fn coloured_columns(
        &mut self,
        system: &mut dyn OdeSystem,
        t: f64,
        y: &[f64],
        steps: &[f64],
    ) -> Result<(), EvalError> {
        let n = self.n;
        let mut f0 = std::mem::take(&mut self.f_jacobian);
        f0.resize(n, 0.0);
        let base = system.rhs(t, y, &mut f0);
        self.f_jacobian = f0;
        base?;
        self.stats.rhs_evaluations += 1;
        let f0 = &self.f_jacobian;
        let mut yp = y.to_vec();
        let mut f1 = vec![0.0; n];
        let mut dy = vec![0.0; n];
        let mut row_col = vec![usize::MAX; n];
        let mut delta = Vec::with_capacity(2);
        let colors = std::mem::take(&mut self.jac.colors);
        for group in &colors {
            for &j in group {
                dy[j] = self.jac.perturbation(j, y, steps, &mut delta);
                for &(q, d) in &delta {
                    yp[q] = y[q] + d;
                }
                for &r in &self.jac.rows[self.jac.col_ptr[j]..self.jac.col_ptr[j + 1]] {
                    row_col[r] = j;
                }
            }
            let res = system.rhs(t, &yp, &mut f1);
            self.stats.rhs_evaluations += 1;
            if let Err(error) = res {
                self.jac.colors = colors;
                return Err(error);
            }
            for &j in group {
                for k in self.jac.col_ptr[j]..self.jac.col_ptr[j + 1] {
                    let r = self.jac.rows[k];
                    if row_col[r] == j {
                        self.jac.values[k] = (f1[r] - f0[r]) / dy[j];
                    }
                }
                match self.jac.block_of[j] {
                    Some((b, _)) => {
                        let first = self.jac.blocks[b];
                        yp[first] = y[first];
                        yp[first + 1] = y[first + 1];
                    }
                    None => yp[j] = y[j],
                }
            }
        }
        self.jac.colors = colors;
        Ok(())
    }

    /// Debug output (`LUMPKIT_DEBUG_BDF=jacobian`): the largest difference between the
    /// element-wise and the coloured Jacobian (see [`Bdf::weighted_difference`]).
    fn report_jacobian_difference(&self, t: f64, element_wise: &[f64], steps: &[f64]) -> (usize, usize) {
        let (worst, r, j) = self.weighted_difference(element_wise, steps);
        let k = self.jac.col_ptr[j]
            + self.jac.rows[self.jac.col_ptr[j]..self.jac.col_ptr[j + 1]].partition_point(|&x| x < r);
        eprintln!(
            "jacobian t={t:.9e}: worst relative difference {worst:.3e} at row {r} col {j} (element-wise {:.6e}, coloured {:.6e})",
            element_wise[k], self.jac.values[k]
        );
        (r, j)
    }

    /// The largest difference between `other` and the Jacobian's values, each column weighted
    /// by its finite-difference step (a change of f per scaled step: entries of unknowns
    /// measured in different units compare), relative to the largest weighted entry of its
    /// row; with its row and column.
    fn weighted_difference(&self, other: &[f64], steps: &[f64]) -> (f64, usize, usize) {
        let n = self.n;
        let mut row_max = vec![0.0f64; n];
        for j in 0..n {
            for k in self.jac.col_ptr[j]..self.jac.col_ptr[j + 1] {
                let r = self.jac.rows[k];
                row_max[r] = row_max[r].max(steps[j] * other[k].abs().max(self.jac.values[k].abs()));
            }
        }
        let mut worst = (0.0, 0, 0);
        for j in 0..n {
            for k in self.jac.col_ptr[j]..self.jac.col_ptr[j + 1] {
                let r = self.jac.rows[k];
                let d = steps[j] * (other[k] - self.jac.values[k]).abs() / row_max[r].max(1e-300);
                if d > worst.0 {
                    worst = (d, r, j);
                }
            }
        }
        worst
    }

    /// Debug output after a Newton failure: how far the Jacobian in use is from the truth along
    /// the last correction `dy`, at the predictor (where its columns were taken) and at the
    /// iterate (central differences of f along `dy`), and the entries that change most between
    /// the two points, weighted by the correction (taken into the predictor's basis; a fluid
    /// block's columns at the iterate lie along the iterate's own (dp, dT) basis, which differs
    /// from it by the change of the EOS derivatives over one correction). Session 22 found
    /// with it that the TVC's stagnant return lines carry 400 times their converged flow at the
    /// predictor (a Pa of extrapolated pressure across a mPa drop), so that the columns
    /// proportional to the flow (its viscosity and density against the temperature) are 400
    /// times too large there.
    #[allow(clippy::too_many_arguments)]
    fn debug_jacobian_change(
        &mut self,
        system: &mut dyn OdeSystem,
        t: f64,
        y_pred: &[f64],
        y: &[f64],
        dy: &[f64],
        scale: &[f64],
        c: f64,
    ) {
        let n = self.n;
        let jdy = self.jac.times(dy);
        let mut out = Vec::new();
        for (label, p) in [("predictor", y_pred), ("iterate", y)] {
            let eps = 1e-2;
            let yp: Vec<f64> = p.iter().zip(dy).map(|(a, b)| a + eps * b).collect();
            let ym: Vec<f64> = p.iter().zip(dy).map(|(a, b)| a - eps * b).collect();
            let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
            if system.rhs(t, &yp, &mut fp).is_err() || system.rhs(t, &ym, &mut fm).is_err() {
                continue;
            }
            let (row, worst, size) = (0..n)
                .map(|i| {
                    let dd = (fp[i] - fm[i]) / (2.0 * eps);
                    (i, (c * (dd - jdy[i]) / scale[i]).abs(), (c * dd / scale[i]).abs())
                })
                .fold((0, 0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            out.push((label, row, worst, size));
        }
        eprintln!(
            "bdf   Jacobian error along the correction (at, row, |c(f'dy - J dy)|/scale, |c f'dy|/scale): {out:?}"
        );
        // the Jacobian at the iterate, compared entry by entry (then the integrator's own is
        // put back, with its counters: this is a diagnosis, not work)
        let saved = (
            self.jac.values.clone(),
            self.jac.basis.clone(),
            self.jac_current,
            self.factor.take(),
            self.stats,
        );
        let saved_jg = (
            self.jg_ptr.clone(),
            self.jg.clone(),
            self.jg_valid,
            self.f_jacobian_valid,
        );
        let mut dz = dy.to_vec();
        self.jac.to_coordinates(&mut dz);
        if self.evaluate_jacobian(system, t, y).is_ok() {
            let mut v = Vec::new();
            for j in 0..n {
                for k in self.jac.col_ptr[j]..self.jac.col_ptr[j + 1] {
                    let r = self.jac.rows[k];
                    let w = (c * (self.jac.values[k] - saved.0[k]) * dz[j] / scale[r]).abs();
                    v.push((w, r, j, saved.0[k], self.jac.values[k]));
                }
            }
            v.sort_by(|a, b| b.0.total_cmp(&a.0));
            v.truncate(8);
            eprintln!(
                "bdf   Jacobian entries changing most, predictor -> iterate (|c dJ dz|/scale, row, column, at predictor, at iterate): {v:?}"
            );
        }
        (
            self.jac.values,
            self.jac.basis,
            self.jac_current,
            self.factor,
            self.stats,
        ) = saved;
        (self.jg_ptr, self.jg, self.jg_valid, self.f_jacobian_valid) = saved_jg;
    }

    /// Debug output: how far `f(y + dy)` is from its linearisation `f(y) + J dy`, row by row,
    /// in units of the Newton residual's scale (`c |Δf_i| / scale_i`).
    fn debug_linearity(
        &mut self,
        system: &mut dyn OdeSystem,
        t: f64,
        y: &[f64],
        dy: &[f64],
        scale: &[f64],
        c: f64,
    ) {
        let n = self.n;
        let mut f0 = vec![0.0; n];
        let mut f1 = vec![0.0; n];
        let y1: Vec<f64> = y.iter().zip(dy).map(|(a, b)| a + b).collect();
        if system.rhs(t, y, &mut f0).is_err() || system.rhs(t, &y1, &mut f1).is_err() {
            return;
        }
        let mut lin = self.jac.times(dy);
        lin.iter_mut().zip(&f0).for_each(|(l, f)| *l += f);
        // how the remainder scales along the correction: as s² for a smooth function, as s for
        // a kink or a wrong Jacobian column
        let mut along = Vec::new();
        for s in [1.0, 0.5, 0.25, 0.125] {
            let ys: Vec<f64> = y.iter().zip(dy).map(|(a, b)| a + s * b).collect();
            let mut fs = vec![0.0; n];
            if system.rhs(t, &ys, &mut fs).is_err() {
                break;
            }
            let (row, worst) = (0..n)
                .map(|i| (i, (c * (fs[i] - f0[i] - s * (lin[i] - f0[i])) / scale[i]).abs()))
                .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            along.push((s, row, worst));
        }
        eprintln!(
            "bdf   remainder along the correction (s, row, max |c(f(y+s dy)-f(y)-s J dy)|/scale): {along:?}"
        );
        system.debug_bend(t, y, dy);
        let mut v: Vec<(usize, f64, f64)> = (0..n)
            .map(|i| (i, c * (f1[i] - lin[i]) / scale[i], c * (f1[i] - f0[i]) / scale[i]))
            .collect();
        v.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        v.truncate(6);
        eprintln!(
            "bdf   nonlinearity of the last correction (row, c(f1-f0-J dy)/scale, c(f1-f0)/scale): {v:?}"
        );
        // which rows' nonlinearity drives the next correction: solve for each of the worst rows
        // alone and measure the correction it causes in the error coordinates
        let mut all: Vec<(usize, f64)> = (0..n).map(|i| (i, c * (f1[i] - lin[i]))).collect();
        all.sort_by(|a, b| (b.1 / scale[b.0]).abs().total_cmp(&(a.1 / scale[a.0]).abs()));
        all.truncate(40);
        let mut caused = Vec::new();
        let mut e = vec![0.0; n];
        for &(i, r) in &all {
            e.iter_mut().for_each(|x| *x = 0.0);
            e[i] = r;
            self.solve(&mut e);
            system.error_coordinates(y, &mut e);
            let (k, w) = worst_scaled(&e, scale);
            caused.push((i, rms(&e, scale), k, w));
        }
        caused.sort_by(|a, b| b.1.total_cmp(&a.1));
        caused.truncate(6);
        eprintln!("bdf   rows whose nonlinearity drives the next correction (row, |correction|, worst unknown, its share): {caused:?}");
    }

    fn factorize(&mut self, mass: &[f64], c: f64) -> Result<(), StepError> {
        let n = self.n;
        // no factor while this one is made: a failure leaves none, not a half-overwritten one
        self.factor = None;
        self.stats.factorizations += 1;
        let mut vals = std::mem::take(&mut self.jac.newton_values);
        vals.resize(self.jac.values.len(), 0.0);
        {
            let jac = &self.jac;
            for j in 0..n {
                for k in jac.col_ptr[j]..jac.col_ptr[j + 1] {
                    let r = jac.rows[k];
                    vals[k] = -c * jac.values[k] + jac.mass_in_basis(mass, r, j);
                }
            }
        }
        let result = self.factorize_values(&vals, c);
        self.jac.newton_values = vals;
        result
    }

    /// Factor the Newton matrix with these values (see [`Bdf::factorize`]).
    fn factorize_values(&mut self, vals: &[f64], c: f64) -> Result<(), StepError> {
        let n = self.n;
        // the fixed pivot order first; a pivoting LU only where it fails its pivot test.
        // Refactoring with pivoting after a Newton failure on a fresh Jacobian (in case the
        // fixed order's growth had failed the step) was measured and dropped: TVC mission
        // 34,536 steps / 14.7 s with it, 32,551 / 10.2 s without; those failures are the
        // nonlinearity's, not the factor's
        if self.jac.static_lu.factor(vals).is_ok() {
            self.factor = Some(Factor::Static);
            self.factor_c = c;
            return Ok(());
        }
        let jac = &self.jac;
        let factor = if let (Some(sym), Some(smat)) = (&jac.symbolic, &jac.symbolic_matrix) {
            let mat = SparseColMatRef::new(smat.as_ref(), vals);
            match SparseLu::try_new_with_symbolic(sym.clone(), mat) {
                Ok(lu) => Factor::Sparse(Box::new(lu)),
                Err(_) => return Err(StepError::Singular { time_s: self.t }),
            }
        } else {
            let mut a = Mat::<f64>::zeros(n, n);
            for j in 0..n {
                for k in jac.col_ptr[j]..jac.col_ptr[j + 1] {
                    a[(jac.rows[k], j)] = vals[k];
                }
            }
            Factor::Dense(DenseLu::new(a))
        };
        self.factor = Some(factor);
        self.factor_c = c;
        Ok(())
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        match self.factor.as_ref() {
            Some(Factor::Static) => self.jac.static_lu.solve_in_place(rhs),
            Some(Factor::Dense(lu)) => {
                lu.solve_in_place(faer::MatMut::from_column_major_slice_mut(rhs, n, 1))
            }
            Some(Factor::Sparse(lu)) => {
                lu.solve_in_place(faer::MatMut::from_column_major_slice_mut(rhs, n, 1))
            }
            None => {}
        }
        // the matrix is M E − c J E: its solution is the change of the error coordinates
        self.jac.to_unknowns(rhs);
    }

    /// Broyden's ("good") update of the simplified Newton iteration: `z = (M − cJ)⁻¹ r` becomes
    /// the correction of the matrix updated by the secant condition along every earlier
    /// correction of this attempt, `B_{k+1} = B_k + F_{k+1} s_kᵀW/(s_kᵀ W s_k)`, applied in the
    /// product form that needs only the stored corrections (Kelley 1995, Algorithm brsol), with
    /// W the error weights. Stores the new correction.
    fn broyden_correction(&mut self, z: &mut [f64], scale: &[f64]) {
        let n = self.n;
        let maps = &self.maps;
        let b = &mut self.broyden;
        if b.off {
            return;
        }
        b.z_w.clear();
        b.z_w.extend_from_slice(z);
        apply_maps(maps, &mut b.z_w);
        b.z_w.iter_mut().zip(scale).for_each(|(x, s)| *x /= s);
        let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(x, y)| x * y).sum::<f64>();
        let k = b.len;
        for j in 0..k.saturating_sub(1) {
            let f = dot(&b.w[j], &b.z_w) / b.norm2[j];
            let (s1, w1) = (&b.s[j + 1], &b.w[j + 1]);
            z.iter_mut().zip(s1).for_each(|(x, s)| *x += f * s);
            b.z_w.iter_mut().zip(w1).for_each(|(x, w)| *x += f * w);
        }
        if k > 0 {
            let denom = 1.0 - dot(&b.w[k - 1], &b.z_w) / b.norm2[k - 1];
            if denom < BROYDEN_MIN_DENOMINATOR {
                // the last correction did not move the residual along itself: no secant to
                // trust; the plain correction goes on and the rate test judges it
                b.off = true;
                return;
            }
            z.iter_mut().for_each(|x| *x /= denom);
            b.z_w.iter_mut().for_each(|x| *x /= denom);
        }
        if b.s.len() <= k {
            b.s.push(vec![0.0; n]);
            b.w.push(vec![0.0; n]);
            b.norm2.push(0.0);
        }
        b.s[k].copy_from_slice(z);
        b.w[k].copy_from_slice(&b.z_w);
        b.norm2[k] = dot(&b.z_w, &b.z_w);
        if b.norm2[k] > 0.0 {
            b.len = k + 1;
        } else {
            b.off = true;
        }
    }

    /// Take one step, never past `t_stop`. Returns the new time.
    pub fn step(&mut self, system: &mut dyn OdeSystem, t_stop: f64) -> Result<f64, StepError> {
        let rtol = self.settings.rtol;
        let max_step = self.settings.max_step_s;
        let mut mass = std::mem::take(&mut self.mass);
        mass.clear();
        mass.extend_from_slice(system.mass());
        let newton_tol = self
            .settings
            .newton_tol
            .unwrap_or_else(|| default_newton_tol(rtol));
        let min_step = 10.0 * f64::EPSILON * self.t.abs().max(1e-300);
        if self.h_abs > max_step {
            let f = max_step / self.h_abs;
            change_d(&mut self.d, &mut self.d_old, self.order, f);
            self.h_abs = max_step;
            self.n_equal_steps = 0;
        }
        let mut work = std::mem::take(&mut self.work);
        let result = self.step_with(system, t_stop, &mass, newton_tol, min_step, &mut work);
        self.work = work;
        self.mass = mass;
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn step_with(
        &mut self,
        system: &mut dyn OdeSystem,
        t_stop: f64,
        mass: &[f64],
        newton_tol: f64,
        min_step: f64,
        work: &mut [Vec<f64>],
    ) -> Result<f64, StepError> {
        let (n, nq) = (self.n, self.nq);
        let rtol = self.settings.rtol;
        let [y_pred, psi, y, dsum, rhs, scale, d_full] = work else {
            unreachable!("seven work vectors")
        };
        // error-test failures of this step: the second and later drop the order by one, the
        // fourth to 1 (as CVODE does): a kink in the solution (an actuator's supply draw |v| A
        // when v reverses) keeps a high-order difference large for k + 1 steps, which
        // shrinking h alone cannot cure
        let mut error_failures = 0usize;
        loop {
            if self.h_abs < min_step {
                return Err(StepError::StepTooSmall {
                    time_s: self.t,
                    step_s: self.h_abs,
                });
            }
            let order = self.order;
            let mut h = self.h_abs;
            let mut t_new = self.t + h;
            // stretch a step by at most 5 % to land on t_stop rather than leave a sliver; a
            // rejected step (shrunk by at least 10 %) then falls short of t_stop and is taken
            if t_new + 0.05 * h >= t_stop {
                t_new = t_stop;
                let factor = (t_new - self.t) / self.h_abs;
                change_d(&mut self.d, &mut self.d_old, order, factor);
                self.n_equal_steps = 0;
                self.h_abs = t_new - self.t;
                h = self.h_abs;
            }
            // row by row (the table's rows are contiguous), in the order of the sums
            // `Σ_{i=0}^{k} D_i` and `Σ_{i=1}^{k} γ_i D_i / α_k`
            let (y_pred, psi) = (&mut y_pred[..n + nq], &mut psi[..n + nq]);
            y_pred.copy_from_slice(&self.d[0]);
            let g1 = self.gamma[1];
            psi.iter_mut().zip(&self.d[1]).for_each(|(p, d)| *p = g1 * d);
            for i in 1..=order {
                y_pred.iter_mut().zip(&self.d[i]).for_each(|(a, d)| *a += d);
                if i > 1 {
                    let g = self.gamma[i];
                    psi.iter_mut().zip(&self.d[i]).for_each(|(p, d)| *p += g * d);
                }
            }
            let alpha_k = self.alpha[order];
            psi.iter_mut().for_each(|p| *p /= alpha_k);
            system.error_scale(&y_pred[..n], rtol, scale);
            exclude_from_tests(system, scale);
            system.error_maps(&y_pred[..n], &mut self.maps);
            let c = h / self.alpha[order];
            // Simplified Newton.
            let mut converged = false;
            let mut n_iter = 0;
            let mut g_at_last = false;
            let quad_mode = quad_mode();
            let mut eval_failed = None;
            // f at the predictor is known from a Jacobian evaluated there in this attempt
            let mut f_at_predictor = false;
            // a state the right-hand side rejects at the predictor (an accumulator extrapolated
            // past its oil-volume floor) fails the step like a diverging Newton iteration
            let jacobian_failed = |e: StepError| match e {
                StepError::Eval { error, .. } => Ok(error),
                other => Err(other),
            };
            loop {
                // a factorization serves while c stays within 30 % of the one it was made with
                // (CVODE's rule): the simplified Newton iteration then contracts by at most
                // 0.3/0.7 in the stiff components and exactly in the others. CVODE's scaling
                // of the correction by 2/(1 + c/c_f) was tried: it made the non-stiff
                // components converge linearly, and the sine test (circuit_features) drifted
                // by 1.4e-4 K against its 3e-5 K bound; TVC mission 19.5 s against 20.8 s.
                if self.factor.is_none() || (c / self.factor_c - 1.0).abs() > MAX_FACTOR_C_CHANGE {
                    if self.need_jacobian {
                        if let Err(e) = self.evaluate_jacobian(system, t_new, &y_pred[..n]) {
                            eval_failed = Some(jacobian_failed(e)?);
                            break;
                        }
                        self.need_jacobian = false;
                        f_at_predictor = self.f_jacobian_valid;
                    }
                    self.factorize(mass, c)?;
                }
                y.copy_from_slice(&y_pred[..n]);
                dsum.iter_mut().for_each(|x| *x = 0.0);
                self.broyden.reset();
                let mut dy_norm_old: Option<f64> = None;
                converged = false;
                // whether g was evaluated at the last iterate
                g_at_last = false;
                for k in 0..NEWTON_MAX_ITER {
                    n_iter = k + 1;
                    if k == 0 && std::mem::take(&mut f_at_predictor) {
                        // y is the predictor, where the Jacobian just evaluated f
                        self.f.copy_from_slice(&self.f_jacobian);
                        g_at_last = false;
                    } else {
                        let with_g = nq > 0
                            && match quad_mode {
                                QuadMode::Solution => false,
                                QuadMode::Iterate => true,
                                QuadMode::Linearised => self.jg_valid,
                            };
                        g_at_last = with_g;
                        let r = if with_g {
                            system.rhs_with_quadrature(t_new, y, &mut self.f, &mut self.g)
                        } else {
                            system.rhs(t_new, y, &mut self.f)
                        };
                        if let Err(e) = r {
                            eval_failed = Some(e);
                            break;
                        }
                        self.stats.rhs_evaluations += 1;
                    }
                    if self.f.iter().any(|x| !x.is_finite()) {
                        eval_failed = Some(EvalError {
                            message: "non-finite right-hand side".into(),
                        });
                        break;
                    }
                    for i in 0..n {
                        rhs[i] = c * self.f[i] - mass[i] * (psi[i] + dsum[i]);
                    }
                    self.solve(rhs);
                    if self.settings.broyden {
                        self.broyden_correction(rhs, scale);
                    }
                    let dy_norm = change_norm(&self.maps, rhs, scale, &mut self.norm_scratch);
                    let rate = dy_norm_old.map(|o| dy_norm / o);
                    if debug_steps() {
                        let mut v: Vec<(usize, f64)> = self
                            .norm_scratch
                            .iter()
                            .zip(scale.iter())
                            .map(|(d, s)| (d / s).abs())
                            .enumerate()
                            .collect();
                        v.sort_by(|a, b| b.1.total_cmp(&a.1));
                        v.truncate(4);
                        eprintln!(
                            "bdf   newton {k}: |dy| = {dy_norm:.3e} (tol {newton_tol:.3e}, fresh J {}) top {v:?}",
                            self.jac_current
                        );
                    }
                    if let Some(r) = rate {
                        // a correction far below the tolerance that no longer shrinks has reached
                        // the round-off floor of the residual (a stiff liquid's pressure from its
                        // mass loses ~K/p of the digits): converged, not diverging
                        if r >= 1.0 && dy_norm < NEWTON_FLOOR * newton_tol {
                            y.iter_mut().zip(rhs.iter()).for_each(|(a, b)| *a += b);
                            dsum.iter_mut().zip(rhs.iter()).for_each(|(a, b)| *a += b);
                            converged = true;
                            break;
                        }
                        if r >= 1.0 || r.powi((NEWTON_MAX_ITER - k) as i32) / (1.0 - r) * dy_norm > newton_tol
                        {
                            break;
                        }
                    }
                    for i in 0..n {
                        y[i] += rhs[i];
                        dsum[i] += rhs[i];
                    }
                    if dy_norm == 0.0 || rate.is_some_and(|r| r / (1.0 - r) * dy_norm < newton_tol) {
                        converged = true;
                        break;
                    }
                    if rate.is_none() && dy_norm < 1e-3 * newton_tol {
                        converged = true;
                        break;
                    }
                    dy_norm_old = Some(dy_norm);
                }
                if converged {
                    break;
                }
                if self.jac_current {
                    break;
                }
                if let Err(e) = self.evaluate_jacobian(system, t_new, &y_pred[..n]) {
                    eval_failed = Some(jacobian_failed(e)?);
                    self.need_jacobian = true;
                    break;
                }
                f_at_predictor = self.f_jacobian_valid;
                eval_failed = None;
            }
            if !converged {
                if debug_steps() {
                    let (imax, emax) = worst_scaled(&self.norm_scratch, scale);
                    eprintln!(
                        "bdf newton failure t={t_new:.6e} h={h:.3e} k={order} after {n_iter} iterations, largest last correction: unknown {imax} ({emax:.3e})"
                    );
                    // the report's evaluations leave the run as it was
                    system.save_caches();
                    self.debug_jacobian_change(system, t_new, &y_pred[..n], y, rhs, scale, c);
                    self.debug_linearity(system, t_new, y, rhs, scale, c);
                    system.restore_caches();
                }
                self.stats.rejected_steps += 1;
                self.stats.newton_failures += 1;
                // the Jacobian belongs to this predictor; the next one (a shorter step) may
                // need its own
                self.jac_current = false;
                self.newton_ceiling_s = 0.75 * h;
                let factor = 0.5;
                self.h_abs *= factor;
                change_d(&mut self.d, &mut self.d_old, self.order, factor);
                self.n_equal_steps = 0;
                self.factor = None;
                if self.h_abs < min_step {
                    if let Some(error) = eval_failed {
                        return Err(StepError::Eval { time_s: t_new, error });
                    }
                }
                continue;
            }
            // the step-size safety of scipy's BDF, `0.9 (2 m + 1)/(2 m + iterations)` with m = 4
            // (the iteration limit it was tuned with, kept when the limit rose to 8)
            let safety = 0.9 * (2 * SAFETY_ITER + 1) as f64 / (2 * SAFETY_ITER + n_iter) as f64;
            system.error_scale(y, rtol, scale);
            exclude_from_tests(system, scale);
            let ec = self.error_const[order];
            system.error_maps(y, &mut self.maps);
            let error_norm = ec * change_norm(&self.maps, dsum, scale, &mut self.norm_scratch);
            if debug_steps() {
                let (imax, emax) = worst_scaled(&self.norm_scratch, scale);
                eprintln!(
                    "bdf step t={t_new:.6e} h={h:.3e} k={order} newton={n_iter} err={error_norm:.3e} worst unknown {imax} ({emax:.3e})"
                );
            }
            if error_norm > 1.0 {
                self.stats.rejected_steps += 1;
                error_failures += 1;
                let factor = MIN_FACTOR.max(safety * error_norm.powf(-1.0 / (order as f64 + 1.0)));
                if error_failures >= 4 {
                    self.order = 1;
                } else if error_failures >= 2 && order > 1 {
                    self.order = order - 1;
                }
                self.h_abs *= factor;
                change_d(&mut self.d, &mut self.d_old, self.order, factor);
                self.n_equal_steps = 0;
                continue;
            }
            // Accepted: quadratures by the same formula, then update the differences.
            d_full[..n].copy_from_slice(dsum);
            if nq > 0 {
                // g from the pass's last evaluation where that took the quadratures (the first
                // iterate may have reused the Jacobian's f, without them; `linear` takes them
                // only where the Jacobian has g columns)
                if !g_at_last {
                    system
                        .quadrature(t_new, y, &mut self.g)
                        .map_err(|error| StepError::Eval { time_s: t_new, error })?;
                    self.stats.rhs_evaluations += 1;
                } else if quad_mode == QuadMode::Linearised {
                    // g at y = y_k + δ from g at the last iterate y_k, to first order along
                    // the last correction δ (`rhs`), through ∂g/∂z of the last Jacobian. The
                    // correction solved `(M − c_f J) δ = c f(y_k) − M (ψ + Σ)` with the
                    // factorization's `c_f` (reused while c stays within 30 %), so the accepted
                    // state solves `M (ψ + Σ + δ) = c (f(y_k) + (c_f/c) J δ)`: the same
                    // weight on ∂g/∂z closes the ledger on it
                    let w = self.factor_c / c;
                    let dz = &mut self.dz_scratch;
                    dz.clear();
                    dz.extend_from_slice(&rhs[..n]);
                    self.jac.to_coordinates(dz);
                    for (j, &z) in dz.iter().enumerate() {
                        if z != 0.0 {
                            for &(s, v) in &self.jg[self.jg_ptr[j]..self.jg_ptr[j + 1]] {
                                self.g[s] += w * v * z;
                            }
                        }
                    }
                }
                for i in 0..nq {
                    d_full[n + i] = c * self.g[i] - psi[n + i];
                }
            }
            self.stats.steps += 1;
            self.jac_current = false;
            let t_old = self.t;
            self.t = t_new;
            self.n_equal_steps += 1;
            {
                let (low, high) = self.d.split_at_mut(order + 2);
                let (last, next) = (&mut low[order + 1], &mut high[0]);
                for ((dn, dl), full) in next.iter_mut().zip(last.iter_mut()).zip(d_full.iter()) {
                    *dn = full - *dl;
                    *dl = *full;
                }
            }
            for i in (0..=order).rev() {
                let (low, high) = self.d.split_at_mut(i + 1);
                low[i].iter_mut().zip(&high[0]).for_each(|(a, b)| *a += b);
            }
            self.last = Some((t_old, h, order));
            // the ceiling relaxes, so h probes again after a few steps (by 10 % after a hard
            // Newton, doubling after an easy one)
            self.newton_ceiling_s *= if n_iter <= 2 { CEILING_RELAX_EASY } else { 1.1 };
            if self.n_equal_steps < order + 1 {
                return Ok(self.t);
            }
            let err_m = if order > 1 {
                self.error_const[order - 1]
                    * change_norm(&self.maps, &self.d[order][..n], scale, &mut self.norm_scratch)
            } else {
                f64::INFINITY
            };
            let err_p = if order < self.settings.max_order.min(MAX_ORDER) {
                self.error_const[order + 1]
                    * change_norm(&self.maps, &self.d[order + 2][..n], scale, &mut self.norm_scratch)
            } else {
                f64::INFINITY
            };
            let fac = |e: f64, p: f64| if e == 0.0 { f64::INFINITY } else { e.powf(-1.0 / p) };
            let factors = [
                fac(err_m, order as f64),
                fac(error_norm, order as f64 + 1.0),
                fac(err_p, order as f64 + 2.0),
            ];
            let (mut best, mut best_f) = (1usize, factors[1]);
            for (k, &f) in factors.iter().enumerate() {
                if f > best_f {
                    best = k;
                    best_f = f;
                }
            }
            self.order = (self.order as isize + best as isize - 1) as usize;
            let factor = MAX_FACTOR
                .min(safety * best_f)
                .min((self.newton_ceiling_s / self.h_abs).max(1.0));
            self.h_abs *= factor;
            change_d(&mut self.d, &mut self.d_old, self.order, factor);
            self.n_equal_steps = 0;
            return Ok(self.t);
        }
    }

    /// Interpolate the last step's polynomial at `t` (between the start and end of the last
    /// step; the table is always expressed on the current step size, which leaves the
    /// polynomial unchanged). Writes unknowns then quadratures.
    pub fn dense(&self, t: f64, out: &mut [f64]) {
        let len = self.n + self.nq;
        out[..len].copy_from_slice(&self.d[0]);
        if self.last.is_none() {
            return;
        }
        let h = self.h_abs;
        let mut p = 1.0;
        for j in 1..=self.order {
            let i = (j - 1) as f64;
            p *= (t - (self.t - i * h)) / ((i + 1.0) * h);
            let row = &self.d[j];
            for c in 0..len {
                out[c] += row[c] * p;
            }
        }
    }

    /// Start time of the last accepted step.
    pub fn last_step_start(&self) -> Option<f64> {
        self.last.map(|(t0, _, _)| t0)
    }
}

/// The value of `LUMPKIT_DEBUG_BDF`, read once: `steps` prints every step with its worst
/// unknown (for tuning a circuit); `dense` evaluates the full Jacobian column by column (checks
/// a pattern); `jacobian` compares every element-wise Jacobian with the coloured one.
fn debug_mode() -> Option<&'static str> {
    static MODE: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    MODE.get_or_init(|| std::env::var("LUMPKIT_DEBUG_BDF").ok())
        .as_deref()
}

/// `LUMPKIT_STIFF_FIRST_STEP=0`: the first step without the bound of [`STIFF_FIRST_STEP_SHARE`]
/// (for comparison).
fn stiff_first_step() -> bool {
    static D: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *D.get_or_init(|| std::env::var("LUMPKIT_STIFF_FIRST_STEP").map_or(true, |v| v != "0"))
}

/// Where the ledger's quadratures g are taken at an accepted step (see the module
/// documentation), chosen by `LUMPKIT_QUADRATURE`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum QuadMode {
    /// `linear` (the default): with f at the last Newton iterate, carried over the last
    /// correction δ by `∂g/∂z` from the element-wise Jacobian's columns; in an evaluation of
    /// their own at the solution where the last Jacobian took none (coloured columns).
    Linearised,
    /// `solution`: in an evaluation of their own at the accepted solution.
    Solution,
    /// `iterate` (or `LUMPKIT_QUAD_ITERATE=1`): with f at the last Newton iterate, missing
    /// the change of g over the last correction.
    Iterate,
}

fn quad_mode() -> QuadMode {
    static MODE: std::sync::OnceLock<QuadMode> = std::sync::OnceLock::new();
    *MODE.get_or_init(|| {
        if std::env::var("LUMPKIT_QUAD_ITERATE").is_ok_and(|v| v == "1") {
            return QuadMode::Iterate;
        }
        match std::env::var("LUMPKIT_QUADRATURE").as_deref() {
            Ok("solution") => QuadMode::Solution,
            Ok("iterate") => QuadMode::Iterate,
            Ok("linear") | Err(_) => QuadMode::Linearised,
            Ok(other) => {
                eprintln!("warning: LUMPKIT_QUADRATURE='{other}' is none of linear, solution, iterate: using linear");
                QuadMode::Linearised
            }
        }
    })
}

/// Newton's convergence tolerance where the settings give none: RADAU5's and scipy's
/// `max(10 ε/rtol, min(√rtol, 0.03))`, in the weighted norm of the error test.
pub fn default_newton_tol(rtol: f64) -> f64 {
    (10.0 * f64::EPSILON / rtol).max(rtol.sqrt().min(0.03))
}

fn debug_steps() -> bool {
    debug_mode() == Some("steps")
}

fn dense_debug() -> bool {
    debug_mode() == Some("dense")
}

/// `LUMPKIT_JACOBIAN=colour`: take every Jacobian by coloured whole evaluations of `f`, even
/// where the system offers element-wise columns (for comparing the two).
fn colouring_forced() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var("LUMPKIT_JACOBIAN").is_ok_and(|v| v == "colour"))
}

/// The unknown with the largest `|v_i / scale_i|`, and that ratio (debug output).
fn worst_scaled(v: &[f64], scale: &[f64]) -> (usize, f64) {
    v.iter()
        .zip(scale)
        .map(|(d, s)| (d / s).abs())
        .enumerate()
        .fold((0, 0.0), |a, (i, e)| if e > a.1 { (i, e) } else { a })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y' = -y, and the quadratures q0' = t, q1' = y.
    struct Decay {
        mass: Vec<f64>,
        pattern: Vec<Vec<usize>>,
    }

    impl OdeSystem for Decay {
        fn n(&self) -> usize {
            1
        }
        fn n_quadrature(&self) -> usize {
            2
        }
        fn mass(&self) -> &[f64] {
            &self.mass
        }
        fn pattern(&self) -> &[Vec<usize>] {
            &self.pattern
        }
        fn error_scale(&self, y: &[f64], rtol: f64, scale: &mut [f64]) {
            scale[0] = 1e-9 + rtol * y[0].abs();
        }
        fn rhs(&mut self, _t: f64, y: &[f64], f: &mut [f64]) -> Result<(), EvalError> {
            f[0] = -y[0];
            Ok(())
        }
        fn quadrature(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> Result<(), EvalError> {
            g[0] = t;
            g[1] = y[0];
            Ok(())
        }
    }

    /// The quadratures follow the unknowns' formula: ∫₀²⁰ t dt = 200 exactly (the integrand is
    /// a polynomial of degree 1, which every BDF order integrates exactly), ∫ e^{-t} dt =
    /// 1 − e^{-20} to the tolerance.
    #[test]
    fn quadratures_integrate_a_linear_integrand_exactly() {
        for max_step_s in [f64::INFINITY, 0.05] {
            let mut sys = Decay {
                mass: vec![1.0],
                pattern: vec![vec![0]],
            };
            let settings = BdfSettings {
                rtol: 1e-6,
                max_step_s,
                ..BdfSettings::default()
            };
            let mut bdf = Bdf::new(&mut sys, 0.0, &[1.0], &[0.0, 0.0], settings, 20.0).unwrap();
            while bdf.t() < 20.0 {
                bdf.step(&mut sys, 20.0).unwrap();
            }
            let q = bdf.q();
            assert!(
                (q[0] - 200.0).abs() < 1e-9 * 200.0,
                "max step {max_step_s}: ∫t dt = {}",
                q[0]
            );
            assert!((q[1] - (1.0 - (-20.0f64).exp())).abs() < 1e-4, "∫y dt = {}", q[1]);
        }
    }
}
