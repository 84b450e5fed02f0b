//! Record streams of contract section 1: CSV or NDJSON in, the same (or the other) out.
//!
//! [`Stream`] is the one reader/writer every streaming program uses. It sniffs the format from
//! the first non-blank byte (`{` is NDJSON), addresses columns by name ([`Stream::input_col`],
//! [`Stream::output_col`]), and hands each record to a closure as a [`Row`] whose numbers can be
//! read and replaced. Columns the program does not touch pass through unchanged and in order: in
//! CSV the field's bytes, in NDJSON the JSON value. Columns a program adds go after the others.
//!
//! ```no_run
//! # fn main() -> gyrocal::Result<()> {
//! use gyrocal::io::{Stream, StreamOptions};
//! let mut s = Stream::open(None, &StreamOptions::default())?;
//! let gz = s.input_col("gz")?;
//! let gz_dps = s.output_col("gz_dps");
//! let summary = s.for_each(|row| {
//!     let counts = row.f64(gz)?;
//!     row.set(gz_dps, counts * 0.0175);
//!     Ok(())
//! })?;
//! # Ok(()) }
//! ```
//!
//! Output is written as records are processed and flushed whenever the reader is about to wait
//! for more input, so a live stream (a capture feeding the pipe) is passed on at once while a file
//! is written in large blocks; to a terminal every record is flushed. A bad value stops the
//! stream with an error that names the line and the column; everything before it has been
//! written. With `skip_bad` such rows are counted and dropped instead.

use std::borrow::Cow;
use std::cell::RefCell;
use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, IsTerminal, Read, Write};
use std::path::Path;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};

use serde_json::{Map, Number, Value};

use crate::error::{Error, Kind, Result};

mod record;
use record::{CsvReader, ReadError, Record};

/// What an input with neither a CSV header nor an NDJSON record is told.
const EMPTY_INPUT: &str = "empty input: expected a CSV header or NDJSON records";

/// A record stream's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Csv,
    Ndjson,
}

/// How a [`Stream`] is opened; built from [`crate::cli::IoArgs`] by the programs.
#[derive(Debug, Clone, Default)]
pub struct StreamOptions {
    /// Output format; `None` writes the format that was read.
    pub output: Option<Format>,
    /// Drop rows with bad values (counted in the [`Summary`]) instead of stopping.
    pub skip_bad: bool,
}

impl From<&crate::cli::IoArgs> for StreamOptions {
    fn from(a: &crate::cli::IoArgs) -> Self {
        StreamOptions {
            output: a.output,
            skip_bad: a.skip_bad,
        }
    }
}

/// What a finished stream did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Summary {
    /// Records read and written.
    pub records: u64,
    /// Records dropped because of a bad value (only with `skip_bad`).
    pub skipped: u64,
    /// The message of the first dropped record.
    pub first_skipped: Option<String>,
    /// A signal (SIGINT, SIGTERM) ended the stream before its input did.
    pub interrupted: bool,
}

/// Set by SIGINT or SIGTERM once a stream runs (see [`stop_on_signals`]).
static STOP: std::sync::LazyLock<Arc<AtomicBool>> =
    std::sync::LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// From the first [`Stream::for_each`] on, SIGINT and SIGTERM end the stream at the next
/// record boundary, as the end of the input would: everything read so far is processed and
/// written, and the program exits 0. A second signal ends the process at once (exit 130), for a
/// stage left waiting on an input that sends nothing more. Whole-recording analyses
/// ([`Stream::read_each`]), which write only at the end, keep the default: a signal ends them
/// with nothing written.
fn stop_on_signals() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // If this fails the default action stays (the process ends at the signal): worse,
            // but no reason to refuse to run.
            let _ = signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&STOP))
                .and_then(|_| signal_hook::flag::register(sig, Arc::clone(&STOP)));
        }
    });
}

/// A column handle, from [`Stream::input_col`] or [`Stream::output_col`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Col(usize);

// ---------------------------------------------------------------------------------------------
// Output side

/// Where records go.
enum Sink {
    Csv(CsvOut),
    Ndjson(BufWriter<Box<dyn Write + Send>>),
}

const BLOCK: usize = 64 * 1024;

impl Sink {
    fn new(format: Format, out: Box<dyn Write + Send>) -> Self {
        match format {
            Format::Csv => Sink::Csv(CsvOut {
                out,
                buf: Vec::with_capacity(2 * BLOCK),
                fields: 0,
                last_empty: false,
            }),
            Format::Ndjson => Sink::Ndjson(BufWriter::with_capacity(BLOCK, out)),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match self {
            Sink::Csv(w) => w.flush(),
            Sink::Ndjson(w) => w.flush(),
        }
    }
}

/// Numbers in a row that [`CsvOut::plain_record`] formats before it copies them.
const NUM_GROUP: usize = 8;

/// Appends a formatted number (at most 24 bytes) with fixed-size moves: for a copy this short,
/// the call to the C library's memmove that `extend_from_slice` makes costs more than the copy,
/// and seven of them a record were the writing thread's largest cost after formatting.
fn push_short(buf: &mut Vec<u8>, s: &str) {
    let s = s.as_bytes();
    let n = s.len();
    let at = buf.len();
    buf.extend_from_slice(&[0; 24]);
    let dst = &mut buf[at..at + 24];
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
    buf.truncate(at + n);
}

/// Whether CSV text must be quoted: it holds a separator, a quote or a line break.
fn needs_quoting(f: &[u8]) -> bool {
    memchr::memchr3(b',', b'"', b'\n', f).is_some() || memchr::memchr(b'\r', f).is_some()
}

/// CSV output, written the way the csv crate writes with its default `QuoteStyle::Necessary`:
/// a field is quoted (inner quotes doubled) only when it holds a comma, a quote or a line end,
/// and a record made of one empty field is written as `""` so that it is not read back as a
/// blank line. Doing it here rather than through `csv::Writer` lets numbers, which never need
/// quotes, go straight into the buffer: the csv writer's per-field state machine was the
/// largest cost of the writing thread. A test reads this output back with the csv crate.
struct CsvOut {
    out: Box<dyn Write + Send>,
    buf: Vec<u8>,
    fields: usize,
    last_empty: bool,
}

impl CsvOut {
    fn sep(&mut self) {
        if self.fields > 0 {
            self.buf.push(b',');
        }
        self.fields += 1;
    }

