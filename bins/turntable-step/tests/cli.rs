//! turntable-step run as a program: the plan checks, the dry run's timeline, and the manual
//! backend driven through a pseudo-terminal the way an operator at the table would.
//! (The ascii backend against the simulated table is tested in `e2e/tests/serial_lab.rs`.)

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]
// The manual backend talks to its controlling terminal, `/dev/tty`; giving the child one needs
// `setsid` and `TIOCSCTTY` between fork and exec, which only libc offers.
#![allow(unsafe_code)]

use std::io::{Read, Write};
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};

use gyrotest::{run, scratch};
use serde_json::Value;

const EXE: &str = env!("CARGO_BIN_EXE_turntable-step");

const PLAN: &str = "max_rate_dps = 200.0\nsettle_s = 0.1\ndwell_s = 0.2\nstable_timeout_s = 5.0\n\
    [[step]]\naxis = \"z\"\ntable_axis = 1\nrates_dps = [-50.0, 50.0]\n\
    [[step]]\naxis = \"x\"\ntable_axis = 2\nposition = { axis = 1, deg = 0.0 }\nrates_dps = [30.0]\n";

fn plan_file(name: &str, text: &str) -> String {
    let p = scratch(name).join("plan.toml");
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn events(stdout: &str) -> Vec<Value> {
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

fn kinds(ev: &[Value]) -> Vec<String> {
    ev.iter()
        .map(|e| e["event"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn a_dry_run_prints_the_plans_timeline_with_settle_and_dwell_from_the_plan() {
    let plan = plan_file("step-dry", PLAN);
    let out = run(EXE, &["--plan", &plan, "--dry-run"], "");
    out.success();
    let ev = events(&out.stdout);
    // start, three events per plateau (3 plateaus), stop.
    assert_eq!(ev.len(), 2 + 3 * 3);
    assert_eq!(kinds(&ev)[0], "start");
    assert_eq!(kinds(&ev)[10], "stop");
    let rates: Vec<f64> = ev[1..10]
        .chunks(3)
        .map(|c| c[0]["rate"].as_f64().unwrap())
        .collect();
    assert_eq!(rates, [-50.0, 50.0, 30.0]);
    for c in ev[1..10].chunks(3) {
        assert_eq!(kinds(c), ["command", "settled", "dwell_end"]);
        let t: Vec<f64> = c.iter().map(|e| e["t"].as_f64().unwrap()).collect();
        // Times are epoch seconds written to the microsecond or better: 1e-5 s of slack.
        assert!((t[1] - t[0] - 0.1).abs() < 1e-5, "settle_s {t:?}");
        assert!((t[2] - t[1] - 0.2).abs() < 1e-5, "dwell_s {t:?}");
    }
    assert_eq!(ev[7]["axis"], "x");
}

#[test]
fn a_plan_above_its_rate_limit_is_refused_before_anything_moves() {
    let plan = plan_file("step-limit", &PLAN.replace("30.0]", "250.0]"));
    let out = run(EXE, &["--plan", &plan, "--port", "/dev/null"], "");
    out.fails(2, "250");
    assert!(
        out.stdout.is_empty(),
        "nothing may be logged: {}",
        out.stdout
    );
}

#[test]
fn bad_usage_exits_2() {
    let plan = plan_file("step-usage", PLAN);
    run(EXE, &["--plan", &plan], "").fails(2, "--port");
    run(EXE, &["--plan", "/nonexistent/plan.toml", "--dry-run"], "")
        .fails(2, "/nonexistent/plan.toml");
    run(EXE, &["--plan", &plan, "--port", "/nonexistent/tty"], "").fails(2, "/nonexistent/tty");
}

#[test]
fn the_manual_backend_without_a_terminal_exits_2_before_logging_a_start() {
    let plan = plan_file("step-manual-notty", PLAN);
    let mut cmd = Command::new(EXE);
    cmd.args(["--plan", &plan, "--backend", "manual"]);
    // SAFETY: setsid is async-signal-safe; it leaves the child without a controlling terminal.
    unsafe {
        cmd.pre_exec(|| {
            libc::setsid();
            Ok(())
        });
    }
    let out = cmd.output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("terminal"));
    assert!(out.stdout.is_empty());
}

#[test]
fn the_manual_backend_asks_the_operator_for_each_move_and_for_stop_at_the_end() {
    use std::os::fd::AsRawFd;
    let plan = plan_file("step-manual", PLAN);
    let (master, slave) = gyrotest::pty(24, 80);
    let slave_fd = slave.as_raw_fd();
    let mut cmd = Command::new(EXE);
    cmd.args(["--plan", &plan, "--backend", "manual"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // SAFETY: setsid and ioctl are async-signal-safe; the child makes the pseudo-terminal its
    // controlling terminal, which is what `/dev/tty` then opens.
    unsafe {
        cmd.pre_exec(move || {
            if libc::setsid() < 0 || libc::ioctl(slave_fd, libc::TIOCSCTTY, 0) < 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn().unwrap();
    drop(slave);
    let mut operator = std::fs::File::from(master);
    let mut stderr = child.stderr.take().unwrap();
    // The operator: reads each prompt and presses Enter.
    let mut prompts = Vec::new();
    let mut text = Vec::new();
    let mut byte = [0u8; 1];
    while stderr.read(&mut byte).unwrap() == 1 {
        text.push(byte[0]);
        if text.ends_with(b"press Enter ") {
            prompts.push(String::from_utf8_lossy(&text).trim().to_string());
            text.clear();
            operator.write_all(b"\n").unwrap();
        }
        assert!(prompts.len() < 50, "too many prompts: {prompts:?}");
    }
    let mut stdout = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(
        status.success(),
        "{status:?} {}",
        String::from_utf8_lossy(&text)
    );
    let asked: Vec<&str> = prompts
        .iter()
        .map(|p| {
            p.trim_start_matches("turntable-step: ")
                .trim_end_matches(", then press Enter")
        })
        .collect();
    assert_eq!(
        asked,
        [
            "make sure the table is at rest and both axes at 0 deg",
            "stop both axes",
            "set axis 1 to -50 deg/s and wait until it is steady",
            "set axis 1 to 50 deg/s and wait until it is steady",
            "stop both axes",
            "move axis 1 to 0 deg and hold it",
            "set axis 2 to 30 deg/s and wait until it is steady",
            "stop both axes",
        ]
    );
    let ev = events(&stdout);
    let k = kinds(&ev);
    assert_eq!(k.first().map(String::as_str), Some("start"));
    assert_eq!(k.last().map(String::as_str), Some("stop"));
    assert_eq!(k.iter().filter(|k| *k == "dwell_end").count(), 3);
    assert!(!k.iter().any(|k| k == "abort"), "{k:?}");
}

/// An operator's typo in a plan is refused, naming it, before anything is logged or
/// moves; so is a hold no run could mean.
#[test]
fn plan_typos_and_absurd_holds_are_refused_before_anything_moves() {
    for (text, want) in [
        (
            PLAN.replace("dwell_s = 0.2", "dwel_s = 0.2\ndwell_s = 0.2"),
            "unknown field `dwel_s`",
        ),
        (
            PLAN.replace("rates_dps = [30.0]", "rate_dps = [30.0]"),
            "unknown field `rate_dps`",
        ),
        (
            PLAN.replace("dwell_s = 0.2", "dwell_s = 1e300"),
            "dwell_s = 1e300 s is longer than a day",
        ),
    ] {
        let plan = plan_file("step-typo", &text);
        let out = run(EXE, &["--plan", &plan, "--dry-run"], "");
        out.fails(2, want);
        assert!(out.stdout.is_empty(), "nothing logged\n{}", out.stdout);
    }
    let plan = plan_file("step-typo", PLAN);
    run(
        EXE,
        &["--plan", &plan, "--dry-run", "--reply-timeout-s", "0"],
        "",
    )
    .fails(
        2,
        "turntable-step: invalid value '0' for '--reply-timeout-s <REPLY_TIMEOUT_S>'",
    );
}
