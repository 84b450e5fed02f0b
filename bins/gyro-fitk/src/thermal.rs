//! `thermal`: the gyro bias against temperature (lib `thermal`), its calibration file,
//! report, figure and PX4 parameters.

use std::fmt::Write as _;
use std::path::Path;

use gyrocal::cal::Calibration;
use gyrocal::thermal::{self, Options, Recording, ThermalFit};
use gyrocal::{Error, Result};
use gyrocal_plot::plotters::prelude::*;
use gyrocal_records::{Stream, StreamOptions};
use nalgebra::{Matrix3, Vector3};

use crate::report::value_pm;

/// How far, in g, an accelerometer reading may stray from its median in a static recording.
const ACCEL_REST_G: f64 = 0.2;

/// Reads `t gx gy gz temp` (and `ax ay az` when the input has them) and fits each.
pub fn run(
    input: Option<&Path>,
    io: &StreamOptions,
    opts: &Options,
) -> Result<(ThermalFit, String, Option<ThermalFit>)> {
    let mut s = Stream::open(input, io)?;
    s.input_col("t")?;
    let g = s.input_cols(["gx", "gy", "gz"])?;
    let temp = s.input_col("temp")?;
    let a = match (s.maybe_col("ax"), s.maybe_col("ay"), s.maybe_col("az")) {
        (Some(x), Some(y), Some(z)) => Some([x, y, z]),
        _ => None,
    };
    let mut rec = Recording::default();
    let mut accel = Recording::default();
    crate::read_timed(&mut s, |row, t| {
        let temp = row.f64(temp)?;
        rec.push(t, [row.f64(g[0])?, row.f64(g[1])?, row.f64(g[2])?], temp);
        if let Some(a) = a {
            accel.push(t, [row.f64(a[0])?, row.f64(a[1])?, row.f64(a[2])?], temp);
        }
        Ok(())
    })?;
    let place = s.place().to_string();
    let fit = thermal::fit(&rec, opts).map_err(|e| Error::data(&place, e.0))?;
    let accel_fit = match a {
        None => None,
        Some(_) => {
            // The same model on the specific force: at rest it reads gravity plus its bias,
            // which moves with the temperature as the gyro's does.
            let a_opts = Options {
                sensor: thermal::Sensor::Accel,
                to_dps: Matrix3::identity(),
                max_rate_dps: ACCEL_REST_G,
                ..opts.clone()
            };
            // The accelerometer comes with the gyro's recording: a dead or quantised axis of
            // it is said, and the gyro's fit stands without it.
            match thermal::fit(&accel, &a_opts) {
                Ok(fit) => Some(fit),
                Err(e) => {
                    gyrocal_cli::note(format!(
                        "{place}: ax ay az are left out of the thermal fit: {}",
                        e.0
                    ));
                    None
                }
            }
        }
    };
    Ok((fit, place, accel_fit))
}

/// The calibration's accelerometer part with the accelerometer's change against temperature:
/// `base`'s part (its bias taken as the bias at the reference temperature) or, without one,
/// the identity with no bias, so that gyro-apply takes off the drift alone.
pub fn with_accel(mut cal: Calibration, accel: &ThermalFit) -> Result<Calibration> {
    let place = "thermal fit of ax ay az";
    let mut part = match cal.accel.take() {
        Some(p) => p,
        None => gyrocal::cal::AccelModel::new(Matrix3::identity(), Vector3::zeros(), place)?,
    };
    let f = accel;
    part.temperature = Some(gyrocal::cal::TemperatureModel::new(
        f.t_ref_c,
        f.t_min_c,
        f.t_max_c,
        f.poly.clone(),
        place,
    )?);
    cal.accel = Some(part);
    Ok(cal)
}

/// The identity calibration in `input_unit`, for a fit without --cal.
pub fn identity(input_unit: &str) -> Result<Calibration> {
    Calibration::new(
        Matrix3::identity(),
        Vector3::zeros(),
        input_unit,
        "--gyro-unit",
    )
}

/// The rest check's conversion to deg/s: the calibration's inverse matrix.
pub fn to_dps(cal: &Calibration) -> Matrix3<f64> {
    cal.matrix.try_inverse().unwrap_or_else(Matrix3::identity)
}

/// What PX4's parameters need, checked before any reading: the input in deg/s or rad/s (PX4's
/// offsets are rad/s of the sensor's own output) and a degree of at most 3. Returns the factor
/// from the input unit to rad/s.
pub fn px4_scale(input_unit: &str, degree: usize) -> Result<f64> {
    let to_rad = match input_unit {
        "deg/s" => std::f64::consts::PI / 180.0,
        "rad/s" => 1.0,
        other => {
            return Err(Error::usage_msg(format!(
                "--px4-params: PX4's parameters are in rad/s of the sensor's own output; the input is in {other:?}: give it in deg/s or rad/s (--gyro-unit)"
            )));
        }
    };
    if degree > 3 {
        return Err(Error::usage_msg(format!(
            "--px4-params: PX4's polynomial stops at the third power; this fit has degree {degree} (--degree 3 or less)"
        )));
    }
    Ok(to_rad)
}

