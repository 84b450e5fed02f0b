//! `export --to kalibr|openvins`: the noise a visual-inertial estimator is told, and the
//! intrinsics OpenVINS applies.
//!
//! Kalibr's `imu.yaml` holds the four noise terms (gyroscope and accelerometer noise density
//! and random walk), `update_rate` and `rostopic`: no calibration, so the loss of every term
//! is stated (Kalibr is to be fed the corrected recording).
//!
//! OpenVINS (`kalibr_imu_chain.yaml`, its documented model, docs/propagation-analytical.dox
//! of rpng/open_vins) corrects `w = R_GYROtoIMU Dw (w_m - b_g - Tg a)` and
//! `a = R_ACCtoIMU Da (a_m - b_a)`, with `Dw = Tw^-1`, `Da = Ta^-1`, `R_GYROtoIMU =
//! R_IMUtoGYRO^T`; its `kalibr` model keeps only the lower triangle of Dw and Da. gyrocal's
//! gyro reads `C M w + C w_0` rad/s (C the input's rad/s per unit, w in rad/s after the deg/s
//! of M's columns), so `Tw R_IMUtoGYRO = C M 180/pi`: a lower-triangular matrix (positive
//! diagonal) times a rotation, which a QR factorisation of the transpose gives exactly. The
//! accelerometer the same with `Ta R_IMUtoACC = A` (g in, g out), and `Tg = C G / 9.80665`
//! (gyrocal's G is input units per g). The biases are OpenVINS's state, estimated online: the
//! file has no place for them, and the note gives them.

use std::fmt::Write as _;

use gyrocal::allan::NoiseReport;
use gyrocal::cal::Calibration;
use gyrocal_core::{Error, Result};
use nalgebra::Matrix3;

use crate::export::STANDARD_GRAVITY;

/// `L R = g` with L lower triangular (positive diagonal) and R a rotation, when `g` is
/// invertible and keeps handedness (a mirrored triad has no rotation).
pub fn lower_times_rotation(g: &Matrix3<f64>, place: &str) -> Result<(Matrix3<f64>, Matrix3<f64>)> {
    if g.determinant().is_nan() || g.determinant() <= 0.0 {
        return Err(Error::usage(
            place,
            "the matrix mirrors the axes (negative determinant) or cannot be inverted: no triangular matrix times a rotation holds it",
        ));
    }
    let qr = g.transpose().qr();
    let (q, u) = (qr.q(), qr.r());
    // g^T = Q U, so g = U^T Q^T; signs moved so that U^T's diagonal is positive.
    let d = Matrix3::from_diagonal(&u.diagonal().map(|v| if v < 0.0 { -1.0 } else { 1.0 }));
    let l = (d * u).transpose();
    let r = (q * d).transpose();
    Ok((l, r))
}

/// What the exported file holds.
pub struct Intrinsics {
    pub tw: Matrix3<f64>,
    pub r_imu_to_gyro: Matrix3<f64>,
    pub ta: Matrix3<f64>,
    pub r_imu_to_acc: Matrix3<f64>,
    pub tg: Matrix3<f64>,
}

/// OpenVINS's intrinsics of a calibration whose gyro input is `to_rad` rad/s per unit.
pub fn intrinsics(cal: &Calibration, to_rad: f64, place: &str) -> Result<Intrinsics> {
    let g = cal.matrix * (to_rad * 180.0 / std::f64::consts::PI);
    let (tw, r_imu_to_gyro) = lower_times_rotation(&g, &format!("{place}: matrix"))?;
    let (ta, r_imu_to_acc) = match &cal.accel {
        Some(a) => lower_times_rotation(&a.matrix, &format!("{place}: accel.matrix"))?,
        None => (Matrix3::identity(), Matrix3::identity()),
    };
    let tg = cal
        .g_sensitivity
        .map_or_else(Matrix3::zeros, |s| s * (to_rad / STANDARD_GRAVITY));
    Ok(Intrinsics {
        tw,
        r_imu_to_gyro,
        ta,
        r_imu_to_acc,
        tg,
    })
}

