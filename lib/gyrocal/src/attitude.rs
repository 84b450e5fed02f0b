//! Attitude: the paper's section 3 (eq. 3 to 8).
//!
//! Frames (contract section 1): navigation frame n is East-North-Up, body frame b the
//! instrument's axes. The attitude quaternion `q = (q0, q1, q2, q3)`, scalar first, rotates body
//! vectors into the navigation frame, and obeys eq. (3), `dq/dt = 1/2 q (x) w` with `w` the body
//! rate.
//!
//! Euler angles follow eq. (8): the body-to-navigation matrix is `C = Rz(heading) Rx(pitch)
//! Ry(roll)`, so pitch is about x, roll about y, heading about z (Up). Level with body y pointing
//! north is the identity. Heading grows counter-clockwise seen from above (a rotation towards
//! west); [`compass_deg`] turns it into a compass heading, clockwise from north.
//!
//! Update methods ([`Method`]):
//! - `FirstOrder`: eq. (6), `q += 1/2 Omega(w) q T`, optionally renormalised (the paper does not).
//! - `Exact`: eq. (5), the exponential of the rotation vector `w T` for a rate held over the
//!   interval (a series is used near zero rotation, where sin(x)/x loses digits).
//! - `Coning`: the two-sample coning algorithm. A MEMS gyro's output is, through its
//!   decimation filter, the mean rate over the output interval, so `w T` is the angle increment
//!   `dtheta` of that interval; the rotation vector is `dtheta + (dtheta_prev x dtheta) / 12`.
//!   The cross term is the classic coning correction: under coning motion (a vibrating mount) a
//!   rotation vector made of increments alone misses the non-commuting part of the motion and
//!   drifts about the cone axis; with the correction the drift falls by a factor of about
//!   `(Omega T)^2 / 5` for coning at angular frequency Omega.
//!
//! ```
//! use gyrocal::attitude::{Integrator, Method, euler_deg};
//! let mut att = Integrator::new(Method::Exact, nalgebra::Quaternion::identity());
//! // 90 deg/s about Up for one second: heading +90 deg.
//! for _ in 0..1000 {
//!     att.step([0.0, 0.0, 90f64.to_radians()], 0.001);
//! }
//! let (pitch, roll, heading) = euler_deg(att.quaternion());
//! assert!((heading - 90.0).abs() < 1e-9 && pitch.abs() < 1e-9 && roll.abs() < 1e-9);
//! ```

use nalgebra::{Quaternion, Vector3};

/// How the quaternion is propagated from one sample to the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Eq. (6).
    FirstOrder {
        /// Rescale q to unit length after each step.
        normalize: bool,
    },
    /// Eq. (5).
    Exact,
    /// Two-sample update with the coning correction.
    Coning,
}

/// The quaternion of a rotation vector `phi` (rad): axis `phi/|phi|`, angle `|phi|`.
pub fn rotation_vector_quat(phi: Vector3<f64>) -> Quaternion<f64> {
    let t = phi.norm_squared();
    // cos(theta/2) and sin(theta/2)/theta. Below theta = 0.25 rad (14 deg in one sample, far
    // beyond any gyro's range at its sampling rate) their Taylor series to theta^10 are exact
    // to rounding: the first term left out is below theta^12 / 1.9e12 = 3e-20. They are also
    // free of the 0/0 at theta = 0 and cheaper than a sine and a cosine.
    let (c, s) = if t < 0.0625 {
        (
            1.0 + t
                * (-1.0 / 8.0
                    + t * (1.0 / 384.0
                        + t * (-1.0 / 46_080.0
                            + t * (1.0 / 10_321_920.0 + t * (-1.0 / 3_715_891_200.0))))),
            0.5 + t
                * (-1.0 / 48.0
                    + t * (1.0 / 3_840.0
                        + t * (-1.0 / 645_120.0
                            + t * (1.0 / 185_794_560.0 + t * (-1.0 / 81_749_606_400.0))))),
        )
    } else {
        let theta = t.sqrt();
        ((theta / 2.0).cos(), (theta / 2.0).sin() / theta)
    };
    Quaternion::new(c, s * phi.x, s * phi.y, s * phi.z)
}

/// Propagates the attitude quaternion with body rates.
#[derive(Debug, Clone)]
pub struct Integrator {
    method: Method,
    q: Quaternion<f64>,
    /// The previous angle increment (rad), for the coning correction.
    prev: Option<Vector3<f64>>,
}

