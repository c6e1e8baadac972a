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
    /// Fit lumped parameters to CSV transients from tests, CFD or FEM: a pump's case-drain law,
    /// a lump's effective thermal mass and tie, a cooler's conductance regression.
    Fit(Box<FitArgs>),
    /// Run a lumped thermal-hydraulic circuit (TOML): CSV of every state, ledger, plots, summary.
    Simulate(SimulateArgs),
    /// Run a parameter study of a circuit (grid, one-at-a-time or Monte Carlo) in parallel:
    /// one table of the chosen outputs and, one-at-a-time, tornado plots.
    Sweep(SweepArgs),
    /// Generate the input CSV of a digging cycle (engine speed, swash, positions, port
    /// pressures) from a cycle spec (PHYSICS.md 5.2; see examples/excavator/cycle.toml).
    Cycle(CycleArgs),
}

#[derive(Args)]
struct CycleArgs {
    /// Cycle spec (TOML; see the `lumpkit::network::cycle` docs).
    spec: PathBuf,
    /// Output CSV (default: the spec's name with .csv).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SweepArgs {
    /// Study file (TOML; see the `lumpkit::network::sweep` docs).
    study: PathBuf,
    /// Output folder (sweep.csv, sweep.json, tornado_*.png/svg).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Threads (default: the study's `threads`, else all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SimulateArgs {
    /// Circuit file (TOML; see the `lumpkit::network::circuit` docs and examples/network/).
    circuit: PathBuf,
    /// Output folder (results.csv, ledger.json, summary.json, summary.md, plots/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Stop at this time (s) instead of the circuit's `until_s`.
    #[arg(long)]
    until_s: Option<f64>,
    /// Folder for the plots (default OUT/plots).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print the JSON summary on stdout.
    #[arg(long)]
    json: bool,
    /// Output interval (s) instead of the circuit's `output_interval_s`.
    #[arg(long)]
    output_interval_s: Option<f64>,
    /// Write only the time and these output columns to results.csv (comma-separated), e.g. a
    /// measured-style pressure trace for another run: `--columns lp.pressure_pa`.
    #[arg(long, value_delimiter = ',')]
    columns: Option<Vec<String>>,
    /// Threads for a circuit of independent subnetworks (loops that share only boundary
    /// nodes, plenums and time-only inputs), each integrated on its own; default: the cores.
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Args)]
struct FitArgs {
    #[command(subcommand)]
    kind: FitKind,
}

#[derive(Subcommand)]
enum FitKind {
    /// Case-drain flow vs absolute temperature (and discharge flow): Q_cd = Q_ref (T/T_ref)^n g(Q_d);
    /// with case/inlet temperatures, power and a fluid, also the loss heat's case-drain share.
    CaseDrain(CaseDrainArgs),
    /// Effective thermal mass C and tie UA of a single lump from a step or ramp transient.
    ThermalMass(ThermalMassArgs),
    /// Cooler conductance k = a dp_fan/15 bar + b Q/5.54e-4 m3/s (NNLS, no intercept).
    Cooler(CoolerArgs),
}

