//! Linear solvers on one fixed sparsity pattern: sparse Cholesky (faer, one symbolic
//! factorization per pattern, reused by every numeric factorization) and AMG-preconditioned
//! conjugate gradients, chosen automatically from a memory estimate of the factor.
//!
//! Dirichlet conditions are imposed by identity rows and columns on the full node set, so
//! every Dirichlet set shares one pattern and one symbolic factorization (PHYSICS.md 7.1).

use super::amg::{pcg, AmgHierarchy, AmgOptions, Csr};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use std::sync::Arc;

/// Symmetric sparsity pattern, both triangles stored, rows sorted within each column. It caches
/// its symbolic Cholesky analysis, so every solve on one mesh shares one symbolic factorization.
#[derive(Debug, Clone)]
pub struct Pattern {
    /// Dimension.
    pub n: usize,
    /// Column pointers (n + 1).
    pub col_ptr: Vec<usize>,
    /// Row indices.
    pub row_idx: Vec<usize>,
    /// Node coordinates (m), when the pattern comes from a mesh: they allow the geometric
    /// nested-dissection ordering of the factor.
    pub coordinates: Option<Arc<Vec<[f64; 3]>>>,
    symbolic: std::sync::OnceLock<Arc<SymbolicCholesky<usize>>>,
}

impl Pattern {
    /// A pattern from CSC arrays (rows sorted and unique within each column, symmetric).
    pub fn new(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> Self {
        Self {
            n,
            col_ptr,
            row_idx,
            coordinates: None,
            symbolic: std::sync::OnceLock::new(),
        }
    }
    /// The same pattern with node coordinates (m).
    pub fn with_coordinates(mut self, coordinates: Vec<[f64; 3]>) -> Self {
        self.coordinates = Some(Arc::new(coordinates));
        self
    }
    /// Position of entry (row, col) in the value array.
    #[inline]
    pub fn position(&self, row: usize, col: usize) -> usize {
        let s = self.col_ptr[col];
        let e = self.col_ptr[col + 1];
        match self.row_idx[s..e].binary_search(&row) {
            Ok(k) => s + k,
            // Entries come only from element connectivity, which built the pattern.
            Err(_) => unreachable!("entry ({row}, {col}) outside the assembled pattern"),
        }
    }
    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }
    /// y = A x for values on this pattern.
    pub fn matvec(&self, values: &[f64], x: &[f64], y: &mut [f64]) {
        for (j, yj) in y.iter_mut().enumerate().take(self.n) {
            let mut s = 0.0;
            for p in self.col_ptr[j]..self.col_ptr[j + 1] {
                s += values[p] * x[self.row_idx[p]];
            }
            *yj = s; // symmetric: column j equals row j
        }
    }
}

/// Fill-reducing ordering of the sparse Cholesky factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ordering {
    /// Nested dissection on meshes of at least `NESTED_DISSECTION_MIN_NODES` nodes, else AMD.
    #[default]
    Auto,
    /// Approximate minimum degree (faer).
    Amd,
    /// Geometric nested dissection (needs node coordinates on the pattern).
    NestedDissection,
}

/// Size from which `Ordering::Auto` uses nested dissection.
pub const NESTED_DISSECTION_MIN_NODES: usize = 20_000;

/// Which linear solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolverChoice {
    /// Direct when the Cholesky factor fits the memory budget, else CG.
    Auto,
    /// Sparse Cholesky.
    Direct,
    /// AMG-preconditioned conjugate gradients.
    Cg,
}

/// Settings of the linear solvers (numerical knobs only).
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinearSettings {
    /// Solver choice.
    pub choice: LinearSolverChoice,
    /// Memory budget for the Cholesky factor in `Auto` (bytes).
    pub direct_memory_budget_bytes: usize,
    /// `Auto` also picks CG when the factor would exceed this many times nnz(A), for steady
    /// solves with few right-hand sides, where CG is faster.
    pub direct_fill_limit: f64,
    /// Relative residual tolerance of CG.
    pub cg_relative_tolerance: f64,
    /// Iteration limit of CG.
    pub cg_max_iterations: usize,
    /// Fill-reducing ordering of the direct factor. The symbolic factorization is cached on
    /// the pattern, so the first direct solver on a pattern fixes it for all later ones.
    pub ordering: Ordering,
}

impl Default for LinearSettings {
    fn default() -> Self {
        Self {
            choice: LinearSolverChoice::Auto,
            direct_memory_budget_bytes: 4 << 30,
            direct_fill_limit: 60.0,
            cg_relative_tolerance: 1e-12,
            cg_max_iterations: 2000,
            ordering: Ordering::Auto,
        }
    }
}

