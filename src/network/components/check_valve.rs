//! Check valve: closed below the cracking pressure, an orifice above it. The opening ramps
//! smoothly (cubic smoothstep) from cracking to fully open over the override band, so the flow
//! is a continuous, monotone function of Δp = p_a − p_b and no event is needed:
//!
//! ```text
//! ṁ = [α(Δp) C_d A sqrt(2ρ) / (Δp² + Δp_t²)^(1/4) + G_leak ρ] Δp
//! α = smoothstep((Δp − p_crack) / (p_full − p_crack))
//! ```
//!
//! G_leak (m³/(s Pa)) is the closed-seat leakage (a small default keeps a lump behind a closed
//! valve connected). Only flow a → b opens the valve.

use super::orifice::orifice_flow;
use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::system::{Component, Ctx};

/// Cubic smoothstep on [0, 1].
pub fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A check valve.
#[derive(Debug, Clone)]
pub struct CheckValve {
    /// Name.
    pub name: String,
    /// Inlet.
    pub a: usize,
    /// Outlet.
    pub b: usize,
    /// Cracking pressure (Pa).
    pub crack_pa: f64,
    /// Fully open at (Pa) (> crack).
    pub full_open_pa: f64,
    /// C_d A fully open (m²).
    pub cda_m2: f64,
    /// Closed leakage (m³/(s Pa)).
    pub leakage_m3_per_s_pa: f64,
    /// Orifice transition pressure (Pa).
    pub transition_pa: f64,
}

impl Component for CheckValve {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.a), Port::Fluid(self.b)]
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let (dp, rho) = ctx.path_state(self.a, self.b);
        let opening = smoothstep((dp - self.crack_pa) / (self.full_open_pa - self.crack_pa));
        let mdot = orifice_flow(opening * self.cda_m2, rho, dp, self.transition_pa)
            + self.leakage_m3_per_s_pa * rho * dp;
        ctx.pressure_driven_flow(self.a, self.b, mdot, dp);
        ctx.output(&[mdot, opening]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["mass_flow_kg_per_s".into(), "opening".into()]
    }
}
