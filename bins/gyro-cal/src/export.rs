//! `export --to px4|ardupilot`: a calibration as the parameters a flight stack applies.
//!
//! What each firmware does with them, from its source:
//! - PX4 (`src/lib/sensor_calibration/` of PX4-Autopilot): gyro `data - thermal_offset -
//!   offset` in rad/s; accelerometer `(data - thermal_offset - offset) .* scale` in m/s^2.
//! - ArduPilot (`AP_InertialSensor`): gyro `data - INS_GYROFFS`, rad/s; accelerometer
//!   `(data - INS_ACCOFFS) .* INS_ACCSCAL`, m/s^2.
//!
//! gyrocal's correction is `M^-1 (w - w_0)` for the gyro and `A^-1 (a - a_0)` for the
//! accelerometer. Neither firmware holds a gyro scale or misalignment, nor an accelerometer
//! misalignment: the offsets and the accelerometer's diagonal are exported, and what the rest
//! would have corrected is stated as the largest error it leaves over the calibrated range.

use std::fmt::Write as _;

use gyrocal::cal::Calibration;
use gyrocal_core::{Error, Result};
use nalgebra::{Matrix3, Vector3};

/// m/s^2 per g (contract section 9.2).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The firmwares, and the other formats `export` and `import` know.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Firmware {
    /// PX4: `CAL_GYRO0_*`, `CAL_ACC0_*`, `TC_*`; a QGroundControl parameter file.
    Px4,
    /// ArduPilot: `INS_GYROFFS_*`, `INS_ACCOFFS_*`, `INS_ACCSCAL_*`; a Mission Planner file.
    Ardupilot,
    /// imu_tk: `gyro.calib` and `acc.calib` (misalignment, scale, bias), into --out-dir.
    #[value(name = "imu_tk")]
    ImuTk,
    /// Kalibr: `imu.yaml`, the four noise terms of --noise.
    Kalibr,
    /// OpenVINS: `kalibr_imu_chain.yaml`, the noise of --noise and the intrinsics.
    Openvins,
    /// imucal: its calibration JSON (import only).
    Imucal,
}

/// How the export is asked for.
#[derive(Debug, Clone)]
pub struct Request {
    /// The firmware.
    pub to: Firmware,
    /// PX4's shell lines (`param set`) instead of a parameter file.
    pub nsh: bool,
    /// The driver's conversion of one count to rad/s, for a gyro calibrated in counts.
    pub sensor_scale: Option<f64>,
    /// The largest rate the calibration covered, deg/s (the file's largest plateau when not given).
    pub range_dps: Option<f64>,
    /// The sensors' device ids, for the `_ID` parameters.
    pub ids: Ids,
    /// The magnetometer's raw unit, for a file whose `mag` part states none.
    pub mag_unit: Option<String>,
}

/// PX4's device ids of the gyro, accelerometer and magnetometer (`CAL_*0_ID`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Ids {
    /// The gyro's.
    pub gyro: Option<i64>,
    /// The accelerometer's.
    pub accel: Option<i64>,
    /// The magnetometer's.
    pub mag: Option<i64>,
}

impl Ids {
    /// One id for the gyro and the accelerometer (an IMU's one device), none for a
    /// magnetometer (another device).
    pub fn same(id: Option<i64>) -> Self {
        Ids {
            gyro: id,
            accel: id,
            mag: None,
        }
    }
}

/// What the parameters leave uncorrected: the largest error per axis over the range.
#[derive(Debug, Clone, PartialEq)]
pub struct Loss {
    /// The gyro's, deg/s, over every rate within `range_dps` on each axis.
    pub gyro_dps: Vector3<f64>,
    /// The range it was taken over, deg/s.
    pub range_dps: f64,
    /// The accelerometer's, mg, over every specific force within 1 g on each axis.
    pub accel_mg: Option<Vector3<f64>>,
    /// The magnetometer's, mG, over every field of the part's strength.
    pub mag_mgauss: Option<Vector3<f64>>,
}

/// The parameters, in order, and what they leave uncorrected.
#[derive(Debug, Clone)]
pub struct Export {
    /// Name and value.
    pub params: Vec<(String, f64)>,
    /// The loss.
    pub loss: Loss,
}

