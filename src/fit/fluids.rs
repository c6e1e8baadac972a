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
//! // PHYSICS.md V11: the Roelands fit points, 32.0 cSt at 40 °C and 5.40 cSt at 100 °C (1e-4)
//! let nu = |t: f64| f.viscosity(t).unwrap() / f.density(t) * 1e6;
//! assert!((nu(313.15) / 32.0 - 1.0).abs() < 1e-4 && (nu(373.15) / 5.40 - 1.0).abs() < 1e-4);
//! // PHYSICS.md 6.2: MIL-PRF-83282 Walther fit, 14.0 cSt at 40 °C and 3.5 cSt at 100 °C
//! let g = lumpkit::fit::fluids::Fluid::builtin("mil-prf-83282").unwrap();
//! let nu = |t: f64| g.viscosity(t).unwrap() / g.density(t) * 1e6;
//! assert!((nu(313.15) / 14.0 - 1.0).abs() < 1e-4 && (nu(373.15) / 3.5 - 1.0).abs() < 1e-4);
//! assert!((g.conductivity(311.15).unwrap() - 0.146).abs() < 1e-12);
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
    #[serde(default)]
    conductivity_w_per_m_k: Option<f64>,
    #[serde(default)]
    conductivity_reference_k: Option<f64>,
    #[serde(default)]
    conductivity_slope_w_per_m_k2: Option<f64>,
    #[serde(default)]
    viscosity: Option<Viscosity>,
    /// Isothermal secant bulk modulus K0 at the density reference (Pa), for the simulator's
    /// linear equation of state (PHYSICS.md 1.5).
    #[serde(default)]
    bulk_modulus_pa: Option<f64>,
    /// Vapour (or air-release) pressure (Pa): the simulator stops below it.
    #[serde(default)]
    vapour_pressure_pa: Option<f64>,
    /// Service temperature range [min, max] (K) a report checks every lump against.
    #[serde(default)]
    allowed_temperature_k: Option<[f64; 2]>,
}

/// Dynamic viscosity model at atmospheric pressure (PHYSICS.md 3 and 6.2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Viscosity {
    /// Roelands at p = 0: `μ = μ0 exp{ln(μ0/μ_r) [((T0 + 135)/(T + 135))^s − 1]}`, T in °C.
    Roelands {
        /// μ0 at T0 (Pa s).
        mu0_pa_s: f64,
        /// T0 (°C).
        t0_c: f64,
        /// μ_r (Pa s).
        mu_r_pa_s: f64,
        /// Temperature exponent s.
        s: f64,
    },
    /// Walther (ASTM D341): `log10 log10(ν_cSt + 0.7) = a − b log10 T[K]`; μ = ν ρ.
    Walther {
        /// a.
        a: f64,
        /// b.
        b: f64,
    },
    /// Kinematic viscosity table (cSt at K), interpolated on the Walther scales.
    Table {
        /// Temperatures (K), increasing.
        temperature_k: Vec<f64>,
        /// ν (cSt).
        cst: Vec<f64>,
    },
}

/// A fluid's density and specific heat (and, where the table has them, conductivity and
/// viscosity for film correlations).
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
    conductivity: Option<(f64, f64, f64)>,
    viscosity: Option<Viscosity>,
    /// A viscosity table on the Walther scales, `(log10 T, log10 log10(ν + 0.7))` per point,
    /// computed once (the simulator asks for viscosities millions of times).
    walther_table: Option<(Vec<f64>, Vec<f64>)>,
    bulk_modulus: Option<f64>,
    vapour_pressure: Option<f64>,
    allowed_temperature: Option<[f64; 2]>,
}

