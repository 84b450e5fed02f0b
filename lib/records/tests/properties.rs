//! Property tests of the two parsers every recording passes through, the WitMotion frame
//! decoder (bytes from a serial line) and the record reader (CSV and NDJSON text), and of the
//! record stream's writer (what a program sets, copies, keeps or has finished).
//!
//! The seed is fixed, so a run is reproducible and CI sees the same cases as a developer; to
//! explore other cases, set `PROPTEST_RNG_SEED` (or raise `PROPTEST_CASES`). Failures are not
//! persisted to files: a failing case is printed, shrunk, with the seed that found it.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::io::Write;
use std::sync::{Arc, Mutex};

use gyrocal_records::wit::{ACCEL, FRAME_LEN, Frame, RATE, decode_pieces as decode, encode};
use gyrocal_records::{Cell, Format, RecordWriter, Stream, StreamOptions};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

fn config(cases: u32) -> Config {
    let seed = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x0067_7972_6f63_616c);
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(cases);
    Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..Config::default()
    }
}

// ---------------------------------------------------------------- the frame decoder

/// A frame of any kind; acceleration and rate frames carry a temperature word near 25 deg C,
/// as an instrument's do (the decoder uses its continuity).
fn frame() -> impl Strategy<Value = Frame> {
    (0x50u8..=0x54, any::<[i16; 4]>(), 2480i16..2520).prop_map(|(kind, mut words, temp)| {
        if matches!(kind, ACCEL | RATE) {
            words[3] = temp;
        }
        Frame { kind, words }
    })
}

/// What can happen to a frame on the line.
#[derive(Debug, Clone)]
enum Fault {
    None,
    /// One bit of one byte flipped.
    Flip(usize, u8),
    /// One byte lost.
    Drop(usize),
    /// Garbage inserted after the frame.
    Garbage(Vec<u8>),
}

fn fault() -> impl Strategy<Value = Fault> {
    prop_oneof![
        3 => Just(Fault::None),
        1 => (0..FRAME_LEN, 0u8..8).prop_map(|(i, b)| Fault::Flip(i, b)),
        1 => (0..FRAME_LEN).prop_map(Fault::Drop),
        1 => prop::collection::vec(any::<u8>(), 1..24).prop_map(Fault::Garbage),
    ]
}

/// The bytes of `frames` with `faults` applied, and which frames left the line intact.
fn line(frames: &[Frame], faults: &[Fault]) -> (Vec<u8>, Vec<bool>) {
    let mut bytes = Vec::new();
    let mut intact = Vec::new();
    for (f, fault) in frames.iter().zip(faults) {
        let mut b = encode(f.kind, f.words).to_vec();
        match fault {
            Fault::None => {}
            Fault::Flip(i, bit) => b[*i] ^= 1 << bit,
            Fault::Drop(i) => {
                b.remove(*i);
            }
            Fault::Garbage(_) => {}
        }
        intact.push(!matches!(fault, Fault::Flip(..) | Fault::Drop(_)));
        bytes.extend(b);
        if let Fault::Garbage(g) = fault {
            bytes.extend(g);
        }
    }
    (bytes, intact)
}

/// Faults kept apart: every damaged frame and every burst of garbage has at least two
/// untouched frames between it and the next, so no intact frame has damage on both sides.
fn isolated() -> impl Strategy<Value = (Vec<Frame>, Vec<Fault>)> {
    (2usize..40)
        .prop_flat_map(|n| {
            (
                prop::collection::vec(frame(), 3 * n),
                prop::collection::vec(fault(), n),
            )
        })
        .prop_map(|(frames, picked)| {
            let mut faults = vec![Fault::None; frames.len()];
            for (k, f) in picked.into_iter().enumerate() {
                faults[3 * k] = f;
            }
            (frames, faults)
        })
}

