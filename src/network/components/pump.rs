//! Pump or motor with displacement, speed and losses, with the two-volume outlet/case split of
//! PHYSICS.md 4.1 ([E §4.4], Eq 16–17) and the case-drain law and loss-heat share of [T]
//! (PHYSICS.md 6.4 item 5).
//!
//! ```text
//! Q_geo = x V_d ω / 2π               (x: displacement fraction, signed for over-centre units)
//! ṁ_geo = ρ_up Q_geo                 inlet → outlet (CV I), carrying the inlet enthalpy
//! ṁ_s   = ρ_out Q_s                  outlet (CV I) → case (CV II), carrying h of CV I: the
//!                                    throttling to case pressure heats the case flow by itself
//! P_sh  = ω x V_d Δp / 2π + |ω| M_loss,   Δp = p_out − p_in  (power to the fluid, PHYSICS.md 0.3;
//!                                    negative for a motor, whose losses still heat the fluid)
//! ```
//!
//! The mechanical loss `L_m = |ω| M_loss` is heat: a fraction f goes to the case lump, the rest
//! to the outlet lump. f is either given (`case_heat_fraction`, PHYSICS.md 4.1 extension, 0 for
//! [E]) or set so that the case receives a given share s of *all* loss heat, the leakage
//! throttling `L_v = Q_s (p_out − p_case)` included ("count each watt once", PHYSICS.md 6.4):
//! `f = clamp((s (L_v + L_m) − L_v)/L_m, 0, 1)` (s = 0.77 in [T]).
//!
//! Leakage Q_s: Wilson laminar + speed terms `C_s (V_d/2π) Δp/μ + C_st (V_d/2π) |ω|`
//! (PHYSICS.md 4.1.1), the case-drain power law `Q_ref (T/T_ref)^n (1 + k_Q Q_d/Q_d,max)` of [T]
//! (T of CV I, absolute), or a volumetric efficiency `Q_s = (1 − η_v) |Q_geo|`.
//! Torque loss: Wilson `C_v μ |ω| |x| V_d/2π + C_f |Δp| |x| V_d/2π + M_c` (the swept displacement
//! of the stroke; PHYSICS.md 4.1.1 at full stroke), or a hydro-mechanical
//! efficiency (`M_loss = |M_ideal| (1/η − 1)` pumping, `|M_ideal| (1 − η)` motoring).
//! Without a case port the leakage returns to the inlet. The power law may scale with the
//! pressure across the clearances, `(p_high − p_case)/Δp_ref` (`case_drain_reference_pressure_pa`),
//! so that a stopped pump does not drain; a pressure compensator scales the stroke x by a
//! smoothstep from 1 at `p_c` to 0 at `p_c + band` (the TPA pump of [T] holds 3250 psi).
//!
//! **Over-centre units in a closed circuit** (the displacement-controlled pumps and the slew
//! motor of [E], PHYSICS.md 4.1, 4.3, 5.1): with a `body` lump, CV I sits between the two port
//! lumps instead of being the outlet. The flow enters the body from the suction port (the inlet
//! for Q_geo > 0, the outlet for Q_geo < 0) and leaves it to the delivery port less the leakage,
//! which goes from the body to the case; shaft power and loss heat go to the body:
//!
//! ```text
//! ṁ(inlet → body) = ρ_I (Q_geo + s⁻ Q_s),   ṁ(body → outlet) = ρ_I (Q_geo − s⁺ Q_s),   ṁ(body → case) = ρ_I Q_s
//! s± = (1 ± Q_geo/√(Q_geo² + ε²))/2,  ε = 1 % of |V_d ω|/2π     (smooth suction/delivery switch)
//! ```
//!
//! so the body's mass balance closes exactly (volumes measured at CV I's density). Δp stays
//! the port difference p_outlet − p_inlet. `replenish` names the lump (the low-pressure line of
//! [E]) from which the leakage is made up into the suction port, `ṁ = ρ Q_s` split by s± (the
//! leakage term of the make-up flow, [E Eq 25]); the area-difference term of a single-rod
//! cylinder is a separate set flow.

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};
use std::f64::consts::PI;

/// Volumetric loss law.
#[derive(Debug, Clone, PartialEq)]
pub enum Leakage {
    /// None.
    None,
    /// Wilson: laminar coefficient C_s and speed coefficient C_st.
    Wilson {
        /// C_s.
        laminar: f64,
        /// C_st.
        speed: f64,
    },
    /// Case-drain power law of [T].
    PowerLaw {
        /// Q_ref (m³/s) at T_ref and zero discharge.
        reference_flow_m3_per_s: f64,
        /// T_ref (K).
        reference_temperature_k: f64,
        /// Exponent n.
        exponent: f64,
        /// k_Q.
        discharge_coefficient: f64,
        /// Q_d,max (m³/s).
        discharge_reference_m3_per_s: f64,
        /// Δp at which the law holds (Pa): the flow scales with `(p_high − p_case)/Δp_ref`
        /// (laminar clearances), so a stopped or unloaded pump leaks nothing. None: no scaling.
        reference_pressure_pa: Option<f64>,
    },
    /// Q_s = (1 − η_v)|Q_geo|.
    Efficiency(f64),
}

