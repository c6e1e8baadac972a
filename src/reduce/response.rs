//! FEM responses of a component for the reduction (PHYSICS.md 7.1-7.2): steady matrices with
//! films (the `c = 0` response) and with fixed walls (Method B), the pairwise protocol
//! (Method A), the slowest thermal mode, and the transient absorbed heat per terminal for a set
//! of inputs run together as right-hand sides of one factorization per time stretch.

use super::cluster::FieldData;
use super::network::Input;
use super::ReduceError;
use crate::fem::linsolve::{LinearSettings, Solver};
use crate::fem::{
    solve_steady_on, solve_transient_on, Discretization, Initial, LoadCase, Problem, Progress, Scheme,
    SteadyOptions, Stretch, SurfaceCondition, TimeFunction, TransientOptions,
};
use crate::materials::Material;
use std::time::Instant;

/// One terminal of the body: a surface group with its film.
#[derive(Debug, Clone)]
pub struct TerminalSetup {
    /// Terminal name (the surface group name).
    pub name: String,
    /// Surface group index in the mesh.
    pub group: usize,
    /// Film coefficient (W/(m2 K)).
    pub h_w_per_m2_k: f64,
}

/// Shared context: mesh discretization, constant material, terminals.
pub struct Body<'m> {
    /// Discretization (pattern, group tables).
    pub disc: Discretization<'m>,
    /// Material per volume group (constant at the reference temperature).
    pub materials: Vec<Material>,
    /// Terminals.
    pub terminals: Vec<TerminalSetup>,
    /// Linear solver settings.
    pub linear: LinearSettings,
    /// Reference temperature (K): the uniform initial state.
    pub reference_temperature_k: f64,
    /// Numeric factorizations so far (every solve of the reduction counts here).
    pub numeric_factorizations: std::cell::Cell<usize>,
}

/// Steady results.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SteadyMatrices {
    /// Fluid-to-fluid matrix with films (W/K).
    pub fluid: Vec<Vec<f64>>,
    /// Method B, walls fixed (W/K).
    pub wall: Vec<Vec<f64>>,
    /// Stored energy of the steady field per unit step of each terminal (J/K): ΔU_i / ΔT.
    pub stored_per_unit_step_j_per_k: Vec<f64>,
    /// Energy residual of the steady solves.
    pub energy_residual_relative: f64,
}

/// The factorized film operator `A = K + Σ h ∫ N N dA` (every terminal's film on) with the
/// capacity matrix `M`: the reduction's steady fields, their first moments and the slowest
/// time constant all solve with it, so it is factorized once.
pub struct FilmSystem {
    pub(super) solver: Solver,
    pub(super) factor: crate::fem::linsolve::Factor,
    a: Vec<f64>,
    mass: Vec<f64>,
}

/// Fluid-to-fluid matrix (W/K), stored energy per unit step (J/K), energy residual.
pub type FluidMatrix = (Vec<Vec<f64>>, Vec<f64>, f64);

/// Transient absorbed heat of a set of inputs.
#[derive(Debug, Clone)]
pub struct Transient {
    /// Step end times (s), starting at 0.
    pub time_s: Vec<f64>,
    /// Cumulative absorbed heat `[input][terminal][k]` at `time_s[k]` (J).
    pub absorbed_j: Vec<Vec<Vec<f64>>>,
    /// Tail correction per input and terminal (J).
    pub tail_j: Vec<Vec<f64>>,
    /// Time constant of the tail (s), fitted from the record.
    pub tail_time_constant_s: Vec<f64>,
    /// Energy residual (worst input).
    pub energy_residual_relative: f64,
    /// Numeric factorizations.
    pub numeric_factorizations: usize,
    /// Seconds.
    pub wall_s: f64,
    /// Krylov method: the estimated relative error of the projection (the largest change of
    /// an absorbed heat against the coarser basis, over the largest absorbed heat).
    pub reduction_error_estimate: Option<f64>,
    /// Krylov method: the number of basis vectors.
    pub basis_size: Option<usize>,
}

