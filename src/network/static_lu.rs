//! Sparse LU with a pivot order fixed once per pattern, for the integrator's Newton matrices
//! `M E − c J E`: the same sparsity pattern is factored thousands of times with new values
//! (every change of the step size or of the Jacobian), so the fill-reducing order (AMD on the
//! pattern of `A + Aᵀ`) and the patterns of `L` and `U` are found once, and each factorization
//! is only the left-looking numeric elimination along them (KLU's refactorization idea; Davis,
//! "Direct Methods for Sparse Linear Systems", SIAM 2006, ch. 6).
//!
//! The pivots are the diagonal of the symmetrically permuted matrix, accepted only when each is
//! at least [`PIVOT_THRESHOLD`] of the largest entry of its column below it (the threshold test
//! of partial pivoting); a factorization that fails the test reports it, and the caller falls
//! back to a pivoting LU for that matrix. The Newton matrices of a lumped network have their
//! weight on the diagonal (the mass matrix plus the stiff self-terms of each node's balance), so
//! the fallback is rare (7 of 3,014 factorizations in the TVC golden run).
//!
//! ```
//! use lumpkit::network::static_lu::StaticLu;
//! // [[4, 1, 0], [1, 3, 1], [0, 1, 2]] in compressed columns
//! let col_ptr = [0, 2, 5, 7];
//! let rows = [0, 1, 0, 1, 2, 1, 2];
//! let values = [4.0, 1.0, 1.0, 3.0, 1.0, 1.0, 2.0];
//! let mut lu = StaticLu::new(3, &col_ptr, &rows);
//! lu.factor(&values).unwrap();
//! let mut b = [5.0, 5.0, 3.0]; // A [1, 1, 1]
//! lu.solve_in_place(&mut b);
//! assert!(b.iter().all(|x| (x - 1.0).abs() < 1e-14));
//! ```

/// Smallest accepted pivot, relative to the largest entry of its column at elimination (rows
/// scaled). Far below partial pivoting's usual 0.1..1e-3: the factors serve simplified Newton,
/// whose corrections are checked against the residual, so a growth of up to 1e10 costs at most
/// about 1e-6 of a correction. A lump tied tightly to its wall node puts such pivots on the
/// diagonal (the Schur complement of the pair cancels most of the wall row's c·UA/C): 1e-3 sent
/// 2,601 of the TVC golden run's 3,032 factorizations back to pivoting, 1e-6 2,166, 1e-10 7.
pub const PIVOT_THRESHOLD: f64 = 1e-10;

/// A pivot failed the threshold test (or is zero, or the matrix holds a value that is not
/// finite): factor this matrix with pivoting instead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeakPivot {
    /// Column (in the original numbering) whose pivot failed.
    pub column: usize,
}

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Symbolic structure and numeric factors of `P A Pᵀ = L U`.
#[derive(Debug, Clone)]
pub struct StaticLu {
    n: usize,
    /// `perm[k]`: the original index of pivot `k`.
    perm: Vec<usize>,
    /// `inv[i]`: the pivot position of original index `i`.
    inv: Vec<usize>,
    /// Per permuted column, the entries of `A` as (permuted row, index into the caller's values).
    a_ptr: Vec<usize>,
    a_entries: Vec<(usize, usize)>,
    /// `L` strictly below the diagonal (unit diagonal implied), rows ascending.
    l_ptr: Vec<usize>,
    l_rows: Vec<usize>,
    l_vals: Vec<f64>,
    /// `U` above the diagonal, rows ascending (the elimination order of the column).
    u_ptr: Vec<usize>,
    u_rows: Vec<usize>,
    u_vals: Vec<f64>,
    /// The pivots `U_kk`.
    diag: Vec<f64>,
    work: Vec<f64>,
    row_max: Vec<f64>,
    factored: bool,
}

