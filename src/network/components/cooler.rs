//! Hydraulic cooler regression of PHYSICS.md 4.4 ([E §4.7], Eq 23, 26, corrected):
//!
//! ```text
//! k_cool = a (Δp_fan / 15 bar) + b (Q / 5.54e-4 m³/s)      (a = 34.1, b = 96.9 W/K in [E])
//! Q_rej  = min_smooth(k_cool (T_in − T_air), ṁ c_p (T_in − T_air))   (ε-NTU cap)
//! ```
//!
//! `size_scale` multiplies k (a cooler of another area at the regressed coefficients per area).
//! The heat leaves the cooler's oil lump to the air node. T_in is the temperature of the lump
//! that feeds the cooler (`inlet`), Q and ṁ the through-flow of the cooler lump (evaluated after
//! all flows, phase 3). The normalisations are parameters (PHYSICS.md 7.5: configurable).

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};

/// A cooler.
#[derive(Debug, Clone)]
pub struct Cooler {
    /// Name.
    pub name: String,
    /// The cooler's oil lump.
    pub lump: usize,
    /// The lump feeding it (T_in).
    pub inlet: usize,
    /// Air node.
    pub air: Port,
    /// a (W/K).
    pub a_w_per_k: f64,
    /// b (W/K).
    pub b_w_per_k: f64,
    /// Fan Δp (Pa).
    pub fan_pressure_pa: Source,
    /// Δp normalisation (Pa), 15 bar in [E].
    pub reference_pressure_pa: f64,
    /// Flow normalisation (m³/s), 5.54e-4 in [E].
    pub reference_flow_m3_per_s: f64,
    /// Size relative to the regressed cooler (its area over the 3.46 m² of [E]): k scales with
    /// it at the same coefficient per area (the cooling study varies it).
    pub size_scale: f64,
}

impl Component for Cooler {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![Port::Fluid(self.lump), Port::Fluid(self.inlet), self.air]
    }
    fn signals(&self) -> Vec<usize> {
        super::signal_list(&[self.fan_pressure_pa])
    }
    fn phase(&self) -> u8 {
        3
    }
    fn writes(&self) -> Vec<Port> {
        vec![Port::Fluid(self.lump), self.air]
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let st = ctx.fluid[self.lump];
        let mdot = ctx.throughflow(self.lump);
        let q = mdot / st.rho;
        let dp_fan = super::value(self.fan_pressure_pa, ctx.signals);
        let k = self.size_scale
            * (self.a_w_per_k * dp_fan / self.reference_pressure_pa
                + self.b_w_per_k * q / self.reference_flow_m3_per_s);
        let t_air = super::conductor::port_temperature(ctx, self.air);
        let t_in = ctx.fluid[self.inlet].t;
        let cap = mdot * st.cp;
        // smooth min of the two conductances (harmonic-like blend keeps the cap exact in the limit)
        let kk = if k > 0.0 && cap > 0.0 {
            k * cap / (k.powi(4) + cap.powi(4)).sqrt().sqrt()
        } else {
            0.0
        };
        let q_rej = kk * (t_in - t_air);
        ctx.heat(Port::Fluid(self.lump), self.air, q_rej);
        // what [E §4.7] measures: the flow times the oil's temperature drop across the cooler
        // (inlet sensor, outlet = the cooler lump); it differs from q_rej by the lump's storage
        let q_measured = cap * (t_in - st.t);
        ctx.output(&[q_rej, k, q, q_measured]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec![
            "heat_rejected_w".into(),
            "conductance_w_per_k".into(),
            "flow_m3_per_s".into(),
            "measured_style_power_w".into(),
        ]
    }
}
