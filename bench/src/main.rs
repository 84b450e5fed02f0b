//! `make bench`: throughput and peak memory of the streaming programs on generated recordings,
//! each against a baseline measured in the same run.
//!
//! The baseline (`csv-passthrough`, in this crate) reads every record with the csv crate and
//! writes it back unchanged: the least any CSV-to-CSV stage has to do. A stage's ratio is its
//! rows per second over the baseline's, each the best of nine runs made in alternation with the
//! other's; the target is at least 0.6 (0.5 for gyro-attitude --fusion). Peak memory is the child's
//! maximum resident set size as the kernel reports it (wait4), on 1 M and 4 M rows: a stage that
//! streams in constant memory shows the same figure for both.
//!
//! Usage: gyrocal-bench BIN_DIR [ROWS...] [NAME...]   (default rows: 1000000 4000000; names
//! stages decode fitk magfit multipos thermal allan bag import run those alone).

// The bench is a developer's tool run by `make bench`: a failed step is a failed run, and
// stopping there with the step's panic is what it should do.
#![allow(clippy::unwrap_used)]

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
///
/// The child is started by this program again, as a runner (`--measure`) that starts the
/// program and waits for it: Linux counts in a process's peak memory the memory of the process
/// it was forked from, so a child forked from the bench itself, which grows as it makes the
/// larger inputs, would report the bench's peak instead of its own. The runner is small.
fn measure_with(exe: &Path, args: &[&str], input: &Path, stderr: Stdio) -> (Measured, String) {
    use std::io::Read;
    let me = std::env::current_exe().expect("the bench's own path");
    let mut child = Command::new(me)
        .arg("--measure")
        .arg(input)
        .arg(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start the runner for {}: {e}", exe.display()));
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let mut out = String::new();
    if let Some(mut o) = child.stdout.take() {
        let _ = o.read_to_string(&mut out);
    }
    let status = child.wait().expect("wait for the runner");
    assert!(status.success(), "{} {args:?} failed: {err}", exe.display());
    let mut f = out.split_whitespace();
    let seconds = f
        .next()
        .and_then(|v| v.parse().ok())
        .expect("the runner's seconds");
    let max_rss_kib = f
        .next()
        .and_then(|v| v.parse().ok())
        .expect("the runner's peak");
    (
        Measured {
            seconds,
            max_rss_kib,
        },
        err,
    )
}

/// `--measure INPUT EXE ARGS...`: runs `EXE ARGS < INPUT > /dev/null` with this process's
/// stderr, prints its wall time and peak resident set (wait4), and exits as it did.
// The child is reaped by wait4 below (which also yields its rusage), not by Child::wait.
#[allow(clippy::zombie_processes)]
fn run_measured(args: &[String]) -> ! {
    let (input, exe, rest) = (&args[0], &args[1], &args[2..]);
    let stdin = File::open(input).expect("open the generated input");
    let start = Instant::now();
    let child = Command::new(exe)
        .args(rest)
        .stdin(stdin)
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {exe}: {e}"));
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 on our own child with valid pointers to locals.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let seconds = start.elapsed().as_secs_f64();
    assert_eq!(r, pid, "wait4 failed");
    println!("{seconds} {}", usage.ru_maxrss);
    let ok = libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0;
    std::process::exit(if ok { 0 } else { 1 })
}

/// gyro-fitk on the issue's rate test: 3 axes x 12 rates x 10 s dwell at 1 kHz, against
/// reading the same file.
fn bench_fitk(bin_dir: &Path, root: &Path, tmp: &Path) {
    let cfg = std::fs::read_to_string(root.join("testdata/sim/paper.toml")).expect("paper.toml");
    let cfg = cfg.replace("rate_hz = 200.0", "rate_hz = 1000.0");
    let cfg_path = tmp.join("paper-1khz.toml");
    std::fs::write(&cfg_path, cfg).expect("write the config");
    let run = tmp.join("ratetest");
    let status = Command::new(bin_dir.join("gyro-sim"))
        .args(["record", "--config", cfg_path.to_str().unwrap(), "--plan"])
        .arg(root.join("testdata/sim/table1-plan.toml"))
        .args(["--out", run.to_str().unwrap(), "--idle-s", "1"])
        .status()
        .expect("run gyro-sim");
    assert!(status.success());
    let raw = run.join("raw.csv");
    let rows = std::fs::read_to_string(&raw)
        .map(|t| t.lines().count() - 1)
        .unwrap_or(0);
    let events = run.join("events.ndjson");
    let read = best(|| measure(&bin_dir.join("csv-passthrough"), &[], &raw));
    let fit = best(|| {
        measure(
            &bin_dir.join("gyro-fitk"),
            &["--events", events.to_str().unwrap(), "--trim-s", "0.5"],
            &raw,
        )
    });
    println!("\ngyro-fitk: {rows} rows at 1 kHz (360,000 on plateaus), 36 plateaus");
    println!(
        "  read the file (csv passthrough) {:.3} s; fit {:.3} s (target: under 1 s); ratio {:.2}",
        read.seconds,
        fit.seconds,
        fit.seconds / read.seconds
    );
}

/// gyro-fitk multi-position on imu_tk's Xsens recording (51,175 samples; the
/// target: under 0.5 s), against reading the same file.
fn bench_multipos(bin_dir: &Path, root: &Path) {
    let path = root.join("testdata/imu_tk_xsens/xsens.csv");
    let read = best(|| measure(&bin_dir.join("csv-passthrough"), &[], &path));
    let fit = best(|| measure(&bin_dir.join("gyro-fitk"), &["multi-position"], &path));
    println!("\ngyro-fitk multi-position: imu_tk's Xsens recording, 51,175 samples, 38 rests");
    println!(
        "  read the file (csv passthrough) {:.3} s; calibrate {:.3} s (target: under 0.5 s); ratio {:.2}",
        read.seconds,
        fit.seconds,
        fit.seconds / read.seconds
    );
}

/// gyro-fitk thermal on a two-hour ramp at 100 Hz (720,000 rows, made by gyro-sim; target:
/// under 1 s), against reading the same file; then gyro-apply on it with the
/// fitted file against the same file without its temperature part (target: within 10 %),
/// eleven runs each in alternation, the best of each.
fn bench_thermal(bin_dir: &Path, root: &Path, tmp: &Path) {
    let sim = tmp.join("ramp-sim.csv");
    let status = Command::new(bin_dir.join("gyro-sim"))
        .args(["static", "--config"])
        .arg(root.join("testdata/sim/thermal.toml"))
        .args(["--duration", "7200"])
        .stdout(File::create(&sim).expect("create the ramp"))
        .status()
        .expect("run gyro-sim");
    assert!(status.success());
    // The columns a thermal recording has (the simulator writes its accelerometer and
    // magnetometer too, at full precision, which would double the file).
    let path = tmp.join("ramp.csv");
    {
        let mut rdr = csv::Reader::from_path(&sim).expect("read the ramp");
        let header = rdr.headers().expect("a header").clone();
        let keep: Vec<usize> = ["t", "gx", "gy", "gz", "temp"]
            .iter()
            .map(|c| header.iter().position(|h| h == *c).expect("a ramp column"))
            .collect();
        let mut w = csv::Writer::from_path(&path).expect("write the ramp");
        w.write_record(["t", "gx", "gy", "gz", "temp"]).unwrap();
        for rec in rdr.records() {
            let rec = rec.expect("a record");
            w.write_record(keep.iter().map(|&i| &rec[i])).unwrap();
        }
        w.flush().unwrap();
    }
    let _ = std::fs::remove_file(&sim);
    let read = best(|| measure(&bin_dir.join("csv-passthrough"), &[], &path));
    let fit = best(|| measure(&bin_dir.join("gyro-fitk"), &["thermal"], &path));
    println!("\ngyro-fitk thermal: a two-hour ramp at 100 Hz, 720,000 rows of t gx gy gz temp");
    println!(
        "  read the file (csv passthrough) {:.3} s; fit {:.3} s (target: under 1 s); ratio {:.2}",
        read.seconds,
        fit.seconds,
        fit.seconds / read.seconds
    );
    let cal = tmp.join("thermal.json");
    let out = Command::new(bin_dir.join("gyro-fitk"))
        .arg("thermal")
        .arg(&path)
        .stderr(Stdio::null())
        .output()
        .expect("run gyro-fitk");
    assert!(out.status.success());
    std::fs::write(&cal, &out.stdout).expect("write the calibration");
    let text = String::from_utf8_lossy(&out.stdout);
    let plain: serde_json::Value = serde_json::from_str(&text).expect("a calibration");
    let mut plain = plain;
    if let Some(m) = plain.as_object_mut() {
        m.remove("temperature");
    }
    let plain_path = tmp.join("plain.json");
    std::fs::write(&plain_path, plain.to_string()).expect("write the calibration");
    // Eleven runs each: the difference sought is a few per cent, the machine's noise more.
    let apply = bin_dir.join("gyro-apply");
    let ((a, _), (b, _)) = alternate(
        PAIRED_RUNS,
        (&apply, &["--cal", plain_path.to_str().unwrap()]),
        (&apply, &["--cal", cal.to_str().unwrap()]),
        &path,
    );
    println!(
        "  gyro-apply without the temperature part {a:.3} s, with it {b:.3} s: {:+.1} % (target: within 10 %)",
        100.0 * (b / a - 1.0)
    );
    let _ = std::fs::remove_file(&path);
}

/// gyro-magfit on 1,000,000 samples of a distorted field over the whole sphere (the
/// target: under 1 s), against reading the same file.
fn bench_magfit(bin_dir: &Path, tmp: &Path) {
    let rows = 1_000_000usize;
    let path = tmp.join("turn.csv");
    let mut w = BufWriter::with_capacity(1 << 20, File::create(&path).expect("create the input"));
    writeln!(w, "t,mx,my,mz").unwrap();
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for k in 0..rows {
        // A Fibonacci lattice of directions, soft iron, hard iron and a little dither.
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / rows as f64;
        let r = (1.0 - z * z).sqrt();
        let (x, y) = (r * (golden * k as f64).cos(), r * (golden * k as f64).sin());
        let d = 0.2 * ((k as f64 * 12.9898).sin() * 43_758.545).fract();
        writeln!(
            w,
            "{:.3},{:.3},{:.3},{:.3}",
            k as f64 * 0.01,
            45.0 * (1.2 * x + 0.1 * y) + 18.0 + d,
            45.0 * (0.1 * x + 0.9 * y + 0.05 * z) - 27.0 - d,
            45.0 * (0.05 * y + 1.05 * z) + 9.0 + d
        )
        .unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let read = best(|| measure(&bin_dir.join("csv-passthrough"), &[], &path));
    let fit = best(|| measure(&bin_dir.join("gyro-magfit"), &[], &path));
    println!("\ngyro-magfit: {rows} samples, --fit auto (three fits)");
    println!(
        "  read the file (csv passthrough) {:.3} s; fit {:.3} s (target: under 1 s); peak {:.0} MiB",
        read.seconds,
        fit.seconds,
        fit.max_rss_kib as f64 / 1024.0
    );
    let _ = std::fs::remove_file(&path);
}

/// gyro-allan on 10,000,000 samples x 3 axes, octave grid: its own split of reading and
/// analysis, and peak memory per sample.
fn bench_allan(bin_dir: &Path, tmp: &Path, samples: usize) {
    let path = tmp.join("static.csv");
    let mut w = BufWriter::with_capacity(1 << 20, File::create(&path).expect("create the input"));
    writeln!(w, "t,gx,gy,gz").unwrap();
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        // xorshift64*: a fast deterministic source for a benchmark input, not a noise model.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for i in 0..samples {
        writeln!(
            w,
            "{:.2},{:.5},{:.5},{:.5}",
            i as f64 * 0.01,
            next(),
            next(),
            next()
        )
        .unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let (m, err) = measure_with(
        &bin_dir.join("gyro-allan"),
        &["--timing", path.to_str().unwrap()],
        &path,
        Stdio::piped(),
    );
    let timing = err
        .lines()
        .find(|l| l.contains("timing:"))
        .unwrap_or("")
        .to_string();
    let field = |key: &str| -> f64 {
        timing
            .split(key)
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap_or(f64::NAN)
    };
    let (read_s, analysis_s) = (field("read "), field("analysis "));
    println!(
        "\ngyro-allan: {samples} samples x 3 axes ({:.0} MB of CSV), octave grid",
        size as f64 / 1e6
    );
    println!(
        "  wall {:.2} s: read {read_s:.2} s, analysis {analysis_s:.2} s (analysis / read {:.2}, target under 1); peak {:.0} MiB = {:.1} bytes a sample",
        m.seconds,
        analysis_s / read_s,
        m.max_rss_kib as f64 / 1024.0,
        m.max_rss_kib as f64 * 1024.0 / samples as f64
    );
    let _ = std::fs::remove_file(path);
}

/// A recording like a capture's: t (ms resolution), raw gyro counts, accelerometer in g (4
/// decimals) and magnetometer counts: 10 columns, with rates that move so that the filter and
/// the attitude integration do real work, and a few counts of noise, so that the gyro and the
/// accelerometer change in nearly every record as a real sensor's do. The magnetometer is
/// read every `mag_every` records and repeated between: x-io's example recording
/// (`testdata/fusion/sensor_data.csv`) repeats it in 80 % of its records, which is every 5th.
fn generate(path: &Path, rows: usize, mag_every: usize) {
    // A uniform deviate in [-1, 1) from the record's index (splitmix64), so the file is the
    // same on every run.
    let noise = |i: u64| {
        let mut z = i.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    };
    let mut w = BufWriter::with_capacity(1 << 20, File::create(path).expect("create the input"));
    writeln!(w, "t,gx,gy,gz,ax,ay,az,mx,my,mz").unwrap();
    let mut m = [0.0; 3];
    for i in 0..rows {
        let t = 1_765_630_000.0 + i as f64 * 0.001;
        let s = (i as f64 * 0.0007).sin();
        let n = |k: u64| noise(10 * i as u64 + k);
        let g = [
            -403.0 + 300.0 * s + 6.0 * n(0),
            4972.0 - 200.0 * s + 6.0 * n(1),
            -795.0 + 500.0 * s + 6.0 * n(2),
        ]
        .map(f64::round);
        let a = [
            0.01 * s + 0.002 * n(3),
            -0.02 + 0.002 * n(4),
            0.998 + 0.002 * n(5),
        ];
        if i % mag_every == 0 {
            m = [
                215.0 + 2.0 * n(6),
                325.0 * s + 2.0 * n(7),
                -401.0 + 2.0 * n(8),
            ]
            .map(f64::round);
        }
        writeln!(
            w,
            "{t:.3},{},{},{},{:.4},{:.4},{:.4},{},{},{}",
            g[0], g[1], g[2], a[0], a[1], a[2], m[0], m[1], m[2]
        )
        .unwrap();
    }
    w.flush().unwrap();
}

/// The magnetometer's period in records in the main input (x-io's example: see [`generate`]).
const MAG_EVERY: usize = 5;

/// Which generated recording a stage reads.
enum Input {
    Main,
    MagEveryRecord,
}

fn main() {
    let mut args = std::env::args().skip(1);
    let first = args.next().expect("usage: gyrocal-bench BIN_DIR [ROWS...]");
    if first == "--measure" {
        run_measured(&args.collect::<Vec<_>>());
    }
    let bin_dir = PathBuf::from(first);
    // Names instead of row counts run those benches alone: `gyrocal-bench target/release bag`.
    let (names, rows): (Vec<String>, Vec<String>) = args.partition(|a| a.parse::<usize>().is_err());
    let mut sizes: Vec<usize> = rows.iter().map(|a| a.parse().unwrap_or(0)).collect();
    // Each bench that runs starts with a line `== NAME` (bench/doc.sh makes a section of it).
    let only = |name: &str| {
        let run = names.is_empty() || names.iter().any(|n| n == name);
        if run && name != "stages" {
            println!("\n== {name}");
        }
        run
    };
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

    // A magnetometer file for gyro-apply's two-file stage (target: within 10 % of one).
    let mag = tmp.join("mag.json");
    std::fs::write(
        &mag,
        r#"{"kind":"gyrocal.mag.v1","mag":{"matrix":[[1.1,0.02,0],[0.02,0.95,0.01],[0,0.01,1.03]],"bias":[12,-30,5],"field":400}}"#,
    )
    .expect("write the magnetometer file");
    let mag = mag.to_str().expect("a UTF-8 path");
    let baseline = bin_dir.join("csv-passthrough");
    let (one_file, two_files) = (vec!["--cal", cal], vec!["--cal", cal, "--cal", mag]);
    // (label, program, arguments, input). The fusion stage's range is raised because the
    // synthetic rates are raw counts up to 5,200, which would restart the filter on every
    // record. The second input has a new magnetometer reading in every record, the worst case
    // for the two-file pass.
    let stages: Vec<(&str, &str, Vec<&str>, Input)> = vec![
        ("gyro-apply", "gyro-apply", one_file.clone(), Input::Main),
        ("  + mag file", "gyro-apply", two_files.clone(), Input::Main),
        (
            "  + mag, 1 kHz",
            "gyro-apply",
            two_files.clone(),
            Input::MagEveryRecord,
        ),
        (
            "gyro-kalman",
            "gyro-kalman",
            vec!["--r", "0.0004", "--keep-raw"],
            Input::Main,
        ),
        (
            "gyro-attitude",
            "gyro-attitude",
            vec!["--init", "0,0,0", "--method", "exact"],
            Input::Main,
        ),
        (
            "  --fusion",
            "gyro-attitude",
            vec!["--fusion", "--gyro-range-dps", "10000"],
            Input::Main,
        ),
    ];

    if only("stages") {
        println!("== stages");
        println!(
            "{:>9}  {:<16} {:>9} {:>12} {:>9} {:>10} {:>11}",
            "rows", "program", "seconds", "rows/s", "ratio", "peak MiB", "baseline s"
        );
    }
    for &rows in sizes.iter().filter(|_| only("stages")) {
        let main_input = tmp.join(format!("bench-{rows}.csv"));
        generate(&main_input, rows, MAG_EVERY);
        let every_input = tmp.join(format!("bench-{rows}-mag-every.csv"));
        generate(&every_input, rows, 1);
        // Each stage runs nine times, each run right after a run of the baseline on the same
        // input, and its ratio is its best run against the best of those baseline runs
        // (printed last): the machine is shared, so its load drifts, and runs side by side
        // see the same load. The fastest run is the one least disturbed by others. The
        // baseline's own line is its best run on the main input.
        let mut lines = Vec::new();
        // The baseline's best time and largest peak memory on the main input.
        let mut base_main = (f64::INFINITY, 0);
        for (name, program, args, which) in &stages {
            let exe = bin_dir.join(program);
            if !exe.exists() {
                lines.push(format!("{rows:>9}  {name:<16} (not built, skipped)"));
                continue;
            }
            let input = match which {
                Input::Main => &main_input,
                Input::MagEveryRecord => &every_input,
            };
            let ((base_best, base_rss), (best, rss)) =
                alternate(RUNS, (&baseline, &[]), (&exe, args), input);
            lines.push(format!(
                "{rows:>9}  {name:<16} {best:>9.3} {:>12.0} {:>9.2} {:>10.1} {base_best:>11.3}",
                rows as f64 / best,
                base_best / best,
                rss as f64 / 1024.0
            ));
            if let Input::Main = which {
                base_main = (base_main.0.min(base_best), base_main.1.max(base_rss));
            }
        }
        let (best, rss) = base_main;
        println!(
            "{rows:>9}  {:<16} {best:>9.3} {:>12.0} {:>9.2} {:>10.1}",
            "csv-passthrough",
            rows as f64 / best,
            1.0,
            rss as f64 / 1024.0
        );
        for l in lines {
            println!("{l}");
        }
        // The two-file pass against the gyro-only one on the same input, in runs
        // that alternate one with the other, each the best of its runs.
        let apply = bin_dir.join("gyro-apply");
        if apply.exists() {
            // The target is for a magnetometer read more slowly than the gyro, as x-io's is.
            // With a new reading in every record the two-file pass parses, corrects and
            // formats twice the numbers of the gyro-only one, and no target is set (docs/magnetometer.md).
            let inputs = [
                ("magnetometer every 5th record", &main_input),
                ("magnetometer every record", &every_input),
            ];
            for ((what, input), target) in inputs
                .iter()
                .zip(["target: at most 1.10", "no target: twice the numbers"])
            {
                let ((one, _), (two, _)) = alternate(
                    PAIRED_RUNS,
                    (&apply, &one_file),
                    (&apply, &two_files),
                    input,
                );
                println!(
                    "{rows:>9}  gyro-apply, {what}: one file {one:.3} s, two files {two:.3} s; time ratio {:.3} ({target})",
                    two / one
                );
            }
        }
        let _ = std::fs::remove_file(&main_input);
        let _ = std::fs::remove_file(&every_input);
    }
    if only("decode") {
        bench_decode(&bin_dir, &tmp);
    }
    if only("fitk") {
        bench_fitk(&bin_dir, root, &tmp);
    }
    if only("magfit") {
        bench_magfit(&bin_dir, &tmp);
    }
    if only("multipos") {
        bench_multipos(&bin_dir, root);
    }
    if only("thermal") {
        bench_thermal(&bin_dir, root, &tmp);
    }
    if only("allan") {
        bench_allan(&bin_dir, &tmp, 10_000_000);
    }
    if only("bag") {
        bench_bag(&bin_dir, &tmp);
    }
    if only("import") {
        bench_import(&bin_dir, &tmp);
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

/// gyro-capture decoding a recorded byte stream of WitMotion frames (replayed from a file),
/// in MB of frames a second; target at least 50.
fn bench_decode(bin_dir: &Path, tmp: &Path) {
    let path = tmp.join("frames.bin");
    let mut w = BufWriter::with_capacity(1 << 20, File::create(&path).expect("create the input"));
    let frames = 3_000_000usize; // 33 MB: an acceleration, a field and a rate frame per sample
    for i in 0..frames / 3 {
        let k = (i % 1000) as i16;
        for (kind, words) in [
            (0x51u8, [k, -k, 2048, 2500]),
            (0x54, [300, -k, 410, 0]),
            (0x52, [k, 2 * k, -k, 2500]),
        ] {
            let mut f = [0u8; 11];
            f[0] = 0x55;
            f[1] = kind;
            for (j, v) in words.iter().enumerate() {
                f[2 + 2 * j..4 + 2 * j].copy_from_slice(&v.to_le_bytes());
            }
            f[10] = f[..10].iter().fold(0u8, |a, b| a.wrapping_add(*b));
            w.write_all(&f).unwrap();
        }
    }
    w.flush().unwrap();
    drop(w);
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0) as f64;
    let m = best(|| {
        measure(
            &bin_dir.join("gyro-capture"),
            &["--port", path.to_str().unwrap()],
            &path,
        )
    });
    println!(
        "\ngyro-capture: decoding {:.0} MB of recorded frames ({} records)",
        bytes / 1e6,
        frames / 3
    );
    println!(
        "  {:.3} s: {:.0} MB/s of frames (target at least 50), records written as CSV",
        m.seconds,
        bytes / 1e6 / m.seconds
    );
    let _ = std::fs::remove_file(path);
}

/// Runs of each streaming stage (and of the baseline beside it).
const RUNS: usize = 9;
/// Runs of each side in a comparison of two programs with each other (no baseline between).
const PAIRED_RUNS: usize = 11;

/// Two programs run `runs` times each in alternation on one input: for each, the best time
/// and the largest peak memory (see [`best_of`]).
fn alternate(
    runs: usize,
    a: (&Path, &[&str]),
    b: (&Path, &[&str]),
    input: &Path,
) -> ((f64, i64), (f64, i64)) {
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        ta.push(measure(a.0, a.1, input));
        tb.push(measure(b.0, b.1, input));
    }
    (best_of(&ta), best_of(&tb))
}

/// The shortest time of `runs` and the largest peak memory.
fn best_of(runs: &[Measured]) -> (f64, i64) {
    (
        runs.iter().map(|m| m.seconds).fold(f64::INFINITY, f64::min),
        runs.iter().map(|m| m.max_rss_kib).max().unwrap_or(0),
    )
}

/// The best of three runs (of the one-off benches: decoding, the fit): the machine is shared,
/// and the fastest run is the least disturbed.
fn best(mut f: impl FnMut() -> Measured) -> Measured {
    let runs: Vec<Measured> = (0..3).map(|_| f()).collect();
    let (seconds, max_rss_kib) = best_of(&runs);
    Measured {
        seconds,
        max_rss_kib,
    }
}

fn ros1_time(ns: u64) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
    b[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    b
}

/// A sensor_msgs/Imu message at sample `i` of 400 Hz, in ROS 1 serialisation (`ros1`) or CDR.
fn imu_message(i: u64, ros1: bool) -> (u64, Vec<u8>) {
    let stamp = 1_700_000_000_000_000_000 + i * 2_500_000;
    let mut m = Vec::with_capacity(330);
    if ros1 {
        m.extend((i as u32).to_le_bytes());
    } else {
        m.extend([0, 1, 0, 0]);
    }
    m.extend(((stamp / 1_000_000_000) as u32).to_le_bytes());
    m.extend(((stamp % 1_000_000_000) as u32).to_le_bytes());
    let frame = if ros1 {
        &b"imu_link"[..]
    } else {
        &b"imu_link\0"[..]
    };
    m.extend((frame.len() as u32).to_le_bytes());
    m.extend(frame);
    if !ros1 {
        // CDR: the doubles are aligned to 8 from the end of the 4-byte encapsulation header.
        while (m.len() - 4) % 8 != 0 {
            m.push(0);
        }
    }
    let t = i as f64 / 400.0;
    let mut v = [0.0f64; 37];
    v[3] = 1.0;
    v[13] = 0.01 * (t * 1.3).sin();
    v[14] = 0.02 * (t * 0.7).cos();
    v[15] = -0.005 + 1e-4 * (i % 17) as f64;
    v[25] = 0.1 * (t * 2.1).sin();
    v[26] = -0.2 + 1e-3 * (i % 11) as f64;
    v[27] = 9.80665 + 0.01 * (t * 0.3).cos();
    for x in v {
        m.extend(x.to_le_bytes());
    }
    (stamp + 700_000, m)
}

/// sensor_msgs/Imu's definition with its dependencies, as a ROS 1 connection record carries it
/// (readers such as Python's rosbags build their decoder from it).
const IMU_DEFINITION: &str = "std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// A ROS 1 bag (format 2.0, uncompressed chunks of about 1 MiB, with its index) of `n` Imu
/// messages on /imu/data, as rosbag record writes one.
fn write_ros1_bag(path: &Path, n: u64) {
    let mut w = BufWriter::with_capacity(1 << 20, File::create(path).expect("create the bag"));
    let mut conn_hdr = Vec::new();
    gyrotest::ros1::field(&mut conn_hdr, "op", &[0x07]);
    gyrotest::ros1::field(&mut conn_hdr, "conn", &0u32.to_le_bytes());
    gyrotest::ros1::field(&mut conn_hdr, "topic", b"/imu/data");
    let mut conn_data = Vec::new();
    gyrotest::ros1::field(&mut conn_data, "topic", b"/imu/data");
    gyrotest::ros1::field(&mut conn_data, "type", b"sensor_msgs/Imu");
    gyrotest::ros1::field(
        &mut conn_data,
        "md5sum",
        b"6a62c6daae103f4ff57a132d6f95cec2",
    );
    gyrotest::ros1::field(
        &mut conn_data,
        "message_definition",
        IMU_DEFINITION.as_bytes(),
    );
    let mut connection = Vec::new();
    gyrotest::ros1::record(&mut connection, &conn_hdr, &conn_data);

    let bag_header = |index_pos: u64, chunks: u32| {
        let mut h = Vec::new();
        gyrotest::ros1::field(&mut h, "op", &[0x03]);
        gyrotest::ros1::field(&mut h, "index_pos", &index_pos.to_le_bytes());
        gyrotest::ros1::field(&mut h, "conn_count", &1u32.to_le_bytes());
        gyrotest::ros1::field(&mut h, "chunk_count", &chunks.to_le_bytes());
        let mut r = Vec::new();
        gyrotest::ros1::record(&mut r, &h, &vec![b' '; 4096 - h.len() - 8]);
        r
    };
    w.write_all(b"#ROSBAG V2.0\n").unwrap();
    w.write_all(&bag_header(0, 0)).unwrap();
    let mut pos = 13 + 4096u64;
    let mut infos = Vec::new();
    let mut i = 0u64;
    while i < n {
        let mut chunk = Vec::with_capacity(1 << 21);
        if i == 0 {
            chunk.extend(&connection);
        }
        let mut index = Vec::new();
        let (mut first, mut last, mut count) = (u64::MAX, 0, 0u32);
        while i < n && chunk.len() < 1 << 20 {
            let (log, data) = imu_message(i, true);
            let mut h = Vec::new();
            gyrotest::ros1::field(&mut h, "op", &[0x02]);
            gyrotest::ros1::field(&mut h, "conn", &0u32.to_le_bytes());
            gyrotest::ros1::field(&mut h, "time", &ros1_time(log));
            index.extend(ros1_time(log));
            index.extend((chunk.len() as u32).to_le_bytes());
            gyrotest::ros1::record(&mut chunk, &h, &data);
            first = first.min(log);
            last = last.max(log);
            count += 1;
            i += 1;
        }
        let mut h = Vec::new();
        gyrotest::ros1::field(&mut h, "op", &[0x05]);
        gyrotest::ros1::field(&mut h, "compression", b"none");
        gyrotest::ros1::field(&mut h, "size", &(chunk.len() as u32).to_le_bytes());
        let mut rec = Vec::new();
        gyrotest::ros1::record(&mut rec, &h, &chunk);
        let mut ih = Vec::new();
        gyrotest::ros1::field(&mut ih, "op", &[0x04]);
        gyrotest::ros1::field(&mut ih, "ver", &1u32.to_le_bytes());
        gyrotest::ros1::field(&mut ih, "conn", &0u32.to_le_bytes());
        gyrotest::ros1::field(&mut ih, "count", &count.to_le_bytes());
        gyrotest::ros1::record(&mut rec, &ih, &index);
        w.write_all(&rec).unwrap();
        infos.push((pos, first, last, count));
        pos += rec.len() as u64;
    }
    let index_pos = pos;
    w.write_all(&connection).unwrap();
    for (chunk_pos, first, last, count) in &infos {
        let mut h = Vec::new();
        gyrotest::ros1::field(&mut h, "op", &[0x06]);
        gyrotest::ros1::field(&mut h, "ver", &1u32.to_le_bytes());
        gyrotest::ros1::field(&mut h, "chunk_pos", &chunk_pos.to_le_bytes());
        gyrotest::ros1::field(&mut h, "start_time", &ros1_time(*first));
        gyrotest::ros1::field(&mut h, "end_time", &ros1_time(*last));
        gyrotest::ros1::field(&mut h, "count", &1u32.to_le_bytes());
        let mut d = Vec::new();
        d.extend(0u32.to_le_bytes());
        d.extend(count.to_le_bytes());
        let mut r = Vec::new();
        gyrotest::ros1::record(&mut r, &h, &d);
        w.write_all(&r).unwrap();
    }
    let mut f = w.into_inner().expect("flush the bag");
    use std::io::{Seek, SeekFrom};
    f.seek(SeekFrom::Start(13)).unwrap();
    f.write_all(&bag_header(index_pos, infos.len() as u32))
        .unwrap();
}

/// An MCAP file of `n` Imu messages in CDR, with its summary (the mcap crate's writer, as
/// rosbag2 and Foxglove write them), its chunks compressed or not.
fn write_mcap(path: &Path, n: u64, compression: Option<mcap::Compression>) {
    let file = BufWriter::with_capacity(1 << 20, File::create(path).expect("create the MCAP"));
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .profile("ros2")
        .create(file)
        .expect("start the MCAP");
    let schema = w
        .add_schema(
            "sensor_msgs/msg/Imu",
            "ros2msg",
            b"(see sensor_msgs/msg/Imu)",
        )
        .unwrap();
    let channel = w
        .add_channel(schema, "/imu/data", "cdr", &Default::default())
        .unwrap();
    for i in 0..n {
        let (log, data) = imu_message(i, false);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: i as u32,
            log_time: log,
            publish_time: log,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().expect("finish the MCAP");
}

/// gyro-bag on a ROS 1 bag and an MCAP file of at least 200 MB of Imu messages (the
/// target: at least 200 MB/s), made here and removed after; and, where Python's `rosbags` is
/// installed, its reader deserialising every message of the same bag, in the same run.
fn bench_bag(bin_dir: &Path, tmp: &Path) {
    let exe = bin_dir.join("gyro-bag");
    if !exe.exists() {
        println!("\ngyro-bag: not built, skipped");
        return;
    }
    let n = 640_000u64; // 366 bytes a message in a ROS 1 bag: 234 MB, 26 min at 400 Hz
    let bag = tmp.join("bench.bag");
    write_ros1_bag(&bag, n);
    let plain = tmp.join("bench.mcap");
    write_mcap(&plain, n, None);
    let zstd = tmp.join("bench-zstd.mcap");
    write_mcap(&zstd, n, Some(mcap::Compression::Zstd));
    let empty = tmp.join("empty");
    File::create(&empty).expect("create an empty stdin");
    println!("\ngyro-bag: {n} sensor_msgs/Imu messages at 400 Hz, records on /dev/null");
    // The target is for a recording of 200 MB or more; the zstd file is smaller (the synthetic
    // covariances are zeros), so its rate is also given per MB of the messages it holds.
    let message_bytes = std::fs::metadata(&plain).map(|m| m.len()).unwrap_or(0) as f64;
    for (what, path) in [
        ("ROS 1 bag, uncompressed", &bag),
        ("MCAP, uncompressed", &plain),
        ("MCAP, zstd chunks", &zstd),
    ] {
        let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) as f64;
        let p = path.to_str().expect("a UTF-8 path");
        let m = best(|| measure(&exe, &[p, "--topic", "/imu/data"], &empty));
        let extra = if path == &zstd {
            format!(" ({:.0} MB/s of messages)", message_bytes / 1e6 / m.seconds)
        } else {
            String::new()
        };
        println!(
            "  {what:<24} {:>6.0} MB  {:.3} s  {:>5.0} MB/s of recording{extra} (target at least 200), peak {:.0} MiB",
            bytes / 1e6,
            m.seconds,
            bytes / 1e6 / m.seconds,
            m.max_rss_kib as f64 / 1024.0
        );
        if path == &bag {
            bench_rosbags(path, bytes, m.seconds);
        }
    }
    for f in [bag, plain, zstd] {
        let _ = std::fs::remove_file(f);
    }
}

/// Python's rosbags reading and deserialising every message of the same bag, when installed.
fn bench_rosbags(bag: &Path, bytes: f64, ours: f64) {
    let script = r#"
import sys, time
from pathlib import Path
from rosbags.highlevel import AnyReader
t0 = time.perf_counter()
n = 0
with AnyReader([Path(sys.argv[1])]) as r:
    conns = [c for c in r.connections if c.topic == "/imu/data"]
    for c, t, raw in r.messages(connections=conns):
        m = r.deserialize(raw, c.msgtype)
        n += 1
print(n, time.perf_counter() - t0)
"#;
    match python_seconds("Python rosbags", "rosbags", script, bag) {
        Ok(secs) => println!(
            "  Python rosbags (AnyReader, deserialise each message): {secs:.3} s, {:.0} MB/s; gyro-bag is {:.1}x faster",
            bytes / 1e6 / secs,
            secs / ours
        ),
        Err(why) => println!("  {why}"),
    }
}

/// Runs a Python reader's timing script on `path` (it prints a count and its seconds): the
/// seconds, or what to say instead when it cannot run.
fn python_seconds(tool: &str, package: &str, script: &str, path: &Path) -> Result<f64, String> {
    let out = Command::new("python3")
        .args(["-c", script, path.to_str().unwrap_or("")])
        .output();
    match out {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout)
            .split_whitespace()
            .nth(1)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| format!("{tool} printed no time")),
        Ok(o) if String::from_utf8_lossy(&o.stderr).contains("ModuleNotFoundError") => Err(
            format!("{tool} is not installed: no comparison (pip install {package})"),
        ),
        Ok(o) => Err(format!(
            "{tool} failed: {}",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        )),
        Err(_) => Err(format!("no python3: no comparison with {tool}")),
    }
}

