//! Other systems' calibration files read back (`import --from`), and imu_tk's written
//! (`export --to imu_tk`).
//!
//! imu_tk (`CalibratedTriad`) corrects `X' = T K (X - B)`: T a misalignment matrix with ones on
//! its diagonal, K a diagonal scale, B a bias; its `save` writes T, K (three rows of three
//! numbers) and B (three rows of one), each followed by a blank line, and `load` reads 21
//! numbers in that order. gyrocal's correction is `M^-1 (X - w_0)`, so `T K = c M^-1` (c the
//! output unit's conversion: rad/s per deg/s for the gyro, m/s^2 per g for the accelerometer)
//! and `B = w_0`: any M splits exactly, `K_jj = (c M^-1)_jj` and `T_ij = (c M^-1)_ij / K_jj`.

use std::fmt::Write as _;
use std::path::Path;

use gyrocal::cal::{AccelModel, Calibration, TemperatureModel};
use gyrocal_core::{Error, Result};
use nalgebra::{Matrix3, Vector3};

use crate::export::{Firmware, STANDARD_GRAVITY};

const RAD_PER_DEG: f64 = std::f64::consts::PI / 180.0;

/// imu_tk's T, K and B for a matrix M (rows sensor, columns body) and bias, whose corrected
/// output is converted to imu_tk's unit by `c`.
pub fn imu_tk_split(
    m: &Matrix3<f64>,
    bias: &Vector3<f64>,
    c: f64,
    place: &str,
) -> Result<(Matrix3<f64>, Matrix3<f64>, Vector3<f64>)> {
    let inv = m
        .try_inverse()
        .ok_or_else(|| Error::usage(place, "the matrix cannot be inverted"))?
        * c;
    let k = Matrix3::from_diagonal(&inv.diagonal());
    let t = Matrix3::from_fn(|i, j| inv[(i, j)] / inv[(j, j)]);
    // An invertible matrix may still have a zero on its inverse's diagonal (axes swapped):
    // imu_tk's scale-times-misalignment cannot hold it.
    if !t.iter().all(|v| v.is_finite()) {
        return Err(Error::usage(
            place,
            "the correction has a zero on its diagonal: imu_tk's unit-diagonal misalignment times scale cannot hold it",
        ));
    }
    Ok((t, k, *bias))
}

/// One imu_tk file's text, laid out as its `save` lays it out.
pub fn imu_tk_text(t: &Matrix3<f64>, k: &Matrix3<f64>, b: &Vector3<f64>) -> String {
    let mut s = String::new();
    for m in [t, k] {
        for r in 0..3 {
            let _ = writeln!(s, "{} {} {}", m[(r, 0)], m[(r, 1)], m[(r, 2)]);
        }
        s.push('\n');
    }
    for r in 0..3 {
        let _ = writeln!(s, "{}", b[r]);
    }
    s.push('\n');
    s
}

/// Reads an imu_tk file: 21 numbers, T, K and B; T's diagonal must be ones and K diagonal.
pub fn imu_tk_read(text: &str, place: &str) -> Result<(Matrix3<f64>, Matrix3<f64>, Vector3<f64>)> {
    let nums: Vec<f64> = text
        .split_whitespace()
        .map(|w| {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    Error::usage(
                        place,
                        format!("{} is not a finite number", gyrocal_core::shown(w)),
                    )
                })
        })
        .collect::<Result<_>>()?;
    if nums.len() != 21 {
        return Err(Error::usage(
            place,
            format!("{} numbers, where imu_tk writes 21 (T, K, B)", nums.len()),
        ));
    }
    let t = Matrix3::from_row_slice(&nums[0..9]);
    let k = Matrix3::from_row_slice(&nums[9..18]);
    let b = Vector3::from_column_slice(&nums[18..21]);
    if (0..3).any(|i| (t[(i, i)] - 1.0).abs() > 1e-9) {
        return Err(Error::usage(
            place,
            "T's diagonal is not ones: not an imu_tk misalignment matrix",
        ));
    }
    if (0..3).any(|i| (0..3).any(|j| i != j && k[(i, j)] != 0.0)) {
        return Err(Error::usage(
            place,
            "K is not diagonal: not an imu_tk scale matrix",
        ));
    }
    Ok((t, k, b))
}

