//! CSV input, record by record.
//!
//! Nearly every line of a recording is plain: numbers and separators, no quote, no carriage
//! return but the one of a CRLF ending. Such a line (its end found with memchr) is split at its
//! commas in one pass and kept as it is, so that the writer can pass its untouched fields on as
//! one copy. Any other line (a quote, a lone carriage return) goes to csv_core, the parser
//! under the csv crate, which handles quoting, doubled quotes and line ends inside quotes. The
//! two agree on every plain line, which a property test checks against the csv crate on
//! arbitrary text.
//!
//! Line numbers are those of the line a record starts on, counting LF, CRLF and a lone CR as
//! one line end each, so an error names the line an editor shows, also after blank lines and
//! in CRLF or CR-only files. A quoted field that the plain path cannot take is checked against
//! RFC 4180 as csv_core reads it ([`Quote`]).

use std::io::{self, Read};

use gyrocal_core::Error;

/// Bytes read from the source at a time; a longer line makes the buffer grow, up to
/// [`crate::MAX_LINE`].
const BUF: usize = 64 * 1024;

/// One CSV record.
#[derive(Debug, Clone, Default)]
pub(super) struct Record {
    bytes: Vec<u8>,
    /// Where each field ends in `bytes`.
    ends: Vec<usize>,
    /// `bytes` is a plain input line: fields separated by commas, none quoted, none holding a
    /// quote, comma or line break. Otherwise `bytes` holds the fields' contents back to back.
    plain: bool,
}

impl Record {
    pub(super) fn len(&self) -> usize {
        self.ends.len()
    }

    fn start(&self, i: usize) -> usize {
        if i == 0 {
            0
        } else {
            self.ends[i - 1] + usize::from(self.plain)
        }
    }

    /// Field `i`'s contents (unquoted).
    pub(super) fn get(&self, i: usize) -> Option<&[u8]> {
        let end = *self.ends.get(i)?;
        Some(&self.bytes[self.start(i)..end])
    }

    pub(super) fn iter(&self) -> impl Iterator<Item = &[u8]> {
        (0..self.len()).map(|i| self.get(i).unwrap_or(b""))
    }

    /// Whether the record is a plain line (see the field `plain`): none of its fields needs
    /// quoting in CSV output.
    pub(super) fn is_plain(&self) -> bool {
        self.plain
    }

    /// Asks the processor to fetch the record's bytes and field ends into its cache.
    pub(super) fn prefetch(&self) {
        prefetch_bytes(&self.bytes);
        prefetch_bytes(&self.ends);
    }

    /// Fields `a..b` of a plain record as the input wrote them, separators included.
    #[inline]
    pub(super) fn plain_span(&self, a: usize, b: usize) -> &[u8] {
        debug_assert!(self.plain && a < b && b <= self.len());
        &self.bytes[self.start(a)..self.ends[b - 1]]
    }

    /// Takes `line` as a plain record; `false` (and `self` unusable until set again) if it
    /// holds a quote or a carriage return.
    fn set_plain(&mut self, line: &[u8]) -> bool {
        // Eight bytes at a time: fields are a few bytes long, too short for a vectorised
        // search per field to pay off, and a byte at a time was a sixth of the reading
        // thread's work.
        self.ends.clear();
        let mut words = line.chunks_exact(8);
        let mut at = 0;
        for w in &mut words {
            let mut b = [0; 8];
            b.copy_from_slice(w);
            if !self.commas(u64::from_le_bytes(b), at) {
                return false;
            }
            at += 8;
        }
        let rest = words.remainder();
        if !rest.is_empty() {
            // Padded with zero bytes, which are not special.
            let mut b = [0; 8];
            b[..rest.len()].copy_from_slice(rest);
            if !self.commas(u64::from_le_bytes(b), at) {
                return false;
            }
        }
        self.ends.push(line.len());
        self.bytes.clear();
        self.bytes.extend_from_slice(line);
        self.plain = true;
        true
    }

    /// Notes the commas among the eight bytes of `w` (little-endian, starting at byte `at`
    /// of the line); `false` if one of them is a quote or a carriage return.
    #[inline]
    fn commas(&mut self, w: u64, at: usize) -> bool {
        if (equal_bytes(w, b'"') | equal_bytes(w, b'\r')) != 0 {
            return false;
        }
        let mut m = equal_bytes(w, b',');
        while m != 0 {
            self.ends.push(at + (m.trailing_zeros() / 8) as usize);
            m &= m - 1;
        }
        true
    }
}

