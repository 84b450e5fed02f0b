//! Runs a program of the workspace the way a shell would and keeps what it did, so that a test
//! can assert on stdout, stderr and the exit code, and a failing assertion shows all three.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// What a finished run left behind.
#[derive(Debug)]
pub struct Output {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Output {
    fn show(&self) -> String {
        format!(
            "exit {:?}\n--- stdout\n{}\n--- stderr\n{}",
            self.code, self.stdout, self.stderr
        )
    }

    /// Asserts exit 0 and returns self.
    #[track_caller]
    pub fn success(&self) -> &Self {
        assert_eq!(self.code, Some(0), "expected success\n{}", self.show());
        self
    }

    /// Asserts the exit code and that stderr contains `needle`.
    #[track_caller]
    pub fn fails(&self, code: i32, needle: &str) -> &Self {
        assert_eq!(
            self.code,
            Some(code),
            "expected exit {code}\n{}",
            self.show()
        );
        assert!(
            self.stderr.contains(needle),
            "stderr lacks {needle:?}\n{}",
            self.show()
        );
        self
    }

    /// Asserts stdout is exactly `want`.
    #[track_caller]
    pub fn stdout_is(&self, want: &str) -> &Self {
        assert_eq!(self.stdout, want, "stdout differs\n{}", self.show());
        self
    }

    /// The stdout lines.
    pub fn lines(&self) -> Vec<&str> {
        self.stdout.lines().collect()
    }
}

/// Runs `exe` with `args`, feeding `stdin`.
pub fn run(exe: &str, args: &[&str], stdin: &str) -> Output {
    run_bytes(exe, args, stdin.as_bytes())
}

/// Like [`run`], with raw bytes on stdin. A program still running after five minutes (none
/// of the tests' runs takes a second) is killed and the test fails: a hang never stalls CI.
pub fn run_bytes(exe: &str, args: &[&str], stdin: &[u8]) -> Output {
    run_bytes_within(exe, args, stdin, std::time::Duration::from_secs(300))
        .unwrap_or_else(|| panic!("{exe} {args:?} did not end within 300 s"))
}

/// Like [`run_bytes`], but the program is killed if it has not ended within `limit`: `None`
/// then (a hang), so that a test fails instead of waiting for ever.
pub fn run_bytes_within(
    exe: &str,
    args: &[&str],
    stdin: &[u8],
    limit: std::time::Duration,
) -> Option<Output> {
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {exe}: {e}"));
    let mut pipe = child.stdin.take().expect("stdin was piped");
    let input = stdin.to_vec();
    // Write from a thread: a program that fails early stops reading, and a large input would
    // otherwise fill the pipe and hang the test.
    let writer = std::thread::spawn(move || {
        let _ = pipe.write_all(&input);
    });
    // Read both outputs on threads, so that a full pipe cannot stall the child.
    let mut out = child.stdout.take().expect("stdout was piped");
    let mut err = child.stderr.take().expect("stderr was piped");
    let reader = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = std::io::Read::read_to_end(&mut out, &mut v);
        v
    });
    let err_reader = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = std::io::Read::read_to_end(&mut err, &mut v);
        v
    });
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for the child") {
            break Some(status);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    let _ = writer.join();
    let stdout = reader.join().unwrap_or_default();
    let stderr = err_reader.join().unwrap_or_default();
    status.map(|s| Output {
        code: s.code(),
        stdout: String::from_utf8_lossy(&stdout).into_owned(),
        stderr: String::from_utf8_lossy(&stderr).into_owned(),
    })
}

/// The repository's root (the workspace folder), from a crate's manifest directory.
pub fn repo_root() -> PathBuf {
    let mut dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    while !dir.join("testdata").is_dir() {
        if !dir.pop() {
            panic!("no testdata/ above {}", env!("CARGO_MANIFEST_DIR"));
        }
    }
    dir
}

/// A file under `testdata/`.
pub fn testdata(rel: impl AsRef<Path>) -> PathBuf {
    repo_root().join("testdata").join(rel)
}

/// A fresh temporary folder for one test, removed by the caller if it likes. Each call gets
/// its own folder, also when tests running at once ask for the same name.
pub fn scratch(name: &str) -> PathBuf {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("gyrocal-test-{}-{n}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create a scratch folder");
    dir
}

