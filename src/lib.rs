//! # lumpkit
//!
//! Reduce FEM, CFD and test data to lumped thermal parameters, and run thermal-hydraulic
//! circuits with them.
//!
//! The modules follow the pipeline a user runs:
//! - [`mesh`]: Gmsh tetrahedral meshes with named physical groups ([`mesh::Mesh`]).
//! - [`materials`]: solid properties, constants or tables in temperature ([`materials::Library`]).
//! - [`fem`]: P1 heat conduction, steady and transient, with heat flow per surface group
//!   ([`fem::Problem`], [`fem::solve_steady`], [`fem::solve_transient`]).
//! - [`fit`]: `lumpkit fit`, lumped parameters from CSV transients (case-drain law, single-lump
//!   effective mass and tie, cooler regression) with 95 % intervals.
//! - [`network`]: `lumpkit simulate`, the lumped thermal-hydraulic network simulator and its
//!   component library, with the TOML circuit format.
//! - [`spec`]: the TOML specification of a `lumpkit solve` case.
//! - [`pipeline`]: the `lumpkit pipeline` job: its steps, results and report.
//! - [`units`]: unit parsing at the edges (SI inside).
//! - [`io`], [`plot`]: file formats and plots, kept at the edges; [`rng`]: the seeded generator.
//!
//! Sign convention, once for the whole crate: a heat flow is positive **into** the body or
//! control volume it belongs to (PHYSICS.md 0.3, 7.1).

// Index loops over nodes and tets read like the equations they implement.
#![allow(clippy::needless_range_loop)]
// `!(x > 0.0)` is deliberate: it rejects NaN along with non-positive values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod correlations;
pub mod fem;
pub mod fit;
pub mod io;
pub mod linalg;
pub mod lumpfile;
pub mod materials;
pub mod mesh;
pub mod network;
pub mod optim;
pub mod pipeline;
pub mod plot;
pub mod reduce;
pub mod rng;
pub mod spec;
pub mod units;

/// The lumpkit version, recorded in every output file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
