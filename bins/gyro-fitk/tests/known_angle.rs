//! gyro-fitk known-angle on imucal's two real sessions (mad-lab-fau/imucal, MIT; see
//! `testdata/imucal/README.md`), against imucal 2.6.0's own results for them.
//!
//! How imucal's parameters map onto the contract's file (lib `ferraris`): with g the gravity
//! given to the method (9.81), `matrix` = K_g R_g, `bias` = b_g, `accel.matrix` = g K_a R_a,
//! `accel.bias` = b_a and `g_sensitivity` = g K_ga. imucal's R rows have unit length, so K is
//! the diagonal of the row lengths of `matrix` (and of `accel.matrix` / g) and R the rows
//! divided by them. The test reads only those contract parts back into imucal's terms.
//!
//! Tolerance: 1e-6 relative. Same data and model, independent code: what differs
//! is the order of summation (numpy's pairwise sums, ours sequential), about 1e-15 here.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{run, scratch, testdata};
use serde_json::Value;

const EXE: &str = env!("CARGO_BIN_EXE_gyro-fitk");
const GRAV: f64 = 9.81;

type M3 = [[f64; 3]; 3];

fn m3(v: &Value) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for (r, row) in m.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = v[r][c].as_f64().unwrap();
        }
    }
    m
}

fn v3(v: &Value) -> [f64; 3] {
    [0, 1, 2].map(|i| v[i].as_f64().unwrap())
}

/// (K, R) from a matrix K R whose R has unit rows, after dividing by `scale`.
fn split(m: M3, scale: f64) -> (M3, M3) {
    let mut k = [[0.0; 3]; 3];
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        let row = m[i].map(|x| x / scale);
        let len = row.iter().map(|x| x * x).sum::<f64>().sqrt();
        k[i][i] = len;
        r[i] = row.map(|x| x / len);
    }
    (k, r)
}

fn assert_close(what: &str, ours: &[f64], theirs: &[f64]) {
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        let tol = 1e-6 * b.abs();
        assert!((a - b).abs() <= tol, "{what}[{i}]: ours {a}, imucal {b}");
    }
}

fn flat(m: &M3) -> Vec<f64> {
    m.iter().flatten().copied().collect()
}

fn check_against_imucal(cal: &Value, reference: &str) {
    let text = std::fs::read_to_string(testdata(reference)).unwrap();
    let want: Value = serde_json::from_str(&text).unwrap();
    let (k_g, r_g) = split(m3(&cal["matrix"]), 1.0);
    let (k_a, r_a) = split(m3(&cal["accel"]["matrix"]), GRAV);
    let k_ga = m3(&cal["g_sensitivity"]).map(|r| r.map(|x| x / GRAV));
    for (name, ours) in [
        ("K_a", flat(&k_a)),
        ("R_a", flat(&r_a)),
        ("K_g", flat(&k_g)),
        ("R_g", flat(&r_g)),
        ("K_ga", flat(&k_ga)),
    ] {
        assert_close(name, &ours, &flat(&m3(&want[name])));
    }
    assert_close("b_a", &v3(&cal["accel"]["bias"]), &v3(&want["b_a"]));
    assert_close("b_g", &v3(&cal["bias"]), &v3(&want["b_g"]));
}

#[test]
fn session_a_matches_imucal_to_1e_6() {
    // Raw counts at 204.8 Hz, sections named by the `part` column.
    let input = testdata("imucal/sessionA.csv");
    let out = run(
        EXE,
        &[
            "known-angle",
            "--sample-rate-hz",
            "204.8",
            input.to_str().unwrap(),
        ],
        "",
    );
    out.success();
    let cal: Value = serde_json::from_str(&out.stdout).unwrap();
    check_against_imucal(&cal, "imucal/sessionA_cal.json");
    assert_eq!(cal["input_unit"], "counts");
    // Session A was turned the other way from the -360 deg expected: R_g is near -I.
    assert!(cal["matrix"][0][0].as_f64().unwrap() < 0.0);
}