impl<'m> Body<'m> {
    pub(super) fn count(&self, n: usize) {
        self.numeric_factorizations
            .set(self.numeric_factorizations.get() + n);
    }

    fn problem(&self, cases: Vec<LoadCase>) -> Problem<'m> {
        Problem {
            mesh: self.disc.mesh,
            materials: self.materials.clone(),
            cases,
        }
    }

    /// Conditions with films on every terminal, fluid temperatures from an input.
    fn film_case(&self, input: &Input, films: &[f64]) -> LoadCase {
        let mut conditions = vec![SurfaceCondition::Adiabatic; self.disc.mesh.surface_groups.len()];
        for (m, t) in self.terminals.iter().enumerate() {
            if films[m] <= 0.0 {
                continue;
            }
            let pts = &input.per_terminal[m];
            let fluid = if pts.is_empty() {
                TimeFunction::Constant(self.reference_temperature_k)
            } else if pts.len() == 1 {
                TimeFunction::Constant(self.reference_temperature_k + pts[0].1)
            } else {
                let mut t_s: Vec<f64> = pts.iter().map(|p| p.0).collect();
                let mut value: Vec<f64> = pts.iter().map(|p| self.reference_temperature_k + p.1).collect();
                if t_s[0] > 0.0 {
                    t_s.insert(0, 0.0);
                    value.insert(0, self.reference_temperature_k);
                }
                TimeFunction::Table { t_s, value }
            };
            conditions[t.group] = SurfaceCondition::Convection {
                h_w_per_m2_k: TimeFunction::Constant(films[m]),
                fluid_temperature_k: fluid,
            };
        }
        LoadCase {
            name: input.name.clone(),
            conditions,
        }
    }

    /// Film conductance h A per terminal (W/K).
    pub fn ties(&self) -> Vec<f64> {
        self.terminals
            .iter()
            .map(|t| t.h_w_per_m2_k * self.disc.group_area_m2[t.group])
            .collect()
    }

    /// ρ c V of the body (J/K).
    pub fn capacitance(&self) -> f64 {
        let m = self.disc.mesh;
        m.tet_group
            .iter()
            .zip(&self.disc.tet_volume_m3)
            .map(|(&g, v)| {
                let mat = &self.materials[g as usize];
                mat.density_kg_per_m3 * mat.specific_heat_j_per_kg_k.at(self.reference_temperature_k) * v
            })
            .sum()
    }

    /// Film coefficient of every terminal (W/(m2 K)).
    pub fn film_coefficients(&self) -> Vec<f64> {
        self.terminals.iter().map(|t| t.h_w_per_m2_k).collect()
    }

    /// Conduction values `K` on the pattern (W/K), constant material.
    fn conduction_values(&self) -> Vec<f64> {
        let k_e: Vec<f64> = self
            .disc
            .mesh
            .tet_group
            .iter()
            .map(|&g| {
                self.materials[g as usize]
                    .conductivity_w_per_m_k
                    .at(self.reference_temperature_k)
            })
            .collect();
        let mut a = vec![0.0; self.disc.pattern.nnz()];
        self.disc.add_stiffness(&k_e, &mut a);
        a
    }

    /// `A = K + Σ films` and the consistent capacity `M` on the pattern.
    pub(super) fn operators(&self, films: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let m = self.disc.mesh;
        let mut a = self.conduction_values();
        for (t, &h) in self.terminals.iter().zip(films) {
            if h > 0.0 {
                self.disc.add_film(t.group, h, &mut a);
            }
        }
        let rc: Vec<f64> = m
            .tet_group
            .iter()
            .map(|&g| {
                let mat = &self.materials[g as usize];
                mat.density_kg_per_m3 * mat.specific_heat_j_per_kg_k.at(self.reference_temperature_k)
            })
            .collect();
        let mut mass = vec![0.0; a.len()];
        self.disc.add_mass(&rc, 1.0, &mut mass);
        (a, mass)
    }

    /// Factorize the film operator (one numeric factorization).
    pub fn film_system(&self) -> Result<FilmSystem, ReduceError> {
        let (a, mass) = self.operators(&self.film_coefficients());
        let mut solver = Solver::new(self.disc.pattern.clone(), self.linear.clone())
            .map_err(crate::fem::FemError::from)?;
        let factor = solver.factor(&a).map_err(crate::fem::FemError::from)?;
        self.count(1);
        Ok(FilmSystem {
            solver,
            factor,
            a,
            mass,
        })
    }

    /// The FEM fields of the steady film responses and the cluster family: steady unit-step
    /// fields with films, their first moments, nodal capacitances, film loads and conduction
    /// entries (solved with the film system's one factorization).
    pub fn field_data(&self, sys: &mut FilmSystem) -> Result<FieldData, ReduceError> {
        let nt = self.terminals.len();
        let n = self.disc.mesh.nodes.len();
        let (mass, f) = (&sys.mass, &sys.factor);
        let solver = &mut sys.solver;
        let mut film_load = Vec::with_capacity(nt);
        let mut rhs = vec![0.0; n * nt];
        for (i, t) in self.terminals.iter().enumerate() {
            let mut load = vec![0.0; n];
            self.disc.add_surface_load(t.group, t.h_w_per_m2_k, &mut load);
            rhs[i * n..(i + 1) * n].copy_from_slice(&load);
            film_load.push(
                load.iter()
                    .enumerate()
                    .filter(|(_, v)| **v != 0.0)
                    .map(|(x, &v)| (x as u32, v))
                    .collect(),
            );
        }
        solver
            .solve(f, &mut rhs, nt, None)
            .map_err(crate::fem::FemError::from)?;
        let theta: Vec<Vec<f64>> = (0..nt).map(|i| rhs[i * n..(i + 1) * n].to_vec()).collect();
        let mut mrhs = vec![0.0; n * nt];
        for i in 0..nt {
            self.disc
                .pattern
                .matvec(mass, &theta[i], &mut mrhs[i * n..(i + 1) * n]);
        }
        solver
            .solve(f, &mut mrhs, nt, None)
            .map_err(crate::fem::FemError::from)?;
        let moment: Vec<Vec<f64>> = (0..nt).map(|i| mrhs[i * n..(i + 1) * n].to_vec()).collect();
        let k = self.conduction_values();
        let p = &self.disc.pattern;
        let mut conduction = Vec::new();
        for col in 0..n {
            for q in p.col_ptr[col]..p.col_ptr[col + 1] {
                let row = p.row_idx[q];
                if row < col && k[q] != 0.0 {
                    conduction.push((row as u32, col as u32, k[q]));
                }
            }
        }
        Ok(FieldData {
            weights: self.node_weights(),
            theta,
            moment,
            film_load,
            conduction,
        })
    }

    /// Nodal capacity weights (J/K per node): E = w · ΔT.
    fn node_weights(&self) -> Vec<f64> {
        let m = self.disc.mesh;
        let mut w = vec![0.0; m.nodes.len()];
        for (e, t) in m.tets.iter().enumerate() {
            let mat = &self.materials[m.tet_group[e] as usize];
            let c = mat.density_kg_per_m3
                * mat.specific_heat_j_per_kg_k.at(self.reference_temperature_k)
                * self.disc.tet_volume_m3[e]
                / 4.0;
            for &n in t {
                w[n as usize] += c;
            }
        }
        w
    }

    /// Fluid-to-fluid matrix for the given films (W/(m2 K) per terminal, 0 = adiabatic; rows and
    /// columns of adiabatic terminals are zero), the stored energy of each unit-step steady field
    /// (J/K), and the energy residual. One factorization for all terminals.
    pub fn fluid_matrix(&self, films: &[f64]) -> Result<FluidMatrix, ReduceError> {
        let nt = self.terminals.len();
        let active: Vec<usize> = (0..nt).filter(|&m| films[m] > 0.0).collect();
        let mut fluid = vec![vec![0.0; nt]; nt];
        let mut stored = vec![0.0; nt];
        if active.is_empty() {
            return Ok((fluid, stored, 0.0));
        }
        let cases: Vec<LoadCase> = active
            .iter()
            .map(|&i| self.film_case(&Input::step(nt, i, 1.0, &self.terminals[i].name), films))
            .collect();
        let opts = SteadyOptions {
            linear: self.linear.clone(),
            ..Default::default()
        };
        let r = solve_steady_on(&self.disc, &self.problem(cases), &opts)?;
        self.count(r.stats.numeric_factorizations);
        let w = self.node_weights();
        for (c, &i) in active.iter().enumerate() {
            for &m in &active {
                fluid[m][i] = r.heat_flow_w[c][self.terminals[m].group];
            }
            stored[i] = w
                .iter()
                .zip(&r.temperature_k[c])
                .map(|(wi, t)| wi * (t - self.reference_temperature_k))
                .sum();
        }
        Ok((fluid, stored, r.energy_residual_relative))
    }

    /// Steady matrices: fluid-to-fluid with films (from the film fields, no further solve) and
    /// Method B (walls fixed, N cases, one factorization).
    pub fn steady(&self, fields: &FieldData) -> Result<SteadyMatrices, ReduceError> {
        let nt = self.terminals.len();
        let (fluid, stored, res) = fields.fluid_matrix(&self.ties());
        let opts = SteadyOptions {
            linear: self.linear.clone(),
            ..Default::default()
        };
        let mut residual = res;
        // Method B: every terminal wall fixed.
        let mut wall_cases = Vec::new();
        for i in 0..nt {
            let mut conditions = vec![SurfaceCondition::Adiabatic; self.disc.mesh.surface_groups.len()];
            for (j, t) in self.terminals.iter().enumerate() {
                conditions[t.group] = SurfaceCondition::temperature(if i == j { 1.0 } else { 0.0 });
            }
            wall_cases.push(LoadCase {
                name: self.terminals[i].name.clone(),
                conditions,
            });
        }
        let rb = solve_steady_on(&self.disc, &self.problem(wall_cases), &opts)?;
        self.count(rb.stats.numeric_factorizations);
        residual = residual.max(rb.energy_residual_relative);
        let wall = (0..nt)
            .map(|m| {
                (0..nt)
                    .map(|i| rb.heat_flow_w[i][self.terminals[m].group])
                    .collect()
            })
            .collect();
        Ok(SteadyMatrices {
            fluid,
            wall,
            stored_per_unit_step_j_per_k: stored,
            energy_residual_relative: residual,
        })
    }

    /// Method A: walls i at 1 K and j at 0 K, all else adiabatic; returns `[i][j]` of 1/R_ij.
    pub fn pairwise(&self) -> Result<Vec<Vec<f64>>, ReduceError> {
        let nt = self.terminals.len();
        let mut g = vec![vec![0.0; nt]; nt];
        let opts = SteadyOptions {
            linear: self.linear.clone(),
            ..Default::default()
        };
        for i in 0..nt {
            for j in i + 1..nt {
                let mut conditions = vec![SurfaceCondition::Adiabatic; self.disc.mesh.surface_groups.len()];
                conditions[self.terminals[i].group] = SurfaceCondition::temperature(1.0);
                conditions[self.terminals[j].group] = SurfaceCondition::temperature(0.0);
                let r = solve_steady_on(
                    &self.disc,
                    &self.problem(vec![LoadCase {
                        name: "pair".into(),
                        conditions,
                    }]),
                    &opts,
                )?;
                self.count(r.stats.numeric_factorizations);
                let q = r.heat_flow_w[0][self.terminals[i].group];
                g[i][j] = q;
                g[j][i] = q;
            }
        }
        Ok(g)
    }

    /// Slowest thermal time constant with films on (s), by inverse iteration on
    /// `(K + H) v = λ M v` reusing one factorization.
    pub fn slowest_time_constant(&self, sys: &mut FilmSystem) -> Result<f64, ReduceError> {
        let m = self.disc.mesh;
        let (a, mass, f) = (&sys.a, &sys.mass, &sys.factor);
        let solver = &mut sys.solver;
        let n = m.nodes.len();
        let mut v = vec![1.0; n];
        let mut lambda = 0.0;
        let mut mv = vec![0.0; n];
        let mut av = vec![0.0; n];
        for _ in 0..60 {
            self.disc.pattern.matvec(mass, &v, &mut mv);
            let guess = v.clone();
            solver
                .solve(f, &mut mv, 1, Some(&guess))
                .map_err(crate::fem::FemError::from)?;
            let norm = mv.iter().map(|x| x * x).sum::<f64>().sqrt();
            for (vi, x) in v.iter_mut().zip(&mv) {
                *vi = x / norm;
            }
            self.disc.pattern.matvec(a, &v, &mut av);
            self.disc.pattern.matvec(mass, &v, &mut mv);
            let num: f64 = v.iter().zip(&av).map(|(x, y)| x * y).sum();
            let den: f64 = v.iter().zip(&mv).map(|(x, y)| x * y).sum();
            let new = num / den;
            if (new - lambda).abs() <= 1e-10 * new {
                lambda = new;
                break;
            }
            lambda = new;
        }
        if !(lambda > 0.0) {
            return Err(ReduceError::Fit(
                "the body has no film: its slowest time constant is infinite".into(),
            ));
        }
        Ok(1.0 / lambda)
    }

    /// Transient absorbed heat of `inputs` with the given films (W/(m2 K) per terminal; 0 makes a
    /// terminal adiabatic), `fluid` the steady fluid matrix for the same films (the `c = 0`
    /// response), stepped on `stretches` with Crank–Nicolson.
    pub fn transient(
        &self,
        inputs: &[Input],
        films: &[f64],
        fluid: &[Vec<f64>],
        stretches: &[Stretch],
        progress: &mut dyn Progress,
    ) -> Result<Transient, ReduceError> {
        let t0 = Instant::now();
        let nt = self.terminals.len();
        let cases: Vec<LoadCase> = inputs.iter().map(|inp| self.film_case(inp, films)).collect();
        let opts = TransientOptions {
            scheme: Scheme::CrankNicolson,
            stretches: stretches.to_vec(),
            initial: Initial::Uniform(self.reference_temperature_k),
            linear: self.linear.clone(),
            ..Default::default()
        };
        let r = solve_transient_on(&self.disc, &self.problem(cases), &opts, progress)?;
        self.count(r.stats.numeric_factorizations);
        let nsteps = r.time_s.len() - 1;
        let mut absorbed = vec![vec![vec![0.0; nsteps + 1]; nt]; inputs.len()];
        let mut tails = vec![vec![0.0; nt]; inputs.len()];
        let mut taus = vec![0.0; inputs.len()];
        for (c, inp) in inputs.iter().enumerate() {
            // Quasi-steady (c = 0) heat flow, θ-weighted like the FEM step averages.
            let q0 = |m: usize, t: f64| -> f64 { (0..nt).map(|i| fluid[m][i] * inp.value(i, t)).sum() };
            let mut diff = vec![vec![0.0; nsteps]; nt];
            for k in 0..nsteps {
                let (ta, tb) = (r.time_s[k], r.time_s[k + 1]);
                let dt = tb - ta;
                for m in 0..nt {
                    let q = r.heat_flow_w[c][k][self.terminals[m].group];
                    let d = q - 0.5 * (q0(m, ta) + q0(m, tb));
                    diff[m][k] = d;
                    absorbed[c][m][k + 1] = absorbed[c][m][k] + d * dt;
                }
            }
            // Tail: one time constant from the total on the last 20 % of the record.
            let t_end = r.time_s[nsteps];
            let mids: Vec<f64> = (0..nsteps)
                .map(|k| 0.5 * (r.time_s[k] + r.time_s[k + 1]))
                .collect();
            let sel: Vec<usize> = (0..nsteps).filter(|&k| mids[k] >= 0.8 * t_end).collect();
            let total: Vec<f64> = sel
                .iter()
                .map(|&k| (0..nt).map(|m| diff[m][k]).sum::<f64>())
                .collect();
            let ok = sel.len() >= 3 && total.iter().all(|&v| v > 0.0);
            let tau = if ok {
                let xs: Vec<f64> = sel.iter().map(|&k| mids[k]).collect();
                let ys: Vec<f64> = total.iter().map(|v| v.ln()).collect();
                let (mx, my) = (
                    xs.iter().sum::<f64>() / xs.len() as f64,
                    ys.iter().sum::<f64>() / ys.len() as f64,
                );
                let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
                let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
                let slope = sxy / sxx;
                if slope < 0.0 {
                    -1.0 / slope
                } else {
                    0.0
                }
            } else {
                0.0
            };
            taus[c] = tau;
            if tau > 0.0 {
                for m in 0..nt {
                    // Linear fit of a_m on e^{-t/tau}.
                    let (mut num, mut den) = (0.0, 0.0);
                    for &k in &sel {
                        let e = (-(mids[k] - t_end) / tau).exp();
                        num += diff[m][k] * e;
                        den += e * e;
                    }
                    let a = num / den; // amplitude at t_end
                    tails[c][m] = a * tau;
                }
            }
        }
        Ok(Transient {
            time_s: r.time_s.clone(),
            absorbed_j: absorbed,
            tail_j: tails,
            tail_time_constant_s: taus,
            energy_residual_relative: r.energy_residual_relative,
            numeric_factorizations: r.stats.numeric_factorizations,
            wall_s: t0.elapsed().as_secs_f64(),
            reduction_error_estimate: None,
            basis_size: None,
        })
    }
}