/// The report (Markdown).
pub fn report(fit: &ThermalFit, source: &str, unit: &str) -> String {
    let unit = gyrocal_certificate::md_text(unit);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Gyro bias against temperature: {}\n",
        gyrocal_certificate::md_code(source)
    );
    let _ = writeln!(
        s,
        "{} bins from {:.2} to {:.2} deg C; reference {:.2} deg C; bias = b + sum_k c_k (T - T_ref)^k, {unit}.\n",
        fit.bins.len(),
        fit.t_min_c,
        fit.t_max_c,
        fit.t_ref_c
    );
    let _ = writeln!(s, "| term | x | y | z |\n|---|---|---|---|");
    for k in 0..=fit.poly.len() {
        let c = if k == 0 { fit.bias } else { fit.poly[k - 1] };
        let e = fit.std_err[k];
        let name = if k == 0 {
            "b".to_string()
        } else {
            format!("c{k}")
        };
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} |",
            value_pm(c.x, e.x),
            value_pm(c.y, e.y),
            value_pm(c.z, e.z)
        );
    }
    let chi = fit.reduced_chi2;
    let _ = writeln!(
        s,
        "\nReduced chi-square against the bins' noise: {:.2}, {:.2}, {:.2}.\n\n| T (deg C) | samples | mean x | mean y | mean z | residual x | residual y | residual z |\n|---|---|---|---|---|---|---|---|",
        chi.x, chi.y, chi.z
    );
    for b in &fit.bins {
        let _ = writeln!(
            s,
            "| {:.2} | {} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} |",
            b.temp_c,
            b.samples,
            b.mean.x,
            b.mean.y,
            b.mean.z,
            b.residual.x,
            b.residual.y,
            b.residual.z
        );
    }
    s
}

/// The figure: each axis's bin means against temperature with the fitted curve and its band
/// of two standard errors, in the axis's colour, as SVG text.
pub fn plot(fit: &ThermalFit, unit: &str) -> Result<String> {
    gyrocal_plot::svg((900, 900), |root| plot_on(root, fit, unit))
        .map_err(crate::plot::cannot_draw("the thermal figure"))
}

fn plot_on(
    root: &gyrocal_plot::Area<'_>,
    fit: &ThermalFit,
    unit: &str,
) -> std::result::Result<(), String> {
    use gyrocal_plot::{AXIS, Mark, Style, failed, key};
    let areas = root.split_evenly((3, 1));
    let (t0, t1) = (fit.t_min_c, fit.t_max_c);
    let pad = 0.05 * (t1 - t0);
    for (axis, area) in areas.iter().enumerate() {
        let colour = AXIS[axis];
        let band_colour = gyrocal_plot::light(colour, 0.2);
        let curve: Vec<(f64, f64, f64)> = (0..=200)
            .map(|i| {
                let t = t0 + (t1 - t0) * i as f64 / 200.0;
                (t, fit.bias_at(t)[axis], 2.0 * fit.bias_std_err_at(axis, t))
            })
            .collect();
        let ys = fit
            .bins
            .iter()
            .map(|b| b.mean[axis])
            .chain(curve.iter().map(|c| c.1));
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
        let margin = 0.1 * (hi - lo).max(1e-9);
        let title = format!("{} axis: bias against temperature", ["x", "y", "z"][axis]);
        let (area, strip) = gyrocal_plot::beside(area, gyrocal_plot::KEY_WIDTH);
        let mut chart = crate::plot::panel(&area, &title, 90)
            .build_cartesian_2d((t0 - pad)..(t1 + pad), (lo - margin)..(hi + margin))
            .map_err(failed)?;
        chart
            .configure_mesh()
            .x_desc("temperature, deg C")
            .y_desc(format!("bias, {unit}"))
            .draw()
            .map_err(failed)?;
        let band: Vec<(f64, f64)> = curve
            .iter()
            .map(|c| (c.0, c.1 + c.2))
            .chain(curve.iter().rev().map(|c| (c.0, c.1 - c.2)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, band_colour.filled())))
            .map_err(failed)?;
        chart
            .draw_series(
                fit.bins
                    .iter()
                    .map(|b| Circle::new((b.temp_c, b.mean[axis]), 2, colour.mix(0.5).filled())),
            )
            .map_err(failed)?;
        chart
            .draw_series(LineSeries::new(
                curve.iter().map(|c| (c.0, c.1)),
                colour.stroke_width(2),
            ))
            .map_err(failed)?;
        key(
            &strip,
            &[
                ("bin means".into(), Mark::Dot(colour)),
                (
                    "fit".into(),
                    Mark::Line(Style {
                        colour,
                        thin: false,
                    }),
                ),
                (
                    "2-sigma band".into(),
                    Mark::Line(Style {
                        colour: band_colour,
                        thin: false,
                    }),
                ),
            ],
        )?;
    }
    Ok(())
}
