//! gyro-attitude --fusion against x-io's own package: imufusion 1.3.3's plain AHRS
//! on the Fusion example recording, in ENU with Fusion's recommended settings
//! (testdata/fusion/reference_ahrs_enu*.csv, made once by testdata/fusion/make_reference.py).

use gyrotest::{Table, num, shell, testdata};

struct Record {
    t: f64,
    q: [f64; 4],
    flags: [bool; 2],
}

fn records(csv_text: &str) -> Vec<Record> {
    let table = Table::parse(csv_text);
    let col = |n: &str| table.col(n);
    let (t, q, f) = (
        col("t"),
        [col("q0"), col("q1"), col("q2"), col("q3")],
        [col("accel_rejected"), col("mag_rejected")],
    );
    table
        .rows
        .iter()
        .map(|rec| {
            let num = |i: usize| num(&rec[i]);
            Record {
                t: num(t),
                q: q.map(num),
                flags: f.map(|i| num(i) != 0.0),
            }
        })
        .collect()
}

/// The angle in degrees between two attitudes (of either sign).
fn angle_deg(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let norms =
        (a.iter().map(|x| x * x).sum::<f64>() * b.iter().map(|x| x * x).sum::<f64>()).sqrt();
    2.0 * (dot.abs() / norms).min(1.0).acos().to_degrees()
}

/// Runs gyro-attitude on the recording and compares every `every`-th record with the
/// reference: (99th percentile and largest angle after the start-up, flag mismatches).
fn compare(extra: &str, reference: &str, every: usize) -> (f64, f64, usize, usize) {
    let out = shell(&format!(
        "gyro-attitude --fusion --flags --nominal-rate-hz 100 {extra} testdata/fusion/sensor_data.csv"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let ours = records(&out.stdout);
    let text = std::fs::read_to_string(testdata(reference)).expect("the reference");
    let theirs = records(&text);
    assert_eq!(
        ours.len().div_ceil(every),
        theirs.len(),
        "one reference row per kept record"
    );
    let (mut angles, mut mismatches) = (Vec::new(), 0);
    for (o, r) in ours.iter().step_by(every).zip(&theirs) {
        assert!((o.t - r.t).abs() < 1e-9, "rows out of step at t = {}", o.t);
        mismatches += usize::from(o.flags != r.flags);
        // Start-up: the gain falls from 10 over the first 3 s.
        if o.t >= 3.0 {
            angles.push(angle_deg(&o.q, &r.q));
        }
    }
    angles.sort_by(f64::total_cmp);
    let p99 = angles[angles.len() * 99 / 100];
    (p99, angles[angles.len() - 1], mismatches, angles.len())
}

// The tolerance is 0.05 deg at the 99th percentile, for arithmetic in f64 here against
// f32 in the package. Measured: 0.0002 deg at the 99th percentile and at most (the package's
// quaternions carry f32's 7 digits, a few 1e-6 rad), with the field and without, and not one
// update where the two disagree on rejecting a sensor. The largest angle is also held to
// 0.005 deg, ten times that: an error in the algorithm (a rejection counted differently, a
// wrong axis of West, the ramp one update off) shows as tenths of a degree or degrees; with
// the nominal rate at the median interval (99.2 Hz) instead of 100 Hz the angle reaches
// 2.3 deg after a rejection decided differently.

fn check(extra: &str, reference: &str, every: usize) {
    let (p99, max, mismatches, n) = compare(extra, reference, every);
    eprintln!(
        "{reference}: {n} records after start-up: 99th percentile {p99:.4} deg, largest {max:.4}, {mismatches} flag mismatches"
    );
    assert!(
        p99 < 0.05 && max < 0.005,
        "99th percentile {p99} deg, largest {max}"
    );
    assert_eq!(mismatches, 0, "updates where the rejection flags differ");
}

#[test]
fn fusion_equals_imufusion_with_the_magnetometer() {
    check("", "fusion/reference_ahrs_enu.csv", 1);
}

#[test]
fn fusion_equals_imufusion_without_the_magnetometer() {
    check("--no-mag", "fusion/reference_ahrs_enu_no_mag.csv", 10);
}
