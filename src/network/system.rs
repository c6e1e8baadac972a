//! The assembled network: nodes with their states, components that move mass, energy and heat
//! between them, signals, and the right-hand side the integrator advances.
//!
//! ## States (conservative where the physics allows)
//! | node | unknowns | equations |
//! |---|---|---|
//! | fluid `tank` (own p, T: PHYSICS.md 1.4 `State`) | m, U | `dm/dt = Σṁ`, `dU/dt = Σṁ h_up + Q + P − p dV/dt` (M1, E1) |
//! | fluid `open-tank` (p fixed, level free) | m, H = U + pV | `dm/dt = Σṁ`, `dH/dt = Σṁ h_up + Q + P` |
//! | fluid `imposed` (p(t) given: `Imposed`) | U = m(p, T) u(p, T), m = ρ(p, T) V | `dU/dt = (∂U/∂T) dT/dt + (∂U/∂p) ṗ + (∂U/∂V) V̇` with dT/dt from (T1) `ρVc_p dT/dt = Σṁ_in(h_in − h) + Q + P + βTV dp/dt`; T from U at the imposed p |
//! | fluid `junction` (no volume) | p, T (algebraic) | `0 = Σṁ`, `0 = Σṁ_in (h_in − h)` |
//! | fluid `plenum` | – | p, T given; outside the system |
//! | thermal `diffusion` | E | `dE/dt = ΣQ`, `T = T(E)` from C(T) |
//! | thermal `arithmetic` | T (algebraic) | `0 = ΣQ` |
//! | thermal `boundary` | – | T given; outside the system |
//!
//! | component | own unknowns | equations |
//! |---|---|---|
//! | `stube` (quasi-steady tube) | ṁ (algebraic, outside the error and convergence tests) | `0 = (Δp + HC − loss(ṁ))/(∂loss/∂ṁ)` |
//! | `tube` (with inertia) | ṁ | `dṁ/dt = (A/L)(Δp + HC − loss(ṁ))` |
//!
//! (m, U) states satisfy (T2)/(P2) of PHYSICS.md 1.3 exactly (they are the same balances before
//! the change of variables); the pressure and temperature are recovered from the EOS at every
//! evaluation. Their advantage is that the stored mass and energy are linear in the unknowns, so
//! the BDF solution conserves them up to Newton's convergence and the ledger closes to that
//! (where the quadratures are taken: see `bdf`'s module docs).
//! An imposed lump's U is conservative in the same sense: its rate is the exact derivative of
//! the stored energy, so the exchange with the pressure source (booked as the difference
//! between that rate and what the flows, heat and work bring) integrates to the stored change
//! exactly. With T as the unknown instead, the BDF's error of integrating the imposed p(t) itself
//! (which the error test does not see) left a residual of 1e-4 of the throughput on the
//! excavator's closed circuits, and it did not shrink with the tolerance.
//!
//! ## Ledger
//! Every transfer across the system boundary (into a plenum or a boundary node, shaft work,
//! heater power, boundary work of a moving wall or gas charge, exchange with an imposed
//! pressure source) is booked to the component or node that caused it and integrated as a
//! quadrature; so is the throughput `Σ(|Q| + |P|)` of every component (PHYSICS.md 1.6).

use super::bdf::{EvalError, OdeSystem};
use super::components::conductor::{temperature_of, HeatExchange};
use super::fluid::Fluid;
use super::port::Port;
use super::signal::{Signal, SignalContext, SignalKind};
use std::collections::HashSet;
use std::sync::Arc;

/// How a tank's volume behaves.
#[derive(Debug, Clone, PartialEq)]
pub enum VolumeLaw {
    /// Rigid (m³).
    Fixed(f64),
    /// Set at every evaluation by a component (cylinder chamber): volume and its rate.
    Driven,
    /// Oil side of a gas-charged accumulator (PHYSICS.md 4.7): `V = V_neck + max(V_oil, V_min)`,
    /// `V_oil = V0 [1 − (p0/p)^(1/n)]` for p > p0 (absolute pressures).
    GasCharged {
        /// Gas volume at precharge V0 (m³).
        gas_volume_m3: f64,
        /// Precharge p0 (Pa abs).
        precharge_pa: f64,
        /// Polytropic exponent n.
        polytropic_exponent: f64,
        /// Floor V_min (m³).
        minimum_volume_m3: f64,
        /// Neck and port volume (m³).
        neck_volume_m3: f64,
    },
}

impl VolumeLaw {
    /// Volume and dV/dp at pressure p (GasCharged only; others return their fixed volume).
    pub fn gas_volume(&self, p: f64) -> (f64, f64) {
        match *self {
            VolumeLaw::GasCharged {
                gas_volume_m3: v0,
                precharge_pa: p0,
                polytropic_exponent: n,
                minimum_volume_m3: vmin,
                neck_volume_m3: vneck,
            } => {
                let (voil, dv) = if p > p0 {
                    let r = (p0 / p).powf(1.0 / n);
                    (v0 * (1.0 - r), v0 * r / (n * p))
                } else {
                    (0.0, 0.0)
                };
                if voil > vmin {
                    (vneck + voil, dv)
                } else {
                    (vneck + vmin, 0.0)
                }
            }
            VolumeLaw::Fixed(v) => (v, 0.0),
            VolumeLaw::Driven => (f64::NAN, 0.0),
        }
    }
}

/// What a fluid node is.
#[derive(Debug, Clone, PartialEq)]
pub enum FluidKind {
    /// Own pressure and temperature.
    Tank(VolumeLaw),
    /// Fixed pressure (Pa), free level (reservoir open to a gas at constant pressure).
    OpenTank {
        /// Pressure (Pa abs).
        pressure_pa: f64,
        /// Initial liquid volume (m³).
        initial_volume_m3: f64,
    },
    /// Imposed pressure from a signal (Pa abs), volume fixed or driven.
    Imposed {
        /// Signal index of p(t).
        pressure: usize,
        /// Volume law (Fixed or Driven).
        volume: VolumeLaw,
        /// `paper_compat`: the printed [E Eq 27, 30] form `ρVc_v dT/dt = Σṁ_in(h_in − h) + Q`
        /// (c_v, no dp/dt term) instead of (T1) (PHYSICS.md 1.4, E24).
        paper_compat: bool,
    },
    /// Fixed p and T from signals.
    Plenum {
        /// Signal index of p.
        pressure: usize,
        /// Signal index of T.
        temperature: usize,
    },
    /// No volume.
    Junction,
}

/// A fluid node.
#[derive(Debug, Clone)]
pub struct FluidNode {
    /// Name.
    pub name: String,
    /// Kind.
    pub kind: FluidKind,
    /// Initial pressure (Pa abs) and temperature (K).
    pub initial: (f64, f64),
    /// First unknown.
    pub first_state: usize,
}

/// Upwinding is smoothed over `|Δp| < 10 Pa` (the enthalpy carried by pressure-driven paths:
/// tubes, orifices, check valves), over `|Δp|` below the pressure resolution, at least 10 Pa
/// (their density and viscosity, see [`Ctx::upwind_band`]) and `|ṁ| < 1e-7 kg/s` (the enthalpy
/// carried by set-flow devices and pumps): a hard switch puts a kink in the law exactly at its
/// root when a flow reverses (thermal expansion in a still circuit does that all the time), and
/// simplified Newton does not converge on a kink. Inside the bands the carried quantity is a
/// blend of the two ends; energy and mass stay conserved (what leaves one end enters the
/// other), and outside the bands the law is pure upwind.
///
/// Why 10 Pa, and why by Δp: a still liquid circuit's flows are its thermal expansion (1e-6
/// kg/s here) driven by mPa across tubes that pass 1e-3 kg/s per Pa, while its pressures are
/// resolved to the pressure tolerance (`atol_pressure_pa + rtol p`, a few Pa). Newton's
/// iterates swing such a flow by 1e-3..1e-2 kg/s either way, so a band in ṁ would have to be
/// as wide as real flows; a band in Δp of a few pressure tolerances blends only flows whose
/// direction the pressures cannot resolve. It changes a flow of 0.08 kg/s through 0.3 m of
/// 23 mm tube (80 Pa, laminar) not at all. Measured on the TVC mission (1,000 s): 1 Pa / 1e-7
/// kg/s by ṁ: 8,016 steps, 50 s; 10 Pa by Δp: 2,467 steps, 8 s.
///
/// The band of the properties (density and viscosity in a path's flow law) is the larger of
/// 10 Pa and the pressure resolution at the path, `atol_pressure_pa + rtol max(p_a, p_b)`: at
/// 22 MPa and rtol 1e-5 the pressures are resolved to 221 Pa, and a 10 Pa band there sat far
/// inside what Newton's iterates move. Measured on the nominal TVC mission (`lumpkit simulate
/// examples/tvc/circuit.toml`): 37,603 steps and 5,243 Newton failures with 10 Pa, 32,224 steps
/// and 4,380 failures with the resolution; temperatures within 0.025 K of each other. The
/// enthalpy keeps 10 Pa: with the resolution its band too, the TVC golden run (1,000 s) took
/// 10 % fewer steps again but its HP lump temperatures moved 0.77 K from an rtol 1e-7
/// reference (the accumulator neck passes 0.09 kg/s at 221 Pa, and a blended enthalpy carried
/// by that much flow is a real heat flow), against 0.022 K with the properties' band alone.
pub const UPWIND_BAND_PA: f64 = 10.0;
/// See [`UPWIND_BAND_PA`].
pub const UPWIND_BAND_KG_PER_S: f64 = 1e-7;

/// Weight of the `a` end: 1 for `x ≥ band`, 0 for `x ≤ −band`, a smoothstep between.
pub fn upwind_weight(x: f64, band: f64) -> f64 {
    let u = (0.5 + 0.5 * x / band).clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Temperature law of a diffusion node: `C(T) = c0 + slope (T − T_ref)`, or a piecewise-linear
/// table `C(T_i) = C_i` (constant beyond its ends) such as a lump file's `C_ref c(T)/c(T_ref)`.
/// The node's unknown is its stored energy `E(T) = ∫_0^T C dT'`, so the energy balance is linear
/// in the unknowns whatever C(T) does (PHYSICS.md 1.6).
#[derive(Debug, Clone, PartialEq)]
pub struct Capacitance {
    /// c0 (J/K).
    pub c0_j_per_k: f64,
    /// dC/dT (J/K²).
    pub slope_j_per_k2: f64,
    /// T_ref (K).
    pub reference_k: f64,
    /// A table instead of the linear law.
    pub table: Option<std::sync::Arc<CapacitanceTable>>,
}

/// A piecewise-linear C(T) with the energies at its points precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct CapacitanceTable {
    t_k: Vec<f64>,
    c_j_per_k: Vec<f64>,
    /// E(T_i) = C_0 T_0 + ∫_{T_0}^{T_i} C dT (C constant below T_0).
    e_j: Vec<f64>,
    /// Segment lookups on the two axes (every evaluation asks each node's T from its E).
    t_index: SegmentIndex,
    e_index: SegmentIndex,
}

/// Which segment of an increasing table holds a value, in constant time: the range is cut
/// into equal buckets, each knowing the segment its left edge falls in, and a short scan
/// from there finds the same segment as a binary search (the largest `i` with `x_i <= x`).
#[derive(Debug, Clone, PartialEq)]
struct SegmentIndex {
    x0: f64,
    buckets_per_unit: f64,
    first: Vec<usize>,
}

impl SegmentIndex {
    /// Four buckets per segment on average.
    fn new(xs: &[f64]) -> Self {
        let n = xs.len();
        let (x0, span) = (xs[0], xs[n - 1] - xs[0]);
        let nb = 4 * n.saturating_sub(1).max(1);
        let buckets_per_unit = if span > 0.0 { nb as f64 / span } else { 0.0 };
        let first = (0..nb)
            .map(|b| {
                let edge = x0 + b as f64 / buckets_per_unit.max(f64::MIN_POSITIVE);
                xs.partition_point(|&x| x <= edge).saturating_sub(1)
            })
            .collect();
        Self {
            x0,
            buckets_per_unit,
            first,
        }
    }

    /// The largest `i` with `xs[i] <= x`, for `xs[0] < x < xs[n-1]` (the table it was built on).
    #[inline]
    fn segment(&self, xs: &[f64], x: f64) -> usize {
        let b = ((x - self.x0) * self.buckets_per_unit) as usize;
        let mut i = self.first[b.min(self.first.len() - 1)];
        // the bucket's rounding may put x just left of its edge, or segments past it
        while i > 0 && xs[i] > x {
            i -= 1;
        }
        while xs[i + 1] <= x {
            i += 1;
        }
        i
    }
}

impl CapacitanceTable {
    /// From points with increasing T and C > 0 (checked: the error says which point is wrong).
    pub fn new(t_k: Vec<f64>, c_j_per_k: Vec<f64>) -> Result<Self, String> {
        if t_k.is_empty() || t_k.len() != c_j_per_k.len() {
            return Err(format!(
                "need as many capacitances as temperatures, and at least one (got {} and {})",
                t_k.len(),
                c_j_per_k.len()
            ));
        }
        for i in 0..t_k.len() {
            if !(c_j_per_k[i] > 0.0 && c_j_per_k[i].is_finite()) {
                return Err(format!(
                    "C = {} J/K at T = {} K must be > 0",
                    c_j_per_k[i], t_k[i]
                ));
            }
            if i > 0 && !(t_k[i] > t_k[i - 1]) {
                return Err(format!(
                    "temperatures must increase: {} K after {} K",
                    t_k[i],
                    t_k[i - 1]
                ));
            }
        }
        let mut e_j = vec![c_j_per_k[0] * t_k[0]];
        for i in 1..t_k.len() {
            let de = 0.5 * (c_j_per_k[i] + c_j_per_k[i - 1]) * (t_k[i] - t_k[i - 1]);
            e_j.push(e_j[i - 1] + de);
        }
        Ok(Self {
            t_index: SegmentIndex::new(&t_k),
            e_index: SegmentIndex::new(&e_j),
            t_k,
            c_j_per_k,
            e_j,
        })
    }
    fn at(&self, t: f64) -> f64 {
        let n = self.t_k.len();
        if t <= self.t_k[0] {
            return self.c_j_per_k[0];
        }
        if t >= self.t_k[n - 1] {
            return self.c_j_per_k[n - 1];
        }
        let i = self.t_index.segment(&self.t_k, t);
        let w = (t - self.t_k[i]) / (self.t_k[i + 1] - self.t_k[i]);
        self.c_j_per_k[i] + w * (self.c_j_per_k[i + 1] - self.c_j_per_k[i])
    }
    fn energy(&self, t: f64) -> f64 {
        let n = self.t_k.len();
        if t <= self.t_k[0] {
            return self.c_j_per_k[0] * t;
        }
        if t >= self.t_k[n - 1] {
            return self.e_j[n - 1] + self.c_j_per_k[n - 1] * (t - self.t_k[n - 1]);
        }
        let i = self.t_index.segment(&self.t_k, t);
        self.e_j[i] + 0.5 * (self.c_j_per_k[i] + self.at(t)) * (t - self.t_k[i])
    }
    /// T with stored energy E, and C at that T: on a segment `E − E_i = C_i x + a x²/2` with
    /// `a = dC/dT` (the stable root), and `C(T)² = C_i² + 2 a (E − E_i)` is the square root
    /// the root takes.
    fn temperature_and_capacitance(&self, e: f64) -> (f64, f64) {
        let n = self.t_k.len();
        if e <= self.e_j[0] {
            return (e / self.c_j_per_k[0], self.c_j_per_k[0]);
        }
        if e >= self.e_j[n - 1] {
            let c = self.c_j_per_k[n - 1];
            return (self.t_k[n - 1] + (e - self.e_j[n - 1]) / c, c);
        }
        let i = self.e_index.segment(&self.e_j, e);
        let a = (self.c_j_per_k[i + 1] - self.c_j_per_k[i]) / (self.t_k[i + 1] - self.t_k[i]);
        let b = self.c_j_per_k[i];
        let de = e - self.e_j[i];
        let root = (b * b + 2.0 * a * de).max(0.0).sqrt();
        (self.t_k[i] + 2.0 * de / (b + root), root)
    }
    fn temperature(&self, e: f64) -> f64 {
        self.temperature_and_capacitance(e).0
    }
}

