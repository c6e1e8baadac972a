//! Working fluids of a circuit, behind the [`Fluid`] trait: one equation of state for every
//! balance of the simulator.
//!
//! The built-in [`LinearLiquid`] is the thermodynamically consistent linear specific-volume EOS
//! of PHYSICS.md 1.5:
//!
//! ```text
//! v(p,T) = v0 [1 + β0 (T − T0) − (p − p0)/K0]
//! h(p,T) = h0 + ∫_{T0}^{T} c_p0 dT' + v0 [(1 − β0 T0)(p − p0) − (p − p0)²/(2 K0)]
//! c_p = c_p0(T),  β = v0 β0 / v,  K_T = K0 v / v0,  c_v = c_p − β² T K_T v
//! ```
//!
//! with the data of `src/fit/fluids.toml` (HLP32, MIL-PRF-83282, MIL-PRF-5606: PHYSICS.md 3,
//! 6.2). `h0` is the enthalpy datum at `(T0, p0)`; no result may depend on it (V5.5).
//!
//! ```
//! use lumpkit::network::fluid::{Fluid, LinearLiquid};
//! let f = LinearLiquid::builtin("hlp32").unwrap();
//! // PHYSICS.md V5.1: c_p − c_v = β0² T K0 / ρ0 = 242.76307 J/(kg K) at 40 °C
//! let t = 313.15;
//! let p0 = 101325.0;
//! let d = f.specific_heat(p0, t) - f.specific_heat_cv(p0, t);
//! assert!((d / 242.76307 - 1.0).abs() < 1e-6);
//! ```

use crate::fit::fluids::Fluid as FluidData;
use crate::io::FileError;

/// Properties of a liquid as functions of absolute pressure (Pa) and temperature (K).
pub trait Fluid: Send + Sync + std::fmt::Debug {
    /// Name.
    fn name(&self) -> &str;
    /// Specific volume (m³/kg).
    fn specific_volume(&self, p: f64, t: f64) -> f64;
    /// Specific enthalpy (J/kg).
    fn enthalpy(&self, p: f64, t: f64) -> f64;
    /// `c_p = (∂h/∂T)_p` (J/(kg K)).
    fn specific_heat(&self, p: f64, t: f64) -> f64;
    /// `(∂h/∂p)_T = v (1 − β T)` (m³/kg).
    fn enthalpy_pressure_derivative(&self, p: f64, t: f64) -> f64;
    /// `(∂v/∂T)_p` (m³/(kg K)).
    fn volume_temperature_derivative(&self, p: f64, t: f64) -> f64;
    /// `(∂v/∂p)_T` (m³/(kg Pa)).
    fn volume_pressure_derivative(&self, p: f64, t: f64) -> f64;
    /// Dynamic viscosity (Pa s).
    fn viscosity(&self, p: f64, t: f64) -> Option<f64>;
    /// Thermal conductivity (W/(m K)).
    fn conductivity(&self, t: f64) -> Option<f64>;
    /// Vapour (air-release) pressure (Pa): states below it are an error.
    fn vapour_pressure(&self, t: f64) -> f64;
    /// Enthalpy datum `h0` (J/kg) at the reference state.
    fn enthalpy_datum(&self) -> f64;

