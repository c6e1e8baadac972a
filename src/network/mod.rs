//! The system simulator: a lumped thermal-hydraulic network solver (SINDA/FLUINT class) with a
//! component library.
//!
//! - [`fluid`]: the working fluid behind a trait, one equation of state everywhere (PHYSICS.md 1.5).
//! - [`port`]: ports and the sign convention.
//! - [`system`]: nodes (fluid lumps with their own p and T, imposed-pressure lumps, open tanks,
//!   junctions, plenums; diffusion, arithmetic and boundary thermal nodes), the evaluation of
//!   the network and its energy ledger.
//! - [`components`]: one file per component (paths, valves, pumps, cylinder, cooler, ties,
//!   conductors, radiation, convection, heaters).
//! - [`signal`]: inputs and controls (tables, CSV series, duty cycles, PID, thresholds).
//! - [`bdf`]: the stiff variable-order BDF integrator with algebraic equations and quadratures.
//! - [`run`]: steady start, transient with breakpoints and events, outputs and ledger.
//! - [`circuit`]: the TOML circuit format.
//! - [`partition`]: independent subnetworks found in a circuit, run separately and in parallel.
//! - [`sweep`]: parameter studies (grid, one-at-a-time, Monte Carlo) in parallel, tornado plots.
//!
//! ```no_run
//! let mut c = lumpkit::network::circuit::load(std::path::Path::new("examples/network/rc.toml")).unwrap();
//! let r = lumpkit::network::run::run(&mut c.system, &c.run, |_| {});
//! println!("energy residual {:.2e}", r.ledger.energy_residual_relative);
//! ```

pub mod bdf;
pub mod circuit;
pub mod components;
pub mod cycle;
pub mod fluid;
pub mod output;
pub mod partition;
pub mod port;
pub mod run;
pub mod signal;
pub mod static_lu;
pub mod sweep;
pub mod system;
