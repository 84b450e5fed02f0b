//! `make bench`: throughput and peak memory of the streaming programs on generated recordings,
//! each against a baseline measured in the same run.
//!
//! The baseline (`csv-passthrough`, in this crate) reads every record with the csv crate and
//! writes it back unchanged: the least any CSV-to-CSV stage has to do. A stage's ratio is its
//! rows per second over the baseline's; the target is at least 0.6. Peak memory is the child's
//! maximum resident set size as the kernel reports it (wait4), on 1 M and 4 M rows: a stage that
//! streams in constant memory shows the same figure for both.
//!
//! Usage: gyrocal-bench BIN_DIR [ROWS...]   (default rows: 1000000 4000000)

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

struct Measured {
    seconds: f64,
    max_rss_kib: i64,
}

/// Runs `exe args < input > /dev/null` and measures wall time and peak RSS of that child alone.
fn measure(exe: &Path, args: &[&str], input: &Path) -> Measured {
    measure_with(exe, args, input, Stdio::inherit()).0
}

/// Like [`measure`], and returns the child's stderr when `stderr` is piped.
// The child is reaped by wait4 below (which also yields its rusage), not by Child::wait.
#[allow(clippy::zombie_processes)]
fn measure_with(exe: &Path, args: &[&str], input: &Path, stderr: Stdio) -> (Measured, String) {
    use std::io::Read;
    let stdin = File::open(input).expect("open the generated input");
    let start = Instant::now();
    let mut child = Command::new(exe)
        .args(args)
        .stdin(stdin)
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 on our own child with valid pointers to locals.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let seconds = start.elapsed().as_secs_f64();
    assert_eq!(r, pid, "wait4 failed");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{} {args:?} failed",
        exe.display()
    );
    Measured {
        seconds,
        max_rss_kib: usage.ru_maxrss,
    }
}

/// A recording like a capture's: t (ms resolution), raw gyro counts, accelerometer in g (4
/// decimals) and magnetometer counts: 10 columns, with rates that move so that the filter and
/// the attitude integration do real work.
fn generate(path: &Path, rows: usize) {
    let mut w = BufWriter::with_capacity(1 << 20, File::create(path).expect("create the input"));
    writeln!(w, "t,gx,gy,gz,ax,ay,az,mx,my,mz").unwrap();
    for i in 0..rows {
        let t = 1_765_630_000.0 + i as f64 * 0.001;
        let s = (i as f64 * 0.0007).sin();
        let g = [-403.0 + 300.0 * s, 4972.0 - 200.0 * s, -795.0 + 500.0 * s].map(f64::round);
        writeln!(
            w,
            "{t:.3},{},{},{},{:.4},{:.4},{:.4},{},{},{}",
            g[0],
            g[1],
            g[2],
            0.01 * s,
            -0.02,
            0.998,
            215,
            (325.0 * s).round(),
            -401
        )
        .unwrap();
    }
    w.flush().unwrap();
}

fn main() {
    let mut args = std::env::args().skip(1);
    let bin_dir = PathBuf::from(args.next().expect("usage: gyrocal-bench BIN_DIR [ROWS...]"));
    let mut sizes: Vec<usize> = args
        .map(|a| a.parse().expect("ROWS is a whole number"))
        .collect();
    if sizes.is_empty() {
        sizes = vec![1_000_000, 4_000_000];
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("bench/ is inside the repository");
    let cal = root.join("testdata/cal/paper-eq2.json");
    let cal = cal.to_str().expect("a UTF-8 path");
    let tmp = std::env::temp_dir().join(format!("gyrocal-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("create a temporary folder");

    let stages: Vec<(&str, Vec<&str>)> = vec![
        ("csv-passthrough", vec![]),
        ("gyro-apply", vec!["--cal", cal]),
        ("gyro-kalman", vec!["--r", "0.0004", "--keep-raw"]),
        (
            "gyro-attitude",
            vec!["--init", "0,0,0", "--method", "exact"],
        ),
    ];

    println!(
        "{:>9}  {:<16} {:>9} {:>12} {:>9} {:>10}",
        "rows", "program", "seconds", "rows/s", "ratio", "peak MiB"
    );
    for &rows in &sizes {
        let input = tmp.join(format!("bench-{rows}.csv"));
        generate(&input, rows);
        let mut base_rate = None;
        for (name, args) in &stages {
            let exe = bin_dir.join(name);
            if !exe.exists() {
                println!("{rows:>9}  {name:<16} (not built, skipped)");
                continue;
            }
            // Best of three: the machine is shared, and the fastest run is the one least
            // disturbed by others.
            let runs: Vec<Measured> = (0..3).map(|_| measure(&exe, args, &input)).collect();
            let best = runs.iter().map(|m| m.seconds).fold(f64::INFINITY, f64::min);
            let rss = runs.iter().map(|m| m.max_rss_kib).max().unwrap_or(0);
            let rate = rows as f64 / best;
            let base = *base_rate.get_or_insert(rate);
            println!(
                "{rows:>9}  {name:<16} {best:>9.3} {rate:>12.0} {:>9.2} {:>10.1}",
                rate / base,
                rss as f64 / 1024.0
            );
        }
        let _ = std::fs::remove_file(&input);
    }
    bench_fitk(&bin_dir, root, &tmp);
    bench_allan(&bin_dir, &tmp, 10_000_000);
    let _ = std::fs::remove_dir_all(&tmp);
}
