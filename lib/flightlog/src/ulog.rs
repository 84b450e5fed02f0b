//! PX4 ULog files, as PX4's documentation ("ULog File Format") lays them out: a 16-byte
//! header, the definitions (flag bits, formats, information, parameters), then the data
//! (subscriptions, data messages, log strings, dropouts, sync markers), in messages of a
//! 3-byte header (`u16` payload size, `u8` type) and at most 65,535 bytes of payload.
//!
//! Every length is checked before it is used: a format's flattened size is computed, with
//! its nesting checked for cycles, before any field list is made, and no message can ask
//! for more than its 16-bit size. A file whose flag bits name appended data is read as PX4
//! writes it and pyulog reads it: the data up to the first appended offset (a message that
//! crosses it is a partial write and left out), then from each offset on.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use gyrocal_core::{Error, Result, shown};

use crate::input::Input;

/// The first seven bytes of every ULog file ("ULog", then 0x01 0x12 0x35).
pub const MAGIC: &[u8; 7] = b"ULog\x01\x12\x35";

/// The largest payload a message can have (its size is a `u16`).
const MAX_PAYLOAD: usize = u16::MAX as usize;

/// How deep formats may nest inside one another (PX4's go two or three levels down).
const MAX_NESTING: usize = 32;

/// A field's stored type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)]
pub enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
    Bool,
    Char,
}

impl Scalar {
    /// The type of a ULog type name (`float`, `uint64_t`, ...), if it is a basic one.
    pub fn of(name: &str) -> Option<Scalar> {
        Some(match name {
            "int8_t" => Scalar::I8,
            "uint8_t" => Scalar::U8,
            "int16_t" => Scalar::I16,
            "uint16_t" => Scalar::U16,
            "int32_t" => Scalar::I32,
            "uint32_t" => Scalar::U32,
            "int64_t" => Scalar::I64,
            "uint64_t" => Scalar::U64,
            "float" => Scalar::F32,
            "double" => Scalar::F64,
            "bool" => Scalar::Bool,
            "char" => Scalar::Char,
            _ => return None,
        })
    }

    /// Its size in bytes.
    pub fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 | Scalar::Bool | Scalar::Char => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::I64 | Scalar::U64 | Scalar::F64 => 8,
        }
    }

    /// The value stored little-endian at the start of `b` (at least [`Scalar::size`] bytes),
    /// widened to f64: exact for every type but 64-bit integers beyond 2^53.
    pub fn read(self, b: &[u8]) -> f64 {
        fn le<const N: usize>(b: &[u8]) -> [u8; N] {
            let mut a = [0; N];
            a.copy_from_slice(&b[..N]);
            a
        }
        match self {
            Scalar::I8 | Scalar::Bool | Scalar::Char => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes(le(b))),
            Scalar::U16 => f64::from(u16::from_le_bytes(le(b))),
            Scalar::I32 => f64::from(i32::from_le_bytes(le(b))),
            Scalar::U32 => f64::from(u32::from_le_bytes(le(b))),
            Scalar::I64 => i64::from_le_bytes(le(b)) as f64,
            Scalar::U64 => u64::from_le_bytes(le(b)) as f64,
            Scalar::F32 => f64::from(f32::from_le_bytes(le(b))),
            Scalar::F64 => f64::from_le_bytes(le(b)),
        }
    }
}

/// One field of a flattened format: `timestamp`, `esc[2].rpm`, or an array of a basic type
/// kept whole (`gyro_rad`, three floats), so that a format's fields cost memory by their
/// number, not by their arrays' lengths.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Its name, nested names joined with `.` and array elements of nested types as `[i]`,
    /// as pyulog names them; an array of a basic type has its name without an index.
    pub name: String,
    /// Its stored type.
    pub scalar: Scalar,
    /// Its offset in a data message's payload, after the message id.
    pub offset: usize,
    /// How many values of `scalar` it holds: its length when it is an array, else `None`.
    pub array: Option<usize>,
}

