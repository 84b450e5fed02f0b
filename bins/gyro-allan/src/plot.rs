//! Allan curves on log-log axes with their error bars and the fitted N and K lines (SVG).

use std::path::Path;

use gyrocal::allan::{NoiseParams, Point};
use gyrocal::{Error, Result};
use plotters::prelude::*;

pub fn curves(
    path: &Path,
    curves: &[Vec<Point>],
    params: &[NoiseParams],
    unit: &str,
) -> Result<()> {
    let place = path.display().to_string();
    let fail = |e: String| Error::data(place.clone(), format!("cannot draw: {e}"));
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
        .fold(f64::INFINITY, f64::min);
    let hi = all
        .iter()
        .map(|p| p.hi.min(p.dev * 10.0))
        .fold(0.0, f64::max);
    let root = SVGBackend::new(path, (900, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("Allan deviation ({unit})"), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (tmin * 0.8..tmax * 1.25).log_scale(),
            (lo * 0.8..hi * 1.25).log_scale(),
        )
        .map_err(|e| fail(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("tau, s")
        .y_desc(format!("sigma, {unit}"))
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    let colours = [
        RGBColor(200, 40, 40),
        RGBColor(30, 120, 30),
        RGBColor(30, 60, 200),
    ];
    for (i, (c, p)) in curves.iter().zip(params).enumerate() {
        let col = colours[i % 3];
        let pts: Vec<(f64, f64)> = c
            .iter()
            .filter(|q| q.dev > 0.0)
            .map(|q| (q.tau, q.dev))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))
            .map_err(|e| fail(e.to_string()))?
            .label(["gx", "gy", "gz"][i % 3])
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        chart
            .draw_series(
                c.iter()
                    .filter(|q| q.lo > 0.0 && q.hi.is_finite())
                    .map(|q| {
                        PathElement::new(
                            vec![(q.tau, q.lo.max(lo * 0.8)), (q.tau, q.hi.min(hi * 1.25))],
                            col.stroke_width(1),
                        )
                    }),
            )
            .map_err(|e| fail(e.to_string()))?;
        // The fitted lines: N / sqrt(tau) and K sqrt(tau / 3), dashed as light strokes.
        let light = col.mix(0.45);
        // The fitted -1/2 (N) and +1/2 (K) lines, drawn where they stay inside the plot.
        type Slope = fn(f64, f64) -> f64;
        let lines: [(Option<f64>, Slope); 2] = [
            (p.n, |n, t| n / t.sqrt()),
            (p.k, |k, t| k * (t / 3.0).sqrt()),
        ];
        for (c, f) in lines {
            let Some(c) = c else { continue };
            let line: Vec<(f64, f64)> = [tmin, tmax]
                .iter()
                .map(|&t| (t, f(c, t)))
                .filter(|(_, v)| *v > lo * 0.8 && *v < hi * 1.25)
                .collect();
            if line.len() == 2 {
                chart
                    .draw_series(LineSeries::new(line, light.stroke_width(1)))
                    .map_err(|e| fail(e.to_string()))?;
            }
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| fail(e.to_string()))?;
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}
