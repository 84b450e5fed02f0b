//! Multi-position calibration without a rate table: the method of Tedaldi, Pretto and
//! Menegatti ("A robust and easy to implement method for IMU calibration without external
//! equipments", ICRA 2014; the imu_tk library), with what its users miss added: standard
//! errors, a report of the rest detector, no initial guess in raw units, and refusals that say
//! what to do.
//!
//! The instrument is held still in many orientations and turned by hand between them.
//! - Rests: the variance of each accelerometer axis over a sliding window, its norm compared
//!   with that of the first rest (the first `init_rest_s` seconds) times a multiple; every
//!   multiple of [`Options::multiples`] is tried, and the one whose rests give the lowest
//!   accelerometer residual is kept (as imu_tk does).
//! - Accelerometer: `a = C (a_raw - b_a)` with `C` upper triangular (three scales and three
//!   misalignment terms: the body frame is the accelerometer's, body z along its z axis and its
//!   y axis in the body y-z plane) and the bias `b_a`, fitted so that every rest reads one g.
//!   The start is a closed-form ellipsoid through the rests' means, so nothing is guessed.
//! - Gyro: `w = G (w_raw - b_g)` (deg/s) with `G` a full 3x3 matrix (scales and misalignment
//!   relative to the accelerometer's frame) and `b_g` the first rest's mean (optionally
//!   refined). The corrected rates are integrated between consecutive rests, each sample's
//!   rate held over its interval (the exact quaternion step of [`crate::attitude`]), and the
//!   gravity the first rest saw, turned into the second rest's frame, is compared with what
//!   the second rest measured. The Jacobian of those residuals is exact (the rotation's right
//!   Jacobian, propagated backwards along each turn), so Levenberg-Marquardt needs one pass
//!   per iteration. The nominal scale is found from the data: the rotation the raw rates add
//!   up to against the angle between the rests' gravity directions.
//!
//! In the contract's calibration file (section 2 and 8.1): `matrix` is `G^-1`, `bias` is
//! `b_g`, `accel.matrix` is `C^-1` (upper triangular) and `accel.bias` is `b_a`.

pub use crate::Refusal;
use levenberg_marquardt::LeastSquaresProblem;
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, Quaternion, SymmetricEigen, Vector3};

use crate::attitude::rotation_vector_quat;
use crate::cal::{AccelModel, Calibration, matrix_json, vector_json};
use crate::lsq::{Minimum, minimise, unit_covariance};
use serde_json::json;

mod accel;
mod calibration;
mod gyro;
mod rests;
mod uncertainty;

pub use accel::AccelFit;
use accel::*;
pub use gyro::GyroFit;
use gyro::*;
use rests::*;
use uncertainty::*;

/// The method's settings; [`Options::default`] is imu_tk's.
#[derive(Debug, Clone)]
pub struct Options {
    /// The first rest's length, seconds: it gives the gyro bias and the noise level the rest
    /// detector compares with (imu_tk: 30 s).
    pub init_rest_s: f64,
    /// The rest detector's window, seconds (imu_tk: 100 samples).
    pub window_s: f64,
    /// Threshold multiples of the first rest's variance norm that are tried (imu_tk: 2 to 10).
    pub multiples: Vec<f64>,
    /// The fewest rests a calibration accepts (imu_tk: 12).
    pub min_rests: usize,
    /// The gyro's nominal scale, input units per deg/s; found from the data when `None`.
    pub gyro_scale: Option<f64>,
    /// Refine the gyro bias with the matrix (else the first rest's mean is kept).
    pub refine_gyro_bias: bool,
    /// How the rates are integrated over each turn.
    pub integration: Integration,
}

/// How a turn's rates are integrated, as `attitude`'s methods of the same names do it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integration {
    /// Each sample's rate held until the next sample: the rotation vector `w_i dt` exactly.
    #[default]
    Exact,
    /// The rate taken as changing linearly between samples: the rotation vector of the mean
    /// rate with the two-sample coning term, `(w_i + w_i+1) dt / 2 + (w_i x w_i+1) dt^2 / 12`,
    /// third-order in the interval (as a fourth-order Runge-Kutta step on linearly
    /// interpolated rates is). Its Jacobian leaves out the coning term's own derivative, a part
    /// in 1e4 at hand-held rates, which moves the standard errors by as much and the solution
    /// not at all.
    Coning,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            init_rest_s: 30.0,
            window_s: 1.0,
            multiples: (2..=10).map(f64::from).collect(),
            min_rests: 12,
            gyro_scale: None,
            refine_gyro_bias: false,
            integration: Integration::Exact,
        }
    }
}

