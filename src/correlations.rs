//! Heat-transfer correlations, as named choices (PHYSICS.md 2.3, internal forced convection on
//! the oil side). Dimensionless in, dimensionless out; properties are the caller's, at the bulk
//! temperature.
//!
//! - Laminar (Re < 2300), thermal entry with uniform wall temperature, Hausen:
//!   `Nu = 3.66 + 0.0668 Gz / (1 + 0.04 Gz^(2/3))`, `Gz = Re Pr D_h / L`.
//! - Turbulent (Re ≥ 1e4), Gnielinski with the Petukhov friction factor (Darcy)
//!   `f = (0.790 ln Re − 1.64)^−2` and the short-duct factor `1 + (D_h/L)^(2/3)`:
//!   `Nu = (f/8)(Re − 1000) Pr / (1 + 12.7 (f/8)^½ (Pr^⅔ − 1)) · (1 + (D_h/L)^⅔)`;
//!   validity 3000 ≤ Re ≤ 5e6, 0.5 ≤ Pr ≤ 2000 [S1 ht `turbulent_Gnielinski`, S2].
//! - Transition (2300 < Re < 1e4): `Nu = (1 − γ) Nu_lam(2300) + γ Nu_turb(1e4)`,
//!   `γ = (Re − 2300)/(1e4 − 2300)` (Gnielinski 1995).
//! - Dittus–Boelter `Nu = 0.023 Re^0.8 Pr^n` as the alternative (Re ≥ 1e4, 0.6 ≤ Pr ≤ 160).

/// ∛x within 2 ulp (1 ulp measured by the test below) in about 25 floating-point operations,
/// against `f64::cbrt`, which on this toolchain is compiler-builtins' correctly rounded
/// software routine (about 150 instructions a call in callgrind, more than glibc's `pow`);
/// the film correlations take cube roots at every evaluation of
/// every duct tie and free-convection surface. A guess from the exponent bits (within 3.2 %),
/// three Halley steps (cubic convergence: 3e-5, 4e-14, round-off) and a Newton correction
/// whose own rounding is a fraction of an ulp. Zero, infinities and NaN go to `f64::cbrt`.
pub fn cbrt(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x.cbrt();
    }
    let a = x.abs();
    // subnormals scaled by 2^54 (∛ by 2^18) so the bit guess sees a normal exponent
    let (a, unscale) = if a < f64::MIN_POSITIVE {
        (a * f64::from_bits(0x4350_0000_0000_0000), 1.0 / 262_144.0)
    } else {
        (a, 1.0)
    };
    let mut y = f64::from_bits(a.to_bits() / 3 + 0x2A9F_7893_782D_A1CE);
    for _ in 0..3 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * a) / (2.0 * y3 + a);
    }
    y += (a / (y * y) - y) / 3.0;
    (y * unscale).copysign(x)
}

/// `x^(2/3)` as `∛x²` (within 4e-15 of `powf`, tested in the convection tests).
pub fn pow_two_thirds(x: f64) -> f64 {
    let c = cbrt(x);
    c * c
}

/// Petukhov friction factor (Darcy), smooth tube.
pub fn petukhov_friction_factor(re: f64) -> f64 {
    (0.790 * re.ln() - 1.64).powi(-2)
}

/// Gnielinski Nusselt number for a Darcy friction factor `f` (fully developed: `d_over_l = 0`).
pub fn gnielinski_nusselt(re: f64, pr: f64, f: f64, d_over_l: f64) -> f64 {
    let f8 = f / 8.0;
    f8 * (re - 1000.0) * pr / (1.0 + 12.7 * f8.sqrt() * (pow_two_thirds(pr) - 1.0))
        * (1.0 + pow_two_thirds(d_over_l))
}

/// Hausen laminar thermal-entry Nusselt number (uniform wall temperature), `gz = Re Pr D/L`.
pub fn hausen_nusselt(gz: f64) -> f64 {
    3.66 + 0.0668 * gz / (1.0 + 0.04 * pow_two_thirds(gz))
}

/// Dittus–Boelter, `n` = 0.4 when the fluid is heated, 0.3 when cooled.
pub fn dittus_boelter_nusselt(re: f64, pr: f64, n: f64) -> f64 {
    0.023 * re.powf(0.8) * pr.powf(n)
}

