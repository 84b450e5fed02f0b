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
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, Quaternion, SymmetricEigen, Vector3};

use crate::attitude::rotation_vector_quat;
use crate::cal::{AccelModel, Calibration, matrix_json, vector_json};
use serde_json::json;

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
    pub t: Vec<f64>,
    pub gyro: Vec<Vector3<f64>>,
    pub accel: Vec<Vector3<f64>>,
}

impl Recording {
    pub fn push(&mut self, t: f64, gyro: [f64; 3], accel: [f64; 3]) {
        self.t.push(t);
        self.gyro.push(gyro.into());
        self.accel.push(accel.into());
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// A rest: samples `start..end` (end excluded).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rest {
    pub start: usize,
    pub end: usize,
    pub start_t: f64,
    pub end_t: f64,
    /// Mean raw accelerometer reading.
    pub accel_mean: Vector3<f64>,
    /// The covariance of the raw readings about that mean (its scatter, not the mean's).
    pub accel_cov: Matrix3<f64>,
}

/// What the detector found at one threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct Threshold {
    pub multiple: f64,
    /// The threshold on the windowed variance norm, in squared accelerometer input units.
    pub threshold: f64,
    pub rests: usize,
    /// RMS of `|a| - 1` (g) over the rests after the accelerometer fit, or why there is none.
    pub accel_residual: Result<f64, String>,
}

/// The accelerometer part: `a = C (a_raw - b)`.
#[derive(Debug, Clone, PartialEq)]
pub struct AccelFit {
    pub correction: Matrix3<f64>,
    pub bias: Vector3<f64>,
    /// Standard errors of the six upper elements of `C` (row by row: c00 c01 c02 c11 c12 c22)
    /// and of the bias.
    pub correction_std_err: [f64; 6],
    pub bias_std_err: Vector3<f64>,
    /// `|a| - 1` per rest, at the closed-form start and after the fit.
    pub residual_before: Vec<f64>,
    pub residual_after: Vec<f64>,
}

impl AccelFit {
    /// RMS of `|a| - 1` over the rests after the fit, g.
    pub fn rms_g(&self) -> f64 {
        rms(&self.residual_after)
    }

    /// imu_tk's factors `C = T K`: the scales `K` (g per input unit) and the misalignment
    /// angles `[a_yz, a_zy, a_zx]` (rad) of `T = [[1, -a_yz, a_zy], [0, 1, -a_zx], [0, 0, 1]]`.
    pub fn scales_and_angles(&self) -> (Vector3<f64>, [f64; 3]) {
        let c = &self.correction;
        let k = Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]);
        (
            k,
            [
                -c[(0, 1)] / c[(1, 1)],
                c[(0, 2)] / c[(2, 2)],
                -c[(1, 2)] / c[(2, 2)],
            ],
        )
    }

    pub fn correct(&self, a_raw: &Vector3<f64>) -> Vector3<f64> {
        self.correction * (a_raw - self.bias)
    }
}

/// The gyro part: `w = G (w_raw - b)` in deg/s.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroFit {
    pub correction: Matrix3<f64>,
    pub bias: Vector3<f64>,
    /// Row by row.
    pub correction_std_err: Matrix3<f64>,
    /// Zero unless the bias was refined (it is then the fit's; else see `bias_rest_std_err`).
    pub bias_std_err: Vector3<f64>,
    /// The standard error of the first rest's mean (white noise assumed).
    pub bias_rest_std_err: Vector3<f64>,
    /// The nominal scale the fit started from, input units per deg/s, and where it came from.
    pub nominal_scale: f64,
    pub nominal_from_data: bool,
    /// The angle (deg) between each turn's predicted and measured gravity, at the nominal
    /// start and after the fit.
    pub residual_before_deg: Vec<f64>,
    pub residual_after_deg: Vec<f64>,
}

impl GyroFit {
    /// RMS over the turns of the angle between predicted and measured gravity after the fit,
    /// deg.
    pub fn rms_deg(&self) -> f64 {
        rms(&self.residual_after_deg)
    }
}

