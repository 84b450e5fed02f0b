//! Allan deviation of gyro rates, and the noise parameters read off it.
//!
//! Rates `y_k` sampled every `tau0` are integrated into an angle (the "phase" of time and
//! frequency metrology), `x_0 = 0`, `x_{k+1} = x_k + y_k tau0`; then for an averaging time
//! `tau = m tau0` the overlapping Allan variance is (NIST SP 1065, eq. 14)
//!
//! `sigma^2(tau) = sum_{i} (x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 tau^2 (N - 2m))`
//!
//! over the N - 2m overlapping second differences of the N phase points: O(N) per tau. The
//! non-overlapping variant steps i by m.
//!
//! Confidence intervals: chi-square with the equivalent degrees of freedom of the dominant
//! noise type (NIST SP 1065, section 5.2.4 and its table of simple edf approximations after
//! Howe, Allan and Barnes), the type chosen from the local slope of the curve.
//!
//! Noise parameters (IEEE Std 952-1997, annex C): a weighted least-squares fit of the Allan
//! variance model `3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3` with non-negative terms
//! gives the angle random walk N (the slope -1/2 line at tau = 1 s), the rate random walk K
//! (the +1/2 line at tau = 3 s) and the quantisation noise Q (the -1 line); the bias
//! instability B is the flat minimum of the measured curve divided by sqrt(2 ln 2 / pi) = 0.664,
//! with the tau where it occurs.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Which taus to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grid {
    /// m = 1, 2, 4, 8, ...
    Octave,
    /// m = 1, 2, 5, 10, 20, 50, ...
    Decade,
    /// About this many points per decade, log-spaced (distinct whole m).
    PerDecade(u32),
}

/// Averaging factors m for `n_phase` phase points: up to (n_phase - 1) / 2, so at least one
/// second difference remains.
pub fn factors(n_phase: usize, grid: Grid) -> Vec<usize> {
    let max = n_phase.saturating_sub(1) / 2;
    let mut out = Vec::new();
    match grid {
        Grid::Octave => {
            let mut m = 1;
            while m <= max {
                out.push(m);
                m *= 2;
            }
        }
        Grid::Decade => {
            let mut base = 1;
            'outer: loop {
                for k in [1, 2, 5] {
                    let m = base * k;
                    if m > max {
                        break 'outer;
                    }
                    out.push(m);
                }
                base *= 10;
            }
        }
        Grid::PerDecade(n) => {
            let n = f64::from(n.max(1));
            let mut k = 0.0;
            loop {
                let m = 10f64.powf(k / n).round() as usize;
                if m > max {
                    break;
                }
                if out.last() != Some(&m) {
                    out.push(m);
                }
                k += 1.0;
            }
        }
    }
    out
}

/// Integrates rates into phase in place: returns x with `x[0] = 0` and `x[k+1] = x[k] + y[k] tau0`.
pub fn phase_from_rates(y: &[f64], tau0: f64) -> Vec<f64> {
    let mut x = Vec::with_capacity(y.len() + 1);
    let mut acc = 0.0;
    x.push(0.0);
    for v in y {
        acc += v * tau0;
        x.push(acc);
    }
    x
}

/// [`phase_from_rates`] without a second vector: `v` holds the rates and becomes the phase
/// (one element longer).
pub fn phase_in_place(v: &mut Vec<f64>, tau0: f64) {
    v.insert(0, 0.0);
    for k in 1..v.len() {
        v[k] = v[k - 1] + v[k] * tau0;
    }
}

/// The Allan variance at `m`, from phase `x`: (variance, number of second differences).
/// `overlapping` false steps by m (the original, non-overlapping estimator).
pub fn avar(x: &[f64], tau0: f64, m: usize, overlapping: bool) -> (f64, usize) {
    let n = x.len();
    if m == 0 || n < 2 * m + 1 {
        return (f64::NAN, 0);
    }
    let step = if overlapping { 1 } else { m };
    let mut sum = 0.0;
    let mut count = 0;
    let mut i = 0;
    while i + 2 * m < n {
        let d = second_difference(x[i + 2 * m], x[i + m], x[i]);
        sum += d * d;
        count += 1;
        i += step;
    }
    let tau = m as f64 * tau0;
    (sum / (2.0 * tau * tau * count as f64), count)
}

/// A term of the Allan variance, `x[i+2m] - 2 x[i+m] + x[i]`: one expression for every sum, so
/// that [`avar`] and [`avar_overlapping`] round alike.
#[inline(always)]
fn second_difference(far: f64, mid: f64, near: f64) -> f64 {
    far - 2.0 * mid + near
}

/// Factors that [`avar_overlapping`] takes in one pass.
const LANES: usize = 4;

/// The overlapping [`avar`] at each of `factors`, in one pass over `x` for every four of them.
/// One sum alone waits on each of its additions; four factors side by side are four sums the
/// processor runs at once, and they share the loads of `x[i]`. Each sum still adds the same
/// terms in the same order as [`avar`], so every result is the same to the bit (a test checks
/// it).
pub fn avar_overlapping(x: &[f64], tau0: f64, factors: &[usize]) -> Vec<(f64, usize)> {
    let n = x.len();
    let mut out = Vec::with_capacity(factors.len());
    for group in factors.chunks(LANES) {
        let usable: Vec<usize> = group
            .iter()
            .copied()
            .filter(|&m| m > 0 && n > 2 * m)
            .collect();
        let mut sums = [0.0f64; LANES];
        if let Some(&widest) = usable.iter().max() {
            // Unused lanes repeat the first factor; their sums are not read.
            let lane = |k: usize| usable.get(k).copied().unwrap_or(usable[0]);
            let ms: [usize; LANES] = std::array::from_fn(lane);
            // The terms every factor of the group has: i + 2m < n for the widest m.
            let common = n - 2 * widest;
            let base = &x[..common];
            let mid: [&[f64]; LANES] = std::array::from_fn(|k| &x[ms[k]..ms[k] + common]);
            let far: [&[f64]; LANES] = std::array::from_fn(|k| &x[2 * ms[k]..2 * ms[k] + common]);
            for i in 0..common {
                let xi = base[i];
                for k in 0..LANES {
                    let d = second_difference(far[k][i], mid[k][i], xi);
                    sums[k] += d * d;
                }
            }
            // Each factor's own remaining terms, in order.
            for (k, &m) in usable.iter().enumerate() {
                for i in common..n - 2 * m {
                    let d = second_difference(x[i + 2 * m], x[i + m], x[i]);
                    sums[k] += d * d;
                }
            }
        }
        let mut used = usable.iter().zip(sums);
        for &m in group {
            if m > 0 && n > 2 * m {
                let (_, sum) = used.next().expect("one sum per usable factor");
                let count = n - 2 * m;
                let tau = m as f64 * tau0;
                out.push((sum / (2.0 * tau * tau * count as f64), count));
            } else {
                out.push((f64::NAN, 0));
            }
        }
    }
    out
}