fn refuse<T>(what: impl Into<String>) -> Result<T, Refusal> {
    Err(Refusal(what.into()))
}

/// The recording: time (s), raw gyro and raw accelerometer readings, sample by sample.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Sample times, seconds.
    pub t: Vec<f64>,
    /// Raw gyro readings, one per time.
    pub gyro: Vec<Vector3<f64>>,
    /// Raw accelerometer readings, one per time.
    pub accel: Vec<Vector3<f64>>,
}

impl Recording {
    /// Appends one sample.
    pub fn push(&mut self, t: f64, gyro: [f64; 3], accel: [f64; 3]) {
        self.t.push(t);
        self.gyro.push(gyro.into());
        self.accel.push(accel.into());
    }

    /// The samples so far.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// A rest: samples `start..end` (end excluded).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rest {
    /// The rest's first sample.
    pub start: usize,
    /// The sample after its last.
    pub end: usize,
    /// Its first sample's time, seconds.
    pub start_t: f64,
    /// Its last sample's time, seconds.
    pub end_t: f64,
    /// Mean raw accelerometer reading.
    pub accel_mean: Vector3<f64>,
    /// The covariance of the raw readings about that mean (its scatter, not the mean's).
    pub accel_cov: Matrix3<f64>,
}

/// What the detector found at one threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct Threshold {
    /// The multiple of the first rest's variance norm tried.
    pub multiple: f64,
    /// The threshold on the windowed variance norm, in squared accelerometer input units.
    pub threshold: f64,
    /// The rests found at it.
    pub rests: usize,
    /// RMS of `|a| - 1` (g) over the rests after the accelerometer fit, or why there is none.
    pub accel_residual: Result<f64, String>,
}

/// Everything a calibration found.
#[derive(Debug, Clone)]
pub struct Solution {
    /// The accelerometer's fit.
    pub accel: AccelFit,
    /// The gyro's fit.
    pub gyro: GyroFit,
    /// The rests of the threshold used, in time order.
    pub rests: Vec<Rest>,
    /// What every threshold tried found.
    pub thresholds: Vec<Threshold>,
    /// The multiple whose rests were used.
    pub multiple: f64,
    /// The windowed variance norm per sample (what the detector compared), for a figure.
    pub variance_norm: Vec<f64>,
    /// The first rest's variance norm, which the thresholds are multiples of.
    pub init_variance_norm: f64,
    /// The median sampling interval, seconds.
    pub sample_interval_s: f64,
    /// How the turns were integrated.
    pub integration: Integration,
}

/// The largest turn one sample may make, deg: beyond it the hand turned faster than the
/// sampling can follow (the rate changes within an interval, and the integration's error with
/// it).
pub const MAX_STEP_DEG: f64 = 10.0;

/// The rests' mean readings must spread out of a plane: the smallest axis of their scatter
/// over the largest at least this ratio (about 13 deg out of the plane on average).
pub const MIN_SPREAD_RATIO: f64 = 0.05;

/// Runs the calibration: the first rest judged, the threshold whose rests fit the
/// accelerometer best, then the gyro over the turns between those rests.
pub fn fit(rec: &Recording, opts: &Options) -> Result<Solution, Refusal> {
    check_options(opts)?;
    let dt = check_recording(rec)?;
    let first = FirstRest::judge(rec, opts, dt)?;
    let chosen = Chosen::best(rec, opts, &first, dt)?;
    let init = &rec.gyro[..first.end];
    let rest_bias = mean(init);
    let bias_rest_std_err = std_of_mean(init, &rest_bias);
    let turns = turns_between(&chosen.rests, &chosen.accel);
    let noise = Noise {
        rests: &chosen.rests,
        accel: &chosen.accel,
        rate_cov: covariance_of(init),
        init_samples: first.end,
    };
    let gyro = fit_gyro(rec, &turns, rest_bias, bias_rest_std_err, &noise, opts)?;
    Ok(Solution {
        accel: chosen.accel,
        gyro,
        rests: chosen.rests,
        thresholds: chosen.thresholds,
        multiple: chosen.multiple,
        variance_norm: first.variance_norm,
        init_variance_norm: first.variance,
        sample_interval_s: dt,
        integration: opts.integration,
    })
}

