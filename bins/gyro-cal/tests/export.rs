//! `gyro-cal export` against each firmware's own correction, written here from its source
//! (PX4-Autopilot's src/lib/sensor_calibration: gyro `data - thermal_offset - offset`,
//! accelerometer `(data - thermal_offset - offset) .* scale`; ArduPilot's AP_InertialSensor:
//! gyro `data - INS_GYROFFS`, accelerometer `(data - INS_ACCOFFS) .* INS_ACCSCAL`), in SI
//! units. gyrocal's corrected samples come from gyro-apply on the same raw samples.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]
#![allow(clippy::needless_range_loop)]

use std::collections::HashMap;

use gyrotest::{Table, num, run, scratch, shell};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-cal");
const G: f64 = 9.80665;
const DEG: f64 = std::f64::consts::PI / 180.0;

/// A calibration in deg/s and g: gyro M and w_0, accelerometer A and a_0, and a gyro
/// temperature part; `full` adds the scale errors and misalignments no firmware holds.
fn calibration(full: bool) -> String {
    let (m, a) = if full {
        (
            "[[1.002, 0.0015, -0.0008], [0.0011, 0.9985, 0.0021], [-0.0006, 0.0009, 1.0012]]",
            "[[1.01, 0.004, -0.002], [0.0, 0.985, 0.003], [0.0, 0.0, 1.02]]",
        )
    } else {
        (
            "[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            "[[1.01, 0.0, 0.0], [0.0, 0.985, 0.0], [0.0, 0.0, 1.02]]",
        )
    };
    format!(
        r#"{{"kind": "gyrocal.gyro.v1", "matrix": {m}, "bias": [0.31, -0.42, 0.17],
"input_unit": "deg/s", "output_unit": "deg/s",
"accel": {{"matrix": {a}, "bias": [0.012, -0.008, 0.021]}},
"temperature": {{"t_ref_c": 25.0, "t_min_c": 10.0, "t_max_c": 50.0, "bias_poly": [[0.002, -0.001, 0.0015], [-3e-5, 2e-5, 1e-5]]}}}}"#
    )
}

fn params(text: &str) -> HashMap<String, f64> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let f: Vec<&str> = l
                .split(['\t', ',', ' '])
                .filter(|s| !s.is_empty())
                .collect();
            match f.as_slice() {
                ["param", "set", n, v] | [_, _, n, v, _] | [n, v] => {
                    Some((n.to_string(), v.parse().ok()?))
                }
                _ => None,
            }
        })
        .collect()
}

/// Raw samples (`t gx gy gz ax ay az temp`, deg/s and g) of every corner of the calibrated
/// box (rates +-range on each axis, specific force +-1 g on each) and 200 points inside it,
/// made from the truth through the calibration's own model, with temperatures over its range.
fn raw_samples(
    m: [[f64; 3]; 3],
    w0: [f64; 3],
    a: [[f64; 3]; 3],
    a0: [f64; 3],
    range: f64,
) -> (String, Vec<[f64; 3]>) {
    let mut csv = String::from("t,gx,gy,gz,ax,ay,az,temp\n");
    let mut truth = Vec::new();
    let mut seed = 9u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    for k in 0..264 {
        let u: [f64; 3] = if k < 8 {
            [0, 1, 2].map(|i| if k >> i & 1 == 1 { 1.0 } else { -1.0 })
        } else if k < 64 {
            let c = (k - 8) % 8;
            [0, 1, 2].map(|i| if c >> i & 1 == 1 { 1.0 } else { -1.0 })
        } else {
            [rnd(), rnd(), rnd()]
        };
        let w = u.map(|x| x * range);
        let f = if k < 8 { u } else { [rnd(), rnd(), rnd()] };
        let temp = 30.0 + 20.0 * rnd();
        let raw_g = [0, 1, 2].map(|r| (0..3).map(|c| m[r][c] * w[c]).sum::<f64>() + w0[r]);
        let raw_a = [0, 1, 2].map(|r| (0..3).map(|c| a[r][c] * f[c]).sum::<f64>() + a0[r]);
        csv.push_str(&format!(
            "{k},{},{},{},{},{},{},{temp}\n",
            raw_g[0], raw_g[1], raw_g[2], raw_a[0], raw_a[1], raw_a[2]
        ));
        truth.push(w);
    }
    (csv, truth)
}

struct Case {
    raw: Vec<[f64; 8]>,
    corrected: Vec<[f64; 8]>,
    params: HashMap<String, f64>,
    stderr: String,
}