/// rad/s per unit of the gyro's input.
pub fn gyro_to_rad(cal: &Calibration, sensor_scale: Option<f64>) -> Result<f64> {
    match (cal.input_unit.as_str(), sensor_scale) {
        ("deg/s", None) => Ok(std::f64::consts::PI / 180.0),
        ("rad/s", None) => Ok(1.0),
        ("deg/s" | "rad/s", Some(_)) => Err(Error::usage(
            "--sensor-scale",
            format!(
                "the calibration's input is already in {}: no driver conversion applies",
                cal.input_unit
            ),
        )),
        (_, Some(k)) => Ok(k),
        (unit, None) => Err(Error::usage_msg(format!(
            "the calibration's input is in {unit:?}: a firmware's parameters are in the SI units its driver gives, so --sensor-scale must say how many rad/s one {unit} is (the driver's own conversion)"
        ))),
    }
}

/// The largest plateau rate of a rate test's file, deg/s.
/// A plateau rate beyond this (deg/s) is no rate table's: the file's range is not believed.
const MAX_RANGE_DPS: f64 = 1e5;

fn plateau_range(cal: &Calibration) -> Option<f64> {
    let p = cal.extra.get("plateaus")?.as_array()?;
    p.iter()
        .filter_map(|x| x.get("rate")?.as_f64())
        .map(f64::abs)
        .fold(None, |m: Option<f64>, r| Some(m.map_or(r, |m| m.max(r))))
        // A file whose plateaus are all at rest, or claim 1e300 deg/s, states no range.
        .filter(|r| *r > 0.0 && *r <= MAX_RANGE_DPS)
}

/// Row by row, the largest of `|E x|` over every `x` with `|x_i| <= r`: `r` times the row's
/// sum of magnitudes (a linear map's largest value over a box is at a corner).
fn box_max(e: &Matrix3<f64>, r: f64) -> Vector3<f64> {
    Vector3::from_fn(|i, _| (0..3).map(|j| e[(i, j)].abs()).sum::<f64>() * r)
}

/// The parameters for `req.to`.
pub fn export(cal: &Calibration, req: &Request) -> Result<Export> {
    let to_rad = gyro_to_rad(cal, req.sensor_scale)?;
    let range = req
        .range_dps
        .or_else(|| plateau_range(cal))
        .ok_or_else(|| Error::usage("--range-dps", "the file holds no plateaus with a rate to take the calibrated range from: give the largest rate it covered"))?;
    let offset = cal.bias * to_rad;
    // The firmware reads C M w + C w_0 (rad/s) and takes off C w_0: it is left with C M w,
    // where the truth is w; in deg/s the error is (C M 180/pi - I) w.
    let e_gyro = cal.matrix * (to_rad * 180.0 / std::f64::consts::PI) - Matrix3::identity();
    let mut params: Vec<(String, f64)> = Vec::new();
    let (gyro_off, acc_off, acc_scale) = match req.to {
        Firmware::Px4 => ("CAL_GYRO0_{A}OFF", "CAL_ACC0_{A}OFF", "CAL_ACC0_{A}SCALE"),
        Firmware::Ardupilot => ("INS_GYROFFS_{A}", "INS_ACCOFFS_{A}", "INS_ACCSCAL_{A}"),
        Firmware::ImuTk | Firmware::Kalibr | Firmware::Openvins | Firmware::Imucal => {
            return Err(Error::usage(
                "--to",
                "not a firmware's parameter file: written by its own export",
            ));
        }
    };
    let name = |pattern: &str, axis: usize| pattern.replace("{A}", ["X", "Y", "Z"][axis]);
    if let (Firmware::Px4, Some(id)) = (req.to, req.ids.gyro) {
        params.push(("CAL_GYRO0_ID".into(), id as f64));
    }
    for axis in 0..3 {
        params.push((name(gyro_off, axis), offset[axis]));
    }
    let mut accel_mg = None;
    if let Some(a) = &cal.accel {
        if let (Firmware::Px4, Some(id)) = (req.to, req.ids.accel) {
            params.push(("CAL_ACC0_ID".into(), id as f64));
        }
        let d = Matrix3::from_diagonal(&Vector3::from_fn(|i, _| 1.0 / a.matrix[(i, i)]));
        for axis in 0..3 {
            params.push((name(acc_off, axis), a.bias[axis] * STANDARD_GRAVITY));
        }
        for axis in 0..3 {
            params.push((name(acc_scale, axis), d[(axis, axis)]));
        }
        // The firmware is left with D A a where the truth is a.
        accel_mg = Some(box_max(&(d * a.matrix - Matrix3::identity()), 1.0) * 1e3);
    }
    let mag_mgauss = match &cal.mag {
        Some(m) => Some(magnetometer(&mut params, m, req)?),
        None => None,
    };
    if req.to == Firmware::Ardupilot {
        ardupilot_tcal(&mut params, cal, to_rad)?;
    }
    if req.to == Firmware::Px4 {
        // PX4 takes off the thermal offset as well as the offset: the offset holds the bias
        // at the reference temperature, so the thermal polynomial starts from zero there.
        if let Some(t) = &cal.temperature {
            thermal(&mut params, "G", t, to_rad);
        }
        if let Some(t) = cal.accel.as_ref().and_then(|a| a.temperature.as_ref()) {
            thermal(&mut params, "A", t, STANDARD_GRAVITY);
        }
    }
    // A matrix can be invertible with a zero on its diagonal (axes swapped): no per-axis
    // scale holds it, and a parameter of infinity must not reach a vehicle.
    if let Some((n, v)) = params.iter().find(|(_, v)| !v.is_finite()) {
        return Err(Error::usage(
            n.clone(),
            format!(
                "would be {v}: the calibration's matrices cannot be held as per-axis offsets and scales"
            ),
        ));
    }
    Ok(Export {
        params,
        loss: Loss {
            gyro_dps: box_max(&e_gyro, range),
            range_dps: range,
            accel_mg,
            mag_mgauss,
        },
    })
}

