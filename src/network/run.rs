//! Running a network: consistent start (or a steady state, like SINDA's STEADY), the BDF
//! transient with breakpoints at every scheduled discontinuity and located state events, output
//! on a fixed interval from the dense output (so the interval never changes the solution), and
//! the energy and mass ledger (PHYSICS.md 1.6).

use super::bdf::{Bdf, BdfSettings, BdfStats, OdeSystem, StepError};
use super::signal::{SignalContext, SignalKind, BREAKPOINT_TOLERANCE_S};
use super::system::{account, Snapshot, System};
use std::time::Instant;

/// How the run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initial {
    /// From the circuit's initial values (algebraic unknowns made consistent).
    Given,
    /// From the steady state of the network at the start time (inputs frozen).
    Steady,
}

/// Settings of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub until_s: f64,
    /// Output interval (s).
    pub output_interval_s: f64,
    /// Integrator settings.
    pub bdf: BdfSettings,
    /// Start.
    pub initial: Initial,
    /// Residual above which the run warns (PHYSICS.md 1.6: 1e-6).
    pub residual_warning: f64,
}

impl Default for RunSettings {
    fn default() -> Self {
        Self {
            start_s: 0.0,
            until_s: 1.0,
            output_interval_s: 1.0,
            bdf: BdfSettings::default(),
            initial: Initial::Given,
            residual_warning: 1e-6,
        }
    }
}

/// A failure of the run, with where and when.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("at t = {time_s} s: {message}")]
pub struct SimError {
    /// Time (s).
    pub time_s: f64,
    /// What happened (names the component and state).
    pub message: String,
}

/// The ledger at the end of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Ledger {
    /// Stored energy at start and end (J).
    pub stored_energy_start_j: f64,
    /// Stored energy at the end (J).
    pub stored_energy_end_j: f64,
    /// ∫ of all external inputs (J).
    pub external_energy_in_j: f64,
    /// Throughput ∫Σ(|Q| + |P|) (J).
    pub throughput_j: f64,
    /// ΔE − ∫ inputs (J).
    pub energy_residual_j: f64,
    /// |residual| / throughput.
    pub energy_residual_relative: f64,
    /// Stored mass at start and end (kg).
    pub mass_start_kg: f64,
    /// Mass at the end (kg).
    pub mass_end_kg: f64,
    /// ∫ external mass in (kg).
    pub mass_in_kg: f64,
    /// Mass residual relative to the stored mass.
    pub mass_residual_relative: f64,
    /// Per element (component or fluid node): the integrated categories.
    pub elements: Vec<LedgerEntry>,
}

impl Ledger {
    /// A ledger of nothing (a run that wrote no output).
    pub fn empty() -> Self {
        Self {
            stored_energy_start_j: 0.0,
            stored_energy_end_j: 0.0,
            external_energy_in_j: 0.0,
            throughput_j: 0.0,
            energy_residual_j: 0.0,
            energy_residual_relative: 0.0,
            mass_start_kg: 0.0,
            mass_end_kg: 0.0,
            mass_in_kg: 0.0,
            mass_residual_relative: 0.0,
            elements: Vec::new(),
        }
    }
}

/// One element's integrated ledger terms.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LedgerEntry {
    /// Element name.
    pub name: String,
    /// Heat from outside (J).
    pub heat_in_j: f64,
    /// Shaft work in (J).
    pub shaft_work_in_j: f64,
    /// Boundary work in (J).
    pub boundary_work_in_j: f64,
    /// Energy advected in from outside (J).
    pub advected_energy_in_j: f64,
    /// Throughput (J) (kept in the global total only; 0 here).
    pub throughput_j: f64,
    /// Mass in from outside (kg).
    pub mass_in_kg: f64,
}

impl LedgerEntry {
    /// Add another entry's terms (the same element booked by two runs).
    pub(crate) fn add(&mut self, e: &LedgerEntry) {
        self.heat_in_j += e.heat_in_j;
        self.shaft_work_in_j += e.shaft_work_in_j;
        self.boundary_work_in_j += e.boundary_work_in_j;
        self.advected_energy_in_j += e.advected_energy_in_j;
        self.throughput_j += e.throughput_j;
        self.mass_in_kg += e.mass_in_kg;
    }
}

/// The results of a run (complete, or up to the failure).
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Column names (with units), `time_s` first.
    pub columns: Vec<String>,
    /// Output rows.
    pub rows: Vec<Vec<f64>>,
    /// Ledger.
    pub ledger: Ledger,
    /// Integrator counters.
    pub stats: BdfStats,
    /// Wall time (s).
    pub wall_time_s: f64,
    /// Simulated time reached (s).
    pub simulated_time_s: f64,
    /// The failure, if the run stopped early.
    pub error: Option<SimError>,
    /// Warnings (ledger residual, ...).
    pub warnings: Vec<String>,
    /// Independent subnetworks integrated separately ([`super::partition`]; 1 for one
    /// integration of the whole network).
    pub subnetworks: usize,
}

