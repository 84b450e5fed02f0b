//! gyrocal's multi-position calibration on simulated hand-held sessions (testdata/sim/
//! handheld.toml: a consumer-grade IMU, whole counts, white noise on both sensors), each with
//! its own noise and its own random rests and turns, against the simulator's known models.
//!
//! What the issue asks and why the tolerances are what they are (the tests below say which
//! runs they use):
//! - Unbiased: over the runs, each parameter's mean error within 3 standard errors of that
//!   mean (the runs' scatter over sqrt(runs)); 3 sigma, so that a true bias would show and
//!   chance would not (about 1 in 400 per parameter).
//! - The reported standard errors within 25 % of the scatter: the mean reported error against
//!   the runs' standard deviation. With 100 runs the standard deviation itself is known to
//!   about 7 %, so 25 % leaves room for that and tests what the fit reports.
//! - With 24 rests (25 with the first) and this noise: the gyro's scales within 0.2 % and the
//!   accelerometer's within 0.1 % (RMS over the runs and axes).

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]
use gyrocal::multipos::{self, Options, Recording};
use gyrocal_sim::SimConfig;
use gyrocal_sim::handheld::{self, Session};
use nalgebra::Matrix3;

/// Runs of each test: the "at least 100".
const RUNS: u64 = 100;

struct Run {
    /// Estimate minus truth, and reported standard error, per parameter.
    err: Vec<f64>,
    se: Vec<f64>,
    names: Vec<String>,
}

/// Run `k`: its own noise, and the turns of session `design` (or its own, `k`'s).
fn one(base: &SimConfig, k: u64, design: Option<u64>) -> Run {
    let mut cfg = base.clone();
    cfg.seed = 10_000 + k;
    let mut rec = Recording::default();
    let session = Session {
        seed: design.unwrap_or(k),
        ..Session::default()
    };
    handheld::run(&cfg, &session, &mut |s| {
        rec.push(s.t, s.sample.gyro, s.sample.accel_g);
    })
    .unwrap();
    let sol = multipos::fit(&rec, &Options::default()).unwrap();
    // 25 rests, or one fewer where a turn was nearly about gravity: the accelerometer cannot
    // see it, and the rests on either side are one to the detector.
    assert!(sol.rests.len() >= 23, "run {k}: rests {:?}", sol.thresholds);
    let m = Matrix3::from_fn(|r, c| cfg.gyro.matrix.unwrap()[r][c]);
    let g_true = m.try_inverse().unwrap();
    let a = Matrix3::from_fn(|r, c| cfg.accel.matrix[r][c]);
    let c_true = a.try_inverse().unwrap();
    let mut run = Run {
        err: Vec::new(),
        se: Vec::new(),
        names: Vec::new(),
    };
    for r in 0..3 {
        for c in 0..3 {
            run.err.push(sol.gyro.correction[(r, c)] - g_true[(r, c)]);
            run.se.push(sol.gyro.correction_std_err[(r, c)]);
            run.names.push(format!("G[{r}][{c}]"));
        }
    }
    for (k, (r, c)) in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
        .into_iter()
        .enumerate()
    {
        run.err.push(sol.accel.correction[(r, c)] - c_true[(r, c)]);
        run.se.push(sol.accel.correction_std_err[k]);
        run.names.push(format!("C[{r}][{c}]"));
    }
    for k in 0..3 {
        run.err.push(sol.accel.bias[k] - cfg.accel.bias_g[k]);
        run.se.push(sol.accel.bias_std_err[k]);
        run.names.push(format!("b_a[{k}]"));
    }
    // Relative scale errors, for the figures (after the parameters above).
    for k in 0..3 {
        run.err
            .push(sol.gyro.correction[(k, k)] / g_true[(k, k)] - 1.0);
        run.se.push(f64::NAN);
        run.names.push(format!("gyro scale {k}"));
    }
    for k in 0..3 {
        run.err
            .push(sol.accel.correction[(k, k)] / c_true[(k, k)] - 1.0);
        run.se.push(f64::NAN);
        run.names.push(format!("accel scale {k}"));
    }
    run
}

/// The runs, on two threads (the machine has two cores).
fn runs(design: Option<u64>) -> Vec<Run> {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim/handheld.toml");
    let cfg = SimConfig::load(&path).unwrap();
    std::thread::scope(|s| {
        let halves: Vec<_> = (0..2u64)
            .map(|h| {
                let cfg = &cfg;
                s.spawn(move || {
                    (0..RUNS)
                        .filter(|k| k % 2 == h)
                        .map(|k| one(cfg, k, design))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        halves.into_iter().flat_map(|h| h.join().unwrap()).collect()
    })
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    (
        mean,
        (v.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

/// One session's design (its rests and turns) with the noise drawn anew each run: what a
/// reported standard error describes. Each fitted parameter's mean error within 3 standard
/// errors of the mean, and the mean reported error within 25 % of the runs' scatter.
#[test]
fn standard_errors_describe_the_scatter_over_noise() {
    let runs = runs(Some(7));
    let n = runs.len() as f64;
    let fitted = runs[0].names.len() - 6;
    for p in 0..fitted {
        let name = &runs[0].names[p];
        let errs: Vec<f64> = runs.iter().map(|r| r.err[p]).collect();
        let (mean, sd) = mean_sd(&errs);
        let se = runs.iter().map(|r| r.se[p]).sum::<f64>() / n;
        eprintln!(
            "{name}: mean error {mean:.3e}, scatter {sd:.3e}, reported {se:.3e} ({:.2})",
            se / sd
        );
        assert!(
            mean.abs() <= 3.0 * sd / n.sqrt(),
            "{name}: mean error {mean:e} beyond 3 standard errors ({:e})",
            3.0 * sd / n.sqrt()
        );
        assert!(
            (se / sd - 1.0).abs() <= 0.25,
            "{name}: reported standard error {se:e} against a scatter of {sd:e}"
        );
    }
}

/// A new session each run (its own rests and turns, 24 of them): the scales within the
/// issue's 0.2 % (gyro) and 0.1 % (accelerometer), RMS over the runs; every parameter's mean
/// error within 3 standard errors; and each run's error over its own reported standard error
/// of RMS 1 within 25 % (designs differ, and so do their standard errors: the ratio is what
/// must hold in each).
#[test]
fn hand_held_sessions_recover_the_models() {
    let runs = runs(None);
    let n = runs.len() as f64;
    let names = runs[0].names.clone();
    let fitted = names.len() - 6;
    for (p, name) in names.iter().enumerate() {
        let errs: Vec<f64> = runs.iter().map(|r| r.err[p]).collect();
        if p < fitted {
            let (mean, sd) = mean_sd(&errs);
            let z = (runs
                .iter()
                .map(|r| (r.err[p] / r.se[p]).powi(2))
                .sum::<f64>()
                / n)
                .sqrt();
            eprintln!(
                "{name}: mean error {mean:.3e}, scatter {sd:.3e}, RMS of error / reported {z:.2}"
            );
            assert!(
                mean.abs() <= 3.0 * sd / n.sqrt(),
                "{name}: mean error {mean:e} beyond 3 standard errors ({:e})",
                3.0 * sd / n.sqrt()
            );
            assert!(
                (z - 1.0).abs() <= 0.25,
                "{name}: RMS of error / reported standard error {z}"
            );
        } else {
            let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
            eprintln!("{name}: RMS relative error {rms:.2e}");
            let limit = if name.starts_with("gyro") {
                0.002
            } else {
                0.001
            };
            assert!(
                rms <= limit,
                "{name}: RMS relative error {rms:e}, above {limit}"
            );
        }
    }
}