/// Solver statistics accumulated over a run.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SolverStats {
    /// "direct" or "cg"
    pub method: String,
    /// symbolic factorizations (0 or 1 per pattern)
    pub symbolic_factorizations: usize,
    /// numeric factorizations (direct) or AMG setups (cg)
    pub numeric_factorizations: usize,
    /// right-hand sides solved
    pub solves: usize,
    /// total CG iterations
    pub cg_iterations: usize,
    /// most CG iterations of one solve
    pub cg_max_iterations_per_solve: usize,
    /// nnz of the Cholesky factor (0 for cg)
    pub factor_nnz: usize,
    /// seconds in symbolic analysis
    pub symbolic_s: f64,
    /// seconds in numeric factorization / AMG setup
    pub factor_s: f64,
    /// seconds in solves
    pub solve_s: f64,
}

/// Errors of the linear solvers.
#[derive(Debug, thiserror::Error)]
pub enum LinearError {
    /// The matrix is not positive definite (missing boundary condition, or negative data).
    #[error("the conduction matrix is not positive definite: {0}")]
    NotPositiveDefinite(String),
    /// Out of memory or other faer failure.
    #[error("sparse factorization failed: {0}")]
    Factorization(String),
    /// CG did not converge.
    #[error("conjugate gradients did not converge: relative residual {residual:.3e} after {iterations} iterations (tolerance {tolerance:.1e})")]
    NotConverged {
        /// residual
        residual: f64,
        /// iterations
        iterations: usize,
        /// tolerance
        tolerance: f64,
    },
    /// AMG setup failed.
    #[error("AMG setup failed: {0}")]
    Amg(String),
}

/// One pattern, analysed once; produces factorizations for values on that pattern.
pub struct Solver {
    pattern: Arc<Pattern>,
    settings: LinearSettings,
    symbolic: Option<Arc<SymbolicCholesky<usize>>>,
    /// Statistics.
    pub stats: SolverStats,
}

/// A factorized matrix ready to solve.
pub enum Factor {
    /// Cholesky factor values.
    Direct {
        /// symbolic part (shared)
        symbolic: Arc<SymbolicCholesky<usize>>,
        /// numeric values of L
        values: Vec<f64>,
    },
    /// Matrix and AMG hierarchy.
    Cg {
        /// matrix
        matrix: Csr,
        /// preconditioner
        amg: Box<AmgHierarchy>,
    },
}

impl Solver {
    /// Analyse the pattern and decide the method.
    pub fn new(pattern: Arc<Pattern>, settings: LinearSettings) -> Result<Self, LinearError> {
        let mut s = Self {
            pattern,
            settings,
            symbolic: None,
            stats: SolverStats::default(),
        };
        let use_direct = match s.settings.choice {
            LinearSolverChoice::Cg => false,
            LinearSolverChoice::Direct => true,
            LinearSolverChoice::Auto => {
                s.analyse()?;
                let nnz_l = s.stats.factor_nnz;
                let bytes = nnz_l * 8;
                let fill = nnz_l as f64 / (s.pattern.nnz() as f64 / 2.0 + s.pattern.n as f64 / 2.0);
                bytes <= s.settings.direct_memory_budget_bytes && fill <= s.settings.direct_fill_limit
            }
        };
        if use_direct {
            s.analyse()?;
            s.stats.method = "direct".into();
        } else {
            s.symbolic = None;
            s.stats.factor_nnz = 0;
            s.stats.method = "cg".into();
        }
        Ok(s)
    }

    /// Like `new`, but prefer the direct solver when many solves will reuse each factor
    /// (transients): the fill limit is ignored, only the memory budget counts.
    pub fn new_for_many_solves(pattern: Arc<Pattern>, settings: LinearSettings) -> Result<Self, LinearError> {
        let mut st = settings;
        st.direct_fill_limit = f64::INFINITY;
        Self::new(pattern, st)
    }

