//! Independent subnetworks.
//!
//! A circuit whose unknowns fall into groups that no component, controller or event couples
//! (separate loops that share only boundary nodes, plenums and time-only inputs) runs as one
//! integration per group: each group steps at its own pace and restarts only at its own
//! switches, and the groups run in parallel over the cores. Their results are merged into the
//! columns of the whole circuit (in its order) and into one ledger.
//!
//! The split changes no equation: the groups share no unknown, so a group's equations are the
//! whole network's restricted to its unknowns. Only the integrator's steps differ (a group's
//! error test sees its own unknowns), within the tolerance.
//!
//! How the groups are found: two entries of the file (lumps, nodes, signals, components) belong
//! to one group when one names the other (a port, a measured state `name.quantity`, a signal's
//! input). Boundary nodes, plenums and stateless time-only signals join nothing: each group
//! holds a copy of those it names. The split is then checked against the assembled network:
//! every unknown belongs to exactly one group, no entry of the Jacobian's pattern crosses two
//! groups, and each group's circuit builds with exactly its unknowns and the whole circuit's
//! columns. If any check fails, the circuit runs whole. `LUMPKIT_SPLIT=0` runs every circuit
//! whole (for comparison); `LUMPKIT_DEBUG_SPLIT` prints why a circuit was not split.

use super::bdf::OdeSystem;
use super::circuit::{self, Circuit};
use super::run::{self, Ledger, LedgerEntry, RunResult, SimError};
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

/// The sections whose tables are entries with names (in the order the circuit reads them).
const ENTRY_SECTIONS: [&str; 4] = ["lump", "node", "signal", "component"];
/// The sections about the whole circuit's outputs, left out of a group's file (the merged
/// results serve them).
const OUTPUT_SECTIONS: [&str; 3] = ["plot", "report", "metric"];
/// The component section's place in [`ENTRY_SECTIONS`].
const COMPONENT: usize = 3;

/// One named table of the file.
struct Entry<'a> {
    section: usize,
    table: &'a toml::Table,
    name: &'a str,
}

/// The entry a reference names: the whole string, or its longest prefix before a `.` (a
/// measured `lump.temperature_k`, a lump file's node `manifold.n3`).
fn resolve(s: &str, names: &HashMap<&str, usize>) -> Option<usize> {
    if let Some(&e) = names.get(s) {
        return Some(e);
    }
    let mut end = s.len();
    while let Some(dot) = s[..end].rfind('.') {
        if let Some(&e) = names.get(&s[..dot]) {
            return Some(e);
        }
        end = dot;
    }
    None
}

fn strings<'a>(v: &'a toml::Value, out: &mut Vec<&'a str>) {
    match v {
        toml::Value::String(s) => out.push(s),
        toml::Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
        toml::Value::Table(t) => t.values().for_each(|x| strings(x, out)),
        _ => {}
    }
}

/// Union-find root.
fn find(parent: &mut [usize], mut e: usize) -> usize {
    while parent[e] != e {
        parent[e] = parent[parent[e]];
        e = parent[e];
    }
    e
}

/// One independent subnetwork: a label for messages (its first entry) and its circuit.
pub struct Subnetwork {
    /// The name of the subnetwork's first entry.
    pub label: String,
    /// Its circuit, with the whole circuit's run settings.
    pub circuit: Circuit,
}