impl RunResult {
    /// Column index by name.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// A column's values.
    pub fn series(&self, name: &str) -> Option<Vec<f64>> {
        let k = self.column(name)?;
        Some(self.rows.iter().map(|r| r[k]).collect())
    }
}

/// Runs faer on the calling thread while it lives (restoring the previous setting after): a
/// network's Newton matrices (tens to thousands of unknowns, factored thousands of times) lose
/// more to thread hand-offs than they gain from cores, and a sweep already runs one network
/// per core.
pub(crate) struct SequentialLinearAlgebra(faer::Par);

impl SequentialLinearAlgebra {
    pub(crate) fn new() -> Self {
        let previous = faer::get_global_parallelism();
        faer::set_global_parallelism(faer::Par::Seq);
        Self(previous)
    }
}

impl Drop for SequentialLinearAlgebra {
    fn drop(&mut self) {
        faer::set_global_parallelism(self.0);
    }
}

fn snapshot(sys: &System, t: f64, y: &[f64]) -> Result<Snapshot, SimError> {
    let mut f = vec![0.0; sys.len()];
    let mut snap = Snapshot::default();
    sys.evaluate(t, y, &mut f, None, Some(&mut snap))
        .map_err(|e| SimError {
            time_s: t,
            message: e.message,
        })?;
    Ok(snap)
}

/// Output column names of a system.
pub fn columns(sys: &System) -> Vec<String> {
    let mut c = vec!["time_s".to_string()];
    for n in &sys.fluid_nodes {
        for q in [
            "pressure_pa",
            "temperature_k",
            "mass_kg",
            "volume_m3",
            "net_inflow_kg_per_s",
        ] {
            c.push(format!("{}.{q}", n.name));
        }
    }
    for n in &sys.thermal_nodes {
        c.push(format!("{}.temperature_k", n.name));
    }
    for s in &sys.signals {
        c.push(format!("{}.value", s.name));
    }
    c.extend(sys.output_names());
    for q in [
        "ledger.stored_energy_change_j",
        "ledger.external_energy_in_j",
        "ledger.energy_residual_j",
        "ledger.throughput_j",
    ] {
        c.push(q.into());
    }
    c
}

struct Recorder {
    e0: f64,
    rows: Vec<Vec<f64>>,
}

impl Recorder {
    fn record(&mut self, sys: &System, t: f64, y: &[f64], q: &[f64]) -> Result<(), SimError> {
        let snap = snapshot(sys, t, y)?;
        let mut row = vec![t];
        for (i, s) in snap.fluid.iter().enumerate() {
            // Σṁ of the paths at the node (dm/dt of a lump with its own mass)
            row.extend([s.p, s.t, s.mass, s.volume, snap.acc.mass[i]]);
        }
        row.extend_from_slice(&snap.thermal);
        row.extend_from_slice(&snap.signals);
        row.extend_from_slice(&snap.outputs);
        let (e, _) = sys.stored(y, &snap);
        let (ext, thr) = external_and_throughput(sys, q);
        row.extend([e - self.e0, ext, e - self.e0 - ext, thr]);
        self.rows.push(row);
        Ok(())
    }
}

fn external_and_throughput(sys: &System, q: &[f64]) -> (f64, f64) {
    let energy = |a: usize| {
        a == account::HEAT || a == account::SHAFT || a == account::BOUNDARY || a == account::ADVECTED
    };
    let nm = sys.quad_map.len();
    let mut ext: f64 = (0..nm).filter(|&s| energy(sys.quad_map[s].1)).map(|s| q[s]).sum();
    ext += (0..account::COUNT)
        .filter(|&a| energy(a))
        .map(|a| q[nm + a])
        .sum::<f64>();
    (ext, q[nm + account::THROUGHPUT])
}

/// Per-element ledger integrals from the quadratures.
fn element_ledger(sys: &System, q: &[f64]) -> Vec<LedgerEntry> {
    let names = sys.element_names();
    let mut rows = vec![[0.0; account::COUNT]; names.len()];
    for (slot, &(e, a)) in sys.quad_map.iter().enumerate() {
        rows[e][a] += q.get(slot).copied().unwrap_or(0.0);
    }
    names
        .into_iter()
        .zip(rows)
        .filter(|(_, r)| r.iter().any(|x| *x != 0.0))
        .map(|(name, r)| LedgerEntry {
            name,
            heat_in_j: r[account::HEAT],
            shaft_work_in_j: r[account::SHAFT],
            boundary_work_in_j: r[account::BOUNDARY],
            advected_energy_in_j: r[account::ADVECTED],
            throughput_j: r[account::THROUGHPUT],
            mass_in_kg: r[account::MASS],
        })
        .collect()
}

