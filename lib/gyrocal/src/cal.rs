//! The calibration model of the paper's eq. (1) and the file of contract section 2.
//!
//! The gyro measures `w_g = M w_b + w_0` (M: row = sensor axis, column = body input axis; w_0 the
//! zero bias in the input unit). [`Calibration::correct_gyro`] inverts it, `w_b = M^-1 (w_g - w_0)`,
//! with the inverse formed once when the file is loaded, so every record costs one
//! matrix-vector product. Optional parts: an accelerometer model `a = A^-1 (a_raw - a_0)`, a gyro
//! g-sensitivity G with `w_b = M^-1 (w_g - w_0 - G a)`, and a magnetometer model
//! `m = S^-1 (m_raw - b_m)` (contract section 8.2), which is also a file of its own
//! ([`MagFile`], kind `gyrocal.mag.v1`). [`CalFile::from_json_str`] reads either kind.
//!
//! ```
//! use gyrocal::cal::Calibration;
//! let json = r#"{"kind":"gyrocal.gyro.v1","matrix":[[2,0,0],[0,2,0],[0,0,2]],
//!                "bias":[1,1,1],"input_unit":"counts","output_unit":"deg/s"}"#;
//! let cal = Calibration::from_json_str(json, "cal.json").unwrap();
//! let w = cal.correct_gyro([3.0, 5.0, 1.0], None);
//! assert_eq!(w, [1.0, 2.0, 0.0]);
//! ```

use nalgebra::{Matrix3, Vector3};
use serde_json::{Map, Value, json};

use crate::error::{Error, Result};

/// The `kind` this version reads and writes.
pub const KIND: &str = "gyrocal.gyro.v1";

/// The `kind` of a file that holds only the magnetometer part.
pub const MAG_KIND: &str = "gyrocal.mag.v1";

/// The only unit gyro-apply produces (contract section 1: deg/s after gyro-apply).
pub const OUTPUT_UNIT: &str = "deg/s";

/// Input units a calibration may declare.
pub const INPUT_UNITS: &[&str] = &["counts", "deg/s", "rad/s"];

/// Below this reciprocal condition number (smallest over largest singular value) a matrix is
/// treated as singular: a 3x3 f64 solve then loses more than 12 of its ~16 digits.
pub const MIN_RCOND: f64 = 1e-12;

/// A 3x3 matrix as the file writes it: an array of its rows.
pub fn matrix_json(m: &Matrix3<f64>) -> Value {
    Value::Array(
        (0..3)
            .map(|r| json!([m[(r, 0)], m[(r, 1)], m[(r, 2)]]))
            .collect(),
    )
}

/// A vector as an array of its three elements.
pub fn vector_json(v: &Vector3<f64>) -> Value {
    json!([v.x, v.y, v.z])
}

/// The gyro bias against temperature (contract section 8.3): at temperature T the bias is
/// `bias + sum_k bias_poly[k-1] (clamp(T, t_min_c, t_max_c) - t_ref_c)^k`, in the input unit.
#[derive(Debug, Clone, PartialEq)]
pub struct TemperatureModel {
    /// The reference temperature, deg C: the bias is `bias` there.
    pub t_ref_c: f64,
    /// The lowest temperature the fit covered, deg C: colder is held at it.
    pub t_min_c: f64,
    /// The highest temperature the fit covered, deg C: warmer is held at it.
    pub t_max_c: f64,
    /// Row k - 1 holds the coefficients of `(T - t_ref)^k`.
    pub bias_poly: Vec<Vector3<f64>>,
}

/// The most terms a temperature polynomial may have: beyond the fifth power a fit over any
/// sensor's range is rounding (PX4 and ArduPilot stop at the third).
pub const MAX_TEMPERATURE_TERMS: usize = 6;

impl TemperatureModel {
    /// Validated: a finite range that holds the reference, finite coefficients, at most
    /// [`MAX_TEMPERATURE_TERMS`] of them.
    pub fn new(
        t_ref_c: f64,
        t_min_c: f64,
        t_max_c: f64,
        bias_poly: Vec<Vector3<f64>>,
        place: &str,
    ) -> Result<Self> {
        let plausible = |v: f64| v.is_finite() && v.abs() <= 1000.0;
        if !(plausible(t_ref_c) && plausible(t_min_c) && plausible(t_max_c)) {
            return Err(Error::usage(
                place,
                "temperature: t_ref_c, t_min_c and t_max_c must be finite temperatures (deg C, within +-1000)",
            ));
        }
        if !(t_min_c <= t_ref_c && t_ref_c <= t_max_c) {
            return Err(Error::usage(
                place,
                format!(
                    "temperature: t_ref_c {t_ref_c} is not within [t_min_c, t_max_c] = [{t_min_c}, {t_max_c}]"
                ),
            ));
        }
        if bias_poly.len() > MAX_TEMPERATURE_TERMS {
            return Err(Error::usage(
                place,
                format!(
                    "temperature: bias_poly has {} terms, at most {MAX_TEMPERATURE_TERMS} are read",
                    bias_poly.len()
                ),
            ));
        }
        for (k, c) in bias_poly.iter().enumerate() {
            check_vector(c, place, &format!("temperature.bias_poly[{k}]"))?;
        }
        Ok(TemperatureModel {
            t_ref_c,
            t_min_c,
            t_max_c,
            bias_poly,
        })
    }