impl Integrator {
    /// An integrator by METHOD from the attitude Q0 (body to navigation frame).
    pub fn new(method: Method, q0: Quaternion<f64>) -> Self {
        Integrator {
            method,
            q: q0,
            prev: None,
        }
    }

    /// Advances by `dt_s` seconds with body rate `w_rad_s` (rad/s), the sample at the end of the
    /// interval; returns the new attitude.
    pub fn step(&mut self, w_rad_s: [f64; 3], dt_s: f64) -> Quaternion<f64> {
        let w = Vector3::from(w_rad_s);
        match self.method {
            Method::FirstOrder { normalize } => {
                let half = 0.5 * dt_s;
                let dq = self.q * Quaternion::new(0.0, w.x, w.y, w.z);
                self.q += dq * half;
                if normalize {
                    self.q = self.q.normalize();
                }
            }
            Method::Exact => {
                self.q = (self.q * rotation_vector_quat(w * dt_s)).normalize();
            }
            Method::Coning => {
                let dtheta = w * dt_s;
                let phi = match self.prev {
                    Some(prev) => dtheta + prev.cross(&dtheta) / 12.0,
                    None => dtheta,
                };
                self.q = (self.q * rotation_vector_quat(phi)).normalize();
                self.prev = Some(dtheta);
            }
        }
        self.q
    }

    /// The attitude now.
    pub fn quaternion(&self) -> Quaternion<f64> {
        self.q
    }
}

/// Below this cos(pitch) the attitude is treated as gimbal-locked: roll is set to 0 and the
/// whole rotation about the vertical goes into heading.
pub const GIMBAL_LOCK_COS: f64 = 1e-9;

/// Euler angles of eq. (8) in radians: (pitch, roll, heading), with full-quadrant arctangents:
/// pitch in [-90, 90] deg, roll and heading in (-180, 180] deg. Near pitch = +-90 deg (see
/// [`GIMBAL_LOCK_COS`]) roll is 0 and heading carries the combined rotation.
pub fn euler(q: Quaternion<f64>) -> (f64, f64, f64) {
    let (q0, q1, q2, q3) = (q.w, q.i, q.j, q.k);
    // Elements of C = C_b^n (the transpose of eq. (7)'s C_n^b). For a quaternion that is not of
    // unit length (eq. (6) without renormalisation) every element carries a factor |q|^2,
    // divided out here; the arctangents do not need it.
    let inv_n2 = 1.0 / (q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3);
    let c21 = 2.0 * (q2 * q3 + q0 * q1) * inv_n2;
    let c20 = 2.0 * (q1 * q3 - q0 * q2) * inv_n2;
    let c22 = (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * inv_n2;
    let c01 = 2.0 * (q1 * q2 - q0 * q3);
    let c11 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3;
    // Adding 0.0 turns a -0.0 from atan2 into 0.0, so that a level attitude prints as 0.
    let pitch = c21.clamp(-1.0, 1.0).asin() + 0.0;
    if c20 * c20 + c22 * c22 < GIMBAL_LOCK_COS * GIMBAL_LOCK_COS {
        let c00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3;
        let c10 = 2.0 * (q1 * q2 + q0 * q3);
        return (pitch, 0.0, c10.atan2(c00) + 0.0);
    }
    (pitch, (-c20).atan2(c22) + 0.0, (-c01).atan2(c11) + 0.0)
}

/// [`euler`] in degrees.
pub fn euler_deg(q: Quaternion<f64>) -> (f64, f64, f64) {
    let (p, r, h) = euler(q);
    (p.to_degrees(), r.to_degrees(), h.to_degrees())
}

/// The quaternion of Euler angles (radians): `q = qz(heading) qx(pitch) qy(roll)`.
pub fn from_euler(pitch: f64, roll: f64, heading: f64) -> Quaternion<f64> {
    let qz = Quaternion::new((heading / 2.0).cos(), 0.0, 0.0, (heading / 2.0).sin());
    let qx = Quaternion::new((pitch / 2.0).cos(), (pitch / 2.0).sin(), 0.0, 0.0);
    let qy = Quaternion::new((roll / 2.0).cos(), 0.0, (roll / 2.0).sin(), 0.0);
    qz * qx * qy
}

/// Compass heading in degrees, clockwise from north, in [0, 360), from eq. (8)'s heading.
pub fn compass_deg(heading_deg: f64) -> f64 {
    let c = (-heading_deg).rem_euclid(360.0);
    if c >= 360.0 { 0.0 } else { c }
}

/// Why an initial attitude could not be found.
#[derive(Debug, Clone, PartialEq)]
pub enum InitError {
    /// No samples in the window.
    Empty,
    /// The mean accelerometer or magnetometer vector is (near) zero.
    NearZero(&'static str),
    /// The field is (nearly) parallel to gravity: heading is undefined.
    FieldAlongGravity {
        /// The angle between them, degrees.
        angle_deg: f64,
    },
    /// A sensor's readings are beyond what a vector norm can square (see
    /// [`crate::linalg::magnitude_problem`]).
    OutOfRange {
        /// `accelerometer` or `magnetometer`.
        sensor: &'static str,
        /// What is wrong with its readings.
        what: String,
    },
    /// A sample points too far from the window's mean: the instrument moved.
    Moving {
        /// `accelerometer` or `magnetometer`.
        sensor: &'static str,
        /// The sample's angle from the mean, degrees.
        angle_deg: f64,
        /// The largest angle accepted, degrees.
        limit_deg: f64,
        /// The sample's time, seconds.
        t: f64,
    },
}

impl std::fmt::Display for InitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InitError::Empty => write!(f, "no samples in the initialisation window"),
            InitError::NearZero(s) => write!(
                f,
                "the mean {s} vector of the initialisation window is near zero"
            ),
            InitError::OutOfRange { sensor, what } => write!(f, "the {sensor} {what}"),
            InitError::FieldAlongGravity { angle_deg } => write!(
                f,
                "the magnetic field is {angle_deg:.1} deg from gravity: heading is undefined (is the magnetometer connected?)"
            ),
            InitError::Moving {
                sensor,
                angle_deg,
                limit_deg,
                t,
            } => write!(
                f,
                "the instrument moved during the initialisation window: at t = {t} the {sensor} points {angle_deg:.2} deg from the window's mean (limit {limit_deg} deg); keep it still or give --init"
            ),
        }
    }
}

