//! Relief valve with a linear override characteristic (PHYSICS.md 5.1):
//! `Q = k_rv · max(0, p_a − p_b − p_crack)` from `a` to `b`, the max smoothed over a width w
//! (`((x² + w²)^½ + x)/2`, a numerical setting, default 1e3 Pa), plus the closed-seat leakage.
//! k_rv (m³/(s Pa)) is chosen so that the valve passes the design flow at the design override.

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};

/// A relief valve.
#[derive(Debug, Clone)]
pub struct ReliefValve {
    /// Name.
    pub name: String,
    /// Inlet (the protected side).
    pub a: usize,
    /// Outlet.
    pub b: usize,
    /// Cracking pressure difference (Pa), fixed or a signal (a proportional pressure valve,
    /// e.g. the fan valve of [E §4.5] that sets Δp_fan).
    pub crack_pa: Source,
    /// Flow gain k_rv (m³/(s Pa)).
    pub gain_m3_per_s_pa: f64,
    /// Smoothing width (Pa).
    pub smoothing_pa: f64,
    /// Closed leakage (m³/(s Pa)).
    pub leakage_m3_per_s_pa: f64,
}

impl Component for ReliefValve {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.a), Port::Fluid(self.b)]
    }
    fn signals(&self) -> Vec<usize> {
        super::signal_list(&[self.crack_pa])
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let (dp, rho) = ctx.path_state(self.a, self.b);
        let x = dp - super::value(self.crack_pa, ctx.signals);
        let over = 0.5 * ((x * x + self.smoothing_pa * self.smoothing_pa).sqrt() + x);
        let q = self.gain_m3_per_s_pa * over + self.leakage_m3_per_s_pa * dp;
        let mdot = rho * q;
        ctx.flow(self.a, self.b, mdot);
        ctx.output(&[mdot, q]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["mass_flow_kg_per_s".into(), "volume_flow_m3_per_s".into()]
    }
}
