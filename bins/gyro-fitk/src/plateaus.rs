//! Reading a rate test and its per-plateau statistics.
//!
//! The records are read once, in order, by the toolkit's stream reader (so CSV and NDJSON,
//! named columns and line-and-column errors behave as everywhere else); only samples on a
//! plateau, past its trimmed start, are kept, as columns. The statistics are then a column-wise
//! group-by, done with polars.

use std::path::Path;

use gyrocal::events::{self, Labeller};
use gyrocal::fit::PlateauStats;
use gyrocal::io::{Stream, StreamOptions};
use gyrocal::plan::BodyAxis;
use gyrocal::{Error, Result};
use polars::prelude::*;

/// The plateau samples of a recording, as columns.
#[derive(Debug, Default)]
pub struct Input {
    pub source: String,
    pub records: u64,
    pub seg: Vec<i64>,
    pub axis: Vec<i64>,
    pub rate: Vec<f64>,
    pub g: [Vec<f64>; 3],
    /// The plateaus' windows, from the event log or found by `--auto` (none from columns).
    pub windows: Vec<events::Window>,
}

/// Reads the records; labels them from `events` or from their seg/axis/rate columns.
pub fn read(
    path: Option<&Path>,
    opts: &StreamOptions,
    events: Option<&Path>,
    trim_s: f64,
) -> Result<Input> {
    let mut s = Stream::open(path, opts)?;
    let t = s.input_col("t")?;
    let g = [s.input_col("gx")?, s.input_col("gy")?, s.input_col("gz")?];
    let windows = match events {
        Some(p) => events::read_windows(p)?,
        None => Vec::new(),
    };
    let mut labeller = events.map(|_| Labeller::new(windows.clone()));
    let cols = if labeller.is_none() {
        let need = |n: &str| {
            s.maybe_col(n).ok_or_else(|| {
                Error::data(
                    format!("{}:1", s.place()),
                    format!("column \"{n}\": not in the input; give the plateau columns seg, axis, rate or --events FILE"),
                )
            })
        };
        Some((need("seg")?, need("axis")?, need("rate")?))
    } else {
        None
    };
    let mut input = Input {
        source: s.place().to_string(),
        windows,
        ..Default::default()
    };
    // Plateau starts, to trim; and the label of each seg, which must not change within it.
    let mut starts: std::collections::HashMap<i64, (f64, i64, f64)> = Default::default();
    let mut last_t = f64::NEG_INFINITY;
    let summary = s.read_each(|row| {
        let ti = row.f64(t)?;
        let label = match (&mut labeller, cols) {
            (Some(l), _) => {
                if ti < last_t {
                    return Err(row.column_error(t, format!("time goes back ({last_t} then {ti}); --events needs records in time order")));
                }
                l.label(ti).map(|w| (i64::from(w.seg), w.axis.index() as i64, w.rate_dps))
            }
            (None, Some((seg, axis, rate))) => match row.opt_f64(seg)? {
                None => None,
                Some(v) if v >= 0.0 && v.fract() == 0.0 && v < 9e15 => {
                    let a = row.text(axis)?.ok_or_else(|| row.column_error(axis, "missing value on a plateau"))?;
                    let a = BodyAxis::parse(&a).ok_or_else(|| row.column_error(axis, format!("not x, y or z: {a:?}")))?;
                    Some((v as i64, a.index() as i64, row.f64(rate)?))
                }
                Some(v) => return Err(row.column_error(seg, format!("not a plateau id (an integer >= 0): {v}"))),
            },
            (None, None) => unreachable!("either events or columns"),
        };
        last_t = ti;
        let Some((seg, axis, rate)) = label else { return Ok(()) };
        let w = [row.f64(g[0])?, row.f64(g[1])?, row.f64(g[2])?];
        let start = *starts.entry(seg).or_insert((ti, axis, rate));
        if (start.1, start.2) != (axis, rate) {
            return Err(row.error(format!("seg {seg} changes its axis or rate within the plateau")));
        }
        if ti - start.0 < trim_s {
            return Ok(());
        }
        input.seg.push(seg);
        input.axis.push(axis);
        input.rate.push(rate);
        for (column, v) in input.g.iter_mut().zip(w) {
            column.push(v);
        }
        Ok(())
    })?;
    gyrocal::cli::report_skipped(&summary);
    input.records = summary.records;
    Ok(input)
}

fn polars_err(e: PolarsError) -> Error {
    Error::data("plateau statistics", e.to_string())
}

