//! Reading a static recording into one column per axis.
//!
//! A CSV file is read by polars' multi-threaded reader, only the four needed columns; if they
//! do not come out as complete float columns (a missing, empty or malformed value), the file
//! is read again by the toolkit's record reader, whose error names the line and the column.
//! Stdin and NDJSON are read record by record.

use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use gyrocal::io::{Stream, StreamOptions};
use gyrocal::{Error, Result};
use polars::prelude::*;

pub struct Data {
    pub source: String,
    /// gx, gy, gz.
    pub axes: [Vec<f64>; 3],
    /// The median sampling interval of `t`, if it has one.
    pub tau0: Option<f64>,
}

const COLUMNS: [&str; 4] = ["t", "gx", "gy", "gz"];

pub fn read(path: Option<&Path>) -> Result<Data> {
    if let Some(p) = path.filter(|p| *p != Path::new("-"))
        && is_csv(p)?
        && let Some(d) = read_polars(p)
    {
        return Ok(d);
    }
    read_records(path)
}

fn is_csv(p: &Path) -> Result<bool> {
    let mut f =
        std::fs::File::open(p).map_err(|e| Error::io(p.display().to_string(), e).into_usage())?;
    let mut head = [0u8; 256];
    let n = f
        .read(&mut head)
        .map_err(|e| Error::io(p.display().to_string(), e))?;
    Ok(head[..n]
        .iter()
        .find(|b| !b.is_ascii_whitespace())
        .is_some_and(|&b| b != b'{'))
}

/// The fast path; `None` sends the caller to the record reader (which explains any problem).
fn read_polars(p: &Path) -> Option<Data> {
    let names: Arc<[PlSmallStr]> = COLUMNS.iter().map(|c| PlSmallStr::from(*c)).collect();
    let mut df = CsvReadOptions::default()
        .with_has_header(true)
        .with_columns(Some(names))
        .try_into_reader_with_file_path(Some(p.to_path_buf()))
        .ok()?
        .finish()
        .ok()?;
    let mut take = |name: &str| -> Option<Vec<f64>> {
        let col = df.drop_in_place(name).ok()?;
        let col = col.cast(&DataType::Float64).ok()?;
        let ca = col.f64().ok()?;
        if ca.null_count() > 0 {
            return None;
        }
        // One more than the samples: the phase made from them in place is one longer.
        let mut v = Vec::with_capacity(ca.len() + 1);
        for arr in ca.downcast_iter() {
            v.extend_from_slice(arr.values().as_slice());
        }
        v.iter().all(|x| x.is_finite()).then_some(v)
    };
    let t = take("t")?;
    let tau0 = median_interval(&t);
    drop(t);
    let axes = [take("gx")?, take("gy")?, take("gz")?];
    Some(Data {
        source: p.display().to_string(),
        axes,
        tau0,
    })
}

fn read_records(path: Option<&Path>) -> Result<Data> {
    let mut s = Stream::open(path, &StreamOptions::default())?;
    let cols = [
        s.input_col("t")?,
        s.input_col("gx")?,
        s.input_col("gy")?,
        s.input_col("gz")?,
    ];
    let mut t = Vec::new();
    let mut axes: [Vec<f64>; 3] = Default::default();
    s.read_each(|row| {
        let v = [
            row.f64(cols[0])?,
            row.f64(cols[1])?,
            row.f64(cols[2])?,
            row.f64(cols[3])?,
        ];
        t.push(v[0]);
        for (a, x) in axes.iter_mut().zip(&v[1..]) {
            a.push(*x);
        }
        Ok(())
    })?;
    Ok(Data {
        source: s.place().to_string(),
        tau0: median_interval(&t),
        axes,
    })
}

/// The sampling interval: the median interval of `t` (`events::median_interval`), refined
/// to the span over the count when every interval is within 1 % of it. Epoch times carry about
/// 2e-7 s of rounding each, so a single interval is a poor measure of a 5 ms period; the span
/// of a whole regular recording is not.
fn median_interval(t: &[f64]) -> Option<f64> {
    let median = gyrocal::events::median_interval(t)?;
    let regular = t
        .windows(2)
        .all(|w| ((w[1] - w[0]) / median - 1.0).abs() < 0.01);
    Some(if regular {
        (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64
    } else {
        median
    })
}