    /// The bias at `temp_c` less the bias at the reference, in the input unit.
    pub fn bias_change(&self, temp_c: f64) -> Vector3<f64> {
        let d = temp_c.clamp(self.t_min_c, self.t_max_c) - self.t_ref_c;
        let mut power = 1.0;
        let mut out = Vector3::zeros();
        for c in &self.bias_poly {
            power *= d;
            out += c * power;
        }
        out
    }

    /// The model as the file holds it.
    pub fn to_json(&self) -> Value {
        json!({
            "t_ref_c": self.t_ref_c,
            "t_min_c": self.t_min_c,
            "t_max_c": self.t_max_c,
            "bias_poly": self.bias_poly.iter().map(|c| json!([c.x, c.y, c.z])).collect::<Vec<_>>(),
        })
    }

    fn from_json(v: Value, place: &str) -> Result<Self> {
        let bad = |what: &str| Error::usage(place, format!("temperature: {what}"));
        let Value::Object(o) = v else {
            return Err(bad(
                "expected an object with t_ref_c, t_min_c, t_max_c and bias_poly",
            ));
        };
        let num = |k: &str| {
            o.get(k)
                .and_then(Value::as_f64)
                .ok_or_else(|| bad(&format!("{k} must be a number")))
        };
        let (t_ref, t_min, t_max) = (num("t_ref_c")?, num("t_min_c")?, num("t_max_c")?);
        let rows = o
            .get("bias_poly")
            .and_then(Value::as_array)
            .ok_or_else(|| bad("bias_poly must be an array of [x, y, z] rows"))?;
        let mut poly = Vec::with_capacity(rows.len());
        for (k, r) in rows.iter().enumerate() {
            let row = r
                .as_array()
                .filter(|a| a.len() == 3)
                .ok_or_else(|| bad(&format!("bias_poly[{k}] must be an array of three numbers")))?;
            let mut c = Vector3::zeros();
            for (i, x) in row.iter().enumerate() {
                c[i] = x
                    .as_f64()
                    .ok_or_else(|| bad(&format!("bias_poly[{k}][{i}] is not a number")))?;
            }
            poly.push(c);
        }
        if let Some(extra) = o
            .keys()
            .find(|k| !["t_ref_c", "t_min_c", "t_max_c", "bias_poly"].contains(&k.as_str()))
        {
            return Err(bad(&format!("unknown key {extra:?}")));
        }
        TemperatureModel::new(t_ref, t_min, t_max, poly, place)
    }
}

/// A loaded, validated calibration.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// `M` of eq. (1): rows sensor axes, columns body axes, input units per output unit.
    pub matrix: Matrix3<f64>,
    /// `w_0` of eq. (1), the zero bias, input units.
    pub bias: Vector3<f64>,
    /// The unit of the raw rates (`raw`, `deg/s`, ...).
    pub input_unit: String,
    /// The unit of the corrected rates (`deg/s`).
    pub output_unit: String,
    /// The accelerometer part, when the file has one.
    pub accel: Option<AccelModel>,
    /// The gyro's sensitivity to specific force, input units per g, when the file has one.
    pub g_sensitivity: Option<Matrix3<f64>>,
    /// The magnetometer part, when the file has one.
    pub mag: Option<MagModel>,
    /// The gyro bias against temperature (contract section 8.3).
    pub temperature: Option<TemperatureModel>,
    /// Keys this version does not interpret (uncertainties, fit report, provenance), kept in
    /// order so that a rewritten file still carries them.
    pub extra: Map<String, Value>,
    /// The matrix's inverse, formed once (see [`checked_inverse`]).
    inv: Matrix3<f64>,
}

