//! Quasi-steady tube (FLUINT STUBE, PHYSICS.md 6.3): no inertia, the flow follows the pressure
//! difference instantly from
//!
//! ```text
//! p_a − p_b + HC = (f_D(Re) L/D_h + K) ṁ|ṁ| / (2 ρ A²)
//! ```
//!
//! with the Churchill (1977) Darcy friction factor, which covers laminar (64/Re), transition
//! and rough turbulent flow in one smooth expression (so Newton sees no switch), and K the sum
//! of fitting losses. ρ and μ are those of the upstream lump. ṁ > 0 flows from `a` to `b`.
//! Validity: incompressible single-phase liquid, L ≫ D_h.
//!
//! The flow is an algebraic unknown of the tube (as FLUINT solves its STUBE flows with the
//! network), with the residual `(Δp + HC − loss(ṁ))/(∂loss/∂ṁ)`: the Newton correction of the
//! flow alone, in kg/s. Solving the same law for ṁ inside each evaluation instead made the
//! integrator's predictor compute every flow from predicted pressures: in a still return line
//! a pressure off by 1 Pa (inside the tolerance) against the mPa of its real drop gave 400
//! times the flow, and with it a Jacobian (its temperature columns ∝ ṁ) that one Newton
//! correction away was wrong by 50-100 %; and an accumulator neck's `ṁ ∝ √Δp` sent Newton
//! across zero flow. As an unknown, the flow is extrapolated from its own history and its
//! residual is smooth in it. TVC nominal mission (`perf stat -e instructions`): 29,066 ->
//! 18,863 steps, 3,633 -> 449 Newton failures, 7,360 -> 1,865 Jacobians, 75.1 -> 40.7 G
//! instructions. The flow takes no part in the local error test or Newton's convergence test
//! ([`OwnState::error_test`]): its end pressures pass both for it.

use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx, FluidState, OwnState};

/// Churchill (1977) Darcy friction factor for Re > 0 and relative roughness `eps_d`.
pub fn churchill_friction(re: f64, eps_d: f64) -> f64 {
    churchill_terms(re, eps_d).0 / re.max(1e-12)
}

/// Below this Reynolds number Churchill's turbulent term is below 1e-23 of its laminar one
/// (`(a + b)^-1.5 / (8/Re)^12 < Re^36 / (37530^24 · 8^12)`, 4e-24 at Re = 500, for any
/// roughness, since `a ≥ 0`).
const LAMINAR_EXACT_RE: f64 = 500.0;

/// The Churchill factor's `(f·Re, Re²·df/dRe)` at `re` (clamped to 1e-12): both finite as
/// Re → 0 (→ 64 and −64, laminar), so a loss and its slope in the mass flow follow without
/// dividing by the flow.
fn churchill_terms(re: f64, eps_d: f64) -> (f64, f64) {
    let re = re.max(1e-12);
    if re < LAMINAR_EXACT_RE {
        // (8/Re)^12 outweighs (a + b)^-1.5 by more than 1e23 here: Churchill is 64/Re to
        // round-off, and its transcendental functions (most of a still circuit's run) are moot
        return (64.0, -64.0);
    }
    let r9 = (7.0 / re).powf(0.9);
    let y = r9 + 0.27 * eps_d;
    let l = (1.0 / y).ln();
    let a = (2.457 * l).powi(16);
    let b = (37530.0 / re).powi(16);
    let lam = (8.0 / re).powi(12);
    let ab = a + b;
    let ab15 = 1.0 / (ab * ab.sqrt());
    let x = lam + ab15;
    let f = 8.0 * x.powf(1.0 / 12.0);
    // Re dX/dRe, with Re da/dRe = 16 a (Re dL/dRe)/L, Re dL/dRe = 0.9 (7/Re)^0.9 / Y and
    // Re db/dRe = −16 b
    let re_da = 16.0 * a / l * (0.9 * r9 / y);
    let re_db = -16.0 * b;
    let re_dx = -12.0 * lam - 1.5 * ab15 / ab * (re_da + re_db);
    let f_re = f * re;
    // Re² f' = Re · f/(12 X) · (Re X')
    (f_re, f_re / (12.0 * x) * re_dx)
}

/// Tube geometry and losses.
#[derive(Debug, Clone, PartialEq)]
pub struct TubeGeometry {
    /// Length (m).
    pub length_m: f64,
    /// Hydraulic diameter (m).
    pub diameter_m: f64,
    /// Flow area (m²).
    pub area_m2: f64,
    /// Absolute roughness (m).
    pub roughness_m: f64,
    /// Sum of K-factors (fittings, bends, entry and exit).
    pub k_factor: f64,
}

impl TubeGeometry {
    /// Pressure loss (Pa) at mass flow `mdot` with density `rho` and viscosity `mu`.
    pub fn loss(&self, mdot: f64, rho: f64, mu: f64) -> f64 {
        self.loss_and_slope(mdot, rho, mu).0
    }

