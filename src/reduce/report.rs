//! Human output of a reduction: the stderr summary, the Table-1-style Markdown report and the
//! FEM-vs-lumped plots (kept at the edge: the reduction itself never formats or draws).

use super::ReduceResult;
use crate::plot::{LineChart, PlotError, Series};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Summary table for stderr.
pub fn summary(r: &ReduceResult) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{} (hash {}): {} terminals, reference {:.2} K",
        r.mesh,
        r.mesh_hash,
        r.terminals.len(),
        r.reference_temperature_k
    );
    let _ = writeln!(
        o,
        "  slowest time constant {:.1} s, record {:.1} s, step {} K; FEM {:.2} s, fit {:.2} s, total {:.2} s",
        r.slowest_time_constant_s,
        r.duration_s,
        r.step_amplitude_k,
        r.stats.steady_s + r.stats.pairwise_s + r.stats.transient_s,
        r.stats.fit_s,
        r.stats.total_s
    );
    let _ = writeln!(
        o,
        "  {:<18} {:>9} {:>12} {:>14} {:>12} {:>10}",
        "terminal", "role", "h A [W/K]", "C contact [J/K]", "err fitted", "err held"
    );
    for (m, t) in r.terminals.iter().enumerate() {
        let ef = r
            .accuracy
            .iter()
            .filter(|a| &a.terminal == t && a.fitted)
            .map(|a| a.error_relative)
            .fold(0.0, f64::max);
        let eh = r
            .accuracy
            .iter()
            .filter(|a| &a.terminal == t && !a.fitted)
            .map(|a| a.error_relative)
            .fold(0.0, f64::max);
        let film: f64 = r
            .ties
            .iter()
            .filter(|x| &x.terminal == t)
            .map(|x| x.conductance_w_per_k)
            .sum();
        let contact_c: f64 = r
            .nodes
            .iter()
            .filter(|n| n.terminal.as_ref() == Some(t))
            .map(|n| n.capacitance_j_per_k)
            .sum();
        let _ = writeln!(
            o,
            "  {:<18} {:>9} {:>12.4} {:>14.2} {:>11.2}% {:>9.2}%",
            t,
            r.roles[m],
            film,
            contact_c,
            100.0 * ef,
            100.0 * eh
        );
    }
    let internal: Vec<_> = r.nodes.iter().filter(|n| n.kind == "internal").collect();
    if !internal.is_empty() {
        let _ = writeln!(
            o,
            "  {} internal node(s), {:.2} J/K in all",
            internal.len(),
            internal.iter().map(|n| n.capacitance_j_per_k).sum::<f64>()
        );
    }
    let _ = writeln!(
        o,
        "  network capacitance fraction {:.4}; worst error fitted {:.2} % (floored at {:.0e}: {:.2} %), held out {:.2} % ({:.2} %); protocols A/B differ by {:.2} %",
        r.network_capacitance_fraction,
        100.0 * r.max_error_fitted,
        r.coupling_floor,
        100.0 * r.max_error_fitted_floored,
        100.0 * r.max_error_held_out,
        100.0 * r.max_error_held_out_floored,
        100.0 * r.protocol_difference_relative
    );
    for f in &r.film_correlations {
        let _ = writeln!(
            o,
            "  film of {} from the {} correlation: {} at {:.2} K, {:.3e} m3/s in D_h {:.4} m over {:.4} m: Re {:.0}, Pr {:.1}, Nu {:.2} ({:?}), h {:.1} W/(m2 K)",
            f.terminal, f.correlation, f.fluid, f.temperature_k, f.flow_m3_per_s, f.hydraulic_diameter_m,
            f.length_m, f.reynolds, f.prandtl, f.nusselt, f.regime, f.h_w_per_m2_k
        );
    }
    for e in &r.effective_mass {
        let _ = writeln!(
            o,
            "  effective mass '{}': fraction {:.3} (C {:.1} J/K, UA {:.2} W/K, window {:.0} s, lag error {:.2} %)",
            e.state,
            e.fraction,
            e.capacitance_j_per_k,
            e.conductance_w_per_k,
            e.window_s,
            100.0 * e.lag_error_relative
        );
    }
    let _ = write!(
        o,
        "  energy residual {:.2e}, long-time check {:.2e}, largest tail {:.2} %",
        r.energy_residual_relative,
        r.long_time_check_relative,
        100.0 * r.max_tail_fraction
    );
    let _ = write!(o, "\n  transient: {}", transient_line(r));
    for w in &r.warnings {
        let _ = write!(o, "\n  warning: {w}");
    }
    o
}

