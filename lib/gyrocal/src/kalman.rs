//! The paper's rate filter (section 2.1): one scalar Kalman filter per gyro axis.
//!
//! Model per axis: the true rate is a random walk, `x_k = x_{k-1} + w_k` with `var(w) = Q`, seen
//! through white noise, `z_k = x_k + v_k` with `var(v) = R`. The paper takes R as the square of the
//! zero-bias stability and starts the state at 0. We start at 0 with a diffuse prior (P0 = infinity)
//! unless a finite P0 is given, so the first sample sets the estimate and, with Q = 0, the output is
//! exactly the running mean of the samples since the last (re)start, with variance R/k.
//!
//! A running mean would smear a turntable rate step across the whole next plateau, so the filter
//! restarts:
//! - when the plateau id (`seg`) changes, and
//! - when [`Settings::gate_count`] consecutive samples each have, on any axis, an innovation larger
//!   than [`Settings::gate_sigma`] times its predicted standard deviation `sqrt(P + Q + R)`. The
//!   filter then starts afresh from those samples, on all three axes (a step in the table rate is
//!   one physical event, whichever axis shows it most). A lone sample beyond the gate that is not
//!   followed by another is taken for an outlier and left out of the estimate.
//!
//! After a step larger than the gate, the output is therefore on the new level from the
//! `gate_count`-th sample after the step on (the mean of those samples, variance R/gate_count).
//!
//! ```
//! use gyrocal::kalman::{RateFilter, Settings};
//! let mut f = RateFilter::new(Settings::new([0.01; 3]));
//! let out = f.update([1.0, 2.0, 3.0], None);
//! assert_eq!(out, [1.0, 2.0, 3.0]); // diffuse prior: the first sample is the estimate
//! ```

/// Filter settings. Variances are in squared input units (per sample for Q).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Measurement noise variance R per axis.
    pub r: [f64; 3],
    /// Process noise variance Q per axis and sample; 0 gives a running mean.
    pub q: [f64; 3],
    /// Initial state variance; `None` is the diffuse prior (the first sample is the estimate).
    pub p0: Option<f64>,
    /// Innovation gate in predicted standard deviations.
    pub gate_sigma: f64,
    /// Consecutive gated samples that make a restart (at least 1).
    pub gate_count: usize,
}

/// Default process noise, in squared input units per sample: small enough that on a plateau
/// the filter averages over many thousands of samples, yet not zero, so a slow drift is followed.
pub const DEFAULT_Q: f64 = 1e-9;
/// Default innovation gate: a Gaussian sample lies beyond 5 sigma with probability 5.7e-7.
pub const DEFAULT_GATE_SIGMA: f64 = 5.0;
/// Default number of consecutive gated samples that restart the filter.
pub const DEFAULT_GATE_COUNT: usize = 2;

impl Settings {
    /// Settings with the given R and the documented defaults for everything else.
    pub fn new(r: [f64; 3]) -> Self {
        Settings {
            r,
            q: [DEFAULT_Q; 3],
            p0: None,
            gate_sigma: DEFAULT_GATE_SIGMA,
            gate_count: DEFAULT_GATE_COUNT,
        }
    }
}

/// One axis. `x` is the estimate, `p` its variance after the last update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scalar {
    /// The estimate.
    pub x: f64,
    /// Its variance; `INFINITY` before the first sample with the diffuse prior.
    pub p: f64,
    /// The process noise variance added each step (Q).
    pub q: f64,
    /// The measurement noise variance (R; the paper takes the zero-bias stability squared).
    pub r: f64,
    gain: f64,
}

impl Scalar {
    /// A filter of process noise Q and measurement noise R, its first variance P0 (`None`:
    /// the diffuse prior, which takes the first sample as it is).
    pub fn new(q: f64, r: f64, p0: Option<f64>) -> Self {
        Scalar {
            x: 0.0,
            p: p0.unwrap_or(f64::INFINITY),
            q,
            r,
            gain: 0.0,
        }
    }

    /// Predicted variance of the next innovation.
    pub fn innovation_variance(&self) -> f64 {
        self.p + self.q + self.r
    }

    /// The measurement update with sample `z`; returns the new estimate.
    pub fn update(&mut self, z: f64) -> f64 {
        let p_pred = self.p + self.q;
        if p_pred.is_infinite() {
            // Diffuse prior: the limit of K = P/(P+R) as P grows is 1.
            self.gain = 1.0;
            self.x = z;
            self.p = self.r;
        } else {
            self.gain = p_pred / (p_pred + self.r);
            self.x += self.gain * (z - self.x);
            self.p = (1.0 - self.gain) * p_pred;
        }
        self.x
    }

