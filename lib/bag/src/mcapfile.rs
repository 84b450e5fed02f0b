//! MCAP files, alone or as the storage of a ROS 2 bag, read with the `mcap` crate.
//!
//! Messages are read from the start, chunk after chunk, each chunk's CRC checked before any of
//! its messages is handed over. With a summary section, the topics are known before the read
//! and `--list` takes its counts from the summary's statistics and message indexes; without
//! one (a recorder that died, a writer told to skip it) or when it does not parse, `--list`
//! reads the file through.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use gyrocal_core::{Error, Result};
use mcap::Summary;
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::msg::Encoding;
use crate::source::{Feedback, OnMessage, Recording, Topic, Topics};

pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// See [`Mcap::record_limit`].
const RECORD_LIMIT: usize = 1 << 30;

/// The most a compressed chunk is believed to inflate (see the ROS 1 reader's bound of the
/// same name): a chunk that states more is a bomb.
const MAX_INFLATION: usize = 256;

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
    pub fn open(path: &Path) -> Result<Mcap> {
        let (place, mut file, len) = crate::source::open_file(path)?;
        let (summary, no_summary) = match read_summary(&mut file, len) {
            Ok(Some(s)) if !s.chunk_indexes.is_empty() => (Some(s), None),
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
        let mut channels: Vec<_> = summary.channels.values().collect();
        channels.sort_by_key(|c| c.id);
        for c in channels {
            let ty = c.schema.as_ref().map_or("", |s| s.name.as_str());
            let i = topics.add(&c.topic, ty, Encoding::of(&c.message_encoding));
            if let Some(stats) = &summary.stats {
                topics.list[i].count += stats
                    .channel_message_counts
                    .get(&c.id)
                    .copied()
                    .unwrap_or(0);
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
        let file = self
            .file
            .try_clone()
            .and_then(|mut f| f.seek(SeekFrom::Start(0)).map(|_| f))
            .map_err(|e| Error::io(&self.path, e))?;
        let counting = Counting {
            inner: BufReader::with_capacity(1 << 16, file),
            feedback: self.feedback.clone(),
        };
        let mut topics = Topics::default();
        let mut slot: HashMap<u16, (usize, Option<usize>, Option<Encoding>)> = HashMap::new();
        // Every chunk's CRC is checked before any of its messages is handed over, and the
        // data section's at its end: a flipped bit is damage, never a reading.
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_record_length_limit(self.record_limit());
        for m in mcap::io::MessageReader::new_with_options(counting, options) {
            let m = m.map_err(|e| self.damaged(e))?;
            let c = &m.channel;
            let &mut (i, w, enc) = slot.entry(c.id).or_insert_with(|| {
                let ty = c.schema.as_ref().map_or("", |s| s.name.as_str());
                let enc = Encoding::of(&c.message_encoding);
                let i = topics.add(&c.topic, ty, enc);
                (i, wanted.iter().position(|t| *t == c.topic), enc)
            });
            let t = log_ns(m.log_time);
            topics.list[i].saw(t);
            if let (Some(w), Some(enc), false) = (w, enc, list_only) {
                let ty = c.schema.as_ref().map_or("", |s| s.name.as_str());
                on(w, ty, t, enc, &m.data)?;
            }
        }
        Ok(topics.list)
    }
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
        let mut channels: Vec<_> = summary.channels.values().collect();
        channels.sort_by_key(|c| c.id);
        for c in channels {
            let ty = c.schema.as_ref().map_or("", |s| s.name.as_str());
            of_channel.insert(
                c.id,
                topics.add(&c.topic, ty, Encoding::of(&c.message_encoding)),
            );
        }
        let mut buf = Vec::new();
        for chunk in &summary.chunk_indexes {
            let start = chunk.chunk_start_offset.saturating_add(chunk.chunk_length);
            let len = chunk.message_index_length;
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
            for record in mcap::read::LinearReader::sans_magic(&buf) {
                if let mcap::records::Record::MessageIndex(index) =
                    record.map_err(|e| e.to_string())?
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

fn read_summary(file: &mut File, len: u64) -> mcap::McapResult<Option<Summary>> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            // Summary records are never compressed: none is longer than the file.
            .with_record_length_limit(usize::try_from(len).unwrap_or(usize::MAX).min(RECORD_LIMIT)),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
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