    /// A field that may need quoting.
    fn field(&mut self, f: &[u8]) {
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
    fn plain(&mut self, f: &[u8]) {
        self.sep();
        self.last_empty = f.is_empty();
        self.buf.extend_from_slice(f);
    }

    /// A whole record of more than one field, read from a plain input line (no field needs
    /// quoting): the common case. Each run of fields that pass through unchanged is copied
    /// from the input line in one piece, separators included.
    fn plain_record(
        &mut self,
        rec: &Record,
        slots: &mut [Slot],
        nums: &mut [zmij::Buffer; NUM_GROUP],
    ) -> io::Result<()> {
        // The input line, a separator and up to 24 bytes of number per field.
        let n_in = rec.len();
        self.buf
            .reserve(rec.plain_span(0, n_in).len() + 25 * slots.len() + 1);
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
                // A run of numbers is formatted first and copied after: the formatter writes
                // each number with stores of several sizes, and reading it back at once
                // would wait for them to reach the cache (a store-forwarding stall).
                let mut text = [""; NUM_GROUP];
                let mut n = 0;
                for (buf, t) in nums.iter_mut().zip(&mut text) {
                    let Some(&Slot::Num(v)) = slots.get(i + n) else {
                        break;
                    };
                    slots[i + n] = Slot::Keep;
                    if v.is_finite() {
                        *t = buf.format_finite(v);
                    }
                    n += 1;
                }
                for (k, t) in text[..n].iter().enumerate() {
                    if k > 0 {
                        self.buf.push(b',');
                    }
                    push_short(&mut self.buf, t);
                }
                i += n;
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

    fn end_record(&mut self) -> io::Result<()> {
        if self.fields == 1 && self.last_empty {
            self.buf.extend_from_slice(b"\"\"");
        }
        self.buf.push(b'\n');
        self.fields = 0;
        if self.buf.len() >= BLOCK {
            self.out.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    fn flush(&mut self) -> io::Result<()> {
        if !self.buf.is_empty() {
            self.out.write_all(&self.buf)?;
            self.buf.clear();
        }
        self.out.flush()
    }

    fn record<'a>(&mut self, fields: impl IntoIterator<Item = &'a [u8]>) -> io::Result<()> {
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
    Num(f64),
    Int(i64),
    Text(&'a str),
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

// ---------------------------------------------------------------------------------------------
// Input side

/// Reads from the input, but first hands the records processed so far to the writer thread,
/// with the order to flush them, whenever the reader has consumed what it had and is about to
/// ask for more: that read may wait on a live producer, and those records must not wait with
/// it. Reading a file, this happens once per 64 KiB block; reading a live capture, at every
/// record.
struct FlushBeforeRead {
    inner: Box<dyn Read>,
    batcher: Rc<RefCell<Option<Batcher>>>,
}

impl Read for FlushBeforeRead {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if let Ok(mut b) = self.batcher.try_borrow_mut()
            && let Some(b) = b.as_mut()
        {
            b.send(true);
        }
        self.inner.read(buf)
    }
}

/// An NDJSON record.
type Object = Map<String, Value>;

/// The input after sniffing: the bytes read to sniff, then the rest of the source.
type Source = io::Chain<io::Cursor<Vec<u8>>, FlushBeforeRead>;

enum Reader {
    Csv {
        rdr: CsvReader<Source>,
        header_line: u64,
    },
    Ndjson {
        rdr: BufReader<Source>,
        buf: String,
        line: u64,
        pending: Option<Map<String, Value>>,
    },
}

// ---------------------------------------------------------------------------------------------
// The writer thread
//
// Parsing the input and running the program's step happen on the caller's thread; formatting
// numbers and writing the output happen on a second one. Records travel in batches that go
// back and forth between the two, so no record is allocated twice. A program's finisher (see
// `Stream::share_finish`) runs on whichever thread has time. The writer prefetches each
// record a little ahead: the record was written on the other core, and a first touch that
// misses the cache stalls it.

/// One processed record on its way to the writer.
struct RowBuf {
    csv: Record,
    json: Option<Map<String, Value>>,
    line: u64,
    slots: Vec<Slot>,
}

struct Batch {
    rows: Vec<RowBuf>,
    len: usize,
    flush: bool,
    /// The reading thread ran the stream's finisher on these rows (see [`Stream::share_finish`]).
    finished: bool,
}

impl Batch {
    fn new() -> Self {
        Batch {
            rows: Vec::with_capacity(BATCH_ROWS),
            len: 0,
            flush: false,
            finished: false,
        }
    }
}

impl RowBuf {
    fn finish(&mut self, finish: &Finisher) {
        finish(&mut Finish {
            slots: &mut self.slots,
        });
    }
}

const BATCH_ROWS: usize = 512;

/// The reading side's end of the pipe to the writer thread.
struct Batcher {
    batch: Batch,
    n_cols: usize,
    tx: mpsc::SyncSender<Batch>,
    recycled: mpsc::Receiver<Batch>,
    failed: Arc<AtomicBool>,
    finish: Option<Finisher>,
}

impl Batcher {
    fn new_batch(&self) -> Batch {
        self.recycled.try_recv().unwrap_or_else(|_| Batch::new())
    }

    /// Moves the record and its slots into the batch (swapping in recycled buffers).
    fn push(
        &mut self,
        rec: &mut Record,
        json: Option<Map<String, Value>>,
        line: u64,
        slots: &mut Vec<Slot>,
    ) {
        let n_cols = self.n_cols;
        let b = &mut self.batch;
        if b.len == b.rows.len() {
            b.rows.push(RowBuf {
                csv: Record::default(),
                json: None,
                line: 0,
                slots: vec![Slot::Keep; n_cols],
            });
        }
        let r = &mut b.rows[b.len];
        std::mem::swap(&mut r.csv, rec);
        std::mem::swap(&mut r.slots, slots);
        r.json = json;
        r.line = line;
        b.len += 1;
        if b.len == BATCH_ROWS {
            self.send(false);
        }
    }

    /// Sends the pending records (and, with `flush`, the order to flush). A writer that has
    /// stopped is noticed through `failed`.
    fn send(&mut self, flush: bool) {
        if self.batch.len == 0 && !flush {
            return;
        }
        // A recycled batch is reset here. Resetting it on the writer's side instead measured
        // slower (gyro-attitude, 4 M rows: 0.82 s against 0.77 s, best of 9); I did not find why.
        let mut next = self.new_batch();
        next.len = 0;
        next.flush = false;
        next.finished = false;
        let mut full = std::mem::replace(&mut self.batch, next);
        full.flush = flush;
        let sent = match self.tx.try_send(full) {
            Ok(()) => Ok(()),
            Err(mpsc::TrySendError::Full(mut full)) => {
                // The writer is behind: do its share of this batch rather than wait.
                if let Some(finish) = &self.finish {
                    for row in &mut full.rows[..full.len] {
                        row.finish(finish);
                    }
                    full.finished = true;
                }
                self.tx.send(full).map_err(|_| ())
            }
            Err(mpsc::TrySendError::Disconnected(_)) => Err(()),
        };
        if sent.is_err() {
            self.failed.store(true, Ordering::Relaxed);
        }
    }
}

/// The writing side: owns the sink and turns processed records into output bytes.
struct RowWriter {
    sink: Sink,
    columns: Vec<String>,
    /// Number formatters: a row's run of numbers is formatted into them before it is copied
    /// (see [`CsvOut::plain_record`]); elsewhere the first one serves.
    nums: [zmij::Buffer; NUM_GROUP],
    finish: Option<Finisher>,
}

impl RowWriter {
    fn run(
        mut self,
        rx: mpsc::Receiver<Batch>,
        recycle: mpsc::SyncSender<Batch>,
        failed: Arc<AtomicBool>,
    ) -> Result<()> {
        if let Sink::Csv(w) = &mut self.sink {
            w.record(self.columns.iter().map(|c| c.as_bytes()))
                .map_err(|e| Error::io("<stdout>", e))?;
        }
        let mut result = Ok(());
        for mut batch in rx {
            if result.is_ok() {
                let rows = &mut batch.rows[..batch.len];
                let finish = self.finish.clone().filter(|_| !batch.finished);
                for i in 0..rows.len() {
                    if let Some(next) = rows.get(i + 2) {
                        next.csv.prefetch();
                        record::prefetch_bytes(&next.slots);
                    }
                    if let Some(finish) = &finish {
                        rows[i].finish(finish);
                    }
                    if let Err(e) = self.write_row(&mut rows[i]) {
                        result = Err(e);
                        failed.store(true, Ordering::Relaxed);
                        break;
                    }
                }
                if result.is_ok() && batch.flush {
                    result = self.sink.flush().map_err(|e| Error::io("<stdout>", e));
                }
            }
            // After a failure the batches are still taken (and dropped), so the reading side
            // never waits on a full channel.
            batch.len = 0;
            let _ = recycle.try_send(batch);
        }
        result?;
        self.sink.flush().map_err(|e| Error::io("<stdout>", e))
    }

    fn write_row(&mut self, row: &mut RowBuf) -> Result<()> {
        let rec = &row.csv;
        let slots = &mut row.slots;
        let res = match (&mut self.sink, row.json.take()) {
            (Sink::Csv(w), None) => {
                // The hot path: CSV in, CSV out, from a plain input line (most records).
                if slots.len() > 1 && rec.is_plain() {
                    w.plain_record(rec, slots, &mut self.nums)
                } else {
                    let mut input = rec.iter();
                    for slot in slots.iter_mut() {
                        let field = input.next();
                        match std::mem::replace(slot, Slot::Keep) {
                            Slot::Num(v) if v.is_finite() => {
                                w.plain(self.nums[0].format_finite(v).as_bytes())
                            }
                            Slot::Num(_) => w.plain(b""),
                            Slot::Keep => w.field(field.unwrap_or(b"")),
                            Slot::Copy(j) => w.field(rec.get(j).unwrap_or(b"")),
                        }
                    }
                    w.end_record()
                }
            }
            (Sink::Ndjson(w), Some(mut m)) => {
                // Value for value: the parsed object, with the program's columns replaced or
                // appended (insertion keeps the place of an existing key). Copies read the
                // input's values, so all are taken before anything is replaced.
                let updates: Vec<(usize, Value)> = slots
                    .iter_mut()
                    .enumerate()
                    .filter_map(|(i, slot)| match std::mem::replace(slot, Slot::Keep) {
                        Slot::Keep => None,
                        Slot::Num(v) => {
                            Some((i, Number::from_f64(v).map_or(Value::Null, Value::Number)))
                        }
                        Slot::Copy(j) => {
                            Some((i, m.get(&self.columns[j]).cloned().unwrap_or(Value::Null)))
                        }
                    })
                    .collect();
                for (i, v) in updates {
                    m.insert(self.columns[i].clone(), v);
                }
                serde_json::to_writer(&mut *w, &m)
                    .map_err(io::Error::from)
                    .and_then(|()| w.write_all(b"\n"))
            }
            (Sink::Ndjson(w), None) => {
                let mut m = Map::new();
                for (i, slot) in slots.iter_mut().enumerate() {
                    let v = match std::mem::replace(slot, Slot::Keep) {
                        Slot::Num(v) => Number::from_f64(v).map_or(Value::Null, Value::Number),
                        Slot::Keep => csv_field_to_json(rec.get(i).unwrap_or(b"")),
                        Slot::Copy(j) => csv_field_to_json(rec.get(j).unwrap_or(b"")),
                    };
                    m.insert(self.columns[i].clone(), v);
                }
                serde_json::to_writer(&mut *w, &m)
                    .map_err(io::Error::from)
                    .and_then(|()| w.write_all(b"\n"))
            }
            (Sink::Csv(w), Some(m)) => {
                // Keys beyond the header were refused on the reading side.
                for (i, slot) in slots.iter_mut().enumerate() {
                    let from = match std::mem::replace(slot, Slot::Keep) {
                        Slot::Num(v) if v.is_finite() => {
                            w.plain(self.nums[0].format_finite(v).as_bytes());
                            continue;
                        }
                        Slot::Num(_) => {
                            w.plain(b"");
                            continue;
                        }
                        Slot::Keep => i,
                        Slot::Copy(j) => j,
                    };
                    match m.get(&self.columns[from]) {
                        None | Some(Value::Null) => w.plain(b""),
                        Some(Value::String(s)) => w.field(s.as_bytes()),
                        Some(other) => w.field(other.to_string().as_bytes()),
                    }
                }
                w.end_record()
            }
        };
        res.map_err(|e| Error::io("<stdout>", e))
    }
}

/// One record handed to the closure of [`Stream::for_each`].
#[derive(Debug)]
pub struct Row<'a> {
    place: &'a str,
    line: u64,
    columns: &'a [String],
    csv: Option<&'a Record>,
    json: Option<&'a Map<String, Value>>,
    slots: &'a mut [Slot],
    /// The first column set to a value that is not finite, and the value.
    not_finite: Option<(usize, f64)>,
}

/// A record's output columns between the program's closure and the writer: see
/// [`Stream::share_finish`].
#[derive(Debug)]
pub struct Finish<'a> {
    slots: &'a mut [Slot],
}

impl Finish<'_> {
    /// The number the program set in `col` for this record, if it set one.
    pub fn get(&self, col: Col) -> Option<f64> {
        match self.slots.get(col.0) {
            Some(Slot::Num(v)) => Some(*v),
            _ => None,
        }
    }

    /// Sets a column's value, as [`Row::set`] does.
    pub fn set(&mut self, col: Col, value: f64) {
        self.slots[col.0] = Slot::Num(value);
    }
}

/// What the program put in an output column for the current record.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Slot {
    /// Nothing: the input's value passes through (or an appended column stays empty).
    Keep,
    Num(f64),
    /// The value of another input column, copied as it is (bytes in CSV, the value in NDJSON).
    Copy(usize),
}

impl Row<'_> {
    /// The line of the input this record starts on (1 is the CSV header).
    pub fn line(&self) -> u64 {
        self.line
    }

