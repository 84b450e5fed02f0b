//! An instrument's readings over its runs: the trend, and the repeatability of IEEE Std 1431
//! (the standard deviation of a quantity over repeated runs under the same conditions).

use std::path::Path;

use gyrocal_core::{Error, Result, shown};
use gyrocal_plot::plotters::prelude::*;
use gyrocal_records::{Cell, Format, RecordWriter};

use crate::db::{Reading, Registry};

/// `trend`: every reading of every run, oldest first; `--plot` draws the gyro's.
pub fn trend_main(
    path: &Path,
    instrument: &str,
    plot: Option<&Path>,
    output: Format,
) -> Result<()> {
    let reg = Registry::open(path, false)?;
    let readings = reg.readings(instrument)?;
    if readings.is_empty() {
        return Err(Error::usage(
            "--instrument",
            format!("no run of {} in the registry", shown(instrument)),
        ));
    }
    let mut outs = gyrocal_cli::Outputs::new([Some(path)])?;
    if let Some(p) = plot {
        outs.claim("--plot", p)?;
    }
    let cols = [
        "run", "run_date", "part", "quantity", "axis", "value", "std_err", "unit",
    ];
    let mut out = RecordWriter::stdout(output, &cols, false)?;
    for r in &readings {
        out.write(&[
            Cell::Int(r.run),
            Cell::Text(&r.run_date),
            Cell::Text(&r.part),
            Cell::Text(&r.quantity),
            Cell::Text(&r.axis),
            Cell::Num(r.value),
            r.std_err.map_or(Cell::Missing, Cell::Num),
            Cell::Text(&r.unit),
        ])?;
    }
    out.flush()?;
    if let Some(p) = plot {
        let expanded: Vec<(i64, Expanded)> = reg
            .cal_texts(instrument)?
            .iter()
            .filter_map(|(run, text)| Some((*run, Expanded::of(text)?)))
            .collect();
        let svg = draw(instrument, &readings, &expanded)
            .map_err(|e| Error::data("the trend figure", format!("cannot draw: {e}")))?;
        outs.write(p, svg.as_bytes())?;
    }
    outs.finish()
}

/// One repeatability figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Repeat {
    /// `gyro` or `accel`.
    pub part: &'static str,
    /// `bias_repeatability` or `scale_factor_repeatability`.
    pub quantity: &'static str,
    /// The axis.
    pub axis: String,
    /// The standard deviation over the runs (ppm of the mean for a scale factor).
    pub value: f64,
    /// Its unit.
    pub unit: String,
    /// The runs it rests on.
    pub runs: usize,
}

/// The sample standard deviation (n - 1) and mean of `v`.
fn spread(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (var.sqrt(), mean)
}

/// The repeatability of each axis's bias and scale factor, of the gyro (bias in deg/h) and of
/// the accelerometer (bias in mg), over the runs that have the quantity, when there are two
/// or more.
pub fn repeatability(readings: &[Reading]) -> Vec<Repeat> {
    let mut out = Vec::new();
    let series = |part: &str, quantity: &str, axis: &str, unit: Option<&str>| -> Vec<f64> {
        readings
            .iter()
            .filter(|r| {
                r.part == part
                    && r.quantity == quantity
                    && r.axis == axis
                    && unit.is_none_or(|u| r.unit == u)
            })
            .map(|r| r.value)
            .collect()
    };
    for (part, bias_q, bias_unit) in [("gyro", "bias_rate", "deg/h"), ("accel", "bias", "mg")] {
        for axis in ["x", "y", "z"] {
            let b = series(part, bias_q, axis, Some(bias_unit));
            if b.len() >= 2 {
                out.push(Repeat {
                    part,
                    quantity: "bias_repeatability",
                    axis: axis.into(),
                    value: spread(&b).0,
                    unit: bias_unit.into(),
                    runs: b.len(),
                });
            }
            let s = series(part, "scale", axis, None);
            if s.len() >= 2 {
                let (sd, mean) = spread(&s);
                out.push(Repeat {
                    part,
                    quantity: "scale_factor_repeatability",
                    axis: axis.into(),
                    value: sd / mean.abs() * 1e6,
                    unit: "ppm".into(),
                    runs: s.len(),
                });
            }
        }
    }
    out
}

