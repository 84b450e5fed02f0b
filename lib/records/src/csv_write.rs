//! Output formats: the sink a stream writes to (CSV or NDJSON), the CSV writer of the stream's
//! output thread, and [`RecordWriter`] for
//! programs whose output is a table of their own (gyro-allan, the simulator).

use std::io::{self, BufWriter, IsTerminal, Write};

use gyrocal_core::{Error, Result};
use serde_json::{Map, Number, Value};

use crate::Format;
use crate::csv_read::Record;
use crate::row::Slot;

/// Where a stream's records go: CSV through [`CsvOut`], NDJSON through a buffer.
pub(crate) enum Sink {
    Csv(CsvOut),
    Ndjson(BufWriter<Box<dyn Write + Send>>),
}

/// The size of an output buffer.
pub(crate) const BLOCK: usize = 64 * 1024;

impl Sink {
    pub(crate) fn new(format: Format, out: Box<dyn Write + Send>) -> Self {
        match format {
            Format::Csv => Sink::Csv(CsvOut::new(out, true)),
            Format::Ndjson => Sink::Ndjson(BufWriter::with_capacity(BLOCK, out)),
        }
    }

    pub(crate) fn flush(&mut self) -> io::Result<()> {
        match self {
            Sink::Csv(w) => w.flush(),
            Sink::Ndjson(w) => w.flush(),
        }
    }
}

/// Numbers in a row that [`CsvOut::plain_record`] formats before it copies them.
pub(crate) const NUM_GROUP: usize = 8;

/// Copies `s` (at most 24 bytes) to the start of `dst` with fixed-size moves: for a copy this
/// short, the call to the C library's memmove that `copy_from_slice` on a slice of unknown
/// length makes costs more than the copy, and seven of them a record were the writing
/// thread's largest cost after formatting.
fn copy_short(dst: &mut [u8; 24], s: &[u8]) {
    let n = s.len();
    if n >= 8 {
        // Up to three 8-byte moves that may overlap; the last one ends where `s` ends.
        dst[..8].copy_from_slice(&s[..8]);
        if n > 16 {
            dst[8..16].copy_from_slice(&s[8..16]);
        }
        dst[n - 8..n].copy_from_slice(&s[n - 8..]);
    } else if n >= 4 {
        dst[..4].copy_from_slice(&s[..4]);
        dst[n - 4..n].copy_from_slice(&s[n - 4..]);
    } else {
        for (d, b) in dst.iter_mut().zip(s) {
            *d = *b;
        }
    }
}

/// Appends a formatted number (at most 24 bytes) with [`copy_short`]'s moves.
pub(crate) fn push_short(buf: &mut Vec<u8>, s: &[u8]) {
    let n = s.len();
    let at = buf.len();
    buf.extend_from_slice(&[0; 24]);
    let dst: &mut [u8; 24] = (&mut buf[at..at + 24]).try_into().expect("24 bytes");
    copy_short(dst, s);
    buf.truncate(at + n);
}

/// The text of the number a column had in the last record, so that a value that repeats
/// is formatted once. Values repeat in whole runs where a sensor is read more slowly than
/// the records come: x-io's example recording (`testdata/fusion/`) repeats its
/// magnetometer in 80 % of its records, BROAD's cut in 29 %, and gyro-bag's joined topics
/// repeat their latest value until the next message. The same f64 (bit for bit) always has
/// the same shortest text, so the cache changes no output.
#[derive(Clone, Copy)]
pub(crate) struct LastNum {
    bits: u64,
    len: u8,
    text: [u8; 24],
}

impl LastNum {
    /// No value yet: the bits of a NaN, which no finite value has.
    const NONE: LastNum = LastNum {
        bits: u64::MAX,
        len: 0,
        text: [0; 24],
    };

    fn text(&self) -> &[u8] {
        &self.text[..usize::from(self.len)]
    }

    /// Keeps the text formatted for the value whose bits were set.
    fn remember(&mut self, t: &[u8]) {
        copy_short(&mut self.text, t);
        self.len = t.len() as u8;
    }
}

