//! The edges of `lumpkit fit`: human summaries (stderr), plots (data, fit and residuals, PNG and
//! SVG) and the lump-file fragments the simulator reads. The fits themselves never format or
//! draw.

use super::case_drain::CaseDrainFit;
use super::cooler::CoolerFit;
use super::thermal_mass::{ObservationKind, ThermalMassFit};
use super::FitError;
use crate::lumpfile::{CaseDrainLaw, CoolerLaw, EffectiveMass, FitProvenance, LumpFragment, SCHEMA};
use crate::plot::{LineChart, PlotError, Series};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn ci(c: [f64; 2], scale: f64, digits: usize) -> String {
    format!("[{:.*}, {:.*}]", digits, c[0] * scale, digits, c[1] * scale)
}

fn warnings_block(out: &mut String, w: &[String]) {
    for x in w {
        let _ = writeln!(out, "  warning: {x}");
    }
}

/// Case-drain summary.
pub fn case_drain_summary(f: &CaseDrainFit) -> String {
    const GPM: f64 = 6.309_019_64e-5;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: case-drain law {} ({} points)",
        f.file.display(),
        f.model,
        f.quality.points
    );
    let _ = writeln!(
        s,
        "  exponent n            {:.4}  95 % {}",
        f.case_drain_exponent,
        ci(f.case_drain_exponent_ci95, 1.0, 4)
    );
    let _ = writeln!(
        s,
        "  T_ref                 {:.3} K ({})",
        f.reference_temperature_k, f.reference_temperature_choice
    );
    let _ = writeln!(
        s,
        "  Q_ref                 {:.4e} m3/s ({:.4} gpm)  95 % {} gpm",
        f.reference_flow_m3_per_s,
        f.reference_flow_m3_per_s / GPM,
        ci(f.reference_flow_m3_per_s_ci95, 1.0 / GPM, 4)
    );
    let _ = writeln!(s, "  discharge model       {}", f.discharge_model);
    if let Some(q) = f.max_discharge_flow_m3_per_s {
        let _ = writeln!(
            s,
            "  k_Q                   {:.4}  95 % {}{}  (Q_d,max = {:.4e} m3/s)",
            f.discharge_flow_coefficient,
            ci(f.discharge_flow_coefficient_ci95, 1.0, 4),
            if f.discharge_flow_coefficient_at_bound {
                " (on bound 0)"
            } else {
                ""
            },
            q
        );
    }
    let _ = writeln!(
        s,
        "  R2 (ln Q) {:.5}, R2 (Q) {:.5}, RMSE {:.2} % (log), {:.3e} m3/s; Durbin-Watson {:.2}",
        f.r2,
        f.r2_flow,
        100.0 * f.rmse_relative,
        f.rmse_m3_per_s,
        f.quality.residual_check.durbin_watson
    );
    if let Some(l) = &f.loss_heat {
        let _ = writeln!(
            s,
            "  loss heat to case drain {:.4}  95 % {}  ({}; mean loss {:.0} W, case-drain heat {:.0} W)",
            l.loss_heat_share,
            ci(l.loss_heat_share_ci95, 1.0, 4),
            l.loss_power_definition,
            l.mean_loss_power_w,
            l.mean_case_drain_heat_w
        );
    }
    let _ = writeln!(
        s,
        "  optimizer: {} ({}, {} evaluations)",
        f.convergence.method, f.convergence.reason, f.convergence.evaluations
    );
    warnings_block(&mut s, &f.warnings);
    s
}

/// Thermal-mass summary.
pub fn thermal_mass_summary(f: &ThermalMassFit) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: single lump C dT/dt = UA (T_f - T), {} points over a {:.1} s window ({:?})",
        f.file.display(),
        f.quality.points,
        f.window_s,
        f.observation
    );
    match (f.capacitance_j_per_k, f.capacitance_j_per_k_ci95) {
        (Some(c), Some(cc)) => {
            let _ = writeln!(s, "  C                     {:.1} J/K  95 % {}", c, ci(cc, 1.0, 1));
        }
        _ => {
            let _ = writeln!(
                s,
                "  C                     not identifiable from a temperature alone"
            );
        }
    }
    if let (Some(u), Some(uc)) = (f.conductance_w_per_k, f.conductance_w_per_k_ci95) {
        let _ = writeln!(s, "  UA                    {:.3} W/K  95 % {}", u, ci(uc, 1.0, 3));
    }
    let _ = writeln!(
        s,
        "  tau = C/UA            {:.2} s  95 % {}",
        f.time_constant_s,
        ci(f.time_constant_s_ci95, 1.0, 2)
    );
    if let (Some(fr), Some(fc), Some(b)) = (
        f.effective_mass_fraction,
        f.effective_mass_fraction_ci95,
        f.body_capacitance_j_per_k,
    ) {
        let _ = writeln!(
            s,
            "  effective mass        {:.4} of m c_p = {:.1} J/K  95 % {}",
            fr,
            b,
            ci(fc, 1.0, 4)
        );
    }
    let _ = writeln!(
        s,
        "  asymptotic lag r C/UA {:.3} K (r = {:.4} K/s); equilibrated heat {}",
        f.asymptotic_lag_k,
        f.fluid_rate_k_per_s,
        f.equilibrated_heat_j
            .map(|e| format!("{:.2} kJ", e / 1e3))
            .unwrap_or_else(|| "-".into())
    );
    let _ = writeln!(
        s,
        "  R2 {:.6}, RMSE {:.4e} {}, 7.2 error {:.3} %, Durbin-Watson {:.2}",
        f.r2,
        f.rmse,
        f.quality.residual_unit,
        100.0 * f.lag_error_relative,
        f.quality.residual_check.durbin_watson
    );
    if let Some(c) = &f.cp_off_subtracted {
        let _ = writeln!(s, "  c_p-off heat subtracted: {c}");
    }
    let _ = writeln!(
        s,
        "  optimizer: {} ({}, {} iterations)",
        f.convergence.method, f.convergence.reason, f.convergence.iterations
    );
    warnings_block(&mut s, &f.warnings);
    s
}

