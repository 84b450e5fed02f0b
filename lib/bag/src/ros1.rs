//! ROS 1 bags, format 2.0.
//!
//! A bag is the line `#ROSBAG V2.0\n` and then records, each a header (fields `name=value`,
//! among them `op`, the record's kind) and data, both length-prefixed, little-endian:
//!
//! ```text
//! 0x03 bag header    index_pos, conn_count, chunk_count (padded to 4096 bytes)
//! 0x05 chunk         compression (none, bz2, lz4), size; data: connection and message records
//! 0x04 index data    after each chunk: (time, offset) of each message of one connection
//! 0x07 connection    conn, topic; data: a header with type, md5sum, message_definition
//! 0x02 message data  conn, time (the log time); data: the serialised message
//! 0x06 chunk info    chunk_pos, start_time, end_time; data: (conn, count) for the chunk
//! ```
//!
//! The index (connections and chunk infos) sits at `index_pos`, after the last chunk, written
//! when the recorder closes the bag. With it, only the chunks that hold a wanted topic are read
//! and `--list` reads no chunk at all; without it (a recorder that died, a cut file) or when it
//! does not parse, the chunks are scanned from the start.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use gyrocal_core::{Error, Result};

use crate::msg::Encoding;
use crate::source::{Feedback, OnMessage, Recording, Topic, Topics};

/// The version line every ROS 1 bag of format 2.0 starts with.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

const OP_MSG_DATA: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;

/// No record of a sane bag comes near this; a length beyond it is damage, not a request to
/// allocate gigabytes.
const MAX_RECORD: u64 = 1 << 31;

/// The most a compressed chunk is believed to inflate. Recorded messages compress by a small
/// factor (their stamps and readings change from one to the next); bz2 and lz4 reach
/// hundreds or more only on long runs of one byte, which is a bomb, not a recording.
const MAX_INFLATION: u64 = 256;

/// The largest inflated size believed for `packed` compressed bytes: [`MAX_INFLATION`] times
/// them, and at least 1 MiB, so that a tiny chunk of a few messages is never refused.
fn inflate_limit(packed: u64) -> u64 {
    packed.saturating_mul(MAX_INFLATION).max(1 << 20)
}

/// Decompresses `decoder` into `out`, at most `size + 1` bytes (one more than stated, so that
/// a chunk that holds more is seen to), growing `out` as the data comes rather than by the
/// stated size.
fn inflate(decoder: impl Read, size: usize, out: &mut Vec<u8>) -> io::Result<()> {
    decoder.take(size as u64 + 1).read_to_end(out).map(|_| ())
}

/// The fields of a record header.
#[derive(Debug, Default)]
struct Header {
    fields: Vec<(Vec<u8>, Vec<u8>)>,
}

/// Goes through the fields of a record header (`len`, `name=value`, ...) in place.
fn each_field<'a>(
    buf: &'a [u8],
    mut f: impl FnMut(&'a [u8], &'a [u8]),
) -> std::result::Result<(), String> {
    let mut rest = buf;
    while !rest.is_empty() {
        let Some((len, tail)) = rest.split_first_chunk::<4>() else {
            return Err("header field length cut off".into());
        };
        let len = u32::from_le_bytes(*len) as usize;
        let field = tail
            .get(..len)
            .ok_or_else(|| format!("header field of {len} bytes runs past the header"))?;
        let eq = field
            .iter()
            .position(|&b| b == b'=')
            .ok_or("header field without '='")?;
        f(&field[..eq], &field[eq + 1..]);
        rest = &tail[len..];
    }
    Ok(())
}

impl Header {
    fn parse(buf: &[u8]) -> std::result::Result<Header, String> {
        let mut fields = Vec::new();
        each_field(buf, |name, value| {
            fields.push((name.to_vec(), value.to_vec()))
        })?;
        Ok(Header { fields })
    }

    fn get(&self, name: &str) -> Option<&[u8]> {
        self.fields
            .iter()
            .find(|(n, _)| n == name.as_bytes())
            .map(|(_, v)| v.as_slice())
    }

    fn bytes<const N: usize>(&self, name: &str) -> std::result::Result<[u8; N], String> {
        let v = self
            .get(name)
            .ok_or_else(|| format!("header has no field {name:?}"))?;
        v.try_into()
            .map_err(|_| format!("header field {name:?} has {} bytes, not {N}", v.len()))
    }