    /// `INPUT:LINE`, the place an error about this record names.
    pub fn place(&self) -> String {
        format!("{}:{}", self.place, self.line)
    }

    fn col_err(&self, col: Col, what: impl std::fmt::Display) -> Error {
        Error::data(
            self.place(),
            format!("column \"{}\": {what}", self.columns[col.0]),
        )
    }

    /// The raw text of a column, `None` when missing (empty field, null or absent key).
    pub fn text(&self, col: Col) -> Result<Option<Cow<'_, str>>> {
        if let Some(rec) = self.csv {
            let Some(bytes) = rec.get(col.0) else {
                return Ok(None);
            };
            if bytes.is_empty() {
                return Ok(None);
            }
            return match std::str::from_utf8(bytes) {
                Ok(s) => Ok(Some(Cow::Borrowed(s))),
                Err(_) => Err(self.col_err(col, "not valid UTF-8")),
            };
        }
        let v = self.json.and_then(|m| m.get(&self.columns[col.0]));
        Ok(match v {
            None | Some(Value::Null) => None,
            Some(Value::String(s)) => Some(Cow::Borrowed(s.as_str())),
            Some(other) => Some(Cow::Owned(other.to_string())),
        })
    }

    /// A number that may be missing: `None` for an empty field, null or an absent key; an error
    /// for anything that is present but not a finite number.
    pub fn opt_f64(&self, col: Col) -> Result<Option<f64>> {
        if let Some(rec) = self.csv {
            let bytes = rec.get(col.0).unwrap_or(b"");
            if bytes.is_empty() {
                return Ok(None);
            }
            return parse_number(bytes)
                .map(Some)
                .map_err(|what| self.col_err(col, what));
        }
        match self.json.and_then(|m| m.get(&self.columns[col.0])) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::Number(n)) => match n.as_f64() {
                Some(v) if v.is_finite() => Ok(Some(v)),
                _ => Err(self.col_err(col, format!("not a finite number: {n}"))),
            },
            Some(Value::String(s)) => Err(self.col_err(col, format!("not a number: {:?}", s))),
            Some(other) => Err(self.col_err(col, format!("not a number: {other}"))),
        }
    }

    /// A number that must be there.
    pub fn f64(&self, col: Col) -> Result<f64> {
        self.opt_f64(col)?
            .ok_or_else(|| self.col_err(col, "missing value"))
    }

    /// Sets a column's value in the output record (an input column is replaced in place). A
    /// value that is not finite makes the record an error (its line and the column named)
    /// once the program's step returns.
    pub fn set(&mut self, col: Col, value: f64) {
        if !value.is_finite() && self.not_finite.is_none() {
            self.not_finite = Some((col.0, value));
        }
        self.slots[col.0] = Slot::Num(value);
    }

    /// Sets a column to the value of input column `from`, unchanged (no number round trip).
    pub fn copy(&mut self, to: Col, from: Col) {
        self.slots[to.0] = Slot::Copy(from.0);
    }

    /// An error about this record that names no column.
    pub fn error(&self, what: impl Into<String>) -> Error {
        Error::data(self.place(), what)
    }

    /// An error about one column of this record.
    pub fn column_error(&self, col: Col, what: impl std::fmt::Display) -> Error {
        self.col_err(col, what)
    }
}

