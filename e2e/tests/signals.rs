//! SIGINT and SIGTERM at every streaming stage of a live pipeline: the stage ends at a record
//! boundary as the end of its input would, with every record it read written out and exit 0;
//! a second signal ends a stage that waits on a silent input at once (exit 130).
//! (gyro-capture and turntable-step are tried over pseudo-terminals in `serial_lab.rs`.)

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use gyrotest::{testdata, workspace_bin};

const HEADER: &str = "t,gx,gy,gz,ax,ay,az,mx,my,mz\n";

fn record(i: usize) -> String {
    format!(
        "{},1.5,-2.25,0.5,0,0,1,20,0,-40\n",
        1000.0 + 0.005 * i as f64
    )
}

/// The streaming stages, with the flags each needs.
fn stages() -> Vec<(&'static str, Vec<String>)> {
    let cal = testdata("cal/paper-eq2.json").display().to_string();
    vec![
        ("gyro-apply", vec!["--cal".into(), cal]),
        ("gyro-kalman", vec!["--r".into(), "0.01".into()]),
        (
            "gyro-attitude",
            vec![
                "--init".into(),
                "0,0,0".into(),
                "--max-gap-s".into(),
                "1".into(),
            ],
        ),
    ]
}

struct Stage {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<String>,
    out: Vec<String>,
}

impl Stage {
    /// Starts a stage and feeds it `n` records, returning once all of them are out (a live
    /// stage writes what it has before it waits for more input).
    fn start(name: &str, args: &[String], n: usize) -> Stage {
        let mut child = Command::new(workspace_bin(name))
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        let mut stdin = child.stdin.take().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        let mut text = HEADER.to_string();
        for i in 0..n {
            text.push_str(&record(i));
        }
        stdin.write_all(text.as_bytes()).unwrap();
        stdin.flush().unwrap();
        let mut s = Stage {
            child,
            stdin: Some(stdin),
            lines,
            out: Vec::new(),
        };
        s.collect_until(n + 1, Duration::from_secs(10));
        assert_eq!(s.out.len(), n + 1, "{name}: records before the signal");
        s
    }

    fn collect_until(&mut self, count: usize, within: Duration) {
        let end = Instant::now() + within;
        while self.out.len() < count {
            let left = end.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) => self.out.push(l),
                Err(_) => break,
            }
        }
    }

    fn signal(&self, sig: &str) {
        gyrotest::signal(self.child.id(), sig);
    }

    /// Waits for the stage to end by itself (its stdin still open), with its exit code and
    /// stderr.
    fn wait(mut self, within: Duration) -> (Option<i32>, Vec<String>, String) {
        let end = Instant::now() + within;
        let status = loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                break st;
            }
            if Instant::now() > end {
                let _ = self.child.kill();
                panic!("the stage did not end within {within:?} of the signal");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        drop(self.stdin.take());
        self.collect_until(usize::MAX, Duration::from_millis(500));
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut err);
        }
        (status.code(), self.out, err)
    }
}

#[test]
fn a_signal_ends_each_stage_at_a_record_boundary_with_everything_written() {
    for (name, args) in stages() {
        for sig in ["INT", "TERM"] {
            let mut s = Stage::start(name, &args, 50);
            s.signal(sig);
            // The stage waits in a read that the signal does not break; the next record
            // wakes it, and it stops after that one at the latest.
            std::thread::sleep(Duration::from_millis(50));
            if let Some(w) = s.stdin.as_mut() {
                let _ = w.write_all(record(50).as_bytes());
                let _ = w.flush();
            }
            let (code, out, err) = s.wait(Duration::from_secs(5));
            assert_eq!(code, Some(0), "{name} SIG{sig}: {err}");
            assert!(
                out.len() == 51 || out.len() == 52,
                "{name} SIG{sig}: {} lines",
                out.len()
            );
            let width = out[0].split(',').count();
            for (i, l) in out[1..].iter().enumerate() {
                // Whole records, in order, none cut short.
                let f: Vec<&str> = l.split(',').collect();
                assert_eq!(f.len(), width, "{name} SIG{sig}: {l}");
                let t: f64 = f[0].parse().unwrap();
                assert!(
                    (t - (1000.0 + 0.005 * i as f64)).abs() < 1e-9,
                    "{name}: {l}"
                );
            }
            assert!(
                err.contains("stopped by a signal"),
                "{name} SIG{sig}: {err}"
            );
        }
    }
}

#[test]
fn a_second_signal_ends_a_stage_waiting_on_a_silent_input() {
    for (name, args) in stages() {
        let s = Stage::start(name, &args, 10);
        s.signal("INT");
        std::thread::sleep(Duration::from_millis(50));
        s.signal("INT");
        let (code, out, _) = s.wait(Duration::from_secs(5));
        assert_eq!(code, Some(130), "{name}");
        // What it had was written before it waited.
        assert_eq!(out.len(), 11, "{name}");
    }
}