/// gyrocal's M and w_0 from imu_tk's T, K, B: `M = c (T K)^-1`.
pub fn from_imu_tk(
    t: &Matrix3<f64>,
    k: &Matrix3<f64>,
    b: &Vector3<f64>,
    c: f64,
    place: &str,
) -> Result<(Matrix3<f64>, Vector3<f64>)> {
    let m = (t * k)
        .try_inverse()
        .ok_or_else(|| Error::usage(place, "T K cannot be inverted"))?
        * c;
    Ok((m, *b))
}

/// The imu_tk reading's unit conversions: rad/s per deg/s, m/s^2 per g.
pub const IMU_TK_GYRO: f64 = RAD_PER_DEG;
/// m/s^2 per g, imu_tk's accelerometer output against gyrocal's.
pub const IMU_TK_ACCEL: f64 = STANDARD_GRAVITY;

/// A parameter file of PX4 (QGroundControl's or `param set` lines) or ArduPilot (Mission
/// Planner's): name and value pairs; lines that are neither are refused by line number.
pub fn read_params(text: &str, place: &str) -> Result<Vec<(String, f64)>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l
            .split(['\t', ',', ' '])
            .filter(|s| !s.is_empty())
            .collect();
        let (name, value) = match f.as_slice() {
            ["param", "set", n, v] | [_, _, n, v, _] | [n, v] => (*n, *v),
            _ => {
                return Err(Error::usage(
                    format!("{place}:{}", i + 1),
                    format!("not a parameter line: {}", gyrocal_core::shown(l)),
                ));
            }
        };
        let v: f64 = value
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| {
                Error::usage(
                    format!("{place}:{}", i + 1),
                    format!("{} is not a number", gyrocal_core::shown(value)),
                )
            })?;
        out.push((name.to_string(), v));
    }
    Ok(out)
}

/// A calibration from a firmware's parameters: what the format holds (gyro offsets, the
/// accelerometer's offsets and scales, PX4's thermal parts), the rest the identity.
pub fn from_firmware(
    params: &[(String, f64)],
    fw: Firmware,
    mag_field: Option<f64>,
    place: &str,
) -> Result<Calibration> {
    let get = |n: &str| params.iter().rev().find(|(k, _)| k == n).map(|(_, v)| *v);
    let axes = ["X", "Y", "Z"];
    let (goff, aoff, ascale) = match fw {
        Firmware::Px4 => ("CAL_GYRO0_{A}OFF", "CAL_ACC0_{A}OFF", "CAL_ACC0_{A}SCALE"),
        _ => ("INS_GYROFFS_{A}", "INS_ACCOFFS_{A}", "INS_ACCSCAL_{A}"),
    };
    let pick = |pattern: &str| -> Option<Vector3<f64>> {
        let v: Option<Vec<f64>> = axes
            .iter()
            .map(|a| get(&pattern.replace("{A}", a)))
            .collect();
        v.map(|v| Vector3::new(v[0], v[1], v[2]))
    };
    let bias = pick(goff)
        .ok_or_else(|| Error::usage(place, format!("no {}", goff.replace("{A}", "X"))))?;
    let mut cal = Calibration::new(Matrix3::identity(), bias / RAD_PER_DEG, "deg/s", place)?;
    if let Some(off) = pick(aoff) {
        let scale = pick(ascale).unwrap_or_else(|| Vector3::repeat(1.0));
        if scale.iter().any(|s| *s == 0.0) {
            return Err(Error::usage(place, "an accelerometer scale of 0"));
        }
        let a = Matrix3::from_diagonal(&scale.map(|s| 1.0 / s));
        let mut part = AccelModel::new(a, off / STANDARD_GRAVITY, place)?;
        part.temperature = match fw {
            Firmware::Px4 => thermal(&get, "A", 1.0 / STANDARD_GRAVITY, place)?,
            _ => ardupilot_thermal(&get, "ACC", 1.0 / STANDARD_GRAVITY, place)?,
        };
        cal.accel = Some(part);
    }
    cal.temperature = match fw {
        Firmware::Px4 => thermal(&get, "G", 1.0 / RAD_PER_DEG, place)?,
        _ => ardupilot_thermal(&get, "GYR", 1.0 / RAD_PER_DEG, place)?,
    };
    cal.mag = magnetometer(&get, fw, mag_field, place)?;
    Ok(cal)
}

