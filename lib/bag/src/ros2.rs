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

/// The first bytes of every SQLite database.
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

/// The largest `metadata.yaml` believed: rosbag2 writes a few kilobytes, even for a bag of
/// hundreds of topics and files.
const METADATA_LIMIT: u64 = 1 << 20;

/// YAML nesting deeper than this is not rosbag2's (its metadata is six levels deep).
const YAML_DEPTH: usize = 32;

impl Folder {
    /// Opens a ROS 2 bag folder: its `metadata.yaml` and every storage file it names.
    pub fn open(dir: &Path) -> Result<Folder> {
        let meta_path = dir.join("metadata.yaml");
        let place = meta_path.display().to_string();
        let not_a_bag = |why: String| {
            Error::usage(
                dir.display().to_string(),
                format!("a folder, but not a ROS 2 bag: {why}"),
            )
        };
        let docs = read_metadata(&meta_path, &place, &not_a_bag)?;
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
                    "the bag is compressed ({}, {} mode); decompress it first with `ros2 bag decompress` or `rosbags-convert`",
                    gyrocal_core::shown(compression),
                    gyrocal_core::shown(info["compression_mode"].as_str().unwrap_or("?"))
                ),
            ));
        }
        let files = storage_files(dir, info, &place)?;
        let mut parts: Vec<Box<dyn Recording>> = Vec::new();
        for f in &files {
            parts.push(match storage {
                "sqlite3" => Box::new(Sqlite::open(f)?),
                "mcap" => Box::new(Mcap::open(f)?),
                other => {
                    return Err(Error::usage(
                        &place,
                        format!(
                            "storage {} is neither sqlite3 nor mcap",
                            gyrocal_core::shown(other)
                        ),
                    ));
                }
            });
        }
        Ok(Folder { parts })
    }
}

/// The YAML documents of a bag's metadata file: a regular file of at most
/// [`METADATA_LIMIT`] bytes, without aliases or deep nesting.
fn read_metadata(
    meta_path: &Path,
    place: &str,
    not_a_bag: &dyn Fn(String) -> Error,
) -> Result<Vec<Yaml>> {
    let meta = std::fs::metadata(meta_path)
        .map_err(|e| not_a_bag(format!("metadata.yaml cannot be read ({e})")))?;
    if !meta.is_file() {
        return Err(not_a_bag("metadata.yaml is not a regular file".into()));
    }
    if meta.len() > METADATA_LIMIT {
        return Err(Error::usage(
            place,
            format!(
                "{} bytes, more than any rosbag2 metadata ({} at most are read)",
                meta.len(),
                METADATA_LIMIT
            ),
        ));
    }
    let text = std::fs::read_to_string(meta_path)
        .map_err(|e| not_a_bag(format!("metadata.yaml cannot be read ({e})")))?;
    check_yaml_shape(&text).map_err(|e| Error::usage(place, e))?;
    let docs = YamlLoader::load_from_str(&text)
        .map_err(|e| Error::usage(place, format!("not YAML: {e}")))?;
    Ok(docs)
}

/// The storage files the metadata INFO names, each checked to stay inside DIR, none twice.
fn storage_files(dir: &Path, info: &Yaml, place: &str) -> Result<Vec<PathBuf>> {
    let names: Vec<&str> = match &info["relative_file_paths"] {
        Yaml::Array(a) => a
            .iter()
            .map(|f| {
                f.as_str()
                    .ok_or_else(|| Error::usage(place, "relative_file_paths holds a non-string"))
            })
            .collect::<Result<_>>()?,
        _ => return Err(Error::usage(place, "no relative_file_paths list")),
    };
    if names.is_empty() {
        return Err(Error::usage(place, "relative_file_paths is empty"));
    }
    let mut files: Vec<PathBuf> = Vec::with_capacity(names.len());
    for name in names {
        let f = storage_file(dir, name).map_err(|e| {
            Error::usage(
                place,
                format!(
                    "relative_file_paths entry {}: {e}",
                    gyrocal_core::shown(name)
                ),
            )
        })?;
        if files.contains(&f) {
            return Err(Error::usage(
                place,
                format!(
                    "relative_file_paths names {} twice: its messages would be read twice",
                    gyrocal_core::shown(name)
                ),
            ));
        }
        files.push(f);
    }
    Ok(files)
}