impl std::error::Error for InitError {}

/// Limits of the rest check, in degrees between a sample's direction and the window's mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestLimits {
    /// Accelerometer: MEMS noise is a few mg, well under 1 deg; 2 deg is a visible tilt.
    pub accel_deg: f64,
    /// Magnetometer: noisier and disturbed by nearby iron; 5 deg.
    pub mag_deg: f64,
}

impl Default for RestLimits {
    fn default() -> Self {
        RestLimits {
            accel_deg: 2.0,
            mag_deg: 5.0,
        }
    }
}

/// Initial attitude from samples of specific force and magnetic field taken at rest.
#[derive(Debug, Clone, Default)]
pub struct InitWindow {
    samples: Vec<(f64, Vector3<f64>, Vector3<f64>)>,
}

impl InitWindow {
    /// Appends one sample of the window.
    pub fn push(&mut self, t: f64, accel: [f64; 3], mag: [f64; 3]) {
        self.samples
            .push((t, Vector3::from(accel), Vector3::from(mag)));
    }

    /// The samples so far.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The attitude (pitch, roll, heading in radians) from the window's mean vectors, after
    /// checking that the instrument was at rest. `declination_rad` is east of true north.
    pub fn solve(
        &self,
        limits: RestLimits,
        declination_rad: f64,
    ) -> Result<(f64, f64, f64), InitError> {
        if self.samples.is_empty() {
            return Err(InitError::Empty);
        }
        for (sensor, largest) in [
            (
                "accelerometer",
                self.samples.iter().map(|s| s.1.amax()).fold(0.0, f64::max),
            ),
            (
                "magnetometer",
                self.samples.iter().map(|s| s.2.amax()).fold(0.0, f64::max),
            ),
        ] {
            // Zero is left to the near-zero check below, which says it better.
            if let Some(what) = crate::linalg::magnitude_problem(largest) {
                return Err(InitError::OutOfRange { sensor, what });
            }
        }
        let n = self.samples.len() as f64;
        let a: Vector3<f64> = self.samples.iter().map(|s| s.1).sum::<Vector3<f64>>() / n;
        let m: Vector3<f64> = self.samples.iter().map(|s| s.2).sum::<Vector3<f64>>() / n;
        let scale_a = self.samples.iter().map(|s| s.1.norm()).fold(0.0, f64::max);
        let scale_m = self.samples.iter().map(|s| s.2.norm()).fold(0.0, f64::max);
        if a.norm() <= 1e-6 * scale_a.max(f64::MIN_POSITIVE) || a.norm() == 0.0 {
            return Err(InitError::NearZero("accelerometer"));
        }
        if m.norm() <= 1e-6 * scale_m.max(f64::MIN_POSITIVE) || m.norm() == 0.0 {
            return Err(InitError::NearZero("magnetometer"));
        }
        for &(t, sa, sm) in &self.samples {
            let da = angle_deg(&sa, &a);
            if da > limits.accel_deg {
                return Err(InitError::Moving {
                    sensor: "accelerometer",
                    angle_deg: da,
                    limit_deg: limits.accel_deg,
                    t,
                });
            }
            let dm = angle_deg(&sm, &m);
            if dm > limits.mag_deg {
                return Err(InitError::Moving {
                    sensor: "magnetometer",
                    angle_deg: dm,
                    limit_deg: limits.mag_deg,
                    t,
                });
            }
        }
        let between = angle_deg(&a, &m);
        if !(5.0..=175.0).contains(&between) {
            return Err(InitError::FieldAlongGravity { angle_deg: between });
        }
        Ok(attitude_from_vectors(a, m, declination_rad))
    }
}

