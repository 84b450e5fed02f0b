//! NDJSON input: one flat JSON object a line, every key once.

use std::io::{self, BufRead, Read};

use gyrocal_core::{Error, Result};
use serde_json::{Map, Number, Value};

use crate::stream::Reader;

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

/// Reads the next non-blank NDJSON line as an object.
pub(crate) fn read_json(reader: &mut Reader, place: &str) -> Result<Option<Map<String, Value>>> {
    let Reader::Ndjson { rdr, buf, line, .. } = reader else {
        unreachable!("called on an NDJSON reader")
    };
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
