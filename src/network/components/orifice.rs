//! Orifice (FLUINT ORIFICE, PHYSICS.md 6.3): `ṁ = C_d A sqrt(2 ρ_up |Δp|) sign(Δp)`, Δp =
//! p_a − p_b, regularised below the transition pressure Δp_t as
//! `ṁ = C_d A sqrt(2ρ) Δp / (Δp² + Δp_t²)^(1/4)` (laminar-like near zero, so Newton has a
//! finite slope; Δp_t is a numerical setting, default 100 Pa). The flow is isenthalpic: the
//! throttling heats the fluid through `h_in − h` (PHYSICS.md V5.3).

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};

/// Regularised orifice law: mass flow (kg/s) for `cda` (m²), density, Δp (Pa), Δp_t (Pa).
pub fn orifice_flow(cda: f64, rho: f64, dp: f64, dp_t: f64) -> f64 {
    cda * (2.0 * rho).sqrt() * dp / (dp * dp + dp_t * dp_t).sqrt().sqrt()
}

/// An orifice.
#[derive(Debug, Clone)]
pub struct Orifice {
    /// Name.
    pub name: String,
    /// Upstream port.
    pub a: usize,
    /// Downstream port.
    pub b: usize,
    /// C_d A (m²), constant or scheduled (a valve opening).
    pub cda_m2: Source,
    /// Transition pressure Δp_t (Pa).
    pub transition_pa: f64,
}

impl Component for Orifice {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.a), Port::Fluid(self.b)]
    }
    fn signals(&self) -> Vec<usize> {
        super::signal_list(&[self.cda_m2])
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let (dp, rho) = ctx.path_state(self.a, self.b);
        let cda = super::value(self.cda_m2, ctx.signals).max(0.0);
        let mdot = orifice_flow(cda, rho, dp, self.transition_pa);
        ctx.pressure_driven_flow(self.a, self.b, mdot, dp);
        ctx.output(&[mdot, dp]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["mass_flow_kg_per_s".into(), "pressure_drop_pa".into()]
    }
}
