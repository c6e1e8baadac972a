//! Inputs and controls: named scalar signals that parameters of components read.
//!
//! | kind | value | discontinuities |
//! |---|---|---|
//! | `constant` | c | – |
//! | `table` | piecewise-linear (or `step`, or `cubic`: monotone C¹ PCHIP) in time, optionally periodic; CSV time series too | step tables: a breakpoint at every jump; linear and cubic tables: none (the integrator steps across samples, PHYSICS.md 1.6; a cubic trace has a continuous slope, so the integrator's error test and the energy quadratures see no kinks) |
//! | `sine` | `offset + amplitude sin(2π (t − start)/period + phase)` inside `[start, stop)` | at start and stop |
//! | `gain` | `gain · input + offset` | – |
//! | `sum` | `Σ gains_i · inputs_i + offset` | – |
//! | `product` | `Π inputs_i` | – |
//! | `abs` | `|input|` | a kink at every zero of the input |
//! | `max`, `min` | the largest / smallest input | kinks where inputs cross (stepped across, not located) |
//! | `rate` | `d input/dt`: the slope of a table (a measured trace: its interpolant's slope), sine, or of gains, sums, products, max/min of them | a jump at every sample of a linear table (stepped across, PHYSICS.md 1.6) |
//! | `duty-cycle` | 1 while `(t − start − lag) mod P ∈ [0, d P)`, else 0; `d` is sampled from its source at the start of each of its periods and held (PHYSICS.md 6.5, V19) | breakpoints at every switch |
//! | `pid` | `clamp(bias + k_p (e + I/T_i))`, `e = setpoint − measured`; continuous (`dI/dt = e + (u − u_raw)/k_p`: back-calculation anti-windup with tracking time T_i, smooth at the limits) or sampled every `sample_period_s` (conditional integration: `I` is not updated while the output is clamped and `e` would drive it further) | sampled: a breakpoint at every sample |
//! | `threshold` | 1 once `measured` rises above `on_above`, 0 once it falls below `off_below` (hysteresis) | state events, located on the dense output |

use super::port::Port;
use super::system::FluidState;

/// A value or a signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// A constant.
    Value(f64),
    /// A signal, by index.
    Signal(usize),
}

impl Source {
    fn get(&self, signals: &[f64]) -> f64 {
        match *self {
            Source::Value(v) => v,
            Source::Signal(k) => signals[k],
        }
    }
}

/// What a controller or threshold measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measure {
    /// Fluid lump temperature (K).
    FluidTemperature(usize),
    /// Fluid lump pressure (Pa).
    FluidPressure(usize),
    /// Thermal node temperature (K).
    ThermalTemperature(usize),
    /// Fluid lump volume (m³): an open tank's oil at its level, an accumulator's oil, a
    /// cylinder chamber.
    FluidVolume(usize),
    /// Another signal.
    Signal(usize),
}

/// Interpolation of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Piecewise linear, held constant outside the table.
    Linear,
    /// The value of the last sample at or before t.
    Step,
    /// Monotone piecewise-cubic Hermite (PCHIP, Fritsch–Carlson with the Fritsch–Butland
    /// slopes): C¹, so the slope of a measured trace (an imposed pressure's dp/dt, a piston
    /// speed) is continuous and the integrator steps across samples without error-test
    /// failures; no overshoot where the trace is monotone.
    Cubic,
}

