//! Fitting a lumped network to FEM step responses (PHYSICS.md 7.2), without trial and error.
//!
//! 1. Links between contact nodes come from the film-de-embedded steady matrix (exact steady
//!    state); capacitances from non-negative least squares on the first moments `E_mi(∞)`
//!    (linear in C for fixed links).
//! 2. Levenberg–Marquardt then refines every capacitance and link (in logarithms, so they stay
//!    positive) against the whole absorbed-heat history of the N single-terminal unit steps,
//!    each curve scaled by its own maximum (the accuracy metric of 7.2), with the steady
//!    fluid-to-fluid matrix kept as weighted residuals.
//! 3. Internal (non-contact) nodes are added one at a time, each tied to every other node, and
//!    the count is chosen by the error it buys.
//!
//! That *contact* family is the paper's topology. When the FEM fields are at hand the reduction
//! uses the *cluster* family instead ([`super::cluster`]): the body's nodes are grouped by their
//! steady temperatures, each group becomes a node with its exact capacitance, its share of each
//! terminal's film and links from the exact FEM heat flows between groups, and the same
//! refinement follows; the number of groups is chosen by the error it buys.

use super::network::{Input, Network};
use super::ReduceError;
use crate::optim::{levenberg_marquardt_parallel, nnls, LmOptions};
use faer::Mat;

/// FEM reference data for the fit.
#[derive(Debug, Clone)]
pub struct FitData {
    /// Film per terminal (W/K).
    pub ties: Vec<f64>,
    /// Steady fluid-to-fluid matrix from FEM (W/K).
    pub fluid_matrix: Vec<Vec<f64>>,
    /// Contact-node Laplacian (de-embedded), the starting links.
    pub contact_laplacian: Vec<Vec<f64>>,
    /// The fitted inputs (unit steps).
    pub inputs: Vec<Input>,
    /// Time grid (s).
    pub times: Vec<f64>,
    /// FEM absorbed heat `[input][terminal][time]` (J).
    pub fem: Vec<Vec<Vec<f64>>>,
    /// FEM absorbed heat at equilibrium (tail-corrected) `[input][terminal]` (J).
    pub fem_final: Vec<Vec<f64>>,
    /// ρ c V of the body (J/K).
    pub body_capacitance: f64,
}

/// Fit settings.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// Fixed number of internal nodes, or None for automatic.
    pub internal_nodes: Option<usize>,
    /// Largest number of internal nodes tried in automatic mode.
    pub max_internal_nodes: usize,
    /// Target of the worst per-terminal error (7.2 metric).
    pub target_error: f64,
    /// Weight of the steady-matrix residuals relative to the history residuals.
    pub steady_weight: f64,
    /// Cluster family: fixed number of nodes, or None to choose by the error it buys.
    pub nodes: Option<usize>,
    /// Cluster family: largest number of nodes tried in automatic mode.
    pub max_nodes: usize,
    /// Levenberg–Marquardt iteration limit per network size.
    pub max_iterations: usize,
    /// Curves are judged with their 7.2-metric denominator floored at this fraction of their
    /// input's largest response. A coupling smaller than that (two mounts at the ends of an
    /// actuator: 4e-6 of the main response) is below the FEM's own discretization error, so its
    /// relative error says nothing about the network; the strict metric is still reported.
    /// The fit's residuals use the same floor.
    pub coupling_floor: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            internal_nodes: None,
            max_internal_nodes: 3,
            target_error: 0.02,
            steady_weight: 1.0,
            nodes: None,
            max_nodes: 60,
            max_iterations: 400,
            coupling_floor: 1e-3,
        }
    }
}

/// One tried network size.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Trial {
    /// Nodes in all.
    pub nodes: usize,
    /// Internal (non-contact) nodes.
    pub internal_nodes: usize,
    /// Worst error on the fitted inputs.
    pub max_error_relative: f64,
    /// LM iterations.
    pub iterations: usize,
    /// LM stopping test.
    pub stop_reason: String,
}

