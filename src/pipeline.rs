//! The `lumpkit pipeline` job: run the steps a pipeline file lists and write results, plots
//! and a Markdown report into one output folder.
//!
//! ```toml
//! out = "results/pipeline"            # output folder (relative to the working directory)
//!
//! [[steps]]
//! name = "manifold-mesh"
//! kind = "mesh"                       # mesh summary and checks
//! mesh = "meshes/manifold.msh"
//! length_unit = "mm"
//!
//! [[steps]]
//! name = "cylinder-steady"
//! kind = "solve"                      # one `lumpkit solve` case
//! mesh = "meshes/hollow_cylinder.msh"
//! spec = "examples/solve/hollow_cylinder.toml"
//! [[steps.expect]]                    # checks, each with the source of its expected value
//! group = "inner"
//! heat_flow_w = 2948.6
//! tolerance_relative = 0.005
//! source = "analytic, 2 pi L k dT / ln(ro/ri)"
//!
//! [[steps]]
//! name = "manifold-convergence"
//! kind = "convergence"                # the same spec on 1-to-8 refinements; Richardson estimate
//! mesh = "meshes/manifold.msh"
//! spec = "examples/solve/manifold_steady.toml"
//! levels = 1
//!
//! [[steps]]
//! name = "manifold-reduce"
//! kind = "reduce"                     # `lumpkit reduce`: lump file <name>.lump.toml, plots,
//! mesh = "meshes/manifold.msh"        # report; the step fails when the fit misses its target
//! spec = "meshes/manifold.toml"       # (default: the mesh's .toml beside it)
//! lump_file = "fits/manifold.lump.toml"   # reduce, fit: instead of <out>/<name>.lump.toml
//!
//! [[steps]]
//! name = "manifold-soak"
//! kind = "simulate"                   # `lumpkit simulate`: results, ledger, plots in <out>/<name>/;
//! circuit = "examples/network/manifold_soak.toml"   # fails on an error or a residual > 1e-6
//! ```
//!
//! Relative paths in a pipeline file are relative to the working directory (run it from the
//! repository root, as the README does).

use crate::fem::{
    solve_steady, solve_transient, Discretization, FemError, Progress, SteadyOptions, SteadyResult,
    TransientResult,
};
use crate::materials::Library;
use crate::mesh::{self, Mesh};
use crate::plot::{LineChart, Series};
use crate::spec::{BoundSpec, SolveSpec};
use crate::units;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Result of one `solve`.
pub struct SolveOutcome {
    /// Steady result.
    pub steady: Option<SteadyResult>,
    /// Transient result.
    pub transient: Option<TransientResult>,
    /// Seconds for the whole solve.
    pub solve_s: f64,
}

/// Solve a bound spec (steady or transient).
pub fn solve_bound(
    mesh: &Mesh,
    bound: &BoundSpec,
    progress: &mut dyn Progress,
) -> Result<SolveOutcome, FemError> {
    let t = Instant::now();
    let _ = mesh;
    match &bound.transient {
        None => {
            let opts = SteadyOptions {
                linear: bound.linear.clone(),
                picard_tolerance_k: bound.picard_tolerance_k,
                ..Default::default()
            };
            let r = solve_steady(&bound.problem, &opts)?;
            Ok(SolveOutcome {
                steady: Some(r),
                transient: None,
                solve_s: t.elapsed().as_secs_f64(),
            })
        }
        Some(opts) => {
            let r = solve_transient(&bound.problem, opts, progress)?;
            Ok(SolveOutcome {
                steady: None,
                transient: Some(r),
                solve_s: t.elapsed().as_secs_f64(),
            })
        }
    }
}

impl SolveOutcome {
    /// Final nodal temperatures (K).
    pub fn temperature(&self) -> &[f64] {
        if let Some(s) = &self.steady {
            &s.temperature_k[0]
        } else if let Some(t) = &self.transient {
            &t.final_temperature_k[0]
        } else {
            &[]
        }
    }

    /// Heat into the body per group (W): steady, or the last step of a transient.
    pub fn heat_flow(&self) -> Vec<f64> {
        if let Some(s) = &self.steady {
            s.heat_flow_w[0].clone()
        } else if let Some(t) = &self.transient {
            t.heat_flow_w[0].last().cloned().unwrap_or_default()
        } else {
            vec![]
        }
    }

    /// Energy residual.
    pub fn energy_residual(&self) -> f64 {
        self.steady
            .as_ref()
            .map(|s| s.energy_residual_relative)
            .or(self.transient.as_ref().map(|t| t.energy_residual_relative))
            .unwrap_or(0.0)
    }

