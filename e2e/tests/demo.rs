//! `make demo`: the whole recipe runs and leaves its run folder.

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
        "certificate.html",
        "table1.svg",
        "attitude.svg",
        "ratetest/raw.csv",
        "ratetest/events.ndjson",
        "manoeuvre/attitude.csv",
        "manoeuvre/fused.csv",
        "turnaround/raw.csv",
        "mag.json",
        "mag.svg",
        "thermal.json",
        "thermal_fit.svg",
        "thermal_drift.svg",
        "px4_params.txt",
        "registry.db",
        "registry_trend.csv",
        "registry_trend.svg",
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
    // The board's iron turns the initial heading by tens of degrees; after
    // gyro-magfit's correction it is within 0.5 deg of the truth (0).
    let heading = |who: &str| -> f64 {
        let line = out
            .stdout
            .lines()
            .find(|l| l.contains("initial heading") && l.contains(who))
            .unwrap_or_else(|| panic!("no initial heading line for {who}\n{}", out.stdout));
        line.split_whitespace()
            .rev()
            .nth(3)
            .unwrap()
            .parse()
            .unwrap()
    };
    let (raw, corrected) = (heading("uncorrected"), heading("corrected (mag.json)"));
    assert!(
        raw.abs() > 10.0 && corrected.abs() < 0.5,
        "heading {raw} raw, {corrected} corrected"
    );
    // The manoeuvre fused as well as integrated, both against the truth.
    let fused = out
        .stdout
        .lines()
        .filter(|l| l.contains("attitude error against the truth"));
    assert_eq!(fused.count(), 2, "{}", out.stdout);
    // On the cooling ramp the bias at 20 deg C alone leaves 10 s means of a tenth
    // of a deg/s and more (the simulated cubic moves the bias by 0.1 to 0.2 deg/s at the
    // ends); with the temperature part they are within the noise of a 10 s mean at 20 Hz
    // (0.005 deg/s/sqrt(Hz) over 10 s: 0.0016 deg/s, 4.5 of them 0.007).
    let line = out
        .stdout
        .lines()
        .find(|l| l.contains("largest 10 s mean at rest"))
        .unwrap_or_else(|| panic!("no thermal line\n{}", out.stdout));
    let words: Vec<&str> = line.split_whitespace().collect();
    let figures: Vec<f64> = words
        .windows(2)
        .filter(|w| w[1] == "deg/s")
        .map(|w| w[0].parse().unwrap())
        .collect();
    let (before, after) = (figures[0], figures[1]);
    assert!(before > 0.1 && after < 0.007, "{line}");
    let _ = std::fs::remove_dir_all(dir);
}