/// A signal's definition and discrete state.
#[derive(Debug, Clone, PartialEq)]
pub enum SignalKind {
    /// Constant.
    Constant(f64),
    /// Time table.
    Table {
        /// Times (s), increasing.
        time_s: Vec<f64>,
        /// Values.
        values: Vec<f64>,
        /// Interpolation.
        interpolation: Interpolation,
        /// Repeat with this period (s).
        period_s: Option<f64>,
        /// The last lookup's interval and PCHIP slopes ([`TableHint`]).
        hint: TableHint,
    },
    /// Sine wave.
    Sine {
        /// Offset.
        offset: f64,
        /// Amplitude.
        amplitude: f64,
        /// Period (s).
        period_s: f64,
        /// Phase (rad).
        phase_rad: f64,
        /// Start (s).
        start_s: f64,
        /// Stop (s).
        stop_s: f64,
    },
    /// `gain · input + offset`.
    Gain {
        /// Input signal.
        input: usize,
        /// Gain.
        gain: f64,
        /// Offset.
        offset: f64,
    },
    /// `Σ gain_i · input_i + offset`.
    Sum {
        /// Input signals.
        inputs: Vec<usize>,
        /// Gains (one per input).
        gains: Vec<f64>,
        /// Offset.
        offset: f64,
    },
    /// `Π input_i` (a schedule times a switch).
    Product {
        /// Input signals.
        inputs: Vec<usize>,
    },
    /// `|input|` (the net supply-to-return flow of a double-acting cylinder).
    Abs {
        /// Input signal.
        input: usize,
    },
    /// The largest input (the high-side port pressure of an over-centre pump).
    Max {
        /// Input signals.
        inputs: Vec<usize>,
    },
    /// The smallest input.
    Min {
        /// Input signals.
        inputs: Vec<usize>,
    },
    /// `gain · measured + offset`: a state of the network as a signal (a wetted area that
    /// follows a tank's level: `gain` the wall perimeter over the section, `offset` the bottom).
    Measured {
        /// What it reads.
        measured: Measure,
        /// Gain (units of the output per unit of the measure).
        gain: f64,
        /// Offset (units of the output).
        offset: f64,
    },
    /// `d input/dt` (a piston speed from a measured position trace).
    Rate {
        /// Input signal.
        input: usize,
    },
    /// Duty-cycled on/off (0 or 1).
    DutyCycle {
        /// Period P (s).
        period_s: f64,
        /// Lag L (s).
        lag_s: f64,
        /// Start of the first period (s) (before start + lag the output is 0).
        start_s: f64,
        /// Duty d ∈ [0, 1].
        duty: Source,
        /// Held duty of the current period.
        held: f64,
        /// Current output.
        on: bool,
        /// Start of the current period (s).
        period_start: f64,
    },
    /// PID controller.
    Pid {
        /// Measured quantity.
        measured: Measure,
        /// Setpoint.
        setpoint: Source,
        /// Proportional gain (output per unit error).
        kp: f64,
        /// Integral time (s); infinite for no integral action.
        ti_s: f64,
        /// Output at zero error and zero integral.
        bias: f64,
        /// Output limits.
        min: f64,
        /// Output limits.
        max: f64,
        /// Sample period (s): `None` for a continuous controller.
        sample_period_s: Option<f64>,
        /// Start of sampling (s).
        start_s: f64,
        /// Sampled integral (sampled controller) and held output.
        integral: f64,
        /// Held output (sampled controller).
        held: f64,
        /// Initial integral (continuous controller).
        initial_integral: f64,
    },
    /// Hysteresis threshold (0 or 1).
    Threshold {
        /// Measured quantity.
        measured: Measure,
        /// Switch on above.
        on_above: f64,
        /// Switch off below.
        off_below: f64,
        /// Current output.
        on: bool,
    },
}

/// A named signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    /// Name.
    pub name: String,
    /// Definition.
    pub kind: SignalKind,
}

/// What a signal sees while it evaluates.
pub struct SignalContext<'a> {
    /// Values of the signals (earlier ones already updated).
    pub signals: &'a [f64],
    /// The signal definitions (for `rate`, which needs its input's slope).
    pub all: &'a [Signal],
    /// Fluid node states.
    pub fluid: &'a [FluidState],
    /// Thermal temperatures.
    pub thermal: &'a [f64],
}

fn measure(m: Measure, ctx: &SignalContext) -> f64 {
    match m {
        Measure::FluidTemperature(i) => ctx.fluid[i].t,
        Measure::FluidPressure(i) => ctx.fluid[i].p,
        Measure::ThermalTemperature(j) => ctx.thermal[j],
        Measure::FluidVolume(i) => ctx.fluid[i].volume,
        Measure::Signal(k) => ctx.signals[k],
    }
}