fn case(full: bool, to: &str, extra: &[&str]) -> Case {
    let dir = scratch(&format!("gyro-cal-export-{to}-{full}"));
    std::fs::write(dir.join("cal.json"), calibration(full)).unwrap();
    let cal: serde_json::Value = serde_json::from_str(&calibration(full)).unwrap();
    let mat = |v: &serde_json::Value| -> [[f64; 3]; 3] {
        [0, 1, 2].map(|r| [0, 1, 2].map(|c| v[r][c].as_f64().unwrap()))
    };
    let vec3 = |v: &serde_json::Value| -> [f64; 3] { [0, 1, 2].map(|i| v[i].as_f64().unwrap()) };
    let (csv, _) = raw_samples(
        mat(&cal["matrix"]),
        vec3(&cal["bias"]),
        mat(&cal["accel"]["matrix"]),
        vec3(&cal["accel"]["bias"]),
        300.0,
    );
    std::fs::write(dir.join("raw.csv"), csv).unwrap();
    let d = dir.display();
    let out = shell(&format!(
        "gyro-apply --cal {d}/cal.json {d}/raw.csv > {d}/corrected.csv"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let cal_path = dir.join("cal.json");
    let mut args = vec![
        "export",
        "--to",
        to,
        cal_path.to_str().unwrap(),
        "--range-dps",
        "300",
    ];
    args.extend_from_slice(extra);
    let out = run(EXE, &args, "");
    out.success();
    let rows = |path: &std::path::Path| -> Vec<[f64; 8]> {
        Table::parse(&std::fs::read_to_string(path).unwrap())
            .rows
            .iter()
            .map(|r| [0, 1, 2, 3, 4, 5, 6, 7].map(|i| num(&r[i])))
            .collect()
    };
    Case {
        raw: rows(&dir.join("raw.csv")),
        corrected: rows(&dir.join("corrected.csv")),
        params: params(&out.stdout),
        stderr: out.stderr,
    }
}

/// The firmware's corrected gyro (deg/s) and accelerometer (g) of one raw sample.
fn firmware(c: &Case, to: &str, s: &[f64; 8]) -> ([f64; 3], [f64; 3]) {
    let p = |n: &str| *c.params.get(n).unwrap_or_else(|| panic!("{n} missing"));
    let axes = ["X", "Y", "Z"];
    let mut gyro = [0.0; 3];
    let mut accel = [0.0; 3];
    for i in 0..3 {
        let (goff, aoff, ascale) = match to {
            "px4" => (
                format!("CAL_GYRO0_{}OFF", axes[i]),
                format!("CAL_ACC0_{}OFF", axes[i]),
                format!("CAL_ACC0_{}SCALE", axes[i]),
            ),
            _ => (
                format!("INS_GYROFFS_{}", axes[i]),
                format!("INS_ACCOFFS_{}", axes[i]),
                format!("INS_ACCSCAL_{}", axes[i]),
            ),
        };
        let thermal = if to == "px4" {
            let dt = s[7].clamp(p("TC_G0_TMIN"), p("TC_G0_TMAX")) - p("TC_G0_TREF");
            (0..4)
                .map(|k| p(&format!("TC_G0_X{k}_{i}")) * dt.powi(k))
                .sum()
        } else {
            // ArduPilot's TCal::correct_sensor: P(T - tmid) - P(T_cal - tmid), both clamped,
            // P's coefficients stored times 1e6.
            let (lo, hi) = (p("INS_TCAL1_TMIN"), p("INS_TCAL1_TMAX"));
            let tmid = (lo + hi) / 2.0;
            let poly = |x: f64| -> f64 {
                (1..4)
                    .map(|j| p(&format!("INS_TCAL1_GYR{j}_{}", axes[i])) * 1e-6 * x.powi(j))
                    .sum()
            };
            poly(s[7].clamp(lo, hi) - tmid) - poly(p("INS_GYR1_CALTEMP").clamp(lo, hi) - tmid)
        };
        gyro[i] = (s[1 + i] * DEG - thermal - p(&goff)) / DEG;
        accel[i] = (s[4 + i] * G - p(&aoff)) * p(&ascale) / G;
    }
    (gyro, accel)
}

/// Where the format holds every term (no misalignment, no gyro scale error), the firmware's
/// correction is gyrocal's to 1e-6 relative (the issue's figure), with the temperature part
/// (PX4's TC_G0, ArduPilot's INS_TCAL1 about the middle of its range, not the file's 25 deg C).
#[test]
fn px4_and_ardupilot_parameters_correct_as_gyrocal_does_where_they_hold_every_term() {
    for to in ["px4", "ardupilot"] {
        let c = case(false, to, &[]);
        for (s, want) in c.raw.iter().zip(&c.corrected) {
            let (g, a) = firmware(&c, to, s);
            for i in 0..3 {
                let w = want[1 + i];
                assert!(
                    (g[i] - w).abs() <= 1e-6 * w.abs().max(1.0),
                    "{to} gyro {i}: {} vs {w}",
                    g[i]
                );
                assert!(
                    (a[i] - want[4 + i]).abs() <= 1e-6 * want[4 + i].abs().max(1.0),
                    "{to} accel {i}"
                );
            }
        }
        assert!(
            c.stderr.contains("0.0000, 0.0000, 0.0000 deg/s"),
            "{}",
            c.stderr
        );
    }
}

/// The parsed figures of the loss note: the gyro's (deg/s) and the accelerometer's (mg).
fn stated(stderr: &str, what: &str) -> [f64; 3] {
    let line = stderr.lines().find(|l| l.contains(what)).unwrap();
    let tail = line.split("up to ").nth(1).unwrap();
    let nums: Vec<f64> = tail
        .split([',', ' '])
        .filter_map(|s| s.parse().ok())
        .take(3)
        .collect();
    [nums[0], nums[1], nums[2]]
}

/// With misalignments and scale errors that no firmware holds, the largest difference
/// between the firmware's correction and gyrocal's over the box equals the note's figure
/// within 5 % (the box's corners are among the samples, where the largest lies).
#[test]
fn what_a_format_cannot_hold_is_stated_as_the_error_it_leaves() {
    for to in ["px4", "ardupilot"] {
        let c = case(true, to, &[]);
        let mut worst_g = [0.0f64; 3];
        let mut worst_a = [0.0f64; 3];
        for (s, want) in c.raw.iter().zip(&c.corrected) {
            let (g, a) = firmware(&c, to, s);
            for i in 0..3 {
                let w = want[1 + i];
                worst_g[i] = worst_g[i].max((g[i] - w).abs());
                worst_a[i] = worst_a[i].max((a[i] - want[4 + i]).abs() * 1e3);
            }
        }
        let (sg, sa) = (
            stated(&c.stderr, "gyro scale"),
            stated(&c.stderr, "accelerometer misalignment"),
        );
        for i in 0..3 {
            assert!(
                (worst_g[i] - sg[i]).abs() <= 0.05 * sg[i],
                "{to} gyro {i}: {} actual, {} stated",
                worst_g[i],
                sg[i]
            );
            assert!(
                (worst_a[i] - sa[i]).abs() <= 0.05 * sa[i].max(1e-3),
                "{to} accel {i}: {} actual, {} stated",
                worst_a[i],
                sa[i]
            );
        }
    }
}

#[test]
fn a_calibration_in_counts_needs_the_drivers_conversion() {
    let dir = scratch("gyro-cal-counts");
    let text =
        calibration(false).replace("\"input_unit\": \"deg/s\"", "\"input_unit\": \"counts\"");
    std::fs::write(dir.join("cal.json"), text).unwrap();
    let p = dir.join("cal.json");
    run(
        EXE,
        &[
            "export",
            "--to",
            "px4",
            p.to_str().unwrap(),
            "--range-dps",
            "300",
        ],
        "",
    )
    .fails(2, "--sensor-scale");
    let out = run(
        EXE,
        &[
            "export",
            "--to",
            "px4",
            p.to_str().unwrap(),
            "--range-dps",
            "300",
            "--sensor-scale",
            "0.001",
            "--nsh",
        ],
        "",
    );
    out.success();
    // 0.31 counts at 0.001 rad/s a count.
    assert!(
        out.stdout.contains("param set CAL_GYRO0_XOFF 0.00031"),
        "{}",
        out.stdout
    );
    assert!(out.stderr.contains("--sensor-scale 0.001"));
}

/// An invertible matrix with zeros on its diagonal (two axes swapped) has no per-axis scale:
/// every format refuses it by name rather than write infinity; a file whose plateaus are all
/// at rest states no calibrated range.
#[test]
fn matrices_no_format_can_hold_are_refused_and_a_range_of_zero_is_none() {
    let dir = scratch("gyro-cal-degenerate");
    let swapped = calibration(false).replace(
        "[[1.01, 0.0, 0.0], [0.0, 0.985, 0.0], [0.0, 0.0, 1.02]]",
        "[[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]",
    );
    assert!(swapped.contains("[[0.0, 1.0, 0.0]"));
    let p = dir.join("swapped.json");
    std::fs::write(&p, &swapped).unwrap();
    let p = p.to_str().unwrap();
    run(EXE, &["export", "--to", "px4", p, "--range-dps", "300"], "").fails(2, "CAL_ACC0_XSCALE");
    run(
        EXE,
        &["export", "--to", "ardupilot", p, "--range-dps", "300"],
        "",
    )
    .fails(2, "INS_ACCSCAL_X");
    let out = dir.join("imu_tk");
    run(
        EXE,
        &[
            "export",
            "--to",
            "imu_tk",
            p,
            "--out-dir",
            out.to_str().unwrap(),
        ],
        "",
    )
    .fails(2, "zero on its diagonal");
    assert!(
        !out.join("acc.calib").exists() && !out.join("gyro.calib").exists(),
        "nothing half-written"
    );
    let at_rest = calibration(false).replace(
        "\"input_unit\": \"deg/s\",",
        "\"input_unit\": \"deg/s\", \"plateaus\": [{\"rate\": 0.0}],",
    );
    let q = dir.join("at-rest.json");
    std::fs::write(&q, at_rest).unwrap();
    run(EXE, &["export", "--to", "px4", q.to_str().unwrap()], "").fails(2, "--range-dps");
}

/// A calibration whose magnetometer part is `m_raw = S m + b` in uT, strength 50 uT.
fn mag_calibration(s: &str) -> String {
    format!(
        r#"{{"kind": "gyrocal.gyro.v1", "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "bias": [0, 0, 0],
"input_unit": "deg/s", "output_unit": "deg/s",
"mag": {{"matrix": {s}, "bias": [12.5, -7.25, 30.0], "field": 50.0, "input_unit": "uT"}}}}"#
    )
}