    /// Density (kg/m³).
    fn density(&self, p: f64, t: f64) -> f64 {
        1.0 / self.specific_volume(p, t)
    }
    /// Specific internal energy `u = h − p v` (J/kg).
    fn internal_energy(&self, p: f64, t: f64) -> f64 {
        self.enthalpy(p, t) - p * self.specific_volume(p, t)
    }
    /// Cubic expansion `β = (1/v)(∂v/∂T)_p` (1/K).
    fn expansion(&self, p: f64, t: f64) -> f64 {
        self.volume_temperature_derivative(p, t) / self.specific_volume(p, t)
    }
    /// Isothermal bulk modulus `K_T = −v/(∂v/∂p)_T` (Pa).
    fn bulk_modulus(&self, p: f64, t: f64) -> f64 {
        -self.specific_volume(p, t) / self.volume_pressure_derivative(p, t)
    }
    /// `c_v = c_p − β² T K_T v` (J/(kg K)).
    fn specific_heat_cv(&self, p: f64, t: f64) -> f64 {
        let b = self.expansion(p, t);
        self.specific_heat(p, t) - b * b * t * self.bulk_modulus(p, t) * self.specific_volume(p, t)
    }
    /// Isentropic bulk modulus `K_s = (c_p/c_v) K_T` (Pa).
    fn isentropic_bulk_modulus(&self, p: f64, t: f64) -> f64 {
        self.specific_heat(p, t) / self.specific_heat_cv(p, t) * self.bulk_modulus(p, t)
    }

    /// The state `(p, T)` with specific volume `v` and internal energy `u`, by Newton from
    /// `guess`. `None` if it does not converge.
    fn state_from_volume_energy(&self, v: f64, u: f64, guess: (f64, f64)) -> Option<(f64, f64)> {
        let (mut p, mut t) = guess;
        for _ in 0..50 {
            let rv = self.specific_volume(p, t) - v;
            let ru = self.internal_energy(p, t) - u;
            let vv = self.specific_volume(p, t);
            let (vt, vp) = (
                self.volume_temperature_derivative(p, t),
                self.volume_pressure_derivative(p, t),
            );
            let (ht, hp) = (self.specific_heat(p, t), self.enthalpy_pressure_derivative(p, t));
            // u = h − p v: u_T = h_T − p v_T, u_p = h_p − v − p v_p
            let (ut, up) = (ht - p * vt, hp - vv - p * vp);
            let det = vt * up - vp * ut;
            if det == 0.0 || !det.is_finite() {
                return None;
            }
            let dt = (rv * up - vp * ru) / det;
            let dp = (vt * ru - ut * rv) / det;
            t -= dt;
            p -= dp;
            if !(t > 0.0) || !p.is_finite() {
                return None;
            }
            if dt.abs() < 1e-12 * t && dp.abs() < 1e-12 * p.abs().max(1e3) {
                return Some((p, t));
            }
        }
        None
    }

    /// The temperature at pressure `p` where the internal energy per unit volume `u/v` is
    /// `e_v` (J/m³: an imposed-pressure lump's energy over its volume), by Newton from `guess`
    /// (300 K if it is not positive). `None` if it does not converge or the state has no
    /// positive `d(u/v)/dT`.
    fn temperature_from_volumetric_energy(&self, p: f64, e_v: f64, guess: f64) -> Option<f64> {
        generic_volumetric_temperature(self, p, e_v, guess)
    }

    /// The temperature with enthalpy `h` at pressure `p`, by Newton from `guess`.
    fn temperature_from_enthalpy(&self, p: f64, h: f64, guess: f64) -> Option<f64> {
        let mut t = guess;
        for _ in 0..50 {
            let r = self.enthalpy(p, t) - h;
            let dt = r / self.specific_heat(p, t);
            t -= dt;
            if !(t > 0.0) {
                return None;
            }
            if dt.abs() < 1e-12 * t {
                return Some(t);
            }
        }
        None
    }

    /// The temperature with internal energy `u` at pressure `p` (an open tank).
    fn temperature_from_internal_energy(&self, p: f64, u: f64, guess: f64) -> Option<f64> {
        let mut t = guess;
        for _ in 0..50 {
            let r = self.internal_energy(p, t) - u;
            let ut = self.specific_heat(p, t) - p * self.volume_temperature_derivative(p, t);
            let dt = r / ut;
            t -= dt;
            if !(t > 0.0) {
                return None;
            }
            if dt.abs() < 1e-12 * t {
                return Some(t);
            }
        }
        None
    }
}