/// The high bit of each byte of `w` that equals `b`, every other bit clear. Exact for every
/// byte: adding 0x7f to a byte's low seven bits sets its high bit unless they are all zero,
/// and never carries into the next byte.
#[inline]
fn equal_bytes(w: u64, b: u8) -> u64 {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    let x = w ^ (u64::from(b) * 0x0101_0101_0101_0101);
    !(((x & LOW7) + LOW7) | x) & !LOW7
}

/// Asks the processor to fetch (the first 512 bytes of) `data` into its cache. The writer
/// thread touches each record first on the other core, which wrote it, and a cache miss
/// there stalls it; records are fetched two ahead (the CHANGELOG has the measurements).
// The one unsafe call of the library: the intrinsic is `unsafe` because it takes a pointer,
// though it never reads through it.
#[allow(unsafe_code)]
pub(super) fn prefetch_bytes<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = data.as_ptr().cast::<i8>();
        let n = std::mem::size_of_val(data).min(512);
        for off in (0..n).step_by(64) {
            // SAFETY: a prefetch is a hint that never faults, whatever the address; the
            // address stays inside `data` anyway.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}

/// What reading a record can fail with.
#[derive(Debug)]
pub(super) enum ReadError {
    Io(io::Error),
    /// The record (consumed: the next read goes on after it) has another field count than the
    /// header.
    Width {
        line: u64,
        expected: usize,
        found: usize,
    },
    /// A quoted field (starting on `line`) has text after its closing quote, as in `"25"x`.
    /// The record is consumed: reading goes on after it, unless a quote opened later in it
    /// was never closed and took the rest of the input (`rest_lost`).
    AfterQuote {
        line: u64,
        rest_lost: bool,
    },
    /// A quoted field starting on `line` is never closed: the input ends inside it, and every
    /// line after its start was read as part of it. Nothing can be read after this.
    Unterminated {
        line: u64,
    },
    /// The record starting on `line` is longer than [`crate::MAX_LINE`]: no recording has
    /// such lines, and reading on would hold the whole of it in memory.
    TooLong {
        line: u64,
    },
}

/// Where the CSV syntax of a record that is not a plain line stands, byte by byte (RFC 4180):
/// csv_core is lenient where a recording must not be (text after a closing quote is joined to
/// the field; a quote that is never closed swallows the rest of the input), so the bytes it
/// takes are checked again here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quote {
    /// At the start of a field.
    FieldStart,
    /// Inside a field that did not start with a quote.
    Unquoted,
    /// Inside a quoted field.
    Quoted,
    /// Just after a quote inside a quoted field: a second quote is an escaped quote, a
    /// separator or line end closes the field, anything else is an error.
    Closing,
}

/// A CSV reader with the csv crate's defaults: comma, double quote, doubled quotes inside
/// quotes, CR, LF or CRLF ending a record, blank lines skipped, a UTF-8 byte-order mark at the
/// start dropped, every record as wide as the first.
pub(super) struct CsvReader<R> {
    src: R,
    buf: Vec<u8>,
    pos: usize,
    end: usize,
    eof: bool,
    // Boxed: its tables are large, and it is only needed for lines that are not plain.
    core: Box<csv_core::Reader>,
    /// The line of the next unread byte.
    line: u64,
    /// The header's field count, once read.
    width: Option<usize>,
    /// Line ends and quoting of what csv_core reads.
    syntax: Syntax,
}

/// What [`CsvReader`] follows of the bytes it hands to csv_core.
#[derive(Debug, Clone, Copy)]
struct Syntax {
    /// The last byte consumed was a carriage return whose line is not counted yet: it ends a
    /// line alone, or together with a line feed after it (CRLF).
    cr_pending: bool,
    /// The state of the record being read, the line its current quoted field starts on, and
    /// the line of the first field with text after its closing quote.
    quote: Quote,
    quote_line: u64,
    after_quote: Option<u64>,
}

impl Syntax {
    /// Counts the lines of bytes consumed outside the plain path, as the csv crate splits
    /// them: LF, CRLF and a lone CR each end one line, so an error in a file with old Mac line
    /// ends names the line an editor shows. Also follows the record's quoting (see [`Quote`]).
    fn consume(&mut self, bytes: &[u8], line: &mut u64) {
        for &b in bytes {
            if b == b'\n' {
                *line += 1;
                self.cr_pending = false;
            } else {
                if self.cr_pending {
                    *line += 1;
                }
                self.cr_pending = b == b'\r';
            }
            let end = b == b'\n' || b == b'\r';
            self.quote = match (self.quote, b) {
                (Quote::FieldStart, b'"') => {
                    self.quote_line = *line;
                    Quote::Quoted
                }
                (Quote::Quoted, b'"') => Quote::Closing,
                (Quote::Quoted, _) => Quote::Quoted,
                (Quote::Closing, b'"') => Quote::Quoted,
                (_, b',') => Quote::FieldStart,
                (_, _) if end => Quote::FieldStart,
                (Quote::Closing, _) => {
                    self.after_quote.get_or_insert(self.quote_line);
                    Quote::Unquoted
                }
                (_, _) => Quote::Unquoted,
            };
        }
    }
}

