//! Tube with inertia (FLUINT TUBE, PHYSICS.md 6.3): the mass flow is a state,
//!
//! ```text
//! dṁ/dt = (A/L) [p_a − p_b + HC − (f_D L/D_h + K) ṁ|ṁ| / (2 ρ A²)]
//! ```
//!
//! with the friction of [`super::stube`] (Churchill) at the upstream properties. The
//! area-change term AC is zero for a uniform tube. ṁ > 0 flows from `a` to `b`.

use super::stube::{blended_properties, TubeGeometry};
use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx, OwnState};

/// A tube with inertia.
#[derive(Debug, Clone)]
pub struct Tube {
    /// Name.
    pub name: String,
    /// Upstream port.
    pub a: usize,
    /// Downstream port.
    pub b: usize,
    /// Geometry.
    pub geometry: TubeGeometry,
    /// Head (Pa).
    pub head_pa: Source,
    /// Initial mass flow (kg/s).
    pub initial_mass_flow_kg_per_s: f64,
}

impl Component for Tube {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.a), Port::Fluid(self.b)]
    }
    fn signals(&self) -> Vec<usize> {
        super::signal_list(&[self.head_pa])
    }
    fn own_states(&self) -> Vec<OwnState> {
        vec![OwnState {
            name: "mass_flow_kg_per_s".into(),
            initial: self.initial_mass_flow_kg_per_s,
            atol: 1e-7,
            algebraic: false,
            error_test: true,
            self_correcting: false,
        }]
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let mdot = ctx.own[0];
        let dp = ctx.fluid[self.a].p - ctx.fluid[self.b].p + super::value(self.head_pa, ctx.signals);
        // upstream by the flow's own direction (its state), smoothed like the enthalpy it carries
        let w = crate::network::system::upwind_weight(mdot, crate::network::system::UPWIND_BAND_KG_PER_S);
        let (up, mu) = blended_properties(ctx, self.a, self.b, w)?;
        let g = &self.geometry;
        ctx.own_rate[0] = g.area_m2 / g.length_m * (dp - g.loss(mdot, up.rho, mu));
        ctx.flow(self.a, self.b, mdot);
        ctx.output(&[mdot, dp]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["mass_flow_kg_per_s".into(), "pressure_drop_pa".into()]
    }
}