/// A PX4 flight log of `ticks` 5 ms steps, laid out as a flight's: `sensor_combined` at
/// 200 Hz among an estimator's states (200 Hz), the attitude and the actuator outputs
/// (100 Hz each), so that the IMU is about a sixth of the bytes, as in PX4's own logs.
fn write_ulog(path: &Path, ticks: u64) {
    use gyrocal_flightlog::write::ULogWriter;
    let out = BufWriter::with_capacity(1 << 20, File::create(path).expect("create the log"));
    let mut w = ULogWriter::new(out, 0).unwrap();
    w.format("sensor_combined:uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;uint32_t accelerometer_integral_dt;uint8_t accelerometer_clipping;uint8_t[3] _padding0;").unwrap();
    w.format("estimator_states:uint64_t timestamp;float[24] states;float[24] covariances;uint8_t n_states;uint8_t[7] _padding0;").unwrap();
    w.format("vehicle_attitude:uint64_t timestamp;float[4] q;")
        .unwrap();
    w.format("actuator_outputs:uint64_t timestamp;uint32_t noutputs;float[16] output;")
        .unwrap();
    w.param_f32("CAL_GYRO0_XOFF", 0.001).unwrap();
    for (id, name) in [
        "sensor_combined",
        "estimator_states",
        "vehicle_attitude",
        "actuator_outputs",
    ]
    .iter()
    .enumerate()
    {
        w.subscribe(id as u16, 0, name).unwrap();
    }
    let mut b = Vec::with_capacity(256);
    for k in 0..ticks {
        let us = 1_000_000 + k * 5000;
        let x = (k as f32 * 0.001).sin();
        b.clear();
        b.extend(us.to_le_bytes());
        for v in [0.01 * x, -0.02, 0.03 * x] {
            b.extend(v.to_le_bytes());
        }
        b.extend(5000u32.to_le_bytes());
        b.extend(0i32.to_le_bytes());
        for v in [0.1 * x, 0.2, -9.8] {
            b.extend(v.to_le_bytes());
        }
        b.extend(5000u32.to_le_bytes());
        b.push(0);
        w.data(0, &b).unwrap();
        b.clear();
        b.extend(us.to_le_bytes());
        b.extend(std::iter::repeat_n(x.to_le_bytes(), 48).flatten());
        b.push(24);
        w.data(1, &b).unwrap();
        if k % 2 == 0 {
            b.clear();
            b.extend(us.to_le_bytes());
            for v in [1.0f32, 0.0, 0.0, x * 0.01] {
                b.extend(v.to_le_bytes());
            }
            w.data(2, &b).unwrap();
            b.clear();
            b.extend(us.to_le_bytes());
            b.extend(8u32.to_le_bytes());
            b.extend(std::iter::repeat_n(1500f32.to_le_bytes(), 16).flatten());
            w.data(3, &b).unwrap();
        }
    }
    w.finish().unwrap();
}