/// Result of the fit.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The chosen network.
    pub network: Network,
    /// Errors `[input][terminal]` on the fitted inputs.
    pub errors: Vec<Vec<f64>>,
    /// Worst of them.
    pub max_error: f64,
    /// RMS of the scaled residuals.
    pub rms_residual: f64,
    /// Every size tried.
    pub trials: Vec<Trial>,
}

/// The 7.2 metric per terminal: `max_t |E_LP − E_FEM| / max_t |E_FEM|`.
pub fn curve_errors(lp: &[Vec<f64>], fem: &[Vec<f64>]) -> Vec<f64> {
    curve_errors_floored(lp, fem, 0.0)
}

/// The 7.2 metric with the denominator floored at `floor` times the largest response of the
/// input over all terminals.
pub fn curve_errors_floored(lp: &[Vec<f64>], fem: &[Vec<f64>], floor: f64) -> Vec<f64> {
    let global = fem.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    lp.iter()
        .zip(fem)
        .map(|(a, b)| {
            let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(floor * global);
            let d = a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            if scale > 0.0 {
                d / scale
            } else {
                d
            }
        })
        .collect()
}

/// Link topology for `n_contact` contact and `k` internal nodes: every pair.
fn topology(n_contact: usize, k: usize) -> Vec<(usize, usize)> {
    let n = n_contact + k;
    (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j))).collect()
}

/// The structure of a network under refinement: links and ties (node, terminal). Parameters are
/// `[ln C (nodes) | ln G (links) | ln w (ties of terminals with several ties)]`; the ties of a
/// terminal share its total film `H_m` in proportion to `w`.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Nodes.
    pub nodes: usize,
    /// Linked node pairs.
    pub pairs: Vec<(usize, usize)>,
    /// Ties (node, terminal).
    pub ties: Vec<(usize, usize)>,
}

impl Layout {
    fn free_ties(&self, nt: usize) -> Vec<bool> {
        let mut count = vec![0usize; nt];
        for t in &self.ties {
            count[t.1] += 1;
        }
        self.ties.iter().map(|t| count[t.1] > 1).collect()
    }

    /// Parameters of a network with this layout.
    pub fn parameters(&self, net: &Network) -> Vec<f64> {
        let floor = 1e-12 * net.capacitance.iter().fold(0.0f64, |a, &b| a.max(b)).max(1e-300);
        let mut p: Vec<f64> = net.capacitance.iter().map(|c| c.max(floor).ln()).collect();
        p.extend(net.links.iter().map(|l| l.2.max(1e-300).ln()));
        let free = self.free_ties(net.n_terminals);
        for (t, f) in net.ties.iter().zip(free) {
            if f {
                p.push(t.2.max(1e-300).ln());
            }
        }
        p
    }

    /// The network of parameters `p`, with terminal films `films`.
    pub fn network(&self, p: &[f64], films: &[f64]) -> Network {
        let nt = films.len();
        let n = self.nodes;
        // Logarithmic parameters, clamped so that a trial step cannot overflow.
        let ex = |x: &f64| x.clamp(-60.0, 60.0).exp();
        let capacitance: Vec<f64> = p[..n].iter().map(ex).collect();
        let np = self.pairs.len();
        let links = self
            .pairs
            .iter()
            .zip(&p[n..n + np])
            .map(|(&(a, b), x)| (a, b, ex(x)))
            .collect();
        let free = self.free_ties(nt);
        let mut w = Vec::with_capacity(self.ties.len());
        let mut k = n + np;
        for f in &free {
            if *f {
                w.push(ex(&p[k]));
                k += 1;
            } else {
                w.push(1.0);
            }
        }
        let mut sum = vec![0.0; nt];
        for (t, wi) in self.ties.iter().zip(&w) {
            sum[t.1] += wi;
        }
        let ties = self
            .ties
            .iter()
            .zip(&w)
            .map(|(&(a, m), wi)| (a, m, films[m] * wi / sum[m]))
            .collect();
        Network {
            n_terminals: nt,
            capacitance,
            links,
            ties,
        }
    }
}

