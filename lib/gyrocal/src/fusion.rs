//! Fusion: the revised Madgwick AHRS of x-io Technologies' Fusion library (Madgwick's thesis,
//! chapter 7), in East-North-Up, written here from its published description (the Fusion
//! README) and checked against the `imufusion` 1.3.3 package's output (`testdata/fusion/`).
//!
//! The filter integrates the gyro and adds a feedback rate that turns the estimate towards
//! what the accelerometer (inclination) and the magnetometer (heading) indicate, scaled by a
//! gain. Each feedback is the cross product of the measured and the predicted direction, half
//! its size (the "half residual"): for an error angle `e` below 90 deg its length is
//! `sin(e) / 2`; beyond 90 deg it is a unit vector, so the filter turns at full speed.
//! - Inclination: measured, the normalised specific force; predicted, Up in body axes.
//! - Heading: measured, `Up x m` normalised (West as the field shows it, free of the field's
//!   dip); predicted, West in body axes.
//!
//! Around the feedback, Fusion's safeguards, each as its README describes:
//! - Start-up: the gain starts at 10 and falls linearly to its setting over 3 s (counted in
//!   updates at the nominal sampling rate), so the estimate converges from the identity in a
//!   second or two; rejection is off meanwhile.
//! - Rejection: a sensor whose error exceeds its threshold is left out of that update.
//! - Recovery: a trigger counter rises by 1 on every rejected update and falls by 9 on every
//!   accepted one, held within [0, timeout updates]. When it passes the timeout the sensor is
//!   used whatever its error (a long acceleration must not leave the gyro alone for ever),
//!   until the counter falls back to zero.
//! - Over-range: a rate above 98 % of the gyro's range cannot be tracked; the filter restarts
//!   (keeping its attitude) and goes through start-up again.
//!
//! One extension, off by default so that the filter stays equal to Fusion: an integral term
//! ([`Settings::bias_gain`]) that carries a gyro bias estimate inside the filter, fed by the
//! same feedback the proportional gain uses (Mahony's PI form). Fusion removes the bias only
//! while the instrument is still (its `FusionBias`); the integral also learns it in motion.
//!
//! Everything is f64; the reference package computes in f32, which is why the comparison with
//! it allows 0.05 deg.

use nalgebra::{Quaternion, Vector3};

use crate::attitude::wrap_pi;

/// The gain Fusion starts with.
pub const STARTUP_GAIN: f64 = 10.0;
/// Seconds over which the gain falls from [`STARTUP_GAIN`] to its setting.
pub const STARTUP_S: f64 = 3.0;
/// The fraction of the gyro's range above which the filter restarts.
pub const OVERRANGE_FRACTION: f64 = 0.98;

/// The filter's settings; [`Default`] gives Fusion's recommended values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Feedback gain (1/s): the complementary filter's corner, 0 for gyro only.
    pub gain: f64,
    /// The gyro's range in deg/s; 0 turns the over-range restart off.
    pub gyro_range_dps: f64,
    /// Acceleration rejection threshold in degrees; 0 turns it off.
    pub accel_rejection_deg: f64,
    /// Magnetic rejection threshold in degrees; 0 turns it off.
    pub mag_rejection_deg: f64,
    /// Recovery timeout in seconds; 0 turns both rejections off.
    pub rejection_timeout_s: f64,
    /// The nominal sampling rate: it sets the start-up ramp's step and the timeout in updates
    /// (the step itself uses the `dt` of each update, as Fusion's sample period does).
    pub sample_rate_hz: f64,
    /// Integral gain (1/s^2) of the in-filter gyro bias estimate; 0 (the default) is Fusion.
    pub bias_gain: f64,
    /// The largest bias estimate in deg/s: the integral is held within it, so a long magnetic
    /// disturbance cannot wind it up.
    pub bias_limit_dps: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            gain: 0.5,
            gyro_range_dps: 2000.0,
            accel_rejection_deg: 10.0,
            mag_rejection_deg: 10.0,
            rejection_timeout_s: 5.0,
            sample_rate_hz: 100.0,
            bias_gain: 0.0,
            bias_limit_dps: 5.0,
        }
    }
}

