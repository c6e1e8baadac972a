//! Synthetic data with known truth for the fits (PHYSICS.md V4, V15, V17 and a two-lump
//! "reservoir"), used by the tests, the benchmark and `examples/make_fit_data.rs` (which
//! writes the shipped CSVs in `fits/data/`). Every generator takes its own fixed-seed [`Rng`],
//! so a data set is reproducible from its seed.
//!
//! ```
//! use lumpkit::fit::synthetic::{case_drain_v15, Rng};
//! let d = case_drain_v15(&mut Rng::new(1), 200);
//! assert_eq!(d.temperature_k.len(), 200);
//! ```

use crate::fit::fluids::Fluid;
use crate::fit::thermal_mass::metal_temperature;

/// A small fixed-seed generator (xorshift64* with a splitmix64 seed scramble); not for
/// cryptography, only for reproducible noise.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        Self {
            state: z.max(1),
            spare: None,
        }
    }
    fn next_u64(&mut self) -> u64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// 60 °F and 250 °F in K (PHYSICS.md 6.1).
pub const T_60F_K: f64 = 288.705_555_555_555_6;
/// 250 °F in K.
pub const T_250F_K: f64 = 394.261_111_111_111_1;
/// 1 gpm in m³/s (PHYSICS.md 0.2).
pub const GPM: f64 = 3.785_411_784e-3 / 60.0;

/// The V15 truth (PHYSICS.md 6.4 item 5 defaults, 8 V15).
#[derive(Debug, Clone, Copy)]
pub struct CaseDrainTruth {
    /// Exponent n = 4.4.
    pub exponent: f64,
    /// T_ref = 60 °F.
    pub reference_temperature_k: f64,
    /// Q_ref = 0.25 gpm at T_ref and zero discharge.
    pub reference_flow_m3_per_s: f64,
    /// k_Q = 0.3.
    pub discharge_coefficient: f64,
    /// Q_d,max = 25 gpm.
    pub max_discharge_flow_m3_per_s: f64,
    /// Share of the pump's loss heat leaving by the case drain (0.77, [T]).
    pub loss_heat_share: f64,
    /// Overall pump efficiency (0.85, PHYSICS.md 6.4).
    pub efficiency: f64,
    /// Discharge pressure (3250 psi gauge).
    pub discharge_pressure_gauge_pa: f64,
}

/// The V15 truth.
pub const V15: CaseDrainTruth = CaseDrainTruth {
    exponent: 4.4,
    reference_temperature_k: T_60F_K,
    reference_flow_m3_per_s: 0.25 * GPM,
    discharge_coefficient: 0.3,
    max_discharge_flow_m3_per_s: 25.0 * GPM,
    loss_heat_share: 0.77,
    efficiency: 0.85,
    discharge_pressure_gauge_pa: 3250.0 * 6_894.757_293_168,
};

/// A breadboard-style case-drain log, SI.
#[derive(Debug, Clone, Default)]
pub struct CaseDrainData {
    /// Time (s).
    pub time_s: Vec<f64>,
    /// Measured pump inlet temperature (K): the temperature of the law.
    pub temperature_k: Vec<f64>,
    /// Measured case-drain flow (m³/s).
    pub flow_m3_per_s: Vec<f64>,
    /// Main discharge flow (m³/s).
    pub discharge_flow_m3_per_s: Vec<f64>,
    /// Measured case (drain) temperature (K).
    pub case_temperature_k: Vec<f64>,
    /// Shaft power (W).
    pub shaft_power_w: Vec<f64>,
    /// Discharge pressure, gauge (Pa).
    pub discharge_pressure_gauge_pa: Vec<f64>,
}