/// The noise types of the power-law model, by the exponent alpha of frequency (rate) noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Noise {
    /// alpha = 2: Allan deviation slope -1 (gyro: quantisation).
    WhitePm,
    /// alpha = 1: slope -1.
    FlickerPm,
    /// alpha = 0: slope -1/2 (gyro: angle random walk).
    WhiteFm,
    /// alpha = -1: slope 0 (gyro: bias instability).
    FlickerFm,
    /// alpha = -2: slope +1/2 (gyro: rate random walk).
    RandomWalkFm,
}

impl Noise {
    /// The type whose Allan-deviation slope (d log sigma / d log tau) is nearest `mu`. White
    /// and flicker phase noise share slope -1; the steeper end is read as white phase.
    pub fn from_slope(mu: f64) -> Self {
        if mu < -0.75 {
            Noise::WhitePm
        } else if mu < -0.25 {
            Noise::WhiteFm
        } else if mu < 0.25 {
            Noise::FlickerFm
        } else {
            Noise::RandomWalkFm
        }
    }

    /// The exponent alpha of the power law of this noise type.
    pub fn alpha(self) -> i32 {
        match self {
            Noise::WhitePm => 2,
            Noise::FlickerPm => 1,
            Noise::WhiteFm => 0,
            Noise::FlickerFm => -1,
            Noise::RandomWalkFm => -2,
        }
    }
}

/// Equivalent degrees of freedom of the overlapping Allan variance at `m` for `n` phase points
/// (NIST SP 1065, table 5: simple approximations). The approximations hold for the noise type
/// they are for; where the curve's slope names the wrong type (the last few taus of a record,
/// where the estimate itself scatters) the white-phase formula would claim thousands of degrees
/// of freedom from a handful of averages. So the result is capped at 3(n-1)/(2m), the value
/// the white-FM formula (angle random walk, the noise the overlapping estimator gains most on
/// among the long-tau ones) tends to at large m.
pub fn edf(noise: Noise, n: usize, m: usize) -> f64 {
    let cap = 1.5 * (n as f64 - 1.0) / m as f64;
    edf_formula(noise, n, m).min(cap.max(1.0))
}

fn edf_formula(noise: Noise, n: usize, m: usize) -> f64 {
    let (n, m) = (n as f64, m as f64);
    let v = match noise {
        Noise::WhitePm => (n + 1.0) * (n - 2.0 * m) / (2.0 * (n - m)),
        Noise::FlickerPm => (((n - 1.0) / (2.0 * m)).ln()
            * ((2.0 * m + 1.0) * (n - 1.0) / 4.0).ln())
        .sqrt()
        .exp(),
        Noise::WhiteFm => {
            (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n) * 4.0 * m * m / (4.0 * m * m + 5.0)
        }
        Noise::FlickerFm if m == 1.0 => 2.0 * (n - 2.0) / (2.3 * n - 4.9),
        Noise::FlickerFm => 5.0 * n * n / (4.0 * m * (n + 3.0 * m)),
        Noise::RandomWalkFm => {
            (n - 2.0) / m * ((n - 1.0).powi(2) - 3.0 * m * (n - 1.0) + 4.0 * m * m)
                / (n - 3.0).powi(2)
        }
    };
    v.max(1.0)
}

/// The two-sided confidence interval of a deviation `sigma` with `edf` degrees of freedom at
/// confidence `cl` (0.683 for "1 sigma"): `sigma sqrt(edf / chi2(p))`.
pub fn interval(sigma: f64, edf: f64, cl: f64) -> (f64, f64) {
    let Ok(chi) = ChiSquared::new(edf) else {
        return (f64::NAN, f64::NAN);
    };
    let lo_p = (1.0 - cl) / 2.0;
    let hi_q = chi.inverse_cdf(1.0 - lo_p);
    let lo_q = chi.inverse_cdf(lo_p);
    (sigma * (edf / hi_q).sqrt(), sigma * (edf / lo_q).sqrt())
}

/// One point of an Allan curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// The averaging factor: tau = m tau0.
    pub m: usize,
    /// The averaging time, seconds.
    pub tau: f64,
    /// The overlapping Allan deviation at tau, in the rates' unit.
    pub dev: f64,
    /// The terms of the overlapping sum.
    pub terms: usize,
    /// The noise type that dominates at tau (from the local slope).
    pub noise: Noise,
    /// The equivalent degrees of freedom of the estimate, for that noise type.
    pub edf: f64,
    /// The lower end of the 68.3 % confidence interval.
    pub lo: f64,
    /// The upper end of the 68.3 % confidence interval.
    pub hi: f64,
}

/// The overlapping (or not) Allan deviation of phase `x` at the given factors, with 68.3 %
/// confidence intervals for the locally dominant noise type.
pub fn curve(x: &[f64], tau0: f64, factors: &[usize], overlapping: bool) -> Vec<Point> {
    annotate(
        &deviations(x, tau0, factors, overlapping, || {}),
        x.len(),
        tau0,
        overlapping,
    )
}

/// The deviations alone, `(m, deviation, terms)`, calling `tick` after each factor (progress).
pub fn deviations(
    x: &[f64],
    tau0: f64,
    factors: &[usize],
    overlapping: bool,
    mut tick: impl FnMut(),
) -> Vec<(usize, f64, usize)> {
    let mut out = Vec::with_capacity(factors.len());
    // Groups of factors, each done in one pass (a progress tick per factor).
    for group in factors.chunks(LANES) {
        let vars: Vec<(f64, usize)> = if overlapping {
            avar_overlapping(x, tau0, group)
        } else {
            group.iter().map(|&m| avar(x, tau0, m, false)).collect()
        };
        for (&m, (v, c)) in group.iter().zip(vars) {
            tick();
            if c > 0 {
                out.push((m, v.sqrt(), c));
            }
        }
    }
    out
}

