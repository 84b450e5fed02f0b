//! gyro-sim run as a program.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{run, scratch, testdata};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-sim");

#[test]
fn record_writes_a_run_folder_whose_events_follow_the_contract() {
    let dir = scratch("sim-record");
    let cfg = testdata("sim/paper.toml");
    let plan = testdata("sim/manoeuvre-plan.toml");
    record(&cfg, &plan, &dir, &["--idle-s", "1"]).success();
    let events = std::fs::read_to_string(dir.join("events.ndjson")).unwrap();
    let kinds = gyrotest::event_kinds(&events);
    assert_eq!(kinds.first().map(String::as_str), Some("start"));
    assert_eq!(
        kinds.last().map(String::as_str),
        Some("stop"),
        "every run ends with stop"
    );
    assert_eq!(kinds.iter().filter(|k| *k == "settled").count(), 2);
    let raw = std::fs::read_to_string(dir.join("raw.csv")).unwrap();
    assert!(raw.starts_with("t,gx,gy,gz,ax,ay,az,mx,my,mz,temp\n"));
    // 200 Hz on one clock: consecutive times 5 ms apart, starting at the config's epoch.
    let t: Vec<f64> = raw
        .lines()
        .skip(1)
        .take(3)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(
        (t[1] - t[0] - 0.005).abs() < 1e-6 && (t[0] - 1765630000.005).abs() < 1e-6,
        "{t:?}"
    );
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    assert!(truth.starts_with("t,wx,wy,wz,q0,q1,q2,q3,pitch,roll,heading\n"));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let cfg = testdata("sim/paper.toml");
    let two_seconds = |more: &[&str]| {
        let mut args = vec![
            "static",
            "--config",
            cfg.to_str().unwrap(),
            "--duration",
            "2",
        ];
        args.extend_from_slice(more);
        run(EXE, &args, "")
    };
    let (a, b, c) = (
        two_seconds(&[]),
        two_seconds(&[]),
        two_seconds(&["--seed", "7"]),
    );
    a.success();
    assert_eq!(a.stdout, b.stdout);
    assert_ne!(a.stdout, c.stdout);
    assert_eq!(a.lines().len(), 401);
}

/// `gyro-sim record` with a config, a plan, a run folder and any further flags.
fn record(
    cfg: &std::path::Path,
    plan: &std::path::Path,
    out: &std::path::Path,
    more: &[&str],
) -> gyrotest::Output {
    let mut args = vec![
        "record",
        "--config",
        cfg.to_str().unwrap(),
        "--plan",
        plan.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(more);
    run(EXE, &args, "")
}

#[test]
fn unsafe_plans_and_bad_configs_are_refused() {
    let dir = scratch("sim-bad");
    let plan = dir.join("plan.toml");
    std::fs::write(&plan, "max_rate_dps = 50.0\nsettle_s = 1.0\ndwell_s = 1.0\n[[step]]\naxis = \"z\"\ntable_axis = 1\nrates_dps = [100.0]\n").unwrap();
    let cfg = testdata("sim/paper.toml");
    record(&cfg, &plan, &dir, &[]).fails(2, "rate 100 deg/s exceeds max_rate_dps = 50");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "seed = 1\nrate_hz = 100.0\n[gyro]\nbias_counts = [0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    run(
        EXE,
        &[
            "static",
            "--config",
            bad.to_str().unwrap(),
            "--duration",
            "1",
        ],
        "",
    )
    .fails(
        2,
        "give exactly one of gyro.matrix and gyro.correction_matrix",
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A hold or a recording so long it would fill the disk is refused before a sample
/// is written.
#[test]
fn endless_runs_are_refused_before_anything_is_written() {
    let dir = scratch("sim-endless");
    let plan = dir.join("plan.toml");
    std::fs::write(&plan, "max_rate_dps = 200.0\nsettle_s = 1.0\ndwell_s = 1e300\n[[step]]\naxis = \"z\"\ntable_axis = 1\nrates_dps = [100.0]\n").unwrap();
    let cfg = testdata("sim/paper.toml");
    let out_dir = dir.join("run");
    record(&cfg, &plan, &out_dir, &[]).fails(2, "dwell_s = 1e300 s is longer than a day");
    assert!(!out_dir.exists(), "no run folder");
    let out = run(
        EXE,
        &[
            "static",
            "--config",
            cfg.to_str().unwrap(),
            "--duration",
            "1e300",
        ],
        "",
    );
    out.fails(
        2,
        "gyro-sim: invalid value '1e300' for '--duration <SECONDS>': at most 604800 s (a week)",
    );
    assert!(out.stdout.is_empty());
    let _ = std::fs::remove_dir_all(dir);
}
