//! Known-angle calibration without a rate table: the method of Ferraris et al. (1995), as the
//! imucal package (mad-lab-fau/imucal, `FerrarisCalibration`) computes it.
//!
//! Nine sections of a recording: six static poses with each sensor axis in turn along and
//! against gravity (`x_p x_a y_p y_a z_p z_a`), then a rotation through a known angle about
//! each axis (`x_rot y_rot z_rot`). With `U_p` and `U_a` the 3x3 matrices whose columns are
//! the mean accelerometer readings of the `_p` and the `_a` poses (x, y, z):
//! - accelerometer: bias `b_a = diag(U_p + U_a) / 2`; `U_d = U_p - U_a` is `2 g K_a R_a`, whose
//!   row lengths give the scales `K_a` and whose normalised rows the misalignment `R_a`;
//! - gyro bias `b_g`: the mean of every gyro sample of the six poses (Earth's rate ignored);
//! - g-sensitivity `K_ga = (V_p - V_a) / (2 g)`, with `V` the poses' mean gyro readings;
//! - gyro matrix: each rotation's samples with the bias and the g-sensitivity removed (the
//!   specific force from the accelerometer model), summed over the rotation and divided by the
//!   sampling rate, give a column `W`; `W / angle` is `K_g R_g` (scales from its row lengths).
//!
//! In the contract's calibration file (section 2), with `g` the gravity the method was given:
//! `matrix` is `K_g R_g`, `bias` is `b_g`, `accel.matrix` is `g K_a R_a` (input units per g),
//! `accel.bias` is `b_a`, and `g_sensitivity` is `g K_ga` (gyro input units per g), so that
//! gyro-apply's `a = A^-1 (a_raw - a_0)` and `w = M^-1 (w_g - w_0 - G a)` are imucal's
//! `acc = R_a^-1 K_a^-1 (acc_raw - b_a) / g` and `gyr = R_g^-1 K_g^-1 (gyr_raw - K_ga acc -
//! b_g)`.

use nalgebra::{Matrix3, Vector3};

use crate::cal::{AccelModel, Calibration, matrix_json, vector_json};
use crate::error::{Error, Result};

/// The sections, in the order [`Ferraris::push`] numbers them.
pub const SECTIONS: [&str; 9] = [
    "x_p", "x_a", "y_p", "y_a", "z_p", "z_a", "x_rot", "y_rot", "z_rot",
];

/// The method's settings (imucal's defaults: 9.81 and -360 deg, a clockwise turn).
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// The sampling rate, Hz: the rotations' integrals are sums over it.
    pub rate_hz: f64,
    /// Gravity in the accelerometer's output unit per g: what the static poses measure.
    pub grav: f64,
    /// The known rotation angle of each `_rot` section, degrees.
    pub angle_deg: f64,
}

/// Sums and counts per section, gathered sample by sample.
#[derive(Debug, Clone, Default)]
pub struct Ferraris {
    n: [usize; 9],
    gyro: [Vector3<f64>; 9],
    acc: [Vector3<f64>; 9],
}

/// The result in imucal's terms; [`Solution::calibration`] turns it into the contract's file.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The accelerometer's scales (diagonal), output units per g.
    pub k_a: Matrix3<f64>,
    /// The accelerometer's axes in the body frame (rows of unit length).
    pub r_a: Matrix3<f64>,
    /// The accelerometer's bias, output units.
    pub b_a: Vector3<f64>,
    /// The gyro's scales (diagonal), output units per deg/s.
    pub k_g: Matrix3<f64>,
    /// The gyro's axes in the body frame (rows of unit length).
    pub r_g: Matrix3<f64>,
    /// The gyro's g-sensitivity, output units per unit of the accelerometer.
    pub k_ga: Matrix3<f64>,
    /// The gyro's bias, output units.
    pub b_g: Vector3<f64>,
    /// Gravity in the accelerometer's unit, as [`Options::grav`] gave it.
    pub grav: f64,
}

/// What gyro-fitk known-angle writes beside the calibration (extra keys of contract
/// section 2): the samples of each section, in [`SECTIONS`] order, and the recording.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KnownAngleSections {
    /// The samples of each section.
    pub samples: SectionCounts,
    /// The recording fitted, as errors name it.
    pub source: String,
}

