//! Heater: power `P` (W) from outside the system into a port (scheduled or controlled:
//! `power_w` may be a signal, e.g. a PID output times a rating). Booked as external heat.

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};

/// A heater.
#[derive(Debug, Clone)]
pub struct Heater {
    /// Name.
    pub name: String,
    /// Where the heat goes.
    pub port: Port,
    /// Power (W).
    pub power_w: Source,
}

impl Component for Heater {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![self.port]
    }
    fn signals(&self) -> Vec<usize> {
        super::signal_list(&[self.power_w])
    }
    fn external_work(&self) -> bool {
        true
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let p = super::value(self.power_w, ctx.signals);
        ctx.external_heat(self.port, p);
        ctx.output(&[p]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["power_w".into()]
    }
}
