//! The lumped network of a component and its exact response (PHYSICS.md 7.2).
//!
//! Nodes carry capacitances (J/K; a node of zero capacitance is arithmetic). Links are direct
//! conductances between nodes. *Ties* are films between a terminal's fluid and a node: a
//! terminal may be tied to several nodes (its wall split into patches that run at different
//! temperatures), a node tied to any fluid is a *contact* node, the others are *internal*.
//! With `B` the node x terminal tie matrix (W/K):
//! `C x' = −A x + B u(t)`, `A = Lap(links) + diag(B 1)`, `Q_m = Σ_a B_am (u_m − x_a)` into the body.
//!
//! The heat *absorbed* through terminal m is `E_m(t) = ∫₀ᵗ (Q_m − Q⁰_m) dτ`, `Q⁰` the
//! quasi-steady (`c = 0`) response. With the steady fields `X = A⁻¹ B` and the modes of the
//! symmetric `M = C^½ A⁻¹ C^½ = V diag(μ) Vᵀ` (μ = 1/λ, time constants), `P = Vᵀ C^½ X`:
//! a unit step of terminal i gives `E_mi(t) = Ef_mi − Σ_q P_qm P_qi e^{−t/μ_q}` with
//! `Ef = Xᵀ C X` (the first moments), and a unit ramp `Ef_mi t − Σ_q P_qm P_qi μ_q (1 − e^{−t/μ_q})`;
//! piecewise-linear inputs are sums of both. These are exact, so the fit compares the FEM with
//! the network itself, not with a time-stepped approximation of it. The time-constant form is
//! used (not the eigenvalues of `C^-½ A C^-½`) because the slow modes that carry the stored heat
//! are then the large, accurately computed eigenvalues, and arithmetic nodes (C = 0) simply
//! give modes of zero time constant.

use crate::linalg;
use faer::Mat;

/// A lumped RC network of a component.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// Number of terminals (fluids).
    pub n_terminals: usize,
    /// Capacitance per node (J/K).
    pub capacitance: Vec<f64>,
    /// Direct links (node a, node b, W/K).
    pub links: Vec<(usize, usize, f64)>,
    /// Films (node, terminal, W/K).
    pub ties: Vec<(usize, usize, f64)>,
}

/// A piecewise-linear input history per terminal (relative temperature, K): points `(t, value)`
/// with strictly increasing t >= 0; the value is 0 before the first point (a jump there is a
/// step) and held after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct Input {
    /// Name for reports.
    pub name: String,
    /// Per terminal: points (t s, value K).
    pub per_terminal: Vec<Vec<(f64, f64)>>,
}

impl Input {
    /// Unit step of one terminal at t = 0, others held.
    pub fn step(n: usize, terminal: usize, amplitude: f64, name: &str) -> Self {
        let mut per_terminal = vec![Vec::new(); n];
        per_terminal[terminal] = vec![(0.0, amplitude)];
        Self {
            name: name.into(),
            per_terminal,
        }
    }

    /// Value of terminal `m` at time t.
    pub fn value(&self, m: usize, t: f64) -> f64 {
        let p = &self.per_terminal[m];
        if p.is_empty() || t < p[0].0 {
            return 0.0;
        }
        for w in p.windows(2) {
            if t <= w[1].0 {
                return w[0].1 + (w[1].1 - w[0].1) * (t - w[0].0) / (w[1].0 - w[0].0);
            }
        }
        p[p.len() - 1].1
    }

    /// Decompose terminal m's history into (time, step amplitude, ramp slope change) terms.
    fn terms(&self, m: usize) -> Vec<(f64, f64, f64)> {
        let p = &self.per_terminal[m];
        let mut out = Vec::new();
        if p.is_empty() {
            return out;
        }
        let mut prev_slope = 0.0;
        for k in 0..p.len() {
            let step = if k == 0 { p[0].1 } else { 0.0 };
            let slope = if k + 1 < p.len() {
                (p[k + 1].1 - p[k].1) / (p[k + 1].0 - p[k].0)
            } else {
                0.0
            };
            out.push((p[k].0, step, slope - prev_slope));
            prev_slope = slope;
        }
        out
    }
}

/// Modal data of a network (see the module docs).
pub struct Modes {
    /// Time constants μ (s), zero for the modes of arithmetic nodes.
    pub time_constant_s: Vec<f64>,
    /// `P = Vᵀ C^½ X` (modes x terminals, J^½/K).
    pub p: Mat<f64>,
    /// First moments `Ef = Xᵀ C X` (terminals x terminals, J/K).
    pub first_moment: Mat<f64>,
    /// Steady fields `X = A⁻¹ B` (nodes x terminals).
    pub steady_field: Mat<f64>,
}

impl Network {
    /// Total number of nodes.
    pub fn nodes(&self) -> usize {
        self.capacitance.len()
    }

