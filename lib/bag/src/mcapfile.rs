//! MCAP files, alone or as the storage of a ROS 2 bag.
//!
//! Messages are read from the start, chunk after chunk, each chunk's CRC checked before any of
//! its messages is handed over, and the file's end checked after the last. With a summary
//! section whose CRC matches, the topics are known before the read and `--list` takes its
//! counts from the summary's statistics and message indexes; without one (a recorder that
//! died, a writer told to skip it) or when it does not read, `--list` reads the file through.
//!
//! The `mcap` crate frames the records and checks the data section's CRC; chunks are
//! inflated here, no further than their header states. Every record, of the file or of a
//! chunk, is checked by [`crate::mcaprec::check`] before the crate parses it, since the crate
//! believes the lengths inside a record.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use gyrocal_core::{Error, Result, shown};
use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::mcaprec;
use crate::msg::Encoding;
use crate::source::{Feedback, OnMessage, Recording, Topic, Topics};

/// The first bytes of every MCAP file.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// See [`Mcap::record_limit`].
const RECORD_LIMIT: usize = 1 << 30;

/// The most a compressed chunk is believed to inflate (see the ROS 1 reader's bound of the
/// same name): a chunk that states more is a bomb.
const MAX_INFLATION: usize = 256;

/// The Footer record and the closing magic: opcode, length, three fields, magic.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 20 + 8;

/// What the summary section tells: the channels, their message counts, the chunks.
#[derive(Debug, Default)]
struct Summary {
    /// (channel id, topic, schema name, message encoding), in the summary's order.
    channels: Vec<(u16, String, String, String)>,
    counts: Option<HashMap<u16, u64>>,
    /// (chunk start, chunk length, message index length) of each chunk.
    chunks: Vec<(u64, u64, u64)>,
}

/// An open MCAP file.
pub struct Mcap {
    path: String,
    file: File,
    len: u64,
    summary: Option<Summary>,
    /// Why the summary was not used, for the note on stderr.
    no_summary: Option<String>,
    feedback: Feedback,
}

impl std::fmt::Debug for Mcap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mcap").field("path", &self.path).finish()
    }
}

impl Mcap {
    /// Opens an MCAP file and reads its summary, when it has one that reads.
    pub fn open(path: &Path) -> Result<Mcap> {
        let (place, mut file, len) = crate::source::open_file(path)?;
        let (summary, no_summary) = match read_summary(&mut file, len) {
            Ok(Some(s)) if !s.chunks.is_empty() => (Some(s), None),
            Ok(Some(_)) => (None, Some("its summary indexes no chunk".to_string())),
            Ok(None) => (None, Some("it has no summary section".to_string())),
            Err(e) => (None, Some(format!("its summary does not read ({e})"))),
        };
        Ok(Mcap {
            path: place,
            file,
            len,
            summary,
            no_summary,
            feedback: Feedback::default(),
        })
    }

    /// The longest record believed, compressed or inflated: no record is longer than the
    /// file, no chunk inflates to more than [`MAX_INFLATION`] times the file, and none of an
    /// IMU recording comes near 1 GiB. A length beyond it is an error before anything is
    /// allocated or decompressed.
    fn record_limit(&self) -> usize {
        usize::try_from(self.len)
            .unwrap_or(usize::MAX)
            .saturating_mul(MAX_INFLATION)
            .clamp(1 << 20, RECORD_LIMIT)
    }

    fn note_scan(&self) {
        if let Some(why) = &self.no_summary {
            self.feedback
                .note(&format!("{}: reading from the start: {why}", self.path));
        }
    }

    fn damaged(&self, e: impl std::fmt::Display) -> Error {
        Error::data(
            &self.path,
            format!("{e}; every message before it was written"),
        )
    }

    fn summary_topics(summary: &Summary) -> Topics {
        let mut topics = Topics::default();
        for (id, topic, ty, encoding) in &summary.channels {
            let i = topics.add(topic, ty, Encoding::of(encoding));
            if let Some(counts) = &summary.counts {
                topics.list[i].count += counts.get(id).copied().unwrap_or(0);
            }
        }
        topics
    }

