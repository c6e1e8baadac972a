//! The component library: one component, one file, each opening with its equations, sign
//! convention and source. Every component adds its through variables with the
//! [`Ctx`](super::system::Ctx) methods, so the sign convention of [`super::port`] holds
//! throughout.

pub mod balance_flow;
pub mod check_valve;
pub mod conductor;
pub mod convection;
pub mod cooler;
pub mod cylinder;
pub mod flow_source;
pub mod heater;
pub mod orifice;
pub mod pump;
pub mod radiation;
pub mod relief_valve;
pub mod stube;
pub mod tie;
pub mod tube;

use super::signal::Source;

/// The value of a parameter that may be a signal.
pub fn value(source: Source, signals: &[f64]) -> f64 {
    match source {
        Source::Value(v) => v,
        Source::Signal(k) => signals[k],
    }
}

/// Signals a set of sources reads.
pub fn signal_list(sources: &[Source]) -> Vec<usize> {
    sources
        .iter()
        .filter_map(|s| match s {
            Source::Signal(k) => Some(*k),
            Source::Value(_) => None,
        })
        .collect()
}

/// `x / sqrt(x² + ε²)`-style smooth absolute value used by flow laws: `|x|` regularised at `eps`.
pub fn smooth_abs(x: f64, eps: f64) -> f64 {
    (x * x + eps * eps).sqrt()
}
