//! [`Stream`]: a record stream from an input to an output, the one every program uses.

use std::cell::RefCell;
use std::io::{self, BufReader, IsTerminal, Read, Write};
use std::path::Path;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};

use gyrocal_core::{Error, Kind, Result};
use serde_json::{Map, Value};

use crate::csv_read::{CsvReader, Record, read_error};
use crate::csv_write::Sink;
use crate::ndjson::NdjsonReader;
use crate::row::{Finish, Finisher, Row, Slot};
use crate::writer::{Batch, Batcher, RowWriter};
use crate::{Col, EMPTY_INPUT, Format, StreamOptions, Summary};

// ---------------------------------------------------------------------------------------------
// Input side

/// Reads from the input, but first hands the records processed so far to the writer thread,
/// with the order to flush them, whenever the reader has consumed what it had and is about to
/// ask for more: that read may wait on a live producer, and those records must not wait with
/// it. Reading a file, this happens once per 64 KiB block; reading a live capture, at every
/// record.
pub(crate) struct FlushBeforeRead {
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

/// Refuses a standard output redirected onto the input file (`> raw.csv` for `raw.csv`, or
/// through another name): the shell has emptied the input already, and reading on would turn
/// nothing into nothing without a word (contract section 7: no output over an input).
fn refuse_stdout_onto(input: &std::fs::File, path: &Path) -> Result<()> {
    use std::os::fd::AsFd;
    use std::os::unix::fs::MetadataExt;
    let Ok(out) = io::stdout().as_fd().try_clone_to_owned() else {
        return Ok(());
    };
    let (Ok(a), Ok(b)) = (input.metadata(), std::fs::File::from(out).metadata()) else {
        return Ok(());
    };
    if a.is_file() && b.is_file() && a.dev() == b.dev() && a.ino() == b.ino() {
        return Err(Error::usage(
            "<stdout>",
            format!(
                "is the input {}: a program never writes over its own input",
                path.display()
            ),
        ));
    }
    Ok(())
}

/// What a UTF-16 input looks like from its first bytes: a byte-order mark, or ASCII text with
/// a NUL byte after (little-endian) or before (big-endian) each character.
fn utf16(head: &[u8]) -> Option<&'static str> {
    match head {
        [0xff, 0xfe, ..] => Some("UTF-16 (little-endian, with a byte-order mark)"),
        [0xfe, 0xff, ..] => Some("UTF-16 (big-endian, with a byte-order mark)"),
        [a, 0, b, 0, ..] if *a != 0 && *b != 0 => Some("UTF-16 (little-endian)"),
        [0, a, 0, b, ..] if *a != 0 && *b != 0 => Some("UTF-16 (big-endian)"),
        _ => None,
    }
}

