//! The lab over real pseudo-terminals: gyro-sim serves the table and the
//! instrument, turntable-step drives the table, gyro-capture records, and every fault leaves
//! the capture with intact records only and the table commanded to STOP.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use gyrotest::{event_kinds as events, scratch, signal, testdata, workspace_bin};

const PLAN: &str = "max_rate_dps = 200.0\nsettle_s = 0.2\ndwell_s = 0.5\nstable_timeout_s = 10.0\n\
    [[step]]\naxis = \"z\"\ntable_axis = 1\nrates_dps = [-50.0, 50.0]\n\
    [[step]]\naxis = \"x\"\ntable_axis = 2\nposition = { axis = 1, deg = 0.0 }\nrates_dps = [30.0]\n";

struct Lab {
    dir: PathBuf,
    sim: Child,
    // One lab at a time: these tests measure time (STOP within 100 ms of a signal), and six
    // simulators sharing two cores would measure the machine's load instead.
    _turn: std::sync::MutexGuard<'static, ()>,
}

static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Lab {
    /// Starts gyro-sim serve (4x real time) with the given fault flags.
    fn start(name: &str, faults: &[&str]) -> Lab {
        Lab::start_at(name, faults, 4.0)
    }

    /// Starts gyro-sim serve at `speed` times real time.
    fn start_at(name: &str, faults: &[&str], speed: f64) -> Lab {
        let turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        let dir = scratch(name);
        let mut args: Vec<String> = vec![
            "serve".into(),
            "--config".into(),
            testdata("sim/paper.toml").display().to_string(),
        ];
        for (flag, file) in [
            ("--table-link", "table"),
            ("--imu-link", "imu"),
            ("--log", "commands.ndjson"),
        ] {
            args.push(flag.into());
            args.push(dir.join(file).display().to_string());
        }
        args.push("--frame-log".into());
        args.push(dir.join("frames.csv").display().to_string());
        args.extend([
            "--speed".into(),
            speed.to_string(),
            "--duration".into(),
            "30".into(),
        ]);
        args.extend(faults.iter().map(|s| s.to_string()));
        let sim = Command::new(workspace_bin("gyro-sim"))
            .args(&args)
            .stderr(Stdio::null())
            .spawn()
            .expect("start gyro-sim");
        let deadline = Instant::now() + Duration::from_secs(10);
        while !(dir.join("table").exists() && dir.join("imu").exists()) {
            assert!(Instant::now() < deadline, "gyro-sim did not open its ports");
            std::thread::sleep(Duration::from_millis(20));
        }
        std::fs::write(dir.join("plan.toml"), PLAN).unwrap();
        Lab {
            dir,
            sim,
            _turn: turn,
        }
    }

    fn path(&self, f: &str) -> String {
        self.dir.join(f).display().to_string()
    }

    fn capture(&self, seconds: f64) -> Child {
        Command::new(workspace_bin("gyro-capture"))
            .args([
                "--port",
                &self.path("imu"),
                "--duration",
                &seconds.to_string(),
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start gyro-capture")
    }

    fn step(&self) -> Child {
        Command::new(workspace_bin("turntable-step"))
            .args([
                "--port",
                &self.path("table"),
                "--plan",
                &self.path("plan.toml"),
                "--reply-timeout-s",
                "0.3",
                "--retries",
                "2",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start turntable-step")
    }

    /// The commands the table received, in order.
    fn commands(&self) -> Vec<(f64, String)> {
        let text = std::fs::read_to_string(self.dir.join("commands.ndjson")).unwrap_or_default();
        text.lines()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                (
                    v["t"].as_f64().unwrap(),
                    v["cmd"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    }
}

impl Lab {
    /// Ends the simulator (SIGTERM, so that it flushes its logs) and waits for it.
    fn stop_sim(&mut self) {
        signal(self.sim.id(), "TERM");
        let _ = self.sim.wait();
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        let _ = self.sim.kill();
        let _ = self.sim.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Collects a child's output on a thread, so that its pipes never fill while the test waits
/// on something else (a capture blocked on a full stdout would stop reading its port).
fn collect(child: Child) -> std::thread::JoinHandle<(Option<i32>, String, String)> {
    std::thread::spawn(move || output(child))
}

fn output(child: Child) -> (Option<i32>, String, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Every record parses and its rates are plausible for the simulated instrument (within 2,000
/// counts of the bias: 112 deg/s, the plan's fastest plateau is 50): a corrupted frame would
/// show as a wild value or a broken row.
fn check_records(csv: &str) -> usize {
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t,gx,gy,gz,ax,ay,az,mx,my,mz,temp,t_dev")
    );
    let mut n = 0;
    let mut last_t = 0.0;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), 12, "{l}");
        let t: f64 = f[0].parse().unwrap();
        assert!(t >= last_t, "time goes back: {l}");
        last_t = t;
        let g: Vec<f64> = f[1..4].iter().map(|v| v.parse().unwrap()).collect();
        let bias = [-22.7, 100.7, -44.6];
        for i in 0..3 {
            assert!((g[i] - bias[i]).abs() < 2000.0, "implausible record {l}");
        }
        n += 1;
    }
    n
}

#[test]
fn a_short_plan_runs_with_the_right_commands_in_order() {
    let lab = Lab::start("lab-plan", &[]);
    let cap = collect(lab.capture(4.0));
    let (code, stdout, stderr) = output(lab.step());
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(
        events(&stdout),
        [
            "start",
            "command",
            "settled",
            "dwell_end",
            "command",
            "settled",
            "dwell_end",
            "command",
            "command",
            "settled",
            "dwell_end",
            "stop"
        ]
    );
    let cmds: Vec<String> = lab
        .commands()
        .into_iter()
        .map(|c| c.1)
        .filter(|c| !c.starts_with("STATUS"))
        .collect();
    assert_eq!(
        cmds,
        [
            "ID",
            "STOP",
            "RATE 1 -50",
            "RATE 1 50",
            "STOP",
            "POS 1 0",
            "RATE 2 30",
            "STOP"
        ]
    );
    let (code, csv, stderr) = cap.join().unwrap();
    assert_eq!(code, Some(0), "{stderr}");
    // 4 s of host time at 4x speed and 200 Hz: 3,200 records, less what arrives before the
    // capture opens the port.
    let n = check_records(&csv);
    assert!(n > 2500, "{n} records");
    assert!(stderr.contains("0 bad checksums"), "{stderr}");
}

/// The raw rate counts of a capture's records.
fn rates(csv: &str) -> Vec<[i16; 3]> {
    csv.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            [1, 2, 3].map(|i| f[i].parse::<f64>().unwrap() as i16)
        })
        .collect()
}

/// A frame as gyro-sim's `--frame-log` reports it.
struct Sent {
    kind: u8,
    words: [i16; 3],
    sum: u8,
    status: String,
    garbage_before: bool,
    /// Host time when the port took it.
    t_sent: f64,
}

fn frame_log(path: &str) -> Vec<Sent> {
    let text = std::fs::read_to_string(path).expect("the frame log");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Sent {
                kind: f[0].parse().unwrap(),
                words: [1, 2, 3].map(|i| f[i].parse().unwrap()),
                sum: f[5].parse().unwrap(),
                status: f[6].to_string(),
                garbage_before: f[7] == "1",
                t_sent: f[8].parse().unwrap(),
            }
        })
        .collect()
}

/// The rate frames the decoder promises to deliver, by its documented rule (`gyrocal_records::wit::
/// Decoder`): every intact frame except one that damage follows when it also has damage
/// before it, or checksum 0x55, or no acceleration or rate frame before it to continue the
/// temperature of.
fn promised(sent: &[Sent]) -> Vec<(usize, bool)> {
    let damaged = |k: usize| sent.get(k).is_some_and(|f| f.status != "intact");
    let mut temp_known = false;
    let mut out = Vec::new();
    for k in 0..sent.len() {
        let f = &sent[k];
        let before = f.garbage_before || (k > 0 && damaged(k - 1));
        let after = sent.get(k + 1).is_some_and(|f| f.garbage_before) || damaged(k + 1);
        let ok = f.status == "intact" && (!after || (!before && temp_known && f.sum != 0x55));
        temp_known |= ok && matches!(f.kind, 0x51 | 0x52);
        if f.kind == 0x52 {
            out.push((k, ok));
        }
    }
    out
}

/// Whether the captured rates are the sent rate frames in order, with every promised one
/// between the first and the last captured (frames before the capture opened the port and
/// after it closed are free to be missing).
fn captured_exactly(got: &[[i16; 3]], sent: &[Sent]) -> bool {
    let rates: Vec<([i16; 3], bool)> = promised(sent)
        .into_iter()
        .map(|(k, ok)| (sent[k].words, ok))
        .collect();
    let (n, m) = (got.len(), rates.len());
    // ok[a][b]: got[a..] embeds in rates[b..], a promised frame skipped only before the
    // first match (a == 0) or after the last (a == n).
    let mut ok = vec![vec![false; m + 1]; n + 1];
    for row in ok.iter_mut().take(n + 1).skip(n) {
        row.fill(true);
    }
    for a in (0..n).rev() {
        for b in (0..m).rev() {
            let skip = (a == 0 || !rates[b].1) && ok[a][b + 1];
            ok[a][b] = skip || (got[a] == rates[b].0 && ok[a + 1][b + 1]);
        }
    }
    ok[0][0]
}

#[test]
fn garbage_flips_and_drops_leave_only_intact_records() {
    let mut lab = Lab::start(
        "lab-noise",
        &[
            "--garbage-per-s",
            "50",
            "--flip-prob",
            "0.0005",
            "--drop-prob",
            "0.0005",
        ],
    );
    let (code, csv, stderr) = output(lab.capture(3.0));
    assert_eq!(code, Some(0), "{stderr}");
    // Frame by frame against what the simulator sent: nothing that was not sent, nothing
    // out of order, and every intact rate frame the decoder's rule promises.
    let got = rates(&csv);
    lab.stop_sim();
    let sent = frame_log(&lab.path("frames.csv"));
    let damaged = sent.iter().filter(|f| f.status != "intact").count();
    assert!(
        damaged > 20,
        "faults were injected: {damaged} frames damaged"
    );
    assert!(
        captured_exactly(&got, &sent),
        "the capture ({} records) differs from the intact rate frames of the {} frames sent",
        got.len(),
        sent.len()
    );
    let n = check_records(&csv);
    // 2,400 rate frames in 3 s; each of a record's three frames survives a byte fault with
    // (1 - 0.001)^11, and garbage lands in about 150 frames: well over 80 % remain.
    assert!(n > 1900, "{n} records");
    let bad: u64 = stderr
        .split(", ")
        .find(|s| s.ends_with("bad checksums"))
        .and_then(|s| s.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    assert!(bad > 0, "faults were injected and must show: {stderr}");
}

#[test]
fn a_pulled_port_ends_the_capture_with_exit_1_after_writing_what_arrived() {
    let mut lab = Lab::start("lab-pulled", &["--close-after-s", "1.5"]);
    let (code, csv, stderr) = output(lab.capture(10.0));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("gyro-capture: ")
            && (stderr.contains("vanished") || stderr.contains("closed")),
        "{stderr}"
    );
    assert!(check_records(&csv) > 500);
    lab.stop_sim();
    let sent = frame_log(&lab.path("frames.csv"));
    assert!(
        captured_exactly(&rates(&csv), &sent),
        "the records before the pull differ from the frames sent"
    );
}

#[test]
fn a_silent_table_aborts_the_run_and_is_sent_stop() {
    let lab = Lab::start("lab-silent", &["--silent-after", "6"]);
    let (code, stdout, stderr) = output(lab.step());
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("did not answer"), "{stderr}");
    let ev = events(&stdout);
    assert_eq!(&ev[ev.len() - 2..], ["abort", "stop"]);
    assert_eq!(lab.commands().last().map(|c| c.1.as_str()), Some("STOP"));
}

#[test]
fn a_fault_status_aborts_the_run_and_is_sent_stop() {
    let lab = Lab::start("lab-fault", &["--fault-after-s", "0.8"]);
    let (code, stdout, stderr) = output(lab.step());
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("FAULT"), "{stderr}");
    let ev = events(&stdout);
    assert_eq!(&ev[ev.len() - 2..], ["abort", "stop"]);
    assert_eq!(lab.commands().last().map(|c| c.1.as_str()), Some("STOP"));
}