/// The linear-EOS liquid of PHYSICS.md 1.5 with `c_p0(T) = c0 + α (T − T_c)`.
#[derive(Debug, Clone)]
pub struct LinearLiquid {
    name: String,
    v0: f64,
    t0: f64,
    p0: f64,
    beta0: f64,
    k0: f64,
    c0: f64,
    t_c: f64,
    alpha: f64,
    h0: f64,
    p_vapour: f64,
    data: FluidData,
    /// Roelands pressure exponent z with p_r (Pa), for HLP32's μ(p) (PHYSICS.md 3).
    pressure_viscosity: Option<(f64, f64)>,
    /// ln μ(T) at atmospheric pressure on a grid (see [`LnViscosityGrid`]).
    viscosity_grid: Option<LnViscosityGrid>,
}

/// Roelands' reference viscosity μ_r (Pa s) of the pressure factor (PHYSICS.md 3).
const ROELANDS_MU_R_PA_S: f64 = 6.31e-5;

/// Largest relative error of [`LnViscosityGrid`] against the fluid table's own form, checked
/// when the grid is built: far below the integrator's tolerances (rtol 1e-6 and up) and the
/// property data's own uncertainty (percent), so the grid changes no result that matters.
pub const VISCOSITY_GRID_RTOL: f64 = 1e-9;

/// ln μ(T) of a fluid table at atmospheric pressure on a uniform temperature grid, interpolated
/// by cubic Hermite polynomials through each grid point's value and slope (C¹, so Newton's
/// finite-difference Jacobians see a smooth property). Why: the simulator asks for viscosities
/// millions of times per run (every tube at each evaluation), and the table's forms cost two to
/// three transcendental functions each (Walther's double exponential and logarithm, Roelands'
/// power); the grid costs a polynomial and one exponential.
///
/// Built over the fluid's service range widened by [`Self::MARGIN_K`] each side (150-600 K
/// without one), at the coarsest spacing from 1 K down whose error at every interval's
/// quarter points and midpoint is below [`VISCOSITY_GRID_RTOL`]; none if even the finest
/// fails. Outside the grid the table's own form serves.
#[derive(Debug, Clone, PartialEq)]
struct LnViscosityGrid {
    t0_k: f64,
    per_k: f64,
    /// Per interval: ln μ at its start and the Horner coefficients in the fraction `s`.
    coefficients: Vec<[f64; 4]>,
}

impl LnViscosityGrid {
    const MARGIN_K: f64 = 60.0;

    fn build(mu: impl Fn(f64) -> Option<f64>, range_k: Option<[f64; 2]>) -> Option<Self> {
        let [lo, hi] = range_k.map_or([150.0, 600.0], |[a, b]| [a - Self::MARGIN_K, b + Self::MARGIN_K]);
        let ln_mu = |t: f64| mu(t).filter(|m| *m > 0.0 && m.is_finite()).map(f64::ln);
        for h in [1.0, 0.5, 0.25, 0.125] {
            let n = ((hi - lo) / h).ceil() as usize;
            // values and slopes (five-point central difference, δ = 0.01 K: truncation ~1e-14,
            // round-off ~1e-13 of a slope of order 0.1 /K)
            let mut pts = Vec::with_capacity(n + 1);
            for i in 0..=n {
                let t = lo + h * i as f64;
                let d = 0.01;
                let f = |x: f64| ln_mu(t + x);
                let (Some(f0), Some(p1), Some(m1), Some(p2), Some(m2)) =
                    (f(0.0), f(d), f(-d), f(2.0 * d), f(-2.0 * d))
                else {
                    return None;
                };
                let slope = (8.0 * (p1 - m1) - (p2 - m2)) / (12.0 * d);
                pts.push([f0, h * slope]);
            }
            let coefficients: Vec<[f64; 4]> = pts
                .windows(2)
                .map(|w| {
                    let ([f0, m0], [f1, m1]) = (w[0], w[1]);
                    let d = f1 - f0;
                    [f0, m0, 3.0 * d - 2.0 * m0 - m1, m0 + m1 - 2.0 * d]
                })
                .collect();
            let grid = Self {
                t0_k: lo,
                per_k: 1.0 / h,
                coefficients,
            };
            let worst = (0..n)
                .flat_map(|i| [0.25, 0.5, 0.75].map(|s| lo + h * (i as f64 + s)))
                .filter_map(|t| Some((grid.ln_mu(t)? - ln_mu(t)?).abs()))
                .fold(0.0f64, f64::max);
            // |Δ ln μ| is the relative error of μ to first order
            if worst <= VISCOSITY_GRID_RTOL {
                return Some(grid);
            }
        }
        None
    }