/// Everything a calibration found.
#[derive(Debug, Clone)]
pub struct Solution {
    pub accel: AccelFit,
    pub gyro: GyroFit,
    pub rests: Vec<Rest>,
    pub thresholds: Vec<Threshold>,
    /// The multiple whose rests were used.
    pub multiple: f64,
    /// The windowed variance norm per sample (what the detector compared), and the first
    /// rest's, for a figure.
    pub variance_norm: Vec<f64>,
    pub init_variance_norm: f64,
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

/// The median of `v` (reordered in place); 0 for none.
fn median_of(v: &mut [f64]) -> f64 {
    percentile_of(v, 0.5)
}

/// The value at fraction `p` of `v` in order (reordered in place); 0 for none.
fn percentile_of(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f64 * p).round() as usize;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// Runs the calibration.
pub fn fit(rec: &Recording, opts: &Options) -> Result<Solution, Refusal> {
    check_options(opts)?;
    let n = rec.len();
    let dt = check_recording(rec)?;
    let t0 = rec.t[0];
    let init_end = rec.t.partition_point(|&t| t < t0 + opts.init_rest_s);
    let half = ((opts.window_s / dt / 2.0).round() as usize).max(1);
    let window = 2 * half + 1;
    if rec.t[n - 1] - t0 < opts.init_rest_s || init_end < window {
        return refuse(format!(
            "the recording lasts {:.1} s: the first rest alone needs {} s (--init-rest-s) and {} samples",
            rec.t[n - 1] - t0,
            opts.init_rest_s,
            window
        ));
    }
    let variance_norm = windowed_variance_norm(&rec.accel, half);
    let init_var = variance_norm_of(&rec.accel[..init_end]);
    if !(init_var.is_finite() && init_var > 0.0) {
        return refuse(format!(
            "the accelerometer does not change at all over the first rest (variance {init_var}): a dead or constant sensor; the rest detector needs its noise"
        ));
    }
    // A first rest that was not one. Only the windows that lie wholly inside the first rest
    // are judged: the last `half` samples' windows reach into the turn after it, and a user
    // who held still for exactly --init-rest-s seconds held still for the whole rest.
    let judged = init_end.saturating_sub(half).max(1);
    let mut within: Vec<f64> = variance_norm[..judged].to_vec();
    let typical = median_of(&mut within);
    // Moving from the first sample: the whole first rest is far busier than the quietest
    // tenth of the recording, which its later rests make up. A hand's tremor raises a rest's
    // variance a few times over a table's; a turn raises it by orders of magnitude, so 30
    // times tells them apart.
    let mut all = variance_norm.clone();
    let quiet = percentile_of(&mut all, 0.1);
    if typical > 30.0 * quiet {
        return refuse(format!(
            "the recording does not start at rest: over the first {} s (--init-rest-s) the accelerometer varies {:.0} times as much as in the quietest tenth of the recording; hold the instrument still for that long before the first turn",
            opts.init_rest_s,
            typical / quiet
        ));
    }
    if let Some(i) = (0..judged).find(|&i| variance_norm[i] > 10.0 * typical) {
        return refuse(format!(
            "the instrument moved at t = {:.2} s, within the first rest (--init-rest-s {} s): record a rest of at least that long before the first turn, or lower --init-rest-s",
            rec.t[i] - t0,
            opts.init_rest_s
        ));
    }

    let mut thresholds = Vec::new();
    let mut best: Option<(f64, f64, Vec<Rest>, AccelFit)> = None;
    for &k in &opts.multiples {
        let th = k * init_var;
        let rests = detect_rests(rec, &variance_norm, th, window);
        let accel = if rests.len() < opts.min_rests {
            Err(format!(
                "{} rests, fewer than the {} needed",
                rests.len(),
                opts.min_rests
            ))
        } else {
            fit_accel(&rests).map_err(|r| r.0)
        };
        let residual = accel
            .as_ref()
            .map(|a| rms(&a.residual_after))
            .map_err(Clone::clone);
        if let Ok(a) = accel {
            let r = rms(&a.residual_after);
            if best.as_ref().is_none_or(|b| r < b.0) {
                best = Some((r, k, rests.clone(), a));
            }
        }
        thresholds.push(Threshold {
            multiple: k,
            threshold: th,
            rests: rests.len(),
            accel_residual: residual,
        });
    }
    let Some((_, multiple, rests, accel)) = best else {
        let most = thresholds.iter().map(|t| t.rests).max().unwrap_or(0);
        if most >= opts.min_rests {
            // Enough rests, but they do not determine the accelerometer (all in a few
            // orientations, say): the reason of the threshold that found the most is the one.
            let why = thresholds
                .iter()
                .max_by_key(|t| t.rests)
                .and_then(|t| t.accel_residual.as_ref().err().cloned())
                .unwrap_or_default();
            return refuse(format!(
                "no threshold gave a calibration: up to {most} rests were found ({} are needed), but they do not determine the accelerometer: {why}",
                opts.min_rests
            ));
        }
        let why = thresholds
            .iter()
            .map(|t| {
                format!(
                    "x{}: {}",
                    t.multiple,
                    t.accel_residual.as_ref().err().cloned().unwrap_or_default()
                )
            })
            .collect::<Vec<_>>()
            .join("; ");
        return refuse(format!(
            "no threshold gave a calibration: at most {most} rests were found, {} are needed (each held still for at least {:.1} s, the detector's window), spread over all directions ({why})",
            opts.min_rests,
            window as f64 * dt
        ));
    };
    let first = &rests[0];
    if first.start > half || first.end_t - t0 < opts.init_rest_s - window as f64 * dt {
        return refuse(format!(
            "the first rest found ends at t = {:.1} s, before the {} s that --init-rest-s asks: hold the instrument still that long before the first turn",
            first.end_t - t0,
            opts.init_rest_s
        ));
    }

    let rest_bias = mean(&rec.gyro[..init_end]);
    let bias_rest_std_err = std_of_mean(&rec.gyro[..init_end], &rest_bias);
    let ups: Vec<Vector3<f64>> = rests
        .iter()
        .map(|r| accel.correct(&r.accel_mean).normalize())
        .collect();
    let turns: Vec<Turn> = rests
        .windows(2)
        .zip(ups.windows(2))
        .map(|(r, u)| Turn {
            from: r[0].end - 1,
            to: r[1].start,
            up_from: u[0],
            up_to: u[1],
        })
        .collect();
    let noise = Noise {
        rests: &rests,
        accel: &accel,
        rate_cov: covariance_of(&rec.gyro[..init_end]),
        init_samples: init_end,
    };
    let gyro = fit_gyro(rec, &turns, rest_bias, bias_rest_std_err, &noise, opts)?;
    Ok(Solution {
        accel,
        gyro,
        rests,
        thresholds,
        multiple,
        variance_norm,
        init_variance_norm: init_var,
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

fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len() as f64
}

fn std_of_mean(v: &[Vector3<f64>], m: &Vector3<f64>) -> Vector3<f64> {
    let n = v.len() as f64;
    let var = v
        .iter()
        .map(|x| (x - m).component_mul(&(x - m)))
        .sum::<Vector3<f64>>()
        / (n - 1.0);
    var.map(|s| (s / n).sqrt())
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The sample covariance of vectors.
fn covariance_of(v: &[Vector3<f64>]) -> Matrix3<f64> {
    let m = mean(v);
    v.iter()
        .map(|x| (x - m) * (x - m).transpose())
        .sum::<Matrix3<f64>>()
        / (v.len() as f64 - 1.0).max(1.0)
}

/// The norm of the three axes' variances over the samples.
fn variance_norm_of(a: &[Vector3<f64>]) -> f64 {
    let m = mean(a);
    let var = a
        .iter()
        .map(|x| (x - m).component_mul(&(x - m)))
        .sum::<Vector3<f64>>()
        / (a.len() as f64 - 1.0).max(1.0);
    var.norm()
}

/// The variance norm over the window of `2 half + 1` samples centred on each sample (shorter
/// at the ends), from running sums of the readings less the first one (so that a large
/// offset, a raw ADC's 32768, does not cost the squares their digits).
fn windowed_variance_norm(a: &[Vector3<f64>], half: usize) -> Vec<f64> {
    let n = a.len();
    let origin = a[0];
    let mut s1 = vec![Vector3::zeros(); n + 1];
    let mut s2 = vec![Vector3::zeros(); n + 1];
    for (i, x) in a.iter().enumerate() {
        let d = x - origin;
        s1[i + 1] = s1[i] + d;
        s2[i + 1] = s2[i] + d.component_mul(&d);
    }
    (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + half + 1).min(n));
            let k = (hi - lo) as f64;
            let m = (s1[hi] - s1[lo]) / k;
            let var = ((s2[hi] - s2[lo]) / k - m.component_mul(&m)) * (k / (k - 1.0).max(1.0));
            var.map(|v| v.max(0.0)).norm()
        })
        .collect()
}

/// Runs of at least `min_len` samples whose windowed variance norm is below `th`.
fn detect_rests(rec: &Recording, var: &[f64], th: f64, min_len: usize) -> Vec<Rest> {
    let mut rests = Vec::new();
    let mut start = None;
    for i in 0..=var.len() {
        let still = i < var.len() && var[i] < th;
        match (still, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s >= min_len {
                    rests.push(Rest {
                        start: s,
                        end: i,
                        start_t: rec.t[s],
                        end_t: rec.t[i - 1],
                        accel_mean: mean(&rec.accel[s..i]),
                        accel_cov: covariance_of(&rec.accel[s..i]),
                    });
                }
                start = None;
            }
            _ => {}
        }
    }
    rests
}