#[derive(Args)]
struct FitCommon {
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Write the lump-file fragment (TOML, schema lumpkit-lump-1) the simulator reads.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for plots (data and fit, residuals; PNG and SVG).
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Args)]
struct CaseDrainArgs {
    /// CSV file with a header row, units in brackets (`T_in [degF]`, `Q_cd [gpm]`).
    data: PathBuf,
    /// Temperature column (an absolute temperature once converted: K, degR, degC, degF).
    #[arg(long)]
    temperature: String,
    /// Case-drain flow column.
    #[arg(long)]
    flow: String,
    /// Main discharge flow column (g = 1 + k_Q Q_d/Q_d,max; without it g = 1).
    #[arg(long)]
    discharge_flow: Option<String>,
    /// Time column (checked increasing; the plots' x axis).
    #[arg(long)]
    time: Option<String>,
    /// T_ref (e.g. 60degF); default the geometric mean of the data.
    #[arg(long, allow_hyphen_values = true)]
    reference_temperature: Option<String>,
    /// Q_d,max (e.g. 25gpm); default the largest discharge flow in the data.
    #[arg(long, allow_hyphen_values = true)]
    max_discharge_flow: Option<String>,
    /// Case (drain) temperature column, for the loss-heat share.
    #[arg(long)]
    case_temperature: Option<String>,
    /// Pump inlet temperature column, for the loss-heat share.
    #[arg(long)]
    inlet_temperature: Option<String>,
    /// Shaft power column (W, hp, BTU/hr), for the loss-heat share.
    #[arg(long)]
    shaft_power: Option<String>,
    /// Discharge pressure column (psig, bar, ...), for the loss-heat share.
    #[arg(long)]
    discharge_pressure: Option<String>,
    /// Inlet pressure (absolute, e.g. 0psig or 1bar); default one standard atmosphere.
    #[arg(long, allow_hyphen_values = true)]
    inlet_pressure: Option<String>,
    /// Overall pump efficiency (0..1) when shaft power or discharge pressure is missing.
    #[arg(long, allow_hyphen_values = true)]
    efficiency: Option<f64>,
    /// Fluid for rho c_p (hlp32, mil-prf-83282, mil-prf-5606).
    #[arg(long)]
    fluid: Option<String>,
    /// Fluid density (e.g. 845kg/m3), replacing the fluid's.
    #[arg(long, allow_hyphen_values = true)]
    density: Option<String>,
    /// Fluid specific heat (e.g. 2050J/kg/K or 0.49BTU/lb/degF), replacing the fluid's.
    #[arg(long, allow_hyphen_values = true)]
    cp: Option<String>,
    #[command(flatten)]
    common: FitCommon,
}

#[derive(Args)]
struct ThermalMassArgs {
    /// CSV file with a header row, units in brackets.
    data: PathBuf,
    /// Time column.
    #[arg(long)]
    time: String,
    /// Heat column into the body: a rate (W, BTU/hr) or a cumulative energy (J, kJ, BTU).
    #[arg(long)]
    heat: Option<String>,
    /// Metal temperature column (fixes only tau = C/UA).
    #[arg(long)]
    metal_temperature: Option<String>,
    /// Fluid temperature column (piecewise linear between rows).
    #[arg(long)]
    fluid_temperature: Option<String>,
    /// Without a fluid column: the fluid's start temperature (e.g. 60degF).
    #[arg(long, allow_hyphen_values = true)]
    ramp_from: Option<String>,
    /// Without a fluid column: the fluid's end temperature (e.g. 250degF).
    #[arg(long, allow_hyphen_values = true)]
    ramp_to: Option<String>,
    /// Ramp duration (e.g. 480s or 8min); 0 is a step.
    #[arg(long, default_value = "0", allow_hyphen_values = true)]
    ramp_duration: String,
    /// Ramp start, in the data's time.
    #[arg(long, default_value = "0", allow_hyphen_values = true)]
    ramp_start: String,
    /// Body mass (e.g. 94.5lb), for the effective mass fraction.
    #[arg(long, allow_hyphen_values = true)]
    mass: Option<String>,
    /// Body specific heat (e.g. 460J/kg/K or 0.11BTU/lb/degF), for the fraction.
    #[arg(long, allow_hyphen_values = true)]
    cp: Option<String>,
    /// Window from the first row (e.g. 480 or 8min); later rows are ignored. Default: all.
    #[arg(long, allow_hyphen_values = true)]
    window_s: Option<String>,
    /// c_p-off heat column of the same file, subtracted from the heat first.
    #[arg(long)]
    cp_off_heat: Option<String>,
    /// c_p-off heat from another CSV (interpolated in time), subtracted first.
    #[arg(long)]
    cp_off_file: Option<PathBuf>,
    /// Heat column in --cp-off-file (default: the --heat name).
    #[arg(long)]
    cp_off_column: Option<String>,
    /// Time column in --cp-off-file (default: the --time name).
    #[arg(long)]
    cp_off_time: Option<String>,
    /// Operating-state name in the lump fragment.
    #[arg(long, default_value = "static")]
    state: String,
    /// Flowing terminals of that state (comma-separated), for the lump fragment.
    #[arg(long, value_delimiter = ',')]
    flowing: Vec<String>,
    #[command(flatten)]
    common: FitCommon,
}

