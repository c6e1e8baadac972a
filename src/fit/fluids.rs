//! Fluid properties for the heat balances of the fits (`ρ c_p Q ΔT`): a small table of named
//! hydraulic fluids in `src/fit/fluids.toml` (HLP32, MIL-PRF-83282, MIL-PRF-5606), or constants
//! given on the command line.
//!
//! `ρ(T) = ρ_ref / (1 + β (T − T_ρ))`, `c_p(T) = c_0 + α (T − T_c)` (PHYSICS.md 3, 6.2).
//!
//! ```
//! let f = lumpkit::fit::fluids::Fluid::builtin("hlp32").unwrap();
//! assert!((f.density(313.15) - 858.06).abs() < 0.01);          // PHYSICS.md 3: 858 at 40 °C
//! assert!((f.specific_heat(313.15) - 1975.4).abs() < 0.01);    // 1975 at 40 °C
//! ```

use crate::io::FileError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

static TABLE: &str = include_str!("fluids.toml");

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFluid {
    description: String,
    density_kg_per_m3: f64,
    density_reference_k: f64,
    expansion_per_k: f64,
    specific_heat_j_per_kg_k: f64,
    specific_heat_reference_k: f64,
    specific_heat_slope_j_per_kg_k2: f64,
}

/// A fluid's density and specific heat.
#[derive(Debug, Clone, PartialEq)]
pub struct Fluid {
    /// Name ("hlp32", or "constant").
    pub name: String,
    /// Where the numbers come from.
    pub description: String,
    rho_ref: f64,
    t_rho: f64,
    beta: f64,
    c0: f64,
    t_c: f64,
    alpha: f64,
}

impl Fluid {
    /// The names in the built-in table.
    pub fn names() -> Vec<String> {
        toml::from_str::<BTreeMap<String, RawFluid>>(TABLE)
            .map(|m| m.keys().cloned().collect())
            .unwrap_or_default()
    }

    /// A built-in fluid by name.
    pub fn builtin(name: &str) -> Result<Self, FileError> {
        let file = Path::new("src/fit/fluids.toml");
        let map: BTreeMap<String, RawFluid> = crate::io::parse_toml(TABLE, file)?;
        let Some(r) = map.get(name) else {
            return Err(FileError::field(
                file,
                name,
                format!(
                    "no fluid '{name}'; known: {}",
                    map.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            ));
        };
        Ok(Self {
            name: name.to_string(),
            description: r.description.clone(),
            rho_ref: r.density_kg_per_m3,
            t_rho: r.density_reference_k,
            beta: r.expansion_per_k,
            c0: r.specific_heat_j_per_kg_k,
            t_c: r.specific_heat_reference_k,
            alpha: r.specific_heat_slope_j_per_kg_k2,
        })
    }

    /// Constant properties (from `--density` and `--cp`).
    pub fn constant(density_kg_per_m3: f64, specific_heat_j_per_kg_k: f64) -> Self {
        Self {
            name: "constant".into(),
            description: format!(
                "constant rho = {density_kg_per_m3} kg/m3, c_p = {specific_heat_j_per_kg_k} J/(kg K)"
            ),
            rho_ref: density_kg_per_m3,
            t_rho: 0.0,
            beta: 0.0,
            c0: specific_heat_j_per_kg_k,
            t_c: 0.0,
            alpha: 0.0,
        }
    }

    /// A built-in fluid with either property replaced by a constant.
    pub fn with_overrides(mut self, density: Option<f64>, specific_heat: Option<f64>) -> Self {
        if let Some(r) = density {
            self.rho_ref = r;
            self.beta = 0.0;
            self.description += &format!("; density fixed at {r} kg/m3");
        }
        if let Some(c) = specific_heat {
            self.c0 = c;
            self.alpha = 0.0;
            self.description += &format!("; c_p fixed at {c} J/(kg K)");
        }
        self
    }

    /// Density (kg/m³) at `t_k`.
    pub fn density(&self, t_k: f64) -> f64 {
        self.rho_ref / (1.0 + self.beta * (t_k - self.t_rho))
    }

    /// Specific heat (J/(kg K)) at `t_k`.
    pub fn specific_heat(&self, t_k: f64) -> f64 {
        self.c0 + self.alpha * (t_k - self.t_c)
    }
}