impl StaticLu {
    /// The symbolic analysis of the `n × n` pattern in compressed columns (`col_ptr`, `rows`,
    /// rows in any order, the diagonal included or not).
    pub fn new(n: usize, col_ptr: &[usize], rows: &[usize]) -> Self {
        let perm = amd_order(n, col_ptr, rows);
        let mut inv = vec![0usize; n];
        for (k, &i) in perm.iter().enumerate() {
            inv[i] = k;
        }
        // the permuted columns of A, rows ascending, with the position of each value
        let mut a_ptr = vec![0usize];
        let mut a_entries = Vec::with_capacity(rows.len());
        for &j in &perm {
            let start = a_entries.len();
            for (q, &r) in rows.iter().enumerate().take(col_ptr[j + 1]).skip(col_ptr[j]) {
                a_entries.push((inv[r], q));
            }
            a_entries[start..].sort_unstable();
            a_ptr.push(a_entries.len());
        }
        // symbolic elimination without pivoting: column k's pattern is A's column closed under
        // "row r < k of it brings the rows of L's column r" (Gilbert–Peierls reach)
        let mut l_ptr = vec![0usize];
        let mut l_rows: Vec<usize> = Vec::new();
        let mut u_ptr = vec![0usize];
        let mut u_rows: Vec<usize> = Vec::new();
        let mut mark = vec![usize::MAX; n];
        let mut heap = std::collections::BinaryHeap::new();
        let mut lower = Vec::new();
        // row i joins column k once: above the diagonal to be eliminated, below it into L
        let mut visit =
            |i: usize, k: usize, heap: &mut BinaryHeap<Reverse<usize>>, lower: &mut Vec<usize>| {
                if mark[i] != k {
                    mark[i] = k;
                    if i < k {
                        heap.push(Reverse(i));
                    } else {
                        lower.push(i);
                    }
                }
            };
        for k in 0..n {
            lower.clear();
            // the diagonal itself is visited (it lands in `lower` and is dropped below)
            visit(k, k, &mut heap, &mut lower);
            for &(r, _) in &a_entries[a_ptr[k]..a_ptr[k + 1]] {
                visit(r, k, &mut heap, &mut lower);
            }
            // rows above the diagonal in ascending order: each brings L's column below it
            while let Some(Reverse(r)) = heap.pop() {
                u_rows.push(r);
                for &i in &l_rows[l_ptr[r]..l_ptr[r + 1]] {
                    visit(i, k, &mut heap, &mut lower);
                }
            }
            u_ptr.push(u_rows.len());
            lower.retain(|&i| i != k);
            lower.sort_unstable();
            l_rows.extend_from_slice(&lower);
            l_ptr.push(l_rows.len());
        }
        let (nl, nu) = (l_rows.len(), u_rows.len());
        Self {
            n,
            perm,
            inv,
            a_ptr,
            a_entries,
            l_ptr,
            l_rows,
            l_vals: vec![0.0; nl],
            u_ptr,
            u_rows,
            u_vals: vec![0.0; nu],
            diag: vec![0.0; n],
            work: vec![0.0; n],
            row_max: vec![0.0; n],
            factored: false,
        }
    }

    /// Entries of the pattern, of `L` below the diagonal and of `U` above it.
    pub fn fill(&self) -> (usize, usize, usize) {
        (self.a_entries.len(), self.l_rows.len(), self.u_rows.len())
    }

