//! Parameter studies (`lumpkit sweep STUDY.toml`): variations of any numeric field of a circuit
//! (`"<lump|node|component|signal name>.<field>"`, or `simulation.<field>` / `circuit.<field>`),
//! run in parallel over the cores, written as one table with the chosen outputs and, for
//! one-at-a-time studies, a tornado plot.
//!
//! ```toml
//! [study]
//! circuit = "closed_loop.toml"       # relative to the study file
//! method = "one-at-a-time"           # grid | one-at-a-time | monte-carlo
//! outputs = ["high.temperature_k:max", "low.temperature_k:final"]   # column:min|max|final|mean,
//!                                    # or "<metric name>:metric" for a [[metric]] of the circuit
//! samples = 64                       # monte-carlo
//! seed = 1                           # monte-carlo
//!
//! [[parameter]]
//! name = "pump.hydromechanical_efficiency"
//! nominal = 0.9
//! low = 0.8
//! high = 0.95
//! values = [0.8, 0.9, 0.95]          # grid (default: [low, nominal, high])
//!
//! [[parameter]]                      # one value set on several fields, each with an offset:
//! name = "t_amb.value"               # the ambient, the initial temperature of everything, the
//! also = ["*.temperature_k", "reservoir*.temperature_k", "hood.temperature_k"]   # tank +10 K,
//! offsets = [0.0, 10.0, 15.0]        # the hood +15 K (later keys in sort order win)
//! nominal = 298.15
//! ```
//!
//! Monte Carlo draws each parameter uniformly in [low, high] from a seeded generator
//! (SplitMix64), so a study is reproducible.
//!
//! A grid study may ask for a design point (`[study.design]`): for each combination of the other
//! parameters, the smallest value of `along` at which `output` is at or below `limit` (linear
//! interpolation between the two grid values that bracket it; the output must fall as `along`
//! grows), with every other output interpolated there, written to `design.csv` and plotted
//! against the first other parameter (`design_*.png`/`.svg`):
//!
//! ```toml
//! [study.design]
//! along = "cooler.air.size_scale"
//! output = "hottest_fluid_k:metric"
//! limit = 353.15
//! ```

use super::circuit::{self, CircuitError, ReportSpec};
use super::output::metric_value;
use super::run::RunResult;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// How the runs are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Every combination of the parameters' `values`.
    Grid,
    /// The nominal run, then each parameter at its low and high with the others nominal.
    OneAtATime,
    /// `samples` draws, each parameter uniform in [low, high].
    MonteCarlo,
}

/// One varied parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Override key `name.field`.
    pub name: String,
    /// Nominal value.
    pub nominal: f64,
    /// Low value.
    pub low: f64,
    /// High value.
    pub high: f64,
    /// Grid values.
    pub values: Vec<f64>,
    /// Further fields that receive the value plus an offset (`also`, `offsets`).
    pub also: Vec<(String, f64)>,
}

impl Parameter {
    /// The overrides this parameter makes at `value`.
    pub fn overrides(&self, value: f64) -> impl Iterator<Item = (String, f64)> + '_ {
        std::iter::once((self.name.clone(), value))
            .chain(self.also.iter().map(move |(k, o)| (k.clone(), value + o)))
    }
}

/// An output of a study: a column and a statistic.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputSpec {
    /// Column name.
    pub column: String,
    /// min | max | final | mean, or metric (then `column` names a `[[metric]]`).
    pub stat: String,
}

impl OutputSpec {
    /// The label `column:stat`.
    pub fn label(&self) -> String {
        format!("{}:{}", self.column, self.stat)
    }

    fn value(&self, r: &RunResult, report: &ReportSpec) -> f64 {
        if self.stat == "metric" {
            return report
                .metrics
                .iter()
                .find(|m| m.name == self.column)
                .map_or(f64::NAN, |m| metric_value(m, r));
        }
        let Some(v) = r.series(&self.column) else {
            return f64::NAN;
        };
        match self.stat.as_str() {
            "min" => v.iter().cloned().fold(f64::INFINITY, f64::min),
            "max" => v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            "final" => v.last().copied().unwrap_or(f64::NAN),
            _ => v.iter().sum::<f64>() / v.len().max(1) as f64,
        }
    }
}

