//! The reduction spec (TOML), read by `lumpkit reduce MESH --spec FILE` (or `MESH.toml` next to
//! the mesh when it exists).
//!
//! ```toml
//! length_unit = "mm"                      # mesh unit; --length-unit wins
//! material = "aluminium-6061"             # every volume group; or [materials] per group, as in solve
//! reference_temperature_k = "60 degF"     # properties are evaluated here (a linear reduction);
//!                                         # the lump file scales capacitance with c(T)/c(T_ref)
//!
//! [[terminals]]                           # each a surface group; unlisted groups are adiabatic
//! group = "passages_1_3"
//! role = "passage"                        # passage | post | exterior
//! h_w_per_m2_k = 2000                     # film (or contact conductance per area for a post)
//!                                         # or, instead of h, a correlation (PHYSICS.md 2.3):
//! # [terminals.film]                      # Hausen laminar entry / Gnielinski with the short-
//! # correlation = "short-duct"            # duct factor, blended in transition
//! # fluid = "mil-prf-83282"               # hlp32 | mil-prf-83282 | mil-prf-5606
//! # flow_m3_per_s = "2 gpm"
//! # hydraulic_diameter_m = "6 mm"
//! # length_m = "80 mm"
//! # flow_area_m2 = ...                    # default: circular, pi D^2 / 4
//! # temperature_k = "60 degF"             # property temperature, default the reference
//!
//! [step]
//! amplitude_k = 1.0                       # step of each terminal's fluid temperature
//! duration_s = 3000                       # or omit for 8 x the slowest time constant
//! method = "krylov"                       # "krylov" (default): rational Krylov projection of
//!                                         # the FEM system, exact in time (reduce::krylov);
//!                                         # "crank-nicolson": time stepping on the stretches
//! steps_per_stretch = 30                  # 5 graded stretches, one factorization each (the
//!                                         # record's times; Crank-Nicolson's steps)
//!
//! [network]
//! internal_nodes = "auto"                 # "auto": cluster family (nodes grouped from the FEM
//!                                         # fields, see reduce::cluster); a number: the paper's
//!                                         # topology, one contact node per terminal plus that
//!                                         # many fully linked internal nodes
//! nodes = "auto"                          # cluster family: node count, or "auto" (2N, 3N, ...)
//! max_nodes = 60                          # cluster family: largest count tried
//! max_internal_nodes = 3                  # paper topology: largest count tried
//! target_error = 0.02                     # PHYSICS.md 7.2 metric, every terminal
//! coupling_floor = 1e-3                   # judged error: denominators floored at this
//!                                         # fraction of the input's largest response
//!
//! [[operating_states]]                    # effective mass of one lump per state (PHYSICS.md 7.3)
//! name = "static"
//! flowing = ["servo_valve"]               # terminals whose fluid follows the ramp
//! stagnant_h_w_per_m2_k = 0               # film on the other passages (0: adiabatic)
//! others = "adiabatic"                    # or "held": other terminals keep their film to fluid
//!                                         # at the reference temperature
//! ramp_from_k = "60 degF"
//! ramp_to_k = "250 degF"
//! ramp_duration_s = 480
//! window_s = 480
//! ```

use super::fit::FitOptions;
use crate::materials::{Library, Material, Property};
use crate::mesh::Mesh;
use crate::units::{parse_quantity, Dimension};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Errors in a reduction spec or the flags that replace it.
pub type ReduceSpecError = crate::io::FileError;

