//! FEM heat conduction on linear tetrahedra: assembly, boundary conditions, steady and
//! transient solves, and heat flow through every surface group from the assembled residual.
//!
//! The equation, per unit volume, is `ρ c ∂T/∂t = ∇·(k ∇T)`; in Galerkin form with P1
//! elements `M dT/dt + (K + H) T = f`, where `K` is conduction, `H` the convective films
//! (`∫ h N_i N_j dA`), `M` the consistent capacity matrix and `f` the film and flux loads.
//!
//! **Sign convention (one, everywhere; PHYSICS.md 7.1):** the heat flow `Q` of a surface group
//! is the heat flowing *into the body* through that surface (W). For a fixed-temperature group
//! it is the sum of the consistent nodal reactions `r = A T − b` over the group's nodes; for a
//! film it is `Σ h A (T_fluid − T̄_triangle)`; for a flux it is `q A`. These add up, with the
//! stored energy, to zero to round-off: every run reports that residual.
//!
//! ```no_run
//! use lumpkit::fem::{Problem, SurfaceCondition, TimeFunction, solve_steady, SteadyOptions};
//! # let mesh: lumpkit::mesh::Mesh = unimplemented!();
//! let mut p = Problem::new(&mesh, vec![lumpkit::materials::Material::constant("steel", 43.0, 7854.0, 434.0)]);
//! p.set(&mesh.surface_group("inner").unwrap(), SurfaceCondition::temperature(400.0));
//! let r = solve_steady(&p, &SteadyOptions::default()).unwrap();
//! ```

pub mod amg;
pub mod linsolve;
pub mod ordering;
mod solve;

pub use linsolve::{LinearSettings, LinearSolverChoice, Pattern, SolverStats};
pub use solve::{
    solve_steady, solve_steady_on, solve_transient, solve_transient_on, Initial, NoProgress, Progress,
    Scheme, SteadyOptions, SteadyResult, Stretch, TransientOptions, TransientResult,
};

use crate::materials::Material;
use crate::mesh::{tet_signed_volume, tri_area, Mesh};
use std::sync::Arc;

/// A scalar function of time: constant or a piecewise-linear table (held beyond its ends).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum TimeFunction {
    /// Constant value.
    Constant(f64),
    /// Table of (time s, value), times strictly increasing.
    Table {
        /// times (s)
        t_s: Vec<f64>,
        /// values (SI)
        value: Vec<f64>,
    },
}

impl TimeFunction {
    /// Value at time `t` (s).
    pub fn at(&self, t: f64) -> f64 {
        match self {
            TimeFunction::Constant(v) => *v,
            TimeFunction::Table { t_s, value } => {
                let n = t_s.len();
                if t <= t_s[0] {
                    return value[0];
                }
                if t >= t_s[n - 1] {
                    return value[n - 1];
                }
                let i = t_s.partition_point(|&x| x <= t).saturating_sub(1).min(n - 2);
                let w = (t - t_s[i]) / (t_s[i + 1] - t_s[i]);
                value[i] + w * (value[i + 1] - value[i])
            }
        }
    }
    /// True for a constant (or a table with one value).
    pub fn is_constant(&self) -> bool {
        match self {
            TimeFunction::Constant(_) => true,
            TimeFunction::Table { value, .. } => value.windows(2).all(|w| w[0] == w[1]),
        }
    }
}

/// Condition on one surface group.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub enum SurfaceCondition {
    /// No heat flow (the natural condition).
    #[default]
    Adiabatic,
    /// Fixed wall temperature (K).
    Temperature {
        /// wall temperature (K)
        temperature_k: TimeFunction,
    },
    /// Convective film to a fluid.
    Convection {
        /// film coefficient (W/(m2 K))
        h_w_per_m2_k: TimeFunction,
        /// fluid temperature (K)
        fluid_temperature_k: TimeFunction,
    },
    /// Imposed heat flux into the body (W/m2).
    HeatFlux {
        /// flux into the body (W/m2)
        heat_flux_w_per_m2: TimeFunction,
    },
}