    /// ln μ at `t_k`, if inside the grid.
    fn ln_mu(&self, t_k: f64) -> Option<f64> {
        let x = (t_k - self.t0_k) * self.per_k;
        if !(x >= 0.0 && x < self.coefficients.len() as f64) {
            return None;
        }
        let i = x as usize;
        let s = x - i as f64;
        let [c0, c1, c2, c3] = self.coefficients[i];
        Some(c0 + s * (c1 + s * (c2 + s * c3)))
    }
}

impl LinearLiquid {
    /// The service temperature range of the fluid table (K), if it gives one.
    pub fn allowed_temperature_k(&self) -> Option<[f64; 2]> {
        self.data.allowed_temperature_k()
    }

    /// A fluid of the built-in table (`hlp32`, `mil-prf-83282`, `mil-prf-5606`).
    pub fn builtin(name: &str) -> Result<Self, FileError> {
        let data = FluidData::builtin(name)?;
        let file = std::path::Path::new("src/fit/fluids.toml");
        let (rho0, t0, beta0, k0) = data.eos_parameters();
        let Some(k0) = k0 else {
            return Err(FileError::field(
                file,
                format!("{name}.bulk_modulus_pa"),
                "missing",
            ));
        };
        let Some(p_vapour) = data.vapour_pressure() else {
            return Err(FileError::field(
                file,
                format!("{name}.vapour_pressure_pa"),
                "missing",
            ));
        };
        let (c0, t_c, alpha) = data.specific_heat_parameters();
        // HLP32: z = 0.645 with p_r = 1.96e8 Pa (PHYSICS.md 3, α_p = 2e-8 1/Pa [A]).
        let pressure_viscosity = (name == "hlp32").then_some((0.645, 1.96e8));
        let viscosity_grid = LnViscosityGrid::build(|t| data.viscosity(t), data.allowed_temperature_k());
        Ok(Self {
            name: name.to_string(),
            v0: 1.0 / rho0,
            t0,
            p0: crate::units::STANDARD_ATMOSPHERE_PA,
            beta0,
            k0,
            c0,
            t_c,
            alpha,
            h0: 0.0,
            p_vapour,
            data,
            pressure_viscosity,
            viscosity_grid,
        })
    }

    /// The same fluid with another enthalpy datum `h0` (J/kg) (for the datum test, V5.5).
    pub fn with_enthalpy_datum(mut self, h0: f64) -> Self {
        self.h0 = h0;
        self
    }

    /// Scale density, specific heat and bulk modulus (sensitivity studies, ±10 % in PHYSICS.md 6.6).
    pub fn scaled(mut self, density: f64, specific_heat: f64, bulk_modulus: f64) -> Self {
        self.v0 /= density;
        self.c0 *= specific_heat;
        self.alpha *= specific_heat;
        self.k0 *= bulk_modulus;
        self
    }

    /// Roelands' pressure factor `(1 + p_g/p_r)^z` on ln(μ/μ_r) at gauge pressure p_g > 0, for
    /// a fluid that has one (`None` at or below atmospheric pressure, where it is 1).
    fn pressure_viscosity_factor(&self, p: f64) -> Option<f64> {
        let (z, pr) = self.pressure_viscosity?;
        let pg = (p - self.p0).max(0.0);
        (pg > 0.0).then(|| (1.0 + pg / pr).powf(z))
    }

