//! The record reader on arbitrary text, CSV or NDJSON: every record read as numbers and
//! passed through to an in-memory sink. It must return (records or an error), never panic,
//! and an error must name a place.

#![no_main]

use gyrocal_records::{Stream, StreamOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let opts = StreamOptions {
        output: None,
        skip_bad: data.first().is_some_and(|b| b & 1 == 1),
        stop: None,
    };
    let Ok(mut s) = Stream::from_parts(
        "<fuzz>".into(),
        Box::new(std::io::Cursor::new(data.to_vec())),
        Box::new(std::io::sink()),
        false,
        &opts,
    ) else {
        return;
    };
    let cols: Vec<_> = s
        .input_columns()
        .to_vec()
        .iter()
        .filter_map(|c| s.input_col(c).ok())
        .collect();
    let out = s.for_each(|row| {
        for c in &cols {
            row.opt_f64(*c)?;
        }
        Ok(())
    });
    if let Err(e) = out {
        assert!(e.to_string().starts_with("<fuzz>") || e.to_string().contains("<stdout>"));
    }
});