impl Capacitance {
    /// Constant C.
    pub fn constant(c: f64) -> Self {
        Self {
            c0_j_per_k: c,
            slope_j_per_k2: 0.0,
            reference_k: 0.0,
            table: None,
        }
    }
    /// From a table.
    pub fn table(table: CapacitanceTable) -> Self {
        Self {
            c0_j_per_k: 0.0,
            slope_j_per_k2: 0.0,
            reference_k: 0.0,
            table: Some(std::sync::Arc::new(table)),
        }
    }
    /// C at T.
    pub fn at(&self, t: f64) -> f64 {
        if let Some(tab) = &self.table {
            return tab.at(t);
        }
        self.c0_j_per_k + self.slope_j_per_k2 * (t - self.reference_k)
    }
    /// Stored energy `E(T) = ∫_0^T C dT'` (J).
    pub fn energy(&self, t: f64) -> f64 {
        if let Some(tab) = &self.table {
            return tab.energy(t);
        }
        let r = self.reference_k;
        self.c0_j_per_k * t + 0.5 * self.slope_j_per_k2 * ((t - r) * (t - r) - r * r)
    }
    /// T with stored energy E and C at that T (one table search for both).
    pub fn temperature_and_capacitance(&self, e: f64) -> (f64, f64) {
        if let Some(tab) = &self.table {
            return tab.temperature_and_capacitance(e);
        }
        let t = self.temperature(e);
        (t, self.at(t))
    }
    /// T with stored energy E.
    pub fn temperature(&self, e: f64) -> f64 {
        if let Some(tab) = &self.table {
            return tab.temperature(e);
        }
        if self.slope_j_per_k2 == 0.0 {
            return e / self.c0_j_per_k;
        }
        let (a, r) = (self.slope_j_per_k2, self.reference_k);
        // a/2 (T − r)² + c0 T − a r²/2 − E = 0 → in x = T − r: a/2 x² + c0 x + c0 r − a r²/2 − E
        let c = self.c0_j_per_k * r - 0.5 * a * r * r - e;
        let b = self.c0_j_per_k;
        let disc = (b * b - 2.0 * a * c).max(0.0);
        let x = -2.0 * c / (b + disc.sqrt());
        r + x
    }
}

/// What a thermal node is.
#[derive(Debug, Clone, PartialEq)]
pub enum ThermalKind {
    /// With capacitance.
    Diffusion(Capacitance),
    /// No capacitance: `0 = ΣQ`.
    Arithmetic,
    /// T from a signal (K).
    Boundary {
        /// Signal index.
        temperature: usize,
    },
}

/// A thermal node.
#[derive(Debug, Clone)]
pub struct ThermalNode {
    /// Name.
    pub name: String,
    /// Kind.
    pub kind: ThermalKind,
    /// Initial temperature (K).
    pub initial_k: f64,
    /// First unknown.
    pub first_state: usize,
}

/// Properties of a fluid node at the current evaluation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FluidState {
    /// Pressure (Pa abs).
    pub p: f64,
    /// Temperature (K).
    pub t: f64,
    /// Specific enthalpy (J/kg).
    pub h: f64,
    /// Density (kg/m³).
    pub rho: f64,
    /// Specific heat c_p (J/(kg K)).
    pub cp: f64,
    /// Volume (m³) (0 for junctions and plenums).
    pub volume: f64,
    /// dV/dt (m³/s).
    pub dvdt: f64,
    /// Mass (kg).
    pub mass: f64,
    /// dp/dt of an imposed pressure (Pa/s).
    pub dpdt: f64,
}

/// A component's own unknown.
#[derive(Debug, Clone)]
pub struct OwnState {
    /// Name (output column suffix, with unit).
    pub name: String,
    /// Initial value.
    pub initial: f64,
    /// Absolute error scale.
    pub atol: f64,
    /// Algebraic (0 = f) rather than differential.
    pub algebraic: bool,
    /// Whether the local error test and Newton's convergence test measure it (`false` for an
    /// algebraic unknown that follows others, such as a quasi-steady tube's flow: its end
    /// pressures pass both tests for it, and a stagnant line's flow of µg/s would otherwise
    /// set the step).
    pub error_test: bool,
    /// An algebraic unknown whose residual is its own Newton correction (in its units, the
    /// others held): the initial consistency solve relaxes such unknowns by `y += f` before
    /// the coupled Newton on the rest.
    pub self_correcting: bool,
}

/// Ledger categories booked per element (component or node).
pub mod account {
    /// Heat from outside (boundary nodes, heaters) into the system (W).
    pub const HEAT: usize = 0;
    /// Shaft work into the fluid (W).
    pub const SHAFT: usize = 1;
    /// Boundary work into the fluid (`−p dV/dt`, gas charge, piston) (W).
    pub const BOUNDARY: usize = 2;
    /// Energy advected in from plenums and imposed-pressure sources (W).
    pub const ADVECTED: usize = 3;
    /// Throughput `Σ |Q| + |P|` of the element (W).
    pub const THROUGHPUT: usize = 4;
    /// Mass from outside (kg/s).
    pub const MASS: usize = 5;
    /// Number of categories.
    pub const COUNT: usize = 6;
    /// Names (with units of the integrals).
    pub const NAMES: [&str; COUNT] = [
        "heat_in_j",
        "shaft_work_in_j",
        "boundary_work_in_j",
        "advected_energy_in_j",
        "throughput_j",
        "mass_in_kg",
    ];
}

/// Accumulators of one evaluation.
#[derive(Debug, Clone, Default)]
pub struct Accumulators {
    /// Net mass inflow per fluid node (kg/s).
    pub mass: Vec<f64>,
    /// Net energy inflow per fluid node (W): `Σṁ h_up + Q + P`.
    pub energy: Vec<f64>,
    /// Net heat inflow per thermal node (W).
    pub heat: Vec<f64>,
    /// Through-flow per fluid node: half the sum of |ṁ| of its paths (kg/s).
    pub throughflow: Vec<f64>,
    /// Ledger rates per element and category.
    pub ledger: Vec<[f64; account::COUNT]>,
}

/// The view a component has of the network while it evaluates.
pub struct Ctx<'a> {
    /// Time (s).
    pub t: f64,
    /// Fluid node states.
    pub fluid: &'a [FluidState],
    /// Thermal node temperatures (K).
    pub thermal: &'a [f64],
    /// Signal values.
    pub signals: &'a [f64],
    /// The circuit's fluid.
    pub props: &'a dyn Fluid,
    /// The component's own unknowns.
    pub own: &'a [f64],
    /// Their derivatives (or residuals, for algebraic ones), to fill.
    pub own_rate: &'a mut [f64],
    acc: &'a mut Accumulators,
    fluid_external: &'a [bool],
    thermal_external: &'a [bool],
    element: usize,
    outputs: Option<&'a mut Vec<f64>>,
    resolution: PressureResolution,
}

/// How finely the run resolves pressures: `atol_pa + rtol p` (Pa).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureResolution {
    /// Absolute part (Pa).
    pub atol_pa: f64,
    /// Relative part.
    pub rtol: f64,
}

impl Ctx<'_> {
    /// The Δp band (Pa) over which a pressure-driven path from `a` to `b` blends its two ends'
    /// density and viscosity (not the enthalpy it carries: that band stays [`UPWIND_BAND_PA`]):
    /// the pressure resolution at the higher of the two pressures, at least [`UPWIND_BAND_PA`].
    pub fn upwind_band(&self, a: usize, b: usize) -> f64 {
        let p = self.fluid[a].p.abs().max(self.fluid[b].p.abs());
        UPWIND_BAND_PA.max(self.resolution.atol_pa + self.resolution.rtol * p)
    }

    /// The pressure difference `p_a − p_b` (Pa) of a path from `a` to `b` and the density of
    /// its upstream lump (kg/m³).
    pub fn path_state(&self, a: usize, b: usize) -> (f64, f64) {
        let dp = self.fluid[a].p - self.fluid[b].p;
        let w = upwind_weight(dp, self.upwind_band(a, b));
        (dp, w * self.fluid[a].rho + (1.0 - w) * self.fluid[b].rho)
    }

    /// Mass flow `mdot` (kg/s) from fluid node `a` to `b`, carrying the upwind enthalpy.
    pub fn flow(&mut self, a: usize, b: usize, mdot: f64) {
        let w = upwind_weight(mdot, UPWIND_BAND_KG_PER_S);
        let h = w * self.fluid[a].h + (1.0 - w) * self.fluid[b].h;
        self.flow_with_enthalpy(a, b, mdot, h);
    }

    /// Mass flow `mdot` (kg/s) from `a` to `b` that the pressure difference `dp = p_a − p_b`
    /// drives (tubes, orifices, valves): the carried enthalpy is upwind by the sign of `dp`,
    /// blended inside `|dp| < UPWIND_BAND_PA`, where the direction of the flow is below the
    /// resolution of the pressures (see [`UPWIND_BAND_PA`]; the enthalpy keeps the fixed band).
    pub fn pressure_driven_flow(&mut self, a: usize, b: usize, mdot: f64, dp: f64) {
        let w = upwind_weight(dp, UPWIND_BAND_PA);
        let h = w * self.fluid[a].h + (1.0 - w) * self.fluid[b].h;
        self.flow_with_enthalpy(a, b, mdot, h);
    }

    /// Mass flow with a given carried enthalpy (J/kg).
    pub fn flow_with_enthalpy(&mut self, a: usize, b: usize, mdot: f64, h: f64) {
        let e = mdot * h;
        for (node, sign) in [(a, -1.0), (b, 1.0)] {
            self.acc.throughflow[node] += 0.5 * mdot.abs();
            self.acc.mass[node] += sign * mdot;
            self.acc.energy[node] += sign * e;
            if self.fluid_external[node] {
                // what enters an outside node leaves the system
                self.acc.ledger[self.element][account::ADVECTED] -= sign * e;
                self.acc.ledger[self.element][account::MASS] -= sign * mdot;
            }
        }
    }

    /// Heat `q` (W) from port `from` to port `to`.
    #[inline]
    pub fn heat(&mut self, from: Port, to: Port, q: f64) {
        self.add_heat(from, -q);
        self.add_heat(to, q);
        self.acc.ledger[self.element][account::THROUGHPUT] += q.abs();
    }

    #[inline(always)]
    fn add_heat(&mut self, port: Port, q: f64) {
        match port {
            Port::Fluid(i) => {
                self.acc.energy[i] += q;
                if self.fluid_external[i] {
                    self.acc.ledger[self.element][account::HEAT] -= q;
                }
            }
            Port::Thermal(j) => {
                self.acc.heat[j] += q;
                if self.thermal_external[j] {
                    self.acc.ledger[self.element][account::HEAT] -= q;
                }
            }
        }
    }

    /// Heat `q` (W) from outside the system (a heater) into `to`.
    pub fn external_heat(&mut self, to: Port, q: f64) {
        self.add_heat(to, q);
        self.acc.ledger[self.element][account::HEAT] += q;
        self.acc.ledger[self.element][account::THROUGHPUT] += q.abs();
    }

    /// Shaft power `p` (W) delivered to fluid node `i` (negative: taken from it by a motor).
    pub fn shaft_work(&mut self, i: usize, p: f64) {
        self.acc.energy[i] += p;
        self.acc.ledger[self.element][account::SHAFT] += p;
        self.acc.ledger[self.element][account::THROUGHPUT] += p.abs();
        if self.fluid_external[i] {
            // work done on an outside node (a plenum) leaves the system with it
            self.acc.ledger[self.element][account::ADVECTED] -= p;
        }
    }

    /// Count `q` (W) in the component's throughput without moving it (an internal loss).
    pub fn throughput(&mut self, q: f64) {
        self.acc.ledger[self.element][account::THROUGHPUT] += q.abs();
    }

    /// Through-flow of fluid node `i` so far (kg/s): complete for phase-3 components.
    pub fn throughflow(&self, i: usize) -> f64 {
        self.acc.throughflow[i]
    }

    /// Net inflow of fluid node `i` so far: mass (kg/s) and energy (W, advected enthalpy, heat
    /// and work). Complete for a component that declares `i` in
    /// [`Component::net_inflow_reads`] (the circuit checks no later component writes there).
    pub fn net_inflow(&self, i: usize) -> (f64, f64) {
        (self.acc.mass[i], self.acc.energy[i])
    }

    /// Whether outputs are being recorded in this evaluation.
    pub fn recording(&self) -> bool {
        self.outputs.is_some()
    }

    /// Record output values (in the order of [`Component::outputs`]).
    pub fn output(&mut self, values: &[f64]) {
        if let Some(o) = self.outputs.as_mut() {
            o.extend_from_slice(values);
        }
    }
}

/// A network component: one file each under `components/`.
pub trait Component: Send + Sync {
    /// The name given in the circuit.
    fn name(&self) -> &str;
    /// The nodes it reads and writes.
    fn ports(&self) -> Vec<Port>;
    /// The signals it reads.
    fn signals(&self) -> Vec<usize> {
        Vec::new()
    }
    /// Its own unknowns (tube inertia, ...).
    fn own_states(&self) -> Vec<OwnState> {
        Vec::new()
    }
    /// Volumes it drives: (fluid node, V (m³), dV/dt (m³/s)).
    fn drive_volumes(&self, _t: f64, _signals: &[f64], _defs: &[Signal], _out: &mut Vec<(usize, f64, f64)>) {}
    /// Whether [`Component::drive_volumes`] gives any (each evaluation asks only those that
    /// say so; a component that overrides `drive_volumes` must say true).
    fn drives_volumes(&self) -> bool {
        false
    }
    /// Evaluation phase: 1 for most; 2 for balance flows, which read the net inflow of their
    /// source lump ([`Component::net_inflow_reads`]) after every phase-1 flow; 3 for
    /// components that read the through-flow of a lump (correlation ties, the cooler),
    /// evaluated after every flow is known.
    fn phase(&self) -> u8 {
        1
    }
    /// The fluid nodes whose net inflow (from the components of earlier phases) it reads: a
    /// balance flow's source lump. No component of its phase or later may write there.
    fn net_inflow_reads(&self) -> Vec<usize> {
        Vec::new()
    }
    /// The ports it writes into (heat, flow): all of [`Component::ports`] unless it only reads
    /// some (the cooler reads its inlet lump's temperature).
    fn writes(&self) -> Vec<Port> {
        self.ports()
    }
    /// Add its flows.
    fn eval(&self, ctx: &mut Ctx) -> Result<(), EvalError>;
    /// A phase-1 component without own unknowns whose whole `eval` is one
    /// [`HeatExchange`] between two ports, recording its heat as its first output (and its
    /// conductance as the second where [`HeatExchange::records_conductance`] says so, as a
    /// fixed-UA tie does): the network then evaluates it in the exchange loop ahead of the
    /// other components. Its `eval` must compute the same heat, through
    /// [`HeatExchange::heat_w`], so that the loop and `LUMPKIT_EXCHANGE_LOOP=0` agree.
    fn heat_exchange(&self) -> Option<HeatExchange> {
        None
    }
    /// Whether it adds shaft work or heat from outside (pumps, heaters): its ledger terms get
    /// quadratures of their own.
    fn external_work(&self) -> bool {
        false
    }
    /// Names of the outputs it records (with units), in order.
    fn outputs(&self) -> Vec<String> {
        Vec::new()
    }
    /// Check the state at an output time (volume, pressure limits): an error stops the run.
    fn check(&self, _ctx: &Ctx) -> Result<(), EvalError> {
        Ok(())
    }
}

/// Numerical settings of the network (all with defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkSettings {
    /// Absolute temperature tolerance (K).
    pub atol_temperature_k: f64,
    /// Absolute pressure tolerance (Pa).
    pub atol_pressure_pa: f64,
    /// Junction energy-equation regularisation (kg/s) when no flow passes.
    pub junction_regularisation_kg_per_s: f64,
    /// The integrator's relative tolerance (set by [`crate::network::run::run`]): with
    /// `atol_pressure_pa` the pressure resolution that sets the upwind band.
    pub rtol: f64,
}

impl Default for NetworkSettings {
    fn default() -> Self {
        Self {
            atol_temperature_k: 1e-5,
            atol_pressure_pa: 1.0,
            junction_regularisation_kg_per_s: 1e-9,
            rtol: 1e-6,
        }
    }
}

/// The evaluation caches a debug report's extra evaluations must not move (see
/// [`OdeSystem::save_caches`]).
#[derive(Debug, Clone)]
struct SavedCaches {
    guesses: Vec<(f64, f64)>,
    last_mass: Vec<f64>,
}

/// A component evaluated in the exchange loop of [`System::evaluate`].
#[derive(Debug, Clone, Copy)]
struct ExchangeEntry {
    component: usize,
    exchange: HeatExchange,
    /// Whether each port is an outside node (boundary node, plenum): the heat that crosses it
    /// enters the ledger as heat from outside.
    a_external: bool,
    b_external: bool,
}