struct Problem<'a> {
    data: &'a FitData,
    layout: Layout,
    scales: Vec<Vec<f64>>,
    steady_scale: Vec<Vec<f64>>,
    steady_weight: f64,
    /// The fit's time grid with the equilibrium appended.
    times: Vec<f64>,
    /// When every input is a single step at t = 0: (stepped terminal, amplitude) per input, so
    /// that the inputs share one table of exponentials.
    steps: Option<Vec<(usize, f64)>>,
}

/// (terminal, amplitude) of each input when all are single steps at t = 0.
fn single_steps(inputs: &[Input], nt: usize) -> Option<Vec<(usize, f64)>> {
    inputs
        .iter()
        .map(|inp| {
            let on: Vec<usize> = (0..nt).filter(|&m| !inp.per_terminal[m].is_empty()).collect();
            match (on.as_slice(), on.first().map(|&m| inp.per_terminal[m].as_slice())) {
                ([m], Some([(t0, a)])) if *t0 == 0.0 => Some((*m, *a)),
                _ => None,
            }
        })
        .collect()
}

impl Problem<'_> {
    fn nt(&self) -> usize {
        self.data.ties.len()
    }
    fn residual_count(&self) -> usize {
        let nt = self.nt();
        self.data.inputs.len() * nt * (self.data.times.len() + 1) + nt * nt
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) -> Result<(), ReduceError> {
        let nt = self.nt();
        let net = self.layout.network(p, &self.data.ties);
        let modes = net.modes().map_err(|e| ReduceError::Fit(e.to_string()))?;
        let mut r = 0;
        let times = &self.times;
        let table = self
            .steps
            .as_ref()
            .map(|_| net.unit_step_responses(&modes, times));
        for (i, input) in self.data.inputs.iter().enumerate() {
            let e = match (&self.steps, &table) {
                (Some(st), Some(tb)) => {
                    let (j, a) = st[i];
                    tb[j].iter().map(|v| v.iter().map(|x| a * x).collect()).collect()
                }
                _ => net.absorbed(&modes, input, times),
            };
            for m in 0..nt {
                let s = self.scales[i][m];
                for (k, v) in e[m].iter().enumerate() {
                    let fem = if k < self.data.times.len() {
                        self.data.fem[i][m][k]
                    } else {
                        self.data.fem_final[i][m]
                    };
                    out[r] = (v - fem) / s;
                    r += 1;
                }
            }
        }
        let lf = net
            .steady_fluid_matrix()
            .map_err(|e| ReduceError::Fit(e.to_string()))?;
        for m in 0..nt {
            for i in 0..nt {
                out[r] =
                    self.steady_weight * (lf[m][i] - self.data.fluid_matrix[m][i]) / self.steady_scale[m][i];
                r += 1;
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(ReduceError::Fit("non-finite network response".into()));
        }
        Ok(())
    }
}

/// Errors of a network on given inputs, against FEM curves `[input][terminal][time]`, each
/// denominator floored at `floor` times the input's largest response.
pub fn network_errors(
    net: &Network,
    inputs: &[Input],
    times: &[f64],
    fem: &[Vec<Vec<f64>>],
    floor: f64,
) -> Result<Vec<Vec<f64>>, ReduceError> {
    let modes = net.modes().map_err(|e| ReduceError::Fit(e.to_string()))?;
    Ok(inputs
        .iter()
        .zip(fem)
        .map(|(inp, f)| curve_errors_floored(&net.absorbed(&modes, inp, times), f, floor))
        .collect())
}

