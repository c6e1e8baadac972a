//! Fill-reducing ordering for the sparse Cholesky factor: geometric nested dissection.
//!
//! The node set is cut in two at the median coordinate of its longest bounding-box axis; the
//! nodes on one side that touch the other form the separator, which is numbered last; both
//! halves are dissected the same way until a part has at most `LEAF` nodes. On tetrahedral
//! meshes of solids this gives a factor with markedly less fill than approximate minimum
//! degree at large sizes (measured by `cargo run --release --example bench_fem`), which
//! shortens the factorization and, more, every triangular solve of a transient.

/// Parts of at most this many nodes are not cut further.
const LEAF: usize = 96;

/// Nested-dissection permutation: `perm[k]` is the node placed at position k.
pub fn nested_dissection(coords: &[[f64; 3]], col_ptr: &[usize], row_idx: &[usize]) -> Vec<usize> {
    let n = coords.len();
    let mut perm = Vec::with_capacity(n);
    // Part marks: nodes of the part being cut carry its id.
    let mut part = vec![0u32; n];
    let mut next_id = 1u32;
    // Explicit stack of parts (nodes, id). The order is built in reverse (a part's separator,
    // then its halves) and flipped at the end, so every separator follows both its halves.
    let mut rev: Vec<usize> = Vec::with_capacity(n);
    let mut stack: Vec<(Vec<usize>, u32)> = vec![((0..n).collect(), 0)];
    while let Some((nodes, id)) = stack.pop() {
        if nodes.len() <= LEAF {
            rev.extend(nodes.iter().rev());
            continue;
        }
        // Longest axis and its median.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &v in &nodes {
            for d in 0..3 {
                lo[d] = lo[d].min(coords[v][d]);
                hi[d] = hi[d].max(coords[v][d]);
            }
        }
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        let mut sorted = nodes;
        let mid = sorted.len() / 2;
        sorted.select_nth_unstable_by(mid, |&a, &b| coords[a][axis].total_cmp(&coords[b][axis]));
        let (left_id, right_id) = (next_id, next_id + 1);
        next_id += 2;
        for (k, &v) in sorted.iter().enumerate() {
            part[v] = if k < mid { left_id } else { right_id };
        }
        // Separator: left nodes with a neighbour on the right.
        let mut left = Vec::with_capacity(mid);
        let mut sep = Vec::new();
        for &v in &sorted[..mid] {
            let touches = row_idx[col_ptr[v]..col_ptr[v + 1]]
                .iter()
                .any(|&u| part[u] == right_id);
            if touches {
                sep.push(v);
            } else {
                left.push(v);
            }
        }
        let right = sorted[mid..].to_vec();
        // Built in reverse: separator first (it ends last), then the halves.
        rev.extend(sep.iter().rev());
        for v in &sep {
            part[*v] = id; // out of both halves
        }
        if left.is_empty() && right.is_empty() {
            continue;
        }
        stack.push((left, left_id));
        stack.push((right, right_id));
    }
    perm.extend(rev.into_iter().rev());
    perm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ordering_is_a_permutation_and_separates() {
        // A 20 x 20 x 20 grid graph (6-neighbour).
        let m = 20usize;
        let idx = |i: usize, j: usize, k: usize| (i * m + j) * m + k;
        let n = m * m * m;
        let mut coords = vec![[0.0; 3]; n];
        let mut cols: Vec<Vec<usize>> = vec![Vec::new(); n];
        for i in 0..m {
            for j in 0..m {
                for k in 0..m {
                    let v = idx(i, j, k);
                    coords[v] = [i as f64, j as f64, k as f64];
                    cols[v].push(v);
                    for (di, dj, dk) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                        let (a, b, c) = (i + di, j + dj, k + dk);
                        if a < m && b < m && c < m {
                            cols[v].push(idx(a, b, c));
                            cols[idx(a, b, c)].push(v);
                        }
                    }
                }
            }
        }
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        for c in &mut cols {
            c.sort_unstable();
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        let perm = nested_dissection(&coords, &col_ptr, &row_idx);
        let mut seen = vec![false; n];
        for &v in &perm {
            assert!(!seen[v]);
            seen[v] = true;
        }
        assert_eq!(perm.len(), n);
        // The top separator (numbered last) is one grid plane: 400 nodes.
        let plane = (0..3).any(|d| {
            perm[n - 400..]
                .iter()
                .all(|&v| coords[v][d] == coords[perm[n - 1]][d])
        });
        assert!(plane, "the last 400 nodes lie in one grid plane");
    }
}
