//! ROS 2 bags: a folder with `metadata.yaml` and storage files (sqlite3 `.db3` or `.mcap`),
//! read in the order the metadata lists them. A `.db3` file alone is read as a one-file bag.
//!
//! The sqlite3 storage has two tables that matter: `topics(id, name, type,
//! serialization_format, ...)` and `messages(id, topic_id, timestamp, data)`, the timestamp
//! being the log time in nanoseconds. SQLite itself is compiled into the program (rusqlite's
//! bundled build), so nothing is needed from the system.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use gyrocal_core::{Error, Result};
use rusqlite::{Connection, OpenFlags};
use yaml_rust2::{Yaml, YamlLoader};

use crate::mcapfile::Mcap;
use crate::msg::Encoding;
use crate::source::{Feedback, OnMessage, Recording, Topic, Topics};

pub const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// A ROS 2 bag folder: its storage files in order.
pub struct Folder {
    parts: Vec<Box<dyn Recording>>,
}

impl std::fmt::Debug for Folder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Folder")
            .field("parts", &self.parts.len())
            .finish()
    }
}

impl Folder {
    pub fn open(dir: &Path) -> Result<Folder> {
        let meta_path = dir.join("metadata.yaml");
        let place = meta_path.display().to_string();
        let text = std::fs::read_to_string(&meta_path).map_err(|e| {
            Error::usage(
                dir.display().to_string(),
                format!("a folder, but not a ROS 2 bag: metadata.yaml cannot be read ({e})"),
            )
        })?;
        let docs = YamlLoader::load_from_str(&text)
            .map_err(|e| Error::usage(&place, format!("not YAML: {e}")))?;
        let info = docs
            .first()
            .map(|d| &d["rosbag2_bagfile_information"])
            .filter(|i| !i.is_badvalue())
            .ok_or_else(|| Error::usage(&place, "no rosbag2_bagfile_information"))?;
        let storage = info["storage_identifier"].as_str().unwrap_or("");
        let compression = info["compression_format"].as_str().unwrap_or("");
        if !compression.is_empty() {
            return Err(Error::usage(
                &place,
                format!(
                    "the bag is compressed ({compression}, {} mode); decompress it first with `ros2 bag decompress` or `rosbags-convert`",
                    info["compression_mode"].as_str().unwrap_or("?")
                ),
            ));
        }
        let files: Vec<PathBuf> = match &info["relative_file_paths"] {
            Yaml::Array(a) => a
                .iter()
                .map(|f| {
                    f.as_str().map(|f| dir.join(f)).ok_or_else(|| {
                        Error::usage(&place, "relative_file_paths holds a non-string")
                    })
                })
                .collect::<Result<_>>()?,
            _ => return Err(Error::usage(&place, "no relative_file_paths list")),
        };
        if files.is_empty() {
            return Err(Error::usage(&place, "relative_file_paths is empty"));
        }
        let mut parts: Vec<Box<dyn Recording>> = Vec::new();
        for f in &files {
            parts.push(match storage {
                "sqlite3" => Box::new(Sqlite::open(f)?),
                "mcap" => Box::new(Mcap::open(f)?),
                other => {
                    return Err(Error::usage(
                        &place,
                        format!("storage {other:?} is neither sqlite3 nor mcap"),
                    ));
                }
            });
        }
        Ok(Folder { parts })
    }
}

/// Topics of several files as one list: counts added, spans joined.
fn merge(into: &mut Topics, topics: Vec<Topic>) {
    for t in topics {
        let i = into.add(&t.name, &t.type_name, t.encoding);
        let m = &mut into.list[i];
        m.count += t.count;
        m.first_ns = match (m.first_ns, t.first_ns) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        m.last_ns = match (m.last_ns, t.last_ns) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
    }
}

impl Recording for Folder {
    fn indexed_topics(&mut self) -> Result<Option<Vec<Topic>>> {
        let mut all = Topics::default();
        for p in &mut self.parts {
            match p.indexed_topics()? {
                Some(t) => merge(&mut all, t),
                None => return Ok(None),
            }
        }
        Ok(Some(all.list))
    }

    fn read(&mut self, wanted: &[String], on: &mut OnMessage<'_>) -> Result<Vec<Topic>> {
        let mut all = Topics::default();
        for p in &mut self.parts {
            let t = p.read(wanted, on)?;
            merge(&mut all, t);
        }
        Ok(all.list)
    }

    fn list(&mut self) -> Result<Vec<Topic>> {
        let mut all = Topics::default();
        for p in &mut self.parts {
            let t = p.list()?;
            merge(&mut all, t);
        }
        Ok(all.list)
    }

    fn size(&self) -> u64 {
        self.parts.iter().map(|p| p.size()).sum()
    }