/// Flow regime of [`duct_nusselt`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Regime {
    /// Re < 2300: Hausen.
    Laminar,
    /// 2300 ≤ Re < 1e4: blend.
    Transition,
    /// Re ≥ 1e4: Gnielinski.
    Turbulent,
}

/// Mean Nusselt number of a short duct of `d_over_l = D_h / L` (PHYSICS.md 2.3 defaults:
/// Hausen laminar entry, Gnielinski turbulent with the short-duct factor, linear blend between).
pub fn duct_nusselt(re: f64, pr: f64, d_over_l: f64) -> (f64, Regime) {
    let laminar = |re: f64| hausen_nusselt(re * pr * d_over_l);
    let turbulent = |re: f64| gnielinski_nusselt(re, pr, petukhov_friction_factor(re), d_over_l);
    if re < 2300.0 {
        (laminar(re), Regime::Laminar)
    } else if re < 1e4 {
        let g = (re - 2300.0) / (1e4 - 2300.0);
        (
            (1.0 - g) * laminar(2300.0) + g * turbulent(1e4),
            Regime::Transition,
        )
    } else {
        (turbulent(re), Regime::Turbulent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast cube root against `f64::cbrt` (correctly rounded) to 2 ulp, over the whole
    /// range of doubles (subnormals, huge values, negatives) and the special values.
    #[test]
    fn cbrt_is_the_cube_root_to_two_ulp() {
        let mut rng = crate::rng::SplitMix64(11);
        let mut worst = 0.0f64;
        for k in 0..200_000 {
            // log-uniform over 1e-320 .. 1e308, both signs
            let x = 10f64.powf(-320.0 + 628.0 * rng.uniform()) * if k % 2 == 0 { 1.0 } else { -1.0 };
            let (fast, exact) = (cbrt(x), x.cbrt());
            let ulp = (exact.abs().next_up() - exact.abs()).max(f64::from_bits(1));
            worst = worst.max((fast - exact).abs() / ulp);
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        for x in [1.0, 8.0, 27.0, -64.0, 1e-300, 3.0] {
            assert!(
                (cbrt(x) - x.cbrt()).abs() <= 2.0 * f64::EPSILON * x.cbrt().abs(),
                "{x}"
            );
        }
        assert_eq!(cbrt(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(cbrt(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(cbrt(f64::INFINITY), f64::INFINITY);
        assert_eq!(cbrt(f64::NEG_INFINITY), f64::NEG_INFINITY);
        assert!(cbrt(f64::NAN).is_nan());
    }

    /// PHYSICS.md V8 (verified against the `ht` Python library): Gnielinski at Re 1e5, Pr 1.2,
    /// f_D 0.0185 = 254.626827; with the Petukhov f, 247.885996; Dittus–Boelter n = 0.4,
    /// 247.400364; tolerance 1e-6 relative.
    #[test]
    fn v8_golden_values() {
        let rel = |a: f64, b: f64| (a / b - 1.0).abs();
        assert!(rel(gnielinski_nusselt(1e5, 1.2, 0.0185, 0.0), 254.626827) < 1e-6);
        let f = petukhov_friction_factor(1e5);
        assert!(rel(gnielinski_nusselt(1e5, 1.2, f, 0.0), 247.885996) < 1e-6);
        assert!(rel(dittus_boelter_nusselt(1e5, 1.2, 0.4), 247.400364) < 1e-6);
    }

    #[test]
    fn duct_regimes_join_and_limit() {
        // Long laminar duct: the fully developed 3.66; the blend is continuous at both ends.
        assert!((duct_nusselt(100.0, 10.0, 1e-9).0 - 3.66).abs() < 1e-6);
        let d = 0.1;
        let below = duct_nusselt(2299.999, 50.0, d).0;
        let above = duct_nusselt(2300.0, 50.0, d).0;
        assert!((below / above - 1.0).abs() < 1e-6);
        let below = duct_nusselt(9999.999, 50.0, d).0;
        let above = duct_nusselt(1e4, 50.0, d).0;
        assert!((below / above - 1.0).abs() < 1e-6);
        assert_eq!(duct_nusselt(5000.0, 50.0, d).1, Regime::Transition);
    }
}