#[derive(Args)]
struct CoolerArgs {
    /// CSV file with a header row, units in brackets.
    data: PathBuf,
    /// Fan pressure-drop column (ignored with --fan-pressure-high/--fan-pressure-low).
    #[arg(long, default_value = "dp_fan")]
    fan_dp: String,
    /// Fan upstream pressure column (p_cp); the drop is p_cp - p_lp.
    #[arg(long, requires = "fan_pressure_low")]
    fan_pressure_high: Option<String>,
    /// Fan downstream pressure column (p_lp).
    #[arg(long, requires = "fan_pressure_high")]
    fan_pressure_low: Option<String>,
    /// Cooler flow column.
    #[arg(long, default_value = "Q_cooler")]
    flow: String,
    /// Cooler inlet temperature column.
    #[arg(long, default_value = "T_hot")]
    hot: String,
    /// Cooler outlet temperature column.
    #[arg(long, default_value = "T_cool")]
    cool: String,
    /// Ambient temperature column.
    #[arg(long, default_value = "T_amb")]
    ambient: String,
    /// Oil (hlp32 is the excavator paper's, PHYSICS.md 3).
    #[arg(long, default_value = "hlp32")]
    fluid: String,
    /// Oil density replacing the fluid's (e.g. 858kg/m3).
    #[arg(long, allow_hyphen_values = true)]
    density: Option<String>,
    /// Oil specific heat replacing the fluid's (e.g. 1975J/kg/K).
    #[arg(long, allow_hyphen_values = true)]
    cp: Option<String>,
    /// Fan pressure-drop normalisation ([E Eq 26]: 15 bar).
    #[arg(long, default_value = "15bar", allow_hyphen_values = true)]
    pressure_reference: String,
    /// Cooler flow normalisation ([E Eq 26], PHYSICS.md 4.4: 5.54e-4 m3/s).
    #[arg(long, default_value = "5.54e-4m3/s", allow_hyphen_values = true)]
    flow_reference: String,
    /// Cooler area for the mean k_con (e.g. 3.46m2, [E §4.7]).
    #[arg(long, allow_hyphen_values = true)]
    area: Option<String>,
    #[command(flatten)]
    common: FitCommon,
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
        Command::Fit(a) => run_fit(*a),
        Command::Simulate(a) => run_simulate(a),
        Command::Sweep(a) => run_sweep(a),
        Command::Cycle(a) => run_cycle(a),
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
    let mut fit =
        |args: &[String], lump: &Path, plots: &Path| -> std::result::Result<(Vec<PathBuf>, String), String> {
            let mut full: Vec<String> = vec!["lumpkit".into(), "fit".into()];
            full.extend(args.iter().cloned());
            full.extend([
                "--out".into(),
                lump.display().to_string(),
                "--plot".into(),
                plots.display().to_string(),
            ]);
            let command = full.join(" ");
            let cli = Cli::try_parse_from(&full).map_err(|e| format!("{command}: {e}"))?;
            let Command::Fit(f) = cli.command else {
                return Err(format!("{command}: not a fit command"));
            };
            if let Ok(mut c) = FIT_COMMAND.lock() {
                *c = Some(command.clone());
            }
            let r = run_fit(*f).map_err(|e| format!("{command}: {e:#}"));
            if let Ok(mut c) = FIT_COMMAND.lock() {
                *c = None;
            }
            r?;
            let mut files = vec![lump.to_path_buf()];
            if let Ok(rd) = std::fs::read_dir(plots) {
                files.extend(rd.filter_map(|e| e.ok().map(|e| e.path())));
            }
            let summary = FIT_SUMMARY
                .lock()
                .ok()
                .and_then(|mut c| c.take())
                .unwrap_or_default();
            Ok((files, format!("{command}\n{summary}")))
        };
    let report = lumpkit::pipeline::run(
        &cfg,
        a.out.as_deref(),
        &mut Bar(None),
        &mut |line: &str| eprintln!("{line}"),
        Some(&mut fit),
    )?;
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

fn quantity(flag: &str, text: &Option<String>, dim: units::Dimension) -> Result<Option<f64>> {
    text.as_ref()
        .map(|t| units::parse_quantity(t, dim).with_context(|| format!("{flag} {t}")))
        .transpose()
}

fn fluid_of(
    name: Option<&str>,
    density: &Option<String>,
    cp: &Option<String>,
) -> Result<Option<lumpkit::fit::fluids::Fluid>> {
    use lumpkit::fit::fluids::Fluid;
    let rho = quantity("--density", density, units::Dimension::DENSITY)?;
    let c = quantity("--cp", cp, units::Dimension::SPECIFIC_HEAT)?;
    Ok(match (name, rho, c) {
        (Some(n), r, c) => Some(Fluid::builtin(n)?.with_overrides(r, c)),
        (None, Some(r), Some(c)) => Some(Fluid::constant(r, c)),
        (None, None, None) => None,
        (None, _, _) => bail!(
            "give --fluid NAME ({}), or both --density and --cp",
            Fluid::names().join(", ")
        ),
    })
}

fn stem_of(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "fit".into())
}