/// The magnetometer's parameters. gyrocal corrects `S^-1 (m - b)`; PX4 `scale (data -
/// offset)` in gauss, ArduPilot `matrix (data + offsets)` in milligauss, each matrix
/// symmetric (a diagonal and three off-diagonals, XY, XZ, YZ): the symmetric part of `S^-1`
/// is exported and what the rest would have corrected is the loss, over every field of the
/// part's strength (the largest of `|e_i^T E m|` over `|m| = field` is `field |row_i(E)|`).
fn magnetometer(
    params: &mut Vec<(String, f64)>,
    m: &gyrocal::cal::MagModel,
    req: &Request,
) -> Result<Vector3<f64>> {
    let unit = req
        .mag_unit
        .as_deref()
        .or(m.input_unit.as_deref())
        .ok_or_else(|| Error::usage("--mag-unit", "the magnetometer part states no input_unit: say the unit of its raw field (uT, gauss or mG)"))?;
    let to_gauss = gyrocal::cal::gauss_per(unit).ok_or_else(|| {
        Error::usage(
            "--mag-unit",
            format!("a magnetometer in {unit} has no conversion to gauss this exporter knows"),
        )
    })?;
    let inv = m
        .matrix
        .try_inverse()
        .ok_or_else(|| Error::usage("mag.matrix", "cannot be inverted"))?;
    let sym = (inv + inv.transpose()) / 2.0;
    if (0..3).any(|i| sym[(i, i)] <= 0.0) {
        return Err(Error::usage(
            "mag.matrix",
            "the correction's diagonal is not positive: neither firmware takes such a scale",
        ));
    }
    let off = [(0, 1), (0, 2), (1, 2)];
    let axes = ["X", "Y", "Z"];
    if let (Firmware::Px4, Some(id)) = (req.to, req.ids.mag) {
        params.push(("CAL_MAG0_ID".into(), id as f64));
    }
    for (i, a) in axes.iter().enumerate() {
        let (n, v) = match req.to {
            Firmware::Px4 => (format!("CAL_MAG0_{a}OFF"), m.bias[i] * to_gauss),
            _ => (format!("COMPASS_OFS_{a}"), -m.bias[i] * to_gauss * 1e3),
        };
        params.push((n, v));
    }
    for (i, a) in axes.iter().enumerate() {
        let n = match req.to {
            Firmware::Px4 => format!("CAL_MAG0_{a}SCALE"),
            _ => format!("COMPASS_DIA_{a}"),
        };
        params.push((n, sym[(i, i)]));
    }
    for (k, a) in axes.iter().enumerate() {
        let n = match req.to {
            Firmware::Px4 => format!("CAL_MAG0_{a}ODIAG"),
            _ => format!("COMPASS_ODI_{a}"),
        };
        params.push((n, sym[off[k]]));
    }
    let e = sym * m.matrix - Matrix3::identity();
    Ok(Vector3::from_fn(|i, _| {
        e.row(i).norm() * m.field * to_gauss * 1e3
    }))
}