/// The optional accelerometer part: `a_raw = A a + a_0`, in g, with `a_0` moving with the
/// temperature when the part has a `temperature` of its own (the same model as the gyro's).
#[derive(Debug, Clone)]
pub struct AccelModel {
    /// `A`: rows sensor axes, columns body axes.
    pub matrix: Matrix3<f64>,
    /// `a_0`, g.
    pub bias: Vector3<f64>,
    /// The change of `a_0` with temperature (`gyro-fitk thermal` on `ax ay az`).
    pub temperature: Option<TemperatureModel>,
    /// The matrix's inverse, formed once (see [`checked_inverse`]).
    inv: Matrix3<f64>,
}

impl AccelModel {
    /// The part of MATRIX and BIAS, refused (naming PLACE) when the matrix cannot be inverted.
    pub fn new(matrix: Matrix3<f64>, bias: Vector3<f64>, place: &str) -> Result<Self> {
        let inv = checked_inverse(&matrix, place, "accel.matrix")?;
        Ok(AccelModel {
            inv,
            matrix,
            bias,
            temperature: None,
        })
    }

    /// Corrected specific force in g.
    pub fn correct(&self, a_raw: [f64; 3]) -> [f64; 3] {
        self.correct_at(a_raw, None)
    }

    /// Corrected specific force in g at a temperature (deg C): the bias is the part's at that
    /// temperature when it has a temperature model.
    pub fn correct_at(&self, a_raw: [f64; 3], temp_c: Option<f64>) -> [f64; 3] {
        let mut rhs = Vector3::from(a_raw) - self.bias;
        if let (Some(t), Some(temp)) = (&self.temperature, temp_c) {
            rhs -= t.bias_change(temp);
        }
        apply_inverse(&self.inv, &rhs)
    }

    /// The part as the file holds it.
    pub fn to_json(&self) -> Value {
        let mut v = json!({"matrix": matrix_json(&self.matrix), "bias": vector_json(&self.bias)});
        if let (Some(t), Value::Object(o)) = (&self.temperature, &mut v) {
            o.insert("temperature".into(), t.to_json());
        }
        v
    }
}

/// The magnetometer part: `m_raw = S m + b_m`, corrected `m = S^-1 (m_raw - b_m)`, whose
/// strength is `field` (all in the input's unit).
#[derive(Debug, Clone)]
pub struct MagModel {
    /// `S`: rows sensor axes, columns body axes.
    pub matrix: Matrix3<f64>,
    /// `b_m`, the hard-iron offset.
    pub bias: Vector3<f64>,
    /// The strength of the corrected field.
    pub field: f64,
    /// The unit of the raw field, when the file states it (`mag.input_unit`: one of
    /// [`MAG_UNITS`]); the corrected field is in the same unit.
    pub input_unit: Option<String>,
    /// The matrix's inverse, formed once (see [`checked_inverse`]).
    inv: Matrix3<f64>,
}

/// The magnetometer units a file may state (contract section 9.2).
pub const MAG_UNITS: &[&str] = &["uT", "gauss", "mG", "counts"];

/// Gauss per unit of a physical magnetometer unit (1 gauss = 100 uT = 1000 mG).
pub fn gauss_per(unit: &str) -> Option<f64> {
    match unit {
        "uT" => Some(0.01),
        "gauss" => Some(1.0),
        "mG" => Some(1e-3),
        _ => None,
    }
}

/// Refuses a magnetometer unit not in [`MAG_UNITS`], naming PLACE.
pub fn check_mag_unit(unit: &str, place: &str) -> Result<()> {
    if MAG_UNITS.contains(&unit) {
        Ok(())
    } else {
        Err(Error::usage(
            place,
            format!(
                "mag.input_unit: unknown unit {} (known: {})",
                gyrocal_core::shown(unit),
                MAG_UNITS.join(", ")
            ),
        ))
    }
}

impl MagModel {
    /// The part of MATRIX, BIAS and FIELD, refused (naming PLACE) when the matrix cannot be inverted or the field is not a positive number.
    pub fn new(matrix: Matrix3<f64>, bias: Vector3<f64>, field: f64, place: &str) -> Result<Self> {
        let inv = checked_inverse(&matrix, place, "mag.matrix")?;
        check_vector(&bias, place, "mag.bias")?;
        if !(field.is_finite() && field > 0.0) {
            return Err(Error::usage(
                place,
                format!("mag.field: {field}, but a field strength is finite and above zero"),
            ));
        }
        Ok(MagModel {
            inv,
            matrix,
            bias,
            field,
            input_unit: None,
        })
    }

    /// The corrected field.
    pub fn correct(&self, m_raw: [f64; 3]) -> [f64; 3] {
        apply_inverse(&self.inv, &(Vector3::from(m_raw) - self.bias))
    }