/// Count, mean and standard deviation of each sensor axis per plateau, in seg order.
/// `--auto`: reads the whole recording, finds its plateaus (`gyrocal::detect`) and labels the
/// samples with them as an event log would (the windows found are in `Input::windows`).
pub fn read_auto(
    path: Option<&Path>,
    opts: &StreamOptions,
    axes: &[BodyAxis],
    rates: &[f64],
    detect: &gyrocal::detect::Options,
    trim_s: f64,
) -> Result<Input> {
    let mut s = Stream::open(path, opts)?;
    let t = s.input_col("t")?;
    let g = [s.input_col("gx")?, s.input_col("gy")?, s.input_col("gz")?];
    let mut times = Vec::new();
    let mut cols: [Vec<f64>; 3] = Default::default();
    let mut last_t = f64::NEG_INFINITY;
    let summary = s.read_each(|row| {
        let ti = row.f64(t)?;
        if ti < last_t {
            return Err(row.column_error(
                t,
                format!("time goes back ({last_t} then {ti}); --auto needs records in time order"),
            ));
        }
        last_t = ti;
        times.push(ti);
        for (c, col) in g.iter().zip(cols.iter_mut()) {
            col.push(row.f64(*c)?);
        }
        Ok(())
    })?;
    gyrocal::cli::report_skipped(&summary);
    let windows = gyrocal::detect::detect(&times, &cols, axes, rates, detect)?;
    let mut input = Input {
        source: s.place().to_string(),
        records: summary.records,
        windows: windows.clone(),
        ..Default::default()
    };
    let mut labeller = Labeller::new(windows);
    for (k, &ti) in times.iter().enumerate() {
        let Some(w) = labeller.label(ti) else {
            continue;
        };
        if ti - w.start_t < trim_s {
            continue;
        }
        input.seg.push(i64::from(w.seg));
        input.axis.push(w.axis.index() as i64);
        input.rate.push(w.rate_dps);
        for (column, c) in input.g.iter_mut().zip(&cols) {
            column.push(c[k]);
        }
    }
    Ok(input)
}

pub fn statistics(input: &Input) -> Result<Vec<PlateauStats>> {
    if input.seg.is_empty() {
        return Err(Error::data(
            input.source.clone(),
            "no samples on any plateau (check the seg column or the event log, and --trim-s)",
        ));
    }
    let df = DataFrame::new_infer_height(vec![
        Column::new("seg".into(), &input.seg),
        Column::new("axis".into(), &input.axis),
        Column::new("rate".into(), &input.rate),
        Column::new("gx".into(), &input.g[0]),
        Column::new("gy".into(), &input.g[1]),
        Column::new("gz".into(), &input.g[2]),
    ])
    .map_err(polars_err)?;
    let mut aggs = vec![
        col("gx").count().alias("n"),
        col("axis").first().alias("axis"),
        col("rate").first().alias("rate"),
    ];
    for g in ["gx", "gy", "gz"] {
        aggs.push(col(g).mean().alias(format!("{g}_mean")));
        aggs.push(col(g).std(1).alias(format!("{g}_std")));
    }
    let out = df
        .lazy()
        .group_by([col("seg")])
        .agg(aggs)
        .sort(["seg"], SortMultipleOptions::default())
        .collect()
        .map_err(polars_err)?;
    let f64s = |name: &str| -> Result<Vec<f64>> {
        let c = out
            .column(name)
            .map_err(polars_err)?
            .cast(&DataType::Float64)
            .map_err(polars_err)?;
        let ca = c.f64().map_err(polars_err)?;
        Ok((0..ca.len()).map(|i| ca.get(i).unwrap_or(0.0)).collect())
    };
    let seg_col = out.column("seg").map_err(polars_err)?;
    let seg_ca = seg_col.i64().map_err(polars_err)?;
    let segs: Vec<i64> = (0..seg_ca.len())
        .map(|i| seg_ca.get(i).unwrap_or(-1))
        .collect();
    let n = f64s("n")?;
    let axis = f64s("axis")?;
    let rate = f64s("rate")?;
    let mean = [f64s("gx_mean")?, f64s("gy_mean")?, f64s("gz_mean")?];
    let std = [f64s("gx_std")?, f64s("gy_std")?, f64s("gz_std")?];
    Ok((0..segs.len())
        .map(|i| PlateauStats {
            seg: segs[i],
            axis: [BodyAxis::X, BodyAxis::Y, BodyAxis::Z][(axis[i] as usize).min(2)],
            rate_dps: rate[i],
            count: n[i] as usize,
            mean: [mean[0][i], mean[1][i], mean[2][i]],
            // A single sample has no scatter (polars gives null): 0, and the fit floors it.
            std: [std[0][i], std[1][i], std[2][i]],
            earth_dps: [0.0; 3],
        })
        .collect())
}