// ---------------------------------------------------------------------------------------------
// Accelerometer

/// The six upper elements of an upper triangular matrix, row by row.
const UPPER: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

struct AccelProblem<'a> {
    means: &'a [Vector3<f64>],
    /// c00 c01 c02 c11 c12 c22, then the bias, all in normalised units.
    p: DVector<f64>,
}

impl AccelProblem<'_> {
    fn c(&self) -> Matrix3<f64> {
        let mut c = Matrix3::zeros();
        for (k, &(i, j)) in UPPER.iter().enumerate() {
            c[(i, j)] = self.p[k];
        }
        c
    }

    fn b(&self) -> Vector3<f64> {
        Vector3::new(self.p[6], self.p[7], self.p[8])
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for AccelProblem<'_> {
    crate::lsq_parameters!();

    fn residuals(&self) -> Option<DVector<f64>> {
        let (c, b) = (self.c(), self.b());
        Some(DVector::from_iterator(
            self.means.len(),
            self.means.iter().map(|m| (c * (m - b)).norm() - 1.0),
        ))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        // r = |C v| - 1 with v = m - b: dr/dC_ij = n_i v_j, dr/db = -n' C, n = C v / |C v|.
        let (c, b) = (self.c(), self.b());
        let mut j = DMatrix::zeros(self.means.len(), 9);
        for (row, m) in self.means.iter().enumerate() {
            let v = m - b;
            let y = c * v;
            let norm = y.norm();
            if norm == 0.0 {
                return None;
            }
            let nv = y / norm;
            for (k, &(a, e)) in UPPER.iter().enumerate() {
                j[(row, k)] = nv[a] * v[e];
            }
            let db = -(c.transpose() * nv);
            for k in 0..3 {
                j[(row, 6 + k)] = db[k];
            }
        }
        Some(j)
    }
}