/// Noise type, degrees of freedom and interval of each deviation, for `n_phase` phase points.
pub fn annotate(
    raw: &[(usize, f64, usize)],
    n_phase: usize,
    tau0: f64,
    overlapping: bool,
) -> Vec<Point> {
    (0..raw.len())
        .map(|i| {
            // Local slope from the neighbours (one-sided at the ends).
            let (a, b) = (i.saturating_sub(1), (i + 1).min(raw.len() - 1));
            let mu = if a == b || raw[a].1 <= 0.0 || raw[b].1 <= 0.0 {
                -0.5
            } else {
                (raw[b].1 / raw[a].1).ln() / (raw[b].0 as f64 / raw[a].0 as f64).ln()
            };
            let noise = Noise::from_slope(mu);
            let (m, dev, terms) = raw[i];
            let edf = if overlapping {
                edf(noise, n_phase, m)
            } else {
                (terms as f64).max(1.0)
            };
            let (lo, hi) = interval(dev, edf, 0.683);
            Point {
                m,
                tau: m as f64 * tau0,
                dev,
                terms,
                noise,
                edf,
                lo,
                hi,
            }
        })
        .collect()
}

/// Noise parameters of one axis, in the input's rate unit (u) and seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseParams {
    /// Angle random walk: u/sqrt(Hz) (= u sqrt(s)); the -1/2 line read at tau = 1 s.
    pub n: Option<f64>,
    /// Rate random walk: u/sqrt(s); the +1/2 line read at tau = 3 s.
    pub k: Option<f64>,
    /// Quantisation: u s; the -1 line is sqrt(3) Q / tau.
    pub q: Option<f64>,
    /// Bias instability: the curve's minimum / 0.664.
    pub b: f64,
    /// The tau of the curve's minimum, seconds.
    pub b_tau: f64,
    /// The curve's minimum itself.
    pub min_dev: f64,
    /// True when the minimum is the longest usable tau: the curve still falls there, so the
    /// recording is too short to show the bias instability and `b` is only an upper bound.
    pub b_at_longest_tau: bool,
    /// The Allan deviation at the shortest tau (the scatter of one sample, for white noise):
    /// the zero-bias stability the paper squares into the filter's R.
    pub sample_dev: f64,
    /// The 95 % confidence interval of `n` (see [`term_interval`]).
    pub n_interval: Option<(f64, f64)>,
    /// The 95 % confidence interval of `k`, the same way.
    pub k_interval: Option<(f64, f64)>,
}

/// gyro-allan's `--params` file, which gyro-kalman reads (`--noise`) for its R: the noise
/// of each axis in the recording's unit, the derived figures in deg and hours when the unit is
/// an angle rate, and the filter's R per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseReport {
    /// [`NoiseReport::KIND`].
    pub kind: String,
    /// The recording analysed, as errors name it.
    pub source: String,
    /// The samples of each axis analysed.
    pub samples: usize,
    /// The sampling interval, seconds.
    pub tau0_s: f64,
    /// The rates' unit: `deg/s`, `rad/s` or `counts`; every figure of [`AxisNoise`] without a
    /// unit in its name is in it (`/sqrt(Hz)`, `/sqrt(s)`, `s` as the name says).
    pub unit: String,
    /// The figures of each axis.
    pub axes: NoiseAxes,
    /// R of gyro-kalman per axis, squared unit: the zero-bias stability squared.
    pub kalman_r: [f64; 3],
    /// How the figures were read off the curves.
    pub method: String,
    /// The accelerometer's figures, when it was analysed (`gyro-allan --accel`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel: Option<AccelNoiseAxes>,
}

/// The accelerometer's three axes of a [`NoiseReport`], from specific force in g.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelNoiseAxes {
    /// Always `g`: the contract's unit of `ax ay az`.
    pub unit: String,
    /// The x axis.
    pub ax: AccelAxisNoise,
    /// The y axis.
    pub ay: AccelAxisNoise,
    /// The z axis.
    pub az: AccelAxisNoise,
}

/// One accelerometer axis: [`NoiseParams`] of specific force, in g and in SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelAxisNoise {
    /// White noise density (velocity random walk), g/sqrt(Hz).
    pub velocity_random_walk_per_rt_hz: Option<f64>,
    /// Its 95 % confidence interval.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_random_walk_interval: Option<[f64; 2]>,
    /// The bias instability, g.
    pub bias_instability: f64,
    /// The tau it is read at, seconds.
    pub bias_instability_tau_s: f64,
    /// The bias's random walk (acceleration random walk), g/sqrt(s).
    pub acceleration_random_walk_per_rt_s: Option<f64>,
    /// Its 95 % confidence interval.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration_random_walk_interval: Option<[f64; 2]>,
    /// The deviation at the shortest tau, g.
    pub zero_bias_stability: f64,
    /// The noise density in Kalibr's unit, m/s^2/sqrt(Hz) (9.80665 m/s^2 a g).
    pub noise_density_m_s2_per_rt_hz: Option<f64>,
    /// The random walk in Kalibr's unit, m/s^3/sqrt(Hz).
    pub random_walk_m_s3_per_rt_hz: Option<f64>,
    /// The bias instability, mg.
    pub bias_instability_mg: f64,
}

/// m/s^2 per g, the standard acceleration of gravity.
const G_SI: f64 = 9.80665;

impl AccelAxisNoise {
    /// The figures of `p`, an axis in g.
    pub fn new(p: &NoiseParams) -> Self {
        AccelAxisNoise {
            velocity_random_walk_per_rt_hz: p.n,
            velocity_random_walk_interval: p.n_interval.map(|(a, b)| [a, b]),
            bias_instability: p.b,
            bias_instability_tau_s: p.b_tau,
            acceleration_random_walk_per_rt_s: p.k,
            acceleration_random_walk_interval: p.k_interval.map(|(a, b)| [a, b]),
            zero_bias_stability: p.sample_dev,
            noise_density_m_s2_per_rt_hz: p.n.map(|n| n * G_SI),
            random_walk_m_s3_per_rt_hz: p.k.map(|k| k * G_SI),
            bias_instability_mg: p.b * 1e3,
        }
    }
}

