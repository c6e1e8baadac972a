//! External free convection from a surface node to the surrounding air (PHYSICS.md 2.4),
//! `Q = h A (T_surface − T_air)` out of the surface (W), h at the current temperatures with air
//! properties at the film temperature `(T_s + T_∞)/2` from the PHYSICS.md 2.5 table
//! (Incropera A.4, 1 atm, linear 250–400 K; ideal gas, Sutherland and a power law outside):
//!
//! ```text
//! Ra = g β ΔT L³/(ν α),  β = 1/T_film
//! horizontal cylinder (Churchill–Chu): Nu_D = {0.60 + 0.387 Ra^(1/6) / [1 + (0.559/Pr)^(9/16)]^(8/27)}²
//! vertical plate (Churchill–Chu):      Nu_L = {0.825 + 0.387 Ra^(1/6) / [1 + (0.492/Pr)^(9/16)]^(8/27)}²
//! horizontal plate, hot side up:       Nu = 0.54 Ra^¼ (Ra ≤ 1e7), 0.15 Ra^⅓ above;  L = A/P
//! horizontal plate, hot side down:     Nu = 0.52 Ra^(1/5)
//! ```
//!
//! A forced film (`fixed`) is a constant or scheduled h (W/(m² K)), e.g. the purge gas of
//! PHYSICS.md 6.5.

use super::conductor::port_temperature;
use crate::correlations::cbrt;
use crate::network::bdf::EvalError;
use crate::network::port::Port;
use crate::network::signal::Source;
use crate::network::system::{Component, Ctx};

/// Standard gravity (m/s²).
pub const G: f64 = 9.80665;

/// Air properties at 1 atm: (k W/(m K), ν m²/s, α m²/s, Pr) at `t` (K).
pub fn air_properties(t: f64) -> (f64, f64, f64, f64) {
    // PHYSICS.md 2.5 [S2, Incropera Table A.4]
    const T: [f64; 4] = [250.0, 300.0, 350.0, 400.0];
    const NU: [f64; 4] = [11.44e-6, 15.89e-6, 20.92e-6, 26.41e-6];
    const K: [f64; 4] = [22.3e-3, 26.3e-3, 30.0e-3, 33.8e-3];
    const ALPHA: [f64; 4] = [15.9e-6, 22.5e-6, 29.9e-6, 38.3e-6];
    const PR: [f64; 4] = [0.720, 0.707, 0.700, 0.690];
    if (250.0..=400.0).contains(&t) {
        let i = (((t - 250.0) / 50.0).floor() as usize).min(2);
        let w = (t - T[i]) / 50.0;
        let l = |a: &[f64; 4]| a[i] + w * (a[i + 1] - a[i]);
        return (l(&K), l(&NU), l(&ALPHA), l(&PR));
    }
    let rho = 101325.0 / (287.05 * t);
    // Sutherland, (T/273.15)^1.5 as r √r
    let r = t / 273.15;
    let mu = 1.716e-5 * r * r.sqrt() * 383.55 / (t + 110.4);
    let k = 0.0263 * (t / 300.0).powf(0.87);
    let cp = 1007.0;
    (k, mu / rho, k / (rho * cp), mu * cp / k)
}

/// Geometry of a free-convection surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// Horizontal cylinder of diameter D (m).
    HorizontalCylinder {
        /// D (m).
        diameter_m: f64,
    },
    /// Vertical plate of height L (m).
    VerticalPlate {
        /// L (m).
        height_m: f64,
    },
    /// Horizontal plate, L = A/P (m); `hot_side_up` if the hot surface faces up.
    HorizontalPlate {
        /// L (m).
        length_m: f64,
        /// Hot face up.
        hot_side_up: bool,
    },
}

/// Churchill–Chu's `0.387 Ra^(1/6) / [1 + (c/Pr)^(9/16)]^(8/27)`, as written. (Its powers as
/// chains of roots, √∛Ra and nested square and cube roots, took fewer instructions but made
/// the excavator's 45-minute cycle 10 % slower in wall time: the chained roots' latency.)
fn churchill_chu_term(ra: f64, pr: f64, c: f64) -> f64 {
    0.387 * ra.powf(1.0 / 6.0) / (1.0 + (c / pr).powf(9.0 / 16.0)).powf(8.0 / 27.0)
}

/// Churchill–Chu horizontal cylinder Nusselt number.
pub fn nu_horizontal_cylinder(ra: f64, pr: f64) -> f64 {
    let x = 0.60 + churchill_chu_term(ra, pr, 0.559);
    x * x
}

/// Churchill–Chu vertical plate Nusselt number.
pub fn nu_vertical_plate(ra: f64, pr: f64) -> f64 {
    let x = 0.825 + churchill_chu_term(ra, pr, 0.492);
    x * x
}