/// Contact family start: one contact node per terminal, links from the de-embedded steady
/// matrix, capacitances by NNLS on the first moments.
fn initial_contact_network(data: &FitData) -> Result<(Network, Layout), ReduceError> {
    let nt = data.ties.len();
    let pairs = topology(nt, 0);
    let gmax = pairs
        .iter()
        .map(|&(a, b)| -data.contact_laplacian[a][b])
        .fold(0.0, f64::max)
        .max(1e-12);
    let links: Vec<(usize, usize, f64)> = pairs
        .iter()
        .map(|&(a, b)| (a, b, (-data.contact_laplacian[a][b]).max(1e-9 * gmax)))
        .collect();
    let mut net = Network {
        n_terminals: nt,
        capacitance: vec![1.0; nt],
        links,
        ties: (0..nt).map(|m| (m, m, data.ties[m])).collect(),
    };
    // NNLS on the first moments: E_mi(∞) = Σ_n C_n B^n_mi, each entry scaled like the fit.
    let basis = net
        .first_moment_basis()
        .map_err(|e| ReduceError::Fit(e.to_string()))?;
    let rows = nt * nt;
    let scale = |m: usize, i: usize| data.fem_final[i][m].abs().max(1e-9);
    let a = Mat::from_fn(rows, nt, |r, n| basis[n][r / nt][r % nt] / scale(r / nt, r % nt));
    let b: Vec<f64> = (0..rows)
        .map(|r| data.fem_final[r % nt][r / nt] / scale(r / nt, r % nt))
        .collect();
    let (c, _) = nnls(&a, &b);
    let floor = 1e-4 * data.body_capacitance / nt as f64;
    net.capacitance = c.iter().map(|&x| x.max(floor)).collect();
    let layout = Layout {
        nodes: nt,
        pairs,
        ties: (0..nt).map(|m| (m, m)).collect(),
    };
    Ok((net, layout))
}

/// Add one internal node linked to every existing node: it takes 15 % of the capacitance, its
/// links a tenth of the mean existing link.
fn grow(net: &Network, layout: &Layout, body_c: f64) -> (Network, Layout) {
    let n_old = net.nodes();
    let total: f64 = net.capacitance.iter().sum();
    let share = 0.15 * total.min(body_c);
    let mut capacitance: Vec<f64> = net
        .capacitance
        .iter()
        .map(|v| v * (1.0 - share / total))
        .collect();
    capacitance.push(share);
    let mean_link = net.links.iter().map(|l| l.2).sum::<f64>() / net.links.len().max(1) as f64;
    let mut links = net.links.clone();
    let mut pairs = layout.pairs.clone();
    for x in 0..n_old {
        pairs.push((x, n_old));
        links.push((x, n_old, (0.1 * mean_link).max(1e-12)));
    }
    (
        Network {
            capacitance,
            links,
            ..net.clone()
        },
        Layout {
            nodes: n_old + 1,
            pairs,
            ties: layout.ties.clone(),
        },
    )
}

/// Residual scales of the fit: each curve by its own largest value (floored at `floor` times
/// the input's largest), each steady entry by its own magnitude (floored at 1e-3 of the largest).
fn scales(data: &FitData, floor: f64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let nt = data.ties.len();
    let curves: Vec<Vec<f64>> = (0..data.inputs.len())
        .map(|i| {
            let global = (0..nt).map(|m| data.fem_final[i][m].abs()).fold(0.0, f64::max);
            (0..nt)
                .map(|m| {
                    let s = data.fem[i][m]
                        .iter()
                        .fold(data.fem_final[i][m].abs(), |a, v| a.max(v.abs()));
                    s.max(floor * global).max(1e-300)
                })
                .collect()
        })
        .collect();
    let lf_max = data
        .fluid_matrix
        .iter()
        .enumerate()
        .map(|(i, r)| r[i].abs())
        .fold(0.0, f64::max);
    let steady: Vec<Vec<f64>> = data
        .fluid_matrix
        .iter()
        .map(|r| r.iter().map(|v| v.abs().max(1e-3 * lf_max).max(1e-300)).collect())
        .collect();
    (curves, steady)
}