/// V15: `Q = Q_ref (T/T_ref)^4.4 (1 + 0.3 Q_d/Q_max)`, T from 60 °F to 250 °F (289–394 K)
/// over the log, `n` samples one second apart, 3 % log-normal flow noise, ±0.5 K uniform
/// temperature noise; the discharge flow steps through 0.2, 0.4, ..., 1.0 of Q_max every
/// 7 samples. The loss-heat columns follow `T_case = T_in + share P_loss/(ρ c_p Q_cd)` with
/// `P_loss = P_sh − Q_d Δp`, `P_sh = Q_d Δp/η`, MIL-PRF-83282 properties at the mean of inlet
/// and case temperature, 1 % shaft-power noise and ±0.5 K on the case temperature.
pub fn case_drain_v15(rng: &mut Rng, n: usize) -> CaseDrainData {
    let tr = V15;
    let fluid = Fluid::builtin("mil-prf-83282").unwrap_or_else(|_| Fluid::constant(845.0, 2050.0));
    let mut d = CaseDrainData::default();
    for i in 0..n {
        let f = i as f64 / (n.max(2) - 1) as f64;
        let t_true = T_60F_K + f * (T_250F_K - T_60F_K);
        let qd = tr.max_discharge_flow_m3_per_s * (0.2 * ((i / 7) % 5 + 1) as f64);
        let q_true = tr.reference_flow_m3_per_s
            * (t_true / tr.reference_temperature_k).powf(tr.exponent)
            * (1.0 + tr.discharge_coefficient * qd / tr.max_discharge_flow_m3_per_s);
        let q = q_true * (0.03 * rng.normal()).exp();
        let t_meas = t_true + (rng.uniform() - 0.5);
        let dp = tr.discharge_pressure_gauge_pa * (1.0 + 0.005 * rng.normal());
        let hydraulic = qd * dp;
        let shaft = hydraulic / tr.efficiency;
        let loss = shaft - hydraulic;
        // T_case from the share, properties at the mean temperature (fixed point).
        let mut t_case = t_true + 10.0;
        for _ in 0..20 {
            let tm = 0.5 * (t_true + t_case);
            t_case =
                t_true + tr.loss_heat_share * loss / (fluid.density(tm) * fluid.specific_heat(tm) * q_true);
        }
        d.time_s.push(i as f64);
        d.temperature_k.push(t_meas);
        d.flow_m3_per_s.push(q);
        d.discharge_flow_m3_per_s.push(qd);
        d.case_temperature_k.push(t_case + (rng.uniform() - 0.5));
        d.shaft_power_w.push(shaft * (1.0 + 0.01 * rng.normal()));
        d.discharge_pressure_gauge_pa.push(dp);
    }
    d
}

/// Cooler truth (PHYSICS.md 4.4, [E Eq 26]).
pub const COOLER_A_W_PER_K: f64 = 34.1;
/// b (W/K).
pub const COOLER_B_W_PER_K: f64 = 96.9;
/// Fan pressure-drop normalisation (Pa).
pub const COOLER_DP_REF_PA: f64 = 15e5;
/// Cooler flow normalisation (m³/s).
pub const COOLER_FLOW_REF_M3_PER_S: f64 = 5.54e-4;

/// An idling-excavator cooler log, SI.
#[derive(Debug, Clone, Default)]
pub struct CoolerData {
    /// Charge-pump pressure upstream of the fan motor, gauge (Pa).
    pub p_cp_gauge_pa: Vec<f64>,
    /// Low-pressure line, gauge (Pa).
    pub p_lp_gauge_pa: Vec<f64>,
    /// Cooler flow (m³/s).
    pub flow_m3_per_s: Vec<f64>,
    /// Cooler inlet (K).
    pub hot_k: Vec<f64>,
    /// Cooler outlet (K).
    pub cool_k: Vec<f64>,
    /// Ambient (K).
    pub ambient_k: Vec<f64>,
}

/// Cooler points for the given (fan Δp, flow) pairs, with `noise` relative noise on the heat
/// rejected; HLP32 properties at the mean oil temperature.
pub fn cooler_points(rng: &mut Rng, design: &[(f64, f64)], noise: f64) -> CoolerData {
    let fluid = Fluid::builtin("hlp32").unwrap_or_else(|_| Fluid::constant(858.0, 1975.0));
    let mut d = CoolerData::default();
    for (i, &(dp, q)) in design.iter().enumerate() {
        let k = COOLER_A_W_PER_K * dp / COOLER_DP_REF_PA + COOLER_B_W_PER_K * q / COOLER_FLOW_REF_M3_PER_S;
        let amb = 293.15 + 8.0 * rng.uniform();
        let hot = amb + 25.0 + 15.0 * ((i * 7) % 11) as f64 / 10.0;
        let rej = k * (hot - amb) * (1.0 + noise * rng.normal());
        let mut cool = hot - 5.0;
        for _ in 0..20 {
            let tm = 0.5 * (hot + cool);
            cool = hot - rej / (fluid.density(tm) * fluid.specific_heat(tm) * q);
        }
        let p_lp = 5e5 + 1e5 * rng.uniform();
        d.p_cp_gauge_pa.push(p_lp + dp);
        d.p_lp_gauge_pa.push(p_lp);
        d.flow_m3_per_s.push(q);
        d.hot_k.push(hot);
        d.cool_k.push(cool);
        d.ambient_k.push(amb);
    }
    d
}