/// Free-convection h (W/(m² K)) of `surface` at T_s, T_∞.
pub fn free_convection_h(surface: Surface, t_s: f64, t_inf: f64) -> f64 {
    let t_film = 0.5 * (t_s + t_inf);
    let (k, nu, alpha, pr) = air_properties(t_film);
    let dt = (t_s - t_inf).abs().max(1e-6);
    let l = match surface {
        Surface::HorizontalCylinder { diameter_m } => diameter_m,
        Surface::VerticalPlate { height_m } => height_m,
        Surface::HorizontalPlate { length_m, .. } => length_m,
    };
    let ra = G * dt / t_film * l * l * l / (nu * alpha);
    let nusselt = match surface {
        Surface::HorizontalCylinder { .. } => nu_horizontal_cylinder(ra, pr),
        Surface::VerticalPlate { .. } => nu_vertical_plate(ra, pr),
        Surface::HorizontalPlate { hot_side_up, .. } => {
            // hot side up (or cold side down) rises freely; the other way is the weak branch
            if hot_side_up == (t_s > t_inf) {
                if ra <= 1e7 {
                    0.54 * ra.sqrt().sqrt()
                } else {
                    0.15 * cbrt(ra)
                }
            } else {
                0.52 * ra.powf(0.2)
            }
        }
    };
    nusselt * k / l
}

/// How h is found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConvectionLaw {
    /// Free convection on this surface.
    Free(Surface),
    /// Given h (W/(m² K)).
    Fixed(Source),
}

/// An external convection conductor from `surface` (node or lump) to `air` (usually a boundary).
#[derive(Debug, Clone)]
pub struct Convection {
    /// Name.
    pub name: String,
    /// The wall.
    pub surface: Port,
    /// The air.
    pub air: Port,
    /// Area (m²), fixed or a signal (a moving chamber's outer surface).
    pub area_m2: Source,
    /// h law.
    pub law: ConvectionLaw,
}

impl Component for Convection {
    fn name(&self) -> &str {
        &self.name
    }
    fn ports(&self) -> Vec<Port> {
        vec![self.surface, self.air]
    }
    fn signals(&self) -> Vec<usize> {
        match self.law {
            ConvectionLaw::Fixed(s) => super::signal_list(&[s, self.area_m2]),
            ConvectionLaw::Free(_) => super::signal_list(&[self.area_m2]),
        }
    }
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError> {
        let (ts, ta) = (
            port_temperature(ctx, self.surface),
            port_temperature(ctx, self.air),
        );
        let h = match self.law {
            ConvectionLaw::Free(s) => free_convection_h(s, ts, ta),
            ConvectionLaw::Fixed(s) => super::value(s, ctx.signals),
        };
        let q = h * super::value(self.area_m2, ctx.signals) * (ts - ta);
        ctx.heat(self.surface, self.air, q);
        ctx.output(&[q, h]);
        Ok(())
    }
    fn outputs(&self) -> Vec<String> {
        vec!["heat_w".into(), "h_w_per_m2_k".into()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_thirds_power_is_the_cube_root_squared() {
        // x^(2/3) of the duct correlations as the fast cube root squared, against powf
        // (2.0 / 3.0 is 2/3 - 3.7e-17, so powf itself is off by 3.7e-17 ln x: 1.1e-15 at 1e13)
        for x in [1e-2, 0.69, 3.7, 1e4, 2.63e9 * 0.69, 1e13] {
            let p = crate::correlations::pow_two_thirds(x);
            assert!((p / x.powf(2.0 / 3.0) - 1.0).abs() < 4e-15, "{x}");
        }
    }

    #[test]
    fn v8_churchill_chu_golden_values() {
        // PHYSICS.md V8 (verified against the `ht` library): Pr 0.69, Gr 2.63e9, 1e-6 relative
        let ra = 2.63e9 * 0.69;
        assert!((nu_horizontal_cylinder(ra, 0.69) / 139.134940 - 1.0).abs() < 1e-6);
        assert!((nu_vertical_plate(ra, 0.69) / 147.161852 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn v10_free_convection_example() {
        // PHYSICS.md V10 / 2.5 worked example: D = L = 0.15 m, 330 K in 300 K air, lateral area:
        // h = 4.7067 W/(m² K); with h_rad(ε = 0.2) R3 = 2.3087 K/W (0.5 % with the 2.5 table)
        let h = free_convection_h(Surface::HorizontalCylinder { diameter_m: 0.15 }, 330.0, 300.0);
        assert!((h / 4.7067 - 1.0).abs() < 5e-3, "{h}");
        let a = std::f64::consts::PI * 0.15 * 0.15;
        let hr = super::super::radiation::radiation_coefficient(0.2, 330.0, 300.0);
        let r3 = 1.0 / ((h + hr) * a);
        assert!((r3 / 2.3087 - 1.0).abs() < 5e-3, "{r3}");
    }
}