    /// The part as the file holds it.
    pub fn to_json(&self) -> Value {
        let mut v = json!({"matrix": matrix_json(&self.matrix), "bias": vector_json(&self.bias), "field": self.field});
        if let (Some(u), Value::Object(o)) = (&self.input_unit, &mut v) {
            o.insert("input_unit".into(), json!(u));
        }
        v
    }

    fn from_json(v: Value, place: &str) -> Result<Self> {
        let Value::Object(mut m) = v else {
            return Err(Error::usage(
                place,
                "mag: expected an object with \"matrix\", \"bias\" and \"field\"",
            ));
        };
        let matrix = take_matrix(&mut m, "matrix", place).map_err(|e| prefix(e, "mag."))?;
        let bias = take_vector(&mut m, "bias", place).map_err(|e| prefix(e, "mag."))?;
        let field = match m.shift_remove("field") {
            Some(f) => number(&f, "mag.field", place)?,
            None => return Err(Error::usage(place, "mag.field: missing")),
        };
        let input_unit = match m.shift_remove("input_unit") {
            Some(Value::String(u)) => {
                check_mag_unit(&u, place)?;
                Some(u)
            }
            Some(_) => return Err(Error::usage(place, "mag.input_unit: not a string")),
            None => None,
        };
        let mut part = MagModel::new(matrix, bias, field, place)?;
        part.input_unit = input_unit;
        Ok(part)
    }
}

/// A file that holds only the magnetometer part (kind `gyrocal.mag.v1`).
#[derive(Debug, Clone)]
pub struct MagFile {
    /// The magnetometer part.
    pub mag: MagModel,
    /// Keys this version does not interpret, kept in order.
    pub extra: Map<String, Value>,
}

impl MagFile {
    /// The file as JSON.
    pub fn to_json(&self) -> Value {
        let mut obj = Map::new();
        obj.insert("kind".into(), json!(MAG_KIND));
        obj.insert("mag".into(), self.mag.to_json());
        for (k, v) in &self.extra {
            obj.insert(k.clone(), v.clone());
        }
        Value::Object(obj)
    }
}

/// A calibration file of either kind.
#[derive(Debug, Clone)]
pub enum CalFile {
    /// A gyro calibration (kind `gyrocal.gyro.v1`), with its optional parts.
    Gyro(Box<Calibration>),
    /// A magnetometer calibration alone (kind `gyrocal.mag.v1`).
    Mag(Box<MagFile>),
}

impl CalFile {
    /// Parses and validates the JSON text of a file of either kind; `place` names it in
    /// errors, every one a usage error (the file was named on the command line).
    pub fn from_json_str(text: &str, place: &str) -> Result<Self> {
        let mut obj = parse_object(text, place)?;
        match obj.get("kind").and_then(Value::as_str) {
            Some(MAG_KIND) => {
                obj.shift_remove("kind");
                let v = obj
                    .shift_remove("mag")
                    .ok_or_else(|| Error::usage(place, "mag: missing"))?;
                Ok(CalFile::Mag(Box::new(MagFile {
                    mag: MagModel::from_json(v, place)?,
                    extra: obj,
                })))
            }
            _ => Ok(CalFile::Gyro(Box::new(Calibration::from_object(
                obj, place,
            )?))),
        }
    }

    /// The magnetometer part, of either kind.
    pub fn mag(&self) -> Option<&MagModel> {
        match self {
            CalFile::Gyro(c) => c.mag.as_ref(),
            CalFile::Mag(m) => Some(&m.mag),
        }
    }

    /// The file's JSON.
    pub fn to_json(&self) -> Value {
        match self {
            CalFile::Gyro(c) => c.to_json(),
            CalFile::Mag(m) => m.to_json(),
        }
    }

    /// The file's text, laid out as [`Calibration::to_json_string`] lays it out.
    pub fn to_json_string(&self) -> String {
        match self {
            CalFile::Gyro(c) => c.to_json_string(),
            CalFile::Mag(m) => layout(&m.to_json()),
        }
    }
}

/// Parses a file's JSON object; a key given twice is refused (contract section 2).
fn parse_object(text: &str, place: &str) -> Result<Map<String, Value>> {
    let value = crate::json::parse(text).map_err(|e| match e.classify() {
        serde_json::error::Category::Data => Error::usage(place, e.to_string()),
        _ => Error::usage(place, format!("not valid JSON: {e}")),
    })?;
    let Value::Object(obj) = value else {
        return Err(Error::usage(place, "expected a JSON object"));
    };
    Ok(obj)
}