impl Field {
    /// Its values, each with its name as pyulog gives it (`gyro_rad[0]`).
    pub fn elements(&self) -> Vec<(String, Element)> {
        let at = |i: usize| Element {
            scalar: self.scalar,
            offset: self.offset + i * self.scalar.size(),
        };
        match self.array {
            None => vec![(self.name.clone(), at(0))],
            Some(n) => (0..n)
                .map(|i| (format!("{}[{i}]", self.name), at(i)))
                .collect(),
        }
    }

    fn end(&self) -> usize {
        self.offset + self.array.unwrap_or(1) * self.scalar.size()
    }
}

/// One value of a data message: its type and offset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Element {
    /// Its stored type.
    pub scalar: Scalar,
    /// Its offset in a data message's payload, after the message id.
    pub offset: usize,
}

impl Element {
    /// The value in `data`, a payload at least as long as its layout's `min_size`.
    pub fn value(&self, data: &[u8]) -> f64 {
        self.scalar.read(&data[self.offset..])
    }

    /// The value as an unsigned integer (a `uint64_t` timestamp, exactly).
    pub fn unsigned(&self, data: &[u8]) -> u64 {
        let b = &data[self.offset..];
        match self.scalar {
            Scalar::U64 | Scalar::I64 => {
                let mut a = [0; 8];
                a.copy_from_slice(&b[..8]);
                u64::from_le_bytes(a)
            }
            Scalar::U32 => u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::U16 => u64::from(u16::from_le_bytes([b[0], b[1]])),
            Scalar::U8 => u64::from(b[0]),
            other => other.read(b).max(0.0) as u64,
        }
    }
}

/// A topic's format flattened into fields at offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The format's name (the topic's).
    pub name: String,
    /// Its fields, padding at the end left out (a writer may leave it off the data).
    pub fields: Vec<Field>,
    /// The size of a data payload without the padding at the end.
    pub min_size: usize,
    /// The size of a data payload with it.
    pub size: usize,
}

impl Layout {
    /// The value of that name: a field, or an element of an array (`gyro_rad[1]`).
    pub fn field(&self, name: &str) -> Option<Element> {
        if let Some(f) = self
            .fields
            .iter()
            .find(|f| f.name == name && f.array.is_none())
        {
            return Some(f.elements()[0].1);
        }
        let (base, index) = name.strip_suffix(']')?.rsplit_once('[')?;
        let i: usize = index.parse().ok()?;
        let f = self
            .fields
            .iter()
            .find(|f| f.name == base && f.array.is_some_and(|n| i < n))?;
        Some(Element {
            scalar: f.scalar,
            offset: f.offset + i * f.scalar.size(),
        })
    }

    /// Every value with its name as pyulog gives it, in order.
    pub fn elements(&self) -> Vec<(String, Element)> {
        self.fields.iter().flat_map(Field::elements).collect()
    }
}

/// One field as a format message states it: its type's name, its array length, its name.
#[derive(Debug, Clone)]
struct Item {
    type_name: String,
    array: Option<usize>,
    name: String,
}

/// A format message's text, parsed: `name:type field;type[n] field;...`.
fn parse_format(text: &str) -> std::result::Result<(String, Vec<Item>), String> {
    let (name, fields) = text
        .split_once(':')
        .ok_or_else(|| format!("format {} has no ':'", shown(text)))?;
    if name.is_empty() {
        return Err("a format without a name".into());
    }
    let mut items = Vec::new();
    for f in fields.split(';').filter(|f| !f.is_empty()) {
        let (ty, field) = f
            .split_once(' ')
            .ok_or_else(|| format!("format {}: field {} has no type", shown(name), shown(f)))?;
        let (type_name, array) = match ty.split_once('[') {
            None => (ty, None),
            Some((t, n)) => {
                let n: usize = n
                    .strip_suffix(']')
                    .and_then(|n| n.parse().ok())
                    .filter(|&n| n <= MAX_PAYLOAD)
                    .ok_or_else(|| {
                        format!(
                            "format {}: field {}: array length {} is not a number up to {MAX_PAYLOAD}",
                            shown(name),
                            shown(field),
                            shown(ty)
                        )
                    })?;
                (t, Some(n))
            }
        };
        items.push(Item {
            type_name: type_name.to_string(),
            array,
            name: field.to_string(),
        });
    }
    Ok((name.to_string(), items))
}