/// One malformed input for a program that reads `t gx gy gz`.
#[derive(Debug, Clone, Copy)]
pub struct BadInput<'a> {
    pub name: &'static str,
    pub stdin: &'a str,
    /// Text stderr must contain: the line and the column, or what is wrong.
    pub needle: &'a str,
    /// Records that come before the fault and must have been written.
    pub good_records: usize,
}

/// The classes of bad input that every streaming program's tests share.
pub fn bad_inputs() -> Vec<BadInput<'static>> {
    vec![
        BadInput {
            name: "empty",
            stdin: "",
            needle: "<stdin>: empty input",
            good_records: 0,
        },
        BadInput {
            name: "blank lines only",
            stdin: "\n \n",
            needle: "<stdin>: empty input",
            good_records: 0,
        },
        BadInput {
            name: "header only",
            stdin: "t,gx,gy,gz\n",
            needle: "<stdin>: no records",
            good_records: 0,
        },
        BadInput {
            name: "missing column",
            stdin: "t,gx,gy\n0,1,2\n",
            needle: "<stdin>:1: column \"gz\": not in the input (it has: t,gx,gy)",
            good_records: 0,
        },
        BadInput {
            name: "non-numeric",
            stdin: "t,gx,gy,gz\n0,1,2,3\n0.01,1.2.3,2,3\n0.02,1,2,3\n",
            needle: "<stdin>:3: column \"gx\": not a number: \"1.2.3\"",
            good_records: 1,
        },
        BadInput {
            name: "NaN",
            stdin: "t,gx,gy,gz\n0,1,2,3\n0.01,1,2,3\n0.02,1,NaN,3\n",
            needle: "<stdin>:4: column \"gy\": not a finite number: \"NaN\"",
            good_records: 2,
        },
        BadInput {
            name: "infinity",
            stdin: "t,gx,gy,gz\n0,1,2,3\n0.01,1,2,-inf\n",
            needle: "<stdin>:3: column \"gz\": not a finite number: \"-inf\"",
            good_records: 1,
        },
        BadInput {
            name: "empty field",
            stdin: "t,gx,gy,gz\n0,1,2,3\n0.01,1,,3\n",
            needle: "<stdin>:3: column \"gy\": missing value",
            good_records: 1,
        },
        BadInput {
            name: "ragged row",
            stdin: "t,gx,gy,gz\n0,1,2,3\n0.01,1,2\n",
            needle: "<stdin>:3: row has 3 field(s), the header has 4",
            good_records: 1,
        },
        BadInput {
            name: "broken NDJSON line",
            stdin: "{\"t\":0,\"gx\":1,\"gy\":2,\"gz\":3}\n{\"t\":0.01,\"gx\":1,\"gy\":\n",
            needle: "<stdin>:2: not valid JSON",
            good_records: 1,
        },
        BadInput {
            name: "non-object NDJSON",
            stdin: "{\"t\":0,\"gx\":1,\"gy\":2,\"gz\":3}\n[0.01,1,2,3]\n",
            needle: "<stdin>:2: expected a JSON object, found an array",
            good_records: 1,
        },
        BadInput {
            name: "NDJSON string where a number belongs",
            stdin: "{\"t\":0,\"gx\":1,\"gy\":2,\"gz\":3}\n{\"t\":0.01,\"gx\":\"1.5\",\"gy\":2,\"gz\":3}\n",
            needle: "<stdin>:2: column \"gx\": not a number: \"1.5\"",
            good_records: 1,
        },
        // The classes a new-user trial found.
        BadInput {
            name: "unterminated quote",
            stdin: "t,gx,gy,gz\n0,1,2,3\n0.01,1,2,3\n0.02,\"1,2,3\n0.03,1,2,3\n0.04,1,2,3\n",
            needle: "<stdin>:4: a quoted field starts here and is never closed",
            good_records: 2,
        },
        BadInput {
            name: "text after a closing quote",
            stdin: "t,gx,gy,gz\n0,1,2,3\n0.01,\"25\"x,2,3\n0.02,1,2,3\n",
            needle: "<stdin>:3: text after the closing quote of a quoted field",
            good_records: 1,
        },
        BadInput {
            name: "old Mac line ends",
            stdin: "t,gx,gy,gz\r0,1,2,3\r0.01,1,2,3\r0.02,1,x,3\r",
            needle: "<stdin>:4: column \"gy\": not a number: \"x\"",
            good_records: 2,
        },
        BadInput {
            name: "spaces after the header's commas",
            stdin: "t, gx, gy, gz\n0,1,2,3\n",
            needle: "(it has: t, gx, gy, gz); the header has \" gx\", and names are matched exactly (spaces and case count)",
            good_records: 0,
        },
        BadInput {
            name: "NDJSON key twice",
            stdin: "{\"t\":0,\"gx\":1,\"gy\":2,\"gz\":3}\n{\"t\":0.01,\"gx\":1,\"gy\":2,\"gz\":3,\"gx\":4}\n",
            needle: "<stdin>:2: key \"gx\" appears twice",
            good_records: 1,
        },
        BadInput {
            name: "NDJSON null",
            stdin: "{\"t\":0,\"gx\":1,\"gy\":2,\"gz\":3}\n{\"t\":0.01,\"gx\":1,\"gy\":2,\"gz\":null}\n",
            needle: "<stdin>:2: column \"gz\": missing value",
            good_records: 1,
        },
    ]
}