/// Make the algebraic unknowns consistent at (t, y) by Newton on them alone.
fn consistent_algebraic(sys: &mut System, t: f64, y: &mut [f64]) -> Result<(), SimError> {
    let alg: Vec<usize> = (0..sys.len()).filter(|&i| sys.mass()[i] == 0.0).collect();
    if alg.is_empty() {
        return Ok(());
    }
    let n = sys.len();
    let mut f = vec![0.0; n];
    let err = |e: super::bdf::EvalError| SimError {
        time_s: t,
        message: e.message,
    };
    // unknowns whose residual is their own Newton correction (quasi-steady tubes' flows) first,
    // by that correction alone: their solve at given pressures costs one evaluation a pass,
    // where the coupled Newton below costs one per algebraic unknown
    let own: Vec<(usize, f64)> = sys.self_correcting.clone();
    if !own.is_empty() {
        for pass in 0..=100 {
            sys.evaluate(t, y, &mut f, None, None).map_err(err)?;
            // converged: corrections at round-off, or far below the unknown's scale (a still
            // accumulator neck's flow follows the round-off of its end pressures)
            let mut converged = true;
            for &(j, atol) in &own {
                converged &= f[j].abs() <= (1e-12 * y[j].abs()).max(1e-3 * atol);
                y[j] += f[j];
            }
            if converged {
                break;
            }
            if pass == 100 {
                return Err(SimError {
                    time_s: t,
                    message: "initial flows of the quasi-steady tubes did not converge".into(),
                });
            }
        }
        if own.len() == alg.len() {
            return Ok(());
        }
    }
    for _ in 0..50 {
        sys.evaluate(t, y, &mut f, None, None).map_err(err)?;
        let r: Vec<f64> = alg.iter().map(|&i| f[i]).collect();
        let na = alg.len();
        let mut jac = faer::Mat::<f64>::zeros(na, na);
        for (cj, &j) in alg.iter().enumerate() {
            let h = 1e-7 * y[j].abs().max(1.0);
            let old = y[j];
            y[j] = old + h;
            let mut f1 = vec![0.0; n];
            sys.evaluate(t, y, &mut f1, None, None).map_err(err)?;
            y[j] = old;
            for (ri, &i) in alg.iter().enumerate() {
                jac[(ri, cj)] = (f1[i] - f[i]) / h;
            }
        }
        let lu = jac.partial_piv_lu();
        let mut b = faer::Mat::<f64>::zeros(na, 1);
        for i in 0..na {
            b[(i, 0)] = -r[i];
        }
        use faer::linalg::solvers::Solve;
        lu.solve_in_place(b.as_mut());
        let mut step = 0.0f64;
        for (k, &j) in alg.iter().enumerate() {
            let d = b[(k, 0)];
            if !d.is_finite() {
                return Err(SimError {
                    time_s: t,
                    message: "initial algebraic equations (junctions, arithmetic nodes) are singular".into(),
                });
            }
            y[j] += d;
            step = step.max(d.abs() / y[j].abs().max(1.0));
        }
        if step < 1e-12 {
            return Ok(());
        }
    }
    Err(SimError {
        time_s: t,
        message: "initial algebraic equations (junctions, arithmetic nodes) did not converge".into(),
    })
}

/// Steady state at `t` with inputs frozen: the transient run in frozen time until the
/// derivatives vanish (pseudo-transient continuation).
fn steady_state(sys: &mut System, t: f64, y: &mut Vec<f64>, bdf: &BdfSettings) -> Result<(), SimError> {
    sys.frozen_time = Some(t);
    let nq = sys.n_quadrature();
    let mut settings = bdf.clone();
    settings.max_step_s = f64::INFINITY;
    let horizon = 1e9;
    let map = |e: StepError| step_error(e, "steady state");
    let mut integ = Bdf::new(sys, 0.0, y, &vec![0.0; nq], settings, horizon).map_err(map)?;
    let mut f = vec![0.0; sys.len()];
    let mut scale = vec![0.0; sys.len()];
    let mut result = Err(SimError {
        time_s: t,
        message: "no steady state: the derivatives did not vanish within 1e9 s of pseudo-time (a closed loop that heats, or an unbounded input)".into(),
    });
    while integ.t() < horizon {
        integ.step(sys, horizon).map_err(map)?;
        let yy = integ.y().to_vec();
        sys.evaluate(t, &yy, &mut f, None, None).map_err(|e| SimError {
            time_s: t,
            message: e.message,
        })?;
        sys.error_scale(&yy, bdf.rtol, &mut scale);
        // converged when an hour at these rates would move no unknown beyond its tolerance
        // (measured as the integrator measures changes: a lump's by its p and T)
        for (i, x) in f.iter_mut().enumerate() {
            if sys.mass()[i] == 0.0 {
                *x = 0.0;
            }
        }
        sys.error_coordinates(&yy, &mut f);
        let norm = (0..sys.len())
            .filter(|&i| sys.mass()[i] != 0.0)
            .map(|i| (f[i] * 3600.0 / scale[i]).abs())
            .fold(0.0, f64::max);
        if norm < 1.0 {
            *y = yy;
            result = Ok(());
            break;
        }
        if integ.stats.steps > 100_000 {
            break;
        }
    }
    sys.frozen_time = None;
    result
}

