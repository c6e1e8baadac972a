//! The circuit file (`lumpkit simulate CIRCUIT.toml`): a TOML description of a network, read
//! and validated into a [`System`] and [`RunSettings`].
//!
//! ```toml
//! [circuit]
//! name = "rc"
//! fluid = "hlp32"                 # hlp32 | mil-prf-83282 | mil-prf-5606
//!
//! [simulation]
//! until_s = 100.0
//! output_interval_s = 1.0
//! rtol = 1e-6                     # numerical settings have defaults
//! # atol_temperature_k = 1e-5, atol_pressure_pa = 1.0, max_step_s, max_order = 5,
//! # newton_tolerance = max(10 eps/rtol, min(sqrt(rtol), 0.03)): the remaining Newton error
//! #   accepted, as a share of the local error that fails a step (at least 10 eps/rtol; the
//! #   steady start's Newton takes it too)
//! initial = "given"               # or "steady"
//!
//! [[signal]]                      # inputs and controls (signal.rs)
//! name = "speed"
//! type = "table"                  # constant | table | csv | sine | gain | sum | product | abs | max | min | rate | measure | duty-cycle | pid | threshold
//! time_s = [0, 10]
//! values = [0, 300]
//!
//! [[lump]]                        # fluid nodes
//! name = "tank1"
//! type = "tank"                   # tank | open-tank | imposed | plenum | junction | accumulator
//! volume_m3 = 1e-3
//! pressure_pa = 2e5
//! temperature_k = 300
//!
//! [[node]]                        # thermal nodes
//! name = "wall"
//! type = "diffusion"              # diffusion | arithmetic | boundary
//! capacitance_j_per_k = 500
//! temperature_k = 300
//!
//! [[component]]                   # everything that moves mass, energy or heat
//! name = "wall-film"
//! type = "tie"
//! lump = "tank1"
//! node = "wall"
//! ua_w_per_k = 20
//!
//! [[plot]]
//! name = "temperatures"
//! variables = ["tank1.temperature_k", "wall.temperature_k"]
//! ```
//!
//! Every physical quantity is named with its SI unit and may be written as a number or as a
//! string with a unit (`pressure_pa = "3250 psi"`); a parameter that may vary names a signal
//! instead (`speed_rad_per_s = "speed"`). Physical parameters have no defaults: a missing one is
//! an error naming the component and field. Names are unique across lumps, nodes, components
//! and signals. Paths are `lumpkit` components with `from`/`to` ports; every lump and node must
//! be connected, and a path may not connect a lump to itself.

use super::bdf::BdfSettings;
use super::components::balance_flow::BalanceFlow;
use super::components::check_valve::CheckValve;
use super::components::conductor::Conductor;
use super::components::convection::{Convection, ConvectionLaw, Surface};
use super::components::cooler::Cooler;
use super::components::cylinder::Cylinder;
use super::components::flow_source::{FlowSource, SetFlow};
use super::components::heater::Heater;
use super::components::orifice::Orifice;
use super::components::pump::{CaseHeat, Compensator, Leakage, Pump, TorqueLoss};
use super::components::radiation::Radiation;
use super::components::relief_valve::ReliefValve;
use super::components::stube::{Stube, TubeGeometry};
use super::components::tie::{Tie, TieLaw};
use super::components::tube::Tube;
use super::fluid::{Fluid, LinearLiquid};
use super::port::Port;
use super::run::{Initial, RunSettings};
use super::signal::{Interpolation, Measure, Signal, SignalKind, Source};
use super::system::{
    Capacitance, CapacitanceTable, Component, FluidKind, FluidNode, NetworkSettings, System, ThermalKind,
    ThermalNode, VolumeLaw,
};
use crate::units::{self, Dimension};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A bad circuit file: names the file and the field.
#[derive(Debug, thiserror::Error)]
pub enum CircuitError {
    /// Cannot read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// File.
        file: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax (with line and column).
    #[error("{file}: {message}")]
    Parse {
        /// File.
        file: PathBuf,
        /// Message.
        message: String,
    },
    /// A bad or missing field.
    #[error("{file}: {place}: {message}")]
    Field {
        /// File.
        file: PathBuf,
        /// Where: `component 'pump' (pump).displacement_m3_per_rev`.
        place: String,
        /// What is wrong.
        message: String,
    },
}

/// A plot the circuit asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotRequest {
    /// File stem.
    pub name: String,
    /// Title.
    pub title: String,
    /// Output columns.
    pub variables: Vec<String>,
    /// Time window (s, simulation time), `None` for the whole run.
    pub window_s: Option<(f64, f64)>,
    /// The x axis shows `t − time_origin_s` (s), e.g. time from liftoff.
    pub time_origin_s: f64,
    /// x-axis label.
    pub x_label: String,
    /// Display unit of the y axis (converted at this edge only), with its name.
    pub unit: Option<(String, crate::units::Unit)>,
}

/// What a metric computes over its window of the output rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricKind {
    /// Largest value.
    Max,
    /// Smallest value.
    Min,
    /// Time average (trapezoidal).
    Mean,
    /// Value at the window end.
    Final,
    /// Largest |value − reference|.
    MaxAbsDeviation,
    /// Largest value minus the value at the window start.
    Rise,
}

/// A named figure of a run (`[[metric]]`): the report prints it, the JSON summary carries it,
/// golden-run tests compare it.
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    /// Name.
    pub name: String,
    /// Output column (or a pattern: `*.temperature_k` is every fluid lump).
    pub variable: String,
    /// The columns it covers (the pattern expanded over the fluid lumps); a metric over several
    /// takes the largest of their values (the smallest for `min`).
    pub variables: Vec<String>,
    /// Kind.
    pub kind: MetricKind,
    /// Window (s).
    pub from_s: f64,
    /// Window end (s).
    pub to_s: f64,
    /// Reference for `max-abs-deviation`.
    pub reference: f64,
    /// Acceptance limit: the report marks the metric as failing above it.
    pub limit_max: Option<f64>,
    /// Acceptance limit below.
    pub limit_min: Option<f64>,
    /// What it shows (one sentence for the report).
    pub description: String,
}

/// What the Markdown report adds to the run figures (`[report]`, `[[metric]]`).
#[derive(Debug, Clone, Default)]
pub struct ReportSpec {
    /// Service temperature range of the fluid (K): the report sets every fluid lump's extremes
    /// against it.
    pub allowed_temperature_k: Option<(f64, f64)>,
    /// Names of the fluid lumps (those with a temperature of their own).
    pub fluid_lumps: Vec<String>,
    /// Metrics.
    pub metrics: Vec<Metric>,
    /// Free Markdown appended to the report (`notes`).
    pub notes: String,
}

/// A loaded circuit.
pub struct Circuit {
    /// Name.
    pub name: String,
    /// The file.
    pub file: PathBuf,
    /// The network.
    pub system: System,
    /// Run settings.
    pub run: RunSettings,
    /// Plots.
    pub plots: Vec<PlotRequest>,
    /// Report contents.
    pub report: ReportSpec,
    /// The file's tables after its includes and overrides were applied (what
    /// [`super::partition`] splits into independent subnetworks).
    pub source: toml::Table,
}

struct Names {
    lumps: HashMap<String, usize>,
    nodes: HashMap<String, usize>,
    signals: HashMap<String, usize>,
}

/// One table of the file (a component, lump, node or signal) with its place for messages.
struct Fields<'a> {
    file: &'a Path,
    place: String,
    table: &'a toml::Table,
    used: BTreeSet<String>,
}

impl<'a> Fields<'a> {
    fn new(file: &'a Path, place: String, table: &'a toml::Table) -> Self {
        let mut used = BTreeSet::new();
        used.insert("name".to_string());
        used.insert("type".to_string());
        Self {
            file,
            place,
            table,
            used,
        }
    }

    fn err(&self, field: &str, message: impl Into<String>) -> CircuitError {
        CircuitError::Field {
            file: self.file.to_path_buf(),
            place: if field.is_empty() {
                self.place.clone()
            } else {
                format!("{}.{field}", self.place)
            },
            message: message.into(),
        }
    }

    fn has(&self, key: &str) -> bool {
        self.table.contains_key(key)
    }

    fn raw(&mut self, key: &str) -> Option<&'a toml::Value> {
        self.used.insert(key.to_string());
        self.table.get(key)
    }

    fn quantity_of(&self, key: &str, v: &toml::Value, dim: Dimension) -> Result<f64, CircuitError> {
        match v {
            toml::Value::Float(x) => Ok(*x),
            toml::Value::Integer(i) => Ok(*i as f64),
            toml::Value::String(s) => {
                units::parse_quantity(s, dim).map_err(|e| self.err(key, format!("'{s}': {e}")))
            }
            other => Err(self.err(
                key,
                format!("expected a number (or a string with a unit), got {other}"),
            )),
        }
    }

    fn opt(&mut self, key: &str, dim: Dimension) -> Result<Option<f64>, CircuitError> {
        match self.raw(key) {
            None => Ok(None),
            Some(v) => {
                let x = self.quantity_of(key, v, dim)?;
                if !x.is_finite() {
                    return Err(self.err(key, format!("must be finite, got {x}")));
                }
                Ok(Some(x))
            }
        }
    }

    fn req(&mut self, key: &str, dim: Dimension) -> Result<f64, CircuitError> {
        self.opt(key, dim)?
            .ok_or_else(|| self.err(key, "missing (physical parameters have no default)"))
    }

    fn positive(&mut self, key: &str, dim: Dimension) -> Result<f64, CircuitError> {
        let x = self.req(key, dim)?;
        if !(x > 0.0) {
            return Err(self.err(key, format!("must be > 0, got {x}")));
        }
        Ok(x)
    }

    fn non_negative(&mut self, key: &str, dim: Dimension, default: Option<f64>) -> Result<f64, CircuitError> {
        let x = match default {
            Some(d) => self.opt(key, dim)?.unwrap_or(d),
            None => self.req(key, dim)?,
        };
        if !(x >= 0.0) {
            return Err(self.err(key, format!("must be >= 0, got {x}")));
        }
        Ok(x)
    }

    fn string(&mut self, key: &str) -> Result<Option<String>, CircuitError> {
        match self.raw(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.clone())),
            Some(other) => Err(self.err(key, format!("expected a string, got {other}"))),
        }
    }

    /// An efficiency: in (0, 1].
    fn efficiency(&mut self, key: &str) -> Result<f64, CircuitError> {
        let e = self.positive(key, Dimension::NONE)?;
        if e > 1.0 {
            return Err(self.err(key, format!("must be <= 1, got {e}")));
        }
        Ok(e)
    }

    fn bool(&mut self, key: &str) -> Result<Option<bool>, CircuitError> {
        match self.raw(key) {
            None => Ok(None),
            Some(toml::Value::Boolean(b)) => Ok(Some(*b)),
            Some(other) => Err(self.err(key, format!("expected true or false, got {other}"))),
        }
    }

    fn req_string(&mut self, key: &str) -> Result<String, CircuitError> {
        self.string(key)?.ok_or_else(|| self.err(key, "missing"))
    }

    fn array(&mut self, key: &str, dim: Dimension) -> Result<Vec<f64>, CircuitError> {
        match self.raw(key) {
            Some(toml::Value::Array(a)) => a.iter().map(|v| self.quantity_of(key, v, dim)).collect(),
            Some(other) => Err(self.err(key, format!("expected an array, got {other}"))),
            None => Err(self.err(key, "missing")),
        }
    }

    /// A number, a quantity string, or a signal name.
    fn source(&mut self, key: &str, dim: Dimension, names: &Names) -> Result<Option<Source>, CircuitError> {
        match self.raw(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => {
                if let Some(&k) = names.signals.get(s) {
                    return Ok(Some(Source::Signal(k)));
                }
                match units::parse_quantity(s, dim) {
                    Ok(x) => Ok(Some(Source::Value(x))),
                    Err(e) => Err(self.err(
                        key,
                        format!("'{s}' is neither a signal defined above nor a quantity ({e})"),
                    )),
                }
            }
            Some(v) => Ok(Some(Source::Value(self.quantity_of(key, v, dim)?))),
        }
    }

    fn req_source(&mut self, key: &str, dim: Dimension, names: &Names) -> Result<Source, CircuitError> {
        self.source(key, dim, names)?
            .ok_or_else(|| self.err(key, "missing (physical parameters have no default)"))
    }

    /// A required source that, when a number, must be > 0 (a signal is checked when run).
    fn positive_source(&mut self, key: &str, dim: Dimension, names: &Names) -> Result<Source, CircuitError> {
        let s = self.req_source(key, dim, names)?;
        if let Source::Value(x) = s {
            if !(x > 0.0) {
                return Err(self.err(key, format!("must be > 0, got {x}")));
            }
        }
        Ok(s)
    }

    /// One lump name or a list of them.
    fn lumps(&mut self, key: &str, names: &Names) -> Result<Vec<usize>, CircuitError> {
        match self.raw(key) {
            Some(toml::Value::Array(a)) if !a.is_empty() => {
                let a = a.clone();
                a.iter()
                    .enumerate()
                    .map(|(i, v)| {
                        let s = v
                            .as_str()
                            .ok_or_else(|| self.err(&format!("{key}[{i}]"), "expected a lump name"))?;
                        names.lumps.get(s).copied().ok_or_else(|| {
                            self.err(&format!("{key}[{i}]"), format!("dangling port: no lump '{s}'"))
                        })
                    })
                    .collect()
            }
            Some(toml::Value::Array(_)) => Err(self.err(key, "an empty list")),
            _ => Ok(vec![self.lump(key, names)?]),
        }
    }

    fn lump(&mut self, key: &str, names: &Names) -> Result<usize, CircuitError> {
        let s = self.req_string(key)?;
        names.lumps.get(&s).copied().ok_or_else(|| {
            if names.nodes.contains_key(&s) {
                self.err(
                    key,
                    format!("'{s}' is a thermal node; this port takes a fluid lump"),
                )
            } else {
                self.err(key, format!("dangling port: no lump '{s}'"))
            }
        })
    }

    fn opt_lump(&mut self, key: &str, names: &Names) -> Result<Option<usize>, CircuitError> {
        if self.has(key) {
            Ok(Some(self.lump(key, names)?))
        } else {
            self.used.insert(key.into());
            Ok(None)
        }
    }

    fn node(&mut self, key: &str, names: &Names) -> Result<usize, CircuitError> {
        let s = self.req_string(key)?;
        names.nodes.get(&s).copied().ok_or_else(|| {
            if names.lumps.contains_key(&s) {
                self.err(
                    key,
                    format!("'{s}' is a fluid lump; this port takes a thermal node"),
                )
            } else {
                self.err(key, format!("dangling port: no thermal node '{s}'"))
            }
        })
    }

    fn port(&mut self, key: &str, names: &Names) -> Result<Port, CircuitError> {
        let s = self.req_string(key)?;
        if let Some(&i) = names.lumps.get(&s) {
            return Ok(Port::Fluid(i));
        }
        if let Some(&j) = names.nodes.get(&s) {
            return Ok(Port::Thermal(j));
        }
        Err(self.err(key, format!("dangling port: no lump or node '{s}'")))
    }

    fn signal(&mut self, key: &str, names: &Names) -> Result<usize, CircuitError> {
        let s = self.req_string(key)?;
        names
            .signals
            .get(&s)
            .copied()
            .ok_or_else(|| self.err(key, format!("no signal '{s}' defined above this one")))
    }

    fn finish(self) -> Result<(), CircuitError> {
        for k in self.table.keys() {
            if !self.used.contains(k) {
                return Err(self.err(k, "unknown field"));
            }
        }
        Ok(())
    }
}

