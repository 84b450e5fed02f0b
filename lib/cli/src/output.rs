//! Files a program writes besides stdout (reports, figures, parameter files), written as
//! contract section 7 asks: never over one of the program's inputs, whole or not at all.
//!
//! A program claims every output path before its work ([`Outputs::claim`]): the path must not
//! be one of the inputs (by device and inode, so a link or another spelling of the same file is
//! caught too), nor be named twice, and a temporary file is made beside it at once, which
//! proves that its folder exists and can be written. The work writes into the temporary files
//! ([`Outputs::write`]); [`Outputs::finish`] renames them all onto their
//! names only when every one is complete. A run that fails on the way leaves every file that
//! was there as it was: the temporary files are removed when [`Outputs`] is dropped.
//!
//! An output that exists and is not a regular file (`/dev/null`, a FIFO, a terminal) cannot be
//! replaced by a rename, and must not be (renaming onto `/dev/null` would replace the device):
//! it is written in place, at the end, as a shell redirection would.

use std::io::Write;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use gyrocal_core::{Error, Result};

/// A file's identity on this machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FileKey {
    dev: u64,
    ino: u64,
}

impl FileKey {
    fn of(meta: &std::fs::Metadata) -> FileKey {
        FileKey {
            dev: meta.dev(),
            ino: meta.ino(),
        }
    }
}

/// The identity of what file descriptor `fd` of this process (0 or 1) is, when it is a
/// regular file: a redirection `< raw.csv` or `> raw.csv`.
fn std_file(fd: Std) -> Option<FileKey> {
    use std::os::fd::AsFd;
    let owned = match fd {
        Std::In => std::io::stdin().as_fd().try_clone_to_owned(),
        Std::Out => std::io::stdout().as_fd().try_clone_to_owned(),
    }
    .ok()?;
    let meta = std::fs::File::from(owned).metadata().ok()?;
    meta.is_file().then(|| FileKey::of(&meta))
}

#[derive(Debug, Clone, Copy)]
enum Std {
    In,
    Out,
}

/// Whether standard output is open. A program started with it closed (`1>&-`) would lose its
/// whole output without an error: before `main`, Rust's runtime reopens a closed standard
/// descriptor on `/dev/null`, read and write. A shell's `> /dev/null` opens it write-only, so
/// `/dev/null` open for both is taken for a descriptor that was closed.
pub fn check_stdout_open() -> Result<()> {
    use std::os::fd::AsFd;
    let closed = |why: String| {
        Error::usage(
            "<stdout>",
            format!(
                "standard output is closed ({why}): the output would be lost; redirect it (> /dev/null to discard it)"
            ),
        )
    };
    std::io::stdout()
        .as_fd()
        .try_clone_to_owned()
        .map_err(|e| closed(e.to_string()))?;
    if reopened_on_dev_null() {
        return Err(closed("it was reopened on /dev/null at start".into()));
    }
    Ok(())
}

/// Standard output is `/dev/null` opened read-write, as the runtime reopens a closed one.
fn reopened_on_dev_null() -> bool {
    let on_null = std::fs::read_link("/proc/self/fd/1").is_ok_and(|p| p == Path::new("/dev/null"));
    on_null
        && std::fs::read_to_string("/proc/self/fdinfo/1").is_ok_and(|info| {
            info.lines()
                .find_map(|l| l.strip_prefix("flags:"))
                .and_then(|f| u32::from_str_radix(f.trim(), 8).ok())
                // The access mode's two bits: 2 is O_RDWR.
                .is_some_and(|flags| flags & 3 == 2)
        })
}

/// A write past a file-size limit (`ulimit -f`) sends SIGXFSZ, whose default action ends the
/// process at once, leaving a temporary file behind. With a handler installed the write fails
/// with EFBIG instead, and the run ends as any failed run does, cleaning up.
fn catch_file_size_signal() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        // If this fails the default action stays: the old files are still kept.
        let _ = signal_hook::flag::register(signal_hook::consts::SIGXFSZ, flag);
    });
}

/// One claimed output: its name as the user gave it, the flag that named it, and where its
/// contents go until the run finishes.
#[derive(Debug)]
struct Claim {
    flag: String,
    path: PathBuf,
    into: Into,
    written: bool,
}

/// Where a claimed output's contents wait.
#[derive(Debug)]
enum Into {
    /// A temporary file beside the output, renamed onto it at the end.
    Temp(tempfile::NamedTempFile),
    /// An output that is a device or a FIFO: its bytes, written into it at the end.
    InPlace(Vec<u8>),
}