/// ArduPilot's temperature calibration of the first IMU (`INS_TCAL1_*`, AP_InertialSensor's
/// `TCal::correct_sensor`): it takes off `P(T - tmid) - P(T_cal - tmid)`, T and T_cal clamped
/// to [TMIN, TMAX], `tmid` their middle, P a cubic without a constant term whose coefficients
/// are stored times 1e6, and T_cal the temperature the offsets hold (`INS_GYR1_CALTEMP`,
/// `INS_ACC1_CALTEMP`). gyrocal's change is `D(T) = sum_k p_k (T - t_ref)^k`: with T_cal =
/// t_ref, `P(x) = D(x + tmid) - D(tmid)` makes the two equal, its coefficients those of D
/// expanded about tmid. The two sensors share one range.
fn ardupilot_tcal(params: &mut Vec<(String, f64)>, cal: &Calibration, to_rad: f64) -> Result<()> {
    let gyro = cal.temperature.as_ref();
    let accel = cal.accel.as_ref().and_then(|a| a.temperature.as_ref());
    let Some(range) = gyro.or(accel) else {
        return Ok(());
    };
    let (tmin, tmax) = (range.t_min_c, range.t_max_c);
    let tmid = (tmin + tmax) / 2.0;
    for t in [gyro, accel].into_iter().flatten() {
        if (t.t_min_c, t.t_max_c) != (tmin, tmax) {
            return Err(Error::usage(
                "temperature",
                "the gyro's and the accelerometer's temperature parts cover different ranges: ArduPilot's INS_TCAL1 has one TMIN and TMAX for both",
            ));
        }
        if t.bias_poly.len() > 3 {
            return Err(Error::usage(
                "temperature",
                "a polynomial above the third order: ArduPilot's is cubic",
            ));
        }
    }
    if tmid <= 0.0 {
        return Err(Error::usage(
            "temperature",
            "the range's middle is at or below 0 deg C, where ArduPilot turns its temperature calibration off",
        ));
    }
    params.push(("INS_TCAL1_ENABLE".into(), 1.0));
    params.push(("INS_TCAL1_TMIN".into(), tmin));
    params.push(("INS_TCAL1_TMAX".into(), tmax));
    for (t, kind, cal_temp, to_si) in [
        (accel, "ACC", "INS_ACC1_CALTEMP", STANDARD_GRAVITY),
        (gyro, "GYR", "INS_GYR1_CALTEMP", to_rad),
    ] {
        let Some(t) = t else { continue };
        let p = shift_poly(&t.bias_poly, tmid - t.t_ref_c);
        for (j, c) in p.iter().enumerate() {
            for (axis, a) in ["X", "Y", "Z"].iter().enumerate() {
                params.push((
                    format!("INS_TCAL1_{kind}{}_{a}", j + 1),
                    c[axis] * to_si * 1e6,
                ));
            }
        }
        params.push((cal_temp.into(), t.t_ref_c));
    }
    Ok(())
}

/// The cubic `D(x + d) - D(d)` for `D(y) = sum_k poly[k-1] y^k` (at most cubic): the same
/// change of bias about an origin moved by `d`, its coefficients of x, x^2, x^3 (coefficient j
/// is the sum over k >= j of `poly[k-1] C(k, j) d^(k-j)`).
pub fn shift_poly(poly: &[Vector3<f64>], d: f64) -> [Vector3<f64>; 3] {
    const BINOM: [[f64; 4]; 4] = [
        [1.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0],
        [1.0, 3.0, 3.0, 1.0],
    ];
    let n = poly.len().min(3);
    std::array::from_fn(|i| {
        let j = i + 1;
        (j..=n)
            .map(|k| poly[k - 1] * (BINOM[k][j] * d.powi((k - j) as i32)))
            .sum()
    })
}

