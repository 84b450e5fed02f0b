//! A calibration's parts as a person reads them (`gyro-cal show`, `gyro-registry`): scale factors and their error in ppm
//! of nominal, misalignments in mrad, biases as rates (deg/s and deg/h) or in mg, each with its
//! standard error where the file has one (first-order propagation of the file's own errors).

use crate::cal::CalFile;
use nalgebra::{Matrix3, Vector3};

use crate::params::{AXES, Param, of_file};

/// One line of `show`'s table.
#[derive(Debug, Clone, PartialEq)]
pub struct Quantity {
    /// The part: `gyro`, `accel`, ...
    pub part: String,
    /// What it is: `scale`, `scale_error`, `misalignment`, `bias`, ...
    pub quantity: String,
    /// The axis (`x`), or the pair of axes for a misalignment (`xy`: sensor axis x's
    /// sensitivity to body axis y), or empty.
    pub axis: String,
    /// The value.
    pub value: f64,
    /// Its standard error, when the file gives what it takes.
    pub std_err: Option<f64>,
    /// The value's unit.
    pub unit: String,
}

fn q(
    part: &str,
    quantity: &str,
    axis: &str,
    value: f64,
    std_err: Option<f64>,
    unit: &str,
) -> Quantity {
    Quantity {
        part: part.into(),
        quantity: quantity.into(),
        axis: axis.into(),
        value,
        std_err,
        unit: unit.into(),
    }
}

/// The nominal scale of a unit against deg/s, where it has one (counts have none).
fn nominal_per_dps(unit: &str) -> Option<f64> {
    match unit {
        "deg/s" => Some(1.0),
        "rad/s" => Some(std::f64::consts::PI / 180.0),
        _ => None,
    }
}

/// The standard errors of a part's matrix and bias, as `params` found them.
fn errors(params: &[Param], part: &str) -> (Matrix3<Option<f64>>, Vector3<Option<f64>>) {
    let mut m = Matrix3::from_element(None);
    let mut b = Vector3::from_element(None);
    for p in params.iter().filter(|p| p.part == part) {
        for r in 0..3 {
            if p.name == format!("bias[{}]", AXES[r]) {
                b[r] = p.std_err;
            }
            for c in 0..3 {
                if p.name == format!("matrix[{}][{}]", AXES[r], AXES[c]) {
                    m[(r, c)] = p.std_err;
                }
            }
        }
    }
    (m, b)
}

/// Scale factors, their error against `nominal`, and misalignments of a matrix whose rows are
/// sensor axes and columns body axes.
fn axes_of(
    out: &mut Vec<Quantity>,
    part: &str,
    m: &Matrix3<f64>,
    se: &Matrix3<Option<f64>>,
    unit: &str,
    nominal: Option<f64>,
) {
    for r in 0..3 {
        let (k, sk) = (m[(r, r)], se[(r, r)]);
        out.push(q(part, "scale", AXES[r], k, sk, unit));
        if let Some(n) = nominal {
            out.push(q(
                part,
                "scale_error",
                AXES[r],
                (k / n - 1.0) * 1e6,
                sk.map(|s| s / n * 1e6),
                "ppm",
            ));
        }
    }
    for r in 0..3 {
        for c in (0..3).filter(|&c| c != r) {
            let (k, x) = (m[(r, r)], m[(r, c)]);
            // Sensor axis r's sensitivity to body axis c, over its own scale: a small angle.
            let se = match (se[(r, c)], se[(r, r)]) {
                (Some(sx), Some(sk)) => {
                    Some(((sx / k).powi(2) + (x * sk / (k * k)).powi(2)).sqrt() * 1e3)
                }
                _ => None,
            };
            out.push(q(
                part,
                "misalignment",
                &format!("{}{}", AXES[r], AXES[c]),
                x / k * 1e3,
                se,
                "mrad",
            ));
        }
    }
}

/// The table of one file.
pub fn quantities(file: &CalFile) -> Vec<Quantity> {
    let params = of_file(file);
    let mut out = Vec::new();
    if let CalFile::Gyro(cal) = file {
        let (mse, bse) = errors(&params, "gyro");
        let unit = format!("{} per deg/s", cal.input_unit);
        axes_of(
            &mut out,
            "gyro",
            &cal.matrix,
            &mse,
            &unit,
            nominal_per_dps(&cal.input_unit),
        );
        // The bias as the rate it reads: M^-1 w_0 (what the correction takes off).
        // The correction of a zero reading is -M^-1 w_0.
        let rate_zero = cal.correct_gyro([0.0; 3], None);
        for r in 0..3 {
            out.push(q(
                "gyro",
                "bias",
                AXES[r],
                cal.bias[r],
                bse[r],
                &cal.input_unit,
            ));
            let dps = -rate_zero[r];
            let se = bse[r].map(|s| s / cal.matrix[(r, r)].abs());
            out.push(q("gyro", "bias_rate", AXES[r], dps, se, "deg/s"));
            out.push(q(
                "gyro",
                "bias_rate",
                AXES[r],
                dps * 3600.0,
                se.map(|s| s * 3600.0),
                "deg/h",
            ));
        }
        if let Some(a) = &cal.accel {
            let (mse, bse) = errors(&params, "accel");
            axes_of(&mut out, "accel", &a.matrix, &mse, "g per g", Some(1.0));
            for r in 0..3 {
                out.push(q(
                    "accel",
                    "bias",
                    AXES[r],
                    a.bias[r] * 1e3,
                    bse[r].map(|s| s * 1e3),
                    "mg",
                ));
            }
        }
    }
    // What has no reading of its own above is shown as the file holds it.
    let shown = |p: &Param| {
        matches!(p.part, "gyro" | "accel")
            && (p.name.starts_with("matrix") || p.name.starts_with("bias["))
    };
    for p in params
        .iter()
        .filter(|p| !(matches!(file, CalFile::Gyro(_)) && shown(p)))
    {
        out.push(q(p.part, &p.name, "", p.value, p.std_err, &p.unit));
    }
    out
}
