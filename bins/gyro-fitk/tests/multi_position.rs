//! gyro-fitk multi-position: imu_tk's own Xsens recording against the Xsens
//! factory values, the report and the figure, and the refusals a user meets.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{run, scratch, testdata};
use serde_json::Value;

const EXE: &str = env!("CARGO_BIN_EXE_gyro-fitk");

fn xsens() -> String {
    testdata("imu_tk_xsens/xsens.csv").display().to_string()
}

fn diag(v: &Value, k: usize) -> f64 {
    v[k][k].as_f64().unwrap()
}

/// The factory (datasheet) values the imu_tk_matlab script compares with, in its units
/// (testdata/imu_tk_xsens/README.md): accelerometer 415, 413, 415 counts per m/s^2, gyro 4778,
/// 4758, 4766 counts per rad/s, with imu_tk's local gravity of 9.81744 m/s^2. Tolerance 0.5 %:
/// the datasheet gives three digits (0.12 % of rounding), the local gravity of the recording
/// is known to about 0.1 %, and the unit's factory calibration is itself that old.
#[test]
fn the_xsens_recording_gives_the_factory_scales() {
    let out = run(EXE, &["multi-position", &xsens()], "");
    out.success();
    let cal: Value = serde_json::from_str(&out.stdout).unwrap();
    let g_local = 9.81744;
    for (k, per_ms2) in [415.0, 413.0, 415.0].into_iter().enumerate() {
        // accel.matrix is input units per g: its diagonal is the sensitivity per g.
        let ours = diag(&cal["accel"]["matrix"], k) / g_local;
        assert!(
            (ours / per_ms2 - 1.0).abs() < 0.005,
            "accelerometer axis {k}: {ours} counts per m/s^2 against the factory's {per_ms2}"
        );
    }
    for (k, per_rad) in [4778.0, 4758.0, 4766.0].into_iter().enumerate() {
        // matrix is counts per deg/s.
        let ours = diag(&cal["matrix"], k).to_degrees();
        assert!(
            (ours / per_rad - 1.0).abs() < 0.005,
            "gyro axis {k}: {ours} counts per rad/s against the factory's {per_rad}"
        );
    }
    // The nominal offsets of the imu_tk_matlab script, (33123, 33276, 32360) counts, are
    // rounded figures: within 10 counts (2.5 mg).
    for (k, nominal) in [33123.0, 33276.0, 32360.0].into_iter().enumerate() {
        let b = cal["accel"]["bias"][k].as_f64().unwrap();
        assert!((b - nominal).abs() < 10.0, "accelerometer bias {k}: {b}");
    }
    // Every off-diagonal term small: the factory's largest misalignment is 0.04, and ours is
    // taken against the accelerometer's frame, itself up to 0.02 from the factory's.
    for r in 0..3 {
        for c in 0..3 {
            if r != c {
                let ratio = cal["matrix"][r][c].as_f64().unwrap() / diag(&cal["matrix"], r);
                assert!(ratio.abs() < 0.07, "gyro term ({r}, {c}): {ratio}");
            }
        }
    }
    // The recording's 38 rests (testdata's README: 38 static segments), every one of them
    // used, and its turns predicting the next rest's gravity within a degree.
    let mp = &cal["multi_position"];
    assert_eq!(mp["rests"].as_array().unwrap().len(), 38);
    // The limits: this unit's accelerometer scatters 0.8 mg a sample at rest (its first
    // 40 s), so a rest's mean of several hundred samples is good to well under 1e-4 g, and a
    // calibrated rest within 1 mg RMS leaves room for its nonlinearity; its gyro scatters
    // 0.32 deg/s a sample, which over a hand turn of a few seconds at 100 Hz integrates to a
    // few tenths of a degree, so within 1 deg RMS. Counts per g that differ by 0.5 % between
    // axes, uncorrected, would already give 5 mg.
    assert!(mp["gyro"]["rms_deg"].as_f64().unwrap() < 1.0);
    assert!(mp["accel"]["rms_g"].as_f64().unwrap() < 0.001);
    // Standard errors are there for every parameter, and positive.
    for part in ["accel", "gyro"] {
        for row in mp[part]["correction_std_err"].as_array().unwrap() {
            assert_eq!(row.as_array().unwrap().len(), 3);
        }
        assert!(mp[part]["correction_std_err"][0][0].as_f64().unwrap() > 0.0);
    }
}