/// Samples per section.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SectionCounts {
    /// In the static pose with the x axis along gravity.
    pub x_p: usize,
    /// In the static pose with the x axis against gravity.
    pub x_a: usize,
    /// In the static pose with the y axis along gravity.
    pub y_p: usize,
    /// In the static pose with the y axis against gravity.
    pub y_a: usize,
    /// In the static pose with the z axis along gravity.
    pub z_p: usize,
    /// In the static pose with the z axis against gravity.
    pub z_a: usize,
    /// In the rotation about x.
    pub x_rot: usize,
    /// In the rotation about y.
    pub y_rot: usize,
    /// In the rotation about z.
    pub z_rot: usize,
}

impl KnownAngleSections {
    /// `counts` in [`SECTIONS`] order.
    pub fn new(counts: [usize; 9], source: &str) -> Self {
        let [x_p, x_a, y_p, y_a, z_p, z_a, x_rot, y_rot, z_rot] = counts;
        KnownAngleSections {
            samples: SectionCounts {
                x_p,
                x_a,
                y_p,
                y_a,
                z_p,
                z_a,
                x_rot,
                y_rot,
                z_rot,
            },
            source: source.to_string(),
        }
    }

    /// Writes the sections into `cal`'s extra keys.
    pub fn write_into(&self, cal: &mut Calibration) {
        // Plain data: it serialises to an object.
        if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(self) {
            cal.extra.extend(m);
        }
    }
}

/// A section's index in [`SECTIONS`].
pub fn section(name: &str) -> Option<usize> {
    SECTIONS.iter().position(|s| *s == name)
}

impl Ferraris {
    /// One sample of section `s` (an index into [`SECTIONS`]).
    pub fn push(&mut self, s: usize, gyro: [f64; 3], acc: [f64; 3]) {
        self.n[s] += 1;
        self.gyro[s] += Vector3::from(gyro);
        self.acc[s] += Vector3::from(acc);
    }

    /// The samples of each section so far, in [`SECTIONS`] order.
    pub fn counts(&self) -> [usize; 9] {
        self.n
    }

    /// The solution, or why the sections do not give one (a section with no samples, an axis that does not respond).
    pub fn fit(&self, o: &Options) -> Result<Solution> {
        if let Some(s) = (0..9).find(|&s| self.n[s] == 0) {
            return Err(Error::data(
                "ferraris",
                format!(
                    "section {} has no samples (the method needs all of {})",
                    SECTIONS[s],
                    SECTIONS.join(" ")
                ),
            ));
        }
        let g = o.grav;
        let (k_a, r_a, b_a) = self.accelerometer(g)?;
        // Gyro bias and g-sensitivity from the poses.
        let statics = 0..6;
        let n_static: usize = statics.clone().map(|s| self.n[s]).sum();
        let b_g = statics.map(|s| self.gyro[s]).sum::<Vector3<f64>>() / n_static as f64;
        let k_ga = (self.pose_means(&self.gyro, 0) - self.pose_means(&self.gyro, 1)) / (2.0 * g);
        let m = self.rotations(&(k_a * r_a), &b_a, &k_ga, &b_g, o)?;
        let k_g = row_lengths(&m);
        // A gyro axis that reads nothing in every rotation has no scale: name it rather than
        // divide by zero (the accelerometer's axes were checked above in the same way).
        for (r, axis) in ["x", "y", "z"].iter().enumerate() {
            if !(k_g[(r, r)].is_finite() && k_g[(r, r)] > 0.0) {
                return Err(Error::data(
                    "ferraris",
                    format!(
                        "gyro axis {axis} sums to its bias in the three rotations: it does not respond to rate"
                    ),
                ));
            }
        }
        let r_g = inverse_diag(&k_g) * m;
        let sol = Solution {
            k_a,
            r_a,
            b_a,
            k_g,
            r_g,
            k_ga,
            b_g,
            grav: g,
        };
        if ![k_a, r_a, k_g, r_g, k_ga]
            .iter()
            .all(|m| m.iter().all(|x| x.is_finite()))
        {
            return Err(Error::data("ferraris", "the solution is not finite"));
        }
        Ok(sol)
    }
}

impl Ferraris {
    /// The mean readings of M in the three poses from section FIRST on, every other one (the
    /// positive or the negative faces), as columns.
    fn pose_means(&self, m: &[Vector3<f64>; 9], first: usize) -> Matrix3<f64> {
        let mean = |s: usize| m[s] / self.n[s] as f64;
        Matrix3::from_columns(&[mean(first), mean(first + 2), mean(first + 4)])
    }