/// The inverse of a matrix that passed [`check_matrix`], formed once per file: a correction
/// is then one matrix-vector product per record. A solve with the LU factors was a tenth of
/// gyro-apply's time with a magnetometer part (perf on a million records; the CHANGELOG has
/// the figures). The inverse is formed from the LU factors too, column by column, so a
/// matrix of any scale (1e150 times the identity, whose determinant overflows) inverts as
/// well as it solves; the matrices are checked to be far from singular, and for those the
/// product's error is of the order of the solve's (both are bounded by the condition number
/// times the rounding unit). An inverse that is not finite (a matrix of subnormal elements)
/// is refused with the file's key.
fn checked_inverse(m: &Matrix3<f64>, place: &str, key: &str) -> Result<Matrix3<f64>> {
    check_matrix(m, place, key)?;
    match m.lu().try_inverse() {
        Some(inv) if inv.iter().all(|v| v.is_finite()) => Ok(inv),
        _ => Err(Error::usage(
            place,
            format!("{key}: its inverse is beyond the range of f64 (elements too small)"),
        )),
    }
}

fn apply_inverse(inv: &Matrix3<f64>, b: &Vector3<f64>) -> [f64; 3] {
    let x = inv * b;
    [x.x, x.y, x.z]
}

fn check_vector(v: &Vector3<f64>, place: &str, key: &str) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::usage(
            place,
            format!("{key}: has a non-finite element"),
        ))
    }
}

fn check_matrix(m: &Matrix3<f64>, place: &str, key: &str) -> Result<()> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::usage(
            place,
            format!("{key}: has a non-finite element"),
        ));
    }
    // The condition number does not depend on the scale, but the SVD's arithmetic does: a
    // matrix of 1e-200 would underflow in it and look singular. Scaled to a largest element
    // of 1 first, any finite matrix is judged by its shape alone.
    let largest = m.amax();
    if largest == 0.0 {
        return Err(Error::usage(place, format!("{key}: every element is zero")));
    }
    let sv = (m / largest).singular_values();
    let (max, min) = (sv.max(), sv.min());
    if min / max < MIN_RCOND {
        return Err(Error::usage(
            place,
            format!(
                "{key}: singular (reciprocal condition number {:.3e}, needs at least {MIN_RCOND:e})",
                min / max
            ),
        ));
    }
    Ok(())
}

impl Calibration {
    /// A calibration from its parts, validated.
    pub fn new(
        matrix: Matrix3<f64>,
        bias: Vector3<f64>,
        input_unit: &str,
        place: &str,
    ) -> Result<Self> {
        let inv = checked_inverse(&matrix, place, "matrix")?;
        check_vector(&bias, place, "bias")?;
        check_input_unit(input_unit, place)?;
        Ok(Calibration {
            inv,
            matrix,
            bias,
            input_unit: input_unit.to_string(),
            output_unit: OUTPUT_UNIT.to_string(),
            accel: None,
            g_sensitivity: None,
            mag: None,
            temperature: None,
            extra: Map::new(),
        })
    }

    /// A calibration a fit produced: validated as [`Calibration::new`] does, but a matrix that
    /// cannot be inverted is what the data gave (exit 1), not a bad file (exit 2); only the
    /// unit, the user's choice, stays a usage error.
    pub fn fitted(
        matrix: Matrix3<f64>,
        bias: Vector3<f64>,
        input_unit: &str,
        place: &str,
    ) -> Result<Self> {
        check_input_unit(input_unit, place)?;
        Self::new(matrix, bias, input_unit, place)
            .map_err(|e| Error::data(place, e.what().to_string()))
    }

    /// Parses and validates the JSON text of a calibration file; `place` names it in errors.
    pub fn from_json_str(text: &str, place: &str) -> Result<Self> {
        Self::from_object(parse_object(text, place)?, place)
    }