proptest! {
    #![proptest_config(config(10_000))]

    /// With isolated faults, every frame that comes out was sent, in the order sent, and every
    /// intact frame the decoder's rule promises comes out: all of them but a frame that damage
    /// follows and that is not an acceleration or rate frame after an earlier one taken, or whose
    /// checksum byte is 0x55 (it then reads exactly like a frame that lost a byte and swallowed
    /// the next header). A frame that lost only its header may come out whole, its header read
    /// from the checksum before it. (A chance frame in garbage would break this; the fixed seed
    /// makes the run repeatable.)
    #[test]
    fn isolated_faults_leave_every_intact_frame_and_nothing_else((frames, faults) in isolated(), piece in 1usize..64) {
        let (bytes, intact) = line(&frames, &faults);
        let mut required = Vec::with_capacity(frames.len());
        let mut temp_known = false;
        for k in 0..frames.len() {
            let f = frames[k];
            let damage_after = !matches!(faults[k], Fault::None)
                || faults.get(k + 1).is_some_and(|f| !matches!(f, Fault::None));
            let by_place = matches!(f.kind, ACCEL | RATE)
                && temp_known
                && encode(f.kind, f.words)[10] != 0x55;
            let r = intact[k] && (!damage_after || by_place);
            temp_known |= r && matches!(f.kind, ACCEL | RATE);
            required.push(r);
        }
        let (got, stats) = decode(&bytes, piece);
        prop_assert!(embeds_covering(&got, &frames, &required), "got {:?}", got);
        prop_assert_eq!(stats.frames as usize, got.len());
        prop_assert_eq!(stats.frames * FRAME_LEN as u64 + stats.skipped_bytes, bytes.len() as u64);
    }
}

/// Whether `got` is a subsequence of `sent` that includes every frame marked `required`.
fn embeds_covering(got: &[Frame], sent: &[Frame], required: &[bool]) -> bool {
    // ok[a][b]: got[a..] embeds in sent[b..] covering the required frames of sent[b..].
    let (n, m) = (got.len(), sent.len());
    let mut ok = vec![vec![false; m + 1]; n + 1];
    ok[n][m] = true;
    for b in (0..m).rev() {
        ok[n][b] = ok[n][b + 1] && !required[b];
    }
    for a in (0..n).rev() {
        for b in (0..m).rev() {
            ok[a][b] = (!required[b] && ok[a][b + 1]) || (got[a] == sent[b] && ok[a + 1][b + 1]);
        }
    }
    ok[0][0]
}

proptest! {
    #![proptest_config(config(3_000))]

    /// Any bytes at all, in any pieces: the same frames and counts as fed at once, every byte
    /// accounted for (taken in a frame or skipped), and never a panic.
    #[test]
    fn any_bytes_in_any_pieces_decode_alike(bytes in prop::collection::vec(any::<u8>(), 0..600), piece in 1usize..80) {
        let whole = decode(&bytes, bytes.len());
        let split = decode(&bytes, piece);
        prop_assert_eq!(&whole, &split);
        prop_assert_eq!(whole.1.frames * FRAME_LEN as u64 + whole.1.skipped_bytes, bytes.len() as u64);
    }

    /// Faults anywhere, even on neighbouring frames: what comes out is still frames that were
    /// sent, in the order they were sent (a subsequence), with the pieces not mattering.
    #[test]
    fn crowded_faults_never_reorder_and_split_alike(
        frames in prop::collection::vec(frame(), 1..60),
        faults in prop::collection::vec(fault(), 60),
        piece in 1usize..64,
    ) {
        let (bytes, _) = line(&frames, &faults);
        let (got, _) = decode(&bytes, bytes.len());
        prop_assert_eq!(&got, &decode(&bytes, piece).0);
        // A lost byte next to garbage can pass the 8-bit checksum (1 in 256), so the values
        // of neighbouring faults are not promised; the kinds and order of intact ones are.
        let mut rest = frames.iter();
        for g in got.iter().filter(|g| frames.contains(g)) {
            prop_assert!(rest.any(|f| f == g), "{:?} out of order", g);
        }
    }
}

