//! Plateaus found in a rate test recorded without an event log. The settings are
//! [`Options`], the axis order and the rates; the messages name them in words, and the program
//! that offers them says which of its flags set them.
//!
//! How it decides:
//! 1. The gyro samples are averaged in blocks of `block_s`. The noise of a block mean is
//!    estimated per sensor axis from the first differences of the raw samples (the RMS of the
//!    smaller 90 % of them, which steps between plateaus do not move), and a block is steady with a
//!    run while each axis stays within `tol` of the run's mean (by default 6 noise sigmas of a
//!    block mean, and at least 1e-9).
//! 2. Runs shorter than `min_dwell_s` (accelerations, settling) are dropped.
//! 3. The recording must begin at rest: the first run is the rest level, and any later run
//!    within 20 `tol` of it is rest too (the table stopped between steps).
//! 4. The other runs are the plateaus, in time order; there must be exactly as many as axes
//!    times rates, and they are given the axes and the rates in the order listed (each axis
//!    steps through the whole list).
//!
//! It refuses (with what it found) when the count differs, when the runs of one axis do not
//! all move the same sensor axis most, when that sensor axis is not the named body axis (the
//! instrument's axes are taken to be near the body's, so an axis order that does not match the
//! recording shows), or when along that sensor axis the readings do not follow the listed rates
//! in order (a reading between its neighbours' for every rate between its neighbours'). A rate
//! list in the opposite order to the recording is not detectable (it is a negative scale
//! factor) and is not refused.

use crate::error::{Error, Result};
use crate::events::Window;
use crate::plan::BodyAxis;

/// Settings of [`detect`].
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// The length of the blocks whose means are compared, seconds.
    pub block_s: f64,
    /// The shortest steady run taken for a plateau, seconds.
    pub min_dwell_s: f64,
    /// The steadiness tolerance in input units; `None`: from the noise.
    pub tol: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            block_s: 0.2,
            min_dwell_s: 1.0,
            tol: None,
        }
    }
}

#[derive(Debug, Clone)]
struct Run {
    start_t: f64,
    end_t: f64,
    n: usize,
    sum: [f64; 3],
}

impl Run {
    fn mean(&self) -> [f64; 3] {
        self.sum.map(|s| s / self.n as f64)
    }
}