    /// The JSON object of `lumpkit solve --json`.
    pub fn to_json(&self, mesh: &Mesh) -> Value {
        let names: Vec<&str> = mesh.surface_groups.iter().map(|g| g.name.as_str()).collect();
        let q = self.heat_flow();
        let heat: serde_json::Map<String, Value> = names
            .iter()
            .zip(&q)
            .map(|(n, v)| (n.to_string(), json!(v)))
            .collect();
        let u = self.temperature();
        let tmin = u.iter().copied().fold(f64::INFINITY, f64::min);
        let tmax = u.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut v = json!({
            "mesh": mesh.source,
            "mesh_hash": mesh.content_hash(),
            "nodes": mesh.nodes.len(),
            "tetrahedra": mesh.tets.len(),
            "heat_flow_w": heat,
            "energy_residual_relative": self.energy_residual(),
            "temperature_min_k": tmin,
            "temperature_max_k": tmax,
            "timings_s": { "solve": self.solve_s },
        });
        if let Some(s) = &self.steady {
            v["mode"] = json!("steady");
            v["solver"] = serde_json::to_value(&s.stats).unwrap_or(Value::Null);
            v["picard_iterations"] = json!(s.picard_iterations);
            v["timings_s"]["assemble"] = json!(s.assemble_s);
        }
        if let Some(t) = &self.transient {
            v["mode"] = json!("transient");
            v["solver"] = serde_json::to_value(&t.stats).unwrap_or(Value::Null);
            v["picard_iterations"] = json!(t.picard_iterations);
            v["steps"] = json!(t.time_s.len() - 1);
            v["final_time_s"] = json!(t.time_s.last());
            v["stored_energy_j"] = json!(t.stored_energy_j[0].last());
            let absorbed: serde_json::Map<String, Value> = names
                .iter()
                .enumerate()
                .map(|(g, n)| {
                    let e: f64 = t.heat_flow_w[0]
                        .iter()
                        .enumerate()
                        .map(|(k, q)| q[g] * (t.time_s[k + 1] - t.time_s[k]))
                        .sum();
                    (n.to_string(), json!(e))
                })
                .collect();
            v["heat_absorbed_j"] = Value::Object(absorbed);
            v["timings_s"]["assemble"] = json!(t.assemble_s);
        }
        v
    }

    /// Human summary for stderr.
    pub fn human(&self, mesh: &Mesh) -> String {
        let mut o = String::new();
        let q = self.heat_flow();
        let mode = if self.steady.is_some() {
            "steady"
        } else {
            "transient (last step)"
        };
        let _ = writeln!(
            o,
            "{} : {} nodes, {} tets, {}",
            mesh.source.display(),
            mesh.nodes.len(),
            mesh.tets.len(),
            mode
        );
        let _ = writeln!(o, "  {:<28} {:>16}", "surface group", "heat in [W]");
        for (g, v) in mesh.surface_groups.iter().zip(&q) {
            let _ = writeln!(o, "  {:<28} {:>16.6}", g.name, v);
        }
        let stats = self
            .steady
            .as_ref()
            .map(|s| &s.stats)
            .or(self.transient.as_ref().map(|t| &t.stats));
        if let Some(s) = stats {
            let _ = writeln!(
                o,
                "  solver {}: {} numeric factorization(s), {} solve(s), {} CG iterations, factor nnz {}",
                s.method, s.numeric_factorizations, s.solves, s.cg_iterations, s.factor_nnz
            );
        }
        let _ = write!(
            o,
            "  energy residual {:.3e}, solve {:.3} s",
            self.energy_residual(),
            self.solve_s
        );
        o
    }

    /// Heat flow per non-adiabatic surface group against time (transients only).
    pub fn heat_flow_chart(&self, mesh: &Mesh, bound: &BoundSpec, title: &str) -> Option<LineChart> {
        let t = self.transient.as_ref()?;
        let series: Vec<Series> = mesh
            .surface_groups
            .iter()
            .enumerate()
            .filter(|(g, _)| bound.problem.cases[0].conditions[*g].kind() != 0)
            .map(|(g, grp)| Series {
                label: grp.name.clone(),
                points: (0..t.heat_flow_w[0].len())
                    .map(|k| (0.5 * (t.time_s[k] + t.time_s[k + 1]), t.heat_flow_w[0][k][g]))
                    .collect(),
                markers: false,
                color: None,
            })
            .collect();
        Some(LineChart {
            title: format!("{title}: heat into the body per surface group"),
            x_label: "time [s] (step midpoints)".into(),
            y_label: "heat flow [W]".into(),
            series,
            log_x: true,
        })
    }

