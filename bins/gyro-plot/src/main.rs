//! gyro-plot: columns of a record stream against another, as an SVG figure.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use gyrocal::{Error, Result};
use gyrocal_cli::{self as cli, ReadArgs};
use gyrocal_plot::{self as plot, plotters::prelude::*};
use gyrocal_records::Stream;

/// Draw columns of a record stream against another (default `t`) as an SVG line chart.
///
/// For figures like the paper's Fig. 2 (raw and filtered rates) or an attitude history. The
/// first column is drawn thin (a raw rate behind its filtered one); a column `truth_X` beside
/// X is drawn thin in X's colour; `--lower` columns go to a panel below on the same x axis. Long
/// recordings are reduced to at most `--points` per series by keeping each bucket's minimum
/// and maximum, so that spikes stay visible. Rows with a missing value in a plotted column are
/// left out of that series.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Example:\n  gyro-kalman --r 1.7 --keep-raw static.csv | gyro-plot --y gz_raw,gz --title 'Fig. 2' --out fig2.svg"
)]
struct Cli {
    /// The x column.
    #[arg(long, default_value = "t")]
    x: String,
    /// The y columns, comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    y: Vec<String>,
    /// Output SVG file.
    #[arg(long, value_name = "FILE.svg")]
    out: PathBuf,
    /// Title above the figure.
    #[arg(long, default_value = "")]
    title: String,
    /// Label of the y axis.
    #[arg(long, default_value = "")]
    y_label: String,
    /// Label of the x axis [default: the x column; for `t`, "t, s" or with --relative-x
    /// "time from the start, s"].
    #[arg(long)]
    x_label: Option<String>,
    /// Plot x relative to its first value (times since the start).
    #[arg(long)]
    relative_x: bool,
    /// Most points per series.
    #[arg(long, default_value_t = 4000, value_parser = cli::at_least_one)]
    points: usize,
    /// Columns for a second panel below the first, on the same x axis (an error against a
    /// truth, say), comma-separated.
    #[arg(long, value_delimiter = ',', value_name = "COLS")]
    lower: Vec<String>,
    /// Label of the lower panel's y axis.
    #[arg(long, default_value = "")]
    lower_label: String,
    /// Break a line where neighbouring values differ by more than this, instead of drawing
    /// the jump: for angles that wrap (heading at +-180 deg: `--break-jumps 180`).
    #[arg(long, value_name = "AMOUNT", value_parser = cli::positive)]
    break_jumps: Option<f64>,
    #[command(flatten)]
    io: ReadArgs,
}

fn main() -> ExitCode {
    cli::run("gyro-plot", || {
        let args: Cli = cli::parse()?;
        let mut outs = cli::Outputs::new([args.io.input.as_deref()])?;
        outs.claim("--out", &args.out)?;
        let mut s = Stream::open(args.io.input.as_deref(), &(&args.io).into())?;
        let xc = s.input_col(&args.x)?;
        let ycs = args
            .y
            .iter()
            .chain(&args.lower)
            .map(|n| s.input_col(n))
            .collect::<Result<Vec<_>>>()?;
        let mut series: Vec<Vec<(f64, f64)>> = vec![Vec::new(); ycs.len()];
        let summary = s.read_each(|row| {
            let Some(x) = row.opt_f64(xc)? else {
                return Ok(());
            };
            for (sv, c) in series.iter_mut().zip(&ycs) {
                if let Some(y) = row.opt_f64(*c)? {
                    sv.push((x, y));
                }
            }
            Ok(())
        })?;
        cli::report_skipped(&summary);
        let x0 = series
            .iter()
            .filter_map(|s| s.first())
            .map(|p| p.0)
            .fold(f64::INFINITY, f64::min);
        if args.relative_x && x0.is_finite() {
            for sv in &mut series {
                sv.iter_mut().for_each(|p| p.0 -= x0);
            }
        }
        let mut series: Vec<Vec<(f64, f64)>> = series
            .into_iter()
            .map(|s| reduce(s, args.points.max(2)))
            .collect();
        let lower = series.split_off(args.y.len());
        let svg = draw(&args, &series, &lower)?;
        outs.write(&args.out, svg.as_bytes())?;
        outs.finish()
    })
}

/// At most `max` points: per bucket, the minimum and the maximum in x order.
fn reduce(s: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if s.len() <= max {
        return s;
    }
    let per = s.len().div_ceil(max / 2);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in s.chunks(per) {
        let lo = chunk.iter().min_by(|a, b| a.1.total_cmp(&b.1)).copied();
        let hi = chunk.iter().max_by(|a, b| a.1.total_cmp(&b.1)).copied();
        if let (Some(lo), Some(hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                out.extend([lo, hi])
            } else {
                out.extend([hi, lo])
            }
        }
    }
    out
}