// ---------------------------------------------------------------- the record reader

/// A byte sink that the test can read after the writer has gone.
#[derive(Clone, Default)]
struct Shared(Arc<Mutex<Vec<u8>>>);

impl Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Shared {
    fn text(&self) -> String {
        String::from_utf8(self.0.lock().unwrap().clone()).unwrap()
    }
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>().prop_filter("finite", |x| x.is_finite()),
        -1e3f64..1e3,
        Just(0.0),
        Just(-0.0),
        Just(f64::MIN_POSITIVE / 4.0),
        Just(f64::MAX),
    ]
}

fn table() -> impl Strategy<Value = (Vec<String>, Vec<Vec<f64>>)> {
    // At least one record: a header alone is refused as input (a foundation bad-input class).
    (1usize..6, 1usize..40).prop_flat_map(|(cols, rows)| {
        let names = (0..cols).map(|c| format!("c{c}")).collect::<Vec<_>>();
        (
            Just(names),
            prop::collection::vec(prop::collection::vec(finite(), cols), rows),
        )
    })
}

fn write_table(format: Format, names: &[String], rows: &[Vec<f64>]) -> String {
    let sink = Shared::default();
    let cols: Vec<&str> = names.iter().map(String::as_str).collect();
    let mut w = RecordWriter::new(format, &cols, Box::new(sink.clone()), false).unwrap();
    for r in rows {
        let cells: Vec<Cell> = r.iter().map(|v| Cell::Num(*v)).collect();
        w.write(&cells).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    sink.text()
}

/// A stream over `text` (named `<test>` in errors) writing into `sink`.
fn stream_over(text: &str, sink: &Shared) -> gyrocal_core::Result<Stream> {
    Stream::from_parts(
        "<test>".into(),
        Box::new(std::io::Cursor::new(text.as_bytes().to_vec())),
        Box::new(sink.clone()),
        false,
        &StreamOptions::default(),
    )
}

/// Reads every column of `text` as numbers, passing the records through; the values read, the
/// result, and what was written out.
fn read_table(text: &str, names: &[String]) -> (Vec<Vec<f64>>, gyrocal_core::Result<()>, String) {
    let sink = Shared::default();
    let mut got = Vec::new();
    let result = (|| {
        let mut s = stream_over(text, &sink)?;
        let cols = names
            .iter()
            .map(|n| s.input_col(n))
            .collect::<gyrocal_core::Result<Vec<_>>>()?;
        s.for_each(|row| {
            let v = cols
                .iter()
                .map(|c| row.f64(*c))
                .collect::<gyrocal_core::Result<Vec<_>>>()?;
            got.push(v);
            Ok(())
        })
        .map(|_| ())
    })();
    (got, result, sink.text())
}

/// Things that are not a number, each a class of bad input.
fn bad_cell() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(String::new()),
        Just("1.2.3".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-Infinity".to_string()),
        Just("1e999".to_string()),
        Just("0x1F".to_string()),
        "[a-zA-Z_]{1,8}",
        Just("\"1 2\"".to_string()),
    ]
}

proptest! {
    #![proptest_config(config(3_000))]

    /// Numbers written by the toolkit's writer read back to the same bits, in CSV and NDJSON.
    #[test]
    fn written_records_read_back_exactly((names, rows) in table(), ndjson in any::<bool>()) {
        let format = if ndjson { Format::Ndjson } else { Format::Csv };
        let text = write_table(format, &names, &rows);
        let (got, result, _) = read_table(&text, &names);
        prop_assert!(result.is_ok(), "{:?}\n{}", result, text);
        prop_assert_eq!(got.len(), rows.len());
        for (g, r) in got.iter().zip(&rows) {
            for (a, b) in g.iter().zip(r) {
                // -0 and 0 compare equal; everything else must be the same bits.
                prop_assert!(a.to_bits() == b.to_bits() || (*a == 0.0 && *b == 0.0), "{} read as {}", b, a);
            }
        }
    }

    /// Any text at all: the reader returns, with records or an error, and never panics.
    #[test]
    fn any_text_is_read_or_refused_without_a_panic(text in "\\PC{0,200}", lines in prop::collection::vec("[0-9eE+.,\" -]{0,12}", 0..8)) {
        let joined = format!("c0,c1\n{}\n{}", lines.join("\n"), text);
        let names = vec!["c0".to_string(), "c1".to_string()];
        let _ = read_table(&joined, &names);
        let _ = read_table(&text, &names);
    }
}

