//! Records to plateau statistics: the step between a rate test's samples and [`crate::fit`].
//!
//! [`Accumulator`] takes the samples of a recording one at a time, each with the plateau it
//! belongs to (from an event log, from `seg axis rate` columns or from the detector), and keeps
//! per plateau only the count, the mean and the sum of squared deviations of each sensor axis
//! (Welford's update), so that a rate test of any length is reduced in constant memory per
//! plateau. Each update checks what it produced: a sample so wild that a plateau's scatter
//! overflows is refused at once, so that the caller can name its line.
//!
//! ```
//! use gyrocal::plan::BodyAxis;
//! use gyrocal::plateau::Accumulator;
//! let mut acc = Accumulator::new(0.5);
//! for k in 0..100 {
//!     let t = k as f64 * 0.01;
//!     acc.add(3, BodyAxis::Z, 10.0, t, [0.1, -0.2, 180.0 + (k % 2) as f64]).unwrap();
//! }
//! let stats = acc.finish();
//! assert_eq!(stats[0].count, 50); // the first 0.5 s of the plateau are trimmed
//! assert!((stats[0].mean[2] - 180.5).abs() < 1e-12);
//! ```

use std::collections::BTreeMap;

use crate::fit::PlateauStats;
use crate::plan::BodyAxis;

/// Why a sample was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AddError {
    /// The sample's plateau had another axis or rate on an earlier sample.
    LabelChanged {
        /// The plateau's seg number.
        seg: i64,
    },
    /// Sensor axis `axis` (0, 1, 2) of this sample is beyond [`crate::linalg::MAX_READING`],
    /// or made the plateau's mean or scatter overflow: a value no sensor gives (1e300, say).
    Overflow {
        /// The plateau's seg number.
        seg: i64,
        /// The sensor axis.
        axis: usize,
        /// The value that overflowed.
        value: f64,
    },
}

impl std::fmt::Display for AddError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AddError::LabelChanged { seg } => {
                write!(f, "seg {seg} changes its axis or rate within the plateau")
            }
            AddError::Overflow { seg, value, .. } => write!(
                f,
                "{value:e} is too large for the statistics of plateau {seg} (beyond {:e} their squares overflow): not a reading a sensor gives",
                crate::linalg::MAX_READING
            ),
        }
    }
}

impl std::error::Error for AddError {}

/// One plateau's running statistics.
#[derive(Debug, Clone)]
struct Running {
    axis: BodyAxis,
    rate_dps: f64,
    /// Time of the plateau's first sample, from which the trim counts.
    start_t: f64,
    count: usize,
    mean: [f64; 3],
    /// Sum of squared deviations from the mean.
    m2: [f64; 3],
}

/// Plateau statistics gathered sample by sample; see the module documentation.
#[derive(Debug, Clone)]
pub struct Accumulator {
    trim_s: f64,
    plateaus: BTreeMap<i64, Running>,
}

impl Accumulator {
    /// Samples within `trim_s` seconds of their plateau's first sample are left out (the
    /// table's settling, the filter's restart).
    pub fn new(trim_s: f64) -> Self {
        Accumulator {
            trim_s,
            plateaus: BTreeMap::new(),
        }
    }

    /// Adds one sample (sensor output `w`, input units) at time `t` on plateau `seg`, which
    /// turns about `axis` at `rate_dps`.
    pub fn add(
        &mut self,
        seg: i64,
        axis: BodyAxis,
        rate_dps: f64,
        t: f64,
        w: [f64; 3],
    ) -> Result<(), AddError> {
        let p = self.plateaus.entry(seg).or_insert(Running {
            axis,
            rate_dps,
            start_t: t,
            count: 0,
            mean: [0.0; 3],
            m2: [0.0; 3],
        });
        if (p.axis, p.rate_dps) != (axis, rate_dps) {
            return Err(AddError::LabelChanged { seg });
        }
        if t - p.start_t < self.trim_s {
            return Ok(());
        }
        if let Some(i) = (0..3).find(|&i| w[i].is_nan() || w[i].abs() > crate::linalg::MAX_READING)
        {
            return Err(AddError::Overflow {
                seg,
                axis: i,
                value: w[i],
            });
        }
        let n = (p.count + 1) as f64;
        let mut mean = p.mean;
        let mut m2 = p.m2;
        for i in 0..3 {
            let d = w[i] - mean[i];
            mean[i] += d / n;
            m2[i] += d * (w[i] - mean[i]);
            if !(mean[i].is_finite() && m2[i].is_finite()) {
                return Err(AddError::Overflow {
                    seg,
                    axis: i,
                    value: w[i],
                });
            }
        }
        p.count += 1;
        p.mean = mean;
        p.m2 = m2;
        Ok(())
    }

