//! gyro-allan says when a recording is too short for the terms it reports.
//!
//! The simulated instrument of `testdata/sim/paper.toml` has white rate noise of 0.005
//! deg/s/sqrt(Hz) and a Gauss-Markov bias of 0.002 deg/s with a 100 s correlation time: the
//! Allan deviation of the sum, `sqrt(N^2/tau + avar_GM(tau))`, reaches its floor near tau = 40 s
//! (the closed form below). A 10 s recording cannot reach that floor (its longest usable tau is a
//! few seconds), so its B is only an upper bound and must be called so; ten minutes reach it.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{scratch, shell};

/// The tau of the first minimum of the Allan deviation of white noise `n` plus a
/// Gauss-Markov process of `sigma` and correlation time `t_c` (the deviation falls as white
/// noise averages out, then rises as the bias wanders, and falls again far beyond `t_c`), on a
/// fine log grid.
fn floor_tau(n: f64, sigma: f64, t_c: f64) -> f64 {
    let avar = |t: f64| n * n / t + gyrocal::allan::gauss_markov_avar(sigma, t_c, t);
    let taus: Vec<f64> = (0..4000)
        .map(|i| 10f64.powf(-1.0 + i as f64 * 1e-3))
        .collect();
    taus.windows(2)
        .find(|w| avar(w[1]) > avar(w[0]))
        .map(|w| w[0])
        .unwrap()
}

#[test]
fn a_recording_shorter_than_the_allan_floor_is_called_too_short_for_b() {
    let floor = floor_tau(0.005, 0.002, 100.0);
    assert!(
        (20.0..80.0).contains(&floor),
        "the floor sits at tau {floor} s"
    );
    let dir = scratch("noise");
    for (seconds, too_short) in [(10, true), (600, false)] {
        let out = shell(&format!(
            "gyro-sim static --config testdata/sim/paper.toml --duration {seconds} > {d}/rest.csv && gyro-allan --gyro-unit counts {d}/rest.csv > /dev/null",
            d = dir.display()
        ));
        out.success();
        assert_eq!(
            out.stderr
                .contains("too short for the bias instability of gx, gy, gz"),
            too_short,
            "{seconds} s: {}",
            out.stderr
        );
    }
}
