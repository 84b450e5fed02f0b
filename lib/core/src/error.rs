//! The one error type of the toolkit: whose fault it is (the data's or the usage's), where,
//! and what.
//!
//! Every message has the form `WHERE: WHAT`; `gyrocal_cli::run` puts the program's name in
//! front and `gyrocal_cli::exit_code` decides the exit code of each kind (contract section 7).

use std::fmt;
use std::io;

/// Whose fault an error is, which is what decides its exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Bad input data or a misbehaving device.
    Data,
    /// Bad flags, or a missing or invalid file named on the command line.
    Usage,
}

/// An error with a place (`<stdin>:12`, `cal.json`, `/dev/ttyUSB0`) and a message.
#[derive(Debug)]
pub struct Error {
    kind: Kind,
    place: Option<String>,
    what: String,
    io: Option<io::Error>,
    /// The input cannot be read past this error, so `--skip-bad` cannot pass over it (an
    /// unterminated quote has swallowed the rest of the input).
    fatal: bool,
}

/// The toolkit's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Bad data at `place` (a file and line, a device).
    pub fn data(place: impl Into<String>, what: impl Into<String>) -> Self {
        Error {
            kind: Kind::Data,
            place: Some(place.into()),
            what: what.into(),
            io: None,
            fatal: false,
        }
    }

    /// Bad usage; `place` is usually the flag or the file named on the command line.
    pub fn usage(place: impl Into<String>, what: impl Into<String>) -> Self {
        Error {
            kind: Kind::Usage,
            place: Some(place.into()),
            what: what.into(),
            io: None,
            fatal: false,
        }
    }

    /// Bad usage that has no natural place (two flags that exclude each other, say).
    pub fn usage_msg(what: impl Into<String>) -> Self {
        Error {
            kind: Kind::Usage,
            place: None,
            what: what.into(),
            io: None,
            fatal: false,
        }
    }

    /// An I/O failure while reading or writing `place`. Counts as a data/device error (exit 1),
    /// except a broken pipe on output, which `gyrocal_cli::run` turns into a quiet exit 0.
    pub fn io(place: impl Into<String>, source: io::Error) -> Self {
        Error {
            kind: Kind::Data,
            place: Some(place.into()),
            what: source.to_string(),
            io: Some(source),
            fatal: false,
        }
    }

    /// The same error, re-classified as a usage error (a file named by a flag was bad).
    pub fn into_usage(mut self) -> Self {
        self.kind = Kind::Usage;
        self
    }

    /// The same error, marked as one that no reader can pass over (see [`Error::is_fatal`]).
    pub fn fatal(mut self) -> Self {
        self.fatal = true;
        self
    }

    /// Whether reading cannot go on after this error: an I/O failure, or bad data that leaves
    /// the rest of the input unreadable. Bad values in one record are not fatal.
    pub fn is_fatal(&self) -> bool {
        self.fatal || self.io.is_some()
    }

    /// Whose fault the error is.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// The message without the place.
    pub fn what(&self) -> &str {
        &self.what
    }

    /// The place, when there is one.
    pub fn place(&self) -> Option<&str> {
        self.place.as_deref()
    }

    /// True when the reader of our output went away (`head`, a closed pipe).
    pub fn is_broken_pipe(&self) -> bool {
        self.io
            .as_ref()
            .is_some_and(|e| e.kind() == io::ErrorKind::BrokenPipe)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.place {
            Some(p) => write!(f, "{p}: {}", self.what),
            None => f.write_str(&self.what),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.io
            .as_ref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

/// Opens a file named on the command line: a file that cannot be opened, or a folder, is a
/// usage error (exit 2). (Linux opens a folder for reading; the first read would fail with an
/// I/O error, exit 1, as if the data were bad.)
pub fn open_named_file(p: &std::path::Path) -> Result<std::fs::File> {
    let place = p.display().to_string();
    let f = std::fs::File::open(p).map_err(|e| Error::io(place.clone(), e).into_usage())?;
    match f.metadata() {
        Ok(m) if m.is_dir() => Err(Error::usage(place, "is a folder, not a file of records")),
        _ => Ok(f),
    }
}

/// The largest settings file (a calibration, a plan, a configuration) read: each is a few
/// kilobytes, and a larger one is not read into memory.
pub const MAX_SETTINGS_FILE: u64 = 16 << 20;

/// Reads a text file named on the command line: its name as errors show it, and its text
/// without a UTF-8 byte-order mark (which some Windows editors put first). A file that cannot
/// be read, is larger than [`MAX_SETTINGS_FILE`] or is not UTF-8 is a usage error (exit 2).
pub fn read_named_file(path: &std::path::Path) -> Result<(String, String)> {
    use std::io::Read;
    let place = path.display().to_string();
    let f = std::fs::File::open(path).map_err(|e| Error::io(place.clone(), e).into_usage())?;
    if f.metadata().is_ok_and(|m| m.is_dir()) {
        return Err(Error::usage(place, "is a folder, not a file"));
    }
    let mut bytes = Vec::new();
    f.take(MAX_SETTINGS_FILE + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(place.clone(), e).into_usage())?;
    if bytes.len() as u64 > MAX_SETTINGS_FILE {
        return Err(Error::usage(
            place,
            format!(
                "more than {} MiB, which no settings or calibration file is",
                MAX_SETTINGS_FILE >> 20
            ),
        ));
    }
    let body = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(&bytes);
    if body.starts_with(b"\xff\xfe") || body.starts_with(b"\xfe\xff") {
        return Err(Error::usage(
            place,
            "is UTF-16 text; it must be UTF-8 (iconv -f UTF-16 -t UTF-8 converts it)",
        ));
    }
    let text = std::str::from_utf8(body)
        .map_err(|e| Error::usage(&place, format!("is not UTF-8 text ({e})")))?
        .to_string();
    Ok((place, text))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_is_place_then_what() {
        let e = Error::data("<stdin>:12", "column \"gy\": not a number: \"1.2.3\"");
        assert_eq!(
            e.to_string(),
            "<stdin>:12: column \"gy\": not a number: \"1.2.3\""
        );
    }
}
