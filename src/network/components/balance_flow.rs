//! Balance flow: the path that closes the mass balance of an imposed-pressure lump, the
//! measured-pressure form of [E Eq 24] (PHYSICS.md 4.4, 5.1):
//!
//! ```text
//! ṁ_ab = Σṁ_in,a − dm_a/dt,      m_a = ρ(p_a(t), T_a) V_a
//! ```
//!
//! With p_a imposed (a measured trace), the lump's stored mass follows the trace and its
//! temperature; whatever the other paths bring in and the lump does not store leaves through
//! this path to `b` (the LP relief to the cooler when the LP pressure is measured: Q_cooler =
//! Q_cp − Q_lp − dV_acc/dt − the LP line's compliance term). The imposed lump then exchanges no
//! mass with its pressure source, and therefore no energy (its (T1) equation is exact).
//!
//! Outflow (ṁ ≥ 0) carries the lump's own enthalpy, so it does not enter (T1) and the balance is
//! ṁ = −(source mass at ṁ = 0). Backflow (ṁ < 0: the trace asks for more mass than the paths
//! bring) carries `b`'s enthalpy; the source mass is affine in ṁ at a given state
//! ([`imposed_rates`]), so ṁ is its root, computed from two evaluations. The flow is
//! continuous at zero (both branches give 0 there).
//!
//! It is evaluated in phase 2, after every phase-1 flow: the circuit refuses a later component
//! (a correlation tie, another balance) that writes into the source lump.

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::system::{imposed_rates, Component, Ctx};

/// A balance flow.
#[derive(Debug, Clone)]
pub struct BalanceFlow {
    /// Name.
    pub name: String,
    /// The imposed-pressure lump whose mass balance it closes.
    pub a: usize,
    /// Where the balance goes.
    pub b: usize,
    /// The source lump's (T1) form: c_v of [E] (`paper_compat`) or c_p with βTV dp/dt.
    pub paper_compat: bool,
}

impl BalanceFlow {
    /// The balance mass flow (kg/s) from `a` to `b` and the enthalpy it carries (J/kg), given
    /// the net inflow `(dm, de)` of `a` from the other components.
    pub fn flow(&self, ctx: &Ctx, dm: f64, de: f64) -> (f64, f64) {
        let st = ctx.fluid[self.a];
        let source = |mdot: f64, h: f64| {
            imposed_rates(ctx.props, &st, self.paper_compat, dm - mdot, de - h * mdot).source_mass_kg_per_s
        };
        let s0 = source(0.0, st.h);
        // outflow: the lump's enthalpy leaves with it, the balance is −s0 exactly
        if -s0 >= 0.0 {
            return (-s0, st.h);
        }
        let hb = ctx.fluid[self.b].h;
        let slope = source(1.0, hb) - s0;
        (-s0 / slope, hb)
    }
}

impl Component for BalanceFlow {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.a), Port::Fluid(self.b)]
    }
    fn phase(&self) -> u8 {
        2
    }
    fn net_inflow_reads(&self) -> Vec<usize> {
        vec![self.a]
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let (dm, de) = ctx.net_inflow(self.a);
        let (mdot, h) = self.flow(ctx, dm, de);
        if !mdot.is_finite() {
            return Err(EvalError {
                message: format!("no balance flow at the state of its source (net inflow {dm} kg/s, {de} W)"),
            });
        }
        ctx.flow_with_enthalpy(self.a, self.b, mdot, h);
        let rho = if mdot >= 0.0 {
            ctx.fluid[self.a].rho
        } else {
            ctx.fluid[self.b].rho
        };
        ctx.output(&[mdot, mdot / rho]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["mass_flow_kg_per_s".into(), "volume_flow_m3_per_s".into()]
    }
}