fn step_error(e: StepError, what: &str) -> SimError {
    match e {
        StepError::StepTooSmall { time_s, step_s } => SimError {
            time_s,
            message: format!(
                "{what}: step {step_s:.3e} s is too small (the solution diverges or is discontinuous)"
            ),
        },
        StepError::Eval { time_s, error } => SimError {
            time_s,
            message: format!("{what}: {}", error.message),
        },
        StepError::Singular { time_s } => SimError {
            time_s,
            message: format!(
                "{what}: singular Newton matrix (a lump with no path to a pressure, or a floating junction)"
            ),
        },
    }
}

fn apply_breakpoints(sys: &mut System, t: f64, y: &[f64]) -> Result<(), SimError> {
    let snap = snapshot(sys, t, y)?;
    let mut values = snap.signals.clone();
    for k in 0..sys.signals.len() {
        let before = sys.signals[k].clone();
        {
            let ctx = SignalContext {
                signals: &values,
                fluid: &snap.fluid,
                thermal: &snap.thermal,
                all: &[], // breakpoint and initial updates read no rates
            };
            sys.signals[k].at_breakpoint(t, &ctx);
        }
        if sys.signals[k] != before {
            let first = sys.signal_first_state[k];
            let ns = sys.signals[k].states().len();
            let ctx = SignalContext {
                signals: &values,
                fluid: &snap.fluid,
                thermal: &snap.thermal,
                all: &sys.signals,
            };
            values[k] = sys.signals[k].value(t, &y[first..first + ns], &ctx);
        }
    }
    sys.signals_changed();
    Ok(())
}

fn event_values(sys: &System, t: f64, y: &[f64]) -> Result<Vec<Option<f64>>, SimError> {
    sys.event_functions(t, y).map_err(|e| SimError {
        time_s: t,
        message: e.message,
    })
}

/// The tolerance within which two times near `t` are one (a breakpoint reached, a kink
/// landed on): [`BREAKPOINT_TOLERANCE_S`], relative beyond 1 s.
fn time_tolerance(t: f64) -> f64 {
    BREAKPOINT_TOLERANCE_S * t.abs().max(1.0)
}

fn next_breakpoint(sys: &System, t: f64) -> f64 {
    sys.signals
        .iter()
        .map(|s| s.next_breakpoint(t))
        .fold(f64::INFINITY, f64::min)
}

/// The kinks of `|x|` whose `x` is a function of time alone between breakpoints (a gimbal
/// command's sine: [`System::time_functions`]), found ahead of each step from the signals
/// alone, so that the step ends on the kink instead of straddling it. A step across a kink
/// fails its error test until it is short enough to hide the slope change (measured on the
/// TVC ascent: two or three rejected attempts a reversal, often with Newton failures), and
/// the restart then starts from a state past the kink. The event test after each step still
/// watches these signals, for a kink the look-ahead did not reach. `LUMPKIT_PREDICT_KINKS=0`
/// leaves them to it alone, as for the other `|x|`.
struct TimeKinks {
    /// (the `abs` signal, its input)
    abs: Vec<(usize, usize)>,
    /// The signals the inputs read, in evaluation order.
    chain: Vec<usize>,
    values: Vec<f64>,
    inputs_a: Vec<f64>,
    inputs_b: Vec<f64>,
    /// Per `abs`: the first step accepted after its last predicted kink (s).
    first_step_s: Vec<Option<f64>>,
}

/// The first step after a predicted kink tries this multiple of the one accepted after that
/// signal's last (`LUMPKIT_KINK_MEMORY=0`: the step that landed on the kink, as after any
/// kink). 1.0, 1.2, 2 and 3 gave the same TVC mission within 1.5 % of RHS evaluations.
const KINK_FIRST_STEP_GROWTH: f64 = 1.5;