    fn from_object(mut obj: Map<String, Value>, place: &str) -> Result<Self> {
        let kind = take_str(&mut obj, "kind", place)?;
        if kind == MAG_KIND {
            return Err(Error::usage(
                place,
                format!(
                    "kind: {MAG_KIND:?} holds only the magnetometer part; a gyro calibration ({KIND:?}) is needed here"
                ),
            ));
        }
        if kind != KIND {
            return Err(Error::usage(
                place,
                format!(
                    "kind: unknown calibration kind {kind:?} (this version reads {KIND:?} and {MAG_KIND:?})"
                ),
            ));
        }
        let matrix = take_matrix(&mut obj, "matrix", place)?;
        let bias = take_vector(&mut obj, "bias", place)?;
        let input_unit = take_str(&mut obj, "input_unit", place)?;
        let output_unit = take_str(&mut obj, "output_unit", place)?;
        if output_unit != OUTPUT_UNIT {
            return Err(Error::usage(
                place,
                format!(
                    "output_unit: {output_unit:?} does not match the toolkit's corrected unit {OUTPUT_UNIT:?}"
                ),
            ));
        }
        let mut cal = Calibration::new(matrix, bias, &input_unit, place)?;
        if let Some(v) = obj.shift_remove("accel") {
            let Value::Object(mut a) = v else {
                return Err(Error::usage(
                    place,
                    "accel: expected an object with \"matrix\" and \"bias\"",
                ));
            };
            let m = take_matrix(&mut a, "matrix", place).map_err(|e| prefix(e, "accel."))?;
            let b = take_vector(&mut a, "bias", place).map_err(|e| prefix(e, "accel."))?;
            if let Some(unit) = a.get("unit").and_then(Value::as_str)
                && unit != "g"
            {
                return Err(Error::usage(
                    place,
                    format!("accel.unit: {unit:?}, but specific force is in g"),
                ));
            }
            let mut model = AccelModel::new(m, b, place)?;
            if let Some(t) = a.shift_remove("temperature") {
                model.temperature =
                    Some(TemperatureModel::from_json(t, place).map_err(|e| prefix(e, "accel."))?);
            }
            cal.accel = Some(model);
        }
        if obj.contains_key("g_sensitivity") {
            let g = take_matrix(&mut obj, "g_sensitivity", place)?;
            if g.iter().any(|v| !v.is_finite()) {
                return Err(Error::usage(
                    place,
                    "g_sensitivity: has a non-finite element",
                ));
            }
            cal.g_sensitivity = Some(g);
        }
        if let Some(v) = obj.shift_remove("mag") {
            cal.mag = Some(MagModel::from_json(v, place)?);
        }
        if let Some(v) = obj.shift_remove("temperature") {
            cal.temperature = Some(TemperatureModel::from_json(v, place)?);
        }
        cal.extra = obj;
        Ok(cal)
    }

    /// The corrected body rate in the output unit. `accel` (in g, already corrected when the
    /// file has an accelerometer part) is used only when the file has a g-sensitivity.
    pub fn correct_gyro(&self, w_g: [f64; 3], accel: Option<[f64; 3]>) -> [f64; 3] {
        self.correct_gyro_at(w_g, accel, None)
    }

    /// [`Calibration::correct_gyro`] at a temperature (deg C): the bias is the file's at that
    /// temperature when it has a temperature part (the caller supplies the `temp` column
    /// whenever it does).
    pub fn correct_gyro_at(
        &self,
        w_g: [f64; 3],
        accel: Option<[f64; 3]>,
        temp_c: Option<f64>,
    ) -> [f64; 3] {
        let mut rhs = Vector3::from(w_g) - self.bias;
        if let (Some(t), Some(temp)) = (&self.temperature, temp_c) {
            rhs -= t.bias_change(temp);
        }
        if let (Some(g), Some(a)) = (&self.g_sensitivity, accel) {
            rhs -= g * Vector3::from(a);
        }
        apply_inverse(&self.inv, &rhs)
    }

    /// The file's JSON, with the extra keys after the fixed ones.
    pub fn to_json(&self) -> Value {
        let rows = matrix_json;
        let mut obj = Map::new();
        obj.insert("kind".into(), json!(KIND));
        obj.insert("matrix".into(), rows(&self.matrix));
        obj.insert(
            "bias".into(),
            json!([self.bias.x, self.bias.y, self.bias.z]),
        );
        obj.insert("input_unit".into(), json!(self.input_unit));
        obj.insert("output_unit".into(), json!(self.output_unit));
        if let Some(a) = &self.accel {
            obj.insert("accel".into(), a.to_json());
        }
        if let Some(g) = &self.g_sensitivity {
            obj.insert("g_sensitivity".into(), rows(g));
        }
        if let Some(m) = &self.mag {
            obj.insert("mag".into(), m.to_json());
        }
        if let Some(t) = &self.temperature {
            obj.insert("temperature".into(), t.to_json());
        }
        for (k, v) in &self.extra {
            obj.insert(k.clone(), v.clone());
        }
        Value::Object(obj)
    }

    /// The file's text: one key per line, each value on that line (so a matrix reads as its
    /// rows), except arrays of objects (the fit's plateaus), one element per line.
    pub fn to_json_string(&self) -> String {
        layout(&self.to_json())
    }
}