/// Cooler summary.
pub fn cooler_summary(f: &CoolerFit) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} ({} points)",
        f.file.display(),
        f.model,
        f.quality.points
    );
    let _ = writeln!(
        s,
        "  a                     {:.3} W/K  95 % {}{}",
        f.a_w_per_k,
        ci(f.a_w_per_k_ci95, 1.0, 3),
        if f.a_at_bound { " (on bound 0)" } else { "" }
    );
    let _ = writeln!(
        s,
        "  b                     {:.3} W/K  95 % {}{}",
        f.b_w_per_k,
        ci(f.b_w_per_k_ci95, 1.0, 3),
        if f.b_at_bound { " (on bound 0)" } else { "" }
    );
    let _ = writeln!(
        s,
        "  a + b (nominal)       {:.3} W/K  95 % {}",
        f.nominal_conductance_w_per_k,
        ci(f.nominal_conductance_w_per_k_ci95, 1.0, 3)
    );
    if let Some(k) = f.mean_k_con_w_per_m2_k {
        let _ = writeln!(s, "  mean k_con            {:.3} W/(m2 K)", k);
    }
    let _ = writeln!(
        s,
        "  R2 {:.5}, RMSE {:.3} W/K, design correlation {:.3}; fluid {}",
        f.r2, f.rmse_w_per_k, f.design_correlation, f.fluid
    );
    warnings_block(&mut s, &f.warnings);
    s
}

/// Two charts: `<stem>_fit` (data and fit) and `<stem>_residuals`.
#[allow(clippy::too_many_arguments)]
fn fit_and_residuals(
    dir: &Path,
    stem: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    x: &[f64],
    observed: &[f64],
    fitted: &[f64],
    residual_label: &str,
    residuals: &[f64],
) -> Result<Vec<PathBuf>, PlotError> {
    let pts = |y: &[f64]| x.iter().copied().zip(y.iter().copied()).collect::<Vec<_>>();
    let fit = LineChart {
        title: format!("{title}: data and fit"),
        x_label: x_label.into(),
        y_label: y_label.into(),
        series: vec![
            Series {
                label: "data".into(),
                points: pts(observed),
                markers: true,
                color: Some(0),
            },
            Series {
                label: "fit".into(),
                points: pts(fitted),
                markers: false,
                color: Some(3),
            },
        ],
        log_x: false,
    };
    let res = LineChart {
        title: format!("{title}: residuals (data - fit)"),
        x_label: x_label.into(),
        y_label: residual_label.into(),
        series: vec![
            Series {
                label: "residual".into(),
                points: pts(residuals),
                markers: true,
                color: Some(0),
            },
            Series {
                label: "zero".into(),
                points: vec![
                    (x.first().copied().unwrap_or(0.0), 0.0),
                    (x.last().copied().unwrap_or(1.0), 0.0),
                ],
                markers: false,
                color: Some(7),
            },
        ],
        log_x: false,
    };
    let mut out = fit.write(&dir.join(format!("{stem}_fit")))?;
    out.extend(res.write(&dir.join(format!("{stem}_residuals")))?);
    Ok(out)
}

/// Case-drain plots.
pub fn case_drain_plots(f: &CaseDrainFit, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    let lpm = |v: &[f64]| v.iter().map(|q| q * 6e4).collect::<Vec<_>>();
    fit_and_residuals(
        dir,
        stem,
        &format!("{stem}: case-drain flow, n = {:.3}", f.case_drain_exponent),
        &f.plot_x_label,
        "case-drain flow [L/min]",
        &f.plot_x,
        &lpm(&f.observed_m3_per_s),
        &lpm(&f.fitted_m3_per_s),
        "ln(Q_data/Q_fit) [-]",
        &f.log_residuals,
    )
}