/// Runs every [`bad_inputs`] case through `exe args`: exit 1, the named place on stderr, and
/// exactly the good records before the fault on stdout (a CSV output also has its header).
pub fn check_bad_inputs(exe: &str, args: &[&str]) {
    check_cases(exe, args, |case, out| {
        let csv = !case.stdin.trim_start().starts_with('{');
        let header = usize::from(csv && !out.stdout.is_empty());
        assert_eq!(
            out.lines().len(),
            case.good_records + header,
            "{}: good records before the fault\n{}",
            case.name,
            out.show()
        );
    });
}

/// Runs every [`bad_inputs`] case through a program that analyses a whole recording and writes
/// no records (gyro-allan): exit 1, the named place on stderr, nothing on stdout (it writes
/// only once the whole input has been read).
pub fn check_bad_inputs_whole(exe: &str, args: &[&str]) {
    check_bad_inputs_whole_as(exe, args, ["gx", "gy", "gz"]);
}

/// [`check_bad_inputs_whole`] for a program that reads another vector than the gyro's: every
/// case's `gx gy gz` (in its input and in the message expected) become `names`.
pub fn check_bad_inputs_whole_as(exe: &str, args: &[&str], names: [&str; 3]) {
    let rename = |text: &str| {
        ["gx", "gy", "gz"]
            .iter()
            .zip(names)
            .fold(text.to_string(), |t, (from, to)| t.replace(from, to))
    };
    check_cases_renamed(exe, args, &rename, |case, out| {
        assert!(
            out.stdout.is_empty(),
            "{}: stdout\n{}",
            case.name,
            out.show()
        );
    });
}

/// Every [`bad_inputs`] case: exit 1, the named place on stderr, no panic; then `stdout_rule`.
fn check_cases(exe: &str, args: &[&str], stdout_rule: impl Fn(&BadInput, &Output)) {
    check_cases_renamed(exe, args, &|t: &str| t.to_string(), stdout_rule);
}

fn check_cases_renamed(
    exe: &str,
    args: &[&str],
    rename: &dyn Fn(&str) -> String,
    stdout_rule: impl Fn(&BadInput, &Output),
) {
    for case in bad_inputs() {
        let (stdin, needle) = (rename(case.stdin), rename(case.needle));
        let case = BadInput {
            stdin: &stdin,
            needle: &needle,
            ..case
        };
        let out = run(exe, args, case.stdin);
        assert_eq!(
            out.code,
            Some(1),
            "{}: expected exit 1\n{}",
            case.name,
            out.show()
        );
        assert!(
            out.stderr.contains(case.needle),
            "{}: stderr lacks {:?}\n{}",
            case.name,
            case.needle,
            out.show()
        );
        assert!(
            !out.stderr.contains("panicked"),
            "{}: panicked\n{}",
            case.name,
            out.show()
        );
        stdout_rule(&case, &out);
    }
}

