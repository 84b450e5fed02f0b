//! The output thread of a [`crate::Stream`]: where processed records are formatted and written.

use std::io::{self, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};

use gyrocal_core::{Error, Result};
use serde_json::{Map, Number, Value};

use crate::csv_read::{self, Record};
use crate::csv_write::{CsvOut, NUM_GROUP, Sink};
use crate::ndjson::csv_field_to_json;
use crate::row::{Finish, Finisher, Slot};

// ---------------------------------------------------------------------------------------------
// The writer thread
//
// Parsing the input and running the program's step happen on the caller's thread; formatting
// numbers and writing the output happen on a second one. Records travel in batches that go
// back and forth between the two, so no record is allocated twice. A program's finisher (see
// `Stream::share_finish`) runs on whichever thread has time, and so does the formatting: a
// batch that finds the writer busy is rendered to CSV text on the reading thread
// ([`Batcher::send`]), which the writer then only copies out. The writer prefetches each
// record a little ahead: the record was written on the other core, and a first touch that
// misses the cache stalls it.

/// One processed record on its way to the writer.
pub(crate) struct RowBuf {
    csv: Record,
    json: Option<Map<String, Value>>,
    line: u64,
    slots: Vec<Slot>,
}

pub(crate) struct Batch {
    rows: Vec<RowBuf>,
    len: usize,
    flush: bool,
    /// The reading thread ran the stream's finisher on these rows (see [`crate::Stream::share_finish`]).
    finished: bool,
    /// The reading thread rendered these rows: `bytes` holds their CSV text, and the rows
    /// are only buffers to recycle.
    rendered: bool,
    bytes: Vec<u8>,
}

impl Batch {
    pub(crate) fn new() -> Self {
        Batch {
            rows: Vec::with_capacity(BATCH_ROWS),
            len: 0,
            flush: false,
            finished: false,
            rendered: false,
            bytes: Vec::new(),
        }
    }
}

impl RowBuf {
    pub(crate) fn finish(&mut self, finish: &Finisher) {
        finish(&mut Finish::new(&mut self.slots));
    }
}

pub(crate) const BATCH_ROWS: usize = 512;

/// The reading side's end of the pipe to the writer thread.
pub(crate) struct Batcher {
    batch: Batch,
    n_cols: usize,
    tx: mpsc::SyncSender<Batch>,
    recycled: mpsc::Receiver<Batch>,
    failed: Arc<AtomicBool>,
    finish: Option<Finisher>,
    /// The writer's work done on this thread, for a batch that finds the writer busy (CSV
    /// output only; NDJSON output shares only the finisher).
    render: Option<RowWriter>,
}

impl Batcher {
    /// The reading thread's end of the writer: batches of N_COLS columns go over the
    /// channels (to the writer, and back empty for reuse); FAILED is set by a writer that
    /// stopped.
    pub(crate) fn new(
        n_cols: usize,
        (tx, recycled): (mpsc::SyncSender<Batch>, mpsc::Receiver<Batch>),
        failed: Arc<AtomicBool>,
        finish: Option<Finisher>,
        render: Option<RowWriter>,
    ) -> Batcher {
        Batcher {
            batch: Batch::new(),
            n_cols,
            tx,
            recycled,
            failed,
            finish,
            render,
        }
    }
    pub(crate) fn new_batch(&self) -> Batch {
        self.recycled.try_recv().unwrap_or_else(|_| Batch::new())
    }