/// Tolerance for "at a breakpoint" (s).
pub const BREAKPOINT_TOLERANCE_S: f64 = 1e-9;

impl Signal {
    /// Continuous states: (name, absolute tolerance).
    pub fn states(&self) -> Vec<(String, f64)> {
        match &self.kind {
            SignalKind::Pid {
                sample_period_s: None,
                ti_s,
                ..
            } if ti_s.is_finite() => vec![("integral".into(), 1e-6)],
            _ => Vec::new(),
        }
    }

    /// Initial values of the continuous states.
    pub fn initial_states(&self) -> Vec<f64> {
        match &self.kind {
            SignalKind::Pid {
                sample_period_s: None,
                ti_s,
                initial_integral,
                ..
            } if ti_s.is_finite() => vec![*initial_integral],
            _ => Vec::new(),
        }
    }

    /// Ports it measures.
    pub fn measured_ports(&self) -> Vec<Port> {
        let m = match &self.kind {
            SignalKind::Pid {
                measured,
                sample_period_s: None,
                ..
            } => Some(*measured),
            SignalKind::Threshold { measured, .. } | SignalKind::Measured { measured, .. } => Some(*measured),
            _ => None,
        };
        match m {
            Some(Measure::FluidTemperature(i) | Measure::FluidPressure(i) | Measure::FluidVolume(i)) => {
                vec![Port::Fluid(i)]
            }
            Some(Measure::ThermalTemperature(j)) => vec![Port::Thermal(j)],
            _ => Vec::new(),
        }
    }

    /// Signals it reads.
    pub fn inputs(&self) -> Vec<usize> {
        let mut v = Vec::new();
        let mut src = |s: &Source| {
            if let Source::Signal(k) = s {
                v.push(*k)
            }
        };
        match &self.kind {
            SignalKind::Gain { input, .. } | SignalKind::Abs { input } | SignalKind::Rate { input } => {
                return vec![*input]
            }
            SignalKind::Sum { inputs, .. }
            | SignalKind::Product { inputs }
            | SignalKind::Max { inputs }
            | SignalKind::Min { inputs } => return inputs.clone(),
            SignalKind::DutyCycle { duty, .. } => src(duty),
            SignalKind::Pid {
                setpoint, measured, ..
            } => {
                src(setpoint);
                if let Measure::Signal(k) = measured {
                    v.push(*k);
                }
            }
            SignalKind::Threshold {
                measured: Measure::Signal(k),
                ..
            }
            | SignalKind::Measured {
                measured: Measure::Signal(k),
                ..
            } => v.push(*k),
            _ => {}
        }
        v
    }

    /// Whether its value depends on node states during a continuous evaluation.
    pub fn depends_on_measure(&self, all: &[Signal]) -> bool {
        !self.measured_ports().is_empty()
            || self
                .inputs()
                .iter()
                .any(|&k| k < all.len() && all[k].depends_on_measure(all))
    }

    /// Initial value (before any evaluation).
    pub fn initial_value(&self) -> f64 {
        match &self.kind {
            SignalKind::Constant(c) => *c,
            SignalKind::Table { values, .. } => values.first().copied().unwrap_or(0.0),
            _ => 0.0,
        }
    }