/// The independent subnetworks of `c` (each with `c`'s run settings), or why it runs whole.
pub fn try_split(c: &Circuit) -> Result<Vec<Subnetwork>, String> {
    let root = &c.source;
    let mut entries = Vec::new();
    for (section, key) in ENTRY_SECTIONS.iter().enumerate() {
        let Some(v) = root.get(*key) else { continue };
        let list = v.as_array().ok_or(format!("[{key}] is not an array of tables"))?;
        for t in list {
            let table = t.as_table().ok_or(format!("a [[{key}]] is not a table"))?;
            let name = table
                .get("name")
                .and_then(|n| n.as_str())
                .ok_or(format!("a [[{key}]] has no name"))?;
            entries.push(Entry { section, table, name });
        }
    }
    let names: HashMap<&str, usize> = entries.iter().enumerate().map(|(k, e)| (e.name, k)).collect();
    let refs: Vec<Vec<usize>> = entries
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let mut s = Vec::new();
            for (key, v) in e.table {
                if key != "name" && key != "type" {
                    strings(v, &mut s);
                }
            }
            let mut r: Vec<usize> = s
                .iter()
                .filter_map(|s| resolve(s, &names))
                .filter(|&r| r != k)
                .collect();
            r.sort_unstable();
            r.dedup();
            r
        })
        .collect();
    // what groups may share: boundaries, plenums and time-only signals that name only such
    let external: HashSet<&str> = c.system.external_names().into_iter().collect();
    let mut shared: Vec<bool> = entries
        .iter()
        .map(|e| e.section != COMPONENT && external.contains(e.name))
        .collect();
    loop {
        let mut changed = false;
        for e in 0..entries.len() {
            if shared[e] && refs[e].iter().any(|&r| !shared[r]) {
                shared[e] = false;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let mut parent: Vec<usize> = (0..entries.len()).collect();
    for e in 0..entries.len() {
        if shared[e] {
            continue;
        }
        for &r in &refs[e] {
            if !shared[r] {
                let (a, b) = (find(&mut parent, e), find(&mut parent, r));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    // the group of every unknown, numbered in the order of the unknowns
    let sys = &c.system;
    let mut group_of_root: HashMap<usize, usize> = HashMap::new();
    let mut unknown_group = Vec::with_capacity(sys.len());
    for name in &sys.state_names {
        let e = resolve(name, &names).ok_or(format!("unknown '{name}' has no entry in the file"))?;
        if shared[e] {
            return Err(format!(
                "unknown '{name}' belongs to the shared '{}'",
                entries[e].name
            ));
        }
        let r = find(&mut parent, e);
        let next = group_of_root.len();
        unknown_group.push(*group_of_root.entry(r).or_insert(next));
    }
    let groups = group_of_root.len();
    if groups <= 1 {
        return Err("one network".into());
    }
    for (j, rows) in sys.pattern().iter().enumerate() {
        if let Some(&i) = rows.iter().find(|&&i| unknown_group[i] != unknown_group[j]) {
            return Err(format!(
                "the Jacobian couples '{}' and '{}' across groups",
                sys.state_names[i], sys.state_names[j]
            ));
        }
    }
    // members: entries without unknowns of their own go with their group, or with the first
    let mut member = vec![vec![false; entries.len()]; groups];
    for e in 0..entries.len() {
        if !shared[e] {
            let r = find(&mut parent, e);
            member[group_of_root.get(&r).copied().unwrap_or(0)][e] = true;
        }
    }
    // and the shared entries each group names, with theirs
    for m in member.iter_mut() {
        let mut stack: Vec<usize> = (0..entries.len()).filter(|&e| m[e]).collect();
        while let Some(e) = stack.pop() {
            for &r in &refs[e] {
                if shared[r] && !m[r] {
                    m[r] = true;
                    stack.push(r);
                }
            }
        }
    }
    let mut expected = vec![0usize; groups];
    for &g in &unknown_group {
        expected[g] += 1;
    }
    let whole_columns = run::columns(sys);
    let mut covered: HashSet<String> = HashSet::new();
    let mut out = Vec::with_capacity(groups);
    for (g, m) in member.iter().enumerate() {
        let mut sub = toml::Table::new();
        for (key, v) in root {
            if OUTPUT_SECTIONS.contains(&key.as_str()) {
                continue;
            }
            if let Some(section) = ENTRY_SECTIONS.iter().position(|s| s == key) {
                let list: Vec<toml::Value> = entries
                    .iter()
                    .enumerate()
                    .filter(|(e, en)| en.section == section && m[*e])
                    .map(|(_, en)| toml::Value::Table(en.table.clone()))
                    .collect();
                if !list.is_empty() {
                    sub.insert(key.clone(), toml::Value::Array(list));
                }
            } else {
                sub.insert(key.clone(), v.clone());
            }
        }
        let label = entries
            .iter()
            .enumerate()
            .find(|(e, _)| m[*e] && !shared[*e])
            .map_or(String::new(), |(_, en)| en.name.to_string());
        let mut circuit = circuit::parse_table(sub, &c.file)
            .map_err(|e| format!("the subnetwork of '{label}' does not build: {e}"))?;
        if circuit.system.len() != expected[g] {
            return Err(format!(
                "the subnetwork of '{label}' has {} unknowns, the whole network {} of its",
                circuit.system.len(),
                expected[g]
            ));
        }
        for name in &circuit.system.state_names {
            let e = resolve(name, &names).ok_or(format!("unknown '{name}' is not in the whole network"))?;
            if !m[e] || shared[e] {
                return Err(format!("unknown '{name}' is not of the subnetwork of '{label}'"));
            }
        }
        covered.extend(run::columns(&circuit.system));
        circuit.run = c.run.clone();
        out.push(Subnetwork { label, circuit });
    }
    if let Some(missing) = whole_columns.iter().find(|n| !covered.contains(*n)) {
        return Err(format!("no subnetwork has the column '{missing}'"));
    }
    Ok(out)
}

/// The independent subnetworks of `c`, or `None` when it runs whole.
pub fn split(c: &Circuit) -> Option<Vec<Subnetwork>> {
    if std::env::var("LUMPKIT_SPLIT").is_ok_and(|v| v == "0") {
        return None;
    }
    match try_split(c) {
        Ok(s) => Some(s),
        Err(why) => {
            if std::env::var_os("LUMPKIT_DEBUG_SPLIT").is_some() {
                eprintln!("split: {} runs whole: {why}", c.name);
            }
            None
        }
    }
}

/// Run a circuit: its independent subnetworks separately on up to `threads` threads, or the
/// whole network as one integration. `progress` receives the time every subnetwork has reached.
/// The wall time counts the split.
pub fn run_circuit(c: &mut Circuit, threads: usize, progress: impl FnMut(f64)) -> RunResult {
    let start = Instant::now();
    match split(c) {
        Some(subs) => run_split(c, subs, threads.max(1), progress, start),
        None => run::run(&mut c.system, &c.run, progress),
    }
}

/// The number of threads a single run may use (the machine's cores).
pub fn available_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn run_split(
    c: &Circuit,
    subs: Vec<Subnetwork>,
    threads: usize,
    mut progress: impl FnMut(f64),
    start: Instant,
) -> RunResult {
    // one setting for all the runs (each run's own guard would restore it under the others)
    let _sequential = run::SequentialLinearAlgebra::new();
    let n = subs.len();
    let labels: Vec<String> = subs.iter().map(|s| s.label.clone()).collect();
    let reached: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(c.run.start_s.to_bits())).collect();
    let queue: Mutex<Vec<Option<Circuit>>> = Mutex::new(subs.into_iter().map(|s| Some(s.circuit)).collect());
    let results: Mutex<Vec<Option<RunResult>>> = Mutex::new((0..n).map(|_| None).collect());
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<()>();
    std::thread::scope(|scope| {
        for _ in 0..threads.min(n) {
            let tx = tx.clone();
            let (queue, results, next, reached) = (&queue, &results, &next, &reached);
            scope.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let Some(mut sub) = queue.lock().ok().and_then(|mut q| q[i].take()) else {
                    continue;
                };
                // a panic in one group is reported as its failure, not the whole run's
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run::run(&mut sub.system, &sub.run, |t| {
                        reached[i].store(t.to_bits(), Ordering::Relaxed)
                    })
                }))
                .unwrap_or_else(|_| lost_run(&sub));
                reached[i].store(sub.run.until_s.to_bits(), Ordering::Relaxed);
                if let Ok(mut g) = results.lock() {
                    g[i] = Some(r);
                }
                let _ = tx.send(());
            });
        }
        drop(tx);
        // progress until every worker is done (the channel closes when the last one ends)
        while rx.recv_timeout(Duration::from_millis(100)) != Err(mpsc::RecvTimeoutError::Disconnected) {
            let t = reached
                .iter()
                .map(|a| f64::from_bits(a.load(Ordering::Relaxed)))
                .fold(f64::INFINITY, f64::min);
            progress(t);
        }
    });
    let parts: Vec<RunResult> = results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .map(|r| r.unwrap_or_else(|| lost_run(c)))
        .collect();
    let mut r = merge(c, &labels, parts);
    r.wall_time_s = start.elapsed().as_secs_f64();
    r
}

