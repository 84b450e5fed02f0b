//! ArduPilot DataFlash logs (`.bin`), as ArduPilot's log documentation lays them out: each
//! message is the two bytes 0xA3 0x95, a type byte, and a body whose layout an `FMT` message
//! (type 128) stated before it. `FMTU` messages give a format's units and multipliers by
//! the one-letter ids that `UNIT` and `MULT` messages define; the field whose unit is `#` is
//! the instance (`IMU` instance 0, 1, 2 in one message type).
//!
//! An `FMT` is believed only once its stated length equals the sum of its field types' sizes
//! and its columns match its types one for one; the format of `FMT` itself is fixed and a log
//! that restates it otherwise is refused, so no message can describe itself into another size.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use gyrocal_core::{Error, Result, shown};

use crate::input::Input;
pub use crate::ulog::End;

/// The two bytes that start every message.
pub const HEAD: [u8; 2] = [0xA3, 0x95];

/// The type of the `FMT` message.
pub const FMT_TYPE: u8 = 128;

/// The layout of `FMT`: type, length, name, format, columns.
const FMT_FORMAT: &str = "BBnNZ";

/// The size in bytes of a format character's field, and the multiplier that the character
/// itself implies (`c` is an int16 of hundredths), as ArduPilot's `LogStructure.h` states.
pub(crate) fn char_size(c: u8) -> Option<(usize, f64)> {
    Some(match c {
        b'b' | b'B' | b'M' => (1, 1.0),
        b'h' | b'H' | b'g' => (2, 1.0),
        b'i' | b'I' | b'f' | b'L' => (4, if c == b'L' { 1e-7 } else { 1.0 }),
        b'c' | b'C' => (2, 0.01),
        b'e' | b'E' => (4, 0.01),
        b'd' | b'q' | b'Q' => (8, 1.0),
        b'n' => (4, 1.0),
        b'N' => (16, 1.0),
        b'Z' | b'a' => (64, 1.0),
        _ => return None,
    })
}

/// One field of a message type.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Its column name (`GyrX`).
    pub name: String,
    /// Its format character (`f`, `Q`, `c`, ...).
    pub kind: u8,
    /// Its offset in the body (after the three header bytes).
    pub offset: usize,
    /// Its unit's id from `FMTU`, when the log gave one.
    pub unit: Option<u8>,
    /// Its multiplier's id from `FMTU`, when the log gave one.
    pub mult: Option<u8>,
}

impl Field {
    /// Whether the field is text (`n`, `N`, `Z`) or an array (`a`), not a number.
    pub fn is_text(&self) -> bool {
        matches!(self.kind, b'n' | b'N' | b'Z' | b'a')
    }

    /// The field's number in `body`, with the multiplier its format character implies (as
    /// pymavlink gives it: centidegrees `c` as degrees); NaN for a text field.
    pub fn value(&self, body: &[u8]) -> f64 {
        let b = &body[self.offset..];
        let raw = match self.kind {
            b'b' | b'M' => f64::from(b[0] as i8),
            b'B' => f64::from(b[0]),
            b'h' | b'c' => f64::from(i16::from_le_bytes([b[0], b[1]])),
            b'H' | b'C' => f64::from(u16::from_le_bytes([b[0], b[1]])),
            b'g' => half(u16::from_le_bytes([b[0], b[1]])),
            b'i' | b'e' | b'L' => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            b'I' | b'E' => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            b'f' => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            b'd' => f64::from_le_bytes(eight(b)),
            b'q' => i64::from_le_bytes(eight(b)) as f64,
            b'Q' => u64::from_le_bytes(eight(b)) as f64,
            _ => return f64::NAN,
        };
        match char_size(self.kind) {
            Some((_, m)) if m != 1.0 => raw * m,
            _ => raw,
        }
    }

    /// The field as an unsigned integer (`TimeUS`, exactly).
    pub fn unsigned(&self, body: &[u8]) -> u64 {
        let b = &body[self.offset..];
        match self.kind {
            b'Q' | b'q' => u64::from_le_bytes(eight(b)),
            b'I' => u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => self.value(body).max(0.0) as u64,
        }
    }

