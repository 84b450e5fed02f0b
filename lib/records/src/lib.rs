//! Record streams of contract section 1: CSV or NDJSON in, the same (or the other) out.
//!
//! [`Stream`] is the one reader/writer every streaming program uses. It sniffs the format from
//! the first non-blank byte (`{` is NDJSON), addresses columns by name ([`Stream::input_col`],
//! [`Stream::output_col`]), and hands each record to a closure as a [`Row`] whose numbers can be
//! read and replaced. Columns the program does not touch pass through unchanged and in order: in
//! CSV the field's bytes, in NDJSON the JSON value. Columns a program adds go after the others.
//!
//! ```no_run
//! # fn main() -> gyrocal_core::Result<()> {
//! use gyrocal_records::{Stream, StreamOptions};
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
//!
//! One file per concern, each seeing only those before it, so that the modules form a chain
//! without circles: `csv_read` (CSV input and the record it fills), `ndjson` (NDJSON input,
//! its own reader type), `row` (a record as the program sees it), `csv_write` (the output
//! sink, CSV or NDJSON, and [`RecordWriter`] for programs that write a table of their own),
//! `writer` (the output thread), `stream` (opening, sniffing the format, the one record loop).
//! [`wit`] is the instrument's serial frames, which `gyro-capture` turns into records.

#![warn(missing_docs)]

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

mod csv_read;
pub mod wit;

/// The longest record line read (contract section 7): a longer one is an error at its line,
/// so that memory stays bounded whatever an input holds.
pub const MAX_LINE: usize = 1 << 20;

/// What an input with neither a CSV header nor an NDJSON record is told.
pub(crate) const EMPTY_INPUT: &str = "empty input: expected a CSV header or NDJSON records";

/// A record stream's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Comma-separated values with a header line (contract section 1).
    Csv,
    /// One JSON object a line.
    Ndjson,
}

/// How a [`Stream`] is opened; built from `gyrocal_cli::IoArgs` by the programs.
#[derive(Debug, Clone, Default)]
pub struct StreamOptions {
    /// Output format; `None` writes the format that was read.
    pub output: Option<Format>,
    /// Drop rows with bad values (counted in the [`Summary`]) instead of stopping.
    pub skip_bad: bool,
    /// Called once when [`Stream::for_each`] starts: a flag that, once set, ends the stream
    /// at the next record boundary as the end of its input would (everything read so far is
    /// processed and written). `gyrocal_cli` sets it from SIGINT and SIGTERM. It is armed only
    /// by `for_each`: whole-recording analyses ([`Stream::read_each`]), which write only at the
    /// end, keep whatever a signal does by default.
    pub stop: Option<fn() -> Arc<AtomicBool>>,
    /// Called by [`Stream::open`] with the size of a regular file it opens: a reporter, or
    /// `None`, that is then told how many bytes have been read as the stream goes, and is
    /// dropped when the input ends. `gyrocal_cli` draws a progress bar with it.
    pub progress: Option<MakeProgress>,
}

/// Makes the reporter of [`StreamOptions::progress`] for an input of the given size in bytes.
pub type MakeProgress = fn(u64) -> Option<Box<dyn FnMut(u64)>>;

/// A reader that tells a reporter how far it has read, at most once every 256 KiB, and drops
/// the reporter at the end of its input (which clears a progress bar).
pub struct Progressed<R> {
    inner: R,
    done: u64,
    told: u64,
    report: Option<Box<dyn FnMut(u64)>>,
}

impl<R> std::fmt::Debug for Progressed<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progressed")
            .field("done", &self.done)
            .finish()
    }
}

impl<R> Progressed<R> {
    /// `inner`, reporting to `report`.
    pub fn new(inner: R, report: Box<dyn FnMut(u64)>) -> Self {
        Progressed {
            inner,
            done: 0,
            told: 0,
            report: Some(report),
        }
    }
}

impl<R: std::io::Read> std::io::Read for Progressed<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.done += n as u64;
        if n == 0 {
            self.report = None;
        } else if self.done - self.told >= 256 * 1024
            && let Some(report) = &mut self.report
        {
            report(self.done);
            self.told = self.done;
        }
        Ok(n)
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

/// A column handle, from [`Stream::input_col`] or [`Stream::output_col`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Col(pub(crate) usize);

mod csv_write;
mod ndjson;
mod row;
mod stream;
#[cfg(test)]
mod tests;
mod writer;

pub use csv_write::{Cell, RecordWriter};
pub use row::{Finish, Repeat, Row};
pub use stream::Stream;