    fn read_linear(
        &mut self,
        wanted: &[String],
        on: &mut OnMessage<'_>,
        list_only: bool,
    ) -> Result<Vec<Topic>> {
        if list_only {
            self.note_scan();
        }
        let mut input = self.reader_at_start()?;
        let mut seen = Linear {
            wanted,
            list_only,
            topics: Topics::default(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
        };
        let mut reader = LinearReader::new_with_options(self.linear_options());
        let mut past_data_end = false;
        let mut chunks = 0u64;
        // One buffer and one zstd context for every chunk.
        let mut scratch = Vec::new();
        let mut zstd = None;
        while let Some(event) = reader.next_event() {
            let (opcode, body) = match event.map_err(|e| self.damaged(e))? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = input
                        .read(reader.insert(need))
                        .map_err(|e| Error::io(&self.path, e))?;
                    reader.notify_read(n);
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            mcaprec::check(opcode, body).map_err(|e| self.damaged(e))?;
            if past_data_end {
                // The summary repeats what the data section told; only its framing (and the
                // file's end, which the reader checks) matters here.
                continue;
            }
            match opcode {
                op::CHUNK => {
                    chunks += 1;
                    let records = self.inflate(body, chunks, &mut scratch, &mut zstd)?;
                    for record in mcaprec::Records::new(records, 0, Some(chunks)) {
                        let (opcode, body) = record.map_err(|e| self.damaged(e))?;
                        seen.record(self, opcode, body, on)?;
                    }
                }
                op::DATA_END => past_data_end = true,
                _ => seen.record(self, opcode, body, on)?,
            }
        }
        Ok(seen.topics.list)
    }

    /// The file from its first byte, its reads reported as progress.
    fn reader_at_start(&self) -> Result<Counting<BufReader<File>>> {
        let file = self
            .file
            .try_clone()
            .and_then(|mut f| f.seek(SeekFrom::Start(0)).map(|_| f))
            .map_err(|e| Error::io(&self.path, e))?;
        Ok(Counting {
            inner: BufReader::with_capacity(1 << 16, file),
            feedback: self.feedback.clone(),
        })
    }

    /// The crate frames the records and checks the data section's CRC at its end; chunks
    /// come whole, to be checked, inflated and walked here (the crate's own walk of a chunk
    /// believes the lengths of the records inside it).
    fn linear_options(&self) -> LinearReaderOptions {
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_record_length_limit(self.record_limit())
    }

    /// The records of chunk N (counted from 1), from the body of its record: inflated to no
    /// more than its header states (which must be believable for the file), and its CRC
    /// checked when the writer stored one.
    fn inflate<'a>(
        &self,
        body: &'a [u8],
        n: u64,
        scratch: &'a mut Vec<u8>,
        zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
    ) -> Result<&'a [u8]> {
        let Record::Chunk { header, data } =
            mcap::parse_record(op::CHUNK, body).map_err(|e| self.damaged(e))?
        else {
            return Err(self.damaged(format!("chunk {n} is not a chunk")));
        };
        let want = header.uncompressed_size;
        let limit = self.record_limit() as u64;
        if want > limit {
            return Err(self.damaged(format!(
                "chunk {n} states {want} bytes inflated, more than the {limit} believed of a file of {} bytes",
                self.len
            )));
        }
        // parse_record borrows the chunk's data from BODY; the slice is taken out of the Cow
        // so that the walk below keeps BODY's lifetime. A copy is never made.
        let data: &'a [u8] = match data {
            std::borrow::Cow::Borrowed(d) => d,
            std::borrow::Cow::Owned(_) => {
                return Err(self.damaged(format!("chunk {n}: its data was not borrowed")));
            }
        };
        let out = scratch;
        out.clear();
        // What the header states is reserved at once (it is bounded above), but only if the
        // allocator grants it: a refusal is an error, not an abort.
        let read = match header.compression.as_str() {
            "" => {
                let whole = &data[..data.len().min(want as usize + 1)];
                if whole.len() as u64 == want {
                    return self.check_crc(whole, header.uncompressed_crc, n);
                }
                out.extend_from_slice(whole);
                Ok(out.len())
            }
            "zstd" => self.reserve(out, want, n).and_then(|()| {
                let d = match zstd {
                    Some(d) => d,
                    None => zstd.insert(
                        zstd::bulk::Decompressor::new()
                            .map_err(|e| self.damaged(format!("zstd: {e}")))?,
                    ),
                };
                Ok(d.decompress_to_buffer(data, out))
            })?,
            "lz4" => self.reserve(out, want, n).map(|()| {
                lz4_flex::frame::FrameDecoder::new(data)
                    .take(want + 1)
                    .read_to_end(out)
            })?,
            other => {
                return Err(self.damaged(format!(
                    "chunk {n} is compressed with {}, which is not read here (none, zstd and lz4 are)",
                    shown(other)
                )));
            }
        };
        read.map_err(|e| self.damaged(format!("chunk {n} does not inflate ({e})")))?;
        if out.len() as u64 != want {
            return Err(self.damaged(format!(
                "chunk {n} inflates to {}{} bytes where its header states {want}",
                if out.len() as u64 > want {
                    "more than "
                } else {
                    ""
                },
                out.len().min(want as usize)
            )));
        }
        self.check_crc(out, header.uncompressed_crc, n)
    }

    /// Room for WANT bytes in OUT, or an error naming chunk N if the allocator refuses it.
    fn reserve(&self, out: &mut Vec<u8>, want: u64, n: u64) -> Result<()> {
        out.try_reserve_exact(want as usize).map_err(|_| {
            self.damaged(format!(
                "chunk {n} states {want} bytes inflated, more than can be reserved"
            ))
        })
    }

    /// RECORDS, the inflated chunk N, if their CRC is STATED (or none was stored).
    fn check_crc<'a>(&self, records: &'a [u8], stated: u32, n: u64) -> Result<&'a [u8]> {
        let crc = crc32fast::hash(records);
        if stated != 0 && crc != stated {
            return Err(self.damaged(format!(
                "chunk {n}'s CRC is {crc:#010x}, its header states {stated:#010x}"
            )));
        }
        Ok(records)
    }
}

