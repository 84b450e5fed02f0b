//! The gyro bias against temperature (contract section 8.3), as navigation labs fit it from a
//! thermal ramp (PSINS `imutclbt`) and flight stacks ship it (PX4's `TC_G*`, ArduPilot's
//! `INS_TCAL*`): a static recording over a temperature ramp, the bias of each axis a
//! polynomial in `T - T_ref`.
//!
//! - The reported temperature is smoothed first (a centred moving average over
//!   [`Options::smooth_s`]): sensors report it noisy or in steps of 0.01 to 0.5 deg C, and a
//!   window as long as a step lasts on the ramp turns the staircase back into the ramp.
//! - The samples are then binned by temperature ([`Options::bin_c`] wide), so that where the
//!   ramp was slow does not outweigh where it was fast: each bin's mean is weighted by the
//!   inverse variance of a mean of at most the median bin's count of samples. The standard
//!   errors follow from the means' true variances (a sandwich), scaled up by the fit's reduced
//!   chi-square when the bins scatter more than their noise says.
//! - Outside the range the bins cover, the model holds the end value (the contract's clamp).
//!
//! Not modelled: the lag between the die's temperature, which the sensor reports, and the
//! gyro's (a fast ramp shows it as a loop between warming and cooling); Earth's rate, which
//! stays in the bias (up to 15 deg/h).

pub use crate::Refusal;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::cal::{Calibration, MAX_TEMPERATURE_TERMS, TemperatureModel};
use serde_json::json;

/// Which sensor a recording's readings are: the fit is the same, the words of its refusals
/// and its rest check are the sensor's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sensor {
    /// Rates, checked at rest in deg/s.
    #[default]
    Gyro,
    /// Specific force, checked at rest in g from its median (gravity stays in the readings).
    Accel,
}

impl Sensor {
    fn name(self) -> &'static str {
        match self {
            Sensor::Gyro => "gyro",
            Sensor::Accel => "accelerometer",
        }
    }
}

/// The fit's settings.
#[derive(Debug, Clone)]
pub struct Options {
    /// Whose readings these are.
    pub sensor: Sensor,
    /// Degree of the polynomial (1 to 5).
    pub degree: usize,
    /// Reference temperature, deg C; the middle of the range covered when `None`.
    pub t_ref_c: Option<f64>,
    /// Width of a temperature bin, deg C.
    pub bin_c: f64,
    /// Bins with fewer samples are left out.
    pub min_per_bin: usize,
    /// The temperature's smoothing window, seconds.
    pub smooth_s: f64,
    /// The largest corrected rate a static recording may show, deg/s (for the
    /// accelerometer: the largest reading from its median, g).
    pub max_rate_dps: f64,
    /// Input units to deg/s for the rest check (the inverse of the calibration's matrix, or
    /// the identity for an input already in deg/s).
    pub to_dps: Matrix3<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            sensor: Sensor::Gyro,
            degree: 3,
            t_ref_c: None,
            bin_c: 0.5,
            min_per_bin: 50,
            smooth_s: 60.0,
            max_rate_dps: 5.0,
            to_dps: Matrix3::identity(),
        }
    }
}

/// The span of temperature each degree of the polynomial needs, deg C.
pub const SPAN_PER_DEGREE_C: f64 = 5.0;

/// The recording: time (s), raw gyro readings (input units), reported temperature (deg C).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Sample times, seconds.
    pub t: Vec<f64>,
    /// Gyro readings at rest, input units.
    pub gyro: Vec<Vector3<f64>>,
    /// The sensor's temperature at each sample, deg C.
    pub temp: Vec<f64>,
}

impl Recording {
    /// Appends one sample.
    pub fn push(&mut self, t: f64, gyro: [f64; 3], temp: f64) {
        self.t.push(t);
        self.gyro.push(gyro.into());
        self.temp.push(temp);
    }
}