fn tables<'a>(root: &'a toml::Table, key: &str, file: &Path) -> Result<Vec<&'a toml::Table>, CircuitError> {
    match root.get(key) {
        None => Ok(Vec::new()),
        Some(toml::Value::Array(a)) => a
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v.as_table().ok_or_else(|| CircuitError::Field {
                    file: file.into(),
                    place: format!("{key}[{i}]"),
                    message: "expected a table ([[...]])".into(),
                })
            })
            .collect(),
        Some(_) => Err(CircuitError::Field {
            file: file.into(),
            place: key.into(),
            message: format!("expected an array of tables ([[{key}]])"),
        }),
    }
}

fn name_type(t: &toml::Table, kind: &str, i: usize, file: &Path) -> Result<(String, String), CircuitError> {
    let name = t
        .get("name")
        .and_then(|v| v.as_str())
        .ok_or_else(|| CircuitError::Field {
            file: file.into(),
            place: format!("{kind}[{i}].name"),
            message: "missing".into(),
        })?;
    let ty = t
        .get("type")
        .and_then(|v| v.as_str())
        .ok_or_else(|| CircuitError::Field {
            file: file.into(),
            place: format!("{kind} '{name}'.type"),
            message: "missing".into(),
        })?;
    Ok((name.to_string(), ty.to_string()))
}

/// Component types known to the circuit reader.
pub const COMPONENT_TYPES: &[&str] = &[
    "conductor",
    "pipe-wall",
    "radiation",
    "convection",
    "tie",
    "heater",
    "stube",
    "tube",
    "orifice",
    "mass-flow",
    "volume-flow",
    "check-valve",
    "relief-valve",
    "balance-flow",
    "pump",
    "cylinder",
    "cooler",
    "lump-file",
    "effective-mass",
];

/// `name.state.tie`, or `name.state.tie<i>` when the mass is shared by several lumps.
fn tie_name(name: &str, state: &str, i: usize, n: usize) -> String {
    if n == 1 {
        format!("{name}.{state}.tie")
    } else {
        format!("{name}.{state}.tie{i}")
    }
}

/// Expansion of a `lump-file` or `effective-mass` component into thermal nodes, conductors and
/// ties (a multi-node component enters a circuit by reference to its file).
struct LumpFileExpansion<'a> {
    names: &'a mut Names,
    thermal_nodes: &'a mut Vec<ThermalNode>,
    signals: &'a mut Vec<Signal>,
    base: &'a Path,
}