fn angle_deg(u: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    // Each vector is scaled by its largest component first: the cross product's norm is of
    // the fourth power of the readings, which would underflow on small ones (1e-90).
    let scaled = |w: &Vector3<f64>| if w.amax() > 0.0 { w / w.amax() } else { *w };
    let (u, v) = (scaled(u), scaled(v));
    // atan2 of the cross and dot products is accurate at small angles, where acos is not.
    u.cross(&v).norm().atan2(u.dot(&v)).to_degrees()
}

/// Pitch, roll and heading (radians) from a specific force `a` and a field `m` in body axes.
///
/// At rest the accelerometer reads the body-frame image of Up, `a ~ C^T (0, 0, 1)`, which is
/// `(-cos(pitch) sin(roll), sin(pitch), cos(pitch) cos(roll))`. The field is then levelled with
/// pitch and roll; heading turns its horizontal part onto magnetic north, rotated by the
/// declination.
pub fn attitude_from_vectors(
    a: Vector3<f64>,
    m: Vector3<f64>,
    declination_rad: f64,
) -> (f64, f64, f64) {
    let u = a.normalize();
    let pitch = u.y.atan2(u.x.hypot(u.z));
    let roll = (-u.x).atan2(u.z);
    // Level the field: h = Rx(pitch) Ry(roll) m.
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    let y_rot = Vector3::new(cr * m.x + sr * m.z, m.y, -sr * m.x + cr * m.z);
    let h = Vector3::new(
        y_rot.x,
        cp * y_rot.y - sp * y_rot.z,
        sp * y_rot.y + cp * y_rot.z,
    );
    // Heading puts h's horizontal direction (angle from east, atan2(h.y, h.x)) onto magnetic
    // north, which is at 90 deg - declination from east.
    let heading = std::f64::consts::FRAC_PI_2 - declination_rad - h.y.atan2(h.x);
    (pitch, roll, wrap_pi(heading))
}

/// An angle wrapped into (-pi, pi].
pub fn wrap_pi(x: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut y = x.rem_euclid(two_pi);
    if y > std::f64::consts::PI {
        y -= two_pi;
    }
    y
}