impl<R: Read> CsvReader<R> {
    /// A reader whose first byte is on line `line`.
    pub(super) fn new(src: R, line: u64) -> Self {
        CsvReader {
            src,
            buf: vec![0; BUF],
            pos: 0,
            end: 0,
            eof: false,
            core: Box::new(csv_core::Reader::new()),
            line,
            width: None,
            syntax: Syntax {
                cr_pending: false,
                quote: Quote::FieldStart,
                quote_line: 0,
                after_quote: None,
            },
        }
    }

    /// A carriage return that ended the last record is counted once the next byte shows
    /// whether a line feed belongs to it.
    fn settle_cr(&mut self) -> io::Result<()> {
        while self.syntax.cr_pending {
            if self.pos < self.end {
                self.syntax.cr_pending = false;
                self.line += 1;
                if self.buf[self.pos] == b'\n' {
                    self.pos += 1;
                }
            } else if self.eof {
                self.syntax.cr_pending = false;
            } else {
                self.fill()?;
            }
        }
        Ok(())
    }

    /// Reads the first record, the header; `None` if there is none.
    pub(super) fn header(&mut self, rec: &mut Record) -> Result<Option<u64>, ReadError> {
        while self.end - self.pos < 3 && !self.eof {
            self.fill().map_err(ReadError::Io)?;
        }
        if self.buf[self.pos..self.end].starts_with(b"\xef\xbb\xbf") {
            self.pos += 3;
        }
        let line = self.read(rec)?;
        if line.is_some() {
            self.width = Some(rec.len());
        }
        Ok(line)
    }

    /// Reads the next record into `rec`; its line, or `None` at the end of the input.
    pub(super) fn read(&mut self, rec: &mut Record) -> Result<Option<u64>, ReadError> {
        self.settle_cr().map_err(ReadError::Io)?;
        loop {
            let avail = &self.buf[self.pos..self.end];
            // The line's length and how many bytes end it (LF or CRLF; 0 at the end of the
            // input). A lone CR also ends a record, in csv_core, which reads it: searching for
            // LF alone would wait for the whole of a file with old Mac line ends.
            let (len, ending) = match memchr::memchr2(b'\n', b'\r', avail) {
                Some(i) if avail[i] == b'\n' => (i, 1),
                Some(i) if i + 1 < avail.len() => {
                    if avail[i + 1] != b'\n' {
                        return self.read_with_core(rec);
                    }
                    (i, 2)
                }
                Some(_) if self.eof => return self.read_with_core(rec),
                None if self.eof => {
                    if avail.is_empty() {
                        return Ok(None);
                    }
                    (avail.len(), 0)
                }
                _ => {
                    if avail.len() > crate::MAX_LINE {
                        return Err(ReadError::TooLong { line: self.line });
                    }
                    self.fill().map_err(ReadError::Io)?;
                    continue;
                }
            };
            if len > crate::MAX_LINE {
                return Err(ReadError::TooLong { line: self.line });
            }
            let body = &avail[..len];
            let blank = body.is_empty();
            if !blank && !rec.set_plain(body) {
                return self.read_with_core(rec);
            }
            // A blank line is skipped; a plain one is the record.
            let at = self.line;
            self.pos += len + ending;
            self.line += u64::from(ending > 0);
            if !blank {
                return self.checked(rec, at);
            }
        }
    }

    fn checked(&self, rec: &Record, line: u64) -> Result<Option<u64>, ReadError> {
        match self.width {
            Some(w) if w != rec.len() => Err(ReadError::Width {
                line,
                expected: w,
                found: rec.len(),
            }),
            _ => Ok(Some(line)),
        }
    }