/// Fields of 50 uT in many directions (and along each row of a matrix's error, where the
/// largest per-axis error sits) through `m_raw = S m + b`: the raw field and the truth.
fn mag_samples(
    s: &nalgebra::Matrix3<f64>,
    b: &nalgebra::Vector3<f64>,
) -> Vec<(nalgebra::Vector3<f64>, nalgebra::Vector3<f64>)> {
    let mut dirs: Vec<nalgebra::Vector3<f64>> = Vec::new();
    for i in 0..40 {
        for j in 0..40 {
            let (th, ph) = (
                std::f64::consts::PI * (i as f64 + 0.5) / 40.0,
                2.0 * std::f64::consts::PI * j as f64 / 40.0,
            );
            dirs.push(nalgebra::Vector3::new(
                th.sin() * ph.cos(),
                th.sin() * ph.sin(),
                th.cos(),
            ));
        }
    }
    let inv = s.try_inverse().unwrap();
    let sym = (inv + inv.transpose()) / 2.0;
    let e = sym * s - nalgebra::Matrix3::identity();
    for i in 0..3 {
        let r = e.row(i).transpose();
        if r.norm() > 0.0 {
            dirs.push(r.normalize());
            dirs.push(-r.normalize());
        }
    }
    dirs.iter()
        .map(|d| (s * (d * 50.0) + b, d * 50.0))
        .collect()
}

