//! `multi-position`: calibration by hand-held rests (lib `multipos`), its calibration file,
//! report and figure.

use std::fmt::Write as _;
use std::path::Path;

use gyrocal::multipos::{self, Options, Recording, Solution};
use gyrocal::{Error, Result};
use gyrocal_plot::plotters::prelude::*;
use gyrocal_records::{Stream, StreamOptions};

use crate::plot::panel;
use crate::report::value_pm;

/// Reads the records (`t gx gy gz ax ay az`) and calibrates.
pub fn run(input: Option<&Path>, io: &StreamOptions, opts: &Options) -> Result<(Solution, String)> {
    let mut s = Stream::open(input, io)?;
    s.input_col("t")?;
    let g = s.input_cols(["gx", "gy", "gz"])?;
    let a = s.input_cols(["ax", "ay", "az"])?;
    let mut rec = Recording::default();
    crate::read_timed(&mut s, |row, t| {
        rec.push(
            t,
            [row.f64(g[0])?, row.f64(g[1])?, row.f64(g[2])?],
            [row.f64(a[0])?, row.f64(a[1])?, row.f64(a[2])?],
        );
        Ok(())
    })?;
    let place = s.place().to_string();
    let sol = multipos::fit(&rec, opts).map_err(|e| Error::data(&place, e.0))?;
    Ok((sol, place))
}

/// The report (Markdown): the detector at each threshold, the parameters with their standard
/// errors, and the residuals per rest and per turn before and after.
pub fn report(sol: &Solution, source: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Multi-position calibration of {}\n",
        gyrocal_certificate::md_code(source)
    );
    let _ = writeln!(
        s,
        "{} rests used (threshold {} x the first rest's variance norm), {} turns between them; samples every {:.4} s.\n",
        sol.rests.len(),
        sol.multiple,
        sol.rests.len().saturating_sub(1),
        sol.sample_interval_s
    );
    let _ = writeln!(
        s,
        "## Rest detector\n\n| multiple | threshold | rests | accel RMS (g) |\n|---|---|---|---|"
    );
    for t in &sol.thresholds {
        let res = match &t.accel_residual {
            Ok(r) => format!("{r:.6}"),
            Err(e) => format!("refused: {e}"),
        };
        let mark = if t.multiple == sol.multiple {
            " (used)"
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "| {}{mark} | {:.4e} | {} | {res} |",
            t.multiple, t.threshold, t.rests
        );
    }
    let (k, ang) = sol.accel.scales_and_angles();
    let c_se = sol.accel.correction_std_err;
    let _ = writeln!(s, "\n## Accelerometer: a = C (a_raw - b)\n");
    let _ = writeln!(s, "| | x | y | z |\n|---|---|---|---|");
    let _ = writeln!(
        s,
        "| scale (g per unit) | {} | {} | {} |",
        value_pm(k.x, c_se[0]),
        value_pm(k.y, c_se[3]),
        value_pm(k.z, c_se[5])
    );
    let b = &sol.accel.bias;
    let bs = &sol.accel.bias_std_err;
    let _ = writeln!(
        s,
        "| bias (input units) | {} | {} | {} |",
        value_pm(b.x, bs.x),
        value_pm(b.y, bs.y),
        value_pm(b.z, bs.z)
    );
    let _ = writeln!(
        s,
        "\nMisalignment (rad): yz {:.5}, zy {:.5}, zx {:.5}.",
        ang[0], ang[1], ang[2]
    );
    let _ = writeln!(
        s,
        "\n## Gyro: w = G (w_raw - b), deg/s\n\n| row | G (deg/s per unit) +- standard error |\n|---|---|"
    );
    for r in 0..3 {
        let cells: Vec<String> = (0..3)
            .map(|c| {
                value_pm(
                    sol.gyro.correction[(r, c)],
                    sol.gyro.correction_std_err[(r, c)],
                )
            })
            .collect();
        let _ = writeln!(s, "| {} | {} |", ["x", "y", "z"][r], cells.join(" ; "));
    }
    let gb = &sol.gyro.bias;
    let _ = writeln!(
        s,
        "\nBias {:.3}, {:.3}, {:.3} input units ({}); nominal scale {:.4} units per deg/s ({}).",
        gb.x,
        gb.y,
        gb.z,
        if sol.gyro.bias_std_err.norm() > 0.0 {
            "refined by the fit"
        } else {
            "the first rest's mean"
        },
        sol.gyro.nominal_scale,
        if sol.gyro.nominal_from_data {
            "found from the data"
        } else {
            "given"
        }
    );
    let _ = writeln!(
        s,
        "\n## Residuals per rest and per turn\n\n| rest | from t (s) | to t (s) | accel before (g) | accel after (g) | turn to next before (deg) | after (deg) |\n|---|---|---|---|---|---|---|"
    );
    for (i, r) in sol.rests.iter().enumerate() {
        let turn = |v: &[f64]| v.get(i).map_or(String::new(), |x| format!("{x:.4}"));
        let _ = writeln!(
            s,
            "| {} | {:.2} | {:.2} | {:.6} | {:.6} | {} | {} |",
            i + 1,
            r.start_t,
            r.end_t,
            sol.accel
                .residual_before
                .get(i)
                .copied()
                .unwrap_or(f64::NAN),
            sol.accel.residual_after[i],
            turn(&sol.gyro.residual_before_deg),
            turn(&sol.gyro.residual_after_deg)
        );
    }
    let _ = writeln!(
        s,
        "\nBefore: the accelerometer at the closed-form ellipsoid start, the gyro at the nominal scale on every axis. RMS after: accel {:.6} g, turns {:.4} deg.",
        sol.accel.rms_g(),
        sol.gyro.rms_deg()
    );
    s
}

