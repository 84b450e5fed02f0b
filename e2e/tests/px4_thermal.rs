//! PX4's thermal calibration from its own log, end to end: a simulated 45-minute warm-up on
//! the bench (testdata/sim/px4-thermal.toml, the gyro's and the accelerometer's bias a known
//! cubic in temperature) written by `gyro-sim static --ulog` as the ULog PX4 logs for it
//! (sensor_gyro, sensor_accel, sensor_baro in PX4's units), then
//! `gyro-import | gyro-fitk thermal --px4-params`.
//!
//! The parameters are checked against the simulator's truth, and set beside those that
//! PX4's own script (PX4-Autopilot's Tools/process_sensor_caldata.py) wrote for the same log
//! (testdata/px4/thermal/, made once by make_px4_reference.py; the test needs no Python):
//! the log's SHA-256 is recorded there, so a change to the simulator or the writer that would
//! leave the reference stale fails here first.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]
#![allow(clippy::needless_range_loop)]

use gyrotest::{scratch, shell, testdata};
use sha2::{Digest, Sha256};
use std::collections::HashMap;

const G: f64 = 9.80665;

/// `name value` pairs of a parameter file: `param set NAME VALUE` lines, or QGroundControl's
/// tab-separated `1 1 NAME VALUE TYPE` (PX4's script writes those).
fn params(text: &str) -> HashMap<String, f64> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            match f.as_slice() {
                ["param", "set", n, v] => Some((n.to_string(), v.parse().ok()?)),
                [_, _, n, v, _] => Some((n.to_string(), v.parse().ok()?)),
                _ => None,
            }
        })
        .collect()
}

/// The offset a parameter set subtracts at temperature `t` on `axis` (PX4's formula).
fn offset(p: &HashMap<String, f64>, kind: &str, axis: usize, t: f64) -> f64 {
    let get = |n: String| *p.get(&n).unwrap_or_else(|| panic!("{n} missing"));
    let dt = t.clamp(
        get(format!("TC_{kind}0_TMIN")),
        get(format!("TC_{kind}0_TMAX")),
    ) - get(format!("TC_{kind}0_TREF"));
    (0..4)
        .map(|k| get(format!("TC_{kind}0_X{k}_{axis}")) * dt.powi(k))
        .sum()
}

/// The simulator's bias change from 35 deg C at `t`, per axis, from the config's cubic.
fn truth(poly: &[[f64; 3]; 3], axis: usize, t: f64) -> f64 {
    (0..3)
        .map(|k| poly[k][axis] * (t - 35.0).powi(k as i32 + 1))
        .sum()
}

