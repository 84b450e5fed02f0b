//! The bias against temperature, fitted on a warming ramp and applied by gyro-apply
//! on a cooling ramp of the same instrument (testdata/sim/thermal.toml: -10 to 50 deg C and
//! back, two hours each way, a cubic bias, the temperature in 0.125 deg C steps), and the same
//! correction through PX4's parameters and PX4's formula, written here from its documentation.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]
// Axis and sample loops index several arrays at once; indices read clearer than zips here.
#![allow(clippy::needless_range_loop)]

use gyrotest::{scratch, shell};

struct Rows {
    temp: Vec<f64>,
    gyro: Vec<[f64; 3]>,
    accel: Vec<[f64; 3]>,
}

fn read(path: &std::path::Path) -> Rows {
    let mut rdr = csv::Reader::from_path(path).unwrap();
    let h = rdr.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (g, temp) = ([col("gx"), col("gy"), col("gz")], col("temp"));
    let a = [col("ax"), col("ay"), col("az")];
    let mut rows = Rows {
        temp: Vec::new(),
        gyro: Vec::new(),
        accel: Vec::new(),
    };
    for rec in rdr.records() {
        let rec = rec.unwrap();
        rows.temp.push(rec[temp].parse().unwrap());
        rows.gyro.push(g.map(|i| rec[i].parse().unwrap()));
        rows.accel.push(a.map(|i| rec[i].parse().unwrap()));
    }
    rows
}

/// For each 10 s window (1,000 samples at 100 Hz) and axis: |mean| over the mean's standard
/// deviation (the window's own scatter over sqrt(n)).
fn window_z(gyro: &[[f64; 3]], offset: impl Fn(usize) -> [f64; 3]) -> Vec<f64> {
    let mut z = Vec::new();
    for start in (0..gyro.len() - 999).step_by(1000) {
        for axis in 0..3 {
            let v: Vec<f64> = (start..start + 1000)
                .map(|i| gyro[i][axis] - offset(i)[axis])
                .collect();
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            z.push(mean.abs() / (sd / n.sqrt()));
        }
    }
    z
}