/// The result of a subnetwork whose run panicked, so the merge reports it.
fn lost_run(c: &Circuit) -> RunResult {
    RunResult {
        columns: vec!["time_s".into()],
        rows: Vec::new(),
        ledger: Ledger::empty(),
        stats: Default::default(),
        wall_time_s: 0.0,
        simulated_time_s: 0.0,
        error: Some(SimError {
            time_s: c.run.start_s,
            message: "the subnetwork's run panicked (a bug: please report it with the circuit)".into(),
        }),
        warnings: Vec::new(),
        subnetworks: 1,
    }
}

/// Where a merged column comes from.
enum ColumnSource {
    /// The column of one subnetwork's run.
    Part(usize, usize),
    /// The sum over the subnetworks (ledger totals, a shared plenum's net inflow).
    Sum(Vec<(usize, usize)>),
}

/// Merge the subnetworks' runs into the whole circuit's columns and ledger.
fn merge(c: &Circuit, labels: &[String], parts: Vec<RunResult>) -> RunResult {
    let columns = run::columns(&c.system);
    let index: Vec<HashMap<&str, usize>> = parts
        .iter()
        .map(|p| {
            p.columns
                .iter()
                .enumerate()
                .map(|(k, n)| (n.as_str(), k))
                .collect()
        })
        .collect();
    let sources: Vec<ColumnSource> = columns
        .iter()
        .map(|name| {
            let found = index
                .iter()
                .enumerate()
                .filter_map(|(p, ix)| ix.get(name.as_str()).map(|&k| (p, k)));
            // additive over the groups: the ledger totals, and the net inflow of a shared
            // plenum (each group holds its own paths at it)
            if name.starts_with("ledger.") || name.ends_with(".net_inflow_kg_per_s") {
                ColumnSource::Sum(found.collect())
            } else {
                let (p, k) = found.into_iter().next().unwrap_or((usize::MAX, 0));
                ColumnSource::Part(p, k)
            }
        })
        .collect();
    let n_rows = parts.iter().map(|p| p.rows.len()).min().unwrap_or(0);
    let rows: Vec<Vec<f64>> = (0..n_rows)
        .map(|k| {
            sources
                .iter()
                .map(|s| match s {
                    ColumnSource::Part(p, j) => parts.get(*p).map_or(f64::NAN, |r| r.rows[k][*j]),
                    ColumnSource::Sum(list) => list.iter().map(|&(p, j)| parts[p].rows[k][j]).sum(),
                })
                .collect()
        })
        .collect();
    // the ledger: totals summed, elements in the whole circuit's order (a shared plenum's
    // exchanges summed over the subnetworks)
    let order: HashMap<String, usize> = c
        .system
        .element_names()
        .into_iter()
        .enumerate()
        .map(|(k, n)| (n, k))
        .collect();
    let mut elements: Vec<LedgerEntry> = Vec::new();
    let mut at: HashMap<String, usize> = HashMap::new();
    let mut ledger = Ledger::empty();
    for p in &parts {
        let l = &p.ledger;
        ledger.stored_energy_start_j += l.stored_energy_start_j;
        ledger.stored_energy_end_j += l.stored_energy_end_j;
        ledger.external_energy_in_j += l.external_energy_in_j;
        ledger.throughput_j += l.throughput_j;
        ledger.energy_residual_j += l.energy_residual_j;
        ledger.mass_start_kg += l.mass_start_kg;
        ledger.mass_end_kg += l.mass_end_kg;
        ledger.mass_in_kg += l.mass_in_kg;
        for e in &l.elements {
            match at.get(&e.name) {
                Some(&k) => elements[k].add(e),
                None => {
                    at.insert(e.name.clone(), elements.len());
                    elements.push(e.clone());
                }
            }
        }
    }
    elements.sort_by_key(|e| order.get(&e.name).copied().unwrap_or(usize::MAX));
    ledger.elements = elements;
    ledger.mass_residual_relative = if ledger.mass_start_kg > 0.0 {
        (ledger.mass_end_kg - ledger.mass_start_kg - ledger.mass_in_kg).abs() / ledger.mass_start_kg
    } else {
        0.0
    };
    let mut stats = Default::default();
    let mut warnings = Vec::new();
    let mut error: Option<SimError> = None;
    for (p, label) in parts.iter().zip(labels) {
        run::stats_add(&mut stats, &p.stats);
        warnings.extend(
            p.warnings
                .iter()
                .filter(|w| !w.starts_with(run::RESIDUAL_WARNING_START))
                .map(|w| format!("subnetwork of '{label}': {w}")),
        );
        if let Some(e) = &p.error {
            if error.as_ref().is_none_or(|f| e.time_s < f.time_s) {
                error = Some(SimError {
                    time_s: e.time_s,
                    message: format!("in the subnetwork of '{label}': {}", e.message),
                });
            }
        }
    }
    // a failed group cut the rows short: the energy totals are those of the last row kept (the
    // other groups ran on), and the element ledger is each group's own at its end
    if error.is_some() {
        if let Some(last) = rows.last() {
            let k = columns.len();
            let (de, ext, thr) = (last[k - 4], last[k - 3], last[k - 1]);
            ledger.stored_energy_end_j = ledger.stored_energy_start_j + de;
            ledger.external_energy_in_j = ext;
            ledger.throughput_j = thr;
            ledger.energy_residual_j = de - ext;
            warnings.push(format!(
                "a subnetwork failed: the energy totals are those at t = {} s, the last output all subnetworks reached; each element's ledger is its subnetwork's own at its end",
                last[0]
            ));
        }
    }
    ledger.energy_residual_relative = if ledger.throughput_j > 0.0 {
        ledger.energy_residual_j.abs() / ledger.throughput_j
    } else {
        0.0
    };
    warnings.extend(run::residual_warning(&ledger, c.run.residual_warning));
    RunResult {
        columns,
        rows,
        ledger,
        stats,
        wall_time_s: 0.0,
        simulated_time_s: parts
            .iter()
            .map(|p| p.simulated_time_s)
            .fold(f64::INFINITY, f64::min),
        error,
        warnings,
        subnetworks: parts.len(),
    }
}