/// The shared tail of every fit: summary, plots, fragment, JSON and the exit status.
fn finish_fit(
    common: &FitCommon,
    summary: String,
    json: serde_json::Value,
    converged: bool,
    reason: &str,
    plots: impl FnOnce(&Path) -> std::result::Result<Vec<PathBuf>, lumpkit::plot::PlotError>,
    fragment: impl FnOnce() -> Result<lumpkit::lumpfile::LumpFragment>,
) -> Result<()> {
    eprint!("{summary}");
    if let Ok(mut c) = FIT_SUMMARY.lock() {
        *c = Some(summary.clone());
    }
    if let Some(dir) = &common.plot {
        for f in plots(dir)? {
            eprintln!("wrote {}", f.display());
        }
    }
    if !converged {
        if common.json {
            print_json(&json)?;
        }
        bail!("the fit did not converge ({reason}); no lump fragment written");
    }
    if let Some(out) = &common.out {
        let command = FIT_COMMAND
            .lock()
            .ok()
            .and_then(|c| c.clone())
            .unwrap_or_else(|| {
                std::iter::once("lumpkit".to_string())
                    .chain(std::env::args().skip(1))
                    .collect::<Vec<_>>()
                    .join(" ")
            });
        fragment()?
            .write(out, &command)
            .with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if common.json {
        print_json(&json)?;
    }
    Ok(())
}

/// The command line recorded in a fit fragment when the fit runs inside a pipeline.
static FIT_COMMAND: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);
/// The summary of the last fit (for the pipeline report).
static FIT_SUMMARY: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);

fn with_version(mut v: serde_json::Value) -> serde_json::Value {
    v["lumpkit_version"] = json!(lumpkit::VERSION);
    v
}

