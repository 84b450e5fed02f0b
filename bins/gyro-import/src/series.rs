//! What every kind of recording becomes: series of samples in the records' units, one per
//! source (the gyro's topic, the accelerometer's, the magnetometer's, ...), joined into one
//! record per sample of the first.

use gyrocal_core::Result;
use gyrocal_records::{Cell, Format, RecordWriter};

/// The record columns a series may give, in the order they are written (contract section 1,
/// then the recorder's own attitude of section 9.1).
pub const COLUMNS: [&str; 14] = [
    "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz", "temp", "ref_q0", "ref_q1", "ref_q2",
    "ref_q3",
];

/// A series written as its samples come: the only source, so nothing is joined, and memory
/// stays that of one record however long the log.
#[derive(Debug)]
struct Live {
    out: RecordWriter,
    /// For each written column, the index of its value in a sample.
    order: Vec<usize>,
    written: usize,
    backwards: u64,
    last: i64,
    /// One record's cells, kept between records.
    cells: Vec<Cell<'static>>,
}

/// The samples of one source, in the records' units.
#[derive(Debug)]
pub struct Series {
    /// Which flag and source it comes from, for messages (`--mag-topic sensor_mag:0`).
    pub source: String,
    /// The record columns it gives, each one of [`COLUMNS`].
    pub columns: Vec<&'static str>,
    /// Each sample's time, in nanoseconds of the recording's clock.
    pub t_ns: Vec<i64>,
    /// The samples' values, `columns.len()` per sample.
    pub values: Vec<f64>,
    live: Option<Box<Live>>,
}

