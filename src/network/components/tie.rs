//! Tie between a fluid lump and a thermal node (FLUINT tie, PHYSICS.md 6.3):
//! `Q = UA (T_node − T_lump)` into the lump (W). UA is fixed (or scheduled), or comes from the
//! internal forced-convection correlation of PHYSICS.md 2.3 at the lump's current through-flow:
//!
//! ```text
//! Re = ṁ D_h/(A_flow μ),  Pr = μ c_p/k,  Nu = duct_nusselt(Re, Pr, D_h/L)  (Hausen | blend | Gnielinski)
//! UA = Nu k / D_h · A_wetted
//! ```
//!
//! with the bulk properties of the lump (ṁ is half the sum of |ṁ| of the lump's paths). A film
//! is counted once: a tie either uses a lump file's film or this correlation, never both.

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};

/// How UA is found.
#[derive(Debug, Clone, PartialEq)]
pub enum TieLaw {
    /// Fixed or scheduled UA (W/K).
    Fixed(Source),
    /// PHYSICS.md 2.3 duct correlation.
    Duct {
        /// Hydraulic diameter (m).
        diameter_m: f64,
        /// Passage length (m).
        length_m: f64,
        /// Flow area (m²).
        flow_area_m2: f64,
        /// Wetted area (m²).
        wetted_area_m2: f64,
    },
}

/// A tie.
#[derive(Debug, Clone)]
pub struct Tie {
    /// Name.
    pub name: String,
    /// Fluid lump.
    pub lump: usize,
    /// Thermal node.
    pub node: usize,
    /// UA law.
    pub law: TieLaw,
}

impl Tie {
    /// UA (W/K) at the current state.
    pub fn ua(&self, ctx: &Ctx) -> Result<f64, EvalError> {
        match &self.law {
            TieLaw::Fixed(s) => Ok(super::value(*s, ctx.signals)),
            TieLaw::Duct {
                diameter_m,
                length_m,
                flow_area_m2,
                wetted_area_m2,
            } => {
                let st = ctx.fluid[self.lump];
                let mu = ctx.props.viscosity(st.p, st.t);
                let k = ctx.props.conductivity(st.t);
                let (Some(mu), Some(k)) = (mu, k) else {
                    return Err(EvalError {
                        message: format!(
                            "fluid '{}' lacks viscosity or conductivity for the duct correlation",
                            ctx.props.name()
                        ),
                    });
                };
                let re = ctx.throughflow(self.lump) * diameter_m / (flow_area_m2 * mu);
                let pr = mu * st.cp / k;
                let (nu, _) = crate::correlations::duct_nusselt(re, pr, diameter_m / length_m);
                Ok(nu * k / diameter_m * wetted_area_m2)
            }
        }
    }
}

impl Component for Tie {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.lump), Port::Thermal(self.node)]
    }
    fn signals(&self) -> Vec<usize> {
        match &self.law {
            TieLaw::Fixed(s) => super::signal_list(&[*s]),
            TieLaw::Duct { .. } => Vec::new(),
        }
    }
    fn phase(&self) -> u8 {
        match self.law {
            TieLaw::Fixed(_) => 1,
            TieLaw::Duct { .. } => 2,
        }
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let ua = self.ua(ctx)?;
        let q = ua * (ctx.thermal[self.node] - ctx.fluid[self.lump].t);
        ctx.heat(Port::Thermal(self.node), Port::Fluid(self.lump), q);
        ctx.output(&[q, ua]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["heat_to_fluid_w".into(), "ua_w_per_k".into()]
    }
}