/// ArduPilot's `INS_TCAL1_*` (see the export's `ardupilot_tcal`) as a temperature model
/// about the temperature its offsets hold (`INS_{kind}1_CALTEMP`), in gyrocal's unit
/// (`from_si` per SI unit), when enabled.
fn ardupilot_thermal(
    get: &dyn Fn(&str) -> Option<f64>,
    kind: &str,
    from_si: f64,
    place: &str,
) -> Result<Option<TemperatureModel>> {
    // A sensor the export gave no coefficients (no temperature part) has none to read.
    if get("INS_TCAL1_ENABLE") != Some(1.0) || get(&format!("INS_TCAL1_{kind}1_X")).is_none() {
        return Ok(None);
    }
    let need = |n: String| {
        get(&n)
            .ok_or_else(|| Error::usage(place, format!("INS_TCAL1_ENABLE is 1 but {n} is missing")))
    };
    let (tmin, tmax) = (
        need("INS_TCAL1_TMIN".into())?,
        need("INS_TCAL1_TMAX".into())?,
    );
    // ArduPilot clamps the temperature its offsets hold into the range, as it does T.
    let t_ref = need(format!("INS_{kind}1_CALTEMP"))?.clamp(tmin.min(tmax), tmax.max(tmin));
    let mut p = Vec::new();
    for j in 1..4 {
        let mut c = Vector3::zeros();
        for (axis, a) in ["X", "Y", "Z"].iter().enumerate() {
            c[axis] = need(format!("INS_TCAL1_{kind}{j}_{a}"))? * 1e-6 * from_si;
        }
        p.push(c);
    }
    let mut poly = crate::export::shift_poly(&p, t_ref - (tmin + tmax) / 2.0).to_vec();
    while poly.last().is_some_and(|c| c.iter().all(|v| *v == 0.0)) {
        poly.pop();
    }
    if poly.is_empty() {
        return Ok(None);
    }
    TemperatureModel::new(t_ref, tmin, tmax, poly, place).map(Some)
}