/// Parses a CSV field as a finite f64, with the contract's distinction between "not a number"
/// and "not finite" (NaN, inf). Surrounding ASCII spaces are allowed.
fn parse_number(bytes: &[u8]) -> std::result::Result<f64, String> {
    let quoted = || format!("{:?}", String::from_utf8_lossy(bytes));
    let trimmed = bytes.trim_ascii();
    // Most fields of a recording are integer counts, which an integer parser reads in a
    // fraction of the float parser's time. The conversion rounds to nearest as the float
    // parser does; zero goes the long way, which keeps the sign of "-0". Longer fields (a
    // time stamp) are left to the float parser at once: a count of a 16- or 32-bit sensor has
    // at most 11 characters.
    if trimmed.len() <= 11
        && let Ok(i) = lexical_core::parse::<i64>(trimmed)
        && i != 0
    {
        return Ok(i as f64);
    }
    match lexical_core::parse::<f64>(trimmed) {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!("not a finite number: {}", quoted())),
        Err(_) => Err(format!("not a number: {}", quoted())),
    }
}

/// A record stream from an input to stdout. See the module documentation.
pub struct Stream {
    place: String,
    reader: Reader,
    input_format: Format,
    output_format: Format,
    /// Input columns, then the ones the program appends.
    columns: Vec<String>,
    n_input: usize,
    /// The output until [`Stream::for_each`] hands it to the writer thread.
    output: Option<Box<dyn Write + Send>>,
    batcher: Rc<RefCell<Option<Batcher>>>,
    flush_each: bool,
    skip_bad: bool,
    slots: Vec<Slot>,
    rec: Record,
    /// Records read ahead by [`Stream::look_ahead`], with their lines.
    held: std::collections::VecDeque<(Record, Option<Object>, u64)>,
    /// Records skipped while looking ahead.
    pre_summary: Summary,
    /// The error that stopped a look-ahead, raised once the records before it are written.
    deferred: Option<Error>,
    /// Work that completes each record on either thread (see [`Stream::share_finish`]).
    finish: Option<Finisher>,
}

/// See [`Stream::share_finish`].
type Finisher = Arc<dyn Fn(&mut Finish<'_>) + Send + Sync>;

impl std::fmt::Debug for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Stream")
            .field("place", &self.place)
            .field("columns", &self.columns)
            .finish()
    }
}

impl Stream {
    /// Opens `path` (`None` or `-` is stdin) and writes to stdout.
    pub fn open(path: Option<&Path>, opts: &StreamOptions) -> Result<Self> {
        let (place, input): (String, Box<dyn Read>) = match path {
            None => ("<stdin>".into(), Box::new(io::stdin())),
            Some(p) if p == Path::new("-") => ("<stdin>".into(), Box::new(io::stdin())),
            Some(p) => {
                let f = open_input_file(p)?;
                (p.display().to_string(), Box::new(f))
            }
        };
        let flush_each = io::stdout().is_terminal();
        Self::from_parts(place, input, Box::new(io::stdout()), flush_each, opts)
    }

    /// A stream over any reader and writer (tests, in-process pipelines).
    pub fn from_parts(
        place: String,
        input: Box<dyn Read>,
        output: Box<dyn Write + Send>,
        flush_each: bool,
        opts: &StreamOptions,
    ) -> Result<Self> {
        let batcher = Rc::new(RefCell::new(None));
        let mut src = FlushBeforeRead {
            inner: input,
            batcher: Rc::clone(&batcher),
        };

        // Sniff: read until the first non-blank byte. Whole blank lines before it are dropped
        // (and counted, so line numbers stay true); what was read is put back in front of the
        // rest, so the CSV reader reads straight from the source without a second buffer.
        // A UTF-8 byte-order mark (some Windows tools write one) is dropped first, so that it
        // neither hides an NDJSON input's `{` nor becomes part of a CSV header.
        const BOM: &[u8] = b"\xef\xbb\xbf";
        let mut prefix = Vec::new();
        let mut chunk = vec![0u8; 64 * 1024];
        let first = loop {
            let n = match src.read(&mut chunk) {
                Ok(n) => n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(Error::io(place.clone(), e)),
            };
            prefix.extend_from_slice(&chunk[..n]);
            if n > 0 && prefix.len() < BOM.len() && BOM.starts_with(&prefix) {
                continue;
            }
            if prefix.starts_with(BOM) {
                prefix.drain(..BOM.len());
            }
            if let Some(i) = prefix.iter().position(|b| !b.is_ascii_whitespace()) {
                break Some(i);
            }
            if n == 0 {
                break None;
            }
        };
        let Some(first_at) = first else {
            return Err(Error::data(place, EMPTY_INPUT));
        };
        let first = prefix[first_at];
        let cut = prefix[..first_at]
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1);
        let blank_lines = prefix[..cut].iter().filter(|&&b| b == b'\n').count() as u64;
        prefix.drain(..cut);
        let buf = io::Cursor::new(prefix).chain(src);

        let input_format = if first == b'{' {
            Format::Ndjson
        } else {
            Format::Csv
        };
        let output_format = opts.output.unwrap_or(input_format);

        let (reader, columns) = match input_format {
            Format::Csv => {
                let mut rdr = CsvReader::new(buf, blank_lines + 1);
                let mut header = Record::default();
                let Some(line) = rdr.header(&mut header).map_err(|e| read_error(&place, e))? else {
                    return Err(Error::data(place, EMPTY_INPUT));
                };
                let at = format!("{place}:{line}");
                let mut columns = Vec::with_capacity(header.len());
                for (i, h) in header.iter().enumerate() {
                    let name = String::from_utf8(h.to_vec()).map_err(|_| {
                        Error::data(&at, format!("header field {} is not valid UTF-8", i + 1))
                    })?;
                    if columns.contains(&name) {
                        return Err(Error::data(
                            &at,
                            format!("column \"{name}\" appears twice in the header"),
                        ));
                    }
                    columns.push(name);
                }
                (
                    Reader::Csv {
                        rdr,
                        header_line: line,
                    },
                    columns,
                )
            }
            Format::Ndjson => {
                let rdr = BufReader::with_capacity(64 * 1024, buf);
                let mut reader = Reader::Ndjson {
                    rdr,
                    buf: String::new(),
                    line: blank_lines,
                    pending: None,
                };
                let first = read_json(&mut reader, &place)?;
                let Some(map) = first else {
                    return Err(Error::data(place, EMPTY_INPUT));
                };
                let columns = map.keys().cloned().collect();
                if let Reader::Ndjson { pending, .. } = &mut reader {
                    *pending = Some(map);
                }
                (reader, columns)
            }
        };