    fn op(&self) -> std::result::Result<u8, String> {
        Ok(self.bytes::<1>("op")?[0])
    }

    fn u32(&self, name: &str) -> std::result::Result<u32, String> {
        Ok(u32::from_le_bytes(self.bytes(name)?))
    }

    fn u64(&self, name: &str) -> std::result::Result<u64, String> {
        Ok(u64::from_le_bytes(self.bytes(name)?))
    }

    fn text(&self, name: &str) -> std::result::Result<String, String> {
        let v = self
            .get(name)
            .ok_or_else(|| format!("header has no field {name:?}"))?;
        Ok(String::from_utf8_lossy(v).into_owned())
    }
}

fn ros_time(b: [u8; 8]) -> i64 {
    let sec = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let nsec = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
    i64::from(sec) * 1_000_000_000 + i64::from(nsec)
}

/// Why a record at the top level of the file could not be read.
enum RecordError {
    /// The file ends inside the record; `op` is known when its header was whole.
    Truncated {
        op: Option<u8>,
        what: String,
    },
    /// The record is there but does not parse.
    Bad(String),
    Io(io::Error),
}

/// A chunk's records, in order: connections and messages.
enum Inner<'a> {
    Connection {
        conn: u32,
        topic: String,
        type_name: String,
    },
    Message {
        conn: u32,
        log_ns: i64,
        data: &'a [u8],
    },
}

/// An open ROS 1 bag.
pub struct Bag {
    path: String,
    file: BufReader<File>,
    len: u64,
    /// The index, when the bag has one that parses.
    index: Option<Index>,
    /// Why the index was not used, for the note on stderr.
    no_index: Option<String>,
    /// Where the bag header says the index starts: the file cut off after it has lost only
    /// (part of) its index, not a message.
    index_pos: Option<u64>,
    feedback: Feedback,
    header_buf: Vec<u8>,
    data_buf: Vec<u8>,
    chunk_buf: Vec<u8>,
}

impl std::fmt::Debug for Bag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bag").field("path", &self.path).finish()
    }
}

#[derive(Debug)]
struct Index {
    connections: HashMap<u32, (String, String)>,
    /// (chunk_pos, per-connection counts), in file order.
    chunks: Vec<(u64, Vec<(u32, u32)>)>,
}

impl Bag {
    /// Opens a bag and reads its index, when it has one that reads.
    pub fn open(path: &Path) -> Result<Bag> {
        let (place, file, len) = crate::source::open_file(path)?;
        let mut bag = Bag {
            path: place,
            file: BufReader::with_capacity(1 << 16, file),
            len,
            index: None,
            no_index: None,
            index_pos: None,
            feedback: Feedback::default(),
            header_buf: Vec::new(),
            data_buf: Vec::new(),
            chunk_buf: Vec::new(),
        };
        match bag.read_index() {
            Ok(index) => bag.index = Some(index),
            Err(why) => bag.no_index = Some(why),
        }
        Ok(bag)
    }

    fn at(&self, pos: u64) -> String {
        format!("{}: byte {pos}", self.path)
    }

    /// Reads the record at `pos` into `header_buf`/`data_buf`; returns the position after it.
    fn record_at(&mut self, pos: u64) -> std::result::Result<(Header, u64), RecordError> {
        self.file
            .seek(SeekFrom::Start(pos))
            .map_err(RecordError::Io)?;
        self.record_here(pos)
    }

    /// Reads the record at the reader's position, which is `pos`.
    fn record_here(&mut self, pos: u64) -> std::result::Result<(Header, u64), RecordError> {
        let (header, hlen, dlen) = self.head_here(pos)?;
        let op = header.op().map_err(RecordError::Bad)?;
        // head_here found at least 8 + hlen bytes left.
        let left = self.len.saturating_sub(pos) - 8 - hlen;
        read_into(&mut self.file, &mut self.data_buf, dlen, left, Some(op))?;
        Ok((header, pos + 8 + hlen + dlen))
    }

    /// The record header at `pos` alone, the reader left after it; returns the header and the
    /// data's length.
    fn header_at(&mut self, pos: u64) -> std::result::Result<(Header, u64), RecordError> {
        self.file
            .seek(SeekFrom::Start(pos))
            .map_err(RecordError::Io)?;
        let (header, _, dlen) = self.head_here(pos)?;
        Ok((header, dlen))
    }

