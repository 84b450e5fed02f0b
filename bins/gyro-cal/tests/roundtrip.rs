//! Export then import: a calibration comes back in every term the format holds; imu_tk's
//! files of the Xsens MTi's published calibration (testdata/imu_tk_xsens/SOURCES.md: the
//! datasheet's scales, misalignments and nominal offsets) read in and written out again equal
//! those numbers.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{run, scratch};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-cal");

const CAL: &str = r#"{"kind": "gyrocal.gyro.v1",
"matrix": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "bias": [0.31, -0.42, 0.17],
"input_unit": "deg/s", "output_unit": "deg/s",
"accel": {"matrix": [[1.01, 0.0, 0.0], [0.0, 0.985, 0.0], [0.0, 0.0, 1.02]], "bias": [0.012, -0.008, 0.021]},
"temperature": {"t_ref_c": 30.0, "t_min_c": 10.0, "t_max_c": 50.0, "bias_poly": [[0.002, -0.001, 0.0015], [-3e-5, 2e-5, 1e-5]]}}"#;

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap()
}

/// Every number of `want` (a JSON tree) is in `got` at the same place, within `rel`.
fn same_numbers(got: &serde_json::Value, want: &serde_json::Value, rel: f64, at: &str) {
    match (got, want) {
        (_, serde_json::Value::Number(w)) => {
            let (g, w) = (
                got.as_f64().unwrap_or_else(|| panic!("{at}: {got}")),
                w.as_f64().unwrap(),
            );
            assert!(
                (g - w).abs() <= rel * w.abs().max(1e-300),
                "{at}: {g} vs {w}"
            );
        }
        (serde_json::Value::Array(g), serde_json::Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "{at}");
            for (i, (a, b)) in g.iter().zip(w).enumerate() {
                same_numbers(a, b, rel, &format!("{at}[{i}]"));
            }
        }
        (serde_json::Value::Object(g), serde_json::Value::Object(w)) => {
            for (k, b) in w {
                same_numbers(
                    g.get(k).unwrap_or_else(|| panic!("{at}.{k} missing")),
                    b,
                    rel,
                    &format!("{at}.{k}"),
                );
            }
        }
        _ => assert_eq!(got, want, "{at}"),
    }
}

/// The calibration at `path` exported to firmware `to` (over +-300 deg/s) and imported back
/// with the flags `import`, in folder `dir`.
fn export_import(
    dir: &std::path::Path,
    path: &std::path::Path,
    to: &str,
    import: &[&str],
) -> gyrotest::Output {
    let out = run(
        EXE,
        &[
            "export",
            "--to",
            to,
            path.to_str().unwrap(),
            "--range-dps",
            "300",
        ],
        "",
    );
    out.success();
    let params = dir.join(format!("{to}.params"));
    std::fs::write(&params, &out.stdout).unwrap();
    let mut args = vec!["import", "--from", to];
    args.extend_from_slice(import);
    args.push(params.to_str().unwrap());
    let back = run(EXE, &args, "");
    back.success();
    back
}

/// 1e-15: a unit's conversion and its inverse (deg/s to rad/s, g to m/s^2, a scale and its
/// reciprocal) and the shortest decimal of each number, a few ulp in all.
#[test]
fn px4_and_ardupilot_exports_import_back_to_the_same_calibration() {
    let dir = scratch("gyro-cal-roundtrip");
    let path = dir.join("cal.json");
    std::fs::write(&path, CAL).unwrap();
    for to in ["px4", "ardupilot"] {
        let back = export_import(&dir, &path, to, &[]);
        same_numbers(&json(&back.stdout), &json(CAL), 1e-15, to);
    }
}

/// A calibration with a temperature part on both sensors (t_ref away from the middle of the
/// range, which ArduPilot's polynomial is about) and a magnetometer whose correction is
/// symmetric (all the firmwares hold).
const THERMAL_MAG: &str = r#"{"kind": "gyrocal.gyro.v1",
"matrix": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "bias": [0.31, -0.42, 0.17],
"input_unit": "deg/s", "output_unit": "deg/s",
"accel": {"matrix": [[1.01, 0.0, 0.0], [0.0, 0.985, 0.0], [0.0, 0.0, 1.02]], "bias": [0.012, -0.008, 0.021],
  "temperature": {"t_ref_c": 22.0, "t_min_c": 10.0, "t_max_c": 50.0, "bias_poly": [[1e-4, -2e-4, 5e-5], [2e-6, 1e-6, -3e-6], [1e-8, 0, -2e-8]]}},
