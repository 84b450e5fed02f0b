//! `gyro-cal export --to kalibr|openvins` against what the estimators do with the files.
//!
//! OpenVINS's correction is written here from its documented model (rpng/open_vins,
//! docs/propagation-analytical.dox, and the loader in ov_msckf's VioManagerOptions.h): it
//! reads Tw, R_IMUtoGYRO, Ta, R_IMUtoACC and Tg, forms `Dw = Tw^-1`, `Da = Ta^-1`,
//! `R_GYROtoIMU = R_IMUtoGYRO^T`, keeps only the lower triangle of Dw and Da in its `kalibr`
//! model, and corrects `a = R_ACCtoIMU Da (a_m - b_a)`, `w = R_GYROtoIMU Dw (w_m - b_g - Tg a)`
//! in rad/s and m/s^2. gyrocal's corrected samples come from gyro-apply.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{Table, num, run, scratch, shell};
use nalgebra::{Matrix3, Vector3};
use yaml_rust2::{Yaml, YamlLoader};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-cal");
const G: f64 = 9.80665;
const DEG: f64 = std::f64::consts::PI / 180.0;

/// A calibration with every term OpenVINS holds: a full gyro matrix (scale errors of a few
/// per mille, misalignments of a few mrad, a small rotation), a full accelerometer matrix,
/// a g-sensitivity, in deg/s and g.
const CAL: &str = r#"{"kind": "gyrocal.gyro.v1",
"matrix": [[1.002, 0.0015, -0.0008], [0.0011, 0.9985, 0.0021], [-0.0006, 0.0009, 1.0012]],
"bias": [0.31, -0.42, 0.17], "input_unit": "deg/s", "output_unit": "deg/s",
"accel": {"matrix": [[1.01, 0.004, -0.002], [-0.003, 0.985, 0.003], [0.001, -0.002, 1.02]], "bias": [0.012, -0.008, 0.021]},
"g_sensitivity": [[0.01, -0.004, 0.002], [0.003, 0.008, -0.001], [-0.002, 0.001, 0.012]]}"#;

/// A noise report as gyro-allan --accel writes it, in deg/s and g.
fn noise_report() -> String {
    let gyro = r#"{"angle_random_walk_per_rt_hz": 0.005, "bias_instability": 0.001, "bias_instability_tau_s": 80.0, "rate_random_walk_per_rt_s": 2e-5, "quantisation_s": null, "allan_minimum": 0.0007, "zero_bias_stability": 0.05}"#;
    let accel = r#"{"velocity_random_walk_per_rt_hz": 1e-4, "bias_instability": 1.6e-4, "bias_instability_tau_s": 2.0, "acceleration_random_walk_per_rt_s": 1e-4, "zero_bias_stability": 1e-3, "noise_density_m_s2_per_rt_hz": 0.000980665, "random_walk_m_s3_per_rt_hz": 0.000980665, "bias_instability_mg": 0.16}"#;
    format!(
        r#"{{"kind": "gyrocal.noise.v1", "source": "rest.csv", "samples": 120000, "tau0_s": 0.005, "unit": "deg/s",
"axes": {{"gx": {gyro}, "gy": {gyro}, "gz": {gyro}}}, "kalman_r": [0.0025, 0.0025, 0.0025], "method": "test",
"accel": {{"unit": "g", "ax": {accel}, "ay": {accel}, "az": {accel}}}}}"#
    )
}

/// `export --to TO --noise NOISE CAL`, which must succeed.
fn export(cal: &std::path::Path, to: &str, noise: &std::path::Path) -> gyrotest::Output {
    let out = run(
        EXE,
        &[
            "export",
            "--to",
            to,
            "--noise",
            noise.to_str().unwrap(),
            cal.to_str().unwrap(),
        ],
        "",
    );
    out.success();
    out
}