impl ExchangeEntry {
    /// Heat from port a to port b (W) at these node states.
    #[inline]
    fn heat_w(&self, fluid: &[FluidState], thermal: &[f64], signals: &[f64]) -> f64 {
        let ex = &self.exchange;
        ex.heat_w(
            temperature_of(fluid, thermal, ex.a),
            temperature_of(fluid, thermal, ex.b),
            signals,
        )
    }

    /// [`Ctx::heat`]'s ledger bookkeeping of the heat `q` in the element's row: the heat that
    /// crosses an outside port, and the throughput.
    #[inline]
    fn book(&self, row: &mut [f64; account::COUNT], q: f64) {
        if self.a_external {
            row[account::HEAT] -= -q;
        }
        if self.b_external {
            row[account::HEAT] -= q;
        }
        row[account::THROUGHPUT] += q.abs();
    }
}

/// `LUMPKIT_EXCHANGE_LOOP=0`: every component through its own `eval` (for comparison).
fn exchange_loop() -> bool {
    static D: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *D.get_or_init(|| std::env::var("LUMPKIT_EXCHANGE_LOOP").map_or(true, |v| v != "0"))
}

/// The assembled network.
pub struct System {
    /// Fluid.
    pub props: Arc<dyn Fluid>,
    /// Fluid nodes.
    pub fluid_nodes: Vec<FluidNode>,
    /// Thermal nodes.
    pub thermal_nodes: Vec<ThermalNode>,
    /// Components.
    pub components: Vec<Box<dyn Component>>,
    /// Signals (evaluated in order; a signal reads only earlier ones).
    pub signals: Vec<Signal>,
    /// Numerical settings.
    pub settings: NetworkSettings,
    /// First unknown of each component's own states.
    pub component_first_state: Vec<usize>,
    /// First unknown of each signal's states.
    pub signal_first_state: Vec<usize>,
    n: usize,
    mass: Vec<f64>,
    /// Unknowns the local error and convergence tests leave out ([`OwnState::error_test`]).
    error_test_excluded: Vec<usize>,
    /// Algebraic unknowns whose residual is their own Newton correction
    /// ([`OwnState::self_correcting`]), with their absolute scales.
    pub self_correcting: Vec<(usize, f64)>,
    pattern: Vec<Vec<usize>>,
    atol: Vec<f64>,
    fluid_external: Vec<bool>,
    thermal_external: Vec<bool>,
    /// Guesses for the EOS inversion (last p, T per node).
    guesses: std::cell::RefCell<Vec<(f64, f64)>>,
    /// Mass of each fluid node at its last evaluated state (kg): the error scale of an imposed
    /// lump's energy needs it, and its volume may be driven.
    last_mass: std::cell::RefCell<Vec<f64>>,
    /// `guesses` and `last_mass` as [`OdeSystem::save_caches`] kept them.
    saved_caches: Option<SavedCaches>,
    /// Time frozen for a steady solve.
    pub frozen_time: Option<f64>,
    /// End of the current integration segment (the next breakpoint, s). A step that ends
    /// there sees the signals' left limits: the switch belongs to the next segment, which
    /// restarts after it (signals are right-continuous, PHYSICS.md 1.6).
    pub segment_end_s: f64,
    scratch: std::cell::RefCell<Scratch>,
    /// Unknown names.
    pub state_names: Vec<String>,
    n_own: Vec<usize>,
    /// Ledger quadratures: the (element, category) pairs that can be nonzero; then one slot
    /// per category for anything else, so the totals are always complete.
    pub quad_map: Vec<(usize, usize)>,
    /// The quadrature each (element, category) lands in: its slot in `quad_map`, or the
    /// category's total after them.
    quad_slot: Vec<[usize; account::COUNT]>,
    /// Per element and category, 1 where the entry lands in the category's total and 0
    /// where it has a slot of its own in `quad_map` (the totals then sum whole rows).
    quad_keep: Vec<[f64; account::COUNT]>,
    quad_scratch: Vec<f64>,
    n_signal_states: Vec<usize>,
    time_only_signal: Vec<bool>,
    /// What the state-event functions read (see [`System::event_functions`]).
    event_plan: EventPlan,
    /// The pressure signals of the imposed-pressure lumps, each once ([`Scratch::slopes`]).
    pressure_signals: Vec<usize>,
    phase_order: Vec<usize>,
    /// The components evaluated as [`HeatExchange`]s, ahead of the others.
    exchanges: Vec<ExchangeEntry>,
    /// Per component, its place in `exchanges` (the element-wise Jacobian's columns take
    /// the same short way).
    exchange_of: Vec<Option<usize>>,
    /// The other components, in phase order.
    general_order: Vec<usize>,
    /// The components that drive volumes ([`Component::drives_volumes`]).
    volume_drivers: Vec<usize>,
    columns: ColumnPlan,
    column_scratch: ColumnScratch,
}

#[derive(Default)]
struct Scratch {
    fluid: Vec<FluidState>,
    thermal: Vec<f64>,
    signals: Vec<f64>,
    acc: Accumulators,
    volumes: Vec<(usize, f64, f64)>,
    /// The time the stateless time-only signals in `signals` were evaluated at: Newton's
    /// iterations and the Jacobian's columns all evaluate at one time, and a CSV input's
    /// interpolation is a good part of an evaluation (the excavator reads 27 columns).
    time_signals_at: Option<f64>,
    /// dp/dt of the imposed-pressure signals at `time_signals_at` (a cubic CSV input's slope
    /// is a table search and a Hermite derivative, and the excavator's imposed lumps share the
    /// pumps' port pressures), indexed by signal; the other entries are never read.
    slopes: Vec<f64>,
    /// Per component, its outputs at a recorded evaluation.
    outputs_by: Vec<Vec<f64>>,
}

/// What the state-event functions (thresholds, `|x|`) read: their signals and, recursively,
/// the signals those read, in evaluation order (time-only ones first, as
/// [`System::nodes_and_signals`] goes), and the nodes they measure. Built with the system.
#[derive(Debug, Default)]
struct EventPlan {
    signals: Vec<usize>,
    fluid: Vec<usize>,
    thermal: Vec<usize>,
    /// Whether any signal has an event function.
    any: bool,
}

/// Who owns an unknown (for the element-wise Jacobian).
#[derive(Debug, Clone, Copy)]
enum Owner {
    Fluid(usize),
    Thermal(usize),
    /// A component's own state or a signal's state (no node properties to update).
    Element,
}

/// What the element-wise Jacobian needs to know about the network's structure (built with the
/// pattern; see [`System::prepare_columns`]).
#[derive(Debug, Default)]
struct ColumnPlan {
    /// Per unknown: the node, component or signal it belongs to.
    owner: Vec<Owner>,
    /// Per unknown: the components that read it (their ports' states, own states and the
    /// unknowns their signals depend on).
    components: Vec<Vec<usize>>,
    /// Per unknown: the signals whose value or rates depend on it, in evaluation order.
    signals: Vec<Vec<usize>>,
    /// Per component: its fluid and thermal ports, each once.
    fluid_ports: Vec<Vec<usize>>,
    thermal_ports: Vec<Vec<usize>>,
    /// Per component: where its contributions start in [`ColumnScratch::base`]: three per
    /// fluid port (mass, energy, through-flow), one per thermal port (heat), one per own state
    /// (its rate).
    offset: Vec<usize>,
    /// False where a node's properties depend on unknowns other than its own (a volume, a
    /// pressure or a boundary temperature driven by a state-dependent signal): the
    /// integrator then colours whole evaluations instead.
    usable: bool,
}

/// The base point of the element-wise Jacobian and its working copies.
#[derive(Default)]
struct ColumnScratch {
    t: f64,
    /// The unknowns (perturbed in place, then restored from `base_y`).
    y: Vec<f64>,
    base_y: Vec<f64>,
    f0: Vec<f64>,
    fluid: Vec<FluidState>,
    thermal: Vec<f64>,
    signals: Vec<f64>,
    base_fluid: Vec<FluidState>,
    base_thermal: Vec<f64>,
    base_signals: Vec<f64>,
    /// The base point's imposed-pressure slopes ([`Scratch::slopes`]).
    slopes: Vec<f64>,
    volumes: Vec<(usize, f64, f64)>,
    /// Net inflows at the base point, per node.
    mass: Vec<f64>,
    /// Net inflows at the base point from the components of earlier phases than a balance
    /// flow, at the nodes whose net inflow it reads (mass, energy).
    early: Vec<[f64; 2]>,
    energy: Vec<f64>,
    heat: Vec<f64>,
    throughflow: Vec<f64>,
    /// Every component's contributions at the base point (layout: [`ColumnPlan::offset`]).
    base: Vec<f64>,
    /// One component's contributions at the perturbed point.
    one: Vec<f64>,
    local: Accumulators,
    own_rate: Vec<f64>,
    rates: Vec<f64>,
    /// Changes of the net inflows (mass, energy) and of the through-flow of the nodes a
    /// column touches.
    d_fluid: Vec<[f64; 3]>,
    d_heat: Vec<f64>,
    touched_fluid: Vec<usize>,
    touched_thermal: Vec<usize>,
    /// Every element's ledger row at the base point (components from their contributions,
    /// fluid nodes from their equations).
    base_ledger: Vec<[f64; account::COUNT]>,
    /// The last column's change of the quadratures (pairs of quadrature and change, a
    /// quadrature possibly more than once).
    dq: Vec<(usize, f64)>,
}

/// Push a ledger row's change (`now` against `was`) into `dq` as (quadrature, change) pairs,
/// through the row's quadrature slots (`System::quad_slot`).
fn ledger_change(
    dq: &mut Vec<(usize, f64)>,
    slots: &[usize; account::COUNT],
    now: &[f64; account::COUNT],
    was: &[f64; account::COUNT],
) {
    for ((&slot, &n), &w) in slots.iter().zip(now).zip(was) {
        if n != w {
            dq.push((slot, n - w));
        }
    }
}

/// Everything one evaluation computed (for outputs and checks).
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    /// Fluid node states.
    pub fluid: Vec<FluidState>,
    /// Thermal node temperatures (K).
    pub thermal: Vec<f64>,
    /// Signal values.
    pub signals: Vec<f64>,
    /// Component outputs, concatenated in component order.
    pub outputs: Vec<f64>,
    /// Accumulators.
    pub acc: Accumulators,
}

/// `t`, or just left of the segment end when `t` reaches it (a few ulps: far below any time
/// scale of a signal, so a sine or a step table gives its left limit there).
fn left_of_segment_end(t: f64, end_s: f64) -> f64 {
    if t >= end_s {
        end_s - 8.0 * f64::EPSILON * end_s.abs().max(1.0)
    } else {
        t
    }
}

impl System {
    /// The run's pressure resolution (see [`Ctx::upwind_band`]).
    fn resolution(&self) -> PressureResolution {
        PressureResolution {
            atol_pa: self.settings.atol_pressure_pa,
            rtol: self.settings.rtol,
        }
    }

    /// Assemble: number the unknowns, build the Jacobian pattern. Nodes and components must
    /// be complete.
    pub fn new(
        props: Arc<dyn Fluid>,
        mut fluid_nodes: Vec<FluidNode>,
        mut thermal_nodes: Vec<ThermalNode>,
        components: Vec<Box<dyn Component>>,
        signals: Vec<Signal>,
        settings: NetworkSettings,
    ) -> Self {
        let mut n = 0;
        let mut mass = Vec::new();
        let mut atol = Vec::new();
        let mut names = Vec::new();
        let mut fluid_external = Vec::new();
        for node in fluid_nodes.iter_mut() {
            node.first_state = n;
            let (p0, t0) = node.initial;
            let rho = props.density(p0, t0);
            let cp = props.specific_heat(p0, t0);
            let k = props.bulk_modulus(p0, t0);
            let vol = match &node.kind {
                FluidKind::Tank(VolumeLaw::Fixed(v)) => *v,
                FluidKind::Tank(law @ VolumeLaw::GasCharged { .. }) => law.gas_volume(p0).0,
                _ => 1e-3,
            };
            let m0 = rho * vol;
            match &node.kind {
                FluidKind::Tank(_) | FluidKind::OpenTank { .. } => {
                    mass.extend([1.0, 1.0]);
                    atol.extend([
                        m0 * settings.atol_pressure_pa / k,
                        m0 * cp * settings.atol_temperature_k,
                    ]);
                    names.push(format!("{}.mass_kg", node.name));
                    names.push(format!(
                        "{}.{}",
                        node.name,
                        if matches!(node.kind, FluidKind::OpenTank { .. }) {
                            "enthalpy_j"
                        } else {
                            "internal_energy_j"
                        }
                    ));
                    n += 2;
                    fluid_external.push(false);
                }
                FluidKind::Imposed { .. } => {
                    mass.push(1.0);
                    atol.push(m0 * cp * settings.atol_temperature_k);
                    names.push(format!("{}.internal_energy_j", node.name));
                    n += 1;
                    fluid_external.push(false);
                }
                FluidKind::Junction => {
                    mass.extend([0.0, 0.0]);
                    atol.extend([settings.atol_pressure_pa, settings.atol_temperature_k]);
                    names.push(format!("{}.pressure_pa", node.name));
                    names.push(format!("{}.temperature_k", node.name));
                    n += 2;
                    fluid_external.push(false);
                }
                FluidKind::Plenum { .. } => fluid_external.push(true),
            }
        }
        let mut thermal_external = Vec::new();
        for node in thermal_nodes.iter_mut() {
            node.first_state = n;
            match &node.kind {
                ThermalKind::Diffusion(c) => {
                    mass.push(1.0);
                    atol.push(c.at(node.initial_k) * settings.atol_temperature_k);
                    names.push(format!("{}.energy_j", node.name));
                    n += 1;
                    thermal_external.push(false);
                }
                ThermalKind::Arithmetic => {
                    mass.push(0.0);
                    atol.push(settings.atol_temperature_k);
                    names.push(format!("{}.temperature_k", node.name));
                    n += 1;
                    thermal_external.push(false);
                }
                ThermalKind::Boundary { .. } => thermal_external.push(true),
            }
        }
        let mut component_first_state = Vec::new();
        let mut error_test_excluded = Vec::new();
        let mut self_correcting = Vec::new();
        for c in &components {
            component_first_state.push(n);
            for s in c.own_states() {
                mass.push(if s.algebraic { 0.0 } else { 1.0 });
                if !s.error_test {
                    error_test_excluded.push(n);
                }
                if s.algebraic && s.self_correcting {
                    self_correcting.push((n, s.atol));
                }
                atol.push(s.atol);
                names.push(format!("{}.{}", c.name(), s.name));
                n += 1;
            }
        }
        let mut signal_first_state = Vec::new();
        for s in &signals {
            signal_first_state.push(n);
            for (name, a) in s.states() {
                mass.push(1.0);
                atol.push(a);
                names.push(format!("{}.{}", s.name, name));
                n += 1;
            }
        }
        let mut sys = Self {
            props,
            fluid_nodes,
            thermal_nodes,
            components,
            signals,
            settings,
            component_first_state,
            signal_first_state,
            n,
            mass,
            error_test_excluded,
            self_correcting,
            pattern: Vec::new(),
            atol,
            fluid_external,
            thermal_external,
            guesses: std::cell::RefCell::new(Vec::new()),
            last_mass: std::cell::RefCell::new(Vec::new()),
            saved_caches: None,
            frozen_time: None,
            segment_end_s: f64::INFINITY,
            scratch: std::cell::RefCell::new(Scratch::default()),
            state_names: names,
            n_own: Vec::new(),
            quad_map: Vec::new(),
            quad_keep: Vec::new(),
            event_plan: EventPlan::default(),
            pressure_signals: Vec::new(),
            quad_slot: Vec::new(),
            quad_scratch: Vec::new(),
            n_signal_states: Vec::new(),
            time_only_signal: Vec::new(),
            phase_order: Vec::new(),
            exchange_of: Vec::new(),
            exchanges: Vec::new(),
            general_order: Vec::new(),
            volume_drivers: Vec::new(),
            columns: ColumnPlan::default(),
            column_scratch: ColumnScratch::default(),
        };
        sys.refresh_caches();
        sys.guesses = std::cell::RefCell::new(sys.fluid_nodes.iter().map(|f| f.initial).collect());
        sys.last_mass = std::cell::RefCell::new(vec![f64::NAN; sys.fluid_nodes.len()]);
        sys.build_pattern();
        sys
    }

    /// A signal's definition changed (a breakpoint, an initialisation): forget the time-only
    /// values and the imposed pressures' slopes kept for the current time.
    pub fn signals_changed(&mut self) {
        self.scratch.get_mut().time_signals_at = None;
    }