    /// The gain of the last update.
    pub fn gain(&self) -> f64 {
        self.gain
    }
}

/// The three-axis filter with the restart rules of the module documentation.
#[derive(Debug, Clone)]
pub struct RateFilter {
    settings: Settings,
    axes: [Scalar; 3],
    seg: Option<Option<i64>>,
    /// Samples beyond the gate, held back until it is clear whether they are a step or an outlier.
    held: Vec<[f64; 3]>,
    restarts: u64,
}

impl RateFilter {
    /// A filter of three axes with SETTINGS.
    pub fn new(settings: Settings) -> Self {
        let axes = std::array::from_fn(|i| Scalar::new(settings.q[i], settings.r[i], settings.p0));
        RateFilter {
            settings,
            axes,
            seg: None,
            held: Vec::new(),
            restarts: 0,
        }
    }

    fn restart(&mut self) {
        let s = &self.settings;
        self.axes = std::array::from_fn(|i| Scalar::new(s.q[i], s.r[i], s.p0));
        self.restarts += 1;
    }

    /// Filters one sample `z` (per axis) on plateau `seg` (`None`: not on a plateau, or no
    /// `seg` column); returns the estimate.
    pub fn update(&mut self, z: [f64; 3], seg: Option<i64>) -> [f64; 3] {
        if self.seg.is_some_and(|s| s != seg) {
            self.restart();
            self.held.clear();
        }
        self.seg = Some(seg);

        let gated = self.axes.iter().zip(z).any(|(a, z)| {
            let s2 = a.innovation_variance();
            s2.is_finite() && (z - a.x).abs() > self.settings.gate_sigma * s2.sqrt()
        });
        if gated {
            if self.held.len() + 1 >= self.settings.gate_count.max(1) {
                self.restart();
                let held = std::mem::take(&mut self.held);
                for h in held.iter().chain(std::iter::once(&z)) {
                    for (a, v) in self.axes.iter_mut().zip(h) {
                        a.update(*v);
                    }
                }
            } else {
                self.held.push(z);
            }
        } else {
            // The held samples were outliers: the estimate goes on without them.
            self.held.clear();
            for (a, v) in self.axes.iter_mut().zip(z) {
                a.update(v);
            }
        }
        self.estimate()
    }

    /// The current estimate per axis.
    pub fn estimate(&self) -> [f64; 3] {
        [self.axes[0].x, self.axes[1].x, self.axes[2].x]
    }

    /// The current variance of the estimate per axis.
    pub fn variance(&self) -> [f64; 3] {
        [self.axes[0].p, self.axes[1].p, self.axes[2].p]
    }

    /// The per-axis filters (for inspection and tests).
    pub fn axes(&self) -> &[Scalar; 3] {
        &self.axes
    }

