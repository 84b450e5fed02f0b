//! NDJSON input: one flat JSON object a line, every key once.

use std::io::{self, BufRead, BufReader, Read};

use gyrocal_core::{Error, Result};
use serde_json::{Map, Number, Value};

/// An NDJSON input: its lines, the number of the last one read (for messages), and an object
/// read ahead and not yet handed out (the first record, whose keys are the columns).
pub(crate) struct NdjsonReader<R> {
    rdr: BufReader<R>,
    buf: String,
    line: u64,
    pending: Option<Map<String, Value>>,
}

impl<R: Read> NdjsonReader<R> {
    /// A reader of `rdr`, whose first line is line `after + 1` of the input.
    pub(crate) fn new(rdr: BufReader<R>, after: u64) -> Self {
        NdjsonReader {
            rdr,
            buf: String::new(),
            line: after,
            pending: None,
        }
    }

    /// The number of the last line read.
    pub(crate) fn line(&self) -> u64 {
        self.line
    }

    /// Reads the first object and keeps it to be handed out again by [`Self::next`].
    pub(crate) fn peek(&mut self, place: &str) -> Result<Option<&Map<String, Value>>> {
        if self.pending.is_none() {
            self.pending = self.read_object(place)?;
        }
        Ok(self.pending.as_ref())
    }

    /// The next object with the line it ends on, or `None` at the end of the input.
    pub(crate) fn next(&mut self, place: &str) -> Result<Option<(Map<String, Value>, u64)>> {
        let m = match self.pending.take() {
            Some(m) => Some(m),
            None => self.read_object(place)?,
        };
        Ok(m.map(|m| (m, self.line)))
    }

    /// Reads the next non-blank line as an object.
    fn read_object(&mut self, place: &str) -> Result<Option<Map<String, Value>>> {
        read_json(&mut self.rdr, &mut self.buf, &mut self.line, place)
    }
}

/// A CSV field as a JSON value: a finite number stays a number, empty is null, else a string.
pub(crate) fn csv_field_to_json(bytes: &[u8]) -> Value {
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

/// Reads the next non-blank NDJSON line of `rdr` as an object, counting lines in `line`.
fn read_json(
    rdr: &mut impl BufRead,
    buf: &mut String,
    line: &mut u64,
    place: &str,
) -> Result<Option<Map<String, Value>>> {
    loop {
        buf.clear();
        // One byte more than the longest line allowed: a line that fills it is too long.
        let n = match rdr.by_ref().take(crate::MAX_LINE as u64 + 1).read_line(buf) {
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
        if n > crate::MAX_LINE && !buf.ends_with('\n') {
            return Err(Error::data(
                format!("{place}:{line}"),
                format!(
                    "a line of more than {} MiB: no recording has such lines, so reading stops here",
                    crate::MAX_LINE >> 20
                ),
            )
            .fatal());
        }
        let text = buf.trim();
        if text.is_empty() {
            continue;
        }
        // Contract section 1: a record that gives a key twice is refused.
        return match gyrocal_core::json::parse(text) {
            Ok(Value::Object(m)) => Ok(Some(m)),
            Ok(other) => Err(Error::data(
                format!("{place}:{line}"),
                format!(
                    "expected a JSON object, found {}",
                    gyrocal_core::json::kind(&other)
                ),
            )),
            Err(e) if e.classify() == serde_json::error::Category::Data => Err(Error::data(
                format!("{place}:{line}"),
                gyrocal_core::json::message(&e),
            )),
            Err(e) => Err(Error::data(
                format!("{place}:{line}"),
                format!("not valid JSON: {e}"),
            )),
        };
    }
}