/// The formats of a log, flattened on demand.
#[derive(Debug, Default)]
struct Formats {
    raw: HashMap<String, Vec<Item>>,
    /// Each format's size in bytes and its number of fields once flattened.
    sizes: HashMap<String, (usize, usize)>,
    layouts: HashMap<String, Arc<Layout>>,
    /// How many more fields the log's layouts may make: a short file of formats that nest
    /// arrays of structures would otherwise flatten into gigabytes.
    budget: usize,
}

impl Formats {
    /// The size of format `name`, nesting followed: an unknown type, a cycle, nesting deeper
    /// than [`MAX_NESTING`] or a size beyond a message's payload is an error, found before
    /// anything of that size is made.
    fn size(
        &mut self,
        name: &str,
        stack: &mut Vec<String>,
    ) -> std::result::Result<(usize, usize), String> {
        if let Some(&s) = self.sizes.get(name) {
            return Ok(s);
        }
        if stack.iter().any(|s| s == name) {
            return Err(format!(
                "format {} contains itself ({} -> {})",
                shown(name),
                stack
                    .iter()
                    .map(|s| shown(s))
                    .collect::<Vec<_>>()
                    .join(" -> "),
                shown(name)
            ));
        }
        if stack.len() >= MAX_NESTING {
            return Err(format!(
                "formats nest deeper than {MAX_NESTING} levels at {}",
                shown(name)
            ));
        }
        let items = self
            .raw
            .get(name)
            .cloned()
            .ok_or_else(|| format!("no format {} is defined", shown(name)))?;
        stack.push(name.to_string());
        let mut total = 0usize;
        let mut entries = 0usize;
        for it in &items {
            let n = it.array.unwrap_or(1);
            let (one, fields) = match Scalar::of(&it.type_name) {
                Some(s) => (s.size(), 1),
                None => {
                    let (size, fields) = self.size(&it.type_name, stack)?;
                    (size, fields.saturating_mul(n))
                }
            };
            entries = entries.saturating_add(fields);
            total = total.saturating_add(one.saturating_mul(n));
            if total > MAX_PAYLOAD {
                return Err(format!(
                    "format {} is larger than a message can be ({MAX_PAYLOAD} bytes)",
                    shown(name)
                ));
            }
        }
        stack.pop();
        self.sizes.insert(name.to_string(), (total, entries));
        Ok((total, entries))
    }

    /// Format `name` flattened into fields (made once, then shared).
    fn layout(&mut self, name: &str) -> std::result::Result<Arc<Layout>, String> {
        if let Some(l) = self.layouts.get(name) {
            return Ok(l.clone());
        }
        let (size, entries) = self.size(name, &mut Vec::new())?;
        if entries > self.budget {
            return Err(format!(
                "format {} flattens into {entries} fields, more than a log of this size can state",
                shown(name)
            ));
        }
        self.budget -= entries;
        let mut fields = Vec::with_capacity(entries);
        self.flatten(name, "", &mut 0, &mut fields);
        while fields
            .last()
            .is_some_and(|f: &Field| f.name.starts_with("_padding"))
        {
            fields.pop();
        }
        let min_size = fields.last().map_or(0, Field::end);
        let layout = Arc::new(Layout {
            name: name.to_string(),
            fields,
            min_size,
            size,
        });
        self.layouts.insert(name.to_string(), layout.clone());
        Ok(layout)
    }

    /// Appends the fields of format `name` (whose size was checked) under `prefix`.
    fn flatten(&self, name: &str, prefix: &str, offset: &mut usize, out: &mut Vec<Field>) {
        let Some(items) = self.raw.get(name) else {
            return;
        };
        for it in items {
            let name = format!("{prefix}{}", it.name);
            match (Scalar::of(&it.type_name), it.array) {
                (Some(s), array) => {
                    out.push(Field {
                        name,
                        scalar: s,
                        offset: *offset,
                        array,
                    });
                    *offset += s.size() * array.unwrap_or(1);
                }
                (None, None) => self.flatten(&it.type_name, &format!("{name}."), offset, out),
                (None, Some(n)) => {
                    for i in 0..n {
                        self.flatten(&it.type_name, &format!("{name}[{i}]."), offset, out);
                    }
                }
            }
        }
    }
}