fn run_fit(a: FitArgs) -> Result<()> {
    use lumpkit::fit::{case_drain, cooler, report, thermal_mass};
    use units::Dimension as D;
    match a.kind {
        FitKind::CaseDrain(c) => {
            let fluid = fluid_of(c.fluid.as_deref(), &c.density, &c.cp)?;
            let loss = match (&c.case_temperature, &c.inlet_temperature) {
                (Some(ct), Some(it)) => {
                    let Some(fluid) = fluid else {
                        bail!("the loss-heat share needs the fluid: give --fluid NAME, or --density and --cp")
                    };
                    Some(case_drain::LossConfig {
                        case_temperature: ct.clone(),
                        inlet_temperature: it.clone(),
                        shaft_power: c.shaft_power.clone(),
                        discharge_pressure: c.discharge_pressure.clone(),
                        inlet_pressure_pa: quantity("--inlet-pressure", &c.inlet_pressure, D::PRESSURE)?,
                        efficiency: c.efficiency,
                        fluid,
                    })
                }
                (None, None) => {
                    if c.shaft_power.is_some() || c.discharge_pressure.is_some() {
                        bail!("the loss-heat share needs --case-temperature and --inlet-temperature");
                    }
                    None
                }
                _ => bail!("the loss-heat share needs both --case-temperature and --inlet-temperature"),
            };
            let cfg = case_drain::CaseDrainConfig {
                data: c.data.clone(),
                temperature: c.temperature.clone(),
                flow: c.flow.clone(),
                discharge_flow: c.discharge_flow.clone(),
                time: c.time.clone(),
                reference_temperature_k: quantity(
                    "--reference-temperature",
                    &c.reference_temperature,
                    D::TEMPERATURE,
                )?,
                max_discharge_flow_m3_per_s: quantity(
                    "--max-discharge-flow",
                    &c.max_discharge_flow,
                    D::VOLUME_FLOW,
                )?,
                loss,
            };
            let fit = case_drain::fit_file(&cfg)?;
            let stem = stem_of(&c.data);
            finish_fit(
                &c.common,
                report::case_drain_summary(&fit),
                with_version(serde_json::to_value(&fit)?),
                fit.convergence.converged,
                &fit.convergence.reason,
                |dir| report::case_drain_plots(&fit, dir, &stem),
                || Ok(report::case_drain_fragment(&fit)),
            )
        }
        FitKind::ThermalMass(t) => {
            let observation = match (&t.heat, &t.metal_temperature) {
                (Some(h), None) => thermal_mass::Observation::Heat(h.clone()),
                (None, Some(m)) => thermal_mass::Observation::MetalTemperature(m.clone()),
                _ => {
                    bail!("give one observation: --heat COL (rate or cumulative) or --metal-temperature COL")
                }
            };
            let fluid = match (&t.fluid_temperature, &t.ramp_from, &t.ramp_to) {
                (Some(c), None, None) => thermal_mass::FluidInput::Column(c.clone()),
                (None, Some(_), Some(_)) => thermal_mass::FluidInput::Ramp {
                    from_k: quantity("--ramp-from", &t.ramp_from, D::TEMPERATURE)?.unwrap_or_default(),
                    to_k: quantity("--ramp-to", &t.ramp_to, D::TEMPERATURE)?.unwrap_or_default(),
                    duration_s: quantity("--ramp-duration", &Some(t.ramp_duration.clone()), D::TIME)?.unwrap_or_default(),
                    start_s: quantity("--ramp-start", &Some(t.ramp_start.clone()), D::TIME)?.unwrap_or_default(),
                },
                _ => bail!("give the fluid temperature: --fluid-temperature COL, or --ramp-from and --ramp-to (with --ramp-duration)"),
            };
            let cp_off = match (&t.cp_off_heat, &t.cp_off_file) {
                (Some(c), None) => Some(thermal_mass::CpOff::Column(c.clone())),
                (None, Some(f)) => Some(thermal_mass::CpOff::File {
                    path: f.clone(),
                    time: t.cp_off_time.clone().unwrap_or_else(|| t.time.clone()),
                    column: t
                        .cp_off_column
                        .clone()
                        .or_else(|| t.heat.clone())
                        .unwrap_or_default(),
                }),
                (None, None) => None,
                _ => bail!("give either --cp-off-heat or --cp-off-file, not both"),
            };
            let cfg = thermal_mass::ThermalMassConfig {
                data: t.data.clone(),
                time: t.time.clone(),
                observation,
                fluid,
                mass_kg: quantity("--mass", &t.mass, D::MASS)?,
                specific_heat_j_per_kg_k: quantity("--cp", &t.cp, D::SPECIFIC_HEAT)?,
                window_s: quantity("--window-s", &t.window_s, D::TIME)?,
                cp_off,
                state: t.state.clone(),
                flowing: t.flowing.clone(),
            };
            let fit = thermal_mass::fit_file(&cfg)?;
            let stem = stem_of(&t.data);
            finish_fit(
                &t.common,
                report::thermal_mass_summary(&fit),
                with_version(serde_json::to_value(&fit)?),
                fit.convergence.converged,
                &fit.convergence.reason,
                |dir| report::thermal_mass_plots(&fit, dir, &stem),
                || Ok(report::thermal_mass_fragment(&fit)?),
            )
        }
        FitKind::Cooler(c) => {
            let Some(fluid) = fluid_of(Some(&c.fluid), &c.density, &c.cp)? else {
                bail!("no fluid")
            };
            let fan = match (&c.fan_pressure_high, &c.fan_pressure_low) {
                (Some(h), Some(l)) => cooler::FanPressure::Pair {
                    high: h.clone(),
                    low: l.clone(),
                },
                _ => cooler::FanPressure::Drop(c.fan_dp.clone()),
            };
            let cfg = cooler::CoolerConfig {
                data: c.data.clone(),
                fan,
                flow: c.flow.clone(),
                hot: c.hot.clone(),
                cool: c.cool.clone(),
                ambient: c.ambient.clone(),
                fluid,
                pressure_reference_pa: units::parse_quantity(&c.pressure_reference, D::PRESSURE)
                    .with_context(|| format!("--pressure-reference {}", c.pressure_reference))?,
                flow_reference_m3_per_s: units::parse_quantity(&c.flow_reference, D::VOLUME_FLOW)
                    .with_context(|| format!("--flow-reference {}", c.flow_reference))?,
                area_m2: quantity("--area", &c.area, D::AREA)?,
            };
            let fit = cooler::fit_file(&cfg)?;
            let stem = stem_of(&c.data);
            finish_fit(
                &c.common,
                report::cooler_summary(&fit),
                with_version(serde_json::to_value(&fit)?),
                fit.convergence.converged,
                &fit.convergence.reason,
                |dir| report::cooler_plots(&fit, dir, &stem),
                || Ok(report::cooler_fragment(&fit)),
            )
        }
    }
}