/// The four noise terms Kalibr and OpenVINS read, each the largest of the axes that show it
/// (None where no axis does: a zero would tell them the term is absent), in SI units when
/// the report's unit allows: the gyro's in rad/s/sqrt(Hz) and rad/s^2/sqrt(Hz), the
/// accelerometer's in m/s^2/sqrt(Hz) and m/s^3/sqrt(Hz).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalibrNoise {
    /// `gyroscope_noise_density`.
    pub gyro_noise_density: Option<f64>,
    /// `gyroscope_random_walk`.
    pub gyro_random_walk: Option<f64>,
    /// `accelerometer_noise_density`.
    pub accel_noise_density: Option<f64>,
    /// `accelerometer_random_walk`.
    pub accel_random_walk: Option<f64>,
    /// `update_rate`, Hz.
    pub update_rate_hz: f64,
    /// False when the gyro's figures are in counts (not converted).
    pub gyro_in_si: bool,
}

impl KalibrNoise {
    /// The YAML lines of the four terms and the rate, each with its unit; a term not
    /// measured is a comment saying so.
    pub fn yaml_lines(&self) -> String {
        let (gn, gk) = if self.gyro_in_si {
            ("rad/s/sqrt(Hz)", "rad/s^2/sqrt(Hz)")
        } else {
            ("counts/sqrt(Hz)", "counts/s/sqrt(Hz)")
        };
        let line = |key: &str, v: Option<f64>, unit: &str, slope: &str| match v {
            Some(v) => format!("{key}: {v:e}   # {unit}\n"),
            None => format!(
                "# {key}: not measured: no axis's curve shows the {slope} slope (record for longer)\n"
            ),
        };
        let mut s = line(
            "gyroscope_noise_density",
            self.gyro_noise_density,
            gn,
            "-1/2",
        );
        s += &line("gyroscope_random_walk", self.gyro_random_walk, gk, "+1/2");
        if self.accel_noise_density.is_some() || self.accel_random_walk.is_some() {
            s += &line(
                "accelerometer_noise_density",
                self.accel_noise_density,
                "m/s^2/sqrt(Hz)",
                "-1/2",
            );
            s += &line(
                "accelerometer_random_walk",
                self.accel_random_walk,
                "m/s^3/sqrt(Hz)",
                "+1/2",
            );
        }
        // `{:?}` keeps the decimal point of a whole rate: YAML then types it as a float.
        s + &format!("update_rate: {:?}\n", self.update_rate_hz)
    }
}

/// The three axes of a [`NoiseReport`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseAxes {
    /// The x axis.
    pub gx: AxisNoise,
    /// The y axis.
    pub gy: AxisNoise,
    /// The z axis.
    pub gz: AxisNoise,
}

/// One axis of a [`NoiseReport`]: [`NoiseParams`] with their units said.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisNoise {
    /// N, unit/sqrt(Hz); absent when the curve has no -1/2 slope.
    pub angle_random_walk_per_rt_hz: Option<f64>,
    /// B (the curve's minimum / 0.664), unit.
    pub bias_instability: f64,
    /// The tau of the minimum B is read at, seconds.
    pub bias_instability_tau_s: f64,
    /// K, unit/sqrt(s).
    pub rate_random_walk_per_rt_s: Option<f64>,
    /// Q, unit s.
    pub quantisation_s: Option<f64>,
    /// The curve's minimum, unit.
    pub allan_minimum: f64,
    /// The deviation at the shortest tau, whose square is the filter's R.
    pub zero_bias_stability: f64,
    /// With an angle-rate unit: N in deg/sqrt(h) (and B, K below in deg/h and deg/h/sqrt(h)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_random_walk_deg_per_rt_h: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// B in deg/h.
    pub bias_instability_deg_per_h: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// K in deg/h/sqrt(h).
    pub rate_random_walk_deg_per_h_per_rt_h: Option<f64>,
    /// N's 95 % confidence interval, unit/sqrt(Hz).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_random_walk_interval: Option<[f64; 2]>,
    /// K's 95 % confidence interval, unit/sqrt(s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_random_walk_interval: Option<[f64; 2]>,
}

impl AxisNoise {
    /// The figures of `p`; `to_dps` converts the unit to deg/s when it is an angle rate.
    pub fn new(p: &NoiseParams, to_dps: Option<f64>) -> Self {
        AxisNoise {
            angle_random_walk_per_rt_hz: p.n,
            bias_instability: p.b,
            bias_instability_tau_s: p.b_tau,
            rate_random_walk_per_rt_s: p.k,
            quantisation_s: p.q,
            allan_minimum: p.min_dev,
            zero_bias_stability: p.sample_dev,
            // deg/s/sqrt(Hz) = deg/sqrt(s) = 60 deg/sqrt(h); deg/s = 3600 deg/h;
            // deg/s/sqrt(s) = 3600 * 60 deg/h/sqrt(h).
            angle_random_walk_deg_per_rt_h: to_dps.and_then(|f| p.n.map(|n| n * f * 60.0)),
            bias_instability_deg_per_h: to_dps.map(|f| p.b * f * 3600.0),
            rate_random_walk_deg_per_h_per_rt_h: to_dps
                .and_then(|f| p.k.map(|k| k * f * 3600.0 * 60.0)),
            angle_random_walk_interval: p.n_interval.map(|(a, b)| [a, b]),
            rate_random_walk_interval: p.k_interval.map(|(a, b)| [a, b]),
        }
    }
}

impl NoiseReport {
    /// The `kind` of every report this version writes and reads.
    pub const KIND: &'static str = "gyrocal.noise.v1";

    /// The method text the report carries.
    pub const METHOD: &'static str = "N, K, Q: weighted least squares of the Allan variance model 3Q^2/tau^2 + N^2/tau + c + K^2 tau/3 with non-negative terms, points with edf >= 10; B: minimum of the curve / 0.664 (IEEE Std 952-1997 annex C)";