    /// The field as text: up to its first NUL, escaped where it is shown.
    pub fn text(&self, body: &[u8]) -> String {
        let size = char_size(self.kind).map_or(0, |s| s.0);
        let b = &body[self.offset..self.offset + size];
        let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
        String::from_utf8_lossy(&b[..end]).into_owned()
    }
}

fn eight(b: &[u8]) -> [u8; 8] {
    let mut a = [0; 8];
    a.copy_from_slice(&b[..8]);
    a
}

/// An IEEE half-precision float (format character `g`).
fn half(h: u16) -> f64 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let frac = f64::from(h & 0x3ff);
    sign * match exp {
        0 => frac * 2f64.powi(-24),
        31 if frac == 0.0 => f64::INFINITY,
        31 => f64::NAN,
        e => (1.0 + frac / 1024.0) * 2f64.powi(e - 15),
    }
}

/// A message type as its `FMT` states it.
#[derive(Debug, Clone, PartialEq)]
pub struct Format {
    /// Its type byte.
    pub type_id: u8,
    /// Its name (`IMU`).
    pub name: String,
    /// Its whole length, header included.
    pub length: usize,
    /// Its fields.
    pub fields: Vec<Field>,
    /// The field that tells the instance, when there is one.
    pub instance: Option<usize>,
    /// The `TimeUS` field (microseconds since boot), when the type has one.
    pub time_us: Option<usize>,
    /// Whether it is one of the messages that describe others (FMT, FMTU, UNIT, MULT).
    pub special: bool,
}

impl Format {
    /// The field of that name.
    pub fn field(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// The message's instance (0 when the type has none).
    pub fn instance_of(&self, body: &[u8]) -> u8 {
        self.instance
            .map_or(0, |i| self.fields[i].value(body).clamp(0.0, 255.0) as u8)
    }

    /// Builds a format from an `FMT` message's values, checking them against one another.
    fn new(
        type_id: u8,
        length: u8,
        name: &str,
        format: &str,
        columns: &str,
    ) -> std::result::Result<Format, String> {
        let cols: Vec<&str> = if columns.is_empty() {
            Vec::new()
        } else {
            columns.split(',').collect()
        };
        if cols.len() != format.len() {
            return Err(format!(
                "FMT of {}: {} columns for {} field types",
                shown(name),
                cols.len(),
                format.len()
            ));
        }
        let mut fields = Vec::with_capacity(cols.len());
        let mut offset = 0;
        for (&k, col) in format.as_bytes().iter().zip(&cols) {
            let (size, _) = char_size(k).ok_or_else(|| {
                format!(
                    "FMT of {}: unknown field type {}",
                    shown(name),
                    shown(&char::from(k).to_string())
                )
            })?;
            fields.push(Field {
                name: col.to_string(),
                kind: k,
                offset,
                unit: None,
                mult: None,
            });
            offset += size;
        }
        if offset + 3 != usize::from(length) {
            return Err(format!(
                "FMT of {} states a length of {length} bytes, but its fields take {} with the header",
                shown(name),
                offset + 3
            ));
        }
        let instance = fields.iter().position(|f| f.name == "I");
        let time_us = fields.iter().position(|f| f.name == "TimeUS");
        let special =
            (type_id == FMT_TYPE && name == "FMT") || matches!(name, "FMTU" | "UNIT" | "MULT");
        Ok(Format {
            special,
            type_id,
            name: name.to_string(),
            length: usize::from(length),
            fields,
            instance,
            time_us,
        })
    }

    /// A message's `TimeUS`, when the type has one.
    pub fn time_us_of(&self, body: &[u8]) -> Option<u64> {
        self.time_us.map(|i| self.fields[i].unsigned(body))
    }
}

/// One message as [`DataFlash::read`] hands it over.
#[derive(Debug)]
pub struct Message<'a> {
    /// Its type.
    pub format: &'a Format,
    /// Its body after the three header bytes: exactly `format.length - 3` bytes.
    pub body: &'a [u8],
    /// The file offset of its header.
    pub offset: u64,
    /// Multiplier ids to their values, as far as `MULT` messages have defined them.
    pub mults: &'a HashMap<u8, f64>,
}

