//! Set-flow devices (FLUINT MFRSET / VFRSET): the flow from `a` to `b` is imposed, as a mass
//! flow (kg/s) or a volume flow (m³/s, times the upstream density), constant or scheduled. The
//! flow carries the upstream enthalpy; the device adds no energy (a real pump that sets a flow
//! is [`super::pump`]), unless `ideal_pump = true`: then it does the reversible work
//! `Q (p_b − p_a)` on the flow (shaft work into `b`), like an electric circulation pump whose
//! losses are booked separately (a heater).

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
    /// Do the work `Q Δp` on the flow.
    pub ideal_pump: bool,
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
    fn external_work(&self) -> bool {
        self.ideal_pump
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
        if self.ideal_pump {
            let (a, b) = (ctx.fluid[self.a], ctx.fluid[self.b]);
            let rho = if mdot >= 0.0 { a.rho } else { b.rho };
            ctx.shaft_work(self.b, mdot / rho * (b.p - a.p));
        }
        ctx.output(&[mdot]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["mass_flow_kg_per_s".into()]
    }
}
