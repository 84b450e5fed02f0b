//! The statistics of the samples, and the rests found in them: where the accelerometer's
//! variance over a sliding window stays under a threshold.

use super::*;

/// The median of `v` (reordered in place); 0 for none.
pub(super) fn median_of(v: &mut [f64]) -> f64 {
    percentile_of(v, 0.5)
}

/// The value at fraction `p` of `v` in order (reordered in place); 0 for none.
pub(super) fn percentile_of(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f64 * p).round() as usize;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

pub(super) fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len() as f64
}

pub(super) fn std_of_mean(v: &[Vector3<f64>], m: &Vector3<f64>) -> Vector3<f64> {
    let n = v.len() as f64;
    let var = v
        .iter()
        .map(|x| (x - m).component_mul(&(x - m)))
        .sum::<Vector3<f64>>()
        / (n - 1.0);
    var.map(|s| (s / n).sqrt())
}

pub(super) fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The sample covariance of vectors.
pub(super) fn covariance_of(v: &[Vector3<f64>]) -> Matrix3<f64> {
    let m = mean(v);
    v.iter()
        .map(|x| (x - m) * (x - m).transpose())
        .sum::<Matrix3<f64>>()
        / (v.len() as f64 - 1.0).max(1.0)
}

/// The norm of the three axes' variances over the samples.
pub(super) fn variance_norm_of(a: &[Vector3<f64>]) -> f64 {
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
pub(super) fn windowed_variance_norm(a: &[Vector3<f64>], half: usize) -> Vec<f64> {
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
pub(super) fn detect_rests(rec: &Recording, var: &[f64], th: f64, min_len: usize) -> Vec<Rest> {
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

/// The first rest, the first `init_rest_s` seconds: it gives the noise level every threshold
/// is a multiple of, so it must be a rest.
pub(super) struct FirstRest {
    /// The sample after it.
    pub(super) end: usize,
    /// Half the detector's window, samples.
    pub(super) half: usize,
    /// The accelerometer's variance norm over the window about each sample.
    pub(super) variance_norm: Vec<f64>,
    /// The variance norm over the first rest.
    pub(super) variance: f64,
}

impl FirstRest {
    /// The detector's window, samples: `half` either side of a sample, and the sample.
    pub(super) fn window(&self) -> usize {
        2 * self.half + 1
    }

    /// The first rest of REC, refused if it is too short, dead or not a rest.
    pub(super) fn judge(rec: &Recording, opts: &Options, dt: f64) -> Result<FirstRest, Refusal> {
        let n = rec.len();
        let t0 = rec.t[0];
        let end = rec.t.partition_point(|&t| t < t0 + opts.init_rest_s);
        let half = ((opts.window_s / dt / 2.0).round() as usize).max(1);
        let window = 2 * half + 1;
        if rec.t[n - 1] - t0 < opts.init_rest_s || end < window {
            return refuse(format!(
                "the recording lasts {:.1} s: the first rest alone needs {} s (--init-rest-s) and {} samples",
                rec.t[n - 1] - t0,
                opts.init_rest_s,
                window
            ));
        }
        let variance_norm = windowed_variance_norm(&rec.accel, half);
        let variance = variance_norm_of(&rec.accel[..end]);
        if !(variance.is_finite() && variance > 0.0) {
            return refuse(format!(
                "the accelerometer does not change at all over the first rest (variance {variance}): a dead or constant sensor; the rest detector needs its noise"
            ));
        }
        let first = FirstRest {
            end,
            half,
            variance_norm,
            variance,
        };
        first.check_still(rec, opts)?;
        Ok(first)
    }

    /// Refuses a first rest that was not one. Only the windows that lie wholly inside it are
    /// judged: the last `half` samples' windows reach into the turn after it, and a user who
    /// held still for exactly --init-rest-s seconds held still for the whole rest.
    fn check_still(&self, rec: &Recording, opts: &Options) -> Result<(), Refusal> {
        let judged = self.end.saturating_sub(self.half).max(1);
        let mut within: Vec<f64> = self.variance_norm[..judged].to_vec();
        let typical = median_of(&mut within);
        // Moving from the first sample: the whole first rest is far busier than the quietest
        // tenth of the recording, which its later rests make up. A hand's tremor raises a
        // rest's variance a few times over a table's; a turn raises it by orders of
        // magnitude, so 30 times tells them apart.
        let mut all = self.variance_norm.clone();
        let quiet = percentile_of(&mut all, 0.1);
        if typical > 30.0 * quiet {
            return refuse(format!(
                "the recording does not start at rest: over the first {} s (--init-rest-s) the accelerometer varies {:.0} times as much as in the quietest tenth of the recording; hold the instrument still for that long before the first turn",
                opts.init_rest_s,
                typical / quiet
            ));
        }
        if let Some(i) = (0..judged).find(|&i| self.variance_norm[i] > 10.0 * typical) {
            return refuse(format!(
                "the instrument moved at t = {:.2} s, within the first rest (--init-rest-s {} s): record a rest of at least that long before the first turn, or lower --init-rest-s",
                rec.t[i] - rec.t[0],
                opts.init_rest_s
            ));
        }
        Ok(())
    }
}

/// The threshold chosen: of every multiple tried, the one whose rests fit the accelerometer
/// with the lowest residual (as imu_tk chooses).
pub(super) struct Chosen {
    pub(super) multiple: f64,
    pub(super) rests: Vec<Rest>,
    pub(super) accel: AccelFit,
    pub(super) thresholds: Vec<Threshold>,
}

impl Chosen {
    pub(super) fn best(
        rec: &Recording,
        opts: &Options,
        first: &FirstRest,
        dt: f64,
    ) -> Result<Chosen, Refusal> {
        let mut thresholds = Vec::new();
        let mut best: Option<(f64, f64, Vec<Rest>, AccelFit)> = None;
        for &k in &opts.multiples {
            let th = k * first.variance;
            let rests = detect_rests(rec, &first.variance_norm, th, first.window());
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
            return Err(no_threshold(&thresholds, opts, first.window() as f64 * dt));
        };
        let found = &rests[0];
        let t0 = rec.t[0];
        if found.start > first.half
            || found.end_t - t0 < opts.init_rest_s - first.window() as f64 * dt
        {
            return refuse(format!(
                "the first rest found ends at t = {:.1} s, before the {} s that --init-rest-s asks: hold the instrument still that long before the first turn",
                found.end_t - t0,
                opts.init_rest_s
            ));
        }
        Ok(Chosen {
            multiple,
            rests,
            accel,
            thresholds,
        })
    }
}

/// Why no threshold gave a calibration, from what each found; `window_s` is the detector's
/// window, the least a rest lasts.
fn no_threshold(thresholds: &[Threshold], opts: &Options, window_s: f64) -> Refusal {
    let most = thresholds.iter().map(|t| t.rests).max().unwrap_or(0);
    let refused = |t: &Threshold| t.accel_residual.as_ref().err().cloned().unwrap_or_default();
    if most >= opts.min_rests {
        // Enough rests, but they do not determine the accelerometer (all in a few
        // orientations, say): the reason of the threshold that found the most is the one.
        let why = thresholds
            .iter()
            .max_by_key(|t| t.rests)
            .map(refused)
            .unwrap_or_default();
        return Refusal(format!(
            "no threshold gave a calibration: up to {most} rests were found ({} are needed), but they do not determine the accelerometer: {why}",
            opts.min_rests
        ));
    }
    let why = thresholds
        .iter()
        .map(|t| format!("x{}: {}", t.multiple, refused(t)))
        .collect::<Vec<_>>()
        .join("; ");
    Refusal(format!(
        "no threshold gave a calibration: at most {most} rests were found, {} are needed (each held still for at least {window_s:.1} s, the detector's window), spread over all directions ({why})",
        opts.min_rests
    ))
}