/// The output files of one run. See the module documentation.
#[derive(Debug)]
pub struct Outputs {
    inputs: Vec<(String, FileKey)>,
    claims: Vec<Claim>,
}

impl Outputs {
    /// The outputs of a run that reads `inputs` (`None` or `-` is standard input, which
    /// counts when it is a regular file). Refuses a standard output redirected onto one of the
    /// inputs: the shell has emptied it already, and reading on would turn nothing into
    /// nothing without a word.
    pub fn new<'a>(inputs: impl IntoIterator<Item = Option<&'a Path>>) -> Result<Outputs> {
        catch_file_size_signal();
        let mut known = Vec::new();
        for input in inputs {
            match input {
                Some(p) if p != Path::new("-") => {
                    if let Ok(meta) = std::fs::metadata(p) {
                        known.push((p.display().to_string(), FileKey::of(&meta)));
                    }
                }
                _ => {
                    if let Some(key) = std_file(Std::In) {
                        known.push(("standard input".to_string(), key));
                    }
                }
            }
        }
        if let Some(out) = std_file(Std::Out)
            && let Some((name, _)) = known.iter().find(|(_, k)| *k == out)
        {
            return Err(Error::usage(
                "<stdout>",
                format!("is the input {name}: a program never writes over its own input"),
            ));
        }
        Ok(Outputs {
            inputs: known,
            claims: Vec::new(),
        })
    }

    /// Claims `path`, named by `flag`, as an output of this run; see the module documentation.
    pub fn claim(&mut self, flag: &str, path: &Path) -> Result<()> {
        let place = format!("{flag} {}", path.display());
        if let Ok(meta) = std::fs::metadata(path) {
            let key = FileKey::of(&meta);
            if let Some((name, _)) = self.inputs.iter().find(|(_, k)| *k == key) {
                return Err(Error::usage(
                    place,
                    format!("is the input {name}: a program never writes over its own input"),
                ));
            }
            if meta.is_dir() {
                return Err(Error::usage(place, "is a folder, not a file"));
            }
            if !meta.is_file() {
                self.claims.push(Claim {
                    flag: flag.to_string(),
                    path: path.to_path_buf(),
                    into: Into::InPlace(Vec::new()),
                    written: false,
                });
                return Ok(());
            }
        }
        let full = absolute(path);
        if let Some(other) = self.claims.iter().find(|c| absolute(&c.path) == full) {
            return Err(Error::usage(
                place,
                format!(
                    "is also named by {}: one file cannot hold two outputs",
                    other.flag
                ),
            ));
        }
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| Error::usage(&place, "names no file"))?;
        let temp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".part")
            .tempfile_in(&dir)
            .map_err(|e| {
                Error::usage(
                    &place,
                    format!("cannot be written: {e} (its folder {})", dir.display()),
                )
            })?;
        self.claims.push(Claim {
            flag: flag.to_string(),
            path: path.to_path_buf(),
            into: Into::Temp(temp),
            written: false,
        });
        Ok(())
    }

    /// Claims each of `paths`, all named by `flag`.
    pub fn claim_all<'a>(
        &mut self,
        flag: &str,
        paths: impl IntoIterator<Item = &'a PathBuf>,
    ) -> Result<()> {
        paths.into_iter().try_for_each(|p| self.claim(flag, p))
    }

    fn find(&mut self, path: &Path) -> Result<&mut Claim> {
        self.claims
            .iter_mut()
            .find(|c| c.path == path)
            .ok_or_else(|| {
                Error::usage(
                    path.display().to_string(),
                    "an output that was not claimed before the work (a bug)",
                )
            })
    }

    /// Puts `bytes` into the claimed output `path` (replacing what was put there before).
    pub fn write(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        let claim = self.find(path)?;
        let place = claim.path.display().to_string();
        match &mut claim.into {
            Into::Temp(temp) => {
                let f = temp.as_file_mut();
                f.set_len(0)
                    .and_then(|()| std::io::Seek::rewind(f))
                    .and_then(|()| f.write_all(bytes))
                    .and_then(|()| f.flush())
                    .map_err(|e| Error::io(place, e))?;
            }
            Into::InPlace(held) => *held = bytes.to_vec(),
        }
        claim.written = true;
        Ok(())
    }

    /// Renames every written output onto its name, the last step of a run that succeeded.
    /// Outputs claimed but never written (a part the run did not make) are dropped unwritten.
    pub fn finish(self) -> Result<()> {
        for claim in self.claims {
            if !claim.written {
                continue;
            }
            let place = format!("{} {}", claim.flag, claim.path.display());
            match claim.into {
                Into::Temp(temp) => {
                    temp.as_file()
                        .sync_all()
                        .map_err(|e| Error::io(&place, e))?;
                    temp.persist(&claim.path)
                        .map_err(|e| Error::io(&place, e.error))?;
                }
                Into::InPlace(bytes) => std::fs::OpenOptions::new()
                    .write(true)
                    .open(&claim.path)
                    .and_then(|mut f| f.write_all(&bytes))
                    .map_err(|e| Error::io(&place, e))?,
            }
        }
        Ok(())
    }
}