/// A parameter stored in the log's definitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Its name (`CAL_GYRO0_XOFF`).
    pub name: String,
    /// Its value (an `int32_t` parameter exactly).
    pub value: f64,
    /// Whether it is an integer parameter.
    pub integer: bool,
}

/// A topic instance that the log subscribed.
#[derive(Debug, Clone)]
pub struct Subscription {
    /// The topic's name (`sensor_gyro`).
    pub topic: String,
    /// Its instance (`multi_id`).
    pub instance: u8,
    /// Its fields.
    pub layout: Arc<Layout>,
    /// Its `uint64_t timestamp` (microseconds), found once for every message of it.
    pub timestamp: Element,
}

impl Subscription {
    /// The timestamp of one of its data messages, microseconds.
    pub fn time_us(&self, payload: &[u8]) -> u64 {
        self.timestamp.unsigned(payload)
    }
}

/// How a read ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// At the end of the file, after a whole message.
    Whole,
    /// Inside a message that the file cuts off, which starts at this offset.
    Cut(u64),
}

/// One message of the data section, as [`ULog::read`] hands it over.
#[derive(Debug)]
pub struct Data<'a> {
    /// The index of its subscription in the read's list (one per `A` message).
    pub slot: usize,
    /// Its subscription.
    pub sub: &'a Subscription,
    /// Its payload after the message id: at least `sub.layout.min_size` bytes.
    pub payload: &'a [u8],
    /// The file offset of its message header, for messages.
    pub offset: u64,
}

