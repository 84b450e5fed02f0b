//! A hand-held calibration holds on a session the fit did not see. gyro-sim writes
//! two sessions of the same consumer-grade IMU (testdata/sim/handheld.toml), each with its own
//! rests, turns and noise; gyro-fitk multi-position calibrates the first; gyro-apply corrects
//! the second with it. Its rests must then read 1 g, and its corrected rates, integrated over
//! each turn, must carry one rest's gravity into the next's. The same checks with only the
//! datasheet's nominal sensitivities (65.5 counts per deg/s, 8192 per g, the offsets taken
//! from the first rest as a user without a calibration would) fail by far, so they measure
//! the calibration and not the session.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrocal::attitude::rotation_vector_quat;
use gyrotest::{scratch, shell};
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::Value;

struct Session {
    t: Vec<f64>,
    gyro: Vec<Vector3<f64>>,
    accel: Vec<Vector3<f64>>,
}

fn read(text: &str) -> Session {
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let mut s = Session {
        t: Vec::new(),
        gyro: Vec::new(),
        accel: Vec::new(),
    };
    for rec in rdr.records() {
        let rec = rec.unwrap();
        let v: Vec<f64> = (0..7).map(|i| rec[i].parse().unwrap()).collect();
        s.t.push(v[0]);
        s.gyro.push(Vector3::new(v[1], v[2], v[3]));
        s.accel.push(Vector3::new(v[4], v[5], v[6]));
    }
    s
}

/// The samples of each rest, half a second in from its ends (the truth gives the spans).
fn rest_ranges(session: &Session, truth: &Value) -> Vec<(usize, usize)> {
    truth["rests"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let (a, b) = (r[0].as_f64().unwrap() + 0.5, r[1].as_f64().unwrap() - 0.5);
            (
                session.t.partition_point(|&t| t < a),
                session.t.partition_point(|&t| t <= b),
            )
        })
        .collect()
}

fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len() as f64
}

/// Per rest, |mean a| - 1 (g); per turn, the angle (deg) between the gravity the turn's
/// integrated rates predict and the next rest's.
fn checks(s: &Session, rests: &[(usize, usize)]) -> (Vec<f64>, Vec<f64>) {
    let ups: Vec<Vector3<f64>> = rests.iter().map(|&(a, b)| mean(&s.accel[a..b])).collect();
    let magnitude = ups.iter().map(|u| u.norm() - 1.0).collect();
    let mut angles = Vec::new();
    for k in 0..rests.len() - 1 {
        // From the middle of one rest to the middle of the next: the rates held over each
        // interval, as the fit integrates them.
        let (from, to) = (
            (rests[k].0 + rests[k].1) / 2,
            (rests[k + 1].0 + rests[k + 1].1) / 2,
        );
        let mut q = UnitQuaternion::identity();
        for i in from..to {
            let theta = s.gyro[i].map(f64::to_radians) * (s.t[i + 1] - s.t[i]);
            q *= UnitQuaternion::new_unchecked(rotation_vector_quat(theta));
        }
        let predicted = q.inverse_transform_vector(&ups[k].normalize());
        let measured = ups[k + 1].normalize();
        angles.push(predicted.angle(&measured).to_degrees());
    }
    (magnitude, angles)
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn a_calibration_holds_on_a_session_it_did_not_see() {
    let dir = scratch("multipos-apply");
    let d = dir.display();
    // The second session: other turns (--seed) and other noise (the config's seed).
    let config = std::fs::read_to_string("../testdata/sim/handheld.toml")
        .or_else(|_| std::fs::read_to_string(gyrotest::testdata("sim/handheld.toml")))
        .unwrap();
    std::fs::write(
        dir.join("other.toml"),
        config.replace("seed = 614", "seed = 615"),
    )
    .unwrap();
    let out = shell(&format!(
        "gyro-sim handheld --config testdata/sim/handheld.toml --out {d}/fit --seed 1 && \
         gyro-sim handheld --config {d}/other.toml --out {d}/check --seed 2 && \
         gyro-fitk multi-position {d}/fit/raw.csv > {d}/cal.json && \
         gyro-apply --cal {d}/cal.json {d}/check/raw.csv > {d}/check/corrected.csv"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("check/truth.json")).unwrap())
            .unwrap();
    let corrected = read(&std::fs::read_to_string(dir.join("check/corrected.csv")).unwrap());
    let rests = rest_ranges(&corrected, &truth);
    assert_eq!(rests.len(), 25);
    let (magnitude, angles) = checks(&corrected, &rests);
    // A rest's mean of 200 samples with 0.004 g of noise has 0.0003 g of scatter. The
    // calibration's own error adds about 0.0004 g: the Monte Carlo test's scatter of the
    // accelerometer's six terms (about 2e-4 of the scale each) and of its bias (1 count,
    // 1.2e-4 g) summed over an orientation. Together 0.0005 g: the RMS over the 25 rests
    // within twice that, the worst within 0.002 g (4 sigma).
    let worst = magnitude.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let level = rms(&magnitude);
    assert!(level < 0.001, "rests read 1 g within {level} g RMS");
    assert!(worst < 0.002, "rests read 1 g within {worst} g at worst");
    // A turn's prediction has the two rests' direction noise (0.017 deg each), the rate
    // noise integrated over the turn (0.012 deg) and the calibration's error on turns of up
    // to 150 deg (3e-4 of them, 0.05 deg): 0.1 deg RMS is about twice that.
    let turns = rms(&angles);
    assert!(
        turns < 0.1,
        "turns integrate to the gravity changes within {turns} deg RMS"
    );

    // The same checks with nominal sensitivities only: far off.
    let raw = read(&std::fs::read_to_string(dir.join("check/raw.csv")).unwrap());
    let (r0, r1) = rests[0];
    let (g0, a0) = (mean(&raw.gyro[r0..r1]), mean(&raw.accel[r0..r1]));
    let nominal = Session {
        t: raw.t.clone(),
        gyro: raw.gyro.iter().map(|g| (g - g0) / 65.5).collect(),
        // The offset a user could guess: the first rest's reading less 1 g along it.
        accel: raw
            .accel
            .iter()
            .map(|a| (a - (a0 - a0.normalize() * 8192.0)) / 8192.0)
            .collect(),
    };
    let (nom_mag, nom_angles) = checks(&nominal, &rests);
    let nom_worst = nom_mag.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(
        nom_worst > 10.0 * worst,
        "nominal rests: {nom_worst} g against {worst}"
    );
    assert!(
        rms(&nom_angles) > 5.0 * turns,
        "nominal turns: {} deg",
        rms(&nom_angles)
    );
    eprintln!(
        "calibrated: rests within {level:.5} g RMS, {worst:.5} g at worst, turns {turns:.4} deg RMS; nominal: {nom_worst:.4} g, {:.3} deg",
        rms(&nom_angles)
    );
}