proptest! {
    #![proptest_config(config(10_000))]

    /// One bad cell in a CSV table: the error names its line (the header is line 1) and its
    /// column, and every record before it is written out, unchanged.
    #[test]
    fn a_bad_cell_is_named_and_the_records_before_it_are_kept(
        (names, rows) in table(),
        pick in any::<prop::sample::Index>(),
        col in any::<prop::sample::Index>(),
        bad in bad_cell(),
    ) {
        // An empty cell alone on its line makes a blank line, which CSV skips.
        prop_assume!(!(names.len() == 1 && bad.is_empty()));
        let text = write_table(Format::Csv, &names, &rows);
        let r = pick.index(rows.len());
        let c = col.index(names.len());
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        let mut cells: Vec<String> = lines[r + 1].split(',').map(String::from).collect();
        cells[c] = bad.clone();
        lines[r + 1] = cells.join(",");
        let spoiled = lines.join("\n") + "\n";
        let (got, result, out) = read_table(&spoiled, &names);
        let err = result.expect_err("a bad cell must be refused").to_string();
        let line_no = format!(":{}:", r + 2);
        prop_assert!(err.contains(&line_no), "{} lacks {}", err, line_no);
        prop_assert!(err.contains(&format!("\"{}\"", names[c])), "{} lacks the column {}", err, names[c]);
        prop_assert_eq!(got.len(), r);
        // What was written out is the header and the good records, as they came in.
        let kept: Vec<&str> = out.lines().collect();
        prop_assert_eq!(kept.len(), r + 1);
        for (k, l) in kept.iter().zip(text.lines()) {
            prop_assert_eq!(k, &l);
        }
    }
}

// ---------------------------------------------------------------- the CSV reader against the csv crate

/// CSV-like text: a header of 1 to 4 columns, then pieces that exercise both ways a line is
/// read (plain lines, split at commas; and quotes, doubled quotes, line ends inside quotes, CR
/// alone and CRLF, through csv_core), with blank lines, short rows and long rows.
fn csv_text() -> impl Strategy<Value = String> {
    let piece = prop_oneof![
        6 => "[0-9a. -]{0,5}",
        3 => Just(",".to_string()),
        2 => Just("\n".to_string()),
        1 => Just("\r\n".to_string()),
        1 => Just("\r".to_string()),
        1 => Just("\"".to_string()),
        1 => Just("\"\"".to_string()),
    ];
    (
        1usize..5,
        any::<bool>(),
        any::<bool>(),
        prop::collection::vec(piece, 0..80),
    )
        .prop_map(|(cols, bom, crlf, pieces)| {
            let names: Vec<String> = (0..cols).map(|c| format!("c{c}")).collect();
            format!(
                "{}{}{}{}",
                if bom { "\u{feff}" } else { "" },
                names.join(","),
                if crlf { "\r\n" } else { "\n" },
                pieces.concat()
            )
        })
}

/// The line a record starts on, from the csv crate's byte position of where it began reading
/// that record: past the line ends it skips first, counting from line 1.
fn start_line(text: &[u8], byte: u64) -> u64 {
    let mut at = byte as usize;
    while at < text.len() && matches!(text[at], b'\r' | b'\n') {
        at += 1;
    }
    line_of(text, at)
}