/// The text of a whole run of numbers (the fields between two that pass through), with the
/// commas between them, and their bits: a sensor's three fields that repeat are copied in one
/// piece. Empty (`n` 0) unless every number of the run was finite.
#[derive(Clone, Default)]
pub(crate) struct LastRun {
    n: usize,
    /// The run was copied whole for the last record that had a run here.
    copied: bool,
    bits: [u64; NUM_GROUP],
    text: Vec<u8>,
}

/// Whether CSV text must be quoted: it holds a separator, a quote or a line break.
pub(crate) fn needs_quoting(f: &[u8]) -> bool {
    memchr::memchr3(b',', b'"', b'\n', f).is_some() || memchr::memchr(b'\r', f).is_some()
}

/// CSV output, written the way the csv crate writes with its default `QuoteStyle::Necessary`:
/// a field is quoted (inner quotes doubled) only when it holds a comma, a quote or a line end,
/// and a record made of one empty field is written as `""` so that it is not read back as a
/// blank line. Doing it here rather than through `csv::Writer` lets numbers, which never need
/// quotes, go straight into the buffer: the csv writer's per-field state machine was the
/// largest cost of the writing thread. A test reads this output back with the csv crate.
pub(crate) struct CsvOut {
    out: Box<dyn Write + Send>,
    buf: Vec<u8>,
    fields: usize,
    last_empty: bool,
    /// Whether a full block goes to `out` as soon as it is complete. The reading thread's
    /// renderer (see [`crate::writer::Batcher::send`]) keeps a whole batch in `buf` instead.
    spill: bool,
    /// Per output column, the last number written there (see [`LastNum`]).
    last: Vec<LastNum>,
    /// Per output column, the last run of numbers that started there (see [`LastRun`]).
    runs: Vec<LastRun>,
}

impl CsvOut {
    /// Hands what is buffered over to INTO (a rendering writer's bytes, for the output
    /// thread), taking INTO's allocation in exchange.
    pub(crate) fn take_bytes(&mut self, into: &mut Vec<u8>) {
        std::mem::swap(&mut self.buf, into);
        self.buf.clear();
    }

    pub(crate) fn new(out: Box<dyn Write + Send>, spill: bool) -> Self {
        CsvOut {
            out,
            buf: Vec::with_capacity(2 * BLOCK),
            fields: 0,
            last_empty: false,
            spill,
            last: Vec::new(),
            runs: Vec::new(),
        }
    }

    pub(crate) fn sep(&mut self) {
        if self.fields > 0 {
            self.buf.push(b',');
        }
        self.fields += 1;
    }

    /// A field that may need quoting.
    pub(crate) fn field(&mut self, f: &[u8]) {
        self.sep();
        self.last_empty = f.is_empty();
        if needs_quoting(f) {
            self.buf.push(b'"');
            for &b in f {
                if b == b'"' {
                    self.buf.push(b'"');
                }
                self.buf.push(b);
            }
            self.buf.push(b'"');
        } else {
            self.buf.extend_from_slice(f);
        }
    }

    /// A field known to need no quoting (a formatted number).
    pub(crate) fn plain(&mut self, f: &[u8]) {
        self.sep();
        self.last_empty = f.is_empty();
        self.buf.extend_from_slice(f);
    }