/// A study.
#[derive(Debug, Clone)]
pub struct Study {
    /// The study file.
    pub file: PathBuf,
    /// The circuit file.
    pub circuit: PathBuf,
    /// Method.
    pub method: Method,
    /// Parameters.
    pub parameters: Vec<Parameter>,
    /// Outputs.
    pub outputs: Vec<OutputSpec>,
    /// Monte-Carlo samples.
    pub samples: usize,
    /// Seed.
    pub seed: u64,
    /// Threads (default: the machine's parallelism).
    pub threads: usize,
    /// Overrides every run makes (`[study] fixed = { "amb.temperature_k" = 298.15 }`), after
    /// the parameters' (a fixed key wins over a parameter's wildcard).
    pub fixed: BTreeMap<String, f64>,
    /// Design-point search of a grid study.
    pub design: Option<Design>,
}

/// `[study.design]`: the smallest `along` that keeps `output` at or below `limit`.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// Index of the parameter searched along.
    pub along: usize,
    /// Index of the output limited.
    pub output: usize,
    /// The limit.
    pub limit: f64,
}

/// One design point: the other parameters' values, the required `along` (NaN when no grid
/// value meets the limit), whether it is the smallest grid value (the limit may be met below
/// it), and every output interpolated there.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignPoint {
    /// Values of the other parameters (in study order, `along` left out).
    pub others: Vec<f64>,
    /// Required value of `along`.
    pub required: f64,
    /// The smallest grid value already meets the limit.
    pub at_grid_start: bool,
    /// Outputs at the design point.
    pub outputs: Vec<f64>,
}

/// The design points of a grid study's runs.
pub fn design_points(study: &Study, runs: &[StudyRun]) -> Vec<DesignPoint> {
    let Some(d) = &study.design else {
        return Vec::new();
    };
    let mut groups: Vec<(Vec<f64>, Vec<&StudyRun>)> = Vec::new();
    for r in runs {
        let others: Vec<f64> = r
            .values
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != d.along)
            .map(|(_, v)| *v)
            .collect();
        match groups.iter_mut().find(|(o, _)| *o == others) {
            Some((_, g)) => g.push(r),
            None => groups.push((others, vec![r])),
        }
    }
    let mut out = Vec::new();
    for (others, mut g) in groups {
        g.retain(|r| r.error.is_none() && r.outputs[d.output].is_finite());
        g.sort_by(|a, b| a.values[d.along].total_cmp(&b.values[d.along]));
        let n_out = study.outputs.len();
        let mut point = DesignPoint {
            others,
            required: f64::NAN,
            at_grid_start: false,
            outputs: vec![f64::NAN; n_out],
        };
        if let Some(first) = g.first() {
            if first.outputs[d.output] <= d.limit {
                point.required = first.values[d.along];
                point.at_grid_start = true;
                point.outputs = first.outputs.clone();
            } else if let Some(i) = (0..g.len().saturating_sub(1))
                .find(|&i| g[i].outputs[d.output] > d.limit && g[i + 1].outputs[d.output] <= d.limit)
            {
                let (a, b) = (g[i], g[i + 1]);
                let w = (d.limit - a.outputs[d.output]) / (b.outputs[d.output] - a.outputs[d.output]);
                point.required = a.values[d.along] + w * (b.values[d.along] - a.values[d.along]);
                point.outputs = (0..n_out)
                    .map(|k| a.outputs[k] + w * (b.outputs[k] - a.outputs[k]))
                    .collect();
            }
        }
        out.push(point);
    }
    out
}

impl Study {
    /// The overrides of one run.
    fn overrides(&self, values: &[f64]) -> BTreeMap<String, f64> {
        let mut o: BTreeMap<String, f64> = self
            .parameters
            .iter()
            .zip(values)
            .flat_map(|(p, v)| p.overrides(*v))
            .collect();
        o.extend(self.fixed.iter().map(|(k, v)| (k.clone(), *v)));
        o
    }
}

/// One run of a study.
#[derive(Debug, Clone)]
pub struct StudyRun {
    /// Parameter values.
    pub values: Vec<f64>,
    /// Output values.
    pub outputs: Vec<f64>,
    /// Energy residual.
    pub energy_residual_relative: f64,
    /// Wall time (s).
    pub wall_time_s: f64,
    /// The failure, if any.
    pub error: Option<String>,
}

