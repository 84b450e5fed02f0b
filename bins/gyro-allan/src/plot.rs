//! Allan curves on log-log axes with their error bars and the noise terms read off them (SVG).
//!
//! As IEEE Std 952 annex C draws them: each axis's curve with its 68 % interval, the fitted
//! slope -1/2 line of angle random walk marked and labelled N where it crosses tau = 1 s, the
//! flat line of bias instability at the curve's minimum labelled B (the minimum / 0.664), and
//! the slope +1/2 line of rate random walk labelled K where it crosses tau = 3 s. The values and
//! their units are listed in a panel below the data, with the legend, so nothing covers a point.

use gyrocal::allan::{NoiseParams, Point};
use gyrocal::{Error, Result};
use gyrocal_plot::plotters::prelude::*;

const AXES: [&str; 3] = ["gx", "gy", "gz"];

/// A value as the panel shows it: four significant digits, or a dash when not measured.
fn value(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| gyrocal::numbers::sig(v, 4))
}

/// The figure, as SVG text.
pub fn curves(curves: &[Vec<Point>], params: &[NoiseParams], unit: &str) -> Result<String> {
    if !curves
        .iter()
        .flatten()
        .any(|p| p.dev > 0.0 && p.dev.is_finite())
    {
        return Err(Error::data("the Allan figure", "cannot draw: no points"));
    }
    gyrocal_plot::svg((900, 780), |root| curves_on(root, curves, params, unit))
        .map_err(|e| Error::data("the Allan figure", format!("cannot draw: {e}")))
}