#[test]
fn sigint_stops_the_table_within_100_ms_and_sigterm_ends_a_capture_cleanly() {
    let lab = Lab::start("lab-signal", &[]);
    let cap = lab.capture(30.0);
    let cap_pid = cap.id();
    let cap = collect(cap);
    let step = lab.step();
    std::thread::sleep(Duration::from_millis(1200));
    let sent = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    signal(step.id(), "INT");
    let (code, stdout, _) = output(step);
    assert_eq!(code, Some(1));
    let ev = events(&stdout);
    assert_eq!(&ev[ev.len() - 2..], ["abort", "stop"]);
    let stop_t = lab
        .commands()
        .iter()
        .rev()
        .find(|c| c.1 == "STOP")
        .map(|c| c.0)
        .expect("STOP sent");
    assert!(
        stop_t - sent < 0.1,
        "STOP {:.3} s after the signal",
        stop_t - sent
    );
    signal(cap_pid, "TERM");
    let (code, csv, stderr) = cap.join().unwrap();
    assert_eq!(code, Some(0), "{stderr}");
    assert!(check_records(&csv) > 500);
}

#[test]
fn a_record_reaches_stdout_within_100_ms_of_its_frame() {
    // The record's `t` is the host time its bytes arrived; the test reads each line as it
    // comes and compares. The 99th percentile must be under 100 ms (contract section 1 and the
    // issue); in practice it is the pipe's and the scheduler's few milliseconds.
    use std::io::BufRead;
    let lab = Lab::start("lab-latency", &[]);
    let mut cap = lab.capture(3.0);
    let stdout = cap.stdout.take().unwrap();
    let mut lags = Vec::new();
    for line in std::io::BufReader::new(stdout).lines().skip(1) {
        let line = line.unwrap();
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64();
        let t: f64 = line.split(',').next().unwrap().parse().unwrap();
        lags.push(now - t);
    }
    let _ = cap.wait();
    assert!(lags.len() > 1000, "{} records", lags.len());
    lags.sort_by(f64::total_cmp);
    let p99 = lags[lags.len() * 99 / 100];
    assert!(p99 < 0.1, "p99 latency {p99:.4} s");
}