    /// Moves the record and its slots into the batch (swapping in recycled buffers).
    pub(crate) fn push(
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
    pub(crate) fn send(&mut self, flush: bool) {
        if self.batch.len == 0 && !flush {
            return;
        }
        // A recycled batch is reset here, on the reading side: on the writer's side it
        // measured slower (the CHANGELOG has the figures).
        let mut next = self.new_batch();
        next.len = 0;
        next.flush = false;
        next.finished = false;
        next.rendered = false;
        let mut full = std::mem::replace(&mut self.batch, next);
        full.flush = flush;
        let sent = match self.tx.try_send(full) {
            Ok(()) => Ok(()),
            Err(mpsc::TrySendError::Full(mut full)) => {
                // The writer is behind: do its work on this batch rather than wait, so that
                // the two threads share the load whichever side is the heavier (the
                // program's step, or formatting its numbers).
                if let Some(render) = &mut self.render {
                    render.render(&mut full);
                } else if let Some(finish) = &self.finish {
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
pub(crate) struct RowWriter {
    sink: Sink,
    columns: Vec<String>,
    /// Number formatters: a row's run of numbers is formatted into them before it is copied
    /// (see [`CsvOut::plain_record`]); elsewhere the first one serves.
    nums: [zmij::Buffer; NUM_GROUP],
    finish: Option<Finisher>,
}

impl RowWriter {
    /// A writer of rows of COLUMNS to SINK, each completed by FINISH when the reading thread
    /// left it to the writer.
    pub(crate) fn new(sink: Sink, columns: Vec<String>, finish: Option<Finisher>) -> RowWriter {
        RowWriter {
            sink,
            columns,
            nums: std::array::from_fn(|_| zmij::Buffer::new()),
            finish,
        }
    }

    /// The rendering twin of a CSV writer, for the reading thread: the same formatting, kept
    /// in memory for [`Batch::bytes`].
    pub(crate) fn renderer(&self) -> Option<RowWriter> {
        let Sink::Csv(_) = self.sink else {
            return None;
        };
        Some(RowWriter {
            sink: Sink::Csv(CsvOut::new(Box::new(io::sink()), false)),
            columns: self.columns.clone(),
            nums: std::array::from_fn(|_| zmij::Buffer::new()),
            finish: self.finish.clone(),
        })
    }

    /// Finishes and formats a batch's rows into its `bytes` (see [`Batcher::send`]). Writing
    /// to memory cannot fail.
    pub(crate) fn render(&mut self, batch: &mut Batch) {
        let _ = self.write_rows(batch);
        if let Sink::Csv(out) = &mut self.sink {
            out.take_bytes(&mut batch.bytes);
        }
        batch.finished = true;
        batch.rendered = true;
    }

    pub(crate) fn run(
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
                result = self.write_batch(&mut batch);
                if result.is_err() {
                    failed.store(true, Ordering::Relaxed);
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

    /// Writes a batch's records (or the text the reading thread rendered for them), and
    /// flushes if the batch asks.
    fn write_batch(&mut self, batch: &mut Batch) -> Result<()> {
        let io_err = |e| Error::io("<stdout>", e);
        match &mut self.sink {
            Sink::Csv(out) if batch.rendered => out.rendered(&batch.bytes).map_err(io_err)?,
            _ => self.write_rows(batch)?,
        }
        if batch.flush {
            self.sink.flush().map_err(io_err)?;
        }
        Ok(())
    }

    /// Finishes (unless the reading thread did) and formats a batch's rows into the sink.
    fn write_rows(&mut self, batch: &mut Batch) -> Result<()> {
        let rows = &mut batch.rows[..batch.len];
        let finish = self.finish.clone().filter(|_| !batch.finished);
        for i in 0..rows.len() {
            if let Some(next) = rows.get(i + 2) {
                next.csv.prefetch();
                csv_read::prefetch_bytes(&next.slots);
            }
            if let Some(finish) = &finish {
                rows[i].finish(finish);
            }
            self.write_row(&mut rows[i])?;
        }
        Ok(())
    }

    pub(crate) fn write_row(&mut self, row: &mut RowBuf) -> Result<()> {
        let rec = &row.csv;
        let slots = &mut row.slots;
        let res = match (&mut self.sink, row.json.take()) {
            (Sink::Csv(w), None) => csv_from_csv(w, rec, slots, &mut self.nums),
            (Sink::Ndjson(w), Some(m)) => {
                let m = json_from_json(m, slots, &self.columns);
                serde_json::to_writer(&mut *w, &m)
                    .map_err(io::Error::from)
                    .and_then(|()| w.write_all(b"\n"))
            }
            (Sink::Ndjson(w), None) => {
                let m = json_from_csv(rec, slots, &self.columns);
                serde_json::to_writer(&mut *w, &m)
                    .map_err(io::Error::from)
                    .and_then(|()| w.write_all(b"\n"))
            }
            (Sink::Csv(w), Some(m)) => csv_from_json(w, &m, slots, &self.columns, &mut self.nums),
        };
        res.map_err(|e| Error::io("<stdout>", e))
    }
}

/// A CSV row of a CSV record REC with the program's SLOTS.
fn csv_from_csv(
    w: &mut CsvOut,
    rec: &Record,
    slots: &mut [Slot],
    nums: &mut [zmij::Buffer; NUM_GROUP],
) -> io::Result<()> {
    // The hot path: CSV in, CSV out, from a plain input line (most records).
    if slots.len() > 1 && rec.is_plain() {
        return w.plain_record(rec, slots, nums);
    }
    let mut input = rec.iter();
    for slot in slots.iter_mut() {
        let field = input.next();
        match std::mem::replace(slot, Slot::Keep) {
            Slot::Num(v) if v.is_finite() => w.plain(nums[0].format_finite(v).as_bytes()),
            Slot::Num(_) => w.plain(b""),
            Slot::Keep => w.field(field.unwrap_or(b"")),
            Slot::Copy(j) => w.field(rec.get(j).unwrap_or(b"")),
        }
    }
    w.end_record()
}

/// An NDJSON record M with the program's SLOTS, value for value: the parsed object, with the
/// program's columns replaced or appended (insertion keeps the place of an existing key).
/// Copies read the input's values, so all are taken before anything is replaced.
fn json_from_json(
    mut m: Map<String, Value>,
    slots: &mut [Slot],
    columns: &[String],
) -> Map<String, Value> {
    let updates: Vec<(usize, Value)> = slots
        .iter_mut()
        .enumerate()
        .filter_map(|(i, slot)| match std::mem::replace(slot, Slot::Keep) {
            Slot::Keep => None,
            Slot::Num(v) => Some((i, Number::from_f64(v).map_or(Value::Null, Value::Number))),
            Slot::Copy(j) => Some((i, m.get(&columns[j]).cloned().unwrap_or(Value::Null))),
        })
        .collect();
    for (i, v) in updates {
        m.insert(columns[i].clone(), v);
    }
    m
}

/// An NDJSON record of a CSV record REC with the program's SLOTS.
fn json_from_csv(rec: &Record, slots: &mut [Slot], columns: &[String]) -> Map<String, Value> {
    let mut m = Map::new();
    for (i, slot) in slots.iter_mut().enumerate() {
        let v = match std::mem::replace(slot, Slot::Keep) {
            Slot::Num(v) => Number::from_f64(v).map_or(Value::Null, Value::Number),
            Slot::Keep => csv_field_to_json(rec.get(i).unwrap_or(b"")),
            Slot::Copy(j) => csv_field_to_json(rec.get(j).unwrap_or(b"")),
        };
        m.insert(columns[i].clone(), v);
    }
    m
}

/// A CSV row of an NDJSON record M with the program's SLOTS. Keys beyond the header were
/// refused on the reading side.
fn csv_from_json(
    w: &mut CsvOut,
    m: &Map<String, Value>,
    slots: &mut [Slot],
    columns: &[String],
    nums: &mut [zmij::Buffer; NUM_GROUP],
) -> io::Result<()> {
    for (i, slot) in slots.iter_mut().enumerate() {
        let from = match std::mem::replace(slot, Slot::Keep) {
            Slot::Num(v) if v.is_finite() => {
                w.plain(nums[0].format_finite(v).as_bytes());
                continue;
            }
            Slot::Num(_) => {
                w.plain(b"");
                continue;
            }
            Slot::Keep => i,
            Slot::Copy(j) => j,
        };
        match m.get(&columns[from]) {
            None | Some(Value::Null) => w.plain(b""),
            Some(Value::String(s)) => w.field(s.as_bytes()),
            Some(other) => w.field(other.to_string().as_bytes()),
        }
    }
    w.end_record()
}