/// A storage file named by the metadata, as a path that stays inside the bag's folder: a
/// plain relative path (no `..`, no root, no drive) to a regular file whose real location,
/// after every symbolic link, is inside the folder's real location. rosbag2 writes bare file
/// names; anything else could make a bag read `/etc/passwd`, a device or a FIFO elsewhere.
fn storage_file(dir: &Path, name: &str) -> std::result::Result<PathBuf, String> {
    use std::path::Component;
    let rel = Path::new(name);
    if name.is_empty() || !rel.components().all(|c| matches!(c, Component::Normal(_))) {
        return Err("not a plain path inside the bag's folder (no root, no `..`)".into());
    }
    let root = dir
        .canonicalize()
        .map_err(|e| format!("the bag's folder cannot be resolved ({e})"))?;
    let real = dir
        .join(rel)
        .canonicalize()
        .map_err(|e| format!("cannot be opened ({e})"))?;
    if !real.starts_with(&root) {
        return Err("leads outside the bag's folder (through a symbolic link)".into());
    }
    let meta = std::fs::metadata(&real).map_err(|e| format!("cannot be opened ({e})"))?;
    if !meta.is_file() {
        return Err("not a regular file (a device, a FIFO or a folder)".into());
    }
    Ok(real)
}

/// Refuses YAML that rosbag2 never writes and that costs more to load than its size: aliases
/// (nested aliases expand exponentially, a "billion laughs") and deep nesting. The events are
/// read one by one, so the check itself costs time and memory in proportion to the text.
fn check_yaml_shape(text: &str) -> std::result::Result<(), String> {
    use yaml_rust2::parser::{Event, Parser};
    let mut parser = Parser::new_from_str(text);
    let mut depth = 0usize;
    loop {
        let (event, mark) = parser.next_token().map_err(|e| format!("not YAML: {e}"))?;
        match event {
            Event::StreamEnd => return Ok(()),
            Event::Alias(_) => {
                return Err(format!(
                    "line {}: a YAML alias, which rosbag2 never writes (aliases are refused: nested ones expand without bound)",
                    mark.line()
                ));
            }
            Event::SequenceStart(..) | Event::MappingStart(..) => {
                depth += 1;
                if depth > YAML_DEPTH {
                    return Err(format!(
                        "line {}: nested more than {YAML_DEPTH} levels deep, which rosbag2 never writes",
                        mark.line()
                    ));
                }
            }
            Event::SequenceEnd | Event::MappingEnd => depth = depth.saturating_sub(1),
            _ => {}
        }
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

/// The largest value a query may return: far above any IMU message, well below what a forged
/// `zeroblob` would ask for.
const VALUE_LIMIT: i32 = 64 << 20;

/// The page size and page count that a database file's 100-byte header states, when it is a
/// database at all; the count is `None` where the header's own validity mark says it is
/// stale (files written by SQLite before 3.7.0).
fn sqlite_header(head: &[u8]) -> std::result::Result<(u64, Option<u64>), String> {
    if head.len() < 100 || !head.starts_with(SQLITE_MAGIC) {
        return Err("shorter than a SQLite header (100 bytes)".into());
    }
    let page = match u16::from_be_bytes([head[16], head[17]]) {
        1 => 65536,
        p if p >= 512 && p.is_power_of_two() => u64::from(p),
        p => {
            return Err(format!(
                "its header states a page size of {p}, which SQLite never uses"
            ));
        }
    };
    let be32 = |at: usize| u32::from_be_bytes([head[at], head[at + 1], head[at + 2], head[at + 3]]);
    let count = (be32(24) == be32(92) && be32(28) > 0).then(|| u64::from(be32(28)));
    Ok((page, count))
}

/// A path as an SQLite URI (`file:` with `%`, `?` and `#` escaped), so that the query
/// parameters `mode=ro&immutable=1` can be given.
fn sqlite_uri(path: &Path) -> String {
    let mut uri = String::from("file:");
    for c in path.to_string_lossy().chars() {
        match c {
            '%' => uri.push_str("%25"),
            '?' => uri.push_str("%3f"),
            '#' => uri.push_str("%23"),
            c => uri.push(c),
        }
    }
    uri.push_str("?mode=ro&immutable=1");
    uri
}

/// The columns rosbag2 gives its two tables; a table may have more.
const TOPICS_COLUMNS: [&str; 4] = ["id", "name", "type", "serialization_format"];
const MESSAGES_COLUMNS: [&str; 4] = ["id", "topic_id", "timestamp", "data"];

/// `table` is an ordinary table (not a view, not a virtual table) with `columns` among its
/// columns, none of them computed (a generated column can compute anything).
fn check_table(db: &Connection, table: &str, columns: &[&str]) -> std::result::Result<(), String> {
    let sql: Option<(String, String)> = db
        .query_row(
            "SELECT type, sql FROM sqlite_schema WHERE name = ?1 COLLATE NOCASE",
            [table],
            |r| {
                Ok((
                    r.get(0)?,
                    r.get::<_, Option<String>>(1)?.unwrap_or_default(),
                ))
            },
        )
        .map(Some)
        .or_else(|e| match e {
            rusqlite::Error::QueryReturnedNoRows => Ok(None),
            e => Err(e.to_string()),
        })?;
    let Some((kind, sql)) = sql else {
        return Err(format!(
            "it has no table {table:?}, so it is not a ROS 2 bag"
        ));
    };
    if kind != "table"
        || sql
            .trim_start()
            .to_ascii_uppercase()
            .starts_with("CREATE VIRTUAL")
    {
        return Err(format!(
            "its {table:?} is a {}, not a table as rosbag2 writes it",
            if kind == "table" {
                "virtual table"
            } else {
                kind.as_str()
            }
        ));
    }
    let mut q = db
        .prepare("SELECT name, hidden FROM pragma_table_xinfo(?1)")
        .map_err(|e| e.to_string())?;
    let found: Vec<(String, i64)> = q
        .query_map([table], |r| Ok((r.get(0)?, r.get(1)?)))
        .and_then(|rows| rows.collect())
        .map_err(|e| e.to_string())?;
    if let Some((name, _)) = found.iter().find(|(_, hidden)| *hidden != 0) {
        return Err(format!(
            "its table {table:?} has a computed or hidden column {}",
            gyrocal_core::shown(name)
        ));
    }
    for c in columns {
        if !found.iter().any(|(name, _)| name == c) {
            return Err(format!("its table {table:?} has no column {c:?}"));
        }
    }
    Ok(())
}

/// Refuses a database file of LEN bytes that is not as long as its header says: a cut
/// database is damage, not a shorter recording.
fn check_whole(place: &str, file: &mut std::fs::File, len: u64) -> Result<()> {
    let mut head = Vec::with_capacity(100);
    std::io::Read::read_to_end(&mut std::io::Read::take(file, 100), &mut head)
        .map_err(|e| Error::io(place, e))?;
    let (page, pages) = sqlite_header(&head)
        .map_err(|e| Error::usage(place, format!("not a SQLite database: {e}")))?;
    let whole = match pages {
        Some(n) => len == n.saturating_mul(page),
        None => len.is_multiple_of(page),
    };
    if !whole {
        return Err(Error::data(
            place,
            match pages {
                Some(n) => format!(
                    "the database is cut off: its header states {n} pages of {page} bytes ({} bytes), the file has {len}; no message was read",
                    n.saturating_mul(page)
                ),
                None => format!(
                    "the database is cut off: {len} bytes is not a whole number of its {page}-byte pages; no message was read"
                ),
            },
        ));
    }
    Ok(())
}

impl Sqlite {
    /// Opens a storage file read-only and immutable (SQLite writes nothing beside it, not even
    /// `-shm` or `-wal` files), with views, triggers and schema functions off and a bound on
    /// any value a query returns, after checking that the file is as long as its header says
    /// (a cut database is damage, not a shorter recording).
    pub fn open(path: &Path) -> Result<Sqlite> {
        let place = path.display().to_string();
        let (_, mut file, len) = crate::source::open_file(path)?;
        check_whole(&place, &mut file, len)?;
        drop(file);
        let mut wal = path.as_os_str().to_owned();
        wal.push("-wal");
        if std::fs::metadata(&wal).is_ok_and(|m| m.len() > 0) {
            return Err(Error::data(
                &place,
                format!(
                    "it has a write-ahead log ({}) whose messages are not in the database yet; \
                     checkpoint it first (sqlite3 FILE 'PRAGMA wal_checkpoint;', on a copy)",
                    Path::new(&wal).display()
                ),
            ));
        }
        let db = Connection::open_with_flags(
            sqlite_uri(path),
            OpenFlags::SQLITE_OPEN_READ_ONLY
                | OpenFlags::SQLITE_OPEN_URI
                | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| Error::usage(&place, format!("cannot be opened as SQLite: {e}")))?;
        harden(&db).map_err(|e| Error::usage(&place, format!("cannot be opened safely: {e}")))?;
        check_table(&db, "topics", &TOPICS_COLUMNS)
            .and_then(|()| check_table(&db, "messages", &MESSAGES_COLUMNS))
            .map_err(|e| Error::usage(&place, e))?;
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

/// Turns off what a hostile database could make a query do besides reading rows: views
/// (an endless recursive CTE, a `zeroblob` of gigabytes), triggers, functions called from
/// the schema; and bounds the length of any value a query returns.
fn harden(db: &Connection) -> rusqlite::Result<()> {
    use rusqlite::config::DbConfig;
    use rusqlite::limits::Limit;
    db.set_db_config(DbConfig::SQLITE_DBCONFIG_DEFENSIVE, true)?;
    db.set_db_config(DbConfig::SQLITE_DBCONFIG_TRUSTED_SCHEMA, false)?;
    db.set_db_config(DbConfig::SQLITE_DBCONFIG_ENABLE_VIEW, false)?;
    db.set_db_config(DbConfig::SQLITE_DBCONFIG_ENABLE_TRIGGER, false)?;
    db.set_limit(Limit::SQLITE_LIMIT_LENGTH, VALUE_LIMIT)?;
    Ok(())
}
