//! A calibration file as a list of parameters, each with its standard error where the file
//! states one: what `gyro-cal diff` compares and [`crate::readings`] starts from.
//!
//! Where the standard errors are: the rate test's `stderr` (`matrix` and `bias`, in the file's
//! own terms), the thermal fit's `thermal.bias_std_err` and `bias_poly_std_err`, and the
//! multi-position fit's `multi_position.gyro.bias_std_err` and `.accel.bias_std_err` (its
//! matrices' errors are of the correction, not of the file's matrix, and are not carried over).

use crate::cal::{CalFile, Calibration, MagFile, TemperatureModel};
use nalgebra::{Matrix3, Vector3};
use serde_json::Value;

/// The axes' names, in order.
pub const AXES: [&str; 3] = ["x", "y", "z"];

/// One number of a calibration file.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// The part it belongs to: `gyro`, `accel`, `mag`, `temperature`, `accel.temperature`.
    pub part: &'static str,
    /// Its name within the part: `matrix[x][y]`, `bias[z]`, `bias_poly[2][x]`, `t_ref_c`.
    pub name: String,
    /// Its value, in `unit`.
    pub value: f64,
    /// Its standard error, where the file states it.
    pub std_err: Option<f64>,
    /// Its unit, as the file's parts state them.
    pub unit: String,
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite() && *x >= 0.0)
}

/// `v[i]` of a JSON array of numbers, or of an array of arrays with `j`.
fn at(v: Option<&Value>, i: usize, j: Option<usize>) -> Option<f64> {
    let row = v?.get(i)?;
    match j {
        None => num(row),
        Some(j) => num(row.get(j)?),
    }
}

fn push_matrix(
    out: &mut Vec<Param>,
    part: &'static str,
    m: &Matrix3<f64>,
    se: Option<&Value>,
    unit: &str,
) {
    for r in 0..3 {
        for c in 0..3 {
            out.push(Param {
                part,
                name: format!("matrix[{}][{}]", AXES[r], AXES[c]),
                value: m[(r, c)],
                std_err: at(se, r, Some(c)),
                unit: unit.to_string(),
            });
        }
    }
}

fn push_vector(
    out: &mut Vec<Param>,
    part: &'static str,
    name: &str,
    v: &Vector3<f64>,
    se: Option<&Value>,
    unit: &str,
) {
    for (i, axis) in AXES.iter().enumerate() {
        out.push(Param {
            part,
            name: format!("{name}[{axis}]"),
            value: v[i],
            std_err: at(se, i, None),
            unit: unit.to_string(),
        });
    }
}

fn push_temperature(
    out: &mut Vec<Param>,
    part: &'static str,
    t: &TemperatureModel,
    poly_se: Option<&Value>,
    unit: &str,
) {
    for (name, v) in [
        ("t_ref_c", t.t_ref_c),
        ("t_min_c", t.t_min_c),
        ("t_max_c", t.t_max_c),
    ] {
        out.push(Param {
            part,
            name: name.into(),
            value: v,
            std_err: None,
            unit: "deg C".into(),
        });
    }
    for (k, c) in t.bias_poly.iter().enumerate() {
        let se = poly_se.and_then(|p| p.get(k));
        push_vector(
            out,
            part,
            &format!("bias_poly[{}]", k + 1),
            c,
            se,
            &format!("{unit}/degC^{}", k + 1),
        );
    }
}

/// Every parameter of a gyro calibration file, in the file's order of parts.
pub fn of_calibration(cal: &Calibration) -> Vec<Param> {
    let mut out = Vec::new();
    let se = cal.extra.get("stderr");
    let thermal = cal.extra.get("thermal");
    let multi = cal.extra.get("multi_position");
    let unit = &cal.input_unit;
    push_matrix(
        &mut out,
        "gyro",
        &cal.matrix,
        se.and_then(|s| s.get("matrix")),
        &format!("{unit} per {}", cal.output_unit),
    );
    let bias_se = se
        .and_then(|s| s.get("bias"))
        .or_else(|| thermal.and_then(|t| t.get("bias_std_err")))
        .or_else(|| multi.and_then(|m| m.get("gyro")?.get("bias_std_err")));
    push_vector(&mut out, "gyro", "bias", &cal.bias, bias_se, unit);
    if let Some(a) = &cal.accel {
        push_matrix(&mut out, "accel", &a.matrix, None, "g per g");
        let se = multi.and_then(|m| m.get("accel")?.get("bias_std_err"));
        push_vector(&mut out, "accel", "bias", &a.bias, se, "g");
        if let Some(t) = &a.temperature {
            push_temperature(&mut out, "accel.temperature", t, None, "g");
        }
    }
    if let Some(g) = &cal.g_sensitivity {
        push_matrix(&mut out, "g_sensitivity", g, None, &format!("{unit} per g"));
    }
    if let Some(m) = &cal.mag {
        push_mag(&mut out, m.matrix, m.bias, m.field);
    }
    if let Some(t) = &cal.temperature {
        let poly_se = thermal.and_then(|t| t.get("bias_poly_std_err"));
        push_temperature(&mut out, "temperature", t, poly_se, unit);
    }
    out
}

fn push_mag(out: &mut Vec<Param>, matrix: Matrix3<f64>, bias: Vector3<f64>, field: f64) {
    push_matrix(out, "mag", &matrix, None, "per unit");
    push_vector(out, "mag", "bias", &bias, None, "input unit");
    out.push(Param {
        part: "mag",
        name: "field".into(),
        value: field,
        std_err: None,
        unit: "input unit".into(),
    });
}

/// Every parameter of a file of either kind.
pub fn of_file(file: &CalFile) -> Vec<Param> {
    match file {
        CalFile::Gyro(c) => of_calibration(c),
        CalFile::Mag(m) => of_mag_file(m),
    }
}

fn of_mag_file(m: &MagFile) -> Vec<Param> {
    let mut out = Vec::new();
    push_mag(&mut out, m.mag.matrix, m.mag.bias, m.mag.field);
    out
}