/// `--integration coning` (the rate taken as changing linearly between samples) on the same
/// recording: the same scales within 0.05 % (the two integrations differ by third-order terms
/// over turns of a few seconds at 100 Hz), and the file says which was used.
#[test]
fn the_coning_integration_agrees_with_the_exact_one() {
    let exact: Value =
        serde_json::from_str(&run(EXE, &["multi-position", &xsens()], "").stdout).unwrap();
    let out = run(
        EXE,
        &["multi-position", "--integration", "coning", &xsens()],
        "",
    );
    out.success();
    let coning: Value = serde_json::from_str(&out.stdout).unwrap();
    assert_eq!(coning["multi_position"]["integration"], "coning");
    assert_eq!(exact["multi_position"]["integration"], "exact");
    for k in 0..3 {
        let (a, b) = (diag(&exact["matrix"], k), diag(&coning["matrix"], k));
        assert!(
            (a / b - 1.0).abs() < 5e-4,
            "axis {k}: {a} exact, {b} coning"
        );
    }
}

#[test]
fn the_report_and_the_figure_are_written() {
    let dir = scratch("fitk-multipos-report");
    let (md, svg) = (dir.join("report.md"), dir.join("rests.svg"));
    let out = run(
        EXE,
        &[
            "multi-position",
            "--report",
            md.to_str().unwrap(),
            "--plot",
            svg.to_str().unwrap(),
            &xsens(),
        ],
        "",
    );
    out.success();
    let text = std::fs::read_to_string(&md).unwrap();
    for want in ["## Rest detector", "(used)", "+-", "| 38 |"] {
        assert!(text.contains(want), "report lacks {want:?}:\n{text}");
    }
    let figure = std::fs::read_to_string(&svg).unwrap();
    assert!(figure.starts_with("<svg") && figure.contains("Rest detector"));
}

#[test]
fn refusals_name_what_is_missing() {
    // Too few rests: the Xsens recording cut after its first 100 s has four.
    let text = std::fs::read_to_string(testdata("imu_tk_xsens/xsens.csv")).unwrap();
    let short: String = text
        .lines()
        .take(10_001)
        .map(|l| format!("{l}\n"))
        .collect();
    run(EXE, &["multi-position"], &short).fails(1, "12 are needed");
    // A first rest shorter than asked: the recording's is about 50 s.
    run(
        EXE,
        &["multi-position", "--init-rest-s", "60", &xsens()],
        "",
    )
    .fails(1, "within the first rest");
    // A recording shorter than the first rest alone.
    let tiny: String = text.lines().take(1001).map(|l| format!("{l}\n")).collect();
    run(EXE, &["multi-position"], &tiny).fails(1, "the first rest alone needs 30 s");
    // Missing accelerometer columns: the contract's missing-column error.
    run(EXE, &["multi-position"], "t,gx,gy,gz\n0,1,2,3\n").fails(1, "column \"ax\"");
    // A bad number names its line and column; nothing is written.
    let mut bad = short.clone();
    bad.push_str("200.0,1,2,x,4,5,6\n");
    let out = run(EXE, &["multi-position"], &bad);
    out.fails(1, ":10002: column \"gz\"");
    assert!(out.stdout.is_empty());
    // Usage errors: too few rests asked for, and flags of another mode.
    run(EXE, &["multi-position", "--min-rests", "5", &xsens()], "").fails(2, "at least 10");
    run(EXE, &["--init-rest-s", "40", &xsens()], "").fails(2, "--init-rest-s");
}

/// The mode's old flag, from before the fits were subcommands, keeps working for one version:
/// the same calibration, and a warning naming the subcommand.
#[test]
fn the_old_multi_position_flag_works_with_a_warning() {
    let new = run(EXE, &["multi-position", &xsens()], "");
    new.success();
    let old = run(
        EXE,
        &["--init-rest-s", "30", "--multi-position", &xsens()],
        "",
    );
    old.success();
    assert_eq!(old.stdout, new.stdout);
    assert!(
        old.stderr
            .contains("--multi-position is now the subcommand `gyro-fitk multi-position`"),
        "{}",
        old.stderr
    );
    assert!(!new.stderr.contains("is now"), "{}", new.stderr);
}
