//! MCAP files, alone or as the storage of a ROS 2 bag, read with the `mcap` crate.
//!
//! With a summary section that indexes the chunks, only the chunks that hold a wanted channel
//! are read, and `--list` takes its counts from the summary's statistics. Without one (a
//! recorder that died, a writer told to skip it) or when it does not parse, the file is read
//! from the start, chunk after chunk.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use gyrocal_core::{Error, Result};
use mcap::Summary;
use mcap::sans_io::indexed_reader::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder,
};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::msg::Encoding;
use crate::source::{Feedback, OnMessage, Recording, Topic, Topics};

pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// See [`Mcap::record_limit`].
const RECORD_LIMIT: usize = 1 << 30;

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

    /// The longest record believed: no record is longer than the file, and none of an IMU
    /// recording comes near 1 GiB. A damaged length beyond it is an error, not an allocation.
    fn record_limit(&self) -> usize {
        usize::try_from(self.len)
            .unwrap_or(usize::MAX)
            .min(RECORD_LIMIT)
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

    fn read_indexed(&mut self, wanted: &[String], on: &mut OnMessage<'_>) -> Result<Vec<Topic>> {
        let Some(summary) = self.summary.as_ref() else {
            unreachable!("read_indexed is called with a summary");
        };
        let topics = Self::summary_topics(summary);
        let slot: HashMap<u16, (usize, &str, Option<Encoding>)> = summary
            .channels
            .values()
            .filter_map(|c| {
                let w = wanted.iter().position(|t| *t == c.topic)?;
                let ty = c.schema.as_ref().map_or("", |s| s.name.as_str());
                Some((c.id, (w, ty, Encoding::of(&c.message_encoding))))
            })
            .collect();
        let options = IndexedReaderOptions::new()
            .with_order(ReadOrder::File)
            .with_record_length_limit(self.record_limit())
            .include_topics(wanted.iter().cloned());
        let mut reader = IndexedReader::new_with_options(summary, options)
            .map_err(|e| Error::data(&self.path, format!("its summary is not usable: {e}")))?;
        let mut buf = Vec::new();
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| self.damaged(e))? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    if offset.saturating_add(length as u64) > self.len {
                        return Err(self.damaged(format!(
                            "the summary points to a chunk at bytes {offset}..{} of a file of {} bytes",
                            offset + length as u64,
                            self.len
                        )));
                    }
                    buf.resize(length, 0);
                    self.file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| self.file.read_exact(&mut buf))
                        .map_err(|e| Error::io(&self.path, e))?;
                    self.feedback.advance(length as u64);
                    reader
                        .insert_chunk_record_data(offset, &buf)
                        .map_err(|e| self.damaged(e))?;
                }
                IndexedReadEvent::Message { header, data } => {
                    if let Some(&(w, ty, Some(enc))) = slot.get(&header.channel_id) {
                        on(w, ty, log_ns(header.log_time), enc, data)?;
                    }
                }
            }
        }
        Ok(topics.list)
    }

    fn read_linear(
        &mut self,
        wanted: &[String],
        on: &mut OnMessage<'_>,
        list_only: bool,
    ) -> Result<Vec<Topic>> {
        self.note_scan();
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
        let options = mcap::sans_io::LinearReaderOptions::default()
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
        if self.summary.is_some() {
            self.read_indexed(wanted, on)
        } else {
            self.read_linear(wanted, on, false)
        }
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
            .with_record_length_limit(RECORD_LIMIT),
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