fn run_simulate(a: SimulateArgs) -> Result<()> {
    use lumpkit::network::{circuit, output, run};
    let mut c = circuit::load(&a.circuit)?;
    if let Some(t) = a.until_s {
        if t.is_nan() || t <= c.run.start_s {
            anyhow::bail!("--until-s {t}: must be after the start time {} s", c.run.start_s);
        }
        c.run.until_s = t;
    }
    if let Some(dt) = a.output_interval_s {
        if !(dt > 0.0 && dt.is_finite()) {
            anyhow::bail!("--output-interval-s {dt}: must be a positive number of seconds");
        }
        c.run.output_interval_s = dt;
    }
    if let Some(names) = &a.columns {
        let known = run::columns(&c.system);
        if let Some(bad) = names.iter().find(|n| !known.contains(n)) {
            anyhow::bail!(
                "--columns: no output column '{bad}' in {} (the columns are the header of results.csv)",
                a.circuit.display()
            );
        }
    }
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a
            .circuit
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or("circuit".into());
        PathBuf::from(format!("{stem}.results"))
    });
    let plot_dir = a.plot.clone().unwrap_or_else(|| out.join("plots"));
    let span = c.run.until_s - c.run.start_s;
    let mut bar = Bar(None);
    if !a.json {
        bar.begin("simulate", 1000);
    }
    let start = c.run.start_s;
    let mut done = 0u64;
    let threads = a
        .threads
        .unwrap_or_else(lumpkit::network::partition::available_threads);
    let r = lumpkit::network::partition::run_circuit(&mut c, threads, |t| {
        let now = ((t - start) / span * 1000.0) as u64;
        if now > done {
            bar.advance(now - done);
            done = now;
        }
    });
    bar.end();
    let files =
        output::write_all(&out, &plot_dir, &c, &r, a.columns.as_deref()).map_err(|e| anyhow::anyhow!(e))?;
    if a.json {
        print_json(&output::summary_json(&c.name, &r))?;
    } else {
        eprintln!(
            "{}: {:.6} s simulated in {:.3} s ({} steps{}, real-time factor {:.3e}); energy residual {:.3e}",
            c.name,
            r.simulated_time_s,
            r.wall_time_s,
            r.stats.steps,
            if r.subnetworks > 1 {
                format!(" over {} independent subnetworks", r.subnetworks)
            } else {
                String::new()
            },
            r.simulated_time_s / r.wall_time_s.max(1e-12),
            r.ledger.energy_residual_relative
        );
        for f in &files {
            eprintln!("wrote {}", f.display());
        }
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(e) = r.error {
        anyhow::bail!(
            "{}: simulation failed {e} (results up to that time are in {})",
            a.circuit.display(),
            out.display()
        );
    }
    Ok(())
}