impl Settings {
    /// What is wrong with the settings, in words, or None.
    pub fn problem(&self) -> Option<String> {
        let checks = [
            ("gain", self.gain, false),
            ("gyro range", self.gyro_range_dps, false),
            ("acceleration rejection", self.accel_rejection_deg, false),
            ("magnetic rejection", self.mag_rejection_deg, false),
            ("rejection timeout", self.rejection_timeout_s, false),
            ("sampling rate", self.sample_rate_hz, true),
            ("bias gain", self.bias_gain, false),
            ("bias limit", self.bias_limit_dps, false),
        ];
        for (name, v, positive) in checks {
            if !v.is_finite() || v < 0.0 || (positive && v == 0.0) {
                let want = if positive {
                    "above zero"
                } else {
                    "zero or more"
                };
                return Some(format!("the {name} is {v}: it must be finite and {want}"));
            }
        }
        for (name, v) in [
            ("acceleration rejection", self.accel_rejection_deg),
            ("magnetic rejection", self.mag_rejection_deg),
        ] {
            if v > 90.0 {
                return Some(format!(
                    "the {name} is {v} deg: above 90 deg nothing is ever rejected (0 turns it off)"
                ));
            }
        }
        // A timeout is counted in updates; more than i32 of them is not a timeout.
        if self.rejection_timeout_s * self.sample_rate_hz > f64::from(i32::MAX) {
            return Some(format!(
                "a rejection timeout of {} s at {} Hz is more updates than can be counted",
                self.rejection_timeout_s, self.sample_rate_hz
            ));
        }
        None
    }
}

/// The state of one aiding sensor's rejection and recovery.
#[derive(Debug, Clone, Copy)]
struct Rejection {
    /// Largest accepted squared half residual, `(sin(threshold) / 2)^2`; infinite when off.
    limit: f64,
    trigger: i64,
    /// The trigger's level above which recovery is on: the timeout, or 0 while recovering
    /// (so that recovery lasts until the trigger is back at zero).
    level: i64,
    ignored: bool,
}

impl Rejection {
    fn new(limit: f64, timeout: i64) -> Self {
        Rejection {
            limit,
            trigger: 0,
            level: timeout,
            ignored: false,
        }
    }

    /// Judges this update's half residual and returns the feedback to use (zero if rejected).
    fn judge(&mut self, half_residual: Vector3<f64>, startup: bool, timeout: i64) -> Vector3<f64> {
        let within = startup || half_residual.norm_squared() <= self.limit;
        self.ignored = !within;
        self.trigger += if within { -9 } else { 1 };
        if self.trigger > self.level {
            // Recovering: used whatever its error, until the trigger is back at zero.
            self.level = 0;
            self.ignored = false;
        } else {
            self.level = timeout;
        }
        self.trigger = self.trigger.clamp(0, timeout);
        if self.ignored {
            Vector3::zeros()
        } else {
            half_residual
        }
    }

    fn recovering(&self) -> bool {
        self.trigger > self.level
    }
}

/// What the filter did on the last update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Flags {
    /// The filter is in its start-up, converging fast with a high gain.
    pub startup: bool,
    /// The gyro was beyond its range: the filter is converging again.
    pub overrange_recovery: bool,
    /// The accelerometer was left out (error above threshold, or a zero vector).
    pub accel_ignored: bool,
    /// The magnetometer was left out (error above threshold, or none given).
    pub mag_ignored: bool,
    /// The accelerometer is being let back in after a time left out.
    pub accel_recovery: bool,
    /// The magnetometer is being let back in after a time left out.
    pub mag_recovery: bool,
}

/// The filter: body-to-ENU quaternion, scalar first, as [`crate::attitude`] has it.
#[derive(Debug, Clone)]
pub struct Ahrs {
    settings: Settings,
    /// The gain's fall per update during start-up.
    ramp_step: f64,
    /// Rejection timeout in updates.
    timeout: i64,
    q: Quaternion<f64>,
    startup: bool,
    startup_gain: f64,
    overrange_recovery: bool,
    accel: Rejection,
    mag: Rejection,
    /// In-filter gyro bias estimate, rad/s.
    bias: Vector3<f64>,
    /// The last field reading (its bits) and its direction.
    last_mag: Option<(Vector3<u64>, Option<Vector3<f64>>)>,
}