/// The plateaus of the recording `t`, `g` (sensor axes), as event-log windows.
pub fn detect(
    t: &[f64],
    g: &[Vec<f64>; 3],
    axes: &[BodyAxis],
    rates: &[f64],
    o: &Options,
) -> Result<Vec<Window>> {
    let (dt, b) = check_input(t, g, axes, rates, o)?;
    let tol = match o.tol {
        Some(v) => [v; 3],
        None => noise(g).map(|s| (6.0 * s / (b as f64).sqrt()).max(1e-9)),
    };
    let mut runs = steady_runs(t, g, b, dt, tol);
    runs.retain(|r| r.end_t - r.start_t >= o.min_dwell_s);
    let Some(rest) = runs.first().map(Run::mean) else {
        return Err(Error::data(
            PLACE,
            "no steady run at all (see the shortest dwell and the steadiness tolerance)",
        ));
    };
    let plateaus: Vec<&Run> = runs
        .iter()
        .skip(1)
        .filter(|r| (0..3).any(|i| (r.mean()[i] - rest[i]).abs() > 20.0 * tol[i]))
        .collect();
    let want = axes.len() * rates.len();
    let when = |rs: &[&Run]| -> String {
        rs.iter()
            .map(|r| format!("{:.1}-{:.1}", r.start_t - t[0], r.end_t - t[0]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if plateaus.len() != want {
        return Err(Error::data(
            PLACE,
            format!(
                "found {} steady runs away from rest (seconds from the start: {}), but {} axes x {} rates make {want}; adjust the shortest dwell or the steadiness tolerance, or give an event log",
                plateaus.len(),
                when(&plateaus),
                axes.len(),
                rates.len()
            ),
        ));
    }
    for (k, axis) in axes.iter().enumerate() {
        let runs = &plateaus[k * rates.len()..(k + 1) * rates.len()];
        check_axis_runs(*axis, runs, &rest, rates, &when(runs))?;
    }
    Ok(plateaus
        .iter()
        .enumerate()
        .map(|(i, r)| Window {
            seg: i as u32,
            axis: axes[i / rates.len()],
            rate_dps: rates[i % rates.len()],
            start_t: r.start_t,
            end_t: r.end_t,
            table_axis: None,
            angles_deg: None,
        })
        .collect())
}

/// What errors of the detection name as their place.
const PLACE: &str = "plateau detection";

/// Refuses an axis order or rates that cannot be matched, and a recording too short, out of
/// the range of f64 or constant; the sampling interval and the block length in samples.
fn check_input(
    t: &[f64],
    g: &[Vec<f64>; 3],
    axes: &[BodyAxis],
    rates: &[f64],
    o: &Options,
) -> Result<(f64, usize)> {
    if let Some((_, a)) = axes
        .iter()
        .enumerate()
        .find(|(i, a)| axes[..*i].contains(a))
    {
        return Err(Error::usage(
            "axis order",
            format!("names axis {} twice", a.name()),
        ));
    }
    if rates.is_empty() || axes.is_empty() {
        return Err(Error::usage(PLACE, "needs the rates and the axis order"));
    }
    let dt = crate::events::median_interval(t)
        .ok_or_else(|| Error::data(PLACE, "too few samples to find a sampling interval"))?;
    let b = ((o.block_s / dt).round() as usize).max(1);
    if t.len() < 4 * b {
        return Err(Error::data(PLACE, "the recording is too short for --auto"));
    }
    for (i, axis) in g.iter().enumerate() {
        let name = ["gx", "gy", "gz"][i];
        let largest = axis.iter().map(|v| v.abs()).fold(0.0, f64::max);
        if let Some(what) = crate::linalg::magnitude_problem(largest) {
            return Err(Error::data(PLACE, format!("sensor axis {name} {what}")));
        }
    }
    if g.iter().all(|axis| axis.iter().all(|&v| v == axis[0])) {
        return Err(Error::data(
            PLACE,
            "every sensor axis is constant over the whole recording: no plateau can be found (a dead instrument, or the wrong columns)",
        ));
    }
    Ok((dt, b))
}

/// The runs of blocks of B samples whose means stay within TOL of the run's mean.
fn steady_runs(t: &[f64], g: &[Vec<f64>; 3], b: usize, dt: f64, tol: [f64; 3]) -> Vec<Run> {
    let mut runs: Vec<Run> = Vec::new();
    let mut cur: Option<Run> = None;
    for start in (0..t.len() - b + 1).step_by(b) {
        let m = [0, 1, 2].map(|i| g[i][start..start + b].iter().sum::<f64>() / b as f64);
        let block = Run {
            start_t: t[start],
            end_t: t[start + b - 1] + 0.5 * dt,
            n: b,
            sum: m.map(|x| x * b as f64),
        };
        cur = match cur.take() {
            Some(mut r) if (0..3).all(|i| (m[i] - r.mean()[i]).abs() <= tol[i]) => {
                r.end_t = block.end_t;
                r.n += b;
                for i in 0..3 {
                    r.sum[i] += block.sum[i];
                }
                Some(r)
            }
            Some(r) => {
                runs.push(r);
                Some(block)
            }
            None => Some(block),
        };
    }
    runs.extend(cur);
    runs
}

/// Refuses the RUNS given to body AXIS (seconds WHEN) unless one sensor axis, the one of
/// AXIS, moves most in all of them, and its readings follow RATES in order.
fn check_axis_runs(
    axis: BodyAxis,
    runs: &[&Run],
    rest: &[f64; 3],
    rates: &[f64],
    when: &str,
) -> Result<()> {
    let dev: Vec<[f64; 3]> = runs
        .iter()
        .map(|r| {
            let m = r.mean();
            [0, 1, 2].map(|i| m[i] - rest[i])
        })
        .collect();
    let dominant = |d: &[f64; 3]| {
        (0..3)
            .max_by(|&a, &b| d[a].abs().total_cmp(&d[b].abs()))
            .unwrap_or(0)
    };
    let s = dominant(&dev[0]);
    if dev.iter().any(|d| dominant(d) != s) {
        return Err(Error::data(
            PLACE,
            format!(
                "the runs given to axis {} (seconds {when}) do not all move one sensor axis most: check the axis order",
                axis.name()
            ),
        ));
    }
    if s != axis.index() {
        return Err(Error::data(
            PLACE,
            format!(
                "the runs given to axis {} (seconds {when}) move sensor axis {} most: check the axis order (the instrument's axes are taken to be near the body's)",
                axis.name(),
                ["x", "y", "z"][s]
            ),
        ));
    }
    // Readings in the order of the rates.
    let mut order: Vec<usize> = (0..rates.len()).collect();
    order.sort_by(|&a, &b| rates[a].total_cmp(&rates[b]));
    let along: Vec<f64> = order.iter().map(|&i| dev[i][s]).collect();
    let rising = along.windows(2).all(|w| w[1] > w[0]);
    let falling = along.windows(2).all(|w| w[1] < w[0]);
    if !(rising || falling) {
        return Err(Error::data(
            PLACE,
            format!(
                "the runs of axis {} do not follow the listed rates in order (readings {:?} for rates {:?}): check --rates",
                axis.name(),
                dev.iter()
                    .map(|d| (d[s] * 1e3).round() / 1e3)
                    .collect::<Vec<_>>(),
                rates
            ),
        ));
    }
    Ok(())
}

/// Per-axis noise sigma of single samples from the first differences (a difference of two
/// independent samples has sigma sqrt(2) sigma): the RMS of the smaller 90 % of them, which
/// leaves out the steps between plateaus, over 0.84 (the RMS of the smaller 90 % of a normal
/// variable's absolute values, in sigmas). Unlike a median, it does not vanish for quantised
/// data whose noise is under one count.
fn noise(g: &[Vec<f64>; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| {
        let mut d: Vec<f64> = g[i].windows(2).map(|w| (w[1] - w[0]).abs()).collect();
        if d.is_empty() {
            return 0.0;
        }
        d.sort_by(f64::total_cmp);
        let keep = &d[..(d.len() * 9 / 10).max(1)];
        let rms = (keep.iter().map(|x| x * x).sum::<f64>() / keep.len() as f64).sqrt();
        rms / 0.84 / std::f64::consts::SQRT_2
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic recording: rest, then plateaus of `counts` (per rate) along one sensor axis
    /// per body axis, ramps between, alternating +-0.5 counts of noise.
    fn recording(levels: &[[f64; 3]]) -> (Vec<f64>, [Vec<f64>; 3]) {
        let mut t = Vec::new();
        let mut g: [Vec<f64>; 3] = Default::default();
        let mut push = |v: [f64; 3], k: usize| {
            t.push(k as f64 * 0.01);
            for i in 0..3 {
                g[i].push(v[i] + if k.is_multiple_of(2) { 0.5 } else { -0.5 });
            }
        };
        let mut k = 0;
        let mut prev = [0.0; 3];
        for l in levels {
            for j in 0..50 {
                // a 0.5 s ramp
                let f = j as f64 / 50.0;
                push([0, 1, 2].map(|i| prev[i] + f * (l[i] - prev[i])), k);
                k += 1;
            }
            for _ in 0..300 {
                push(*l, k);
                k += 1;
            }
            prev = *l;
        }
        (t, g)
    }

    #[test]
    fn plateaus_after_a_rest_are_found_and_named_in_order() {
        let rest = [1.0, -2.0, 3.0];
        let mut levels = vec![rest];
        for (axis, s) in [(2, 18.0), (0, 17.0)] {
            for r in [-20.0, 20.0] {
                let mut l = rest;
                l[axis] += s * r;
                levels.push(l);
            }
            levels.push(rest);
        }
        let (t, g) = recording(&levels);
        let w = detect(
            &t,
            &g,
            &[BodyAxis::Z, BodyAxis::X],
            &[-20.0, 20.0],
            &Options::default(),
        )
        .unwrap();
        assert_eq!(w.len(), 4);
        // Level k (after the first rest) starts its steady part at 3.5 k s + 0.5 s.
        let steady_start = [1, 2, 4, 5].map(|k| k as f64 * 3.5 + 0.5);
        for (win, s) in w.iter().zip(steady_start) {
            // Blocks do not line up with the plateau: within one 0.2 s block of the true start,
            // and at most a block lost at each end of the 3 s.
            assert!((win.start_t - s).abs() <= 0.21, "{win:?} vs {s}");
            assert!(win.end_t - win.start_t >= 2.6 - 1e-9, "{win:?}");
        }
        assert_eq!((w[0].axis, w[0].rate_dps), (BodyAxis::Z, -20.0));
        assert_eq!((w[3].axis, w[3].rate_dps), (BodyAxis::X, 20.0));
        // Refusals: a count that does not match, and one sensor axis named twice.
        let e = detect(&t, &g, &[BodyAxis::Z], &[-20.0, 20.0], &Options::default()).unwrap_err();
        assert!(e.to_string().contains("found 4 steady runs"), "{e}");
        let reversed = detect(
            &t,
            &g,
            &[BodyAxis::Z, BodyAxis::X],
            &[20.0, -20.0],
            &Options::default(),
        );
        assert!(
            reversed.is_ok(),
            "a reversed list is a negative scale, not an error"
        );
        let e = detect(
            &t,
            &g,
            &[BodyAxis::Z, BodyAxis::Z],
            &[-20.0, 20.0],
            &Options::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
    }

    #[test]
    fn two_axes_that_move_one_sensor_axis_are_refused() {
        // The x step of this recording moves sensor z again (say, the instrument was not turned).
        let rest = [0.0; 3];
        let mut levels = vec![rest];
        for _ in 0..2 {
            for r in [-20.0, 20.0] {
                levels.push([0.0, 0.0, 18.0 * r]);
            }
            levels.push(rest);
        }
        let (t, g) = recording(&levels);
        let e = detect(
            &t,
            &g,
            &[BodyAxis::Z, BodyAxis::X],
            &[-20.0, 20.0],
            &Options::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("move sensor axis z most"), "{e}");
    }

    #[test]
    fn rates_out_of_order_are_refused() {
        let rest = [0.0; 3];
        let mut levels = vec![rest];
        for r in [-20.0, -10.0, 10.0, 20.0] {
            levels.push([0.0, 0.0, 18.0 * r]);
        }
        let (t, g) = recording(&levels);
        let e = detect(
            &t,
            &g,
            &[BodyAxis::Z],
            &[-20.0, 10.0, -10.0, 20.0],
            &Options::default(),
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("do not follow the listed rates"),
            "{e}"
        );
        assert!(
            detect(
                &t,
                &g,
                &[BodyAxis::Z],
                &[-20.0, -10.0, 10.0, 20.0],
                &Options::default()
            )
            .is_ok()
        );
    }

    /// A dead instrument and readings out of range are refused with what is wrong,
    /// not reported as "0 steady runs".
    #[test]
    fn degenerate_recordings_are_refused_with_what_is_wrong() {
        let t: Vec<f64> = (0..2000).map(|k| k as f64 * 0.01).collect();
        let run = |g: [Vec<f64>; 3]| {
            detect(&t, &g, &[BodyAxis::Z], &[10.0, 20.0], &Options::default())
                .unwrap_err()
                .to_string()
        };
        let e = run([vec![0.0; 2000], vec![0.0; 2000], vec![0.0; 2000]]);
        assert!(
            e.contains("every sensor axis is constant over the whole recording"),
            "{e}"
        );
        let e = run([vec![0.0; 2000], vec![1e300; 2000], vec![0.0; 2000]]);
        assert!(e.contains("sensor axis gy holds values up to 1e300"), "{e}");
        let e = run([
            vec![0.0; 2000],
            vec![0.0; 2000],
            (0..2000).map(|k| 1e-200 * (k % 2) as f64).collect(),
        ]);
        assert!(
            e.contains("sensor axis gz holds values no larger than 1e-200"),
            "{e}"
        );
    }
}
