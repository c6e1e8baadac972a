//! Set-flow devices (FLUINT MFRSET / VFRSET): the flow from `a` to `b` is imposed, as a mass
//! flow (kg/s) or a volume flow (m³/s, times the upstream density), constant or scheduled. The
//! flow carries the upstream enthalpy; the device adds no energy (a real pump that sets a flow
//! is [`super::pump`]).

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};

/// What the device sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetFlow {
    /// Mass flow (kg/s).
    Mass(Source),
    /// Volume flow (m³/s).
    Volume(Source),
}

/// A set-flow device.
#[derive(Debug, Clone)]
pub struct FlowSource {
    /// Name.
    pub name: String,
    /// Upstream port.
    pub a: usize,
    /// Downstream port.
    pub b: usize,
    /// The imposed flow.
    pub flow: SetFlow,
}

impl Component for FlowSource {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.a), Port::Fluid(self.b)]
    }
    fn signals(&self) -> Vec<usize> {
        match self.flow {
            SetFlow::Mass(s) | SetFlow::Volume(s) => super::signal_list(&[s]),
        }
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let mdot = match self.flow {
            SetFlow::Mass(s) => super::value(s, ctx.signals),
            SetFlow::Volume(s) => {
                let q = super::value(s, ctx.signals);
                q * if q >= 0.0 {
                    ctx.fluid[self.a].rho
                } else {
                    ctx.fluid[self.b].rho
                }
            }
        };
        ctx.flow(self.a, self.b, mdot);
        ctx.output(&[mdot]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["mass_flow_kg_per_s".into()]
    }
}