/// Runs the classes of bad input that need more than stdin through a streaming program `exe
/// args`: those of [`check_usage_errors`], a byte-order mark before NDJSON (read as NDJSON),
/// and NDJSON whose keys change at record 3 with `--output csv` (exit 1 after the two good
/// records, which are written).
pub fn check_bad_invocations(exe: &str, args: &[&str]) {
    check_usage_errors(exe, args);
    let ndjson = "{\"t\":0,\"gx\":1,\"gy\":2,\"gz\":3}\n{\"t\":0.01,\"gx\":1,\"gy\":2,\"gz\":3}\n";
    let out = run(exe, args, &format!("\u{feff}{ndjson}"));
    out.success();
    assert!(
        out.stdout.starts_with('{') && out.lines().len() == 2,
        "BOM\n{}",
        out.show()
    );

    let mut with = args.to_vec();
    with.extend(["--output", "csv"]);
    let changed = format!("{ndjson}{{\"t\":0.02,\"gx\":1,\"gy\":2,\"gz\":3,\"extra\":7}}\n");
    let out = run(exe, &with, &changed);
    out.fails(
        1,
        "<stdin>:3: key \"extra\" is not among the first record's keys",
    );
    assert_eq!(
        out.lines().len(),
        3,
        "header and the two good records\n{}",
        out.show()
    );
}

/// The usage errors every program that reads a file shares: a folder as the input (exit 2)
/// and an unknown flag (exit 2, the message starting with the program's name).
pub fn check_usage_errors(exe: &str, args: &[&str]) {
    let program = Path::new(exe)
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or(exe)
        .to_string();
    let dir = scratch("folder-input");
    let mut with = args.to_vec();
    let folder = dir.display().to_string();
    with.push(&folder);
    run(exe, &with, "").fails(2, "is a folder, not a file of records");
    let _ = std::fs::remove_dir_all(&dir);

    let mut with = args.to_vec();
    with.push("--no-such-flag");
    let out = run(exe, &with, "");
    out.fails(
        2,
        &format!("{program}: unexpected argument '--no-such-flag'"),
    );
    assert!(
        !out.stderr.contains("error:"),
        "clap's prefix\n{}",
        out.show()
    );
}

/// A program of the workspace, from the target folder the running test was built into.
///
/// `cargo test --workspace` builds a package's binary only when that package has integration
/// tests (`tests/`) or benches; a program without them is compiled as a unit-test harness and
/// nothing else. So every program under `bins/` keeps a `tests/cli.rs`, which is also where its
/// command-line behaviour is tested.
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("a test binary lives in target/<profile>/deps");
    let bin = dir.join(name);
    assert!(
        bin.exists(),
        "{} is not built: run `cargo test --workspace` (or `make test`)",
        bin.display()
    );
    bin
}

/// PATH with the workspace's binaries first.
fn workspace_path() -> String {
    let bin_dir = workspace_bin("gyro-apply")
        .parent()
        .expect("a folder")
        .to_path_buf();
    format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    )
}

/// The programs of the workspace, one per folder of `bins/`, by name.
pub fn programs() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(repo_root().join("bins"))
        .expect("bins/")
        .map(|e| {
            e.expect("a folder entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    names
}

/// A pseudo-terminal pair (master, slave) of `rows` by `cols` characters.
#[allow(unsafe_code)]
pub fn pty(rows: u16, cols: u16) -> (std::os::fd::OwnedFd, std::os::fd::OwnedFd) {
    use std::os::fd::{FromRawFd, OwnedFd};
    let (mut master, mut slave) = (0, 0);
    let size = libc::winsize {
        ws_row: rows,
        ws_col: cols,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    // SAFETY: openpty writes two descriptors into the locals; the name and the settings may be
    // null, the size is read only.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            &size,
        )
    };
    assert_eq!(r, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: both descriptors were just opened and belong to nobody else.
    unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) }
}