/// The line of byte `at`, counting LF, CRLF and a lone CR as one line end each (what an
/// editor shows, and what the csv crate takes as record ends).
fn line_of(text: &[u8], at: usize) -> u64 {
    let lone_cr = (0..at).filter(|&i| text[i] == b'\r' && text.get(i + 1) != Some(&b'\n'));
    1 + text[..at].iter().filter(|&&b| b == b'\n').count() as u64 + lone_cr.count() as u64
}

/// The line of the first quoted field that RFC 4180 does not allow: text after its closing
/// quote, or no closing quote before the end. The csv crate reads both (the first as if the
/// text were inside the quotes, the second by taking the rest of the input into the field);
/// the toolkit refuses them. Written apart from the reader's own check, as a field-by-field
/// parse, to be its oracle.
fn first_quote_violation(text: &[u8]) -> Option<u64> {
    let mut i = 0;
    while i < text.len() {
        // At the start of a field.
        if text[i] == b'"' {
            let start = line_of(text, i);
            i += 1;
            loop {
                match text.get(i) {
                    None => return Some(start),
                    Some(b'"') if text.get(i + 1) == Some(&b'"') => i += 2,
                    Some(b'"') => {
                        i += 1;
                        break;
                    }
                    Some(_) => i += 1,
                }
            }
            match text.get(i) {
                None | Some(b',' | b'\r' | b'\n') => {}
                Some(_) => return Some(start),
            }
        } else {
            while i < text.len() && !matches!(text[i], b',' | b'\r' | b'\n') {
                i += 1;
            }
        }
        // Past the separator or line end that ended the field (a line end may be followed by
        // blank lines: each starts a field that is empty).
        i += 1;
    }
    None
}

proptest! {
    #![proptest_config(config(10_000))]

    /// The toolkit's CSV reader splits plain lines itself and gives the others to csv_core; on
    /// any text it must read the same header, the same records and the same field-count error
    /// as the csv crate (the programs' reader until now, and the benchmark's baseline), and
    /// name for each record the line it starts on.
    #[test]
    fn the_csv_reader_reads_any_text_as_the_csv_crate_does(text in csv_text()) {
        // The csv crate's reading: the records up to the first error, with their start lines.
        let mut want = Vec::new();
        let mut want_err = None;
        let mut rdr = csv::ReaderBuilder::new().from_reader(text.as_bytes());
        let header = rdr.byte_headers().unwrap().clone();
        let mut rec = csv::ByteRecord::new();
        loop {
            match rdr.read_byte_record(&mut rec) {
                Ok(true) => want.push((
                    start_line(text.as_bytes(), rec.position().unwrap().byte()),
                    rec.iter().map(<[u8]>::to_vec).collect::<Vec<_>>(),
                )),
                Ok(false) => break,
                Err(e) => {
                    let pos = e.position().unwrap().byte();
                    want_err = Some(start_line(text.as_bytes(), pos));
                    break;
                }
            }
        }

        // The toolkit's: records passed through unchanged, read back with the csv crate.
        let violation = first_quote_violation(text.as_bytes());
        let sink = Shared::default();
        let mut lines = Vec::new();
        let mut names = Vec::new();
        let result = (|| {
            let mut s = stream_over(&text, &sink)?;
            names = s.input_columns().to_vec();
            s.for_each(|row| {
                lines.push(row.line());
                Ok(())
            })
            .map(|_| ())
        })();
        if !names.is_empty() {
            let names: Vec<&[u8]> = names.iter().map(|c| c.as_bytes()).collect();
            prop_assert_eq!(names, header.iter().collect::<Vec<_>>());
        }
        let out = sink.0.lock().unwrap().clone();
        let mut back = csv::ReaderBuilder::new().flexible(true).from_reader(&out[..]);
        let got: Vec<Vec<Vec<u8>>> = back
            .byte_records()
            .map(|r| r.unwrap().iter().map(<[u8]>::to_vec).collect())
            .collect();
        // A width error on an earlier line comes first; one on the same record as the bad
        // quote may be reported either way (the toolkit names the quote).
        if let Some(line) = violation {
            // Refused at the field's line; what came before is what the csv crate reads.
            let e = result.as_ref().expect_err("a bad quote is an error").to_string();
            let quote = e.contains(&format!("<test>:{line}: ")) && e.contains("quote");
            let width = want_err.is_some_and(|w| w <= line && e.contains(&format!("<test>:{w}: ")) && e.contains("field(s)"));
            prop_assert!(quote || width, "{} in {:?}", e, text);
            prop_assert!(got.len() <= want.len());
            for (g, (_, fields)) in got.iter().zip(&want) {
                prop_assert_eq!(g, fields, "{:?}", text);
            }
            return Ok(());
        }
        prop_assert_eq!(got.len(), want.len(), "records of {:?}: {:?}", text, result);
        for (i, ((line, fields), g)) in want.iter().zip(&got).enumerate() {
            prop_assert_eq!(g, fields, "record {} of {:?}", i, text);
            prop_assert_eq!(lines[i], *line, "line of record {} of {:?}", i, text);
        }
        match (want_err, result) {
            (Some(line), Err(e)) => {
                let e = e.to_string();
                prop_assert!(e.contains(&format!("<test>:{line}: ")) && e.contains("field(s)"), "{} in {:?}", e, text);
            }
            (None, Ok(())) => prop_assert!(!want.is_empty()),
            // A header alone is refused ("no records"), as the contract says.
            (None, Err(e)) => prop_assert!(want.is_empty(), "{} in {:?}", e, text),
            (Some(line), Ok(())) => prop_assert!(false, "no error at line {} of {:?}", line, text),
        }
    }
}