/// V4 decorrelated design: 6 idle speeds (0.5..1.0 of maximum; flow ∝ speed) times 5
/// proportional-valve settings (fan Δp = 15 bar x setting x speed², settings 0.2..2.2), 30
/// points. With 1 % noise this gives σ(a) ≈ 1.1 % and σ(b) ≈ 0.5 %, so ±2 % on `a` is about
/// 1.8 σ (a 20-point grid over settings 0.5..1.4 gives σ(a) ≈ 2.6 %, too wide for ±2 %).
pub fn cooler_v4_design() -> Vec<(f64, f64)> {
    let mut v = Vec::new();
    for i in 0..6 {
        let s = 0.5 + 0.1 * i as f64;
        for setting in [0.2, 0.7, 1.2, 1.7, 2.2] {
            v.push((COOLER_DP_REF_PA * setting * s * s, COOLER_FLOW_REF_M3_PER_S * s));
        }
    }
    v
}

/// V4 idle-speed-only design: `n` speeds evenly from `lo` to 1.0 of maximum, fan Δp = 15 bar
/// x speed² and flow = Q_ref x speed (correlated).
pub fn cooler_idle_only_design(lo: f64, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let s = lo + (1.0 - lo) * i as f64 / (n.max(2) - 1) as f64;
            (COOLER_DP_REF_PA * s * s, COOLER_FLOW_REF_M3_PER_S * s)
        })
        .collect()
}

/// V17 truth: C = 1.972 kJ/K (9.45 lb CRES), UA = 20 W/K.
pub const V17_CAPACITANCE_J_PER_K: f64 = 1972.0;
/// V17 UA (W/K).
pub const V17_CONDUCTANCE_W_PER_K: f64 = 20.0;

/// A lump transient: time, fluid temperature and heat absorbed (cumulative), SI.
#[derive(Debug, Clone, Default)]
pub struct LumpData {
    /// Time (s).
    pub time_s: Vec<f64>,
    /// Fluid temperature (K).
    pub fluid_k: Vec<f64>,
    /// Heat absorbed since t = 0 (J).
    pub heat_j: Vec<f64>,
    /// Quasi-steady (c_p = 0) heat through the other walls since t = 0 (J); zero when none.
    pub cp_off_heat_j: Vec<f64>,
}

/// The fluid ramp from `from` to `to` over `duration` s, then held.
pub fn ramp(t: f64, from: f64, to: f64, duration: f64) -> f64 {
    if duration <= 0.0 {
        return to;
    }
    from + (to - from) * (t / duration).clamp(0.0, 1.0)
}

/// V17: one lump (C, UA) under the 60 → 250 °F ramp over 480 s, sampled every `dt` s to
/// `t_end`, with normal noise of `noise` times the largest absorbed heat.
pub fn lump_ramp_v17(rng: &mut Rng, dt: f64, t_end: f64, noise: f64) -> LumpData {
    let n = (t_end / dt).round() as usize + 1;
    let time: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
    let mut grid = time.clone();
    grid.push(480.0);
    grid.sort_by(f64::total_cmp);
    grid.dedup();
    let tf: Vec<f64> = grid.iter().map(|t| ramp(*t, T_60F_K, T_250F_K, 480.0)).collect();
    let tau = V17_CAPACITANCE_J_PER_K / V17_CONDUCTANCE_W_PER_K;
    let tm = metal_temperature(&grid, &tf, tau, T_60F_K);
    let mut d = LumpData::default();
    let mut e_max: f64 = 0.0;
    for (k, t) in grid.iter().enumerate() {
        if time.iter().any(|x| x == t) {
            d.time_s.push(*t);
            d.fluid_k.push(tf[k]);
            let e = V17_CAPACITANCE_J_PER_K * (tm[k] - T_60F_K);
            e_max = e_max.max(e.abs());
            d.heat_j.push(e);
            d.cp_off_heat_j.push(0.0);
        }
    }
    for e in d.heat_j.iter_mut().skip(1) {
        *e += noise * e_max * rng.normal();
    }
    d
}