    /// The accelerometer's scales, misalignment and bias from the six poses, G apart.
    fn accelerometer(&self, g: f64) -> Result<(Matrix3<f64>, Matrix3<f64>, Vector3<f64>)> {
        let (u_p, u_a) = (self.pose_means(&self.acc, 0), self.pose_means(&self.acc, 1));
        let b_a = (u_p + u_a).diagonal() / 2.0;
        let u_d = u_p - u_a;
        let k_a = row_lengths(&u_d) / (2.0 * g);
        for (r, axis) in ["x", "y", "z"].iter().enumerate() {
            if !(k_a[(r, r)].is_finite() && k_a[(r, r)] > 0.0) {
                return Err(Error::data(
                    "ferraris",
                    format!(
                        "accelerometer axis {axis} reads the same in the six poses: it does not respond to gravity"
                    ),
                ));
            }
        }
        let r_a = inverse_diag(&k_a) * u_d / (2.0 * g);
        Ok((k_a, r_a, b_a))
    }

    /// The gyro's matrix (scales and misalignment together) from the three rotations: the
    /// corrections are linear, so they apply to the sections' sums.
    fn rotations(
        &self,
        acc_model: &Matrix3<f64>,
        b_a: &Vector3<f64>,
        k_ga: &Matrix3<f64>,
        b_g: &Vector3<f64>,
        o: &Options,
    ) -> Result<Matrix3<f64>> {
        let lu = acc_model.lu();
        let mut w = Matrix3::zeros();
        for (k, s) in (6..9).enumerate() {
            let n = self.n[s] as f64;
            let acc_sum = lu
                .solve(&(self.acc[s] - b_a * n))
                .ok_or_else(|| Error::data("ferraris", "the accelerometer's matrix is singular"))?;
            let gyro_sum = self.gyro[s] - k_ga * acc_sum - b_g * n;
            w.set_column(k, &(gyro_sum / o.rate_hz));
        }
        Ok(w / o.angle_deg)
    }
}

impl Solution {
    /// The contract's calibration file (see the module documentation for the mapping), with
    /// imucal's own parameters kept as an extra key `ferraris`.
    pub fn calibration(&self, input_unit: &str) -> Result<Calibration> {
        let mut cal = Calibration::fitted(self.k_g * self.r_g, self.b_g, input_unit, "ferraris")?;
        cal.accel = Some(
            AccelModel::new(self.k_a * self.r_a * self.grav, self.b_a, "ferraris")
                .map_err(|e| Error::data("ferraris", format!("accel: {}", e.what())))?,
        );
        cal.g_sensitivity = Some(self.k_ga * self.grav);
        let (rows, v) = (matrix_json, vector_json);
        cal.extra.insert(
            "ferraris".into(),
            serde_json::json!({
                "method": "Ferraris et al. (1995) as imucal's FerrarisCalibration; acc = R_a^-1 K_a^-1 (acc_raw - b_a), gyr = R_g^-1 K_g^-1 (gyr_raw - K_ga acc - b_g)",
                "grav": self.grav,
                "K_a": rows(&self.k_a), "R_a": rows(&self.r_a), "b_a": v(&self.b_a),
                "K_g": rows(&self.k_g), "R_g": rows(&self.r_g), "K_ga": rows(&self.k_ga), "b_g": v(&self.b_g),
            }),
        );
        Ok(cal)
    }
}

/// The diagonal matrix of the rows' lengths.
fn row_lengths(m: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::from_fn(|r, _| m.row(r).norm()))
}

