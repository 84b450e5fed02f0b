//! The benchmark baseline: read CSV records from stdin with the csv crate and write them back
//! unchanged to stdout, with the same buffer sizes the toolkit's stream uses.

use std::io::{self, Write};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rdr = csv::ReaderBuilder::new()
        .buffer_capacity(64 * 1024)
        .from_reader(io::stdin().lock());
    let mut wtr = csv::WriterBuilder::new()
        .buffer_capacity(64 * 1024)
        .from_writer(io::stdout().lock());
    wtr.write_byte_record(rdr.byte_headers()?)?;
    let mut rec = csv::ByteRecord::new();
    while rdr.read_byte_record(&mut rec)? {
        wtr.write_byte_record(&rec)?;
    }
    wtr.flush()?;
    io::stdout().flush()?;
    Ok(())
}
