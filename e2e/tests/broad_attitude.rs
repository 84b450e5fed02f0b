//! gyro-attitude on a real recording with optical truth (BROAD trial 02).
//!
//! The cut in testdata/broad/ holds 10 s of the trial's initial rest and the first 60 s of its
//! movement phase. The pipeline: the gyro bias is measured as the mean rate over the rest and
//! put in a calibration file (M = pi/180 I also turns rad/s into deg/s); gyro-apply removes it,
//! gyro-attitude initialises from the rest's accelerometer and magnetometer and integrates the
//! movement. The estimate is compared with the optical quaternions on the movement rows.

use gyrocal::attitude::inclination_heading_error;
use gyrotest::{Table, num, scratch, shell, testdata};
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

/// Writes the calibration file that removes the rest's mean rate (M = pi/180 I also turns
/// rad/s into deg/s) into `dir`.
fn bias_cal(dir: &std::path::Path) -> std::path::PathBuf {
    let cal = dir.join("bias.json");
    let k = std::f64::consts::PI / 180.0;
    let json = serde_json::json!({
        "kind": "gyrocal.gyro.v1",
        "matrix": [[k, 0.0, 0.0], [0.0, k, 0.0], [0.0, 0.0, k]],
        "bias": rest_bias(),
        "input_unit": "rad/s",
        "output_unit": "deg/s",
    });
    std::fs::write(&cal, json.to_string()).expect("write the calibration");
    cal
}

/// RMS inclination and heading errors in degrees, and their count, over the movement rows
/// with optical truth from `from_t_s` on, of the attitude a shell pipeline writes. `{cal}` in
/// the pipeline is replaced by the rest-bias calibration file.
fn errors_of(name: &str, pipeline: &str, from_t_s: f64) -> (f64, f64, usize) {
    let dir = scratch(&format!("broad-{name}"));
    let cal = bias_cal(&dir);
    let out = shell(&pipeline.replace("{cal}", &cal.display().to_string()));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let table = Table::parse(&out.stdout);
    let col = |n: &str| table.col(n);
    let q = [col("q0"), col("q1"), col("q2"), col("q3")];
    let r = [col("ref_q0"), col("ref_q1"), col("ref_q2"), col("ref_q3")];
    let (t, mv) = (col("t"), col("movement"));
    let (mut si, mut sh, mut n) = (0.0, 0.0, 0usize);
    for rec in &table.rows {
        let num = |i: usize| num(&rec[i]);
        if &rec[mv] != "1" || rec[r[0]].is_empty() || num(t) < from_t_s {
            continue; // rest, the optical system lost track, or before the window
        }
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

/// Gyro only: bias removed, initial attitude from the rest, integrated with `method`.
fn errors(method: &str) -> (f64, f64, usize) {
    errors_of(
        method,
        &format!(
            "gyro-apply --cal {{cal}} testdata/{CUT} | gyro-attitude --init-s 9.5 --method {method}"
        ),
        0.0,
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

/// The figures of imufusion 1.3.3 on the same cut and samples (testdata/fusion/, made by
/// make_reference.py).
fn imufusion_figures() -> (f64, f64, usize) {
    let text = std::fs::read_to_string(testdata("fusion/broad_imufusion.json")).expect("reference");
    let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("no {k}"));
    (
        f("rms_inclination_deg"),
        f("rms_heading_deg"),
        f("samples") as usize,
    )
}

#[test]
fn broad_trial_02_fused_attitude_equals_imufusion_and_holds_inclination() {
    // Over the movement samples after t = 45 s (the window; imufusion's own figure on
    // the whole trial is 0.65 deg). The filter is Fusion's, so its figures must be
    // imufusion's: they differ only by f32 against f64 arithmetic, which the x-io comparison
    // shows to be a few hundredths of a degree on the attitude; 2 % of figures near 1 deg
    // is that. Gyro-only integration on the same samples drifts: the fused inclination must
    // beat it and stay below 0.8 deg.
    let from = 45.0;
    let (fi, fh, n) = errors_of(
        "fusion",
        &format!(
            "gyro-attitude --fusion --gyro-unit rad/s --nominal-rate-hz 285.714285714 testdata/{CUT}"
        ),
        from,
    );
    let (ri, rh, rn) = imufusion_figures();
    let (gi, gh, _) = errors_of(
        "fusion-gyro-only",
        &format!("gyro-apply --cal {{cal}} testdata/{CUT} | gyro-attitude --init-s 9.5"),
        from,
    );
    eprintln!(
        "t >= {from} s, {n} samples: --fusion inclination {fi:.4} heading {fh:.4} deg; imufusion {ri:.4} / {rh:.4}; gyro only {gi:.4} / {gh:.4}"
    );
    assert_eq!(n, rn, "the same samples as the reference");
    assert!(
        (fi / ri - 1.0).abs() < 0.02,
        "inclination {fi} against imufusion's {ri}"
    );
    assert!(
        (fh / rh - 1.0).abs() < 0.02,
        "heading {fh} against imufusion's {rh}"
    );
    assert!(fi < 0.8, "fused inclination {fi}");
    assert!(fi < gi, "fused inclination {fi} against gyro only {gi}");
}

#[test]
fn broad_trial_02_the_bias_estimate_and_a_calibrated_gyro_beat_fusion() {
    // The extension kept because it measured better (README, "Fusion"): the integral bias
    // estimate with --bias-gain 0.03 (time constant about 17 s at gain 0.5) on the raw
    // rates. Measured: inclination 0.374 deg against Fusion's 0.642, heading 1.36 against
    // 1.40. The test asks for the gain to hold where it matters: inclination at least 30 %
    // lower, heading no worse than Fusion's by 2 % (the f32 band above).
    let from = 45.0;
    let base = format!("gyro-attitude --fusion --gyro-unit rad/s testdata/{CUT}");
    let (pi, ph, _) = errors_of("fusion-plain", &base, from);
    let (bi, bh, _) = errors_of("fusion-bias", &format!("{base} --bias-gain 0.03"), from);
    eprintln!("--bias-gain 0.03: inclination {bi:.4} heading {bh:.4} deg; plain {pi:.4} / {ph:.4}");
    assert!(bi < 0.7 * pi, "inclination {bi} against {pi}");
    assert!(bh < 1.02 * ph, "heading {bh} against {ph}");
    // Better still, the toolkit's own way: the gyro calibrated first (here the rest's bias
    // removed by gyro-apply), then fused. Measured: inclination 0.352 deg, heading 1.19.
    let (ci, ch, _) = errors_of(
        "fusion-calibrated",
        &format!("gyro-apply --cal {{cal}} testdata/{CUT} | gyro-attitude --fusion"),
        from,
    );
    eprintln!("calibrated, then fused: inclination {ci:.4} heading {ch:.4} deg");
    assert!(
        ci < 0.7 * pi && ch < ph,
        "calibrated and fused {ci} / {ch} against {pi} / {ph}"
    );
}
