//! The cluster family of lumped networks: nodes from groups of FEM nodes that share a thermal
//! history (PHYSICS.md 7.2, "non-contact nodes fitted automatically").
//!
//! Every FEM node x has the steady temperatures `θ_i(x)` of the N unit-step fields with films
//! (its place between the fluids) and the first-moment temperatures `w_i(x) = [A⁻¹ M θ_i](x)`
//! scaled by each field's time scale (how late it gets there). FEM nodes are grouped by weighted
//! k-means on these features (weights: nodal capacitance), and each group a becomes a node:
//! - capacitance `C_a = Σ_{x∈a} ρ c V_x` (exact: the groups partition the body);
//! - ties: its share of each terminal's film, `B_am = Σ_{x∈a} h_m ∫_Γm N_x dA`;
//! - links: for each pair of touching groups, the conductance that best carries the exact FEM
//!   heat flows between them in the N steady fields, `Q_ab,i = Σ_{x∈a, y∈b} −K_xy (θ_i(x) − θ_i(y))`,
//!   across the groups' mean temperatures: `G_ab = Σ_i ΔX_i Q_ab,i / Σ_i ΔX_i²`, `G ≥ 0`.
//!
//! This network is the start of the same refinement as the contact family
//! ([`super::fit::refine`]); the number of groups is chosen by the error it buys.

use super::fit::{pick, refine, FitData, FitOptions, FitOutcome, Layout, Trial};
use super::network::Network;
use super::ReduceError;
use std::collections::HashMap;

/// FEM fields the cluster family needs.
#[derive(Debug, Clone)]
pub struct FieldData {
    /// Nodal capacitance `ρ c V_x` (J/K) per FEM node.
    pub weights: Vec<f64>,
    /// Steady unit-step fields with films, `[terminal][FEM node]` (K per K).
    pub theta: Vec<Vec<f64>>,
    /// First-moment fields `A⁻¹ M θ_i`, `[terminal][FEM node]` (K s).
    pub moment: Vec<Vec<f64>>,
    /// Film load per terminal: (FEM node, `h ∫ N_x dA` W/K).
    pub film_load: Vec<Vec<(u32, f64)>>,
    /// Off-diagonal conduction entries `(x, y, K_xy)` with x < y (W/K).
    pub conduction: Vec<(u32, u32, f64)>,
}

use crate::rng::SplitMix64 as Rng;

/// Weight of the first-moment features against the steady ones.
const MOMENT_FEATURE_WEIGHT: f64 = 0.3;