    fn analyse(&mut self) -> Result<(), LinearError> {
        if self.symbolic.is_some() {
            return Ok(());
        }
        if let Some(sym) = self.pattern.symbolic.get() {
            self.stats.factor_nnz = sym.len_val();
            self.symbolic = Some(sym.clone());
            return Ok(());
        }
        let t = std::time::Instant::now();
        let p = &self.pattern;
        let a = SymbolicSparseColMatRef::new_checked(p.n, p.n, &p.col_ptr, None, &p.row_idx);
        let ordering = match std::env::var("LUMPKIT_ORDERING").as_deref() {
            // Benchmark aid: force an ordering for every solver of the process.
            Ok("amd") => Ordering::Amd,
            Ok("nd") => Ordering::NestedDissection,
            _ => self.settings.ordering,
        };
        let nd = match (&p.coordinates, ordering) {
            (Some(c), Ordering::NestedDissection) => Some(c),
            (Some(c), Ordering::Auto) if p.n >= NESTED_DISSECTION_MIN_NODES => Some(c),
            _ => None,
        };
        let sym = if let Some(c) = nd {
            let fwd = super::ordering::nested_dissection(c, &p.col_ptr, &p.row_idx);
            let mut inv = vec![0usize; p.n];
            for (k, &v) in fwd.iter().enumerate() {
                inv[v] = k;
            }
            let perm = faer::perm::PermRef::new_checked(&fwd, &inv, p.n);
            factorize_symbolic_cholesky(
                a,
                Side::Lower,
                SymmetricOrdering::Custom(perm),
                CholeskySymbolicParams::default(),
            )
        } else {
            factorize_symbolic_cholesky(
                a,
                Side::Lower,
                SymmetricOrdering::Amd,
                CholeskySymbolicParams::default(),
            )
        }
        .map_err(|e| LinearError::Factorization(format!("{e:?}")))?;
        self.stats.factor_nnz = sym.len_val();
        let sym = Arc::new(sym);
        let _ = self.pattern.symbolic.set(sym.clone());
        self.symbolic = Some(sym);
        self.stats.symbolic_factorizations += 1;
        self.stats.symbolic_s += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// True when this solver factorizes directly.
    pub fn is_direct(&self) -> bool {
        self.stats.method == "direct"
    }

    /// Factorize values on the pattern.
    pub fn factor(&mut self, values: &[f64]) -> Result<Factor, LinearError> {
        let t = std::time::Instant::now();
        let out = if let Some(sym) = &self.symbolic {
            let p = &self.pattern;
            let a_sym = SymbolicSparseColMatRef::new_checked(p.n, p.n, &p.col_ptr, None, &p.row_idx);
            let a = SparseColMatRef::new(a_sym, values);
            let mut l = Vec::new();
            l.try_reserve_exact(sym.len_val())
                .map_err(|_| LinearError::Factorization("out of memory for the Cholesky factor".into()))?;
            l.resize(sym.len_val(), 0.0);
            let par = faer::get_global_parallelism();
            let mut mem =
                MemBuffer::try_new(sym.factorize_numeric_llt_scratch::<f64>(par, Default::default()))
                    .map_err(|_| {
                        LinearError::Factorization("out of memory for factorization workspace".into())
                    })?;
            sym.factorize_numeric_llt::<f64>(
                &mut l,
                a,
                Side::Lower,
                LltRegularization::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| LinearError::NotPositiveDefinite(format!("{e:?}")))?;
            Factor::Direct {
                symbolic: sym.clone(),
                values: l,
            }
        } else {
            let p = &self.pattern;
            let m = Csr {
                nrows: p.n,
                ncols: p.n,
                row_ptr: p.col_ptr.clone(),
                col_idx: p.row_idx.clone(),
                values: values.to_vec(),
            };
            let amg =
                AmgHierarchy::new(&m, &AmgOptions::default()).map_err(|e| LinearError::Amg(e.to_string()))?;
            Factor::Cg {
                matrix: m,
                amg: Box::new(amg),
            }
        };
        self.stats.numeric_factorizations += 1;
        self.stats.factor_s += t.elapsed().as_secs_f64();
        Ok(out)
    }

    /// Solve in place for `ncols` right-hand sides stored column-major in `rhs` (n x ncols).
    /// For CG, `guess` (same layout) is the initial iterate when given.
    pub fn solve(
        &mut self,
        f: &Factor,
        rhs: &mut [f64],
        ncols: usize,
        guess: Option<&[f64]>,
    ) -> Result<(), LinearError> {
        let t = std::time::Instant::now();
        let n = self.pattern.n;
        match f {
            Factor::Direct { symbolic, values } => {
                let par = faer::get_global_parallelism();
                let llt = faer::sparse::linalg::cholesky::LltRef::new(symbolic, values);
                let mut mem = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(ncols, par))
                    .map_err(|_| LinearError::Factorization("out of memory for solve workspace".into()))?;
                let mat = MatMut::from_column_major_slice_mut(rhs, n, ncols);
                llt.solve_in_place_with_conj(Conj::No, mat, par, MemStack::new(&mut mem));
            }
            Factor::Cg { matrix, amg } => {
                let tol = self.settings.cg_relative_tolerance;
                for j in 0..ncols {
                    let b = rhs[j * n..(j + 1) * n].to_vec();
                    let mut x = match guess {
                        Some(g) => g[j * n..(j + 1) * n].to_vec(),
                        None => vec![0.0; n],
                    };
                    let st = pcg(matrix, amg, &b, &mut x, tol, self.settings.cg_max_iterations);
                    self.stats.cg_iterations += st.iterations;
                    self.stats.cg_max_iterations_per_solve =
                        self.stats.cg_max_iterations_per_solve.max(st.iterations);
                    if !st.converged {
                        return Err(LinearError::NotConverged {
                            residual: st.relative_residual,
                            iterations: st.iterations,
                            tolerance: tol,
                        });
                    }
                    rhs[j * n..(j + 1) * n].copy_from_slice(&x);
                }
            }
        }
        self.stats.solves += ncols;
        self.stats.solve_s += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// The pattern.
    pub fn pattern(&self) -> &Arc<Pattern> {
        &self.pattern
    }
}

/// Parallelism: faer uses all cores by default; this sets it explicitly.
pub fn set_threads(n: usize) {
    let par = if n <= 1 { Par::Seq } else { Par::rayon(n) };
    faer::set_global_parallelism(par);
}
