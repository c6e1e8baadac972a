//! `lumpkit reduce`: from a meshed component to a lumped network, automatically
//! (PHYSICS.md 7.1-7.3; the TVC paper's filter manifold and actuator, done without trial and
//! error).
//!
//! The pipeline: steady FEM solves give the terminal conductances both ways (Method B, walls
//! fixed; Method A, the paper's pairwise protocol) and the fluid-to-fluid matrix with films (the
//! `c = 0` response); one Crank–Nicolson transient runs every single-terminal unit step plus
//! held-out patterns as right-hand sides of one factorization per stretch, giving the heat
//! absorbed per terminal `E_i = ∫(q_i − q_i⁰) dt`; a lumped network (contact nodes, links,
//! internal nodes) is fitted to those histories ([`fit`]); and a single-lump effective mass is
//! fitted per operating state over its window (the paper's 10 % / 25 %).
//!
//! The spec format is documented in [`spec`]; the lump file written with `--out` in
//! [`crate::lumpfile`].

pub mod cluster;
pub mod conductance;
pub mod fit;
pub mod krylov;
pub mod network;
pub mod report;
pub mod response;
pub mod spec;

use crate::fem::{FemError, Progress};
use crate::lumpfile::{self, LumpFile};
use crate::mesh::Mesh;
use conductance::Link;
use network::{Input, Network};
use response::{graded_stretches, interpolate, metric_grid, stretch_times, Body, TerminalSetup};
use serde::Serialize;
use spec::{ReduceSpec, Role};
use std::time::Instant;