/// How the step responses were computed, with the Krylov projection's size and error estimate.
fn transient_line(r: &ReduceResult) -> String {
    let s = &r.stats;
    match (s.transient_basis_size, s.transient_reduction_error_estimate) {
        (Some(n), Some(e)) => format!(
            "{} ({n} basis vectors, projection error estimate {e:.1e}), {} factorizations, {:.1} s",
            s.transient_method, s.transient_numeric_factorizations, s.transient_s
        ),
        _ => format!(
            "{}, {} factorizations, {:.1} s",
            s.transient_method, s.transient_numeric_factorizations, s.transient_s
        ),
    }
}

/// Markdown report with the Table-1-style comparison.
pub fn markdown(r: &ReduceResult, stem: &str) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "# Reduction of `{}`\n", r.mesh);
    let _ = writeln!(
        o,
        "Mesh hash `{}`; {} terminals; properties at {:.2} K; body ρcV = {:.1} J/K.\n",
        r.mesh_hash,
        r.terminals.len(),
        r.reference_temperature_k,
        r.body_capacitance_j_per_k
    );
    let _ = writeln!(
        o,
        "## Heat absorbed, all passages stepped by {} K (TVC paper Table 1 protocol)\n",
        r.step_amplitude_k
    );
    let _ = writeln!(o, "| terminal | role | lumped [J] | FEM [J] | lumped share | FEM share | lumped/FEM − 1 |\n|---|---|---|---|---|---|---|");
    for t in &r.table {
        let share = |v: f64| {
            if v.is_finite() {
                format!("{:.1} %", 100.0 * v)
            } else {
                "-".into()
            }
        };
        let _ = writeln!(
            o,
            "| {} | {} | {:.3} | {:.3} | {} | {} | {:+.2} % |",
            t.terminal,
            t.role,
            t.lumped_j,
            t.fem_j,
            share(t.lumped_share),
            share(t.fem_share),
            100.0 * t.error_relative
        );
    }
    let _ = writeln!(o, "\nEnd-of-record values with the tail correction. The paper's own lumped model missed groups 1–3 and 8–9 by −22 % and +63 % (PHYSICS.md V12).\n");
    let _ = writeln!(
        o,
        "## Accuracy (PHYSICS.md 7.2 metric: max over 50 log-spaced times of |E_LP − E_FEM| / max |E_FEM|)\n"
    );
    let _ = writeln!(
        o,
        "| input | fitted | worst terminal | error |\n|---|---|---|---|"
    );
    let mut inputs: Vec<&str> = r.accuracy.iter().map(|a| a.input.as_str()).collect();
    inputs.dedup();
    for inp in inputs {
        let worst = r
            .accuracy
            .iter()
            .filter(|a| a.input == inp)
            .max_by(|a, b| a.error_relative.total_cmp(&b.error_relative));
        if let Some(w) = worst {
            let _ = writeln!(
                o,
                "| {} | {} | {} | {:.3} % |",
                inp,
                if w.fitted { "yes" } else { "held out" },
                w.terminal,
                100.0 * w.error_relative
            );
        }
    }
    let _ = writeln!(
        o,
        "\nWorst fitted {:.3} %, worst held out {:.3} %.\n",
        100.0 * r.max_error_fitted,
        100.0 * r.max_error_held_out
    );
    let _ = writeln!(
        o,
        "## Network\n\n| node | kind | capacitance [J/K] |\n|---|---|---|"
    );
    for n in &r.nodes {
        let _ = writeln!(o, "| {} | {} | {:.3} |", n.name, n.kind, n.capacitance_j_per_k);
    }
    let _ = writeln!(
        o,
        "\nNetwork capacitance fraction Σ C / ρcV = {:.4}. Trials: {}.\n",
        r.network_capacitance_fraction,
        r.fit_trials
            .iter()
            .map(|t| format!(
                "{} internal → {:.2} %",
                t.internal_nodes,
                100.0 * t.max_error_relative
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let _ = writeln!(o, "| link | conductance [W/K] |\n|---|---|");
    for l in &r.links {
        let _ = writeln!(o, "| {} – {} | {:.6} |", l.a, l.b, l.conductance_w_per_k);
    }
    let _ = writeln!(o, "\n## Conductances: the two protocols\n");
    let _ = writeln!(o, "Method B (walls fixed) against Method A (the paper's pairwise protocol, converted by double centring): largest difference {:.2} % of the largest direct conductance.\n", 100.0 * r.protocol_difference_relative);
    let _ = writeln!(
        o,
        "| pair | Method A 1/R [W/K] | Method A direct [W/K] | Method B direct [W/K] |\n|---|---|---|---|"
    );
    let n = r.terminals.len();
    let mut k = 0;
    for i in 0..n {
        for j in i + 1..n {
            let _ = writeln!(
                o,
                "| {} – {} | {:.6} | {:.6} | {:.6} |",
                r.terminals[i],
                r.terminals[j],
                r.pairwise_conductance_w_per_k[k].conductance_w_per_k,
                r.pairwise_direct_conductance_w_per_k[k].conductance_w_per_k,
                -r.terminal_conductance_w_per_k[i][j]
            );
            k += 1;
        }
    }
    if !r.effective_mass.is_empty() {
        let _ = writeln!(o, "\n## Effective masses (single lump per operating state)\n\n| state | flowing | fraction | C [J/K] | UA [W/K] | window [s] | lag error | asymptotic lag [K] |\n|---|---|---|---|---|---|---|---|");
        for e in &r.effective_mass {
            let _ = writeln!(
                o,
                "| {} | {} | {:.4} | {:.2} | {:.3} | {:.0} | {:.2} % | {:.3} |",
                e.state,
                e.flowing.join(", "),
                e.fraction,
                e.capacitance_j_per_k,
                e.conductance_w_per_k,
                e.window_s,
                100.0 * e.lag_error_relative,
                e.asymptotic_lag_k
            );
        }
        let _ = writeln!(o, "\nThe TVC paper found 10 % (static) and 25 % (moving) for its actuator (PHYSICS.md 6.1); these come from this mesh and spec.");
    }
    let _ = writeln!(o, "\nEnergy residual {:.2e}; long-time check (Σ E(∞) against ΔU of the c = 0 field) {:.2e}; largest tail correction {:.2} %. Transient: {}.", r.energy_residual_relative, r.long_time_check_relative, 100.0 * r.max_tail_fraction, transient_line(r));
    let _ = writeln!(o, "\n![all passages]({stem}_absorbed_all_passages_step.png)");
    for w in &r.warnings {
        let _ = writeln!(o, "\n- warning: {w}");
    }
    o
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect::<String>()
        .split('_')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("_")
}

/// FEM (markers) vs lumped (lines) heat absorbed per terminal, one chart per input.
pub fn write_plots(r: &ReduceResult, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    let mut inputs: Vec<String> = r.absorbed_heat.iter().map(|a| a.input.clone()).collect();
    inputs.dedup();
    let mut files = Vec::new();
    for inp in inputs {
        let mut series = Vec::new();
        for (m, a) in r.absorbed_heat.iter().filter(|a| a.input == inp).enumerate() {
            series.push(Series {
                label: format!("{} FEM", a.terminal),
                points: a.t_s.iter().copied().zip(a.fem_j.iter().copied()).collect(),
                markers: true,
                color: Some(m),
            });
            series.push(Series {
                label: format!("{} lumped", a.terminal),
                points: a.t_s.iter().copied().zip(a.lumped_j.iter().copied()).collect(),
                markers: false,
                color: Some(m),
            });
        }
        let chart = LineChart {
            title: format!("{stem}: heat absorbed, {inp}"),
            x_label: "time [s]".into(),
            y_label: "absorbed heat ∫(q − q⁰) dt [J]".into(),
            series,
            log_x: true,
        };
        files.extend(chart.write(&dir.join(format!("{stem}_absorbed_{}", slug(&inp))))?);
    }
    Ok(files)
}