    fn cp_integral(&self, t: f64) -> f64 {
        let a = |x: f64| self.c0 * x + 0.5 * self.alpha * (x - self.t_c) * (x - self.t_c);
        a(t) - a(self.t0)
    }
}

/// [`Fluid::temperature_from_volumetric_energy`] by Newton from `guess` on any fluid's
/// property formulas (the trait's default).
fn generic_volumetric_temperature<F: Fluid + ?Sized>(fluid: &F, p: f64, e_v: f64, guess: f64) -> Option<f64> {
    let mut t = if guess > 0.0 { guess } else { 300.0 };
    for _ in 0..40 {
        let v = fluid.specific_volume(p, t);
        let u = fluid.internal_energy(p, t);
        let vt = fluid.volume_temperature_derivative(p, t);
        let ut = fluid.specific_heat(p, t) - p * vt;
        let f = u / v - e_v;
        let df = (ut * v - u * vt) / (v * v);
        if !(df > 0.0) || !f.is_finite() {
            return None;
        }
        let dt = (f / df).clamp(-50.0, 50.0);
        t -= dt;
        if dt.abs() < 1e-12 * t.abs() {
            return (t > 0.0).then_some(t);
        }
    }
    None
}

impl Fluid for LinearLiquid {
    fn name(&self) -> &str {
        &self.name
    }
    fn specific_volume(&self, p: f64, t: f64) -> f64 {
        self.v0 * (1.0 + self.beta0 * (t - self.t0) - (p - self.p0) / self.k0)
    }
    fn enthalpy(&self, p: f64, t: f64) -> f64 {
        let dp = p - self.p0;
        self.h0
            + self.cp_integral(t)
            + self.v0 * ((1.0 - self.beta0 * self.t0) * dp - dp * dp / (2.0 * self.k0))
    }
    fn specific_heat(&self, _p: f64, t: f64) -> f64 {
        self.c0 + self.alpha * (t - self.t_c)
    }
    fn enthalpy_pressure_derivative(&self, p: f64, _t: f64) -> f64 {
        self.v0 * (1.0 - self.beta0 * self.t0 - (p - self.p0) / self.k0)
    }
    fn volume_temperature_derivative(&self, _p: f64, _t: f64) -> f64 {
        self.v0 * self.beta0
    }
    fn volume_pressure_derivative(&self, _p: f64, _t: f64) -> f64 {
        -self.v0 / self.k0
    }
    fn viscosity(&self, p: f64, t: f64) -> Option<f64> {
        // Roelands: ln(μ/μ_r) scales by (1 + p/p_r)^z (p gauge)
        let factor = self.pressure_viscosity_factor(p);
        if let Some(ln_mu) = self.viscosity_grid.as_ref().and_then(|g| g.ln_mu(t)) {
            let ln_mu_r = ROELANDS_MU_R_PA_S.ln();
            return Some(factor.map_or(ln_mu, |f| ln_mu_r + (ln_mu - ln_mu_r) * f).exp());
        }
        let mu = self.data.viscosity(t)?;
        let mu_r = ROELANDS_MU_R_PA_S;
        Some(factor.map_or(mu, |f| mu_r * ((mu / mu_r).ln() * f).exp()))
    }
    fn conductivity(&self, t: f64) -> Option<f64> {
        self.data.conductivity(t)
    }
    fn vapour_pressure(&self, _t: f64) -> f64 {
        self.p_vapour
    }
    fn enthalpy_datum(&self) -> f64 {
        self.h0
    }