/// Errors of the reduction.
#[derive(Debug, thiserror::Error)]
pub enum ReduceError {
    /// Spec problems (file and field named).
    #[error(transparent)]
    Spec(#[from] spec::ReduceSpecError),
    /// FEM failure.
    #[error(transparent)]
    Fem(#[from] FemError),
    /// Fit failure (did not converge, singular network).
    #[error("lumped network fit: {0}")]
    Fit(String),
}

/// A fluid-to-wall tie, a network node and an operating state's effective mass: the same
/// records the lump file holds.
pub use crate::lumpfile::{EffectiveMass as EffectiveMassOut, Node as NodeOut, Tie as TieOut};

/// Absorbed heat of one input at one terminal on the 7.2 grid.
#[derive(Debug, Clone, Serialize)]
pub struct AbsorbedOut {
    /// Terminal.
    pub terminal: String,
    /// Input pattern.
    pub input: String,
    /// Times (s).
    pub t_s: Vec<f64>,
    /// FEM (J).
    pub fem_j: Vec<f64>,
    /// Lumped network (J).
    pub lumped_j: Vec<f64>,
}

/// Error of one terminal for one input.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyOut {
    /// Terminal.
    pub terminal: String,
    /// Input pattern.
    pub input: String,
    /// True if the input was fitted, false if held out.
    pub fitted: bool,
    /// 7.2 metric.
    pub error_relative: f64,
    /// The same with the denominator floored at `coupling_floor` times the input's largest
    /// response: the error the fit is judged by (see [`fit::FitOptions::coupling_floor`]).
    pub error_relative_floored: f64,
    /// True when this curve's largest value is below that floor (a negligible coupling).
    pub negligible: bool,
}

/// Table-1-style row.
#[derive(Debug, Clone, Serialize)]
pub struct TableRow {
    /// Terminal.
    pub terminal: String,
    /// Role.
    pub role: String,
    /// Lumped heat absorbed at the end of the record (J).
    pub lumped_j: f64,
    /// FEM heat absorbed (J).
    pub fem_j: f64,
    /// Share of the passages' total, lumped.
    pub lumped_share: f64,
    /// Share, FEM.
    pub fem_share: f64,
    /// lumped/FEM − 1.
    pub error_relative: f64,
}

/// Timings and costs.
#[derive(Debug, Clone, Serialize, Default)]
pub struct ReduceStats {
    /// Method B, walls fixed (s); the fluid matrix comes from the film fields.
    pub steady_s: f64,
    /// Pairwise protocol (s).
    pub pairwise_s: f64,
    /// Transient step responses (s).
    pub transient_s: f64,
    /// Network fit (s).
    pub fit_s: f64,
    /// Effective masses (s).
    pub effective_mass_s: f64,
    /// Total (s).
    pub total_s: f64,
    /// Numeric factorizations in the step-response transient.
    pub transient_numeric_factorizations: usize,
    /// The transient's method: "krylov" or "crank-nicolson" (`[step] method`).
    pub transient_method: String,
    /// Krylov: basis vectors of the projection.
    pub transient_basis_size: Option<usize>,
    /// Krylov: estimated relative error of the projection (against its coarser basis).
    pub transient_reduction_error_estimate: Option<f64>,
    /// Film-operator factorization, steady film fields and their first moments (s).
    pub field_data_s: f64,
    /// Numeric factorizations of the whole reduction.
    pub numeric_factorizations: usize,
    /// FEM nodes and tets.
    pub fem_nodes: usize,
    /// Tetrahedra.
    pub fem_tets: usize,
}

/// Everything `lumpkit reduce --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct ReduceResult {
    /// Mesh file.
    pub mesh: String,
    /// Content hash of the parsed mesh.
    pub mesh_hash: String,
    /// Terminals in order.
    pub terminals: Vec<String>,
    /// Roles.
    pub roles: Vec<String>,
    /// Method B (walls fixed), heat into the body: `[m][k]` = Q_m for T_k = 1 K.
    pub terminal_conductance_w_per_k: Vec<Vec<f64>>,
    /// Method A pairs (effective 1/R).
    pub pairwise_conductance_w_per_k: Vec<Link>,
    /// Direct conductances from Method A by double centring.
    pub pairwise_direct_conductance_w_per_k: Vec<Link>,
    /// max |G_A − G_B| / max G_B: the difference between the two protocols.
    pub protocol_difference_relative: f64,
    /// Fluid-to-fluid matrix with films (the c = 0 response), `[m][k]`.
    pub fluid_conductance_w_per_k: Vec<Vec<f64>>,
    /// Links of the lumped network.
    pub links: Vec<Link>,
    /// Fluid-to-wall ties.
    pub ties: Vec<TieOut>,
    /// Nodes.
    pub nodes: Vec<NodeOut>,
    /// Σ C / (ρ c V).
    pub network_capacitance_fraction: f64,
    /// ρ c V (J/K) at the reference temperature.
    pub body_capacitance_j_per_k: f64,
    /// Effective masses per operating state.
    pub effective_mass: Vec<EffectiveMassOut>,
    /// Absorbed heat curves.
    pub absorbed_heat: Vec<AbsorbedOut>,
    /// Errors.
    pub accuracy: Vec<AccuracyOut>,
    /// Worst error on the fitted inputs.
    pub max_error_fitted: f64,
    /// Worst error on held-out inputs.
    pub max_error_held_out: f64,
    /// Worst error on the fitted inputs, denominators floored at `coupling_floor` (the judged
    /// error: the fit's target applies to it).
    pub max_error_fitted_floored: f64,
    /// The same on the held-out inputs.
    pub max_error_held_out_floored: f64,
    /// Floor of the judged error, as a fraction of each input's largest response.
    pub coupling_floor: f64,
    /// Films that came from a correlation, with their Reynolds, Prandtl and Nusselt numbers.
    pub film_correlations: Vec<spec::FilmCorrelation>,
    /// Fit trials (internal node counts).
    pub fit_trials: Vec<fit::Trial>,
    /// Table 1 (all passages stepped).
    pub table: Vec<TableRow>,
    /// Energy residual (worst of all FEM runs).
    pub energy_residual_relative: f64,
    /// Long-time check: max over inputs of |Σ E(∞) − ΔU| / ΔU.
    pub long_time_check_relative: f64,
    /// Largest tail correction relative to its E.
    pub max_tail_fraction: f64,
    /// Slowest time constant (s).
    pub slowest_time_constant_s: f64,
    /// Duration of the step record (s).
    pub duration_s: f64,
    /// Step amplitude (K).
    pub step_amplitude_k: f64,
    /// Reference temperature (K).
    pub reference_temperature_k: f64,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Costs.
    pub stats: ReduceStats,
}