fn kink_memory() -> bool {
    static V: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *V.get_or_init(|| std::env::var("LUMPKIT_KINK_MEMORY").map_or(true, |v| v != "0"))
}

/// Samples of the inputs over the look-ahead span (a sign change between two is a kink).
const KINK_SAMPLES: usize = 8;

impl TimeKinks {
    fn new(sys: &System) -> TimeKinks {
        let on = std::env::var("LUMPKIT_PREDICT_KINKS").map_or(true, |v| v != "0");
        let time_fn = sys.time_functions();
        let abs: Vec<(usize, usize)> = sys
            .signals
            .iter()
            .enumerate()
            .filter_map(|(k, s)| match s.kind {
                SignalKind::Abs { input } if on && time_fn[input] => Some((k, input)),
                _ => None,
            })
            .collect();
        let in_chain = sys.signal_closure(abs.iter().map(|&(_, input)| input));
        let chain = (0..sys.signals.len()).filter(|&i| in_chain[i]).collect();
        TimeKinks {
            first_step_s: vec![None; abs.len()],
            abs,
            chain,
            values: vec![0.0; sys.signals.len()],
            inputs_a: Vec::new(),
            inputs_b: Vec::new(),
        }
    }

    /// The inputs of the predicted `|x|` at time `t`, into `out`.
    fn inputs_at(&mut self, sys: &System, t: f64, out: &mut Vec<f64>) {
        for &k in &self.chain {
            let v = sys.signals[k].value(
                t,
                &[],
                &SignalContext {
                    signals: &self.values,
                    fluid: &[],
                    thermal: &[],
                    all: &sys.signals,
                },
            );
            self.values[k] = v;
        }
        out.clear();
        out.extend(self.abs.iter().map(|&(_, i)| self.values[i]));
    }

    /// The first kink in `(t0, t1]`, if any, with the index of its `abs`: where an input
    /// changes sign, to round-off (the time just past the change, so a kink restarted at is
    /// not found again).
    fn next(&mut self, sys: &System, t0: f64, t1: f64) -> Option<(f64, usize)> {
        if self.abs.is_empty() || t1 <= t0 {
            return None;
        }
        let (mut a_vals, mut b_vals) = (
            std::mem::take(&mut self.inputs_a),
            std::mem::take(&mut self.inputs_b),
        );
        self.inputs_at(sys, t0, &mut a_vals);
        let mut a = t0;
        let mut found: Option<(f64, usize)> = None;
        for i in 1..=KINK_SAMPLES {
            let b = if i == KINK_SAMPLES {
                t1
            } else {
                t0 + (t1 - t0) * i as f64 / KINK_SAMPLES as f64
            };
            if b <= a {
                continue;
            }
            self.inputs_at(sys, b, &mut b_vals);
            // the earliest sign change in (a, b] over the inputs that change sign there
            for j in 0..a_vals.len() {
                if (a_vals[j] > 0.0) != (b_vals[j] > 0.0) {
                    let tk = self.bisect(sys, j, a, b, a_vals[j] > 0.0);
                    if found.is_none_or(|(f, _)| tk < f) {
                        found = Some((tk, j));
                    }
                }
            }
            if found.is_some() {
                break;
            }
            std::mem::swap(&mut a_vals, &mut b_vals);
            a = b;
        }
        self.inputs_a = a_vals;
        self.inputs_b = b_vals;
        found
    }

    /// Bisect input `j`'s sign change in `(a, b]` (positive at `a` where `a_positive`) to
    /// round-off; returns the end just past the change.
    fn bisect(&mut self, sys: &System, j: usize, mut a: f64, mut b: f64, a_positive: bool) -> f64 {
        let mut v = Vec::with_capacity(self.abs.len());
        while b - a > 4.0 * f64::EPSILON * b.abs().max(1.0) {
            let c = 0.5 * (a + b);
            if c <= a || c >= b {
                break;
            }
            self.inputs_at(sys, c, &mut v);
            if (v[j] > 0.0) == a_positive {
                a = c;
            } else {
                b = c;
            }
        }
        b
    }
}

/// `LUMPKIT_DEBUG_BREAKPOINTS`: print each breakpoint's time and the signals that switch there.
fn debug_breakpoints() -> bool {
    static D: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *D.get_or_init(|| std::env::var_os("LUMPKIT_DEBUG_BREAKPOINTS").is_some())
}

