//! Tie between a fluid lump and a thermal node (FLUINT tie, PHYSICS.md 6.3):
//! `Q = UA (T_node − T_lump)` into the lump (W). UA is fixed (or scheduled), or comes from the
//! internal forced-convection correlation of PHYSICS.md 2.3 at the lump's current through-flow:
//!
//! ```text
//! Re = ṁ D_h/(A_flow μ),  Pr = μ c_p/k,  Nu = duct_nusselt(Re, Pr, D_h/L)  (Hausen | blend | Gnielinski)
//! UA = Nu k / D_h · A_wetted
//! ```
//!
//! with the bulk properties of the lump (ṁ is half the sum of |ṁ| of the lump's paths). With
//! `natural_convection_height_m` the film has the floor of PHYSICS.md 2.3 (ii) for volumes that
//! are not pipes: `h = (h_forced³ + h_nat³)^⅓`, h_nat from the Churchill–Chu vertical plate with
//! oil properties and ΔT = |T_oil − T_wall|. The wetted area may be a signal (a chamber whose
//! wall length moves with the piston). `series_conductance_w_per_k` puts a conduction in series
//! with the film (`UA = 1/(1/(hA) + 1/G)`), so a passage wall needs no algebraic node of its own
//! (the natural-convection ΔT is then taken to the node beyond it). A film
//! is counted once: a tie either uses a lump file's film or this correlation, never both.

use super::conductor::{ExchangeLaw, HeatExchange};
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
        /// Wetted area (m²), fixed or a signal (a moving chamber).
        wetted_area_m2: Source,
        /// Height (m) of the natural-convection floor `Nu ≥ Nu_nat` (PHYSICS.md 2.3 (ii)) for
        /// volumes that are not pipes with a through-flow (pump housings, chambers, tanks).
        natural_height_m: Option<f64>,
        /// A conductance in series with the film (W/K), e.g. the conduction from a drilled
        /// passage's wall into its block: `UA = 1/(1/(h A) + 1/G)`, without an algebraic wall
        /// node between them.
        series_conductance_w_per_k: Option<f64>,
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
                natural_height_m,
                series_conductance_w_per_k,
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
                let mut h = nu * k / diameter_m;
                if let Some(l) = natural_height_m {
                    // Churchill–Chu vertical plate with oil properties at the bulk temperature,
                    // ΔT = |T_oil − T_wall|, blended with the forced film as (h_f³ + h_n³)^⅓
                    // (Churchill's mixed-convection sum)
                    let dt = (st.t - ctx.thermal[self.node]).abs();
                    let beta = ctx.props.expansion(st.p, st.t);
                    let nu_k = mu / st.rho;
                    let alpha = k / (st.rho * st.cp);
                    let ra = 9.80665 * beta * dt * l.powi(3) / (nu_k * alpha);
                    let h_nat = super::convection::nu_vertical_plate(ra, pr) * k / l;
                    h = crate::correlations::cbrt(h.powi(3) + h_nat.powi(3));
                }
                let ua = h * super::value(*wetted_area_m2, ctx.signals);
                Ok(match series_conductance_w_per_k {
                    Some(g) => ua * g / (ua + g),
                    None => ua,
                })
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
            TieLaw::Duct { wetted_area_m2, .. } => super::signal_list(&[*wetted_area_m2]),
        }
    }
    fn phase(&self) -> u8 {
        match self.law {
            TieLaw::Fixed(_) => 1,
            TieLaw::Duct { .. } => 3,
        }
    }
    fn heat_exchange(&self) -> Option<HeatExchange> {
        match self.law {
            // the arithmetic of the eval below: ua (T_node − T_lump) from the node
            TieLaw::Fixed(s) => Some(HeatExchange {
                a: Port::Thermal(self.node),
                b: Port::Fluid(self.lump),
                law: ExchangeLaw::Linear {
                    conductance_w_per_k: s,
                },
                records_conductance: true,
            }),
            TieLaw::Duct { .. } => None,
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
