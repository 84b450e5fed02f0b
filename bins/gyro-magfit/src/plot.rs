//! `--plot`: the samples in three projections before and after the correction, with the fitted
//! ellipse and the circle of the corrected field.

use gyrocal::magfit::MagFit;
use gyrocal::{Error, Result};
use gyrocal_plot::plotters::prelude::*;
use nalgebra::{Matrix2, Vector3};

/// At most this many samples are drawn in each panel (every k-th), so that the SVG stays small.
const MAX_POINTS: usize = 800;

/// The three planes: (horizontal axis, vertical axis).
const PLANES: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];
const NAMES: [&str; 3] = ["mx", "my", "mz"];

/// The outline of the projection onto plane (i, j) of `{c + L u : |u| = 1}` for a 3x3 `l`:
/// the ellipse whose shape is the (i, j) block of `L L'`, drawn as 180 points.
fn outline(
    c: &Vector3<f64>,
    l: &nalgebra::Matrix3<f64>,
    (i, j): (usize, usize),
) -> Vec<(f64, f64)> {
    let g = l * l.transpose();
    let block = Matrix2::new(g[(i, i)], g[(i, j)], g[(j, i)], g[(j, j)]);
    let Some(chol) = block.cholesky() else {
        return Vec::new();
    };
    let lo = chol.l();
    (0..=180)
        .map(|k| {
            let t = k as f64 * std::f64::consts::TAU / 180.0;
            let p = lo * nalgebra::Vector2::new(t.cos(), t.sin());
            (c[i] + p.x, c[j] + p.y)
        })
        .collect()
}

/// The figure, as SVG text.
pub fn draw(samples: &[Vector3<f64>], fit: &MagFit) -> Result<String> {
    gyrocal_plot::svg((1200, 820), |root| draw_on(root, samples, fit))
        .map_err(|e| Error::data("the magnetometer figure", format!("cannot draw: {e}")))
}

fn draw_on(
    root: &gyrocal_plot::Area<'_>,
    samples: &[Vector3<f64>],
    fit: &MagFit,
) -> std::result::Result<(), String> {
    let fail = |e: String| e;
    let step = samples.len().div_ceil(MAX_POINTS).max(1);
    let raw: Vec<Vector3<f64>> = samples.iter().step_by(step).copied().collect();
    let corrected: Vec<Vector3<f64>> = raw.iter().map(|m| fit.correct(m)).collect();
    // The fitted ellipsoid is {b + F S u}; the corrected sphere {F u}.
    let s = fit
        .correction
        .try_inverse()
        .unwrap_or_else(nalgebra::Matrix3::identity);
    let ellipsoid = (fit.offset, s * fit.field);
    let sphere = (Vector3::zeros(), nalgebra::Matrix3::identity() * fit.field);

    let (title, body) = root.split_vertically(40);
    title
        .titled(
            &format!(
                "Magnetometer: {} fit, field {}, relative residual {} (samples grey, fit purple)",
                fit.kind.name(),
                gyrocal::numbers::sig(fit.field, 4),
                gyrocal::numbers::sig(fit.residual, 3)
            ),
            ("sans-serif", 20),
        )
        .map_err(|e| fail(e.to_string()))?;
    let rows = body.split_evenly((2, 3));
    // The planes belong to no one axis: the samples grey, the fitted curve the first other
    // colour, neither one of the axes' colours.
    let dot = gyrocal_plot::NOTE.mix(0.35);
    let line = gyrocal_plot::OTHER[1];
    for (k, area) in rows.iter().enumerate() {
        let (after, plane) = (k >= 3, PLANES[k % 3]);
        let (pts, (c, l)) = if after {
            (&corrected, sphere)
        } else {
            (&raw, ellipsoid)
        };
        let curve = outline(&c, &l, plane);
        // Equal scales on both axes, so that a circle looks like one: a square window about
        // the curve's and the samples' common centre.
        let xs = pts
            .iter()
            .map(|p| p[plane.0])
            .chain(curve.iter().map(|p| p.0));
        let ys = pts
            .iter()
            .map(|p| p[plane.1])
            .chain(curve.iter().map(|p| p.1));
        let span = |v: &mut dyn Iterator<Item = f64>| {
            v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            })
        };
        let (x0, x1) = span(&mut xs.into_iter());
        let (y0, y1) = span(&mut ys.into_iter());
        let half = 0.55 * (x1 - x0).max(y1 - y0).max(1e-9);
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let caption = format!(
            "{}: {} against {}",
            if after {
                "corrected, with the circle of the field"
            } else {
                "raw, with the fitted ellipse"
            },
            NAMES[plane.1],
            NAMES[plane.0]
        );
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 13))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
            .map_err(|e| fail(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc(format!("{}, input unit", NAMES[plane.0]))
            .y_desc(format!("{}, input unit", NAMES[plane.1]))
            .draw()
            .map_err(|e| fail(e.to_string()))?;
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Circle::new((p[plane.0], p[plane.1]), 1, dot.filled())),
            )
            .map_err(|e| fail(e.to_string()))?;
        chart
            .draw_series(LineSeries::new(curve, line.stroke_width(2)))
            .map_err(|e| fail(e.to_string()))?;
    }
    Ok(())
}