    /// A report of the three axes' parameters.
    pub fn new(
        source: &str,
        samples: usize,
        tau0_s: f64,
        unit: &str,
        to_dps: Option<f64>,
        params: &[NoiseParams; 3],
    ) -> Self {
        let axis = |i: usize| AxisNoise::new(&params[i], to_dps);
        NoiseReport {
            kind: Self::KIND.to_string(),
            source: source.to_string(),
            samples,
            tau0_s,
            unit: unit.to_string(),
            axes: NoiseAxes {
                gx: axis(0),
                gy: axis(1),
                gz: axis(2),
            },
            kalman_r: params.map(|p| p.sample_dev * p.sample_dev),
            method: Self::METHOD.to_string(),
            accel: None,
        }
    }

    /// The report with the accelerometer's axes `p` (in g) added.
    pub fn with_accel(mut self, p: &[NoiseParams; 3]) -> Self {
        self.accel = Some(AccelNoiseAxes {
            unit: "g".into(),
            ax: AccelAxisNoise::new(&p[0]),
            ay: AccelAxisNoise::new(&p[1]),
            az: AccelAxisNoise::new(&p[2]),
        });
        self
    }

    /// Kalibr's four terms (see [`KalibrNoise`]).
    pub fn kalibr(&self) -> KalibrNoise {
        let to_rad = match self.unit.as_str() {
            "deg/s" => Some(std::f64::consts::PI / 180.0),
            "rad/s" => Some(1.0),
            _ => None,
        };
        let g = [&self.axes.gx, &self.axes.gy, &self.axes.gz];
        let worst = |v: &mut dyn Iterator<Item = Option<f64>>| v.flatten().reduce(f64::max);
        let s = to_rad.unwrap_or(1.0);
        let (an, ak) = match &self.accel {
            Some(a) => {
                let a = [&a.ax, &a.ay, &a.az];
                (
                    worst(&mut a.iter().map(|x| x.noise_density_m_s2_per_rt_hz)),
                    worst(&mut a.iter().map(|x| x.random_walk_m_s3_per_rt_hz)),
                )
            }
            None => (None, None),
        };
        KalibrNoise {
            gyro_noise_density: worst(&mut g.iter().map(|x| x.angle_random_walk_per_rt_hz))
                .map(|v| v * s),
            gyro_random_walk: worst(&mut g.iter().map(|x| x.rate_random_walk_per_rt_s))
                .map(|v| v * s),
            accel_noise_density: an,
            accel_random_walk: ak,
            update_rate_hz: 1.0 / self.tau0_s,
            gyro_in_si: to_rad.is_some(),
        }
    }

    /// The file's text (pretty JSON, one key a line).
    pub fn to_json_string(&self) -> String {
        // Plain data with finite or absent numbers: serialising cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    /// Parses the text of a report named on the command line; `place` names it in errors. A
    /// text that is not one is a usage error.
    pub fn from_json_str(text: &str, place: &str) -> crate::Result<Self> {
        let place = place.to_string();
        let value = crate::json::parse(text)
            .map_err(|e| crate::Error::usage(&place, format!("not valid JSON: {e}")))?;
        let report: NoiseReport = serde_json::from_value(value).map_err(|e| {
            crate::Error::usage(&place, format!("not a gyro-allan noise report: {e}"))
        })?;
        if report.kind != Self::KIND {
            return Err(crate::Error::usage(
                &place,
                format!(
                    "kind: {:?}, this version reads {:?}",
                    report.kind,
                    Self::KIND
                ),
            ));
        }
        if !(report.tau0_s.is_finite() && report.tau0_s > 0.0) {
            return Err(crate::Error::usage(
                &place,
                "tau0_s: the sampling interval must be a positive number",
            ));
        }
        if report.accel.as_ref().is_some_and(|a| a.unit != "g") {
            return Err(crate::Error::usage(
                &place,
                "accel.unit: the accelerometer's figures are in g (the contract's unit of ax ay az)",
            ));
        }
        if report.kalman_r.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(crate::Error::usage(
                &place,
                "kalman_r: the measurement variances must be positive numbers",
            ));
        }
        Ok(report)
    }
}

/// sqrt(2 ln 2 / pi): the flicker floor of the Allan deviation per unit bias instability.
pub const FLICKER_FLOOR: f64 = 0.664_282_410_7;

/// Checks one axis of samples before an analysis: a constant axis has no noise to analyse,
/// and values whose squares leave the range of f64 (see [`crate::linalg::magnitude_problem`])
/// cannot give an Allan variance. The message says which, for the caller to name the axis.
pub fn check_samples(x: &[f64]) -> Result<(), String> {
    let (Some(&first), true) = (x.first(), x.len() >= 3) else {
        return Err(format!(
            "{} samples: too few for an Allan deviation (at least 3 are needed)",
            x.len()
        ));
    };
    let mut constant = true;
    let mut largest = 0.0f64;
    for &v in x {
        if !v.is_finite() {
            return Err(format!("holds a value that is not finite ({v})"));
        }
        constant &= v == first;
        largest = largest.max(v.abs());
    }
    if constant {
        return Err(format!(
            "is constant ({first} in every sample): a dead axis, or one quantised to a single value, has no noise to analyse"
        ));
    }
    match crate::linalg::magnitude_problem(largest) {
        Some(what) => Err(what),
        None => Ok(()),
    }
}