"temperature": {"t_ref_c": 25.0, "t_min_c": 10.0, "t_max_c": 50.0, "bias_poly": [[0.002, -0.001, 0.0015], [-3e-5, 2e-5, 1e-5]]},
"mag": {"matrix": [[0.95, 0.02, -0.01], [0.02, 1.03, 0.015], [-0.01, 0.015, 0.98]], "bias": [12.5, -7.25, 30.0], "field": 50.0, "input_unit": "uT"}}"#;

/// Each firmware's temperature parameters read back give the same bias at every temperature
/// of the range (to 1e-12 of the largest change: the polynomial is moved to the middle of the
/// range and back, which costs a few ulp of its terms), and the magnetometer's the same
/// correction of every field (1e-12: an inverse and its inverse).
#[test]
fn temperature_and_magnetometer_parameters_import_back_to_the_same_corrections() {
    let dir = scratch("gyro-cal-roundtrip-thermal");
    let path = dir.join("cal.json");
    std::fs::write(&path, THERMAL_MAG).unwrap();
    let cal = json(THERMAL_MAG);
    for (to, field, per_ut) in [("px4", "0.5", 0.01), ("ardupilot", "500", 10.0)] {
        let back = export_import(&dir, &path, to, &["--mag-field", field]);
        let b = json(&back.stdout);
        for (w, g) in [
            (&cal["temperature"], &b["temperature"]),
            (&cal["accel"]["temperature"], &b["accel"]["temperature"]),
        ] {
            let change = |m: &serde_json::Value, t: f64, axis: usize| -> f64 {
                let d = t.clamp(
                    m["t_min_c"].as_f64().unwrap(),
                    m["t_max_c"].as_f64().unwrap(),
                ) - m["t_ref_c"].as_f64().unwrap();
                m["bias_poly"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .enumerate()
                    .map(|(k, c)| c[axis].as_f64().unwrap() * d.powi(k as i32 + 1))
                    .sum()
            };
            let largest = (0..=40)
                .map(|i| change(w, 10.0 + i as f64, 0).abs())
                .fold(0.0, f64::max);
            for i in 0..=40 {
                for axis in 0..3 {
                    let t = 10.0 + i as f64;
                    let (gc, wc) = (change(g, t, axis), change(w, t, axis));
                    assert!(
                        (gc - wc).abs() <= 1e-12 * largest,
                        "{to} {t} C axis {axis}: {gc} vs {wc}"
                    );
                }
            }
        }
        // The magnetometer: the same correction of a raw field, in the firmware's unit.
        let m =
            |v: &serde_json::Value| nalgebra::Matrix3::from_fn(|r, c| v[r][c].as_f64().unwrap());
        let v3 = |v: &serde_json::Value| nalgebra::Vector3::from_fn(|i, _| v[i].as_f64().unwrap());
        let raw = nalgebra::Vector3::new(20.0, -35.0, 41.0);
        let want = m(&cal["mag"]["matrix"]).try_inverse().unwrap()
            * (raw - v3(&cal["mag"]["bias"]))
            * per_ut;
        let got =
            m(&b["mag"]["matrix"]).try_inverse().unwrap() * (raw * per_ut - v3(&b["mag"]["bias"]));
        assert!(
            (got - want).norm() <= 1e-12 * want.norm(),
            "{to}: {got} vs {want}"
        );
    }
}

/// The Xsens MTi's datasheet calibration as imu_tk holds it: T the misalignment, K the
/// reciprocal of the scale (counts per SI unit), B the nominal offsets (counts).
fn xsens_files(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let acc = "1 0 -0.01\n0.01 1 0.01\n0.02 0.01 1\n\n0.0024096385542168677 0 0\n0 0.002421307506053269 0\n0 0 0.0024096385542168677\n\n33123\n33276\n32360\n\n";
    let gyro = "1 -0.01 -0.02\n0 1 0.04\n-0.01 0.01 1\n\n0.00020929259104227711 0 0\n0 0.00021017234131988231 0\n0 0 0.00020981955518254301\n\n32768\n32466\n32485\n\n";
    let (a, g) = (dir.join("acc.calib"), dir.join("gyro.calib"));
    std::fs::write(&a, acc).unwrap();
    std::fs::write(&g, gyro).unwrap();
    (a, g)
}

fn numbers(text: &str) -> Vec<f64> {
    text.split_whitespace()
        .map(|w| w.parse().unwrap())
        .collect()
}

#[test]
fn imu_tks_files_of_the_xsens_calibration_read_in_and_write_out_unchanged() {
    let dir = scratch("gyro-cal-imu-tk");
    let (acc, gyro) = xsens_files(&dir);
    let out = run(
        EXE,
        &[
            "import",
            "--from",
            "imu_tk",
            acc.to_str().unwrap(),
            gyro.to_str().unwrap(),
        ],
        "",
    );
    out.success();
    let cal = dir.join("xsens.json");
    std::fs::write(&cal, &out.stdout).unwrap();
    // The gyro's M is (pi/180) (T K)^-1: its diagonal near the datasheet's counts per rad/s
    // times pi/180 (the misalignments move it by their products, a few 1e-4).
    let v = json(&out.stdout);
    for (i, s) in [4778.0, 4758.0, 4766.0].iter().enumerate() {
        let m = v["matrix"][i][i].as_f64().unwrap();
        let want = s * std::f64::consts::PI / 180.0;
        assert!((m / want - 1.0).abs() < 1e-3, "{m} vs {want}");
    }
    assert_eq!(v["bias"][1].as_f64(), Some(32466.0));
    let back = dir.join("back");
    run(
        EXE,
        &[
            "export",
            "--to",
            "imu_tk",
            cal.to_str().unwrap(),
            "--out-dir",
            back.to_str().unwrap(),
        ],
        "",
    )
    .success();
    for name in ["acc.calib", "gyro.calib"] {
        let want = numbers(&std::fs::read_to_string(dir.join(name)).unwrap());
        let got = numbers(&std::fs::read_to_string(back.join(name)).unwrap());
        assert_eq!(got.len(), 21, "{name}");
        // Two 3x3 inversions and a product: 1e-12 of each number (1e-15 absolute for zeros).
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-12 * w.abs() + 1e-15,
                "{name} number {k}: {g} vs {w}"
            );
        }
    }
    // What is not an imu_tk file is refused, naming it.
    std::fs::write(dir.join("bad.calib"), "1 2 3").unwrap();
    run(
        EXE,
        &[
            "import",
            "--from",
            "imu_tk",
            dir.join("bad.calib").to_str().unwrap(),
        ],
        "",
    )
    .fails(2, "21");
}