/// The accelerometer fit over the rests' means.
fn fit_accel(rests: &[Rest]) -> Result<AccelFit, Refusal> {
    let raw: Vec<Vector3<f64>> = rests.iter().map(|r| r.accel_mean).collect();
    // Normalised: about the means' centre, in units of their RMS distance from it.
    let centre = mean(&raw);
    let scale =
        (raw.iter().map(|m| (m - centre).norm_squared()).sum::<f64>() / raw.len() as f64).sqrt();
    if !(scale.is_finite() && scale > 0.0) {
        return refuse("the rests all read the same: the instrument was not turned between them");
    }
    let us: Vec<Vector3<f64>> = raw.iter().map(|m| (m - centre) / scale).collect();
    let spread =
        SymmetricEigen::new(us.iter().map(|u| u * u.transpose()).sum::<Matrix3<f64>>()).eigenvalues;
    let (lo, hi) = (spread.min(), spread.max());
    if lo.is_nan() || lo < MIN_SPREAD_RATIO * hi {
        return refuse(format!(
            "the rests' gravity directions lie near a plane (spread out of it {:.3} of the spread in it, at least {MIN_SPREAD_RATIO} needed): add rests with the instrument tilted out of that plane, face up, face down and on its sides",
            (lo / hi).max(0.0)
        ));
    }
    let (b0, w0) = ellipsoid(&us)?;
    // C upper triangular with C'C = W'W (W symmetric, |W (u - b)| = 1): the Cholesky factor.
    let chol = (w0.transpose() * w0)
        .cholesky()
        .ok_or_else(|| Refusal("the rests do not lie on an ellipsoid".into()))?;
    let c0 = chol.l().transpose();
    let mut p0 = DVector::zeros(9);
    for (k, &(i, j)) in UPPER.iter().enumerate() {
        p0[k] = c0[(i, j)];
    }
    p0.rows_mut(6, 3).copy_from(&b0);
    let start = AccelProblem { means: &us, p: p0 };
    let before: Vec<f64> = start
        .residuals()
        .map(|r| r.iter().copied().collect())
        .unwrap_or_default();
    let (problem, report) = LevenbergMarquardt::new().minimize(start);
    if report.termination.was_usage_issue() || !problem.p.iter().all(|v| v.is_finite()) {
        return refuse(format!(
            "the accelerometer fit did not converge ({:?})",
            report.termination
        ));
    }
    let r = problem
        .residuals()
        .ok_or_else(|| Refusal("a rest sits at the fitted centre".into()))?;
    let jac = problem
        .jacobian()
        .ok_or_else(|| Refusal("a rest sits at the fitted centre".into()))?;
    let unit_cov = covariance(&jac, 1.0)
        .ok_or_else(|| Refusal("the rests do not determine the accelerometer's 9 parameters: add rests in other orientations".into()))?;
    // Each rest's residual has the variance its mean's scatter gives it (through the
    // correction, along the corrected direction): with those independent, the estimate's
    // covariance is A J' Omega J A, A = (J'J)^-1. The residuals' own level is taken instead
    // where it is higher (a rest not quite still, an error the model lacks): r'r against its
    // expectation tr(Omega) - tr(A J' Omega J). (From the residuals alone, 16 degrees of
    // freedom for 25 rests, the standard errors would scatter by a fifth from session to
    // session.)
    let cn = problem.c();
    let variances: Vec<f64> = rests
        .iter()
        .zip(&us)
        .map(|(rest, u)| {
            let y = cn * (u - problem.b());
            let n = y / y.norm();
            let cov_u = rest.accel_cov / ((rest.end - rest.start) as f64 * scale * scale);
            (n.transpose() * cn * cov_u * cn.transpose() * n)[(0, 0)]
        })
        .collect();
    let jt_omega_j = DMatrix::from_fn(9, 9, |a, b| {
        (0..rests.len())
            .map(|k| jac[(k, a)] * variances[k] * jac[(k, b)])
            .sum::<f64>()
    });
    let expected = variances.iter().sum::<f64>() - (&unit_cov * &jt_omega_j).trace();
    let level = if expected.is_finite() && expected > 0.0 {
        (r.norm_squared() / expected).max(1.0)
    } else {
        r.norm_squared() / (rests.len() as f64 - 9.0).max(1.0)
    };
    let cov = &unit_cov * jt_omega_j * &unit_cov * level;
    // Back to raw units: u = (m - centre) / scale, so C_raw = C / scale, b_raw = centre + scale b.
    let c = problem.c() / scale;
    let b = centre + problem.b() * scale;
    if c[(0, 0)] <= 0.0 || c[(1, 1)] <= 0.0 || c[(2, 2)] <= 0.0 {
        return refuse(
            "the accelerometer fit gave a negative scale: the rests do not determine it",
        );
    }
    let mut correction_std_err = [0.0; 6];
    for (k, se) in correction_std_err.iter_mut().enumerate() {
        *se = cov[(k, k)].max(0.0).sqrt() / scale;
    }
    let bias_std_err = Vector3::from_fn(|k, _| cov[(6 + k, 6 + k)].max(0.0).sqrt() * scale);
    let fit = AccelFit {
        correction: c,
        bias: b,
        correction_std_err,
        bias_std_err,
        residual_before: before,
        residual_after: r.iter().copied().collect(),
    };
    if !(fit
        .correction
        .iter()
        .chain(fit.bias.iter())
        .all(|v| v.is_finite()))
    {
        return refuse("the accelerometer fit gave a result that is not finite");
    }
    Ok(fit)
}

/// `s^2 (J'J)^-1`, if `J'J` is well enough conditioned to invert.
fn covariance(j: &DMatrix<f64>, s2: f64) -> Option<DMatrix<f64>> {
    crate::linalg::inverse_spd(&(j.transpose() * j)).map(|inv| inv * s2)
}

/// A closed-form ellipsoid through normalised points: centre `b` and symmetric `W` with
/// `|W (u - b)| = 1`, from the quadric minimising the algebraic residual with the trace of its
/// matrix fixed.
fn ellipsoid(us: &[Vector3<f64>]) -> Result<(Vector3<f64>, Matrix3<f64>), Refusal> {
    let mut n = DMatrix::<f64>::zeros(10, 10);
    for u in us {
        let (x, y, z) = (u.x, u.y, u.z);
        let row = DVector::from_row_slice(&[
            x * x,
            y * y,
            z * z,
            2.0 * x * y,
            2.0 * x * z,
            2.0 * y * z,
            x,
            y,
            z,
            1.0,
        ]);
        n += &row * row.transpose();
    }
    let eig = SymmetricEigen::new(n);
    let top = eig.eigenvalues.max().max(f64::MIN_POSITIVE);
    let mut t = DVector::<f64>::zeros(10);
    t.rows_mut(0, 3).fill(1.0);
    let mut v = DVector::<f64>::zeros(10);
    for i in 0..10 {
        let e = eig.eigenvectors.column(i);
        v += e * (e.dot(&t) / eig.eigenvalues[i].max(1e-15 * top));
    }
    let a = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
    let g = Vector3::new(v[6], v[7], v[8]);
    let not_ellipsoid = || {
        Refusal(
            "the rests' readings do not lie on an ellipsoid: the rests cover too few directions, or the instrument was not still; add rests in other orientations".into(),
        )
    };
    let inv = a.try_inverse().ok_or_else(not_ellipsoid)?;
    let centre = -0.5 * inv * g;
    let k = (centre.transpose() * a * centre)[(0, 0)] - v[9];
    let m = a / k;
    let e = SymmetricEigen::new(m);
    if !e.eigenvalues.iter().all(|&l| l.is_finite() && l > 0.0) {
        return Err(not_ellipsoid());
    }
    let w = e.eigenvectors
        * Matrix3::from_diagonal(&e.eigenvalues.map(f64::sqrt))
        * e.eigenvectors.transpose();
    Ok((centre, w))
}

