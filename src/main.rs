//! The `lumpkit` command line: parses and validates arguments, hands typed configuration to
//! the library, prints human output on stderr and (with `--json`) one JSON object on stdout.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use lumpkit::fem::{self, LinearSolverChoice, Progress};
use lumpkit::materials::Library;
use lumpkit::mesh::{self, Mesh};
use lumpkit::spec::SolveSpec;
use lumpkit::units;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "lumpkit",
    version,
    about = "Lumped thermal-hydraulic parameters from FEM, CFD and test data, and the circuits that use them"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the main job: the steps listed in a pipeline file (default examples/pipeline.toml).
    Pipeline(PipelineArgs),
    /// Summarise a Gmsh mesh (counts, groups, quality), or refine it (`mesh refine IN OUT`).
    Mesh(MeshArgs),
    /// Solve one steady or transient heat-conduction case on a mesh from a TOML spec.
    Solve(SolveArgs),
    /// Reduce a meshed component to a lumped network (conductances, capacitances, internal
    /// nodes, effective masses) from its own FEM solves.
    Reduce(ReduceArgs),
    /// List the built-in materials library (plus `--materials FILE`).
    Materials(MaterialsArgs),
}

#[derive(Args)]
struct ReduceArgs {
    /// Mesh file with the terminals (passages, posts, exterior) as named surface groups.
    mesh: PathBuf,
    /// Reduction spec (TOML); default: MESH with the extension .toml when it exists.
    #[arg(long)]
    spec: Option<PathBuf>,
    /// Write the lump file (TOML) the simulator reads.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for plots (FEM vs lumped heat absorbed, PNG and SVG) and the Markdown report.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Without a spec: material (library name, or inline SI values k=167,rho=2700,cp=896).
    #[arg(long)]
    material: Option<String>,
    /// Without a spec: film coefficient on every terminal (required; e.g. 2000W/m2/K).
    #[arg(long, allow_hyphen_values = true)]
    h: Option<String>,
    /// Without a spec: step amplitude (K).
    #[arg(long, default_value = "1", allow_hyphen_values = true)]
    step_amplitude_k: String,
    /// Without a spec: record duration (s); default 8 x the slowest time constant.
    #[arg(long)]
    duration_s: Option<String>,
    /// Unit of the mesh coordinates (m, mm, cm, in); overrides the spec's.
    #[arg(long)]
    length_unit: Option<String>,
    /// Extra or overriding materials (TOML).
    #[arg(long)]
    materials: Option<PathBuf>,
}