/// The magnetometer's parameters (PX4's `CAL_MAG0_*` in gauss, ArduPilot's `COMPASS_*` in
/// milligauss, offsets added there) as a `mag` part, whose field strength the firmwares do
/// not hold: given by `mag_field` (in their unit), else the part is left out, and said so.
fn magnetometer(
    get: &dyn Fn(&str) -> Option<f64>,
    fw: Firmware,
    mag_field: Option<f64>,
    place: &str,
) -> Result<Option<gyrocal::cal::MagModel>> {
    let (off, dia, odi, unit, sign) = match fw {
        Firmware::Px4 => (
            "CAL_MAG0_{A}OFF",
            "CAL_MAG0_{A}SCALE",
            "CAL_MAG0_{A}ODIAG",
            "gauss",
            1.0,
        ),
        _ => (
            "COMPASS_OFS_{A}",
            "COMPASS_DIA_{A}",
            "COMPASS_ODI_{A}",
            "mG",
            -1.0,
        ),
    };
    let pick = |pattern: &str| -> Option<Vector3<f64>> {
        let v: Option<Vec<f64>> = ["X", "Y", "Z"]
            .iter()
            .map(|a| get(&pattern.replace("{A}", a)))
            .collect();
        v.map(|v| Vector3::new(v[0], v[1], v[2]))
    };
    let Some(offsets) = pick(off) else {
        return Ok(None);
    };
    let Some(field) = mag_field else {
        gyrocal_cli::note(format!(
            "the file has the magnetometer's parameters ({}), but not the field strength a calibration's mag part needs: give --mag-field (in {unit}) to read them",
            off.replace("{A}", "X")
        ));
        return Ok(None);
    };
    // ArduPilot reads a diagonal of zeros as ones (never calibrated).
    let d = pick(dia)
        .filter(|d| *d != Vector3::zeros())
        .unwrap_or_else(|| Vector3::repeat(1.0));
    let o = pick(odi).unwrap_or_else(Vector3::zeros);
    let sym = Matrix3::new(d.x, o.x, o.y, o.x, d.y, o.z, o.y, o.z, d.z);
    let s = sym
        .try_inverse()
        .ok_or_else(|| Error::usage(place, "the magnetometer's matrix cannot be inverted"))?;
    let mut part = gyrocal::cal::MagModel::new(s, offsets * sign, field, place)?;
    part.input_unit = Some(unit.into());
    Ok(Some(part))
}

/// PX4's `TC_{kind}0_*` as a temperature model in gyrocal's unit (`from_si` per SI unit),
/// when enabled; its `X0` goes into nothing (the export writes 0).
fn thermal(
    get: &dyn Fn(&str) -> Option<f64>,
    kind: &str,
    from_si: f64,
    place: &str,
) -> Result<Option<TemperatureModel>> {
    if get(&format!("TC_{kind}_ENABLE")) != Some(1.0) {
        return Ok(None);
    }
    let need = |n: String| {
        get(&n)
            .ok_or_else(|| Error::usage(place, format!("TC_{kind}_ENABLE is 1 but {n} is missing")))
    };
    let (tref, tmin, tmax) = (
        need(format!("TC_{kind}0_TREF"))?,
        need(format!("TC_{kind}0_TMIN"))?,
        need(format!("TC_{kind}0_TMAX"))?,
    );
    let mut poly = Vec::new();
    for k in 1..4 {
        let mut c = Vector3::zeros();
        for axis in 0..3 {
            c[axis] = need(format!("TC_{kind}0_X{k}_{axis}"))? * from_si;
        }
        poly.push(c);
    }
    while poly
        .last()
        .is_some_and(|c: &Vector3<f64>| c.iter().all(|v| *v == 0.0))
    {
        poly.pop();
    }
    TemperatureModel::new(tref, tmin, tmax, poly, place).map(Some)
}

/// imu_tk's two files as a calibration: the gyro's (raw unit `gyro_unit`) and, when given,
/// the accelerometer's.
pub fn from_imu_tk_files(
    gyro: &Path,
    accel: Option<&Path>,
    gyro_unit: &str,
) -> Result<Calibration> {
    let (place, text) = gyrocal_core::error::read_named_file(gyro)?;
    let (t, k, b) = imu_tk_read(&text, &place)?;
    let (m, w0) = from_imu_tk(&t, &k, &b, IMU_TK_GYRO, &place)?;
    let mut cal = Calibration::new(m, w0, gyro_unit, &place)?;
    if let Some(a) = accel {
        let (place, text) = gyrocal_core::error::read_named_file(a)?;
        let (t, k, b) = imu_tk_read(&text, &place)?;
        let (m, a0) = from_imu_tk(&t, &k, &b, IMU_TK_ACCEL, &place)?;
        cal.accel = Some(AccelModel::new(m, a0, &place)?);
    }
    Ok(cal)
}

/// Gravity in m/s^2 as imucal's Ferraris method takes it (its `grav` default), and as
/// `gyro-fitk known-angle` does: an accelerometer in m/s^2 is corrected into units of it.
const IMUCAL_GRAVITY: f64 = 9.81;