/// An ArduPilot log of `ticks` 2.5 ms steps: two IMU instances at 400 Hz, with the EKF's
/// `XKF1`, `ATT` and `RATE` at 100 Hz, as a flight's log holds them.
fn write_dataflash(path: &Path, ticks: u64) {
    use gyrocal_flightlog::write::{DataFlashWriter, Value::Num};
    let out = BufWriter::with_capacity(1 << 20, File::create(path).expect("create the log"));
    let mut w = DataFlashWriter::new(out).unwrap();
    w.format(
        50,
        "IMU",
        "QBffffffIIfBBHH",
        "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
    )
    .unwrap();
    w.format(
        51,
        "XKF1",
        "QBccCfffffffccce",
        "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH",
    )
    .unwrap();
    w.format(
        52,
        "ATT",
        "QccccCCCCB",
        "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw,AEKF",
    )
    .unwrap();
    w.format(
        53,
        "RATE",
        "Qffffffffffff",
        "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut,ADes,A,AOut",
    )
    .unwrap();
    for k in 0..ticks {
        let us = (1_000_000 + k * 2500) as f64;
        let x = (k as f64 * 0.001).sin();
        for i in 0..2 {
            let v = [
                us,
                f64::from(i),
                0.01 * x,
                -0.02,
                0.03,
                0.1 * x,
                0.2,
                -9.8,
                0.0,
                0.0,
                40.0,
                1.0,
                1.0,
                400.0,
                400.0,
            ];
            w.message(50, &v.map(Num)).unwrap();
        }
        if k % 4 == 0 {
            w.message(
                51,
                &[
                    us, 0.0, 1.0, 2.0, 90.0, 0.1, 0.2, 0.3, 0.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0,
                ]
                .map(Num),
            )
            .unwrap();
            w.message(
                52,
                &[us, 1.0, 1.0, 2.0, 2.0, 90.0, 90.0, 0.0, 0.0, 0.0].map(Num),
            )
            .unwrap();
            w.message(
                53,
                &[us, 0.0, x, 0.0, 0.0, x, 0.0, 0.0, x, 0.0, 0.0, x, 0.0].map(Num),
            )
            .unwrap();
        }
    }
    w.finish().unwrap();
}