    /// A record's header (into `header_buf`, parsed) and the lengths of its header and data,
    /// at the reader's position `pos`; the reader is left at the data.
    fn head_here(&mut self, pos: u64) -> std::result::Result<(Header, u64, u64), RecordError> {
        let left = self.len.saturating_sub(pos);
        let hlen = read_len(&mut self.file, left, None, "record header length")?;
        if hlen > MAX_RECORD {
            return Err(RecordError::Bad(format!(
                "record header length {hlen} is not believable"
            )));
        }
        read_into(&mut self.file, &mut self.header_buf, hlen, left - 4, None)?;
        let header = Header::parse(&self.header_buf).map_err(RecordError::Bad)?;
        let op = header.op().map_err(RecordError::Bad)?;
        let dlen = read_len(
            &mut self.file,
            left - 4 - hlen,
            Some(op),
            "record data length",
        )?;
        if dlen > MAX_RECORD {
            return Err(RecordError::Bad(format!(
                "record data length {dlen} is not believable"
            )));
        }
        Ok((header, hlen, dlen))
    }

    fn read_index(&mut self) -> std::result::Result<Index, String> {
        let start = MAGIC.len() as u64;
        let (h, _) = self
            .record_at(start)
            .map_err(|e| describe(e, "the bag header"))?;
        if h.op()? != OP_BAG_HEADER {
            return Err("the first record is not the bag header".into());
        }
        let index_pos = h.u64("index_pos")?;
        if index_pos > 0 {
            self.index_pos = Some(index_pos);
        }
        let conn_count = h.u32("conn_count")? as usize;
        let chunk_count = h.u32("chunk_count")? as usize;
        if index_pos == 0 {
            return Err("the bag was not closed (its header points to no index)".into());
        }
        if index_pos >= self.len {
            return Err(format!(
                "the index should start at byte {index_pos} but the file has {} bytes",
                self.len
            ));
        }
        let mut connections = HashMap::new();
        let mut chunks = Vec::new();
        let mut pos = index_pos;
        while pos < self.len {
            let (h, next) = self
                .record_at(pos)
                .map_err(|e| format!("at byte {pos}: {}", describe(e, "an index record")))?;
            match h.op()? {
                OP_CONNECTION => {
                    let (conn, topic, type_name) = connection(&h, &self.data_buf)?;
                    connections.insert(conn, (topic, type_name));
                }
                OP_CHUNK_INFO => {
                    let pos = h.u64("chunk_pos")?;
                    let n = h.u32("count")? as usize;
                    if self.data_buf.len() != 8 * n {
                        return Err(format!(
                            "chunk info at byte {pos} lists {n} connections in {} bytes",
                            self.data_buf.len()
                        ));
                    }
                    let counts = self
                        .data_buf
                        .chunks_exact(8)
                        .map(|c| {
                            (
                                u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                                u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
                            )
                        })
                        .collect();
                    chunks.push((pos, counts));
                }
                op => return Err(format!("record of op {op:#04x} inside the index")),
            }
            pos = next;
        }
        if connections.len() != conn_count || chunks.len() != chunk_count {
            return Err(format!(
                "the index holds {} connections and {} chunk infos, the header says {conn_count} and {chunk_count}",
                connections.len(),
                chunks.len()
            ));
        }
        chunks.sort_by_key(|c| c.0);
        Ok(Index {
            connections,
            chunks,
        })
    }