/// Reads the noise parameters off a curve (see the module documentation). Points with fewer
/// than 10 degrees of freedom are left out of the fit and of the minimum: their scatter would
/// dominate. A curve that cannot give them (not finite, or zero at every tau: a constant
/// axis) is refused with what is wrong.
pub fn noise_params(points: &[Point]) -> Result<NoiseParams, String> {
    if points.is_empty() {
        return Err("no Allan deviation could be computed (too few samples)".into());
    }
    if let Some(p) = points.iter().find(|p| !p.dev.is_finite()) {
        return Err(format!(
            "the Allan deviation at tau {} s is not finite: the values are too large to integrate",
            p.tau
        ));
    }
    let positive: Vec<&Point> = points.iter().filter(|p| p.dev > 0.0).collect();
    if positive.is_empty() {
        return Err(
            "the Allan deviation is zero at every tau: the axis is constant (a dead axis, or one quantised to a single value)"
                .into(),
        );
    }
    let confident: Vec<&Point> = positive.iter().copied().filter(|p| p.edf >= 10.0).collect();
    let usable = if confident.is_empty() {
        positive
    } else {
        confident
    };
    // Deviations far from 1 (1e-300, 1e150) would under- or overflow when squared into the
    // weights: the fit then runs on deviations divided by a power of two near the largest (an
    // exact division), and the coefficients' square roots scale back.
    let largest = usable.iter().map(|p| p.dev).fold(0.0, f64::max);
    let scale = if (1e-100..1e100).contains(&largest) {
        1.0
    } else {
        2f64.powi(largest.log2().round() as i32)
    };
    let coef = noise_model(&usable, scale);
    let root = |c: f64, f: f64| (c > 0.0).then(|| (f * c).sqrt() * scale);
    let min = usable
        .iter()
        .min_by(|a, b| a.dev.total_cmp(&b.dev))
        .copied()
        .ok_or("no usable point")?;
    Ok(NoiseParams {
        n: root(coef[1], 1.0),
        k: root(coef[3], 3.0),
        q: root(coef[0], 1.0 / 3.0),
        b: min.dev / FLICKER_FLOOR,
        b_tau: min.tau,
        min_dev: min.dev,
        b_at_longest_tau: usable.iter().all(|p| p.tau <= min.tau),
        sample_dev: points[0].dev,
        n_interval: term_interval(&usable, &coef, 1, 1.0, scale),
        k_interval: term_interval(&usable, &coef, 3, 3.0, scale),
    })
}

/// The coefficients of the Allan variance model `[1/tau^2, 1/tau, 1, tau]` through the
/// points USABLE, their deviations divided by SCALE: weighted least squares in variance
/// (var(sigma^2 estimate) = 2 sigma^4 / edf), every coefficient >= 0 (exact NNLS over the
/// 16 subsets of this 4-term model). Zeros when no subset can be fitted.
fn noise_model(usable: &[&Point], scale: f64) -> [f64; 4] {
    let basis = |t: f64| [1.0 / (t * t), 1.0 / t, 1.0, t];
    let mut best: Option<(f64, [f64; 4])> = None;
    for mask in 1u32..16 {
        let idx: Vec<usize> = (0..4).filter(|j| mask & (1 << j) != 0).collect();
        if idx.len() > usable.len() {
            continue;
        }
        let rows = usable.len();
        let a = nalgebra::DMatrix::from_fn(rows, idx.len(), |i, j| {
            let p = usable[i];
            let d = p.dev / scale;
            let w = (p.edf / 2.0).sqrt() / (d * d);
            basis(p.tau)[idx[j]] * w
        });
        let b = nalgebra::DVector::from_fn(rows, |i, _| {
            let p = usable[i];
            (p.edf / 2.0).sqrt()
        });
        // A subset the data cannot determine is simply not a candidate.
        let Ok(svd) = crate::linalg::svd(a.clone()) else {
            continue;
        };
        let Ok(x) = crate::linalg::lstsq(&svd, &b, 1e-14) else {
            continue;
        };
        if x.iter().any(|v| *v < 0.0) {
            continue;
        }
        let r = (&a * &x - &b).norm_squared();
        let mut coef = [0.0; 4];
        for (j, &k) in idx.iter().enumerate() {
            coef[k] = x[j];
        }
        if best.as_ref().is_none_or(|(rb, _)| r < *rb) {
            best = Some((r, coef));
        }
    }
    best.map_or([0.0; 4], |b| b.1)
}

/// The 95 % confidence interval of the model's term `j` (of `[1/tau^2, 1/tau, 1, tau]`,
/// coefficients `coef` of deviations divided by `scale`), as the parameter `sqrt(f c_j)`.
///
/// The overlapping estimates of neighbouring taus share their data, so the fit's covariance
/// (which takes them as independent) is far too narrow. The interval is instead that of the
/// one point that tells the term best: the one where the term's share of the model variance,
/// squared, times the point's degrees of freedom is largest. Its chi-square interval (NIST SP
/// 1065, section 5.3) less the other terms' fitted share, over the term's basis function,
/// bounds the coefficient.
fn term_interval(
    usable: &[&Point],
    coef: &[f64; 4],
    j: usize,
    f: f64,
    scale: f64,
) -> Option<(f64, f64)> {
    if coef[j] <= 0.0 {
        return None;
    }
    let basis = |t: f64| [1.0 / (t * t), 1.0 / t, 1.0, t];
    let model = |t: f64| (0..4).map(|k| coef[k] * basis(t)[k]).sum::<f64>();
    let share = |p: &Point| coef[j] * basis(p.tau)[j] / model(p.tau);
    let best = usable.iter().max_by(|a, b| share(a).total_cmp(&share(b)))?;
    let (lo, hi) = interval(best.dev / scale, best.edf, 0.95);
    let others = model(best.tau) - coef[j] * basis(best.tau)[j];
    let bound = |d: f64| (f * ((d * d - others).max(0.0) / basis(best.tau)[j])).sqrt() * scale;
    let (a, b) = (bound(lo), bound(hi));
    (a.is_finite() && b.is_finite()).then_some((a, b))
}