/// `(sin(deg) / 2)^2`, or infinity (never rejected) for 0.
fn rejection_limit(deg: f64) -> f64 {
    if deg == 0.0 {
        f64::INFINITY
    } else {
        (0.5 * deg.to_radians().sin()).powi(2)
    }
}

impl Ahrs {
    /// A filter at the identity, in start-up. The settings must pass [`Settings::problem`].
    pub fn new(settings: Settings) -> Self {
        // Fusion counts the timeout in whole updates, rounding down.
        let timeout = (settings.sample_rate_hz * settings.rejection_timeout_s) as i64;
        let off = settings.gain == 0.0 || settings.rejection_timeout_s == 0.0;
        let (accel_limit, mag_limit) = if off {
            (f64::INFINITY, f64::INFINITY)
        } else {
            (
                rejection_limit(settings.accel_rejection_deg),
                rejection_limit(settings.mag_rejection_deg),
            )
        };
        Ahrs {
            settings,
            ramp_step: (STARTUP_GAIN - settings.gain) / STARTUP_S / settings.sample_rate_hz,
            timeout,
            q: Quaternion::identity(),
            startup: true,
            startup_gain: STARTUP_GAIN,
            overrange_recovery: false,
            accel: Rejection::new(accel_limit, timeout),
            mag: Rejection::new(mag_limit, timeout),
            bias: Vector3::zeros(),
            last_mag: None,
        }
    }

    /// Starts from a known attitude, without the start-up ramp.
    pub fn start_from(&mut self, q: Quaternion<f64>) {
        self.q = q.normalize();
        self.startup = false;
        self.overrange_recovery = false;
    }

    /// Back to start-up, keeping the attitude and the bias estimate.
    fn soft_restart(&mut self) {
        self.startup = true;
        self.startup_gain = STARTUP_GAIN;
        self.overrange_recovery = false;
        self.accel = Rejection::new(self.accel.limit, self.timeout);
        self.mag = Rejection::new(self.mag.limit, self.timeout);
    }

    /// The gain of this update: the start-up ramp, then the setting. A gain of zero (gyro
    /// only) has no start-up, as Fusion's README says.
    fn gain(&mut self) -> f64 {
        if !self.startup || self.settings.gain == 0.0 {
            self.startup = false;
            return self.settings.gain;
        }
        self.startup_gain -= self.ramp_step;
        if self.startup_gain > self.settings.gain {
            return self.startup_gain;
        }
        self.startup = false;
        self.overrange_recovery = false;
        self.settings.gain
    }

    /// The field's direction, computed again only when the reading differs (bit for bit)
    /// from the last: a magnetometer is often read more slowly than the gyro.
    fn mag_direction(&mut self, m: Vector3<f64>) -> Option<Vector3<f64>> {
        let bits = m.map(f64::to_bits);
        match self.last_mag {
            Some((last, dir)) if last == bits => dir,
            _ => {
                let dir = direction(&m);
                self.last_mag = Some((bits, dir));
                dir
            }
        }
    }

    /// Up in body axes, half its length.
    fn half_up(&self) -> Vector3<f64> {
        let Quaternion { coords: c } = self.q;
        let (w, x, y, z) = (c.w, c.x, c.y, c.z);
        // The third row of the body-to-ENU matrix, halved.
        Vector3::new(x * z - w * y, y * z + w * x, w * w - 0.5 + z * z)
    }

    /// West in body axes, half its length.
    fn half_west(&self) -> Vector3<f64> {
        let Quaternion { coords: c } = self.q;
        let (w, x, y, z) = (c.w, c.x, c.y, c.z);
        // Minus the first row (East) of the body-to-ENU matrix, halved.
        Vector3::new(0.5 - w * w - x * x, w * z - x * y, -(x * z + w * y))
    }