#[test]
fn a_warming_fit_corrects_a_cooling_ramp_and_px4_agrees() {
    let dir = scratch("thermal-ramps");
    let d = dir.display();
    let config = std::fs::read_to_string(gyrotest::testdata("sim/thermal.toml")).unwrap();
    let cooling = config
        .replace("mean_c = -10.0", "mean_c = 50.0")
        .replace("drift_c_per_h = 30.0", "drift_c_per_h = -30.0")
        .replace("seed = 1601", "seed = 1602");
    std::fs::write(dir.join("cooling.toml"), cooling).unwrap();
    let out = shell(&format!(
        "gyro-sim static --config testdata/sim/thermal.toml --duration 7200 > {d}/warm.csv && \
         gyro-sim static --config {d}/cooling.toml --duration 7200 > {d}/cool.csv && \
         gyro-fitk thermal --px4-params {d}/px4.txt {d}/warm.csv > {d}/cal.json && \
         gyro-apply --cal {d}/cal.json {d}/cool.csv > {d}/corrected.csv"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);

    // Every 10 s mean of the corrected rates within 4.5 of its standard deviations of zero
    // (the instrument is at rest and the simulator adds no Earth rate): the figure,
    // over 720 windows and three axes; the calibration's own error (about 1e-4 deg/s) is a
    // fifteenth of a window mean's deviation (0.0016 deg/s).
    let corrected = read(&dir.join("corrected.csv"));
    let z = window_z(&corrected.gyro, |_| [0.0; 3]);
    let worst = z.iter().copied().fold(0.0, f64::max);
    assert!(
        worst < 4.5,
        "a corrected 10 s mean is {worst} deviations from zero"
    );

    // Uncorrected, and with the bias at the reference temperature only: far off, nearly
    // everywhere (the bias moves by 0.1 to 0.2 deg/s over the range).
    let raw = read(&dir.join("cool.csv"));
    let cal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cal.json")).unwrap()).unwrap();
    let b: Vec<f64> = (0..3).map(|k| cal["bias"][k].as_f64().unwrap()).collect();
    let off = |z: &[f64]| z.iter().filter(|&&v| v > 4.5).count() as f64 / z.len() as f64;
    let z_raw = window_z(&raw.gyro, |_| [0.0; 3]);
    let z_const = window_z(&raw.gyro, |_| [b[0], b[1], b[2]]);
    assert!(off(&z_raw) > 0.95, "raw: {} of the means off", off(&z_raw));
    assert!(
        off(&z_const) > 0.5,
        "constant bias: {} of the means off",
        off(&z_const)
    );
    eprintln!(
        "corrected: worst {worst:.2} deviations; raw {:.0} %, constant bias {:.0} % of the means beyond 4.5",
        100.0 * off(&z_raw),
        100.0 * off(&z_const)
    );

    // PX4: offset = X0 + X1 dT + X2 dT^2 + X3 dT^3, dT = clamp(T, TMIN, TMAX) - TREF, in
    // rad/s, subtracted from the gyro's rad/s. The file's values are written in full
    // (shortest round-trip), so the two corrections agree to rounding: 1e-6 deg/s is the
    // issue's figure.
    let text = std::fs::read_to_string(dir.join("px4.txt")).unwrap();
    let param = |name: &str| -> f64 {
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("param set {name} ")))
            .unwrap_or_else(|| panic!("{name} missing:\n{text}"))
            .trim()
            .parse()
            .unwrap()
    };
    assert_eq!(param("TC_G_ENABLE"), 1.0);
    let (tref, tmin, tmax) = (
        param("TC_G0_TREF"),
        param("TC_G0_TMIN"),
        param("TC_G0_TMAX"),
    );
    let x: Vec<[f64; 3]> = (0..4)
        .map(|k| [0, 1, 2].map(|a| param(&format!("TC_G0_X{k}_{a}"))))
        .collect();
    let mut largest = 0.0f64;
    for i in 0..raw.gyro.len() {
        let dt = raw.temp[i].clamp(tmin, tmax) - tref;
        for a in 0..3 {
            let offset = x[0][a] + x[1][a] * dt + x[2][a] * dt * dt + x[3][a] * dt * dt * dt;
            let px4 = (raw.gyro[i][a].to_radians() - offset).to_degrees();
            largest = largest.max((px4 - corrected.gyro[i][a]).abs());
        }
    }
    assert!(
        largest < 1e-6,
        "PX4's correction differs by {largest} deg/s"
    );

    // The accelerometer's drift (a cubic of a few milli-g in the simulator): the warming
    // fit takes it off the cooling ramp, so that every 10 s mean of the corrected specific
    // force, less its median (gravity and the bias at the reference), is within 4.5 of its
    // deviations; uncorrected, most are far off.
    let median = |v: &[[f64; 3]], a: usize| {
        let mut x: Vec<f64> = v.iter().map(|r| r[a]).collect();
        x.sort_by(f64::total_cmp);
        x[x.len() / 2]
    };
    let m_corr = [0, 1, 2].map(|a| median(&corrected.accel, a));
    let m_raw = [0, 1, 2].map(|a| median(&raw.accel, a));
    let z_acc = window_z(&corrected.accel, |_| m_corr);
    let z_acc_raw = window_z(&raw.accel, |_| m_raw);
    let worst_acc = z_acc.iter().copied().fold(0.0, f64::max);
    assert!(
        worst_acc < 4.5,
        "a corrected accelerometer mean is {worst_acc} deviations off"
    );
    assert!(
        off(&z_acc_raw) > 0.8,
        "raw accelerometer: {} of the means off",
        off(&z_acc_raw)
    );

    // PX4's accelerometer correction, `data - thermal_offset` in m/s^2 with the TC_A0
    // polynomial, is gyro-apply's (X0 is 0: PX4's own calibration keeps the bias at TREF).
    let (tref, tmin, tmax) = (
        param("TC_A0_TREF"),
        param("TC_A0_TMIN"),
        param("TC_A0_TMAX"),
    );
    let x: Vec<[f64; 3]> = (0..4)
        .map(|k| [0, 1, 2].map(|a| param(&format!("TC_A0_X{k}_{a}"))))
        .collect();
    assert_eq!(param("TC_A_ENABLE"), 1.0);
    let g = 9.80665;
    let mut largest = 0.0f64;
    for i in 0..raw.accel.len() {
        let dt = raw.temp[i].clamp(tmin, tmax) - tref;
        for a in 0..3 {
            let offset = x[0][a] + x[1][a] * dt + x[2][a] * dt * dt + x[3][a] * dt * dt * dt;
            let px4 = raw.accel[i][a] * g - offset;
            largest = largest.max((px4 - corrected.accel[i][a] * g).abs());
        }
    }
    // 1e-9 m/s^2: rounding of the shortest-form numbers on both sides, nothing else.
    assert!(
        largest < 1e-9,
        "PX4's accelerometer correction differs by {largest} m/s^2"
    );
}