/// One temperature bin.
#[derive(Debug, Clone, PartialEq)]
pub struct Bin {
    /// The bin's mean temperature, deg C.
    pub temp_c: f64,
    /// The samples in it.
    pub samples: usize,
    /// Mean reading, input units.
    pub mean: Vector3<f64>,
    /// The mean's standard error, input units.
    pub std_err: Vector3<f64>,
    /// Mean less the fitted bias.
    pub residual: Vector3<f64>,
}

/// The fit: the bias at `t_ref_c` and the polynomial's coefficients, with standard errors.
#[derive(Debug, Clone)]
pub struct ThermalFit {
    /// The reference temperature, deg C.
    pub t_ref_c: f64,
    /// The lowest bin's temperature, deg C.
    pub t_min_c: f64,
    /// The highest bin's temperature, deg C.
    pub t_max_c: f64,
    /// The bias at the reference temperature, input units.
    pub bias: Vector3<f64>,
    /// Row k - 1: the coefficients of `(T - t_ref)^k`.
    pub poly: Vec<Vector3<f64>>,
    /// Standard errors of the bias (row 0) and of each row of `poly` (rows 1..).
    pub std_err: Vec<Vector3<f64>>,
    /// The bins fitted, in order of temperature.
    pub bins: Vec<Bin>,
    /// Reduced chi-square of each axis's fit against the bins' noise.
    pub reduced_chi2: Vector3<f64>,
    /// Each axis's covariance of (bias, poly...), for the band of the fitted curve.
    pub covariance: [DMatrix<f64>; 3],
}

impl ThermalFit {
    /// The standard error of the fitted bias of `axis` at `temp_c` (within the range).
    pub fn bias_std_err_at(&self, axis: usize, temp_c: f64) -> f64 {
        let d = temp_c - self.t_ref_c;
        let p = self.poly.len() + 1;
        let x = DVector::from_fn(p, |k, _| d.powi(k as i32));
        (x.transpose() * &self.covariance[axis] * &x)[(0, 0)]
            .max(0.0)
            .sqrt()
    }

    /// The fitted bias at `temp_c` (clamped to the range), input units.
    pub fn bias_at(&self, temp_c: f64) -> Vector3<f64> {
        let d = temp_c.clamp(self.t_min_c, self.t_max_c) - self.t_ref_c;
        let mut power = 1.0;
        let mut b = self.bias;
        for c in &self.poly {
            power *= d;
            b += c * power;
        }
        b
    }
}

fn refuse<T>(what: impl Into<String>) -> Result<T, Refusal> {
    Err(Refusal(what.into()))
}

/// Fits the bias against temperature.
pub fn fit(rec: &Recording, opts: &Options) -> Result<ThermalFit, Refusal> {
    check_input(rec, opts)?;
    let smooth = smoothed(&rec.t, &rec.temp, opts.smooth_s);
    let mut bins = binned(rec, &smooth, opts)?;
    let params = opts.degree + 1;
    let t_min = bins[0].temp_c;
    let t_max = bins[bins.len() - 1].temp_c;
    let t_ref = opts.t_ref_c.unwrap_or(0.5 * (t_min + t_max));
    if !(t_ref.is_finite() && (t_min..=t_max).contains(&t_ref)) {
        return refuse(format!(
            "the reference temperature {t_ref} deg C is outside the range the bins cover ({t_min:.2} to {t_max:.2})"
        ));
    }
    let mut coef = vec![Vector3::zeros(); params];
    let mut std_err = vec![Vector3::zeros(); params];
    let mut chi2 = Vector3::zeros();
    let mut covariance: [DMatrix<f64>; 3] = std::array::from_fn(|_| DMatrix::zeros(params, params));
    // The design and the weights' cap are the same for every axis.
    let x = DMatrix::from_fn(bins.len(), params, |r, c| {
        (bins[r].temp_c - t_ref).powi(c as i32)
    });
    // Weights: the inverse variance of a mean of at most the median count of samples.
    let mut counts: Vec<usize> = bins.iter().map(|b| b.samples).collect();
    counts.sort_unstable();
    let cap = counts[counts.len() / 2] as f64;
    for axis in 0..3 {
        let row = fit_axis(&bins, axis, &x, cap, opts.sensor)?;
        for c in 0..params {
            coef[c][axis] = row.beta[c];
            std_err[c][axis] = row.cov[(c, c)].max(0.0).sqrt();
        }
        chi2[axis] = row.chi2;
        for (b, r) in bins.iter_mut().zip(row.residuals.iter()) {
            b.residual[axis] = *r;
        }
        covariance[axis] = row.cov;
    }
    let fit = ThermalFit {
        t_ref_c: t_ref,
        t_min_c: t_min,
        t_max_c: t_max,
        bias: coef[0],
        poly: coef[1..].to_vec(),
        std_err,
        bins,
        reduced_chi2: chi2,
        covariance,
    };
    let finite = fit
        .poly
        .iter()
        .chain(fit.std_err.iter())
        .chain(std::iter::once(&fit.bias))
        .all(|v| v.iter().all(|x| x.is_finite()));
    if !finite {
        return refuse("the fit gave a result that is not finite");
    }
    Ok(fit)
}