impl LumpFileExpansion<'_> {
    fn add_node(
        &mut self,
        f: &Fields,
        name: String,
        c: f64,
        shape: Option<&[(f64, f64)]>,
        t0: f64,
    ) -> Result<usize, CircuitError> {
        if self.names.nodes.contains_key(&name) || self.names.lumps.contains_key(&name) {
            return Err(f.err("", format!("the node '{name}' it creates already exists")));
        }
        if !(c > 0.0) {
            return Err(f.err("file", format!("node '{name}': capacitance {c} J/K must be > 0")));
        }
        let cap = match shape {
            None => Capacitance::constant(c),
            Some(pts) => Capacitance::table(
                CapacitanceTable::new(
                    pts.iter().map(|p| p.0).collect(),
                    pts.iter().map(|p| c * p.1).collect(),
                )
                .map_err(|e| f.err("file", format!("node '{name}': {e}")))?,
            ),
        };
        self.thermal_nodes.push(ThermalNode {
            name: name.clone(),
            kind: ThermalKind::Diffusion(cap),
            initial_k: t0,
            first_state: 0,
        });
        let j = self.thermal_nodes.len() - 1;
        self.names.nodes.insert(name, j);
        Ok(j)
    }

    fn add_arithmetic(&mut self, f: &Fields, name: String, t0: f64) -> Result<usize, CircuitError> {
        if self.names.nodes.contains_key(&name) || self.names.lumps.contains_key(&name) {
            return Err(f.err("", format!("the node '{name}' it creates already exists")));
        }
        self.thermal_nodes.push(ThermalNode {
            name: name.clone(),
            kind: ThermalKind::Arithmetic,
            initial_k: t0,
            first_state: 0,
        });
        let j = self.thermal_nodes.len() - 1;
        self.names.nodes.insert(name, j);
        Ok(j)
    }

    fn expand(
        &mut self,
        f: &mut Fields,
        name: &str,
        ty: &str,
    ) -> Result<Vec<Box<dyn Component>>, CircuitError> {
        let rel = f.req_string("file")?;
        let path = self.base.join(&rel);
        // a whole lump file (from `reduce`), or for `effective-mass` also a fit fragment
        let is_fragment = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .is_some_and(|t| t.contains_key("fragment"));
        let (lf, effective) = if is_fragment && ty == "effective-mass" {
            let fr = crate::lumpfile::LumpFragment::read(&path).map_err(|e| f.err("file", e.to_string()))?;
            (None, fr.effective_mass)
        } else {
            let lf = crate::lumpfile::LumpFile::read(&path).map_err(|e| f.err("file", e.to_string()))?;
            let eff = lf.effective_mass.clone();
            (Some(lf), eff)
        };
        let t0 = f.positive("temperature_k", Dimension::TEMPERATURE)?;
        // C(T) = C_ref c(T)/c(T_ref) when the file says its capacitances scale with the
        // material's specific heat (a reduced body on a -300 F cone loses half its C);
        // `temperature_dependent = false` keeps them at T_ref
        let scaled = f.bool("temperature_dependent")?.unwrap_or(true);
        let shape_pts: Option<Vec<(f64, f64)>> = match lf.as_ref().map(|l| &l.component) {
            Some(c) if scaled && c.capacitance_scaling == "specific-heat" => {
                c.specific_heat_j_per_kg_k.as_ref().map(|tab| {
                    let c_ref = tab.at(c.reference_temperature_k);
                    tab.temperature_k
                        .iter()
                        .zip(&tab.value)
                        .map(|(&t, &v)| (t, v / c_ref))
                        .collect()
                })
            }
            _ => None,
        };
        let shape = shape_pts.as_deref();
        let mut out: Vec<Box<dyn Component>> = Vec::new();
        if ty == "effective-mass" {
            // PHYSICS.md 6.4 item 4: the static mass always tied to the lump; the extra mass of
            // the moving state tied only while `moving` (0…1) is on, so it keeps its own
            // temperature (and energy) while the actuator is still.
            // one lump, or several that share the mass equally (a tandem actuator fed by two
            // circuits); the moving state's extra mass may sit on other lumps (the cylinder path)
            let lumps = f.lumps("lump", self.names)?;
            let moving_lumps = if f.has("moving_lump") {
                f.lumps("moving_lump", self.names)?
            } else {
                lumps.clone()
            };
            let state_s = f.string("static_state")?.unwrap_or_else(|| "static".into());
            let find = |st: &str, f: &Fields| {
                effective.iter().find(|e| e.state == st).cloned().ok_or_else(|| {
                    f.err(
                        "file",
                        format!(
                            "{}: no effective_mass state '{st}' (has: {})",
                            path.display(),
                            effective
                                .iter()
                                .map(|e| e.state.clone())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    )
                })
            };
            let st = find(&state_s, f)?;
            let j = self.add_node(
                f,
                format!("{name}.{}", st.state),
                st.capacitance_j_per_k,
                shape,
                t0,
            )?;
            let share = 1.0 / lumps.len() as f64;
            for (i, &lump) in lumps.iter().enumerate() {
                out.push(Box::new(Tie {
                    name: tie_name(name, &st.state, i, lumps.len()),
                    lump,
                    node: j,
                    law: TieLaw::Fixed(Source::Value(share * st.conductance_w_per_k)),
                }));
            }
            if let Some(mv) = f.string("moving_state")? {
                let m = find(&mv, f)?;
                let switch = f.signal("moving", self.names)?;
                let dc = m.capacitance_j_per_k - st.capacitance_j_per_k;
                let dua = m.conductance_w_per_k - st.conductance_w_per_k;
                if !(dc > 0.0 && dua > 0.0) {
                    return Err(f.err(
                        "moving_state",
                        format!("state '{mv}' must have more capacitance and conductance than '{}' (ΔC = {dc} J/K, ΔUA = {dua} W/K)", st.state),
                    ));
                }
                let k = self.add_node(f, format!("{name}.{}", m.state), dc, shape, t0)?;
                self.signals.push(Signal {
                    name: format!("{name}.{}.ua", m.state),
                    kind: SignalKind::Gain {
                        input: switch,
                        gain: dua / moving_lumps.len() as f64,
                        offset: 0.0,
                    },
                });
                let sig = self.signals.len() - 1;
                self.names.signals.insert(format!("{name}.{}.ua", m.state), sig);
                for (i, &lump) in moving_lumps.iter().enumerate() {
                    out.push(Box::new(Tie {
                        name: tie_name(name, &m.state, i, moving_lumps.len()),
                        lump,
                        node: k,
                        law: TieLaw::Fixed(Source::Signal(sig)),
                    }));
                }
            }
            return Ok(out);
        }
        // lump-file: every node, link and tie of the reduced network
        let Some(lf) = lf else {
            return Err(f.err(
                "file",
                format!("{} is a fit fragment, not a reduced lump file", path.display()),
            ));
        };
        let terminals = match f.raw("terminals") {
            Some(toml::Value::Table(t)) => t.clone(),
            _ => return Err(f.err("terminals", "missing: a table terminal = \"lump or node\"")),
        };
        let correlations = match f.raw("correlation") {
            Some(toml::Value::Table(t)) => t.clone(),
            None => toml::Table::new(),
            Some(_) => {
                return Err(f.err(
                    "correlation",
                    "expected a table of terminal = { diameter_m, length_m, flow_area_m2 }",
                ))
            }
        };
        let file_terminals: BTreeSet<String> = lf.ties.iter().map(|t| t.terminal.clone()).collect();
        for t in terminals.keys() {
            if !file_terminals.contains(t) {
                return Err(f.err(
                    &format!("terminals.{t}"),
                    format!(
                        "{} has no terminal '{t}' (has: {})",
                        path.display(),
                        file_terminals.iter().cloned().collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
        }
        for t in &file_terminals {
            if !terminals.contains_key(t) {
                return Err(f.err(
                    "terminals",
                    format!(
                        "dangling port: terminal '{t}' of {} is not connected",
                        path.display()
                    ),
                ));
            }
        }
        // terminal = "signal": the terminal's film conductances times a schedule (a purge that
        // stops after liftoff); the series body conduction is not scaled, which is right when the
        // film dominates (h = 5 W/(m² K) against aluminium)
        let mut scale_of: HashMap<String, usize> = HashMap::new();
        if let Some(v) = f.raw("terminal_scale") {
            let t = v
                .as_table()
                .ok_or_else(|| f.err("terminal_scale", "expected a table terminal = \"signal\""))?
                .clone();
            for (term, sig) in &t {
                let key = format!("terminal_scale.{term}");
                if !file_terminals.contains(term) {
                    return Err(f.err(&key, format!("{} has no terminal '{term}'", path.display())));
                }
                let sname = sig
                    .as_str()
                    .ok_or_else(|| f.err(&key, "expected a signal name"))?;
                let j = *self
                    .names
                    .signals
                    .get(sname)
                    .ok_or_else(|| f.err(&key, format!("no signal '{sname}' defined above this one")))?;
                if correlations.contains_key(term) {
                    return Err(f.err(&key, "a terminal with a correlation cannot also be scaled"));
                }
                scale_of.insert(term.clone(), j);
            }
        }
        // radiation = [{ terminal, to, emissivity, view_factor }]: each node tied to the terminal
        // radiates to `to` with GR = ε_eff A F, A its tie area (PHYSICS.md 6.5)
        let mut radiators = Vec::new();
        if let Some(v) = f.raw("radiation") {
            let arr = v
                .as_array()
                .ok_or_else(|| {
                    f.err(
                        "radiation",
                        "expected an array of { terminal, to, emissivity, view_factor }",
                    )
                })?
                .clone();
            for (k, r) in arr.iter().enumerate() {
                let key = format!("radiation[{k}]");
                let r = r.as_table().ok_or_else(|| f.err(&key, "expected a table"))?;
                let get_s = |name: &str| {
                    r.get(name)
                        .and_then(|x| x.as_str())
                        .map(str::to_string)
                        .ok_or_else(|| f.err(&format!("{key}.{name}"), "missing (a string)"))
                };
                let get_f = |name: &str, default: Option<f64>| match r
                    .get(name)
                    .and_then(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
                {
                    Some(x) if (0.0..=1.0).contains(&x) && x > 0.0 => Ok(x),
                    Some(x) => Err(f.err(&format!("{key}.{name}"), format!("must be in (0, 1], got {x}"))),
                    None => default.ok_or_else(|| f.err(&format!("{key}.{name}"), "missing")),
                };
                for extra in r.keys() {
                    if !["terminal", "to", "emissivity", "view_factor"].contains(&extra.as_str()) {
                        return Err(f.err(&format!("{key}.{extra}"), "unknown field"));
                    }
                }
                let term = get_s("terminal")?;
                if !file_terminals.contains(&term) {
                    return Err(f.err(
                        &format!("{key}.terminal"),
                        format!("{} has no terminal '{term}'", path.display()),
                    ));
                }
                let to = get_s("to")?;
                let to_port = if let Some(&j) = self.names.nodes.get(&to) {
                    Port::Thermal(j)
                } else {
                    return Err(f.err(&format!("{key}.to"), format!("no thermal node '{to}'")));
                };
                radiators.push((
                    term,
                    to_port,
                    get_f("emissivity", None)? * get_f("view_factor", Some(1.0))?,
                    to,
                ));
            }
        }
        let mut index = HashMap::new();
        // a node whose capacitance is a round-off share of the body (the reduction can leave a
        // contact node with C ~ 1e-9 J/K on a passage whose wall holds no heat of its own) is
        // massless: an arithmetic node, instead of a nanosecond time constant that would pin
        // the integrator's step
        let massless = 1e-7 * lf.component.body_capacitance_j_per_k;
        for node in &lf.nodes {
            let j = if node.capacitance_j_per_k < massless {
                self.add_arithmetic(f, format!("{name}.{}", node.name), t0)?
            } else {
                self.add_node(
                    f,
                    format!("{name}.{}", node.name),
                    node.capacitance_j_per_k,
                    shape,
                    t0,
                )?
            };
            index.insert(node.name.clone(), j);
        }
        for (k, l) in lf.links.iter().enumerate() {
            out.push(Box::new(Conductor {
                name: format!("{name}.link{k}"),
                a: Port::Thermal(index[&l.a]),
                b: Port::Thermal(index[&l.b]),
                conductance_w_per_k: Source::Value(l.conductance_w_per_k),
            }));
        }
        for (k, tie) in lf.ties.iter().enumerate() {
            let target = terminals[&tie.terminal].as_str().ok_or_else(|| {
                f.err(
                    &format!("terminals.{}", tie.terminal),
                    "expected a lump or node name",
                )
            })?;
            let node = index[&tie.node];
            let cname = format!("{name}.tie{k}.{}", tie.terminal);
            for (term, to_port, eps_f, to) in &radiators {
                if *term == tie.terminal {
                    out.push(Box::new(Radiation {
                        name: format!("{name}.rad{k}.{to}"),
                        a: Port::Thermal(node),
                        b: *to_port,
                        gr_m2: eps_f * tie.area_m2,
                        area_scale: Source::Value(1.0),
                    }));
                }
            }
            let g_source = match scale_of.get(&tie.terminal) {
                None => Source::Value(tie.conductance_w_per_k),
                Some(&sig) => {
                    self.signals.push(Signal {
                        name: format!("{cname}.g"),
                        kind: SignalKind::Gain {
                            input: sig,
                            gain: tie.conductance_w_per_k,
                            offset: 0.0,
                        },
                    });
                    let j = self.signals.len() - 1;
                    self.names.signals.insert(format!("{cname}.g"), j);
                    Source::Signal(j)
                }
            };
            if let Some(&i) = self.names.lumps.get(target) {
                // the file's film, or a correlation instead of it (never both)
                let law = match correlations.get(&tie.terminal).and_then(|v| v.as_table()) {
                    None => TieLaw::Fixed(g_source),
                    Some(c) => {
                        let g = |key: &str| {
                            c.get(key)
                                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                        };
                        let d = g("diameter_m").ok_or_else(|| {
                            f.err(&format!("correlation.{}.diameter_m", tie.terminal), "missing")
                        })?;
                        let l = g("length_m").ok_or_else(|| {
                            f.err(&format!("correlation.{}.length_m", tie.terminal), "missing")
                        })?;
                        if !(d > 0.0 && l > 0.0) {
                            return Err(f.err(
                                &format!("correlation.{}", tie.terminal),
                                format!("diameter and length must be > 0, got {d}, {l}"),
                            ));
                        }
                        TieLaw::Duct {
                            diameter_m: d,
                            length_m: l,
                            flow_area_m2: g("flow_area_m2").unwrap_or(std::f64::consts::PI * d * d / 4.0),
                            wetted_area_m2: Source::Value(tie.area_m2),
                            natural_height_m: None,
                            series_conductance_w_per_k: None,
                        }
                    }
                };
                out.push(Box::new(Tie {
                    name: cname,
                    lump: i,
                    node,
                    law,
                }));
            } else if let Some(&j) = self.names.nodes.get(target) {
                out.push(Box::new(Conductor {
                    name: cname,
                    a: Port::Thermal(node),
                    b: Port::Thermal(j),
                    conductance_w_per_k: g_source,
                }));
            } else {
                return Err(f.err(
                    &format!("terminals.{}", tie.terminal),
                    format!("dangling port: no lump or node '{target}'"),
                ));
            }
        }
        Ok(out)
    }
}

/// Read and validate a circuit file.
pub fn load(path: &Path) -> Result<Circuit, CircuitError> {
    let text = std::fs::read_to_string(path).map_err(|e| CircuitError::Io {
        file: path.into(),
        source: e,
    })?;
    parse(&text, path, &BTreeMap::new())
}

/// Parse a circuit from text, with parameter overrides (`"component.field" = value`, used by
/// sweeps).
pub fn parse(text: &str, path: &Path, overrides: &BTreeMap<String, f64>) -> Result<Circuit, CircuitError> {
    let mut root: toml::Table = toml::from_str(text).map_err(|e| CircuitError::Parse {
        file: path.into(),
        message: e.to_string(),
    })?;
    expand_includes(&mut root, path, 0)?;
    apply_overrides(&mut root, overrides, path)?;
    parse_table(root, path)
}

/// Build a circuit from its tables, includes expanded and overrides applied (`path` names the
/// file in messages and is the base of relative paths).
pub fn parse_table(root: toml::Table, path: &Path) -> Result<Circuit, CircuitError> {
    let file = path;
    for key in root.keys() {
        if ![
            "circuit",
            "simulation",
            "signal",
            "lump",
            "node",
            "component",
            "plot",
            "report",
            "metric",
        ]
        .contains(&key.as_str())
        {
            return Err(CircuitError::Field {
                file: file.into(),
                place: key.clone(),
                message: "unknown section (known: circuit, simulation, signal, lump, node, component, plot, report, metric)"
                    .into(),
            });
        }
    }
    let empty = toml::Table::new();
    let circ = root.get("circuit").and_then(|v| v.as_table()).unwrap_or(&empty);
    let mut cf = Fields::new(file, "circuit".into(), circ);
    let name = cf.string("name")?.unwrap_or_else(|| "circuit".into());
    let fluid_name = cf.req_string("fluid")?;
    let density_scale = cf.opt("density_scale", Dimension::NONE)?.unwrap_or(1.0);
    let cp_scale = cf.opt("specific_heat_scale", Dimension::NONE)?.unwrap_or(1.0);
    let k_scale = cf.opt("bulk_modulus_scale", Dimension::NONE)?.unwrap_or(1.0);
    let datum = cf.opt("enthalpy_datum_j_per_kg", Dimension::NONE)?.unwrap_or(0.0);
    cf.used.insert("fluid".into());
    cf.finish()?;
    let props = LinearLiquid::builtin(&fluid_name)
        .map_err(|e| CircuitError::Field {
            file: file.into(),
            place: "circuit.fluid".into(),
            message: e.to_string(),
        })?
        .scaled(density_scale, cp_scale, k_scale)
        .with_enthalpy_datum(datum);
    let fluid_range = props.allowed_temperature_k();
    let props: Arc<dyn Fluid> = Arc::new(props);

    // simulation settings
    let sim = root
        .get("simulation")
        .and_then(|v| v.as_table())
        .unwrap_or(&empty);
    let mut sf = Fields::new(file, "simulation".into(), sim);
    let until_s = sf.positive("until_s", Dimension::TIME)?;
    let start_s = sf.opt("start_s", Dimension::TIME)?.unwrap_or(0.0);
    let output_interval_s = sf
        .opt("output_interval_s", Dimension::TIME)?
        .unwrap_or((until_s - start_s) / 100.0);
    if !(output_interval_s > 0.0) {
        return Err(sf.err(
            "output_interval_s",
            format!("must be > 0, got {output_interval_s}"),
        ));
    }
    if !(until_s > start_s) {
        return Err(sf.err(
            "until_s",
            format!("must be after start_s = {start_s}, got {until_s}"),
        ));
    }
    let rtol = sf.opt("rtol", Dimension::NONE)?.unwrap_or(1e-6);
    if !(rtol > 0.0 && rtol < 0.1) {
        return Err(sf.err("rtol", format!("must be in (0, 0.1), got {rtol}")));
    }
    let max_step_s = sf.opt("max_step_s", Dimension::TIME)?.unwrap_or(f64::INFINITY);
    let max_order = sf.opt("max_order", Dimension::NONE)?.unwrap_or(5.0) as usize;
    let newton_tol = sf.opt("newton_tolerance", Dimension::NONE)?;
    if let Some(n) = newton_tol {
        // below 10 ε/rtol (the default's floor) the round-off of the corrections cannot meet it
        let floor = 10.0 * f64::EPSILON / rtol;
        if !(n >= floor && n < 1.0) {
            return Err(sf.err(
                "newton_tolerance",
                format!("must be in [10 eps/rtol, 1) = [{floor:.1e}, 1), got {n}"),
            ));
        }
    }
    let mut settings = NetworkSettings {
        rtol,
        ..NetworkSettings::default()
    };
    if let Some(a) = sf.opt("atol_temperature_k", Dimension::TEMPERATURE)? {
        settings.atol_temperature_k = a;
    }
    if let Some(a) = sf.opt("atol_pressure_pa", Dimension::PRESSURE)? {
        settings.atol_pressure_pa = a;
    }
    let initial = match sf.string("initial")?.as_deref() {
        None | Some("given") => Initial::Given,
        Some("steady") => Initial::Steady,
        Some(o) => return Err(sf.err("initial", format!("'{o}': expected 'given' or 'steady'"))),
    };
    sf.finish()?;
    let run = RunSettings {
        start_s,
        until_s,
        output_interval_s,
        bdf: BdfSettings {
            rtol,
            max_step_s,
            first_step_s: None,
            max_order: max_order.clamp(1, 5),
            newton_tol,
            ..BdfSettings::default()
        },
        initial,
        residual_warning: 1e-6,
    };

    let mut names = Names {
        lumps: HashMap::new(),
        nodes: HashMap::new(),
        signals: HashMap::new(),
    };
    let mut all_names: BTreeSet<String> = BTreeSet::new();
    let mut unique = |n: &str, place: &str| -> Result<(), CircuitError> {
        if !all_names.insert(n.to_string()) {
            return Err(CircuitError::Field {
                file: file.into(),
                place: place.into(),
                message: format!(
                    "name '{n}' is used twice (names are unique across lumps, nodes, components and signals)"
                ),
            });
        }
        Ok(())
    };

    // signals (each may use only earlier ones)
    let signal_tables = tables(&root, "signal", file)?;
    let mut signals = Vec::new();
    // lumps and nodes are named before signals are read, so that controllers can measure them
    let lump_tables = tables(&root, "lump", file)?;
    let node_tables = tables(&root, "node", file)?;
    for (i, t) in lump_tables.iter().enumerate() {
        let (n, _) = name_type(t, "lump", i, file)?;
        unique(&n, &format!("lump '{n}'"))?;
        names.lumps.insert(n, i);
    }
    for (i, t) in node_tables.iter().enumerate() {
        let (n, _) = name_type(t, "node", i, file)?;
        unique(&n, &format!("node '{n}'"))?;
        names.nodes.insert(n, i);
    }
    let base = file.parent().unwrap_or(Path::new("."));
    let csv_tables = read_csv_files(&signal_tables, file, base)?;
    for (i, t) in signal_tables.iter().enumerate() {
        let (n, ty) = name_type(t, "signal", i, file)?;
        unique(&n, &format!("signal '{n}'"))?;
        let mut f = Fields::new(file, format!("signal '{n}' ({ty})"), t);
        let kind = read_signal(&mut f, &ty, &names, base, &csv_tables)?;
        f.finish()?;
        signals.push(Signal {
            name: n.clone(),
            kind,
        });
        names.signals.insert(n, i);
    }
    // hidden constant signals for plenum and imposed values given as numbers
    let constant_signal = |signals: &mut Vec<Signal>, name: String, v: f64| -> usize {
        signals.push(Signal {
            name,
            kind: SignalKind::Constant(v),
        });
        signals.len() - 1
    };

    let mut fluid_nodes = Vec::new();
    for t in &lump_tables {
        let (n, ty) = name_type(t, "lump", 0, file)?;
        let mut f = Fields::new(file, format!("lump '{n}' ({ty})"), t);
        let temperature = f.positive("temperature_k", Dimension::TEMPERATURE);
        let (kind, p0, t0) = match ty.as_str() {
            "tank" => {
                let law = volume_law(&mut f)?;
                let p = f.positive("pressure_pa", Dimension::PRESSURE)?;
                (FluidKind::Tank(law), p, temperature?)
            }
            "open-tank" => {
                let p = f.positive("pressure_pa", Dimension::PRESSURE)?;
                let v = f.positive("volume_m3", Dimension::VOLUME)?;
                (
                    FluidKind::OpenTank {
                        pressure_pa: p,
                        initial_volume_m3: v,
                    },
                    p,
                    temperature?,
                )
            }
            "imposed" => {
                let law = volume_law(&mut f)?;
                let src = f.req_source("pressure_pa", Dimension::PRESSURE, &names)?;
                let (k, p) = match src {
                    Source::Signal(k) => (k, f64::NAN),
                    Source::Value(v) => (constant_signal(&mut signals, format!("{n}.imposed_pressure"), v), v),
                };
                let p = if p.is_nan() { signals[k].initial_value() } else { p };
                let paper_compat = match f.raw("paper_compat") {
                    None => false,
                    Some(toml::Value::Boolean(b)) => *b,
                    Some(o) => return Err(f.err("paper_compat", format!("expected true or false, got {o}"))),
                };
                (
                    FluidKind::Imposed {
                        pressure: k,
                        volume: law,
                        paper_compat,
                    },
                    p,
                    temperature?,
                )
            }
            "plenum" => {
                let ps = f.req_source("pressure_pa", Dimension::PRESSURE, &names)?;
                let ts = f.req_source("temperature_k", Dimension::TEMPERATURE, &names)?;
                let mut sig = |s: Source, what: &str| match s {
                    Source::Signal(k) => k,
                    Source::Value(v) => constant_signal(&mut signals, format!("{n}.{what}"), v),
                };
                let (pk, tk) = (sig(ps, "pressure"), sig(ts, "temperature"));
                let (p, tt) = (signals[pk].initial_value(), signals[tk].initial_value());
                (FluidKind::Plenum { pressure: pk, temperature: tk }, p, tt)
            }
            "junction" => {
                let p = f.positive("pressure_pa", Dimension::PRESSURE)?;
                (FluidKind::Junction, p, temperature?)
            }
            "accumulator" => {
                let v0 = f.positive("gas_volume_m3", Dimension::VOLUME)?;
                let p_pre = match (f.opt("precharge_pa", Dimension::PRESSURE)?, f.opt("precharge_gauge_pa", Dimension::PRESSURE)?) {
                    (Some(p), None) => p,
                    (None, Some(g)) => g + units::STANDARD_ATMOSPHERE_PA,
                    _ => return Err(f.err("precharge_pa", "give exactly one of precharge_pa (absolute) and precharge_gauge_pa")),
                };
                if !(p_pre > 0.0) {
                    return Err(f.err("precharge_pa", format!("must be > 0 absolute, got {p_pre}")));
                }
                let n_poly = f.positive("polytropic_exponent", Dimension::NONE)?;
                let vmin = f.positive("minimum_volume_m3", Dimension::VOLUME)?;
                let vneck = f.non_negative("neck_volume_m3", Dimension::VOLUME, None)?;
                let p = f.positive("pressure_pa", Dimension::PRESSURE)?;
                (
                    FluidKind::Tank(VolumeLaw::GasCharged {
                        gas_volume_m3: v0,
                        precharge_pa: p_pre,
                        polytropic_exponent: n_poly,
                        minimum_volume_m3: vmin,
                        neck_volume_m3: vneck,
                    }),
                    p,
                    temperature?,
                )
            }
            other => {
                return Err(f.err(
                    "type",
                    format!("unknown lump type '{other}' (known: tank, open-tank, imposed, plenum, junction, accumulator)"),
                ))
            }
        };
        f.finish()?;
        fluid_nodes.push(FluidNode {
            name: n,
            kind,
            initial: (p0, t0),
            first_state: 0,
        });
    }

    let mut thermal_nodes = Vec::new();
    for t in &node_tables {
        let (n, ty) = name_type(t, "node", 0, file)?;
        let mut f = Fields::new(file, format!("node '{n}' ({ty})"), t);
        let (kind, t0) = match ty.as_str() {
            "diffusion" => {
                let frac = f.opt("effective_mass_fraction", Dimension::NONE)?.unwrap_or(1.0);
                // a material of the library: C(T) = m c(T) from its table (PHYSICS.md 2.6)
                if let Some(mat) = f.string("material")? {
                    let m = f.positive("mass_kg", Dimension::MASS)?;
                    let lib =
                        crate::materials::Library::builtin().map_err(|e| f.err("material", e.to_string()))?;
                    let mat = lib.resolve(&mat).map_err(|e| f.err("material", e.to_string()))?;
                    let cap = match &mat.specific_heat_j_per_kg_k {
                        crate::materials::Property::Constant(c) => Capacitance::constant(m * frac * c),
                        crate::materials::Property::Table { temperature_k, value } => Capacitance::table(
                            CapacitanceTable::new(
                                temperature_k.clone(),
                                value.iter().map(|c| m * frac * c).collect(),
                            )
                            .map_err(|e| f.err("material", e))?,
                        ),
                    };
                    if !(frac > 0.0) {
                        return Err(f.err("effective_mass_fraction", format!("must be > 0, got {frac}")));
                    }
                    let t0 = f.positive("temperature_k", Dimension::TEMPERATURE)?;
                    f.finish()?;
                    thermal_nodes.push(ThermalNode {
                        name: n.clone(),
                        kind: ThermalKind::Diffusion(cap),
                        initial_k: t0,
                        first_state: 0,
                    });
                    continue;
                }
                let c0 = match (
                    f.opt("capacitance_j_per_k", Dimension::CAPACITANCE)?,
                    f.opt("mass_kg", Dimension::MASS)?,
                ) {
                    (Some(c), None) => c,
                    (None, Some(m)) => {
                        m * f.positive("specific_heat_j_per_kg_k", Dimension::SPECIFIC_HEAT)?
                    }
                    _ => {
                        return Err(f.err(
                            "capacitance_j_per_k",
                            "give capacitance_j_per_k, or mass_kg with specific_heat_j_per_kg_k",
                        ))
                    }
                };
                if !(c0 > 0.0) || !(frac > 0.0) {
                    return Err(f.err(
                        "capacitance_j_per_k",
                        format!("capacitance must be > 0, got {}", c0 * frac),
                    ));
                }
                let slope = f
                    .opt("capacitance_slope_j_per_k2", Dimension::NONE)?
                    .unwrap_or(0.0);
                let tref = f
                    .opt("capacitance_reference_k", Dimension::TEMPERATURE)?
                    .unwrap_or(0.0);
                (
                    ThermalKind::Diffusion(Capacitance {
                        c0_j_per_k: c0 * frac,
                        slope_j_per_k2: slope * frac,
                        reference_k: tref,
                        table: None,
                    }),
                    f.positive("temperature_k", Dimension::TEMPERATURE)?,
                )
            }
            "arithmetic" => (
                ThermalKind::Arithmetic,
                f.positive("temperature_k", Dimension::TEMPERATURE)?,
            ),
            "boundary" => {
                let s = f.req_source("temperature_k", Dimension::TEMPERATURE, &names)?;
                let k = match s {
                    Source::Signal(k) => k,
                    Source::Value(v) => constant_signal(&mut signals, format!("{n}.temperature"), v),
                };
                let t0 = signals[k].initial_value();
                (ThermalKind::Boundary { temperature: k }, t0)
            }
            other => {
                return Err(f.err(
                    "type",
                    format!("unknown node type '{other}' (known: diffusion, arithmetic, boundary)"),
                ))
            }
        };
        f.finish()?;
        thermal_nodes.push(ThermalNode {
            name: n,
            kind,
            initial_k: t0,
            first_state: 0,
        });
    }

    let mut components: Vec<Box<dyn Component>> = Vec::new();
    let mut ties_seen: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut drivers: HashMap<usize, String> = HashMap::new();
    for (i, t) in tables(&root, "component", file)?.iter().enumerate() {
        let (n, ty) = name_type(t, "component", i, file)?;
        unique(&n, &format!("component '{n}'"))?;
        let mut f = Fields::new(file, format!("component '{n}' ({ty})"), t);
        let expanded = if ty == "lump-file" || ty == "effective-mass" {
            let mut added = LumpFileExpansion {
                names: &mut names,
                thermal_nodes: &mut thermal_nodes,
                signals: &mut signals,
                base,
            };
            added.expand(&mut f, &n, &ty)?
        } else {
            vec![read_component(&mut f, &n, &ty, &names, &fluid_nodes, base)?]
        };
        f.finish()?;
        for c in expanded {
            let ports = c.ports();
            // a path may not connect a lump to itself
            if ports.len() >= 2 && ports[0] == ports[1] {
                return Err(CircuitError::Field {
                    file: file.into(),
                    place: format!("component '{n}' ({ty})"),
                    message: "doubly connected: both ports name the same lump or node".into(),
                });
            }
            if ty == "tie" || ty == "lump-file" || ty == "effective-mass" {
                if let [Port::Fluid(a), Port::Thermal(b)] = ports[..] {
                    if !ties_seen.insert((a, b)) {
                        return Err(CircuitError::Field {
                            file: file.into(),
                            place: format!("component '{n}' (tie)"),
                            message: format!(
                                "a second tie between lump '{}' and node '{}': a film is counted once",
                                fluid_nodes[a].name, thermal_nodes[b].name
                            ),
                        });
                    }
                }
            }
            let mut driven = Vec::new();
            c.drive_volumes(0.0, &vec![0.0; signals.len()], &signals, &mut driven);
            for (lump, _, _) in driven {
                if let Some(other) = drivers.insert(lump, n.clone()) {
                    return Err(CircuitError::Field {
                        file: file.into(),
                        place: format!("component '{n}' ({ty})"),
                        message: format!(
                            "doubly connected: lump '{}' is already driven by '{other}'",
                            fluid_nodes[lump].name
                        ),
                    });
                }
            }
            components.push(c);
        }
    }
    // a balance flow reads its source's net inflow after the earlier phases: nothing of its
    // phase or later may write there
    for (k, c) in components.iter().enumerate() {
        for a in c.net_inflow_reads() {
            for (k1, other) in components.iter().enumerate() {
                if k1 == k || other.phase() < c.phase() {
                    continue;
                }
                if other.writes().contains(&Port::Fluid(a)) {
                    return Err(CircuitError::Field {
                        file: file.into(),
                        place: format!("component '{}'", other.name()),
                        message: format!(
                            "writes into lump '{}', whose mass balance '{}' closes: it would be evaluated after the balance (use a fixed-UA tie there, or one balance flow per lump)",
                            fluid_nodes[a].name,
                            c.name()
                        ),
                    });
                }
            }
        }
    }
    // every lump and node connected; driven volumes driven
    let mut connected_f = vec![false; fluid_nodes.len()];
    let mut connected_t = vec![false; thermal_nodes.len()];
    for c in &components {
        for p in c.ports() {
            match p {
                Port::Fluid(i) => connected_f[i] = true,
                Port::Thermal(j) => connected_t[j] = true,
            }
        }
    }
    for s in &signals {
        for p in s.measured_ports() {
            match p {
                Port::Fluid(i) => connected_f[i] = true,
                Port::Thermal(j) => connected_t[j] = true,
            }
        }
    }
    for (i, node) in fluid_nodes.iter().enumerate() {
        if !connected_f[i] {
            return Err(CircuitError::Field {
                file: file.into(),
                place: format!("lump '{}'", node.name),
                message: "dangling: no component connects to it".into(),
            });
        }
        let driven_law = matches!(
            node.kind,
            FluidKind::Tank(VolumeLaw::Driven)
                | FluidKind::Imposed {
                    volume: VolumeLaw::Driven,
                    ..
                }
        );
        if driven_law && !drivers.contains_key(&i) {
            return Err(CircuitError::Field {
                file: file.into(),
                place: format!("lump '{}'.volume_m3", node.name),
                message: "\"driven\" but no component (cylinder) drives it".into(),
            });
        }
        if !driven_law && drivers.contains_key(&i) {
            return Err(CircuitError::Field {
                file: file.into(),
                place: format!("lump '{}'.volume_m3", node.name),
                message: format!("driven by '{}' but its volume is not \"driven\"", drivers[&i]),
            });
        }
    }
    for (j, node) in thermal_nodes.iter().enumerate() {
        if !connected_t[j] {
            return Err(CircuitError::Field {
                file: file.into(),
                place: format!("node '{}'", node.name),
                message: "dangling: no component connects to it".into(),
            });
        }
    }

    let mut plots = Vec::new();
    for (i, t) in tables(&root, "plot", file)?.iter().enumerate() {
        let name = t
            .get("name")
            .and_then(|v| v.as_str())
            .map(String::from)
            .unwrap_or(format!("plot{i}"));
        let mut f = Fields::new(file, format!("plot '{name}'"), t);
        let title = f.string("title")?.unwrap_or_else(|| name.clone());
        let vars = match f.raw("variables") {
            Some(toml::Value::Array(a)) => a
                .iter()
                .filter_map(|v| v.as_str().map(String::from))
                .collect::<Vec<_>>(),
            _ => return Err(f.err("variables", "missing: a list of output column names")),
        };
        let window_s = match (f.opt("from_s", Dimension::TIME)?, f.opt("to_s", Dimension::TIME)?) {
            (None, None) => None,
            (a, b) => {
                let (a, b) = (a.unwrap_or(f64::NEG_INFINITY), b.unwrap_or(f64::INFINITY));
                if !(b > a) {
                    return Err(f.err("to_s", format!("must be after from_s ({a} s), got {b} s")));
                }
                Some((a, b))
            }
        };
        let time_origin_s = f.opt("time_origin_s", Dimension::TIME)?.unwrap_or(0.0);
        let x_label = f.string("x_label")?.unwrap_or_else(|| {
            if time_origin_s == 0.0 {
                "time (s)".into()
            } else {
                format!("time from t = {time_origin_s} s (s)")
            }
        });
        let unit = match f.string("unit")? {
            None => None,
            Some(u) => {
                let parsed = crate::units::parse_unit(&u).map_err(|e| f.err("unit", e.to_string()))?;
                Some((u, parsed))
            }
        };
        f.finish()?;
        plots.push(PlotRequest {
            name,
            title,
            variables: vars,
            window_s,
            time_origin_s,
            x_label,
            unit,
        });
    }
    let report = read_report(&root, file, fluid_range, &fluid_nodes, until_s)?;
    let system = System::new(props, fluid_nodes, thermal_nodes, components, signals, settings);
    // plot variables must exist
    let cols = super::run::columns(&system);
    for p in &plots {
        for v in &p.variables {
            if !cols.contains(v) {
                return Err(CircuitError::Field {
                    file: file.into(),
                    place: format!("plot '{}'.variables", p.name),
                    message: format!("no output '{v}'"),
                });
            }
            if let Some((u, unit)) = &p.unit {
                let dim = column_dimension(v);
                if dim.is_some_and(|d| d != unit.dimension) {
                    return Err(CircuitError::Field {
                        file: file.into(),
                        place: format!("plot '{}'.unit", p.name),
                        message: format!("'{u}' does not fit the output '{v}'"),
                    });
                }
            }
        }
    }
    for m in &report.metrics {
        if let Some(v) = m.variables.iter().find(|v| !cols.contains(v)) {
            return Err(CircuitError::Field {
                file: file.into(),
                place: format!("metric '{}'.variable", m.name),
                message: format!("no output '{v}'"),
            });
        }
    }
    Ok(Circuit {
        name,
        file: file.into(),
        system,
        run,
        plots,
        report,
        source: root,
    })
}

/// The dimension an output column's unit suffix names (`_k`, `_pa`, `_w`, …), if known.
pub fn column_dimension(column: &str) -> Option<Dimension> {
    let last = column.rsplit('.').next()?;
    [
        ("_kg_per_s", Dimension::MASS_FLOW),
        ("_m3_per_s", Dimension::VOLUME_FLOW),
        ("_temperature_k", Dimension::TEMPERATURE),
        ("temperature_k", Dimension::TEMPERATURE),
        ("_pa", Dimension::PRESSURE),
        ("_w", Dimension::POWER),
        ("_j", Dimension::ENERGY),
        ("_m3", Dimension::VOLUME),
    ]
    .iter()
    .find(|(suffix, _)| last.ends_with(suffix))
    .map(|(_, d)| *d)
}

fn read_report(
    root: &toml::Table,
    file: &Path,
    fluid_range: Option<[f64; 2]>,
    fluid_nodes: &[FluidNode],
    until_s: f64,
) -> Result<ReportSpec, CircuitError> {
    let empty = toml::Table::new();
    let rt = root.get("report").and_then(|v| v.as_table()).unwrap_or(&empty);
    let mut f = Fields::new(file, "report".into(), rt);
    let lo = f.opt("allowed_min_temperature_k", Dimension::TEMPERATURE)?;
    let hi = f.opt("allowed_max_temperature_k", Dimension::TEMPERATURE)?;
    let allowed = match (lo, hi, fluid_range) {
        (Some(a), Some(b), _) => Some((a, b)),
        (a, b, Some([fa, fb])) => Some((a.unwrap_or(fa), b.unwrap_or(fb))),
        (None, None, None) => None,
        _ => {
            return Err(f.err(
                "allowed_min_temperature_k",
                "give both limits (the fluid has no range)",
            ))
        }
    };
    if let Some((a, b)) = allowed {
        if !(b > a) {
            return Err(f.err(
                "allowed_max_temperature_k",
                format!("must be above the minimum {a} K, got {b} K"),
            ));
        }
    }
    let notes = f.string("notes")?.unwrap_or_default();
    f.finish()?;
    let fluid_lumps: Vec<String> = fluid_nodes
        .iter()
        .filter(|n| !matches!(n.kind, FluidKind::Plenum { .. }))
        .map(|n| n.name.clone())
        .collect();
    let mut metrics = Vec::new();
    for (i, t) in tables(root, "metric", file)?.iter().enumerate() {
        let name = t
            .get("name")
            .and_then(|v| v.as_str())
            .map(String::from)
            .unwrap_or(format!("metric{i}"));
        let mut f = Fields::new(file, format!("metric '{name}'"), t);
        let variable = f.req_string("variable")?;
        // a `*` pattern selects columns of the fluid lumps: `*.temperature_k` is every lump
        let variables: Vec<String> = if variable.contains('*') {
            let (lump_pat, field) = variable
                .rsplit_once('.')
                .unwrap_or((variable.as_str(), "temperature_k"));
            let v: Vec<String> = fluid_lumps
                .iter()
                .filter(|l| glob_match(lump_pat, l))
                .map(|l| format!("{l}.{field}"))
                .collect();
            if v.is_empty() {
                return Err(f.err("variable", format!("'{variable}' matches no fluid lump")));
            }
            v
        } else {
            vec![variable.clone()]
        };
        let kind = match f.req_string("kind")?.as_str() {
            "max" => MetricKind::Max,
            "min" => MetricKind::Min,
            "mean" => MetricKind::Mean,
            "final" => MetricKind::Final,
            "max-abs-deviation" => MetricKind::MaxAbsDeviation,
            "rise" => MetricKind::Rise,
            o => {
                return Err(f.err(
                    "kind",
                    format!("'{o}' (known: max, min, mean, final, max-abs-deviation, rise)"),
                ))
            }
        };
        let from_s = f.opt("from_s", Dimension::TIME)?.unwrap_or(f64::NEG_INFINITY);
        let to_s = f.opt("to_s", Dimension::TIME)?.unwrap_or(until_s);
        if !(to_s > from_s) {
            return Err(f.err("to_s", format!("must be after from_s ({from_s} s), got {to_s} s")));
        }
        let reference = match kind {
            MetricKind::MaxAbsDeviation => f.req("reference", Dimension::NONE)?,
            _ => 0.0,
        };
        let limit_max = f.opt("limit_max", Dimension::NONE)?;
        let limit_min = f.opt("limit_min", Dimension::NONE)?;
        let description = f.string("description")?.unwrap_or_default();
        f.finish()?;
        metrics.push(Metric {
            name,
            variable,
            variables,
            kind,
            from_s,
            to_s,
            reference,
            limit_max,
            limit_min,
            description,
        });
    }
    Ok(ReportSpec {
        allowed_temperature_k: allowed,
        fluid_lumps,
        metrics,
        notes,
    })
}

fn volume_law(f: &mut Fields) -> Result<VolumeLaw, CircuitError> {
    match f.raw("volume_m3") {
        Some(toml::Value::String(s)) if s == "driven" => Ok(VolumeLaw::Driven),
        Some(_) => {
            let v = f.positive("volume_m3", Dimension::VOLUME)?;
            Ok(VolumeLaw::Fixed(v))
        }
        None => Err(f.err(
            "volume_m3",
            "missing (a volume, or \"driven\" for a cylinder chamber)",
        )),
    }
}

fn measure(f: &mut Fields, names: &Names) -> Result<Measure, CircuitError> {
    let s = f.req_string("measure")?;
    let (obj, var) = s.rsplit_once('.').ok_or_else(|| f.err("measure", format!("'{s}': expected 'lump.temperature_k', 'lump.pressure_pa', 'lump.volume_m3', 'node.temperature_k' or 'signal.value'")))?;
    match var {
        "temperature_k" => {
            if let Some(&i) = names.lumps.get(obj) {
                return Ok(Measure::FluidTemperature(i));
            }
            if let Some(&j) = names.nodes.get(obj) {
                return Ok(Measure::ThermalTemperature(j));
            }
        }
        "pressure_pa" => {
            if let Some(&i) = names.lumps.get(obj) {
                return Ok(Measure::FluidPressure(i));
            }
        }
        "volume_m3" => {
            if let Some(&i) = names.lumps.get(obj) {
                return Ok(Measure::FluidVolume(i));
            }
        }
        "value" => {
            if let Some(&k) = names.signals.get(obj) {
                return Ok(Measure::Signal(k));
            }
        }
        _ => {}
    }
    Err(f.err("measure", format!("'{s}' names nothing measurable")))
}

/// The CSV files of a circuit's `csv` signals, keyed by (path, time column).
type CsvTables = HashMap<(PathBuf, String), crate::fit::csv::Table>;

/// Parse each CSV file the `csv` signals read once, with every column they read (a 100 Hz
/// cycle file has 30 columns and 270,000 rows). A signal with `generator = "spec.toml"` names
/// the cycle spec its file comes from ([`super::cycle`]): the file is generated first when it is
/// missing or older than the spec.
fn read_csv_files(
    signal_tables: &[&toml::Table],
    file: &Path,
    base: &Path,
) -> Result<CsvTables, CircuitError> {
    let mut wanted: Vec<((PathBuf, String), Vec<String>)> = Vec::new();
    for (i, t) in signal_tables.iter().enumerate() {
        if t.get("type").and_then(|v| v.as_str()) != Some("csv") {
            continue;
        }
        let get = |k: &str| t.get(k).and_then(|v| v.as_str()).map(str::to_string);
        let (Some(rel), Some(tcol), Some(vcol)) = (get("file"), get("time_column"), get("value_column"))
        else {
            continue; // read_signal names the missing field
        };
        let path = base.join(&rel);
        if let Some(spec) = get("generator") {
            let spec_path = base.join(&spec);
            let place = format!("signal[{i}].generator");
            // circuits loaded on several threads (a sweep, the tests) regenerate one at a time:
            // the second finds the first's file current
            static GENERATING: std::sync::Mutex<()> = std::sync::Mutex::new(());
            let _one_at_a_time = GENERATING.lock().unwrap_or_else(|e| e.into_inner());
            let stale = match (std::fs::metadata(&path), std::fs::metadata(&spec_path)) {
                (Err(_), _) => true,
                (Ok(out), Ok(sp)) => match (out.modified(), sp.modified()) {
                    (Ok(o), Ok(s)) => o < s,
                    _ => false,
                },
                (Ok(_), Err(e)) => {
                    return Err(CircuitError::Field {
                        file: file.into(),
                        place,
                        message: format!("{}: {e}", spec_path.display()),
                    })
                }
            };
            let stale = stale || !super::cycle::current_format(&path);
            if stale {
                let field = |message: String| CircuitError::Field {
                    file: file.into(),
                    place: place.clone(),
                    message,
                };
                let cycle = super::cycle::CycleSpec::read(&spec_path).map_err(|e| field(e.to_string()))?;
                let (rows, cycles) = cycle.write_csv(&path).map_err(|e| field(e.to_string()))?;
                eprintln!(
                    "generated {} from {} ({rows} rows, {cycles} cycles)",
                    path.display(),
                    spec_path.display()
                );
            }
        }
        let key = (path, tcol);
        match wanted.iter_mut().find(|(k, _)| *k == key) {
            Some((_, cols)) => {
                if !cols.contains(&vcol) {
                    cols.push(vcol)
                }
            }
            None => wanted.push((key, vec![vcol])),
        }
    }
    let mut out = HashMap::new();
    for ((path, tcol), cols) in wanted {
        let dims = all_dimensions();
        let mut req = vec![crate::fit::csv::Request::time(&tcol)];
        req.extend(
            cols.iter()
                .map(|c| crate::fit::csv::Request::new(c, "input", &dims)),
        );
        let table = crate::fit::csv::read(&path, &req).map_err(|e| CircuitError::Field {
            file: file.into(),
            place: format!("signals reading {}", path.display()),
            message: e.to_string(),
        })?;
        out.insert((path, tcol), table);
    }
    Ok(out)
}

fn read_signal(
    f: &mut Fields,
    ty: &str,
    names: &Names,
    base: &Path,
    csv_tables: &CsvTables,
) -> Result<SignalKind, CircuitError> {
    Ok(match ty {
        "constant" => SignalKind::Constant(f.req("value", Dimension::NONE)?),
        "table" => {
            let time_s = f.array("time_s", Dimension::TIME)?;
            let values = f.array("values", Dimension::NONE)?;
            if time_s.len() != values.len() || time_s.is_empty() {
                return Err(f.err("values", format!("{} values for {} times", values.len(), time_s.len())));
            }
            if let Some(k) = time_s.windows(2).position(|w| !(w[1] > w[0])) {
                return Err(f.err("time_s", format!("times must increase: entry {} ({}) after {}", k + 1, time_s[k + 1], time_s[k])));
            }
            let interpolation = interpolation(f)?;
            let period_s = f.opt("period_s", Dimension::TIME)?;
            SignalKind::Table {
                time_s,
                values,
                interpolation,
                period_s,
                hint: Default::default(),
            }
        }
        "csv" => {
            let rel = f.req_string("file")?;
            let path = base.join(&rel);
            let tcol = f.req_string("time_column")?;
            let vcol = f.req_string("value_column")?;
            let _generator = f.string("generator")?; // used by read_csv_files
            let table = csv_tables
                .get(&(path.clone(), tcol.clone()))
                .ok_or_else(|| f.err("file", format!("{} was not read", path.display())))?;
            let values = table
                .column(&vcol)
                .ok_or_else(|| f.err("value_column", format!("no column '{vcol}' in {}", path.display())))?;
            let interpolation = interpolation(f)?;
            SignalKind::Table {
                time_s: table.columns[0].values.clone(),
                values: values.values.clone(),
                interpolation,
                period_s: f.opt("period_s", Dimension::TIME)?,
                hint: Default::default(),
            }
        }
        "sine" => SignalKind::Sine {
            offset: f.opt("offset", Dimension::NONE)?.unwrap_or(0.0),
            amplitude: f.req("amplitude", Dimension::NONE)?,
            period_s: f.positive("period_s", Dimension::TIME)?,
            phase_rad: f.opt("phase_rad", Dimension::NONE)?.unwrap_or(0.0),
            start_s: f.opt("start_s", Dimension::TIME)?.unwrap_or(f64::NEG_INFINITY),
            stop_s: f.opt("stop_s", Dimension::TIME)?.unwrap_or(f64::INFINITY),
        },
        "gain" => SignalKind::Gain {
            input: f.signal("input", names)?,
            gain: f.req("gain", Dimension::NONE)?,
            offset: f.opt("offset", Dimension::NONE)?.unwrap_or(0.0),
        },
        "sum" | "product" | "max" | "min" => {
            let list = match f.raw("inputs") {
                Some(toml::Value::Array(a)) if !a.is_empty() => a.clone(),
                _ => return Err(f.err("inputs", "missing: a non-empty list of signal names")),
            };
            let mut inputs = Vec::new();
            for (i, v) in list.iter().enumerate() {
                let n = v
                    .as_str()
                    .ok_or_else(|| f.err(&format!("inputs[{i}]"), "expected a signal name"))?;
                inputs.push(*names.signals.get(n).ok_or_else(|| {
                    f.err(&format!("inputs[{i}]"), format!("no signal '{n}' defined above this one"))
                })?);
            }
            if ty == "product" {
                SignalKind::Product { inputs }
            } else if ty == "max" {
                SignalKind::Max { inputs }
            } else if ty == "min" {
                SignalKind::Min { inputs }
            } else {
                let gains = match f.raw("gains") {
                    None => vec![1.0; inputs.len()],
                    Some(_) => f.array("gains", Dimension::NONE)?,
                };
                if gains.len() != inputs.len() {
                    return Err(f.err(
                        "gains",
                        format!("{} gains for {} inputs", gains.len(), inputs.len()),
                    ));
                }
                SignalKind::Sum {
                    inputs,
                    gains,
                    offset: f.opt("offset", Dimension::NONE)?.unwrap_or(0.0),
                }
            }
        }
        "abs" => SignalKind::Abs {
            input: f.signal("input", names)?,
        },
        "measure" => SignalKind::Measured {
            measured: measure(f, names)?,
            gain: f.opt("gain", Dimension::NONE)?.unwrap_or(1.0),
            offset: f.opt("offset", Dimension::NONE)?.unwrap_or(0.0),
        },
        "rate" => SignalKind::Rate {
            input: f.signal("input", names)?,
        },
        "duty-cycle" => {
            let duty = f.req_source("duty", Dimension::NONE, names)?;
            SignalKind::DutyCycle {
                period_s: f.positive("period_s", Dimension::TIME)?,
                lag_s: f.non_negative("lag_s", Dimension::TIME, Some(0.0))?,
                start_s: f.opt("start_s", Dimension::TIME)?.unwrap_or(0.0),
                duty,
                held: 0.0,
                on: false,
                period_start: f64::NEG_INFINITY,
            }
        }
        "pid" => {
            let measured = measure(f, names)?;
            let setpoint = f.req_source("setpoint", Dimension::NONE, names)?;
            let kp = f.req("kp", Dimension::NONE)?;
            let ti_s = f.opt("ti_s", Dimension::TIME)?.unwrap_or(f64::INFINITY);
            if !(ti_s > 0.0) {
                return Err(f.err("ti_s", format!("must be > 0, got {ti_s}")));
            }
            let min = f.req("output_min", Dimension::NONE)?;
            let max = f.req("output_max", Dimension::NONE)?;
            if !(max > min) {
                return Err(f.err("output_max", format!("must exceed output_min = {min}, got {max}")));
            }
            let sample = f.opt("sample_period_s", Dimension::TIME)?;
            if let Some(s) = sample {
                if !(s > 0.0) {
                    return Err(f.err("sample_period_s", format!("must be > 0, got {s}")));
                }
            }
            let bias = f.opt("bias", Dimension::NONE)?.unwrap_or(0.0);
            let initial_integral = f.opt("initial_integral", Dimension::NONE)?.unwrap_or(0.0);
            SignalKind::Pid {
                measured,
                setpoint,
                kp,
                ti_s,
                bias,
                min,
                max,
                sample_period_s: sample,
                start_s: f.opt("start_s", Dimension::TIME)?.unwrap_or(0.0),
                integral: initial_integral,
                held: bias.clamp(min, max),
                initial_integral,
            }
        }
        "threshold" => {
            let measured = measure(f, names)?;
            let on_above = f.req("on_above", Dimension::NONE)?;
            let off_below = f.req("off_below", Dimension::NONE)?;
            if !(off_below <= on_above) {
                return Err(f.err("off_below", format!("must be <= on_above = {on_above}, got {off_below}")));
            }
            SignalKind::Threshold {
                measured,
                on_above,
                off_below,
                on: false,
            }
        }
        other => {
            return Err(f.err(
                "type",
                format!("unknown signal type '{other}' (known: constant, table, csv, sine, gain, sum, product, abs, max, min, rate, measure, duty-cycle, pid, threshold)"),
            ))
        }
    })
}

fn all_dimensions() -> Vec<Dimension> {
    vec![
        Dimension::NONE,
        Dimension::PRESSURE,
        Dimension::TEMPERATURE,
        Dimension::VOLUME_FLOW,
        Dimension::MASS_FLOW,
        Dimension::POWER,
        Dimension::LENGTH,
        Dimension::FREQUENCY,
        Dimension::HEAT_TRANSFER_COEFFICIENT,
        Dimension::CONDUCTANCE,
    ]
}

fn interpolation(f: &mut Fields) -> Result<Interpolation, CircuitError> {
    match f.string("interpolation")?.as_deref() {
        None | Some("linear") => Ok(Interpolation::Linear),
        Some("step") => Ok(Interpolation::Step),
        Some("cubic") => Ok(Interpolation::Cubic),
        Some(o) => Err(f.err(
            "interpolation",
            format!("'{o}': expected 'linear', 'step' or 'cubic'"),
        )),
    }
}

fn path_ends(f: &mut Fields, names: &Names) -> Result<(usize, usize), CircuitError> {
    Ok((f.lump("from", names)?, f.lump("to", names)?))
}

fn geometry(f: &mut Fields) -> Result<TubeGeometry, CircuitError> {
    let d = f.positive("diameter_m", Dimension::LENGTH)?;
    let area = f
        .opt("flow_area_m2", Dimension::AREA)?
        .unwrap_or(std::f64::consts::PI * d * d / 4.0);
    Ok(TubeGeometry {
        length_m: f.positive("length_m", Dimension::LENGTH)?,
        diameter_m: d,
        area_m2: area,
        roughness_m: f.non_negative("roughness_m", Dimension::LENGTH, Some(0.0))?,
        k_factor: f.non_negative("k_factor", Dimension::NONE, Some(0.0))?,
    })
}

fn read_component(
    f: &mut Fields,
    name: &str,
    ty: &str,
    names: &Names,
    lumps: &[FluidNode],
    base: &Path,
) -> Result<Box<dyn Component>, CircuitError> {
    let n = name.to_string();
    Ok(match ty {
        "conductor" => Box::new(Conductor {
            name: n,
            a: f.port("a", names)?,
            b: f.port("b", names)?,
            conductance_w_per_k: f.req_source("conductance_w_per_k", Dimension::CONDUCTANCE, names)?,
        }),
        "pipe-wall" => {
            // cylindrical wall conduction G = 2π L k / ln(d_o/d_i) (PHYSICS.md 2.1 R2)
            let a = f.port("a", names)?;
            let b = f.port("b", names)?;
            let di = f.positive("inner_diameter_m", Dimension::LENGTH)?;
            let d_o = f.positive("outer_diameter_m", Dimension::LENGTH)?;
            if di >= d_o {
                return Err(f.err(
                    "inner_diameter_m",
                    format!("inner diameter {di} m must be less than the outer diameter {d_o} m"),
                ));
            }
            let l = f.positive("length_m", Dimension::LENGTH)?;
            let k = f.positive("conductivity_w_per_m_k", Dimension::CONDUCTIVITY)?;
            let g = 2.0 * std::f64::consts::PI * l * k / (d_o / di).ln();
            Box::new(Conductor {
                name: n,
                a,
                b,
                conductance_w_per_k: Source::Value(g),
            })
        }
        "radiation" => {
            let a = f.port("a", names)?;
            let b = f.port("b", names)?;
            let (gr, area_scale) = match f.opt("gr_m2", Dimension::AREA)? {
                Some(g) => (g, Source::Value(1.0)),
                None => {
                    let eps = f.positive("emissivity", Dimension::NONE)?;
                    if eps > 1.0 {
                        return Err(f.err("emissivity", format!("must be <= 1, got {eps}")));
                    }
                    let vf = f.opt("view_factor", Dimension::NONE)?.unwrap_or(1.0);
                    // a moving area (a signal) scales ε F at run time
                    match f.positive_source("area_m2", Dimension::AREA, names)? {
                        Source::Value(area) => (eps * area * vf, Source::Value(1.0)),
                        sig => (eps * vf, sig),
                    }
                }
            };
            if !(gr >= 0.0) {
                return Err(f.err("gr_m2", format!("must be >= 0, got {gr}")));
            }
            Box::new(Radiation {
                name: n,
                a,
                b,
                gr_m2: gr,
                area_scale,
            })
        }
        "convection" => {
            let surface = f.port("surface", names)?;
            let air = f.port("air", names)?;
            let area = f.positive_source("area_m2", Dimension::AREA, names)?;
            let law = if f.has("h_w_per_m2_k") {
                ConvectionLaw::Fixed(f.req_source(
                    "h_w_per_m2_k",
                    Dimension::HEAT_TRANSFER_COEFFICIENT,
                    names,
                )?)
            } else {
                let geom = f.req_string("geometry")?;
                ConvectionLaw::Free(match geom.as_str() {
                    "horizontal-cylinder" => Surface::HorizontalCylinder {
                        diameter_m: f.positive("diameter_m", Dimension::LENGTH)?,
                    },
                    "vertical-plate" => Surface::VerticalPlate {
                        height_m: f.positive("height_m", Dimension::LENGTH)?,
                    },
                    "horizontal-plate-up" | "horizontal-plate-down" => Surface::HorizontalPlate {
                        length_m: f.positive("length_m", Dimension::LENGTH)?,
                        hot_side_up: geom == "horizontal-plate-up",
                    },
                    o => {
                        return Err(f.err(
                            "geometry",
                            format!("'{o}' (known: horizontal-cylinder, vertical-plate, horizontal-plate-up, horizontal-plate-down), or give h_w_per_m2_k"),
                        ))
                    }
                })
            };
            Box::new(Convection {
                name: n,
                surface,
                air,
                area_m2: area,
                law,
            })
        }
        "tie" => {
            let lump = f.lump("lump", names)?;
            let node = f.node("node", names)?;
            let law = if f.has("ua_w_per_k") {
                TieLaw::Fixed(f.req_source("ua_w_per_k", Dimension::CONDUCTANCE, names)?)
            } else {
                let corr = f.req_string("correlation")?;
                if corr != "duct" {
                    return Err(f.err(
                        "correlation",
                        format!("'{corr}': known: duct (PHYSICS.md 2.3); or give ua_w_per_k"),
                    ));
                }
                let d = f.positive("diameter_m", Dimension::LENGTH)?;
                TieLaw::Duct {
                    diameter_m: d,
                    length_m: f.positive("length_m", Dimension::LENGTH)?,
                    flow_area_m2: f
                        .opt("flow_area_m2", Dimension::AREA)?
                        .unwrap_or(std::f64::consts::PI * d * d / 4.0),
                    wetted_area_m2: f.positive_source("wetted_area_m2", Dimension::AREA, names)?,
                    natural_height_m: f.opt("natural_convection_height_m", Dimension::LENGTH)?,
                    series_conductance_w_per_k: f
                        .opt("series_conductance_w_per_k", Dimension::CONDUCTANCE)?,
                }
            };
            Box::new(Tie {
                name: n,
                lump,
                node,
                law,
            })
        }
        "heater" => Box::new(Heater {
            name: n,
            port: f.port("to", names)?,
            power_w: f.req_source("power_w", Dimension::POWER, names)?,
        }),
        "stube" => {
            let (a, b) = path_ends(f, names)?;
            Box::new(Stube {
                name: n,
                a,
                b,
                geometry: geometry(f)?,
                head_pa: f
                    .source("head_pa", Dimension::PRESSURE, names)?
                    .unwrap_or(Source::Value(0.0)),
            })
        }
        "tube" => {
            let (a, b) = path_ends(f, names)?;
            Box::new(Tube {
                name: n,
                a,
                b,
                geometry: geometry(f)?,
                head_pa: f
                    .source("head_pa", Dimension::PRESSURE, names)?
                    .unwrap_or(Source::Value(0.0)),
                initial_mass_flow_kg_per_s: f
                    .opt("initial_mass_flow_kg_per_s", Dimension::MASS_FLOW)?
                    .unwrap_or(0.0),
            })
        }
        "orifice" => {
            let (a, b) = path_ends(f, names)?;
            Box::new(Orifice {
                name: n,
                a,
                b,
                cda_m2: f.req_source("cda_m2", Dimension::AREA, names)?,
                transition_pa: f.opt("transition_pa", Dimension::PRESSURE)?.unwrap_or(100.0),
            })
        }
        "mass-flow" => {
            let (a, b) = path_ends(f, names)?;
            Box::new(FlowSource {
                name: n,
                a,
                b,
                flow: SetFlow::Mass(f.req_source("mass_flow_kg_per_s", Dimension::MASS_FLOW, names)?),
                ideal_pump: f.bool("ideal_pump")?.unwrap_or(false),
            })
        }
        "volume-flow" => {
            let (a, b) = path_ends(f, names)?;
            Box::new(FlowSource {
                name: n,
                a,
                b,
                flow: SetFlow::Volume(f.req_source("volume_flow_m3_per_s", Dimension::VOLUME_FLOW, names)?),
                ideal_pump: f.bool("ideal_pump")?.unwrap_or(false),
            })
        }
        "check-valve" => {
            let (a, b) = path_ends(f, names)?;
            let crack = f.non_negative("crack_pressure_pa", Dimension::PRESSURE, None)?;
            let full = f.req("full_open_pressure_pa", Dimension::PRESSURE)?;
            if !(full > crack) {
                return Err(f.err(
                    "full_open_pressure_pa",
                    format!("must exceed crack_pressure_pa = {crack}, got {full}"),
                ));
            }
            Box::new(CheckValve {
                name: n,
                a,
                b,
                crack_pa: crack,
                full_open_pa: full,
                cda_m2: f.positive("cda_m2", Dimension::AREA)?,
                leakage_m3_per_s_pa: f.non_negative("leakage_m3_per_s_pa", Dimension::NONE, Some(1e-13))?,
                transition_pa: f.opt("transition_pa", Dimension::PRESSURE)?.unwrap_or(100.0),
            })
        }
        "relief-valve" => {
            let (a, b) = path_ends(f, names)?;
            Box::new(ReliefValve {
                name: n,
                a,
                b,
                crack_pa: f.positive_source("crack_pressure_pa", Dimension::PRESSURE, names)?,
                gain_m3_per_s_pa: f.positive("flow_gain_m3_per_s_pa", Dimension::NONE)?,
                smoothing_pa: f.opt("smoothing_pa", Dimension::PRESSURE)?.unwrap_or(1e3),
                leakage_m3_per_s_pa: f.non_negative("leakage_m3_per_s_pa", Dimension::NONE, Some(1e-13))?,
            })
        }
        "balance-flow" => {
            let (a, b) = path_ends(f, names)?;
            let paper_compat = match &lumps[a].kind {
                FluidKind::Imposed { paper_compat, .. } => *paper_compat,
                _ => {
                    return Err(f.err(
                        "from",
                        format!(
                            "lump '{}' is not an imposed-pressure lump: a balance flow closes the mass balance of a lump whose pressure is given (type = \"imposed\")",
                            lumps[a].name
                        ),
                    ))
                }
            };
            Box::new(BalanceFlow {
                name: n,
                a,
                b,
                paper_compat,
            })
        }
        "pump" => {
            let inlet = f.lump("inlet", names)?;
            let outlet = f.lump("outlet", names)?;
            let case = f.opt_lump("case", names)?;
            let body = f.opt_lump("body", names)?;
            let replenish = f.opt_lump("replenish", names)?;
            if body.is_some() && case.is_none() {
                return Err(f.err(
                    "case",
                    "a pump with a body (closed-circuit CV I) needs a case lump for its leakage",
                ));
            }
            let vd = f.positive("displacement_m3_per_rev", Dimension::VOLUME)?;
            let speed = f.req_source("speed_rad_per_s", Dimension::FREQUENCY, names)?;
            let x = f
                .source("displacement_fraction", Dimension::NONE, names)?
                .unwrap_or(Source::Value(1.0));
            // the case-drain law fitted by `lumpkit fit case-drain` (PHYSICS.md 7.4), by reference
            let drain = match f.string("case_drain_file")? {
                None => None,
                Some(rel) => {
                    let path = base.join(&rel);
                    let fr = crate::lumpfile::LumpFragment::read(&path)
                        .map_err(|e| f.err("case_drain_file", e.to_string()))?;
                    let law = fr.case_drain.ok_or_else(|| {
                        f.err(
                            "case_drain_file",
                            format!("{} has no [case_drain] law", path.display()),
                        )
                    })?;
                    Some(law)
                }
            };
            let leakage_kind = f.string("leakage")?;
            let leakage = match (leakage_kind.as_deref(), &drain) {
                (None | Some("power-law"), Some(law)) => Leakage::PowerLaw {
                    reference_flow_m3_per_s: law.reference_flow_m3_per_s,
                    reference_temperature_k: law.reference_temperature_k,
                    exponent: law.exponent,
                    discharge_coefficient: law.discharge_flow_coefficient,
                    discharge_reference_m3_per_s: law.max_discharge_flow_m3_per_s.unwrap_or(1.0),
                    reference_pressure_pa: f.opt("case_drain_reference_pressure_pa", Dimension::PRESSURE)?,
                },
                (Some(o), Some(_)) => {
                    return Err(f.err(
                        "leakage",
                        format!("'{o}' conflicts with case_drain_file (a power law)"),
                    ))
                }
                (k, None) => match k {
                    None | Some("none") => Leakage::None,
                    Some("wilson") => Leakage::Wilson {
                        laminar: f.non_negative("leakage_laminar_coefficient", Dimension::NONE, None)?,
                        speed: f.non_negative("leakage_speed_coefficient", Dimension::NONE, Some(0.0))?,
                    },
                    Some("power-law") => Leakage::PowerLaw {
                        reference_flow_m3_per_s: f
                            .positive("case_drain_reference_flow_m3_per_s", Dimension::VOLUME_FLOW)?,
                        reference_temperature_k: f
                            .positive("case_drain_reference_temperature_k", Dimension::TEMPERATURE)?,
                        exponent: f.req("case_drain_exponent", Dimension::NONE)?,
                        discharge_coefficient: f.non_negative(
                            "case_drain_discharge_coefficient",
                            Dimension::NONE,
                            Some(0.0),
                        )?,
                        discharge_reference_m3_per_s: f
                            .opt("case_drain_discharge_reference_m3_per_s", Dimension::VOLUME_FLOW)?
                            .unwrap_or(1.0),
                        reference_pressure_pa: f
                            .opt("case_drain_reference_pressure_pa", Dimension::PRESSURE)?,
                    },
                    Some("efficiency") => Leakage::Efficiency(f.efficiency("volumetric_efficiency")?),
                    Some(o) => {
                        return Err(f.err(
                            "leakage",
                            format!("'{o}' (known: none, wilson, power-law, efficiency)"),
                        ))
                    }
                },
            };
            let torque_loss = match f.string("torque_loss")?.as_deref() {
                None | Some("none") => TorqueLoss::None,
                Some("wilson") => TorqueLoss::Wilson {
                    viscous: f.non_negative("torque_viscous_coefficient", Dimension::NONE, None)?,
                    friction: f.non_negative("torque_friction_coefficient", Dimension::NONE, None)?,
                    constant_n_m: f.non_negative("torque_constant_n_m", Dimension::NONE, Some(0.0))?,
                },
                Some("efficiency") => TorqueLoss::Efficiency(f.efficiency("hydromechanical_efficiency")?),
                Some(o) => {
                    return Err(f.err("torque_loss", format!("'{o}' (known: none, wilson, efficiency)")))
                }
            };
            let case_heat = match (
                f.opt("case_heat_fraction", Dimension::NONE)?,
                f.opt("case_heat_share_of_total_loss", Dimension::NONE)?,
            ) {
                (Some(x), None) => CaseHeat::Fraction(x),
                (None, Some(s)) => CaseHeat::ShareOfTotal(s),
                (None, None) => match drain.as_ref().and_then(|l| l.loss_heat_share) {
                    Some(s) => CaseHeat::ShareOfTotal(s),
                    None => CaseHeat::Fraction(0.0),
                },
                _ => {
                    return Err(f.err(
                        "case_heat_fraction",
                        "give case_heat_fraction or case_heat_share_of_total_loss, not both",
                    ))
                }
            };
            let share = match case_heat {
                CaseHeat::Fraction(x) | CaseHeat::ShareOfTotal(x) => x,
            };
            if !(0.0..=1.0).contains(&share) {
                return Err(f.err("case_heat_fraction", format!("must be in [0, 1], got {share}")));
            }
            if case.is_none() && share > 0.0 {
                return Err(f.err("case", "a loss-heat share to the case needs a case lump"));
            }
            let compensator = match f.opt("compensator_pressure_pa", Dimension::PRESSURE)? {
                None => None,
                Some(p) => Some(Compensator {
                    pressure_pa: p,
                    band_pa: f.positive("compensator_band_pa", Dimension::PRESSURE)?,
                }),
            };
            Box::new(Pump {
                name: n,
                compensator,
                inlet,
                outlet,
                case,
                body,
                replenish,
                displacement_m3_per_rev: vd,
                speed_rad_per_s: speed,
                displacement_fraction: x,
                leakage,
                torque_loss,
                case_heat,
            })
        }
        "cylinder" => {
            let a = f.lump("chamber_a", names)?;
            let b = f.lump("chamber_b", names)?;
            let bore = f.positive("bore_m", Dimension::LENGTH)?;
            let rod = f.positive("rod_m", Dimension::LENGTH)?;
            if rod >= bore {
                return Err(f.err(
                    "rod_m",
                    format!("rod diameter {rod} m must be less than the bore {bore} m"),
                ));
            }
            let _ = lumps;
            Box::new(Cylinder {
                name: n,
                chamber_a: a,
                chamber_b: b,
                bore_m: bore,
                rod_m: rod,
                stroke_m: f.positive("stroke_m", Dimension::LENGTH)?,
                dead_volume_a_m3: f.positive("dead_volume_a_m3", Dimension::VOLUME)?,
                dead_volume_b_m3: f.positive("dead_volume_b_m3", Dimension::VOLUME)?,
                position: f.signal("position_m", names)?,
                leakage_m3_per_s_pa: f.non_negative("leakage_m3_per_s_pa", Dimension::NONE, Some(0.0))?,
                minimum_volume_m3: f.positive("minimum_volume_m3", Dimension::VOLUME)?,
            })
        }
        "cooler" => Box::new(Cooler {
            name: n,
            lump: f.lump("lump", names)?,
            inlet: f.lump("inlet", names)?,
            air: f.port("air", names)?,
            a_w_per_k: f.non_negative("a_w_per_k", Dimension::CONDUCTANCE, None)?,
            b_w_per_k: f.non_negative("b_w_per_k", Dimension::CONDUCTANCE, None)?,
            fan_pressure_pa: f.req_source("fan_pressure_pa", Dimension::PRESSURE, names)?,
            reference_pressure_pa: f
                .opt("reference_pressure_pa", Dimension::PRESSURE)?
                .unwrap_or(15e5),
            reference_flow_m3_per_s: f
                .opt("reference_flow_m3_per_s", Dimension::VOLUME_FLOW)?
                .unwrap_or(5.54e-4),
            size_scale: f.non_negative("size_scale", Dimension::NONE, Some(1.0))?,
        }),
        other => {
            return Err(f.err(
                "type",
                format!(
                    "unknown component type '{other}' (known: {})",
                    COMPONENT_TYPES.join(", ")
                ),
            ))
        }
    })
}

/// `[[include]] file = "part.toml", parameters = { side = "a" }`: the part's text with every
/// `${key}` replaced by its parameter is read as TOML; its arrays of tables (signals, lumps,
/// nodes, components, plots, metrics) follow the including file's, and its single tables
/// (`circuit`, `simulation`, `report`) fill only the keys the including file leaves out. Paths in
/// a part resolve from the including circuit's folder. Parts may include parts (8 levels).
fn expand_includes(root: &mut toml::Table, file: &Path, depth: usize) -> Result<(), CircuitError> {
    let Some(inc) = root.remove("include") else {
        return Ok(());
    };
    let err = |place: String, message: String| CircuitError::Field {
        file: file.into(),
        place,
        message,
    };
    if depth >= 8 {
        return Err(err(
            "include".into(),
            "includes nest deeper than 8 levels (a cycle?)".into(),
        ));
    }
    let list = match inc {
        toml::Value::Array(a) => a,
        _ => return Err(err("include".into(), "expected [[include]] tables".into())),
    };
    let base = file.parent().unwrap_or(Path::new("."));
    for (i, item) in list.iter().enumerate() {
        let place = format!("include[{i}]");
        let t = item
            .as_table()
            .ok_or_else(|| err(place.clone(), "expected a table { file, parameters }".into()))?;
        for k in t.keys() {
            if k != "file" && k != "parameters" {
                return Err(err(
                    format!("{place}.{k}"),
                    "unknown field (known: file, parameters)".into(),
                ));
            }
        }
        let rel = t
            .get("file")
            .and_then(|v| v.as_str())
            .ok_or_else(|| err(format!("{place}.file"), "missing (a path)".into()))?;
        let part_path = base.join(rel);
        let mut text = std::fs::read_to_string(&part_path).map_err(|e| CircuitError::Io {
            file: part_path.clone(),
            source: e,
        })?;
        if let Some(params) = t.get("parameters") {
            let params = params.as_table().ok_or_else(|| {
                err(
                    format!("{place}.parameters"),
                    "expected a table key = value".into(),
                )
            })?;
            for (k, v) in params {
                let value = match v {
                    toml::Value::String(s) => s.clone(),
                    toml::Value::Integer(x) => x.to_string(),
                    toml::Value::Float(x) => format!("{x:?}"),
                    toml::Value::Boolean(b) => b.to_string(),
                    _ => {
                        return Err(err(
                            format!("{place}.parameters.{k}"),
                            "expected a string, number or boolean".into(),
                        ))
                    }
                };
                text = text.replace(&format!("${{{k}}}"), &value);
            }
        }
        if let Some((line, l)) = text.lines().enumerate().find(|(_, l)| l.contains("${")) {
            return Err(CircuitError::Field {
                file: part_path.clone(),
                place: format!("line {}", line + 1),
                message: format!("a parameter the include at {place} does not set: {}", l.trim()),
            });
        }
        let mut part: toml::Table = toml::from_str(&text).map_err(|e| CircuitError::Parse {
            file: part_path.clone(),
            message: e.to_string(),
        })?;
        // a part's own includes resolve from the part's folder
        expand_includes(&mut part, &part_path, depth + 1)?;
        for (key, value) in part {
            match (root.get_mut(&key), value) {
                (None, v) => {
                    root.insert(key, v);
                }
                (Some(toml::Value::Array(a)), toml::Value::Array(b)) => a.extend(b),
                (Some(toml::Value::Table(a)), toml::Value::Table(b)) => {
                    for (k, v) in b {
                        a.entry(k).or_insert(v);
                    }
                }
                _ => {
                    return Err(CircuitError::Field {
                        file: part_path.clone(),
                        place: key,
                        message: "a section of another shape than in the including file".into(),
                    })
                }
            }
        }
    }
    Ok(())
}

/// Apply `"section-or-name.field" = value` overrides: a name of a lump, node, component or
/// signal, or `simulation`/`circuit`, then a field. The name may hold `*` wildcards (every
/// match that has the field), and `name.field:scale` multiplies the field by the value instead
/// of setting it (a sensitivity study scales a group of different values together).
fn apply_overrides(
    root: &mut toml::Table,
    overrides: &BTreeMap<String, f64>,
    file: &Path,
) -> Result<(), CircuitError> {
    for (key, value) in overrides {
        let bad = |message: String| CircuitError::Field {
            file: file.into(),
            place: key.clone(),
            message,
        };
        // `name.field:scale` multiplies the field instead of setting it
        let (target, scale) = match key.strip_suffix(":scale") {
            Some(t) => (t, true),
            None => (key.as_str(), false),
        };
        let (obj, field) = target
            .rsplit_once('.')
            .ok_or_else(|| bad("an override is 'name.field' (or 'name.field:scale')".into()))?;
        let set = |t: &mut toml::Table, what: &str| -> Result<(), CircuitError> {
            let new = if scale {
                let old = t
                    .get(field)
                    .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
                let old = old.ok_or_else(|| {
                    bad(format!(
                        "'{what}'.{field} is {}, not a number to scale",
                        t.get(field).map_or("missing".to_string(), |v| v.to_string())
                    ))
                })?;
                old * value
            } else {
                *value
            };
            t.insert(field.to_string(), toml::Value::Float(new));
            Ok(())
        };
        let mut matched = 0;
        if obj == "simulation" || obj == "circuit" {
            if let Some(toml::Value::Table(t)) = root.get_mut(obj) {
                set(t, obj)?;
                matched += 1;
            }
        }
        for section in ["lump", "node", "component", "signal"] {
            if let Some(toml::Value::Array(a)) = root.get_mut(section) {
                for v in a.iter_mut() {
                    if let Some(t) = v.as_table_mut() {
                        let Some(name) = t.get("name").and_then(|n| n.as_str()).map(str::to_string) else {
                            continue;
                        };
                        if !glob_match(obj, &name) {
                            continue;
                        }
                        if !t.contains_key(field) {
                            if obj.contains('*') {
                                // a pattern varies the field where it exists
                                continue;
                            }
                            return Err(bad(format!("'{obj}' has no field '{field}' to vary")));
                        }
                        set(t, &name)?;
                        matched += 1;
                    }
                }
            }
        }
        if matched == 0 {
            return Err(bad(if obj.contains('*') {
                format!("no lump, node, component or signal matching '{obj}' has a field '{field}'")
            } else {
                format!("no lump, node, component or signal named '{obj}'")
            }));
        }
    }
    Ok(())
}

/// Whether `name` matches `pattern`, where `*` stands for any run of characters (or none).
fn glob_match(pattern: &str, name: &str) -> bool {
    let parts: Vec<&str> = pattern.split('*').collect();
    if parts.len() == 1 {
        return pattern == name;
    }
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    if !name.starts_with(first) || name.len() < first.len() + last.len() || !name.ends_with(last) {
        return false;
    }
    let mut rest = &name[first.len()..name.len() - last.len()];
    for part in &parts[1..parts.len() - 1] {
        match rest.find(part) {
            Some(i) => rest = &rest[i + part.len()..],
            None => return false,
        }
    }
    true
}