/// Graded constant-step stretches from 0 to `t_end`: a first stretch to `t_end·1e-4`, then one
/// stretch per decade, each with `steps` steps (one numeric factorization each).
pub fn graded_stretches(t_end: f64, steps: usize) -> Vec<Stretch> {
    let mut out = vec![Stretch {
        step_s: t_end * 1e-4 / steps as f64,
        steps,
    }];
    let mut start = t_end * 1e-4;
    for _ in 0..4 {
        let end = start * 10.0;
        out.push(Stretch {
            step_s: (end - start) / steps as f64,
            steps,
        });
        start = end;
    }
    out
}

/// The record's times of a set of stretches: 0 and every step's end.
pub fn stretch_times(stretches: &[Stretch]) -> Vec<f64> {
    let mut t = vec![0.0];
    let mut now = 0.0;
    for s in stretches {
        for _ in 0..s.steps {
            now += s.step_s;
            t.push(now);
        }
    }
    t
}

/// Linear interpolation of a cumulative curve at `times`.
pub fn interpolate(t: &[f64], y: &[f64], times: &[f64]) -> Vec<f64> {
    times
        .iter()
        .map(|&x| {
            if x <= t[0] {
                return y[0];
            }
            let n = t.len();
            if x >= t[n - 1] {
                return y[n - 1];
            }
            let i = t.partition_point(|&v| v <= x).saturating_sub(1).min(n - 2);
            y[i] + (y[i + 1] - y[i]) * (x - t[i]) / (t[i + 1] - t[i])
        })
        .collect()
}

/// The PHYSICS.md 7.2 grid: 50 points log-spaced from t_end/1000 to t_end.
pub fn metric_grid(t_end: f64) -> Vec<f64> {
    (0..50)
        .map(|k| t_end * 10f64.powf(-3.0 + 3.0 * k as f64 / 49.0))
        .collect()
}