impl FieldData {
    /// Fluid-to-fluid matrix `Q_mi = H_m δ_mi − Σ_x f_m(x) θ_i(x)` (W/K, the consistent film
    /// heat into the body through terminal m with fluid i at 1 K), the stored energy of each
    /// field `Σ_x ρ c V_x θ_i(x)` (J/K) and the energy residual of the fields
    /// (`|Σ_m Q_mi|` over the largest flow: heat in equals heat out in a steady state).
    pub fn fluid_matrix(&self, films: &[f64]) -> (Vec<Vec<f64>>, Vec<f64>, f64) {
        let nt = self.theta.len();
        let mut q = vec![vec![0.0; nt]; nt];
        for m in 0..nt {
            for i in 0..nt {
                let load: f64 = self.film_load[m]
                    .iter()
                    .map(|&(x, f)| f * self.theta[i][x as usize])
                    .sum();
                q[m][i] = if m == i { films[m] } else { 0.0 } - load;
            }
        }
        let stored = (0..nt)
            .map(|i| self.weights.iter().zip(&self.theta[i]).map(|(w, t)| w * t).sum())
            .collect();
        let scale = q.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-300);
        let residual = (0..nt)
            .map(|i| (0..nt).map(|m| q[m][i]).sum::<f64>().abs() / scale)
            .fold(0.0, f64::max);
        (q, stored, residual)
    }

    /// Node-major feature vectors (FEM nodes x 2N).
    fn features(&self) -> (Vec<f64>, usize) {
        let nt = self.theta.len();
        let n = self.weights.len();
        let scale: Vec<f64> = (0..nt)
            .map(|i| {
                let num: f64 = (0..n).map(|x| self.weights[x] * self.moment[i][x].abs()).sum();
                let den: f64 = (0..n).map(|x| self.weights[x] * self.theta[i][x].abs()).sum();
                let tau = num / den.max(1e-300);
                if tau > 0.0 {
                    MOMENT_FEATURE_WEIGHT / tau
                } else {
                    0.0
                }
            })
            .collect();
        let d = 2 * nt;
        let mut f = vec![0.0; n * d];
        for x in 0..n {
            for i in 0..nt {
                f[x * d + i] = self.theta[i][x];
                f[x * d + nt + i] = self.moment[i][x] * scale[i];
            }
        }
        (f, d)
    }
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Weighted k-means (k-means++ start, Lloyd iterations). Returns labels 0..k' (k' ≤ k: groups
/// that end empty are dropped).
pub fn kmeans(features: &[f64], d: usize, weights: &[f64], k: usize, seed: u64) -> (Vec<usize>, usize) {
    let n = weights.len();
    let mut rng = Rng(seed);
    let mut centers: Vec<f64> = Vec::with_capacity(k * d);
    let wsum: f64 = weights.iter().sum();
    // k-means++: the first centre by weight, the next by weight x squared distance.
    let pick_by = |rng: &mut Rng, p: &[f64], total: f64| -> usize {
        let mut u = rng.uniform() * total;
        for (i, &v) in p.iter().enumerate() {
            u -= v;
            if u <= 0.0 {
                return i;
            }
        }
        p.len() - 1
    };
    let first = pick_by(&mut rng, weights, wsum);
    centers.extend_from_slice(&features[first * d..(first + 1) * d]);
    let mut best: Vec<f64> = (0..n)
        .map(|x| dist2(&features[x * d..(x + 1) * d], &centers[..d]))
        .collect();
    while centers.len() / d < k {
        let p: Vec<f64> = (0..n).map(|x| weights[x] * best[x]).collect();
        let total: f64 = p.iter().sum();
        if total <= 0.0 {
            break; // every node sits on a centre
        }
        let c = pick_by(&mut rng, &p, total);
        let start = centers.len();
        centers.extend_from_slice(&features[c * d..(c + 1) * d]);
        for x in 0..n {
            best[x] = best[x].min(dist2(&features[x * d..(x + 1) * d], &centers[start..start + d]));
        }
    }
    let kk = centers.len() / d;
    let mut label = vec![0usize; n];
    for _ in 0..100 {
        let mut changed = 0usize;
        for x in 0..n {
            let fx = &features[x * d..(x + 1) * d];
            let (mut bj, mut bd) = (0, f64::INFINITY);
            for j in 0..kk {
                let dd = dist2(fx, &centers[j * d..(j + 1) * d]);
                if dd < bd {
                    bd = dd;
                    bj = j;
                }
            }
            if label[x] != bj {
                changed += 1;
                label[x] = bj;
            }
        }
        let mut sum = vec![0.0; kk * d];
        let mut w = vec![0.0; kk];
        for x in 0..n {
            let j = label[x];
            w[j] += weights[x];
            for q in 0..d {
                sum[j * d + q] += weights[x] * features[x * d + q];
            }
        }
        for j in 0..kk {
            if w[j] > 0.0 {
                for q in 0..d {
                    centers[j * d + q] = sum[j * d + q] / w[j];
                }
            }
        }
        if changed == 0 {
            break;
        }
    }
    // Renumber, dropping empty groups.
    let mut map = vec![usize::MAX; kk];
    let mut next = 0;
    for l in label.iter_mut() {
        if map[*l] == usize::MAX {
            map[*l] = next;
            next += 1;
        }
        *l = map[*l];
    }
    (label, next)
}

/// The network of a grouping (see the module docs) and its layout.
pub fn aggregate(fd: &FieldData, label: &[usize], k: usize) -> (Network, Layout) {
    let nt = fd.theta.len();
    let mut c = vec![0.0; k];
    let mut xm = vec![vec![0.0; nt]; k];
    for (x, &a) in label.iter().enumerate() {
        c[a] += fd.weights[x];
        for i in 0..nt {
            xm[a][i] += fd.weights[x] * fd.theta[i][x];
        }
    }
    for a in 0..k {
        for i in 0..nt {
            xm[a][i] /= c[a].max(1e-300);
        }
    }
    let mut flows: HashMap<(usize, usize), Vec<f64>> = HashMap::new();
    for &(x, y, kxy) in &fd.conduction {
        let (a, b) = (label[x as usize], label[y as usize]);
        if a == b {
            continue;
        }
        let (lo, hi, sign) = if a < b { (a, b, 1.0) } else { (b, a, -1.0) };
        let q = flows.entry((lo, hi)).or_insert_with(|| vec![0.0; nt]);
        for i in 0..nt {
            q[i] += sign * (-kxy) * (fd.theta[i][x as usize] - fd.theta[i][y as usize]);
        }
    }
    let mut pairs: Vec<(usize, usize)> = flows.keys().copied().collect();
    pairs.sort_unstable();
    let mut g: Vec<f64> = pairs
        .iter()
        .map(|&(a, b)| {
            let q = &flows[&(a, b)];
            let (mut num, mut den) = (0.0, 0.0);
            for i in 0..nt {
                let dx = xm[a][i] - xm[b][i];
                num += dx * q[i];
                den += dx * dx;
            }
            if den > 0.0 {
                (num / den).max(0.0)
            } else {
                0.0
            }
        })
        .collect();
    let gmax = g.iter().fold(0.0f64, |m, &v| m.max(v)).max(1e-300);
    for v in &mut g {
        *v = v.max(1e-6 * gmax);
    }
    let mut ties = Vec::new();
    for (m, loads) in fd.film_load.iter().enumerate() {
        let mut share = vec![0.0; k];
        for &(x, h) in loads {
            share[label[x as usize]] += h;
        }
        for (a, &h) in share.iter().enumerate() {
            if h > 0.0 {
                ties.push((a, m, h));
            }
        }
    }
    let layout = Layout {
        nodes: k,
        pairs: pairs.clone(),
        ties: ties.iter().map(|t| (t.0, t.1)).collect(),
    };
    let net = Network {
        n_terminals: nt,
        capacitance: c,
        links: pairs.iter().zip(&g).map(|(&(a, b), &v)| (a, b, v)).collect(),
        ties,
    };
    (net, layout)
}