#[test]
fn session_b_matches_imucal_and_gyro_apply_reproduces_its_calibrated_samples() {
    let input = testdata("imucal/sessionB_sections.csv");
    let out = run(
        EXE,
        &[
            "known-angle",
            "--sample-rate-hz",
            "102.4",
            "--gyro-unit",
            "deg/s",
            input.to_str().unwrap(),
        ],
        "",
    );
    out.success();
    let cal: Value = serde_json::from_str(&out.stdout).unwrap();
    check_against_imucal(&cal, "imucal/sessionB_cal.json");
    // gyro-apply with this file on the session's first 50 samples gives imucal's calibrated
    // samples (imucal's regression data; acceleration in m/s^2 there, in g here).
    let dir = scratch("ferraris-apply");
    let cal_path = dir.join("cal.json");
    std::fs::write(&cal_path, &out.stdout).unwrap();
    let apply = gyrotest::workspace_bin("gyro-apply");
    let head = testdata("imucal/sessionB_head50.csv");
    let applied = run(
        apply.to_str().unwrap(),
        &["--cal", cal_path.to_str().unwrap(), head.to_str().unwrap()],
        "",
    );
    applied.success();
    let want = std::fs::read_to_string(testdata("imucal/ferraris_example.csv")).unwrap();
    let ours = applied.lines();
    let theirs: Vec<&str> = want.lines().collect();
    assert_eq!(ours.len(), 51);
    assert_eq!(theirs[0], "n_samples,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z");
    for (o, t) in ours[1..].iter().zip(&theirs[1..]) {
        let o: Vec<f64> = o.split(',').map(|x| x.parse().unwrap()).collect();
        let t: Vec<f64> = t.split(',').map(|x| x.parse().unwrap()).collect();
        for i in 1..7 {
            let scale = if i >= 4 { GRAV } else { 1.0 };
            // Values of order 10 (m/s^2) and 0.1 (deg/s): 1e-9 is far above rounding and far
            // below any modelling difference.
            assert!((o[i] * scale - t[i]).abs() < 1e-9, "{o:?} vs {t:?}");
        }
    }
}

#[test]
fn sections_given_as_record_ranges_give_the_same_calibration() {
    // Session A's parts are contiguous runs of records: name them by ranges instead.
    let input = testdata("imucal/sessionA.csv");
    let text = std::fs::read_to_string(&input).unwrap();
    let mut ranges = serde_json::Map::new();
    let mut prev: Option<(String, usize)> = None;
    let lines: Vec<&str> = text.lines().skip(1).collect();
    for (k, l) in lines.iter().enumerate() {
        let part = l.split(',').next().unwrap().to_string();
        match &prev {
            Some((p, _)) if *p == part => {}
            _ => {
                if let Some((p, start)) = prev.take() {
                    ranges.insert(p, serde_json::json!({"start": start, "end": k}));
                }
                prev = Some((part, k));
            }
        }
    }
    let (p, start) = prev.unwrap();
    ranges.insert(p, serde_json::json!({"start": start, "end": lines.len()}));
    assert_eq!(ranges.len(), 9, "{ranges:?}");
    let dir = scratch("ferraris-ranges");
    let sections = dir.join("sections.json");
    std::fs::write(&sections, Value::Object(ranges).to_string()).unwrap();
    let a = run(
        EXE,
        &[
            "known-angle",
            "--sample-rate-hz",
            "204.8",
            input.to_str().unwrap(),
        ],
        "",
    );
    let b = run(
        EXE,
        &[
            "known-angle",
            "--sample-rate-hz",
            "204.8",
            "--sections",
            sections.to_str().unwrap(),
            input.to_str().unwrap(),
        ],
        "",
    );
    let (a, b): (Value, Value) = (
        serde_json::from_str(&a.success().stdout).unwrap(),
        serde_json::from_str(&b.success().stdout).unwrap(),
    );
    for key in ["matrix", "bias", "accel", "g_sensitivity"] {
        assert_eq!(a[key], b[key], "{key}");
    }
}

#[test]
fn a_missing_section_and_bad_flags_are_refused() {
    let no_rot = "part,gx,gy,gz,ax,ay,az\nx_p,0,0,0,9.81,0,0\nx_a,0,0,0,-9.81,0,0\n";
    run(EXE, &["known-angle", "--sample-rate-hz", "100"], no_rot)
        .fails(1, "section y_p has no samples");
    run(EXE, &["known-angle"], no_rot).fails(2, "--sample-rate-hz");
    run(EXE, &["known-angle", "--sample-rate-hz=-5"], no_rot).fails(2, "--sample-rate-hz");
    run(EXE, &["--sections", "x.json"], no_rot).fails(2, "--sections");
    let dir = scratch("ferraris-bad-sections");
    let bad = dir.join("s.json");
    std::fs::write(&bad, r#"{"x_q": {"start": 0, "end": 5}}"#).unwrap();
    run(
        EXE,
        &[
            "known-angle",
            "--sample-rate-hz",
            "100",
            "--sections",
            bad.to_str().unwrap(),
        ],
        no_rot,
    )
    .fails(2, "unknown section \"x_q\"");
}

/// `--ferraris`, the known-angle fit's flag before it was a subcommand, still works for one
/// version, with a warning.
#[test]
fn the_old_ferraris_flag_works_with_a_warning() {
    let input = testdata("imucal/sessionA.csv");
    let args = ["--sample-rate-hz", "204.8", input.to_str().unwrap()];
    let new = run(EXE, &[&["known-angle"][..], &args].concat(), "");
    new.success();
    let old = run(EXE, &[&["--ferraris"][..], &args].concat(), "");
    old.success();
    assert_eq!(old.stdout, new.stdout);
    assert!(
        old.stderr
            .contains("--ferraris is now the subcommand `gyro-fitk known-angle`"),
        "{}",
        old.stderr
    );
}