/// Refine a network of the given layout against the FEM data (Levenberg–Marquardt); a run that
/// does not converge is an error.
pub fn refine(
    data: &FitData,
    start: &Network,
    layout: &Layout,
    opts: &FitOptions,
    label: &str,
) -> Result<FitOutcome, ReduceError> {
    let p0 = layout.parameters(start);
    if p0.iter().any(|v| !v.is_finite()) {
        return Err(ReduceError::Fit(format!(
            "non-finite initial network parameters ({label})"
        )));
    }
    let (curve_scale, steady_scale) = scales(data, opts.coupling_floor);
    let prob = Problem {
        data,
        layout: layout.clone(),
        scales: curve_scale,
        steady_scale,
        steady_weight: opts.steady_weight,
        times: data.times.iter().copied().chain([1e30]).collect(), // 1e30: equilibrium
        steps: single_steps(&data.inputs, data.ties.len()),
    };
    let m = prob.residual_count();
    let lm_opts = LmOptions {
        max_iterations: opts.max_iterations,
        cost_tolerance: 1e-7,
        // A network whose cost falls by less than 0.1 % over 20 iterations has reached what
        // the refinement can give it: a slowly creeping LM changes no reported figure.
        stall_window: 20,
        stall_tolerance: 1e-3,
        ..Default::default()
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let r = levenberg_marquardt_parallel(
        |x: &[f64], out: &mut [f64]| prob.residuals(x, out),
        &p0,
        m,
        &lm_opts,
        threads,
    )?;
    let k = layout.nodes
        - layout
            .ties
            .iter()
            .map(|t| t.0)
            .collect::<std::collections::BTreeSet<_>>()
            .len();
    if !r.converged {
        return Err(ReduceError::Fit(format!(
            "network fit ({label}, {} nodes) did not converge in {} iterations (cost {:.3e})",
            layout.nodes, r.iterations, r.cost
        )));
    }
    let net = layout.network(&r.x, &data.ties);
    let errors = network_errors(&net, &data.inputs, &data.times, &data.fem, opts.coupling_floor)?;
    let max_error = errors.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
    let rms = (2.0 * r.cost / m as f64).sqrt();
    let trial = Trial {
        nodes: layout.nodes,
        internal_nodes: k,
        max_error_relative: max_error,
        iterations: r.iterations,
        stop_reason: format!("{label}: {}", r.reason),
    };
    Ok(FitOutcome {
        network: net,
        errors,
        max_error,
        rms_residual: rms,
        trials: vec![trial],
    })
}

/// Fit the contact family (see module docs): one contact node per terminal and `internal_nodes`
/// fully linked internal nodes (or, with `None`, the fewest up to `max_internal_nodes` that
/// meet the target, else the most accurate).
pub fn fit_network(data: &FitData, opts: &FitOptions) -> Result<FitOutcome, ReduceError> {
    let mut trials = Vec::new();
    let mut candidates: Vec<FitOutcome> = Vec::new();
    let max_k = opts.internal_nodes.unwrap_or(opts.max_internal_nodes);
    let (mut net, mut layout) = initial_contact_network(data)?;
    for k in 0..=max_k {
        if k > 0 {
            (net, layout) = grow(&net, &layout, data.body_capacitance);
        }
        let out = refine(data, &net, &layout, opts, "contacts")?;
        net = out.network.clone();
        trials.extend(out.trials.clone());
        if opts.internal_nodes.is_none_or(|kk| kk == k) {
            candidates.push(out);
        }
        if opts.internal_nodes.is_none() && candidates.iter().any(|o| o.max_error <= opts.target_error) {
            break;
        }
    }
    pick(candidates, trials, opts.target_error)
}

/// The smallest network meeting the target, else the most accurate.
pub fn pick(
    mut candidates: Vec<FitOutcome>,
    trials: Vec<Trial>,
    target: f64,
) -> Result<FitOutcome, ReduceError> {
    let pick = candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.max_error <= target)
        .min_by_key(|(_, c)| c.network.nodes())
        .map(|(i, _)| i)
        .or_else(|| {
            candidates
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.max_error.total_cmp(&b.1.max_error))
                .map(|(i, _)| i)
        })
        .ok_or_else(|| ReduceError::Fit("no network size was tried".into()))?;
    let mut outcome = candidates.swap_remove(pick);
    outcome.trials = trials;
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reduce::network::{Input, Network};

    /// Data of a known network, as the FEM would deliver it.
    fn data_of(net: &Network, t_end: f64) -> FitData {
        let nt = net.n_terminals;
        let times: Vec<f64> = (0..50)
            .map(|k| t_end * 10f64.powf(-3.0 + 3.0 * k as f64 / 49.0))
            .collect();
        let modes = net.modes().unwrap();
        let inputs: Vec<Input> = (0..nt).map(|i| Input::step(nt, i, 1.0, "s")).collect();
        let mut fem = Vec::new();
        let mut fem_final = Vec::new();
        for inp in &inputs {
            let mut t = times.clone();
            t.push(1e30);
            let e = net.absorbed(&modes, inp, &t);
            fem.push(e.iter().map(|v| v[..times.len()].to_vec()).collect());
            fem_final.push(e.iter().map(|v| v[times.len()]).collect());
        }
        let lf = net.steady_fluid_matrix().unwrap();
        let films = net.terminal_films();
        let contact = crate::reduce::conductance::deembed_films(&lf, &films).unwrap();
        FitData {
            ties: films,
            fluid_matrix: lf,
            contact_laplacian: contact,
            inputs,
            times,
            fem,
            fem_final,
            body_capacitance: net.capacitance.iter().sum(),
        }
    }

    /// PHYSICS.md V13: an analytic 3-node body with C = [2, 5, 1] kJ/K and known links, driven
    /// by unit steps, is recovered to 1 % (capacitances) with the absorbed-heat sum exact.
    #[test]
    fn v13_three_node_body_is_recovered() {
        let net = Network {
            n_terminals: 3,
            capacitance: vec![2000.0, 5000.0, 1000.0],
            links: vec![(0, 1, 3.0), (1, 2, 1.5), (0, 2, 0.5)],
            ties: vec![(0, 0, 10.0), (1, 1, 20.0), (2, 2, 5.0)],
        };
        let data = data_of(&net, 5000.0);
        let out = fit_network(
            &data,
            &FitOptions {
                internal_nodes: Some(0),
                ..Default::default()
            },
        )
        .unwrap();
        for (c, e) in out.network.capacitance.iter().zip(&net.capacitance) {
            assert!((c / e - 1.0).abs() < 0.01, "C {c} vs {e}");
        }
        let total: f64 = out.network.capacitance.iter().sum();
        assert!((total / 8000.0 - 1.0).abs() < 1e-3);
        assert!(out.max_error < 1e-3, "{}", out.max_error);
    }

    /// A 3-terminal body with one hidden internal node: the automatic size finds it.
    #[test]
    fn hidden_internal_node_is_found_automatically() {
        let net = Network {
            n_terminals: 3,
            capacitance: vec![500.0, 800.0, 300.0, 6000.0],
            links: vec![(0, 1, 2.0), (0, 3, 1.0), (1, 3, 0.7), (2, 3, 0.4)],
            ties: vec![(0, 0, 10.0), (1, 1, 20.0), (2, 2, 5.0)],
        };
        let data = data_of(&net, 20000.0);
        let out = fit_network(&data, &FitOptions::default()).unwrap();
        assert!(out.max_error < 0.02, "{} with {:?}", out.max_error, out.trials);
        assert!(out.network.nodes() >= 4);
    }
}