/// What the linear read has met so far, and what it was asked for.
struct Linear<'w> {
    wanted: &'w [String],
    list_only: bool,
    topics: Topics,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Channel>,
}

impl Linear<'_> {
    /// One record of the data section (or of a chunk), its layout checked.
    fn record(
        &mut self,
        file: &Mcap,
        opcode: u8,
        body: &[u8],
        on: &mut OnMessage<'_>,
    ) -> Result<()> {
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
            return Ok(());
        }
        match mcap::parse_record(opcode, body).map_err(|e| file.damaged(e))? {
            Record::Schema { header, .. } => {
                self.schemas.entry(header.id).or_insert(header.name);
            }
            Record::Channel(c) => {
                let ty = schema_name(&self.schemas, c.schema_id)
                    .map_err(|e| file.damaged(e))?
                    .to_string();
                if let Some(seen) = self.channels.get(&c.id) {
                    if seen.topic != c.topic {
                        return Err(file.damaged(format!(
                            "channel {} is defined twice, as {} and as {}",
                            c.id,
                            shown(&seen.topic),
                            shown(&c.topic)
                        )));
                    }
                    return Ok(());
                }
                let encoding = Encoding::of(&c.message_encoding);
                let topic_index = self.topics.add(&c.topic, &ty, encoding);
                let wanted_as = self.wanted.iter().position(|t| *t == c.topic);
                let channel = Channel {
                    topic: c.topic,
                    topic_index,
                    wanted_as,
                    encoding,
                    ty,
                };
                self.channels.insert(c.id, channel);
            }
            Record::Message { header, data } => {
                let Some(c) = self.channels.get(&header.channel_id) else {
                    return Err(file.damaged(format!(
                        "a message on channel {}, which no Channel record before it defines",
                        header.channel_id
                    )));
                };
                let t = log_ns(header.log_time);
                self.topics.list[c.topic_index].saw(t);
                if let (Some(w), Some(enc), false) = (c.wanted_as, c.encoding, self.list_only) {
                    on(w, &c.ty, t, enc, &data)?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// A channel met in the data section.
struct Channel {
    topic: String,
    topic_index: usize,
    /// Its place among the topics asked for, if asked for.
    wanted_as: Option<usize>,
    encoding: Option<Encoding>,
    ty: String,
}

/// The name of schema ID, "" for 0 (no schema); an id no Schema record defined is damage.
fn schema_name(schemas: &HashMap<u16, String>, id: u16) -> std::result::Result<&str, String> {
    if id == 0 {
        return Ok("");
    }
    schemas.get(&id).map(String::as_str).ok_or_else(|| {
        format!("a channel names schema {id}, which no Schema record before it defines")
    })
}

impl Mcap {
    /// Per-channel counts and log times from the message index records after each chunk,
    /// reading no chunk's data.
    fn list_indexed(&mut self) -> std::result::Result<Vec<Topic>, String> {
        let Some(summary) = self.summary.as_ref() else {
            return Err("no summary".into());
        };
        let mut topics = Topics::default();
        let mut of_channel = HashMap::new();
        for (id, topic, ty, encoding) in &summary.channels {
            of_channel.insert(*id, topics.add(topic, ty, Encoding::of(encoding)));
        }
        let mut buf = Vec::new();
        for &(chunk_start, chunk_length, len) in &summary.chunks {
            let start = chunk_start.saturating_add(chunk_length);
            if start.saturating_add(len) > self.len || len > 1 << 30 {
                return Err(format!(
                    "a message index at bytes {start}.. lies outside the file"
                ));
            }
            buf.resize(len as usize, 0);
            self.file
                .seek(SeekFrom::Start(start))
                .and_then(|_| self.file.read_exact(&mut buf))
                .map_err(|e| e.to_string())?;
            for record in mcaprec::Records::new(&buf, start, None) {
                let (opcode, body) = record?;
                if opcode != op::MESSAGE_INDEX {
                    continue;
                }
                if let Record::MessageIndex(index) =
                    mcap::parse_record(opcode, body).map_err(|e| e.to_string())?
                {
                    let &i = of_channel.get(&index.channel_id).ok_or_else(|| {
                        format!("message index of unknown channel {}", index.channel_id)
                    })?;
                    for e in &index.records {
                        topics.list[i].saw(log_ns(e.log_time));
                    }
                }
            }
        }
        Ok(topics.list)
    }
}

impl Recording for Mcap {
    fn indexed_topics(&mut self) -> Result<Option<Vec<Topic>>> {
        Ok(self.summary.as_ref().map(|s| Self::summary_topics(s).list))
    }

    fn read(&mut self, wanted: &[String], on: &mut OnMessage<'_>) -> Result<Vec<Topic>> {
        self.read_linear(wanted, on, false)
    }

    fn list(&mut self) -> Result<Vec<Topic>> {
        if self.summary.is_some() {
            match self.list_indexed() {
                Ok(topics) => return Ok(topics),
                Err(why) => {
                    self.no_summary = Some(format!("its message indexes do not read ({why})"))
                }
            }
        }
        self.read_linear(&[], &mut |_, _, _, _, _| Ok(()), true)
    }

    fn size(&self) -> u64 {
        self.len
    }

    fn set_feedback(&mut self, feedback: Feedback) {
        self.feedback = feedback;
    }
}

/// MCAP times are u64 nanoseconds; beyond i64 (the year 2262) they are clamped.
fn log_ns(t: u64) -> i64 {
    i64::try_from(t).unwrap_or(i64::MAX)
}

/// The summary section, found through the Footer, its CRC checked when the writer stored
/// one, and every record in it checked before it is parsed. `None` when the file has none.
fn read_summary(file: &mut File, len: u64) -> std::result::Result<Option<Summary>, String> {
    let Some((summary_start, stated_crc)) = read_footer(file, len)? else {
        return Ok(None);
    };
    let footer_at = len - FOOTER_AND_MAGIC;
    let summary_len = footer_at - summary_start;
    if summary_len > RECORD_LIMIT as u64 {
        return Err(format!(
            "it states {summary_len} bytes, more than is believed"
        ));
    }
    // The CRC covers the summary and the footer up to the CRC itself.
    let mut bytes = vec![0u8; summary_len as usize + 1 + 8 + 16];
    file.seek(SeekFrom::Start(summary_start))
        .and_then(|_| file.read_exact(&mut bytes))
        .map_err(|e| e.to_string())?;
    let crc = crc32fast::hash(&bytes);
    if stated_crc != 0 && crc != stated_crc {
        return Err(format!(
            "its CRC is {crc:#010x}, the footer states {stated_crc:#010x}"
        ));
    }
    bytes.truncate(summary_len as usize);
    summary_of(&bytes, summary_start).map(Some)
}

/// The Footer's summary start and summary CRC; `None` when it says there is no summary.
fn read_footer(file: &mut File, len: u64) -> std::result::Result<Option<(u64, u32)>, String> {
    if len < MAGIC.len() as u64 + FOOTER_AND_MAGIC {
        return Err("the file is too short for a footer".into());
    }
    let footer_at = len - FOOTER_AND_MAGIC;
    let mut footer = [0u8; FOOTER_AND_MAGIC as usize];
    file.seek(SeekFrom::Start(footer_at))
        .and_then(|_| file.read_exact(&mut footer))
        .map_err(|e| e.to_string())?;
    let word = |at: usize| {
        let mut le = [0u8; 8];
        le.copy_from_slice(&footer[at..at + 8]);
        u64::from_le_bytes(le)
    };
    if footer[0] != op::FOOTER || word(1) != 20 || &footer[29..] != MAGIC {
        return Err("it does not end with a Footer record and the magic".into());
    }
    let summary_start = word(9);
    let stated_crc = u32::from_le_bytes([footer[25], footer[26], footer[27], footer[28]]);
    if summary_start == 0 {
        return Ok(None);
    }
    if summary_start < MAGIC.len() as u64 || summary_start > footer_at {
        return Err(format!(
            "the footer places it at byte {summary_start}, outside the file's records"
        ));
    }
    Ok(Some((summary_start, stated_crc)))
}

/// The summary section's BYTES, which start at byte BASE of the file, read: every record
/// checked before it is parsed.
fn summary_of(bytes: &[u8], base: u64) -> std::result::Result<Summary, String> {
    let mut summary = Summary::default();
    let mut schemas = HashMap::new();
    let mut channels = Vec::new();
    for record in mcaprec::Records::new(bytes, base, None) {
        let (opcode, body) = record?;
        if !matches!(
            opcode,
            op::SCHEMA | op::CHANNEL | op::STATISTICS | op::CHUNK_INDEX
        ) {
            continue;
        }
        match mcap::parse_record(opcode, body).map_err(|e| e.to_string())? {
            Record::Schema { header, .. } => {
                schemas.entry(header.id).or_insert(header.name);
            }
            Record::Channel(c) => channels.push(c),
            Record::Statistics(s) => {
                summary.counts = Some(s.channel_message_counts.into_iter().collect());
            }
            Record::ChunkIndex(c) => {
                summary
                    .chunks
                    .push((c.chunk_start_offset, c.chunk_length, c.message_index_length))
            }
            _ => {}
        }
    }
    channels.sort_by_key(|c| c.id);
    channels.dedup_by_key(|c| c.id);
    for c in channels {
        let ty = schema_name(&schemas, c.schema_id)?.to_string();
        summary
            .channels
            .push((c.id, c.topic, ty, c.message_encoding));
    }
    Ok(summary)
}

/// A reader that reports the bytes it hands over.
struct Counting<R> {
    inner: R,
    feedback: Feedback,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.feedback.advance(n as u64);
        Ok(n)
    }
}