// ---------------------------------------------------------------------------------------------
// Gyro

/// A turn between two rests: the samples `from..to` are integrated (each rate held until the
/// next sample), from the last sample of one rest to the first of the next.
#[derive(Debug, Clone, Copy)]
struct Turn {
    from: usize,
    to: usize,
    up_from: Vector3<f64>,
    up_to: Vector3<f64>,
}

struct GyroProblem<'a> {
    rec: &'a Recording,
    turns: &'a [Turn],
    /// G row by row (9), then the bias (3) when it is refined.
    p: DVector<f64>,
    fixed_bias: Vector3<f64>,
    integration: Integration,
}

impl GyroProblem<'_> {
    /// Step `i` (from sample `i` to `i + 1`): its rotation vector, and the raw rate less the
    /// bias whose product with `G` the step's derivatives by `G` follow (the mean of the two
    /// samples' for [`Integration::Coning`]).
    fn step(&self, i: usize, g: &Matrix3<f64>, b: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let rec = self.rec;
        let k_dt = std::f64::consts::PI / 180.0 * (rec.t[i + 1] - rec.t[i]);
        let w = rec.gyro[i] - b;
        match self.integration {
            Integration::Exact => (g * w * k_dt, w),
            Integration::Coning => {
                let next = rec.gyro[i + 1] - b;
                let (a, c) = (g * w * k_dt, g * next * k_dt);
                (0.5 * (a + c) + a.cross(&c) / 12.0, 0.5 * (w + next))
            }
        }
    }

    fn g(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.p[3 * r + c])
    }

    fn bias(&self) -> Vector3<f64> {
        if self.p.len() == 12 {
            Vector3::new(self.p[9], self.p[10], self.p[11])
        } else {
            self.fixed_bias
        }
    }

    /// The gravity a turn predicts at its end, and with `jac` the derivatives of it by the
    /// parameters (3 x p, into `jac`).
    fn predict(&self, turn: &Turn, jac: Option<&mut DMatrix<f64>>) -> Vector3<f64> {
        let (g, b) = (self.g(), self.bias());
        let k = std::f64::consts::PI / 180.0;
        let rec = self.rec;
        let Some(jac) = jac else {
            // The attitude of the end in the start's frame: q = q_1 q_2 ... q_N.
            let mut q = Quaternion::identity();
            for i in turn.from..turn.to {
                q *= rotation_vector_quat(self.step(i, &g, &b).0);
            }
            let r = nalgebra::UnitQuaternion::new_unchecked(q);
            return r.inverse_transform_vector(&turn.up_from);
        };
        // Backwards: P_i = R_{i+1} ... R_N, so that a change d(theta_i) of step i turns the
        // end's attitude by psi = P_i' J_r(theta_i) d(theta_i), and the predicted gravity u by
        // u x psi. The sums T_ab = sum_i V_i[:, a] w_ib and S = sum_i V_i, with
        // V_i = k dt_i P_i' J_r(theta_i), give the derivatives by G and by the bias.
        let mut p: Matrix3<f64> = Matrix3::identity();
        let mut t = [[Vector3::zeros(); 3]; 3];
        let mut s: Matrix3<f64> = Matrix3::zeros();
        for i in (turn.from..turn.to).rev() {
            let dt = rec.t[i + 1] - rec.t[i];
            let (theta, w) = self.step(i, &g, &b);
            let v = p.transpose() * right_jacobian(&theta) * (k * dt);
            for (a, ta) in t.iter_mut().enumerate() {
                let col = v.column(a).into_owned();
                for (tc, wc) in ta.iter_mut().zip(w.iter()) {
                    *tc += col * *wc;
                }
            }
            s += v;
            let r = nalgebra::UnitQuaternion::new_unchecked(rotation_vector_quat(theta));
            p = r.to_rotation_matrix().into_inner() * p;
        }
        let u = p.transpose() * turn.up_from;
        let ux = u.cross_matrix();
        for (a, ta) in t.iter().enumerate() {
            for (c, tc) in ta.iter().enumerate() {
                jac.set_column(3 * a + c, &(ux * tc));
            }
        }
        if self.p.len() == 12 {
            let db = -(ux * s * g);
            for c in 0..3 {
                jac.set_column(9 + c, &db.column(c));
            }
        }
        u
    }
}

impl GyroProblem<'_> {
    /// A turn's rotation `C` (the end's attitude in the start's frame) and the covariance of
    /// the turn `psi` that white rate noise of covariance `rate_cov` ((deg/s)^2 a sample)
    /// adds at its end: `sum_i V_i rate_cov V_i'` with `V_i` as in [`GyroProblem::predict`].
    fn turn_noise(&self, turn: &Turn, rate_cov: &Matrix3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
        let (g, b) = (self.g(), self.bias());
        let k = std::f64::consts::PI / 180.0;
        let rec = self.rec;
        let mut p: Matrix3<f64> = Matrix3::identity();
        let mut psi: Matrix3<f64> = Matrix3::zeros();
        for i in (turn.from..turn.to).rev() {
            let dt = rec.t[i + 1] - rec.t[i];
            let theta = self.step(i, &g, &b).0;
            let v = p.transpose() * right_jacobian(&theta) * (k * dt);
            psi += v * rate_cov * v.transpose();
            let r = nalgebra::UnitQuaternion::new_unchecked(rotation_vector_quat(theta));
            p = r.to_rotation_matrix().into_inner() * p;
        }
        (p, psi)
    }
}