/// imucal's calibration of its session B, imported, applied by gyro-apply to the session's
/// first 50 records, gives the records imucal itself calibrated (its regression data,
/// `testdata/imucal`): acceleration in m/s^2 there and in units of imucal's 9.81 here.
#[test]
fn imucal_calibration_imported_corrects_as_imucal_does() {
    let cal = gyrotest::testdata("imucal/sessionB_cal.json");
    let out = run(
        EXE,
        &["import", "--from", "imucal", cal.to_str().unwrap()],
        "",
    );
    out.success();
    let dir = scratch("gyro-cal-imucal");
    let path = dir.join("cal.json");
    std::fs::write(&path, &out.stdout).unwrap();
    let head = gyrotest::testdata("imucal/sessionB_head50.csv");
    let apply = gyrotest::workspace_bin("gyro-apply");
    let applied = run(
        apply.to_str().unwrap(),
        &["--cal", path.to_str().unwrap(), head.to_str().unwrap()],
        "",
    );
    applied.success();
    let want = std::fs::read_to_string(gyrotest::testdata("imucal/ferraris_example.csv")).unwrap();
    let theirs: Vec<&str> = want.lines().collect();
    let ours = applied.lines();
    assert_eq!(ours.len(), theirs.len());
    for (o, t) in ours[1..].iter().zip(&theirs[1..]) {
        let o: Vec<f64> = o.split(',').map(|x| x.parse().unwrap()).collect();
        let t: Vec<f64> = t.split(',').map(|x| x.parse().unwrap()).collect();
        for i in 1..7 {
            let scale = if i >= 4 { 9.81 } else { 1.0 };
            // Values of order 10 (m/s^2) and 0.1 (deg/s): 1e-9 is far above the rounding of
            // the same linear maps and far below any difference of model.
            assert!((o[i] * scale - t[i]).abs() < 1e-9, "{o:?} vs {t:?}");
        }
    }
    // imucal's files before format 2.0 are named as such.
    let legacy = dir.join("legacy.json");
    std::fs::write(&legacy, r#"{"K_a": [[1,0,0],[0,1,0],[0,0,1]]}"#).unwrap();
    run(
        EXE,
        &["import", "--from", "imucal", legacy.to_str().unwrap()],
        "",
    )
    .fails(2, "before format 2.0");
}