/// Runs a shell line with the workspace's binaries first on PATH, from the repository root.
pub fn shell(line: &str) -> Output {
    let path = workspace_path();
    let out = Command::new("bash")
        .args(["-c", &format!("set -o pipefail; {line}")])
        .current_dir(repo_root())
        .env("PATH", path)
        .output()
        .expect("run bash");
    Output {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Runs a shell line as [`shell`] does, with its address space limited to `mem_mib` MiB and
/// its CPU time to `cpu_s` seconds (setrlimit, through the shell's `ulimit`), and returns
/// what it did with the wall time it took: a bound that a test can assert, for a program fed
/// a file that claims gigabytes. A program that passes the memory bound fails its allocation
/// (abort, exit 134); one that passes the CPU bound is killed (SIGXCPU).
pub fn shell_limited(line: &str, mem_mib: u64, cpu_s: u64) -> (Output, std::time::Duration) {
    let start = std::time::Instant::now();
    let out = shell(&format!(
        "ulimit -v {} && ulimit -t {cpu_s} && {{ {line}; }}",
        mem_mib * 1024
    ));
    (out, start.elapsed())
}

/// Sends signal `sig` (`INT`, `TERM`, ...) to process `pid` with kill(1), asserting it went.
pub fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill -{sig} {pid}");
}

/// The `event` of each line of an event log (contract section 3), in order.
pub fn event_kinds(ndjson: &str) -> Vec<String> {
    ndjson
        .lines()
        .map(|l| {
            let v: serde_json::Value =
                serde_json::from_str(l).unwrap_or_else(|e| panic!("not an event: {l}: {e}"));
            v["event"]
                .as_str()
                .unwrap_or_else(|| panic!("no event: {l}"))
                .to_string()
        })
        .collect()
}

/// A program's CSV output read back: the header and the records, columns found by name.
#[derive(Debug)]
pub struct Table {
    pub headers: csv::StringRecord,
    pub rows: Vec<csv::StringRecord>,
}

impl Table {
    /// Reads CSV text; panics (failing the test) on text the csv crate cannot read.
    #[track_caller]
    pub fn parse(text: &str) -> Table {
        let mut rdr = csv::Reader::from_reader(text.as_bytes());
        let headers = rdr.headers().expect("a CSV header").clone();
        let rows = rdr.records().map(|r| r.expect("a CSV record")).collect();
        Table { headers, rows }
    }

    /// The index of column `name`; panics if there is none.
    #[track_caller]
    pub fn col(&self, name: &str) -> usize {
        self.headers
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.headers))
    }
}

/// A field that must be a number.
#[track_caller]
pub fn num(field: &str) -> f64 {
    field
        .parse()
        .unwrap_or_else(|_| panic!("not a number: {field:?}"))
}

/// Runs a shell line as [`shell`] does, but with its stderr on a pseudo-terminal (120 columns),
/// as a user at a terminal sees it: for the progress bars, which are drawn only there. Returns
/// what the terminal received as `stderr` (bar drawings, escape codes and all).
pub fn shell_with_terminal_stderr(line: &str) -> Output {
    use std::io::Read;
    let (master, slave) = pty(40, 120);
    let path = workspace_path();
    let mut child = Command::new("bash")
        .args(["-c", &format!("set -o pipefail; {line}")])
        .current_dir(repo_root())
        .env("PATH", path)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::from(slave))
        .spawn()
        .expect("run bash");
    // The parent's copy of the slave went into the child's stderr and is closed here with
    // `Command`, so the master reads EIO once the child and its children have exited.
    let reader = std::thread::spawn(move || {
        let mut file = std::fs::File::from(master);
        let mut seen = Vec::new();
        let mut buf = [0u8; 4096];
        loop {
            match file.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => seen.extend_from_slice(&buf[..n]),
            }
        }
        seen
    });
    let mut stdout = String::new();
    if let Some(mut out) = child.stdout.take() {
        let _ = out.read_to_string(&mut stdout);
    }
    let status = child.wait().expect("wait for bash");
    let stderr = reader.join().expect("the terminal's reader");
    Output {
        code: status.code(),
        stdout,
        stderr: String::from_utf8_lossy(&stderr).into_owned(),
    }
}

/// Writers of ROS 1 bag records, from the format's layout (ROS wiki, Bags/Format/2.0), for
/// tests and the bench that build recordings byte by byte.
pub mod ros1 {
    /// A header field: its length, `name=`, the value.
    pub fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
        out.extend(((name.len() + 1 + value.len()) as u32).to_le_bytes());
        out.extend(name.as_bytes());
        out.push(b'=');
        out.extend(value);
    }

    /// A record: header length, header, data length, data.
    pub fn record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
        out.extend((header.len() as u32).to_le_bytes());
        out.extend(header);
        out.extend((data.len() as u32).to_le_bytes());
        out.extend(data);
    }
}