        let n_input = columns.len();
        Ok(Stream {
            place,
            reader,
            input_format,
            output_format,
            columns,
            n_input,
            output: Some(output),
            batcher,
            flush_each,
            skip_bad: opts.skip_bad,
            slots: Vec::new(),
            rec: Record::default(),
            held: std::collections::VecDeque::new(),
            pre_summary: Summary::default(),
            deferred: None,
            finish: None,
        })
    }

    /// The input's name as errors show it (`<stdin>` or the path).
    pub fn place(&self) -> &str {
        &self.place
    }

    /// The format that was read.
    pub fn input_format(&self) -> Format {
        self.input_format
    }

    /// The output format in use.
    pub fn output_format(&self) -> Format {
        self.output_format
    }

    /// The input's columns, in order.
    pub fn input_columns(&self) -> &[String] {
        &self.columns[..self.n_input]
    }

    /// A column the input must have.
    pub fn input_col(&self, name: &str) -> Result<Col> {
        self.maybe_col(name).ok_or_else(|| {
            let line = match &self.reader {
                Reader::Csv { header_line, .. } => *header_line,
                Reader::Ndjson { line, .. } => *line,
            };
            let mut what = format!(
                "column \"{name}\": not in the input (it has: {})",
                self.input_columns().join(",")
            );
            // The near misses a hand-edited header has: spaces after the commas, capitals.
            if let Some(near) = self
                .input_columns()
                .iter()
                .find(|c| c.trim().eq_ignore_ascii_case(name))
            {
                what.push_str(&format!(
                    "; the header has {near:?}, and names are matched exactly (spaces and case count)"
                ));
            }
            Error::data(format!("{}:{line}", self.place), what)
        })
    }

    /// A column the input may have.
    pub fn maybe_col(&self, name: &str) -> Option<Col> {
        self.columns[..self.n_input]
            .iter()
            .position(|c| c == name)
            .map(Col)
    }

    /// A column the program writes: an input column of that name is replaced in place, else the
    /// column is appended after all others. Call before [`Stream::for_each`].
    pub fn output_col(&mut self, name: &str) -> Col {
        if let Some(i) = self.columns.iter().position(|c| c == name) {
            return Col(i);
        }
        self.columns.push(name.to_string());
        Col(self.columns.len() - 1)
    }

    /// Has `finish` complete every record that [`Stream::for_each`]'s closure accepted, before
    /// the record is written. It sees only the numbers the closure set and cannot fail: it is
    /// for work that follows from them alone (gyro-attitude derives its Euler angles from the
    /// quaternion there), which either thread can then do. The writing thread runs it, unless
    /// it is behind: a batch of records that finds the writer busy is finished by the reading
    /// thread while it would otherwise wait. So the two threads share the load whichever is
    /// the slower. `finish` runs once per record, in no fixed order across batches.
    pub fn share_finish(&mut self, finish: impl Fn(&mut Finish<'_>) + Send + Sync + 'static) {
        self.finish = Some(Arc::new(finish));
    }

    /// Passes every record through `f`, writing each one `f` accepts. Returns when the input
    /// ends or at the first error, after everything before it has been written out. An input
    /// with no records is an error: a calibration stage that received nothing has nothing to
    /// say. Call once.
    pub fn for_each(&mut self, mut f: impl FnMut(&mut Row<'_>) -> Result<()>) -> Result<Summary> {
        let Some(output) = self.output.take() else {
            return Err(Error::usage_msg("a stream is read once"));
        };
        let n_cols = self.columns.len();
        let (tx, rx) = mpsc::sync_channel::<Batch>(2);
        let (recycle_tx, recycled) = mpsc::sync_channel::<Batch>(4);
        let failed = Arc::new(AtomicBool::new(false));
        let writer = RowWriter {
            sink: Sink::new(self.output_format, output),
            columns: self.columns.clone(),
            nums: std::array::from_fn(|_| zmij::Buffer::new()),
            finish: self.finish.clone(),
        };
        let thread_failed = Arc::clone(&failed);
        let handle = std::thread::Builder::new()
            .name("gyrocal-writer".into())
            .spawn(move || writer.run(rx, recycle_tx, thread_failed))
            .map_err(|e| Error::io("<stdout>", e))?;
        *self.batcher.borrow_mut() = Some(Batcher {
            batch: Batch::new(),
            n_cols,
            tx,
            recycled,
            failed: Arc::clone(&failed),
            finish: self.finish.take(),
        });
        self.slots = vec![Slot::Keep; n_cols];

        let mut summary = std::mem::take(&mut self.pre_summary);
        stop_on_signals();
        let r = self.run(&mut f, &mut summary, &failed);
        // Hand over the last records, close the channel, and wait until all is written.
        if let Some(mut b) = self.batcher.borrow_mut().take() {
            b.send(true);
        }
        let written = handle
            .join()
            .unwrap_or_else(|_| Err(Error::data("<stdout>", "the output thread failed")));
        // An output failure explains any reading that stopped early: report it first.
        written?;
        r?;
        if summary.interrupted {
            return Ok(summary);
        }
        if summary.records == 0 && summary.skipped == 0 {
            return Err(Error::data(self.place.clone(), "no records in the input"));
        }
        if summary.records == 0 {
            return Err(Error::data(
                self.place.clone(),
                format!(
                    "every one of the {} record(s) was bad (first: {})",
                    summary.skipped,
                    summary.first_skipped.as_deref().unwrap_or("")
                ),
            ));
        }
        Ok(summary)
    }

    fn run(
        &mut self,
        f: &mut impl FnMut(&mut Row<'_>) -> Result<()>,
        summary: &mut Summary,
        failed: &AtomicBool,
    ) -> Result<()> {
        // Resolved once, not at every record.
        let stop: &AtomicBool = &STOP;
        loop {
            if failed.load(Ordering::Relaxed) {
                // The writer stopped; its error is the one to report.
                return Ok(());
            }
            if stop.load(Ordering::Relaxed) {
                summary.interrupted = true;
                return Ok(());
            }
            let (json, line) = match self.next_record() {
                Ok(Some(r)) => r,
                Ok(None) => return Ok(()),
                Err(e) if self.skippable(&e) => {
                    skipped(summary, &e);
                    continue;
                }
                Err(e) => return Err(e),
            };
            if self.output_format == Format::Csv
                && let Some(m) = &json
                && let Some(extra) = m.keys().find(|k| !self.columns.contains(k))
            {
                // Checked here, before the record is handed on, so that the records before it
                // are written as for any other bad record.
                let e = Error::data(
                    format!("{}:{line}", self.place),
                    format!(
                        "key \"{extra}\" is not among the first record's keys ({}); CSV output needs one header",
                        self.columns[..self.n_input].join(",")
                    ),
                );
                if self.skippable(&e) {
                    skipped(summary, &e);
                    continue;
                }
                return Err(e);
            }
            let csv = json.is_none().then_some(&self.rec);
            let mut row = Row {
                place: &self.place,
                line,
                columns: &self.columns,
                csv,
                json: json.as_ref(),
                slots: &mut self.slots,
                not_finite: None,
            };
            let r = f(&mut row).and_then(|()| match row.not_finite {
                // A result that overflowed (or a 0/0) is never written as an empty field.
                Some((c, v)) => Err(row.col_err(
                    Col(c),
                    format!("the result is not a finite number ({v}); the input values of this record lead out of range"),
                )),
                None => Ok(()),
            });
            match r {
                Ok(()) => {
                    let mut b = self.batcher.borrow_mut();
                    if let Some(b) = b.as_mut() {
                        b.push(&mut self.rec, json, line, &mut self.slots);
                        if self.flush_each {
                            b.send(true);
                        }
                    }
                    summary.records += 1;
                }
                Err(e) if self.skippable(&e) => {
                    self.slots.iter_mut().for_each(|s| *s = Slot::Keep);
                    skipped(summary, &e);
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// The next record with its line: a held one (see [`Stream::look_ahead`]) or a new one,
    /// in `self.rec` for CSV (returning `None` for the object) or as an object for NDJSON.
    /// `Ok(None)` at the end.
    fn next_record(&mut self) -> Result<Option<(Option<Object>, u64)>> {
        if let Some((mut rec, json, line)) = self.held.pop_front() {
            std::mem::swap(&mut self.rec, &mut rec);
            return Ok(Some((json, line)));
        }
        if let Some(e) = self.deferred.take() {
            return Err(e);
        }
        match &mut self.reader {
            Reader::Csv { rdr, .. } => match rdr.read(&mut self.rec) {
                Ok(Some(line)) => Ok(Some((None, line))),
                Ok(None) => Ok(None),
                Err(e) => Err(read_error(&self.place, e)),
            },
            r @ Reader::Ndjson { .. } => {
                if let Reader::Ndjson { pending, line, .. } = r
                    && let Some(m) = pending.take()
                {
                    return Ok(Some((Some(m), *line)));
                }
                let m = read_json(r, &self.place)?;
                let Reader::Ndjson { line, .. } = r else {
                    unreachable!("matched above")
                };
                Ok(m.map(|m| (Some(m), *line)))
            }
        }
    }

    /// A bad record that `skip_bad` lets the stream pass over: a data error, not a failing
    /// device or file.
    fn skippable(&self, e: &Error) -> bool {
        self.skip_bad && e.kind() == Kind::Data && !e.is_fatal()
    }

    /// Reads every record without writing anything: for programs whose output is not a record
    /// stream (a calibration file, a table). Bad records stop the reading or, with `skip_bad`,
    /// are counted and left out, as in [`Stream::for_each`].
    pub fn read_each(&mut self, mut f: impl FnMut(&Row<'_>) -> Result<()>) -> Result<Summary> {
        let mut summary = std::mem::take(&mut self.pre_summary);
        let mut scratch = vec![Slot::Keep; self.columns.len()];
        loop {
            let (json, line) = match self.next_record() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) if self.skippable(&e) => {
                    skipped(&mut summary, &e);
                    continue;
                }
                Err(e) => return Err(e),
            };
            let csv = json.is_none().then_some(&self.rec);
            let row = Row {
                place: &self.place,
                line,
                columns: &self.columns,
                csv,
                json: json.as_ref(),
                slots: &mut scratch,
                not_finite: None,
            };
            match f(&row) {
                Ok(()) => summary.records += 1,
                Err(e) if self.skippable(&e) => skipped(&mut summary, &e),
                Err(e) => return Err(e),
            }
        }
        if summary.records == 0 {
            return Err(Error::data(self.place.clone(), "no records in the input"));
        }
        Ok(summary)
    }

    /// Reads records ahead without writing them, for as long as `f` returns true; they are
    /// handed to [`Stream::for_each`] first, in order, as if just read. The record for which
    /// `f` returned false is kept too. For programs that need a stretch of input before their
    /// first output (an initial attitude from the first seconds at rest); what is held is that
    /// stretch, so memory stays bounded by it.
    ///
    /// A bad record is skipped with `skip_bad`; otherwise looking ahead stops there and the
    /// error is kept ([`Stream::deferred_error`]): `for_each` first writes the good records
    /// before it and then returns it, so that nothing good is lost.
    pub fn look_ahead(&mut self, mut f: impl FnMut(&Row<'_>) -> Result<bool>) -> Result<()> {
        let mut scratch = vec![Slot::Keep; self.columns.len()];
        let mut held = std::collections::VecDeque::new();
        while self.deferred.is_none() {
            let (json, line) = match self.next_record() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) if self.skippable(&e) => {
                    skipped(&mut self.pre_summary, &e);
                    continue;
                }
                Err(e) if e.kind() == Kind::Data && !is_io(&e) => {
                    self.deferred = Some(e);
                    break;
                }
                Err(e) => return Err(e),
            };
            let csv = json.is_none().then_some(&self.rec);
            let row = Row {
                place: &self.place,
                line,
                columns: &self.columns,
                csv,
                json: json.as_ref(),
                slots: &mut scratch,
                not_finite: None,
            };
            let more = match f(&row) {
                Ok(more) => more,
                Err(e) if self.skippable(&e) => {
                    skipped(&mut self.pre_summary, &e);
                    continue;
                }
                Err(e) if e.kind() == Kind::Data => {
                    self.deferred = Some(e);
                    break;
                }
                Err(e) => return Err(e),
            };
            held.push_back((std::mem::take(&mut self.rec), json, line));
            if !more {
                break;
            }
        }
        // A second look-ahead re-reads what the first one held (next_record takes held records
        // first), so `held` is the whole queue, in order.
        self.held = held;
        Ok(())
    }

    /// The data error that stopped [`Stream::look_ahead`], if any; `for_each` returns it after
    /// writing the records before it.
    pub fn deferred_error(&self) -> Option<&Error> {
        self.deferred.as_ref()
    }

    /// Takes the deferred error, for a program that cannot go on without the look-ahead.
    pub fn take_deferred_error(&mut self) -> Option<Error> {
        self.deferred.take()
    }
}

/// Opens an input file named on the command line: a file that cannot be opened, or a folder,
/// is a usage error (exit 2). (Linux opens a folder for reading; the first read would fail
/// with an I/O error, exit 1, as if the data were bad.)
pub fn open_input_file(p: &Path) -> Result<File> {
    let place = p.display().to_string();
    let f = File::open(p).map_err(|e| Error::io(place.clone(), e).into_usage())?;
    match f.metadata() {
        Ok(m) if m.is_dir() => Err(Error::usage(place, "is a folder, not a file of records")),
        _ => Ok(f),
    }
}

fn skipped(summary: &mut Summary, e: &Error) {
    summary.skipped += 1;
    if summary.first_skipped.is_none() {
        summary.first_skipped = Some(e.to_string());
    }
}

fn is_io(e: &Error) -> bool {
    std::error::Error::source(e).is_some()
}

/// A CSV field as a JSON value: a finite number stays a number, empty is null, else a string.
fn csv_field_to_json(bytes: &[u8]) -> Value {
    if bytes.is_empty() {
        return Value::Null;
    }
    let s = String::from_utf8_lossy(bytes);
    if let Ok(v) = s.parse::<f64>()
        && v.is_finite()
        && let Some(n) = Number::from_f64(v)
    {
        // Integers stay integers ("3", not "3.0").
        if let Ok(i) = s.parse::<i64>() {
            return Value::Number(i.into());
        }
        return Value::Number(n);
    }
    Value::String(s.into_owned())
}

fn read_error(place: &str, e: ReadError) -> Error {
    match e {
        ReadError::Io(e) => Error::io(place.to_string(), e),
        ReadError::Width {
            line,
            expected,
            found,
        } => Error::data(
            format!("{place}:{line}"),
            format!("row has {found} field(s), the header has {expected}"),
        ),
        ReadError::AfterQuote { line, rest_lost } => {
            let e = Error::data(
                format!("{place}:{line}"),
                "text after the closing quote of a quoted field (a quote inside a field is written twice, \"\")",
            );
            if rest_lost { e.fatal() } else { e }
        }
        ReadError::Unterminated { line } => Error::data(
            format!("{place}:{line}"),
            "a quoted field starts here and is never closed: the input ends inside it, and every line after this one was read into it",
        )
        .fatal(),
    }
}

/// Reads the next non-blank NDJSON line as an object.
fn read_json(reader: &mut Reader, place: &str) -> Result<Option<Map<String, Value>>> {
    let Reader::Ndjson { rdr, buf, line, .. } = reader else {
        unreachable!("called on an NDJSON reader")
    };
    loop {
        buf.clear();
        let n = match rdr.read_line(buf) {
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::InvalidData => {
                *line += 1;
                // Skip the rest of the bad line so a caller that skips bad rows can go on.
                let mut rest = Vec::new();
                let _ = rdr.read_until(b'\n', &mut rest);
                return Err(Error::data(format!("{place}:{line}"), "not valid UTF-8"));
            }
            Err(e) => return Err(Error::io(place.to_string(), e)),
        };
        if n == 0 {
            return Ok(None);
        }
        *line += 1;
        let text = buf.trim();
        if text.is_empty() {
            continue;
        }
        // Contract section 1: a record that gives a key twice is refused.
        return match crate::json::parse(text) {
            Ok(Value::Object(m)) => Ok(Some(m)),
            Ok(other) => Err(Error::data(
                format!("{place}:{line}"),
                format!(
                    "expected a JSON object, found {}",
                    crate::json::kind(&other)
                ),
            )),
            Err(e) if e.classify() == serde_json::error::Category::Data => Err(Error::data(
                format!("{place}:{line}"),
                crate::json::message(&e),
            )),
            Err(e) => Err(Error::data(
                format!("{place}:{line}"),
                format!("not valid JSON: {e}"),
            )),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `Write` that tests can read back after the stream is done with it.
    #[derive(Clone, Default)]
    struct Shared(Arc<std::sync::Mutex<Vec<u8>>>);
    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    /// Doubles `gx` and appends `n`, the line number; returns (stdout, result).
    fn double_gx(input: &str, opts: StreamOptions) -> (String, Result<Summary>) {
        let out = Shared::default();
        let r = Stream::from_parts(
            "<stdin>".into(),
            Box::new(io::Cursor::new(input.to_string())),
            Box::new(out.clone()),
            false,
            &opts,
        )
        .and_then(|mut s| {
            let gx = s.input_col("gx")?;
            let n = s.output_col("n");
            s.for_each(|row| {
                let v = row.f64(gx)?;
                row.set(gx, v * 2.0);
                row.set(n, row.line() as f64);
                Ok(())
            })
        });
        let text =
            String::from_utf8(out.0.lock().unwrap().clone()).expect("the writer writes UTF-8");
        (text, r)
    }

    #[test]
    fn csv_passes_other_columns_through_byte_for_byte() {
        let (out, r) = double_gx(
            "t,gx,note\n0.10,1.5,\"a,b\"\n0.20,-2,x\n",
            StreamOptions::default(),
        );
        assert_eq!(r.expect("valid input").records, 2);
        assert_eq!(out, "t,gx,note,n\n0.10,3.0,\"a,b\",2.0\n0.20,-4.0,x,3.0\n");
    }

    #[test]
    fn ndjson_keeps_key_order_and_values() {
        let (out, r) = double_gx(
            "{\"t\":0.1,\"gx\":1.5,\"s\":\"q\"}\n\n{\"gx\":2,\"t\":0.2}\n",
            StreamOptions::default(),
        );
        assert!(r.is_ok());
        assert_eq!(
            out,
            "{\"t\":0.1,\"gx\":3.0,\"s\":\"q\",\"n\":1.0}\n{\"gx\":4.0,\"t\":0.2,\"n\":3.0}\n"
        );
    }

    #[test]
    fn csv_to_ndjson_and_back() {
        let opts = StreamOptions {
            output: Some(Format::Ndjson),
            ..Default::default()
        };
        let (out, r) = double_gx("t,gx,seg,axis\n0.5,1,3,z\n1.5,2,,z\n", opts);
        assert!(r.is_ok());
        assert_eq!(
            out,
            "{\"t\":0.5,\"gx\":2.0,\"seg\":3,\"axis\":\"z\",\"n\":2.0}\n{\"t\":1.5,\"gx\":4.0,\"seg\":null,\"axis\":\"z\",\"n\":3.0}\n"
        );
        let opts = StreamOptions {
            output: Some(Format::Csv),
            ..Default::default()
        };
        let (out, r) = double_gx(
            "{\"t\":0.5,\"gx\":1,\"axis\":\"z\"}\n{\"t\":1,\"gx\":2,\"axis\":null}\n",
            opts,
        );
        assert!(r.is_ok());
        assert_eq!(out, "t,gx,axis,n\n0.5,2.0,z,1.0\n1,4.0,,2.0\n");
    }

    #[test]
    fn error_names_line_and_column_after_writing_good_rows() {
        let (out, r) = double_gx("t,gx\n0,1\n1,1.2.3\n2,3\n", StreamOptions::default());
        let e = r.expect_err("1.2.3 is not a number");
        assert_eq!(
            e.to_string(),
            "<stdin>:3: column \"gx\": not a number: \"1.2.3\""
        );
        assert_eq!(out, "t,gx,n\n0,2.0,2.0\n");
    }

    #[test]
    fn blank_lines_before_the_header_keep_line_numbers_true() {
        let (_, r) = double_gx("\n\nt,gx\n0,x\n", StreamOptions::default());
        assert_eq!(
            r.expect_err("x").to_string(),
            "<stdin>:4: column \"gx\": not a number: \"x\""
        );
    }

    #[test]
    fn skip_bad_counts_and_keeps_going() {
        let opts = StreamOptions {
            skip_bad: true,
            ..Default::default()
        };
        let (out, r) = double_gx("t,gx\n0,1\n1,nan\n2,3,4\n3,\n4,5\n", opts);
        let s = r.expect("skip_bad keeps going");
        assert_eq!((s.records, s.skipped), (2, 3));
        assert_eq!(
            s.first_skipped.as_deref(),
            Some("<stdin>:3: column \"gx\": not a finite number: \"nan\"")
        );
        assert_eq!(out, "t,gx,n\n0,2.0,2.0\n4,10.0,6.0\n");
    }

    #[test]
    fn number_parsing_distinguishes_the_failures() {
        assert_eq!(parse_number(b" 1.5 "), Ok(1.5));
        assert!(
            parse_number(b"inf")
                .unwrap_err()
                .starts_with("not a finite number")
        );
        assert!(
            parse_number(b"NaN")
                .unwrap_err()
                .starts_with("not a finite number")
        );
        assert!(
            parse_number(b"1,5")
                .unwrap_err()
                .starts_with("not a number")
        );
    }

    #[test]
    fn integers_read_as_the_float_parser_reads_them() {
        // Short integers take the integer parser, long ones the float parser; both must give
        // the f64 nearest to the decimal value (2^53 + 1 rounds to even, 2^53), keep -0's sign
        // and refuse what is not a number.
        for (text, want) in [
            ("-403", -403.0_f64),
            ("+7", 7.0),
            ("00012", 12.0),
            ("-2147483648", -2_147_483_648.0),
            ("123456789012", 123_456_789_012.0),
            ("9007199254740993", 9_007_199_254_740_992.0),
            ("-0", -0.0),
            ("0", 0.0),
        ] {
            let got = parse_number(text.as_bytes()).unwrap();
            assert_eq!(got.to_bits(), want.to_bits(), "{text}");
        }
        assert!(parse_number(b"12a").is_err());
        assert!(parse_number(b"-").is_err());
    }

    #[test]
    fn short_pushes_append_exactly_the_text() {
        // Every length a formatted f64 can have (1 to 24 bytes), after buffers of any fill.
        let text = "-1.2345678901234567e-308";
        for n in 0..=text.len() {
            for before in [0, 1, 7, 30] {
                let mut buf = vec![b'x'; before];
                push_short(&mut buf, &text[..n]);
                let mut want = vec![b'x'; before];
                want.extend_from_slice(&text.as_bytes()[..n]);
                assert_eq!(buf, want, "{n} bytes after {before}");
            }
        }
    }

    #[test]
    fn csv_output_reads_back_with_the_csv_crate() {
        // The quoting rule is ours; the csv crate's reader is the judge of it.
        let tricky = [
            "plain",
            "a,b",
            "say \"hi\"",
            "two\nlines",
            "cr\rhere",
            "",
            " padded ",
        ];
        let out = Shared::default();
        let mut w =
            RecordWriter::new(Format::Csv, &["a", "b"], Box::new(out.clone()), false).unwrap();
        for t in tricky {
            w.write(&[Cell::Text(t), Cell::Num(0.1)]).unwrap();
        }
        w.flush().unwrap();
        let mut single =
            RecordWriter::new(Format::Csv, &["only"], Box::new(out.clone()), false).unwrap();
        single.write(&[Cell::Missing]).unwrap();
        single.flush().unwrap();
        let bytes = out.0.lock().unwrap().clone();
        let text = String::from_utf8(bytes).unwrap();
        let (first, second) = text.split_at(text.find("only\n").unwrap());
        let mut rdr = csv::Reader::from_reader(first.as_bytes());
        let got: Vec<(String, String)> = rdr
            .records()
            .map(|r| {
                let r = r.unwrap();
                (r[0].to_string(), r[1].to_string())
            })
            .collect();
        assert_eq!(got.len(), tricky.len());
        for (g, t) in got.iter().zip(tricky) {
            assert_eq!((g.0.as_str(), g.1.as_str()), (t, "0.1"));
        }
        let mut rdr = csv::Reader::from_reader(second.as_bytes());
        let rows: Vec<_> = rdr.records().map(|r| r.unwrap()).collect();
        assert_eq!(
            rows.len(),
            1,
            "a record of one empty field is not a blank line: {second:?}"
        );
        assert_eq!(&rows[0][0], "");
    }

    #[test]
    fn look_ahead_holds_records_for_for_each_in_order() {
        let out = Shared::default();
        let input = "t,gx\n0,1\n1,2\n2,3\n3,4\n";
        let mut s = Stream::from_parts(
            "<stdin>".into(),
            Box::new(io::Cursor::new(input)),
            Box::new(out.clone()),
            false,
            &StreamOptions::default(),
        )
        .unwrap();
        let gx = s.input_col("gx").unwrap();
        let mut seen = Vec::new();
        s.look_ahead(|row| {
            seen.push((row.line(), row.f64(gx)?));
            Ok(seen.len() < 2)
        })
        .unwrap();
        assert_eq!(seen, [(2, 1.0), (3, 2.0)]);
        let sum = s.output_col("sum");
        let mut total = 0.0;
        let mut lines = Vec::new();
        s.for_each(|row| {
            total += row.f64(gx)?;
            lines.push(row.line());
            row.set(sum, total);
            Ok(())
        })
        .unwrap();
        assert_eq!(lines, [2, 3, 4, 5]);
        assert_eq!(
            String::from_utf8(out.0.lock().unwrap().clone()).unwrap(),
            "t,gx,sum\n0,1,1.0\n1,2,3.0\n2,3,6.0\n3,4,10.0\n"
        );
    }

    /// A sink that waits at every write: a writing thread that falls behind the reading one.
    struct Slow(Shared);
    impl Write for Slow {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            std::thread::sleep(std::time::Duration::from_millis(5));
            self.0.write(b)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_shared_finisher_completes_every_record_once_on_either_thread() {
        // 20,000 records, about 40 batches. The first batch finds the channel to the writer
        // empty, so the writer finishes it. The sink then sleeps at every 64 KiB write, the
        // channel fills, and the reading thread must finish batches itself.
        use std::fmt::Write as _;
        use std::sync::atomic::AtomicUsize;
        let n = 20_000;
        let mut input = String::from("a,b\n");
        let mut expected = String::from("a,b,x,y,none\n");
        for i in 0..n {
            writeln!(input, "{i},{}", 3 * i).unwrap();
            writeln!(expected, "{i},{},{}.0,{}.0,", 3 * i, 4 * i, 8 * i).unwrap();
        }
        let out = Shared::default();
        let mut s = Stream::from_parts(
            "<stdin>".into(),
            Box::new(io::Cursor::new(input)),
            Box::new(Slow(out.clone())),
            false,
            &StreamOptions::default(),
        )
        .unwrap();
        let (a, b) = (s.input_col("a").unwrap(), s.input_col("b").unwrap());
        let (x, y, none) = (s.output_col("x"), s.output_col("y"), s.output_col("none"));
        let calls = Arc::new(AtomicUsize::new(0));
        let on_writer = Arc::new(AtomicUsize::new(0));
        let (c, w) = (Arc::clone(&calls), Arc::clone(&on_writer));
        s.share_finish(move |f| {
            assert_eq!(f.get(none), None, "a column the closure did not set");
            f.set(y, 2.0 * f.get(x).expect("the closure set x"));
            c.fetch_add(1, Ordering::Relaxed);
            if std::thread::current().name() == Some("gyrocal-writer") {
                w.fetch_add(1, Ordering::Relaxed);
            }
        });
        let summary = s
            .for_each(|row| {
                let v = row.f64(a)? + row.f64(b)?;
                row.set(x, v);
                Ok(())
            })
            .unwrap();
        assert_eq!(summary.records, n);
        assert_eq!(calls.load(Ordering::Relaxed), n as usize, "once per record");
        let on_writer = on_writer.load(Ordering::Relaxed);
        assert!(
            on_writer >= BATCH_ROWS && on_writer < n as usize,
            "{on_writer} of {n} records finished on the writing thread: both threads should have"
        );
        assert!(String::from_utf8(out.0.lock().unwrap().clone()).unwrap() == expected);
    }
}