    /// Decompresses the chunk whose header and data were just read into `chunk_buf`.
    fn unpack_chunk(&mut self, h: &Header, pos: u64) -> Result<()> {
        let bad = |what: String| Error::data(format!("{}: byte {pos}", self.path), what);
        let compression = h.text("compression").map_err(&bad)?;
        let size = h.u32("size").map_err(&bad)? as usize;
        self.chunk_buf.clear();
        let packed = self.data_buf.len();
        if matches!(compression.as_str(), "bz2" | "lz4")
            && size as u64 > inflate_limit(packed as u64)
        {
            return Err(bad(format!(
                "a {compression} chunk of {packed} bytes that says it holds {size}: more than {MAX_INFLATION} times its size, which no IMU recording compresses to"
            )));
        }
        match compression.as_str() {
            "none" => {
                std::mem::swap(&mut self.chunk_buf, &mut self.data_buf);
            }
            // Both decoders stop one byte past the stated size, which the check above has
            // bounded: a chunk that inflates further is found out after that byte.
            "bz2" => inflate(
                bzip2::read::BzDecoder::new(self.data_buf.as_slice()),
                size,
                &mut self.chunk_buf,
            )
            .map_err(|e| bad(format!("bz2 chunk does not decompress: {e}")))?,
            "lz4" => inflate(
                lz4_flex::frame::FrameDecoder::new(self.data_buf.as_slice()),
                size,
                &mut self.chunk_buf,
            )
            .map_err(|e| bad(format!("lz4 chunk does not decompress: {e}")))?,
            other => {
                return Err(bad(format!(
                    "chunk compression {} is not none, bz2 or lz4",
                    gyrocal_core::shown(other)
                )));
            }
        }
        if self.chunk_buf.len() != size {
            return Err(bad(format!(
                "chunk holds {} bytes, its header says {size}",
                self.chunk_buf.len()
            )));
        }
        Ok(())
    }