fn yaml(text: &str) -> Yaml {
    let body = text.strip_prefix("%YAML:1.0").unwrap();
    YamlLoader::load_from_str(body).unwrap().remove(0)
}

fn matrix(y: &Yaml) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| y[r][c].as_f64().unwrap())
}

/// Raw samples `t gx gy gz ax ay az` over +-300 deg/s and +-1.5 g, by a fixed generator.
fn raw_csv() -> String {
    let mut s = String::from("t,gx,gy,gz,ax,ay,az\n");
    let mut seed = 5u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    for k in 0..200 {
        let v: Vec<f64> = (0..6)
            .map(|i| rnd() * if i < 3 { 300.0 } else { 1.5 })
            .collect();
        s += &format!(
            "{},{},{},{},{},{},{}\n",
            k as f64 * 0.005,
            v[0],
            v[1],
            v[2],
            v[3],
            v[4],
            v[5]
        );
    }
    s
}

#[test]
fn openvins_intrinsics_correct_as_gyrocal_does_to_a_part_in_a_million() {
    let dir = scratch("gyro-cal-openvins");
    let d = dir.display();
    std::fs::write(dir.join("cal.json"), CAL).unwrap();
    std::fs::write(dir.join("noise.json"), noise_report()).unwrap();
    std::fs::write(dir.join("raw.csv"), raw_csv()).unwrap();
    shell(&format!(
        "gyro-apply --cal {d}/cal.json {d}/raw.csv > {d}/corrected.csv"
    ))
    .success();
    let cal = dir.join("cal.json");
    let noise = dir.join("noise.json");
    let out = run(
        EXE,
        &[
            "export",
            "--to",
            "openvins",
            "--noise",
            noise.to_str().unwrap(),
            "--rostopic",
            "/mavros/imu/data_raw",
            cal.to_str().unwrap(),
        ],
        "",
    );
    out.success();
    assert!(
        out.stderr.contains("estimates the gyro bias"),
        "{}",
        out.stderr
    );
    let y = yaml(&out.stdout);
    let imu = &y["imu0"];
    assert_eq!(imu["model"].as_str(), Some("kalibr"));
    assert_eq!(imu["rostopic"].as_str(), Some("/mavros/imu/data_raw"));
    assert_eq!(imu["update_rate"].as_f64(), Some(200.0));
    // The noise in Kalibr's units: deg to rad for the gyro; the accelerometer's SI figures.
    let gn = imu["gyroscope_noise_density"].as_f64().unwrap();
    assert!((gn - 0.005 * DEG).abs() < 1e-15, "{gn}");
    assert!((imu["accelerometer_random_walk"].as_f64().unwrap() - 0.000980665).abs() < 1e-15);
    let (tw, rg, ta, ra, tg) = (
        matrix(&imu["Tw"]),
        matrix(&imu["R_IMUtoGYRO"]),
        matrix(&imu["Ta"]),
        matrix(&imu["R_IMUtoACC"]),
        matrix(&imu["Tg"]),
    );
    for r in [rg, ra] {
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }
    // The kalibr model keeps the lower triangle of Dw and Da only.
    let lower = |m: Matrix3<f64>| m.lower_triangle();
    let (dw, da) = (
        lower(tw.try_inverse().unwrap()),
        lower(ta.try_inverse().unwrap()),
    );
    let cal: serde_json::Value = serde_json::from_str(CAL).unwrap();
    let v3 = |v: &serde_json::Value| Vector3::from_fn(|i, _| v[i].as_f64().unwrap());
    let (b_g, b_a) = (v3(&cal["bias"]) * DEG, v3(&cal["accel"]["bias"]) * G);
    let raw = Table::parse(&raw_csv());
    let corrected = Table::parse(&std::fs::read_to_string(dir.join("corrected.csv")).unwrap());
    let mut worst: f64 = 0.0;
    for (r, c) in raw.rows.iter().zip(&corrected.rows) {
        let w_m = Vector3::from_fn(|i, _| num(&r[1 + i]) * DEG);
        let a_m = Vector3::from_fn(|i, _| num(&r[4 + i]) * G);
        let a = ra.transpose() * da * (a_m - b_a);
        let w = rg.transpose() * dw * (w_m - b_g - tg * a);
        let want_w = Vector3::from_fn(|i, _| num(&c[1 + i]) * DEG);
        let want_a = Vector3::from_fn(|i, _| num(&c[4 + i]) * G);
        worst = worst
            .max((w - want_w).norm() / want_w.norm())
            .max((a - want_a).norm() / want_a.norm());
    }
    // Both are the same linear maps in double precision; 1e-6 is the issue's bound, and the
    // difference is rounding of a few ulps.
    assert!(worst < 1e-6, "largest relative difference {worst:e}");
}