/// The Allan variance of a first-order Gauss-Markov process of variance `sigma^2` and
/// correlation time `t_c` (for tests and the simulator's truth):
/// `(2 sigma^2 t_c / tau) [1 - (t_c / 2 tau)(3 - 4 e^(-tau/t_c) + e^(-2 tau/t_c))]`.
pub fn gauss_markov_avar(sigma: f64, t_c: f64, tau: f64) -> f64 {
    let r = tau / t_c;
    2.0 * sigma * sigma * t_c / tau
        * (1.0 - (3.0 - 4.0 * (-r).exp() + (-2.0 * r).exp()) / (2.0 * r))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// NIST SP 1065 p. 107-108, the NBS14 10-point set as phase.
    const NBS14_PHASE: [f64; 10] = [
        0.0, 103.11111, 123.22222, 157.33333, 166.44444, 48.55555, -96.33333, -2.22222, 111.88889,
        0.0,
    ];

    #[test]
    fn nbs14_ten_points_match_the_handbook() {
        // The handbook prints 7 significant digits; the phase above is rounded to 5 decimals,
        // which moves the results by about 1e-7 relative.
        let close = |got: f64, want: f64| (got / want - 1.0).abs() < 5e-7;
        let o1 = avar(&NBS14_PHASE, 1.0, 1, true).0.sqrt();
        let o2 = avar(&NBS14_PHASE, 1.0, 2, true).0.sqrt();
        let a2 = avar(&NBS14_PHASE, 1.0, 2, false).0.sqrt();
        assert!(close(o1, 91.22945), "{o1}");
        assert!(close(o2, 85.95287), "{o2}");
        assert!(close(a2, 115.8082), "{a2}");
    }

    #[test]
    fn nbs14_thousand_points_match_the_handbook() {
        // y = n/2147483647 with n(i+1) = 16807 n(i) mod 2147483647, n0 = 1234567890: 1000 values
        // from n0 on (the handbook's check values n1, n2, n3 below).
        let mut n: u64 = 1_234_567_890;
        let mut y = Vec::with_capacity(1000);
        for i in 0..1000 {
            y.push(n as f64 / 2_147_483_647.0);
            n = n * 16807 % 2_147_483_647;
            if i < 3 {
                assert_eq!(n, [395_529_916, 1_209_410_747, 633_705_974][i]);
            }
        }
        let x = phase_from_rates(&y, 1.0);
        for (m, oadev, adev) in [
            (1, 2.922319e-01, 2.922319e-01),
            (10, 9.159953e-02, 9.965736e-02),
            (100, 3.241343e-02, 3.897804e-02),
        ] {
            let o = avar(&x, 1.0, m, true).0.sqrt();
            let a = avar(&x, 1.0, m, false).0.sqrt();
            // Printed to 7 digits: half a unit of the last is 1.7e-7 relative at worst.
            assert!((o / oadev - 1.0).abs() < 2e-6, "oadev({m}) {o}");
            assert!((a / adev - 1.0).abs() < 2e-6, "adev({m}) {a}");
        }
    }

    #[test]
    fn the_one_pass_overlapping_variance_is_avar_to_the_bit() {
        // The same terms summed in the same order must give the same bits; lengths from
        // the smallest usable (3) up, with factors unsorted, repeated, zero and too large.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for n in (0..60).chain([257, 1000, 4099]) {
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut factors: Vec<usize> = (0..11).map(|_| rng.random_range(0..n / 2 + 3)).collect();
            factors.extend([1, 1, (n / 2).max(1)]);
            let got = avar_overlapping(&x, 0.01, &factors);
            assert_eq!(got.len(), factors.len());
            for (&m, &(v, c)) in factors.iter().zip(&got) {
                let (want, want_c) = avar(&x, 0.01, m, true);
                assert_eq!(c, want_c, "n {n}, m {m}: terms");
                assert_eq!(
                    v.to_bits(),
                    want.to_bits(),
                    "n {n}, m {m}: {v} against {want}"
                );
            }
        }
    }

    #[test]
    fn phase_in_place_is_phase_from_rates() {
        let y = vec![1.0, -2.0, 0.5, 4.0];
        let mut v = y.clone();
        phase_in_place(&mut v, 0.1);
        assert_eq!(v, phase_from_rates(&y, 0.1));
    }

    #[test]
    fn grids() {
        assert_eq!(factors(100, Grid::Octave), [1, 2, 4, 8, 16, 32]);
        assert_eq!(factors(250, Grid::Decade), [1, 2, 5, 10, 20, 50, 100]);
        assert_eq!(factors(50, Grid::PerDecade(4)), [1, 2, 3, 6, 10, 18]);
    }

    /// Rows (tau, n, alpha, min, sigma, max) of a Stable32 table in testdata/allan.
    fn stable32(name: &str) -> Vec<(f64, usize, i32, f64, f64, f64)> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../testdata/allan")
            .join(name);
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        text.lines()
            .filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty())
            .map(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                (
                    f[1].parse().unwrap(),
                    f[2].parse().unwrap(),
                    f[3].parse().unwrap(),
                    f[4].parse().unwrap(),
                    f[5].parse().unwrap(),
                    f[6].parse().unwrap(),
                )
            })
            .collect()
    }

    fn phase_dat() -> Vec<f64> {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/allan/PHASE.DAT");
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| l.trim().parse().unwrap())
            .collect()
    }

    #[test]
    fn phase_dat_matches_stable32_to_the_printed_digits() {
        // Stable32 prints 5 significant digits: half a unit of the last is at most 5e-5 relative.
        let x = phase_dat();
        assert_eq!(x.len(), 1001);
        for (file, overlapping) in [
            ("phase_dat_oadev_octave.txt", true),
            ("phase_dat_adev_octave.txt", false),
        ] {
            for (tau, n, _alpha, _lo, sigma, _hi) in stable32(file) {
                let (v, terms) = avar(&x, 1.0, tau as usize, overlapping);
                assert_eq!(terms, n, "{file} tau {tau}: number of terms");
                assert!(
                    (v.sqrt() / sigma - 1.0).abs() < 5e-5,
                    "{file} tau {tau}: {} vs {sigma}",
                    v.sqrt()
                );
            }
        }
    }

    #[test]
    fn ocxo_frequency_data_matches_stable32() {
        // Frequency readings of a 10 MHz OCXO (allantools' test data), as fractional frequency.
        // Stable32's two tables for this file do not agree with each other: at tau = 1, where
        // the overlapping and non-overlapping estimators are the same number, they differ by
        // 4.9e-4 (7.6106e-11 and 7.6143e-11), so the overlapping table was made from data
        // converted differently. We match the non-overlapping table to its printed digits
        // (5e-5; 2e-4 at tau = 2048, where 9 differences remain and the handling of the data's
        // end decides the last digit) and the overlapping one to 1.5e-3, three times that
        // disagreement.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../testdata/allan/ocxo_frequency.txt");
        let y: Vec<f64> = std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| (l.trim().parse::<f64>().unwrap() - 1e7) / 1e7)
            .collect();
        let x = phase_from_rates(&y, 1.0);
        for (tau, n, _alpha, _lo, sigma, _hi) in stable32("adev_octave.txt") {
            let (v, terms) = avar(&x, 1.0, tau as usize, false);
            assert_eq!(terms, n, "adev tau {tau}: number of terms");
            let tol = if tau < 2000.0 { 5e-5 } else { 2e-4 };
            assert!(
                (v.sqrt() / sigma - 1.0).abs() < tol,
                "adev tau {tau}: {} vs {sigma}",
                v.sqrt()
            );
        }
        for (tau, _n, _alpha, _lo, sigma, _hi) in stable32("oadev_octave.txt") {
            let (v, _) = avar(&x, 1.0, tau as usize, true);
            assert!(
                (v.sqrt() / sigma - 1.0).abs() < 1.5e-3,
                "oadev tau {tau}: {} vs {sigma}",
                v.sqrt()
            );
        }
    }

    #[test]
    fn confidence_intervals_are_close_to_stable32s() {
        // PHASE.DAT is white FM (Stable32's alpha 0) at every tau. Stable32 computes the edf of
        // the overlapping estimator with Greenhall's exact algorithm, we with the handbook's
        // simple approximation, which differs from it by a few per cent of the edf; an edf
        // off by 5 % moves an interval end by about 2.5 % of the half-width. We ask for the ends
        // to agree within 10 % of the half-width (or 0.5 % of sigma where the interval is narrow).
        let x = phase_dat();
        let factors: Vec<usize> = stable32("phase_dat_oadev_octave.txt")
            .iter()
            .map(|r| r.0 as usize)
            .collect();
        let pts = curve(&x, 1.0, &factors, true);
        for (p, (tau, _, alpha, lo, sigma, hi)) in
            pts.iter().zip(stable32("phase_dat_oadev_octave.txt"))
        {
            assert_eq!(alpha, 0);
            let (dlo, dhi) = ((p.lo - lo).abs(), (p.hi - hi).abs());
            let tol = 0.1 * (hi - lo) / 2.0;
            assert!(
                dlo < tol.max(0.005 * sigma) && dhi < tol.max(0.005 * sigma),
                "tau {tau}: ours {} {} vs {lo} {hi} ({:?})",
                p.lo,
                p.hi,
                p.noise
            );
        }
    }

    #[test]
    fn gauss_markov_allan_variance_limits() {
        // For tau << t_c the process looks like a rate random walk with K^2 = 2 sigma^2 / t_c,
        // so sigma_A^2 -> K^2 tau / 3 = 2 sigma^2 tau / (3 t_c) (the series of the formula is
        // that times 1 - 3 tau / (4 t_c)); for tau >> t_c, like white rate noise:
        // 2 sigma^2 t_c / tau.
        let (s, t) = (0.01, 50.0);
        let long = gauss_markov_avar(s, t, 1e5);
        assert!((long / (2.0 * s * s * t / 1e5) - 1.0).abs() < 2e-3);
        let short = gauss_markov_avar(s, t, 0.01);
        assert!(
            (short / (2.0 * s * s * 0.01 / (3.0 * t)) - 1.0).abs() < 1e-3,
            "{short}"
        );
    }

    /// Degenerate axes are refused with what is wrong, never a panic; quantised
    /// and extreme-but-usable ones give finite parameters.
    #[test]
    fn degenerate_axes_are_refused_or_analysed() {
        let n = 20_000;
        let tau0 = 0.01;
        let run = |y: &[f64]| -> Result<NoiseParams, String> {
            check_samples(y)?;
            let x = phase_from_rates(y, tau0);
            noise_params(&curve(&x, tau0, &factors(x.len(), Grid::Octave), true))
        };
        let refused = |y: Vec<f64>, want: &str| {
            let e = run(&y).expect_err(want);
            assert!(e.contains(want), "got {e:?}, want {want:?}");
        };
        refused(vec![0.0; n], "is constant (0 in every sample)");
        refused(vec![-3.5; n], "is constant (-3.5 in every sample)");
        refused(vec![1.0, 2.0], "2 samples: too few");
        refused(
            vec![1e300; n]
                .iter()
                .enumerate()
                .map(|(i, v)| v * (i % 2) as f64)
                .collect(),
            "too large",
        );
        refused(
            vec![1e-300; n]
                .iter()
                .enumerate()
                .map(|(i, v)| v * (i % 2) as f64)
                .collect(),
            "too small",
        );
        // Quantised: a sensor whose noise is below its step shows 0 and, rarely, one count;
        // with the rest of the curve at zero this is where the fit met a zero deviation.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        use rand::{Rng, SeedableRng};
        let sparse: Vec<f64> = (0..n).map(|_| f64::from(rng.random_bool(0.001))).collect();
        let three: Vec<f64> = (0..n)
            .map(|_| f64::from(rng.random_range(-1i8..=1)))
            .collect();
        let big: Vec<f64> = three.iter().map(|v| v * 1e140).collect();
        let tiny: Vec<f64> = three.iter().map(|v| v * 1e-90).collect();
        for (name, y) in [
            ("sparse", &sparse),
            ("three levels", &three),
            ("1e140", &big),
            ("1e-90", &tiny),
        ] {
            let p = run(y).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                p.b.is_finite() && p.b > 0.0 && p.sample_dev > 0.0,
                "{name}: {p:?}"
            );
            assert!(p.n.is_none_or(f64::is_finite), "{name}: {p:?}");
        }
        // The scaled fit gives the same white-noise N at every scale, to rounding: three
        // levels of equal probability are white noise of variance 2/3, N = sqrt(2/3 * tau0).
        // 20,000 samples estimate N to about 1 % (1/sqrt(n) of the short-tau points that
        // dominate the fit): 5 % is five of those. Across scales only the rounding of the
        // scaled samples (1e-16 relative each) differs: 1e-9 is far above it.
        let n_of = |y: &Vec<f64>, s: f64| run(y).unwrap().n.unwrap() / s;
        let n1 = n_of(&three, 1.0);
        assert!(
            (n1 / (2.0f64 / 3.0 * tau0).sqrt() - 1.0).abs() < 0.05,
            "{n1}"
        );
        for (y, s) in [(&big, 1e140), (&tiny, 1e-90)] {
            assert!((n_of(y, s) / n1 - 1.0).abs() < 1e-9, "{s}");
        }
    }
}