    /// How often the filter restarted (segment changes and steps).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn q_zero_is_a_running_mean_with_variance_r_over_k() {
        // 4000 seeded runs of k = 50 white-noise samples (sigma = 2): the sample variance of the
        // final estimates must be sigma^2/k. For Gaussian estimates the sample variance over n
        // runs has relative standard deviation sqrt(2/(n-1)) = 2.2 %; we allow 4 of those (9 %).
        let (sigma, k, runs) = (2.0_f64, 50, 4000);
        let mut rng = StdRng::seed_from_u64(7);
        let noise = Normal::new(0.0, sigma).unwrap();
        let mut finals = Vec::with_capacity(runs);
        for _ in 0..runs {
            let mut s = Settings::new([sigma * sigma; 3]);
            s.q = [0.0; 3];
            let mut f = RateFilter::new(s);
            let mut sum = 0.0;
            let mut last = [0.0; 3];
            for _ in 0..k {
                let z = noise.sample(&mut rng);
                sum += z;
                last = f.update([z, 0.0, 0.0], None);
            }
            // With Q = 0 the estimate is the mean of the samples (to rounding), unless a 5-sigma
            // gate fired, which over these 200,000 samples is expected about 0.1 times.
            approx::assert_relative_eq!(last[0], sum / k as f64, epsilon = 1e-12);
            finals.push(last[0]);
            assert!((f.variance()[0] - sigma * sigma / k as f64).abs() < 1e-12);
        }
        let mean = finals.iter().sum::<f64>() / runs as f64;
        let var = finals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (runs - 1) as f64;
        let want = sigma * sigma / k as f64;
        let tol = 4.0 * (2.0 / (runs as f64 - 1.0)).sqrt();
        assert!(
            (var / want - 1.0).abs() < tol,
            "variance {var}, want {want} within {tol}"
        );
    }

    #[test]
    fn q_positive_reaches_the_riccati_steady_state() {
        // Scalar random walk: the steady predicted variance solves P = P R / (P + R) + Q, i.e.
        // P_pred = (Q + sqrt(Q^2 + 4 Q R)) / 2, with gain K = P_pred / (P_pred + R). The
        // recursion converges geometrically, so 10,000 steps reach it to rounding.
        for (q, r) in [(1e-4, 1.0), (0.5, 0.2), (1e-9, 4e-4)] {
            let mut a = Scalar::new(q, r, None);
            for _ in 0..10_000 {
                a.update(0.0);
            }
            let p_pred = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
            let k = p_pred / (p_pred + r);
            approx::assert_relative_eq!(a.gain(), k, max_relative = 1e-9);
            approx::assert_relative_eq!(a.p, (1.0 - k) * p_pred, max_relative = 1e-9);
        }
    }

    #[test]
    fn a_rate_step_is_followed_within_gate_count_samples() {
        // Noise sigma 0.05 (the paper's filtered scatter is of that order); step of 2 deg/s,
        // 40 sigma, well beyond the 5-sigma gate. From the gate_count-th sample after the step
        // the output must be within 3 filtered sigmas (sqrt(P)) of the new level, and stay so.
        let sigma = 0.05;
        let mut rng = StdRng::seed_from_u64(11);
        let noise = Normal::new(0.0, sigma).unwrap();
        let mut f = RateFilter::new(Settings::new([sigma * sigma; 3]));
        for _ in 0..500 {
            f.update([10.0 + noise.sample(&mut rng), 0.0, 0.0], None);
        }
        let gate_count = DEFAULT_GATE_COUNT;
        for i in 1..=500 {
            let out = f.update([12.0 + noise.sample(&mut rng), 0.0, 0.0], None);
            let sd = f.variance()[0].sqrt();
            if i < gate_count {
                assert!((out[0] - 10.0).abs() < 3.0 * sd, "held back at sample {i}");
            } else {
                assert!(
                    (out[0] - 12.0).abs() < 3.0 * sd,
                    "sample {i}: {} vs 12 (sd {sd})",
                    out[0]
                );
            }
        }
        assert_eq!(f.restarts(), 1);
    }

    #[test]
    fn a_lone_outlier_is_left_out() {
        let mut s = Settings::new([1.0; 3]);
        s.q = [0.0; 3];
        let mut f = RateFilter::new(s);
        for z in [1.0, -1.0, 1.0, -1.0] {
            f.update([z; 3], None);
        }
        f.update([100.0; 3], None);
        let out = f.update([0.0; 3], None);
        assert_eq!(out, [0.0; 3], "mean of 1,-1,1,-1,0 without the 100");
        assert_eq!(f.restarts(), 0);
    }

    #[test]
    fn a_new_segment_restarts() {
        let mut f = RateFilter::new(Settings::new([1.0; 3]));
        f.update([1.0; 3], Some(0));
        f.update([3.0; 3], Some(0));
        // Two samples on one plateau: the mean, up to the tiny default Q (1e-9 against R = 1).
        assert!((f.estimate()[0] - 2.0).abs() < 1e-8);
        let out = f.update([7.0; 3], Some(1));
        assert_eq!(out, [7.0; 3]);
        assert_eq!(f.restarts(), 1);
    }

    /// Degenerate rates (zero, constant, the ends of the f64 range, swings between
    /// them) never give a result that is not finite; the filter follows them or restarts.
    #[test]
    fn degenerate_rates_give_finite_estimates() {
        let settings = Settings::new([1.0; 3]);
        type Rates = fn(usize) -> f64;
        let cases: [(&str, Rates); 5] = [
            ("zero", |_| 0.0),
            ("constant", |_| -812.0),
            (
                "huge swings",
                |k| if k % 2 == 0 { 1.7e308 } else { -1.7e308 },
            ),
            ("tiny", |k| 1e-300 * (k % 3) as f64),
            ("a step of 1e300", |k| if k < 50 { 0.0 } else { 1e300 }),
        ];
        for (name, z) in cases {
            let mut f = RateFilter::new(settings.clone());
            for k in 0..100 {
                let x = f.update([z(k); 3], None);
                assert!(
                    x.iter().all(|v| v.is_finite()),
                    "{name}: sample {k} gives {x:?}"
                );
            }
        }
    }
}