    /// Factor the matrix with these values, in the order of the pattern given to
    /// [`StaticLu::new`].
    pub fn factor(&mut self, values: &[f64]) -> Result<(), WeakPivot> {
        self.factored = false;
        if let Some(q) = values.iter().position(|v| !v.is_finite()) {
            let column = (0..self.n)
                .find(|&k| {
                    self.a_entries[self.a_ptr[k]..self.a_ptr[k + 1]]
                        .iter()
                        .any(|e| e.1 == q)
                })
                .map_or(0, |k| self.perm[k]);
            return Err(WeakPivot { column });
        }
        // the threshold test compares entries of one column, which sit in rows of different
        // units (a lump's mass balance in kg/s, its energy balance in W): on the rows scaled
        // to a largest entry of 1
        let row_max = &mut self.row_max;
        row_max.iter_mut().for_each(|m| *m = 0.0);
        for &(r, q) in &self.a_entries {
            row_max[r] = row_max[r].max(values[q].abs());
        }
        // the factors' arrays as local slices: the elimination's scatter loops then keep
        // their pointers in registers
        let x = &mut self.work[..];
        let (l_ptr, l_rows, l_vals) = (&self.l_ptr[..], &self.l_rows[..], &mut self.l_vals[..]);
        let (u_ptr, u_rows, u_vals) = (&self.u_ptr[..], &self.u_rows[..], &mut self.u_vals[..]);
        let (a_ptr, a_entries) = (&self.a_ptr[..], &self.a_entries[..]);
        let row_max = &self.row_max[..];
        for k in 0..self.n {
            let (lo, hi) = (l_ptr[k], l_ptr[k + 1]);
            let (uo, uh) = (u_ptr[k], u_ptr[k + 1]);
            for &r in &u_rows[uo..uh] {
                x[r] = 0.0;
            }
            for &r in &l_rows[lo..hi] {
                x[r] = 0.0;
            }
            x[k] = 0.0;
            for &(r, q) in &a_entries[a_ptr[k]..a_ptr[k + 1]] {
                x[r] += values[q];
            }
            // left-looking: subtract the earlier columns of L that this column's U rows select
            for (u, &r) in u_vals[uo..uh].iter_mut().zip(&u_rows[uo..uh]) {
                let xr = x[r];
                *u = xr;
                if xr != 0.0 {
                    let (a, b) = (l_ptr[r], l_ptr[r + 1]);
                    for (&i, &l) in l_rows[a..b].iter().zip(&l_vals[a..b]) {
                        // SAFETY: every row index of the factors is below n = x.len()
                        unsafe { *x.get_unchecked_mut(i) -= l * xr };
                    }
                }
            }
            let pivot = x[k];
            let largest = l_rows[lo..hi]
                .iter()
                .fold(0.0f64, |m, &r| m.max(x[r].abs() / row_max[r]));
            if !(pivot.is_finite() && pivot != 0.0 && pivot.abs() / row_max[k] >= PIVOT_THRESHOLD * largest) {
                return Err(WeakPivot { column: self.perm[k] });
            }
            self.diag[k] = pivot;
            for (l, &r) in l_vals[lo..hi].iter_mut().zip(&l_rows[lo..hi]) {
                *l = x[r] / pivot;
            }
        }
        self.factored = true;
        Ok(())
    }

    /// Solve `A x = b` in place with the last successful factorization (in the
    /// factorization's work vector: no allocation).
    pub fn solve_in_place(&mut self, b: &mut [f64]) {
        debug_assert!(self.factored, "solve before a successful factorization");
        let z = &mut self.work[..];
        for (zk, &p) in z.iter_mut().zip(&self.perm) {
            *zk = b[p];
        }
        let (l_ptr, l_rows, l_vals) = (&self.l_ptr[..], &self.l_rows[..], &self.l_vals[..]);
        let (u_ptr, u_rows, u_vals) = (&self.u_ptr[..], &self.u_rows[..], &self.u_vals[..]);
        // L z = P b (column-oriented, unit diagonal)
        for k in 0..self.n {
            let zk = z[k];
            if zk != 0.0 {
                let (lo, hi) = (l_ptr[k], l_ptr[k + 1]);
                for (&i, &l) in l_rows[lo..hi].iter().zip(&l_vals[lo..hi]) {
                    // SAFETY: every row index of the factors is below n = z.len()
                    // (`StaticLu::new` builds them from a pattern it checked)
                    unsafe { *z.get_unchecked_mut(i) -= l * zk };
                }
            }
        }
        // U x = z (column-oriented, from the last column)
        for k in (0..self.n).rev() {
            let xk = z[k] / self.diag[k];
            z[k] = xk;
            if xk != 0.0 {
                let (lo, hi) = (u_ptr[k], u_ptr[k + 1]);
                for (&i, &u) in u_rows[lo..hi].iter().zip(&u_vals[lo..hi]) {
                    // SAFETY: as above
                    unsafe { *z.get_unchecked_mut(i) -= u * xk };
                }
            }
        }
        for (v, &k) in b.iter_mut().zip(&self.inv) {
            *v = z[k];
        }
    }
}

