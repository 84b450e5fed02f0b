//! A log file read through one buffer: messages are parsed where they lie, and the buffer is
//! refilled (never grown past a message's largest possible size) as the parse moves on.

use std::io::{Read, Seek, SeekFrom};

use gyrocal_core::{Error, Result};

/// Bytes read at a time; a message of either format is at most 64 KiB, so a refill always
/// has room for a whole one.
const BUFFER: usize = 1 << 20;

/// The part of a file that the parse stands at, with what follows it in memory.
pub(crate) struct Input {
    place: String,
    file: std::fs::File,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    /// The file offset of `buf[start]`.
    offset: u64,
    len: u64,
    progress: Option<Box<dyn FnMut(u64)>>,
}

impl std::fmt::Debug for Input {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Input")
            .field("place", &self.place)
            .field("offset", &self.offset)
            .finish_non_exhaustive()
    }
}

impl Input {
    /// Opens PATH; a file that cannot be opened is a usage error (it was named by the user).
    pub(crate) fn open(path: &std::path::Path) -> Result<Input> {
        let place = path.display().to_string();
        let file = gyrocal_core::error::open_named_file(path)?;
        let len = file
            .metadata()
            .map_err(|e| Error::io(&place, e).into_usage())?
            .len();
        Ok(Input {
            place,
            file,
            buf: vec![0; BUFFER],
            start: 0,
            end: 0,
            offset: 0,
            len,
            progress: None,
        })
    }

    /// The file's name, for messages.
    pub(crate) fn place(&self) -> &str {
        &self.place
    }

    /// The file's length in bytes.
    pub(crate) fn len(&self) -> u64 {
        self.len
    }

    /// Where the parse stands, as a file offset.
    pub(crate) fn offset(&self) -> u64 {
        self.offset
    }

    /// Called with each amount of the file read.
    pub(crate) fn set_progress(&mut self, f: Box<dyn FnMut(u64)>) {
        self.progress = Some(f);
    }

    /// The bytes in memory from where the parse stands.
    pub(crate) fn bytes(&self) -> &[u8] {
        &self.buf[self.start..self.end]
    }

    /// Makes at least `n` bytes (at most [`BUFFER`]) available from where the parse stands;
    /// false when the file ends before.
    pub(crate) fn fill(&mut self, n: usize) -> Result<bool> {
        debug_assert!(n <= BUFFER);
        if self.end - self.start >= n {
            return Ok(true);
        }
        self.buf.copy_within(self.start..self.end, 0);
        self.end -= self.start;
        self.start = 0;
        while self.end < n {
            let got = match self.file.read(&mut self.buf[self.end..]) {
                Ok(0) => return Ok(false),
                Ok(k) => k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(Error::io(&self.place, e)),
            };
            self.end += got;
            if let Some(p) = &mut self.progress {
                p(got as u64);
            }
        }
        Ok(true)
    }

    /// Moves the parse on by `n` bytes, all of them in memory.
    pub(crate) fn consume(&mut self, n: usize) {
        debug_assert!(self.start + n <= self.end);
        self.start += n;
        self.offset += n as u64;
    }

    /// Moves the parse to file offset `to`, dropping what is in memory.
    pub(crate) fn seek(&mut self, to: u64) -> Result<()> {
        self.file
            .seek(SeekFrom::Start(to))
            .map_err(|e| Error::io(&self.place, e))?;
        self.start = 0;
        self.end = 0;
        self.offset = to;
        Ok(())
    }
}