/// The series cut where neighbouring values differ by more than `jump` (the whole series
/// when no jump is given).
fn pieces(s: &[(f64, f64)], jump: Option<f64>) -> Vec<&[(f64, f64)]> {
    let Some(jump) = jump else {
        return vec![s];
    };
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..s.len() {
        if (s[i].1 - s[i - 1].1).abs() > jump {
            out.push(&s[start..i]);
            start = i;
        }
    }
    out.push(&s[start..]);
    out
}

/// The smallest and largest x and y of some series, or None when they hold no point.
fn bounds(series: &[Vec<(f64, f64)>]) -> Option<(f64, f64, f64, f64)> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in series.iter().flatten() {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    x0.is_finite().then_some((x0, x1, y0, y1))
}

/// The figure as SVG text: the columns of `series` in one panel, `lower`'s in a second below.
fn draw(args: &Cli, series: &[Vec<(f64, f64)>], lower: &[Vec<(f64, f64)>]) -> Result<String> {
    let place = args.out.display().to_string();
    let fail = |e: String| Error::data(place.clone(), format!("cannot draw: {e}"));
    let Some((x0, x1, _, _)) = bounds(series).or(bounds(lower)) else {
        return Err(Error::data(
            place,
            "nothing to draw: no values in the plotted columns",
        ));
    };
    let (x0, x1) = match bounds(lower) {
        Some((a, b, _, _)) => (x0.min(a), x1.max(b)),
        None => (x0, x1),
    };
    let height = if args.lower.is_empty() { 520 } else { 760 };
    plot::svg((1000, height), |root| {
        panels(args, root, series, lower, x0, x1)
    })
    .map_err(fail)
}

/// The panels of [`draw`] on `root`.
fn panels(
    args: &Cli,
    root: &plot::Area<'_>,
    series: &[Vec<(f64, f64)>],
    lower: &[Vec<(f64, f64)>],
    x0: f64,
    x1: f64,
) -> std::result::Result<(), String> {
    // The contract's `t` is in seconds: its axis says so.
    let x_label =
        args.x_label
            .clone()
            .unwrap_or_else(|| match (args.x.as_str(), args.relative_x) {
                ("t", true) => "time from the start, s".to_string(),
                ("t", false) => "t, s".to_string(),
                (x, true) => format!("{x}, from its first value"),
                (x, false) => x.to_string(),
            });
    let panels = if args.lower.is_empty() {
        vec![(
            root.clone(),
            series,
            &args.y,
            args.title.as_str(),
            args.y_label.as_str(),
        )]
    } else {
        let (top, bottom) = root.split_vertically(500);
        vec![
            (
                top,
                series,
                &args.y,
                args.title.as_str(),
                args.y_label.as_str(),
            ),
            (bottom, lower, &args.lower, "", args.lower_label.as_str()),
        ]
    };
    for (area, series, names, title, y_label) in panels {
        // The key has a strip of its own at the right, so that it covers no data.
        let (plot_area, key_area) = plot::beside(&area, plot::KEY_WIDTH);
        let (y0, y1) = bounds(series).map_or((-1.0, 1.0), |b| (b.2, b.3));
        let pad = ((y1 - y0) * 0.05).max(1e-12);
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
            .map_err(plot::failed)?;
        chart
            .configure_mesh()
            .x_desc(x_label.as_str())
            .y_desc(y_label)
            .draw()
            .map_err(plot::failed)?;
        let styles = plot::styles(names);
        for (s, style) in series.iter().zip(&styles) {
            for piece in pieces(s, args.break_jumps) {
                chart
                    .draw_series(LineSeries::new(piece.iter().copied(), style.line()))
                    .map_err(plot::failed)?;
            }
        }
        let entries: Vec<(String, plot::Mark)> = names
            .iter()
            .zip(&styles)
            .map(|(n, s)| (n.clone(), plot::Mark::Line(*s)))
            .collect();
        plot::key(&key_area, &entries)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::pieces;

    /// A heading that wraps from +179 to -179 deg is two pieces, not one with a vertical stroke.
    #[test]
    fn a_wrap_breaks_the_line() {
        let s = [(0.0, 170.0), (1.0, 179.0), (2.0, -179.0), (3.0, -170.0)];
        let p = pieces(&s, Some(180.0));
        assert_eq!(p, vec![&s[..2], &s[2..]]);
        assert_eq!(pieces(&s, None), vec![&s[..]]);
        // A turn of 9 deg a sample is not a wrap.
        assert_eq!(pieces(&s[..2], Some(180.0)).len(), 1);
    }
}