/// The noise report's four terms, refused when it cannot give Kalibr's units: a gyro in
/// counts, or no accelerometer part. A term no axis shows is named on stderr by the caller.
pub fn noise(report: &NoiseReport, place: &str) -> Result<gyrocal::allan::KalibrNoise> {
    let n = report.kalibr();
    if !n.gyro_in_si {
        return Err(Error::usage(
            place,
            format!(
                "the noise report's gyro is in {:?}: Kalibr's units are rad/s, so analyse the corrected recording (gyro-apply, then gyro-allan)",
                report.unit
            ),
        ));
    }
    if report.accel.is_none() {
        return Err(Error::usage(
            place,
            "the noise report has no accelerometer part: analyse the recording with gyro-allan --accel",
        ));
    }
    Ok(n)
}

fn matrix_lines(s: &mut String, key: &str, m: &Matrix3<f64>) {
    let _ = writeln!(s, "  {key}:");
    for r in 0..3 {
        let _ = writeln!(
            s,
            "    - [{:?}, {:?}, {:?}]",
            m[(r, 0)],
            m[(r, 1)],
            m[(r, 2)]
        );
    }
}

/// Kalibr's `imu.yaml`.
pub fn kalibr_yaml(noise: &gyrocal::allan::KalibrNoise, rostopic: &str) -> String {
    format!(
        "# IMU noise from gyro-allan's report, in Kalibr's units (the largest axis of each sensor).\n{}rostopic: {}\n",
        noise.yaml_lines(),
        rostopic
    )
}

/// OpenVINS's `kalibr_imu_chain.yaml` (OpenCV's YAML, as its own files are).
pub fn openvins_yaml(
    noise: &gyrocal::allan::KalibrNoise,
    rostopic: &str,
    x: &Intrinsics,
) -> String {
    let mut s = String::from("%YAML:1.0\n\nimu0:\n  T_i_b:\n");
    for r in 0..4 {
        let row: Vec<&str> = (0..4).map(|c| if r == c { "1.0" } else { "0.0" }).collect();
        let _ = writeln!(s, "    - [{}]", row.join(", "));
    }
    for line in noise.yaml_lines().lines() {
        let _ = writeln!(s, "  {line}");
    }
    let _ = writeln!(s, "  rostopic: {}", rostopic);
    s.push_str("  time_offset: 0.0\n  model: \"kalibr\"\n");
    matrix_lines(&mut s, "Tw", &x.tw);
    matrix_lines(&mut s, "R_IMUtoGYRO", &x.r_imu_to_gyro);
    matrix_lines(&mut s, "Ta", &x.ta);
    matrix_lines(&mut s, "R_IMUtoACC", &x.r_imu_to_acc);
    matrix_lines(&mut s, "Tg", &x.tg);
    s
}

/// A ROS topic name: `/`, letters, digits and `_` (so that it is a plain YAML scalar).
pub fn check_topic(topic: &str) -> Result<()> {
    let ok = !topic.is_empty()
        && topic
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '/' || c == '_')
        && !topic.starts_with(|c: char| c.is_ascii_digit());
    if ok {
        Ok(())
    } else {
        Err(Error::usage(
            "--rostopic",
            format!(
                "{} is not a ROS topic name (letters, digits, '_' and '/')",
                gyrocal_core::shown(topic)
            ),
        ))
    }
}

/// The notes on stderr: what the file does not hold.
pub fn notes(
    cal: &Calibration,
    noise: &gyrocal::allan::KalibrNoise,
    openvins: bool,
    to_rad: f64,
) -> Vec<String> {
    let mut out = Vec::new();
    for (key, v) in [
        ("gyroscope_noise_density", noise.gyro_noise_density),
        ("gyroscope_random_walk", noise.gyro_random_walk),
        ("accelerometer_noise_density", noise.accel_noise_density),
        ("accelerometer_random_walk", noise.accel_random_walk),
    ] {
        if v.is_none() {
            out.push(format!("{key} is not in the noise report (no axis shows its slope: record for longer): the file leaves it commented out, to be filled in"));
        }
    }
    let b = cal.bias * to_rad;
    let mut biases = format!("the gyro bias ({:e}, {:e}, {:e} rad/s)", b.x, b.y, b.z);
    if let Some(a) = &cal.accel {
        let a0 = a.bias * STANDARD_GRAVITY;
        let _ = write!(
            biases,
            " and the accelerometer bias ({:e}, {:e}, {:e} m/s^2)",
            a0.x, a0.y, a0.z
        );
    }
    if openvins {
        out.push(format!(
            "OpenVINS estimates {biases} online: its file has no place for them"
        ));
        if cal.accel.is_none() {
            out.push(
                "the calibration has no accelerometer part: Ta and R_IMUtoACC are the identity"
                    .into(),
            );
        }
    } else {
        out.push(format!("Kalibr's imu.yaml holds only the noise: feed Kalibr the corrected recording (gyro-apply --cal), which takes off {biases} and the scale factors and misalignments"));
    }
    if cal.temperature.is_some() || cal.accel.as_ref().is_some_and(|a| a.temperature.is_some()) {
        out.push("the file holds no temperature model: the bias's change with temperature is left to the estimator's bias random walk".into());
    }
    out
}

