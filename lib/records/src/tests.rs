//! Tests of the record stream across its modules.

use std::io::{self, Write};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use gyrocal_core::Result;

use crate::csv_write::*;
use crate::row::*;
use crate::writer::BATCH_ROWS;
use crate::*;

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

/// What `out` received against `expected`, line by line (the first that differs named).
fn assert_same_lines(out: &Shared, expected: &str) {
    let got = String::from_utf8(out.0.lock().unwrap().clone()).unwrap();
    for (k, (g, e)) in got.lines().zip(expected.lines()).enumerate() {
        assert_eq!(g, e, "line {}", k + 1);
    }
    assert_eq!(got.lines().count(), expected.lines().count());
}

/// A stream over `input` in memory, writing to `sink`.
fn stream_over(
    input: &str,
    sink: impl Write + Send + 'static,
    opts: &StreamOptions,
) -> Result<Stream> {
    Stream::from_parts(
        "<stdin>".into(),
        Box::new(io::Cursor::new(input.to_string())),
        Box::new(sink),
        false,
        opts,
    )
}

/// Doubles `gx` and appends `n`, the line number; returns (stdout, result).
fn double_gx(input: &str, opts: StreamOptions) -> (String, Result<Summary>) {
    let out = Shared::default();
    let r = stream_over(input, out.clone(), &opts).and_then(|mut s| {
        let gx = s.input_col("gx")?;
        let n = s.output_col("n");
        s.for_each(|row| {
            let v = row.f64(gx)?;
            row.set(gx, v * 2.0);
            row.set(n, row.line() as f64);
            Ok(())
        })
    });
    let text = String::from_utf8(out.0.lock().unwrap().clone()).expect("the writer writes UTF-8");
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
fn a_long_line_is_an_error_at_its_line() {
    let long = "7".repeat(crate::MAX_LINE + 10);
    let quoted = format!("\"{}\"", "7".repeat(crate::MAX_LINE + 10));
    // (input, the line named, the lines written before it: a CSV header and one record, or
    // one NDJSON record).
    for (input, line, written) in [
        (format!("t,gx\n0,1\n1,{long}\n2,3\n"), 3, 2),
        (format!("t,gx\n0,1\n1,{long}"), 3, 2),
        (format!("t,gx\n0,1\n1,{quoted}\n"), 3, 2),
        (format!("t,{long}\n0,1\n"), 1, 0),
        (format!("{{\"t\":0,\"gx\":1}}\n{{\"t\":{long}}}\n"), 2, 1),
    ] {
        let opts = StreamOptions {
            skip_bad: true,
            ..Default::default()
        };
        let (out, r) = double_gx(&input, opts);
        let e = r.expect_err("a line over the limit");
        assert!(
            e.to_string()
                .starts_with(&format!("<stdin>:{line}: a line of more than 1 MiB")),
            "{e}"
        );
        // The record before it is written; the error is not one a skip passes over.
        assert_eq!(out.lines().count(), written, "{out}");
    }
    // A line just under the limit is a record like any other.
    let near = "7".repeat(crate::MAX_LINE - 10);
    let (_, r) = double_gx(
        &format!("t,gx,note\n0,1,{near}\n"),
        StreamOptions::default(),
    );
    assert!(r.is_ok(), "{r:?}");
}

#[test]
fn a_utf16_input_is_named() {
    let text: Vec<u8> = "t,gx\n0,1\n"
        .encode_utf16()
        .flat_map(|u| u.to_le_bytes())
        .collect();
    for input in [[&[0xff, 0xfe][..], &text].concat(), text.clone()] {
        let r = Stream::from_parts(
            "<stdin>".into(),
            Box::new(std::io::Cursor::new(input)),
            Box::new(std::io::sink()),
            false,
            &StreamOptions::default(),
        );
        let e = r.expect_err("UTF-16");
        assert!(e.to_string().contains("UTF-16"), "{e}");
    }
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
            push_short(&mut buf, &text.as_bytes()[..n]);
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
    let mut w = RecordWriter::new(Format::Csv, &["a", "b"], Box::new(out.clone()), false).unwrap();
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
    let mut s = stream_over(input, out.clone(), &StreamOptions::default()).unwrap();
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

/// A stream over `input` whose output is [`Slow`], and the output to read back.
fn slow_stream(input: String) -> (Stream, Shared) {
    let out = Shared::default();
    let s = stream_over(&input, Slow(out.clone()), &StreamOptions::default()).unwrap();
    (s, out)
}

#[test]
fn a_shared_finisher_completes_every_record_once_on_either_thread() {
    // 20,000 records, about 40 batches. The first batches find the channel to the writer
    // free, so the writer finishes them. The sink then sleeps at every 64 KiB write, the
    // channel fills, and the reading thread must finish and render batches itself: the
    // output compared below is then partly the reading thread's rendering.
    use std::fmt::Write as _;
    use std::sync::atomic::AtomicUsize;
    let n = 20_000;
    let mut input = String::from("a,b\n");
    let mut expected = String::from("a,b,x,y,none\n");
    for i in 0..n {
        writeln!(input, "{i},{}", 3 * i).unwrap();
        writeln!(expected, "{i},{},{}.0,{}.0,", 3 * i, 4 * i, 8 * i).unwrap();
    }
    let (mut s, out) = slow_stream(input);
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

#[test]
fn a_repeated_number_is_written_as_if_formatted_anew() {
    // Runs of three equal values, among them the two zeros (equal as numbers, not as bits:
    // "-0.0" and "0.0"), the largest and a subnormal magnitude, in two columns of which one
    // repeats where the other does not. The sink is slow, so both threads write (each with a
    // cache of its own), and runs cross batches. Each expected field is a fresh formatter's
    // text of the value set, so the last-value cache must change nothing.
    use std::fmt::Write as _;
    let values = [0.1, -0.0, 0.0, 1e300, 2.5e-320, 123_456.789, -0.0];
    let n = 6_000;
    let mut input = String::from("i,v\n");
    let mut expected = String::from("i,v,w\n");
    let mut fresh = zmij::Buffer::new();
    for i in 0..n {
        let v = values[(i / 3) % values.len()];
        let w = values[i % values.len()];
        writeln!(input, "{i},{}", fresh.format_finite(v)).unwrap();
        let (v3, w2) = (v * 3.0, w * 2.0);
        let v3 = fresh.format_finite(v3).to_string();
        writeln!(expected, "{i},{v3},{}", fresh.format_finite(w2)).unwrap();
    }
    let (mut s, out) = slow_stream(input);
    let (i_col, v_col) = (s.input_col("i").unwrap(), s.input_col("v").unwrap());
    let w_col = s.output_col("w");
    s.for_each(|row| {
        let i = row.f64(i_col)? as usize;
        let v = row.f64(v_col)?;
        row.set(v_col, v * 3.0);
        row.set(w_col, values[i % values.len()] * 2.0);
        Ok(())
    })
    .unwrap();
    assert_same_lines(&out, &expected);
}

/// `Row::f64s_or_repeat` against reading anew: the same results record for record, with the
/// function called only where the fields' text changed. The input mixes plain lines and
/// quoted ones (which are compared field by field), a failed field that must be read again
/// rather than remembered, "-0" after "0" (equal as numbers, not as text or sign), and a
/// column read out of order (not one piece of the line).
#[test]
fn a_repeated_reading_gives_what_reading_it_anew_gives() {
    let input = "t,mx,my,mz\n\
                 1,10,0,-3\n\
                 2,10,0,-3\n\
                 3,\"10\",0,-3\n\
                 4,\"10\",0,-3\n\
                 5,10,-0,-3\n\
                 6,10,x,-3\n\
                 7,10,x,-3\n\
                 8,10,-0,-3\n\
                 9,1e300,-0,-3\n\
                 10,1e300,-0,-3\n";
    let run = |order: [&str; 3], input: &str| {
        let out = Shared::default();
        let calls = std::cell::Cell::new(0);
        let opts = StreamOptions {
            skip_bad: true,
            ..Default::default()
        };
        let summary = stream_over(input, out.clone(), &opts)
            .and_then(|mut s| {
                let cols = s.input_cols(order)?;
                let (sum, sign) = (s.output_col("sum"), s.output_col("neg_zero"));
                let mut memo = Repeat::default();
                s.for_each(|row| {
                    let fresh = cols.map(|c| row.f64(c));
                    let got = row.f64s_or_repeat(cols, &mut memo, |v: [f64; 3]| {
                        calls.set(calls.get() + 1);
                        v
                    });
                    match (&got, fresh) {
                        (Ok(v), [Ok(a), Ok(b), Ok(c)]) => {
                            assert_eq!(v.map(f64::to_bits), [a, b, c].map(f64::to_bits))
                        }
                        (Err(e), _) => assert!(e.to_string().contains("\"my\""), "{e}"),
                        (Ok(v), fresh) => panic!("read {v:?} where reading anew gave {fresh:?}"),
                    }
                    let v = got?;
                    row.set(sum, v.iter().sum());
                    row.set(
                        sign,
                        f64::from(u8::from(
                            v.iter().any(|x| *x == 0.0 && x.is_sign_negative()),
                        )),
                    );
                    Ok(())
                })
            })
            .expect("bad records are skipped");
        let text = String::from_utf8(out.0.lock().unwrap().clone()).expect("UTF-8");
        (text, summary.skipped, calls.get())
    };
    let (text, skipped, calls) = run(["mx", "my", "mz"], input);
    assert_eq!(skipped, 2, "{text}");
    // Read at the records of lines 2, 4 (quoted: compared field by field), 6 ("-0") and
    // 10 (1e300). The failures at lines 7 and 8 are not remembered, so line 9 is the repeat
    // of line 6. Four calls for eight good records.
    assert_eq!(calls, 4, "{text}");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[1], "1,10,0,-3,7.0,0.0");
    assert_eq!(lines[3], "3,10,0,-3,7.0,0.0");
    assert_eq!(lines[5], "5,10,-0,-3,7.0,1.0");
    assert_eq!(lines[6], "8,10,-0,-3,7.0,1.0");
    // Out of order, the fields are always compared one by one, unquoted, so the quoted "10"
    // of line 4 is the same text as line 3's 10: one call fewer, the same output.
    let (text2, _, calls2) = run(["mz", "mx", "my"], input);
    assert_eq!((text2, calls2), (text, 3));
    // NDJSON is read anew in every record: one call for each of its three good records.
    let ndjson = "{\"t\":1,\"mx\":10,\"my\":0,\"mz\":-3}\n\
                  {\"t\":2,\"mx\":10,\"my\":0,\"mz\":-3}\n\
                  {\"t\":3,\"mx\":10,\"my\":\"x\",\"mz\":-3}\n\
                  {\"t\":4,\"mx\":10,\"my\":-0.0,\"mz\":-3}\n";
    let (_, skipped, calls) = run(["mx", "my", "mz"], ndjson);
    assert_eq!((skipped, calls), (1, 3));
}

/// The short-text comparison behind `Repeat` against the slice comparison, for every length
/// up to 24 and a difference at every place (the word loads overlap for 8 to 16 bytes).
#[test]
fn short_texts_compare_as_slices_do() {
    for n in 0..=24usize {
        let a: Vec<u8> = (0..n as u8).map(|i| b'0' + i % 10).collect();
        assert!(same_bytes(&a, &a.clone()), "length {n}");
        for at in 0..n {
            let mut b = a.clone();
            b[at] ^= 0x40;
            assert!(!same_bytes(&a, &b), "length {n}, byte {at}");
        }
        assert!(!same_bytes(&a, &a[..n.saturating_sub(1)]) || n == 0);
    }
}

/// Runs of three numbers that repeat as a whole, change in one place (a zero that only
/// changes sign among them), or are split by a field left to pass through, on both threads:
/// every field must be a fresh formatter's text, whatever the writer's run cache copied.
#[test]
fn a_repeated_run_of_numbers_is_written_as_if_formatted_anew() {
    use std::fmt::Write as _;
    let values = [0.1, -0.0, 0.0, 1e300, 2.5e-320, 123_456.789, -0.0];
    let abc = |i: usize| {
        [
            values[(i / 4) % 7],
            values[(i / 4) % 5] * 2.0,
            values[(i / 8) % 3] - 1.0,
        ]
    };
    // The middle field passes through in some records, splitting the run in two.
    let split = |i: usize| i % 11 == 5 || i % 13 == 6;
    let n = 6_000;
    let mut input = String::from("i,a,b,c\n");
    let mut expected = input.clone();
    let mut fresh = zmij::Buffer::new();
    for i in 0..n {
        writeln!(input, "{i},x,y,z").unwrap();
        let v = abc(i).map(|x| fresh.format_finite(x).to_string());
        let b = if split(i) { "y" } else { v[1].as_str() };
        writeln!(expected, "{i},{},{b},{}", v[0], v[2]).unwrap();
    }
    let (mut s, out) = slow_stream(input);
    let i_col = s.input_col("i").unwrap();
    let cols = s.input_cols(["a", "b", "c"]).unwrap();
    s.for_each(|row| {
        let i = row.f64(i_col)? as usize;
        for (k, (c, x)) in cols.iter().zip(abc(i)).enumerate() {
            if !(k == 1 && split(i)) {
                row.set(*c, x);
            }
        }
        Ok(())
    })
    .unwrap();
    assert_same_lines(&out, &expected);
}
