//! Reading a static recording into one column per axis.
//!
//! A CSV file is read by polars' multi-threaded reader, in pieces, only the four needed
//! columns. polars is more lenient than the contract (it takes ragged rows, a column named
//! twice, quotes its own way), so a piece goes to it only when it is plain: no quote, no lone
//! carriage return, no blank line, every line as wide as a header whose names are all
//! different. Anything else, and columns that do not come out complete and finite, sends the
//! file to the toolkit's record reader, which reads it by the one set of rules every program
//! uses and whose error names the line and the column. For a file of more than one piece whose sampling is irregular, the median
//! interval is that of the first piece (about 200,000 samples).
//! Stdin and NDJSON are read record by record.

use std::io::{BufRead, BufReader, Cursor, Read};
use std::path::Path;
use std::sync::Arc;

use gyrocal::{Error, Result};
use gyrocal_cli as cli;
use gyrocal_records::{Stream, StreamOptions};
use polars::prelude::*;

pub struct Data {
    pub source: String,
    /// One column per axis asked for, in that order.
    pub axes: Vec<Vec<f64>>,
    /// The median sampling interval of `t`, if it has one.
    pub tau0: Option<f64>,
}

/// Reads the columns `axes` (and `t`) of the recording at `path` (`None` or `-`: stdin). The
/// file is opened once: a regular file may be read again from its start (the fast path, then
/// the record reader if the fast path declines it), anything else (a FIFO, `<(command)`) is
/// read once, by the record reader.
pub fn read(path: Option<&Path>, axes: &[&'static str]) -> Result<Data> {
    let Some(p) = path.filter(|p| *p != Path::new("-")) else {
        return read_records("<stdin>".into(), Box::new(std::io::stdin()), axes);
    };
    let place = p.display().to_string();
    let mut f = gyrocal::error::open_named_file(p)?;
    let regular = f.metadata().is_ok_and(|m| m.is_file());
    if !regular {
        return read_records(place, Box::new(f), axes);
    }
    let rewind =
        |f: &mut std::fs::File| std::io::Seek::rewind(f).map_err(|e| Error::io(place.clone(), e));
    let size = f.metadata().map_or(0, |m| m.len());
    let bar = (size >= cli::PROGRESS_MIN_BYTES)
        .then(|| cli::Progress::new(size, "bytes"))
        .flatten();
    if is_csv(&mut f, &place)? {
        rewind(&mut f)?;
        if let Some(d) = read_polars(&f, &place, bar.as_ref(), axes) {
            return Ok(d);
        }
    }
    rewind(&mut f)?;
    match bar {
        Some(bar) => read_records(
            place,
            Box::new(gyrocal_records::Progressed::new(
                f,
                Box::new(move |n| bar.set(n)),
            )),
            axes,
        ),
        None => read_records(place, Box::new(f), axes),
    }
}

fn is_csv(f: &mut std::fs::File, place: &str) -> Result<bool> {
    let mut head = [0u8; 256];
    let n = f.read(&mut head).map_err(|e| Error::io(place, e))?;
    Ok(head[..n]
        .iter()
        .find(|b| !b.is_ascii_whitespace())
        .is_some_and(|&b| b != b'{'))
}

/// Bytes of the file parsed at a time. Big enough that polars' threads share each piece well,
/// small against the samples kept (8 bytes an axis): 10 M samples of three axes are 240 MB, a
/// piece is 8 MiB.
const PIECE: usize = 8 << 20;

/// The fast path; `None` sends the caller to the record reader (which explains any problem).
///
/// The file is read in pieces of whole lines, each parsed by polars with the header line in
/// front, and only the axes asked for are kept, so that memory stays near 8 bytes an axis a
/// sample (a memory-mapped whole-file read held the file's pages and every column at once).
fn read_polars(
    file: &std::fs::File,
    place: &str,
    bar: Option<&cli::Progress>,
    names: &[&'static str],
) -> Option<Data> {
    let size = file.metadata().ok()?.len();
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let mut header = Vec::new();
    reader.read_until(b'\n', &mut header).ok()?;
    if !header.ends_with(b"\n") {
        return None;
    }
    let width = plain_header(&header)?;
    let mut axes: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut times = Times::default();
    let mut carry: Vec<u8> = Vec::new();
    let mut done = header.len() as u64;
    loop {
        let mut buf = Vec::with_capacity(header.len() + carry.len() + PIECE);
        buf.extend_from_slice(&header);
        buf.append(&mut carry);
        let start = buf.len();
        let eof = (&mut reader)
            .take(PIECE as u64)
            .read_to_end(&mut buf)
            .ok()?
            < PIECE;
        done += (buf.len() - start) as u64;
        if let Some(bar) = bar {
            bar.set(done);
        }
        if !eof {
            // Whole lines only; the rest goes in front of the next piece.
            let cut = buf[start..].iter().rposition(|&b| b == b'\n')? + start + 1;
            carry = buf[cut..].to_vec();
            buf.truncate(cut);
        }
        let body = buf.len() - header.len();
        if !plain_lines(&buf[header.len()..], width) {
            return None;
        }
        if body > 0 {
            let cols = parse_piece(buf, names)?;
            if axes[0].is_empty() {
                // One more than the samples: the phase made from them in place is one longer.
                let rows = cols[0].len() as u64;
                let estimate = (size * rows / body as u64 + 1) as usize;
                for a in &mut axes {
                    a.reserve_exact(estimate + estimate / 50 + 1);
                }
            }
            times.push(&cols[0]);
            for (a, c) in axes.iter_mut().zip(&cols[1..]) {
                a.extend_from_slice(c);
            }
        }
        if eof {
            break;
        }
    }
    Some(Data {
        source: place.to_string(),
        axes,
        tau0: times.interval(),
    })
}

/// The field count of a header line that polars reads as the record reader does: no quote, no
/// carriage return but a CRLF's, no byte-order mark, every name once.
fn plain_header(line: &[u8]) -> Option<usize> {
    let line = line.strip_suffix(b"\n")?;
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if line.starts_with(b"\xef\xbb\xbf") || memchr::memchr2(b'"', b'\r', line).is_some() {
        return None;
    }
    let names: Vec<&[u8]> = line.split(|&b| b == b',').collect();
    let mut sorted = names.clone();
    sorted.sort_unstable();
    sorted.dedup();
    (sorted.len() == names.len()).then_some(names.len())
}

/// Whether every line of `body` (whole lines) is a plain record of `width` fields: no quote,
/// no carriage return but a CRLF's, not blank. The separators, line ends and quotes are found
/// with memchr's vectorised search, a few steps a line: a byte-by-byte loop cost as much as
/// polars' parse of the piece.
fn plain_lines(body: &[u8], width: usize) -> bool {
    if memchr::memchr(b'\r', body).is_some() {
        // CRLF files (and anything with a lone CR) take the byte-by-byte way.
        return plain_lines_bytewise(body, width);
    }
    let want = width - 1;
    let (mut commas, mut line_start) = (0usize, 0usize);
    for i in memchr::memchr3_iter(b',', b'\n', b'"', body) {
        match body[i] {
            b',' => commas += 1,
            b'\n' => {
                if i == line_start || commas != want {
                    return false;
                }
                (commas, line_start) = (0, i + 1);
            }
            _ => return false,
        }
    }
    // The last line of the file may lack its line end.
    line_start == body.len() || commas == want
}

/// [`plain_lines`] one byte at a time, for bodies with carriage returns.
fn plain_lines_bytewise(body: &[u8], width: usize) -> bool {
    let want = width - 1;
    let (mut commas, mut len, mut cr) = (0usize, 0usize, false);
    for &b in body {
        if cr && b != b'\n' {
            return false;
        }
        match b {
            b'\n' => {
                if len == 0 || commas != want {
                    return false;
                }
                (commas, len, cr) = (0, 0, false);
            }
            b'\r' => cr = true,
            b'"' => return false,
            b',' => {
                commas += 1;
                len += 1;
            }
            _ => len += 1,
        }
    }
    !cr && (len == 0 && commas == 0 || commas == want)
}

/// `t` and the columns `axes` of one piece (the header line and whole records), or `None` if a
/// value is missing, malformed or not finite.
fn parse_piece(buf: Vec<u8>, axes: &[&str]) -> Option<Vec<Vec<f64>>> {
    let names: Arc<[PlSmallStr]> = std::iter::once("t")
        .chain(axes.iter().copied())
        .map(PlSmallStr::from)
        .collect();
    let mut df = CsvReadOptions::default()
        .with_has_header(true)
        .with_columns(Some(names))
        .into_reader_with_file_handle(Cursor::new(buf))
        .finish()
        .ok()?;
    let take = |name: &str| -> Option<Vec<f64>> {
        let col = df.drop_in_place(name).ok()?;
        let col = col.cast(&DataType::Float64).ok()?;
        let ca = col.f64().ok()?;
        if ca.null_count() > 0 {
            return None;
        }
        let mut v = Vec::with_capacity(ca.len());
        for arr in ca.downcast_iter() {
            v.extend_from_slice(arr.values().as_slice());
        }
        v.iter().all(|x| x.is_finite()).then_some(v)
    };
    std::iter::once("t")
        .chain(axes.iter().copied())
        .map(take)
        .collect()
}

/// The sampling interval: the median interval of `t` (`events::median_interval`), refined to
/// the span over the count when every interval is within 1 % of it. Epoch times carry about
/// 2e-7 s of rounding each, so a single interval is a poor measure of a 5 ms period; the span
/// of a whole regular recording is not. Gathered piece by piece: the median is that of the
/// first piece, the regularity test runs over every interval of the file.
#[derive(Default)]
struct Times {
    first: Option<f64>,
    last: Option<f64>,
    count: usize,
    median: Option<f64>,
    regular: bool,
}

impl Times {
    fn push(&mut self, t: &[f64]) {
        let (Some(&a), Some(&b)) = (t.first(), t.last()) else {
            return;
        };
        if self.median.is_none() {
            self.median = gyrocal::events::median_interval(t);
            self.regular = true;
        }
        if let Some(m) = self.median {
            let within = |d: f64| (d / m - 1.0).abs() < 0.01;
            self.regular = self.regular
                && self.last.is_none_or(|l| within(a - l))
                && t.windows(2).all(|w| within(w[1] - w[0]));
        }
        self.first.get_or_insert(a);
        self.last = Some(b);
        self.count += t.len();
    }

    fn interval(&self) -> Option<f64> {
        let m = self.median?;
        Some(match (self.regular, self.first, self.last) {
            (true, Some(a), Some(b)) if self.count > 1 => (b - a) / (self.count - 1) as f64,
            _ => m,
        })
    }
}

/// The most columns a recording is read for: the gyro's and the accelerometer's.
const MAX_AXES: usize = 6;

fn read_records(place: String, input: Box<dyn Read>, names: &[&'static str]) -> Result<Data> {
    debug_assert!(names.len() <= MAX_AXES);
    let mut s = Stream::from_parts(
        place,
        input,
        Box::new(std::io::sink()),
        false,
        &StreamOptions::default(),
    )?;
    let t_col = s.input_col("t")?;
    let cols = names
        .iter()
        .map(|n| s.input_col(n))
        .collect::<Result<Vec<_>>>()?;
    let mut t = Vec::new();
    let mut axes: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    s.read_each(|row| {
        // Every value of the row is read (and checked) before any is kept.
        let time = row.f64(t_col)?;
        let mut values = [0.0; MAX_AXES];
        for (v, &c) in values.iter_mut().zip(&cols) {
            *v = row.f64(c)?;
        }
        t.push(time);
        for (a, v) in axes.iter_mut().zip(values) {
            a.push(v);
        }
        Ok(())
    })?;
    let mut times = Times::default();
    times.push(&t);
    Ok(Data {
        source: s.place().to_string(),
        tau0: times.interval(),
        axes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_pieces_are_told_from_the_others_with_and_without_carriage_returns() {
        for (body, want) in [
            ("1,2,3,4\n5,6,7,8\n", true),
            ("1,2,3,4\n5,6,7,8", true),
            ("", true),
            ("1,2,3,4\n\n5,6,7,8\n", false),
            ("1,2,3\n5,6,7,8\n", false),
            ("1,2,3,4,5\n", false),
            ("1,\"2\",3,4\n", false),
            ("1,2,3,4\n5,6,7", false),
        ] {
            assert_eq!(plain_lines(body.as_bytes(), 4), want, "{body:?}");
            let crlf = body.replace('\n', "\r\n");
            assert_eq!(plain_lines(crlf.as_bytes(), 4), want, "{crlf:?}");
        }
        assert!(!plain_lines(b"1,2,3,4\r5,6,7,8\n", 4), "a lone CR");
        assert!(!plain_lines(b"1,2,3,4\r", 4), "a CR at the end");
    }
}