/// Torque loss law.
#[derive(Debug, Clone, PartialEq)]
pub enum TorqueLoss {
    /// None.
    None,
    /// Wilson: viscous C_v, Coulomb C_f, constant M_c (N m).
    Wilson {
        /// C_v.
        viscous: f64,
        /// C_f.
        friction: f64,
        /// M_c (N m).
        constant_n_m: f64,
    },
    /// Hydro-mechanical efficiency.
    Efficiency(f64),
}

/// Where the mechanical loss heat goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CaseHeat {
    /// A fixed fraction of the mechanical loss.
    Fraction(f64),
    /// A share of all loss heat (mechanical and leakage throttling).
    ShareOfTotal(f64),
}

impl CaseHeat {
    /// The fraction f of the mechanical loss `l_m` (W) that goes to the case, given the leakage
    /// throttling loss `l_v` (W).
    pub fn fraction(&self, l_v: f64, l_m: f64) -> f64 {
        match *self {
            CaseHeat::Fraction(f) => f,
            CaseHeat::ShareOfTotal(s) => {
                if l_m > 0.0 {
                    ((s * (l_v + l_m) - l_v) / l_m).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            }
        }
    }
}

/// Pressure compensator of a variable pump: full stroke below `p_c`, none at `p_c + band`
/// (a smoothstep between), so the pump delivers what the circuit takes at about `p_c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compensator {
    /// Setting p_c (Pa abs).
    pub pressure_pa: f64,
    /// Band over which the stroke goes from full to zero (Pa).
    pub band_pa: f64,
}

/// A pump or motor.
#[derive(Debug, Clone)]
pub struct Pump {
    /// Name.
    pub name: String,
    /// Inlet lump.
    pub inlet: usize,
    /// Outlet lump (CV I).
    pub outlet: usize,
    /// Case lump (CV II).
    pub case: Option<usize>,
    /// CV I between the ports (closed-circuit over-centre units); `None`: the outlet is CV I.
    pub body: Option<usize>,
    /// Lump the leakage is made up from, into the suction port.
    pub replenish: Option<usize>,
    /// V_d (m³/rev).
    pub displacement_m3_per_rev: f64,
    /// ω (rad/s).
    pub speed_rad_per_s: Source,
    /// x ∈ [−1, 1].
    pub displacement_fraction: Source,
    /// Leakage.
    pub leakage: Leakage,
    /// Torque loss.
    pub torque_loss: TorqueLoss,
    /// Loss heat to the case.
    pub case_heat: CaseHeat,
    /// Pressure compensator (variable pumps).
    pub compensator: Option<Compensator>,
}

