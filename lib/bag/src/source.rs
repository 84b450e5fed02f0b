//! What every recording format offers gyro-bag: its topics, and its messages one at a time.

use std::collections::HashMap;
use std::sync::Arc;

use gyrocal_core::{Error, Result};

use crate::msg::Encoding;

/// A recording's file opened for reading: its name for messages, the file and its length. A
/// file that cannot be opened is a usage error (it was named on the command line).
pub(crate) fn open_file(path: &std::path::Path) -> Result<(String, std::fs::File, u64)> {
    let place = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| Error::io(&place, e).into_usage())?;
    let len = file
        .metadata()
        .map_err(|e| Error::io(&place, e).into_usage())?
        .len();
    Ok((place, file, len))
}

/// One topic of a recording, with what is known of it (counts and times may need a full read).
#[derive(Debug, Clone, PartialEq)]
pub struct Topic {
    /// The topic's name (`/imu/data`).
    pub name: String,
    /// Its message type, as the recording names it.
    pub type_name: String,
    /// None when the recording uses an encoding gyro-bag does not decode.
    pub encoding: Option<Encoding>,
    /// Its messages, as far as they are known.
    pub count: u64,
    /// The log time of the first message, in nanoseconds.
    pub first_ns: Option<i64>,
    /// The log time of the last message, in nanoseconds.
    pub last_ns: Option<i64>,
}

impl Topic {
    /// A topic of no message yet.
    pub fn new(name: &str, type_name: &str, encoding: Option<Encoding>) -> Topic {
        Topic {
            name: name.to_string(),
            type_name: type_name.to_string(),
            encoding,
            count: 0,
            first_ns: None,
            last_ns: None,
        }
    }

    /// Counts one message logged at `log_ns`.
    pub fn saw(&mut self, log_ns: i64) {
        self.count += 1;
        self.first_ns = Some(self.first_ns.map_or(log_ns, |t| t.min(log_ns)));
        self.last_ns = Some(self.last_ns.map_or(log_ns, |t| t.max(log_ns)));
    }
}

/// Topics by name, in the order they were first met.
#[derive(Debug, Default)]
pub struct Topics {
    /// The topics, in the order they were first met.
    pub list: Vec<Topic>,
    by_name: HashMap<String, usize>,
}

impl Topics {
    /// The topic's index, adding it when it is new. A topic seen again with another type keeps
    /// its first (ROS allows that only across connections of one recording, rarely).
    pub fn add(&mut self, name: &str, type_name: &str, encoding: Option<Encoding>) -> usize {
        if let Some(&i) = self.by_name.get(name) {
            return i;
        }
        self.list.push(Topic::new(name, type_name, encoding));
        self.by_name.insert(name.to_string(), self.list.len() - 1);
        self.list.len() - 1
    }
}

/// A message handed to the reader's caller: the index of its topic in the `wanted` list, its
/// topic's type name, its log time, its encoding and its bytes.
pub type OnMessage<'a> = dyn FnMut(usize, &str, i64, Encoding, &[u8]) -> Result<()> + 'a;

/// A recording opened for reading.
pub trait Recording {
    /// The topics, when the recording names them without a full read (an index, a summary,
    /// a database table). Counts and times are filled when known.
    fn indexed_topics(&mut self) -> Result<Option<Vec<Topic>>>;

    /// Reads every message of the `wanted` topics, in file order, calling `on` for each. Returns
    /// the topics met on the way (with counts and log times of all their messages when the
    /// format gives them; at least names and types). A damaged recording is an error after
    /// every message before the damage was handed over.
    fn read(&mut self, wanted: &[String], on: &mut OnMessage<'_>) -> Result<Vec<Topic>>;

    /// Every topic with its count and time span, reading as little as the format allows.
    fn list(&mut self) -> Result<Vec<Topic>>;

    /// The number of bytes a full read goes through, for a progress bar.
    fn size(&self) -> u64;

    /// Where to report progress (bytes read) and notes (an index not used, say) as they come.
    fn set_feedback(&mut self, feedback: Feedback);
}

type OnBytes = Arc<dyn Fn(u64) + Send + Sync>;
type OnNote = Arc<dyn Fn(&str) + Send + Sync>;

/// What a reader reports while it works; the library prints nothing itself.
#[derive(Clone, Default)]
pub struct Feedback {
    bytes: Option<OnBytes>,
    note: Option<OnNote>,
}

impl std::fmt::Debug for Feedback {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Feedback").finish_non_exhaustive()
    }
}

impl Feedback {
    /// `bytes` is called with each amount of the recording read, `note` with each remark.
    pub fn new(
        bytes: impl Fn(u64) + Send + Sync + 'static,
        note: impl Fn(&str) + Send + Sync + 'static,
    ) -> Feedback {
        Feedback {
            bytes: Some(Arc::new(bytes)),
            note: Some(Arc::new(note)),
        }
    }

    pub(crate) fn advance(&self, n: u64) {
        if let Some(f) = &self.bytes {
            f(n);
        }
    }

    pub(crate) fn note(&self, msg: &str) {
        if let Some(f) = &self.note {
            f(msg);
        }
    }
}