    /// VTU of the final field.
    pub fn write_vtu(&self, mesh: &Mesh, bound: &BoundSpec, path: &Path) -> std::io::Result<()> {
        let disc = Discretization::new(mesh);
        let u = self.temperature();
        let means = disc.tet_means(u);
        let k: Vec<f64> = mesh
            .tet_group
            .iter()
            .enumerate()
            .map(|(e, &g)| {
                bound.problem.materials[g as usize]
                    .conductivity_w_per_m_k
                    .at(means[e])
            })
            .collect();
        let q = disc.heat_flux(&k, u);
        crate::io::vtu::write_vtu(path, mesh, u, Some(&q))
    }

    /// Transient time series CSV: time, heat per group (step averages), stored energy.
    pub fn write_csv(&self, mesh: &Mesh, path: &Path) -> std::io::Result<()> {
        let Some(t) = &self.transient else { return Ok(()) };
        crate::io::write_atomic(path, |w| {
            write!(w, "t_start [s],t_end [s]")?;
            for g in &mesh.surface_groups {
                write!(w, ",{} heat_flow [W]", g.name)?;
            }
            writeln!(w, ",stored_energy [J]")?;
            for k in 0..t.heat_flow_w[0].len() {
                write!(w, "{:.9e},{:.9e}", t.time_s[k], t.time_s[k + 1])?;
                for v in &t.heat_flow_w[0][k] {
                    write!(w, ",{v:.9e}")?;
                }
                writeln!(w, ",{:.9e}", t.stored_energy_j[0][k + 1])?;
            }
            Ok(())
        })
    }
}

/// Errors of the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Reading or parsing the pipeline file.
    #[error("{file}: {message}")]
    File {
        /// file
        file: PathBuf,
        /// message
        message: String,
    },
    /// A step failed.
    #[error("step '{step}': {message}")]
    Step {
        /// step name
        step: String,
        /// message
        message: String,
    },
}

/// An expected value checked by a step.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// Surface group.
    pub group: String,
    /// Expected heat into the body (W).
    pub heat_flow_w: f64,
    /// Allowed relative deviation.
    pub tolerance_relative: f64,
    /// Where the expected value comes from.
    pub source: String,
}

/// One step of a pipeline file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StepConfig {
    /// Name (used for output files).
    pub name: String,
    /// mesh | solve | convergence | reduce | simulate
    pub kind: String,
    /// Mesh file (every kind but simulate).
    #[serde(default)]
    pub mesh: PathBuf,
    /// Circuit file (simulate).
    pub circuit: Option<PathBuf>,
    /// The `lumpkit fit` arguments (fit): `["case-drain", "DATA.csv", "--temperature", "T_in", ...]`;
    /// the pipeline adds `--out <out>/<name>.lump.toml --plot <out>/<name>`.
    pub args: Option<Vec<String>>,
    /// Mesh unit (overrides the spec's).
    pub length_unit: Option<String>,
    /// Spec file (solve, convergence).
    pub spec: Option<PathBuf>,
    /// Refinement levels (convergence).
    pub levels: Option<usize>,
    /// Checks.
    #[serde(default)]
    pub expect: Vec<Expect>,
    /// Write a VTU of the final field.
    #[serde(default)]
    pub vtu: bool,
    /// Where the lump file goes (reduce, fit; default `<out>/<name>.lump.toml`): a pipeline
    /// that regenerates the shipped `fits/*.lump.toml` names them here.
    pub lump_file: Option<PathBuf>,
}

/// A pipeline file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    /// Output folder.
    pub out: PathBuf,
    /// Extra materials file.
    pub materials: Option<PathBuf>,
    /// Steps in order.
    pub steps: Vec<StepConfig>,
    /// Where the file was read from.
    #[serde(skip)]
    pub file: PathBuf,
}

impl PipelineConfig {
    /// Read and check a pipeline file.
    pub fn read(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|e| PipelineError::File {
            file: path.into(),
            message: format!("cannot read: {e}"),
        })?;
        let mut cfg: PipelineConfig = toml::from_str(&text).map_err(|e| PipelineError::File {
            file: path.into(),
            message: e.to_string(),
        })?;
        cfg.file = path.into();
        for (i, s) in cfg.steps.iter().enumerate() {
            let bad = |m: String| PipelineError::File {
                file: path.into(),
                message: format!("steps[{i}] ('{}'): {m}", s.name),
            };
            if s.kind != "simulate" && s.kind != "fit" && s.mesh.as_os_str().is_empty() {
                return Err(bad(format!("kind = \"{}\" needs mesh = \"FILE\"", s.kind)));
            }
            match s.kind.as_str() {
                "mesh" | "reduce" => {}
                "fit" => {
                    if s.args.as_ref().is_none_or(|a| a.is_empty()) {
                        return Err(bad("kind = \"fit\" needs args = [\"case-drain\" | \"thermal-mass\" | \"cooler\", DATA, ...]".into()));
                    }
                }
                "simulate" => {
                    if s.circuit.is_none() {
                        return Err(bad("kind = \"simulate\" needs circuit = \"FILE\"".into()));
                    }
                }
                "solve" | "convergence" => {
                    if s.spec.is_none() {
                        return Err(bad(format!("kind = \"{}\" needs spec = \"FILE\"", s.kind)));
                    }
                }
                k => {
                    return Err(bad(format!(
                        "unknown kind '{k}' (mesh, solve, convergence, reduce, fit, simulate)"
                    )))
                }
            }
            for e in &s.expect {
                if !(e.tolerance_relative > 0.0) {
                    return Err(bad(format!(
                        "expect.tolerance_relative must be > 0, got {}",
                        e.tolerance_relative
                    )));
                }
            }
        }
        Ok(cfg)
    }
}