    /// One update: gyro in deg/s, specific force in g (any scale: only its direction counts),
    /// the field in any unit or None, and the interval in seconds since the last update.
    /// Returns the new attitude, or what is wrong with the inputs (the filter is then left as
    /// it was; for a rate and interval whose step overflows, its attitude is).
    pub fn update(
        &mut self,
        gyro_dps: Vector3<f64>,
        accel: Vector3<f64>,
        mag: Option<Vector3<f64>>,
        dt_s: f64,
    ) -> Result<Quaternion<f64>, InputError> {
        check_inputs(&gyro_dps, &accel, mag.as_ref(), dt_s)?;
        let range = OVERRANGE_FRACTION * self.settings.gyro_range_dps;
        if self.settings.gyro_range_dps > 0.0 && gyro_dps.amax() > range {
            self.soft_restart();
            self.overrange_recovery = true;
        }
        let gain = self.gain();
        let half_up = self.half_up();

        self.accel.ignored = true;
        let mut half_feedback = Vector3::zeros();
        if let Some(a) = direction(&accel) {
            let r = residual(&a, &half_up);
            half_feedback += self.accel.judge(r, self.startup, self.timeout);
        }
        self.mag.ignored = true;
        if let Some(m) = mag.and_then(|m| self.mag_direction(m)) {
            // A field along Up gives no heading: the feedback is then zero, as Fusion's is.
            let west = direction(&half_up.cross(&m)).unwrap_or_else(Vector3::zeros);
            let r = residual(&west, &self.half_west());
            half_feedback += self.mag.judge(r, self.startup, self.timeout);
        }

        let gyro = gyro_dps.map(f64::to_radians) - self.bias;
        if self.settings.bias_gain > 0.0 && !self.startup {
            // The full feedback rate settles at -bias / gain; integrating it learns the bias.
            let limit = self.settings.bias_limit_dps.to_radians();
            self.bias -= 2.0 * half_feedback * (self.settings.bias_gain * dt_s);
            self.bias = self.bias.map(|b| b.clamp(-limit, limit));
        }
        let half_rate = 0.5 * gyro + half_feedback * gain;
        let dq = self.q * Quaternion::from_imag(half_rate * dt_s);
        let q = self.q + dq;
        let norm = q.norm();
        if !(norm.is_finite() && norm > 0.0) {
            // A rate times an interval too large for one update: the square overflows. The
            // attitude is kept (the ramp and the rejection counters have moved on).
            return Err(InputError {
                sensor: Sensor::Gyro,
                what: format!(
                    "over {dt_s} s turns the attitude by more than one update can represent"
                ),
            });
        }
        self.q = q * norm.recip();
        if mag.is_none() && self.startup {
            // Without a field, heading is held at zero until start-up ends (Fusion's choice:
            // the ramp's gain would otherwise turn an arbitrary heading).
            self.set_yaw_zero();
        }
        Ok(self.q)
    }

    /// Turns the attitude about Up so that body x points east (body y north when level).
    fn set_yaw_zero(&mut self) {
        let Quaternion { coords: c } = self.q;
        let yaw = (2.0 * (c.w * c.z + c.x * c.y)).atan2(1.0 - 2.0 * (c.y * c.y + c.z * c.z));
        let half = -0.5 * wrap_pi(yaw);
        self.q = Quaternion::new(half.cos(), 0.0, 0.0, half.sin()) * self.q;
    }

    /// The attitude now: body to ENU, scalar first.
    pub fn quaternion(&self) -> Quaternion<f64> {
        self.q
    }

    /// The in-filter gyro bias estimate in deg/s (zero unless [`Settings::bias_gain`] is set).
    pub fn bias_dps(&self) -> Vector3<f64> {
        self.bias.map(f64::to_degrees)
    }

    /// What the last update did.
    pub fn flags(&self) -> Flags {
        Flags {
            startup: self.startup,
            overrange_recovery: self.overrange_recovery,
            accel_ignored: self.accel.ignored,
            mag_ignored: self.mag.ignored,
            accel_recovery: self.accel.recovering(),
            mag_recovery: self.mag.recovering(),
        }
    }
}

