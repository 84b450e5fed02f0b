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

/// The accelerometer of `testdata/sim/accel-noise.toml`: noise density 1e-4 g/sqrt(Hz) and a
/// bias random walk of 1e-4 g/sqrt(s) on every axis (the file says why).
const ACCEL_N_G: f64 = 1e-4;
const ACCEL_K_G: f64 = 1e-4;

/// The interval gyro-allan gives N and K is 95 % nominal, that of the one Allan point that
/// tells the term best. Over ten seeded recordings (thirty axes) it must hold the truth at
/// least 80 % of the time for each term: forty recordings measured 89 % for N and 93 % for K
/// when it was written; an interval a third too narrow (the fit's own covariance, which
/// takes the overlapping points as independent, held N 68 % of the time) fails.
#[test]
fn accelerometer_noise_density_and_random_walk_are_found_within_their_intervals() {
    let dir = scratch("accel-noise");
    let config = std::fs::read_to_string(gyrotest::testdata("sim/accel-noise.toml")).unwrap();
    let (mut n_in, mut k_in, mut total) = (0, 0, 0);
    for seed in 1..=10 {
        let cfg = dir.join(format!("c{seed}.toml"));
        std::fs::write(
            &cfg,
            config.replace("seed = 1\n", &format!("seed = {seed}\n")),
        )
        .unwrap();
        shell(&format!(
            "gyro-sim static --config {c} --duration 1200 > {d}/rest.csv && gyro-allan --accel --params {d}/p.json --imu-yaml {d}/imu.yaml {d}/rest.csv > {d}/allan.csv",
            c = cfg.display(),
            d = dir.display()
        ))
        .success();
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("p.json")).unwrap()).unwrap();
        for axis in ["ax", "ay", "az"] {
            let a = &report["accel"][axis];
            let within = |key: &str, truth: f64| {
                let i = a[key]
                    .as_array()
                    .unwrap_or_else(|| panic!("{axis} {key}: {a}"));
                let (lo, hi) = (i[0].as_f64().unwrap(), i[1].as_f64().unwrap());
                usize::from(lo <= truth && truth <= hi)
            };
            n_in += within("velocity_random_walk_interval", ACCEL_N_G);
            k_in += within("acceleration_random_walk_interval", ACCEL_K_G);
            total += 1;
        }
    }
    assert!(n_in * 10 >= total * 8, "N held {n_in} of {total}");
    assert!(k_in * 10 >= total * 8, "K held {k_in} of {total}");
    // The curves carry the accelerometer's columns after the gyro's.
    let head = std::fs::read_to_string(dir.join("allan.csv")).unwrap();
    let head = head.lines().next().unwrap();
    assert!(
        head.starts_with("tau,adev_gx,adev_gy,adev_gz,lo_gx,hi_gx")
            && head.contains(",adev_ax,adev_ay,adev_az,lo_ax,hi_ax"),
        "{head}"
    );
}

/// Kalibr's imu.yaml from `--accel`: all four keys, in SI units (the accelerometer's g times
/// 9.80665), read back by a YAML parser that is not the writer.
#[test]
fn imu_yaml_with_the_accelerometer_has_the_four_keys_kalibr_reads() {
    let dir = scratch("accel-yaml");
    shell(&format!(
        "gyro-sim static --config testdata/sim/accel-noise.toml --duration 1200 > {d}/rest.csv && gyro-allan --accel --params {d}/p.json --imu-yaml {d}/imu.yaml {d}/rest.csv > /dev/null",
        d = dir.display()
    ))
    .success();
    let text = std::fs::read_to_string(dir.join("imu.yaml")).unwrap();
    let docs = yaml_rust2::YamlLoader::load_from_str(&text).unwrap();
    let y = &docs[0];
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("p.json")).unwrap()).unwrap();
    let worst = |key: &str| {
        ["ax", "ay", "az"]
            .iter()
            .map(|a| report["accel"][a][key].as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    let num = |key: &str| {
        y[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} in\n{text}"))
    };
    // The gyro's in rad/s from deg/s; the accelerometer's the largest axis, SI.
    assert!(num("gyroscope_noise_density") > 0.0);
    let an = num("accelerometer_noise_density");
    assert!((an - worst("noise_density_m_s2_per_rt_hz")).abs() <= 1e-15 * an);
    // 120,000 samples fix a white noise's density to a few tenths of a per cent; the largest
    // of three axes, and the fit's share of it, stay within 2 %.
    assert!((an / (ACCEL_N_G * 9.80665) - 1.0).abs() < 0.02, "{an}");
    let ak = num("accelerometer_random_walk");
    assert!((ak - worst("random_walk_m_s3_per_rt_hz")).abs() <= 1e-15 * ak);
    assert_eq!(num("update_rate"), 100.0);
}