/// Splits an attitude error into its inclination and heading parts (radians), as orientation
/// benchmarks do: `d = q_est q_ref^-1` is the error in the navigation frame; its twist about Up
/// is the heading error and the remaining swing is the inclination error.
pub fn inclination_heading_error(q_est: Quaternion<f64>, q_ref: Quaternion<f64>) -> (f64, f64) {
    let d = q_est.normalize() * q_ref.normalize().conjugate();
    let (w, z) = (d.w, d.k);
    let heading = 2.0 * z.abs().atan2(w.abs());
    let inclination = 2.0 * (w * w + z * z).sqrt().clamp(0.0, 1.0).acos();
    (inclination, heading)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn the_small_angle_series_agrees_with_sine_and_cosine() {
        // Over the series' whole range, to within 2 ulp of the closed forms computed with the
        // library's sine and cosine (each of which is itself within 1 ulp).
        for k in 1..=2500 {
            let theta = 0.25 * f64::from(k) / 2500.0 - 1e-12;
            let q = rotation_vector_quat(Vector3::new(theta, 0.0, 0.0));
            let (c, s) = ((theta / 2.0).cos(), (theta / 2.0).sin());
            assert!(
                (q.w - c).abs() <= 2.0 * f64::EPSILON,
                "cos at {theta}: {} {c}",
                q.w
            );
            assert!(
                (q.i - s).abs() <= 2.0 * f64::EPSILON * s.max(1e-300) + 1e-300,
                "sin at {theta}: {} {s}",
                q.i
            );
        }
    }

    fn angle_between(a: Quaternion<f64>, b: Quaternion<f64>) -> f64 {
        let d = a.normalize() * b.normalize().conjugate();
        2.0 * d.imag().norm().atan2(d.w.abs())
    }

    #[test]
    fn exact_method_is_exact_for_a_constant_rate() {
        // 100 s at 1 kHz about a skew axis at 30 deg/s: the closed form is one rotation by
        // |w| t about that axis. Per-step exponentials of a constant rate compose exactly, so
        // only rounding remains: 1e5 products of unit quaternions, each off by ~1e-16, give a
        // random-walk error near 1e-14 rad; the issue's bound, 1e-9 rad, is far above it.
        let axis = Vector3::new(1.0, -2.0, 0.5).normalize();
        let w = axis * 30f64.to_radians();
        let mut att = Integrator::new(Method::Exact, Quaternion::identity());
        for _ in 0..100_000 {
            att.step([w.x, w.y, w.z], 1e-3);
        }
        let truth = rotation_vector_quat(w * 100.0);
        let err = angle_between(att.quaternion(), truth);
        assert!(err < 1e-9, "exact method error {err:e} rad");
    }

    #[test]
    fn first_order_error_grows_as_its_truncation_predicts() {
        // Eq. (6) is exp(Omega T / 2) cut after the linear term. For a constant rate, with
        // renormalisation, each step applies the rotation atan(theta/2)*2 instead of theta
        // (theta = |w| T): |1 + (theta/2) u| normalised is a rotation by 2 atan(theta/2). The
        // angle lost per step is theta - 2 atan(theta/2) = theta^3/12 - ..., so after N steps the
        // attitude lags by N (theta - 2 atan(theta/2)) about the rate axis.
        let axis = Vector3::new(1.0, -2.0, 0.5).normalize();
        let rate = 30f64.to_radians();
        let (dt, n) = (1e-3, 100_000);
        let theta: f64 = rate * dt;
        let predicted = n as f64 * (theta - 2.0 * (theta / 2.0).atan());
        let mut att = Integrator::new(
            Method::FirstOrder { normalize: true },
            Quaternion::identity(),
        );
        let w = axis * rate;
        for _ in 0..n {
            att.step([w.x, w.y, w.z], dt);
        }
        let truth = rotation_vector_quat(w * (n as f64 * dt));
        let err = angle_between(att.quaternion(), truth);
        // predicted = 1e5 * theta^3 / 12 = 1.16e-6 rad; the measured lag must match it to 1 %
        // (the next series term is theta^2/20 relative, 1e-8; 1 % leaves room for rounding).
        assert!(
            (err / predicted - 1.0).abs() < 0.01,
            "error {err:e}, predicted {predicted:e}"
        );

        // Without renormalisation the norm grows as (1 + theta^2/4)^(N/2): the paper's eq. (6)
        // left alone stretches the quaternion, which the Euler angles of eq. (8) then misread.
        let mut raw = Integrator::new(
            Method::FirstOrder { normalize: false },
            Quaternion::identity(),
        );
        for _ in 0..n {
            raw.step([w.x, w.y, w.z], dt);
        }
        let want_norm = (1.0 + theta * theta / 4.0).powf(n as f64 / 2.0);
        approx::assert_relative_eq!(raw.quaternion().norm(), want_norm, max_relative = 1e-9);
    }

    /// Coning motion: the body's attitude is a rotation by `alpha` about an axis that turns
    /// at `omega` in the y-z plane, `q(t) = (cos(a/2), sin(a/2) (0, cos wt, sin wt))`. From
    /// `w = 2 q* dq/dt` its body rate is `(-2 omega sin^2(a/2), -omega sin(a) sin(wt),
    /// omega sin(a) cos(wt))`; the test below checks that against the quaternion itself.
    fn coning_truth(alpha: f64, omega: f64, t: f64) -> Quaternion<f64> {
        let s = (alpha / 2.0).sin();
        Quaternion::new(
            (alpha / 2.0).cos(),
            0.0,
            s * (omega * t).cos(),
            s * (omega * t).sin(),
        )
    }

    fn coning_rate(alpha: f64, omega: f64, t: f64) -> Vector3<f64> {
        let s = (alpha / 2.0).sin();
        let q = coning_truth(alpha, omega, t);
        let dq = Quaternion::new(
            0.0,
            0.0,
            -s * omega * (omega * t).sin(),
            s * omega * (omega * t).cos(),
        );
        let w = (q.conjugate() * dq) * 2.0;
        Vector3::new(w.i, w.j, w.k)
    }

    /// The mean body rate over (t - dt, t], in closed form: what a gyro with an averaging
    /// decimation filter reports.
    fn coning_mean_rate(alpha: f64, omega: f64, t: f64, dt: f64) -> [f64; 3] {
        let (s2, sa) = ((alpha / 2.0).sin().powi(2), alpha.sin());
        let (a, b) = (omega * (t - dt), omega * t);
        [
            -2.0 * omega * s2,
            sa * (b.cos() - a.cos()) / dt,
            sa * (b.sin() - a.sin()) / dt,
        ]
    }

    fn coning_error(method: Method, alpha: f64, omega: f64, dt: f64, steps: usize) -> f64 {
        let mut att = Integrator::new(method, coning_truth(alpha, omega, 0.0));
        for k in 1..=steps {
            att.step(coning_mean_rate(alpha, omega, k as f64 * dt, dt), dt);
        }
        angle_between(
            att.quaternion(),
            coning_truth(alpha, omega, steps as f64 * dt),
        )
    }

    #[test]
    fn coning_rate_matches_its_closed_form() {
        let (alpha, omega) = (0.3, 7.0);
        for t in [0.0, 0.1, 1.3] {
            let w = coning_rate(alpha, omega, t);
            let s2 = (alpha / 2.0).sin().powi(2);
            assert_abs_diff_eq!(w.x, -2.0 * omega * s2, epsilon = 1e-12);
            assert_abs_diff_eq!(
                w.y,
                -omega * alpha.sin() * (omega * t).sin(),
                epsilon = 1e-12
            );
            assert_abs_diff_eq!(
                w.z,
                omega * alpha.sin() * (omega * t).cos(),
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn coning_correction_removes_the_coning_drift() {
        // Coning at 10 Hz, 1 deg half-angle, sampled at 1 kHz (u = omega T = 0.0628), for 50
        // whole cone periods, after which the true attitude is back where it started: what is
        // left is drift. Per interval, the true rotation vector holds, besides the increment, the
        // coning term (1/2) sin^2(a) (u - sin u) along the cone axis, which a rotation made of
        // increments alone ("exact" per sample) misses: its error must be steps times that (to
        // 1 %: higher terms are of relative order alpha^2 and u^2/20). The two-sample correction
        // (1/12) dtheta_prev x dtheta = (1/3) sin^2(a) sin^2(u/2) sin(u) matches it up to
        // u^5/60 against u^3/12: the residual drift is u^2/5 of the uncorrected one. The first
        // step has no previous increment and so no correction, a one-off error of one step's
        // coning term; the drift is therefore measured between 50 and 100 periods. We allow
        // 5 % around the factor for the series terms left out (relative order u^2).
        let (alpha, omega, dt) = (1f64.to_radians(), std::f64::consts::TAU * 10.0, 1e-3);
        let steps = 5000; // 50 periods of 100 samples
        let u = omega * dt;
        let predicted = steps as f64 * 0.5 * alpha.sin().powi(2) * (u - u.sin());
        let drift = |m| {
            coning_error(m, alpha, omega, dt, 2 * steps) - coning_error(m, alpha, omega, dt, steps)
        };
        let held = drift(Method::Exact);
        let coning = drift(Method::Coning);
        assert!(
            (held / predicted - 1.0).abs() < 0.01,
            "per-sample drift {held:e}, predicted {predicted:e}"
        );
        let factor = coning / held;
        let expected = u * u / 5.0;
        assert!(
            (factor / expected - 1.0).abs() < 0.05,
            "coning/per-sample drift {factor:e}, expected {expected:e}"
        );
    }

    #[test]
    fn euler_round_trips_including_near_gimbal_lock() {
        let mut worst: f64 = 0.0;
        for p in [
            -90.0, -89.9999, -60.0, -1e-7, 0.0, 33.0, 89.99, 89.9999999, 90.0,
        ] {
            for r in [-179.0, -90.0, -10.0, 0.0, 45.0, 120.0, 180.0] {
                for h in [-179.9, -45.0, 0.0, 30.0, 90.0, 179.0] {
                    let q = from_euler(f64::to_radians(p), f64::to_radians(r), f64::to_radians(h));
                    let (p2, r2, h2) = euler(q);
                    // The angles need not come back equal at the lock (only their combination
                    // is defined there), but the rotation must: rebuild it and compare.
                    let back = from_euler(p2, r2, h2);
                    worst = worst.max(angle_between(q, back));
                    let c = p.to_radians().cos();
                    if c > 1e-6 {
                        // Away from the lock the angles themselves come back. Near it, roll
                        // and heading are found from elements of size cos(pitch), so their
                        // rounding error grows as 1e-16 / cos(pitch).
                        let tol = 1e-12 / c;
                        assert_abs_diff_eq!(p2.to_degrees(), p, epsilon = tol.max(1e-9));
                        let dr = wrap_pi(r2 - f64::to_radians(r)).abs();
                        let dh = wrap_pi(h2 - f64::to_radians(h)).abs();
                        assert!(
                            dr < tol && dh < tol,
                            "p {p} r {r} h {h}: got roll {r2} heading {h2}"
                        );
                    }
                }
            }
        }
        // At pitch = 90 - 1e-7 deg, cos(pitch) = 1.7e-9 is within a factor of two of the lock
        // threshold and the roll/heading split is found from elements of that size with
        // absolute rounding ~1e-16: the rebuilt rotation may be off by ~1e-16 / 1.7e-9 = 6e-8.
        assert!(
            worst < 1e-7,
            "worst round-trip rotation error {worst:e} rad"
        );
    }

    #[test]
    fn identity_is_level_with_y_north() {
        // Gravity's reaction along +z and a field pointing north and down (northern hemisphere).
        let (p, r, h) = attitude_from_vectors(
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.0, 20.0, -40.0),
            0.0,
        );
        assert_abs_diff_eq!(p, 0.0, epsilon = 1e-15);
        assert_abs_diff_eq!(r, 0.0, epsilon = 1e-15);
        assert_abs_diff_eq!(h, 0.0, epsilon = 1e-15);
    }

    #[test]
    fn initial_attitude_from_synthetic_vectors_at_known_attitudes() {
        // Make the body-frame readings of Up and of a field (east 0, north 22, up -41: a
        // mid-latitude field) at known attitudes, C^T v, and recover the attitude. The
        // readings are exact, so only rounding (~1e-15 rad) separates the answer from truth.
        let field_n = Vector3::new(0.0, 22.0, -41.0);
        let decl = 4f64.to_radians();
        // With a declination, magnetic north is rotated east: the field's horizontal part.
        let field_decl = Vector3::new(22.0 * decl.sin(), 22.0 * decl.cos(), -41.0);
        for (p, r, h) in [
            (0.0, 0.0, 0.0),
            (10.0, -20.0, 30.0),
            (-45.0, 60.0, -170.0),
            (80.0, 5.0, 100.0),
            (0.0, 179.0, -90.0),
        ] {
            let q = from_euler(f64::to_radians(p), f64::to_radians(r), f64::to_radians(h));
            let c = nalgebra::UnitQuaternion::from_quaternion(q).to_rotation_matrix();
            let a_b = c.transpose() * Vector3::new(0.0, 0.0, 1.0);
            for (field, d) in [(field_n, 0.0), (field_decl, decl)] {
                let m_b = c.transpose() * field;
                let (p2, r2, h2) = attitude_from_vectors(a_b * 9.81, m_b, d);
                assert_abs_diff_eq!(p2.to_degrees(), p, epsilon = 1e-9);
                assert!(
                    wrap_pi(r2 - f64::to_radians(r)).abs() < 1e-11,
                    "roll {r}: {}",
                    r2.to_degrees()
                );
                assert!(
                    wrap_pi(h2 - f64::to_radians(h)).abs() < 1e-11,
                    "heading {h}: {}",
                    h2.to_degrees()
                );
            }
        }
    }

    #[test]
    fn init_window_refuses_motion_and_degenerate_vectors() {
        let mut w = InitWindow::default();
        for i in 0..100 {
            let tilt = if i == 60 { 0.2 } else { 0.0 }; // 11 deg kick at sample 60
            w.push(i as f64 * 0.01, [tilt, 0.0, 1.0], [0.0, 20.0, -40.0]);
        }
        match w.solve(RestLimits::default(), 0.0) {
            Err(InitError::Moving {
                sensor: "accelerometer",
                t,
                ..
            }) => assert_eq!(t, 0.6),
            other => panic!("expected motion, got {other:?}"),
        }
        let mut z = InitWindow::default();
        z.push(0.0, [0.0, 0.0, 0.0], [0.0, 20.0, -40.0]);
        assert_eq!(
            z.solve(RestLimits::default(), 0.0),
            Err(InitError::NearZero("accelerometer"))
        );
        let mut par = InitWindow::default();
        par.push(0.0, [0.0, 0.0, 1.0], [0.0, 0.01, -40.0]);
        assert!(matches!(
            par.solve(RestLimits::default(), 0.0),
            Err(InitError::FieldAlongGravity { .. })
        ));
        assert_eq!(
            InitWindow::default().solve(RestLimits::default(), 0.0),
            Err(InitError::Empty)
        );
        // Readings whose norms over- or underflow are named, not turned into a NaN
        // angle; readings small but within range give the attitude as at any scale.
        for (a, m, sensor) in [
            ([0.0, 0.0, 1e300], [0.0, 20.0, -40.0], "accelerometer"),
            ([0.0, 0.0, 1.0], [0.0, 1e-200, -2e-200], "magnetometer"),
        ] {
            let mut w = InitWindow::default();
            w.push(0.0, a, m);
            match w.solve(RestLimits::default(), 0.0) {
                Err(InitError::OutOfRange { sensor: s, .. }) => assert_eq!(s, sensor),
                other => panic!("{sensor}: {other:?}"),
            }
        }
        let mut small = InitWindow::default();
        small.push(0.0, [0.0, 0.0, 1e-90], [0.0, 2e-90, -4e-90]);
        let mut unit = InitWindow::default();
        unit.push(0.0, [0.0, 0.0, 1.0], [0.0, 2.0, -4.0]);
        let (p, r, h) = small.solve(RestLimits::default(), 0.0).unwrap();
        let want = unit.solve(RestLimits::default(), 0.0).unwrap();
        assert!(
            (p - want.0).abs() < 1e-12 && (r - want.1).abs() < 1e-12 && (h - want.2).abs() < 1e-12
        );
    }

    #[test]
    fn compass_heading_is_clockwise_from_north() {
        assert_eq!(compass_deg(0.0), 0.0);
        assert_eq!(compass_deg(90.0), 270.0); // counter-clockwise 90 = facing west
        assert_eq!(compass_deg(-90.0), 90.0);
        assert_eq!(compass_deg(180.0), 180.0);
        assert_eq!(compass_deg(1e-20), 0.0); // 360 - 1e-20 rounds to 360, which is 0
    }

    #[test]
    fn error_split_separates_heading_from_inclination() {
        let q_ref = from_euler(0.2, -0.1, 1.0);
        let heading_off = from_euler(0.0, 0.0, 0.05) * q_ref;
        let (i, h) = inclination_heading_error(heading_off, q_ref);
        assert_abs_diff_eq!(h, 0.05, epsilon = 1e-12);
        assert_abs_diff_eq!(i, 0.0, epsilon = 1e-7);
        let tilted = from_euler(0.03, 0.0, 0.0) * q_ref;
        let (i, h) = inclination_heading_error(tilted, q_ref);
        assert_abs_diff_eq!(i, 0.03, epsilon = 1e-12);
        assert_abs_diff_eq!(h, 0.0, epsilon = 1e-12);
    }
}