    /// The node x terminal tie matrix `B` (W/K).
    pub fn tie_matrix(&self) -> Mat<f64> {
        let mut b = Mat::<f64>::zeros(self.nodes(), self.n_terminals);
        for &(a, m, h) in &self.ties {
            b[(a, m)] += h;
        }
        b
    }

    /// Total film of each terminal (W/K).
    pub fn terminal_films(&self) -> Vec<f64> {
        let mut h = vec![0.0; self.n_terminals];
        for &(_, m, g) in &self.ties {
            h[m] += g;
        }
        h
    }

    /// The terminal with the largest tie to node `a`, if it is a contact node.
    pub fn primary_terminal(&self, a: usize) -> Option<usize> {
        self.ties
            .iter()
            .filter(|t| t.0 == a && t.2 > 0.0)
            .max_by(|x, y| x.2.total_cmp(&y.2))
            .map(|t| t.1)
    }

    /// `A = Lap(links) + diag(B 1)`.
    pub fn system(&self) -> Mat<f64> {
        let n = self.nodes();
        let mut a = Mat::<f64>::zeros(n, n);
        for &(i, j, g) in &self.links {
            a[(i, i)] += g;
            a[(j, j)] += g;
            a[(i, j)] -= g;
            a[(j, i)] -= g;
        }
        for &(node, _, h) in &self.ties {
            a[(node, node)] += h;
        }
        a
    }

    /// Steady fields, first moments and modes (see the module docs).
    pub fn modes(&self) -> Result<Modes, linalg::LinalgError> {
        let n = self.nodes();
        let nt = self.n_terminals;
        let a = self.system();
        let ainv = linalg::inverse(&a)?;
        let b = self.tie_matrix();
        let x = &ainv * &b;
        let c: Vec<f64> = self.capacitance.iter().map(|c| c.max(0.0).sqrt()).collect();
        let m = Mat::from_fn(n, n, |i, j| c[i] * 0.5 * (ainv[(i, j)] + ainv[(j, i)]) * c[j]);
        let (mu, v) = linalg::sym_eigen(&m)?;
        let cx = Mat::from_fn(n, nt, |i, k| c[i] * x[(i, k)]);
        let p = v.transpose() * &cx;
        let first_moment = cx.transpose() * &cx;
        Ok(Modes {
            time_constant_s: mu.iter().map(|&u| u.max(0.0)).collect(),
            p,
            first_moment,
            steady_field: x,
        })
    }

    /// Steady fluid-to-fluid conductance matrix `diag(B 1ᵀ) − Bᵀ A⁻¹ B` (terminals x terminals).
    pub fn steady_fluid_matrix(&self) -> Result<Vec<Vec<f64>>, linalg::LinalgError> {
        let nt = self.n_terminals;
        let b = self.tie_matrix();
        let x = linalg::solve(&self.system(), &b)?;
        let btx = b.transpose() * &x;
        let h = self.terminal_films();
        Ok((0..nt)
            .map(|m| {
                (0..nt)
                    .map(|i| if m == i { h[m] } else { 0.0 } - btx[(m, i)])
                    .collect()
            })
            .collect())
    }

    /// Absorbed heat `E_m(t)` (J) for every terminal m at the given times, for one input.
    pub fn absorbed(&self, modes: &Modes, input: &Input, times: &[f64]) -> Vec<Vec<f64>> {
        let nt = self.n_terminals;
        let nq = modes.time_constant_s.len();
        let mut out = vec![vec![0.0; times.len()]; nt];
        let mut w = vec![0.0; nq];
        for i in 0..nt {
            for (t0, step, ramp) in input.terms(i) {
                if step == 0.0 && ramp == 0.0 {
                    continue;
                }
                for (k, &t) in times.iter().enumerate() {
                    let tau = t - t0;
                    if tau <= 0.0 {
                        continue;
                    }
                    // Per mode: the weight of P_qm in E_m; `direct` multiplies Ef_mi.
                    let direct = step + ramp * tau;
                    for q in 0..nq {
                        let mu = modes.time_constant_s[q];
                        let decay = if mu > 0.0 { (-tau / mu).exp() } else { 0.0 };
                        let mut f = step * decay;
                        if ramp != 0.0 && mu > 0.0 {
                            f += ramp * mu * (1.0 - decay);
                        }
                        w[q] = f * modes.p[(q, i)];
                    }
                    for m in 0..nt {
                        let mut s = direct * modes.first_moment[(m, i)];
                        for q in 0..nq {
                            s -= modes.p[(q, m)] * w[q];
                        }
                        out[m][k] += s;
                    }
                }
            }
        }
        out
    }