    /// Recompute the per-evaluation caches (after signals change their definitions).
    pub fn refresh_caches(&mut self) {
        self.scratch.get_mut().time_signals_at = None;
        self.n_own = self.components.iter().map(|c| c.own_states().len()).collect();
        self.n_signal_states = self.signals.iter().map(|s| s.states().len()).collect();
        self.time_only_signal = self
            .signals
            .iter()
            .map(|s| s.measured_ports().is_empty() && !s.depends_on_measure(&self.signals))
            .collect();
        self.event_plan = self.event_plan();
        let mut pressure_signals: Vec<usize> =
            self.imposed_pressure_signals(0..self.fluid_nodes.len()).collect();
        pressure_signals.sort_unstable();
        pressure_signals.dedup();
        self.pressure_signals = pressure_signals;
        let nc = self.components.len();
        let mut map = Vec::new();
        for (k, c) in self.components.iter().enumerate() {
            let ports = c.ports();
            let fluid_ext = ports
                .iter()
                .any(|p| matches!(p, Port::Fluid(i) if self.fluid_external[*i]));
            let thermal_ext = ports
                .iter()
                .any(|p| matches!(p, Port::Thermal(j) if self.thermal_external[*j]))
                || ports
                    .iter()
                    .any(|p| matches!(p, Port::Fluid(i) if self.fluid_external[*i]));
            if thermal_ext || c.external_work() {
                map.push((k, account::HEAT));
            }
            if c.external_work() {
                map.push((k, account::SHAFT));
            }
            if fluid_ext {
                map.push((k, account::ADVECTED));
                map.push((k, account::MASS));
            }
        }
        for (i, node) in self.fluid_nodes.iter().enumerate() {
            let e = nc + i;
            match node.kind {
                FluidKind::Tank(VolumeLaw::Driven) | FluidKind::Tank(VolumeLaw::GasCharged { .. }) => {
                    map.push((e, account::BOUNDARY))
                }
                FluidKind::Imposed { .. } => {
                    map.push((e, account::BOUNDARY));
                    map.push((e, account::ADVECTED));
                    map.push((e, account::MASS));
                }
                _ => {}
            }
        }
        let nm = map.len();
        self.quad_slot = vec![std::array::from_fn(|a| nm + a); self.n_elements()];
        for (slot, &(e, a)) in map.iter().enumerate() {
            self.quad_slot[e][a] = slot;
        }
        self.quad_keep = self
            .quad_slot
            .iter()
            .map(|s| s.map(|q| if q >= nm { 1.0 } else { 0.0 }))
            .collect();
        self.quad_map = map;
        let mut order: Vec<usize> = (0..nc).collect();
        order.sort_by_key(|&k| (self.components[k].phase(), k));
        let external = |p: Port| match p {
            Port::Fluid(i) => self.fluid_external[i],
            Port::Thermal(j) => self.thermal_external[j],
        };
        let exchanges: Vec<ExchangeEntry> = if exchange_loop() {
            order
                .iter()
                .filter(|&&k| self.components[k].phase() == 1 && self.n_own[k] == 0)
                .filter_map(|&k| {
                    self.components[k].heat_exchange().map(|exchange| ExchangeEntry {
                        component: k,
                        a_external: external(exchange.a),
                        b_external: external(exchange.b),
                        exchange,
                    })
                })
                .collect()
        } else {
            Vec::new()
        };
        let in_loop: HashSet<usize> = exchanges.iter().map(|e| e.component).collect();
        self.general_order = order.iter().copied().filter(|k| !in_loop.contains(k)).collect();
        self.exchange_of = vec![None; nc];
        for (x, e) in exchanges.iter().enumerate() {
            self.exchange_of[e.component] = Some(x);
        }
        self.exchanges = exchanges;
        self.phase_order = order;
        self.volume_drivers = (0..nc).filter(|&k| self.components[k].drives_volumes()).collect();
        if cfg!(debug_assertions) {
            // a component that drives volumes without saying so would be skipped
            let zeros = vec![0.0; self.signals.len()];
            for c in self.components.iter().filter(|c| !c.drives_volumes()) {
                let mut v = Vec::new();
                c.drive_volumes(0.0, &zeros, &self.signals, &mut v);
                debug_assert!(
                    v.is_empty(),
                    "{} drives volumes: its drives_volumes must say so",
                    c.name()
                );
            }
        }
    }

    fn node_states(&self, port: Port) -> Vec<usize> {
        match port {
            Port::Fluid(i) => {
                let first = self.fluid_nodes[i].first_state;
                (first..first + self.node_states_count(i)).collect()
            }
            Port::Thermal(j) => {
                let t = &self.thermal_nodes[j];
                match t.kind {
                    ThermalKind::Boundary { .. } => Vec::new(),
                    _ => vec![t.first_state],
                }
            }
        }
    }

    /// Which signals are functions of time alone between breakpoints: no measured node, no
    /// continuous state, no controller or threshold (whose held values follow the states),
    /// and only such inputs (a sine, a table, their sums and gains).
    pub fn time_functions(&self) -> Vec<bool> {
        let mut out = vec![false; self.signals.len()];
        for (k, s) in self.signals.iter().enumerate() {
            out[k] = self.time_only_signal[k]
                && self.n_signal_states[k] == 0
                && !matches!(
                    s.kind,
                    SignalKind::Pid { .. } | SignalKind::Threshold { .. } | SignalKind::Measured { .. }
                )
                && s.inputs().into_iter().all(|i| i < k && out[i]);
        }
        out
    }

    /// Unknowns a signal's value depends on (its own states and what it measures, recursively).
    fn signal_dependencies(&self, s: usize, out: &mut Vec<usize>) {
        let sig = &self.signals[s];
        let first = self.signal_first_state[s];
        out.extend(first..first + sig.states().len());
        for port in sig.measured_ports() {
            out.extend(self.node_states(port));
        }
        for inp in sig.inputs() {
            self.signal_dependencies(inp, out);
        }
    }

    fn build_pattern(&mut self) {
        let mut cols: Vec<Vec<usize>> = vec![Vec::new(); self.n];
        let mut readers: Vec<Vec<usize>> = vec![Vec::new(); self.n];
        let add_block = |rows: &[usize], reads: &[usize], cols: &mut Vec<Vec<usize>>| {
            for &c in reads {
                cols[c].extend_from_slice(rows);
            }
        };
        // what each component writes and reads directly
        let mut all_writes = Vec::new();
        let mut all_reads = Vec::new();
        for (k, c) in self.components.iter().enumerate() {
            let mut writes: Vec<usize> = Vec::new();
            for p in c.ports() {
                writes.extend(self.node_states(p));
            }
            let first = self.component_first_state[k];
            writes.extend(first..first + c.own_states().len());
            let mut reads = writes.clone();
            for s in c.signals() {
                self.signal_dependencies(s, &mut reads);
            }
            // a driven volume couples to the tank states it drives (already in ports)
            all_writes.push(writes);
            all_reads.push(reads);
        }
        // a later-phase component reads the through-flow (or the net inflow) of its lumps, so
        // it reads what every earlier-phase component at those lumps reads (in phase order,
        // so the reads of a phase-2 balance flow reach the phase-3 ties at its lumps)
        let fluid_ports = |k: usize| -> Vec<usize> {
            let ports = self.components[k].ports();
            ports
                .into_iter()
                .filter_map(|p| match p {
                    Port::Fluid(i) => Some(i),
                    Port::Thermal(_) => None,
                })
                .collect()
        };
        let mut at_lump: Vec<Vec<usize>> = vec![Vec::new(); self.fluid_nodes.len()];
        for &k in &self.phase_order {
            let phase = self.components[k].phase();
            if phase > 1 {
                let mut extra = Vec::new();
                for i in fluid_ports(k) {
                    for &k1 in at_lump[i]
                        .iter()
                        .filter(|&&k1| self.components[k1].phase() < phase)
                    {
                        extra.extend_from_slice(&all_reads[k1]);
                    }
                }
                all_reads[k].extend(extra);
                all_reads[k].sort_unstable();
                all_reads[k].dedup();
            }
            for i in fluid_ports(k) {
                at_lump[i].push(k);
            }
        }
        for (k, (writes, mut reads)) in all_writes.into_iter().zip(all_reads).enumerate() {
            add_block(&writes, &reads, &mut cols);
            reads.sort_unstable();
            reads.dedup();
            for &j in &reads {
                readers[j].push(k);
            }
        }
        // a column evaluates its readers in phase order (through-flows before their readers)
        for r in readers.iter_mut() {
            r.sort_by_key(|&k| (self.components[k].phase(), k));
        }
        for s in 0..self.signals.len() {
            let first = self.signal_first_state[s];
            let rows: Vec<usize> = (first..first + self.signals[s].states().len()).collect();
            if rows.is_empty() {
                continue;
            }
            let mut reads = Vec::new();
            self.signal_dependencies(s, &mut reads);
            add_block(&rows, &reads, &mut cols);
        }
        for f in 0..self.fluid_nodes.len() {
            let st = self.node_states(Port::Fluid(f));
            add_block(&st, &st, &mut cols);
        }
        for c in cols.iter_mut() {
            c.sort_unstable();
            c.dedup();
        }
        self.pattern = cols;
        self.build_column_plan(readers);
    }

    /// The structure of the element-wise Jacobian: who owns and who reads each unknown.
    fn build_column_plan(&mut self, readers: Vec<Vec<usize>>) {
        let mut owner = vec![Owner::Fluid(0); self.n];
        for i in 0..self.fluid_nodes.len() {
            for j in self.node_states(Port::Fluid(i)) {
                owner[j] = Owner::Fluid(i);
            }
        }
        for j in 0..self.thermal_nodes.len() {
            for q in self.node_states(Port::Thermal(j)) {
                owner[q] = Owner::Thermal(j);
            }
        }
        for k in 0..self.components.len() {
            let first = self.component_first_state[k];
            for q in first..first + self.n_own[k] {
                owner[q] = Owner::Element;
            }
        }
        let mut signals = vec![Vec::new(); self.n];
        for s in 0..self.signals.len() {
            let first = self.signal_first_state[s];
            for q in first..first + self.n_signal_states[s] {
                owner[q] = Owner::Element;
            }
            let mut deps = Vec::new();
            self.signal_dependencies(s, &mut deps);
            deps.sort_unstable();
            deps.dedup();
            for j in deps {
                signals[j].push(s);
            }
        }
        let (mut fluid_ports, mut thermal_ports, mut offset) = (Vec::new(), Vec::new(), Vec::new());
        let mut next = 0;
        for (k, c) in self.components.iter().enumerate() {
            let (mut fp, mut tp) = (Vec::new(), Vec::new());
            for p in c.ports() {
                match p {
                    Port::Fluid(i) if !fp.contains(&i) => fp.push(i),
                    Port::Thermal(j) if !tp.contains(&j) => tp.push(j),
                    _ => {}
                }
            }
            offset.push(next);
            next += 3 * fp.len() + tp.len() + self.n_own[k];
            fluid_ports.push(fp);
            thermal_ports.push(tp);
        }
        offset.push(next);
        // node properties that read signals must read time-only ones
        let time_only = |s: usize| self.time_only_signal[s] && self.n_signal_states[s] == 0;
        let mut usable = self.fluid_nodes.iter().all(|node| match &node.kind {
            FluidKind::Imposed { pressure, .. } => time_only(*pressure),
            FluidKind::Plenum {
                pressure,
                temperature,
            } => time_only(*pressure) && time_only(*temperature),
            _ => true,
        }) && self.thermal_nodes.iter().all(|node| match &node.kind {
            ThermalKind::Boundary { temperature } => time_only(*temperature),
            _ => true,
        });
        let zeros = vec![0.0; self.signals.len()];
        for c in &self.components {
            let mut v = Vec::new();
            c.drive_volumes(0.0, &zeros, &self.signals, &mut v);
            if !v.is_empty() && !c.signals().iter().all(|&s| time_only(s)) {
                usable = false;
            }
        }
        self.columns = ColumnPlan {
            owner,
            components: readers,
            signals,
            fluid_ports,
            thermal_ports,
            offset,
            usable,
        };
    }

    /// Number of unknowns.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no unknowns.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Names of the nodes and signals that hold no unknown and read none: boundary nodes,
    /// plenums (but those whose through-flow a component reads) and stateless time-only
    /// signals (but controllers and thresholds, which may read states at breakpoints).
    /// Independent subnetworks may each hold a copy of them ([`super::partition`]).
    pub fn external_names(&self) -> Vec<&str> {
        // a plenum whose through-flow a later-phase component reads (a correlation tie, a
        // cooler) couples every path at it
        let read_through: HashSet<usize> = self
            .components
            .iter()
            .filter(|c| c.phase() > 1)
            .flat_map(|c| c.ports())
            .filter_map(|p| match p {
                Port::Fluid(i) => Some(i),
                Port::Thermal(_) => None,
            })
            .collect();
        let fluid = self
            .fluid_nodes
            .iter()
            .enumerate()
            .filter(|(i, _)| self.fluid_external[*i] && !read_through.contains(i))
            .map(|(_, n)| n.name.as_str());
        let thermal = self
            .thermal_nodes
            .iter()
            .zip(&self.thermal_external)
            .filter(|(_, &e)| e)
            .map(|(n, _)| n.name.as_str());
        // a sampled PID reads its measure only at its breakpoints, outside `measured_ports`
        let reads_states =
            |s: &Signal| matches!(s.kind, SignalKind::Pid { .. } | SignalKind::Threshold { .. });
        let signals = self
            .signals
            .iter()
            .enumerate()
            .filter(|&(k, s)| self.time_only_signal[k] && self.n_signal_states[k] == 0 && !reads_states(s))
            .map(|(_, s)| s.name.as_str());
        fluid.chain(thermal).chain(signals).collect()
    }

    /// Ledger elements: components first, then fluid nodes.
    pub fn n_elements(&self) -> usize {
        self.components.len() + self.fluid_nodes.len()
    }

    /// Element names (components, then fluid nodes).
    pub fn element_names(&self) -> Vec<String> {
        self.components
            .iter()
            .map(|c| c.name().to_string())
            .chain(self.fluid_nodes.iter().map(|f| f.name.clone()))
            .collect()
    }

    /// The initial unknowns.
    pub fn initial_state(&self) -> Vec<f64> {
        let mut y = vec![0.0; self.n];
        let props = &*self.props;
        let mut sig_vals = Vec::new();
        for s in &self.signals {
            sig_vals.push(s.initial_value());
        }
        for (idx, node) in self.fluid_nodes.iter().enumerate() {
            let (p, t) = node.initial;
            let i = node.first_state;
            match &node.kind {
                FluidKind::Tank(law) => {
                    let vol = match law {
                        VolumeLaw::Fixed(v) => *v,
                        VolumeLaw::GasCharged { .. } => law.gas_volume(p).0,
                        VolumeLaw::Driven => self.driven_volume_at(idx, &sig_vals),
                    };
                    let m = vol / props.specific_volume(p, t);
                    y[i] = m;
                    y[i + 1] = m * props.internal_energy(p, t);
                }
                FluidKind::OpenTank {
                    initial_volume_m3, ..
                } => {
                    y[i] = initial_volume_m3 / props.specific_volume(p, t);
                    y[i + 1] = y[i] * props.enthalpy(p, t);
                }
                FluidKind::Imposed { pressure, volume, .. } => {
                    let p = self.signals[*pressure].time_value(0.0, &self.signals);
                    let p = if p > 0.0 { p } else { node.initial.0 };
                    let vol = match volume {
                        VolumeLaw::Fixed(v) => *v,
                        _ => self.driven_volume_at(idx, &sig_vals),
                    };
                    y[i] = vol / props.specific_volume(p, t) * props.internal_energy(p, t);
                }
                FluidKind::Junction => {
                    y[i] = p;
                    y[i + 1] = t;
                }
                FluidKind::Plenum { .. } => {}
            }
        }
        for node in &self.thermal_nodes {
            match &node.kind {
                ThermalKind::Diffusion(c) => y[node.first_state] = c.energy(node.initial_k),
                ThermalKind::Arithmetic => y[node.first_state] = node.initial_k,
                ThermalKind::Boundary { .. } => {}
            }
        }
        for (k, c) in self.components.iter().enumerate() {
            for (j, s) in c.own_states().iter().enumerate() {
                y[self.component_first_state[k] + j] = s.initial;
            }
        }
        for (k, s) in self.signals.iter().enumerate() {
            for (j, v) in s.initial_states().iter().enumerate() {
                y[self.signal_first_state[k] + j] = *v;
            }
        }
        y
    }