/// `repeatability`: the figures as records.
pub fn repeatability_main(path: &Path, instrument: &str, output: Format) -> Result<()> {
    let reg = Registry::open(path, false)?;
    let runs = reg.runs(Some(instrument))?.len();
    if runs < 2 {
        return Err(Error::data(
            "--instrument",
            format!(
                "{} has {runs} run(s) in the registry: a repeatability needs two or more",
                shown(instrument)
            ),
        ));
    }
    let figures = repeatability(&reg.readings(instrument)?);
    let cols = ["part", "quantity", "axis", "value", "unit", "runs"];
    let mut out = RecordWriter::stdout(output, &cols, false)?;
    for f in &figures {
        out.write(&[
            Cell::Text(f.part),
            Cell::Text(f.quantity),
            Cell::Text(&f.axis),
            Cell::Num(f.value),
            Cell::Text(&f.unit),
            Cell::Int(f.runs as i64),
        ])?;
    }
    out.flush()
}

/// Days from the first run of each reading's run date.
fn days(readings: &[Reading]) -> Vec<f64> {
    let t = |d: &str| {
        humantime::parse_rfc3339_weak(d)
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0.0, |d| d.as_secs_f64() / 86400.0)
    };
    let first = readings
        .iter()
        .map(|r| t(&r.run_date))
        .fold(f64::INFINITY, f64::min);
    readings.iter().map(|r| t(&r.run_date) - first).collect()
}

/// The expanded uncertainties a calibration file carries (`gyro-fitk --lab`): U of the
/// matrix's diagonal and of the bias, and the diagonal itself (the bias as a rate is `w_0 /
/// M_ii` to first order, so its U is `U(w_0) / |M_ii|`).
#[derive(Debug, Clone, PartialEq)]
pub struct Expanded {
    scale_u: [f64; 3],
    bias_u: [f64; 3],
    scale: [f64; 3],
}

impl Expanded {
    /// The figures of a file's text, when it has an `uncertainty` part.
    pub fn of(text: &str) -> Option<Expanded> {
        let v = gyrocal_core::json::parse(text).ok()?;
        let u = v.get("uncertainty")?;
        let num = |x: &serde_json::Value| x.as_f64().filter(|f| f.is_finite() && *f >= 0.0);
        let mut e = Expanded {
            scale_u: [0.0; 3],
            bias_u: [0.0; 3],
            scale: [0.0; 3],
        };
        for i in 0..3 {
            e.scale_u[i] = num(&u["matrix"][i][i])?;
            e.bias_u[i] = num(&u["bias"][i])?;
            e.scale[i] = v["matrix"][i][i]
                .as_f64()
                .filter(|f| f.is_finite() && *f != 0.0)?;
        }
        Some(e)
    }
}

/// The bar of one reading: U where its run's file has it, else two standard errors.
fn bar(r: &Reading, expanded: &[(i64, Expanded)]) -> f64 {
    let axis = ["x", "y", "z"].iter().position(|a| *a == r.axis);
    let e = expanded
        .iter()
        .find(|(run, _)| *run == r.run)
        .map(|(_, e)| e);
    match (e, axis, r.quantity.as_str()) {
        (Some(e), Some(i), "scale") => e.scale_u[i],
        (Some(e), Some(i), "bias_rate") if r.unit == "deg/h" => {
            e.bias_u[i] / e.scale[i].abs() * 3600.0
        }
        _ => 2.0 * r.std_err.unwrap_or(0.0),
    }
}

/// The gyro's scale factors (ppm from each axis's mean) and biases (deg/h from each axis's
/// mean) against the days since the first run, one colour per axis, error bars of U where a
/// run's file has it (else two standard errors).
fn draw(
    instrument: &str,
    readings: &[Reading],
    expanded: &[(i64, Expanded)],
) -> std::result::Result<String, String> {
    let d = days(readings);
    let runs = readings
        .iter()
        .map(|r| r.run)
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let pick = |quantity: &str, unit: Option<&str>| -> Vec<Vec<(f64, f64, f64)>> {
        ["x", "y", "z"]
            .iter()
            .map(|axis| {
                readings
                    .iter()
                    .zip(&d)
                    .filter(|(r, _)| {
                        r.part == "gyro"
                            && r.quantity == quantity
                            && r.axis == *axis
                            && unit.is_none_or(|u| r.unit == u)
                    })
                    .map(|(r, t)| (*t, r.value, bar(r, expanded)))
                    .collect()
            })
            .collect()
    };
    // Each axis about its own mean: the change from run to run is what the figure is for.
    let mut scale = pick("scale", None);
    for s in &mut scale {
        let mean = s.iter().map(|p| p.1).sum::<f64>() / s.len().max(1) as f64;
        for p in s.iter_mut() {
            *p = (p.0, (p.1 / mean - 1.0) * 1e6, p.2 / mean.abs() * 1e6);
        }
    }
    let mut bias = pick("bias_rate", Some("deg/h"));
    for s in &mut bias {
        let mean = s.iter().map(|p| p.1).sum::<f64>() / s.len().max(1) as f64;
        for p in s.iter_mut() {
            p.1 -= mean;
        }
    }
    let title = format!("Calibrations of {instrument}");
    gyrocal_plot::svg((900, 720), |root| {
        let (plots, key) = gyrocal_plot::beside(root, gyrocal_plot::KEY_WIDTH);
        let (top, bottom) = plots.split_vertically(360);
        panel(
            &top,
            &format!("{title}: scale factor"),
            "scale factor from its mean, ppm",
            &scale,
        )?;
        panel(&bottom, "bias", "bias from its mean, deg/h", &bias)?;
        let entries: Vec<(String, gyrocal_plot::Mark)> = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(i, a)| {
                (
                    format!("{a} axis"),
                    gyrocal_plot::Mark::Dot(gyrocal_plot::AXIS[i]),
                )
            })
            .chain(std::iter::once((
                match (expanded.len(), runs) {
                    (0, _) => "bars: 2 standard errors".to_string(),
                    (n, all) if n == all => "bars: U (95 %)".to_string(),
                    _ => "bars: U, or 2 s.e.".to_string(),
                },
                gyrocal_plot::Mark::Line(gyrocal_plot::Style {
                    colour: gyrocal_plot::NOTE,
                    thin: true,
                }),
            )))
            .collect();
        gyrocal_plot::key(&key, &entries)
    })
}