    /// Goes through the records of the chunk in `chunk_buf`.
    fn each_inner(&self, pos: u64, mut f: impl FnMut(Inner<'_>) -> Result<()>) -> Result<()> {
        let bad = |what: String| {
            Error::data(
                format!("{}: chunk at byte {pos}", self.path),
                format!("{what}; the chunk's earlier messages were read"),
            )
        };
        let mut rest = self.chunk_buf.as_slice();
        while !rest.is_empty() {
            let (header, data, tail) = split_record(rest).map_err(bad)?;
            // Message records, nearly all of a chunk, are read without building a Header.
            if let Some((conn, log_ns)) = message_fields(header).map_err(bad)? {
                f(Inner::Message { conn, log_ns, data })?;
                rest = tail;
                continue;
            }
            let h = Header::parse(header).map_err(bad)?;
            match h.op().map_err(bad)? {
                OP_CONNECTION => {
                    let (conn, topic, type_name) = connection(&h, data).map_err(bad)?;
                    f(Inner::Connection {
                        conn,
                        topic,
                        type_name,
                    })?
                }
                op => return Err(bad(format!("record of op {op:#04x} inside a chunk"))),
            }
            rest = tail;
        }
        Ok(())
    }

    fn advance(&self, bytes: u64) {
        self.feedback.advance(bytes);
    }

    /// Reads by the index: the chunks that hold a wanted connection, in file order.
    fn read_indexed(&mut self, wanted: &[String], on: &mut OnMessage<'_>) -> Result<Vec<Topic>> {
        let Some(index) = self.index.take() else {
            unreachable!("read_indexed is called with an index");
        };
        let mut topics = Topics::default();
        let mut slot: HashMap<u32, (usize, &str)> = HashMap::new();
        let mut conns: Vec<_> = index.connections.iter().collect();
        conns.sort_by_key(|(c, _)| **c);
        for (&conn, (topic, type_name)) in conns {
            topics.add(topic, type_name, Some(Encoding::Ros1));
            if let Some(w) = wanted.iter().position(|t| t == topic) {
                slot.insert(conn, (w, type_name));
            }
        }
        let result = (|| {
            for (pos, counts) in &index.chunks {
                for &(conn, n) in counts {
                    if let Some((topic, _)) = index.connections.get(&conn) {
                        let i = topics.add(topic, "", None);
                        topics.list[i].count += u64::from(n);
                    }
                }
                if !counts.iter().any(|(c, _)| slot.contains_key(c)) {
                    continue;
                }
                let (h, next) = self
                    .record_at(*pos)
                    .map_err(|e| self.record_error(e, *pos))?;
                if h.op().ok() != Some(OP_CHUNK) {
                    return Err(Error::data(
                        self.at(*pos),
                        "the index points to a record that is not a chunk",
                    ));
                }
                self.advance(next - pos);
                self.unpack_chunk(&h, *pos)?;
                self.each_inner(*pos, |r| {
                    if let Inner::Message { conn, log_ns, data } = r
                        && let Some(&(w, ty)) = slot.get(&conn)
                    {
                        on(w, ty, log_ns, Encoding::Ros1, data)?;
                    }
                    Ok(())
                })?;
            }
            Ok(())
        })();
        self.index = Some(index);
        result.map(|()| topics.list)
    }

    /// Reads every record from the start, chunk after chunk.
    fn read_scan(
        &mut self,
        wanted: &[String],
        on: &mut OnMessage<'_>,
        list_only: bool,
    ) -> Result<Vec<Topic>> {
        let mut seen = Scanned {
            topics: Topics::default(),
            conns: HashMap::new(),
            wanted,
        };
        let mut pos = MAGIC.len() as u64;
        self.file
            .seek(SeekFrom::Start(pos))
            .map_err(|e| Error::io(&self.path, e))?;
        let mut chunks = 0u64;
        while pos < self.len {
            let (h, next) = match self.record_here(pos) {
                Ok(r) => r,
                // The file ends inside the index, after the last chunk: every message is read.
                // Only the bag header's index position tells the index from the index-data
                // records that follow every chunk (both hold the same kinds of record).
                // Still a cut file: exit 1, with every record written.
                Err(RecordError::Truncated { .. })
                    if self.index_pos.is_some_and(|at| pos >= at) =>
                {
                    return Err(Error::data(
                        self.at(pos),
                        "the file is cut off inside its index, after the last chunk: every message was read and written",
                    ));
                }
                Err(e) => return Err(self.record_error(e, pos)),
            };
            self.advance(next - pos);
            let op = h.op().map_err(|e| Error::data(self.at(pos), e))?;
            match op {
                OP_CHUNK => {
                    chunks += 1;
                    self.scan_chunk(&h, pos, &mut seen, on, list_only)?;
                }
                OP_CONNECTION => {
                    let (conn, topic, type_name) =
                        connection(&h, &self.data_buf).map_err(|e| Error::data(self.at(pos), e))?;
                    seen.connection(conn, &topic, &type_name);
                }
                OP_BAG_HEADER | OP_INDEX_DATA | OP_CHUNK_INFO => {}
                OP_MSG_DATA => {
                    return Err(Error::data(
                        self.at(pos),
                        "a message outside any chunk (only chunked bags, format 2.0, are read)",
                    ));
                }
                op => {
                    return Err(Error::data(
                        self.at(pos),
                        format!("record of unknown op {op:#04x}"),
                    ));
                }
            }
            pos = next;
        }
        self.check_scan_end(pos)?;
        if chunks == 0 && self.len > MAGIC.len() as u64 + 4096 {
            self.feedback
                .note(&format!("{}: the bag holds no chunk", self.path));
        }
        Ok(seen.topics.list)
    }

    /// The chunk of header H at byte POS, unpacked and read record by record.
    fn scan_chunk(
        &mut self,
        h: &Header,
        pos: u64,
        seen: &mut Scanned<'_>,
        on: &mut OnMessage<'_>,
        list_only: bool,
    ) -> Result<()> {
        self.unpack_chunk(h, pos)?;
        let mut found = Vec::new();
        self.each_inner(pos, |r| {
            match r {
                Inner::Connection {
                    conn,
                    topic,
                    type_name,
                } => found.push((conn, topic, type_name)),
                Inner::Message { conn, log_ns, data } => {
                    // A connection record comes before its first message; those met in this
                    // chunk are registered as the chunk goes.
                    for (c, topic, type_name) in found.drain(..) {
                        seen.connection(c, &topic, &type_name);
                    }
                    let Some(&(i, w)) = seen.conns.get(&conn) else {
                        return Err(Error::data(
                            format!("{}: chunk at byte {pos}", self.path),
                            format!(
                                "message of connection {conn}, which no connection record defines"
                            ),
                        ));
                    };
                    seen.topics.list[i].saw(log_ns);
                    if let (Some(w), false) = (w, list_only) {
                        let ty = &seen.topics.list[i].type_name;
                        on(w, ty, log_ns, Encoding::Ros1, data)?;
                    }
                }
            }
            Ok(())
        })?;
        for (c, topic, type_name) in found {
            seen.connection(c, &topic, &type_name);
        }
        Ok(())
    }

    /// Refuses a scan that ended at POS before the index the bag header points to, or a bag
    /// whose index was damaged.
    fn check_scan_end(&self, pos: u64) -> Result<()> {
        if let Some(at) = self.index_pos {
            if pos < at {
                return Err(Error::data(
                    self.at(pos),
                    format!(
                        "the file ends here, before the index at byte {at} that its header points to: it is cut off; every message before it was written"
                    ),
                ));
            }
            // Closed by its recorder, yet its index does not read: cut inside the index at a
            // record's end, or damaged there.
            if let Some(why) = &self.no_index {
                return Err(Error::data(
                    &self.path,
                    format!(
                        "the index that the bag header points to is damaged or cut off ({why}): every message was read and written"
                    ),
                ));
            }
        }
        Ok(())
    }

    fn record_error(&self, e: RecordError, pos: u64) -> Error {
        match e {
            RecordError::Io(e) => Error::io(self.at(pos), e),
            RecordError::Truncated { op, what } => {
                let kind = match op {
                    Some(OP_CHUNK) => "chunk",
                    Some(_) => "record",
                    None => "record",
                };
                Error::data(
                    self.at(pos),
                    format!(
                        "{kind} truncated, the file is cut off: {what} (the file has {} bytes); every message before it was written",
                        self.len
                    ),
                )
            }
            RecordError::Bad(what) => Error::data(self.at(pos), what),
        }
    }

    /// Per-topic counts and log times from the index-data records after each chunk, reading
    /// no chunk's data.
    fn list_indexed(&mut self) -> std::result::Result<Vec<Topic>, String> {
        let Some(index) = self.index.take() else {
            return Err("no index".into());
        };
        let result = (|| {
            let mut topics = Topics::default();
            let mut conns: Vec<_> = index.connections.iter().collect();
            conns.sort_by_key(|(c, _)| **c);
            let mut of_conn = HashMap::new();
            for (&conn, (topic, type_name)) in conns {
                of_conn.insert(conn, topics.add(topic, type_name, Some(Encoding::Ros1)));
            }
            for (pos, counts) in &index.chunks {
                let (_, dlen) = self
                    .header_at(*pos)
                    .map_err(|e| format!("at byte {pos}: {}", describe(e, "a chunk")))?;
                let mut at = self.file.stream_position().map_err(|e| e.to_string())? + dlen;
                // One index-data record per connection of the chunk follows it.
                for _ in 0..counts.len() {
                    let (h, next) = self
                        .record_at(at)
                        .map_err(|e| format!("at byte {at}: {}", describe(e, "index data")))?;
                    if h.op()? != OP_INDEX_DATA {
                        return Err(format!("at byte {at}: expected index data after a chunk"));
                    }
                    let conn = h.u32("conn")?;
                    let &i = of_conn
                        .get(&conn)
                        .ok_or_else(|| format!("index data of unknown connection {conn}"))?;
                    for e in self.data_buf.chunks_exact(12) {
                        let t = ros_time([e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7]]);
                        topics.list[i].saw(t);
                    }
                    at = next;
                }
            }
            Ok(topics.list)
        })();
        self.index = Some(index);
        result
    }
}