/// The rotation's right Jacobian: `exp(theta + d) = exp(theta) exp(J_r(theta) d)` to first
/// order in `d`.
fn right_jacobian(theta: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = theta.norm_squared();
    // (1 - cos t) / t^2 and (t - sin t) / t^3, by their series below 0.25 rad (exact to
    // rounding there: the first term left out is below t^8 / 3.6e6) and free of 0/0.
    let (a, b) = if t2 < 0.0625 {
        (
            0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 / 40_320.0)),
            1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5_040.0 - t2 / 362_880.0)),
        )
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let x = theta.cross_matrix();
    Matrix3::identity() - x * a + x * x * b
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for GyroProblem<'_> {
    crate::lsq_parameters!();

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut r = DVector::zeros(3 * self.turns.len());
        for (k, turn) in self.turns.iter().enumerate() {
            let u = self.predict(turn, None) - turn.up_to;
            r.rows_mut(3 * k, 3).copy_from(&u);
        }
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let np = self.p.len();
        let mut j = DMatrix::zeros(3 * self.turns.len(), np);
        let mut block = DMatrix::zeros(3, np);
        for (k, turn) in self.turns.iter().enumerate() {
            self.predict(turn, Some(&mut block));
            j.rows_mut(3 * k, 3).copy_from(&block);
        }
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

/// The angle between two unit vectors, deg.
fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

fn fit_gyro(
    rec: &Recording,
    turns: &[Turn],
    rest_bias: Vector3<f64>,
    bias_rest_std_err: Vector3<f64>,
    noise: &Noise<'_>,
    opts: &Options,
) -> Result<GyroFit, Refusal> {
    let np = if opts.refine_gyro_bias { 12 } else { 9 };
    let problem = |g: Matrix3<f64>| {
        let mut p = DVector::zeros(np);
        for r in 0..3 {
            for c in 0..3 {
                p[3 * r + c] = g[(r, c)];
            }
        }
        if np == 12 {
            p.rows_mut(9, 3).copy_from(&rest_bias);
        }
        GyroProblem {
            rec,
            turns,
            p,
            fixed_bias: rest_bias,
            integration: opts.integration,
        }
    };
    let cost = |g: Matrix3<f64>| {
        problem(g)
            .residuals()
            .map_or(f64::INFINITY, |r| r.norm_squared())
    };
    // The axes' signs (a gyro axis may point against the accelerometer's) and the nominal
    // scale, input units per deg/s, that fit best start the fit. The scale, unless given, is
    // found from the data: a turn's rotation is at least the angle between its rests' gravity
    // directions, so the raw rates' integrated magnitude over that angle bounds it from
    // above; candidates down to a quarter of the bound are tried.
    let signs = |k: u32| Vector3::from_fn(|i, _| if k >> i & 1 == 1 { -1.0 } else { 1.0 });
    let (scales, from_data): (Vec<f64>, bool) = match opts.gyro_scale {
        Some(s) => (vec![s], false),
        None => {
            let mut bound = f64::INFINITY;
            for turn in turns {
                let angle = angle_deg(&turn.up_from, &turn.up_to);
                if angle < 20.0 {
                    continue;
                }
                let raw: f64 = (turn.from..turn.to)
                    .map(|i| (rec.gyro[i] - rest_bias).norm() * (rec.t[i + 1] - rec.t[i]))
                    .sum();
                bound = bound.min(raw / angle);
            }
            if !(bound.is_finite() && bound > 0.0) {
                return refuse(
                    "no turn between rests changes the gravity direction by 20 deg or more: turn the instrument further between rests",
                );
            }
            (
                (0..16)
                    .map(|k| bound * 0.25f64.powf(f64::from(k) / 15.0))
                    .collect(),
                true,
            )
        }
    };
    let (mut start_g, mut start_cost, mut nominal) = (Matrix3::identity(), f64::INFINITY, 1.0);
    for &s in &scales {
        for k in 0..8 {
            let g = Matrix3::from_diagonal(&signs(k)) / s;
            let c = cost(g);
            if c < start_cost {
                (start_g, start_cost, nominal) = (g, c, s);
            }
        }
    }
    if !start_cost.is_finite() {
        return refuse("the gyro readings cannot be integrated at the nominal scale");
    }
    let start = problem(start_g);
    let before = turn_angles(&start);
    check_step_rates(rec, turns, &start_g, &rest_bias)?;
    let (fitted, report) = LevenbergMarquardt::new().minimize(start);
    if report.termination.was_usage_issue() || !fitted.p.iter().all(|v| v.is_finite()) {
        return refuse(format!(
            "the gyro fit did not converge ({:?})",
            report.termination
        ));
    }
    let r = fitted
        .residuals()
        .ok_or_else(|| Refusal("the gyro fit's residuals are not finite".into()))?;
    let jac = fitted
        .jacobian()
        .ok_or_else(|| Refusal("the gyro fit's Jacobian is not finite".into()))?;
    let dof = r.len() as f64 - np as f64;
    if dof < 1.0 {
        return refuse(format!(
            "{} turns give {} residuals, too few for the gyro's {np} parameters: add rests",
            turns.len(),
            r.len()
        ));
    }
    let undetermined = || {
        Refusal("the turns do not determine the gyro matrix: turn the instrument about all three of its axes between rests".into())
    };
    let unit_cov = covariance(&jac, 1.0).ok_or_else(undetermined)?;
    let g = fitted.g();
    let cov = propagated_cov(&fitted, &jac, &r, &unit_cov, noise)
        .unwrap_or_else(|| unit_cov * (r.norm_squared() / dof));
    check_step_rates(rec, turns, &g, &fitted.bias())?;
    let after = turn_angles(&fitted);
    let fit = GyroFit {
        correction: g,
        bias: fitted.bias(),
        correction_std_err: Matrix3::from_fn(|r, c| cov[(3 * r + c, 3 * r + c)].max(0.0).sqrt()),
        bias_std_err: if np == 12 {
            Vector3::from_fn(|k, _| cov[(9 + k, 9 + k)].max(0.0).sqrt())
        } else {
            Vector3::zeros()
        },
        bias_rest_std_err,
        nominal_scale: nominal,
        nominal_from_data: from_data,
        residual_before_deg: before,
        residual_after_deg: after,
    };
    if g.try_inverse().is_none() || !g.iter().all(|v| v.is_finite()) {
        return refuse("the gyro fit gave a singular matrix");
    }
    Ok(fit)
}

