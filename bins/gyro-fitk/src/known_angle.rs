//! `known-angle`: the known-angle calibration (lib `ferraris`), reading the recording record by
//! record (it keeps only sums per section).

use std::path::Path;

use gyrocal::ferraris::{self, Ferraris, Options};
use gyrocal::{Error, Result};
use gyrocal_records::{Stream, StreamOptions};

/// Where each sample's section comes from.
pub enum Labels {
    /// The input's `part` column names it (x_p, ..., z_rot; other values are left out).
    Column,
    /// Record ranges `{"x_p": {"start": 540, "end": 1271}, ...}`: record `start` (0 for the
    /// first) up to, not including, `end`, as imucal's section lists give them.
    Ranges(Vec<(usize, usize, usize)>),
}

impl Labels {
    pub fn load(path: &Path) -> Result<Labels> {
        let (place, text) = gyrocal::error::read_named_file(path)?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| Error::usage(&place, format!("not JSON: {e}")))?;
        let obj = v
            .as_object()
            .ok_or_else(|| Error::usage(&place, "expected an object of sections"))?;
        let mut ranges = Vec::new();
        for (name, r) in obj {
            let s = ferraris::section(name).ok_or_else(|| {
                Error::usage(
                    &place,
                    format!(
                        "unknown section {name:?} (expected {})",
                        ferraris::SECTIONS.join(" ")
                    ),
                )
            })?;
            let get = |k: &str| {
                r.get(k).and_then(serde_json::Value::as_u64).ok_or_else(|| {
                    Error::usage(&place, format!("{name}: {k:?} must be a record number"))
                })
            };
            let (a, b) = (get("start")? as usize, get("end")? as usize);
            if b <= a {
                return Err(Error::usage(
                    &place,
                    format!("{name}: end {b} is not after start {a}"),
                ));
            }
            ranges.push((s, a, b));
        }
        Ok(Labels::Ranges(ranges))
    }
}

pub fn run(
    input: Option<&Path>,
    opts: &StreamOptions,
    labels: &Labels,
    o: &Options,
) -> Result<(ferraris::Solution, String, [usize; 9])> {
    let mut s = Stream::open(input, opts)?;
    let g = s.input_cols(["gx", "gy", "gz"])?;
    let a = s.input_cols(["ax", "ay", "az"])?;
    let part = match labels {
        Labels::Column => Some(s.input_col("part")?),
        Labels::Ranges(_) => None,
    };
    let mut fr = Ferraris::default();
    let mut index = 0usize;
    s.read_each(|row| {
        let k = index;
        index += 1;
        let section = match (labels, part) {
            (Labels::Column, Some(c)) => row.text(c)?.and_then(|t| ferraris::section(t.trim())),
            (Labels::Ranges(r), _) => r
                .iter()
                .find(|(_, a, b)| (*a..*b).contains(&k))
                .map(|x| x.0),
            _ => None,
        };
        if let Some(sec) = section {
            fr.push(
                sec,
                [row.f64(g[0])?, row.f64(g[1])?, row.f64(g[2])?],
                [row.f64(a[0])?, row.f64(a[1])?, row.f64(a[2])?],
            );
        }
        Ok(())
    })?;
    let place = s.place().to_string();
    let sol = fr
        .fit(o)
        .map_err(|e| Error::data(&place, e.what().to_string()))?;
    Ok((sol, place, fr.counts()))
}