/// A DataFlash log.
#[derive(Debug)]
pub struct DataFlash {
    input: Input,
    formats: Vec<Option<Arc<Format>>>,
    /// Unit ids to their names, from `UNIT` messages.
    pub units: HashMap<u8, String>,
    /// Multiplier ids to their values, from `MULT` messages.
    pub mults: HashMap<u8, f64>,
}

/// Whether the file starts as a DataFlash log does: a `FMT` message describing `FMT`.
pub fn is_dataflash(head: &[u8]) -> bool {
    head.len() >= 4 && head[..2] == HEAD && head[2] == FMT_TYPE && head[3] == FMT_TYPE
}

impl DataFlash {
    /// Opens PATH; a file that does not start with the `FMT` of `FMT` is a usage error.
    pub fn open(path: &Path) -> Result<DataFlash> {
        let mut input = Input::open(path)?;
        if !input.fill(4)? || !is_dataflash(input.bytes()) {
            return Err(Error::usage(
                input.place(),
                "not a DataFlash log (it does not start with the FMT message of FMT)",
            ));
        }
        let mut formats = vec![None; 256];
        let fmt = Format::new(
            FMT_TYPE,
            89,
            "FMT",
            FMT_FORMAT,
            "Type,Length,Name,Format,Columns",
        )
        .map_err(|e| Error::data(input.place(), e))?;
        formats[usize::from(FMT_TYPE)] = Some(Arc::new(fmt));
        Ok(DataFlash {
            input,
            formats,
            units: HashMap::new(),
            mults: HashMap::new(),
        })
    }

    /// The size of the file, for a progress bar.
    pub fn size(&self) -> u64 {
        self.input.len()
    }

    /// Called with each amount of the file read.
    pub fn set_progress(&mut self, f: Box<dyn FnMut(u64)>) {
        self.input.set_progress(f);
    }

    /// The formats stated so far, by type.
    pub fn formats(&self) -> impl Iterator<Item = &Format> {
        self.formats.iter().flatten().map(|f| f.as_ref())
    }

    fn damage(&self, offset: u64, what: impl Into<String>) -> Error {
        Error::data(format!("{}: offset {offset}", self.input.place()), what)
    }