/// What the gyro's standard errors are propagated from: the rests' scatter, the accelerometer
/// fit made from it, and the first rest's rate noise (raw units).
struct Noise<'a> {
    rests: &'a [Rest],
    accel: &'a AccelFit,
    rate_cov: Matrix3<f64>,
    init_samples: usize,
}

/// The gyro parameters' covariance, propagated to first order from the noise that makes the
/// residuals, which is not independent from turn to turn: each rest's mean enters two turns
/// (the end of one, the start of the next) and, through the accelerometer fit, every turn;
/// the first rest's mean is every turn's bias; the rate noise is integrated along each turn.
/// With `L` the residuals' derivatives by those noises (covariance `N`), the least-squares
/// estimate's covariance is `A J' Omega J A`, `Omega = L N L'`, `A = (J'J)^-1`. It is scaled
/// so that `Omega` accounts for the residuals the fit left (`r'r` against its expectation
/// `tr(Omega) - tr(A J' Omega J)`): the model gives the structure, the data the level (an
/// unmodelled error, a rest not quite still, raises both). `None` if the expectation is not
/// positive.
fn propagated_cov(
    p: &GyroProblem<'_>,
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    a: &DMatrix<f64>,
    noise: &Noise<'_>,
) -> Option<DMatrix<f64>> {
    let rests = noise.rests;
    let (ca, ba) = (noise.accel.correction, noise.accel.bias);
    let (nr, nt) = (rests.len(), p.turns.len());
    // Per rest: the direction's derivatives by its raw mean (U) and by the accelerometer's
    // nine parameters (W), and the accelerometer residual's by the mean (row of D) and by the
    // parameters (row of J_a), all in raw units.
    let mut us = Vec::with_capacity(nr);
    let mut ws = Vec::with_capacity(nr);
    let mut d = Vec::with_capacity(nr);
    let mut ja = DMatrix::<f64>::zeros(nr, 9);
    for (k, rest) in rests.iter().enumerate() {
        let v = rest.accel_mean - ba;
        let y = ca * v;
        let norm = y.norm();
        let n = y / norm;
        let across = (Matrix3::identity() - n * n.transpose()) / norm;
        us.push(across * ca);
        let mut w = nalgebra::Matrix3x6::<f64>::zeros().resize_horizontally(9, 0.0);
        for (col, &(i, e)) in UPPER.iter().enumerate() {
            w.set_column(col, &(across.column(i) * v[e]));
            ja[(k, col)] = n[i] * v[e];
        }
        let db = -(across * ca);
        let dr_db = -(ca.transpose() * n);
        for c in 0..3 {
            w.set_column(6 + c, &db.column(c));
            ja[(k, 6 + c)] = dr_db[c];
        }
        ws.push(w);
        d.push((ca.transpose() * n).transpose());
    }
    let aa = (ja.transpose() * &ja).try_inverse()?;
    // The accelerometer parameters' response to the rests' means: -A_a J_a' D (9 x 3 nr).
    let mut dmat = DMatrix::<f64>::zeros(nr, 3 * nr);
    for (k, row) in d.iter().enumerate() {
        dmat.view_mut((k, 3 * k), (1, 3)).copy_from(row);
    }
    let theta_by_mean = -(&aa * ja.transpose() * dmat);
    // The residuals' derivatives by the rests' means (direct and through the accelerometer),
    // by each turn's integrated rate noise, and by the bias.
    let m = 3 * nt;
    let mut l_mean = DMatrix::<f64>::zeros(m, 3 * nr);
    let mut e_accel = DMatrix::<f64>::zeros(m, 9);
    let mut omega = DMatrix::<f64>::zeros(m, m);
    let g = p.g();
    let rate_cov = g * noise.rate_cov * g.transpose();
    for (k, turn) in p.turns.iter().enumerate() {
        let (c, psi_cov) = p.turn_noise(turn, &rate_cov);
        let u = c.transpose() * turn.up_from;
        let ux = u.cross_matrix();
        l_mean
            .view_mut((3 * k, 3 * k), (3, 3))
            .copy_from(&(c.transpose() * us[k]));
        l_mean
            .view_mut((3 * k, 3 * (k + 1)), (3, 3))
            .copy_from(&(-us[k + 1]));
        e_accel
            .view_mut((3 * k, 0), (3, 9))
            .copy_from(&(c.transpose() * &ws[k] - &ws[k + 1]));
        omega
            .view_mut((3 * k, 3 * k), (3, 3))
            .copy_from(&(ux * psi_cov * ux.transpose()));
    }
    let l_mean = l_mean + e_accel * theta_by_mean;
    let mut mean_cov = DMatrix::<f64>::zeros(3 * nr, 3 * nr);
    for (k, rest) in rests.iter().enumerate() {
        let n = (rest.end - rest.start) as f64;
        mean_cov
            .view_mut((3 * k, 3 * k), (3, 3))
            .copy_from(&(rest.accel_cov / n));
    }
    omega += &l_mean * mean_cov * l_mean.transpose();
    if p.p.len() == 9 {
        // The bias is the first rest's mean, held fixed: its error is every turn's.
        let mut full = DVector::zeros(12);
        full.rows_mut(0, 9).copy_from(&p.p);
        full.rows_mut(9, 3).copy_from(&p.fixed_bias);
        let with_bias = GyroProblem {
            rec: p.rec,
            turns: p.turns,
            p: full,
            fixed_bias: p.fixed_bias,
            integration: p.integration,
        };
        let jb = with_bias.jacobian()?.columns(9, 3).into_owned();
        let bias_cov = noise.rate_cov / noise.init_samples as f64;
        omega += &jb * bias_cov * jb.transpose();
    }
    let b = j.transpose() * &omega * j;
    let expected = omega.trace() - (a * &b).trace();
    if !(expected.is_finite() && expected > 0.0) {
        return None;
    }
    let level = r.norm_squared() / expected;
    let cov = a * b * a * level;
    cov.iter().all(|v| v.is_finite()).then_some(cov)
}