/// One check's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct CheckResult {
    /// step
    pub step: String,
    /// group
    pub group: String,
    /// expected (W)
    pub expected_w: f64,
    /// computed (W)
    pub computed_w: f64,
    /// relative error
    pub error_relative: f64,
    /// tolerance
    pub tolerance_relative: f64,
    /// source of the expected value
    pub source: String,
    /// passed?
    pub passed: bool,
}

/// What `lumpkit pipeline --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct PipelineReport {
    /// Output folder.
    pub out: PathBuf,
    /// The Markdown report.
    pub report_path: PathBuf,
    /// Per-step JSON results.
    pub steps: Vec<Value>,
    /// Checks.
    pub checks: Vec<CheckResult>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Seconds.
    pub wall_time_s: f64,
}

impl PipelineReport {
    /// True when every check passed.
    pub fn all_checks_passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }
}

fn load(step: &StepConfig, spec: Option<&SolveSpec>) -> Result<Mesh, PipelineError> {
    let unit = step
        .length_unit
        .clone()
        .or_else(|| spec.and_then(|s| s.length_unit().map(String::from)))
        .unwrap_or_else(|| "m".into());
    let scale = units::length_unit_scale(&unit).map_err(|e| PipelineError::Step {
        step: step.name.clone(),
        message: e.to_string(),
    })?;
    mesh::read_gmsh(&step.mesh, scale).map_err(|e| PipelineError::Step {
        step: step.name.clone(),
        message: e.to_string(),
    })
}

/// Run a pipeline. `log` receives progress lines for the user.
/// Runs a `lumpkit fit` command line for a `fit` step (provided by the CLI, which owns the
/// argument parser): `(args, lump-fragment path, plot folder)` → the files written and a summary.
pub type FitRunner<'a> = &'a mut dyn FnMut(&[String], &Path, &Path) -> Result<(Vec<PathBuf>, String), String>;