/// What [`ULog::read`] hands over, in file order.
#[derive(Debug)]
pub enum Event<'a> {
    /// A new subscription: the caller answers whether its data is wanted.
    Subscribe(&'a Subscription),
    /// A data message of a wanted subscription.
    Data(Data<'a>),
}

/// A ULog file, its definitions read.
#[derive(Debug)]
pub struct ULog {
    input: Input,
    /// The header's timestamp, in microseconds.
    pub start_us: u64,
    formats: Formats,
    params: Vec<Param>,
    info: Vec<(String, String)>,
    appended: Vec<u64>,
    data_start: u64,
    dropouts: (u64, u64),
}

fn le_u16(b: &[u8]) -> u16 {
    u16::from_le_bytes([b[0], b[1]])
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

/// Whether the file starts as a ULog does.
pub fn is_ulog(head: &[u8]) -> bool {
    head.starts_with(MAGIC)
}

impl ULog {
    /// Opens PATH and reads its header and definitions. A file that is not a ULog is a usage
    /// error; damage in the definitions is a data error naming its offset.
    pub fn open(path: &Path) -> Result<ULog> {
        let mut input = Input::open(path)?;
        if !input.fill(16)? || !is_ulog(input.bytes()) {
            return Err(Error::usage(
                input.place(),
                "not a ULog file (no ULog header)",
            ));
        }
        let start_us = le_u64(&input.bytes()[8..16]);
        input.consume(16);
        // Each field takes at least a few bytes of some format message to state; sixteen
        // fields a byte of file is far beyond what PX4 writes (a few hundred a kilobyte).
        let budget = usize::try_from(input.len())
            .unwrap_or(usize::MAX)
            .saturating_mul(16)
            .saturating_add(1 << 16);
        let mut log = ULog {
            input,
            start_us,
            formats: Formats {
                budget,
                ..Formats::default()
            },
            params: Vec::new(),
            info: Vec::new(),
            appended: Vec::new(),
            data_start: 16,
            dropouts: (0, 0),
        };
        log.definitions()?;
        Ok(log)
    }

    /// The size of the file, for a progress bar.
    pub fn size(&self) -> u64 {
        self.input.len()
    }

    /// Called with each amount of the file read.
    pub fn set_progress(&mut self, f: Box<dyn FnMut(u64)>) {
        self.input.set_progress(f);
    }

    /// The parameters as the log's definitions state them (their values at the start).
    pub fn parameters(&self) -> &[Param] {
        &self.params
    }

    /// The information messages (`sys_name`, `ver_hw`, ...), key and value as text.
    pub fn info(&self) -> &[(String, String)] {
        &self.info
    }

    /// The dropouts the last read met: how many, and their durations in milliseconds added up
    /// (the logger writes one where its buffer overflowed and messages were lost).
    pub fn dropouts(&self) -> (u64, u64) {
        self.dropouts
    }

    /// Whether the log has data appended after its first data section.
    pub fn appended(&self) -> &[u64] {
        &self.appended
    }

    fn damage(&self, offset: u64, what: impl Into<String>) -> Error {
        Error::data(format!("{}: offset {offset}", self.input.place()), what)
    }

    /// The next message (its type, offset and payload size, the whole of it in memory), or
    /// how the file ends.
    fn next(&mut self) -> Result<Next> {
        let at = self.input.offset();
        if !self.input.fill(3)? {
            return Ok(match self.input.bytes().len() {
                0 => Next::End,
                _ => Next::Cut(at),
            });
        }
        let b = self.input.bytes();
        let (size, kind) = (usize::from(le_u16(b)), b[2]);
        if !self.input.fill(3 + size)? {
            return Ok(Next::Cut(at));
        }
        Ok(Next::Message(kind, at, size))
    }

    fn definitions(&mut self) -> Result<()> {
        let mut first = true;
        loop {
            let (kind, at, size) = match self.next()? {
                Next::Message(kind, at, size) => (kind, at, size),
                Next::End => break,
                Next::Cut(at) => {
                    return Err(self.damage(at, "the file ends inside its definitions"));
                }
            };
            if matches!(kind, b'A' | b'L' | b'C' | b'D' | b'R' | b'O') {
                break;
            }
            let body = self.input.bytes()[3..3 + size].to_vec();
            let place = format!("{}: offset {at}", self.input.place());
            let bad = |what: String| Error::data(place.clone(), what);
            match kind {
                b'B' if first => self.flag_bits(at, &body)?,
                b'B' => return Err(bad("a flag-bits message after the first message".into())),
                b'F' => {
                    let text = std::str::from_utf8(&body)
                        .map_err(|_| bad("a format that is not UTF-8".into()))?;
                    let (name, items) = parse_format(text).map_err(bad)?;
                    self.formats.raw.insert(name, items);
                }
                b'I' | b'M' | b'P' | b'Q' => self.key_value(kind, &body).map_err(bad)?,
                0 => return Err(bad("a message of type 0: the file is damaged here".into())),
                _ => {}
            }
            first = false;
            self.input.consume(3 + size);
        }
        self.data_start = self.input.offset();
        if let Some(&a) = self.appended.first()
            && a < self.data_start
        {
            return Err(self.damage(
                0,
                format!("appended data at offset {a} lies inside the definitions"),
            ));
        }
        Ok(())
    }

    fn flag_bits(&mut self, at: u64, body: &[u8]) -> Result<()> {
        if body.len() < 40 {
            return Err(self.damage(
                at,
                format!("a flag-bits message of {} bytes (40 needed)", body.len()),
            ));
        }
        let incompat = &body[8..16];
        if incompat[0] & !1 != 0 || incompat[1..].iter().any(|&b| b != 0) {
            return Err(Error::usage(
                self.input.place(),
                format!(
                    "the log sets incompatible flags {} that this reader does not know",
                    gyrocal_core::shown_bytes(incompat)
                ),
            ));
        }
        if incompat[0] & 1 == 1 {
            let mut offsets: Vec<u64> = (0..3).map(|i| le_u64(&body[16 + 8 * i..])).collect();
            while offsets.last() == Some(&0) {
                offsets.pop();
            }
            let len = self.input.len();
            if offsets.windows(2).any(|w| w[1] <= w[0]) || offsets.iter().any(|&o| o > len) {
                return Err(self.damage(
                    at,
                    format!("appended-data offsets {offsets:?} are not increasing within the file's {len} bytes"),
                ));
            }
            self.appended = offsets;
        }
        Ok(())
    }

    /// An information, multiple information, parameter or default parameter message.
    fn key_value(&mut self, kind: u8, body: &[u8]) -> std::result::Result<(), String> {
        let skip = usize::from(matches!(kind, b'M' | b'Q'));
        let body = body.get(skip..).ok_or("an empty message")?;
        let (&klen, rest) = body.split_first().ok_or("an empty message")?;
        let key = rest
            .get(..usize::from(klen))
            .ok_or("a key longer than its message")?;
        let value = &rest[usize::from(klen)..];
        let key = String::from_utf8_lossy(key);
        let (ty, name) = key
            .split_once(' ')
            .ok_or_else(|| format!("key {} has no type", shown(&key)))?;
        match kind {
            b'P' => {
                let (v, integer) = match ty {
                    "float" if value.len() == 4 => (Scalar::F32.read(value), false),
                    "int32_t" if value.len() == 4 => (Scalar::I32.read(value), true),
                    _ => {
                        return Err(format!(
                            "parameter {} of type {} has {} bytes",
                            shown(name),
                            shown(ty),
                            value.len()
                        ));
                    }
                };
                match self.params.iter_mut().find(|p| p.name == name) {
                    Some(p) => p.value = v,
                    None => self.params.push(Param {
                        name: name.to_string(),
                        value: v,
                        integer,
                    }),
                }
            }
            b'I' | b'M' if ty.starts_with("char[") => {
                self.info.push((
                    name.to_string(),
                    String::from_utf8_lossy(value).into_owned(),
                ));
            }
            _ => {}
        }
        Ok(())
    }

    /// Reads the data section from its start, handing over each subscription as the log
    /// makes it (`on` answers true for those whose data it wants) and every data message of
    /// the wanted ones. Returns the subscriptions and how the file ended; damage is an error
    /// after every message before it was handed over.
    pub fn read(
        &mut self,
        on: &mut dyn FnMut(Event<'_>) -> Result<bool>,
    ) -> Result<(Vec<Subscription>, End)> {
        self.input.seek(self.data_start)?;
        let mut subs: Vec<Subscription> = Vec::new();
        // Message id to (slot, wanted), looked up for every data message: a table, not a map.
        let mut ids: Vec<Option<(usize, bool)>> = vec![None; 1 << 16];
        self.dropouts = (0, 0);
        let mut limits = self.appended.clone().into_iter();
        let mut limit = limits.next();
        loop {
            let (kind, at, size) = match self.next()? {
                Next::Message(kind, at, size) => (kind, at, size),
                Next::End => return Ok((subs, End::Whole)),
                Next::Cut(at) => return Ok((subs, End::Cut(at))),
            };
            if let Some(l) = limit
                && at + 3 + size as u64 > l
            {
                // A message that crosses the appended data's offset was cut by the append.
                self.input.seek(l)?;
                limit = limits.next();
                continue;
            }
            let body = &self.input.bytes()[3..3 + size];
            match kind {
                b'A' => {
                    let body = body.to_vec();
                    let sub = self.subscribe(at, &body)?;
                    let id = le_u16(&body[1..3]);
                    let wanted = on(Event::Subscribe(&sub))?;
                    ids[usize::from(id)] = Some((subs.len(), wanted));
                    subs.push(sub);
                }
                b'R' if size >= 2 => {
                    ids[usize::from(le_u16(body))] = None;
                }
                b'O' if size >= 2 => {
                    self.dropouts.0 += 1;
                    self.dropouts.1 += u64::from(le_u16(body));
                }
                b'D' => {
                    if size < 2 {
                        return Err(self.damage(at, "a data message without a message id"));
                    }
                    let id = le_u16(body);
                    let Some((slot, wanted)) = ids[usize::from(id)] else {
                        return Err(self.damage(
                            at,
                            format!("data of message id {id}, which no subscription made"),
                        ));
                    };
                    let payload = &body[2..];
                    let sub = &subs[slot];
                    self.check_size(at, sub, payload)?;
                    if wanted {
                        on(Event::Data(Data {
                            slot,
                            sub,
                            payload,
                            offset: at,
                        }))?;
                    }
                }
                0 => return Err(self.damage(at, "a message of type 0: the file is damaged here")),
                _ => {}
            }
            self.input.consume(3 + size);
        }
    }

    /// A data message's payload must fit its format, with or without the padding at the end.
    fn check_size(&self, at: u64, sub: &Subscription, payload: &[u8]) -> Result<()> {
        if payload.len() < sub.layout.min_size || payload.len() > sub.layout.size {
            return Err(self.damage(
                at,
                format!(
                    "a {} message of {} bytes, where its format has {} (or {} with its padding)",
                    shown(&sub.topic),
                    payload.len(),
                    sub.layout.min_size,
                    sub.layout.size
                ),
            ));
        }
        Ok(())
    }

    fn subscribe(&mut self, at: u64, body: &[u8]) -> Result<Subscription> {
        if body.len() < 4 {
            return Err(self.damage(at, "a subscription message shorter than 4 bytes"));
        }
        let topic = String::from_utf8_lossy(&body[3..])
            .trim_end_matches('\0')
            .to_string();
        let layout = self
            .formats
            .layout(&topic)
            .map_err(|e| self.damage(at, format!("subscription to {}: {e}", shown(&topic))))?;
        // PX4's format rules give every topic a `uint64_t timestamp`.
        let Some(timestamp) = layout
            .field("timestamp")
            .filter(|f| f.scalar == Scalar::U64)
        else {
            return Err(self.damage(
                at,
                format!("topic {} has no uint64_t timestamp", shown(&topic)),
            ));
        };
        Ok(Subscription {
            topic,
            instance: body[0],
            layout,
            timestamp,
        })
    }
}

/// What [`ULog::next`] finds.
enum Next {
    /// A message's type, offset and payload size.
    Message(u8, u64, usize),
    /// The end of the file, after a whole message.
    End,
    /// The end of the file inside the message at this offset.
    Cut(u64),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn formats(list: &[&str]) -> Formats {
        let mut f = Formats {
            budget: 1 << 20,
            ..Formats::default()
        };
        for t in list {
            let (n, items) = parse_format(t).unwrap();
            f.raw.insert(n, items);
        }
        f
    }

    /// Nested formats flatten as pyulog names them, packed, with padding at the end left out.
    #[test]
    fn nested_formats_flatten_packed_and_named_like_pyulog() {
        let mut f = formats(&[
            "esc:uint64_t timestamp;int32_t rpm;uint8_t[4] _padding0;",
            "escs:uint64_t timestamp;esc[2] esc;float[2] v;uint8_t[3] _padding0;",
        ]);
        let l = f.layout("escs").unwrap();
        let names: Vec<String> = l.elements().into_iter().map(|e| e.0).collect();
        assert_eq!(
            &names[..5],
            [
                "timestamp",
                "esc[0].timestamp",
                "esc[0].rpm",
                "esc[0]._padding0[0]",
                "esc[0]._padding0[1]"
            ]
        );
        assert_eq!(l.field("esc[1].rpm").unwrap().offset, 8 + 16 + 8);
        assert_eq!(l.field("v[1]").unwrap().offset, 8 + 32 + 4);
        assert_eq!(l.min_size, 8 + 32 + 8);
        assert_eq!(l.size, 8 + 32 + 8 + 3);
    }

    /// A format that contains itself, directly or through another, is refused by name.
    #[test]
    fn a_format_that_contains_itself_is_refused() {
        let mut f = formats(&["a:uint64_t timestamp;b x;", "b:a y;"]);
        let e = f.layout("a").unwrap_err();
        assert!(e.contains("contains itself"), "{e}");
        let mut f = formats(&["a:uint64_t timestamp;a[3] x;"]);
        assert!(f.layout("a").unwrap_err().contains("contains itself"));
    }

    /// Sizes multiply through nesting and arrays: the check comes before any field is made,
    /// so a format of 65,535^4 fields costs nothing.
    #[test]
    fn a_format_larger_than_a_message_is_refused_before_it_is_made() {
        let mut f = formats(&[
            "a:uint64_t timestamp;b[65535] x;",
            "b:c[65535] y;",
            "c:d[65535] z;",
            "d:double[65535] w;",
        ]);
        assert!(f.layout("a").unwrap_err().contains("larger than a message"));
        assert!(parse_format("a:uint8_t[65536] x;").is_err());
        assert!(parse_format("a:uint8_t[-1] x;").is_err());
        assert!(
            formats(&["a:nosuch x;"])
                .layout("a")
                .unwrap_err()
                .contains("no format")
        );
    }
}