fn err(file: &Path, place: &str, message: impl Into<String>) -> CircuitError {
    CircuitError::Field {
        file: file.into(),
        place: place.into(),
        message: message.into(),
    }
}

/// Read a study file; every field is checked, and every parameter is tried on the circuit.
pub fn load(path: &Path) -> Result<Study, CircuitError> {
    let text = std::fs::read_to_string(path).map_err(|e| CircuitError::Io {
        file: path.into(),
        source: e,
    })?;
    let root: toml::Table = toml::from_str(&text).map_err(|e| CircuitError::Parse {
        file: path.into(),
        message: e.to_string(),
    })?;
    let study = root
        .get("study")
        .and_then(|v| v.as_table())
        .ok_or_else(|| err(path, "study", "missing [study] table"))?;
    for k in study.keys() {
        if ![
            "circuit", "method", "outputs", "samples", "seed", "threads", "fixed", "design",
        ]
        .contains(&k.as_str())
        {
            return Err(err(path, &format!("study.{k}"), "unknown field"));
        }
    }
    let circuit_rel = study
        .get("circuit")
        .and_then(|v| v.as_str())
        .ok_or_else(|| err(path, "study.circuit", "missing"))?;
    let circuit_path = path.parent().unwrap_or(Path::new(".")).join(circuit_rel);
    let method = match study.get("method").and_then(|v| v.as_str()) {
        Some("grid") => Method::Grid,
        Some("one-at-a-time") | None => Method::OneAtATime,
        Some("monte-carlo") => Method::MonteCarlo,
        Some(o) => {
            return Err(err(
                path,
                "study.method",
                format!("'{o}' (known: grid, one-at-a-time, monte-carlo)"),
            ))
        }
    };
    let outputs = match study.get("outputs") {
        Some(toml::Value::Array(a)) => a
            .iter()
            .map(|v| {
                let s = v
                    .as_str()
                    .ok_or_else(|| err(path, "study.outputs", "entries are strings 'column:stat'"))?;
                let (c, st) = s.rsplit_once(':').unwrap_or((s, "final"));
                if !["min", "max", "final", "mean", "metric"].contains(&st) {
                    return Err(err(
                        path,
                        "study.outputs",
                        format!("'{s}': the statistic is min, max, final, mean or metric"),
                    ));
                }
                Ok(OutputSpec {
                    column: c.to_string(),
                    stat: st.to_string(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?,
        _ => return Err(err(path, "study.outputs", "missing: a list of 'column:stat'")),
    };
    let num = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    let samples = study
        .get("samples")
        .and_then(|v| v.as_integer())
        .unwrap_or(32)
        .max(1) as usize;
    let seed = study.get("seed").and_then(|v| v.as_integer()).unwrap_or(1) as u64;
    let threads = study
        .get("threads")
        .and_then(|v| v.as_integer())
        .map(|t| t.max(1) as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let mut parameters = Vec::new();
    if let Some(toml::Value::Array(a)) = root.get("parameter") {
        for (i, v) in a.iter().enumerate() {
            let t = v
                .as_table()
                .ok_or_else(|| err(path, &format!("parameter[{i}]"), "expected a table"))?;
            let name = t
                .get("name")
                .and_then(|v| v.as_str())
                .ok_or_else(|| err(path, &format!("parameter[{i}].name"), "missing"))?
                .to_string();
            let place = format!("parameter '{name}'");
            for k in t.keys() {
                if !["name", "nominal", "low", "high", "values", "also", "offsets"].contains(&k.as_str()) {
                    return Err(err(path, &format!("{place}.{k}"), "unknown field"));
                }
            }
            let get = |k: &str| t.get(k).and_then(num);
            let values: Vec<f64> = match t.get("values") {
                Some(toml::Value::Array(a)) => a.iter().filter_map(num).collect(),
                _ => Vec::new(),
            };
            let nominal = get("nominal").ok_or_else(|| err(path, &format!("{place}.nominal"), "missing"))?;
            let low = get("low").unwrap_or(nominal);
            let high = get("high").unwrap_or(nominal);
            if !(low <= nominal && nominal <= high) {
                return Err(err(
                    path,
                    &place,
                    format!("need low <= nominal <= high, got {low}, {nominal}, {high}"),
                ));
            }
            if method == Method::Grid && values.is_empty() && low == high {
                return Err(err(
                    path,
                    &format!("{place}.values"),
                    "a grid needs values (or low and high)",
                ));
            }
            let values = if values.is_empty() {
                vec![low, nominal, high]
            } else {
                values
            };
            let strings = |k: &str| -> Result<Vec<String>, CircuitError> {
                match t.get(k) {
                    None => Ok(Vec::new()),
                    Some(toml::Value::Array(a)) => a
                        .iter()
                        .map(|v| {
                            v.as_str()
                                .map(String::from)
                                .ok_or_else(|| err(path, &format!("{place}.{k}"), "expected field names"))
                        })
                        .collect(),
                    Some(_) => Err(err(
                        path,
                        &format!("{place}.{k}"),
                        "expected a list of field names",
                    )),
                }
            };
            let also_names = strings("also")?;
            let offsets: Vec<f64> = match t.get("offsets") {
                Some(toml::Value::Array(a)) => a.iter().filter_map(num).collect(),
                None => vec![0.0; also_names.len()],
                Some(_) => {
                    return Err(err(
                        path,
                        &format!("{place}.offsets"),
                        "expected a list of numbers",
                    ))
                }
            };
            if offsets.len() != also_names.len() {
                return Err(err(
                    path,
                    &format!("{place}.offsets"),
                    format!(
                        "{} offsets for {} fields in 'also'",
                        offsets.len(),
                        also_names.len()
                    ),
                ));
            }
            parameters.push(Parameter {
                name,
                nominal,
                low,
                high,
                values,
                also: also_names.into_iter().zip(offsets).collect(),
            });
        }
    }
    if parameters.is_empty() {
        return Err(err(path, "parameter", "no [[parameter]] to vary"));
    }
    // try the nominal circuit with every parameter set, so a bad key fails before any run
    let text = std::fs::read_to_string(&circuit_path).map_err(|e| CircuitError::Io {
        file: circuit_path.clone(),
        source: e,
    })?;
    let fixed: BTreeMap<String, f64> = match study.get("fixed") {
        None => BTreeMap::new(),
        Some(toml::Value::Table(t)) => {
            let mut m = BTreeMap::new();
            for (k, v) in t {
                let x = num(v).ok_or_else(|| err(path, &format!("study.fixed.{k}"), "expected a number"))?;
                m.insert(k.clone(), x);
            }
            m
        }
        Some(_) => {
            return Err(err(
                path,
                "study.fixed",
                "expected a table \"name.field\" = value",
            ))
        }
    };
    let design = match study.get("design") {
        None => None,
        Some(toml::Value::Table(t)) => {
            let place = "study.design";
            if method != Method::Grid {
                return Err(err(path, place, "a design point needs method = \"grid\""));
            }
            let get = |k: &str| {
                t.get(k)
                    .and_then(|v| v.as_str())
                    .ok_or_else(|| err(path, &format!("{place}.{k}"), "missing"))
            };
            let along_name = get("along")?;
            let along = parameters
                .iter()
                .position(|p| p.name == along_name)
                .ok_or_else(|| {
                    err(
                        path,
                        &format!("{place}.along"),
                        format!("'{along_name}' is not a [[parameter]] of the study"),
                    )
                })?;
            let out_name = get("output")?;
            let output = outputs
                .iter()
                .position(|o| o.label() == out_name)
                .ok_or_else(|| {
                    err(
                        path,
                        &format!("{place}.output"),
                        format!("'{out_name}' is not one of the study's outputs"),
                    )
                })?;
            let limit = t
                .get("limit")
                .and_then(num)
                .ok_or_else(|| err(path, &format!("{place}.limit"), "missing (a number)"))?;
            for k in t.keys() {
                if !["along", "output", "limit"].contains(&k.as_str()) {
                    return Err(err(path, &format!("{place}.{k}"), "unknown field"));
                }
            }
            Some(Design { along, output, limit })
        }
        Some(_) => return Err(err(path, "study.design", "expected a table")),
    };
    let mut nominal: BTreeMap<String, f64> = parameters.iter().flat_map(|p| p.overrides(p.nominal)).collect();
    nominal.extend(fixed.iter().map(|(k, v)| (k.clone(), *v)));
    let c = circuit::parse(&text, &circuit_path, &nominal)?;
    let cols = super::run::columns(&c.system);
    for o in &outputs {
        if o.stat == "metric" {
            if !c.report.metrics.iter().any(|m| m.name == o.column) {
                return Err(err(
                    path,
                    "study.outputs",
                    format!("the circuit has no [[metric]] '{}'", o.column),
                ));
            }
        } else if !cols.contains(&o.column) {
            return Err(err(
                path,
                "study.outputs",
                format!("the circuit has no output '{}'", o.column),
            ));
        }
    }
    Ok(Study {
        file: path.into(),
        circuit: circuit_path,
        method,
        parameters,
        outputs,
        samples,
        seed,
        threads,
        fixed,
        design,
    })
}

/// The parameter sets of a study, in run order.
pub fn design(study: &Study) -> Vec<Vec<f64>> {
    let nominal: Vec<f64> = study.parameters.iter().map(|p| p.nominal).collect();
    match study.method {
        Method::Grid => {
            let mut sets = vec![Vec::new()];
            for p in &study.parameters {
                let mut next = Vec::new();
                for s in &sets {
                    for v in &p.values {
                        let mut t = s.clone();
                        t.push(*v);
                        next.push(t);
                    }
                }
                sets = next;
            }
            sets
        }
        Method::OneAtATime => {
            let mut sets = vec![nominal.clone()];
            for (k, p) in study.parameters.iter().enumerate() {
                for v in [p.low, p.high] {
                    let mut s = nominal.clone();
                    s[k] = v;
                    sets.push(s);
                }
            }
            sets
        }
        Method::MonteCarlo => {
            let mut rng = crate::rng::SplitMix64(study.seed);
            (0..study.samples)
                .map(|_| {
                    study
                        .parameters
                        .iter()
                        .map(|p| p.low + (p.high - p.low) * rng.uniform())
                        .collect()
                })
                .collect()
        }
    }
}

/// Run every parameter set on `threads` threads. A failed run is recorded, not fatal.
pub fn run_study(
    study: &Study,
    mut progress: impl FnMut(usize, usize) + Send,
) -> Result<Vec<StudyRun>, CircuitError> {
    let text = std::fs::read_to_string(&study.circuit).map_err(|e| CircuitError::Io {
        file: study.circuit.clone(),
        source: e,
    })?;
    let sets = design(study);
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<StudyRun>>> = Mutex::new(vec![None; sets.len()]);
    let done = AtomicUsize::new(0);
    let progress = Mutex::new(&mut progress);
    // one setting for all the runs (each run's own guard would restore it under the others)
    let _sequential = super::run::SequentialLinearAlgebra::new();
    std::thread::scope(|scope| {
        for _ in 0..study.threads.min(sets.len()).max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= sets.len() {
                    break;
                }
                let overrides = study.overrides(&sets[i]);
                let r = match circuit::parse(&text, &study.circuit, &overrides) {
                    Err(e) => StudyRun {
                        values: sets[i].clone(),
                        outputs: vec![f64::NAN; study.outputs.len()],
                        energy_residual_relative: f64::NAN,
                        wall_time_s: 0.0,
                        error: Some(e.to_string()),
                    },
                    Ok(mut c) => {
                        // the runs already share the cores
                        let res = super::partition::run_circuit(&mut c, 1, |_| {});
                        StudyRun {
                            values: sets[i].clone(),
                            outputs: study.outputs.iter().map(|o| o.value(&res, &c.report)).collect(),
                            energy_residual_relative: res.ledger.energy_residual_relative,
                            wall_time_s: res.wall_time_s,
                            error: res.error.map(|e| e.to_string()),
                        }
                    }
                };
                if let Ok(mut g) = results.lock() {
                    g[i] = Some(r);
                }
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Ok(mut p) = progress.lock() {
                    (*p)(d, sets.len());
                }
            });
        }
    });
    Ok(results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .flatten()
        .collect())
}

/// Write `sweep.csv`, `sweep.json` and (one-at-a-time) `tornado.png`/`.svg` into `out`.
pub fn write(out: &Path, study: &Study, runs: &[StudyRun]) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut files = Vec::new();
    let csv = out.join("sweep.csv");
    let mut text = String::from("run");
    for p in &study.parameters {
        text += &format!(",{}", p.name);
    }
    for o in &study.outputs {
        text += &format!(",{}", o.label());
    }
    text += ",energy_residual_relative,wall_time_s,error\n";
    for (i, r) in runs.iter().enumerate() {
        text += &i.to_string();
        for v in r.values.iter().chain(&r.outputs) {
            text += &format!(",{v:.10e}");
        }
        text += &format!(
            ",{:.3e},{:.4},{}\n",
            r.energy_residual_relative,
            r.wall_time_s,
            r.error.as_deref().unwrap_or("").replace([',', '\n'], ";")
        );
    }
    crate::io::write_string_atomic(&csv, &text).map_err(|e| format!("{}: {e}", csv.display()))?;
    files.push(csv);
    let mut sensitivities = Vec::new();
    if study.method == Method::OneAtATime && !runs.is_empty() {
        for (oi, o) in study.outputs.iter().enumerate() {
            let base = runs[0].outputs[oi];
            let mut bars = Vec::new();
            for (k, p) in study.parameters.iter().enumerate() {
                let lo = runs.get(1 + 2 * k).map_or(f64::NAN, |r| r.outputs[oi] - base);
                let hi = runs.get(2 + 2 * k).map_or(f64::NAN, |r| r.outputs[oi] - base);
                bars.push((p.name.clone(), lo, hi));
            }
            bars.sort_by(|a, b| (b.1.abs().max(b.2.abs())).total_cmp(&a.1.abs().max(a.2.abs())));
            sensitivities.push(serde_json::json!({
                "output": o.label(),
                "nominal": base,
                "ranking": bars.iter().map(|(n, l, h)| serde_json::json!({"parameter": n, "low_delta": l, "high_delta": h})).collect::<Vec<_>>(),
            }));
            let name = format!("tornado_{}", oi);
            let written = crate::plot::tornado(
                &out.join(name),
                &format!("{} (nominal {base:.4})", o.label()),
                &bars,
            )
            .map_err(|e| e.to_string())?;
            files.extend(written);
        }
    }
    let design = design_points(study, runs);
    if let Some(d) = &study.design {
        let others: Vec<&Parameter> = study
            .parameters
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != d.along)
            .map(|(_, p)| p)
            .collect();
        let along = &study.parameters[d.along].name;
        let mut text = String::new();
        for p in &others {
            text += &format!("{},", p.name);
        }
        text += &format!("required {along},at_grid_start");
        for o in &study.outputs {
            text += &format!(",{}", o.label());
        }
        text += "\n";
        for pt in &design {
            for v in &pt.others {
                text += &format!("{v:.10e},");
            }
            text += &format!("{:.10e},{}", pt.required, pt.at_grid_start);
            for v in &pt.outputs {
                text += &format!(",{v:.10e}");
            }
            text += "\n";
        }
        let f = out.join("design.csv");
        crate::io::write_string_atomic(&f, &text).map_err(|e| format!("{}: {e}", f.display()))?;
        files.push(f);
        if let Some(x) = others.first() {
            let xs = |vals: &dyn Fn(&DesignPoint) -> f64| -> Vec<(f64, f64)> {
                let mut v: Vec<(f64, f64)> = design
                    .iter()
                    .map(|pt| (pt.others[0], vals(pt)))
                    .filter(|p| p.1.is_finite())
                    .collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                v
            };
            let limit_label = format!("{} <= {}", study.outputs[d.output].label(), d.limit);
            let mut charts = vec![(
                "design_required".to_string(),
                format!("Smallest {along} with {limit_label}"),
                along.clone(),
                xs(&|pt: &DesignPoint| pt.required),
            )];
            for (k, o) in study.outputs.iter().enumerate() {
                if k != d.output {
                    charts.push((
                        format!("design_output_{k}"),
                        format!("{} at the design point ({limit_label})", o.label()),
                        o.label(),
                        xs(&|pt: &DesignPoint| pt.outputs[k]),
                    ));
                }
            }
            for (name, title, y_label, points) in charts {
                let chart = crate::plot::LineChart {
                    title,
                    x_label: x.name.clone(),
                    y_label: y_label.clone(),
                    series: vec![crate::plot::Series {
                        label: y_label,
                        points,
                        markers: false,
                        color: None,
                    }],
                    log_x: false,
                };
                files.extend(chart.write(&out.join(name)).map_err(|e| e.to_string())?);
            }
        }
    }
    let json = out.join("sweep.json");
    let body = serde_json::json!({
        "study": study.file.display().to_string(),
        "circuit": study.circuit.display().to_string(),
        "runs": runs.len(),
        "failed": runs.iter().filter(|r| r.error.is_some()).count(),
        "worst_energy_residual_relative": runs.iter().map(|r| r.energy_residual_relative).fold(0.0, f64::max),
        "sensitivities": sensitivities,
        "design": design.iter().map(|pt| serde_json::json!({
            "others": pt.others, "required": pt.required, "at_grid_start": pt.at_grid_start, "outputs": pt.outputs,
        })).collect::<Vec<_>>(),
    });
    crate::io::write_string_atomic(
        &json,
        &serde_json::to_string_pretty(&body).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("{}: {e}", json.display()))?;
    files.push(json);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parameter(name: &str, values: &[f64]) -> Parameter {
        Parameter {
            name: name.into(),
            nominal: values[0],
            low: values[0],
            high: values[values.len() - 1],
            values: values.to_vec(),
            also: Vec::new(),
        }
    }

    /// Exact: with outputs linear in the searched parameter between grid values, the design
    /// point is where the line crosses the limit, and the other outputs follow the same weight.
    #[test]
    fn design_points_interpolate_where_the_output_crosses_its_limit() {
        let study = Study {
            file: "s.toml".into(),
            circuit: "c.toml".into(),
            method: Method::Grid,
            parameters: vec![
                parameter("size", &[0.5, 1.0, 2.0]),
                parameter("amb", &[280.0, 300.0]),
            ],
            outputs: vec![
                OutputSpec {
                    column: "hot".into(),
                    stat: "metric".into(),
                },
                OutputSpec {
                    column: "power".into(),
                    stat: "metric".into(),
                },
            ],
            samples: 0,
            seed: 1,
            threads: 1,
            fixed: BTreeMap::new(),
            design: Some(Design {
                along: 0,
                output: 0,
                limit: 350.0,
            }),
        };
        let run = |size: f64, amb: f64, hot: f64, power: f64| StudyRun {
            values: vec![size, amb],
            outputs: vec![hot, power],
            energy_residual_relative: 0.0,
            wall_time_s: 0.0,
            error: None,
        };
        let runs = vec![
            // 280 K: already below the limit at the smallest size
            run(0.5, 280.0, 340.0, 1000.0),
            run(1.0, 280.0, 330.0, 1200.0),
            run(2.0, 280.0, 320.0, 1300.0),
            // 300 K: crosses between 1.0 (360 K) and 2.0 (340 K): size 1.5, power halfway
            run(0.5, 300.0, 380.0, 900.0),
            run(2.0, 300.0, 340.0, 1500.0),
            run(1.0, 300.0, 360.0, 1100.0),
        ];
        let pts = design_points(&study, &runs);
        assert_eq!(pts.len(), 2);
        assert_eq!(pts[0].others, vec![280.0]);
        assert!(pts[0].at_grid_start && pts[0].required == 0.5);
        assert_eq!(pts[1].others, vec![300.0]);
        assert!(!pts[1].at_grid_start);
        assert!((pts[1].required - 1.5).abs() < 1e-12, "{}", pts[1].required);
        assert!((pts[1].outputs[1] - 1300.0).abs() < 1e-9);
        // a limit no grid value meets: NaN, not an extrapolation
        let strict = Study {
            design: Some(Design {
                along: 0,
                output: 0,
                limit: 300.0,
            }),
            ..study
        };
        assert!(design_points(&strict, &runs).iter().all(|p| p.required.is_nan()));
    }
}