fn run_cycle(a: CycleArgs) -> Result<()> {
    let t = Instant::now();
    let spec = lumpkit::network::cycle::CycleSpec::read(&a.spec)?;
    let out = a.out.unwrap_or_else(|| a.spec.with_extension("csv"));
    let (rows, cycles) = spec.write_csv(&out)?;
    eprintln!(
        "wrote {} ({rows} rows, {cycles} cycles, {:.1} s)",
        out.display(),
        t.elapsed().as_secs_f64()
    );
    if a.json {
        print_json(&json!({
            "file": out.display().to_string(),
            "rows": rows,
            "cycles": cycles,
            "duration_s": spec.duration_s,
            "sample_rate_hz": spec.sample_rate_hz,
            "wall_time_s": t.elapsed().as_secs_f64(),
        }))?;
    }
    Ok(())
}

fn run_sweep(a: SweepArgs) -> Result<()> {
    use lumpkit::network::sweep;
    let mut study = sweep::load(&a.study)?;
    if let Some(t) = a.threads {
        study.threads = t.max(1);
    }
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a
            .study
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or("study".into());
        PathBuf::from(format!("{stem}.results"))
    });
    let n = sweep::design(&study).len();
    let mut bar = Bar(None);
    if !a.json {
        bar.begin("sweep", n as u64);
    }
    let started = Instant::now();
    let runs = sweep::run_study(&study, |_, _| bar.advance(1))?;
    bar.end();
    let files = sweep::write(&out, &study, &runs).map_err(|e| anyhow::anyhow!(e))?;
    let failed = runs.iter().filter(|r| r.error.is_some()).count();
    if a.json {
        let text = std::fs::read_to_string(out.join("sweep.json"))?;
        println!("{text}");
    } else {
        eprintln!(
            "{} runs ({} failed) on {} threads in {:.2} s",
            runs.len(),
            failed,
            study.threads,
            started.elapsed().as_secs_f64()
        );
        for f in &files {
            eprintln!("wrote {}", f.display());
        }
    }
    if failed > 0 {
        for r in runs.iter().filter_map(|r| r.error.as_ref()).take(3) {
            eprintln!("failed run: {r}");
        }
        anyhow::bail!(
            "{}: {failed} of {} runs failed (see {})",
            a.study.display(),
            runs.len(),
            out.join("sweep.csv").display()
        );
    }
    Ok(())
}