/// What a program does with one output column of a record.
#[derive(Debug, Clone, Copy)]
enum Action {
    /// Nothing: an input field passes through, an appended column stays empty.
    Keep,
    /// A number from the input (input column `c % inputs`, plus `c`).
    Set,
    /// A number that is not finite, written as an empty field.
    SetNan,
    /// `Set` on even records, `Keep` on odd ones (a slot left from one record must not leak
    /// into the next).
    SetEven,
    /// Input column `j`'s text.
    Copy(usize),
    /// A number the shared finisher derives: twice the first `Set` column, or 7.
    Finish,
}

fn plan() -> impl Strategy<Value = (usize, Vec<Action>)> {
    // Up to 5 input and 12 appended columns: runs of numbers longer than the writer's group
    // of 8, between kept and copied fields.
    (1usize..6, 0usize..13).prop_flat_map(|(inputs, appended)| {
        let action = prop_oneof![
            1 => Just(Action::Keep),
            3 => Just(Action::Set),
            1 => Just(Action::SetNan),
            1 => Just(Action::SetEven),
            1 => (0..inputs).prop_map(Action::Copy),
            1 => Just(Action::Finish),
        ];
        (
            Just(inputs),
            prop::collection::vec(action, inputs + appended),
        )
    })
}

proptest! {
    #![proptest_config(config(2_000))]

    /// Whatever a program sets, copies, keeps or has finished, each field comes out as it
    /// should, read back with the csv crate: kept and copied fields as the input's text,
    /// numbers to the same bits, non-finite numbers empty.
    #[test]
    fn set_copied_kept_and_finished_fields_come_out_as_set(
        (inputs, actions) in plan(),
        rows in prop::collection::vec(prop::collection::vec(finite(), 5), 1..30),
        long in prop::bool::weighted(0.125),
    ) {
        let names: Vec<String> = (0..inputs).map(|c| format!("c{c}")).collect();
        // A long table (the rows over and over) spans more than two batches of 512 records, so
        // that the writer's buffers come back to the reader and are used again.
        let n = if long { 1100 } else { rows.len() };
        let rows: Vec<Vec<f64>> = rows.iter().cycle().take(n).map(|r| r[..inputs].to_vec()).collect();
        let text = write_table(Format::Csv, &names, &rows);
        let input: Vec<Vec<String>> = csv::Reader::from_reader(text.as_bytes())
            .records()
            .map(|r| r.unwrap().iter().map(String::from).collect())
            .collect();
        let number = |r: usize, c: usize| rows[r][c % inputs] + c as f64;
        let first_set = actions.iter().position(|a| matches!(a, Action::Set));

        let sink = Shared::default();
        let mut s = stream_over(&text, &sink).unwrap();
        let ins: Vec<_> = names.iter().map(|n| s.input_col(n).unwrap()).collect();
        let cols: Vec<_> = (0..actions.len())
            .map(|c| if c < inputs { ins[c] } else { s.output_col(&format!("a{c}")) })
            .collect();
        let finished: Vec<_> = actions
            .iter()
            .zip(&cols)
            .filter(|(a, _)| matches!(a, Action::Finish))
            .map(|(_, c)| *c)
            .collect();
        let from = first_set.map(|c| cols[c]);
        s.share_finish(move |f| {
            let v = from.and_then(|c| f.get(c)).map_or(7.0, |v| 2.0 * v);
            for c in &finished {
                f.set(*c, v);
            }
        });
        let mut r = 0;
        let result = s.for_each(|row| {
            let values: Vec<f64> = ins.iter().map(|c| row.f64(*c)).collect::<gyrocal_core::Result<_>>()?;
            for (c, a) in actions.iter().enumerate() {
                match a {
                    Action::Set => row.set(cols[c], values[c % inputs] + c as f64),
                    Action::SetNan => row.set(cols[c], f64::NAN),
                    Action::SetEven if r % 2 == 0 => row.set(cols[c], values[c % inputs] + c as f64),
                    Action::Copy(j) => row.copy(cols[c], ins[*j]),
                    Action::Keep | Action::Finish | Action::SetEven => {}
                }
            }
            r += 1;
            Ok(())
        });
        // A value that is not finite is never written as an empty field: the
        // first record that sets one is an error naming its line and the column, and nothing
        // of it is written.
        if let Some(c) = actions.iter().position(|a| matches!(a, Action::SetNan)) {
            let e = result.expect_err("a NaN result is an error").to_string();
            prop_assert!(
                e.starts_with(&format!("<test>:2: column \"{}\": the result is not a finite number (NaN)", s.input_columns().get(c).cloned().unwrap_or(format!("a{c}")))),
                "{}", e
            );
            prop_assert_eq!(sink.text().lines().count(), 1, "the header only");
            return Ok(());
        }
        result.unwrap();
        prop_assert_eq!(r, rows.len());

        let out = sink.text();
        let got: Vec<csv::StringRecord> = csv::Reader::from_reader(out.as_bytes())
            .records()
            .map(|r| r.unwrap())
            .collect();
        prop_assert_eq!(got.len(), rows.len(), "{}", out);
        for (r, rec) in got.iter().enumerate() {
            prop_assert_eq!(rec.len(), actions.len(), "{}", out);
            for (c, a) in actions.iter().enumerate() {
                let field = &rec[c];
                // Twice a number near f64::MAX is not finite: empty, as written.
                let same_number = |want: f64| match field.parse::<f64>() {
                    Ok(v) => v.to_bits() == want.to_bits() || (v == 0.0 && want == 0.0),
                    Err(_) => field.is_empty() && !want.is_finite(),
                };
                let a = match a {
                    Action::SetEven if r % 2 == 0 => &Action::Set,
                    Action::SetEven => &Action::Keep,
                    a => a,
                };
                let ok = match a {
                    Action::Keep if c < inputs => field == input[r][c],
                    Action::Keep | Action::SetEven => field.is_empty(),
                    Action::SetNan => unreachable!("returned above"),
                    Action::Copy(j) => field == input[r][*j],
                    Action::Set => same_number(number(r, c)),
                    Action::Finish => same_number(first_set.map_or(7.0, |s| 2.0 * number(r, s))),
                };
                prop_assert!(ok, "row {}, column {} ({:?}): {:?} in\n{}", r, c, a, field, out);
            }
        }
    }
}