    /// [`TubeGeometry::loss`] and its derivative in the mass flow (Pa·s/kg), analytic: with
    /// `C = μL/(2ρAD²)`, loss `= C (f Re) ṁ + K ṁ|ṁ|/(2ρA²)` and slope
    /// `= C (2 f Re + Re² f') + K|ṁ|/(ρA²)` (`64 C` in the laminar limit).
    pub fn loss_and_slope(&self, mdot: f64, rho: f64, mu: f64) -> (f64, f64) {
        let re = mdot.abs() * self.diameter_m / (self.area_m2 * mu);
        let (f_re, re2_df) = churchill_terms(re, self.roughness_m / self.diameter_m);
        // f ṁ|ṁ| L/(2ρA²D) written so that the laminar limit is exact and finite at ṁ = 0
        let c = mu * self.length_m / (2.0 * rho * self.area_m2 * self.diameter_m * self.diameter_m);
        let k = self.k_factor / (2.0 * rho * self.area_m2 * self.area_m2);
        (
            c * f_re * mdot + k * mdot * mdot.abs(),
            c * (2.0 * f_re + re2_df) + 2.0 * k * mdot.abs(),
        )
    }

    /// The mass flow with loss `dp` (safeguarded Newton on the monotone loss curve, from the
    /// upper bound of its bracket): the explicit inversion of the law the tube's flow unknown
    /// solves with the network.
    pub fn flow(&self, dp: f64, rho: f64, mu: f64) -> f64 {
        if dp == 0.0 {
            return 0.0;
        }
        let s = dp.signum();
        let target = dp.abs();
        // bracket: laminar friction alone and K alone each bound the flow from above
        let lam = 32.0 * mu * self.length_m / (rho * self.area_m2 * self.diameter_m * self.diameter_m);
        let mut hi = target / lam;
        if self.k_factor > 0.0 {
            hi = hi.min((2.0 * rho * self.area_m2 * self.area_m2 * target / self.k_factor).sqrt());
        }
        let mut lo = 0.0;
        let mut m = hi;
        for _ in 0..100 {
            let (loss, d) = self.loss_and_slope(m, rho, mu);
            let r = loss - target;
            if r > 0.0 {
                hi = m;
            } else {
                lo = m;
            }
            let mut next = m - r / d;
            // the bracket is closed: in laminar flow the root is `hi` itself, and an open
            // bracket sent every such solve into 40 bisections towards it
            if !(next >= lo && next <= hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - m).abs() <= 1e-13 * m.abs() {
                m = next;
                break;
            }
            m = next;
        }
        s * m
    }
}

/// Upstream density and viscosity of a path from `a` to `b` at pressure difference `dp`.
pub fn upstream_properties(ctx: &Ctx, a: usize, b: usize, dp: f64) -> Result<(FluidState, f64), EvalError> {
    let w = crate::network::system::upwind_weight(dp, ctx.upwind_band(a, b));
    blended_properties(ctx, a, b, w)
}

/// The state of `a` (weight `w` = 1) or `b` (`w` = 0), with density and viscosity blended by
/// `w` between (the smoothing bands of [`crate::network::system::UPWIND_BAND_PA`]).
pub fn blended_properties(ctx: &Ctx, a: usize, b: usize, w: f64) -> Result<(FluidState, f64), EvalError> {
    let mu_of = |s: &FluidState| {
        ctx.props.viscosity(s.p, s.t).ok_or_else(|| EvalError {
            message: format!("fluid '{}' has no viscosity model", ctx.props.name()),
        })
    };
    let (sa, sb) = (ctx.fluid[a], ctx.fluid[b]);
    if w >= 1.0 {
        return Ok((sa, mu_of(&sa)?));
    }
    if w <= 0.0 {
        return Ok((sb, mu_of(&sb)?));
    }
    // inside the smoothing band: blended density and viscosity (see `Ctx::upwind_band`)
    let mut up = if w >= 0.5 { sa } else { sb };
    up.rho = w * sa.rho + (1.0 - w) * sb.rho;
    Ok((up, w * mu_of(&sa)? + (1.0 - w) * mu_of(&sb)?))
}

/// A quasi-steady tube.
#[derive(Debug)]
pub struct Stube {
    /// Name.
    pub name: String,
    /// Upstream port (positive flow leaves it).
    pub a: usize,
    /// Downstream port.
    pub b: usize,
    /// Geometry.
    pub geometry: TubeGeometry,
    /// Head HC (Pa), e.g. a hydrostatic head.
    pub head_pa: Source,
}

/// Absolute scale (kg/s) of a quasi-steady tube's flow unknown: the step of its
/// finite-difference Jacobian column. The flow takes no part in the error and convergence
/// tests, which its end pressures pass for it.
pub const FLOW_ATOL_KG_PER_S: f64 = 1e-7;