    fn set_feedback(&mut self, feedback: Feedback) {
        for p in &mut self.parts {
            p.set_feedback(feedback.clone());
        }
    }
}

/// One sqlite3 storage file.
pub struct Sqlite {
    path: String,
    db: Connection,
    len: u64,
    /// Topic id -> (name, type, encoding).
    topics: Vec<(i64, Topic)>,
    feedback: Feedback,
}

impl std::fmt::Debug for Sqlite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sqlite").field("path", &self.path).finish()
    }
}

impl Sqlite {
    pub fn open(path: &Path) -> Result<Sqlite> {
        let place = path.display().to_string();
        let len = std::fs::metadata(path)
            .map_err(|e| Error::io(&place, e).into_usage())?
            .len();
        let db = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| Error::usage(&place, format!("cannot be opened as SQLite: {e}")))?;
        let bad = |e: rusqlite::Error| Error::data(&place, format!("{e}"));
        let mut topics = Vec::new();
        {
            let mut q = db
                .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
                .map_err(|e| {
                    Error::data(&place, format!("its topics table cannot be read: {e}"))
                })?;
            let rows = q
                .query_map([], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                        r.get::<_, String>(3)?,
                    ))
                })
                .map_err(bad)?;
            for row in rows {
                let (id, name, ty, ser) = row.map_err(bad)?;
                topics.push((id, Topic::new(&name, &ty, Encoding::of(&ser))));
            }
        }
        Ok(Sqlite {
            path: place,
            db,
            len,
            topics,
            feedback: Feedback::default(),
        })
    }

    fn bad(&self, e: rusqlite::Error) -> Error {
        Error::data(
            &self.path,
            format!("{e}; every message before it was written"),
        )
    }
}

impl Recording for Sqlite {
    fn indexed_topics(&mut self) -> Result<Option<Vec<Topic>>> {
        Ok(Some(self.topics.iter().map(|(_, t)| t.clone()).collect()))
    }

    fn read(&mut self, wanted: &[String], on: &mut OnMessage<'_>) -> Result<Vec<Topic>> {
        let slot: HashMap<i64, (usize, &str, Encoding)> = self
            .topics
            .iter()
            .filter_map(|(id, t)| {
                let w = wanted.iter().position(|n| *n == t.name)?;
                Some((*id, (w, t.type_name.as_str(), t.encoding?)))
            })
            .collect();
        if slot.is_empty() {
            return Ok(self.topics.iter().map(|(_, t)| t.clone()).collect());
        }
        let ids: Vec<String> = slot.keys().map(|id| id.to_string()).collect();
        let sql = format!(
            "SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({}) ORDER BY id",
            ids.join(",")
        );
        let mut q = self.db.prepare(&sql).map_err(|e| self.bad(e))?;
        let mut rows = q.query([]).map_err(|e| self.bad(e))?;
        loop {
            let row = match rows.next() {
                Ok(Some(row)) => row,
                Ok(None) => break,
                Err(e) => return Err(self.bad(e)),
            };
            let id: i64 = row.get(0).map_err(|e| self.bad(e))?;
            let t: i64 = row.get(1).map_err(|e| self.bad(e))?;
            let data = row.get_ref(2).map_err(|e| self.bad(e))?;
            let data = data
                .as_blob()
                .map_err(|e| Error::data(&self.path, format!("message data is not a blob: {e}")))?;
            self.feedback.advance(data.len() as u64);
            if let Some(&(w, ty, enc)) = slot.get(&id) {
                on(w, ty, t, enc, data)?;
            }
        }
        Ok(self.topics.iter().map(|(_, t)| t.clone()).collect())
    }

    fn list(&mut self) -> Result<Vec<Topic>> {
        let mut stats: HashMap<i64, (u64, i64, i64)> = HashMap::new();
        {
            let mut q = self
                .db
                .prepare(
                    "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id",
                )
                .map_err(|e| self.bad(e))?;
            let rows = q
                .query_map([], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, i64>(1)?,
                        r.get(2)?,
                        r.get(3)?,
                    ))
                })
                .map_err(|e| self.bad(e))?;
            for row in rows {
                let (id, n, lo, hi) = row.map_err(|e| self.bad(e))?;
                stats.insert(id, (n.max(0) as u64, lo, hi));
            }
        }
        Ok(self
            .topics
            .iter()
            .map(|(id, t)| {
                let mut t = t.clone();
                if let Some(&(n, lo, hi)) = stats.get(id) {
                    t.count = n;
                    t.first_ns = Some(lo);
                    t.last_ns = Some(hi);
                }
                t
            })
            .collect())
    }

    fn size(&self) -> u64 {
        self.len
    }

    fn set_feedback(&mut self, feedback: Feedback) {
        self.feedback = feedback;
    }
}