fn panel(
    area: &gyrocal_plot::Area<'_>,
    caption: &str,
    y_desc: &str,
    series: &[Vec<(f64, f64, f64)>],
) -> std::result::Result<(), String> {
    let pts = series.iter().flatten();
    let (x1, lo, hi) = pts.fold(
        (0.0f64, f64::INFINITY, f64::NEG_INFINITY),
        |(x, l, h), p| (x.max(p.0), l.min(p.1 - p.2), h.max(p.1 + p.2)),
    );
    if !lo.is_finite() {
        return Ok(());
    }
    let pad = ((hi - lo) * 0.1)
        .max(hi.abs().max(lo.abs()) * 1e-3)
        .max(1e-9);
    let xpad = (x1 * 0.05).max(0.5);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(-xpad..x1 + xpad, lo - pad..hi + pad)
        .map_err(gyrocal_plot::failed)?;
    chart
        .configure_mesh()
        .x_desc("days since the first run")
        .y_desc(y_desc)
        .draw()
        .map_err(gyrocal_plot::failed)?;
    for (i, s) in series.iter().enumerate() {
        let c = gyrocal_plot::AXIS[i];
        // The axes side by side at each run, so that their bars do not hide one another.
        let dx = (i as f64 - 1.0) * xpad * 0.15;
        chart
            .draw_series(s.iter().map(|p| {
                PathElement::new(
                    vec![(p.0 + dx, p.1 - p.2), (p.0 + dx, p.1 + p.2)],
                    c.stroke_width(1),
                )
            }))
            .map_err(gyrocal_plot::failed)?;
        chart
            .draw_series(
                s.iter()
                    .map(|p| Circle::new((p.0 + dx, p.1), 4, c.filled())),
            )
            .map_err(gyrocal_plot::failed)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(run: i64, quantity: &str, unit: &str, std_err: f64) -> Reading {
        Reading {
            run,
            run_date: "2026-12-01T00:00:00Z".into(),
            part: "gyro".into(),
            quantity: quantity.into(),
            axis: "y".into(),
            unit: unit.into(),
            value: 1.0,
            std_err: Some(std_err),
        }
    }

    /// A run whose file has U is drawn with it (the bias as a rate: U(w_0) / |M_yy| in deg/h);
    /// a run without, with two standard errors.
    #[test]
    fn bars_are_u_where_a_file_has_it_and_two_standard_errors_else() {
        let text = r#"{"matrix": [[1, 0, 0], [0, -50, 0], [0, 0, 1]], "uncertainty": {"matrix": [[0.1, 0, 0], [0, 0.02, 0], [0, 0, 0.3]], "bias": [0.5, 0.25, 0.75]}}"#;
        let e = vec![(1, Expanded::of(text).unwrap())];
        assert_eq!(
            bar(&reading(1, "scale", "counts per deg/s", 0.004), &e),
            0.02
        );
        let b = bar(&reading(1, "bias_rate", "deg/h", 0.004), &e);
        assert!((b - 0.25 / 50.0 * 3600.0).abs() < 1e-12, "{b}");
        assert_eq!(
            bar(&reading(2, "scale", "counts per deg/s", 0.004), &e),
            0.008
        );
        assert!(Expanded::of(r#"{"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}"#).is_none());
    }
}