/// The sensor whose reading an update refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// The gyro's reading.
    Gyro,
    /// The accelerometer's reading.
    Accel,
    /// The magnetometer's reading.
    Mag,
    /// The time since the previous update.
    Interval,
}

/// Why an update refused its inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    /// Which input was refused.
    pub sensor: Sensor,
    /// What is wrong with it.
    pub what: String,
}

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self.sensor {
            Sensor::Gyro => "the gyro rate",
            Sensor::Accel => "the specific force",
            Sensor::Mag => "the field",
            Sensor::Interval => "the interval",
        };
        write!(f, "{name} {}", self.what)
    }
}

impl std::error::Error for InputError {}

fn check_inputs(
    gyro_dps: &Vector3<f64>,
    accel: &Vector3<f64>,
    mag: Option<&Vector3<f64>>,
    dt_s: f64,
) -> Result<(), InputError> {
    let refuse = |sensor, what| Err(InputError { sensor, what });
    // Rates up to MAX_READING keep the quaternion's squares finite; the vectors are scaled
    // before they are normalised, so only their finiteness matters.
    // (amax passes over a NaN, so finiteness is checked element by element.)
    let largest = gyro_dps.amax();
    if !(gyro_dps.iter().all(|x| x.is_finite()) && largest <= crate::linalg::MAX_READING) {
        return refuse(
            Sensor::Gyro,
            format!(
                "reaches {largest:e} deg/s: beyond {:e}, no attitude can follow it",
                crate::linalg::MAX_READING
            ),
        );
    }
    for (sensor, v) in [(Sensor::Accel, Some(accel)), (Sensor::Mag, mag)] {
        if let Some(v) = v.filter(|v| !v.iter().all(|x| x.is_finite())) {
            return refuse(sensor, format!("is not finite ({v:?})"));
        }
    }
    if !(dt_s.is_finite() && dt_s >= 0.0) {
        return refuse(
            Sensor::Interval,
            format!("is {dt_s} s: it must be finite and not negative"),
        );
    }
    Ok(())
}

/// The unit vector along `v`, or None for a zero vector, in one division and three
/// products (the filter normalises three vectors an update, and the divisions were most of
/// its time). When the squared length would leave the normal numbers (components beyond
/// about 1e154 or below 1e-154, as 1e300 and 1e-300 do), the vector is scaled by its largest
/// component first.
fn direction(v: &Vector3<f64>) -> Option<Vector3<f64>> {
    let n2 = v.norm_squared();
    if (f64::MIN_POSITIVE..=f64::MAX).contains(&n2) {
        return Some(v * n2.sqrt().recip());
    }
    // A division each: the reciprocal of a subnormal component would overflow.
    let m = v.amax();
    (m > 0.0).then(|| {
        let s = v.map(|x| x / m);
        s * s.norm().recip()
    })
}