/// Run a pipeline. `fit` runs the `fit` steps (a pipeline with fit steps and no runner fails
/// at those steps).
pub fn run(
    cfg: &PipelineConfig,
    out_override: Option<&Path>,
    progress: &mut dyn Progress,
    log: &mut dyn FnMut(&str),
    mut fit: Option<FitRunner>,
) -> Result<PipelineReport, PipelineError> {
    let t0 = Instant::now();
    let out = out_override
        .map(Path::to_path_buf)
        .unwrap_or_else(|| cfg.out.clone());
    std::fs::create_dir_all(&out).map_err(|e| PipelineError::File {
        file: out.clone(),
        message: e.to_string(),
    })?;
    let mut lib = Library::builtin().map_err(|e| PipelineError::File {
        file: cfg.file.clone(),
        message: e.to_string(),
    })?;
    if let Some(m) = &cfg.materials {
        lib.add_file(m).map_err(|e| PipelineError::File {
            file: m.clone(),
            message: e.to_string(),
        })?;
    }
    let mut md = String::new();
    let _ = writeln!(md, "# lumpkit pipeline report\n");
    let _ = writeln!(
        md,
        "Pipeline file `{}`, lumpkit {}.\n",
        cfg.file.display(),
        crate::VERSION
    );
    let mut steps_json = Vec::new();
    let mut checks = Vec::new();
    // (step, circuit name, fluid margins) of every simulate step whose circuit names its
    // fluid's service range: the cases side by side at the end of the report
    let mut margins = Vec::new();
    let mut files = Vec::new();
    for step in &cfg.steps {
        log(&format!("== step '{}' ({})", step.name, step.kind));
        let serr = |m: String| PipelineError::Step {
            step: step.name.clone(),
            message: m,
        };
        let _ = writeln!(md, "## {} ({})\n", step.name, step.kind);
        match step.kind.as_str() {
            "mesh" => {
                let m = load(step, None)?;
                let s = m.summary();
                log(&mesh::format_summary(&s));
                let _ = writeln!(
                    md,
                    "Mesh `{}`: {} nodes, {} tetrahedra, {} surface triangles, hash `{}`.\n",
                    s.file, s.nodes, s.tetrahedra, s.triangles, s.mesh_hash
                );
                let _ = writeln!(md, "| group | kind | elements | size |\n|---|---|---|---|");
                for g in &s.volume_groups {
                    let _ = writeln!(
                        md,
                        "| {} | volume | {} tets | {:.6e} m³ |",
                        g.name, g.tetrahedra, g.volume_m3
                    );
                }
                for g in &s.surface_groups {
                    let _ = writeln!(
                        md,
                        "| {} | surface | {} triangles | {:.6e} m² |",
                        g.name, g.triangles, g.area_m2
                    );
                }
                let q = &s.quality;
                let _ = writeln!(
                    md,
                    "\nQuality: dihedral angles {:.2}° to {:.2}°, aspect ratio max {:.2} (mean {:.3}).\n",
                    q.min_dihedral_deg, q.max_dihedral_deg, q.max_aspect_ratio, q.mean_aspect_ratio
                );
                for w in &s.warnings {
                    let _ = writeln!(md, "- warning: {w}");
                }
                steps_json.push(json!({"name": step.name, "kind": "mesh", "summary": s}));
            }
            "solve" => {
                let spec_path = step.spec.as_ref().ok_or_else(|| serr("no spec".into()))?;
                let spec = SolveSpec::read(spec_path).map_err(|e| serr(e.to_string()))?;
                let m = load(step, Some(&spec))?;
                let bound = spec.bind(&m, &lib).map_err(|e| serr(e.to_string()))?;
                let o = solve_bound(&m, &bound, progress).map_err(|e| serr(e.to_string()))?;
                log(&o.human(&m));
                let v = o.to_json(&m);
                let q = o.heat_flow();
                let _ = writeln!(
                    md,
                    "Mesh `{}` ({} tets), spec `{}`: {}.\n",
                    m.source.display(),
                    m.tets.len(),
                    spec_path.display(),
                    if o.steady.is_some() { "steady" } else { "transient" }
                );
                let _ = writeln!(
                    md,
                    "| surface group | condition | heat into body [W] |\n|---|---|---|"
                );
                for (g, grp) in m.surface_groups.iter().enumerate() {
                    let _ = writeln!(
                        md,
                        "| {} | {} | {:.6} |",
                        grp.name,
                        bound.problem.cases[0].conditions[g].kind_name(),
                        q[g]
                    );
                }
                let _ = writeln!(
                    md,
                    "\nEnergy residual {:.3e}; solve {:.3} s.\n",
                    o.energy_residual(),
                    o.solve_s
                );
                for e in &step.expect {
                    let g = m.surface_group(&e.group).map_err(|x| serr(x.to_string()))?;
                    let err = (q[g] - e.heat_flow_w).abs() / e.heat_flow_w.abs().max(1e-300);
                    checks.push(CheckResult {
                        step: step.name.clone(),
                        group: e.group.clone(),
                        expected_w: e.heat_flow_w,
                        computed_w: q[g],
                        error_relative: err,
                        tolerance_relative: e.tolerance_relative,
                        source: e.source.clone(),
                        passed: err <= e.tolerance_relative,
                    });
                }
                if let Some(chart) = o.heat_flow_chart(&m, &bound, &step.name) {
                    let base = out.join(format!("{}_heat_flow", step.name));
                    let written = chart.write(&base).map_err(|e| serr(e.to_string()))?;
                    let _ = writeln!(md, "![heat flow]({}_heat_flow.png)\n", step.name);
                    files.extend(written);
                    let csv = out.join(format!("{}_series.csv", step.name));
                    o.write_csv(&m, &csv).map_err(|e| serr(e.to_string()))?;
                    files.push(csv);
                }
                if step.vtu {
                    let p = out.join(format!("{}.vtu", step.name));
                    o.write_vtu(&m, &bound, &p).map_err(|e| serr(e.to_string()))?;
                    files.push(p);
                }
                steps_json.push(json!({"name": step.name, "kind": "solve", "result": v}));
            }
            "convergence" => {
                let spec_path = step.spec.as_ref().ok_or_else(|| serr("no spec".into()))?;
                let spec = SolveSpec::read(spec_path).map_err(|e| serr(e.to_string()))?;
                let base = load(step, Some(&spec))?;
                let levels = step.levels.unwrap_or(1);
                let study = convergence_study(&base, &spec, &lib, levels, log).map_err(serr)?;
                let _ = writeln!(
                    md,
                    "Mesh `{}` and {} uniform refinement(s), spec `{}`.\n",
                    base.source.display(),
                    levels,
                    spec_path.display()
                );
                let levels_hdr = study
                    .tets
                    .iter()
                    .map(|n| format!("{n} tets"))
                    .collect::<Vec<_>>()
                    .join(" | ");
                let _ = writeln!(
                    md,
                    "| group | {levels_hdr} | observed order | Richardson estimate | spread | change last level |\n|---|{}---|---|---|---|",
                    "---|".repeat(study.tets.len())
                );
                let opt = |x: Option<f64>, digits: usize| match x {
                    Some(v) if digits == 0 => format!("{v:.2e}"),
                    Some(v) => format!("{v:.digits$}"),
                    None => "-".into(),
                };
                for row in &study.groups {
                    let vals = row
                        .heat_flow_w
                        .iter()
                        .map(|v| format!("{v:.6}"))
                        .collect::<Vec<_>>()
                        .join(" | ");
                    let _ = writeln!(
                        md,
                        "| {} | {} | {} | {} | {} | {:.3e} |",
                        row.name,
                        vals,
                        opt(row.observed_order, 2),
                        opt(row.richardson_w, 6),
                        opt(row.richardson_spread_relative, 0),
                        row.change_relative
                    );
                }
                if let Some(p) = study.observed_order {
                    let _ = writeln!(md, "\nObserved order (largest group, three levels): {p:.3}.");
                }
                let _ = writeln!(md, "\nRichardson estimates use each group's observed order when three levels ran (else order 2, P1 FEM on smooth fields; h halves per level); the spread is the difference between the observed-order and order-2 estimates. Largest last-level change: {:.3e}.\n", study.groups.iter().map(|g| g.change_relative).fold(0.0, f64::max));
                steps_json.push(json!({"name": step.name, "kind": "convergence", "study": study}));
            }
            "reduce" => {
                let spec_path = step
                    .spec
                    .clone()
                    .unwrap_or_else(|| step.mesh.with_extension("toml"));
                let spec = crate::reduce::spec::ReduceSpec::read(&spec_path, lib.clone())
                    .map_err(|e| serr(e.to_string()))?;
                let unit = step
                    .length_unit
                    .clone()
                    .or_else(|| spec.length_unit().map(String::from))
                    .unwrap_or_else(|| "m".into());
                let scale = units::length_unit_scale(&unit).map_err(|e| serr(e.to_string()))?;
                let m = mesh::read_gmsh(&step.mesh, scale).map_err(|e| serr(e.to_string()))?;
                let red = crate::reduce::reduce(&m, &spec, progress).map_err(|e| serr(e.to_string()))?;
                let r = &red.result;
                log(&crate::reduce::report::summary(r));
                let target = spec.bind(&m).map_err(|e| serr(e.to_string()))?.fit.target_error;
                let lump = step
                    .lump_file
                    .clone()
                    .unwrap_or_else(|| out.join(format!("{}.lump.toml", step.name)));
                red.lump
                    .write(&lump)
                    .map_err(|e| serr(format!("{}: {e}", lump.display())))?;
                files.push(lump.clone());
                files.extend(
                    crate::reduce::report::write_plots(r, &out, &step.name)
                        .map_err(|e| serr(e.to_string()))?,
                );
                let _ = writeln!(md, "Lump file `{}`.\n", lump.display());
                let _ = writeln!(md, "{}", crate::reduce::report::markdown(r, &step.name));
                steps_json.push(json!({"name": step.name, "kind": "reduce", "result": r, "lump_file": lump}));
                if !(r.max_error_fitted_floored <= target && r.max_error_held_out_floored <= target) {
                    return Err(serr(format!(
                        "the lumped network misses its target {:.2} %: worst fitted {:.2} %, held out {:.2} % (judged)",
                        100.0 * target,
                        100.0 * r.max_error_fitted_floored,
                        100.0 * r.max_error_held_out_floored
                    )));
                }
            }
            "fit" => {
                let args = step.args.clone().unwrap_or_default();
                let Some(runner) = fit.as_mut() else {
                    return Err(serr(
                        "fit steps need the lumpkit command line (run them with `lumpkit pipeline`)".into(),
                    ));
                };
                let lump = step
                    .lump_file
                    .clone()
                    .unwrap_or_else(|| out.join(format!("{}.lump.toml", step.name)));
                let plots = out.join(&step.name);
                // the fit prints its own summary; the report keeps it
                let (written, summary) = runner(&args, &lump, &plots).map_err(serr)?;
                files.extend(written);
                let _ = writeln!(
                    md,
                    "`lumpkit fit {}`\n\n```text\n{}```\n\nFragment `{}`.\n",
                    args.join(" "),
                    summary,
                    lump.display()
                );
                steps_json.push(json!({"name": step.name, "kind": "fit", "args": args, "lump_file": lump}));
            }
            "simulate" => {
                let path = step.circuit.clone().unwrap_or_default();
                let mut c = crate::network::circuit::load(&path).map_err(|e| serr(e.to_string()))?;
                let threads = crate::network::partition::available_threads();
                let r = crate::network::partition::run_circuit(&mut c, threads, |_| {});
                let dir = out.join(&step.name);
                let written = crate::network::output::write_all(&dir, &dir.join("plots"), &c, &r, None)
                    .map_err(serr)?;
                files.extend(written);
                log(&format!(
                    "{}: {:.1} s simulated in {:.3} s, {} steps, energy residual {:.2e}",
                    c.name,
                    r.simulated_time_s,
                    r.wall_time_s,
                    r.stats.steps,
                    r.ledger.energy_residual_relative
                ));
                let _ = writeln!(md, "Results in `{}`.\n", dir.display());
                let _ = writeln!(
                    md,
                    "{}",
                    crate::network::output::markdown(&c.name, &path, &c.report, &r).replacen("# ", "### ", 1)
                );
                steps_json.push(json!({"name": step.name, "kind": "simulate", "summary": crate::network::output::summary_json(&c.name, &r)}));
                if let Some(m) = crate::network::output::fluid_margins(&c.report, &r) {
                    margins.push((step.name.clone(), c.name.clone(), m));
                }
                if let Some(e) = r.error {
                    return Err(serr(format!("simulation failed {e}")));
                }
                if r.ledger.energy_residual_relative > 1e-6 {
                    return Err(serr(format!(
                        "energy residual {:.3e} exceeds 1e-6 (PHYSICS.md 1.6)",
                        r.ledger.energy_residual_relative
                    )));
                }
            }
            _ => unreachable!("validated in PipelineConfig::read"),
        }
    }
    if margins.len() > 1 {
        let _ = writeln!(
            md,
            "## Fluid temperature margins of the simulated cases\n\nThe coldest and the hottest fluid lump of each run against its fluid's service range (each case's own report lists every lump).\n\n| step | circuit | coldest lump | min (K) | margin to min (K) | hottest lump | max (K) | margin to max (K) |\n|---|---|---|---|---|---|---|---|"
        );
        for (step, name, m) in &margins {
            if let (Some((cold, tmin)), Some((hot, tmax))) = (m.coldest(), m.hottest()) {
                let _ = writeln!(
                    md,
                    "| {step} | {name} | {cold} | {tmin:.2} | {:.2} | {hot} | {tmax:.2} | {:.2} |",
                    tmin - m.range_k.0,
                    m.range_k.1 - tmax
                );
            }
        }
        let _ = writeln!(md);
    }
    if !checks.is_empty() {
        let _ = writeln!(md, "## Checks\n\n| step | group | expected [W] | computed [W] | error | tolerance | source | result |\n|---|---|---|---|---|---|---|---|");
        for c in &checks {
            let _ = writeln!(
                md,
                "| {} | {} | {:.6} | {:.6} | {:.3e} | {:.1e} | {} | {} |",
                c.step,
                c.group,
                c.expected_w,
                c.computed_w,
                c.error_relative,
                c.tolerance_relative,
                c.source,
                if c.passed { "pass" } else { "**FAIL**" }
            );
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let _ = writeln!(md, "\nTotal wall time {wall:.2} s.");
    let report_path = out.join("report.md");
    crate::io::write_string_atomic(&report_path, &md).map_err(|e| PipelineError::File {
        file: report_path.clone(),
        message: e.to_string(),
    })?;
    files.push(report_path.clone());
    let report = PipelineReport {
        out: out.clone(),
        report_path,
        steps: steps_json,
        checks,
        files,
        wall_time_s: wall,
    };
    let rj = out.join("results.json");
    let text = serde_json::to_string_pretty(&report).unwrap_or_default();
    crate::io::write_string_atomic(&rj, &text).map_err(|e| PipelineError::File {
        file: rj.clone(),
        message: e.to_string(),
    })?;
    log(&format!(
        "wrote {} and {} ({:.2} s)",
        report.report_path.display(),
        rj.display(),
        wall
    ));
    Ok(report)
}

/// Per-group results of a refinement study.
#[derive(Debug, Clone, Serialize)]
pub struct ConvergenceRow {
    /// group
    pub name: String,
    /// heat flow per level (W)
    pub heat_flow_w: Vec<f64>,
    /// Richardson extrapolation from the last two levels with the observed order (three or
    /// more levels; falls back to order 2 when the observed order is outside 0.5..3 or unknown)
    pub richardson_w: Option<f64>,
    /// Richardson extrapolation assuming order 2 (P1 FEM on smooth problems)
    pub richardson_order2_w: Option<f64>,
    /// Observed order from the last three levels
    pub observed_order: Option<f64>,
    /// |richardson_w − richardson_order2_w| / |richardson_w|: the spread of the estimate
    pub richardson_spread_relative: Option<f64>,
    /// |Q_last − Q_previous| / |Q_last|
    pub change_relative: f64,
}

/// A refinement study.
#[derive(Debug, Clone, Serialize)]
pub struct ConvergenceStudy {
    /// tets per level
    pub tets: Vec<usize>,
    /// rows for groups with a non-adiabatic condition
    pub groups: Vec<ConvergenceRow>,
    /// observed order from three levels (largest |Q| group), if three levels ran
    pub observed_order: Option<f64>,
}

/// Run a steady spec on the mesh and its uniform refinements.
pub fn convergence_study(
    base: &Mesh,
    spec: &SolveSpec,
    lib: &Library,
    levels: usize,
    log: &mut dyn FnMut(&str),
) -> Result<ConvergenceStudy, String> {
    let mut meshes = vec![base.clone()];
    for _ in 0..levels {
        let r = mesh::refine_uniform(meshes.last().ok_or("no mesh")?);
        meshes.push(r);
    }
    let mut q_levels = Vec::new();
    let mut active = Vec::new();
    for (l, m) in meshes.iter().enumerate() {
        let bound = spec.bind(m, lib).map_err(|e| e.to_string())?;
        if bound.transient.is_some() {
            return Err("a convergence step needs a steady spec (no [time] table)".into());
        }
        let opts = SteadyOptions {
            linear: bound.linear.clone(),
            ..Default::default()
        };
        let r = solve_steady(&bound.problem, &opts).map_err(|e| e.to_string())?;
        log(&format!(
            "  level {l}: {} tets, residual {:.2e}, {} ({} CG its)",
            m.tets.len(),
            r.energy_residual_relative,
            r.stats.method,
            r.stats.cg_iterations
        ));
        active = bound.problem.cases[0]
            .conditions
            .iter()
            .map(|c| c.kind() != 0)
            .collect::<Vec<bool>>();
        q_levels.push(r.heat_flow_w[0].clone());
    }
    let mut groups = Vec::new();
    for (g, grp) in base.surface_groups.iter().enumerate() {
        if !active[g] {
            continue;
        }
        let q: Vec<f64> = q_levels.iter().map(|l| l[g]).collect();
        let n = q.len();
        let order2 = if n >= 2 {
            Some(q[n - 1] + (q[n - 1] - q[n - 2]) / 3.0)
        } else {
            None
        };
        let observed = if n >= 3 {
            let r = (q[n - 3] - q[n - 2]) / (q[n - 2] - q[n - 1]);
            (r > 0.0 && r.is_finite()).then(|| r.log2())
        } else {
            None
        };
        let richardson = match (observed, n >= 2) {
            (Some(p), true) if (0.5..=3.0).contains(&p) => {
                Some(q[n - 1] + (q[n - 1] - q[n - 2]) / (2f64.powf(p) - 1.0))
            }
            _ => order2,
        };
        let spread = match (richardson, order2) {
            (Some(a), Some(b)) => Some((a - b).abs() / a.abs().max(1e-300)),
            _ => None,
        };
        let change = if n >= 2 {
            (q[n - 1] - q[n - 2]).abs() / q[n - 1].abs().max(1e-300)
        } else {
            0.0
        };
        groups.push(ConvergenceRow {
            name: grp.name.clone(),
            heat_flow_w: q,
            richardson_w: richardson,
            richardson_order2_w: order2,
            observed_order: observed,
            richardson_spread_relative: spread,
            change_relative: change,
        });
    }
    let observed_order = if q_levels.len() >= 3 {
        groups
            .iter()
            .max_by(|a, b| a.heat_flow_w[0].abs().total_cmp(&b.heat_flow_w[0].abs()))
            .and_then(|row| {
                let n = row.heat_flow_w.len();
                let (a, b, c) = (
                    row.heat_flow_w[n - 3],
                    row.heat_flow_w[n - 2],
                    row.heat_flow_w[n - 1],
                );
                let r = (a - b) / (b - c);
                (r > 0.0).then(|| r.log2())
            })
    } else {
        None
    };
    Ok(ConvergenceStudy {
        tets: meshes.iter().map(|m| m.tets.len()).collect(),
        groups,
        observed_order,
    })
}