#[test]
fn a_px4_thermal_log_gives_px4_parameters_that_match_the_truth_and_px4s_own_script() {
    let dir = scratch("px4-thermal");
    let d = dir.display();
    let out = shell(&format!(
        "gyro-sim static --config testdata/sim/px4-thermal.toml --duration 2700 \
         --ulog {d}/thermal.ulg > {d}/ramp.csv"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let ulg = dir.join("thermal.ulg");
    let digest = format!("{:x}", Sha256::digest(std::fs::read(&ulg).unwrap()));
    let recorded =
        std::fs::read_to_string(testdata("px4/thermal/thermal.ulg.sha256")).unwrap_or_default();
    assert_eq!(
        recorded.split_whitespace().next(),
        Some(digest.as_str()),
        "the log differs from the one PX4's script read: run python3 testdata/px4/thermal/make_px4_reference.py {}",
        ulg.display()
    );
    let out = shell(&format!(
        "gyro-import {d}/thermal.ulg --topic sensor_gyro:0 --accel-topic sensor_accel:0 \
         | gyro-fitk thermal --gyro-unit deg/s --px4-params {d}/px4.params > {d}/cal.json"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let ours = params(&std::fs::read_to_string(dir.join("px4.params")).unwrap());
    let script =
        params(&std::fs::read_to_string(testdata("px4/thermal/thermal.ulg.params")).unwrap());

    // The truth of testdata/sim/px4-thermal.toml, in PX4's units.
    let gyro_poly = [
        [0.003, -0.005, 0.004],
        [-6e-5, 7e-5, 3e-5],
        [1.5e-6, -1e-6, 1.2e-6],
    ];
    let accel_poly = [
        [2e-4, -1.5e-4, 2.5e-4],
        [-2e-6, 1e-6, 1.5e-6],
        [4e-8, -3e-8, 2e-8],
    ];
    let bias_dps = [0.15, -0.22, 0.08];
    // Over the range both fits cover, each curve against the truth and against the other.
    // The gyro: the bias itself (X0 holds it); the accelerometer: the change from 35 deg C
    // (X0 is a constant that gravity hides: ours leaves it to the accelerometer's calibration,
    // PX4's script takes each axis's median).
    let (lo, hi) = (18.0, 57.0);
    let mut worst = [[0.0f64; 2]; 2];
    let mut between = [0.0f64; 2];
    for step in 0..=78 {
        let t = lo + (hi - lo) * step as f64 / 78.0;
        for axis in 0..3 {
            let want = (bias_dps[axis] + truth(&gyro_poly, axis, t)).to_radians();
            let (o, s) = (offset(&ours, "G", axis, t), offset(&script, "G", axis, t));
            worst[0][0] = worst[0][0].max((o - want).abs());
            worst[0][1] = worst[0][1].max((s - want).abs());
            between[0] = between[0].max((o - s).abs());
            let change =
                |p: &HashMap<String, f64>| offset(p, "A", axis, t) - offset(p, "A", axis, 35.0);
            let want = truth(&accel_poly, axis, t) * G;
            worst[1][0] = worst[1][0].max((change(&ours) - want).abs());
            worst[1][1] = worst[1][1].max((change(&script) - want).abs());
            between[1] = between[1].max((change(&ours) - change(&script)).abs());
        }
    }
    eprintln!(
        "gyro, rad/s: ours {:.2e} and PX4's script {:.2e} from the truth, {:.2e} apart; accelerometer, m/s^2: {:.2e} and {:.2e}, {:.2e} apart",
        worst[0][0], worst[0][1], between[0], worst[1][0], worst[1][1], between[1]
    );
    // A cubic fitted to n samples spread over a range has, at the range's ends, a standard
    // error of about sigma sqrt(16 / n) (the end point's leverage, (degree + 1)^2 / n). The
    // gyro: sigma = 0.005 deg/s/sqrt(Hz) at 50 Hz = 6.2e-4 rad/s, n = 135,000, so 6.7e-6
    // rad/s; the accelerometer: 2 mg = 0.0196 m/s^2, so 2.1e-4 m/s^2. Each curve must be
    // within four of those of the truth, and the two fits of the same data within as much of
    // each other: the calibration takes off a drift thirty times larger.
    let (gyro_tol, accel_tol) = (2.7e-5, 8.5e-4);
    assert!(
        worst[0][0] < gyro_tol,
        "ours: {:e} rad/s from the truth",
        worst[0][0]
    );
    assert!(
        worst[0][1] < gyro_tol,
        "PX4's script: {:e} rad/s from the truth",
        worst[0][1]
    );
    assert!(
        between[0] < gyro_tol,
        "ours and PX4's script {:e} rad/s apart",
        between[0]
    );
    assert!(
        worst[1][0] < accel_tol,
        "ours: {:e} m/s^2 from the truth",
        worst[1][0]
    );
    assert!(
        worst[1][1] < accel_tol,
        "PX4's script: {:e} m/s^2 from the truth",
        worst[1][1]
    );
    assert!(
        between[1] < accel_tol,
        "ours and PX4's script {:e} m/s^2 apart",
        between[1]
    );
    // The same device ids, as the log states them, are for the user to set: ours says so.
    let text = std::fs::read_to_string(dir.join("px4.params")).unwrap();
    assert!(text.contains("TC_G0_ID"), "{text}");
}