/// The full outcome: the JSON result, the lump file, the network and data for plots.
pub struct Reduction {
    /// JSON-facing result.
    pub result: ReduceResult,
    /// Lump file for the simulator.
    pub lump: LumpFile,
    /// The fitted network.
    pub network: Network,
}

fn role_name(r: Role) -> &'static str {
    match r {
        Role::Passage => "passage",
        Role::Post => "post",
        Role::Exterior => "exterior",
    }
}

/// Run the reduction of `mesh` with a bound spec.
pub fn reduce(mesh: &Mesh, spec: &ReduceSpec, progress: &mut dyn Progress) -> Result<Reduction, ReduceError> {
    let t_start = Instant::now();
    let mut stats = ReduceStats::default();
    let mut warnings = Vec::new();
    let bound = spec.bind(mesh)?;
    let nt = bound.terminals.len();
    let names: Vec<String> = bound.terminals.iter().map(|t| t.name.clone()).collect();
    let body = Body {
        disc: crate::fem::Discretization::new(mesh),
        materials: bound.materials.clone(),
        terminals: bound
            .terminals
            .iter()
            .map(|t| TerminalSetup {
                name: t.name.clone(),
                group: t.group,
                h_w_per_m2_k: t.h_w_per_m2_k,
            })
            .collect(),
        linear: Default::default(),
        reference_temperature_k: bound.reference_temperature_k,
        numeric_factorizations: Default::default(),
    };
    for t in &bound.terminals {
        if body.disc.group_area_m2[t.group] <= 0.0 {
            return Err(spec::ReduceSpecError::field(
                &spec.file,
                format!("terminals.{}", t.name),
                "the surface group has no area (no triangles)",
            )
            .into());
        }
    }
    // Steady: fluid-to-fluid (films), Method B, Method A.
    // One factorization of the film operator serves the steady film fields (the fluid-to-fluid
    // matrix and the cluster fields), their first moments and the slowest time constant.
    let tfd = Instant::now();
    let mut film = body.film_system()?;
    let fields = body.field_data(&mut film)?;
    stats.field_data_s = tfd.elapsed().as_secs_f64();
    let ts = Instant::now();
    let steady = body.steady(&fields)?;
    stats.steady_s = ts.elapsed().as_secs_f64();
    let tp = Instant::now();
    let pairwise = body.pairwise()?;
    stats.pairwise_s = tp.elapsed().as_secs_f64();
    let la = conductance::laplacian_from_pairwise(&pairwise).map_err(|e| ReduceError::Fit(e.to_string()))?;
    let ga = conductance::nonnegative_direct(&la);
    let gb = conductance::nonnegative_direct(&steady.wall);
    let gbmax = gb.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
    let protocol_difference = (0..nt)
        .flat_map(|i| (0..nt).map(move |j| (i, j)))
        .filter(|(i, j)| i != j)
        .map(|(i, j)| (ga[i][j] - gb[i][j]).abs())
        .fold(0.0, f64::max)
        / gbmax.max(1e-300);
    // Time scale.
    let tau = body.slowest_time_constant(&mut film)?;
    // the Krylov transient reuses the film factorization for its steady moments
    let mut film = Some(film);
    if bound.transient_method != spec::TransientMethod::Krylov {
        film = None;
    }
    let t_end = bound.duration_s.unwrap_or(8.0 * tau);
    let stretches = graded_stretches(t_end, bound.steps_per_stretch);
    let amp = bound.step_amplitude_k;
    // Inputs: N unit steps (fitted) + held-out patterns.
    let mut inputs: Vec<Input> = (0..nt)
        .map(|i| Input::step(nt, i, amp, &format!("step {}", names[i])))
        .collect();
    let passages: Vec<usize> = (0..nt)
        .filter(|&i| bound.terminals[i].role == Role::Passage)
        .collect();
    let mut held_out = Vec::new();
    if !passages.is_empty() {
        let mut all = Input {
            name: "all passages step".into(),
            per_terminal: vec![Vec::new(); nt],
        };
        for &i in &passages {
            all.per_terminal[i] = vec![(0.0, amp)];
        }
        held_out.push(all);
        let mut ramp = Input {
            name: "passages ramp, posts step down".into(),
            per_terminal: vec![Vec::new(); nt],
        };
        for i in 0..nt {
            ramp.per_terminal[i] = match bound.terminals[i].role {
                Role::Passage => vec![(0.0, 0.0), (0.1 * t_end, amp)],
                Role::Post => vec![(0.0, -0.5 * amp)],
                Role::Exterior => vec![],
            };
        }
        held_out.push(ramp);
    }
    let n_fit = inputs.len();
    inputs.extend(held_out.iter().cloned());
    let films: Vec<f64> = body.terminals.iter().map(|t| t.h_w_per_m2_k).collect();
    let tt = Instant::now();
    // The body is linear (constant properties), so an input that is a sum of the unit steps
    // (the all-passages step) is that sum of their responses: it is not run again.
    let superposed: Vec<Option<Vec<(usize, f64)>>> = inputs
        .iter()
        .enumerate()
        .map(|(c, inp)| {
            if c < n_fit {
                return None;
            }
            let mut w = Vec::new();
            for (m, p) in inp.per_terminal.iter().enumerate() {
                match p.as_slice() {
                    [] => {}
                    [(t0, a)] if *t0 == 0.0 => w.push((m, a / amp)),
                    _ => return None,
                }
            }
            Some(w)
        })
        .collect();
    let run: Vec<Input> = inputs
        .iter()
        .zip(&superposed)
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| i.clone())
        .collect();
    let mut tr = match bound.transient_method {
        spec::TransientMethod::Krylov => {
            // exact in time: record the metric grid itself too (no interpolation error there)
            let mut times = stretch_times(&stretches);
            times.extend(metric_grid(t_end));
            times.sort_by(f64::total_cmp);
            times.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs());
            body.transient_krylov(&run, &films, &steady.fluid, &times, film.take(), progress)?
        }
        spec::TransientMethod::CrankNicolson => {
            body.transient(&run, &films, &steady.fluid, &stretches, progress)?
        }
    };
    {
        let (mut absorbed, mut tail) = (Vec::new(), Vec::new());
        let mut k = 0;
        for s in &superposed {
            match s {
                None => {
                    absorbed.push(tr.absorbed_j[k].clone());
                    tail.push(tr.tail_j[k].clone());
                    k += 1;
                }
                Some(w) => {
                    let mut a = vec![vec![0.0; tr.time_s.len()]; nt];
                    let mut t = vec![0.0; nt];
                    for &(i, wi) in w {
                        for m in 0..nt {
                            for (x, y) in a[m].iter_mut().zip(&tr.absorbed_j[i][m]) {
                                *x += wi * y;
                            }
                            t[m] += wi * tr.tail_j[i][m];
                        }
                    }
                    absorbed.push(a);
                    tail.push(t);
                }
            }
        }
        tr.absorbed_j = absorbed;
        tr.tail_j = tail;
    }
    stats.transient_s = tt.elapsed().as_secs_f64();
    stats.transient_numeric_factorizations = tr.numeric_factorizations;
    stats.transient_method = match bound.transient_method {
        spec::TransientMethod::Krylov => "krylov",
        spec::TransientMethod::CrankNicolson => "crank-nicolson",
    }
    .into();
    stats.transient_basis_size = tr.basis_size;
    stats.transient_reduction_error_estimate = tr.reduction_error_estimate;
    if let Some(e) = tr.reduction_error_estimate.filter(|&e| e > 1e-3) {
        warnings.push(format!(
            "the Krylov transient's projection error estimate is {e:.1e}: check with [step] method = \"crank-nicolson\""
        ));
    }
    let grid = metric_grid(t_end);
    let fem_grid: Vec<Vec<Vec<f64>>> = (0..inputs.len())
        .map(|c| {
            (0..nt)
                .map(|m| interpolate(&tr.time_s, &tr.absorbed_j[c][m], &grid))
                .collect()
        })
        .collect();
    let last = tr.time_s.len() - 1;
    let fem_final: Vec<Vec<f64>> = (0..inputs.len())
        .map(|c| {
            (0..nt)
                .map(|m| tr.absorbed_j[c][m][last] + tr.tail_j[c][m])
                .collect()
        })
        .collect();
    let mut max_tail: f64 = 0.0;
    for c in 0..inputs.len() {
        for m in 0..nt {
            if fem_final[c][m].abs() > 0.0 {
                max_tail = max_tail.max(tr.tail_j[c][m].abs() / fem_final[c][m].abs());
            }
        }
    }
    if max_tail > 0.02 {
        warnings.push(format!(
            "a tail correction is {:.1} % of its absorbed heat: lengthen [step] duration_s",
            100.0 * max_tail
        ));
    }
    // Long-time check against the c = 0 field: Σ_m E_mi(∞) = ΔU_i.
    let mut long_time: f64 = 0.0;
    for i in 0..n_fit {
        let du = steady.stored_per_unit_step_j_per_k[i] * amp;
        let sum: f64 = fem_final[i].iter().sum();
        if du.abs() > 0.0 {
            long_time = long_time.max((sum - du).abs() / du.abs());
        }
    }
    // Network fit.
    let tf = Instant::now();
    let ties = body.ties();
    let contact =
        conductance::deembed_films(&steady.fluid, &ties).map_err(|e| ReduceError::Fit(e.to_string()))?;
    let body_c = body.capacitance();
    let data = fit::FitData {
        ties: ties.clone(),
        fluid_matrix: steady.fluid.clone(),
        contact_laplacian: contact,
        inputs: inputs[..n_fit].to_vec(),
        times: grid.clone(),
        fem: fem_grid[..n_fit].to_vec(),
        fem_final: fem_final[..n_fit].to_vec(),
        body_capacitance: body_c,
    };
    if let Ok(path) = std::env::var("LUMPKIT_DUMP_FIT") {
        // Developer aid: the fit's input data, for studying the fit outside lumpkit.
        let v = serde_json::json!({"ties": data.ties, "fluid": data.fluid_matrix, "contact": data.contact_laplacian,
            "times": data.times, "fem": data.fem, "fem_final": data.fem_final, "body_c": data.body_capacitance});
        let _ = std::fs::write(path, v.to_string());
    }
    // A fixed number of internal nodes asks for the paper's topology (contact nodes and fully
    // linked internal nodes); otherwise the cluster family built from the FEM fields.
    let outcome = if bound.fit.internal_nodes.is_some() {
        fit::fit_network(&data, &bound.fit)?
    } else {
        cluster::fit_clusters(&data, &fields, &bound.fit)?
    };
    stats.fit_s = tf.elapsed().as_secs_f64();
    let net = outcome.network.clone();
    let modes = net.modes().map_err(|e| ReduceError::Fit(e.to_string()))?;
    let node_names = node_names(&net, &names);
    let node_name = |n: usize| node_names[n].clone();
    let mut absorbed_heat = Vec::new();
    let mut accuracy = Vec::new();
    let (mut max_fit, mut max_held, mut max_floor, mut max_held_floor): (f64, f64, f64, f64) =
        (0.0, 0.0, 0.0, 0.0);
    let mut lumped_final = vec![vec![0.0; nt]; inputs.len()];
    for (c, inp) in inputs.iter().enumerate() {
        let mut times = grid.clone();
        times.push(1e30);
        let lp = net.absorbed(&modes, inp, &times);
        let lp_grid: Vec<Vec<f64>> = lp.iter().map(|v| v[..grid.len()].to_vec()).collect();
        let errs = fit::curve_errors(&lp_grid, &fem_grid[c]);
        let floored = fit::curve_errors_floored(&lp_grid, &fem_grid[c], bound.fit.coupling_floor);
        let global = fem_grid[c].iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
        for m in 0..nt {
            lumped_final[c][m] = lp[m][grid.len()];
            accuracy.push(AccuracyOut {
                terminal: names[m].clone(),
                input: inp.name.clone(),
                fitted: c < n_fit,
                error_relative: errs[m],
                error_relative_floored: floored[m],
                negligible: fem_grid[c][m].iter().fold(0.0f64, |a, v| a.max(v.abs()))
                    < bound.fit.coupling_floor * global,
            });
            if c < n_fit {
                max_floor = max_floor.max(floored[m]);
                max_fit = max_fit.max(errs[m]);
            } else {
                max_held_floor = max_held_floor.max(floored[m]);
                max_held = max_held.max(errs[m]);
            }
            absorbed_heat.push(AbsorbedOut {
                terminal: names[m].clone(),
                input: inp.name.clone(),
                t_s: grid.clone(),
                fem_j: fem_grid[c][m].clone(),
                lumped_j: lp_grid[m].clone(),
            });
        }
    }
    if max_floor > bound.fit.target_error {
        warnings.push(format!(
            "worst fitted error {:.2} % exceeds the target {:.2} % (try more nodes or a finer mesh)",
            100.0 * max_floor,
            100.0 * bound.fit.target_error
        ));
    } else if max_fit > bound.fit.target_error {
        warnings.push(format!(
            "the strict 7.2 metric is {:.2} % on a negligible coupling (below {:.0e} of its input's largest response); judged against that floor the worst is {:.2} %",
            100.0 * max_fit,
            bound.fit.coupling_floor,
            100.0 * max_floor
        ));
    }
    // Table 1 from the all-passages step, at the end of the record (tail included).
    let mut table = Vec::new();
    if let Some(c) = inputs.iter().position(|i| i.name == "all passages step") {
        let (sum_lp, sum_fem): (f64, f64) = passages
            .iter()
            .map(|&m| (lumped_final[c][m], fem_final[c][m]))
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        for m in 0..nt {
            let (lp, fe) = (lumped_final[c][m], fem_final[c][m]);
            table.push(TableRow {
                terminal: names[m].clone(),
                role: role_name(bound.terminals[m].role).into(),
                lumped_j: lp,
                fem_j: fe,
                lumped_share: if bound.terminals[m].role == Role::Passage {
                    lp / sum_lp
                } else {
                    f64::NAN
                },
                fem_share: if bound.terminals[m].role == Role::Passage {
                    fe / sum_fem
                } else {
                    f64::NAN
                },
                error_relative: lp / fe - 1.0,
            });
        }
    }
    // Effective masses per operating state.
    let te = Instant::now();
    let mut effective_mass = Vec::new();
    let mut residual = steady.energy_residual_relative.max(tr.energy_residual_relative);
    for st in &bound.states {
        let (em, res) = effective_mass_of(&body, st, body_c, bound.transient_method, progress)?;
        residual = residual.max(res);
        effective_mass.push(em);
    }
    stats.effective_mass_s = te.elapsed().as_secs_f64();
    stats.total_s = t_start.elapsed().as_secs_f64();
    stats.numeric_factorizations = body.numeric_factorizations.get();
    stats.fem_nodes = mesh.nodes.len();
    stats.fem_tets = mesh.tets.len();
    let nodes: Vec<NodeOut> = (0..net.nodes())
        .map(|n| {
            let terminal = net.primary_terminal(n);
            NodeOut {
                name: node_name(n),
                capacitance_j_per_k: net.capacitance[n],
                kind: if terminal.is_some() {
                    "contact".into()
                } else {
                    "internal".into()
                },
                terminal: terminal.map(|m| names[m].clone()),
            }
        })
        .collect();
    let links: Vec<Link> = net
        .links
        .iter()
        .map(|&(a, b, g)| Link {
            a: node_name(a),
            b: node_name(b),
            conductance_w_per_k: g,
        })
        .collect();
    // One tie per (node, terminal): its film coefficient and its share of the wall's area, so
    // that h A of a terminal's ties sums to its film.
    let tie_out: Vec<TieOut> = net
        .ties
        .iter()
        .map(|&(node, m, g)| {
            let t = &bound.terminals[m];
            TieOut {
                terminal: t.name.clone(),
                node: node_name(node),
                role: role_name(t.role).into(),
                h_w_per_m2_k: t.h_w_per_m2_k,
                area_m2: g / t.h_w_per_m2_k,
                conductance_w_per_k: g,
            }
        })
        .collect();
    let pair_links = |g: &Vec<Vec<f64>>| -> Vec<Link> {
        (0..nt)
            .flat_map(|i| (i + 1..nt).map(move |j| (i, j)))
            .map(|(i, j)| Link {
                a: names[i].clone(),
                b: names[j].clone(),
                conductance_w_per_k: g[i][j],
            })
            .collect()
    };
    let result = ReduceResult {
        mesh: mesh.source.display().to_string(),
        mesh_hash: mesh.content_hash(),
        terminals: names.clone(),
        roles: bound
            .terminals
            .iter()
            .map(|t| role_name(t.role).to_string())
            .collect(),
        terminal_conductance_w_per_k: steady.wall.clone(),
        pairwise_conductance_w_per_k: pair_links(&pairwise),
        pairwise_direct_conductance_w_per_k: pair_links(&ga),
        protocol_difference_relative: protocol_difference,
        fluid_conductance_w_per_k: steady.fluid.clone(),
        links,
        ties: tie_out,
        network_capacitance_fraction: net.capacitance.iter().sum::<f64>() / body_c,
        nodes,
        body_capacitance_j_per_k: body_c,
        effective_mass,
        absorbed_heat,
        accuracy,
        max_error_fitted: max_fit,
        max_error_held_out: max_held,
        max_error_fitted_floored: max_floor,
        max_error_held_out_floored: max_held_floor,
        coupling_floor: bound.fit.coupling_floor,
        film_correlations: bound.terminals.iter().filter_map(|t| t.film.clone()).collect(),
        fit_trials: outcome.trials.clone(),
        table,
        energy_residual_relative: residual,
        long_time_check_relative: long_time,
        max_tail_fraction: max_tail,
        slowest_time_constant_s: tau,
        duration_s: t_end,
        step_amplitude_k: amp,
        reference_temperature_k: bound.reference_temperature_k,
        warnings,
        stats,
    };
    let lump = lumpfile::from_reduction(&result, &bound, spec);
    Ok(Reduction {
        result,
        lump,
        network: net,
    })
}