    fn driven_volume_at(&self, idx: usize, sig: &[f64]) -> f64 {
        let mut out = Vec::new();
        for c in &self.components {
            c.drive_volumes(0.0, sig, &self.signals, &mut out);
        }
        out.iter()
            .find(|(i, _, _)| *i == idx)
            .map(|x| x.1)
            .unwrap_or(f64::NAN)
    }

    /// Steps 1-4 of [`System::evaluate`]: time-only signals, driven volumes, node properties,
    /// then every signal with the node properties (what an event function sees).
    fn nodes_and_signals(&self, t: f64, y: &[f64], scratch: &mut Scratch) -> Result<(), EvalError> {
        let nf = self.fluid_nodes.len();
        let nt = self.thermal_nodes.len();
        let Scratch {
            fluid,
            thermal,
            signals,
            volumes,
            time_signals_at,
            slopes,
            ..
        } = scratch;
        fluid.resize(nf, FluidState::default());
        thermal.resize(nt, 0.0);
        signals.resize(self.signals.len(), 0.0);
        slopes.resize(self.signals.len(), 0.0);
        // 1. time-only signals (all signals see measured ports only after node properties);
        // stateless ones are kept from the last evaluation at the same time
        let cached = *time_signals_at == Some(t);
        for (k, s) in self.signals.iter().enumerate() {
            if self.time_only_signal[k] && !(cached && self.n_signal_states[k] == 0) {
                let first = self.signal_first_state[k];
                let st = &y[first..first + self.n_signal_states[k]];
                signals[k] = s.value(
                    t,
                    st,
                    &SignalContext {
                        signals,
                        fluid,
                        thermal,
                        all: &self.signals,
                    },
                );
            }
        }
        if !cached {
            self.pressure_slopes(t, self.pressure_signals.iter().copied(), slopes);
        }
        *time_signals_at = Some(t);
        // 2. driven volumes
        volumes.clear();
        for &k in &self.volume_drivers {
            self.components[k].drive_volumes(t, signals, &self.signals, volumes);
        }
        // 3. node properties
        let mut guesses = self.guesses.borrow_mut();
        for i in 0..nf {
            let st = self.fluid_state(i, y, signals, slopes, volumes, guesses[i])?;
            guesses[i] = (st.p, st.t);
            self.last_mass.borrow_mut()[i] = st.mass;
            fluid[i] = st;
        }
        drop(guesses);
        for j in 0..nt {
            thermal[j] = self.thermal_temperature(j, y, signals);
        }
        // 4. the other signals, now with node properties (time-only ones have their value)
        for (k, s) in self.signals.iter().enumerate() {
            if self.time_only_signal[k] {
                continue;
            }
            let first = self.signal_first_state[k];
            let st = &y[first..first + s.states().len()];
            signals[k] = s.value(
                t,
                st,
                &SignalContext {
                    signals,
                    fluid,
                    thermal,
                    all: &self.signals,
                },
            );
        }
        Ok(())
    }