    /// Absorbed heat of unit steps at t = 0 of every terminal, `[stepped i][terminal m][time]`
    /// (J per K): `Ef_mi − Σ_q P_qm P_qi e^{−t/μ_q}` with one exponential per mode and time.
    pub fn unit_step_responses(&self, modes: &Modes, times: &[f64]) -> Vec<Vec<Vec<f64>>> {
        let nt = self.n_terminals;
        let nq = modes.time_constant_s.len();
        let mut out = vec![vec![vec![0.0; times.len()]; nt]; nt];
        let mut wp = vec![0.0; nq * nt];
        for (k, &t) in times.iter().enumerate() {
            for q in 0..nq {
                let mu = modes.time_constant_s[q];
                let decay = if mu > 0.0 && t > 0.0 {
                    (-t / mu).exp()
                } else if t <= 0.0 {
                    1.0
                } else {
                    0.0
                };
                for i in 0..nt {
                    wp[q * nt + i] = decay * modes.p[(q, i)];
                }
            }
            for i in 0..nt {
                for m in 0..nt {
                    let mut s = modes.first_moment[(m, i)];
                    for q in 0..nq {
                        s -= modes.p[(q, m)] * wp[q * nt + i];
                    }
                    out[i][m][k] = s;
                }
            }
        }
        out
    }

    /// Absorbed heat at equilibrium for unit steps, `E_mi(∞) = Σ_n C_n X_nm X_ni`, as a
    /// matrix linear in the capacitances: returns, per node n, the N x N contribution per J/K.
    pub fn first_moment_basis(&self) -> Result<Vec<Vec<Vec<f64>>>, linalg::LinalgError> {
        let nt = self.n_terminals;
        let x = linalg::solve(&self.system(), &self.tie_matrix())?;
        Ok((0..self.nodes())
            .map(|node| {
                (0..nt)
                    .map(|m| (0..nt).map(|i| x[(node, m)] * x[(node, i)]).collect())
                    .collect()
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_node_step_and_ramp_match_closed_forms() {
        // One node C = 100 J/K tied by H = 2 W/K: tau = 50 s; E(t) = C dT (1 - e^{-t/tau}) for a
        // step; the ramp's lag at long times is r tau, E -> C r (t - tau (1 - e^{-t/tau})).
        let net = Network {
            n_terminals: 1,
            capacitance: vec![100.0],
            links: vec![],
            ties: vec![(0, 0, 2.0)],
        };
        let modes = net.modes().unwrap();
        let step = Input::step(1, 0, 3.0, "step");
        let e = net.absorbed(&modes, &step, &[10.0, 1000.0]);
        assert!((e[0][0] - 300.0 * (1.0 - (-0.2f64).exp())).abs() < 1e-9);
        assert!((e[0][1] - 300.0).abs() < 1e-6);
        let ramp = Input {
            name: "ramp".into(),
            per_terminal: vec![vec![(0.0, 0.0), (100.0, 1.0)]],
        };
        let e = net.absorbed(&modes, &ramp, &[50.0, 5000.0]);
        let r = 0.01;
        let exact = 100.0 * r * (50.0 - 50.0 * (1.0 - (-1.0f64).exp()));
        assert!((e[0][0] - exact).abs() < 1e-9, "{} vs {exact}", e[0][0]);
        assert!((e[0][1] - 100.0).abs() < 1e-6); // equilibrium: C x 1 K
    }

    #[test]
    fn split_ties_and_arithmetic_nodes() {
        // Two nodes in parallel on one fluid (C 100 and 300 J/K, ties 1 and 3 W/K, no link): both
        // have tau = 100 s, so E(t) = 400 (1 - e^{-t/100}) for a unit step. An arithmetic node
        // (C = 0) between a fluid and a capacitive node adds a series film: 2 W/K in series with
        // 2 W/K gives tau = 100 J/K / 1 W/K.
        let net = Network {
            n_terminals: 1,
            capacitance: vec![100.0, 300.0],
            links: vec![],
            ties: vec![(0, 0, 1.0), (1, 0, 3.0)],
        };
        let modes = net.modes().unwrap();
        let e = net.absorbed(&modes, &Input::step(1, 0, 1.0, "s"), &[50.0]);
        assert!(
            (e[0][0] - 400.0 * (1.0 - (-0.5f64).exp())).abs() < 1e-9,
            "{}",
            e[0][0]
        );
        let net = Network {
            n_terminals: 1,
            capacitance: vec![0.0, 100.0],
            links: vec![(0, 1, 2.0)],
            ties: vec![(0, 0, 2.0)],
        };
        let modes = net.modes().unwrap();
        let e = net.absorbed(&modes, &Input::step(1, 0, 1.0, "s"), &[100.0]);
        assert!(
            (e[0][0] - 100.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-9,
            "{}",
            e[0][0]
        );
        let lf = net.steady_fluid_matrix().unwrap();
        assert!(
            lf[0][0].abs() < 1e-12,
            "no other path: no steady flow, {}",
            lf[0][0]
        );
    }
}
