//! The before and after errors against the input rate, as SVG (the paper's Table 1 drawn), and
//! the pieces every figure of gyro-fitk shares.

use std::path::Path;

use gyrocal::fit::TableRow;
use gyrocal::plan::BodyAxis;
use gyrocal::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// A panel of a figure: its caption, margin and label areas, as the multi-position and thermal
/// figures draw them (`y_labels` wide enough for the numbers of its axis).
pub fn panel<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    y_labels: u32,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.caption(title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(y_labels);
    b
}

/// A chart's legend on a framed white box, as every figure of gyro-fitk draws it.
pub fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> std::result::Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

/// A key beside the data, in its own strip of the figure, so that it covers no point: a short
/// line in each entry's colour and its name.
pub fn key<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor)],
) -> std::result::Result<(), String> {
    for (i, (name, colour)) in entries.iter().enumerate() {
        let y = 50 + 24 * i as i32;
        area.draw(&PathElement::new(
            vec![(8, y), (32, y)],
            colour.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?;
        area.draw(&Circle::new((20, y), 3, colour.filled()))
            .map_err(|e| e.to_string())?;
        area.draw(&Text::new(
            name.clone(),
            (40, y - 7),
            ("sans-serif", 14).into_font(),
        ))
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}

pub fn errors(path: &Path, table: &[TableRow]) -> Result<()> {
    let place = path.display().to_string();
    let fail = |e: String| Error::data(place.clone(), format!("cannot draw: {e}"));
    let root = SVGBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    let (top, bottom) = root.split_vertically(350);
    let colours = [
        RGBColor(200, 40, 40),
        RGBColor(30, 120, 30),
        RGBColor(30, 60, 200),
    ];
    for (panel, title, before) in [
        (
            top,
            "Before calibration (nominal scale): error, deg/s",
            true,
        ),
        (bottom, "After calibration: error, deg/s", false),
    ] {
        let err = |r: &TableRow| {
            if before {
                r.before_error()
            } else {
                r.after_error()
            }
        };
        // The data on the left, the key in a strip on the right: the +100 deg/s points are
        // where a key inside the plot would go.
        let (area, strip) = panel.split_horizontally(780);
        let mut entries = Vec::new();
        let max_in = table.iter().map(|r| r.input_dps.abs()).fold(1.0, f64::max) * 1.1;
        let max_err = table.iter().map(|r| err(r).abs()).fold(1e-6, f64::max) * 1.2;
        let mut chart = ChartBuilder::on(&area)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(-max_in..max_in, -max_err..max_err)
            .map_err(|e| fail(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("input rate, deg/s")
            .draw()
            .map_err(|e| fail(e.to_string()))?;
        for (i, a) in [BodyAxis::X, BodyAxis::Y, BodyAxis::Z]
            .into_iter()
            .enumerate()
        {
            let mut pts: Vec<(f64, f64)> = table
                .iter()
                .filter(|r| r.axis == a)
                .map(|r| (r.input_dps, err(r)))
                .collect();
            if pts.is_empty() {
                continue;
            }
            pts.sort_by(|p, q| p.0.total_cmp(&q.0));
            let c = colours[i];
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(|e| fail(e.to_string()))?;
            entries.push((format!("{} axis", a.name()), c));
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, c.filled())))
                .map_err(|e| fail(e.to_string()))?;
        }
        key(&strip, &entries).map_err(fail)?;
    }
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}