/// Thermal-mass plots.
pub fn thermal_mass_plots(f: &ThermalMassFit, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    let (label, scale) = match f.observation {
        ObservationKind::CumulativeHeat => ("heat absorbed [kJ]", 1e-3),
        ObservationKind::HeatRate => ("heat rate into the body [W]", 1.0),
        ObservationKind::MetalTemperature => ("metal temperature [K]", 1.0),
    };
    let sc = |v: &[f64]| v.iter().map(|x| x * scale).collect::<Vec<_>>();
    let res: Vec<f64> = f
        .plot_observed
        .iter()
        .zip(&f.plot_fitted)
        .map(|(a, b)| (a - b) * scale)
        .collect();
    fit_and_residuals(
        dir,
        stem,
        &format!("{stem}: single lump, tau = {:.1} s", f.time_constant_s),
        "time [s]",
        label,
        &f.plot_time_s,
        &sc(&f.plot_observed),
        &sc(&f.plot_fitted),
        &format!("residual {label}"),
        &res,
    )
}

/// Cooler plots (against row).
pub fn cooler_plots(f: &CoolerFit, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
    let x: Vec<f64> = (0..f.plot_measured.len()).map(|i| i as f64).collect();
    let res: Vec<f64> = f
        .plot_measured
        .iter()
        .zip(&f.plot_fitted)
        .map(|(a, b)| a - b)
        .collect();
    fit_and_residuals(
        dir,
        stem,
        &format!(
            "{stem}: cooler k, a = {:.2}, b = {:.2} W/K",
            f.a_w_per_k, f.b_w_per_k
        ),
        "data row",
        "k [W/K]",
        &x,
        &f.plot_measured,
        &f.plot_fitted,
        "residual k [W/K]",
        &res,
    )
}

fn provenance(
    fit: &str,
    file: &Path,
    comments: &[String],
    q: &super::Quality,
    warnings: &[String],
) -> FitProvenance {
    FitProvenance {
        lumpkit_version: crate::VERSION.into(),
        fit: fit.into(),
        data: file.display().to_string(),
        data_comments: comments.to_vec(),
        points: q.points,
        r2: q.r2,
        rmse: q.rmse,
        rmse_unit: q.residual_unit.clone(),
        residual_check_passed: q.residual_check.passed,
        warnings: warnings.to_vec(),
    }
}

/// The `[case_drain]` fragment.
pub fn case_drain_fragment(f: &CaseDrainFit) -> LumpFragment {
    LumpFragment {
        schema: SCHEMA.into(),
        fragment: "case-drain".into(),
        effective_mass: Vec::new(),
        case_drain: Some(CaseDrainLaw {
            exponent: f.case_drain_exponent,
            exponent_ci95: f.case_drain_exponent_ci95,
            reference_temperature_k: f.reference_temperature_k,
            reference_flow_m3_per_s: f.reference_flow_m3_per_s,
            discharge_flow_coefficient: f.discharge_flow_coefficient,
            max_discharge_flow_m3_per_s: f.max_discharge_flow_m3_per_s,
            loss_heat_share: f.loss_heat.as_ref().map(|l| l.loss_heat_share),
        }),
        cooler: None,
        fit_provenance: provenance("case-drain", &f.file, &f.data_comments, &f.quality, &f.warnings),
    }
}

/// The `[[effective_mass]]` fragment; needs C and UA (a heat observation).
pub fn thermal_mass_fragment(f: &ThermalMassFit) -> Result<LumpFragment, FitError> {
    let (Some(c), Some(ua)) = (f.capacitance_j_per_k, f.conductance_w_per_k) else {
        return Err(FitError::Config {
            what: "--out".into(),
            why: "a lump fragment needs C and UA, which a metal temperature alone does not give; fit a heat column".into(),
        });
    };
    let Some(fraction) = f.effective_mass_fraction else {
        return Err(FitError::Config {
            what: "--out".into(),
            why: "the lump fragment's effective_mass.fraction needs the body: give --mass and --cp".into(),
        });
    };
    Ok(LumpFragment {
        schema: SCHEMA.into(),
        fragment: "thermal-mass".into(),
        effective_mass: vec![EffectiveMass {
            state: f.state.clone(),
            flowing: f.flowing.clone(),
            fraction,
            capacitance_j_per_k: c,
            conductance_w_per_k: ua,
            window_s: f.window_s,
            lag_error_relative: f.lag_error_relative,
            asymptotic_lag_k: f.asymptotic_lag_k,
        }],
        case_drain: None,
        cooler: None,
        fit_provenance: provenance("thermal-mass", &f.file, &f.data_comments, &f.quality, &f.warnings),
    })
}

/// The `[cooler]` fragment.
pub fn cooler_fragment(f: &CoolerFit) -> LumpFragment {
    LumpFragment {
        schema: SCHEMA.into(),
        fragment: "cooler".into(),
        effective_mass: Vec::new(),
        case_drain: None,
        cooler: Some(CoolerLaw {
            a_w_per_k: f.a_w_per_k,
            a_w_per_k_ci95: f.a_w_per_k_ci95,
            b_w_per_k: f.b_w_per_k,
            b_w_per_k_ci95: f.b_w_per_k_ci95,
            pressure_reference_pa: f.pressure_reference_pa,
            flow_reference_m3_per_s: f.flow_reference_m3_per_s,
        }),
        fit_provenance: provenance("cooler", &f.file, &f.data_comments, &f.quality, &f.warnings),
    }
}
