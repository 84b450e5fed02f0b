//! gyro-fitk thermal through the command line: the file it writes, its report, figure and
//! PX4 parameters, and every refusal. The recordings are made here: a ramp at
//! 10 Hz with a known cubic bias and a dither of +-6e-3 deg/s (the noise the bins need).

use gyrotest::{run, scratch};
use serde_json::Value;

const EXE: &str = env!("CARGO_BIN_EXE_gyro-fitk");

/// The bias at `temp` (deg C), about 20 deg C.
fn truth(temp: f64) -> [f64; 3] {
    let d = temp - 20.0;
    [
        0.5 + 0.01 * d - 2e-4 * d * d + 4e-6 * d * d * d,
        -0.3 - 0.02 * d + 3e-4 * d * d - 2e-6 * d * d * d,
        0.2 + 0.015 * d + 1e-4 * d * d + 3e-6 * d * d * d,
    ]
}

/// `minutes` of a ramp from `from` to `to` deg C at 10 Hz, as CSV with `temp`.
fn ramp(minutes: f64, from: f64, to: f64) -> String {
    let mut s = String::from("t,gx,gy,gz,temp\n");
    let n = (minutes * 600.0) as usize;
    for i in 0..n {
        let temp = from + (to - from) * i as f64 / n as f64;
        let dither = 1e-3 * (((i * 7919) % 13) as f64 - 6.0);
        let b = truth(temp);
        s += &format!(
            "{},{},{},{},{:.3}\n",
            i as f64 / 10.0,
            b[0] + dither,
            b[1] - dither,
            b[2] + dither,
            temp
        );
    }
    s
}

#[test]
fn a_ramp_gives_the_file_report_figure_and_px4_parameters() {
    let dir = scratch("fitk-thermal");
    let (md, svg, px4) = (dir.join("t.md"), dir.join("t.svg"), dir.join("px4.txt"));
    let out = run(
        EXE,
        &[
            "thermal",
            "--t-ref-c",
            "20",
            "--report",
            md.to_str().unwrap(),
            "--plot",
            svg.to_str().unwrap(),
            "--px4-params",
            px4.to_str().unwrap(),
        ],
        &ramp(120.0, -10.0, 50.0),
    );
    out.success();
    let cal: Value = serde_json::from_str(&out.stdout).unwrap();
    // The identity in deg/s without --cal, the bias at 20 deg C, the cubic's terms: the
    // dither's mean over a bin is a few 1e-5, so the bias within 1e-4 and the terms within
    // 2 % (the cubic term is the least determined).
    assert_eq!(cal["input_unit"], "deg/s");
    assert_eq!(cal["matrix"][0][0], 1.0);
    for k in 0..3 {
        let b = cal["bias"][k].as_f64().unwrap();
        assert!((b - truth(20.0)[k]).abs() < 1e-4, "bias {k}: {b}");
    }
    let t = &cal["temperature"];
    assert_eq!(t["t_ref_c"], 20.0);
    assert_eq!(t["bias_poly"].as_array().unwrap().len(), 3);
    let c3 = t["bias_poly"][2][0].as_f64().unwrap();
    assert!((c3 / 4e-6 - 1.0).abs() < 0.02, "cubic term {c3}");
    assert!(t["t_min_c"].as_f64().unwrap() < -9.0 && t["t_max_c"].as_f64().unwrap() > 49.0);
    assert!(cal["thermal"]["bias_poly_std_err"][2][0].as_f64().unwrap() > 0.0);
    let report = std::fs::read_to_string(&md).unwrap();
    assert!(
        report.contains("| c3 |") && report.contains("+-"),
        "{report}"
    );
    assert!(
        std::fs::read_to_string(&svg)
            .unwrap()
            .contains("bias against temperature")
    );
    let params = std::fs::read_to_string(&px4).unwrap();
    assert!(params.contains("param set TC_G0_TREF 20\n"), "{params}");
    assert_eq!(params.matches("param set TC_G0_X").count(), 12);
}