    fn temperature_from_volumetric_energy(&self, p: f64, e_v: f64, _guess: f64) -> Option<f64> {
        // at fixed p, v = v(p, 0) + v_T T is linear and h = h(p, 0) + c_p(p, 0) T + α T²/2
        // quadratic in T (c_p linear in T), so the residual r(T) = u − e_v v = h − (p + e_v) v
        // is a quadratic q T² + l T + c: its root in closed form (the stable one of the pair),
        // as in `state_from_volume_energy`. r' = l + 2 q T = c_p − (p + e_v) v_T is
        // v d(u/v)/dT, positive at a liquid state. It replaced the trait's Newton iteration
        // here (1.6 passes of five property formulas per lump and evaluation).
        let w = p + e_v;
        let q = 0.5 * self.alpha;
        let l = self.specific_heat(p, 0.0) - w * self.volume_temperature_derivative(p, 0.0);
        let c = self.enthalpy(p, 0.0) - w * self.specific_volume(p, 0.0);
        let disc = l * l - 4.0 * q * c;
        if !(disc >= 0.0) {
            return None;
        }
        // the root where r' = √disc > 0, in the form without cancellation: l + √disc for
        // l > 0 (the usual case: c_p extrapolated to 0 K outweighs (p + e_v) v_T), −l + √disc
        // otherwise (an enthalpy datum of millions of J/kg), which needs q > 0
        let t = if l > 0.0 {
            -2.0 * c / (l + disc.sqrt())
        } else if q > 0.0 {
            (disc.sqrt() - l) / (2.0 * q)
        } else {
            return None;
        };
        if !(t > 0.0) || !t.is_finite() || !(l + 2.0 * q * t > 0.0) {
            return None;
        }
        Some(t)
    }