    /// Whether no sample has been kept on any plateau.
    pub fn is_empty(&self) -> bool {
        self.plateaus.values().all(|p| p.count == 0)
    }

    /// The statistics of every plateau that kept a sample, in `seg` order. The scatter is the
    /// sample standard deviation (n - 1); a plateau of one sample has none (0, which the fit
    /// floors).
    pub fn finish(self) -> Vec<PlateauStats> {
        self.plateaus
            .into_iter()
            .filter(|(_, p)| p.count > 0)
            .map(|(seg, p)| PlateauStats {
                seg,
                axis: p.axis,
                rate_dps: p.rate_dps,
                count: p.count,
                mean: p.mean,
                std: p.m2.map(|m2| {
                    if p.count > 1 {
                        (m2 / (p.count - 1) as f64).sqrt()
                    } else {
                        0.0
                    }
                }),
                earth_dps: [0.0; 3],
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_are_the_two_pass_ones() {
        // Welford's update against the textbook two-pass mean and n-1 deviation, on values
        // with a large offset (counts near 2^15) where a one-pass sum of squares would lose
        // most of its digits: the two agree to a few ulps of the mean.
        let xs: Vec<f64> = (0..1000)
            .map(|k| 32_000.0 + ((k * 7919) % 13) as f64 * 0.25)
            .collect();
        let mut acc = Accumulator::new(0.0);
        for (k, &x) in xs.iter().enumerate() {
            acc.add(0, BodyAxis::X, 50.0, k as f64, [x, -x, 0.0])
                .unwrap();
        }
        let s = &acc.finish()[0];
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        assert_eq!(s.count, 1000);
        assert!((s.mean[0] - mean).abs() < 1e-10, "{} {mean}", s.mean[0]);
        assert!((s.mean[1] + mean).abs() < 1e-10);
        assert!((s.std[0] / var.sqrt() - 1.0).abs() < 1e-10);
        assert_eq!(s.std[2], 0.0);
    }

    #[test]
    fn plateaus_come_out_in_seg_order_with_their_trim() {
        let mut acc = Accumulator::new(1.0);
        for k in 0..30 {
            let t = k as f64 * 0.1;
            acc.add(7, BodyAxis::Y, -20.0, t, [1.0; 3]).unwrap();
            acc.add(2, BodyAxis::X, 20.0, t + 100.0, [2.0; 3]).unwrap();
        }
        // A plateau shorter than its trim keeps nothing and is not reported.
        acc.add(9, BodyAxis::Z, 5.0, 500.0, [0.0; 3]).unwrap();
        let s = acc.finish();
        assert_eq!(s.iter().map(|p| p.seg).collect::<Vec<_>>(), [2, 7]);
        // t = 1.0 .. 2.9 (20 samples) are kept; 0.9 is inside the trim, within rounding of
        // k * 0.1, which for k = 10 is exactly 1.0.
        assert_eq!(s[0].count, 20);
        assert_eq!(s[1].count, 20);
        assert_eq!((s[1].axis, s[1].rate_dps), (BodyAxis::Y, -20.0));
    }

    /// A wild value is refused where it is, not found later as a non-finite fit.
    #[test]
    fn a_wild_value_or_a_changed_label_is_refused() {
        let mut acc = Accumulator::new(0.0);
        acc.add(0, BodyAxis::Z, 10.0, 0.0, [1.0, 2.0, 3.0]).unwrap();
        assert_eq!(
            acc.add(0, BodyAxis::Z, 10.0, 0.1, [1.0, 1e300, 3.0]),
            Err(AddError::Overflow {
                seg: 0,
                axis: 1,
                value: 1e300
            })
        );
        assert_eq!(
            acc.add(0, BodyAxis::Z, -10.0, 0.2, [1.0; 3]),
            Err(AddError::LabelChanged { seg: 0 })
        );
        // The refused samples left the statistics as they were.
        let s = acc.finish();
        assert_eq!((s[0].count, s[0].mean), (1, [1.0, 2.0, 3.0]));
        // Large but sane values pass: 1e150 squared is 1e300, still finite.
        let mut acc = Accumulator::new(0.0);
        for k in 0..10 {
            acc.add(
                0,
                BodyAxis::Z,
                10.0,
                k as f64,
                [1e150 * (k % 2) as f64, 0.0, 0.0],
            )
            .unwrap();
        }
        assert!(acc.finish()[0].std[0].is_finite());
        // A wild value that is the plateau's first sample is refused at once too (a running
        // scatter alone would overflow only at the sample after it).
        let mut acc = Accumulator::new(0.0);
        assert!(matches!(
            acc.add(4, BodyAxis::X, 1.0, 0.0, [0.0, 0.0, -1e200]),
            Err(AddError::Overflow { axis: 2, .. })
        ));
    }
}