#[test]
fn with_cal_the_matrix_and_the_other_parts_are_kept() {
    let dir = scratch("fitk-thermal-cal");
    let base = dir.join("base.json");
    std::fs::write(
        &base,
        r#"{"kind":"gyrocal.gyro.v1","matrix":[[2,0,0],[0,2,0],[0,0,2]],"bias":[9,9,9],"input_unit":"deg/s","output_unit":"deg/s","mag":{"matrix":[[1,0,0],[0,1,0],[0,0,1]],"bias":[1,2,3],"field":50}}"#,
    )
    .unwrap();
    let out = run(
        EXE,
        &["thermal", "--cal", base.to_str().unwrap()],
        &ramp(120.0, -10.0, 50.0),
    );
    out.success();
    let cal: Value = serde_json::from_str(&out.stdout).unwrap();
    assert_eq!(cal["matrix"][1][1], 2.0);
    assert_eq!(cal["mag"]["field"], 50.0);
    assert_ne!(cal["bias"][0], 9.0);
    // A file in another unit than --gyro-unit says.
    run(
        EXE,
        &[
            "thermal",
            "--cal",
            base.to_str().unwrap(),
            "--gyro-unit",
            "counts",
        ],
        "",
    )
    .fails(2, "input_unit");
}

#[test]
fn refusals_name_what_is_missing() {
    // No temp column: the contract's missing-column error.
    run(EXE, &["thermal"], "t,gx,gy,gz\n0,1,2,3\n").fails(1, "column \"temp\"");
    // A span too narrow for the degree.
    run(EXE, &["thermal"], &ramp(60.0, 20.0, 30.0)).fails(1, "at least 15 deg C");
    run(EXE, &["thermal", "--degree", "1"], &ramp(60.0, 20.0, 30.0)).success();
    // Too few samples a bin: 40 deg C in a minute.
    run(EXE, &["thermal"], &ramp(1.0, 0.0, 40.0)).fails(1, "temperature bins");
    // Not at rest.
    let mut moving = ramp(60.0, 0.0, 40.0);
    moving.push_str("3600.0,25,0,0,40\n");
    run(EXE, &["thermal"], &moving).fails(1, "--max-rate-dps");
    // A bad number names its line and column.
    let mut bad = ramp(60.0, 0.0, 40.0);
    bad.push_str("3600.0,0,0,0,hot\n");
    run(EXE, &["thermal"], &bad).fails(1, ":36002: column \"temp\"");
    // PX4 wants deg/s or rad/s, and at most a cubic: usage errors, before any reading.
    run(
        EXE,
        &[
            "thermal",
            "--gyro-unit",
            "counts",
            "--px4-params",
            "/dev/null",
        ],
        "",
    )
    .fails(2, "rad/s");
    run(
        EXE,
        &["thermal", "--degree", "4", "--px4-params", "/dev/null"],
        &ramp(120.0, -10.0, 50.0),
    )
    .fails(2, "third power");
    run(EXE, &["thermal", "--degree", "7"], "").fails(2, "--degree");
    run(EXE, &["--degree", "2"], "").fails(2, "--degree");
    // A calibration file is not a record stream; --output is not a flag here.
    run(EXE, &["thermal", "--output", "csv"], "").fails(2, "--output");
}

/// The accelerometer rides along in the gyro's recording: a dead axis of it (every reading
/// 0) is said on stderr and left out, and the gyro's fit, file and PX4 gyro parameters stand.
#[test]
fn a_dead_accelerometer_axis_leaves_the_gyros_thermal_fit_standing() {
    let dir = scratch("fitk-thermal-dead-accel");
    let px4 = dir.join("px4.txt");
    let mut text = String::new();
    for (i, line) in ramp(120.0, -10.0, 50.0).lines().enumerate() {
        if i == 0 {
            text += "t,gx,gy,gz,temp,ax,ay,az\n";
        } else {
            let dither = 1e-3 * (((i * 104729) % 11) as f64 - 5.0);
            text += &format!("{line},0,{},{}\n", 0.01 + dither, 1.0 - dither);
        }
    }
    let out = run(
        EXE,
        &["thermal", "--px4-params", px4.to_str().unwrap()],
        &text,
    );
    out.success();
    assert!(
        out.stderr.contains("ax ay az are left out") && out.stderr.contains("accelerometer axis x"),
        "{}",
        out.stderr
    );
    let cal: Value = serde_json::from_str(&out.stdout).unwrap();
    assert!(cal.get("accel").is_none());
    assert_eq!(cal["temperature"]["bias_poly"].as_array().unwrap().len(), 3);
    let params = std::fs::read_to_string(&px4).unwrap();
    assert_eq!(params.matches("param set TC_G0_X").count(), 12);
    assert_eq!(params.matches("param set TC_A0_").count(), 0);
}