/// Run the network. On a failure the rows written so far are returned with the error.
pub fn run(sys: &mut System, settings: &RunSettings, mut progress: impl FnMut(f64)) -> RunResult {
    let start = Instant::now();
    let _sequential = SequentialLinearAlgebra::new();
    let t0 = settings.start_s;
    let t_end = settings.until_s;
    // the pressure resolution the components' upwind bands follow
    sys.settings.rtol = settings.bdf.rtol;
    let columns = columns(sys);
    let nq = sys.n_quadrature();
    let mut rec = Recorder {
        e0: 0.0,
        rows: Vec::new(),
    };
    let mut stats = BdfStats::default();
    let mut warnings = Vec::new();
    let mut y = sys.initial_state();
    let mut q = vec![0.0; nq];
    let mut e0 = 0.0;
    let mut m0 = 0.0;
    let mut t_reached = t0;
    let outcome = (|| -> Result<(), SimError> {
        consistent_algebraic(sys, t0, &mut y)?;
        // discrete signal states at the start
        let snap = snapshot(sys, t0, &y)?;
        let mut values = snap.signals.clone();
        for k in 0..sys.signals.len() {
            let ctx = SignalContext {
                signals: &values,
                fluid: &snap.fluid,
                thermal: &snap.thermal,
                all: &[], // breakpoint and initial updates read no rates
            };
            sys.signals[k].initialise(t0, &ctx);
            let first = sys.signal_first_state[k];
            let ns = sys.signals[k].states().len();
            values[k] = sys.signals[k].value(t0, &y[first..first + ns], &ctx);
        }
        sys.signals_changed();
        if settings.initial == Initial::Steady {
            steady_state(sys, t0, &mut y, &settings.bdf)?;
        }
        let snap = snapshot(sys, t0, &y)?;
        let (e, m) = sys.stored(&y, &snap);
        e0 = e;
        m0 = m;
        rec.e0 = e0;
        rec.record(sys, t0, &y, &q)?;
        let map = |e: StepError| step_error(e, "transient");
        let mut bdf = Bdf::new(sys, t0, &y, &q, settings.bdf.clone(), t_end).map_err(map)?;
        let mut kinks = TimeKinks::new(sys);
        // the predicted kink (its index in `kinks`) whose restart's first step comes next
        let mut after_kink: Option<usize> = None;
        if std::env::var_os("LUMPKIT_DEBUG_BDF").is_some() {
            let (entries, l, u) = bdf.factor_fill();
            eprintln!(
                "bdf: {} unknowns, {} quadratures, {} Jacobian colours; Newton matrix {entries} entries, factors L {l} + U {u}",
                sys.len(),
                sys.n_quadrature(),
                bdf.jacobian_colors(),
            );
            if std::env::var("LUMPKIT_DEBUG_BDF").is_ok_and(|v| v == "steps") {
                for (i, n) in sys.state_names.iter().enumerate() {
                    eprintln!("bdf unknown {i}: {n}");
                }
            }
        }
        let dt_out = settings.output_interval_s;
        let mut k_out = 1usize;
        let mut events = event_values(sys, t0, &y)?;
        let mut buf = vec![0.0; sys.len() + nq];
        while bdf.t() < t_end - BREAKPOINT_TOLERANCE_S {
            let t_bp = next_breakpoint(sys, bdf.t()).min(t_end);
            let t_old = bdf.t();
            // a predicted kink within the step (and the 5 % it may stretch to land) ends it;
            // one a little further, which would leave a sliver of a step before it, is met in
            // two equal steps; one at a breakpoint is the breakpoint's
            let h = bdf.step_size().min(settings.bdf.max_step_s);
            let predicted = kinks
                .next(sys, t_old, (t_old + 1.5 * h).min(t_bp))
                .filter(|&(tk, _)| tk < t_bp - time_tolerance(t_bp) && tk > t_old + time_tolerance(t_old));
            let (t_target, t_kink) = match predicted {
                Some((tk, j)) if tk <= t_old + 1.05 * h => (tk, Some((tk, j))),
                Some((tk, _)) => (t_old + 0.5 * (tk - t_old), None),
                None => (t_bp, None),
            };
            sys.segment_end_s = t_bp;
            let stepped = bdf.step(sys, t_target);
            sys.segment_end_s = f64::INFINITY;
            let t_new = match stepped {
                Ok(t) => t,
                Err(e) => {
                    stats_add(&mut stats, &bdf.stats);
                    return Err(map(e));
                }
            };
            // state events in (t_old, t_new]
            let mut yn = bdf.y().to_vec();
            if sys.pressure_alarm(&yn) {
                snapshot(sys, t_new, &yn)?;
            }
            let new_events = event_values(sys, t_new, &yn)?;
            let mut first_event: Option<(f64, usize)> = None;
            // a kink (|x| where x changes sign) changes no discrete state: the accepted step
            // already holds it, and the integrator restarts from the step's end, where the
            // state is a converged one (an interpolated state inside the step sits off the
            // stiff pressure modes' slow manifold, and its derivative would spoil the
            // restart's predictor)
            if let Some(j) = after_kink.take() {
                // the first step after kink j: where it ended at its bound, the controller
                // may have gone further, and the memory does not shrink for it
                let taken = t_new - t_old;
                let bound = (t_new - t_target).abs() <= time_tolerance(t_new);
                let m = &mut kinks.first_step_s[j];
                *m = Some(if bound {
                    m.map_or(taken, |x| x.max(taken))
                } else {
                    taken
                });
            }
            let at_predicted_kink = t_kink.filter(|&(tk, _)| (t_new - tk).abs() <= time_tolerance(tk));
            let mut kink = at_predicted_kink.is_some();
            for (k, (a, b)) in events.iter().zip(&new_events).enumerate() {
                if let (Some(a), Some(b)) = (a, b) {
                    if (*a > 0.0) != (*b > 0.0) {
                        if matches!(sys.signals[k].kind, SignalKind::Abs { .. }) {
                            kink = true;
                            continue;
                        }
                        let te = locate(sys, &bdf, k, t_old, t_new, &mut buf)?;
                        if first_event.is_none_or(|(t, _)| te < t) {
                            first_event = Some((te, k));
                        }
                    }
                }
            }
            let t_stop = first_event.map_or(t_new, |e| e.0);
            let at_breakpoint = first_event.is_none()
                && (t_new - t_bp).abs() <= time_tolerance(t_bp)
                && t_new < t_end - BREAKPOINT_TOLERANCE_S;
            // an output at a breakpoint is written after the switch (right-continuous signals)
            let limit = if at_breakpoint {
                t_stop - BREAKPOINT_TOLERANCE_S
            } else {
                t_stop + BREAKPOINT_TOLERANCE_S
            };
            while t0 + k_out as f64 * dt_out <= limit
                && t0 + (k_out as f64) * dt_out <= t_end + BREAKPOINT_TOLERANCE_S
            {
                let to = (t0 + k_out as f64 * dt_out).min(t_end);
                bdf.dense(to, &mut buf);
                let (yy, qq) = buf.split_at(sys.len());
                rec.record(sys, to, yy, qq)?;
                k_out += 1;
            }
            t_reached = t_stop;
            progress(t_stop);
            if let Some((te, k)) = first_event {
                if debug_breakpoints() {
                    eprintln!("event t = {te:.6} s: {}", sys.signals[k].name);
                }
                bdf.dense(te, &mut buf);
                yn = buf[..sys.len()].to_vec();
                let qn = buf[sys.len()..].to_vec();
                sys.signals[k].on_event();
                bdf.restart(sys, te, &yn, &qn, t_end).map_err(map)?;
                events = event_values(sys, te, &yn)?;
                continue;
            }
            events = new_events;
            // every breakpoint is a discontinuity of some signal (a stateless one too: a sine
            // starting, a step table): the history before it is not the solution after it
            if at_breakpoint {
                if debug_breakpoints() {
                    let names: Vec<&str> = sys
                        .signals
                        .iter()
                        .filter(|s| (s.next_breakpoint(t_old) - t_bp).abs() <= time_tolerance(t_bp))
                        .map(|s| s.name.as_str())
                        .collect();
                    eprintln!("breakpoint t = {t_new:.6} s: {}", names.join(", "));
                }
                apply_breakpoints(sys, t_new, &yn)?;
                let qn = bdf.q().to_vec();
                bdf.restart(sys, t_new, &yn, &qn, t_end).map_err(map)?;
                events = event_values(sys, t_new, &yn)?;
                while (t0 + k_out as f64 * dt_out - t_new).abs() <= time_tolerance(t_new) {
                    let qn = bdf.q().to_vec();
                    rec.record(sys, t_new, &yn, &qn)?;
                    k_out += 1;
                }
            } else if kink && t_new < t_end - BREAKPOINT_TOLERANCE_S {
                if debug_breakpoints() {
                    eprintln!("kink t = {t_new:.6} s");
                }
                let qn = bdf.q().to_vec();
                let j = at_predicted_kink.map(|(_, j)| j);
                let first = j
                    .filter(|_| kink_memory())
                    .and_then(|j| kinks.first_step_s[j])
                    .map(|h| KINK_FIRST_STEP_GROWTH * h);
                bdf.restart_at_kink(sys, t_new, &yn, &qn, t_end, first)
                    .map_err(map)?;
                after_kink = j;
            }
        }
        stats_add(&mut stats, &bdf.stats);
        y = bdf.y().to_vec();
        q = bdf.q().to_vec();
        t_reached = bdf.t();
        Ok(())
    })();
    let error = outcome.err();
    // ledger from the last row written
    let ledger = match rec.rows.last() {
        Some(last) => {
            let k = columns.len();
            let (de, ext, thr) = (last[k - 4], last[k - 3], last[k - 1]);
            let elements = element_ledger(sys, &q);
            let nm = sys.quad_map.len();
            let mass_in: f64 = elements.iter().map(|e| e.mass_in_kg).sum::<f64>()
                + q.get(nm + account::MASS).copied().unwrap_or(0.0);
            let m_end = snapshot(sys, t_reached, &y)
                .map(|s| sys.stored(&y, &s).1)
                .unwrap_or(f64::NAN);
            Ledger {
                stored_energy_start_j: e0,
                stored_energy_end_j: e0 + de,
                external_energy_in_j: ext,
                throughput_j: thr,
                energy_residual_j: de - ext,
                energy_residual_relative: if thr > 0.0 { (de - ext).abs() / thr } else { 0.0 },
                mass_start_kg: m0,
                mass_end_kg: m_end,
                mass_in_kg: mass_in,
                mass_residual_relative: if m0 > 0.0 {
                    (m_end - m0 - mass_in).abs() / m0
                } else {
                    0.0
                },
                elements,
            }
        }
        None => Ledger::empty(),
    };
    warnings.extend(residual_warning(&ledger, settings.residual_warning));
    RunResult {
        columns,
        rows: rec.rows,
        ledger,
        stats,
        wall_time_s: start.elapsed().as_secs_f64(),
        simulated_time_s: t_reached - t0,
        error,
        warnings,
        subnetworks: 1,
    }
}