    /// Value at `t`.
    pub fn value(&self, t: f64, states: &[f64], ctx: &SignalContext) -> f64 {
        match &self.kind {
            SignalKind::Constant(c) => *c,
            SignalKind::Table {
                time_s,
                values,
                interpolation,
                period_s,
                hint,
            } => table_value_hinted(time_s, values, *interpolation, *period_s, t, hint).0,
            SignalKind::Sine {
                offset,
                amplitude,
                period_s,
                phase_rad,
                start_s,
                stop_s,
            } => {
                if t >= *start_s && t < *stop_s {
                    offset
                        + amplitude
                            * (2.0 * std::f64::consts::PI * (t - phase_origin(*start_s)) / period_s
                                + phase_rad)
                                .sin()
                } else {
                    *offset
                }
            }
            SignalKind::Gain { input, gain, offset } => gain * ctx.signals[*input] + offset,
            SignalKind::Sum {
                inputs,
                gains,
                offset,
            } => {
                offset
                    + inputs
                        .iter()
                        .zip(gains)
                        .map(|(&k, g)| g * ctx.signals[k])
                        .sum::<f64>()
            }
            SignalKind::Product { inputs } => inputs.iter().map(|&k| ctx.signals[k]).product(),
            SignalKind::Abs { input } => ctx.signals[*input].abs(),
            SignalKind::Measured {
                measured,
                gain,
                offset,
            } => gain * measure(*measured, ctx) + offset,
            SignalKind::Max { inputs } => inputs
                .iter()
                .map(|&k| ctx.signals[k])
                .fold(f64::NEG_INFINITY, f64::max),
            SignalKind::Min { inputs } => inputs
                .iter()
                .map(|&k| ctx.signals[k])
                .fold(f64::INFINITY, f64::min),
            SignalKind::Rate { input } => ctx
                .all
                .get(*input)
                .map_or(0.0, |s| s.continuous_slope(t, ctx.all)),
            SignalKind::DutyCycle { on, .. } => f64::from(u8::from(*on)),
            SignalKind::Pid {
                measured,
                setpoint,
                kp,
                ti_s,
                bias,
                min,
                max,
                sample_period_s,
                held,
                ..
            } => match sample_period_s {
                Some(_) => *held,
                None => {
                    let e = setpoint.get(ctx.signals) - measure(*measured, ctx);
                    let i = if ti_s.is_finite() { states[0] / ti_s } else { 0.0 };
                    (bias + kp * (e + i)).clamp(*min, *max)
                }
            },
            SignalKind::Threshold { on, .. } => f64::from(u8::from(*on)),
        }
    }

    /// dvalue/dt (for imposed pressures: the interpolant's slope).
    pub fn slope(&self, t: f64, all: &[Signal]) -> f64 {
        match &self.kind {
            SignalKind::Table {
                time_s,
                values,
                interpolation,
                period_s,
                hint,
            } => table_value_hinted(time_s, values, *interpolation, *period_s, t, hint).1,
            SignalKind::Sine {
                amplitude,
                period_s,
                phase_rad,
                start_s,
                stop_s,
                ..
            } if t >= *start_s && t < *stop_s => {
                let w = 2.0 * std::f64::consts::PI / period_s;
                // the phase counts from the start, or from t = 0 for a sine without one
                amplitude * w * (w * (t - phase_origin(*start_s)) + phase_rad).cos()
            }
            SignalKind::Gain { input, gain, .. } => match all.get(*input) {
                Some(s) => gain * s.slope(t, all),
                None => 0.0,
            },
            SignalKind::Sum { inputs, gains, .. } => inputs
                .iter()
                .zip(gains)
                .map(|(&k, g)| all.get(k).map_or(0.0, |s| g * s.slope(t, all)))
                .sum(),
            SignalKind::Product { inputs } => {
                // product rule over time-only inputs (the values of a time-only signal are
                // recomputed here from its kind)
                let vals: Vec<f64> = inputs
                    .iter()
                    .map(|&k| all.get(k).map_or(0.0, |s| s.time_value(t, all)))
                    .collect();
                let mut total = 0.0;
                for (i, &k) in inputs.iter().enumerate() {
                    let d = all.get(k).map_or(0.0, |s| s.slope(t, all));
                    let others: f64 = vals
                        .iter()
                        .enumerate()
                        .filter(|(j, _)| *j != i)
                        .map(|(_, v)| v)
                        .product();
                    total += d * others;
                }
                total
            }
            SignalKind::Max { inputs } | SignalKind::Min { inputs } => {
                let pick_max = matches!(self.kind, SignalKind::Max { .. });
                let mut best: Option<(f64, usize)> = None;
                for &k in inputs {
                    let v = all.get(k).map_or(0.0, |s| s.time_value(t, all));
                    let better = match best {
                        None => true,
                        Some((b, _)) => (pick_max && v > b) || (!pick_max && v < b),
                    };
                    if better {
                        best = Some((v, k));
                    }
                }
                best.and_then(|(_, k)| all.get(k))
                    .map_or(0.0, |s| s.slope(t, all))
            }
            _ => 0.0,
        }
    }