/// PX4's `TC_{kind}0_*` of a temperature model whose unit is `to_si` SI units.
fn thermal(
    params: &mut Vec<(String, f64)>,
    kind: &str,
    t: &gyrocal::cal::TemperatureModel,
    to_si: f64,
) {
    params.push((format!("TC_{kind}_ENABLE"), 1.0));
    params.push((format!("TC_{kind}0_TREF"), t.t_ref_c));
    params.push((format!("TC_{kind}0_TMIN"), t.t_min_c));
    params.push((format!("TC_{kind}0_TMAX"), t.t_max_c));
    for k in 0..4 {
        for axis in 0..3 {
            let c = match k {
                0 => 0.0,
                _ => t.bias_poly.get(k - 1).map_or(0.0, |c| c[axis]),
            };
            params.push((format!("TC_{kind}0_X{k}_{axis}"), c * to_si));
        }
    }
}

/// The parameters as the firmware's tools read them: QGroundControl's file or PX4's shell
/// lines, or Mission Planner's `.param`.
pub fn render(x: &Export, req: &Request) -> String {
    let mut s = String::new();
    match (req.to, req.nsh) {
        (Firmware::Px4, true) => {
            for (n, v) in &x.params {
                let _ = writeln!(s, "param set {n} {}", value(n, *v));
            }
        }
        (Firmware::Px4, false) => {
            s.push_str("# Onboard parameters from gyrocal for Vehicle 1\n#\n# Vehicle-Id Component-Id Name Value Type\n");
            for (n, v) in &x.params {
                // MAVLink's types: 6 an int32, 9 a float.
                let ty = if n.ends_with("_ID") || n.ends_with("_ENABLE") {
                    6
                } else {
                    9
                };
                let _ = writeln!(s, "1\t1\t{n}\t{}\t{ty}", value(n, *v));
            }
        }
        (_, _) => {
            for (n, v) in &x.params {
                let _ = writeln!(s, "{n},{}", value(n, *v));
            }
        }
    }
    s
}

fn value(name: &str, v: f64) -> String {
    if name.ends_with("_ID") || name.ends_with("_ENABLE") {
        format!("{}", v as i64)
    } else if v == 0.0 || (1e-4..1e9).contains(&v.abs()) {
        // The shortest text that reads back as the same double.
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The note on stderr: what the format cannot hold, and the error that leaves.
pub fn loss_note(x: &Export, req: &Request) -> Vec<String> {
    let fw = match req.to {
        Firmware::Px4 => "PX4",
        Firmware::Ardupilot => "ArduPilot",
        _ => "the format",
    };
    let l = &x.loss;
    let mut notes = vec![format!(
        "{fw} holds no gyro scale factor or misalignment: over +-{} deg/s on every axis the offsets alone leave up to {:.4}, {:.4}, {:.4} deg/s (x, y, z)",
        l.range_dps, l.gyro_dps.x, l.gyro_dps.y, l.gyro_dps.z
    )];
    if let Some(a) = l.accel_mg {
        notes.push(format!(
            "{fw} holds no accelerometer misalignment: over +-1 g on every axis the offsets and scales leave up to {:.3}, {:.3}, {:.3} mg (x, y, z)",
            a.x, a.y, a.z
        ));
    }
    if let Some(m) = l.mag_mgauss {
        notes.push(format!(
            "{fw} holds only a symmetric magnetometer matrix: over every field of the part's strength its rotation part leaves up to {:.3}, {:.3}, {:.3} mG (x, y, z)",
            m.x, m.y, m.z
        ));
    }
    if req.sensor_scale.is_some() {
        notes.push(format!(
            "the offsets are in rad/s by --sensor-scale {}: the driver must convert counts by exactly that",
            req.sensor_scale.unwrap_or(0.0)
        ));
    }
    notes
}
