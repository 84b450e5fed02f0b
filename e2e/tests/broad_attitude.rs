//! gyro-attitude on a real recording with optical truth (BROAD trial 02, issue #5).
//!
//! The cut in testdata/broad/ holds 10 s of the trial's initial rest and the first 60 s of its
//! movement phase. The pipeline: the gyro bias is measured as the mean rate over the rest and
//! put in a calibration file (M = pi/180 I also turns rad/s into deg/s); gyro-apply removes it,
//! gyro-attitude initialises from the rest's accelerometer and magnetometer and integrates the
//! movement. The estimate is compared with the optical quaternions on the movement rows.

use gyrocal::attitude::inclination_heading_error;
use gyrotest::{scratch, shell, testdata};
use nalgebra::Quaternion;

const CUT: &str = "broad/slow_rotation_B_cut.csv";

fn rest_bias() -> [f64; 3] {
    let mut rdr = csv::Reader::from_path(testdata(CUT)).expect("the cut is in testdata");
    let headers = rdr.headers().expect("a header").clone();
    let col = |n: &str| headers.iter().position(|h| h == n).expect("column");
    let (g, mv) = ([col("gx"), col("gy"), col("gz")], col("movement"));
    let (mut sum, mut n) = ([0.0; 3], 0usize);
    for rec in rdr.records() {
        let rec = rec.expect("a record");
        if &rec[mv] != "0" {
            break; // the rest ends where the movement phase begins
        }
        for i in 0..3 {
            sum[i] += rec[g[i]].parse::<f64>().expect("a number");
        }
        n += 1;
    }
    assert!(n > 2000, "the rest phase has {n} samples");
    sum.map(|s| s / n as f64)
}

/// RMS inclination and heading errors in degrees over the movement rows with optical truth.
fn errors(method: &str) -> (f64, f64, usize) {
    let bias = rest_bias();
    let dir = scratch(&format!("broad-{method}"));
    let cal = dir.join("bias.json");
    let k = std::f64::consts::PI / 180.0;
    let json = serde_json::json!({
        "kind": "gyrocal.gyro.v1",
        "matrix": [[k, 0.0, 0.0], [0.0, k, 0.0], [0.0, 0.0, k]],
        "bias": bias,
        "input_unit": "rad/s",
        "output_unit": "deg/s",
    });
    std::fs::write(&cal, json.to_string()).expect("write the calibration");
    let out = shell(&format!(
        "gyro-apply --cal {} testdata/{CUT} | gyro-attitude --init-s 9.5 --method {method}",
        cal.display()
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let mut rdr = csv::Reader::from_reader(out.stdout.as_bytes());
    let headers = rdr.headers().expect("a header").clone();
    let col = |n: &str| {
        headers
            .iter()
            .position(|h| h == n)
            .unwrap_or_else(|| panic!("no {n}"))
    };
    let q = [col("q0"), col("q1"), col("q2"), col("q3")];
    let r = [col("ref_q0"), col("ref_q1"), col("ref_q2"), col("ref_q3")];
    let mv = col("movement");
    let (mut si, mut sh, mut n) = (0.0, 0.0, 0usize);
    for rec in rdr.records() {
        let rec = rec.expect("a record");
        if &rec[mv] != "1" || rec[r[0]].is_empty() {
            continue; // rest, or the optical system lost track
        }
        let num = |i: usize| rec[i].parse::<f64>().expect("a number");
        let est = Quaternion::new(num(q[0]), num(q[1]), num(q[2]), num(q[3]));
        let truth = Quaternion::new(num(r[0]), num(r[1]), num(r[2]), num(r[3]));
        let (i, h) = inclination_heading_error(est, truth);
        si += i * i;
        sh += h * h;
        n += 1;
    }
    let _ = std::fs::remove_dir_all(dir);
    (
        (si / n as f64).sqrt().to_degrees(),
        (sh / n as f64).sqrt().to_degrees(),
        n,
    )
}

#[test]
fn broad_trial_02_attitude_errors_match_the_measured_figures() {
    // Measured with this pipeline (README, "Attitude on real data"): exact method, RMS
    // inclination error 1.46 deg and heading error 0.57 deg over 17,143 movement samples. The
    // computation is deterministic, so the band is for legitimate changes of the arithmetic
    // (another but equivalent update formula moves these in the third digit): +-5 %. A
    // convention error (a frame, a sign, a quaternion order) moves them by tens of degrees, and
    // the bias estimate matters: taking the rest as t < 40 s instead of up to the flagged start
    // of the movement (20 samples fewer) already moves the inclination error by 14 %.
    let (incl, head, n) = errors("exact");
    eprintln!("exact: RMS inclination {incl:.4} deg, heading {head:.4} deg over {n} samples");
    assert_eq!(n, 17_143);
    assert!((incl / 1.4623 - 1.0).abs() < 0.05, "inclination {incl}");
    assert!((head / 0.5679 - 1.0).abs() < 0.05, "heading {head}");
}

#[test]
fn broad_trial_02_methods_agree_on_slow_motion() {
    // The trial moves slowly (a few tens of deg/s at 285.7 Hz: under 0.2 deg per sample), so the
    // first-order and coning updates differ from the exact one far below the sensor's own
    // errors: within 1 % of its figures.
    let (ie, he, _) = errors("exact");
    for m in ["first-order", "coning"] {
        let (i, h, _) = errors(m);
        eprintln!("{m}: RMS inclination {i:.4} deg, heading {h:.4} deg");
        assert!(
            (i / ie - 1.0).abs() < 0.01 && (h / he - 1.0).abs() < 0.01,
            "{m}: {i} {h} vs {ie} {he}"
        );
    }
}
