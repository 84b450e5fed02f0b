//! gyrocal-bag: ROS recordings read message by message, with nothing from ROS installed.
//!
//! [`open`] tells the format by the first bytes (or a folder's `metadata.yaml`) and returns a
//! [`Recording`]: its topics ([`Recording::indexed_topics`], [`Recording::list`]) and its
//! messages ([`Recording::read`]), each handed over with its topic, log time, encoding and
//! bytes. [`msg::decode`] turns the bytes of the three IMU message types into numbers.
//!
//! | format | module | index used | compression |
//! |---|---|---|---|
//! | ROS 1 bag 2.0 | [`ros1`] | connections and chunk infos at `index_pos`; scan without | none, bz2, lz4 |
//! | ROS 2 bag folder, sqlite3 | [`ros2`] | the database's tables | - |
//! | ROS 2 bag folder, MCAP; MCAP | [`mcapfile`] | the summary's chunk indexes; scan without | none, zstd, lz4 |
//!
//! A damaged recording is an error after every message before the damage was handed over;
//! a file that is no recording is a usage error (exit 2), as contract section 8.6 says.

#![warn(missing_docs)]

use std::io::Read;
use std::path::Path;

use gyrocal_core::{Error, Result};

pub mod mcapfile;
mod mcaprec;
pub mod msg;
pub mod ros1;
pub mod ros2;
pub mod source;

pub use msg::{Encoding, MsgType};
pub use source::{Feedback, OnMessage, Recording, Topic};

/// Opens PATH as whichever recording it is, by its first bytes (or as a ROS 2 bag folder).
pub fn open(path: &Path) -> Result<Box<dyn Recording>> {
    let place = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| Error::io(&place, e).into_usage())?;
    if !meta.is_dir() && !meta.is_file() {
        // A pipe, a FIFO or a device: a recording is read by seeking (to its index, its
        // summary, its database pages), and a FIFO would not even open without a writer.
        return Err(Error::usage(
            place,
            "not a file or a folder (a pipe or a device?): a recording is read by seeking, so save it to a file first",
        ));
    }
    if meta.is_dir() {
        return Ok(Box::new(ros2::Folder::open(path)?));
    }
    if path.file_name().is_some_and(|n| n == "metadata.yaml") {
        let dir = path.parent().unwrap_or(Path::new("."));
        return Ok(Box::new(ros2::Folder::open(dir)?));
    }
    let mut head = Vec::with_capacity(16);
    std::fs::File::open(path)
        .and_then(|f| f.take(16).read_to_end(&mut head))
        .map_err(|e| Error::io(&place, e).into_usage())?;
    if head.starts_with(ros1::MAGIC) {
        return Ok(Box::new(ros1::Bag::open(path)?));
    }
    if head.starts_with(mcapfile::MAGIC) {
        return Ok(Box::new(mcapfile::Mcap::open(path)?));
    }
    if head.starts_with(ros2::SQLITE_MAGIC) {
        return Ok(Box::new(ros2::Sqlite::open(path)?));
    }
    if head.starts_with(b"#ROSBAG V") {
        let line = String::from_utf8_lossy(&head);
        return Err(Error::usage(
            place,
            format!(
                "a ROS 1 bag of format {}; only 2.0 is read (`rosbag fix` converts older bags)",
                line.trim_start_matches("#ROSBAG V").trim()
            ),
        ));
    }
    Err(Error::usage(
        place,
        format!(
            "not a ROS 1 bag, a ROS 2 bag folder, a .db3 or an MCAP file (it starts with {})",
            gyrocal_core::shown_bytes(&head[..head.len().min(12)])
        ),
    ))
}
