//! The lump file (TOML): a component's lumped network as the system simulator reads it.
//! `lumpkit reduce --out` writes it (and later `lumpkit fit`); the simulator enters a component
//! into a circuit by reference to its file.
//!
//! ```toml
//! schema = "lumpkit-lump-1"
//! [component]
//! name = "manifold"
//! material = "aluminium-6061"
//! reference_temperature_k = 288.706
//! body_capacitance_j_per_k = 7034.0          # ρ c V at the reference temperature
//! capacitance_scaling = "specific-heat"      # C(T) = C_ref · c(T)/c(T_ref); table below
//! specific_heat_j_per_kg_k = { temperature_k = [...], value = [...] }
//!
//! [[nodes]]                                  # contact nodes (tied to a fluid) and internal nodes;
//! name = "passages_1_3.1"                    # a terminal's wall may be split over several
//! kind = "contact"                           # contact nodes ("<terminal>.<k>"), "internal_<k>"
//! terminal = "passages_1_3"                  # nodes touch no fluid; capacitance 0 = an
//! capacitance_j_per_k = 812.0                # arithmetic node
//!
//! [[links]]                                  # direct conductances between nodes
//! a = "passages_1_3"
//! b = "internal_1"
//! conductance_w_per_k = 3.1
//!
//! [[ties]]                                   # fluid-to-wall film per (node, terminal): the
//! terminal = "passages_1_3"                  # terminal's h on the node's share of its wall
//! node = "passages_1_3.1"                    # (areas of a terminal's ties sum to the wall's);
//! role = "passage"                           # the simulator takes h as is OR replaces it by its
//!                                            # own correlation at the current flow, never both
//! h_w_per_m2_k = 2000.0
//! area_m2 = 0.00711
//! conductance_w_per_k = 14.2
//!
//! [[effective_mass]]                         # single-lump masses per operating state
//! state = "static"
//! flowing = ["servo_valve"]
//! fraction = 0.10
//! capacitance_j_per_k = 1970.0
//! conductance_w_per_k = 20.0
//! window_s = 480.0
//!
//! [provenance]                               # mesh hash, spec, lumpkit version, fit errors
//! ```

use crate::materials::Property;
pub use crate::reduce::conductance::Link;
use crate::reduce::spec::{BoundReduce, ReduceSpec};
use crate::reduce::ReduceResult;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Schema identifier written in every lump file.
pub const SCHEMA: &str = "lumpkit-lump-1";

/// A table in temperature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Temperatures (K).
    pub temperature_k: Vec<f64>,
    /// Values (SI).
    pub value: Vec<f64>,
}

/// The component block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Component {
    /// Name.
    pub name: String,
    /// Material name.
    pub material: String,
    /// Reference temperature of the capacitances (K).
    pub reference_temperature_k: f64,
    /// ρ c V (J/K) at the reference temperature.
    pub body_capacitance_j_per_k: f64,
    /// Mass (kg).
    pub mass_kg: f64,
    /// "specific-heat" (scale C by c(T)/c(T_ref)) or "none".
    pub capacitance_scaling: String,
    /// c(T) for the scaling.
    pub specific_heat_j_per_kg_k: Option<Table>,
}

/// A node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Node {
    /// Name (unique in the file).
    pub name: String,
    /// "contact" or "internal".
    pub kind: String,
    /// Terminal of a contact node.
    pub terminal: Option<String>,
    /// Capacitance at the reference temperature (J/K).
    pub capacitance_j_per_k: f64,
}

/// A fluid-to-wall tie.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tie {
    /// Terminal.
    pub terminal: String,
    /// Node it ties to.
    pub node: String,
    /// passage | post | exterior.
    pub role: String,
    /// Film used by the reduction (W/(m2 K)).
    pub h_w_per_m2_k: f64,
    /// Wetted area (m2).
    pub area_m2: f64,
    /// h A (W/K).
    pub conductance_w_per_k: f64,
}

/// Effective mass of an operating state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffectiveMass {
    /// State.
    pub state: String,
    /// Flowing terminals.
    pub flowing: Vec<String>,
    /// C / (ρ c V).
    pub fraction: f64,
    /// J/K.
    pub capacitance_j_per_k: f64,
    /// W/K.
    pub conductance_w_per_k: f64,
    /// s.
    pub window_s: f64,
    /// Fit error over the window: max |E_lump − E_FEM| / max |E_FEM|.
    pub lag_error_relative: f64,
    /// Asymptotic ramp lag r C / UA (K).
    pub asymptotic_lag_k: f64,
}

/// Where the file came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// lumpkit version.
    pub lumpkit_version: String,
    /// Mesh file.
    pub mesh: String,
    /// Mesh content hash.
    pub mesh_hash: String,
    /// Spec file.
    pub spec: String,
    /// Worst fitted error (7.2 metric).
    pub max_error_fitted: f64,
    /// Worst held-out error.
    pub max_error_held_out: f64,
    /// Energy residual of the FEM runs.
    pub energy_residual_relative: f64,
}