    /// Value at `t` of a signal that depends on time only (tables, sines, constants and gains,
    /// sums, products, max/min and rates of them); 0 for state-dependent kinds. Used for the
    /// slopes of products and max/min, which need their inputs' values.
    pub fn time_value(&self, t: f64, all: &[Signal]) -> f64 {
        let v = |k: usize| all.get(k).map_or(0.0, |s| s.time_value(t, all));
        match &self.kind {
            SignalKind::Constant(_) | SignalKind::Table { .. } | SignalKind::Sine { .. } => {
                let ctx = SignalContext {
                    signals: &[],
                    fluid: &[],
                    thermal: &[],
                    all,
                };
                self.value(t, &[], &ctx)
            }
            SignalKind::Gain { input, gain, offset } => gain * v(*input) + offset,
            SignalKind::Sum {
                inputs,
                gains,
                offset,
            } => offset + inputs.iter().zip(gains).map(|(&k, g)| g * v(k)).sum::<f64>(),
            SignalKind::Product { inputs } => inputs.iter().map(|&k| v(k)).product(),
            SignalKind::Abs { input } => v(*input).abs(),
            SignalKind::Max { inputs } => inputs.iter().map(|&k| v(k)).fold(f64::NEG_INFINITY, f64::max),
            SignalKind::Min { inputs } => inputs.iter().map(|&k| v(k)).fold(f64::INFINITY, f64::min),
            SignalKind::Rate { input } => all.get(*input).map_or(0.0, |s| s.continuous_slope(t, all)),
            _ => 0.0,
        }
    }

    /// The rate a `rate` signal reports: for a linear table, the central-difference slopes at
    /// the samples, interpolated linearly (continuous, exact for a quadratic trace). The
    /// interpolant's own slope jumps at every sample of a measured trace, and a piston speed
    /// that jumps makes every algebraic node it reaches (a wall surface, a passage wall) jump
    /// with it, which the integrator cannot step across. Other kinds: [`Signal::slope`].
    pub fn continuous_slope(&self, t: f64, all: &[Signal]) -> f64 {
        match &self.kind {
            SignalKind::Table {
                time_s,
                values,
                interpolation: Interpolation::Linear,
                period_s: None,
                ..
            } if time_s.len() >= 2 => central_slope(time_s, values, t),
            _ => self.slope(t, all),
        }
    }

    /// Rates of the continuous states.
    pub fn rates(&self, _t: f64, states: &[f64], ctx: &SignalContext, out: &mut [f64]) {
        if let SignalKind::Pid {
            measured,
            setpoint,
            kp,
            ti_s,
            bias,
            min,
            max,
            ..
        } = &self.kind
        {
            let e = setpoint.get(ctx.signals) - measure(*measured, ctx);
            let raw = bias + kp * (e + states[0] / ti_s);
            // back-calculation anti-windup with tracking time T_t = T_i (Åström & Hägglund): a
            // continuous right-hand side, so the integrator never chatters at the limit
            let sat = raw.clamp(*min, *max);
            out[0] = if *kp != 0.0 { e + (sat - raw) / kp } else { e };
        }
    }

