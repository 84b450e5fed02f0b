//! The before and after errors against the input rate, as SVG (the paper's Table 1 drawn), and
//! the panel every figure of gyro-fitk draws on.

use gyrocal::fit::TableRow;
use gyrocal::plan::BodyAxis;
use gyrocal::{Error, Result};
use gyrocal_plot::{self as plot, Mark, Style, plotters::coord::Shift, plotters::prelude::*};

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
        .x_label_area_size(35)
        .y_label_area_size(y_labels);
    b
}

/// A figure's drawing error, named by what it draws.
pub fn cannot_draw(what: &str) -> impl Fn(String) -> Error + '_ {
    move |e| Error::data(what, format!("cannot draw: {e}"))
}

/// Table 1 drawn: each axis's error against the input rate, before (nominal scale) and after
/// calibration, as SVG text.
pub fn errors(table: &[TableRow]) -> Result<String> {
    plot::svg((900, 700), |root| errors_on(root, table)).map_err(cannot_draw("the Table 1 figure"))
}

fn errors_on(root: &plot::Area<'_>, table: &[TableRow]) -> std::result::Result<(), String> {
    let (top, bottom) = root.split_vertically(350);
    for (panel, title, before) in [
        (top, "Before calibration (nominal scale)", true),
        (bottom, "After calibration", false),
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
        let (area, strip) = plot::beside(&panel, plot::KEY_WIDTH - 50);
        let mut entries = Vec::new();
        let max_in = table.iter().map(|r| r.input_dps.abs()).fold(1.0, f64::max) * 1.1;
        let max_err = table.iter().map(|r| err(r).abs()).fold(1e-6, f64::max) * 1.2;
        let mut chart = ChartBuilder::on(&area)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(80)
            .build_cartesian_2d(-max_in..max_in, -max_err..max_err)
            .map_err(plot::failed)?;
        chart
            .configure_mesh()
            .x_desc("input rate, deg/s")
            .y_desc("error, deg/s")
            .draw()
            .map_err(plot::failed)?;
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
            let style = Style {
                colour: plot::AXIS[i],
                thin: false,
            };
            chart
                .draw_series(LineSeries::new(pts.clone(), style.line()))
                .map_err(plot::failed)?;
            entries.push((format!("{} axis", a.name()), Mark::Line(style)));
            chart
                .draw_series(
                    pts.into_iter()
                        .map(|p| Circle::new(p, 3, style.colour.filled())),
                )
                .map_err(plot::failed)?;
        }
        plot::key(&strip, &entries)?;
    }
    Ok(())
}