/// The figure: the detector's variance norm over the recording with the threshold and the
/// rests used, and the residuals per rest and per turn before and after, as SVG text.
pub fn plot(sol: &Solution) -> Result<String> {
    gyrocal_plot::svg((1000, 900), |root| plot_on(root, sol))
        .map_err(crate::plot::cannot_draw("the multi-position figure"))
}

fn plot_on(root: &gyrocal_plot::Area<'_>, sol: &Solution) -> std::result::Result<(), String> {
    use gyrocal_plot::{Mark, NOTE, OTHER, Style, failed, key};
    let areas = root.split_evenly((3, 1));
    let rest = OTHER[3];
    let threshold = OTHER[2];

    // The detector, on a log scale: one point in a hundred is enough to draw it.
    let n = sol.variance_norm.len();
    let dt = sol.sample_interval_s;
    let floor = sol.init_variance_norm * 1e-2;
    let pts: Vec<(f64, f64)> = (0..n)
        .step_by((n / 4000).max(1))
        .map(|i| (i as f64 * dt, sol.variance_norm[i].max(floor)))
        .collect();
    let top = pts.iter().map(|p| p.1).fold(floor * 10.0, f64::max) * 2.0;
    let end_t = n as f64 * dt;
    let th = sol.multiple * sol.init_variance_norm;
    let (area, strip) = gyrocal_plot::beside(&areas[0], gyrocal_plot::KEY_WIDTH);
    let mut chart = panel(
        &area,
        "Rest detector: windowed accelerometer variance norm",
        80,
    )
    .build_cartesian_2d(0.0..end_t, (floor..top).log_scale())
    .map_err(failed)?;
    chart
        .configure_mesh()
        .x_desc("time from the start, s (sample count x median interval)")
        .y_desc("variance norm, unit^2")
        .draw()
        .map_err(failed)?;
    chart
        .draw_series(sol.rests.iter().map(|r| {
            Rectangle::new(
                [(r.start as f64 * dt, floor), (r.end as f64 * dt, top)],
                rest.mix(0.2).filled(),
            )
        }))
        .map_err(failed)?;
    chart
        .draw_series(LineSeries::new(pts, NOTE.stroke_width(1)))
        .map_err(failed)?;
    chart
        .draw_series(LineSeries::new(
            vec![(0.0, th), (end_t, th)],
            threshold.stroke_width(2),
        ))
        .map_err(failed)?;
    key(
        &strip,
        &[
            (
                "variance norm".into(),
                Mark::Line(Style {
                    colour: NOTE,
                    thin: true,
                }),
            ),
            (
                format!("threshold, {} x first rest", sol.multiple),
                Mark::Line(Style {
                    colour: threshold,
                    thin: false,
                }),
            ),
            ("rests used (shaded)".into(), Mark::Dot(rest)),
        ],
    )?;

    for (area, title, unit, before, after) in [
        (
            &areas[1],
            "Accelerometer: |a| - 1 g per rest, before (closed-form start) and after",
            "|a| - 1, g",
            &sol.accel.residual_before,
            &sol.accel.residual_after,
        ),
        (
            &areas[2],
            "Gyro: gravity predicted by each turn against the next rest",
            "angle, deg",
            &sol.gyro.residual_before_deg,
            &sol.gyro.residual_after_deg,
        ),
    ] {
        let top = before
            .iter()
            .chain(after.iter())
            .map(|v| v.abs())
            .fold(1e-9, f64::max)
            * 1.2;
        let lo = if before.iter().chain(after.iter()).any(|&v| v < 0.0) {
            -top
        } else {
            0.0
        };
        let count = before.len().max(after.len()).max(1);
        let (area, strip) = gyrocal_plot::beside(area, gyrocal_plot::KEY_WIDTH);
        let mut chart = panel(&area, title, 80)
            .build_cartesian_2d(0.5..count as f64 + 0.5, lo..top)
            .map_err(failed)?;
        chart
            .configure_mesh()
            .x_desc("rest (turn: from this rest to the next)")
            .y_desc(unit)
            .draw()
            .map_err(failed)?;
        let (was, now) = (OTHER[0], OTHER[1]);
        for (v, c) in [(before, was), (after, now)] {
            chart
                .draw_series(
                    v.iter()
                        .enumerate()
                        .map(|(i, &y)| Circle::new((i as f64 + 1.0, y), 3, c.filled())),
                )
                .map_err(failed)?;
        }
        key(
            &strip,
            &[
                ("before".into(), Mark::Dot(was)),
                ("after".into(), Mark::Dot(now)),
            ],
        )?;
    }
    Ok(())
}