    /// The next time after `t` where this signal is discontinuous (`INFINITY` if none).
    pub fn next_breakpoint(&self, t: f64) -> f64 {
        let eps = BREAKPOINT_TOLERANCE_S;
        match &self.kind {
            SignalKind::Table {
                time_s,
                interpolation: Interpolation::Step,
                period_s,
                ..
            } => {
                let next_in = |tt: f64| time_s.iter().copied().find(|&x| x > tt + eps);
                match period_s {
                    None => next_in(t).unwrap_or(f64::INFINITY),
                    Some(p) => {
                        let k = (t / p).floor();
                        let local = t - k * p;
                        match next_in(local) {
                            Some(x) if x < *p => k * p + x,
                            _ => (k + 1.0) * p + time_s.first().copied().unwrap_or(0.0).max(0.0),
                        }
                    }
                }
            }
            SignalKind::Sine { start_s, stop_s, .. } => {
                if t + eps < *start_s {
                    *start_s
                } else if t + eps < *stop_s {
                    *stop_s
                } else {
                    f64::INFINITY
                }
            }
            SignalKind::DutyCycle {
                period_s,
                lag_s,
                start_s,
                held,
                on,
                period_start,
                ..
            } => {
                let first = start_s + lag_s;
                if t + eps < first {
                    return first;
                }
                let off_at = period_start + held * period_s;
                let next_period = period_start + period_s;
                if *on && off_at > t + eps && off_at < next_period - eps {
                    off_at
                } else {
                    next_period
                }
            }
            SignalKind::Pid {
                sample_period_s: Some(ts),
                start_s,
                ..
            } => {
                if t + eps < *start_s {
                    *start_s
                } else {
                    let k = ((t - start_s) / ts + eps).floor() + 1.0;
                    start_s + k * ts
                }
            }
            _ => f64::INFINITY,
        }
    }

    /// Update the discrete state at a breakpoint `t` (signals earlier in the list have been
    /// updated already, and `ctx.signals` has their new values).
    pub fn at_breakpoint(&mut self, t: f64, ctx: &SignalContext) {
        let eps = 1e-6;
        match &mut self.kind {
            SignalKind::DutyCycle {
                period_s,
                lag_s,
                start_s,
                duty,
                held,
                on,
                period_start,
            } => {
                let first = *start_s + *lag_s;
                if t + eps < first {
                    return;
                }
                let k = ((t - first) / *period_s + eps / *period_s).floor();
                let ps = first + k * *period_s;
                if (t - ps).abs() < eps {
                    // a new period: sample and hold the duty
                    *period_start = ps;
                    *held = duty.get(ctx.signals).clamp(0.0, 1.0);
                    *on = *held > 0.0;
                } else if (t - (*period_start + *held * *period_s)).abs() < eps {
                    *on = *held >= 1.0;
                }
            }
            SignalKind::Pid {
                measured,
                setpoint,
                kp,
                ti_s,
                bias,
                min,
                max,
                sample_period_s: Some(ts),
                start_s,
                integral,
                held,
                ..
            } => {
                if t + eps < *start_s {
                    return;
                }
                let k = ((t - *start_s) / *ts).round();
                if (t - (*start_s + k * *ts)).abs() > eps {
                    return;
                }
                let e = setpoint.get(ctx.signals) - measure(*measured, ctx);
                let trial = *integral + e * *ts;
                let i_term = |i: f64| if ti_s.is_finite() { i / *ti_s } else { 0.0 };
                let raw = *bias + *kp * (e + i_term(trial));
                let pushing_out = (raw > *max && *kp * e > 0.0) || (raw < *min && *kp * e < 0.0);
                if !pushing_out && ti_s.is_finite() {
                    *integral = trial;
                }
                *held = (*bias + *kp * (e + i_term(*integral))).clamp(*min, *max);
            }
            _ => {}
        }
    }

    /// State-event function (its zero is a switch), if any.
    pub fn event_function(&self, ctx: &SignalContext) -> Option<f64> {
        match &self.kind {
            SignalKind::Threshold {
                measured,
                on_above,
                off_below,
                on,
            } => {
                let x = measure(*measured, ctx);
                Some(if *on { x - off_below } else { x - on_above })
            }
            // |x| has a kink where x changes sign (a piston's supply draw |v| A when v
            // reverses): the integrator restarts there instead of stepping across it
            SignalKind::Abs { input } => Some(ctx.signals[*input]),
            _ => None,
        }
    }

    /// Apply the switch whose event was located.
    pub fn on_event(&mut self) {
        if let SignalKind::Threshold { on, .. } = &mut self.kind {
            *on = !*on;
        }
    }