    /// A record that is not a plain line, through csv_core, which is always between records
    /// when called here (each call ends with a whole record).
    fn read_with_core(&mut self, rec: &mut Record) -> Result<Option<u64>, ReadError> {
        use csv_core::ReadRecordResult as R;
        // Line ends before the record, which csv_core would skip: skipped here, so that the
        // record's line is the one it starts on.
        loop {
            if self.pos == self.end {
                if self.eof {
                    break;
                }
                self.fill().map_err(ReadError::Io)?;
                continue;
            }
            let b = self.buf[self.pos];
            if b != b'\n' && b != b'\r' {
                break;
            }
            self.syntax.consume(&[b], &mut self.line);
            self.pos += 1;
        }
        self.settle_cr().map_err(ReadError::Io)?;
        let at = self.line;
        self.syntax.quote = Quote::FieldStart;
        self.syntax.after_quote = None;
        rec.plain = false;
        rec.bytes.resize(rec.bytes.capacity().max(256), 0);
        rec.ends.resize(rec.ends.len().max(16), 0);
        let (mut nout, mut nends) = (0, 0);
        loop {
            if self.pos == self.end && !self.eof {
                self.fill().map_err(ReadError::Io)?;
                continue;
            }
            // At the end of the input the slice is empty, which csv_core takes as the end.
            let (res, nin, o, e) = self.core.read_record(
                &self.buf[self.pos..self.end],
                &mut rec.bytes[nout..],
                &mut rec.ends[nends..],
            );
            self.syntax
                .consume(&self.buf[self.pos..self.pos + nin], &mut self.line);
            self.pos += nin;
            nout += o;
            nends += e;
            if nout > crate::MAX_LINE {
                return Err(ReadError::TooLong { line: at });
            }
            match res {
                R::InputEmpty => {}
                R::OutputFull => rec.bytes.resize(2 * rec.bytes.len(), 0),
                R::OutputEndsFull => rec.ends.resize(2 * rec.ends.len(), 0),
                R::Record => {
                    rec.bytes.truncate(nout);
                    rec.ends.truncate(nends);
                    // The first fault in the text is the one named.
                    let unterminated = self.syntax.quote == Quote::Quoted;
                    if let Some(line) = self.syntax.after_quote.take() {
                        return Err(ReadError::AfterQuote {
                            line,
                            rest_lost: unterminated,
                        });
                    }
                    if unterminated {
                        return Err(ReadError::Unterminated {
                            line: self.syntax.quote_line,
                        });
                    }
                    return self.checked(rec, at);
                }
                R::End => {
                    rec.bytes.clear();
                    rec.ends.clear();
                    return Ok(None);
                }
            }
        }
    }