// ---------------------------------------------------------------- one byte replaced

/// A valid recording as gyro-apply reads it: `t gx gy gz` and a text column that passes
/// through, `rows` records, in CSV or NDJSON.
fn valid_recording(rows: usize, ndjson: bool) -> Vec<u8> {
    let mut s = String::new();
    if !ndjson {
        s += "t,gx,gy,gz,note\n";
    }
    for k in 0..rows {
        let (t, g) = (k as f64 * 0.01, [k as f64 * 0.5 - 3.0, 17.25, -(k as f64)]);
        if ndjson {
            s += &format!(
                "{{\"t\":{t},\"gx\":{},\"gy\":{},\"gz\":{},\"note\":\"run-{k}\"}}\n",
                g[0], g[1], g[2]
            );
        } else {
            s += &format!("{t},{},{},{},run-{k}\n", g[0], g[1], g[2]);
        }
    }
    s.into_bytes()
}

/// gyro-apply's step (a scale of every rate, the other columns through) over `input`: the
/// records written, or the error. On a worker thread with a deadline, so that a hang fails
/// the test instead of stopping it.
fn apply_like(
    input: Vec<u8>,
    output: Option<Format>,
) -> Result<(usize, gyrocal_core::Result<()>), String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let sink = Shared::default();
        let opts = StreamOptions {
            output,
            ..Default::default()
        };
        let result = (|| {
            let mut s = Stream::from_parts(
                "<test>".into(),
                Box::new(std::io::Cursor::new(input)),
                Box::new(sink.clone()),
                false,
                &opts,
            )?;
            let g = [s.input_col("gx")?, s.input_col("gy")?, s.input_col("gz")?];
            s.input_col("t")?;
            let format = s.output_format();
            s.for_each(|row| {
                for c in g {
                    let v = row.f64(c)?;
                    row.set(c, v * 0.0175);
                }
                Ok(())
            })?;
            Ok(format)
        })();
        let out = sink.0.lock().unwrap().clone();
        let written = match &result {
            Ok(Format::Ndjson) => out.iter().filter(|&&b| b == b'\n').count(),
            _ => csv::ReaderBuilder::new()
                .flexible(true)
                .from_reader(&out[..])
                .byte_records()
                .filter(Result::is_ok)
                .count(),
        };
        let _ = tx.send((written, result.map(|_| ())));
    });
    rx.recv_timeout(std::time::Duration::from_secs(10))
        .map_err(|_| "no answer within 10 s: a hang".to_string())
}

