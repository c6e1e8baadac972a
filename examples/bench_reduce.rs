//! `reduce` benchmark (issue 3): a manifold of about 600k tets with 5 terminals (the four passage
//! groups and the exterior; `examples/bench/manifold_5_terminals.toml`): Method B, the pairwise
//! protocol, the `c = 0` and `c`-on step responses, the cluster fields and the network fit.
//! Target: under 60 s on the 2-core machine. Prints the breakdown, the number of numeric
//! factorizations and the peak memory.
//!
//! ```text
//! cargo run --release --example bench_reduce                      # target/bench/manifold_600k.msh
//! cargo run --release --example bench_reduce -- --mesh FILE.msh   # another mesh (mm)
//! ```
//!
//! The 600k-tet mesh is not shipped (about 30 MB): when it is missing, the benchmark makes it
//! from `meshes/manifold.geo` with Gmsh (`pip install gmsh`, 4.15.2, about a minute):
//! `gmsh -3 meshes/manifold.geo -setnumber SMIN 1.42 -setnumber SMAX 4.6 -setnumber CURV 26
//! -setnumber PSZ 1.42 -setnumber DMAX 30 -nt 1 -o target/bench/manifold_600k.msh`.

use lumpkit::fem::linsolve::{LinearSettings, LinearSolverChoice, Ordering, Solver};
use lumpkit::fem::NoProgress;
use lumpkit::materials::Library;
use lumpkit::mesh::read_gmsh;
use lumpkit::reduce::spec::ReduceSpec;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const SPEC: &str = "examples/bench/manifold_5_terminals.toml";
const DEFAULT_MESH: &str = "target/bench/manifold_600k.msh";
const GMSH_ARGS: [&str; 14] = [
    "-3",
    "meshes/manifold.geo",
    "-setnumber",
    "SMIN",
    "1.42",
    "-setnumber",
    "SMAX",
    "4.6",
    "-setnumber",
    "CURV",
    "26",
    "-setnumber",
    "PSZ",
    "1.42",
];

fn peak_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        })
        .unwrap_or(0.0)
        / 1024.0
}

fn make_mesh(path: &Path) -> Result<(), String> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    }
    eprintln!("making {} with gmsh (about a minute) ...", path.display());
    let status = Command::new("gmsh")
        .args(GMSH_ARGS)
        .args(["-setnumber", "DMAX", "30", "-nt", "1", "-o"])
        .arg(path)
        .output()
        .map_err(|e| format!("gmsh not found ({e}); install it with `pip install gmsh`"))?;
    if !status.status.success() {
        return Err(format!(
            "gmsh failed: {}",
            String::from_utf8_lossy(&status.stderr)
        ));
    }
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mesh_path = args
        .iter()
        .position(|a| a == "--mesh")
        .and_then(|i| args.get(i + 1))
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(DEFAULT_MESH));
    if !mesh_path.exists() {
        if let Err(e) = make_mesh(&mesh_path) {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
    let library = match Library::builtin() {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let spec = match ReduceSpec::read(Path::new(SPEC), library) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let t = Instant::now();
    let mesh = match read_gmsh(&mesh_path, 1e-3) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let read_s = t.elapsed().as_secs_f64();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Fill of the Cholesky factor under both orderings (fresh patterns: the symbolic analysis is
    // cached per pattern), and the time of one numeric factorization and of 10 solves with 7
    // right-hand sides (a transient step of the reduction) on K + M/dt.
    let disc = lumpkit::fem::Discretization::new(&mesh);
    let mut values = vec![0.0; disc.pattern.nnz()];
    disc.add_stiffness(&vec![167.0; mesh.tets.len()], &mut values);
    disc.add_mass(&vec![2.4e6; mesh.tets.len()], 1.0 / 5.0, &mut values);
    for ordering in [Ordering::Amd, Ordering::NestedDissection] {
        let pattern = std::sync::Arc::new(lumpkit::fem::build_pattern(&mesh));
        let t = Instant::now();
        let settings = LinearSettings {
            choice: LinearSolverChoice::Direct,
            ordering,
            ..Default::default()
        };
        let mut solver = match Solver::new(pattern, settings) {
            Ok(s) => s,
            Err(e) => {
                println!("  ordering {ordering:?}: {e}");
                continue;
            }
        };
        let symbolic_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let Ok(f) = solver.factor(&values) else {
            println!("  ordering {ordering:?}: factorization failed");
            continue;
        };
        let factor_s = t.elapsed().as_secs_f64();
        let n = mesh.nodes.len();
        let mut rhs = vec![1.0; 7 * n];
        let t = Instant::now();
        for _ in 0..10 {
            let _ = solver.solve(&f, &mut rhs, 7, None);
        }
        println!(
            "  ordering {:<18} nnz(L) {:>11}  symbolic {:.2} s  numeric {:.2} s  10 x 7-rhs solves {:.2} s",
            format!("{ordering:?}"),
            solver.stats.factor_nnz,
            symbolic_s,
            factor_s,
            t.elapsed().as_secs_f64()
        );
    }
    let t = Instant::now();
    let red = match lumpkit::reduce::reduce(&mesh, &spec, &mut NoProgress) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let reduce_s = t.elapsed().as_secs_f64();
    let r = &red.result;
    let s = &r.stats;
    println!(
        "reduce benchmark: {} ({} nodes, {} tets), {} terminals, {} threads",
        mesh_path.display(),
        s.fem_nodes,
        s.fem_tets,
        r.terminals.len(),
        threads
    );
    println!("  {:<44} {:>9}", "stage", "seconds");
    for (name, v) in [
        ("read mesh", read_s),
        ("steady: Method B (fluid matrix from the fields)", s.steady_s),
        ("pairwise protocol (Method A)", s.pairwise_s),
        ("step responses, c on and c = 0 (transient)", s.transient_s),
        ("film factorization: fields, first moments", s.field_data_s),
        ("network fit", s.fit_s),
        ("effective masses", s.effective_mass_s),
    ] {
        println!("  {name:<44} {v:>9.2}");
    }
    let other = reduce_s
        - (s.steady_s + s.pairwise_s + s.transient_s + s.field_data_s + s.fit_s + s.effective_mass_s);
    println!(
        "  {:<44} {:>9.2}",
        "other (binding, time constant, metrics)", other
    );
    println!("  {:<44} {:>9.2}", "TOTAL (read + reduce)", read_s + reduce_s);
    println!(
        "  numeric factorizations {} (transient {}), peak memory {:.0} MB",
        s.numeric_factorizations,
        s.transient_numeric_factorizations,
        peak_mb()
    );
    println!(
        "  network: {} nodes, {} links, {} ties; worst error fitted {:.2} % (judged {:.2} %), held out {:.2} %",
        r.nodes.len(),
        r.links.len(),
        r.ties.len(),
        100.0 * r.max_error_fitted,
        100.0 * r.max_error_fitted_floored,
        100.0 * r.max_error_held_out
    );
    let target = 60.0;
    let total = read_s + reduce_s;
    println!(
        "  target < {target:.0} s: {}",
        if total < target { "met" } else { "NOT met" }
    );
}