    /// The pressure signals of the imposed-pressure lumps among `nodes` (repeated where lumps
    /// share one).
    fn imposed_pressure_signals<'a, I>(&'a self, nodes: I) -> impl Iterator<Item = usize> + 'a
    where
        I: IntoIterator<Item = usize>,
        I::IntoIter: 'a,
    {
        nodes.into_iter().filter_map(|i| match self.fluid_nodes[i].kind {
            FluidKind::Imposed { pressure, .. } => Some(pressure),
            _ => None,
        })
    }

    /// dp/dt at `t` of the signals `pressures` into `slopes` (indexed by signal, as long as
    /// the signals).
    fn pressure_slopes(&self, t: f64, pressures: impl IntoIterator<Item = usize>, slopes: &mut [f64]) {
        for k in pressures {
            slopes[k] = self.signals[k].slope(t, &self.signals);
        }
    }

    /// The signals `seeds` and, recursively, the signals they read ([`Signal::inputs`]), as a
    /// mask over the signals.
    pub fn signal_closure(&self, seeds: impl IntoIterator<Item = usize>) -> Vec<bool> {
        let mut reached = vec![false; self.signals.len()];
        let mut stack: Vec<usize> = seeds.into_iter().collect();
        while let Some(k) = stack.pop() {
            if k < reached.len() && !std::mem::replace(&mut reached[k], true) {
                stack.extend(self.signals[k].inputs());
            }
        }
        reached
    }

    fn event_plan(&self) -> EventPlan {
        let has_event = |s: &Signal| matches!(s.kind, SignalKind::Threshold { .. } | SignalKind::Abs { .. });
        let needed = self.signal_closure((0..self.signals.len()).filter(|&k| has_event(&self.signals[k])));
        let (mut fluid, mut thermal) = (Vec::new(), Vec::new());
        for k in (0..needed.len()).filter(|&k| needed[k]) {
            for port in self.signals[k].measured_ports() {
                match port {
                    Port::Fluid(i) => fluid.push(i),
                    Port::Thermal(j) => thermal.push(j),
                }
            }
        }
        for v in [&mut fluid, &mut thermal] {
            v.sort_unstable();
            v.dedup();
        }
        let order = |time_only: bool| {
            (0..needed.len())
                .filter(|&k| needed[k] && self.time_only_signal[k] == time_only)
                .collect::<Vec<_>>()
        };
        EventPlan {
            signals: [order(true), order(false)].concat(),
            fluid,
            thermal,
            any: self.signals.iter().any(has_event),
        }
    }

    /// Signal `k`'s value at `(t, y)` with these node states and signal values.
    fn signal_value(
        &self,
        k: usize,
        t: f64,
        y: &[f64],
        signals: &[f64],
        fluid: &[FluidState],
        thermal: &[f64],
    ) -> f64 {
        let first = self.signal_first_state[k];
        let ctx = SignalContext {
            signals,
            fluid,
            thermal,
            all: &self.signals,
        };
        self.signals[k].value(t, &y[first..first + self.n_signal_states[k]], &ctx)
    }

    /// The state-event function of every signal at `(t, y)` (`None` for a signal without
    /// one): only the signals they read and the nodes those measure are evaluated, as
    /// [`System::nodes_and_signals`] would evaluate them, in a scratch of their own (an
    /// evaluation's caches and the inversion guesses are left as the last evaluation left
    /// them). Called after every step, where a full node-and-signal pass was 2.4 % of the TVC
    /// mission's instructions.
    pub fn event_functions(&self, t: f64, y: &[f64]) -> Result<Vec<Option<f64>>, EvalError> {
        let plan = &self.event_plan;
        if !plan.any {
            return Ok(vec![None; self.signals.len()]);
        }
        let t = self
            .frozen_time
            .unwrap_or_else(|| left_of_segment_end(t, self.segment_end_s));
        let main = self.scratch.borrow();
        // the last evaluation's values where the event inputs do not reach (never read: a
        // signal reads only its inputs and measured nodes)
        let (mut fluid, mut thermal, mut signals) =
            (main.fluid.clone(), main.thermal.clone(), main.signals.clone());
        drop(main);
        fluid.resize(self.fluid_nodes.len(), FluidState::default());
        thermal.resize(self.thermal_nodes.len(), 0.0);
        signals.resize(self.signals.len(), 0.0);
        let mut volumes = Vec::new();
        if !plan.fluid.is_empty() {
            // the time-only signals drive the volumes (as in nodes_and_signals, step 1)
            for k in (0..self.signals.len()).filter(|&k| self.time_only_signal[k]) {
                signals[k] = self.signal_value(k, t, y, &signals, &fluid, &thermal);
            }
            for &k in &self.volume_drivers {
                self.components[k].drive_volumes(t, &signals, &self.signals, &mut volumes);
            }
            let mut slopes = vec![0.0; self.signals.len()];
            self.pressure_slopes(
                t,
                self.imposed_pressure_signals(plan.fluid.iter().copied()),
                &mut slopes,
            );
            let guesses = self.guesses.borrow();
            for &i in &plan.fluid {
                fluid[i] = self.fluid_state(i, y, &signals, &slopes, &volumes, guesses[i])?;
            }
        }
        for &j in &plan.thermal {
            thermal[j] = self.thermal_temperature(j, y, &signals);
        }
        for &k in &plan.signals {
            signals[k] = self.signal_value(k, t, y, &signals, &fluid, &thermal);
        }
        let ctx = SignalContext {
            signals: &signals,
            fluid: &fluid,
            thermal: &thermal,
            all: &self.signals,
        };
        Ok(self.signals.iter().map(|s| s.event_function(&ctx)).collect())
    }

    /// The names of the component outputs, `component.output`, in the order of
    /// [`Snapshot::outputs`].
    pub fn output_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for comp in &self.components {
            for o in comp.outputs() {
                names.push(format!("{}.{o}", comp.name()));
            }
        }
        names
    }

    /// Evaluate everything at (t, y). `f` receives the derivatives (residuals for algebraic
    /// unknowns); `outputs` (if given) the component outputs.
    pub fn evaluate(
        &self,
        t: f64,
        y: &[f64],
        f: &mut [f64],
        quad: Option<&mut [f64]>,
        snapshot: Option<&mut Snapshot>,
    ) -> Result<(), EvalError> {
        let t = self
            .frozen_time
            .unwrap_or_else(|| left_of_segment_end(t, self.segment_end_s));
        let props = &*self.props;
        let mut scratch = self.scratch.borrow_mut();
        self.nodes_and_signals(t, y, &mut scratch)?;
        let Scratch {
            fluid,
            thermal,
            signals,
            acc,
            outputs_by,
            ..
        } = &mut *scratch;
        let nf = self.fluid_nodes.len();
        let nt = self.thermal_nodes.len();
        acc.mass.clear();
        acc.mass.resize(nf, 0.0);
        acc.energy.clear();
        acc.energy.resize(nf, 0.0);
        acc.heat.clear();
        acc.heat.resize(nt, 0.0);
        acc.throughflow.clear();
        acc.throughflow.resize(nf, 0.0);
        acc.ledger.clear();
        acc.ledger.resize(self.n_elements(), [0.0; account::COUNT]);
        // 5. components
        let recording = snapshot.is_some();
        // per-component outputs only where a snapshot records them (the buffers kept from
        // the last snapshot: a recorded row then allocates nothing per component)
        if recording {
            outputs_by.resize(self.components.len(), Vec::new());
            outputs_by.iter_mut().for_each(Vec::clear);
        }
        let resolution = self.resolution();
        // the two-port heat exchanges (conductors, radiation, fixed ties) in one loop: phase
        // 1, before every component that reads a net inflow; the bookkeeping of Ctx::heat
        // (heat into the ports, the heat that crosses an outside node, the throughput)
        {
            let (energy, heat, ledger) = (&mut acc.energy[..], &mut acc.heat[..], &mut acc.ledger[..]);
            for x in &self.exchanges {
                let ex = &x.exchange;
                let q = x.heat_w(fluid, thermal, signals);
                match ex.a {
                    Port::Fluid(i) => energy[i] += -q,
                    Port::Thermal(j) => heat[j] += -q,
                }
                match ex.b {
                    Port::Fluid(i) => energy[i] += q,
                    Port::Thermal(j) => heat[j] += q,
                }
                x.book(&mut ledger[x.component], q);
                if recording {
                    outputs_by[x.component].push(q);
                    if ex.records_conductance {
                        outputs_by[x.component].extend(ex.conductance_w_per_k(signals));
                    }
                }
            }
        }
        for &k in &self.general_order {
            let c = &self.components[k];
            let first = self.component_first_state[k];
            let nown = self.n_own[k];
            let (own, rate) = (&y[first..first + nown], &mut f[first..first + nown]);
            let mut ctx = Ctx {
                t,
                fluid,
                thermal,
                signals,
                props,
                own,
                own_rate: rate,
                acc,
                fluid_external: &self.fluid_external,
                thermal_external: &self.thermal_external,
                element: k,
                resolution,
                outputs: if recording { Some(&mut outputs_by[k]) } else { None },
            };
            c.eval(&mut ctx).map_err(|e| EvalError {
                message: format!("{}: {}", c.name(), e.message),
            })?;
        }
        // 6. node equations
        let nc = self.components.len();
        for (i, node) in self.fluid_nodes.iter().enumerate() {
            let s = node.first_state;
            let (dm, de) = (acc.mass[i], acc.energy[i]);
            let k = self.node_states_count(i);
            let rows = self.fluid_equations(i, &fluid[i], dm, de, Some(&mut acc.ledger[nc + i]));
            f[s..s + k].copy_from_slice(&rows[..k]);
        }
        for (j, node) in self.thermal_nodes.iter().enumerate() {
            match node.kind {
                ThermalKind::Diffusion(_) | ThermalKind::Arithmetic => f[node.first_state] = acc.heat[j],
                ThermalKind::Boundary { .. } => {}
            }
        }
        // 7. signal states
        for (k, s) in self.signals.iter().enumerate() {
            let first = self.signal_first_state[k];
            let ns = self.n_signal_states[k];
            if ns > 0 {
                s.rates(
                    t,
                    &y[first..first + ns],
                    &SignalContext {
                        signals,
                        fluid,
                        thermal,
                        all: &self.signals,
                    },
                    &mut f[first..first + ns],
                );
            }
        }
        if let Some(q) = quad {
            // each (element, category) in its own slot, everything not mapped (internal
            // throughput, ...) in the per-category totals after them
            // (the totals sum whole rows at a time, an entry with a slot of its own weighted
            // by 0: in element order as a scatter through `quad_slot` would add them, the
            // same sums but for the sign of an exact zero)
            q.iter_mut().for_each(|x| *x = 0.0);
            let nm = self.quad_map.len();
            let mut totals = [0.0; account::COUNT];
            for (row, keep) in acc.ledger.iter().zip(&self.quad_keep) {
                for ((s, &v), &w) in totals.iter_mut().zip(row).zip(keep) {
                    *s += v * w;
                }
            }
            for (x, &(e, a)) in q.iter_mut().zip(&self.quad_map) {
                *x += acc.ledger[e][a];
            }
            q[nm..].copy_from_slice(&totals);
        }
        if let Some(snap) = snapshot {
            snap.fluid = fluid.clone();
            snap.thermal = thermal.clone();
            snap.signals = signals.clone();
            snap.outputs = outputs_by.concat();
            snap.acc = acc.clone();
            // component checks
            let mut dummy = Vec::new();
            let mut acc2 = Accumulators {
                mass: vec![0.0; nf],
                energy: vec![0.0; nf],
                heat: vec![0.0; nt],
                throughflow: vec![0.0; nf],
                ledger: vec![[0.0; account::COUNT]; self.n_elements()],
            };
            for (k, c) in self.components.iter().enumerate() {
                let first = self.component_first_state[k];
                let nown = self.n_own[k];
                dummy.clear();
                dummy.resize(nown, 0.0);
                let ctx = Ctx {
                    t,
                    fluid,
                    thermal,
                    signals,
                    props,
                    own: &y[first..first + nown],
                    own_rate: &mut dummy,
                    acc: &mut acc2,
                    fluid_external: &self.fluid_external,
                    thermal_external: &self.thermal_external,
                    element: k,
                    outputs: None,
                    resolution: self.resolution(),
                };
                c.check(&ctx).map_err(|e| EvalError {
                    message: format!("{}: {}", c.name(), e.message),
                })?;
            }
            for (i, node) in self.fluid_nodes.iter().enumerate() {
                let pv = props.vapour_pressure(fluid[i].t);
                if !matches!(node.kind, FluidKind::Plenum { .. }) && fluid[i].p < pv {
                    return Err(EvalError {
                        message: format!(
                            "fluid lump '{}': pressure {:.6e} Pa is below the vapour pressure {pv} Pa (T = {:.3} K)",
                            node.name, fluid[i].p, fluid[i].t
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Element-wise finite differences, step 1: evaluate at `(t, y)` and keep every
    /// component's own contribution to its nodes. Returns false where the scheme does not
    /// apply (see [`ColumnPlan::usable`]).
    ///
    /// Why: a column of the Jacobian changes only the components that read that unknown. A
    /// column colouring of whole evaluations must give distinct colours to every pair of
    /// unknowns that meet in some row, and one node radiating to ninety walls (the TVC
    /// blanket) puts all ninety in one row: 93 evaluations per Jacobian for 183 unknowns. Here
    /// a column costs the evaluations of its readers (two to four components) and of its own
    /// node's properties.
    pub fn prepare_columns(&mut self, t: f64, y: &[f64]) -> Result<bool, EvalError> {
        if !self.columns.usable {
            return Ok(false);
        }
        let mut cs = std::mem::take(&mut self.column_scratch);
        let r = self.prepare_columns_into(&mut cs, t, y);
        self.column_scratch = cs;
        r.map(|_| true)
    }

    fn prepare_columns_into(&self, cs: &mut ColumnScratch, t: f64, y: &[f64]) -> Result<(), EvalError> {
        cs.f0.resize(self.n, 0.0);
        self.evaluate(t, y, &mut cs.f0, None, None)?;
        cs.t = self
            .frozen_time
            .unwrap_or_else(|| left_of_segment_end(t, self.segment_end_s));
        {
            let sc = self.scratch.borrow();
            cs.base_fluid.clone_from(&sc.fluid);
            cs.base_thermal.clone_from(&sc.thermal);
            cs.base_signals.clone_from(&sc.signals);
            cs.slopes.clone_from(&sc.slopes);
            cs.volumes.clone_from(&sc.volumes);
            cs.mass.clone_from(&sc.acc.mass);
            cs.energy.clone_from(&sc.acc.energy);
            cs.heat.clone_from(&sc.acc.heat);
            cs.throughflow.clone_from(&sc.acc.throughflow);
            cs.base_ledger.clone_from(&sc.acc.ledger);
        }
        cs.fluid.clone_from(&cs.base_fluid);
        cs.thermal.clone_from(&cs.base_thermal);
        cs.signals.clone_from(&cs.base_signals);
        cs.y.clear();
        cs.y.extend_from_slice(y);
        cs.base_y.clear();
        cs.base_y.extend_from_slice(y);
        let (nf, nt) = (self.fluid_nodes.len(), self.thermal_nodes.len());
        let local = &mut cs.local;
        local.mass.resize(nf, 0.0);
        local.energy.resize(nf, 0.0);
        local.heat.resize(nt, 0.0);
        local.throughflow.clone_from(&cs.throughflow);
        local.ledger.resize(self.n_elements(), [0.0; account::COUNT]);
        cs.d_fluid.resize(nf, [0.0; 3]);
        cs.d_heat.resize(nt, 0.0);
        cs.base.resize(*self.columns.offset.last().unwrap_or(&0), 0.0);
        let mut base = std::mem::take(&mut cs.base);
        cs.early.clear();
        cs.early.resize(nf, [0.0; 2]);
        // in phase order: a balance flow's net inflow sums the earlier phases' contributions
        for &k in &self.phase_order {
            let reads = self.components[k].net_inflow_reads();
            if !reads.is_empty() {
                let phase = self.components[k].phase();
                for &i in &reads {
                    cs.early[i] = [0.0; 2];
                }
                for (k1, ports) in self.columns.fluid_ports.iter().enumerate() {
                    if self.components[k1].phase() >= phase {
                        continue;
                    }
                    for (q, i) in ports.iter().enumerate() {
                        if reads.contains(i) {
                            let a = self.columns.offset[k1] + 3 * q;
                            cs.early[*i][0] += base[a];
                            cs.early[*i][1] += base[a + 1];
                        }
                    }
                }
            }
            let range = self.columns.offset[k]..self.columns.offset[k + 1];
            self.component_contribution(k, cs, &mut base[range])?;
            cs.base_ledger[k] = cs.local.ledger[k];
        }
        cs.base = base;
        Ok(())
    }

    /// Component `k`'s contributions at the scratch's working point, in the layout of
    /// [`ColumnPlan::offset`].
    fn component_contribution(
        &self,
        k: usize,
        cs: &mut ColumnScratch,
        out: &mut [f64],
    ) -> Result<(), EvalError> {
        let plan = &self.columns;
        if let Some(x) = self.exchange_of[k] {
            // a heat exchange: the bookkeeping of the evaluation's exchange loop (Ctx::heat's),
            // written straight into the contribution (zero mass and through-flow changes)
            let x = &self.exchanges[x];
            let ex = &x.exchange;
            let q = x.heat_w(&cs.fluid, &cs.thermal, &cs.signals);
            cs.local.ledger[k] = [0.0; account::COUNT];
            x.book(&mut cs.local.ledger[k], q);
            let into = |p: Port| {
                let mut v = 0.0;
                if ex.a == p {
                    v += -q;
                }
                if ex.b == p {
                    v += q;
                }
                v
            };
            let mut o = 0;
            for &i in &plan.fluid_ports[k] {
                out[o..o + 3].copy_from_slice(&[0.0, into(Port::Fluid(i)), 0.0]);
                o += 3;
            }
            for &j in &plan.thermal_ports[k] {
                out[o] = into(Port::Thermal(j));
                o += 1;
            }
            return Ok(());
        }
        let c = &self.components[k];
        let reads = c.net_inflow_reads();
        let local = &mut cs.local;
        // what the net inflows are before the component adds its own (zero but where it reads
        // them: a balance flow sees its source's inflows as the column moved them)
        let before = |i: usize| -> [f64; 2] {
            if reads.contains(&i) {
                [
                    cs.early[i][0] + cs.d_fluid[i][0],
                    cs.early[i][1] + cs.d_fluid[i][1],
                ]
            } else {
                [0.0; 2]
            }
        };
        for &i in &plan.fluid_ports[k] {
            [local.mass[i], local.energy[i]] = before(i);
            // through-flows so far: the base point's, moved by the column's earlier-phase components
            local.throughflow[i] = cs.throughflow[i] + cs.d_fluid[i][2];
        }
        for &j in &plan.thermal_ports[k] {
            local.heat[j] = 0.0;
        }
        local.ledger[k] = [0.0; account::COUNT];
        let first = self.component_first_state[k];
        let nown = self.n_own[k];
        cs.own_rate.clear();
        cs.own_rate.resize(nown, 0.0);
        let mut ctx = Ctx {
            t: cs.t,
            fluid: &cs.fluid,
            thermal: &cs.thermal,
            signals: &cs.signals,
            props: &*self.props,
            own: &cs.y[first..first + nown],
            own_rate: &mut cs.own_rate,
            acc: local,
            fluid_external: &self.fluid_external,
            thermal_external: &self.thermal_external,
            element: k,
            outputs: None,
            resolution: self.resolution(),
        };
        let r = c.eval(&mut ctx).map_err(|e| EvalError {
            message: format!("{}: {}", c.name(), e.message),
        });
        let mut q = 0;
        for &i in &plan.fluid_ports[k] {
            let [m0, e0] = before(i);
            out[q] = local.mass[i] - m0;
            out[q + 1] = local.energy[i] - e0;
            out[q + 2] = local.throughflow[i] - (cs.throughflow[i] + cs.d_fluid[i][2]);
            q += 3;
        }
        for &j in &plan.thermal_ports[k] {
            out[q] = local.heat[j];
            q += 1;
        }
        out[q..q + nown].copy_from_slice(&cs.own_rate);
        r
    }

    /// Element-wise finite differences, step 2: the change `Δf` (pairs of row and change,
    /// not divided by the step) when the unknowns in `delta` (all of one node, component or
    /// signal; pairs of unknown and change) move from the point [`System::prepare_columns`]
    /// kept. Later-phase components see the through-flows (and a balance flow the net
    /// inflows) as the column's earlier-phase components moved them.
    pub fn column_difference(
        &mut self,
        delta: &[(usize, f64)],
        df: &mut Vec<(usize, f64)>,
    ) -> Result<(), EvalError> {
        let mut cs = std::mem::take(&mut self.column_scratch);
        let r = self.column_difference_into(&mut cs, delta, df);
        // restore the base point
        for &(j, _) in delta {
            match self.columns.owner[j] {
                Owner::Fluid(i) => cs.fluid[i] = cs.base_fluid[i],
                Owner::Thermal(n) => cs.thermal[n] = cs.base_thermal[n],
                _ => {}
            }
            for &s in &self.columns.signals[j] {
                cs.signals[s] = cs.base_signals[s];
            }
        }
        for &(j, _) in delta {
            cs.y[j] = cs.base_y[j];
        }
        for &i in &cs.touched_fluid {
            cs.d_fluid[i] = [0.0; 3];
        }
        for &n in &cs.touched_thermal {
            cs.d_heat[n] = 0.0;
        }
        cs.touched_fluid.clear();
        cs.touched_thermal.clear();
        self.column_scratch = cs;
        r
    }

    fn column_difference_into(
        &self,
        cs: &mut ColumnScratch,
        delta: &[(usize, f64)],
        df: &mut Vec<(usize, f64)>,
    ) -> Result<(), EvalError> {
        df.clear();
        cs.dq.clear();
        let Some(&(j, _)) = delta.first() else {
            return Ok(());
        };
        let plan = &self.columns;
        for &(q, d) in delta {
            cs.y[q] = cs.base_y[q] + d;
        }
        // the owner's properties
        match plan.owner[j] {
            Owner::Fluid(i) => {
                let b = cs.base_fluid[i];
                cs.fluid[i] = self.fluid_state(i, &cs.y, &cs.signals, &cs.slopes, &cs.volumes, (b.p, b.t))?;
                cs.touched_fluid.push(i);
            }
            Owner::Thermal(n) => {
                cs.thermal[n] = self.thermal_temperature(n, &cs.y, &cs.signals);
                cs.touched_thermal.push(n);
            }
            _ => {}
        }
        // signals that depend on the column
        // (in order: a signal reads only earlier ones, so its rates see every value they read)
        for &s in &plan.signals[j] {
            let first = self.signal_first_state[s];
            let ns = self.n_signal_states[s];
            let value = self.signals[s].value(
                cs.t,
                &cs.y[first..first + ns],
                &SignalContext {
                    signals: &cs.signals,
                    fluid: &cs.fluid,
                    thermal: &cs.thermal,
                    all: &self.signals,
                },
            );
            cs.signals[s] = value;
            if ns == 0 {
                continue;
            }
            cs.rates.clear();
            cs.rates.resize(ns, 0.0);
            self.signals[s].rates(
                cs.t,
                &cs.y[first..first + ns],
                &SignalContext {
                    signals: &cs.signals,
                    fluid: &cs.fluid,
                    thermal: &cs.thermal,
                    all: &self.signals,
                },
                &mut cs.rates,
            );
            for q in 0..ns {
                df.push((first + q, cs.rates[q] - cs.f0[first + q]));
            }
        }
        // the components that read it
        let mut one = std::mem::take(&mut cs.one);
        let mut r = Ok(());
        for &k in &plan.components[j] {
            let (a, b) = (plan.offset[k], plan.offset[k + 1]);
            one.clear();
            one.resize(b - a, 0.0);
            r = self.component_contribution(k, cs, &mut one);
            if r.is_err() {
                break;
            }
            let mut q = 0;
            for &i in &plan.fluid_ports[k] {
                if !cs.touched_fluid.contains(&i) {
                    cs.touched_fluid.push(i);
                }
                for r in 0..3 {
                    cs.d_fluid[i][r] += one[q + r] - cs.base[a + q + r];
                }
                q += 3;
            }
            for &n in &plan.thermal_ports[k] {
                if !cs.touched_thermal.contains(&n) {
                    cs.touched_thermal.push(n);
                }
                cs.d_heat[n] += one[q] - cs.base[a + q];
                q += 1;
            }
            let first = self.component_first_state[k];
            for (o, w) in (q..b - a).enumerate() {
                df.push((first + o, one[w] - cs.base[a + w]));
            }
            ledger_change(
                &mut cs.dq,
                &self.quad_slot[k],
                &cs.local.ledger[k],
                &cs.base_ledger[k],
            );
        }
        cs.one = one;
        r?;
        // the equations of the nodes whose inflows changed (and of the owner, whose state did)
        for &i in &cs.touched_fluid {
            let s = self.fluid_nodes[i].first_state;
            let k = self.node_states_count(i);
            let [dm, de, _] = cs.d_fluid[i];
            let mut book = [0.0; account::COUNT];
            let rows = self.fluid_equations(
                i,
                &cs.fluid[i],
                cs.mass[i] + dm,
                cs.energy[i] + de,
                Some(&mut book),
            );
            for q in 0..k {
                df.push((s + q, rows[q] - cs.f0[s + q]));
            }
            let e = self.components.len() + i;
            ledger_change(&mut cs.dq, &self.quad_slot[e], &book, &cs.base_ledger[e]);
        }
        for &n in &cs.touched_thermal {
            let node = &self.thermal_nodes[n];
            if !matches!(node.kind, ThermalKind::Boundary { .. }) {
                df.push((node.first_state, cs.d_heat[n]));
            }
        }
        Ok(())
    }

    /// The temperature of thermal node `j` (K) from its unknown, or its boundary signal.
    fn thermal_temperature(&self, j: usize, y: &[f64], signals: &[f64]) -> f64 {
        let node = &self.thermal_nodes[j];
        match &node.kind {
            ThermalKind::Diffusion(c) => c.temperature(y[node.first_state]),
            ThermalKind::Arithmetic => y[node.first_state],
            ThermalKind::Boundary { temperature } => signals[*temperature],
        }
    }

    /// Number of unknowns of fluid node `i` (2, 1 for an imposed-pressure lump, 0 for a plenum).
    fn node_states_count(&self, i: usize) -> usize {
        match self.fluid_nodes[i].kind {
            FluidKind::Tank(_) | FluidKind::OpenTank { .. } | FluidKind::Junction => 2,
            FluidKind::Imposed { .. } => 1,
            FluidKind::Plenum { .. } => 0,
        }
    }

    /// The equations of fluid node `i` (the rates or residuals of its unknowns, in order) from
    /// its state and its net inflows of mass `dm` (kg/s) and energy `de` (W); books the
    /// boundary work and the exchange with an imposed pressure source into `ledger`. Linear
    /// in `(dm, de)` at a given state (the element-wise Jacobian relies on it).
    fn fluid_equations(
        &self,
        i: usize,
        st: &FluidState,
        dm: f64,
        de: f64,
        ledger: Option<&mut [f64; account::COUNT]>,
    ) -> [f64; 2] {
        let props = &*self.props;
        let node = &self.fluid_nodes[i];
        let mut book = [0.0; account::COUNT];
        let rows = match &node.kind {
            FluidKind::Tank(law) => {
                // boundary work: a gas charge's p dV (implicit in U̇), or a driven wall's −p dV/dt
                let (du, w) = match law {
                    VolumeLaw::GasCharged { .. } => {
                        // U̇ = E − p V'(p) ṗ with ṗ = p_m ṁ + p_U U̇ (implicit function of the EOS)
                        let (_, dvdp) = law.gas_volume(st.p);
                        let (pm, pu) = gas_charged_pressure_derivatives(props, law, st.mass, st.p, st.t);
                        let du = (de - st.p * dvdp * pm * dm) / (1.0 + st.p * dvdp * pu);
                        (du, du - de)
                    }
                    _ => {
                        let w = -st.p * st.dvdt;
                        (de + w, w)
                    }
                };
                book[account::BOUNDARY] = w;
                book[account::THROUGHPUT] = w.abs();
                [dm, du]
            }
            FluidKind::OpenTank { .. } => [dm, de],
            FluidKind::Imposed { paper_compat, .. } => {
                let r = imposed_rates(props, st, *paper_compat, dm, de);
                if ledger.is_some() {
                    let w = -st.p * st.dvdt;
                    book[account::BOUNDARY] = w;
                    book[account::ADVECTED] = r.source_energy_w;
                    book[account::MASS] = r.source_mass_kg_per_s;
                    book[account::THROUGHPUT] = w.abs() + r.source_energy_w.abs();
                }
                [r.du_dt_w, 0.0]
            }
            FluidKind::Junction => {
                let eps = self.settings.junction_regularisation_kg_per_s;
                [dm, (de - st.h * dm) / st.cp + eps * (node.initial.1 - st.t)]
            }
            FluidKind::Plenum { .. } => [0.0, 0.0],
        };
        if let Some(l) = ledger {
            for (a, b) in l.iter_mut().zip(book) {
                *a += b;
            }
        }
        rows
    }

    /// The state of fluid node `i` at `y` from its unknowns (EOS inversion from `guess`, the
    /// last p, T), the signals it reads (an imposed pressure's dp/dt from `slopes`, see
    /// [`System::pressure_slopes`]) and the volumes components drive.
    fn fluid_state(
        &self,
        i: usize,
        y: &[f64],
        signals: &[f64],
        slopes: &[f64],
        volumes: &[(usize, f64, f64)],
        guess: (f64, f64),
    ) -> Result<FluidState, EvalError> {
        let props = &*self.props;
        let node = &self.fluid_nodes[i];
        let s = node.first_state;
        let st = match &node.kind {
            FluidKind::Tank(law) => {
                let (m, u_total) = (y[s], y[s + 1]);
                if !(m > 0.0) {
                    return Err(EvalError {
                        message: format!("fluid lump '{}': mass {m} kg is not positive", node.name),
                    });
                }
                let (p, tt, vol, dvdt) = match law {
                    VolumeLaw::Fixed(v) => {
                        let (p, tt) = props
                            .state_from_volume_energy(v / m, u_total / m, guess)
                            .ok_or_else(|| inversion_error(&node.name, m, u_total))?;
                        (p, tt, *v, 0.0)
                    }
                    VolumeLaw::Driven => {
                        let (v, dv) = driven_volume(&node.name, i, volumes)?;
                        let (p, tt) = props
                            .state_from_volume_energy(v / m, u_total / m, guess)
                            .ok_or_else(|| inversion_error(&node.name, m, u_total))?;
                        (p, tt, v, dv)
                    }
                    VolumeLaw::GasCharged { .. } => {
                        let (p, tt) = gas_charged_state(props, law, m, u_total, guess)
                            .ok_or_else(|| inversion_error(&node.name, m, u_total))?;
                        (p, tt, law.gas_volume(p).0, 0.0)
                    }
                };
                FluidState {
                    p,
                    t: tt,
                    h: props.enthalpy(p, tt),
                    rho: m / vol,
                    cp: props.specific_heat(p, tt),
                    volume: vol,
                    dvdt,
                    mass: m,
                    dpdt: 0.0,
                }
            }
            FluidKind::OpenTank { pressure_pa, .. } => {
                let (m, h_total) = (y[s], y[s + 1]);
                if !(m > 0.0) {
                    return Err(EvalError {
                        message: format!("open tank '{}': mass {m} kg is not positive (ran dry)", node.name),
                    });
                }
                let p = *pressure_pa;
                let tt = props
                    .temperature_from_enthalpy(p, h_total / m, guess.1)
                    .ok_or_else(|| inversion_error(&node.name, m, h_total))?;
                let v = props.specific_volume(p, tt);
                FluidState {
                    p,
                    t: tt,
                    h: h_total / m,
                    rho: 1.0 / v,
                    cp: props.specific_heat(p, tt),
                    volume: m * v,
                    dvdt: 0.0,
                    mass: m,
                    dpdt: 0.0,
                }
            }
            FluidKind::Imposed { pressure, volume, .. } => {
                let p = signals[*pressure];
                let dpdt = slopes[*pressure];
                // a fixed volume is checked positive where the circuit is read
                let (vol, dvdt) = match volume {
                    VolumeLaw::Fixed(v) => (*v, 0.0),
                    _ => driven_volume(&node.name, i, volumes)?,
                };
                let tt = props.temperature_from_volumetric_energy(p, y[s] / vol, guess.1).ok_or_else(|| EvalError {
                    message: format!(
                        "fluid lump '{}': no temperature for internal energy {} J at the imposed {p} Pa, {vol} m3",
                        node.name, y[s]
                    ),
                })?;
                let rho = props.density(p, tt);
                FluidState {
                    p,
                    t: tt,
                    h: props.enthalpy(p, tt),
                    rho,
                    cp: props.specific_heat(p, tt),
                    volume: vol,
                    dvdt,
                    mass: rho * vol,
                    dpdt,
                }
            }
            FluidKind::Junction | FluidKind::Plenum { .. } => {
                // p, T are a junction's unknowns, a plenum's signals
                let (p, tt) = match &node.kind {
                    FluidKind::Plenum {
                        pressure,
                        temperature,
                    } => (signals[*pressure], signals[*temperature]),
                    _ => (y[s], y[s + 1]),
                };
                FluidState {
                    p,
                    t: tt,
                    h: props.enthalpy(p, tt),
                    rho: props.density(p, tt),
                    cp: props.specific_heat(p, tt),
                    ..Default::default()
                }
            }
        };
        if !(st.t > 0.0) || !st.p.is_finite() {
            return Err(EvalError {
                message: format!(
                    "fluid lump '{}': non-physical state p = {} Pa, T = {} K",
                    node.name, st.p, st.t
                ),
            });
        }
        Ok(st)
    }

    /// Whether any lump's last evaluated pressure is below the vapour pressure, or within ten
    /// pressure resolutions (`atol_p + rtol p`) above it (a cheap test after every step; the
    /// caller confirms with a full snapshot at the accepted state, which names the lump). The
    /// last evaluation is the step's last Newton iterate (the default `LUMPKIT_QUADRATURE`,
    /// `linear`, and `iterate`; or the ledger's own at the accepted state with `solution`),
    /// whose pressures differ from the accepted
    /// state's by the last correction, well inside one resolution; the margin keeps a state
    /// that the correction took below the vapour pressure from passing unchecked.
    pub fn pressure_alarm(&self, y: &[f64]) -> bool {
        let guesses = self.guesses.borrow();
        let (atol, rtol) = (self.settings.atol_pressure_pa, self.settings.rtol);
        self.fluid_nodes.iter().enumerate().any(|(i, node)| {
            let p = match node.kind {
                FluidKind::Tank(_) => guesses[i].0,
                FluidKind::Junction => y[node.first_state],
                _ => return false,
            };
            p < self.props.vapour_pressure(guesses[i].1) + 10.0 * (atol + rtol * p.abs())
        })
    }

    /// Stored energy (J) and mass (kg) of the system at `y` (given the snapshot's fluid states):
    /// Σ U of tanks and imposed lumps, Σ H of open tanks, Σ E of diffusion nodes.
    pub fn stored(&self, y: &[f64], snap: &Snapshot) -> (f64, f64) {
        let (mut e, mut m) = (0.0, 0.0);
        for (i, node) in self.fluid_nodes.iter().enumerate() {
            let s = node.first_state;
            match node.kind {
                FluidKind::Tank(_) | FluidKind::OpenTank { .. } => {
                    m += y[s];
                    e += y[s + 1];
                }
                FluidKind::Imposed { .. } => {
                    m += snap.fluid[i].mass;
                    e += y[s];
                }
                _ => {}
            }
        }
        for node in &self.thermal_nodes {
            if let ThermalKind::Diffusion(_) = node.kind {
                e += y[node.first_state];
            }
        }
        (e, m)
    }
}

/// The rates of an imposed-pressure lump (PHYSICS.md 1.4, (T1)) at state `st` with net
/// inflows `dm` (kg/s) and `de` (W, advected enthalpy, heat and shaft work).
#[derive(Debug, Clone, Copy)]
pub struct ImposedRates {
    /// dU/dt along (T(t), p(t), V(t)) (W): the rate of the lump's unknown.
    pub du_dt_w: f64,
    /// Mass the pressure source supplies (kg/s): dm/dt − Σṁ_in.
    pub source_mass_kg_per_s: f64,
    /// Energy the pressure source supplies (W): dU/dt − (E_in − p dV/dt).
    pub source_energy_w: f64,
}

/// (T1) `ρVc_p dT/dt = Σṁ_in (h_in − h) + Q + P + βTV dp/dt` (or the c_v form of [E] with
/// `paper_compat`), then the exact rates of U = (V/v) h − p V and of m = V/v along the
/// imposed p(t) and V(t). Affine in `(dm, de)` at a given state (the element-wise Jacobian and
/// the balance flow rely on it).
pub fn imposed_rates(
    props: &dyn Fluid,
    st: &FluidState,
    paper_compat: bool,
    dm: f64,
    de: f64,
) -> ImposedRates {
    let (p, tt) = (st.p, st.t);
    let v = 1.0 / st.rho;
    let dtdt = if paper_compat {
        (de - st.h * dm) / (st.mass * props.specific_heat_cv(p, tt))
    } else {
        let beta = props.expansion(p, tt);
        (de - st.h * dm + beta * tt * st.volume * st.dpdt) / (st.mass * st.cp)
    };
    let (vt, vp) = (
        props.volume_temperature_derivative(p, tt),
        props.volume_pressure_derivative(p, tt),
    );
    let (ht, hp) = (st.cp, props.enthalpy_pressure_derivative(p, tt));
    let dv = vt * dtdt + vp * st.dpdt;
    let dh = ht * dtdt + hp * st.dpdt;
    let du_dt_w =
        st.dvdt * st.h / v + st.volume * (dh * v - st.h * dv) / (v * v) - st.dpdt * st.volume - p * st.dvdt;
    ImposedRates {
        du_dt_w,
        source_mass_kg_per_s: st.dvdt / v - st.volume * dv / (v * v) - dm,
        source_energy_w: du_dt_w - de + p * st.dvdt,
    }
}

impl System {
    /// Mass (kg) of fluid node i at its last evaluated state; before any evaluation, ρ V at
    /// (p, T) for a fixed volume and 1e-3 m³ of oil otherwise.
    fn imposed_mass(&self, i: usize, p: f64, t: f64) -> f64 {
        let m = self.last_mass.borrow().get(i).copied().unwrap_or(f64::NAN);
        if m > 0.0 {
            return m;
        }
        let v = match self.fluid_nodes[i].kind {
            FluidKind::Imposed {
                volume: VolumeLaw::Fixed(v),
                ..
            } => v,
            _ => 1e-3,
        };
        self.props.density(p, t) * v
    }
}

/// The volume (m³) and its rate (m³/s) that a component drives for fluid node `i`, named
/// `name` in the errors: none driven, or not positive.
fn driven_volume(name: &str, i: usize, volumes: &[(usize, f64, f64)]) -> Result<(f64, f64), EvalError> {
    let Some(&(_, v, dv)) = volumes.iter().find(|x| x.0 == i) else {
        return Err(EvalError {
            message: format!("fluid lump '{name}': no component drives its volume"),
        });
    };
    if !(v > 0.0) {
        return Err(EvalError {
            message: format!("fluid lump '{name}': volume {v} m3 is not positive"),
        });
    }
    Ok((v, dv))
}

fn inversion_error(name: &str, m: f64, e: f64) -> EvalError {
    EvalError {
        message: format!("fluid lump '{name}': no (p, T) for mass {m} kg and energy {e} J (equation of state inversion failed)"),
    }
}

/// The state (p, T) of a gas-charged accumulator's oil of mass m and internal energy U.
///
/// At a pressure p the energy fixes T (`u(p, T) = U/m`, a well-conditioned scalar solve), and
/// the volume balance `r(p) = m v(p, T(p)) − V(p)` decreases monotonically in p: the oil
/// shrinks and the gas side takes more. r has a kink where the oil volume reaches its floor
/// `V_min` (the liquid side below it is ~K/p stiffer than the gas side above it), across which
/// a plain Newton iteration on (p, T) oscillates; so Newton on r is kept inside a bracket that
/// every evaluation narrows, with a bisection (geometric, p spans decades) when Newton leaves
/// it.
fn gas_charged_state(
    props: &dyn Fluid,
    law: &VolumeLaw,
    m: f64,
    u_total: f64,
    guess: (f64, f64),
) -> Option<(f64, f64)> {
    let u = u_total / m;
    // r(p), dr/dp and T(p)
    let eval = |p: f64, t_guess: f64| -> Option<(f64, f64, f64)> {
        let t = props.temperature_from_internal_energy(p, u, t_guess)?;
        let (vol, dvdp) = law.gas_volume(p);
        let v = props.specific_volume(p, t);
        let (vt, vp) = (
            props.volume_temperature_derivative(p, t),
            props.volume_pressure_derivative(p, t),
        );
        let ut = props.specific_heat(p, t) - p * vt;
        let up = props.enthalpy_pressure_derivative(p, t) - v - p * vp;
        let dr = m * (vp - vt * up / ut) - dvdp;
        Some((m * v - vol, dr, t))
    };
    let (mut p, mut t) = guess;
    if !(p > 0.0) || !(t > 0.0) {
        return None;
    }
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for _ in 0..200 {
        let Some((r, dr, tt)) = eval(p, t) else {
            // no state at p (a liquid compressed past its model): only from a Newton step
            // beyond the bracket's upper end; come back towards the bracket
            if p <= lo || !(p > 0.0) {
                return None;
            }
            hi = p;
            p = if lo > 0.0 { (lo * hi).sqrt() } else { 0.5 * hi };
            continue;
        };
        t = tt;
        if r == 0.0 {
            return Some((p, t));
        }
        // r > 0: more oil than room at p, the pressure is higher
        if r > 0.0 {
            lo = p;
        } else {
            hi = p;
        }
        let newton = p - r / dr;
        let next = if dr < 0.0 && newton > lo && newton < hi && newton < 10.0 * p && newton > 0.1 * p {
            newton
        } else if hi.is_finite() && lo > 0.0 {
            (lo * hi).sqrt()
        } else if hi.is_finite() {
            0.5 * hi
        } else {
            2.0 * lo
        };
        let step = (next - p).abs();
        p = next;
        if step <= 1e-13 * p || (hi - lo) <= 1e-13 * p {
            return eval(p, t).map(|(_, _, t)| (p, t));
        }
    }
    None
}

/// ∂p/∂m and ∂p/∂U of the gas-charged inversion at (p, T).
fn gas_charged_pressure_derivatives(
    props: &dyn Fluid,
    law: &VolumeLaw,
    m: f64,
    p: f64,
    t: f64,
) -> (f64, f64) {
    let d = state_sensitivities(props, law.gas_volume(p).1, m, props.internal_energy(p, t), p, t);
    (d[0][0], d[0][1])
}

/// `[[∂p/∂m, ∂p/∂U], [∂T/∂m, ∂T/∂U]]` of a liquid lump of mass m and internal energy U = m u
/// at (p, T), whose volume V(p) has slope `dvdp` (0 at a fixed volume): from `m v(p, T) = V(p)`
/// and `m u(p, T) = U`, `(m v_p − V') dp + m v_T dT = −v dm`, `m u_p dp + m u_T dT = dU − u dm`.
/// Non-finite where the system is singular.
fn state_sensitivities(props: &dyn Fluid, dvdp: f64, m: f64, u: f64, p: f64, t: f64) -> [[f64; 2]; 2] {
    let v = props.specific_volume(p, t);
    let (vt, vp) = (
        props.volume_temperature_derivative(p, t),
        props.volume_pressure_derivative(p, t),
    );
    let (ht, hp) = (
        props.specific_heat(p, t),
        props.enthalpy_pressure_derivative(p, t),
    );
    let (ut, up) = (ht - p * vt, hp - v - p * vp);
    let (a11, a12, a21, a22) = (m * vp - dvdp, m * vt, m * up, m * ut);
    let det = a11 * a22 - a12 * a21;
    // right-hand sides: [−v, −u] per unit dm, [0, 1] per unit dU
    let dp = |b0: f64, b1: f64| (b0 * a22 - a12 * b1) / det;
    let dt = |b0: f64, b1: f64| (a11 * b1 - a21 * b0) / det;
    [[dp(-v, -u), dp(0.0, 1.0)], [dt(-v, -u), dt(0.0, 1.0)]]
}

impl System {
    /// The linear map of fluid node `i`'s unknowns' changes `(dm, dE)` to the coordinates its
    /// error scale measures (see [`OdeSystem::error_coordinates`]); `None` for nodes whose
    /// unknowns are measured as they are.
    ///
    /// A lump of own pressure: `(dm, dU) -> (dp, dT)` by [`state_sensitivities`], in the
    /// scale's units `dp m/K` and `dT m c_p`. An open tank: its mass as it is, and
    /// `dT m c_p = dH − h dm` at its fixed pressure.
    fn error_map(&self, i: usize, y: &[f64]) -> Option<[[f64; 2]; 2]> {
        let props = &*self.props;
        let node = &self.fluid_nodes[i];
        if !matches!(node.kind, FluidKind::Tank(_) | FluidKind::OpenTank { .. }) {
            return None;
        }
        let s = node.first_state;
        let (p, t) = self.guesses.borrow()[i];
        let (m, e) = (y[s], y[s + 1]);
        if !(m > 0.0) {
            return None;
        }
        match &node.kind {
            FluidKind::Tank(law) => {
                let d = state_sensitivities(props, law.gas_volume(p).1, m, e / m, p, t);
                if !d.iter().flatten().all(|x| x.is_finite()) {
                    return None;
                }
                let (kp, kt) = (m / props.bulk_modulus(p, t), m * props.specific_heat(p, t));
                Some([[d[0][0] * kp, d[0][1] * kp], [d[1][0] * kt, d[1][1] * kt]])
            }
            FluidKind::OpenTank { .. } => Some([[1.0, 0.0], [-e / m, 1.0]]),
            _ => None,
        }
    }
}

impl OdeSystem for System {
    fn n(&self) -> usize {
        self.n
    }
    fn n_quadrature(&self) -> usize {
        self.quad_map.len() + account::COUNT
    }
    fn mass(&self) -> &[f64] {
        &self.mass
    }
    fn error_test_excluded(&self) -> &[usize] {
        &self.error_test_excluded
    }
    fn save_caches(&mut self) {
        self.saved_caches = Some(SavedCaches {
            guesses: self.guesses.borrow().clone(),
            last_mass: self.last_mass.borrow().clone(),
        });
    }
    fn restore_caches(&mut self) {
        if let Some(saved) = self.saved_caches.take() {
            *self.guesses.borrow_mut() = saved.guesses;
            *self.last_mass.borrow_mut() = saved.last_mass;
        }
    }
    fn pattern(&self) -> &[Vec<usize>] {
        &self.pattern
    }
    fn error_scale(&self, y: &[f64], rtol: f64, scale: &mut [f64]) {
        let props = &*self.props;
        for i in 0..self.n {
            scale[i] = self.atol[i] + rtol * y[i].abs();
        }
        let guesses = self.guesses.borrow();
        for (i, node) in self.fluid_nodes.iter().enumerate() {
            let s = node.first_state;
            // datum-free, in the units `error_coordinates` maps to: a tank's mass by its
            // pressure (m/K per Pa), its energy by m c_p per K; an open tank's mass by its level
            // (the default `atol + rtol m`), its enthalpy by m c_p per K
            if let FluidKind::Imposed { .. } = node.kind {
                // U by m c_p per K (its mass is not an unknown: ρ V at the last state)
                let (p, t) = guesses[i];
                let m = self.imposed_mass(i, p, t);
                scale[s] = m * props.specific_heat(p, t) * (self.settings.atol_temperature_k + rtol * t);
                continue;
            }
            if !matches!(node.kind, FluidKind::Tank(_) | FluidKind::OpenTank { .. }) {
                continue;
            }
            let (p, t) = guesses[i];
            let m = y[s].abs();
            let cp = props.specific_heat(p, t);
            match node.kind {
                FluidKind::Tank(_) => {
                    let k = props.bulk_modulus(p, t);
                    scale[s] = m * (self.settings.atol_pressure_pa + rtol * p.abs()) / k;
                    scale[s + 1] = m * cp * (self.settings.atol_temperature_k + rtol * t);
                }
                FluidKind::OpenTank { .. } => {
                    scale[s + 1] = m * cp * (self.settings.atol_temperature_k + rtol * t);
                }
                _ => {}
            }
        }
        for node in &self.thermal_nodes {
            if let ThermalKind::Diffusion(c) = &node.kind {
                let s = node.first_state;
                let (t, cap) = c.temperature_and_capacitance(y[s]);
                scale[s] = cap.abs() * (self.settings.atol_temperature_k + rtol * t.abs());
            }
        }
    }
    fn error_maps(&self, y: &[f64], out: &mut Vec<(usize, [[f64; 2]; 2])>) {
        out.clear();
        for (i, node) in self.fluid_nodes.iter().enumerate() {
            if let Some(a) = self.error_map(i, y) {
                out.push((node.first_state, a));
            }
        }
    }
    fn coordinate_blocks(&self) -> Vec<usize> {
        self.fluid_nodes
            .iter()
            .filter(|n| matches!(n.kind, FluidKind::Tank(_) | FluidKind::OpenTank { .. }))
            .map(|n| n.first_state)
            .collect()
    }
    fn coordinate_map(&self, y: &[f64], j: usize) -> Option<[[f64; 2]; 2]> {
        let i = self.fluid_nodes.iter().position(|n| n.first_state == j)?;
        self.error_map(i, y)
    }
    fn rhs(&mut self, t: f64, y: &[f64], f: &mut [f64]) -> Result<(), EvalError> {
        self.evaluate(t, y, f, None, None)
    }
    fn prepare_columns(&mut self, t: f64, y: &[f64]) -> Result<bool, EvalError> {
        System::prepare_columns(self, t, y)
    }
    fn prepared_rhs(&self) -> Option<&[f64]> {
        self.columns.usable.then_some(self.column_scratch.f0.as_slice())
    }
    fn column_difference(
        &mut self,
        delta: &[(usize, f64)],
        df: &mut Vec<(usize, f64)>,
    ) -> Result<(), EvalError> {
        System::column_difference(self, delta, df)
    }
    fn uncorrected_quadratures(&self) -> Vec<usize> {
        // the throughput, Σ (|Q| + |P|): every element's own slot and the category total
        let nm = self.quad_map.len();
        (0..nm)
            .filter(|&s| self.quad_map[s].1 == account::THROUGHPUT)
            .chain([nm + account::THROUGHPUT])
            .collect()
    }
    fn column_quadrature(&self) -> Option<&[(usize, f64)]> {
        self.columns.usable.then_some(self.column_scratch.dq.as_slice())
    }
    /// The mass flows that bend most along `dy`: each path's departure at `y + dy` from its
    /// tangent (a central difference at `y` along `dy`), in kg/s; then the worst one along
    /// the correction with its component's other outputs. Names the path whose law bends
    /// within Newton's correction (session 21: the TVC accumulator necks, whose 0.04 Pa drop
    /// the gas spring's curvature over a 50 Pa correction bends by 13 %).
    fn debug_bend(&mut self, t: f64, y: &[f64], dy: &[f64]) {
        // every evaluation once: the outputs at y + s dy for each s below
        const S: [f64; 8] = [-1e-2, 0.0, 1e-2, 0.1, 0.3, 0.5, 0.6, 1.0];
        let mut at = Vec::with_capacity(S.len());
        for s in S {
            let ys: Vec<f64> = y.iter().zip(dy).map(|(a, b)| a + s * b).collect();
            let mut f = vec![0.0; ys.len()];
            let mut snap = Snapshot::default();
            if self.evaluate(t, &ys, &mut f, None, Some(&mut snap)).is_err() {
                return;
            }
            at.push(snap.outputs);
        }
        let (om, o0, op, o1) = (&at[0], &at[1], &at[2], &at[S.len() - 1]);
        let names = self.output_names();
        let mut v: Vec<(usize, f64, f64, f64)> = (0..o0.len().min(names.len()))
            .filter(|&i| names[i].contains("mass_flow_kg_per_s"))
            .map(|i| {
                let tangent = (op[i] - om[i]) / 2e-2;
                let change = o1[i] - o0[i];
                (i, o0[i], change, change - tangent)
            })
            .collect();
        // the largest bends (kg/s)
        v.sort_by(|a, b| b.3.abs().total_cmp(&a.3.abs()));
        v.truncate(6);
        let listed: Vec<(&str, f64, f64, f64)> = v
            .iter()
            .map(|&(i, a, b, c)| (names[i].as_str(), a, b, c))
            .collect();
        eprintln!(
            "bdf   outputs bending along the correction (name, at y, change, bend = change − tangent): {listed:?}"
        );
        let Some(&(worst, ..)) = v.first() else {
            return;
        };
        // the worst path's outputs along the correction
        let comp = format!("{}.", names[worst].rsplit_once('.').map_or("", |x| x.0));
        for (k, n) in names.iter().enumerate().filter(|(_, n)| n.starts_with(&comp)) {
            let along: Vec<(f64, f64, f64)> =
                S.iter().zip(&at).map(|(&s, o)| (s, o[k], o[k] - o0[k])).collect();
            eprintln!("bdf   {n} along the correction (s, value, change): {along:?}");
        }
    }
    fn rhs_with_quadrature(
        &mut self,
        t: f64,
        y: &[f64],
        f: &mut [f64],
        g: &mut [f64],
    ) -> Result<(), EvalError> {
        self.evaluate(t, y, f, Some(g), None)
    }
    fn quadrature(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> Result<(), EvalError> {
        let mut f = std::mem::take(&mut self.quad_scratch);
        f.resize(self.n, 0.0);
        let r = self.evaluate(t, y, &mut f, Some(g), None);
        self.quad_scratch = f;
        r
    }
}

#[cfg(test)]
mod tests {
    use super::{gas_charged_state, Capacitance, CapacitanceTable, Snapshot, VolumeLaw};
    use crate::network::bdf::OdeSystem;
    use crate::network::fluid::{Fluid, LinearLiquid};

    /// The exchange loop of `evaluate` (conductors, radiation and fixed ties in one loop)
    /// gives the right-hand side, the ledger quadratures and the recorded outputs of every
    /// component's own `eval`, to round-off (only the order of the sums differs). On the TVC
    /// golden circuit (its 500-odd exchanges, outside nodes among their ports), at the initial
    /// state and at a perturbed one. Expected values: the same evaluation with the loop
    /// emptied, every component through its `eval`.
    #[test]
    fn the_exchange_loop_matches_the_components_own_evaluation() {
        for circuit in ["examples/tvc/golden.toml", "examples/excavator/golden.toml"] {
            exchange_loop_matches(circuit);
        }
    }

    fn exchange_loop_matches(circuit: &str) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(circuit);
        let text = std::fs::read_to_string(&path).unwrap();
        let mut c = crate::network::circuit::parse(&text, &path, &Default::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let sys = &mut c.system;
        assert!(
            sys.exchanges.len() > 20,
            "{circuit}: {} exchanges",
            sys.exchanges.len()
        );
        assert!(sys.exchanges.iter().any(|e| e.a_external || e.b_external));
        let (n, nq) = (sys.len(), sys.n_quadrature());
        let y0 = sys.initial_state();
        let mut y1 = y0.clone();
        for (i, v) in y1.iter_mut().enumerate() {
            *v *= 1.0 + 1e-8 * ((i as f64) * 0.7).sin();
        }
        let eval = |sys: &super::System, y: &[f64]| {
            let (mut f, mut q, mut snap) = (vec![0.0; n], vec![0.0; nq], Snapshot::default());
            sys.evaluate(10.0, y, &mut f, Some(&mut q), Some(&mut snap))
                .unwrap();
            (f, q, snap.outputs)
        };
        // the outputs of the loop's components (the others differ at the pressures' round-off
        // between evaluations: the gas-charge inversion is iterative)
        let in_loop: Vec<bool> = (0..sys.components.len())
            .map(|k| sys.exchanges.iter().any(|e| e.component == k))
            .collect();
        let names: Vec<(String, bool)> = sys
            .components
            .iter()
            .zip(&in_loop)
            .flat_map(|(c, &l)| {
                c.outputs()
                    .into_iter()
                    .map(move |o| (format!("{}.{o}", c.name()), l))
            })
            .collect();
        let (exchanges, general) = (sys.exchanges.clone(), sys.general_order.clone());
        for y in [&y0, &y1] {
            // a first evaluation at y, so both below start the fluid-state inversions (the
            // accumulators' gas charge) from the same warm start
            eval(sys, y);
            let (f, q, out) = eval(sys, y);
            sys.exchanges.clear();
            sys.general_order = sys.phase_order.clone();
            let (f2, q2, out2) = eval(sys, y);
            sys.exchanges = exchanges.clone();
            sys.general_order = general.clone();
            for (name, a, b) in [("f", &f, &f2), ("quadrature", &q, &q2), ("output", &out, &out2)] {
                assert_eq!(a.len(), b.len());
                let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                for (i, (x, z)) in a.iter().zip(b.iter()).enumerate() {
                    if name == "output" && !names[i].1 {
                        continue;
                    }
                    assert!(
                        (x - z).abs() <= 1e-12 * scale.max(1e-300) + 1e-12 * x.abs(),
                        "{circuit}: {name}[{i}] ({}): {x} with the loop, {z} without",
                        if name == "output" { names[i].0.as_str() } else { "" }
                    );
                }
            }
        }
    }

    /// The accumulator's (m, U) -> (p, T) inversion recovers the state it was made from, on the
    /// liquid side of the oil-volume floor, at the floor's kink, and on the gas side, from
    /// guesses on either side (the kink made the plain Newton iteration on (p, T) fail at the
    /// TVC gimbal check's start). Expected values: the constructed states themselves.
    #[test]
    fn gas_charged_inversion_crosses_the_volume_floor() {
        let oil = LinearLiquid::builtin("mil-prf-83282").unwrap();
        let (v0, p0, n, vmin) = (6.55e-4, 1.044e7, 1.3, 2e-5);
        let law = VolumeLaw::GasCharged {
            gas_volume_m3: v0,
            precharge_pa: p0,
            polytropic_exponent: n,
            minimum_volume_m3: vmin,
            neck_volume_m3: 1e-5,
        };
        // the pressure at which the oil volume reaches its floor: V0 (1 − (p0/p)^(1/n)) = V_min
        let p_kink = p0 / (1.0 - vmin / v0).powf(n);
        for p in [
            4.5e5,
            p0,
            p_kink * (1.0 - 1e-9),
            p_kink * (1.0 + 1e-9),
            1.2e7,
            2.3e7,
        ] {
            for t in [200.0, 290.0] {
                let m = law.gas_volume(p).0 / oil.specific_volume(p, t);
                let u_total = m * oil.internal_energy(p, t);
                for guess in [(4.5e5, 290.0), (2.3e7, 250.0), (p_kink, t)] {
                    let (pp, tt) = gas_charged_state(&oil, &law, m, u_total, guess)
                        .unwrap_or_else(|| panic!("no inversion at p {p}, T {t}, guess {guess:?}"));
                    // below the kink the volume is fixed and p is fixed to the liquid's stiffness
                    assert!(
                        (pp - p).abs() < 1e-9 * p + 1e-3,
                        "p {pp} for {p} (T {t}, guess {guess:?})"
                    );
                    assert!((tt - t).abs() < 1e-9, "T {tt} for {t} (p {p})");
                }
            }
        }
    }

    /// A table through points of a linear law is that law (the two have closed forms of their
    /// own), and E(T) and T(E) invert each other inside, below and above the table.
    #[test]
    fn capacitance_table_matches_linear_law_and_inverts() {
        let lin = Capacitance {
            c0_j_per_k: 400.0,
            slope_j_per_k2: 2.0,
            reference_k: 100.0,
            table: None,
        };
        let ts = vec![100.0, 150.0, 250.0, 300.0];
        let tab = Capacitance::table(
            CapacitanceTable::new(ts.clone(), ts.iter().map(|&t| lin.at(t)).collect()).unwrap(),
        );
        for t in [100.0, 120.0, 151.0, 249.0, 299.9] {
            assert!((tab.at(t) - lin.at(t)).abs() < 1e-9, "C at {t}");
            // energies agree up to the constant below the table (C held at C(100 K) below it)
            let de_tab = tab.energy(t) - tab.energy(100.0);
            let de_lin = lin.energy(t) - lin.energy(100.0);
            assert!((de_tab - de_lin).abs() < 1e-9 * de_lin.abs().max(1.0), "E at {t}");
        }
        for t in [40.0, 100.0, 133.3, 250.0, 277.7, 300.0, 420.0] {
            let back = tab.temperature(tab.energy(t));
            assert!((back - t).abs() < 1e-10, "T(E(T)) at {t}: {back}");
            // the fused inversion: the same T and C(T) of the table's interpolation
            for c in [&tab, &lin] {
                let (tt, cap) = c.temperature_and_capacitance(c.energy(t));
                assert!((tt - c.temperature(c.energy(t))).abs() < 1e-12 * t, "T at {t}");
                assert!(
                    (cap - c.at(tt)).abs() < 1e-10 * cap,
                    "C at {t}: {cap} vs {}",
                    c.at(tt)
                );
            }
        }
        assert!(CapacitanceTable::new(vec![1.0, 1.0], vec![1.0, 2.0]).is_err());
        assert!(CapacitanceTable::new(vec![1.0, 2.0], vec![1.0, 0.0]).is_err());
    }

    /// The bucket lookup finds the segment a binary search finds (the largest i with
    /// x_i <= x), on uneven points, at the points themselves and next to them.
    #[test]
    fn segment_index_matches_a_binary_search() {
        let xs: [f64; 14] = [
            50.0, 65.0, 80.0, 90.0, 100.0, 125.0, 150.0, 175.0, 200.0, 250.0, 300.0, 350.0, 500.0, 500.5,
        ];
        let index = super::SegmentIndex::new(&xs);
        let mut probes: Vec<f64> = xs[1..xs.len() - 1]
            .iter()
            .flat_map(|&x| [x, x.next_down(), x.next_up()])
            .collect();
        let mut rng = crate::rng::SplitMix64(3);
        probes.extend((0..2000).map(|_| 50.0 + 450.5 * rng.uniform()));
        for x in probes.into_iter().filter(|&x| x > xs[0] && x < xs[xs.len() - 1]) {
            let expected = xs.partition_point(|&v| v <= x) - 1;
            assert_eq!(index.segment(&xs, x), expected, "x = {x}");
        }
    }
}