/// Group counts tried in automatic mode: 2N, 3N, ... up to `max_nodes` (at least 4 groups).
fn sizes(nt: usize, opts: &FitOptions) -> Vec<usize> {
    if let Some(k) = opts.nodes {
        return vec![k];
    }
    let mut out = Vec::new();
    let mut j = 2;
    loop {
        let k = (j * nt).max(2 * j);
        if k > opts.max_nodes.max(4) {
            break;
        }
        out.push(k);
        j += 1;
    }
    if out.is_empty() {
        out.push(opts.max_nodes.max(4));
    }
    out
}

/// Fit the cluster family: the fewest groups that meet the target, else the most accurate of
/// those tried. A size whose refinement fails is recorded in the trials and skipped.
pub fn fit_clusters(data: &FitData, fd: &FieldData, opts: &FitOptions) -> Result<FitOutcome, ReduceError> {
    let nt = data.ties.len();
    let (features, d) = fd.features();
    let mut trials = Vec::new();
    let mut candidates = Vec::new();
    let mut last_error = None;
    for k in sizes(nt, opts) {
        let (label, kk) = kmeans(&features, d, &fd.weights, k, 0x5EED + k as u64);
        let (net, layout) = aggregate(fd, &label, kk);
        match refine(data, &net, &layout, opts, "clusters") {
            Ok(out) => {
                trials.extend(out.trials.clone());
                let met = out.max_error <= opts.target_error;
                candidates.push(out);
                if met {
                    break;
                }
            }
            Err(e) => {
                trials.push(Trial {
                    nodes: kk,
                    internal_nodes: 0,
                    max_error_relative: f64::NAN,
                    iterations: 0,
                    stop_reason: format!("clusters: {e}"),
                });
                last_error = Some(e);
            }
        }
    }
    if candidates.is_empty() {
        return Err(last_error.unwrap_or_else(|| ReduceError::Fit("no network size was tried".into())));
    }
    pick(candidates, trials, opts.target_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_separates_two_blobs_and_drops_nothing() {
        let f = vec![0.0, 0.1, 0.05, 1.0, 1.1, 0.95];
        let w = vec![1.0; 6];
        let (l, k) = kmeans(&f, 1, &w, 2, 7);
        assert_eq!(k, 2);
        assert!(l[0] == l[1] && l[1] == l[2] && l[3] == l[4] && l[4] == l[5] && l[0] != l[3]);
        // Identical points: fewer groups than asked, never an empty one.
        let (_, k) = kmeans(&[1.0; 4], 1, &[1.0; 4], 3, 1);
        assert_eq!(k, 1);
    }

    #[test]
    fn aggregation_of_a_chain_is_exact() {
        // A 1-D chain of 4 FEM nodes, unit conductances, fluid 0 tied to node 0 and fluid 1 to
        // node 3 by 1 W/K each: θ_0 = [4, 3, 2, 1]/5. Grouping {0, 1} and {2, 3} carries the flow
        // 1/5 W across a mean difference (3.5 − 1.5)/5: G = 0.5 W/K.
        let theta0 = vec![0.8, 0.6, 0.4, 0.2];
        let theta1: Vec<f64> = theta0.iter().map(|v| 1.0 - v).collect();
        let fd = FieldData {
            weights: vec![1.0; 4],
            theta: vec![theta0, theta1],
            moment: vec![vec![0.0; 4]; 2],
            film_load: vec![vec![(0, 1.0)], vec![(3, 1.0)]],
            conduction: vec![(0, 1, -1.0), (1, 2, -1.0), (2, 3, -1.0)],
        };
        let (net, layout) = aggregate(&fd, &[0, 0, 1, 1], 2);
        assert_eq!(layout.pairs, vec![(0, 1)]);
        assert!((net.links[0].2 - 0.5).abs() < 1e-12, "{:?}", net.links);
        assert_eq!(net.capacitance, vec![2.0, 2.0]);
        assert_eq!(net.ties, vec![(0, 0, 1.0), (1, 1, 1.0)]);
    }
}