    fn state_from_volume_energy(&self, v: f64, u: f64, _guess: (f64, f64)) -> Option<(f64, f64)> {
        // v fixes p as a linear function of T, p = a + b T, and with c_p linear in T the
        // residual r(T) = h(p(T), T) − p(T) v − u is a quadratic q T² + l T + c: its root in
        // closed form (the stable one of the pair: r' = l + 2 q T > 0 at every liquid state),
        // exact to the round-off of the coefficients (~1e-13 K at c ~ 1e6 J/kg). It replaced a
        // Newton iteration from the guess (two to three passes of the same property formulas).
        let (k0, b0, v0) = (self.k0, self.beta0, self.v0);
        let b = k0 * b0;
        let a = self.p0 + k0 * (1.0 - b0 * self.t0 - v / v0);
        let da = a - self.p0;
        let m = v0 * (1.0 - b0 * self.t0);
        // cp_integral(T) = c0 T + α (T − T_c)²/2 − cp_integral_0
        let q = 0.5 * self.alpha - v0 * b * b / (2.0 * k0);
        // l = c0 − α T_c + m b − v0 da b/K0 − b v, whose last three terms cancel exactly
        // (v = v0 (1 − β0 T0) − v0 da/K0 on the line): c_p extrapolated to 0 K, and the
        // residual's slope r' = l + 2 q T is c_v, positive at every liquid state
        let l = self.c0 - self.alpha * self.t_c;
        let c = 0.5 * self.alpha * self.t_c * self.t_c
            - (self.c0 * self.t0 + 0.5 * self.alpha * (self.t0 - self.t_c).powi(2))
            + m * da
            - v0 * da * da / (2.0 * k0)
            - a * v
            + self.h0
            - u;
        let disc = l * l - 4.0 * q * c;
        if !(disc >= 0.0) || !(l > 0.0) {
            return None;
        }
        let t = -2.0 * c / (l + disc.sqrt());
        // c_v ≤ 0 (a bulk modulus scaled far past the data) has no stable state to give
        if !(t > 0.0) || !t.is_finite() || !(l + 2.0 * q * t > 0.0) {
            return None;
        }
        Some((a + b * t, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hlp32_reference_values() {
        let f = LinearLiquid::builtin("hlp32").unwrap();
        let p0 = 101325.0;
        // PHYSICS.md 3: ρ(40 °C) = 858, ρ(100 °C) = 826 kg/m³; K_T(40 °C) = 1.626e9 Pa (1.5)
        assert!((f.density(p0, 313.15) - 858.06).abs() < 0.05);
        assert!((f.density(p0, 373.15) - 826.34).abs() < 0.01);
        assert!((f.bulk_modulus(p0, 313.15) / 1.626e9 - 1.0).abs() < 1e-3);
        // PHYSICS.md 1.5: throttling 0.47 K per 10 bar, isentropic 0.12 K per 10 bar at 40 °C
        let t = 313.15;
        let dtdp_h = f.enthalpy_pressure_derivative(p0, t) / f.specific_heat(p0, t);
        assert!((dtdp_h * 1e6 - 0.4718).abs() < 1e-3, "{}", dtdp_h * 1e6);
        // V11 pressure factor at 300 bar: 1.79
        let r = f.viscosity(p0 + 3e7, t).unwrap() / f.viscosity(p0, t).unwrap();
        assert!((r - 1.79).abs() < 0.02, "{r}");
    }

    #[test]
    fn viscosity_grid_matches_the_tables_own_form() {
        // the grid against Fluid::viscosity (the table's closed form), at points off the grid
        // (a spacing incommensurate with the grid) from below the service range to above it; the bound is the one
        // the grid is built to (VISCOSITY_GRID_RTOL), so a wrong slope or coefficient fails
        for (name, gridded) in [("hlp32", true), ("mil-prf-83282", true), ("mil-prf-5606", false)] {
            let f = LinearLiquid::builtin(name).unwrap();
            // the piecewise-Walther table of MIL-PRF-5606 has kinks at its points: no grid
            assert_eq!(f.viscosity_grid.is_some(), gridded, "{name}");
            let data = crate::fit::fluids::Fluid::builtin(name).unwrap();
            let p0 = f.p0;
            let mut worst = 0.0f64;
            let mut t = 150.0;
            while t < 560.0 {
                let exact = data.viscosity(t).unwrap();
                worst = worst.max((f.viscosity(p0, t).unwrap() / exact - 1.0).abs());
                // the pressure factor on the grid's ln μ against the closed form's (hlp32)
                let (hi, hi_exact) = (f.viscosity(p0 + 2.5e7, t).unwrap(), {
                    let mut g = f.clone();
                    g.viscosity_grid = None;
                    g.viscosity(p0 + 2.5e7, t).unwrap()
                });
                worst = worst.max((hi / hi_exact - 1.0).abs());
                t += 0.317;
            }
            assert!(
                worst < 2.0 * VISCOSITY_GRID_RTOL,
                "{name}: worst relative error {worst:e}"
            );
        }
    }

    #[test]
    fn inversion_round_trips() {
        for name in ["hlp32", "mil-prf-83282", "mil-prf-5606"] {
            let f = LinearLiquid::builtin(name).unwrap();
            for &(p, t) in &[(1e5, 250.0), (2.5e7, 330.0), (3e5, 400.0)] {
                let v = f.specific_volume(p, t);
                let u = f.internal_energy(p, t);
                let (p1, t1) = f.state_from_volume_energy(v, u, (1e5, 300.0)).unwrap();
                assert!(
                    (p1 - p).abs() < 1e-3 && (t1 - t).abs() < 1e-9,
                    "{name}: {p1} {t1}"
                );
                // the generic 2-D Newton of the trait agrees
                let g = <dyn Fluid>::generic_state(&f, v, u, (p * 1.01, t + 1.0)).unwrap();
                assert!((g.0 - p).abs() < 1e-2 && (g.1 - t).abs() < 1e-8);
                // the closed form and the generic Newton iteration agree to round-off
                // (T to 1e-11 K, ~150 ulp at 400 K; p = a + b T with b = K0 β0 ~ 1e6 Pa/K)
                assert!(
                    (g.1 - t1).abs() < 1e-11 && (g.0 - p1).abs() < 1e-4,
                    "{name}: {g:?} {p1} {t1}"
                );
                // at an imposed pressure, from the energy per unit volume: the closed form
                // round-trips, and agrees with the trait's Newton iteration (both to 1e-10 K)
                let e_v = u / v;
                let t2 = f.temperature_from_volumetric_energy(p, e_v, 300.0).unwrap();
                assert!((t2 - t).abs() < 1e-10, "{name}: {t2} against {t}");
                let g2 = generic_volumetric_temperature(&f, p, e_v, t + 5.0).unwrap();
                assert!((g2 - t2).abs() < 1e-10, "{name}: Newton {g2} against {t2}");
            }
        }
    }

    #[test]
    fn volumetric_inversion_takes_the_stable_root_under_a_large_enthalpy_datum() {
        // r(T) = q T² + l T + c with l < 0 (an enthalpy datum of millions of J/kg makes
        // (p + e_v) v_T outweigh c_p at 0 K) while r' > 0 at the state: the other form of the
        // same root, against the trait's Newton iteration
        let (p, t) = (2e7, 330.0);
        let base = LinearLiquid::builtin("hlp32").unwrap();
        // l is affine in the datum, dl/dh0 = −v_T/v: the datum that puts l at −α T/2
        let l_of = |f: &LinearLiquid| {
            let e_v = f.internal_energy(p, t) / f.specific_volume(p, t);
            f.c0 - f.alpha * f.t_c - (p + e_v) * f.v0 * f.beta0
        };
        let h0 = (l_of(&base) + 0.5 * base.alpha * t) * base.specific_volume(p, t) / (base.v0 * base.beta0);
        let f = base.with_enthalpy_datum(h0);
        assert!(
            l_of(&f) < 0.0,
            "the case must take the second form: l = {}",
            l_of(&f)
        );
        let e_v = f.internal_energy(p, t) / f.specific_volume(p, t);
        let t1 = f.temperature_from_volumetric_energy(p, e_v, 300.0).unwrap();
        assert!((t1 - t).abs() < 1e-8, "{t1}");
        let g = generic_volumetric_temperature(&f, p, e_v, t + 0.5).unwrap();
        assert!((g - t1).abs() < 1e-8, "Newton {g} against {t1}");
    }

    impl dyn Fluid {
        fn generic_state(f: &LinearLiquid, v: f64, u: f64, guess: (f64, f64)) -> Option<(f64, f64)> {
            struct Generic<'a>(&'a LinearLiquid);
            impl std::fmt::Debug for Generic<'_> {
                fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                    write!(f, "generic")
                }
            }
            impl Fluid for Generic<'_> {
                fn name(&self) -> &str {
                    "generic"
                }
                fn specific_volume(&self, p: f64, t: f64) -> f64 {
                    self.0.specific_volume(p, t)
                }
                fn enthalpy(&self, p: f64, t: f64) -> f64 {
                    self.0.enthalpy(p, t)
                }
                fn specific_heat(&self, p: f64, t: f64) -> f64 {
                    self.0.specific_heat(p, t)
                }
                fn enthalpy_pressure_derivative(&self, p: f64, t: f64) -> f64 {
                    self.0.enthalpy_pressure_derivative(p, t)
                }
                fn volume_temperature_derivative(&self, p: f64, t: f64) -> f64 {
                    self.0.volume_temperature_derivative(p, t)
                }
                fn volume_pressure_derivative(&self, p: f64, t: f64) -> f64 {
                    self.0.volume_pressure_derivative(p, t)
                }
                fn viscosity(&self, p: f64, t: f64) -> Option<f64> {
                    self.0.viscosity(p, t)
                }
                fn conductivity(&self, t: f64) -> Option<f64> {
                    self.0.conductivity(t)
                }
                fn vapour_pressure(&self, t: f64) -> f64 {
                    self.0.vapour_pressure(t)
                }
                fn enthalpy_datum(&self) -> f64 {
                    0.0
                }
            }
            Generic(f).state_from_volume_energy(v, u, guess)
        }
    }
}