/// The text of a calibration file's object: one key per line, each value on that line (so a
/// matrix reads as its rows), except arrays of objects (the fit's plateaus), one element per
/// line.
fn layout(value: &Value) -> String {
    // Serialising a Value made of maps, arrays, strings and finite numbers cannot fail.
    let compact = |v: &Value| serde_json::to_string(v).unwrap_or_default();
    let Value::Object(obj) = value else {
        return String::new();
    };
    let mut s = String::from("{\n");
    for (i, (k, v)) in obj.iter().enumerate() {
        s += &format!("  {}: ", compact(&Value::String(k.clone())));
        match v {
            Value::Array(items) if !items.is_empty() && items.iter().all(Value::is_object) => {
                s += "[\n";
                for (j, item) in items.iter().enumerate() {
                    s += &format!(
                        "    {}{}\n",
                        compact(item),
                        if j + 1 < items.len() { "," } else { "" }
                    );
                }
                s += "  ]";
            }
            _ => s += &compact(v),
        }
        s += if i + 1 < obj.len() { ",\n" } else { "\n" };
    }
    s += "}\n";
    s
}

fn check_input_unit(unit: &str, place: &str) -> Result<()> {
    if INPUT_UNITS.contains(&unit) {
        Ok(())
    } else {
        Err(Error::usage(
            place,
            format!(
                "input_unit: unknown unit {unit:?} (known: {})",
                INPUT_UNITS.join(", ")
            ),
        ))
    }
}

fn prefix(e: Error, p: &str) -> Error {
    let place = e.place().unwrap_or("").to_string();
    Error::usage(place, format!("{p}{}", e.what()))
}

fn take_str(obj: &mut Map<String, Value>, key: &str, place: &str) -> Result<String> {
    match obj.shift_remove(key) {
        Some(Value::String(s)) => Ok(s),
        Some(other) => Err(Error::usage(
            place,
            format!("{key}: expected a string, found {other}"),
        )),
        None => Err(Error::usage(place, format!("{key}: missing"))),
    }
}

fn number(v: &Value, key: &str, place: &str) -> Result<f64> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(Error::usage(
            place,
            format!("{key}: expected a finite number, found {v}"),
        )),
    }
}

fn take_vector(obj: &mut Map<String, Value>, key: &str, place: &str) -> Result<Vector3<f64>> {
    let v = obj
        .shift_remove(key)
        .ok_or_else(|| Error::usage(place, format!("{key}: missing")))?;
    match v.as_array() {
        Some(a) if a.len() == 3 => Ok(Vector3::new(
            number(&a[0], key, place)?,
            number(&a[1], key, place)?,
            number(&a[2], key, place)?,
        )),
        _ => Err(Error::usage(
            place,
            format!("{key}: expected an array of 3 numbers, found {v}"),
        )),
    }
}

