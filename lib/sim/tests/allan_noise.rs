//! gyrocal's Allan noise parameters read off simulated static gyros whose N, B and K are known.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]
use gyrocal::allan::*;
use gyrocal_sim::{Instrument, SimConfig};
use nalgebra::{Rotation3, Vector3};

fn config(seed: u64, hz: f64, n: f64, gm: f64, gm_tau: f64, k: f64) -> SimConfig {
    SimConfig::from_toml_str(
        &format!(
            "seed = {seed}\nrate_hz = {hz}\n[gyro]\nmatrix = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\nbias_counts = [0.0, 0.0, 0.0]\n\
             white_dps_rthz = {n}\ngm_sigma_dps = {gm}\ngm_tau_s = {gm_tau}\nrrw_dps_rts = {k}\nquantise = false\nrange_counts = 1e9\n"
        ),
        "sim",
    )
    .unwrap()
}

#[test]
fn n_b_and_k_are_recovered_from_simulated_static_gyros() {
    // 24 h at 10 Hz (864,000 samples) of white rate noise N = 0.002 deg/s/sqrt(Hz), a
    // Gauss-Markov bias (sigma 0.0005 deg/s, 30 s) and a rate random walk K = 1e-3
    // deg/s/sqrt(s), on three axes and three seeds. The relative standard error of one
    // Allan point is about 1/sqrt(2 edf), and edf is about 1.5 T/tau for the white and
    // random-walk parts. N rests on taus under 2 s (edf above 60,000: 0.3 % a point); K on
    // taus from 10 s, where the random walk dominates, up to T/10 (edf 13,000 down to 15),
    // whose weighted fit comes to about 1 %; so 5 % is three to five of those errors. B is
    // the minimum of the curve near tau = 3 s (edf ~ 40,000, 0.4 % a point), biased a little
    // low by taking a minimum of noisy points; 15 % is the bound and far above it.
    // B's truth is the same definition applied to the model's own curve: the minimum over
    // tau of sqrt(N^2/tau + GM(tau) + K^2 tau/3), over 0.664.
    let (hz, n, gm, gm_tau, k) = (10.0, 0.002, 0.0005, 30.0, 1e-3);
    let hours = 24.0;
    let samples = (hours * 3600.0 * hz) as usize;
    let truth_curve =
        |tau: f64| (n * n / tau + gauss_markov_avar(gm, gm_tau, tau) + k * k * tau / 3.0).sqrt();
    let b_true = (0..4000)
        .map(|i| truth_curve(10f64.powf(-1.0 + i as f64 * 0.001)))
        .fold(f64::INFINITY, f64::min)
        / FLICKER_FLOOR;
    for seed in [1, 2, 3] {
        let cfg = config(seed, hz, n, gm, gm_tau, k);
        let mut inst = Instrument::new(&cfg).unwrap();
        let mut y: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(samples));
        for _ in 0..samples {
            let s = inst.sample(Vector3::zeros(), &Rotation3::identity(), 1.0 / hz);
            for (axis, v) in y.iter_mut().zip(s.gyro) {
                axis.push(v);
            }
        }
        for (a, ya) in y.iter().enumerate() {
            let x = phase_from_rates(ya, 1.0 / hz);
            let pts = curve(&x, 1.0 / hz, &factors(x.len(), Grid::PerDecade(8)), true);
            let p = noise_params(&pts).unwrap();
            let (ne, ke) = (p.n.unwrap(), p.k.unwrap());
            assert!(
                (ne / n - 1.0).abs() < 0.05,
                "seed {seed} axis {a}: N {ne} vs {n}"
            );
            assert!(
                (ke / k - 1.0).abs() < 0.05,
                "seed {seed} axis {a}: K {ke} vs {k}"
            );
            assert!(
                (p.b / b_true - 1.0).abs() < 0.15,
                "seed {seed} axis {a}: B {} vs {b_true}",
                p.b
            );
        }
    }
}