/// Reads SRC up to its first byte that is not blank: that byte, the input from the start of
/// its line on, and the count of whole blank lines before it. They are dropped (and counted,
/// so that line numbers stay true); what was read is put back in front of the rest, so that
/// the CSV reader reads straight from the source without a second buffer. A UTF-8
/// byte-order mark (some Windows tools write one) is dropped first, so that it neither hides
/// an NDJSON input's `{` nor becomes part of a CSV header. An input that is empty, blank or
/// UTF-16 is an error.
fn sniff(place: &str, mut src: FlushBeforeRead) -> Result<(u8, Source, u64)> {
    const BOM: &[u8] = b"\xef\xbb\xbf";
    let mut prefix = Vec::new();
    let mut chunk = vec![0u8; 64 * 1024];
    let first = loop {
        let n = match src.read(&mut chunk) {
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(Error::io(place, e)),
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
    if let Some(what) = utf16(&prefix) {
        return Err(Error::data(
            format!("{place}:1"),
            format!(
                "the input is {what}; records are UTF-8 text (iconv -f UTF-16 -t UTF-8 converts it)"
            ),
        ));
    }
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
    Ok((first, io::Cursor::new(prefix).chain(src), blank_lines))
}

/// A CSV reader over BUF, whose header is on the line after BLANK_LINES blank ones, and the
/// header's columns: UTF-8, each once.
fn open_csv(place: &str, buf: Source, blank_lines: u64) -> Result<(Reader, Vec<String>)> {
    let mut rdr = CsvReader::new(buf, blank_lines + 1);
    let mut header = Record::default();
    let Some(line) = rdr.header(&mut header).map_err(|e| read_error(place, e))? else {
        return Err(Error::data(place, EMPTY_INPUT));
    };
    let at = format!("{place}:{line}");
    let mut columns = Vec::with_capacity(header.len());
    for (i, h) in header.iter().enumerate() {
        let name = String::from_utf8(h.to_vec())
            .map_err(|_| Error::data(&at, format!("header field {} is not valid UTF-8", i + 1)))?;
        if columns.contains(&name) {
            return Err(Error::data(
                &at,
                format!("column \"{name}\" appears twice in the header"),
            ));
        }
        columns.push(name);
    }
    let reader = Reader::Csv {
        rdr,
        header_line: line,
    };
    Ok((reader, columns))
}

/// An NDJSON record.
pub(crate) type Object = Map<String, Value>;

/// The input after sniffing: the bytes read to sniff, then the rest of the source.
pub(crate) type Source = io::Chain<io::Cursor<Vec<u8>>, FlushBeforeRead>;

pub(crate) enum Reader {
    Csv {
        rdr: CsvReader<Source>,
        header_line: u64,
    },
    Ndjson(NdjsonReader<Source>),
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
    stop: Option<fn() -> Arc<AtomicBool>>,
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
                let f = gyrocal_core::error::open_named_file(p)?;
                refuse_stdout_onto(&f, p)?;
                let size = f
                    .metadata()
                    .ok()
                    .filter(std::fs::Metadata::is_file)
                    .map(|m| m.len());
                let report = opts.progress.zip(size).and_then(|(make, len)| make(len));
                let input: Box<dyn Read> = match report {
                    Some(r) => Box::new(crate::Progressed::new(f, r)),
                    None => Box::new(f),
                };
                (p.display().to_string(), input)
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
        let src = FlushBeforeRead {
            inner: input,
            batcher: Rc::clone(&batcher),
        };
        let (first, buf, blank_lines) = sniff(&place, src)?;
        let input_format = if first == b'{' {
            Format::Ndjson
        } else {
            Format::Csv
        };
        let output_format = opts.output.unwrap_or(input_format);
        let (reader, columns) = match input_format {
            Format::Csv => open_csv(&place, buf, blank_lines)?,
            Format::Ndjson => {
                let mut rdr =
                    NdjsonReader::new(BufReader::with_capacity(64 * 1024, buf), blank_lines);
                let Some(first) = rdr.peek(&place)? else {
                    return Err(Error::data(place, EMPTY_INPUT));
                };
                let columns = first.keys().cloned().collect();
                (Reader::Ndjson(rdr), columns)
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
            stop: opts.stop,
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
                Reader::Ndjson(rdr) => rdr.line(),
            };
            // The header is quoted through `clipped`: it is cut to a readable length and its
            // control characters are escaped, whatever the input holds.
            let mut what = format!(
                "column \"{name}\": not in the input (it has: {})",
                gyrocal_core::clipped(&self.input_columns().join(","))
            );
            // The near misses a hand-edited header has: spaces after the commas, capitals.
            if let Some(near) = self
                .input_columns()
                .iter()
                .find(|c| c.trim().eq_ignore_ascii_case(name))
            {
                what.push_str(&format!(
                    "; the header has {}, and names are matched exactly (spaces and case count)",
                    gyrocal_core::shown(near)
                ));
            }
            Error::data(format!("{}:{line}", self.place), what)
        })
    }

    /// Three columns the input must have (a vector: `gx gy gz`, `ax ay az`, `mx my mz`).
    pub fn input_cols(&self, names: [&str; 3]) -> Result<[Col; 3]> {
        Ok([
            self.input_col(names[0])?,
            self.input_col(names[1])?,
            self.input_col(names[2])?,
        ])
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
        let (tx, rx) = mpsc::sync_channel::<Batch>(8);
        let (recycle_tx, recycled) = mpsc::sync_channel::<Batch>(12);
        let failed = Arc::new(AtomicBool::new(false));
        let writer = RowWriter::new(
            Sink::new(self.output_format, output),
            self.columns.clone(),
            self.finish.clone(),
        );
        let render = writer.renderer();
        let thread_failed = Arc::clone(&failed);
        let handle = std::thread::Builder::new()
            .name("gyrocal-writer".into())
            .spawn(move || writer.run(rx, recycle_tx, thread_failed))
            .map_err(|e| Error::io("<stdout>", e))?;
        *self.batcher.borrow_mut() = Some(Batcher::new(
            n_cols,
            (tx, recycled),
            Arc::clone(&failed),
            self.finish.take(),
            render,
        ));
        self.slots = vec![Slot::Keep; n_cols];

        let mut summary = std::mem::take(&mut self.pre_summary);
        let stop = self.stop.map(|arm| arm());
        let stop = stop.as_deref();
        let go_on = |summary: &mut Summary| {
            // A writer that stopped has the error to report.
            if failed.load(Ordering::Relaxed) {
                return false;
            }
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                summary.interrupted = true;
                return false;
            }
            true
        };
        let r = self.records(&mut summary, false, go_on, |s, json, line, summary| {
            s.write_record(&mut f, json, line, summary).map(|()| true)
        });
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

    /// [`Stream::for_each`]'s step for one record: the program's closure, then the record
    /// handed to the writer thread.
    fn write_record(
        &mut self,
        f: &mut impl FnMut(&mut Row<'_>) -> Result<()>,
        json: Option<Object>,
        line: u64,
        summary: &mut Summary,
    ) -> Result<()> {
        if self.output_format == Format::Csv
            && let Some(m) = &json
            && let Some(extra) = m.keys().find(|k| !self.columns.contains(k))
        {
            // Checked here, before the record is handed on, so that the records before it
            // are written as for any other bad record.
            return Err(Error::data(
                format!("{}:{line}", self.place),
                format!(
                    "key \"{extra}\" is not among the first record's keys ({}); CSV output needs one header",
                    self.columns[..self.n_input].join(",")
                ),
            ));
        }
        let csv = json.is_none().then_some(&self.rec);
        let mut row = Row::new(
            &self.place,
            line,
            &self.columns,
            csv,
            json.as_ref(),
            &mut self.slots,
        );
        let r = f(&mut row).and_then(|()| match row.not_finite() {
            // A result that overflowed (or a 0/0) is never written as an empty field.
            Some((c, v)) => Err(row.col_err(
                Col(c),
                format!("the result is not a finite number ({v}); the input values of this record lead out of range"),
            )),
            None => Ok(()),
        });
        if r.is_err() {
            // Whatever the closure set goes with the record.
            self.slots.iter_mut().for_each(|s| *s = Slot::Keep);
            return r;
        }
        if let Some(b) = self.batcher.borrow_mut().as_mut() {
            b.push(&mut self.rec, json, line, &mut self.slots);
            if self.flush_each {
                b.send(true);
            }
        }
        summary.records += 1;
        Ok(())
    }

    /// The one record loop of the stream. Before each record `go_on` may end the loop; each
    /// record read is given to `visit`, which returns whether to go on. A bad record, whether
    /// the reader or `visit` found it, is counted and passed over when `skip_bad` allows;
    /// otherwise it ends the loop, returned, or kept for later with `defer` (see
    /// [`Stream::look_ahead`]).
    fn records(
        &mut self,
        summary: &mut Summary,
        defer: bool,
        mut go_on: impl FnMut(&mut Summary) -> bool,
        mut visit: impl FnMut(&mut Self, Option<Object>, u64, &mut Summary) -> Result<bool>,
    ) -> Result<()> {
        while go_on(summary) {
            let r = match self.next_record() {
                Ok(Some((json, line))) => visit(self, json, line, summary),
                Ok(None) => return Ok(()),
                Err(e) => Err(e),
            };
            match r {
                Ok(true) => {}
                Ok(false) => return Ok(()),
                Err(e) if self.skippable(&e) => skipped(summary, &e),
                Err(e) if defer && e.kind() == Kind::Data && !is_io(&e) => {
                    self.deferred = Some(e);
                    return Ok(());
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// The next record with its line: a held one (see [`Stream::look_ahead`]) or a new one,
    /// in `self.rec` for CSV (returning `None` for the object) or as an object for NDJSON.
    /// `Ok(None)` at the end.
    pub(crate) fn next_record(&mut self) -> Result<Option<(Option<Object>, u64)>> {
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
            Reader::Ndjson(rdr) => Ok(rdr.next(&self.place)?.map(|(m, line)| (Some(m), line))),
        }
    }

    /// A bad record that `skip_bad` lets the stream pass over: a data error, not a failing
    /// device or file.
    pub(crate) fn skippable(&self, e: &Error) -> bool {
        self.skip_bad && e.kind() == Kind::Data && !e.is_fatal()
    }

    /// Reads every record without writing anything: for programs whose output is not a record
    /// stream (a calibration file, a table). Bad records stop the reading or, with `skip_bad`,
    /// are counted and left out, as in [`Stream::for_each`].
    pub fn read_each(&mut self, mut f: impl FnMut(&Row<'_>) -> Result<()>) -> Result<Summary> {
        let mut summary = std::mem::take(&mut self.pre_summary);
        let mut scratch = vec![Slot::Keep; self.columns.len()];
        self.records(
            &mut summary,
            false,
            |_| true,
            |s, json, line, summary| {
                f(&s.row(json.as_ref(), line, &mut scratch))?;
                summary.records += 1;
                Ok(true)
            },
        )?;
        if summary.records == 0 {
            return Err(Error::data(self.place.clone(), "no records in the input"));
        }
        Ok(summary)
    }

    /// The current record as a [`Row`] that sets nothing the stream writes.
    fn row<'a>(&'a self, json: Option<&'a Object>, line: u64, scratch: &'a mut [Slot]) -> Row<'a> {
        let csv = json.is_none().then_some(&self.rec);
        Row::new(&self.place, line, &self.columns, csv, json, scratch)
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
        let mut summary = std::mem::take(&mut self.pre_summary);
        let r = self.records(
            &mut summary,
            true,
            |_| true,
            |s, json, line, _| {
                let more = f(&s.row(json.as_ref(), line, &mut scratch))?;
                held.push_back((std::mem::take(&mut s.rec), json, line));
                Ok(more)
            },
        );
        self.pre_summary = summary;
        // A second look-ahead re-reads what the first one held (next_record takes held records
        // first), so `held` is the whole queue, in order.
        self.held = held;
        r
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

pub(crate) fn skipped(summary: &mut Summary, e: &Error) {
    summary.skipped += 1;
    if summary.first_skipped.is_none() {
        summary.first_skipped = Some(e.to_string());
    }
}

pub(crate) fn is_io(e: &Error) -> bool {
    std::error::Error::source(e).is_some()
}