#[derive(Args)]
struct PipelineArgs {
    /// Pipeline file.
    #[arg(default_value = "examples/pipeline.toml")]
    file: PathBuf,
    /// Output folder (overrides the file's `out`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
struct MeshArgs {
    #[command(subcommand)]
    action: Option<MeshAction>,
    /// Mesh file (.msh, Gmsh 2.2 or 4.1, ASCII or binary).
    file: Option<PathBuf>,
    /// Unit of the mesh coordinates: m, mm, cm or in.
    #[arg(long, default_value = "m")]
    length_unit: String,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Also write the JSON summary to this file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for plots (distribution of the smallest dihedral angle per tet, PNG and SVG).
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Subcommand)]
enum MeshAction {
    /// Uniform 1-to-8 refinement keeping all groups; writes MSH 4.1 ASCII in the input unit.
    Refine {
        /// Input mesh.
        input: PathBuf,
        /// Output mesh.
        output: PathBuf,
        /// How many times to refine.
        #[arg(long, default_value_t = 1)]
        levels: usize,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct SolveArgs {
    /// Mesh file.
    mesh: PathBuf,
    /// Case specification (TOML).
    #[arg(long)]
    spec: PathBuf,
    /// Unit of the mesh coordinates (m, mm, cm, in); overrides the spec's length_unit.
    #[arg(long)]
    length_unit: Option<String>,
    /// Extra or overriding materials (TOML, same schema as the built-in library).
    #[arg(long)]
    materials: Option<PathBuf>,
    /// Linear solver: auto (by memory estimate), direct (Cholesky) or cg (AMG-CG).
    #[arg(long, value_enum)]
    solver: Option<SolverArg>,
    /// Write the temperature field (and heat flux) as VTU for ParaView.
    #[arg(long)]
    vtu: Option<PathBuf>,
    /// Transient: time series CSV; steady: the JSON result.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for plots (transient: heat flow per surface group, PNG and SVG).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct MaterialsArgs {
    /// Extra or overriding materials.
    #[arg(long)]
    materials: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SolverArg {
    Auto,
    Direct,
    Cg,
}

impl From<SolverArg> for LinearSolverChoice {
    fn from(s: SolverArg) -> Self {
        match s {
            SolverArg::Auto => LinearSolverChoice::Auto,
            SolverArg::Direct => LinearSolverChoice::Direct,
            SolverArg::Cg => LinearSolverChoice::Cg,
        }
    }
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
struct Bar(Option<indicatif::ProgressBar>);
impl Progress for Bar {
    fn begin(&mut self, label: &str, total: u64) {
        let b = indicatif::ProgressBar::new(total);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {elapsed}<{eta}")
        {
            b.set_style(style.progress_chars("=> "));
        }
        b.set_message(label.to_string());
        self.0 = Some(b);
    }
    fn advance(&mut self, n: u64) {
        if let Some(b) = &self.0 {
            b.inc(n);
        }
    }
    fn end(&mut self) {
        if let Some(b) = self.0.take() {
            b.finish_and_clear();
        }
    }
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Pipeline(a) => run_pipeline(a),
        Command::Mesh(a) => run_mesh(a),
        Command::Solve(a) => run_solve(a),
        Command::Materials(a) => run_materials(a),
        Command::Reduce(a) => run_reduce(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn print_json(v: &serde_json::Value) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
}

fn load_mesh(path: &Path, unit: &str) -> Result<Mesh> {
    let scale = units::length_unit_scale(unit).with_context(|| format!("--length-unit {unit}"))?;
    Ok(mesh::read_gmsh(path, scale)?)
}

fn run_mesh(a: MeshArgs) -> Result<()> {
    if let Some(MeshAction::Refine {
        input,
        output,
        levels,
        json,
    }) = a.action
    {
        let t = Instant::now();
        let m = mesh::read_gmsh(&input, 1.0)?;
        let before = m.tets.len();
        let mut r = m;
        for _ in 0..levels {
            r = mesh::refine_uniform(&r);
        }
        r.validate()?;
        mesh::write_msh41(&r, &output, 1.0)?;
        eprintln!(
            "{}: {} -> {} tetrahedra, {} nodes ({} level(s), {:.2} s) -> {}",
            input.display(),
            before,
            r.tets.len(),
            r.nodes.len(),
            levels,
            t.elapsed().as_secs_f64(),
            output.display()
        );
        if json {
            print_json(&json!({"input": input, "output": output, "levels": levels,
                "tetrahedra": r.tets.len(), "nodes": r.nodes.len(), "triangles": r.tris.len()}))?;
        }
        return Ok(());
    }
    let Some(file) = a.file else {
        bail!("give a mesh file: lumpkit mesh FILE, or lumpkit mesh refine IN OUT")
    };
    let m = load_mesh(&file, &a.length_unit)?;
    let s = m.summary();
    eprintln!("{}", lumpkit::mesh::format_summary(&s));
    let v = serde_json::to_value(&s)?;
    if let Some(dir) = &a.plot {
        let stem = file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let mut angles = m.min_dihedral_angles_deg();
        angles.sort_by(f64::total_cmp);
        let n = angles.len().max(1) as f64;
        let chart = lumpkit::plot::LineChart {
            title: format!("{stem}: smallest dihedral angle per tetrahedron"),
            x_label: "smallest dihedral angle [deg]".into(),
            y_label: "fraction of tetrahedra below [-]".into(),
            series: vec![lumpkit::plot::Series {
                label: format!("{} tets", angles.len()),
                points: angles
                    .iter()
                    .enumerate()
                    .map(|(i, &a)| (a, (i + 1) as f64 / n))
                    .collect(),
                markers: false,
                color: None,
            }],
            log_x: false,
        };
        for f in chart.write(&dir.join(format!("{stem}_quality")))? {
            eprintln!("wrote {}", f.display());
        }
    }
    if let Some(out) = &a.out {
        lumpkit::io::write_string_atomic(out, &serde_json::to_string_pretty(&v)?)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if a.json {
        print_json(&v)?;
    }
    Ok(())
}

fn run_materials(a: MaterialsArgs) -> Result<()> {
    let mut lib = Library::builtin()?;
    if let Some(f) = &a.materials {
        lib.add_file(f)?;
    }
    let mut list = Vec::new();
    for name in lib.names() {
        let m = lib.get(&name)?;
        eprintln!(
            "{:<20} rho {:>7.0} kg/m3  k(300 K) {:>7.2} W/(m K)  c(300 K) {:>6.0} J/(kg K)  {}{}",
            name,
            m.density_kg_per_m3,
            m.conductivity_w_per_m_k.at(300.0),
            m.specific_heat_j_per_kg_k.at(300.0),
            if m.is_temperature_dependent() {
                "tables in T; "
            } else {
                ""
            },
            m.description
        );
        list.push(json!({"name": name, "density_kg_per_m3": m.density_kg_per_m3,
            "conductivity_300k_w_per_m_k": m.conductivity_w_per_m_k.at(300.0),
            "specific_heat_300k_j_per_kg_k": m.specific_heat_j_per_kg_k.at(300.0),
            "temperature_dependent": m.is_temperature_dependent(), "emissivity": m.emissivity}));
    }
    if a.json {
        print_json(&json!({ "materials": list }))?;
    }
    Ok(())
}

fn run_solve(a: SolveArgs) -> Result<()> {
    let spec = SolveSpec::read(&a.spec)?;
    let unit = a
        .length_unit
        .clone()
        .or_else(|| spec.length_unit().map(String::from))
        .unwrap_or_else(|| "m".into());
    let t0 = Instant::now();
    let m = load_mesh(&a.mesh, &unit)?;
    let read_s = t0.elapsed().as_secs_f64();
    let mut lib = Library::builtin()?;
    if let Some(f) = &a.materials {
        lib.add_file(f)?;
    }
    let mut bound = spec.bind(&m, &lib)?;
    if let Some(s) = a.solver {
        bound.linear.choice = s.into();
        if let Some(t) = &mut bound.transient {
            t.linear.choice = s.into();
        }
    }
    let out = lumpkit::pipeline::solve_bound(&m, &bound, &mut Bar(None))?;
    let mut v = out.to_json(&m);
    v["timings_s"]["read"] = json!(read_s);
    eprintln!("{}", out.human(&m));
    if let Some(dir) = &a.plot {
        let stem = a
            .mesh
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        match out.heat_flow_chart(&m, &bound, &stem) {
            Some(chart) => {
                for f in chart.write(&dir.join(format!("{stem}_heat_flow")))? {
                    eprintln!("wrote {}", f.display());
                }
            }
            None => eprintln!("--plot: a steady solve has no time series to plot (use --vtu for the field)"),
        }
    }
    if let Some(path) = &a.vtu {
        out.write_vtu(&m, &bound, path)
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &a.out {
        if out.transient.is_some() {
            out.write_csv(&m, path)
                .with_context(|| format!("writing {}", path.display()))?;
        } else {
            lumpkit::io::write_string_atomic(path, &serde_json::to_string_pretty(&v)?)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        eprintln!("wrote {}", path.display());
    }
    if a.json {
        print_json(&v)?;
    }
    let _ = fem::NoProgress;
    Ok(())
}

fn run_pipeline(a: PipelineArgs) -> Result<()> {
    let cfg = lumpkit::pipeline::PipelineConfig::read(&a.file)?;
    let report = lumpkit::pipeline::run(&cfg, a.out.as_deref(), &mut Bar(None), &mut |line: &str| {
        eprintln!("{line}")
    })?;
    if a.json {
        print_json(&serde_json::to_value(&report)?)?;
    }
    if !report.all_checks_passed() {
        bail!(
            "pipeline finished with failed checks: see {}",
            report.report_path.display()
        );
    }
    Ok(())
}

fn run_reduce(a: ReduceArgs) -> Result<()> {
    use lumpkit::reduce::spec::ReduceSpec;
    let mut lib = Library::builtin()?;
    if let Some(f) = &a.materials {
        lib.add_file(f)?;
    }
    let spec_path = a.spec.clone().or_else(|| {
        let p = a.mesh.with_extension("toml");
        p.exists().then_some(p)
    });
    let file_spec = match &spec_path {
        Some(p) => {
            let mut s = ReduceSpec::read(p, lib.clone())?;
            if a.material.is_some() {
                s.cli_material = a.material.clone();
            }
            Some(s)
        }
        None => None,
    };
    let unit = a
        .length_unit
        .clone()
        .or_else(|| file_spec.as_ref().and_then(|s| s.length_unit().map(String::from)))
        .unwrap_or_else(|| "m".into());
    let m = load_mesh(&a.mesh, &unit)?;
    let spec = match file_spec {
        Some(s) => s,
        None => {
            let Some(h) = &a.h else {
                bail!(
                    "{}: no reduction spec (give --spec FILE or put {} beside the mesh), so --h is required: there is no default film coefficient",
                    a.mesh.display(),
                    a.mesh.with_extension("toml").display()
                )
            };
            let h = units::parse_quantity(h, units::Dimension::HEAT_TRANSFER_COEFFICIENT)
                .with_context(|| format!("--h {h}"))?;
            let amp = units::parse_quantity(&a.step_amplitude_k, units::Dimension::TEMPERATURE)
                .with_context(|| format!("--step-amplitude-k {}", a.step_amplitude_k))?;
            let dur = match &a.duration_s {
                Some(d) => Some(
                    units::parse_quantity(d, units::Dimension::TIME)
                        .with_context(|| format!("--duration-s {d}"))?,
                ),
                None => None,
            };
            ReduceSpec::from_flags(&m, h, amp, dur, a.material.clone(), lib.clone())?
        }
    };
    let red = lumpkit::reduce::reduce(&m, &spec, &mut Bar(None))?;
    eprintln!("{}", lumpkit::reduce::report::summary(&red.result));
    let target = spec.bind(&m)?.fit.target_error;
    // A network an order of magnitude off its target is not a result: no lump file, exit 1.
    let judged = red.result.max_error_fitted_floored;
    let usable = judged.is_finite() && judged <= 10.0 * target;
    if !usable {
        if a.json {
            print_json(&serde_json::to_value(&red.result)?)?;
        }
        bail!(
            "{}: the lumped-network fit failed (worst fitted error {:.1} %, target {:.1} %); no lump file written",
            a.mesh.display(),
            100.0 * judged,
            100.0 * target
        );
    }
    if let Some(out) = &a.out {
        red.lump
            .write(out)
            .with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if let Some(dir) = &a.plot {
        let stem = a
            .mesh
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        for f in lumpkit::reduce::report::write_plots(&red.result, dir, &stem)? {
            eprintln!("wrote {}", f.display());
        }
        let md = dir.join(format!("{stem}_reduce_report.md"));
        lumpkit::io::write_string_atomic(&md, &lumpkit::reduce::report::markdown(&red.result, &stem))
            .with_context(|| format!("writing {}", md.display()))?;
        eprintln!("wrote {}", md.display());
    }
    if a.json {
        print_json(&serde_json::to_value(&red.result)?)?;
    }
    if judged > target {
        eprintln!("warning: the fit missed its target (see warnings above)");
    }
    Ok(())
}