/// Two-lump "reservoir" truth: a fast lump (share `fast_share` of the capacitance, time
/// constant `tau_fast_s`) and a slow one (`tau_slow_s`), total capacitance `total_j_per_k`,
/// under a fluid ramp `from` → `to` over `ramp_s`; plus the quasi-steady heat `G (T_f − T_amb)`
/// that enters from the fluid and leaves through the shell to ambient (the c_p-off heat,
/// subtracted before fitting). Noise is
/// relative to the largest absorbed heat.
#[derive(Debug, Clone, Copy)]
pub struct TwoLumpTruth {
    /// Total capacitance (J/K).
    pub total_j_per_k: f64,
    /// Share of the fast lump.
    pub fast_share: f64,
    /// Fast time constant (s).
    pub tau_fast_s: f64,
    /// Slow time constant (s).
    pub tau_slow_s: f64,
    /// Fluid ramp start (K).
    pub from_k: f64,
    /// Fluid ramp end (K).
    pub to_k: f64,
    /// Ramp duration (s).
    pub ramp_s: f64,
    /// Shell conductance to ambient (W/K).
    pub shell_w_per_k: f64,
    /// Ambient (K).
    pub ambient_k: f64,
}

/// The shipped reservoir case: 35 lb CRES (c = 460.55 J/(kg K), 0.11 BTU/(lb °F)); 83 % of
/// its capacitance in a fast lump (τ = 60 s), 17 % in a slow one (τ = 4000 s); 60 → 120 °F
/// over 600 s (a flight segment); shell 1.5 W/K to a 80 °F purge.
pub const RESERVOIR: TwoLumpTruth = TwoLumpTruth {
    total_j_per_k: 35.0 * 0.453_592_37 * 460.548,
    fast_share: 0.83,
    tau_fast_s: 60.0,
    tau_slow_s: 4000.0,
    from_k: T_60F_K,
    to_k: 322.038_888_888_888_9,
    ramp_s: 600.0,
    shell_w_per_k: 1.5,
    ambient_k: 299.816_666_666_666_7,
};

/// Sample a [`TwoLumpTruth`] every `dt` s to `t_end`.
pub fn two_lump(rng: &mut Rng, truth: &TwoLumpTruth, dt: f64, t_end: f64, noise: f64) -> LumpData {
    let n = (t_end / dt).round() as usize + 1;
    let time: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
    let tf: Vec<f64> = time
        .iter()
        .map(|t| ramp(*t, truth.from_k, truth.to_k, truth.ramp_s))
        .collect();
    let fast = metal_temperature(&time, &tf, truth.tau_fast_s, truth.from_k);
    let slow = metal_temperature(&time, &tf, truth.tau_slow_s, truth.from_k);
    let c1 = truth.fast_share * truth.total_j_per_k;
    let c2 = truth.total_j_per_k - c1;
    let mut d = LumpData::default();
    let mut loss = 0.0;
    let mut e_max: f64 = 0.0;
    for k in 0..n {
        if k > 0 {
            // Trapezoid is exact for the piecewise-linear fluid temperature.
            let dt = time[k] - time[k - 1];
            loss += truth.shell_w_per_k * dt * (0.5 * (tf[k] + tf[k - 1]) - truth.ambient_k);
        }
        let e = c1 * (fast[k] - truth.from_k) + c2 * (slow[k] - truth.from_k);
        e_max = e_max.max(e.abs());
        d.time_s.push(time[k]);
        d.fluid_k.push(tf[k]);
        d.heat_j.push(e + loss);
        d.cp_off_heat_j.push(loss);
    }
    for e in d.heat_j.iter_mut().skip(1) {
        *e += noise * e_max * rng.normal();
    }
    d
}