/// gyro-import on a PX4 ULog and an ArduPilot DataFlash log of at least 200 MB, made here
/// and removed after, records to /dev/null (target at least 200 MB/s); and where pyulog and
/// pymavlink are installed, each reading the IMU messages of the same file, in the same run.
fn bench_import(bin_dir: &Path, tmp: &Path) {
    let exe = bin_dir.join("gyro-import");
    if !exe.exists() {
        println!("\ngyro-import: not built, skipped");
        return;
    }
    let ulg = tmp.join("bench.ulg");
    write_ulog(&ulg, 720_000); // 60 min at 200 Hz, 232 MB
    let bin = tmp.join("bench.bin");
    write_dataflash(&bin, 1_600_000); // 67 min at 400 Hz, 230 MB
    // pymavlink reads about 2 MB/s: it gets the first tenth of the same flight.
    let tenth = tmp.join("bench-tenth.bin");
    write_dataflash(&tenth, 160_000);
    let empty = tmp.join("empty");
    File::create(&empty).expect("create an empty stdin");
    println!("gyro-import: flight logs made here, records on /dev/null");
    let python = [
        (
            "pyulog",
            "import sys, time\nfrom pyulog import ULog\nt0 = time.perf_counter()\nlog = ULog(sys.argv[1], ['sensor_combined'])\nn = len(log.get_dataset('sensor_combined').data['timestamp'])\nprint(n, time.perf_counter() - t0)",
        ),
        (
            "pymavlink",
            "import sys, time\nfrom pymavlink import DFReader\nt0 = time.perf_counter()\nlog = DFReader.DFReader_binary(sys.argv[1])\nn = 0\nwhile True:\n    m = log.recv_match(type='IMU')\n    if m is None:\n        break\n    n += 1\nprint(n, time.perf_counter() - t0)",
        ),
    ];
    for ((what, path, args, python_on), (tool, script)) in [
        ("PX4 ULog, sensor_combined", &ulg, vec![], &ulg),
        (
            "DataFlash, IMU instance 0",
            &bin,
            vec!["--topic", "IMU:0"],
            &tenth,
        ),
    ]
    .into_iter()
    .zip(python)
    {
        let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) as f64;
        let p = path.to_str().expect("a UTF-8 path");
        let mut all = vec![p];
        all.extend(args);
        let m = best(|| measure(&exe, &all, &empty));
        println!(
            "  {what:<27} {:>6.0} MB  {:.3} s  {:>5.0} MB/s (target at least 200), peak {:.0} MiB",
            bytes / 1e6,
            m.seconds,
            bytes / 1e6 / m.seconds,
            m.max_rss_kib as f64 / 1024.0
        );
        let py_bytes = std::fs::metadata(python_on).map(|m| m.len()).unwrap_or(0) as f64;
        let on_what = if python_on == path {
            "the same file"
        } else {
            "the first tenth of it"
        };
        match python_seconds(tool, tool, script, python_on) {
            Ok(secs) => {
                let rate = py_bytes / 1e6 / secs;
                println!(
                    "  {tool} on {on_what}: {secs:.2} s, {rate:.1} MB/s; gyro-import reads {:.0}x faster",
                    bytes / 1e6 / m.seconds / rate
                );
            }
            Err(why) => println!("  {why}"),
        }
    }
    for f in [ulg, bin, tenth] {
        let _ = std::fs::remove_file(f);
    }
}