/// PX4's magnetometer `scale (data - offset)` in gauss (Magnetometer.cpp: SCALE on the
/// diagonal, ODIAG X, Y, Z at XY, XZ, YZ, symmetric) and ArduPilot's `matrix (data +
/// offsets)` in milligauss (AP_Compass: DIA on the diagonal, ODI X, Y, Z at XY, XZ, YZ),
/// each against the truth in mG: equal to 1e-6 when gyrocal's correction is symmetric, and
/// otherwise the largest difference on each axis is the stated loss.
#[test]
fn magnetometer_parameters_correct_as_each_firmware_does_and_state_their_loss() {
    let symmetric = "[[1.05, 0.02, -0.01], [0.02, 0.97, 0.015], [-0.01, 0.015, 1.02]]";
    let skewed = "[[1.05, 0.03, -0.01], [0.01, 0.97, 0.025], [-0.02, 0.005, 1.02]]";
    let dir = scratch("gyro-cal-export-mag");
    for (s_text, exact) in [(symmetric, true), (skewed, false)] {
        let cal = dir.join("cal.json");
        std::fs::write(&cal, mag_calibration(s_text)).unwrap();
        let v: serde_json::Value = serde_json::from_str(s_text).unwrap();
        let s = nalgebra::Matrix3::from_fn(|r, c| v[r][c].as_f64().unwrap());
        let b = nalgebra::Vector3::new(12.5, -7.25, 30.0);
        for to in ["px4", "ardupilot"] {
            let out = run(
                EXE,
                &[
                    "export",
                    "--to",
                    to,
                    "--range-dps",
                    "300",
                    cal.to_str().unwrap(),
                ],
                "",
            );
            out.success();
            let p = params(&out.stdout);
            let get = |n: &str| *p.get(n).unwrap_or_else(|| panic!("{n} in {}", out.stdout));
            let (pre, post) = if to == "px4" {
                ("CAL_MAG0_", "")
            } else {
                ("COMPASS_", "")
            };
            let name = |what: &str, a: &str| {
                if to == "px4" {
                    format!("{pre}{a}{what}{post}")
                } else {
                    format!("{pre}{what}_{a}")
                }
            };
            let (dia, odi, ofs) = if to == "px4" {
                ("SCALE", "ODIAG", "OFF")
            } else {
                ("DIA", "ODI", "OFS")
            };
            let d = [name(dia, "X"), name(dia, "Y"), name(dia, "Z")].map(|n| get(&n));
            let o = [name(odi, "X"), name(odi, "Y"), name(odi, "Z")].map(|n| get(&n));
            let f = [name(ofs, "X"), name(ofs, "Y"), name(ofs, "Z")].map(|n| get(&n));
            let mat = nalgebra::Matrix3::new(d[0], o[0], o[1], o[0], d[1], o[2], o[1], o[2], d[2]);
            let mut worst = nalgebra::Vector3::<f64>::zeros();
            for (raw, truth) in mag_samples(&s, &b) {
                // uT: 0.01 gauss, 10 mG.
                let got_mg = if to == "px4" {
                    mat * (raw * 0.01 - nalgebra::Vector3::from(f)) * 1e3
                } else {
                    mat * (raw * 10.0 + nalgebra::Vector3::from(f))
                };
                let diff = got_mg - truth * 10.0;
                worst = worst.zip_map(&diff, |w, x| w.max(x.abs()));
            }
            if exact {
                assert!(worst.max() < 1e-6 * 500.0, "{to}: {worst}");
            } else {
                let said = stated(&out.stderr, "symmetric magnetometer matrix");
                for i in 0..3 {
                    assert!(
                        (worst[i] - said[i]).abs() <= 0.05 * said[i] + 1e-3,
                        "{to} axis {i}: {worst} against {said:?}\n{}",
                        out.stderr
                    );
                }
            }
        }
    }
    // A part without a unit needs --mag-unit.
    let cal = dir.join("nounit.json");
    std::fs::write(
        &cal,
        mag_calibration(symmetric).replace(r#", "input_unit": "uT""#, ""),
    )
    .unwrap();
    run(
        EXE,
        &[
            "export",
            "--to",
            "px4",
            "--range-dps",
            "300",
            cal.to_str().unwrap(),
        ],
        "",
    )
    .fails(2, "--mag-unit");
    run(
        EXE,
        &[
            "export",
            "--to",
            "px4",
            "--range-dps",
            "300",
            "--mag-unit",
            "uT",
            cal.to_str().unwrap(),
        ],
        "",
    )
    .success();
}

/// `--ids-from LOG` writes the slot-0 ids the log's parameters hold, as pyulog 1.3.0 read
/// them (`testdata/px4/reference/sample_appended_multiple/params.csv`).
#[test]
fn device_ids_come_from_a_flight_logs_parameters() {
    let refs = std::fs::read_to_string(gyrotest::testdata(
        "px4/reference/sample_appended_multiple/params.csv",
    ))
    .unwrap();
    let want = |name: &str| -> f64 {
        refs.lines()
            .find_map(|l| l.strip_prefix(&format!("{name},int32_t,")))
            .unwrap()
            .parse()
            .unwrap()
    };
    let dir = scratch("gyro-cal-ids");
    let cal = dir.join("cal.json");
    std::fs::write(&cal, mag_calibration("[[1, 0, 0], [0, 1, 0], [0, 0, 1]]")).unwrap();
    let log = gyrotest::testdata("px4/sample_appended_multiple.ulg");
    let export = |to: &str| {
        let args = ["export", "--to", to, "--range-dps", "300", "--ids-from"];
        let mut args: Vec<&str> = args.to_vec();
        args.extend([log.to_str().unwrap(), cal.to_str().unwrap()]);
        run(EXE, &args, "")
    };
    let out = export("px4");
    out.success();
    let p = params(&out.stdout);
    assert_eq!(p["CAL_GYRO0_ID"], want("CAL_GYRO0_ID"));
    assert_eq!(p["CAL_MAG0_ID"], want("CAL_MAG0_ID"));
    // ArduPilot has no such parameters.
    export("ardupilot").fails(2, "PX4's");
}