/// AMD order of the pattern of `A + Aᵀ` (faer's implementation of Amestoy, Davis & Duff).
/// Falls back to the natural order if AMD reports an error (index overflow).
fn amd_order(n: usize, col_ptr: &[usize], rows: &[usize]) -> Vec<usize> {
    use faer::sparse::linalg::amd;
    use faer::sparse::SymbolicSparseColMatRef;
    // the symmetric pattern's upper triangle, rows sorted, no duplicates
    let mut cols: Vec<Vec<usize>> = vec![Vec::new(); n];
    for j in 0..n {
        for &r in &rows[col_ptr[j]..col_ptr[j + 1]] {
            let (a, b) = if r <= j { (r, j) } else { (j, r) };
            cols[b].push(a);
        }
    }
    let mut ptr = vec![0usize];
    let mut idx = Vec::new();
    for c in cols.iter_mut() {
        c.sort_unstable();
        c.dedup();
        idx.extend_from_slice(c);
        ptr.push(idx.len());
    }
    let natural: Vec<usize> = (0..n).collect();
    let a = SymbolicSparseColMatRef::new_checked(n, n, &ptr, None, &idx);
    let (mut perm, mut perm_inv) = (vec![0usize; n], vec![0usize; n]);
    let mut buf = faer::dyn_stack::MemBuffer::new(amd::order_scratch::<usize>(n, idx.len()));
    match amd::order(
        &mut perm,
        &mut perm_inv,
        a,
        amd::Control::default(),
        faer::dyn_stack::MemStack::new(&mut buf),
    ) {
        Ok(_) => perm,
        Err(_) => natural,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random sparse, diagonally weighted matrix: the factors reproduce it, and the solve
    /// matches a dense LU to round-off.
    #[test]
    fn solves_match_a_dense_lu_on_random_patterns() {
        let mut rng = crate::rng::SplitMix64(7);
        for &n in &[1usize, 2, 5, 40, 200] {
            let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
            for (j, col) in cols.iter_mut().enumerate() {
                col.push((j, 4.0 + rng.uniform()));
                for _ in 0..3 {
                    let r = (rng.uniform() * n as f64) as usize % n;
                    if r != j {
                        col.push((r, rng.uniform() - 0.5));
                    }
                }
                col.sort_by_key(|e| e.0);
                col.dedup_by_key(|e| e.0);
            }
            let mut col_ptr = vec![0usize];
            let (mut rows, mut vals) = (Vec::new(), Vec::new());
            for col in &cols {
                for &(r, v) in col {
                    rows.push(r);
                    vals.push(v);
                }
                col_ptr.push(rows.len());
            }
            let mut lu = StaticLu::new(n, &col_ptr, &rows);
            lu.factor(&vals).unwrap();
            let dense = faer::Mat::<f64>::from_fn(n, n, |i, j| {
                cols[j].iter().find(|e| e.0 == i).map_or(0.0, |e| e.1)
            });
            let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
            let bm = faer::Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
            let reference = crate::linalg::solve(&dense, &bm).unwrap();
            let mut x = b.clone();
            lu.solve_in_place(&mut x);
            for i in 0..n {
                assert!(
                    (x[i] - reference[(i, 0)]).abs() < 1e-12,
                    "n {n}, x[{i}] {} vs {}",
                    x[i],
                    reference[(i, 0)]
                );
            }
        }
    }

    /// A zero pivot in the static order is reported, not divided by.
    #[test]
    fn a_weak_pivot_is_reported() {
        // [[0, 1], [1, 0]]: no static diagonal pivot exists
        let col_ptr = [0, 2, 4];
        let rows = [0, 1, 0, 1];
        let vals = [0.0, 1.0, 1.0, 0.0];
        let mut lu = StaticLu::new(2, &col_ptr, &rows);
        assert!(lu.factor(&vals).is_err());
    }
}