    /// A whole record of more than one field, read from a plain input line (no field needs
    /// quoting): the common case. Each run of fields that pass through unchanged is copied
    /// from the input line in one piece, separators included.
    pub(crate) fn plain_record(
        &mut self,
        rec: &Record,
        slots: &mut [Slot],
        nums: &mut [zmij::Buffer; NUM_GROUP],
    ) -> io::Result<()> {
        // The input line, a separator and up to 24 bytes of number per field.
        let n_in = rec.len();
        self.buf
            .reserve(rec.plain_span(0, n_in).len() + 25 * slots.len() + 1);
        if self.last.len() < slots.len() {
            self.last.resize(slots.len(), LastNum::NONE);
            self.runs.resize_with(slots.len(), LastRun::default);
        }
        let mut i = 0;
        while i < slots.len() {
            if i > 0 {
                self.buf.push(b',');
            }
            if i < n_in && slots[i] == Slot::Keep {
                let run = slots[i..n_in]
                    .iter()
                    .take_while(|s| **s == Slot::Keep)
                    .count();
                self.buf.extend_from_slice(rec.plain_span(i, i + run));
                i += run;
                continue;
            }
            if let Slot::Num(_) = slots[i] {
                i += self.number_run(slots, i, nums);
                continue;
            }
            if let Slot::Copy(j) = std::mem::replace(&mut slots[i], Slot::Keep) {
                self.buf.extend_from_slice(rec.get(j).unwrap_or(b""));
            }
            i += 1;
        }
        // More than one field, so end_record's rule for a lone empty field does not apply.
        self.fields = slots.len();
        self.end_record()
    }

    /// Writes the run of numbers that starts at slot I (up to [`NUM_GROUP`] of them) and marks
    /// their slots kept; how many it wrote.
    #[inline]
    fn number_run(
        &mut self,
        slots: &mut [Slot],
        i: usize,
        nums: &mut [zmij::Buffer; NUM_GROUP],
    ) -> usize {
        // A run of numbers that repeats the last run written at this column (a
        // sensor read more slowly than the records come) is one copy.
        let run = &mut self.runs[i];
        let n = run.n;
        let repeats = n > 0
            && (0..n).all(
                |k| matches!(slots.get(i + k), Some(Slot::Num(v)) if v.to_bits() == run.bits[k]),
            );
        let copied_before = std::mem::replace(&mut run.copied, repeats);
        if repeats {
            self.buf.extend_from_slice(&run.text);
            slots[i..i + n].fill(Slot::Keep);
            return n;
        }
        // A run of numbers is formatted first and copied after: the formatter writes
        // each number with stores of several sizes, and reading it back at once
        // would wait for them to reach the cache (a store-forwarding stall). A
        // number that is the column's last one is copied from its text instead.
        let start = self.buf.len();
        let mut bits = [0; NUM_GROUP];
        let (mut finite, mut hits) = (true, 0);
        let mut text: [Option<&str>; NUM_GROUP] = [None; NUM_GROUP];
        let mut n = 0;
        for (buf, t) in nums.iter_mut().zip(&mut text) {
            let Some(&Slot::Num(v)) = slots.get(i + n) else {
                break;
            };
            slots[i + n] = Slot::Keep;
            bits[n] = v.to_bits();
            if !v.is_finite() {
                *t = Some("");
                finite = false;
            } else if self.last[i + n].bits != v.to_bits() {
                self.last[i + n].bits = v.to_bits();
                *t = Some(buf.format_finite(v));
            } else {
                hits += 1;
            }
            n += 1;
        }
        for (k, t) in text[..n].iter().enumerate() {
            if k > 0 {
                self.buf.push(b',');
            }
            let last = &mut self.last[i + k];
            match t {
                // A value that is not finite is an empty field and no column's last.
                Some("") => {}
                Some(t) => {
                    push_short(&mut self.buf, t.as_bytes());
                    last.remember(t.as_bytes());
                }
                None => push_short(&mut self.buf, last.text()),
            }
        }
        // Kept only where numbers repeat (some of this run's, or the whole run in the
        // record before), so that columns that change in every record pay no copy.
        let run = &mut self.runs[i];
        run.n = 0;
        if finite && (hits > 0 || copied_before) {
            run.n = n;
            run.bits = bits;
            run.text.clear();
            run.text.extend_from_slice(&self.buf[start..]);
        }
        n
    }