/// The warning of a residual over `limit`, naming the element with the largest exchange across
/// the boundary.
pub(crate) fn residual_warning(ledger: &Ledger, limit: f64) -> Option<String> {
    if !(ledger.energy_residual_relative > limit) {
        return None;
    }
    let worst = ledger
        .elements
        .iter()
        .filter(|e| e.advected_energy_in_j != 0.0)
        .max_by(|a, b| {
            a.advected_energy_in_j
                .abs()
                .total_cmp(&b.advected_energy_in_j.abs())
        })
        .map(|e| e.name.clone())
        .unwrap_or_else(|| "(no single element)".into());
    Some(format!(
        "{RESIDUAL_WARNING_START} {:.3e} of the throughput exceeds {limit:.0e}; the element with the largest exchange across the boundary is '{worst}' (every unknown is conservative, so the residual follows Newton's convergence: tighten rtol or newton_tolerance)",
        ledger.energy_residual_relative
    ))
}

/// How [`residual_warning`]'s message starts.
pub(crate) const RESIDUAL_WARNING_START: &str = "energy residual";

pub(crate) fn stats_add(total: &mut BdfStats, s: &BdfStats) {
    total.steps += s.steps;
    total.rejected_steps += s.rejected_steps;
    total.newton_failures += s.newton_failures;
    total.rhs_evaluations += s.rhs_evaluations;
    total.jacobian_evaluations += s.jacobian_evaluations;
    total.factorizations += s.factorizations;
    total.restarts += s.restarts;
}