impl Series {
    /// An empty series of the given columns.
    pub fn new(source: impl Into<String>, columns: &[&'static str]) -> Series {
        Series {
            source: source.into(),
            columns: columns.to_vec(),
            t_ns: Vec::new(),
            values: Vec::new(),
            live: None,
        }
    }

    /// A series kept for joining, or with `stream` one written as it comes
    /// ([`Series::streaming`]).
    pub fn make(
        source: impl Into<String>,
        columns: &[&'static str],
        stream: Option<Format>,
    ) -> Result<Series> {
        match stream {
            Some(f) => Series::streaming(source, columns, f),
            None => Ok(Series::new(source, columns)),
        }
    }

    /// A series that writes each sample as a record at once, in file order: for a recording
    /// read from one source alone.
    pub fn streaming(
        source: impl Into<String>,
        columns: &[&'static str],
        format: Format,
    ) -> Result<Series> {
        let mut s = Series::new(source, columns);
        let order: Vec<usize> = COLUMNS
            .iter()
            .filter_map(|c| columns.iter().position(|x| x == c))
            .collect();
        let mut names = vec!["t"];
        names.extend(order.iter().map(|&i| columns[i]));
        s.live = Some(Box::new(Live {
            out: RecordWriter::stdout(format, &names, false)?,
            order,
            written: 0,
            backwards: 0,
            last: i64::MIN,
            cells: Vec::with_capacity(names.len()),
        }));
        Ok(s)
    }

    /// Adds one sample (or, streaming, writes it).
    pub fn push(&mut self, t_ns: i64, values: &[f64]) -> Result<()> {
        debug_assert_eq!(values.len(), self.columns.len());
        if let Some(live) = &mut self.live {
            live.cells.clear();
            live.cells.push(Cell::Num(seconds(t_ns)));
            live.cells
                .extend(live.order.iter().map(|&i| Cell::Num(values[i])));
            live.out.write(&live.cells)?;
            live.written += 1;
            if t_ns < live.last {
                live.backwards += 1;
            }
            live.last = t_ns;
            return Ok(());
        }
        self.t_ns.push(t_ns);
        self.values.extend_from_slice(values);
        Ok(())
    }

    /// How many samples it has (or has written).
    pub fn len(&self) -> usize {
        self.live.as_ref().map_or(self.t_ns.len(), |l| l.written)
    }

    /// Whether it has none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether it writes its samples as they come.
    pub fn is_streaming(&self) -> bool {
        self.live.is_some()
    }

    /// Ends a streaming series: flushes it, and returns how many of its records came earlier
    /// than the one before them (written in file order, as the log has them).
    pub fn finish(&mut self) -> Result<u64> {
        match &mut self.live {
            Some(l) => l.out.flush().map(|()| l.backwards),
            None => Ok(0),
        }
    }

    fn sample(&self, i: usize) -> &[f64] {
        let n = self.columns.len();
        &self.values[i * n..(i + 1) * n]
    }

    /// Puts the samples in time order; samples of one time keep their order (several
    /// publishers, network delays and a log's appended data can leave them out of order).
    pub fn sort(&mut self) {
        if self.t_ns.windows(2).all(|w| w[0] <= w[1]) {
            return;
        }
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_by_key(|&i| self.t_ns[i]);
        let t = order.iter().map(|&i| self.t_ns[i]).collect();
        let mut v = Vec::with_capacity(self.values.len());
        for &i in &order {
            v.extend_from_slice(self.sample(i));
        }
        self.t_ns = t;
        self.values = v;
    }
}

/// Nanoseconds as seconds: correctly rounded (one division) while the count is exact in a
/// double (104 days of nanoseconds, all of a flight log's microseconds); beyond, as a clock
/// since 1970 is, the whole seconds exactly and then the fraction.
pub fn seconds(ns: i64) -> f64 {
    const EXACT: i64 = 1 << 53;
    if (-EXACT..=EXACT).contains(&ns) {
        return ns as f64 / 1e9;
    }
    let s = ns.div_euclid(1_000_000_000);
    let n = ns.rem_euclid(1_000_000_000);
    s as f64 + n as f64 / 1e9
}

/// Writes one record per sample of `primary`, each joined with the latest sample of every
/// series of `joins` at or before its time: `t`, then the columns of [`COLUMNS`] that any
/// series gives, each from the first series that gives it. A record for which a joined series
/// has no sample yet is left out unless `keep_partial`; returns how many were.
pub fn write(
    primary: &Series,
    joins: &[Series],
    format: Format,
    keep_partial: bool,
) -> Result<u64> {
    let all: Vec<&Series> = std::iter::once(primary).chain(joins).collect();
    // For each written column: the series that gives it and its index there.
    let mut from: Vec<(usize, usize)> = Vec::new();
    let mut names = vec!["t"];
    for c in COLUMNS {
        if let Some((s, k)) = all
            .iter()
            .enumerate()
            .find_map(|(s, series)| series.columns.iter().position(|x| *x == c).map(|k| (s, k)))
        {
            from.push((s, k));
            names.push(c);
        }
    }
    let mut out = RecordWriter::stdout(format, &names, false)?;
    let mut next = vec![0usize; joins.len()];
    let mut latest: Vec<Option<usize>> = vec![None; joins.len()];
    let mut left_out = 0u64;
    let mut cells: Vec<Cell<'_>> = Vec::with_capacity(names.len());
    for i in 0..primary.len() {
        let t = primary.t_ns[i];
        for (j, s) in joins.iter().enumerate() {
            while next[j] < s.len() && s.t_ns[next[j]] <= t {
                next[j] += 1;
            }
            latest[j] = next[j].checked_sub(1);
        }
        if !keep_partial && latest.iter().any(Option::is_none) {
            left_out += 1;
            continue;
        }
        cells.clear();
        cells.push(Cell::Num(seconds(t)));
        for &(s, k) in &from {
            let v = match s {
                0 => Some(primary.sample(i)[k]),
                j => latest[j - 1].map(|x| joins[j - 1].sample(x)[k]),
            };
            cells.push(v.map_or(Cell::Missing, Cell::Num));
        }
        out.write(&cells)?;
    }
    out.flush().map(|()| left_out)
}