#[test]
fn the_live_chain_delivers_attitude_within_50_ms_of_the_frame() {
    // gyro-capture | gyro-apply | gyro-attitude on the simulated instrument in real time
    // (200 Hz). Each attitude record is stamped as it reaches the end of the pipe and matched
    // to the rate frame it came from (through the raw acceleration and field words that the
    // chain passes on, which name the frame's sample); the simulator's frame log says when
    // the port took that frame. The 99th percentile must be under 50 ms. The
    // decoder alone holds a frame until the next one's header, 5 ms at 200 Hz.
    use std::io::BufRead;
    let mut lab = Lab::start_at("lab-live", &[], 1.0);
    let cal = testdata("cal/paper-eq2.json");
    let mut cap = lab.capture(3.0);
    let mut apply = Command::new(workspace_bin("gyro-apply"))
        .args(["--cal", cal.to_str().unwrap()])
        .stdin(Stdio::from(cap.stdout.take().unwrap()))
        .stdout(Stdio::piped())
        .spawn()
        .expect("start gyro-apply");
    // --sample-rate-hz, as the lab's live stage runs it: the capture stamps a record when its bytes
    // arrive, so two frames read together share one time (this test failed once on a loaded
    // machine without it, "time does not increase").
    let mut att = Command::new(workspace_bin("gyro-attitude"))
        .args([
            "--init",
            "0,0,0",
            "--max-gap-s",
            "1",
            "--sample-rate-hz",
            "200",
        ])
        .stdin(Stdio::from(apply.stdout.take().unwrap()))
        .stdout(Stdio::piped())
        .spawn()
        .expect("start gyro-attitude");
    let mut arrivals: Vec<(f64, [i16; 6])> = Vec::new();
    for line in std::io::BufReader::new(att.stdout.take().unwrap())
        .lines()
        .skip(1)
    {
        let line = line.unwrap();
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64();
        let f: Vec<&str> = line.split(',').collect();
        // ax ay az mx my mz, passed through from the capture.
        let words = [4, 5, 6, 7, 8, 9].map(|i| f[i].parse::<f64>().unwrap() as i16);
        arrivals.push((now, words));
    }
    for c in [&mut cap, &mut apply, &mut att] {
        assert!(c.wait().unwrap().success());
    }
    lab.stop_sim();
    let sent = frame_log(&lab.path("frames.csv"));
    let mut k = 2;
    let mut lags = Vec::new();
    for (now, words) in &arrivals {
        let matches = |k: usize| {
            sent[k].kind == 0x52
                && sent[k - 2].kind == 0x51
                && sent[k - 1].kind == 0x54
                && sent[k - 2].words == [words[0], words[1], words[2]]
                && sent[k - 1].words == [words[3], words[4], words[5]]
        };
        if let Some(j) = (k..sent.len()).find(|&j| matches(j)) {
            lags.push(now - sent[j].t_sent);
            k = j + 1;
        }
    }
    assert!(
        arrivals.len() > 500,
        "{} records in 3 s at 200 Hz",
        arrivals.len()
    );
    assert!(
        lags.len() * 100 >= arrivals.len() * 99,
        "{} of {} records matched",
        lags.len(),
        arrivals.len()
    );
    lags.sort_by(f64::total_cmp);
    let pct = |p: usize| lags[(lags.len() - 1) * p / 100] * 1000.0;
    eprintln!(
        "live chain latency over {} records: median {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        lags.len(),
        pct(50),
        pct(99),
        pct(100)
    );
    assert!(
        lags[0] > 0.0,
        "a record before its frame: the clocks differ"
    );
    assert!(pct(99) < 50.0, "p99 latency {:.1} ms", pct(99));
}