impl Recording for Bag {
    fn indexed_topics(&mut self) -> Result<Option<Vec<Topic>>> {
        Ok(self.index.as_ref().map(|index| {
            let mut topics = Topics::default();
            let mut conns: Vec<_> = index.connections.iter().collect();
            conns.sort_by_key(|(c, _)| **c);
            for (_, (topic, type_name)) in conns {
                topics.add(topic, type_name, Some(Encoding::Ros1));
            }
            topics.list
        }))
    }

    fn read(&mut self, wanted: &[String], on: &mut OnMessage<'_>) -> Result<Vec<Topic>> {
        if self.index.is_some() {
            self.read_indexed(wanted, on)
        } else {
            if let Some(why) = &self.no_index {
                self.feedback
                    .note(&format!("{}: scanning the chunks: {why}", self.path));
            }
            self.read_scan(wanted, on, false)
        }
    }

    fn list(&mut self) -> Result<Vec<Topic>> {
        if self.index.is_some() {
            match self.list_indexed() {
                Ok(topics) => return Ok(topics),
                Err(why) => self.no_index = Some(format!("the index data does not parse: {why}")),
            }
        }
        if let Some(why) = &self.no_index {
            self.feedback
                .note(&format!("{}: scanning the chunks: {why}", self.path));
        }
        self.read_scan(&[], &mut |_, _, _, _, _| Ok(()), true)
    }

    fn size(&self) -> u64 {
        self.len
    }