impl SurfaceCondition {
    /// Constant wall temperature.
    pub fn temperature(t_k: f64) -> Self {
        Self::Temperature {
            temperature_k: TimeFunction::Constant(t_k),
        }
    }
    /// Constant film.
    pub fn convection(h: f64, fluid_k: f64) -> Self {
        Self::Convection {
            h_w_per_m2_k: TimeFunction::Constant(h),
            fluid_temperature_k: TimeFunction::Constant(fluid_k),
        }
    }
    /// Constant flux into the body.
    pub fn heat_flux(q: f64) -> Self {
        Self::HeatFlux {
            heat_flux_w_per_m2: TimeFunction::Constant(q),
        }
    }
    pub(crate) fn kind(&self) -> u8 {
        match self {
            Self::Adiabatic => 0,
            Self::Temperature { .. } => 1,
            Self::Convection { .. } => 2,
            Self::HeatFlux { .. } => 3,
        }
    }
    /// Short name for reports.
    pub fn kind_name(&self) -> &'static str {
        ["adiabatic", "temperature", "convection", "heat-flux"][self.kind() as usize]
    }
}

/// One load case: a condition per surface group (indexed like `mesh.surface_groups`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LoadCase {
    /// Name for reports.
    pub name: String,
    /// Condition per surface group.
    pub conditions: Vec<SurfaceCondition>,
}

/// A conduction problem: a mesh, a material per volume group, and one or more load cases
/// solved together. All cases must share which groups are fixed-temperature and the films'
/// `h`, so they share one matrix (many right-hand sides at once).
#[derive(Debug, Clone)]
pub struct Problem<'m> {
    /// The mesh.
    pub mesh: &'m Mesh,
    /// Material per volume group.
    pub materials: Vec<Material>,
    /// Load cases.
    pub cases: Vec<LoadCase>,
}

/// Errors of FEM solves.
#[derive(Debug, thiserror::Error)]
pub enum FemError {
    /// Load cases that cannot share a matrix.
    #[error("load cases '{a}' and '{b}' differ on surface group '{group}' in {what}; cases solved together must share fixed-temperature groups and film coefficients")]
    IncompatibleCases {
        /// case a
        a: String,
        /// case b
        b: String,
        /// group
        group: String,
        /// what differs
        what: &'static str,
    },
    /// No material for a volume group.
    #[error("{0} materials given for {1} volume groups")]
    MaterialCount(usize, usize),
    /// Linear solver failure.
    #[error(transparent)]
    Linear(#[from] linsolve::LinearError),
    /// Picard iteration on temperature-dependent properties did not converge.
    #[error("temperature-dependent properties: Picard iteration did not converge in {iterations} iterations at t = {time_s} s (last change {change_k:.3e} K, tolerance {tolerance_k:.1e} K)")]
    PicardNotConverged {
        /// iterations
        iterations: usize,
        /// time
        time_s: f64,
        /// last change
        change_k: f64,
        /// tolerance
        tolerance_k: f64,
    },
    /// A bad option.
    #[error("{0}")]
    Options(String),
    /// No condition fixes the temperature level of a steady problem.
    #[error("the steady problem has no fixed-temperature or film condition: its temperature level is undetermined (add one, or solve a transient)")]
    Singular,
}

impl<'m> Problem<'m> {
    /// A problem with one adiabatic load case.
    pub fn new(mesh: &'m Mesh, materials: Vec<Material>) -> Self {
        let conditions = vec![SurfaceCondition::Adiabatic; mesh.surface_groups.len()];
        Self {
            mesh,
            materials,
            cases: vec![LoadCase {
                name: "case".into(),
                conditions,
            }],
        }
    }
    /// Set the condition of group `g` in every case.
    pub fn set(&mut self, g: &usize, c: SurfaceCondition) {
        for case in &mut self.cases {
            case.conditions[*g] = c.clone();
        }
    }
    /// Check that the cases can share one matrix.
    pub fn check(&self) -> Result<(), FemError> {
        if self.materials.len() != self.mesh.volume_groups.len() {
            return Err(FemError::MaterialCount(
                self.materials.len(),
                self.mesh.volume_groups.len(),
            ));
        }
        let first = &self.cases[0];
        for c in &self.cases[1..] {
            for (g, (x, y)) in first.conditions.iter().zip(&c.conditions).enumerate() {
                let group = self.mesh.surface_groups[g].name.clone();
                if (x.kind() == 1) != (y.kind() == 1) {
                    return Err(FemError::IncompatibleCases {
                        a: first.name.clone(),
                        b: c.name.clone(),
                        group,
                        what: "being fixed-temperature",
                    });
                }
                let hx = match x {
                    SurfaceCondition::Convection { h_w_per_m2_k, .. } => Some(h_w_per_m2_k),
                    _ => None,
                };
                let hy = match y {
                    SurfaceCondition::Convection { h_w_per_m2_k, .. } => Some(h_w_per_m2_k),
                    _ => None,
                };
                if hx != hy {
                    return Err(FemError::IncompatibleCases {
                        a: first.name.clone(),
                        b: c.name.clone(),
                        group,
                        what: "film coefficient",
                    });
                }
            }
        }
        Ok(())
    }
    /// True when any material property depends on temperature.
    pub fn is_nonlinear(&self) -> bool {
        self.materials.iter().any(|m| m.is_temperature_dependent())
    }
}

/// Mesh-level precomputation shared by every solve on a mesh: the sparsity pattern, and the
/// triangles, nodes and areas of every surface group.
pub struct Discretization<'m> {
    /// The mesh.
    pub mesh: &'m Mesh,
    /// Node-to-node pattern of the conduction matrix.
    pub pattern: Arc<Pattern>,
    /// Triangles of each surface group.
    pub tris_by_group: Vec<Vec<usize>>,
    /// Sorted nodes of each surface group.
    pub nodes_by_group: Vec<Vec<u32>>,
    /// Area of each surface group (m2).
    pub group_area_m2: Vec<f64>,
    /// Volume of each tet (m3).
    pub tet_volume_m3: Vec<f64>,
}