proptest! {
    #![proptest_config(config(10_000))]

    /// One byte of a valid CSV or NDJSON recording replaced by any byte (a cable's
    /// flipped bit, a stray keystroke) is either harmless, and every record comes out, or an
    /// error; never exit 0 with records lost, never a panic or a hang (each case has 10 s;
    /// one takes well under a millisecond).
    #[test]
    fn one_byte_replaced_never_loses_records_silently(
        rows in 1usize..40,
        ndjson in any::<bool>(),
        to_csv in any::<bool>(),
        at in any::<prop::sample::Index>(),
        // Any byte, and half the time one that means something to CSV or JSON (a random
        // byte is a quote once in 256, too rarely to meet every way a quote can fall).
        byte in prop_oneof![any::<u8>(), prop::sample::select(b"\",\n\r{}[]:\\ -.e0".to_vec())],
    ) {
        let mut input = valid_recording(rows, ndjson);
        let i = at.index(input.len());
        input[i] = byte;
        let output = (ndjson && to_csv).then_some(Format::Csv);
        let text = String::from_utf8_lossy(&input).into_owned();
        let (written, result) = apply_like(input, output).map_err(TestCaseError::fail)?;
        if result.is_ok() {
            prop_assert_eq!(written, rows, "exit 0 with {} of {} records out of {:?}", written, rows, text);
        }
    }
}