    pub(crate) fn end_record(&mut self) -> io::Result<()> {
        if self.fields == 1 && self.last_empty {
            self.buf.extend_from_slice(b"\"\"");
        }
        self.buf.push(b'\n');
        self.fields = 0;
        if self.spill && self.buf.len() >= BLOCK {
            self.out.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    /// Bytes already rendered as CSV records (a batch the reading thread rendered).
    pub(crate) fn rendered(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.buf.extend_from_slice(bytes);
        if self.buf.len() >= BLOCK {
            self.out.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    pub(crate) fn flush(&mut self) -> io::Result<()> {
        if !self.buf.is_empty() {
            self.out.write_all(&self.buf)?;
            self.buf.clear();
        }
        self.out.flush()
    }

    pub(crate) fn record<'a>(
        &mut self,
        fields: impl IntoIterator<Item = &'a [u8]>,
    ) -> io::Result<()> {
        for f in fields {
            self.field(f);
        }
        self.end_record()
    }
}

/// Writes records that a program makes itself (capture, simulator), with a fixed list of columns.
pub struct RecordWriter {
    sink: Sink,
    columns: Vec<String>,
    flush_each: bool,
    num: zmij::Buffer,
    json: Map<String, Value>,
}

impl std::fmt::Debug for RecordWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordWriter")
            .field("columns", &self.columns)
            .finish()
    }
}

/// One value of a record made by a [`RecordWriter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell<'a> {
    /// A number, written in its shortest exact form; one that is not finite is an empty field.
    Num(f64),
    /// An integer.
    Int(i64),
    /// Text, quoted where CSV needs it.
    Text(&'a str),
    /// No value: an empty field (`null` in NDJSON).
    Missing,
}

impl RecordWriter {
    /// A writer on stdout. Flushes every record when stdout is a terminal or `live` is set (a
    /// capture from a device), else writes blocks.
    pub fn stdout(format: Format, columns: &[&str], live: bool) -> Result<Self> {
        let flush_each = live || io::stdout().is_terminal();
        Self::new(format, columns, Box::new(io::stdout()), flush_each)
    }

    /// A writer on any byte sink.
    pub fn new(
        format: Format,
        columns: &[&str],
        out: Box<dyn Write + Send>,
        flush_each: bool,
    ) -> Result<Self> {
        let mut w = RecordWriter {
            sink: Sink::new(format, out),
            columns: columns.iter().map(|s| s.to_string()).collect(),
            flush_each,
            num: zmij::Buffer::new(),
            json: Map::new(),
        };
        if let Sink::Csv(c) = &mut w.sink {
            c.record(columns.iter().map(|c| c.as_bytes()))
                .map_err(|e| Error::io("<stdout>", e))?;
        }
        Ok(w)
    }

    /// Writes one record; `cells` are in the order of the columns.
    pub fn write(&mut self, cells: &[Cell<'_>]) -> Result<()> {
        debug_assert_eq!(cells.len(), self.columns.len());
        let r = match &mut self.sink {
            Sink::Csv(c) => {
                for cell in cells {
                    match *cell {
                        Cell::Num(v) if v.is_finite() => {
                            c.plain(self.num.format_finite(v).as_bytes())
                        }
                        Cell::Int(i) => c.plain(i.to_string().as_bytes()),
                        Cell::Text(s) => c.field(s.as_bytes()),
                        Cell::Num(_) | Cell::Missing => c.plain(b""),
                    }
                }
                c.end_record()
            }
            Sink::Ndjson(w) => {
                self.json.clear();
                for (name, cell) in self.columns.iter().zip(cells) {
                    let v = match *cell {
                        Cell::Num(v) => Number::from_f64(v).map_or(Value::Null, Value::Number),
                        Cell::Int(i) => Value::Number(i.into()),
                        Cell::Text(s) => Value::String(s.to_string()),
                        Cell::Missing => continue,
                    };
                    self.json.insert(name.clone(), v);
                }
                serde_json::to_writer(&mut *w, &self.json)
                    .map_err(io::Error::from)
                    .and_then(|()| w.write_all(b"\n"))
            }
        };
        r.map_err(|e| Error::io("<stdout>", e))?;
        if self.flush_each {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes out everything buffered.
    pub fn flush(&mut self) -> Result<()> {
        self.sink.flush().map_err(|e| Error::io("<stdout>", e))
    }
}