impl<'m> Discretization<'m> {
    /// Build the pattern and group tables.
    pub fn new(mesh: &'m Mesh) -> Self {
        let pattern = Arc::new(build_pattern(mesh));
        let tris_by_group = mesh.triangles_by_group();
        let nodes_by_group = mesh.nodes_by_group();
        let group_area_m2 = tris_by_group
            .iter()
            .map(|l| l.iter().map(|&f| tri_area(&mesh.tri_points(f))).sum())
            .collect();
        let tet_volume_m3 = (0..mesh.tets.len())
            .map(|e| tet_signed_volume(&mesh.tet_points(e)))
            .collect();
        Self {
            mesh,
            pattern,
            tris_by_group,
            nodes_by_group,
            group_area_m2,
            tet_volume_m3,
        }
    }

    /// Add `K` for conductivity `k[e]` per tet into `values`.
    pub fn add_stiffness(&self, k: &[f64], values: &mut [f64]) {
        let p = &self.pattern;
        for (e, t) in self.mesh.tets.iter().enumerate() {
            let (g, v) = tet_gradients(&self.mesh.tet_points(e));
            let kv = k[e] * v;
            for a in 0..4 {
                let col = t[a] as usize;
                for b in 0..4 {
                    let row = t[b] as usize;
                    let d = g[a][0] * g[b][0] + g[a][1] * g[b][1] + g[a][2] * g[b][2];
                    values[p.position(row, col)] += kv * d;
                }
            }
        }
    }

    /// Add the consistent capacity matrix for `rho_c[e]` (J/(m3 K)) per tet, times `scale`.
    pub fn add_mass(&self, rho_c: &[f64], scale: f64, values: &mut [f64]) {
        let p = &self.pattern;
        for (e, t) in self.mesh.tets.iter().enumerate() {
            let m = rho_c[e] * self.tet_volume_m3[e] / 20.0 * scale;
            for a in 0..4 {
                let col = t[a] as usize;
                for b in 0..4 {
                    let row = t[b] as usize;
                    values[p.position(row, col)] += if a == b { 2.0 * m } else { m };
                }
            }
        }
    }

    /// Add the film matrix `∫ h N_i N_j dA` of group `g` with coefficient `h`.
    pub fn add_film(&self, g: usize, h: f64, values: &mut [f64]) {
        let p = &self.pattern;
        for &f in &self.tris_by_group[g] {
            let t = self.mesh.tris[f];
            let m = h * tri_area(&self.mesh.tri_points(f)) / 12.0;
            for a in 0..3 {
                let col = t[a] as usize;
                for b in 0..3 {
                    let row = t[b] as usize;
                    values[p.position(row, col)] += if a == b { 2.0 * m } else { m };
                }
            }
        }
    }

    /// Add the uniform surface load `∫ w N_i dA` of group `g` (w = h T_fluid or q) to `rhs`.
    pub fn add_surface_load(&self, g: usize, w: f64, rhs: &mut [f64]) {
        for &f in &self.tris_by_group[g] {
            let t = self.mesh.tris[f];
            let share = w * tri_area(&self.mesh.tri_points(f)) / 3.0;
            for &n in &t {
                rhs[n as usize] += share;
            }
        }
    }