/// The half residual between a measured unit vector and a predicted half-length one: their
/// cross product below 90 deg of error, a unit vector along it beyond (turn at full rate).
fn residual(sensor: &Vector3<f64>, half_reference: &Vector3<f64>) -> Vector3<f64> {
    let c = sensor.cross(half_reference);
    if sensor.dot(half_reference) > 0.0 || c == Vector3::zeros() {
        c
    } else {
        c.normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::{euler_deg, from_euler, inclination_heading_error};

    /// Body-frame readings of an instrument at attitude `q` (body to ENU) in a field with
    /// north component 20 and down component 40 (uT, a European dip of 63 deg).
    fn readings(q: Quaternion<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let u = nalgebra::UnitQuaternion::from_quaternion(q);
        let up = u.inverse_transform_vector(&Vector3::z());
        let field = u.inverse_transform_vector(&Vector3::new(0.0, 20.0, -40.0));
        (up, field)
    }

    fn run(settings: Settings, truth: Quaternion<f64>, seconds: f64) -> Ahrs {
        let mut ahrs = Ahrs::new(settings);
        let (a, m) = readings(truth);
        let dt = 1.0 / settings.sample_rate_hz;
        for _ in 0..(seconds * settings.sample_rate_hz) as usize {
            ahrs.update(Vector3::zeros(), a, Some(m), dt)
                .expect("finite inputs");
        }
        ahrs
    }

    #[test]
    fn converges_from_the_identity_during_start_up() {
        // At rest, tilted 30 deg and turned 120 deg. Below 90 deg of error the feedback turns
        // the estimate at gain * sin(error), so the error decays as exp(-integral of the
        // gain): e^-15.75 over the 3 s ramp, another e^-0.5 in the fourth second. From about
        // 1 rad once the error is below 90 deg that leaves some 1e-7 rad; 1e-5 rad (2 arcsec)
        // allows for the time the heading spends beyond 90 deg, where the rate is capped.
        let truth = from_euler(30f64.to_radians(), -20f64.to_radians(), 120f64.to_radians());
        let ahrs = run(Settings::default(), truth, 4.0);
        let (i, h) = inclination_heading_error(ahrs.quaternion(), truth);
        assert!(i < 1e-5 && h < 1e-5, "inclination {i} heading {h} rad");
        assert!(!ahrs.flags().startup);
    }

    #[test]
    fn start_up_lasts_three_seconds_of_updates() {
        // The ramp falls by (10 - 0.5) / 3 / rate per update: it ends on update 3 * rate.
        let mut ahrs = Ahrs::new(Settings::default());
        let mut ended = None;
        for k in 1..=400 {
            ahrs.update(Vector3::zeros(), Vector3::z(), None, 0.01)
                .expect("finite inputs");
            if ended.is_none() && !ahrs.flags().startup {
                ended = Some(k);
            }
        }
        let k = ended.expect("start-up ends");
        assert!((299..=301).contains(&k), "start-up ended on update {k}");
    }

    #[test]
    fn gyro_alone_with_zero_gain_is_the_first_order_update() {
        // With no feedback the step is q + q (0, w dt / 2), renormalised: 90 deg/s about Up
        // for one second in 1000 steps is 90 deg of heading to within the first-order error
        // (of order w^3 dt^2, far below 1e-6 rad here).
        let settings = Settings {
            gain: 0.0,
            sample_rate_hz: 1000.0,
            ..Settings::default()
        };
        let mut ahrs = Ahrs::new(settings);
        for _ in 0..1000 {
            ahrs.update(Vector3::new(0.0, 0.0, 90.0), Vector3::z(), None, 0.001)
                .expect("finite inputs");
        }
        let (_, _, h) = euler_deg(ahrs.quaternion());
        assert!((h - 90.0).abs() < 1e-4, "heading {h}");
    }

    #[test]
    fn a_disturbed_accelerometer_is_rejected_then_recovered() {
        // Level and settled, then the specific force swings 30 deg (a long acceleration):
        // above the 10 deg threshold it is ignored, until the trigger passes the timeout
        // (5 s = 500 updates at 100 Hz, +1 an update), then used again.
        let mut ahrs = run(Settings::default(), Quaternion::identity(), 4.0);
        let (_, m) = readings(Quaternion::identity());
        let tilted = Vector3::new(30f64.to_radians().sin(), 0.0, 30f64.to_radians().cos());
        let mut first_used = None;
        for k in 1..=600 {
            ahrs.update(Vector3::zeros(), tilted, Some(m), 0.01)
                .expect("finite inputs");
            let f = ahrs.flags();
            if k < 500 {
                assert!(f.accel_ignored && !f.accel_recovery, "update {k}: {f:?}");
            }
            if first_used.is_none() && !f.accel_ignored {
                first_used = Some(k);
            }
        }
        assert_eq!(
            first_used,
            Some(501),
            "recovery starts when the trigger passes 500"
        );
        assert!(ahrs.flags().accel_recovery);
    }

    #[test]
    fn overrange_restarts_the_ramp_but_keeps_the_attitude() {
        let mut ahrs = run(Settings::default(), Quaternion::identity(), 4.0);
        let before = ahrs.quaternion();
        ahrs.update(Vector3::new(1990.0, 0.0, 0.0), Vector3::z(), None, 1e-6)
            .expect("finite inputs");
        let f = ahrs.flags();
        assert!(f.startup && f.overrange_recovery, "{f:?}");
        let (i, _) = inclination_heading_error(ahrs.quaternion(), before);
        assert!(i < 1e-3, "the attitude moved by {i} rad");
    }

    #[test]
    fn without_a_field_heading_stays_zero_through_start_up() {
        let truth = from_euler(10f64.to_radians(), 5f64.to_radians(), 0.0);
        let mut ahrs = Ahrs::new(Settings::default());
        let (a, _) = readings(truth);
        for _ in 0..200 {
            ahrs.update(Vector3::new(0.0, 0.0, 1.0), a, None, 0.01)
                .expect("finite inputs");
            let c = ahrs.quaternion().coords;
            let yaw = (2.0 * (c.w * c.z + c.x * c.y)).atan2(1.0 - 2.0 * (c.y * c.y + c.z * c.z));
            assert!(yaw.abs() < 1e-12, "yaw {yaw}");
        }
    }

    #[test]
    fn the_bias_estimate_learns_a_constant_bias() {
        // A gyro reading (0.3, -0.2, 0.25) deg/s at rest: with the integral on, the estimate
        // converges with time constant about gain / bias_gain = 10 s; after 120 s it is within
        // 1 % of the truth and the attitude error left by the bias (about bias / gain, 0.6 deg
        // without the integral) is gone.
        let settings = Settings {
            bias_gain: 0.05,
            ..Settings::default()
        };
        let truth = from_euler(0.2, -0.1, 1.0);
        let (a, m) = readings(truth);
        let b = Vector3::new(0.3, -0.2, 0.25);
        let mut ahrs = Ahrs::new(settings);
        let mut plain = Ahrs::new(Settings::default());
        for _ in 0..12_000 {
            ahrs.update(b, a, Some(m), 0.01).expect("finite inputs");
            plain.update(b, a, Some(m), 0.01).expect("finite inputs");
        }
        let est = ahrs.bias_dps();
        assert!((est - b).norm() < 0.01 * b.norm(), "estimate {est:?}");
        let (i, h) = inclination_heading_error(ahrs.quaternion(), truth);
        let (ip, hp) = inclination_heading_error(plain.quaternion(), truth);
        assert!(
            i.hypot(h) < 0.01f64.to_radians(),
            "with the integral {i} {h}"
        );
        assert!(ip.hypot(hp) > 0.3f64.to_radians(), "without it {ip} {hp}");
    }

    #[test]
    fn inputs_that_no_attitude_can_follow_are_refused() {
        let mut ahrs = Ahrs::new(Settings::default());
        let z = Vector3::z();
        for (g, a, m, dt, sensor) in [
            (Vector3::new(1e300, 0.0, 0.0), z, None, 0.01, Sensor::Gyro),
            (
                Vector3::zeros(),
                Vector3::new(f64::NAN, 0.0, 1.0),
                None,
                0.01,
                Sensor::Accel,
            ),
            (
                Vector3::zeros(),
                z,
                Some(Vector3::new(0.0, f64::INFINITY, 0.0)),
                0.01,
                Sensor::Mag,
            ),
            (Vector3::zeros(), z, None, -0.01, Sensor::Interval),
        ] {
            let e = ahrs.update(g, a, m, dt).expect_err("refused");
            assert_eq!(e.sensor, sensor, "{e}");
        }
        assert_eq!(
            ahrs.quaternion(),
            Quaternion::identity(),
            "the filter is left as it was"
        );
        // Finite inputs whose step overflows: 1e150 deg/s over 1e10 s. The attitude is kept.
        let e = ahrs
            .update(Vector3::new(1e150, 0.0, 0.0), z, None, 1e10)
            .expect_err("overflows");
        assert_eq!(e.sensor, Sensor::Gyro, "{e}");
        assert!(
            e.to_string().contains("more than one update can represent"),
            "{e}"
        );
        assert_eq!(ahrs.quaternion(), Quaternion::identity());
        // Readings of any finite size are only directions: 1e300 g and 1e-300 g give the
        // same attitude as 1 g.
        let tilt = Vector3::new(0.3, -0.2, 0.9);
        let mut reference = Ahrs::new(Settings::default());
        let mut huge = Ahrs::new(Settings::default());
        let mut tiny = Ahrs::new(Settings::default());
        for _ in 0..100 {
            let q = reference
                .update(Vector3::zeros(), tilt, None, 0.01)
                .expect("finite");
            let qh = huge
                .update(Vector3::zeros(), tilt * 1e300, None, 0.01)
                .expect("finite");
            let qt = tiny
                .update(Vector3::zeros(), tilt * 1e-300, None, 0.01)
                .expect("finite");
            assert!((q - qh).norm() < 1e-12 && (q - qt).norm() < 1e-12);
        }
    }

    /// Unit length to a few ulps on both sides of the range where the squared length stays
    /// a normal number, down to the smallest subnormal and up to the largest finite value.
    /// The tolerance, 4 ulps of 1: the squared length, its root, the reciprocal and the
    /// product each round once (half an ulp each), and the test's own norm adds one more.
    #[test]
    fn directions_of_any_size_have_unit_length() {
        for scale in [
            1.0,
            1e150,
            1e154,
            1e155,
            1e300,
            f64::MAX / 2.0,
            1e-150,
            1e-154,
            1e-155,
            1e-300,
            5e-324,
        ] {
            for v in [
                Vector3::new(0.3, -0.2, 0.9),
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(-1.0, 1.0, 1.0),
            ] {
                let d = direction(&(v * scale)).expect("not zero");
                // 5e-324 times 0.3 rounds to 5e-324: the direction then differs, but its
                // length must still be 1.
                assert!(
                    (d.norm() - 1.0).abs() < 4.0 * f64::EPSILON,
                    "{scale:e} {v:?}: {d:?}"
                );
                if scale >= 1e-300 {
                    assert!(
                        (d - v.normalize()).norm() < 4.0 * f64::EPSILON,
                        "{scale:e} {v:?}"
                    );
                }
            }
        }
        assert_eq!(direction(&Vector3::zeros()), None);
    }

    /// A field repeated from the last update is not normalised again: the filter must give
    /// bit for bit what it gives when every reading is taken anew, through repeats and
    /// changes, among them a component that changes only its sign of zero.
    #[test]
    fn a_repeated_field_gives_what_a_new_one_gives() {
        let (a, m) = readings(from_euler(0.2, -0.1, 1.0));
        let m_neg = Vector3::new(m.x, m.y, -0.0);
        let m_pos = Vector3::new(m.x, m.y, 0.0);
        let fields = [m, m, m, m_pos, m_pos, m_neg, m_neg, m, m, m_pos];
        let mut cached = Ahrs::new(Settings::default());
        let mut fresh = Ahrs::new(Settings::default());
        for (k, f) in fields.iter().cycle().take(500).enumerate() {
            let w = Vector3::new(1.0, -2.0, 0.5) * ((k % 7) as f64);
            let q1 = cached.update(w, a, Some(*f), 0.01).expect("valid");
            fresh.last_mag = None;
            let q2 = fresh.update(w, a, Some(*f), 0.01).expect("valid");
            assert_eq!(
                q1.coords.map(f64::to_bits),
                q2.coords.map(f64::to_bits),
                "update {k}"
            );
        }
    }

    #[test]
    fn settings_are_checked() {
        assert!(Settings::default().problem().is_none());
        let bad = [
            Settings {
                gain: f64::NAN,
                ..Settings::default()
            },
            Settings {
                gain: -1.0,
                ..Settings::default()
            },
            Settings {
                sample_rate_hz: 0.0,
                ..Settings::default()
            },
            Settings {
                accel_rejection_deg: 120.0,
                ..Settings::default()
            },
            Settings {
                rejection_timeout_s: 1e300,
                ..Settings::default()
            },
        ];
        for s in bad {
            assert!(s.problem().is_some(), "{s:?}");
        }
    }
}