fn inverse_diag(d: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_diagonal(&d.diagonal().map(|x| 1.0 / x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// Samples from a known sensor: A, a_0, M, w_0 and G, exact (no noise), through the nine
    /// sections; the method must return them to rounding.
    #[test]
    fn a_noise_free_sensor_is_recovered_exactly() {
        let g = 9.81;
        let ka = Matrix3::from_diagonal(&Vector3::new(1.02, 0.97, 1.01));
        let ra = *Rotation3::from_euler_angles(0.01, -0.02, 0.015).matrix();
        let acc_m = ka * ra; // raw per m/s^2
        let b_a = Vector3::new(0.3, -0.2, 0.1);
        let kg = Matrix3::from_diagonal(&Vector3::new(1.1, 0.9, 1.05));
        let rg = *Rotation3::from_euler_angles(-0.01, 0.005, 0.02).matrix();
        let k_ga = Matrix3::new(1e-3, -2e-3, 5e-4, 3e-4, 1e-3, -1e-3, 2e-4, 4e-4, -6e-4);
        let b_g = Vector3::new(0.5, -0.4, 0.2);
        let raw = |w: Vector3<f64>, f: Vector3<f64>| {
            let acc = acc_m * f + b_a;
            let gyr = kg * rg * w + k_ga * f + b_g;
            ([gyr.x, gyr.y, gyr.z], [acc.x, acc.y, acc.z])
        };
        let mut fr = Ferraris::default();
        for (s, f) in [
            Vector3::new(g, 0.0, 0.0),
            Vector3::new(-g, 0.0, 0.0),
            Vector3::new(0.0, g, 0.0),
            Vector3::new(0.0, -g, 0.0),
            Vector3::new(0.0, 0.0, g),
            Vector3::new(0.0, 0.0, -g),
        ]
        .into_iter()
        .enumerate()
        {
            for _ in 0..100 {
                let (gy, ac) = raw(Vector3::zeros(), f);
                fr.push(s, gy, ac);
            }
        }
        // -360 deg about each axis in 2 s at 100 Hz, held in the axis's `_p` pose.
        let rate = 100.0;
        for k in 0..3 {
            let mut w = Vector3::zeros();
            w[k] = -180.0;
            let mut f = Vector3::zeros();
            f[k] = g;
            for _ in 0..200 {
                let (gy, ac) = raw(w, f);
                fr.push(6 + k, gy, ac);
            }
        }
        let s = fr
            .fit(&Options {
                rate_hz: rate,
                grav: g,
                angle_deg: -360.0,
            })
            .unwrap();
        let close = |a: &Matrix3<f64>, b: &Matrix3<f64>| (a - b).abs().max() < 1e-12;
        assert!(
            close(&(s.k_a * s.r_a), &acc_m),
            "{} {}",
            s.k_a * s.r_a,
            acc_m
        );
        assert!(close(&(s.k_g * s.r_g), &(kg * rg)));
        assert!(close(&s.k_ga, &k_ga));
        assert!((s.b_a - b_a).abs().max() < 1e-12 && (s.b_g - b_g).abs().max() < 1e-12);
        // Scales and rows: K_a from a rotation's unit rows.
        assert!(close(&s.k_a, &ka) && close(&s.k_g, &kg));
    }

    #[test]
    fn a_missing_section_is_named() {
        let mut fr = Ferraris::default();
        fr.push(0, [0.0; 3], [9.81, 0.0, 0.0]);
        let e = fr
            .fit(&Options {
                rate_hz: 100.0,
                grav: 9.81,
                angle_deg: -360.0,
            })
            .unwrap_err();
        assert!(e.to_string().contains("section x_a has no samples"), "{e}");
    }

    /// A dead axis of either sensor is named, not divided by.
    #[test]
    fn a_dead_axis_is_named() {
        let g = 9.81;
        let session = |acc_m: Matrix3<f64>, gyro_m: Matrix3<f64>| {
            let mut fr = Ferraris::default();
            let mut push = |s: usize, w: Vector3<f64>, f: Vector3<f64>, n: usize| {
                let (gy, ac) = (gyro_m * w, acc_m * f);
                for _ in 0..n {
                    fr.push(s, [gy.x, gy.y, gy.z], [ac.x, ac.y, ac.z]);
                }
            };
            for s in 0..6 {
                let mut f = Vector3::zeros();
                f[s / 2] = if s % 2 == 0 { g } else { -g };
                push(s, Vector3::zeros(), f, 50);
            }
            for k in 0..3 {
                let (mut w, mut f) = (Vector3::zeros(), Vector3::zeros());
                w[k] = -180.0;
                f[k] = g;
                push(6 + k, w, f, 200);
            }
            fr.fit(&Options {
                rate_hz: 100.0,
                grav: g,
                angle_deg: -360.0,
            })
        };
        let dead = |axis: usize| {
            let mut d = Matrix3::identity();
            d[(axis, axis)] = 0.0;
            d
        };
        assert!(session(Matrix3::identity(), Matrix3::identity()).is_ok());
        let e = session(dead(2), Matrix3::identity())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("accelerometer axis z reads the same in the six poses"),
            "{e}"
        );
        let e = session(Matrix3::identity(), dead(1))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("gyro axis y sums to its bias in the three rotations"),
            "{e}"
        );
    }
}