/// The Walther scales of a viscosity table (see [`Fluid::viscosity`]).
fn walther_table(v: Option<&Viscosity>) -> Option<(Vec<f64>, Vec<f64>)> {
    match v? {
        Viscosity::Table { temperature_k, cst } => Some((
            temperature_k.iter().map(|t| t.log10()).collect(),
            cst.iter().map(|v| (v + 0.7).log10().log10()).collect(),
        )),
        _ => None,
    }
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
            conductivity: r.conductivity_w_per_m_k.map(|k| {
                (
                    k,
                    r.conductivity_reference_k.unwrap_or(273.15),
                    r.conductivity_slope_w_per_m_k2.unwrap_or(0.0),
                )
            }),
            viscosity: r.viscosity.clone(),
            walther_table: walther_table(r.viscosity.as_ref()),
            bulk_modulus: r.bulk_modulus_pa,
            vapour_pressure: r.vapour_pressure_pa,
            allowed_temperature: r.allowed_temperature_k,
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
            conductivity: None,
            viscosity: None,
            walther_table: None,
            bulk_modulus: None,
            vapour_pressure: None,
            allowed_temperature: None,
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

    /// The linear-EOS parameters at atmospheric pressure: `(ρ0, T0, β0, K0)` (K0 if the table
    /// has it).
    pub fn eos_parameters(&self) -> (f64, f64, f64, Option<f64>) {
        (self.rho_ref, self.t_rho, self.beta, self.bulk_modulus)
    }

    /// `c_p(T) = c0 + α (T − T_c)`: `(c0, T_c, α)`.
    pub fn specific_heat_parameters(&self) -> (f64, f64, f64) {
        (self.c0, self.t_c, self.alpha)
    }

    /// Vapour (air-release) pressure (Pa), if the table has it.
    pub fn vapour_pressure(&self) -> Option<f64> {
        self.vapour_pressure
    }

    /// Service temperature range [min, max] (K), when the table gives one.
    pub fn allowed_temperature_k(&self) -> Option<[f64; 2]> {
        self.allowed_temperature
    }

    /// Density (kg/m³) at `t_k`.
    pub fn density(&self, t_k: f64) -> f64 {
        self.rho_ref / (1.0 + self.beta * (t_k - self.t_rho))
    }

    /// Specific heat (J/(kg K)) at `t_k`.
    pub fn specific_heat(&self, t_k: f64) -> f64 {
        self.c0 + self.alpha * (t_k - self.t_c)
    }

    /// Thermal conductivity (W/(m K)) at `t_k`, if the table has it.
    pub fn conductivity(&self, t_k: f64) -> Option<f64> {
        self.conductivity.map(|(k, t0, a)| k + a * (t_k - t0))
    }

    /// Dynamic viscosity (Pa s) at `t_k` and atmospheric pressure, if the table has it.
    pub fn viscosity(&self, t_k: f64) -> Option<f64> {
        // 10^(10^x) as exp(ln 10 · exp(ln 10 · x)): two exponentials instead of two powers
        let ten_ten = |x: f64| (std::f64::consts::LN_10 * (std::f64::consts::LN_10 * x).exp()).exp();
        let walther = |a: f64, b: f64| ten_ten(a - b * t_k.log10()) - 0.7;
        let nu_cst = match self.viscosity.as_ref()? {
            Viscosity::Roelands {
                mu0_pa_s,
                t0_c,
                mu_r_pa_s,
                s,
            } => {
                let t_c = t_k - 273.15;
                return Some(
                    mu0_pa_s
                        * ((mu0_pa_s / mu_r_pa_s).ln() * (((t0_c + 135.0) / (t_c + 135.0)).powf(*s) - 1.0))
                            .exp(),
                );
            }
            Viscosity::Walther { a, b } => walther(*a, *b),
            Viscosity::Table { .. } => {
                // Piecewise Walther: log10 log10(ν + 0.7) linear in log10 T between points.
                let (x, w) = self.walther_table.as_ref()?;
                let n = x.len();
                if n < 2 {
                    return None;
                }
                let xt = t_k.log10();
                let k = (0..n - 1).find(|&k| xt <= x[k + 1]).unwrap_or(n - 2);
                let f = (xt - x[k]) / (x[k + 1] - x[k]);
                ten_ten(w[k] + f * (w[k + 1] - w[k])) - 0.7
            }
        };
        Some(nu_cst * 1e-6 * self.density(t_k))
    }
}
