//! gyrocal's thermal fit on simulated two-hour ramps from -10 to 50 deg C
//! (testdata/sim/thermal.toml: a cubic bias in T - 20 deg C, white rate noise, the
//! temperature reported in 0.125 deg C steps with noise), each run with its own noise, at
//! 4 Hz (a 25th of the file's rate, so that 100 runs take seconds; the bins then hold 240
//! samples each instead of 6,000, and the standard errors, which the noise density and the
//! time spent in each bin set, are those of the file's rate). The instrument is sampled at
//! rest directly, without the turntable.
//!
//! Tolerances: each coefficient's mean error over the runs within 3
//! standard errors of that mean (the runs' scatter over sqrt(runs): a true bias would show,
//! chance would not, about 1 in 400 a coefficient), and the mean reported standard error
//! within 25 % of the runs' scatter (with 100 runs the scatter is itself known to about 7 %).
use gyrocal::thermal::{self, Options, Recording};
use gyrocal_sim::{Instrument, SimConfig};
use nalgebra::{Rotation3, Vector3};

const RUNS: u64 = 100;

/// One run's estimates and standard errors: rows bias, c1, c2, c3; columns the axes.
type Run = (Vec<[f64; 3]>, Vec<[f64; 3]>);

#[test]
fn ramps_recover_the_cubic_within_its_standard_errors() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim/thermal.toml");
    let mut base = SimConfig::load(&path).unwrap();
    base.rate_hz = 4.0;
    let truth: Vec<[f64; 3]> = std::iter::once(base.gyro.bias_counts)
        .chain(base.gyro.bias_poly_dps.iter().copied())
        .collect();
    let one = |k: u64| {
        let mut cfg = base.clone();
        cfg.seed = 50_000 + k;
        let mut rec = Recording::default();
        let mut inst = Instrument::new(&cfg).unwrap();
        let dt = 1.0 / cfg.rate_hz;
        let level = Rotation3::identity();
        for i in 1..=(7200.0 * cfg.rate_hz) as usize {
            let s = inst.sample(Vector3::zeros(), &level, dt);
            rec.push(i as f64 * dt, s.gyro, s.temp_c);
        }
        let fit = thermal::fit(
            &rec,
            &Options {
                t_ref_c: Some(cfg.gyro.bias_t_ref_c),
                ..Options::default()
            },
        )
        .unwrap();
        let est: Vec<[f64; 3]> = std::iter::once(fit.bias)
            .chain(fit.poly.iter().copied())
            .map(Into::into)
            .collect();
        let se: Vec<[f64; 3]> = fit.std_err.iter().map(|&v| v.into()).collect();
        (est, se)
    };
    let runs: Vec<Run> = std::thread::scope(|s| {
        let halves: Vec<_> = (0..2u64)
            .map(|h| {
                let one = &one;
                s.spawn(move || {
                    (0..RUNS)
                        .filter(|k| k % 2 == h)
                        .map(one)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        halves.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let n = runs.len() as f64;
    for (k, row) in truth.iter().enumerate() {
        for (axis, want) in row.iter().enumerate() {
            let errs: Vec<f64> = runs.iter().map(|r| r.0[k][axis] - want).collect();
            let mean = errs.iter().sum::<f64>() / n;
            let sd = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let se = runs.iter().map(|r| r.1[k][axis]).sum::<f64>() / n;
            eprintln!(
                "term {k} axis {axis}: mean error {mean:.3e}, scatter {sd:.3e}, reported {se:.3e} ({:.2})",
                se / sd
            );
            assert!(
                mean.abs() <= 3.0 * sd / n.sqrt(),
                "term {k} axis {axis}: mean error {mean:e} beyond 3 standard errors ({:e})",
                3.0 * sd / n.sqrt()
            );
            assert!(
                (se / sd - 1.0).abs() <= 0.25,
                "term {k} axis {axis}: reported {se:e} against a scatter of {sd:e}"
            );
        }
    }
}