fn curves_on(
    root: &gyrocal_plot::Area<'_>,
    curves: &[Vec<Point>],
    params: &[NoiseParams],
    unit: &str,
) -> std::result::Result<(), String> {
    let fail = |e: String| e;
    let all: Vec<&Point> = curves
        .iter()
        .flatten()
        .filter(|p| p.dev > 0.0 && p.dev.is_finite())
        .collect();
    if all.is_empty() {
        return Err(fail("no points".into()));
    }
    let (tmin, tmax) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.tau), b.max(p.tau))
    });
    let lo = all
        .iter()
        .map(|p| p.lo.max(p.dev * 0.1))
        .fold(f64::INFINITY, f64::min)
        * 0.8;
    let hi = all
        .iter()
        .map(|p| p.hi.min(p.dev * 10.0))
        .fold(0.0, f64::max)
        * 1.25;
    let (x0, x1) = (tmin * 0.8, tmax * 1.25);
    let (top, panel) = root.split_vertically(610);
    let mut chart = ChartBuilder::on(&top)
        .caption(format!("Allan deviation ({unit})"), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d((x0..x1).log_scale(), (lo..hi).log_scale())
        .map_err(|e| fail(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("averaging time tau, s")
        .y_desc(format!("Allan deviation, {unit}"))
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    let inside = |t: f64, v: f64| t > x0 && t < x1 && v > lo && v < hi;
    for (i, (c, p)) in curves.iter().zip(params).enumerate() {
        let col = gyrocal_plot::AXIS[i % 3];
        let pts: Vec<(f64, f64)> = c
            .iter()
            .filter(|q| q.dev > 0.0)
            .map(|q| (q.tau, q.dev))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, col.stroke_width(2)))
            .map_err(|e| fail(e.to_string()))?;
        chart
            .draw_series(
                c.iter()
                    .filter(|q| q.lo > 0.0 && q.hi.is_finite())
                    .map(|q| {
                        PathElement::new(
                            vec![(q.tau, q.lo.max(lo)), (q.tau, q.hi.min(hi))],
                            col.stroke_width(1),
                        )
                    }),
            )
            .map_err(|e| fail(e.to_string()))?;
        let light = col.mix(0.5);
        // The fitted lines, each drawn where it stays inside the plot, and its reading point.
        type Line = fn(f64, f64) -> f64;
        let lines: [(Option<f64>, Line, f64, &str); 2] = [
            (p.n, |n, t| n / t.sqrt(), 1.0, "N"),
            (p.k, |k, t| k * (t / 3.0).sqrt(), 3.0, "K"),
        ];
        for (coef, f, at, name) in lines {
            let Some(coef) = coef else { continue };
            let line: Vec<(f64, f64)> = (0..=40)
                .map(|j| x0 * (x1 / x0).powf(j as f64 / 40.0))
                .map(|t| (t, f(coef, t)))
                .filter(|&(t, v)| inside(t, v))
                .collect();
            if line.len() >= 2 {
                chart
                    .draw_series(LineSeries::new(line, light.stroke_width(1)))
                    .map_err(|e| fail(e.to_string()))?;
            }
            mark(&mut chart, (at, f(coef, at)), name, col, inside).map_err(fail)?;
        }
        // Bias instability: the flat line at the minimum, over a decade about where it is.
        if p.min_dev > 0.0 && p.b_tau > 0.0 {
            let flat: Vec<(f64, f64)> = [p.b_tau / 3.0, p.b_tau * 3.0]
                .iter()
                .map(|&t| (t.clamp(x0, x1), p.min_dev))
                .collect();
            if inside(p.b_tau, p.min_dev) {
                chart
                    .draw_series(LineSeries::new(flat, light.stroke_width(1)))
                    .map_err(|e| fail(e.to_string()))?;
            }
            mark(&mut chart, (p.b_tau, p.min_dev), "B", col, inside).map_err(fail)?;
        }
    }
    // The panel: one line an axis with its colour, the values and units; then what they are.
    let text = |s: String, x: i32, y: i32, c: RGBColor| {
        panel.draw(&Text::new(
            s,
            (x, y),
            ("sans-serif", 14).into_font().color(&c),
        ))
    };
    for (i, p) in params.iter().enumerate().take(3) {
        let y = 12 + 24 * i as i32;
        let col = gyrocal_plot::AXIS[i];
        panel
            .draw(&PathElement::new(
                vec![(95, y + 7), (125, y + 7)],
                col.stroke_width(2),
            ))
            .map_err(|e| fail(e.to_string()))?;
        text(
            format!(
                "{}   N {} {unit}/sqrt(Hz)   B {} {unit} (at tau {} s)   K {} {unit}/sqrt(s)",
                AXES[i],
                value(p.n),
                gyrocal::numbers::sig(p.b, 4),
                gyrocal::numbers::sig(p.b_tau, 3),
                value(p.k)
            ),
            135,
            y,
            BLACK,
        )
        .map_err(|e| fail(e.to_string()))?;
    }
    for (k, line) in [
        "N: angle random walk, the slope -1/2 line at tau = 1 s.  K: rate random walk, the slope +1/2 line at tau = 3 s.",
        "B: bias instability, the flat line at the curve's minimum, divided by 0.664.",
        "Bars: 68.3 % intervals (chi-square with the equivalent degrees of freedom, NIST SP 1065).",
    ]
    .into_iter()
    .enumerate()
    {
        text(
            line.to_string(),
            95,
            12 + 24 * 3 + 4 + 20 * k as i32,
            gyrocal_plot::NOTE,
        )
        .map_err(|e| fail(e.to_string()))?;
    }
    Ok(())
}

/// A ring at `at` with the term's letter beside it, when it falls inside the plot.
fn mark<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<
            gyrocal_plot::plotters::coord::combinators::LogCoord<f64>,
            gyrocal_plot::plotters::coord::combinators::LogCoord<f64>,
        >,
    >,
    at: (f64, f64),
    name: &str,
    col: RGBColor,
    inside: impl Fn(f64, f64) -> bool,
) -> std::result::Result<(), String> {
    if !inside(at.0, at.1) {
        return Ok(());
    }
    chart
        .draw_series([Circle::new(at, 5, col.stroke_width(2))])
        .map_err(|e| e.to_string())?;
    chart
        .draw_series([EmptyElement::at(at)
            + Text::new(
                name.to_string(),
                (7, -16),
                ("sans-serif", 15).into_font().color(&col),
            )])
        .map(|_| ())
        .map_err(|e| e.to_string())
}