/// imucal's calibration JSON (`FerrarisCalibrationInfo` and `TurntableCalibrationInfo`,
/// format 2.x): it corrects `a = R_a^-1 K_a^-1 (acc - b_a)` and `w = R_g^-1 K_g^-1 (gyr -
/// K_ga a - b_g)`, so gyrocal's `A = K_a R_a` (times 9.81 for raw m/s^2 into g), `a_0 = b_a`,
/// `M = K_g R_g`, `w_0 = b_g` and `G = K_ga` per m/s^2, times 9.81 per g.
pub fn from_imucal(text: &str, place: &str) -> Result<Calibration> {
    let v = gyrocal_core::json::parse(text)
        .map_err(|e| Error::usage(place, format!("not valid JSON: {e}")))?;
    let s = |k: &str| v.get(k).and_then(|x| x.as_str());
    match (s("cal_type"), s("_format_version")) {
        (Some("Ferraris" | "Turntable"), Some(ver)) if ver.starts_with("2.") => {}
        (_, None) if v.get("K_a").is_some() => {
            return Err(Error::usage(
                place,
                "an imucal file from before format 2.0: imucal's own loader converts it (load_calibration_info), then save it again",
            ));
        }
        _ => {
            return Err(Error::usage(
                place,
                "not an imucal calibration (cal_type Ferraris or Turntable, _format_version 2.x)",
            ));
        }
    }
    let m = |k: &str| numbers(&v, k, 3, place).map(|n| Matrix3::from_row_slice(&n));
    let vec3 = |k: &str| numbers(&v, k, 1, place).map(|n| Vector3::from_column_slice(&n));
    let gyro_unit = match (s("from_gyr_unit"), s("gyr_unit")) {
        (Some("deg/s"), Some("deg/s")) => "deg/s",
        (Some("a.u."), Some("deg/s")) => "counts",
        (f, t) => {
            return Err(Error::usage(
                place,
                format!(
                    "a gyro calibrated from {f:?} into {t:?}: this import reads deg/s or a.u. into deg/s"
                ),
            ));
        }
    };
    let per_g = match (s("from_acc_unit"), s("acc_unit")) {
        (Some("m/s^2"), Some("m/s^2")) => IMUCAL_GRAVITY,
        (f, t) => {
            return Err(Error::usage(
                place,
                format!(
                    "an accelerometer calibrated from {f:?} into {t:?}: this import reads m/s^2 into m/s^2 (raw counts have no unit a calibration file can state for its accel part)"
                ),
            ));
        }
    };
    let mut cal = Calibration::new(m("K_g")? * m("R_g")?, vec3("b_g")?, gyro_unit, place)?;
    cal.accel = Some(AccelModel::new(
        m("K_a")? * m("R_a")? * per_g,
        vec3("b_a")?,
        place,
    )?);
    cal.g_sensitivity = Some(m("K_ga")? * per_g);
    Ok(cal)
}

/// The numbers of key `k` of `v`: three rows of `cols` finite numbers (`cols` 1: a flat list
/// of three), row by row.
fn numbers(v: &serde_json::Value, k: &str, cols: usize, place: &str) -> Result<Vec<f64>> {
    let bad = || {
        Error::usage(
            place,
            format!(
                "{k}: not {} finite numbers",
                if cols == 1 { "three" } else { "3 x 3" }
            ),
        )
    };
    let rows = v
        .get(k)
        .and_then(|x| x.as_array())
        .filter(|r| r.len() == 3)
        .ok_or_else(bad)?;
    let mut out = Vec::with_capacity(3 * cols);
    for row in rows {
        let cells: Vec<&serde_json::Value> = if cols == 1 {
            vec![row]
        } else {
            row.as_array()
                .filter(|c| c.len() == cols)
                .ok_or_else(bad)?
                .iter()
                .collect()
        };
        for c in cells {
            out.push(c.as_f64().filter(|x| x.is_finite()).ok_or_else(bad)?);
        }
    }
    Ok(out)
}