/// The largest file `import --from openvins` reads: its own files are about 1 kB.
const MAX_YAML_BYTES: usize = 1 << 20;

/// A calibration from OpenVINS's `kalibr_imu_chain.yaml`: `M = Tw R_IMUtoGYRO pi/180` for raw
/// rates in rad/s (the corrected in deg/s), `A = Ta R_IMUtoACC` in g, `G = 9.80665 Tg` (rad/s per g)
/// when Tg is not zero; no bias (OpenVINS estimates them online).
pub fn from_openvins(text: &str, place: &str) -> Result<Calibration> {
    if text.len() > MAX_YAML_BYTES {
        return Err(Error::usage(
            place,
            "larger than 1 MiB: not an OpenVINS IMU file",
        ));
    }
    // OpenCV writes `%YAML:1.0`, which is not a YAML directive: the line is left out.
    let body = text.strip_prefix("%YAML:1.0").unwrap_or(text);
    let docs = yaml_rust2::YamlLoader::load_from_str(body)
        .map_err(|e| Error::usage(place, format!("not YAML: {e}")))?;
    let imu = docs
        .first()
        .map(|d| &d["imu0"])
        .filter(|v| !v.is_badvalue())
        .ok_or_else(|| Error::usage(place, "no imu0"))?;
    let model = imu["model"].as_str().unwrap_or("kalibr");
    if model != "kalibr" && model != "calibrated" && model != "rpng" {
        return Err(Error::usage(
            place,
            format!(
                "imu0.model: {} is no OpenVINS model",
                gyrocal_core::shown(model)
            ),
        ));
    }
    let m = |key: &str, default: Matrix3<f64>| -> Result<Matrix3<f64>> {
        let v = &imu[key];
        if v.is_badvalue() {
            return Ok(default);
        }
        let rows = v.as_vec().filter(|r| r.len() == 3);
        let mut out = Matrix3::zeros();
        for (i, row) in rows.into_iter().flatten().enumerate() {
            let cells = row.as_vec().filter(|c| c.len() == 3);
            for (j, c) in cells.into_iter().flatten().enumerate() {
                out[(i, j)] = c
                    .as_f64()
                    .or_else(|| c.as_i64().map(|n| n as f64))
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        Error::usage(place, format!("imu0.{key}: not a 3 x 3 matrix of numbers"))
                    })?;
            }
        }
        let shaped = v.as_vec().is_some_and(|r| {
            r.len() == 3 && r.iter().all(|c| c.as_vec().is_some_and(|c| c.len() == 3))
        });
        if !shaped {
            return Err(Error::usage(
                place,
                format!("imu0.{key}: not a 3 x 3 matrix of numbers"),
            ));
        }
        Ok(out)
    };
    let deg = std::f64::consts::PI / 180.0;
    let gyro = m("Tw", Matrix3::identity())? * m("R_IMUtoGYRO", Matrix3::identity())? * deg;
    let mut cal = Calibration::new(gyro, nalgebra::Vector3::zeros(), "rad/s", place)?;
    let accel = m("Ta", Matrix3::identity())? * m("R_IMUtoACC", Matrix3::identity())?;
    cal.accel = Some(gyrocal::cal::AccelModel::new(
        accel,
        nalgebra::Vector3::zeros(),
        place,
    )?);
    let tg = m("Tg", Matrix3::zeros())?;
    if tg != Matrix3::zeros() {
        cal.g_sensitivity = Some(tg * STANDARD_GRAVITY);
    }
    Ok(cal)
}