/// Locate the zero of signal `k`'s event function in (t0, t1] on the dense output (Illinois).
fn locate(sys: &System, bdf: &Bdf, k: usize, t0: f64, t1: f64, buf: &mut [f64]) -> Result<f64, SimError> {
    let n = sys.len();
    let g = |t: f64, buf: &mut [f64]| -> Result<f64, SimError> {
        bdf.dense(t, buf);
        Ok(event_values(sys, t, &buf[..n])?[k].unwrap_or(0.0))
    };
    let (mut a, mut b) = (t0, t1);
    let (mut ga, mut gb) = (g(a, buf)?, g(b, buf)?);
    let mut side = 0;
    for _ in 0..100 {
        if (b - a).abs() < 1e-10 * b.abs().max(1.0) {
            break;
        }
        let c = (a * gb - b * ga) / (gb - ga);
        let c = if c.is_finite() && c > a && c < b {
            c
        } else {
            0.5 * (a + b)
        };
        let gc = g(c, buf)?;
        if (gc > 0.0) == (gb > 0.0) {
            b = c;
            gb = gc;
            if side == -1 {
                ga *= 0.5;
            }
            side = -1;
        } else {
            a = c;
            ga = gc;
            if side == 1 {
                gb *= 0.5;
            }
            side = 1;
        }
    }
    Ok(b)
}