#[test]
fn openvins_file_read_back_equals_the_calibration_in_every_term_it_holds() {
    let dir = scratch("gyro-cal-openvins-back");
    std::fs::write(dir.join("cal.json"), CAL).unwrap();
    std::fs::write(dir.join("noise.json"), noise_report()).unwrap();
    let out = export(&dir.join("cal.json"), "openvins", &dir.join("noise.json"));
    std::fs::write(dir.join("chain.yaml"), &out.stdout).unwrap();
    let chain = dir.join("chain.yaml");
    let back = run(
        EXE,
        &["import", "--from", "openvins", chain.to_str().unwrap()],
        "",
    );
    back.success();
    let b: serde_json::Value = serde_json::from_str(&back.stdout).unwrap();
    let a: serde_json::Value = serde_json::from_str(CAL).unwrap();
    let m = |v: &serde_json::Value| Matrix3::from_fn(|r, c| v[r][c].as_f64().unwrap());
    // The import reads rad/s: its matrix is the file's times pi/180, its g-sensitivity times
    // pi/180; the biases are OpenVINS's state and come back as zero.
    assert_eq!(b["input_unit"], "rad/s");
    assert!((m(&b["matrix"]) - m(&a["matrix"]) * DEG).norm() < 1e-15);
    assert!((m(&b["accel"]["matrix"]) - m(&a["accel"]["matrix"])).norm() < 1e-14);
    assert!((m(&b["g_sensitivity"]) - m(&a["g_sensitivity"]) * DEG).norm() < 1e-15);
}