    /// Reads the log from the start, handing over every message (`FMT`, `FMTU`, `UNIT` and
    /// `MULT` too, after they have been taken in). Damage is an error after every message
    /// before it was handed over; a file that ends inside its last message is [`End::Cut`].
    pub fn read(&mut self, on: &mut dyn FnMut(Message<'_>) -> Result<()>) -> Result<End> {
        self.input.seek(0)?;
        loop {
            let at = self.input.offset();
            if !self.input.fill(3)? {
                return Ok(match self.input.bytes().len() {
                    0 => End::Whole,
                    _ => End::Cut(at),
                });
            }
            let b = self.input.bytes();
            if b[..2] != HEAD {
                return Err(self.damage(
                    at,
                    format!(
                        "{} where a message should start (0xA3 0x95)",
                        gyrocal_core::shown_bytes(&b[..3])
                    ),
                ));
            }
            let t = usize::from(b[2]);
            let Some((length, special)) = self.formats[t].as_ref().map(|f| (f.length, f.special))
            else {
                return Err(self.damage(
                    at,
                    format!("a message of type {t}, which no FMT before it states"),
                ));
            };
            if !self.input.fill(length)? {
                return Ok(End::Cut(at));
            }
            if special {
                // FMT, FMTU, UNIT and MULT change what the messages after them mean.
                let format = self.formats[t].clone().expect("looked up above");
                let body = self.input.bytes()[3..length].to_vec();
                if format.type_id == FMT_TYPE {
                    self.take_format(at, &format, &body)?;
                } else {
                    self.take_units(&format, &body);
                }
                on(Message {
                    format: &format,
                    body: &body,
                    offset: at,
                    mults: &self.mults,
                })?;
            } else {
                let format = self.formats[t].as_deref().expect("looked up above");
                on(Message {
                    format,
                    body: &self.input.bytes()[3..length],
                    offset: at,
                    mults: &self.mults,
                })?;
            }
            self.input.consume(length);
        }
    }

    fn take_format(&mut self, at: u64, fmt: &Format, body: &[u8]) -> Result<()> {
        let f = &fmt.fields;
        let type_id = f[0].value(body) as u8;
        let length = f[1].value(body) as u8;
        let (name, format, columns) = (f[2].text(body), f[3].text(body), f[4].text(body));
        let new = Format::new(type_id, length, &name, &format, &columns)
            .map_err(|e| self.damage(at, e))?;
        if type_id == FMT_TYPE {
            if new.length != 89 || format != FMT_FORMAT {
                return Err(self.damage(
                    at,
                    "an FMT message that restates FMT's own layout otherwise",
                ));
            }
            return Ok(());
        }
        let keep = self.formats[usize::from(type_id)]
            .as_ref()
            .map(|old| (old.fields.clone(), old.instance));
        let mut new = new;
        if let Some((old_fields, old_instance)) = keep
            && old_fields.len() == new.fields.len()
        {
            // A restated format keeps the units that its FMTU gave (pymavlink does the same).
            for (n, o) in new.fields.iter_mut().zip(old_fields) {
                n.unit = o.unit;
                n.mult = o.mult;
            }
            new.instance = old_instance.or(new.instance);
        }
        self.formats[usize::from(type_id)] = Some(Arc::new(new));
        Ok(())
    }

    fn take_units(&mut self, fmt: &Format, body: &[u8]) {
        let get = |n: &str| fmt.field(n);
        match fmt.name.as_str() {
            "FMTU" => {
                let (Some(t), Some(u), Some(m)) = (get("FmtType"), get("UnitIds"), get("MultIds"))
                else {
                    return;
                };
                let type_id = t.value(body) as u8;
                let (units, mults) = (u.text(body), m.text(body));
                let Some(target) = &mut self.formats[usize::from(type_id)] else {
                    return;
                };
                let target = Arc::make_mut(target);
                for (i, f) in target.fields.iter_mut().enumerate() {
                    f.unit = units.as_bytes().get(i).copied();
                    f.mult = mults.as_bytes().get(i).copied();
                }
                if let Some(i) = units.find('#')
                    && i < target.fields.len()
                {
                    target.instance = Some(i);
                }
            }
            "UNIT" => {
                if let (Some(id), Some(label)) = (get("Id"), get("Label")) {
                    self.units
                        .insert(id.value(body) as i8 as u8, label.text(body));
                }
            }
            "MULT" => {
                if let (Some(id), Some(m)) = (get("Id"), get("Mult")) {
                    self.mults.insert(id.value(body) as i8 as u8, m.value(body));
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Half floats: 1.0, -2.0, the smallest subnormal, infinity.
    #[test]
    fn half_floats_decode_as_ieee_754_states() {
        assert_eq!(half(0x3c00), 1.0);
        assert_eq!(half(0xc000), -2.0);
        assert_eq!(half(0x0001), 2f64.powi(-24));
        assert_eq!(half(0x7c00), f64::INFINITY);
        assert!(half(0x7e00).is_nan());
    }

    /// A format is believed only when its length, its types and its columns agree.
    #[test]
    fn a_format_whose_parts_disagree_is_refused() {
        assert!(Format::new(1, 3 + 8 + 4, "X", "Qf", "TimeUS,V").is_ok());
        assert!(
            Format::new(1, 200, "X", "Qf", "TimeUS,V")
                .unwrap_err()
                .contains("length")
        );
        assert!(
            Format::new(1, 15, "X", "Qf", "TimeUS")
                .unwrap_err()
                .contains("columns")
        );
        assert!(
            Format::new(1, 15, "X", "Qy", "TimeUS,V")
                .unwrap_err()
                .contains("unknown")
        );
    }
}