fn turn_angles(p: &GyroProblem<'_>) -> Vec<f64> {
    p.turns
        .iter()
        .map(|t| angle_deg(&p.predict(t, None), &t.up_to))
        .collect()
}

/// Refuses turns faster than the sampling can follow ([`MAX_STEP_DEG`] in one sample).
fn check_step_rates(
    rec: &Recording,
    turns: &[Turn],
    g: &Matrix3<f64>,
    b: &Vector3<f64>,
) -> Result<(), Refusal> {
    for turn in turns {
        for i in turn.from..turn.to {
            let step = (g * (rec.gyro[i] - b)).norm() * (rec.t[i + 1] - rec.t[i]);
            if step > MAX_STEP_DEG {
                return refuse(format!(
                    "sample {} (t = {:.3} s) turns {step:.1} deg in one interval, more than {MAX_STEP_DEG} deg: the motion is too fast for the sampling rate; turn more slowly or sample faster",
                    i + 1,
                    rec.t[i] - rec.t[0]
                ));
            }
        }
    }
    Ok(())
}

impl Solution {
    /// The contract's calibration file: `matrix = G^-1`, `bias`, `accel` = `C^-1` and its
    /// bias, and the fit's figures under `multi_position`; `source` names the recording.
    pub fn calibration(&self, input_unit: &str, source: &str) -> crate::Result<Calibration> {
        let sol = self;
        let place = "multi-position fit";
        let inverse = |m: &Matrix3<f64>, what: &str| {
            m.try_inverse().ok_or_else(|| {
                crate::Error::data(place, format!("the {what} correction is singular"))
            })
        };
        let mut cal = Calibration::fitted(
            inverse(&sol.gyro.correction, "gyro")?,
            sol.gyro.bias,
            input_unit,
            place,
        )?;
        let mut a_model = inverse(&sol.accel.correction, "accelerometer")?;
        // The inverse of an upper triangular matrix is upper triangular: zero what rounding left.
        for (r, c) in [(1, 0), (2, 0), (2, 1)] {
            a_model[(r, c)] = 0.0;
        }
        cal.accel = Some(AccelModel::new(a_model, sol.accel.bias, place)?);
        let (k, angles) = sol.accel.scales_and_angles();
        let c_se = sol.accel.correction_std_err;
        cal.extra.insert(
        "multi_position".into(),
        json!({
            "method": "Tedaldi, Pretto and Menegatti (ICRA 2014), as imu_tk: accel a = C (a_raw - b_a), C upper triangular; gyro w = G (w_raw - b_g) in deg/s, integrated between rests",
            "source": source,
            "sample_interval_s": sol.sample_interval_s,
            "integration": match sol.integration {
                Integration::Exact => "exact",
                Integration::Coning => "coning",
            },
            "threshold_multiple": sol.multiple,
            "init_variance_norm": sol.init_variance_norm,
            "thresholds": sol.thresholds.iter().map(|t| json!({
                "multiple": t.multiple,
                "threshold": t.threshold,
                "rests": t.rests,
                "accel_rms_g": t.accel_residual.as_ref().ok(),
                "refused": t.accel_residual.as_ref().err(),
            })).collect::<Vec<_>>(),
            "rests": sol.rests.iter().zip(&sol.accel.residual_after).map(|(r, res)| json!({
                "start_t": r.start_t,
                "end_t": r.end_t,
                "samples": r.end - r.start,
                "accel_residual_g": res,
            })).collect::<Vec<_>>(),
            "turns_residual_deg": sol.gyro.residual_after_deg,
            "accel": {
                "correction": matrix_json(&sol.accel.correction),
                "correction_std_err": [[c_se[0], c_se[1], c_se[2]], [0.0, c_se[3], c_se[4]], [0.0, 0.0, c_se[5]]],
                "bias_std_err": vector_json(&sol.accel.bias_std_err),
                "scale_g_per_unit": vector_json(&k),
                "misalignment_rad": {"yz": angles[0], "zy": angles[1], "zx": angles[2]},
                "rms_g": sol.accel.rms_g(),
            },
            "gyro": {
                "correction": matrix_json(&sol.gyro.correction),
                "correction_std_err": matrix_json(&sol.gyro.correction_std_err),
                "bias_std_err": vector_json(if sol.gyro.bias_std_err.norm() > 0.0 {
                    &sol.gyro.bias_std_err
                } else {
                    &sol.gyro.bias_rest_std_err
                }),
                "bias_refined": sol.gyro.bias_std_err.norm() > 0.0,
                "nominal_scale": sol.gyro.nominal_scale,
                "nominal_scale_from_data": sol.gyro.nominal_from_data,
                "rms_deg": sol.gyro.rms_deg(),
            },
        }),
    );
        Ok(cal)
    }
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