    /// Heat into the body through film group `g`: `Σ h A (T_fluid − T̄)` (W).
    pub fn film_heat(&self, g: usize, h: f64, fluid_k: f64, u: &[f64]) -> f64 {
        let mut q = 0.0;
        for &f in &self.tris_by_group[g] {
            let t = self.mesh.tris[f];
            let mean = (u[t[0] as usize] + u[t[1] as usize] + u[t[2] as usize]) / 3.0;
            q += h * tri_area(&self.mesh.tri_points(f)) * (fluid_k - mean);
        }
        q
    }

    /// Mean temperature of each tet.
    pub fn tet_means(&self, u: &[f64]) -> Vec<f64> {
        self.mesh
            .tets
            .iter()
            .map(|t| 0.25 * (u[t[0] as usize] + u[t[1] as usize] + u[t[2] as usize] + u[t[3] as usize]))
            .collect()
    }

    /// Heat flux vector `−k ∇T` per tet (W/m2), for output.
    pub fn heat_flux(&self, k: &[f64], u: &[f64]) -> Vec<[f64; 3]> {
        self.mesh
            .tets
            .iter()
            .enumerate()
            .map(|(e, t)| {
                let (g, _) = tet_gradients(&self.mesh.tet_points(e));
                let mut q = [0.0; 3];
                for a in 0..4 {
                    for d in 0..3 {
                        q[d] -= k[e] * g[a][d] * u[t[a] as usize];
                    }
                }
                q
            })
            .collect()
    }
}

/// Gradients of the four barycentric functions and the volume of a tet.
pub fn tet_gradients(p: &[[f64; 3]; 4]) -> ([[f64; 3]; 4], f64) {
    let a = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
    let b = [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]];
    let c = [p[3][0] - p[0][0], p[3][1] - p[0][1], p[3][2] - p[0][2]];
    let bc = crate::mesh::cross(b, c);
    let ca = crate::mesh::cross(c, a);
    let ab = crate::mesh::cross(a, b);
    let det = crate::mesh::dot(a, bc);
    let inv = 1.0 / det;
    let g1 = [bc[0] * inv, bc[1] * inv, bc[2] * inv];
    let g2 = [ca[0] * inv, ca[1] * inv, ca[2] * inv];
    let g3 = [ab[0] * inv, ab[1] * inv, ab[2] * inv];
    let g0 = [
        -(g1[0] + g2[0] + g3[0]),
        -(g1[1] + g2[1] + g3[1]),
        -(g1[2] + g2[2] + g3[2]),
    ];
    ([g0, g1, g2, g3], det / 6.0)
}

/// Node-to-node pattern from tet connectivity (surface triangles are tet faces).
pub fn build_pattern(mesh: &Mesh) -> Pattern {
    let n = mesh.nodes.len();
    // Count neighbours with a two-pass CSR build, then sort and deduplicate per column.
    let mut count = vec![0usize; n + 1];
    for t in &mesh.tets {
        for &a in t {
            count[a as usize + 1] += 4;
        }
    }
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let mut fill = count.clone();
    let mut idx = vec![0u32; count[n]];
    for t in &mesh.tets {
        for &a in t {
            for &b in t {
                idx[fill[a as usize]] = b;
                fill[a as usize] += 1;
            }
        }
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(count[n] / 3);
    col_ptr.push(0);
    for j in 0..n {
        let s = &mut idx[count[j]..count[j + 1]];
        s.sort_unstable();
        let mut last = u32::MAX;
        for &r in s.iter() {
            if r != last {
                row_idx.push(r as usize);
                last = r;
            }
        }
        col_ptr.push(row_idx.len());
    }
    Pattern::new(n, col_ptr, row_idx).with_coordinates(mesh.nodes.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradients_of_unit_tet() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let (g, v) = tet_gradients(&p);
        assert!((v - 1.0 / 6.0).abs() < 1e-15);
        assert_eq!(g[1], [1.0, 0.0, 0.0]);
        assert_eq!(g[0], [-1.0, -1.0, -1.0]);
    }

    #[test]
    fn time_function_interpolates() {
        let f = TimeFunction::Table {
            t_s: vec![0.0, 10.0],
            value: vec![300.0, 400.0],
        };
        assert_eq!(f.at(-1.0), 300.0);
        assert_eq!(f.at(5.0), 350.0);
        assert_eq!(f.at(11.0), 400.0);
        assert!(!f.is_constant());
    }
}