#[test]
fn kalibr_yaml_has_the_four_noise_keys_and_says_it_holds_no_calibration() {
    let dir = scratch("gyro-cal-kalibr");
    std::fs::write(dir.join("cal.json"), CAL).unwrap();
    std::fs::write(dir.join("noise.json"), noise_report()).unwrap();
    let (cal, noise) = (dir.join("cal.json"), dir.join("noise.json"));
    let args = [
        "export",
        "--to",
        "kalibr",
        "--noise",
        noise.to_str().unwrap(),
        cal.to_str().unwrap(),
    ];
    let out = run(EXE, &args, "");
    out.success();
    let y = YamlLoader::load_from_str(&out.stdout).unwrap().remove(0);
    for key in [
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "accelerometer_noise_density",
        "accelerometer_random_walk",
        "update_rate",
    ] {
        assert!(
            y[key].as_f64().is_some_and(|v| v > 0.0),
            "{key}: {}",
            out.stdout
        );
    }
    assert_eq!(y["rostopic"].as_str(), Some("/imu0"));
    // rate random walk 2e-5 deg/s/sqrt(s) in rad/s^2/sqrt(Hz).
    let k = y["gyroscope_random_walk"].as_f64().unwrap();
    assert!((k - 2e-5 * DEG).abs() < 1e-18, "{k}");
    assert!(
        out.stderr.contains("holds only the noise"),
        "{}",
        out.stderr
    );
    // A report of a recording in counts, or without the accelerometer, is refused.
    let counts = noise_report().replace(r#""unit": "deg/s""#, r#""unit": "counts""#);
    std::fs::write(&noise, counts).unwrap();
    run(EXE, &args, "").fails(2, "analyse the corrected recording");
    let report = noise_report();
    let gyro_only = &report[..report.find(",\n\"accel\"").unwrap()];
    std::fs::write(&noise, format!("{gyro_only}}}")).unwrap();
    run(EXE, &args, "").fails(2, "gyro-allan --accel");
    // A topic that is no ROS name cannot reach the YAML.
    std::fs::write(&noise, noise_report()).unwrap();
    let mut bad = args.to_vec();
    bad.extend(["--rostopic", "/imu\n  Tw: x"]);
    run(EXE, &bad, "").fails(2, "not a ROS topic name");
}

/// Files from elsewhere are checked before they are believed: nesting past the parsers'
/// limits, a matrix of the wrong shape, a file far larger than any the tools write, and a
/// number that is not finite are each refused (exit 2) naming the file.
#[test]
fn hostile_openvins_and_imucal_files_are_refused_by_name() {
    let dir = scratch("gyro-cal-hostile-import");
    let cases: [(&str, &str, String, &str); 5] = [
        (
            "openvins",
            "deep.yaml",
            format!("imu0:\n  Tw: {}", "[".repeat(100_000)),
            "not YAML",
        ),
        (
            "openvins",
            "shape.yaml",
            "imu0:\n  Tw: [[1, 0], [0, 1]]\n".into(),
            "imu0.Tw: not a 3 x 3",
        ),
        (
            "openvins",
            "big.yaml",
            format!("imu0:\n  c: \"{}\"\n", "x".repeat(2 << 20)),
            "larger than 1 MiB",
        ),
        (
            "imucal",
            "deep.json",
            format!("{{\"K_a\": {}", "[".repeat(100_000)),
            "not valid JSON",
        ),
        (
            "imucal",
            "inf.json",
            std::fs::read_to_string(gyrotest::testdata("imucal/sessionB_cal.json"))
                .unwrap()
                .replacen("0.9967458650887003", "\"x\"", 1),
            "K_a: not 3 x 3 finite numbers",
        ),
    ];
    for (from, name, text, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let out = run(EXE, &["import", "--from", from, path.to_str().unwrap()], "");
        out.fails(2, needle);
        assert!(out.stderr.contains(name), "{}", out.stderr);
    }
}

/// Kalibr reads its IMU file with PyYAML. `testdata/kalibr/pyyaml_reference.json` is what
/// PyYAML 6.0.3 read from `imu.yaml` (`make_reference.py`): gyro-cal still writes that file
/// byte for byte from the same report, so PyYAML reads the four noise terms, `update_rate` as
/// floats and `rostopic` as a string, with exactly the values written.
#[test]
fn kalibr_yaml_reads_in_pyyaml_as_kalibr_reads_it() {
    let out = export(
        &gyrotest::testdata("cal/identity.json"),
        "kalibr",
        &gyrotest::testdata("kalibr/noise.json"),
    );
    let committed = std::fs::read_to_string(gyrotest::testdata("kalibr/imu.yaml")).unwrap();
    assert_eq!(out.stdout, committed);
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(gyrotest::testdata("kalibr/pyyaml_reference.json")).unwrap(),
    )
    .unwrap();
    let ours = YamlLoader::load_from_str(&out.stdout).unwrap().remove(0);
    let keys = reference["keys"].as_object().unwrap();
    assert_eq!(keys.len(), 6, "{keys:?}");
    for (k, v) in keys {
        match v[0].as_str().unwrap() {
            "float" => assert_eq!(ours[k.as_str()].as_f64(), v[1].as_f64(), "{k}"),
            "str" => assert_eq!(ours[k.as_str()].as_str(), v[1].as_str(), "{k}"),
            t => panic!("{k}: PyYAML read a {t}"),
        }
    }
}