fn check_options(o: &Options) -> Result<(), Refusal> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(o.init_rest_s) || !positive(o.window_s) {
        return refuse("the first rest's length and the window must be positive seconds");
    }
    if o.multiples.is_empty() || !o.multiples.iter().all(|&k| positive(k)) {
        return refuse("the threshold multiples must be positive numbers");
    }
    if o.min_rests < 10 {
        return refuse(
            "at least 10 rests are needed: the accelerometer has 9 parameters and the fit must judge them",
        );
    }
    if o.gyro_scale.is_some_and(|s| !(s.is_finite() && s != 0.0)) {
        return refuse("the nominal gyro scale must be a finite number other than zero");
    }
    Ok(())
}

/// Checks the samples and returns the median sampling interval.
fn check_recording(rec: &Recording) -> Result<f64, Refusal> {
    let n = rec.len();
    if n < 100 {
        return refuse(format!(
            "{n} samples: a multi-position session has thousands (a first rest, then many rests and turns)"
        ));
    }
    crate::linalg::check_timed_samples(&rec.t, &[&rec.gyro, &rec.accel]).map_err(Refusal)?;
    let mut dts: Vec<f64> = rec.t.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = dts.len() / 2;
    let (_, &mut dt, _) = dts.select_nth_unstable_by(mid, f64::total_cmp);
    Ok(dt)
}
#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit, UnitQuaternion};

    /// A noise-free session: an instrument with known models, a first rest, then rests in
    /// `n` orientations joined by turns about varying axes.
    pub(crate) fn session(
        m_g: Matrix3<f64>,
        b_g: Vector3<f64>,
        a_inv: Matrix3<f64>,
        b_a: Vector3<f64>,
        n: usize,
    ) -> Recording {
        session_with(m_g, b_g, a_inv, b_a, n, false, 1.5)
    }

    /// [`session`] with every turn about body x when `planar` (the rests' gravity directions
    /// then lie in one plane), and turns of `turn_s` seconds.
    fn session_with(
        m_g: Matrix3<f64>,
        b_g: Vector3<f64>,
        a_inv: Matrix3<f64>,
        b_a: Vector3<f64>,
        n: usize,
        planar: bool,
        turn_s: f64,
    ) -> Recording {
        let mut rec = Recording::default();
        let hz = 100.0;
        let dt = 1.0 / hz;
        let mut q = UnitQuaternion::identity();
        let mut t = 0.0;
        let push = |q: &UnitQuaternion<f64>, w: Vector3<f64>, t: f64, rec: &mut Recording| {
            let up = q.inverse_transform_vector(&Vector3::z());
            let g = m_g * w + b_g;
            // A dither far below the fit's precision, so that rests have the noise the
            // detector compares with.
            let k = rec.len();
            let dither = Vector3::new(1.0, -1.0, 1.0) * (1e-3 * ((k * 7919) % 13) as f64);
            let a = a_inv * up + b_a + dither;
            rec.push(t, g.into(), a.into());
        };
        for _ in 0..(35.0 * hz) as usize {
            push(&q, Vector3::zeros(), t, &mut rec);
            t += dt;
        }
        for k in 0..n {
            // Turn about an axis that changes from turn to turn, 60 to 130 deg in 1.5 s
            // with a sine-squared rate profile.
            let phase = k as f64 * 2.399;
            let axis = if planar {
                Vector3::x_axis()
            } else {
                Unit::new_normalize(Vector3::new(
                    phase.cos(),
                    phase.sin(),
                    0.6 * (1.7 * phase).cos(),
                ))
            };
            let angle = (60.0 + 70.0 * ((k as f64 * 0.77).sin() * 0.5 + 0.5)).to_radians();
            let steps = (turn_s * hz).round() as usize;
            for i in 0..steps {
                let s = (std::f64::consts::PI * (i as f64 + 0.5) / steps as f64).sin();
                let rate = angle / turn_s * 2.0 * s * s; // rad/s; integrates to `angle`
                let w = axis.into_inner() * rate;
                push(&q, w.map(f64::to_degrees), t, &mut rec);
                q *= UnitQuaternion::from_scaled_axis(w * dt);
                t += dt;
            }
            for _ in 0..(2.0 * hz) as usize {
                push(&q, Vector3::zeros(), t, &mut rec);
                t += dt;
            }
        }
        rec
    }

    fn truth() -> (Matrix3<f64>, Vector3<f64>, Matrix3<f64>, Vector3<f64>) {
        let m_g = Rotation3::from_euler_angles(0.01, -0.02, 0.015).into_inner()
            * Matrix3::from_diagonal(&Vector3::new(65.5, 64.2, 66.3))
            * Matrix3::new(1.0, 0.004, -0.003, 0.0, 1.0, 0.006, 0.0, 0.0, 1.0);
        let b_g = Vector3::new(40.0, -25.0, 12.0);
        let a_inv = Matrix3::new(8200.0, 30.0, -45.0, 0.0, 8150.0, 20.0, 0.0, 0.0, 8300.0);
        let b_a = Vector3::new(120.0, -80.0, 300.0);
        (m_g, b_g, a_inv, b_a)
    }

    #[test]
    fn a_noise_free_session_is_recovered() {
        // Exact readings of rates held over each 10 ms interval: the exact integration is the
        // session's own model, the coning one differs from it by its third-order term (about
        // 1e-5 of the scale); 1e-4 holds both. The accelerometer is exact to the dither.
        let (m_g, b_g, a_inv, b_a) = truth();
        let rec = session(m_g, b_g, a_inv, b_a, 24);
        let coning = Options {
            integration: Integration::Coning,
            ..Options::default()
        };
        for opts in [Options::default(), coning] {
            let sol = fit(&rec, &opts).expect("calibrates");
            assert_eq!(sol.rests.len(), 25);
            let a_true_c = a_inv.try_inverse().unwrap();
            assert!(
                ((sol.accel.correction - a_true_c).norm() / a_true_c.norm()) < 1e-6,
                "{} vs {a_true_c}",
                sol.accel.correction
            );
            assert!((sol.accel.bias - b_a).norm() < 2e-2, "{}", sol.accel.bias);
            let g_true = m_g.try_inverse().unwrap();
            let rel = (sol.gyro.correction - g_true).norm() / g_true.norm();
            assert!(rel < 1e-4, "{rel}: {} vs {g_true}", sol.gyro.correction);
            assert!((sol.gyro.bias - b_g).norm() < 1e-9);
            assert!(sol.gyro.nominal_from_data);
            assert!(sol.gyro.residual_after_deg.iter().all(|&a| a < 0.01));
        }
    }

    #[test]
    fn the_jacobian_is_the_derivative_of_the_residuals() {
        // The analytic Jacobian against central differences (step 1e-6 of each parameter:
        // the difference's truncation error is ~1e-12 and its rounding ~1e-10).
        let (m_g, b_g, a_inv, b_a) = truth();
        let rec = session(m_g, b_g, a_inv, b_a, 4);
        let rests = [
            (0, 3500),
            (3650, 3850),
            (4000, 4200),
            (4350, 4550),
            (4700, 4900),
        ];
        let a_c = a_inv.try_inverse().unwrap();
        let ups: Vec<Vector3<f64>> = rests
            .iter()
            .map(|&(s, e)| (a_c * (mean(&rec.accel[s..e]) - b_a)).normalize())
            .collect();
        let turns: Vec<Turn> = (0..4)
            .map(|k| Turn {
                from: rests[k].1 - 1,
                to: rests[k + 1].0,
                up_from: ups[k],
                up_to: ups[k + 1],
            })
            .collect();
        let g0 = m_g.try_inverse().unwrap() * 1.01;
        let mut p = DVector::zeros(12);
        for r in 0..3 {
            for c in 0..3 {
                p[3 * r + c] = g0[(r, c)];
            }
        }
        p.rows_mut(9, 3)
            .copy_from(&(b_g + Vector3::new(1.0, 2.0, -1.0)));
        // Exact: the analytic Jacobian is exact. Coning: it leaves out the coning term's own
        // derivative, a part in 1e4 at these rates (up to 170 deg/s over 10 ms: the term is
        // 1/12 of the product of two steps of 0.03 rad).
        for (integration, tol) in [(Integration::Exact, 1e-5), (Integration::Coning, 1e-3)] {
            let mut prob = GyroProblem {
                rec: &rec,
                turns: &turns,
                p: p.clone(),
                fixed_bias: b_g,
                integration,
            };
            let j = prob.jacobian().unwrap();
            for k in 0..12 {
                let h = 1e-6 * p[k].abs().max(1e-3);
                let mut plus = p.clone();
                plus[k] += h;
                prob.set_params(&plus);
                let rp = prob.residuals().unwrap();
                let mut minus = p.clone();
                minus[k] -= h;
                prob.set_params(&minus);
                let rm = prob.residuals().unwrap();
                let numeric = (rp - rm) / (2.0 * h);
                let err = (numeric - j.column(k)).norm() / j.column(k).norm().max(1e-12);
                assert!(
                    err < tol,
                    "{integration:?}, parameter {k}: relative error {err}"
                );
            }
        }
    }

    #[test]
    fn a_first_rest_exactly_as_long_as_asked_is_accepted() {
        // The session's first rest lasts 35 s; the detector's window at its end reaches into
        // the turn after it, which must not count as a move within the rest.
        let (m_g, b_g, a_inv, b_a) = truth();
        let rec = session(m_g, b_g, a_inv, b_a, 24);
        let o = Options {
            init_rest_s: 35.0,
            ..Options::default()
        };
        fit(&rec, &o).expect("a first rest of exactly --init-rest-s");
    }

    #[test]
    fn refusals_say_what_is_missing() {
        let (m_g, b_g, a_inv, b_a) = truth();
        // Too few rests: six turns give seven rests, the default needs 12.
        let few = session(m_g, b_g, a_inv, b_a, 6);

        let e = fit(&few, &Options::default()).unwrap_err();
        assert!(
            e.0.contains("7 rests") && e.0.contains("12 are needed"),
            "{e}"
        );
        // A first rest too short for --init-rest-s 40 (the session's is 35 s).
        let rec = session(m_g, b_g, a_inv, b_a, 24);
        let o = Options {
            init_rest_s: 40.0,
            ..Options::default()
        };
        let e = fit(&rec, &o).unwrap_err();
        assert!(e.0.contains("within the first rest"), "{e}");
        // Every turn about one axis: the gravity directions lie in a plane. Enough rests were
        // found, so the message does not say too few were.
        let planar = session_with(m_g, b_g, a_inv, b_a, 24, true, 1.5);
        let e = fit(&planar, &Options::default()).unwrap_err();
        assert!(e.0.contains("lie near a plane"), "{e}");
        assert!(e.0.contains("do not determine the accelerometer"), "{e}");
        assert!(!e.0.contains("at most"), "{e}");
        // A recording that moves from its first sample: the first rest is missing.
        let first_turn = rec.t.partition_point(|&t| t < 35.0);
        let mut moving = Recording::default();
        for i in first_turn..rec.len() {
            moving.push(rec.t[i], rec.gyro[i].into(), rec.accel[i].into());
        }
        let e = fit(&moving, &Options::default()).unwrap_err();
        assert!(e.0.contains("does not start at rest"), "{e}");
        // Turns of 60 to 130 deg in 0.1 s: up to 26 deg in one 10 ms sample.
        let fast = session_with(m_g, b_g, a_inv, b_a, 24, false, 0.1);
        let e = fit(&fast, &Options::default()).unwrap_err();
        assert!(e.0.contains("too fast for the sampling rate"), "{e}");
        // A dead accelerometer: no noise to detect rests by.
        let mut dead = rec.clone();
        dead.accel
            .iter_mut()
            .for_each(|a| *a = Vector3::new(1.0, 2.0, 3.0));
        let e = fit(&dead, &Options::default()).unwrap_err();
        assert!(e.0.contains("dead or constant"), "{e}");
        // A reading beyond range, and time that stands still.
        let mut huge = rec.clone();
        huge.gyro[500].x = 1e300;
        assert!(
            fit(&huge, &Options::default())
                .unwrap_err()
                .0
                .contains("sample 501")
        );
        let mut stuck = rec;
        stuck.t[800] = stuck.t[799];
        let e = fit(&stuck, &Options::default()).unwrap_err();
        assert!(e.0.contains("time does not increase"), "{e}");
    }
}