impl Component for Pump {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        let mut p = vec![Port::Fluid(self.inlet), Port::Fluid(self.outlet)];
        for l in [self.case, self.body, self.replenish].into_iter().flatten() {
            p.push(Port::Fluid(l));
        }
        p
    }
    fn signals(&self) -> Vec<usize> {
        super::signal_list(&[self.speed_rad_per_s, self.displacement_fraction])
    }
    fn external_work(&self) -> bool {
        true
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let w = super::value(self.speed_rad_per_s, ctx.signals);
        let mut x = super::value(self.displacement_fraction, ctx.signals);
        let vd = self.displacement_m3_per_rev / (2.0 * PI);
        let (inl, out) = (ctx.fluid[self.inlet], ctx.fluid[self.outlet]);
        // CV I: the body of a closed-circuit unit, else the outlet
        let cv1 = ctx.fluid[self.body.unwrap_or(self.outlet)];
        if let Some(c) = self.compensator {
            let u = ((c.pressure_pa + c.band_pa - cv1.p) / c.band_pa).clamp(0.0, 1.0);
            x *= u * u * (3.0 - 2.0 * u);
        }
        let q_geo = x * vd * w;
        let rho_up = if q_geo >= 0.0 { inl.rho } else { out.rho };
        let dp = out.p - inl.p;
        let mu = || {
            ctx.props.viscosity(cv1.p, cv1.t).ok_or_else(|| EvalError {
                message: format!("fluid '{}' has no viscosity model", ctx.props.name()),
            })
        };
        let q_geo_abs = q_geo.abs();
        let q_s = match &self.leakage {
            Leakage::None => 0.0,
            Leakage::Wilson { laminar, speed } => laminar * vd * dp.abs() / mu()? + speed * vd * w.abs(),
            Leakage::PowerLaw {
                reference_flow_m3_per_s,
                reference_temperature_k,
                exponent,
                discharge_coefficient,
                discharge_reference_m3_per_s,
                reference_pressure_pa,
            } => {
                let qd = q_geo_abs;
                let load = match reference_pressure_pa {
                    None => 1.0,
                    Some(p_ref) => {
                        let p_low = self.case.map_or(inl.p.min(out.p), |c| ctx.fluid[c].p);
                        (out.p.max(inl.p) - p_low).max(0.0) / p_ref
                    }
                };
                reference_flow_m3_per_s
                    * load
                    * (cv1.t / reference_temperature_k).powf(*exponent)
                    * (1.0 + discharge_coefficient * qd / discharge_reference_m3_per_s)
            }
            Leakage::Efficiency(eta) => (1.0 - eta) * q_geo_abs,
        };
        let m_ideal = x * vd * dp;
        let m_loss = match &self.torque_loss {
            TorqueLoss::None => 0.0,
            TorqueLoss::Wilson {
                viscous,
                friction,
                constant_n_m,
            } => {
                if w == 0.0 {
                    0.0
                } else {
                    // the viscous and Coulomb terms scale with the stroke |x| of a variable unit
                    // (the coefficients are per swept displacement; a unit at zero stroke keeps
                    // only M_c and its leakage)
                    let swept = x.abs() * vd;
                    viscous * mu()? * w.abs() * swept + friction * dp.abs() * swept + constant_n_m
                }
            }
            TorqueLoss::Efficiency(eta) => {
                let pumping = m_ideal * w >= 0.0;
                if pumping {
                    m_ideal.abs() * (1.0 / eta - 1.0)
                } else {
                    m_ideal.abs() * (1.0 - eta)
                }
            }
        };
        let p_ideal = m_ideal * w;
        let l_m = m_loss * w.abs();
        let eps = 0.01 * vd * w.abs() + 1e-12;
        let s_pos = 0.5 * (1.0 + q_geo / q_geo.hypot(eps));
        let s_neg = 1.0 - s_pos;
        if let Some(r) = self.replenish {
            let rho_r = ctx.fluid[r].rho;
            ctx.flow(r, self.inlet, rho_r * s_pos * q_s);
            ctx.flow(r, self.outlet, rho_r * s_neg * q_s);
        }
        // flows, and the leakage throttling loss l_v (W)
        let l_v = if let (Some(body), Some(case)) = (self.body, self.case) {
            let rho = cv1.rho;
            ctx.flow(self.inlet, body, rho * (q_geo + s_neg * q_s));
            ctx.flow(body, self.outlet, rho * (q_geo - s_pos * q_s));
            ctx.flow(body, case, rho * q_s);
            q_s * (cv1.p - ctx.fluid[case].p).max(0.0)
        } else {
            ctx.flow(self.inlet, self.outlet, rho_up * q_geo);
            // leakage from the high-pressure side (DC pumps are over-centre, PHYSICS.md 4.1)
            let (high, low_p) = if out.p >= inl.p {
                (self.outlet, inl.p)
            } else {
                (self.inlet, out.p)
            };
            let leak_to = self.case.unwrap_or(if high == self.outlet {
                self.inlet
            } else {
                self.outlet
            });
            let rho_h = ctx.fluid[high].rho;
            ctx.flow(high, leak_to, rho_h * q_s);
            let p_case = self.case.map_or(low_p, |c| ctx.fluid[c].p);
            q_s * (ctx.fluid[high].p - p_case).max(0.0)
        };
        // shaft power to CV I (the body, else the outlet), the loss share to the case
        let f = self.case_heat.fraction(l_v, l_m);
        let to_case = if self.case.is_some() { f * l_m } else { 0.0 };
        ctx.shaft_work(self.body.unwrap_or(self.outlet), p_ideal + l_m - to_case);
        if let Some(c) = self.case {
            ctx.shaft_work(c, to_case);
        }
        ctx.output(&[
            q_geo,
            q_s,
            p_ideal + l_m,
            l_m,
            l_v,
            (m_ideal + m_loss * w.signum()),
        ]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec![
            "geometric_flow_m3_per_s".into(),
            "leakage_flow_m3_per_s".into(),
            "shaft_power_w".into(),
            "mechanical_loss_w".into(),
            "leakage_loss_w".into(),
            "torque_n_m".into(),
        ]
    }
}