/// A lump file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LumpFile {
    /// Schema id.
    pub schema: String,
    /// Component data.
    pub component: Component,
    /// Nodes.
    pub nodes: Vec<Node>,
    /// Links.
    pub links: Vec<Link>,
    /// Ties.
    pub ties: Vec<Tie>,
    /// Effective masses.
    #[serde(default)]
    pub effective_mass: Vec<EffectiveMass>,
    /// Provenance.
    pub provenance: Provenance,
}

/// Errors reading a lump file.
pub type LumpFileError = crate::io::FileError;

impl LumpFile {
    /// Read and validate.
    pub fn read(path: &Path) -> Result<Self, LumpFileError> {
        let f: LumpFile = crate::io::read_toml(path)?;
        f.validate(path)?;
        Ok(f)
    }

    /// Check names, references and signs.
    pub fn validate(&self, path: &Path) -> Result<(), LumpFileError> {
        let bad = |field: String, why: String| LumpFileError::Field {
            file: path.into(),
            field,
            why,
        };
        if self.schema != SCHEMA {
            return Err(bad("schema".into(), format!("'{}' is not {SCHEMA}", self.schema)));
        }
        let names: Vec<&str> = self.nodes.iter().map(|n| n.name.as_str()).collect();
        for (i, n) in self.nodes.iter().enumerate() {
            if names[..i].contains(&n.name.as_str()) {
                return Err(bad(
                    format!("nodes[{i}].name"),
                    format!("'{}' appears twice", n.name),
                ));
            }
            if !(n.capacitance_j_per_k >= 0.0) {
                return Err(bad(
                    format!("nodes[{i}].capacitance_j_per_k"),
                    format!("must be >= 0, got {}", n.capacitance_j_per_k),
                ));
            }
            if n.kind != "contact" && n.kind != "internal" {
                return Err(bad(
                    format!("nodes[{i}].kind"),
                    format!("'{}' is not contact or internal", n.kind),
                ));
            }
        }
        for (i, l) in self.links.iter().enumerate() {
            for end in [&l.a, &l.b] {
                if !names.contains(&end.as_str()) {
                    return Err(bad(
                        format!("links[{i}]"),
                        format!("node '{end}' is not in [[nodes]]"),
                    ));
                }
            }
            if !(l.conductance_w_per_k >= 0.0) {
                return Err(bad(
                    format!("links[{i}].conductance_w_per_k"),
                    format!("must be >= 0, got {}", l.conductance_w_per_k),
                ));
            }
        }
        for (i, t) in self.ties.iter().enumerate() {
            if !names.contains(&t.node.as_str()) {
                return Err(bad(
                    format!("ties[{i}].node"),
                    format!("node '{}' is not in [[nodes]]", t.node),
                ));
            }
            if !(t.h_w_per_m2_k > 0.0 && t.area_m2 > 0.0) {
                return Err(bad(
                    format!("ties[{i}]"),
                    format!(
                        "h_w_per_m2_k and area_m2 must be > 0, got {} and {}",
                        t.h_w_per_m2_k, t.area_m2
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Write atomically.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let text = toml::to_string(self).map_err(|e| std::io::Error::other(e.to_string()))?;
        let header = format!(
            "# lumpkit lump file ({SCHEMA}); generated by lumpkit {} from {}: do not edit by hand,\n# regenerate with the command in fits/README.md.\n",
            self.provenance.lumpkit_version, self.provenance.mesh
        );
        crate::io::write_string_atomic(path, &(header + &text))
    }
}

/// Build the lump file of a reduction.
pub fn from_reduction(r: &ReduceResult, bound: &BoundReduce, spec: &ReduceSpec) -> LumpFile {
    let mat = bound.source_materials.first();
    let c_table = mat.and_then(|m| match &m.specific_heat_j_per_kg_k {
        Property::Table { temperature_k, value } => Some(Table {
            temperature_k: temperature_k.clone(),
            value: value.clone(),
        }),
        Property::Constant(_) => None,
    });
    let mass_kg: f64 = r.body_capacitance_j_per_k
        / bound
            .materials
            .first()
            .map(|m| m.specific_heat_j_per_kg_k.at(bound.reference_temperature_k))
            .unwrap_or(1.0);
    let name = Path::new(&r.mesh)
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    LumpFile {
        schema: SCHEMA.into(),
        component: Component {
            name,
            material: mat.map(|m| m.name.clone()).unwrap_or_default(),
            reference_temperature_k: bound.reference_temperature_k,
            body_capacitance_j_per_k: r.body_capacitance_j_per_k,
            mass_kg,
            capacitance_scaling: if c_table.is_some() {
                "specific-heat".into()
            } else {
                "none".into()
            },
            specific_heat_j_per_kg_k: c_table,
        },
        nodes: r.nodes.clone(),
        links: r.links.clone(),
        ties: r.ties.clone(),
        effective_mass: r.effective_mass.clone(),
        provenance: Provenance {
            lumpkit_version: crate::VERSION.into(),
            mesh: r.mesh.clone(),
            mesh_hash: r.mesh_hash.clone(),
            spec: spec.file.display().to_string(),
            max_error_fitted: r.max_error_fitted,
            max_error_held_out: r.max_error_held_out,
            energy_residual_relative: r.energy_residual_relative,
        },
    }
}