/// `path` made absolute against the working folder, its folder resolved through links when
/// it exists, so that two spellings of one file compare equal.
fn absolute(path: &Path) -> PathBuf {
    let joined = std::env::current_dir()
        .map(|d| d.join(path))
        .unwrap_or_else(|_| path.to_path_buf());
    match (joined.parent(), joined.file_name()) {
        (Some(dir), Some(name)) => dir
            .canonicalize()
            .map(|d| d.join(name))
            .unwrap_or(joined.clone()),
        _ => joined,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use gyrotest::scratch;

    #[test]
    fn an_output_that_is_an_input_is_refused_under_any_name() {
        let dir = scratch("same");
        let input = dir.join("raw.csv");
        std::fs::write(&input, "t,gx\n").unwrap();
        let link = dir.join("link.csv");
        std::os::unix::fs::symlink(&input, &link).unwrap();
        let mut out = Outputs::new([Some(input.as_path())]).unwrap();
        for p in [&input, &link, &dir.join(".").join("raw.csv")] {
            let e = out.claim("--report", p).unwrap_err();
            assert_eq!(e.kind(), gyrocal_core::error::Kind::Usage);
            assert!(
                e.to_string().contains("never writes over its own input"),
                "{e}"
            );
        }
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "t,gx\n");
    }

    #[test]
    fn outputs_appear_only_when_the_run_finishes() {
        let dir = scratch("finish");
        let old = dir.join("ok.md");
        std::fs::write(&old, "old").unwrap();
        let new = dir.join("new.md");
        {
            let mut out = Outputs::new([None]).unwrap();
            out.claim("--report", &old).unwrap();
            out.claim("--report", &new).unwrap();
            out.write(&old, b"half").unwrap();
            // Dropped without finish: a failed run.
        }
        assert_eq!(std::fs::read_to_string(&old).unwrap(), "old");
        assert!(!new.exists());
        let mut out = Outputs::new([None]).unwrap();
        out.claim("--report", &old).unwrap();
        out.claim("--report", &new).unwrap();
        out.write(&old, b"whole").unwrap();
        out.write(&new, b"also").unwrap();
        out.finish().unwrap();
        assert_eq!(std::fs::read_to_string(&old).unwrap(), "whole");
        assert_eq!(std::fs::read_to_string(&new).unwrap(), "also");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 2, "no temporary file is left behind");
    }

    #[test]
    fn a_folder_that_cannot_take_the_file_is_refused_before_the_work() {
        let mut out = Outputs::new([None]).unwrap();
        let e = out
            .claim("--report", Path::new("/nonexistent/x.html"))
            .unwrap_err();
        assert_eq!(e.kind(), gyrocal_core::error::Kind::Usage);
        assert!(e.to_string().contains("cannot be written"), "{e}");
    }

    #[test]
    fn a_device_is_written_in_place_not_replaced() {
        let mut out = Outputs::new([None]).unwrap();
        let null = Path::new("/dev/null");
        out.claim("--report", null).unwrap();
        out.write(null, b"discarded").unwrap();
        out.finish().unwrap();
        let meta = std::fs::metadata(null).unwrap();
        assert!(!meta.is_file(), "/dev/null is still the device");
    }

    #[test]
    fn one_file_named_twice_is_refused() {
        let dir = scratch("twice");
        let mut out = Outputs::new([None]).unwrap();
        out.claim("--report", &dir.join("a.md")).unwrap();
        let e = out.claim("--plot", &dir.join("./a.md")).unwrap_err();
        assert!(e.to_string().contains("also named by --report"), "{e}");
    }
}