    /// Reads more of the source after what is buffered, moving the unread bytes to the front
    /// and growing the buffer when they fill it.
    fn fill(&mut self) -> io::Result<()> {
        if self.pos > 0 {
            self.buf.copy_within(self.pos..self.end, 0);
            self.end -= self.pos;
            self.pos = 0;
        }
        if self.end == self.buf.len() {
            self.buf.resize(2 * self.buf.len(), 0);
        }
        loop {
            match self.src.read(&mut self.buf[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    return Ok(());
                }
                Ok(n) => {
                    self.end += n;
                    return Ok(());
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
    }
}

pub(crate) fn read_error(place: &str, e: ReadError) -> Error {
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
        ReadError::TooLong { line } => Error::data(
            format!("{place}:{line}"),
            format!(
                "a line of more than {} MiB: no recording has such lines, so reading stops here",
                crate::MAX_LINE >> 20
            ),
        )
        .fatal(),
        ReadError::Unterminated { line } => Error::data(
            format!("{place}:{line}"),
            "a quoted field starts here and is never closed: the input ends inside it, and every line after this one was read into it",
        )
        .fatal(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record read (its line and fields) or an error (`line:fields` for a width error).
    type Got = Result<(u64, Vec<Vec<u8>>), String>;

    fn read_all(input: &[u8], piece: usize) -> Vec<Got> {
        /// Hands out the input `piece` bytes at a time, as a pipe may.
        struct Pieces<'a>(&'a [u8], usize);
        impl Read for Pieces<'_> {
            fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
                let n = self.1.min(buf.len()).min(self.0.len());
                buf[..n].copy_from_slice(&self.0[..n]);
                self.0 = &self.0[n..];
                Ok(n)
            }
        }
        let mut r = CsvReader::new(Pieces(input, piece), 1);
        let mut rec = Record::default();
        let mut out = Vec::new();
        match r.header(&mut rec) {
            Ok(Some(l)) => out.push(Ok((l, rec.iter().map(<[u8]>::to_vec).collect()))),
            Ok(None) => return out,
            Err(e) => return vec![Err(format!("{e:?}"))],
        }
        loop {
            match r.read(&mut rec) {
                Ok(Some(l)) => out.push(Ok((l, rec.iter().map(<[u8]>::to_vec).collect()))),
                Ok(None) => return out,
                Err(ReadError::Width { line, found, .. }) => {
                    out.push(Err(format!("{line}:{found}")))
                }
                Err(e) => return vec![Err(format!("{e:?}"))],
            }
        }
    }

    fn fields(v: &[&str]) -> Vec<Vec<u8>> {
        v.iter().map(|s| s.as_bytes().to_vec()).collect()
    }

    #[test]
    fn lines_are_those_an_editor_shows() {
        let input = b"\xef\xbb\xbfa,b\r\n1,2\r\n\r\n\n3,\"x\ny\"\n\"\"\"q\"\"\",5\n6,7";
        for piece in [1, 2, 7, 1000] {
            let got = read_all(input, piece);
            let want: Vec<Got> = vec![
                Ok((1, fields(&["a", "b"]))),
                Ok((2, fields(&["1", "2"]))),
                Ok((5, fields(&["3", "x\ny"]))),
                Ok((7, fields(&["\"q\"", "5"]))),
                Ok((8, fields(&["6", "7"]))),
            ];
            assert_eq!(got, want, "pieces of {piece} bytes");
        }
    }

    #[test]
    fn a_record_of_another_width_is_an_error_and_reading_goes_on() {
        let got = read_all(b"a,b\n1\n2,3\n4,5,6\n", 3);
        assert_eq!(
            got,
            vec![
                Ok((1, fields(&["a", "b"]))),
                Err("2:1".into()),
                Ok((3, fields(&["2", "3"]))),
                Err("4:3".into()),
            ]
        );
    }

    #[test]
    fn a_lone_carriage_return_ends_a_record_as_in_the_csv_crate() {
        let got = read_all(b"a\r1\r2\n", 1000);
        let got: Vec<_> = got.into_iter().map(|r| r.unwrap().1).collect();
        assert_eq!(got, vec![fields(&["a"]), fields(&["1"]), fields(&["2"])]);
    }

    #[test]
    fn a_line_longer_than_the_buffer_is_read_whole() {
        let long = "9".repeat(3 * BUF);
        let input = format!("a,b\n{long},1\n2,\"{long}\"\n");
        let got = read_all(input.as_bytes(), BUF / 3);
        assert_eq!(
            got,
            vec![
                Ok((1, fields(&["a", "b"]))),
                Ok((2, fields(&[&long, "1"]))),
                Ok((3, fields(&["2", &long]))),
            ]
        );
    }

    /// The word-at-a-time split against a byte-at-a-time one, on lines of every length up to
    /// 40 made of digits, the three special bytes and the bytes that differ from them in one
    /// bit or by one (where a carry between bytes would show).
    #[test]
    fn lines_split_as_a_byte_at_a_time_does() {
        fn one_by_one(line: &[u8]) -> Option<Vec<usize>> {
            let mut ends = Vec::new();
            for (i, &b) in line.iter().enumerate() {
                match b {
                    b',' => ends.push(i),
                    b'"' | b'\r' => return None,
                    _ => {}
                }
            }
            ends.push(line.len());
            Some(ends)
        }
        let alphabet = [
            b',',
            b'"',
            b'\r',
            b'0',
            b'7',
            b'.',
            b'-',
            0,
            1,
            0x7f,
            0x80,
            0xff,
            0xac,
            0x2b,
            0x2d,
            0x2e,
            0x6c,
            0x22 ^ 0x80,
            0x21,
            0x23,
            0x0c,
            0x0e,
            0x8d,
        ];
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut rec = Record::default();
        for len in 0..=40 {
            for _ in 0..400 {
                let line: Vec<u8> = (0..len)
                    .map(|_| alphabet[(next() % alphabet.len() as u64) as usize])
                    .collect();
                let want = one_by_one(&line);
                let got = rec.set_plain(&line).then(|| rec.ends.clone());
                assert_eq!(got, want, "{line:?}");
                if got.is_some() {
                    assert_eq!(rec.bytes, line);
                }
            }
        }
    }

    #[test]
    fn plain_spans_keep_the_separators() {
        let mut rec = Record::default();
        assert!(rec.set_plain(b"t,,gx,7"));
        assert!(!Record::default().set_plain(b"t,\"gx\""));
        assert_eq!(rec.len(), 4);
        assert_eq!(rec.get(1), Some(&b""[..]));
        assert_eq!(rec.plain_span(0, 4), b"t,,gx,7");
        assert_eq!(rec.plain_span(1, 3), b",gx");
        assert_eq!(rec.get(4), None);
    }
}
