//! `make demo` (issue #7): the whole recipe runs and leaves its run folder.

use gyrotest::{scratch, shell};

#[test]
fn the_demo_runs_end_to_end_and_meets_table1() {
    let dir = scratch("demo");
    let bin = gyrotest::workspace_bin("gyro-sim");
    let bin_dir = bin.parent().unwrap();
    let out = shell(&format!(
        "bash pipelines/demo.sh {} {}",
        bin_dir.display(),
        dir.display()
    ));
    assert_eq!(out.code, Some(0), "{}\n{}", out.stdout, out.stderr);
    for f in [
        "static.csv",
        "noise.json",
        "allan.csv",
        "allan.svg",
        "fig2.svg",
        "cal.json",
        "report.md",
        "table1.svg",
        "attitude.svg",
        "ratetest/raw.csv",
        "ratetest/events.ndjson",
        "manoeuvre/attitude.csv",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    // Every after-calibration error of every axis under 0.01 deg/s (the target; the
    // margin is discussed in e2e/tests/rate_test.rs).
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    let worst: Vec<f64> = report
        .lines()
        .filter(|l| l.starts_with("Largest error on"))
        .map(|l| {
            l.split("after ")
                .nth(1)
                .unwrap()
                .trim_end_matches(" deg/s.")
                .parse()
                .unwrap()
        })
        .collect();
    assert_eq!(worst.len(), 3);
    assert!(worst.iter().all(|w| *w < 0.01), "{worst:?}");
    let _ = std::fs::remove_dir_all(dir);
}