/// Node names: a contact node is named after its terminal (with `.k` when a terminal has
/// several), an internal node `internal_k`.
fn node_names(net: &Network, terminals: &[String]) -> Vec<String> {
    let primary: Vec<Option<usize>> = (0..net.nodes()).map(|n| net.primary_terminal(n)).collect();
    let mut count = vec![0usize; terminals.len()];
    for m in primary.iter().flatten() {
        count[*m] += 1;
    }
    let mut seen = vec![0usize; terminals.len()];
    let mut internal = 0;
    primary
        .iter()
        .map(|p| match p {
            Some(m) if count[*m] == 1 => terminals[*m].clone(),
            Some(m) => {
                seen[*m] += 1;
                format!("{}.{}", terminals[*m], seen[*m])
            }
            None => {
                internal += 1;
                format!("internal_{internal}")
            }
        })
        .collect()
}

/// Single-lump effective mass of one operating state: the flowing terminals' fluid follows the
/// state's ramp, the other terminals are adiabatic (or keep their film to fluid held at the
/// reference temperature, `others = "held"`), and (C, UA) of one lump tied to the ramp are fitted
/// by least squares to the FEM heat absorbed over the window (PHYSICS.md 7.3).
fn effective_mass_of(
    body: &Body,
    st: &spec::BoundState,
    body_c: f64,
    method: spec::TransientMethod,
    progress: &mut dyn Progress,
) -> Result<(EffectiveMassOut, f64), ReduceError> {
    let nt = body.terminals.len();
    let mut films = vec![0.0; nt];
    for m in 0..nt {
        films[m] = if st.flowing.contains(&m) || st.hold_others {
            body.terminals[m].h_w_per_m2_k
        } else {
            st.stagnant_h_w_per_m2_k
        };
    }
    let rise = st.ramp_to_k - st.ramp_from_k;
    let mut input = Input {
        name: format!("{} ramp", st.name),
        per_terminal: vec![Vec::new(); nt],
    };
    for &m in &st.flowing {
        input.per_terminal[m] = vec![(0.0, 0.0), (st.ramp_duration_s, rise)];
    }
    // Quasi-steady response with this state's films.
    let fluid = steady_fluid_with(body, &films)?;
    let steps = 120usize;
    let stretches = vec![crate::fem::Stretch {
        step_s: st.window_s / steps as f64,
        steps,
    }];
    let tr = match method {
        spec::TransientMethod::Krylov => body.transient_krylov(
            std::slice::from_ref(&input),
            &films,
            &fluid,
            &stretch_times(&stretches),
            None,
            progress,
        )?,
        spec::TransientMethod::CrankNicolson => {
            body.transient(std::slice::from_ref(&input), &films, &fluid, &stretches, progress)?
        }
    };
    let e_fem: Vec<f64> = (0..tr.time_s.len())
        .map(|k| st.flowing.iter().map(|&m| tr.absorbed_j[0][m][k]).sum())
        .collect();
    let times = tr.time_s.clone();
    let scale = e_fem.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-300);
    let one_input = Input {
        name: "ramp".into(),
        per_terminal: vec![vec![(0.0, 0.0), (st.ramp_duration_s, rise)]],
    };
    let lump_e = |c: f64, ua: f64| -> Result<Vec<f64>, ReduceError> {
        let net = Network {
            n_terminals: 1,
            capacitance: vec![c],
            links: vec![],
            ties: vec![(0, 0, ua)],
        };
        let modes = net.modes().map_err(|e| ReduceError::Fit(e.to_string()))?;
        Ok(net.absorbed(&modes, &one_input, &times).remove(0))
    };
    let ua0: f64 = st
        .flowing
        .iter()
        .map(|&m| body.terminals[m].h_w_per_m2_k * body.disc.group_area_m2[body.terminals[m].group])
        .sum();
    let c0 = (e_fem.last().copied().unwrap_or(0.0) / rise.abs().max(1e-12)).max(1e-6 * body_c);
    let r = crate::optim::levenberg_marquardt(
        |p: &[f64], out: &mut [f64]| {
            let e = lump_e(p[0].exp(), p[1].exp())?;
            for k in 0..times.len() {
                out[k] = (e[k] - e_fem[k]) / scale;
            }
            Ok::<(), ReduceError>(())
        },
        &[c0.ln(), ua0.max(1e-9).ln()],
        times.len(),
        &Default::default(),
    )?;
    if !r.converged {
        return Err(ReduceError::Fit(format!(
            "effective mass of state '{}' did not converge",
            st.name
        )));
    }
    let (c, ua) = (r.x[0].exp(), r.x[1].exp());
    let e = lump_e(c, ua)?;
    let lag_err = e
        .iter()
        .zip(&e_fem)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
        / scale;
    let rate = rise / st.ramp_duration_s;
    Ok((
        EffectiveMassOut {
            state: st.name.clone(),
            flowing: st
                .flowing
                .iter()
                .map(|&m| body.terminals[m].name.clone())
                .collect(),
            fraction: c / body_c,
            capacitance_j_per_k: c,
            conductance_w_per_k: ua,
            window_s: st.window_s,
            lag_error_relative: lag_err,
            asymptotic_lag_k: rate * c / ua,
        },
        tr.energy_residual_relative,
    ))
}

/// Fluid-to-fluid matrix for a given set of films (0 = adiabatic terminal).
fn steady_fluid_with(body: &Body, films: &[f64]) -> Result<Vec<Vec<f64>>, ReduceError> {
    Ok(body.fluid_matrix(films)?.0)
}