/// Refuses settings out of range and a recording that is short, not a temperature ramp at
/// rest, or not made of numbers.
fn check_input(rec: &Recording, opts: &Options) -> Result<(), Refusal> {
    let n = rec.t.len();
    if !(1..MAX_TEMPERATURE_TERMS).contains(&opts.degree) {
        return refuse(format!(
            "degree {}: 1 to {} are fitted",
            opts.degree,
            MAX_TEMPERATURE_TERMS - 1
        ));
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !(positive(opts.bin_c) && positive(opts.max_rate_dps) && opts.smooth_s >= 0.0) {
        return refuse("the bin width, the rate limit and the smoothing window must be positive");
    }
    if n < 100 {
        return refuse(format!(
            "{n} samples: a thermal ramp has thousands (the instrument at rest while its temperature moves)"
        ));
    }
    crate::linalg::check_timed_samples(&rec.t, &[&rec.gyro]).map_err(Refusal)?;
    if let Some(i) = rec
        .temp
        .iter()
        .position(|v| !(v.is_finite() && v.abs() <= 1000.0))
    {
        return refuse(format!(
            "sample {}: temperature {} deg C is not a temperature a sensor reports",
            i + 1,
            rec.temp[i]
        ));
    }
    check_at_rest(rec, opts)
}

/// The samples' gyro means in bins of the SMOOTH temperature, the bins with fewer than
/// `min_per_bin` samples dropped; refused when the ramp spans too little for the degree or
/// leaves too few bins.
fn binned(rec: &Recording, smooth: &[f64], opts: &Options) -> Result<Vec<Bin>, Refusal> {
    let lo = smooth.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = smooth.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = hi - lo;
    let least = SPAN_PER_DEGREE_C * opts.degree as f64;
    if span < least {
        return refuse(format!(
            "the temperature spans {span:.2} deg C ({lo:.2} to {hi:.2}): a degree-{} fit needs at least {least} deg C ({SPAN_PER_DEGREE_C} a degree); record a wider ramp or lower --degree",
            opts.degree
        ));
    }
    if span / opts.bin_c > 100_000.0 {
        return refuse(format!(
            "bins of {} deg C over {span:.2} deg C are more than 100,000: give wider bins (--bin-c)",
            opts.bin_c
        ));
    }
    let count = (span / opts.bin_c).floor() as usize + 1;
    let mut sums = vec![(0usize, 0.0f64, Vector3::zeros(), Vector3::zeros()); count];
    // About the first reading, so that the sums of squares keep their digits.
    let origin = rec.gyro[0];
    for (temp, g) in smooth.iter().zip(&rec.gyro) {
        let k = (((temp - lo) / opts.bin_c) as usize).min(count - 1);
        let d = g - origin;
        let s = &mut sums[k];
        s.0 += 1;
        s.1 += temp;
        s.2 += d;
        s.3 += d.component_mul(&d);
    }
    let bins: Vec<Bin> = sums
        .iter()
        .filter(|s| s.0 >= opts.min_per_bin.max(2))
        .map(|&(m, t, s1, s2)| {
            let m_f = m as f64;
            let mean = s1 / m_f;
            let var = (s2 / m_f - mean.component_mul(&mean)) * (m_f / (m_f - 1.0));
            Bin {
                temp_c: t / m_f,
                samples: m,
                mean: mean + origin,
                std_err: var.map(|v| (v.max(0.0) / m_f).sqrt()),
                residual: Vector3::zeros(),
            }
        })
        .collect();
    let params = opts.degree + 1;
    if bins.len() < params + 2 {
        return refuse(format!(
            "{} temperature bins of {} deg C hold {} samples or more, a degree-{} fit needs {}: the ramp is too fast for the sampling (or the bins too narrow: --bin-c)",
            bins.len(),
            opts.bin_c,
            opts.min_per_bin,
            opts.degree,
            params + 2
        ));
    }
    Ok(bins)
}

/// One gyro axis's polynomial in temperature: coefficients, their covariance, the reduced
/// chi-square and each bin's residual.
struct AxisFit {
    beta: DVector<f64>,
    cov: DMatrix<f64>,
    chi2: f64,
    residuals: DVector<f64>,
}

/// The weighted polynomial of design X (a row per bin: the powers of `temp - t_ref`) through
/// the bins' means of AXIS, each bin weighted as a mean of at most CAP samples.
fn fit_axis(
    bins: &[Bin],
    axis: usize,
    x: &DMatrix<f64>,
    cap: f64,
    sensor: Sensor,
) -> Result<AxisFit, Refusal> {
    let params = x.ncols();
    let var_true: Vec<f64> = bins.iter().map(|b| b.std_err[axis].powi(2)).collect();
    if var_true.iter().any(|&v| v.is_nan() || v <= 0.0) {
        return refuse(format!(
            "{} axis {}: a temperature bin shows no noise at all (a dead or constant axis)",
            sensor.name(),
            ["x", "y", "z"][axis]
        ));
    }
    let w: Vec<f64> = bins
        .iter()
        .zip(&var_true)
        .map(|(b, v)| 1.0 / (v * b.samples as f64 / (b.samples as f64).min(cap)))
        .collect();
    let y = DVector::from_fn(bins.len(), |r, _| bins[r].mean[axis]);
    let xtw = DMatrix::from_fn(params, bins.len(), |c, r| x[(r, c)] * w[r]);
    let normal = &xtw * x;
    let Some(inv) = crate::linalg::inverse_spd(&normal) else {
        return refuse("the bins do not determine the polynomial: too few distinct temperatures");
    };
    let beta = &inv * (&xtw * &y);
    let residuals = &y - x * &beta;
    let dof = (bins.len() - params) as f64;
    let chi2 = (0..bins.len())
        .map(|r| residuals[r] * residuals[r] / var_true[r])
        .sum::<f64>()
        / dof;
    // Sandwich: Cov = A X'W S W X A, S the means' true variances; scaled by the reduced
    // chi-square where the bins scatter more than their noise.
    let meat = DMatrix::from_fn(params, params, |a, b| {
        (0..bins.len())
            .map(|r| xtw[(a, r)] * var_true[r] * xtw[(b, r)])
            .sum::<f64>()
    });
    let cov = &inv * meat * &inv * chi2.max(1.0);
    Ok(AxisFit {
        beta,
        cov,
        chi2,
        residuals,
    })
}

/// Refuses a recording that is not at rest: a corrected rate, less the recording's median,
/// beyond the limit.
fn check_at_rest(rec: &Recording, opts: &Options) -> Result<(), Refusal> {
    let median = Vector3::from_fn(|axis, _| {
        let mut v: Vec<f64> = rec.gyro.iter().map(|g| g[axis]).collect();
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    });
    for (i, g) in rec.gyro.iter().enumerate() {
        let rate = opts.to_dps * (g - median);
        if rate.amax() > opts.max_rate_dps && opts.sensor == Sensor::Accel {
            return refuse(format!(
                "sample {} (t = {}): the accelerometer reads {:.3} g from its median, more than the {} g a static recording may show: it must rest while the temperature moves",
                i + 1,
                rec.t[i],
                rate.amax(),
                opts.max_rate_dps
            ));
        }
        if rate.amax() > opts.max_rate_dps {
            return refuse(format!(
                "sample {} (t = {}): the instrument turns at {:.2} deg/s, more than the {} deg/s a static recording may show (--max-rate-dps): it must rest while the temperature moves",
                i + 1,
                rec.t[i],
                rate.amax(),
                opts.max_rate_dps
            ));
        }
    }
    Ok(())
}

/// A centred moving average of `v` over `window_s` seconds (from running sums: each sample's
/// mean over the samples within half the window on either side).
fn smoothed(t: &[f64], v: &[f64], window_s: f64) -> Vec<f64> {
    if window_s == 0.0 {
        return v.to_vec();
    }
    let n = v.len();
    let origin = v[0];
    let mut sum = vec![0.0; n + 1];
    for i in 0..n {
        sum[i + 1] = sum[i] + (v[i] - origin);
    }
    // Near the ends the window shrinks to what is on both sides, so that it stays centred
    // (a one-sided window on a ramp would shift the temperature by a quarter of the window).
    // Both ends of the window only move forward (time increases), so two pointers serve.
    let (first, last) = (t[0], t[n - 1]);
    let full = window_s / 2.0;
    let (mut lo, mut hi) = (0usize, 0usize);
    (0..n)
        .map(|i| {
            let half = full.min(t[i] - first).min(last - t[i]);
            while t[lo] < t[i] - half {
                lo += 1;
            }
            while hi < n && t[hi] <= t[i] + half {
                hi += 1;
            }
            origin + (sum[hi] - sum[lo]) / (hi - lo) as f64
        })
        .collect()
}

impl ThermalFit {
    /// The calibration: `base` (a file to start from, or the identity in the input unit)
    /// with its bias replaced by the fitted bias at the reference and the temperature part
    /// set; the fit's figures under `thermal`; `source` names the recording.
    pub fn calibration(&self, base: Calibration, source: &str) -> crate::Result<Calibration> {
        let fit = self;
        let place = "thermal fit";
        let mut cal = base;
        cal.bias = fit.bias;
        cal.temperature = Some(TemperatureModel::new(
            fit.t_ref_c,
            fit.t_min_c,
            fit.t_max_c,
            fit.poly.clone(),
            place,
        )?);
        let v = |x: &Vector3<f64>| json!([x.x, x.y, x.z]);
        cal.extra.insert(
        "thermal".into(),
        json!({
            "method": "bias against temperature: temperature smoothed, samples binned by it, a polynomial in T - t_ref_c fitted to the bins' means by weighted least squares",
            "source": source,
            "degree": fit.poly.len(),
            "bias_std_err": v(&fit.std_err[0]),
            "bias_poly_std_err": fit.std_err[1..].iter().map(v).collect::<Vec<_>>(),
            "reduced_chi2": v(&fit.reduced_chi2),
            "bins": fit.bins.iter().map(|b| json!({
                "temp_c": b.temp_c,
                "samples": b.samples,
                "mean": v(&b.mean),
                "residual": v(&b.residual),
            })).collect::<Vec<_>>(),
        }),
    );
        Ok(cal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noise-free ramp with a known cubic bias, dithered so that bins have noise.
    fn ramp(minutes: f64, from: f64, to: f64, quantum: f64) -> (Recording, [Vector3<f64>; 4]) {
        let truth = [
            Vector3::new(0.5, -0.3, 0.2),
            Vector3::new(0.01, -0.02, 0.015),
            Vector3::new(-2e-4, 3e-4, 1e-4),
            Vector3::new(4e-6, -2e-6, 3e-6),
        ];
        let mut rec = Recording::default();
        let hz = 10.0;
        let steps = (minutes * 60.0 * hz) as usize;
        for i in 0..steps {
            let t = i as f64 / hz;
            let temp = from + (to - from) * i as f64 / steps as f64;
            let d = temp - 20.0;
            let dither = 1e-3 * (((i * 7919) % 13) as f64 - 6.0);
            let b = truth[0] + truth[1] * d + truth[2] * d * d + truth[3] * d * d * d;
            let reported = if quantum > 0.0 {
                (temp / quantum).round() * quantum
            } else {
                temp
            };
            rec.push(t, (b + Vector3::repeat(dither)).into(), reported);
        }
        (rec, truth)
    }

    #[test]
    fn a_cubic_is_recovered_from_a_quantised_ramp() {
        // -10 to 50 deg C over two hours, the temperature in 0.5 deg C steps: the 60 s
        // window spans one step (a step lasts 60 s on this ramp), which makes the staircase
        // a ramp again, so the fit sees the true temperature to the dither's precision.
        let (rec, truth) = ramp(120.0, -10.0, 50.0, 0.5);
        let f = fit(
            &rec,
            &Options {
                t_ref_c: Some(20.0),
                ..Options::default()
            },
        )
        .unwrap();
        assert!((f.bias - truth[0]).norm() < 2e-4, "{}", f.bias);
        for (k, (fitted, want)) in f.poly.iter().zip(&truth[1..]).enumerate() {
            let rel = (fitted - want).norm() / want.norm();
            assert!(rel < 0.02, "term {}: {fitted} vs {want}", k + 1);
        }
        assert!((f.t_min_c - (-10.0)).abs() < 0.6 && (f.t_max_c - 50.0).abs() < 0.6);
        // The clamp: beyond the range, the end value.
        assert_eq!(f.bias_at(80.0), f.bias_at(f.t_max_c));
    }

    #[test]
    fn refusals_say_what_is_missing() {
        // A span too narrow for a cubic (15 deg C needed).
        let (rec, _) = ramp(30.0, 20.0, 30.0, 0.0);
        let e = fit(&rec, &Options::default()).unwrap_err();
        assert!(
            e.0.contains("spans 10.00") && e.0.contains("at least 15"),
            "{e}"
        );
        // Not at rest.
        let (mut moving, _) = ramp(60.0, 0.0, 40.0, 0.0);
        moving.gyro[5000].y += 30.0;
        let e = fit(&moving, &Options::default()).unwrap_err();
        assert!(
            e.0.contains("sample 5001") && e.0.contains("--max-rate-dps"),
            "{e}"
        );
        // Too few samples a bin: 40 deg C in a minute at 10 Hz is 7.5 samples a bin.
        let (fast, _) = ramp(1.0, 0.0, 40.0, 0.0);
        let e = fit(&fast, &Options::default()).unwrap_err();
        assert!(e.0.contains("temperature bins"), "{e}");
        // A dead axis.
        let (mut dead, _) = ramp(60.0, 0.0, 40.0, 0.0);
        dead.gyro.iter_mut().for_each(|g| g.z = 3.0);
        let e = fit(&dead, &Options::default()).unwrap_err();
        assert!(e.0.contains("axis z"), "{e}");
        // A reading beyond range.
        let (mut huge, _) = ramp(60.0, 0.0, 40.0, 0.0);
        huge.gyro[10].x = 1e300;
        assert!(
            fit(&huge, &Options::default())
                .unwrap_err()
                .0
                .contains("sample 11")
        );
    }
}