    fn set_feedback(&mut self, feedback: Feedback) {
        self.feedback = feedback;
    }
}

fn describe(e: RecordError, what: &str) -> String {
    match e {
        RecordError::Truncated { what: w, .. } => format!("{what} is cut off ({w})"),
        RecordError::Bad(w) => format!("{what} does not parse ({w})"),
        RecordError::Io(e) => format!("{what} could not be read ({e})"),
    }
}

/// A connection record's id, topic and type (the type is in the data, a header of its own).
fn connection(h: &Header, data: &[u8]) -> std::result::Result<(u32, String, String), String> {
    let conn = h.u32("conn")?;
    let topic = h.text("topic")?;
    let inner = Header::parse(data)?;
    let type_name = inner.text("type")?;
    Ok((conn, topic, type_name))
}

/// The connection and log time of a message-data record's header, or None for another op;
/// reads the fields in place.
fn message_fields(header: &[u8]) -> std::result::Result<Option<(u32, i64)>, String> {
    let (mut op, mut conn, mut time) = (None, None, None);
    each_field(header, |name, v| match name {
        b"op" => op = v.first().copied(),
        b"conn" => conn = <[u8; 4]>::try_from(v).ok().map(u32::from_le_bytes),
        b"time" => time = <[u8; 8]>::try_from(v).ok().map(ros_time),
        _ => {}
    })?;
    match op {
        Some(OP_MSG_DATA) => match (conn, time) {
            (Some(c), Some(t)) => Ok(Some((c, t))),
            _ => Err("message record without a 4-byte conn or an 8-byte time".into()),
        },
        Some(_) => Ok(None),
        None => Err("record header without op".into()),
    }
}

/// A record split off the front of a chunk's bytes: (header, data, the bytes after it).
type Split<'a> = (&'a [u8], &'a [u8], &'a [u8]);

/// Splits one record off the front of a chunk's bytes.
fn split_record(buf: &[u8]) -> std::result::Result<Split<'_>, String> {
    let take = |b: &'_ [u8]| -> std::result::Result<(usize, usize), String> {
        let (len, _) = b.split_first_chunk::<4>().ok_or("record length cut off")?;
        let len = u32::from_le_bytes(*len) as usize;
        if len > b.len() - 4 {
            return Err(format!(
                "record of {len} bytes runs past the chunk's end ({} bytes left)",
                b.len() - 4
            ));
        }
        Ok((4, len))
    };
    let (o, hlen) = take(buf)?;
    let header = &buf[o..o + hlen];
    let rest = &buf[o + hlen..];
    let (o, dlen) = take(rest)?;
    Ok((header, &rest[o..o + dlen], &rest[o + dlen..]))
}

fn read_len(
    r: &mut impl Read,
    left: u64,
    op: Option<u8>,
    what: &str,
) -> std::result::Result<u64, RecordError> {
    if left < 4 {
        return Err(RecordError::Truncated {
            op,
            what: format!("{what} cut off"),
        });
    }
    let mut b = [0u8; 4];
    r.read_exact(&mut b).map_err(RecordError::Io)?;
    Ok(u64::from(u32::from_le_bytes(b)))
}

fn read_into(
    r: &mut impl Read,
    buf: &mut Vec<u8>,
    n: u64,
    left: u64,
    op: Option<u8>,
) -> std::result::Result<(), RecordError> {
    if n > left {
        return Err(RecordError::Truncated {
            op,
            what: format!("it needs {n} bytes, {left} are left"),
        });
    }
    // n <= left <= the file's length, and MAX_RECORD bounds it below usize on 64 bits.
    buf.resize(n as usize, 0);
    r.read_exact(buf).map_err(RecordError::Io)
}
/// What a scan from the start has met: the topics, and each connection's topic and place
/// among the topics asked for.
struct Scanned<'w> {
    topics: Topics,
    /// Connection id -> (topic index, wanted index).
    conns: HashMap<u32, (usize, Option<usize>)>,
    wanted: &'w [String],
}

impl Scanned<'_> {
    fn connection(&mut self, conn: u32, topic: &str, type_name: &str) {
        let i = self.topics.add(topic, type_name, Some(Encoding::Ros1));
        let w = self.wanted.iter().position(|t| t == topic);
        self.conns.insert(conn, (i, w));
    }
}