    /// Initialise discrete states at the start time `t0` (thresholds from the measured value).
    pub fn initialise(&mut self, t0: f64, ctx: &SignalContext) {
        match &mut self.kind {
            SignalKind::Threshold {
                measured,
                on_above,
                on,
                ..
            } => {
                *on = measure(*measured, ctx) > *on_above;
            }
            SignalKind::DutyCycle { .. } | SignalKind::Pid { .. } => self.at_breakpoint(t0, ctx),
            _ => {}
        }
    }
}

/// The interval of a table's last lookup, and the PCHIP node slopes of the interval they were
/// last taken on (a 100 Hz trace is read at nearby times over and over: the next lookup tries
/// the interval and its successor before a binary search, and reuses the slopes).
#[derive(Debug, Clone)]
pub struct TableHint {
    interval: std::cell::Cell<usize>,
    slopes: std::cell::Cell<(usize, f64, f64)>,
}

/// A cache: two tables are equal whatever their last lookups were.
impl PartialEq for TableHint {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

impl Default for TableHint {
    fn default() -> Self {
        Self {
            interval: std::cell::Cell::new(0),
            slopes: std::cell::Cell::new((usize::MAX, 0.0, 0.0)),
        }
    }
}

/// PCHIP slope at node k: the Fritsch–Butland weighted harmonic mean of the neighbouring
/// secants; 0 at a local extremum; one-sided (the secant) at the ends.
fn pchip_node_slope(time: &[f64], values: &[f64], k: usize) -> f64 {
    let n = time.len();
    let secant = |k: usize| (values[k + 1] - values[k]) / (time[k + 1] - time[k]);
    if k == 0 {
        return secant(0);
    }
    if k == n - 1 {
        return secant(n - 2);
    }
    let (d0, d1) = (secant(k - 1), secant(k));
    if d0 * d1 <= 0.0 {
        return 0.0;
    }
    let (h0, h1) = (time[k] - time[k - 1], time[k + 1] - time[k]);
    let (w1, w2) = (2.0 * h1 + h0, h1 + 2.0 * h0);
    (w1 + w2) / (w1 / d0 + w2 / d1)
}

/// PCHIP on interval i (time[i] ≤ t < time[i+1]) with node slopes `s0`, `s1`: value and slope.
fn pchip(time: &[f64], values: &[f64], i: usize, t: f64, s0: f64, s1: f64) -> (f64, f64) {
    let h = time[i + 1] - time[i];
    let u = (t - time[i]) / h;
    let (y0, y1) = (values[i], values[i + 1]);
    let (m0, m1) = (s0 * h, s1 * h);
    let (u2, u3) = (u * u, u * u * u);
    let v = (2.0 * u3 - 3.0 * u2 + 1.0) * y0
        + (u3 - 2.0 * u2 + u) * m0
        + (-2.0 * u3 + 3.0 * u2) * y1
        + (u3 - u2) * m1;
    let d = ((6.0 * u2 - 6.0 * u) * y0
        + (3.0 * u2 - 4.0 * u + 1.0) * m0
        + (-6.0 * u2 + 6.0 * u) * y1
        + (3.0 * u2 - 2.0 * u) * m1)
        / h;
    (v, d)
}

/// The central-difference slope of a table at its samples (one-sided at the ends), linearly
/// interpolated in t; 0 outside the table (the table holds its end values there).
pub fn central_slope(time: &[f64], values: &[f64], t: f64) -> f64 {
    let n = time.len();
    if n < 2 || t <= time[0] || t >= time[n - 1] {
        return 0.0;
    }
    let at = |i: usize| {
        let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
        (values[b] - values[a]) / (time[b] - time[a])
    };
    let i = time.partition_point(|&x| x <= t).saturating_sub(1).min(n - 2);
    let u = (t - time[i]) / (time[i + 1] - time[i]);
    (1.0 - u) * at(i) + u * at(i + 1)
}

/// Value and slope of a table at `t`.
pub fn table_value(
    time: &[f64],
    values: &[f64],
    interp: Interpolation,
    period: Option<f64>,
    t: f64,
) -> (f64, f64) {
    table_value_hinted(time, values, interp, period, t, &TableHint::default())
}

/// [`table_value`] starting from the interval `hint` of an earlier lookup (updated).
pub fn table_value_hinted(
    time: &[f64],
    values: &[f64],
    interp: Interpolation,
    period: Option<f64>,
    t: f64,
    hint: &TableHint,
) -> (f64, f64) {
    let n = time.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let t = match period {
        Some(p) if p > 0.0 => t - (t / p).floor() * p,
        _ => t,
    };
    // right-continuous: at the first knot the slope is the first interval's (a ramp that starts
    // at the run's start is a ramp there, for (T1)'s dp/dt and the integrator's first step)
    if t < time[0] {
        return (values[0], 0.0);
    }
    if t >= time[n - 1] {
        return (values[n - 1], 0.0);
    }
    // last index with time[i] <= t: the hinted interval or its successor, else a binary search
    let h = hint.interval.get();
    let i = if h + 1 < n && time[h] <= t && t < time[h + 1] {
        h
    } else if h + 2 < n && time[h + 1] <= t && t < time[h + 2] {
        h + 1
    } else {
        match time.binary_search_by(|x| x.partial_cmp(&t).unwrap_or(std::cmp::Ordering::Less)) {
            Ok(i) => i,
            Err(i) => i - 1,
        }
    };
    hint.interval.set(i);
    if i + 1 >= n {
        return (values[n - 1], 0.0);
    }
    match interp {
        Interpolation::Step => (values[i], 0.0),
        Interpolation::Cubic => {
            // the interval's node slopes, kept while lookups stay in it
            let (m0, m1) = match hint.slopes.get() {
                (k, m0, m1) if k == i => (m0, m1),
                _ => {
                    let m = (
                        pchip_node_slope(time, values, i),
                        pchip_node_slope(time, values, i + 1),
                    );
                    hint.slopes.set((i, m.0, m.1));
                    m
                }
            };
            pchip(time, values, i, t, m0, m1)
        }
        Interpolation::Linear => {
            let s = (values[i + 1] - values[i]) / (time[i + 1] - time[i]);
            (values[i] + s * (t - time[i]), s)
        }
    }
}

/// A sine's phase counts from its start, or from t = 0 when it has none (start = −∞).
fn phase_origin(start_s: f64) -> f64 {
    if start_s.is_finite() {
        start_s
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_interpolates_and_holds() {
        let t = [0.0, 10.0, 20.0];
        let v = [1.0, 3.0, 2.0];
        assert_eq!(table_value(&t, &v, Interpolation::Linear, None, 5.0), (2.0, 0.2));
        assert_eq!(table_value(&t, &v, Interpolation::Linear, None, 25.0).0, 2.0);
        assert_eq!(table_value(&t, &v, Interpolation::Step, None, 15.0).0, 3.0);
        assert_eq!(
            table_value(&t, &v, Interpolation::Linear, Some(20.0), 25.0).0,
            2.0
        );
    }

    /// Right-continuous at the first knot: a ramp that starts there has its slope there (an
    /// imposed pressure's dp/dt at the run's start), and before the table the value holds.
    #[test]
    fn table_slope_at_the_first_knot_is_the_first_intervals() {
        let t = [0.0, 10.0, 20.0];
        let v = [1.0, 3.0, 2.0];
        assert_eq!(table_value(&t, &v, Interpolation::Linear, None, 0.0), (1.0, 0.2));
        assert_eq!(table_value(&t, &v, Interpolation::Linear, None, -1.0), (1.0, 0.0));
        // a periodic table wraps to its first knot with the first interval's slope
        assert_eq!(
            table_value(&t, &v, Interpolation::Linear, Some(20.0), 20.0),
            (1.0, 0.2)
        );
        assert!(table_value(&t, &v, Interpolation::Cubic, None, 0.0).1 > 0.0);
    }
}