fn take_matrix(obj: &mut Map<String, Value>, key: &str, place: &str) -> Result<Matrix3<f64>> {
    let v = obj
        .shift_remove(key)
        .ok_or_else(|| Error::usage(place, format!("{key}: missing")))?;
    let shape = || {
        Error::usage(
            place,
            format!("{key}: expected 3 rows of 3 numbers, found {v}"),
        )
    };
    let rows = v.as_array().filter(|r| r.len() == 3).ok_or_else(shape)?;
    let mut m = Matrix3::zeros();
    for (r, row) in rows.iter().enumerate() {
        let cols = row.as_array().filter(|c| c.len() == 3).ok_or_else(shape)?;
        for (c, x) in cols.iter().enumerate() {
            m[(r, c)] = number(x, &format!("{key}[{r}][{c}]"), place)?;
        }
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn file(matrix: &str, extra: &str) -> String {
        format!(
            r#"{{"kind":"gyrocal.gyro.v1","matrix":{matrix},"bias":[1,2,3],"input_unit":"counts","output_unit":"deg/s"{extra}}}"#
        )
    }

    #[test]
    fn correction_inverts_the_forward_model() {
        // M w_b + w_0 computed by hand-expanded products (not by the library's solve), then
        // corrected: the body rate must come back to rounding level (a 3x3 solve of a
        // well-conditioned matrix loses a few ulps; 1e-12 relative is far above that).
        let m = [[0.9, 0.01, -0.02], [0.005, 1.1, 0.03], [-0.01, 0.02, 1.05]];
        let cal = Calibration::from_json_str(&file(&serde_json::to_string(&m).unwrap(), ""), "t")
            .unwrap();
        let wb = [12.5, -40.0, 99.0];
        let wg: Vec<f64> = (0..3)
            .map(|r| m[r][0] * wb[0] + m[r][1] * wb[1] + m[r][2] * wb[2] + [1.0, 2.0, 3.0][r])
            .collect();
        let got = cal.correct_gyro([wg[0], wg[1], wg[2]], None);
        for i in 0..3 {
            assert_relative_eq!(got[i], wb[i], max_relative = 1e-12);
        }
    }

    #[test]
    fn matrices_of_any_scale_invert_and_subnormal_ones_are_refused() {
        // s times the identity: the correction is (w_g - w_0) / s element by
        // element, up to the rounding of 1/s and of one product (a few ulps; 1e-15 relative).
        // The determinant of 1e150 I overflows and that of 1e-150 I underflows, so an inverse
        // from the determinant would be all zeros or all infinite there.
        for s in [1e150, 1e-150, 3.0] {
            let m = format!("[[{s:e},0,0],[0,{s:e},0],[0,0,{s:e}]]");
            let cal = Calibration::from_json_str(&file(&m, ""), "t").unwrap();
            let got = cal.correct_gyro([11.0, 22.0, 33.0], None);
            for (g, want) in got.iter().zip([10.0 / s, 20.0 / s, 30.0 / s]) {
                assert_relative_eq!(*g, want, max_relative = 1e-15);
            }
        }
        // 1e-310 is subnormal: its inverse, 1e310, is beyond f64.
        let m = "[[1e-310,0,0],[0,1e-310,0],[0,0,1e-310]]";
        let err = Calibration::from_json_str(&file(m, ""), "t").unwrap_err();
        assert!(err.to_string().contains("matrix"), "{err}");
    }

    #[test]
    fn g_sensitivity_is_subtracted_before_the_solve() {
        let text = file(
            "[[1,0,0],[0,1,0],[0,0,1]]",
            r#","g_sensitivity":[[0.5,0,0],[0,0,0],[0,0,2]]"#,
        );
        let cal = Calibration::from_json_str(&text, "t").unwrap();
        // w_b = w_g - w_0 - G a with M = I: x: 10-1-0.5*2, y: 10-2, z: 10-3-2*(-1).
        assert_eq!(
            cal.correct_gyro([10.0; 3], Some([2.0, 0.0, -1.0])),
            [8.0, 8.0, 9.0]
        );
    }

    #[test]
    fn rejects_bad_files_with_a_usage_error() {
        let cases = [
            (
                r#"{"kind":"other.v9"}"#.to_string(),
                "kind: unknown calibration kind",
            ),
            (
                file("[[1,0,0],[0,1,0]]", ""),
                "matrix: expected 3 rows of 3 numbers",
            ),
            (
                file("[[1,0,0],[0,1,0],[0,1]]", ""),
                "matrix: expected 3 rows of 3 numbers",
            ),
            (file("[[1,2,3],[2,4,6],[0,0,1]]", ""), "matrix: singular"),
            (
                file("[[1,0,0],[0,1,0],[0,0,\"x\"]]", ""),
                "matrix[2][2]: expected a finite number",
            ),
            (
                file("[[1,0,0],[0,1,0],[0,0,1]]", "").replace("\"deg/s\"", "\"rad/s\""),
                "output_unit",
            ),
            (
                file("[[1,0,0],[0,1,0],[0,0,1]]", "").replace("\"counts\"", "\"furlongs\""),
                "input_unit: unknown unit",
            ),
            (
                file(
                    "[[1,0,0],[0,1,0],[0,0,1]]",
                    r#","accel":{"matrix":[[1,0,0],[0,1,0],[0,0,0]],"bias":[0,0,0]}"#,
                ),
                "accel.matrix: singular",
            ),
            ("{\"kind\":".to_string(), "not valid JSON"),
            ("[1,2]".to_string(), "expected a JSON object"),
        ];
        for (text, want) in cases {
            let e = Calibration::from_json_str(&text, "cal.json").expect_err(&text);
            assert_eq!(e.kind(), crate::error::Kind::Usage, "{text}");
            assert!(e.to_string().starts_with("cal.json: "), "{e}");
            assert!(e.what().contains(want), "{text}: got {e}, want {want}");
        }
    }

    #[test]
    fn extra_keys_survive_a_rewrite_in_order() {
        let text = file(
            "[[1,0,0],[0,1,0],[0,0,1]]",
            r#","stderr":{"matrix":[[0.1]]},"fit_rms":0.002"#,
        );
        let cal = Calibration::from_json_str(&text, "t").unwrap();
        let again = Calibration::from_json_str(&cal.to_json_string(), "t").unwrap();
        let keys: Vec<_> = again.extra.keys().cloned().collect();
        assert_eq!(keys, ["stderr", "fit_rms"]);
        assert_eq!(again.matrix, cal.matrix);
    }
}
