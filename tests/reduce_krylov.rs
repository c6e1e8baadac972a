//! The reduction's Krylov transient (`src/reduce/krylov.rs`) against exact answers: a slab with
//! a film on one face (the plane-wall series with Biot number 1), Crank–Nicolson converging to
//! it at second order in time on the same mesh, and the energy ledger of the reduced model.

mod common;

use common::box_mesh;
use lumpkit::fem::linsolve::LinearSettings;
use lumpkit::fem::{Discretization, NoProgress};
use lumpkit::materials::Material;
use lumpkit::reduce::network::Input;
use lumpkit::reduce::response::{graded_stretches, stretch_times, Body, TerminalSetup};
use std::cell::Cell;
use std::f64::consts::PI;

// Slab 0 <= x <= L = 0.1 m, k = 10 W/(m K), rho c = 1e6 J/(m3 K) (alpha = 1e-5 m2/s,
// L^2/alpha = 1000 s), a film h = 100 W/(m2 K) on x = 0 (Bi = hL/k = 1), all else adiabatic.
const L: f64 = 0.1;
const K: f64 = 10.0;
const RHO_C: f64 = 1e6;
const H: f64 = 100.0;
const AREA: f64 = 0.01 * 0.01;

/// Plane wall with convection on one face and an insulated back, fluid stepped by 1 K
/// (Incropera, Fundamentals of Heat and Mass Transfer, 6th ed., Eqs 5.40-5.49):
/// `E/E_inf = 1 - sum_n C_n sin(b_n)/b_n exp(-b_n^2 Fo)`, `C_n = 4 sin b_n/(2 b_n + sin 2 b_n)`,
/// `b_n tan b_n = Bi`, `Fo = alpha t / L^2`, `E_inf = rho c L A`.
fn series_energy(t: f64) -> f64 {
    let bi = H * L / K;
    let fo = K / RHO_C * t / (L * L);
    let mut s = 0.0;
    for n in 0..400 {
        // root of b tan b = Bi in (n pi, n pi + pi/2), by bisection
        let (mut lo, mut hi) = (n as f64 * PI + 1e-12, n as f64 * PI + PI / 2.0 - 1e-12);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid * mid.tan() > bi {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let b = 0.5 * (lo + hi);
        let c = 4.0 * b.sin() / (2.0 * b + (2.0 * b).sin());
        s += c * b.sin() / b * (-b * b * fo).exp();
    }
    RHO_C * L * AREA * (1.0 - s)
}

fn body(mesh: &lumpkit::mesh::Mesh) -> Body<'_> {
    let g = mesh.surface_groups.iter().position(|g| g.name == "x0").unwrap();
    Body {
        disc: Discretization::new(mesh),
        materials: vec![Material::constant("slab", K, 1000.0, RHO_C / 1000.0)],
        terminals: vec![TerminalSetup {
            name: "x0".into(),
            group: g,
            h_w_per_m2_k: H,
        }],
        linear: LinearSettings::default(),
        reference_temperature_k: 300.0,
        numeric_factorizations: Cell::new(0),
    }
}

#[test]
fn krylov_transient_of_a_filmed_slab_matches_the_series_and_crank_nicolson_converges_to_it() {
    let mesh = box_mesh([40, 1, 1], [L, 0.01, 0.01]);
    let b = body(&mesh);
    let step = Input::step(1, 0, 1.0, "step");
    let fluid = b.fluid_matrix(&[H]).unwrap().0;
    let t_end = 5000.0;
    let stretches = |n| graded_stretches(t_end, n);
    let krylov = |times: &[f64]| {
        b.transient_krylov(
            std::slice::from_ref(&step),
            &[H],
            &fluid,
            times,
            None,
            &mut NoProgress,
        )
        .unwrap()
    };
    let times = stretch_times(&stretches(30));
    let kr = krylov(&times);
    // E(t) = ∫(q − q⁰) dt is the stored heat minus what the quasi-steady (c = 0) response
    // passes; with one terminal q⁰ = 0 (the fluid matrix of a single film is zero), so E is
    // the heat absorbed, against the series
    assert!(
        fluid[0][0].abs() < 1e-9 * H * AREA,
        "one terminal: no steady flow, {}",
        fluid[0][0]
    );
    let e_inf = RHO_C * L * AREA;
    let mut worst: f64 = 0.0;
    for (k, &t) in times.iter().enumerate() {
        if t < 0.01 * t_end {
            continue;
        }
        worst = worst.max((kr.absorbed_j[0][0][k] - series_energy(t)).abs() / e_inf);
    }
    // 40 linear elements: the spatial error of the consistent-mass FEM (measured 1.3e-5 of
    // E_inf from t = 50 s on); the projection adds nothing visible (its estimate: 5e-8)
    assert!(worst < 5e-5, "Krylov vs series: {worst:e} of E_inf");
    // the reduced model keeps the FEM ledger: stored energy = heat in, to round-off (2e-10)
    assert!(
        kr.energy_residual_relative < 1e-8,
        "{}",
        kr.energy_residual_relative
    );
    let est = kr.reduction_error_estimate.unwrap();
    assert!(est < 1e-6, "projection error estimate {est:e}");
    // Crank–Nicolson on the same mesh converges to it at second order in time: measured
    // 1.0e-3, 2.6e-4, 6.5e-5 of E_inf at 15, 30, 60 steps a decade (orders 2.00, 2.00), so the
    // Krylov result is the time-exact FEM response and CN's 30 steps err by 2.6e-4
    let cn_error = |n: usize| -> f64 {
        let s = stretches(n);
        let cn = b
            .transient(std::slice::from_ref(&step), &[H], &fluid, &s, &mut NoProgress)
            .unwrap();
        let kr = krylov(&stretch_times(&s));
        cn.absorbed_j[0][0]
            .iter()
            .zip(&kr.absorbed_j[0][0])
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
            / e_inf
    };
    let (e15, e30, e60) = (cn_error(15), cn_error(30), cn_error(60));
    let (p1, p2) = ((e15 / e30).log2(), (e30 / e60).log2());
    assert!(
        p1 > 1.7 && p2 > 1.7,
        "observed orders {p1:.2} {p2:.2} ({e15:e} {e30:e} {e60:e})"
    );
    assert!(e60 < 1e-4, "{e60:e}");
}
