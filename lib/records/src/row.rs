//! One record as a program sees it ([`Row`]), and the numbers it sets.

use std::borrow::Cow;

use gyrocal_core::Error;
use gyrocal_core::Result;
use serde_json::{Map, Value};

use crate::Col;
use crate::csv_read::Record;

/// One record handed to the closure of [`crate::Stream::for_each`].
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
/// [`crate::Stream::share_finish`].
#[derive(Debug)]
pub struct Finish<'a> {
    slots: &'a mut [Slot],
}

impl<'a> Finish<'a> {
    pub(crate) fn new(slots: &'a mut [Slot]) -> Finish<'a> {
        Finish { slots }
    }
}

/// A program's finisher of each record, run on whichever thread has time (see
/// [`crate::Stream::share_finish`]).
pub(crate) type Finisher = std::sync::Arc<dyn Fn(&mut Finish<'_>) + Send + Sync>;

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
pub(crate) enum Slot {
    /// Nothing: the input's value passes through (or an appended column stays empty).
    Keep,
    Num(f64),
    /// The value of another input column, copied as it is (bytes in CSV, the value in NDJSON).
    Copy(usize),
}

impl<'a> Row<'a> {
    /// Record LINE of PLACE, read as CSV (CSV) or NDJSON (JSON), with the program's output
    /// SLOTS.
    pub(crate) fn new(
        place: &'a str,
        line: u64,
        columns: &'a [String],
        csv: Option<&'a Record>,
        json: Option<&'a Map<String, Value>>,
        slots: &'a mut [Slot],
    ) -> Row<'a> {
        Row {
            place,
            line,
            columns,
            csv,
            json,
            slots,
            not_finite: None,
        }
    }

    /// The first column set to a value that is not finite, and the value.
    pub(crate) fn not_finite(&self) -> Option<(usize, f64)> {
        self.not_finite
    }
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

    pub(crate) fn col_err(&self, col: Col, what: impl std::fmt::Display) -> Error {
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
            Some(Value::String(s)) => {
                Err(self.col_err(col, format!("not a number: {}", gyrocal_core::shown(s))))
            }
            Some(other) => Err(self.col_err(col, format!("not a number: {other}"))),
        }
    }

    /// A number that must be there.
    pub fn f64(&self, col: Col) -> Result<f64> {
        self.opt_f64(col)?
            .ok_or_else(|| self.col_err(col, "missing value"))
    }

    /// Reads `cols` as numbers that must be there, as [`Row::f64`] does, and returns what `f`
    /// makes of them; when the fields hold the same text as they did in the last record `memo`
    /// saw parse, `f`'s result for that record is returned without reading them again. For a
    /// sensor read more slowly than the records come: a magnetometer at a fifth of the gyro's
    /// rate repeats its fields in four records of five. The same text always parses to the
    /// same numbers, so the result is the same as reading anew, as long as `f` depends on
    /// its arguments alone. NDJSON input is read anew every time.
    pub fn f64s_or_repeat<T: Copy, const N: usize>(
        &self,
        cols: [Col; N],
        memo: &mut Repeat<T, N>,
        f: impl FnOnce([f64; N]) -> T,
    ) -> Result<T> {
        let read = || -> Result<[f64; N]> {
            let mut v = [0.0; N];
            for (x, c) in v.iter_mut().zip(cols) {
                *x = self.f64(c)?;
            }
            Ok(v)
        };
        let Some(rec) = self.csv else {
            return Ok(f(read()?));
        };
        let span = Repeat::<T, N>::span(rec, &cols);
        if let Some(last) = memo.last
            && memo.holds(rec, &cols, span)
        {
            return Ok(last);
        }
        let out = f(read()?);
        // Kept only once every field has parsed: a field that failed is read again next time.
        memo.keep(rec, &cols, span, out);
        Ok(out)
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

/// What [`Row::f64s_or_repeat`] remembers of the last record it read: the fields' text and
/// the result made of them.
#[derive(Debug, Clone)]
pub struct Repeat<T, const N: usize> {
    /// One piece of the input line, separators included, when the columns are consecutive
    /// and the line has no quotes (`span`); else the fields one after another, each ending at
    /// its `ends`.
    text: Vec<u8>,
    ends: [usize; N],
    span: bool,
    last: Option<T>,
}

impl<T, const N: usize> Default for Repeat<T, N> {
    fn default() -> Self {
        Repeat {
            text: Vec::new(),
            ends: [0; N],
            span: false,
            last: None,
        }
    }
}

impl<T, const N: usize> Repeat<T, N> {
    /// The columns' text as one piece of a plain line, if they are consecutive.
    fn span<'r>(rec: &'r Record, cols: &[Col; N]) -> Option<&'r [u8]> {
        let first = cols.first()?.0;
        let consecutive = cols.iter().enumerate().all(|(k, c)| c.0 == first + k);
        (consecutive && rec.is_plain() && first + N <= rec.len())
            .then(|| rec.plain_span(first, first + N))
    }

    /// Whether the fields (`span`, their piece of a plain line, if [`Repeat::span`] found
    /// one) hold the text kept.
    fn holds(&self, rec: &Record, cols: &[Col; N], span: Option<&[u8]>) -> bool {
        match (span, self.span) {
            (Some(span), true) => same_bytes(span, &self.text),
            (None, false) => {
                let mut start = 0;
                for (c, &end) in cols.iter().zip(&self.ends) {
                    match rec.get(c.0) {
                        Some(field) if same_bytes(field, &self.text[start..end]) => start = end,
                        _ => return false,
                    }
                }
                true
            }
            _ => false,
        }
    }

    fn keep(&mut self, rec: &Record, cols: &[Col; N], span: Option<&[u8]>, out: T) {
        self.text.clear();
        self.span = span.is_some();
        match span {
            Some(span) => self.text.extend_from_slice(span),
            None => {
                for (c, end) in cols.iter().zip(&mut self.ends) {
                    self.text.extend_from_slice(rec.get(c.0).unwrap_or(b""));
                    *end = self.text.len();
                }
            }
        }
        self.last = Some(out);
    }
}

/// Byte equality of two short texts in two overlapping word loads each: a sensor's three
/// fields take 6 to 20 bytes, and a call to the library's comparison costs more than that.
#[inline]
pub(crate) fn same_bytes(a: &[u8], b: &[u8]) -> bool {
    fn word(s: &[u8], at: usize) -> u64 {
        let mut w = [0; 8];
        w.copy_from_slice(&s[at..at + 8]);
        u64::from_le_bytes(w)
    }
    let n = a.len();
    if n != b.len() {
        return false;
    }
    if (8..=16).contains(&n) {
        word(a, 0) == word(b, 0) && word(a, n - 8) == word(b, n - 8)
    } else {
        a == b
    }
}

/// Parses a CSV field as a finite f64, with the contract's distinction between "not a number"
/// and "not finite" (NaN, inf). Surrounding ASCII spaces are allowed.
pub(crate) fn parse_number(bytes: &[u8]) -> std::result::Result<f64, String> {
    let quoted = || gyrocal_core::shown_bytes(bytes);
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