/// Terminal role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// A flow passage (film to the fluid).
    Passage,
    /// A mounting post conducting to structure.
    Post,
    /// The outside, convecting to purge gas or air.
    Exterior,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum Q {
    Number(f64),
    Text(String),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTerminal {
    group: String,
    role: Role,
    h_w_per_m2_k: Option<Q>,
    film: Option<RawFilm>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFilm {
    correlation: Option<String>,
    fluid: String,
    flow_m3_per_s: Q,
    hydraulic_diameter_m: Q,
    length_m: Q,
    flow_area_m2: Option<Q>,
    temperature_k: Option<Q>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawStep {
    amplitude_k: Option<f64>,
    duration_s: Option<f64>,
    steps_per_stretch: Option<usize>,
    method: Option<String>,
}

/// How the reduction computes its transient step responses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransientMethod {
    /// Rational Krylov projection, exact in time ([`crate::reduce::krylov`]).
    Krylov,
    /// Crank–Nicolson on the graded stretches.
    CrankNicolson,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum NodeCount {
    Number(usize),
    Text(String),
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawNetwork {
    internal_nodes: Option<NodeCount>,
    max_internal_nodes: Option<usize>,
    nodes: Option<NodeCount>,
    max_nodes: Option<usize>,
    target_error: Option<f64>,
    coupling_floor: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawState {
    name: String,
    flowing: Vec<String>,
    stagnant_h_w_per_m2_k: Option<f64>,
    others: Option<String>,
    ramp_from_k: Q,
    ramp_to_k: Q,
    ramp_duration_s: f64,
    window_s: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum RawMat {
    Name(String),
    Inline {
        conductivity_w_per_m_k: f64,
        density_kg_per_m3: f64,
        specific_heat_j_per_kg_k: f64,
    },
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    length_unit: Option<String>,
    material: Option<String>,
    #[serde(default)]
    materials: BTreeMap<String, RawMat>,
    reference_temperature_k: Option<Q>,
    #[serde(default)]
    terminals: Vec<RawTerminal>,
    #[serde(default)]
    step: RawStep,
    #[serde(default)]
    network: RawNetwork,
    #[serde(default)]
    operating_states: Vec<RawState>,
}

/// A reduction spec (from a file, or built from command-line flags).
#[derive(Debug, Clone)]
pub struct ReduceSpec {
    /// Source (a file, or `<command line>`).
    pub file: PathBuf,
    raw: RawSpec,
    /// Default film for terminals when built from flags (W/(m2 K)).
    cli_h: Option<f64>,
    /// Material override from `--material` (library name or `k=..,rho=..,cp=..`).
    pub cli_material: Option<String>,
    /// Extra materials.
    pub library: Library,
}

/// A terminal bound to the mesh.
#[derive(Debug, Clone)]
pub struct BoundTerminal {
    /// Name (surface group).
    pub name: String,
    /// Group index.
    pub group: usize,
    /// Role.
    pub role: Role,
    /// Film (W/(m2 K)).
    pub h_w_per_m2_k: f64,
    /// How the film was obtained when a correlation gave it.
    pub film: Option<FilmCorrelation>,
}

/// A terminal film from the short-duct correlation of PHYSICS.md 2.3 (see
/// [`crate::correlations::duct_nusselt`]), with the numbers that produced it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FilmCorrelation {
    /// Terminal.
    pub terminal: String,
    /// Correlation name.
    pub correlation: String,
    /// Fluid name.
    pub fluid: String,
    /// Bulk temperature of the properties (K).
    pub temperature_k: f64,
    /// Volume flow (m3/s).
    pub flow_m3_per_s: f64,
    /// Hydraulic diameter (m).
    pub hydraulic_diameter_m: f64,
    /// Duct length (m).
    pub length_m: f64,
    /// Mean velocity (m/s).
    pub velocity_m_per_s: f64,
    /// Reynolds number.
    pub reynolds: f64,
    /// Prandtl number.
    pub prandtl: f64,
    /// Mean Nusselt number.
    pub nusselt: f64,
    /// Regime.
    pub regime: crate::correlations::Regime,
    /// Film coefficient (W/(m2 K)).
    pub h_w_per_m2_k: f64,
}

/// An operating state bound to the terminals.
#[derive(Debug, Clone)]
pub struct BoundState {
    /// Name.
    pub name: String,
    /// Indices of flowing terminals.
    pub flowing: Vec<usize>,
    /// Film on non-flowing passages.
    pub stagnant_h_w_per_m2_k: f64,
    /// Other terminals keep their film (to fluid at the reference temperature).
    pub hold_others: bool,
    /// Ramp start (K).
    pub ramp_from_k: f64,
    /// Ramp end (K).
    pub ramp_to_k: f64,
    /// Ramp duration (s).
    pub ramp_duration_s: f64,
    /// Fitting window (s).
    pub window_s: f64,
}

/// Everything the reduction needs, validated.
#[derive(Debug, Clone)]
pub struct BoundReduce {
    /// Terminals.
    pub terminals: Vec<BoundTerminal>,
    /// Constant materials at the reference temperature, per volume group.
    pub materials: Vec<Material>,
    /// The original (possibly temperature-dependent) materials, per volume group.
    pub source_materials: Vec<Material>,
    /// Reference temperature (K).
    pub reference_temperature_k: f64,
    /// Record duration (s), None for automatic.
    pub duration_s: Option<f64>,
    /// Steps per stretch.
    pub steps_per_stretch: usize,
    /// How the transient responses are computed.
    pub transient_method: TransientMethod,
    /// Step amplitude (K).
    pub step_amplitude_k: f64,
    /// Fit options.
    pub fit: FitOptions,
    /// Operating states.
    pub states: Vec<BoundState>,
}

impl ReduceSpec {
    /// Read a spec file.
    pub fn read(path: &Path, library: Library) -> Result<Self, ReduceSpecError> {
        let raw: RawSpec = crate::io::read_toml(path)?;
        if raw.terminals.is_empty() {
            return Err(ReduceSpecError::field(
                path,
                "terminals",
                "the spec lists no [[terminals]]",
            ));
        }
        Ok(Self {
            file: path.into(),
            raw,
            cli_h: None,
            cli_material: None,
            library,
        })
    }

    /// A spec from flags: every surface group except `exterior` is a passage with film `h`;
    /// `exterior` is adiabatic.
    pub fn from_flags(
        mesh: &Mesh,
        h_w_per_m2_k: f64,
        amplitude_k: f64,
        duration_s: Option<f64>,
        material: Option<String>,
        library: Library,
    ) -> Result<Self, ReduceSpecError> {
        let file = PathBuf::from("<command line>");
        let terminals: Vec<RawTerminal> = mesh
            .surface_groups
            .iter()
            .filter(|g| g.name != "exterior")
            .map(|g| RawTerminal {
                group: g.name.clone(),
                role: Role::Passage,
                h_w_per_m2_k: Some(Q::Number(h_w_per_m2_k)),
                film: None,
            })
            .collect();
        if terminals.is_empty() {
            return Err(ReduceSpecError::field(
                &file,
                "mesh",
                "the mesh has no surface group other than 'exterior' to use as a terminal",
            ));
        }
        let raw = RawSpec {
            terminals,
            step: RawStep {
                amplitude_k: Some(amplitude_k),
                duration_s,
                steps_per_stretch: None,
                method: None,
            },
            ..Default::default()
        };
        Ok(Self {
            file,
            raw,
            cli_h: Some(h_w_per_m2_k),
            cli_material: material,
            library,
        })
    }

    /// The mesh unit asked for, if any.
    pub fn length_unit(&self) -> Option<&str> {
        self.raw.length_unit.as_deref()
    }

    /// A terminal film from the short-duct correlation (PHYSICS.md 2.3).
    fn film(
        &self,
        f: &RawFilm,
        terminal: &str,
        field: &str,
        t_ref: f64,
    ) -> Result<FilmCorrelation, ReduceSpecError> {
        let err = |k: &str, m: String| ReduceSpecError::field(&self.file, format!("{field}.{k}"), m);
        let name = f.correlation.clone().unwrap_or_else(|| "short-duct".into());
        if name != "short-duct" {
            return Err(err(
                "correlation",
                format!("unknown correlation '{name}' (short-duct)"),
            ));
        }
        let positive = |q: &Q, dim: Dimension, k: &str| -> Result<f64, ReduceSpecError> {
            let v = self.q(q, dim, &format!("{field}.{k}"))?;
            if v > 0.0 {
                Ok(v)
            } else {
                Err(err(k, format!("must be > 0, got {v}")))
            }
        };
        let flow = positive(&f.flow_m3_per_s, Dimension::VOLUME_FLOW, "flow_m3_per_s")?;
        let d = positive(&f.hydraulic_diameter_m, Dimension::LENGTH, "hydraulic_diameter_m")?;
        let l = positive(&f.length_m, Dimension::LENGTH, "length_m")?;
        let area = match &f.flow_area_m2 {
            Some(q) => positive(q, Dimension::AREA, "flow_area_m2")?,
            None => std::f64::consts::PI * d * d / 4.0,
        };
        let t = match &f.temperature_k {
            Some(q) => positive(q, Dimension::TEMPERATURE, "temperature_k")?,
            None => t_ref,
        };
        let fluid = crate::fit::fluids::Fluid::builtin(&f.fluid).map_err(|e| err("fluid", e.to_string()))?;
        let (Some(mu), Some(k)) = (fluid.viscosity(t), fluid.conductivity(t)) else {
            return Err(err(
                "fluid",
                format!(
                    "fluid '{}' has no viscosity or conductivity data for a film correlation",
                    f.fluid
                ),
            ));
        };
        let rho = fluid.density(t);
        let cp = fluid.specific_heat(t);
        let u = flow / area;
        let re = rho * u * d / mu;
        let pr = mu * cp / k;
        let (nu, regime) = crate::correlations::duct_nusselt(re, pr, d / l);
        Ok(FilmCorrelation {
            terminal: terminal.into(),
            correlation: name,
            fluid: f.fluid.clone(),
            temperature_k: t,
            flow_m3_per_s: flow,
            hydraulic_diameter_m: d,
            length_m: l,
            velocity_m_per_s: u,
            reynolds: re,
            prandtl: pr,
            nusselt: nu,
            regime,
            h_w_per_m2_k: nu * k / d,
        })
    }

    fn q(&self, q: &Q, dim: Dimension, field: &str) -> Result<f64, ReduceSpecError> {
        let v = match q {
            Q::Number(v) => *v,
            Q::Text(t) => parse_quantity(t, dim)
                .map_err(|e| ReduceSpecError::field(&self.file, field, e.to_string()))?,
        };
        if !v.is_finite() {
            return Err(ReduceSpecError::field(
                &self.file,
                field,
                format!("must be finite, got {v}"),
            ));
        }
        Ok(v)
    }

    /// Bind to a mesh.
    pub fn bind(&self, mesh: &Mesh) -> Result<BoundReduce, ReduceSpecError> {
        let f = &self.file;
        let err = |field: &str, why: String| ReduceSpecError::field(f, field, why);
        let t_ref = match &self.raw.reference_temperature_k {
            Some(q) => self.q(q, Dimension::TEMPERATURE, "reference_temperature_k")?,
            None => 293.15,
        };
        if t_ref <= 0.0 {
            return Err(err(
                "reference_temperature_k",
                format!("must be > 0 K, got {t_ref} (write \"60 degF\" for other units)"),
            ));
        }
        // Materials.
        let mut source = Vec::new();
        for g in &mesh.volume_groups {
            let pick = if let Some(m) = &self.cli_material {
                self.library
                    .resolve(m)
                    .map_err(|e| err("--material", e.to_string()))?
            } else if let Some(r) = self.raw.materials.get(&g.name) {
                match r {
                    RawMat::Name(n) => self
                        .library
                        .resolve(n)
                        .map_err(|e| err(&format!("materials.{}", g.name), e.to_string()))?,
                    RawMat::Inline {
                        conductivity_w_per_m_k,
                        density_kg_per_m3,
                        specific_heat_j_per_kg_k,
                    } => {
                        for (n, v) in [
                            ("conductivity_w_per_m_k", conductivity_w_per_m_k),
                            ("density_kg_per_m3", density_kg_per_m3),
                            ("specific_heat_j_per_kg_k", specific_heat_j_per_kg_k),
                        ] {
                            if !(*v > 0.0) {
                                return Err(err(
                                    &format!("materials.{}.{n}", g.name),
                                    format!("must be > 0, got {v}"),
                                ));
                            }
                        }
                        Material::constant(
                            &g.name,
                            *conductivity_w_per_m_k,
                            *density_kg_per_m3,
                            *specific_heat_j_per_kg_k,
                        )
                    }
                }
            } else if let Some(m) = &self.raw.material {
                self.library
                    .resolve(m)
                    .map_err(|e| err("material", e.to_string()))?
            } else if self.library.contains(&g.name) {
                self.library
                    .resolve(&g.name)
                    .map_err(|e| err("material", e.to_string()))?
            } else {
                return Err(err(
                    "material",
                    format!(
                        "volume group '{}' has no material: give --material (a library entry: {}; or k=167,rho=2700,cp=896 in SI) or `material = \"...\"` in the spec",
                        g.name,
                        self.library.names().join(", ")
                    ),
                ));
            };
            source.push(pick);
        }
        let materials: Vec<Material> = source
            .iter()
            .map(|m| Material {
                name: m.name.clone(),
                description: format!("{} at {:.2} K", m.name, t_ref),
                density_kg_per_m3: m.density_kg_per_m3,
                conductivity_w_per_m_k: Property::Constant(m.conductivity_w_per_m_k.at(t_ref)),
                specific_heat_j_per_kg_k: Property::Constant(m.specific_heat_j_per_kg_k.at(t_ref)),
                emissivity: m.emissivity,
            })
            .collect();
        // Terminals.
        let mut terminals = Vec::new();
        for (k, t) in self.raw.terminals.iter().enumerate() {
            let field = format!("terminals[{k}] ({})", t.group);
            let group = mesh
                .surface_group(&t.group)
                .map_err(|e| err(&field, e.to_string()))?;
            if terminals.iter().any(|b: &BoundTerminal| b.group == group) {
                return Err(err(
                    &field,
                    format!("surface group '{}' is listed twice", t.group),
                ));
            }
            let (h, film) = match (&t.h_w_per_m2_k, &t.film) {
                (Some(q), None) => (
                    self.q(
                        q,
                        Dimension::HEAT_TRANSFER_COEFFICIENT,
                        &format!("{field}.h_w_per_m2_k"),
                    )?,
                    None,
                ),
                (None, Some(f)) => {
                    let fc = self.film(f, &t.group, &format!("{field}.film"), t_ref)?;
                    (fc.h_w_per_m2_k, Some(fc))
                }
                (Some(_), Some(_)) => {
                    return Err(err(
                        &field,
                        "give h_w_per_m2_k or [film], not both (a film is counted once)".into(),
                    ))
                }
                (None, None) => {
                    return Err(err(
                        &field,
                        "no film: give h_w_per_m2_k or a [terminals.film] correlation".into(),
                    ))
                }
            };
            if !(h > 0.0) {
                return Err(err(
                    &format!("{field}.h_w_per_m2_k"),
                    format!("must be > 0, got {h}"),
                ));
            }
            terminals.push(BoundTerminal {
                name: t.group.clone(),
                group,
                role: t.role,
                h_w_per_m2_k: h,
                film,
            });
        }
        let _ = self.cli_h;
        let amp = self.raw.step.amplitude_k.unwrap_or(1.0);
        if !(amp != 0.0 && amp.is_finite()) {
            return Err(err("step.amplitude_k", format!("must be non-zero, got {amp}")));
        }
        if let Some(d) = self.raw.step.duration_s {
            if !(d > 0.0) {
                return Err(err("step.duration_s", format!("must be > 0, got {d}")));
            }
        }
        let steps = self.raw.step.steps_per_stretch.unwrap_or(30);
        if steps < 4 {
            return Err(err(
                "step.steps_per_stretch",
                format!("must be >= 4, got {steps}"),
            ));
        }
        let transient_method = match self.raw.step.method.as_deref() {
            None | Some("krylov") => TransientMethod::Krylov,
            Some("crank-nicolson") => TransientMethod::CrankNicolson,
            Some(other) => {
                return Err(err(
                    "step.method",
                    format!("unknown method '{other}'; choices: krylov, crank-nicolson"),
                ))
            }
        };
        let mut fit = FitOptions::default();
        match &self.raw.network.internal_nodes {
            None => {}
            Some(NodeCount::Number(n)) => fit.internal_nodes = Some(*n),
            Some(NodeCount::Text(t)) if t == "auto" => {}
            Some(NodeCount::Text(t)) => {
                return Err(err(
                    "network.internal_nodes",
                    format!("'{t}' is not a number or \"auto\""),
                ))
            }
        }
        if let Some(m) = self.raw.network.max_internal_nodes {
            fit.max_internal_nodes = m;
        }
        match &self.raw.network.nodes {
            None => {}
            Some(NodeCount::Number(n)) if *n >= 1 => fit.nodes = Some(*n),
            Some(NodeCount::Text(t)) if t == "auto" => {}
            Some(NodeCount::Number(n)) => {
                return Err(err("network.nodes", format!("must be >= 1, got {n}")));
            }
            Some(NodeCount::Text(t)) => {
                return Err(err("network.nodes", format!("'{t}' is not a number or \"auto\"")));
            }
        }
        if let Some(m) = self.raw.network.max_nodes {
            if m < 1 {
                return Err(err("network.max_nodes", format!("must be >= 1, got {m}")));
            }
            fit.max_nodes = m;
        }
        if let Some(f) = self.raw.network.coupling_floor {
            if !(0.0..0.1).contains(&f) {
                return Err(err(
                    "network.coupling_floor",
                    format!("must be in [0, 0.1), got {f}"),
                ));
            }
            fit.coupling_floor = f;
        }
        if let Some(t) = self.raw.network.target_error {
            if !(t > 0.0 && t < 1.0) {
                return Err(err("network.target_error", format!("must be in (0, 1), got {t}")));
            }
            fit.target_error = t;
        }
        // Operating states.
        let mut states = Vec::new();
        for (k, s) in self.raw.operating_states.iter().enumerate() {
            let field = format!("operating_states[{k}] ({})", s.name);
            let mut flowing = Vec::new();
            for name in &s.flowing {
                let idx = terminals.iter().position(|t| &t.name == name).ok_or_else(|| {
                    err(
                        &format!("{field}.flowing"),
                        format!(
                            "'{name}' is not a terminal (terminals: {})",
                            terminals
                                .iter()
                                .map(|t| t.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    )
                })?;
                flowing.push(idx);
            }
            if flowing.is_empty() {
                return Err(err(&format!("{field}.flowing"), "lists no terminal".into()));
            }
            let hold_others = match s.others.as_deref() {
                None | Some("adiabatic") => false,
                Some("held") => true,
                Some(o) => {
                    return Err(err(
                        &format!("{field}.others"),
                        format!("'{o}' is not \"adiabatic\" or \"held\""),
                    ))
                }
            };
            let stagnant = s.stagnant_h_w_per_m2_k.unwrap_or(0.0);
            if !(stagnant >= 0.0) {
                return Err(err(
                    &format!("{field}.stagnant_h_w_per_m2_k"),
                    format!("must be >= 0, got {stagnant}"),
                ));
            }
            let from = self.q(
                &s.ramp_from_k,
                Dimension::TEMPERATURE,
                &format!("{field}.ramp_from_k"),
            )?;
            let to = self.q(
                &s.ramp_to_k,
                Dimension::TEMPERATURE,
                &format!("{field}.ramp_to_k"),
            )?;
            if from == to {
                return Err(err(
                    &format!("{field}.ramp_to_k"),
                    "equals ramp_from_k: a ramp needs a rise".into(),
                ));
            }
            if !(s.ramp_duration_s > 0.0) {
                return Err(err(
                    &format!("{field}.ramp_duration_s"),
                    format!("must be > 0, got {}", s.ramp_duration_s),
                ));
            }
            let window = s.window_s.unwrap_or(s.ramp_duration_s);
            if !(window > 0.0) {
                return Err(err(
                    &format!("{field}.window_s"),
                    format!("must be > 0, got {window}"),
                ));
            }
            states.push(BoundState {
                name: s.name.clone(),
                flowing,
                stagnant_h_w_per_m2_k: stagnant,
                hold_others,
                ramp_from_k: from,
                ramp_to_k: to,
                ramp_duration_s: s.ramp_duration_s,
                window_s: window,
            });
        }
        Ok(BoundReduce {
            terminals,
            materials,
            source_materials: source,
            reference_temperature_k: t_ref,
            duration_s: self.raw.step.duration_s,
            steps_per_stretch: steps,
            transient_method,
            step_amplitude_k: amp,
            fit,
            states,
        })
    }
}