impl Component for Stube {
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
        // the flow is an algebraic unknown: its predictor extrapolates the flow itself, not
        // the flow the predicted pressures imply, and its residual is smooth in it
        vec![OwnState {
            name: "mass_flow_kg_per_s".into(),
            initial: 0.0,
            atol: FLOW_ATOL_KG_PER_S,
            algebraic: true,
            error_test: false,
            self_correcting: true,
        }]
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let dp = ctx.fluid[self.a].p - ctx.fluid[self.b].p + super::value(self.head_pa, ctx.signals);
        let (up, mu) = upstream_properties(ctx, self.a, self.b, dp)?;
        let mdot = ctx.own[0];
        let (loss, slope) = self.geometry.loss_and_slope(mdot, up.rho, mu);
        // the residual is the Newton correction of the flow alone (kg/s; the slope is > 0)
        ctx.own_rate[0] = (dp - loss) / slope;
        ctx.pressure_driven_flow(self.a, self.b, mdot, dp);
        ctx.output(&[mdot, mdot / up.rho, dp]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec![
            "mass_flow_kg_per_s".into(),
            "volume_flow_m3_per_s".into(),
            "pressure_drop_pa".into(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laminar_limit_is_hagen_poiseuille_and_flow_inverts_loss() {
        let g = TubeGeometry {
            length_m: 2.0,
            diameter_m: 0.01,
            area_m2: std::f64::consts::PI * 0.01 * 0.01 / 4.0,
            roughness_m: 0.0,
            k_factor: 0.0,
        };
        let (rho, mu) = (860.0, 0.03);
        // Hagen–Poiseuille: Δp = 128 μ L Q / (π D⁴)
        let q = 1e-6;
        let dp_hp = 128.0 * mu * 2.0 * q / (std::f64::consts::PI * 1e-8);
        let dp = g.loss(q * rho, rho, mu);
        assert!((dp / dp_hp - 1.0).abs() < 1e-6, "{dp} {dp_hp}");
        for &dp in &[10.0, 1e4, 1e6, -3e5] {
            let m = g.flow(dp, rho, 0.002);
            assert!((g.loss(m, rho, 0.002) / dp - 1.0).abs() < 1e-9);
        }
        // turbulent smooth tube at Re 1e5: Churchill within 2 % of Petukhov
        let f = churchill_friction(1e5, 0.0);
        let fp = crate::correlations::petukhov_friction_factor(1e5);
        assert!((f / fp - 1.0).abs() < 0.02, "{f} {fp}");
    }

    #[test]
    fn the_laminar_shortcut_is_churchill_to_round_off() {
        // Churchill (1977) written out, at the shortcut's edge, for smooth and rough tubes
        let full = |re: f64, e: f64| {
            let a = (2.457 * (1.0 / ((7.0 / re).powf(0.9) + 0.27 * e)).ln()).powi(16);
            let b = (37530.0 / re).powi(16);
            8.0 * ((8.0 / re).powi(12) + (a + b).powf(-1.5)).powf(1.0 / 12.0)
        };
        for e in [0.0, 1e-3, 0.05] {
            let re = 0.999 * LAMINAR_EXACT_RE;
            let f = churchill_friction(re, e);
            assert!((f / full(re, e) - 1.0).abs() < 1e-15, "{f} vs {}", full(re, e));
            let above = 1.001 * LAMINAR_EXACT_RE;
            assert!((churchill_friction(above, e) * above / 64.0 - 1.0).abs() < 1e-14);
        }
    }

    #[test]
    fn analytic_slope_matches_central_differences_in_every_regime() {
        // laminar, transition and rough turbulent flow, with a K-factor; the central difference
        // (relative step 1e-5) is good to about 1e-9 of the slope where the loss is smooth
        let g = TubeGeometry {
            length_m: 1.5,
            diameter_m: 0.008,
            area_m2: std::f64::consts::PI * 0.008 * 0.008 / 4.0,
            roughness_m: 1.5e-5,
            k_factor: 1.2,
        };
        let (rho, mu) = (850.0, 0.01);
        for &re in &[1e-3, 10.0, 800.0, 2300.0, 3500.0, 1e4, 1e5, 1e7] {
            for sign in [1.0, -1.0] {
                let m = sign * re * g.area_m2 * mu / g.diameter_m;
                let h = 1e-5 * m.abs();
                let fd = (g.loss(m + h, rho, mu) - g.loss(m - h, rho, mu)) / (2.0 * h);
                let (_, slope) = g.loss_and_slope(m, rho, mu);
                assert!(
                    (slope / fd - 1.0).abs() < 1e-6,
                    "Re {re}: analytic {slope}, differences {fd}"
                );
            }
        }
        // the laminar limit: 64 C (Hagen-Poiseuille's slope)
        let c = mu * g.length_m / (2.0 * rho * g.area_m2 * g.diameter_m * g.diameter_m);
        let (_, s0) = g.loss_and_slope(0.0, rho, mu);
        assert!((s0 / (64.0 * c) - 1.0).abs() < 1e-9, "{s0} vs {}", 64.0 * c);
    }
}
