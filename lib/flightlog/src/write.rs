//! Small writers of both formats, for tests and benchmarks that need a log of known content
//! (a flight controller is not at hand): they write what the readers read, field by field
//! as the formats' documentation lays it out.

use std::collections::HashMap;
use std::io::{self, Write};

use crate::dataflash::{FMT_TYPE, HEAD, char_size};

/// A value of a DataFlash field: a number (scaled back by its character's multiplier, so
/// `c` takes degrees) or text.
#[derive(Debug, Clone, Copy)]
pub enum Value<'a> {
    /// A number.
    Num(f64),
    /// Text, cut or padded with NULs to its field.
    Text(&'a str),
}

/// Writes a DataFlash log: the `FMT` of `FMT` first, then whatever is asked.
#[derive(Debug)]
pub struct DataFlashWriter<W: Write> {
    out: W,
    formats: HashMap<u8, String>,
}

fn text_field(out: &mut Vec<u8>, s: &str, n: usize) {
    let b = s.as_bytes();
    let k = b.len().min(n);
    out.extend_from_slice(&b[..k]);
    out.extend(std::iter::repeat_n(0u8, n - k));
}

impl<W: Write> DataFlashWriter<W> {
    /// Starts a log.
    pub fn new(out: W) -> io::Result<Self> {
        let mut w = DataFlashWriter {
            out,
            formats: HashMap::new(),
        };
        w.formats.insert(FMT_TYPE, "BBnNZ".into());
        w.format(FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")?;
        Ok(w)
    }

    /// States message type `type_id`.
    pub fn format(
        &mut self,
        type_id: u8,
        name: &str,
        format: &str,
        columns: &str,
    ) -> io::Result<()> {
        // The reader's sizes; a character it does not know counts nothing, so that the
        // reader refuses the FMT as it should.
        let size: usize = format
            .bytes()
            .map(|c| char_size(c).map_or(0, |s| s.0))
            .sum();
        self.formats.insert(type_id, format.to_string());
        self.message(
            FMT_TYPE,
            &[
                Value::Num(f64::from(type_id)),
                Value::Num((size + 3) as f64),
                Value::Text(name),
                Value::Text(format),
                Value::Text(columns),
            ],
        )
    }

    /// Writes one message of a stated type; values beyond the format's are ignored and
    /// missing ones are zero.
    pub fn message(&mut self, type_id: u8, values: &[Value<'_>]) -> io::Result<()> {
        let b = self.encode(type_id, values);
        self.out.write_all(&b)
    }

    /// The bytes [`DataFlashWriter::message`] writes, without writing them (a test cuts
    /// them short).
    pub fn encode(&self, type_id: u8, values: &[Value<'_>]) -> Vec<u8> {
        let format = self.formats.get(&type_id).cloned().unwrap_or_default();
        let mut b = Vec::with_capacity(64);
        b.extend_from_slice(&HEAD);
        b.push(type_id);
        for (i, c) in format.bytes().enumerate() {
            let v = values.get(i).copied().unwrap_or(Value::Num(0.0));
            let (x, s) = match v {
                Value::Num(x) => (x, ""),
                Value::Text(s) => (0.0, s),
            };
            match c {
                b'b' | b'M' => b.push(x as i8 as u8),
                b'B' => b.push(x as u8),
                b'h' => b.extend((x as i16).to_le_bytes()),
                b'H' => b.extend((x as u16).to_le_bytes()),
                b'c' => b.extend(((x * 100.0).round() as i16).to_le_bytes()),
                b'C' => b.extend(((x * 100.0).round() as u16).to_le_bytes()),
                b'i' => b.extend((x as i32).to_le_bytes()),
                b'I' => b.extend((x as u32).to_le_bytes()),
                b'e' => b.extend(((x * 100.0).round() as i32).to_le_bytes()),
                b'E' => b.extend(((x * 100.0).round() as u32).to_le_bytes()),
                b'L' => b.extend(((x * 1e7).round() as i32).to_le_bytes()),
                b'f' => b.extend((x as f32).to_le_bytes()),
                b'd' => b.extend(x.to_le_bytes()),
                b'q' => b.extend((x as i64).to_le_bytes()),
                b'Q' => b.extend((x as u64).to_le_bytes()),
                b'g' => b.extend([0, 0]),
                b'n' => text_field(&mut b, s, 4),
                b'N' => text_field(&mut b, s, 16),
                _ => text_field(&mut b, s, 64),
            }
        }
        b
    }

    /// Writes raw bytes (a cut message, damage).
    pub fn raw(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)
    }

    /// The output, flushed.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Writes a ULog file: the header and flag bits first, then whatever is asked.
#[derive(Debug)]
pub struct ULogWriter<W: Write> {
    out: W,
}

impl<W: Write> ULogWriter<W> {
    /// Starts a log whose header states `start_us`, with no appended data.
    pub fn new(mut out: W, start_us: u64) -> io::Result<Self> {
        out.write_all(crate::ulog::MAGIC)?;
        out.write_all(&[1])?;
        out.write_all(&start_us.to_le_bytes())?;
        let mut w = ULogWriter { out };
        w.message(b'B', &[0u8; 40])?;
        Ok(w)
    }

    /// Writes one message of type `kind` with payload `body` (at most 65,535 bytes).
    pub fn message(&mut self, kind: u8, body: &[u8]) -> io::Result<()> {
        let n = u16::try_from(body.len())
            .map_err(|_| io::Error::other("a ULog message over 65,535 bytes"))?;
        self.out.write_all(&n.to_le_bytes())?;
        self.out.write_all(&[kind])?;
        self.out.write_all(body)
    }

    /// A format: `name:type field;...`.
    pub fn format(&mut self, text: &str) -> io::Result<()> {
        self.message(b'F', text.as_bytes())
    }

    /// A float parameter.
    pub fn param_f32(&mut self, name: &str, v: f32) -> io::Result<()> {
        let key = format!("float {name}");
        let mut b = vec![key.len() as u8];
        b.extend(key.as_bytes());
        b.extend(v.to_le_bytes());
        self.message(b'P', &b)
    }

    /// A subscription of topic `name`, instance `multi`, under message id `id`.
    pub fn subscribe(&mut self, id: u16, multi: u8, name: &str) -> io::Result<()> {
        let mut b = vec![multi];
        b.extend(id.to_le_bytes());
        b.extend(name.as_bytes());
        self.message(b'A', &b)
    }

    /// A data message of subscription `id`.
    pub fn data(&mut self, id: u16, payload: &[u8]) -> io::Result<()> {
        let mut b = Vec::with_capacity(payload.len() + 2);
        b.extend(id.to_le_bytes());
        b.extend(payload);
        self.message(b'D', &b)
    }

    /// Writes raw bytes (a cut message, damage).
    pub fn raw(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)
    }

    /// The output, flushed.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
