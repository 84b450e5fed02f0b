//! gyro-allan run as a program.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{run, scratch, testdata};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-allan");

/// PHASE.DAT (Stable32's example file, phase data, tau0 = 1) as a recording with the three
/// axes equal.
fn phase_dat_csv(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(testdata("allan/PHASE.DAT")).unwrap();
    let mut csv = String::from("t,gx,gy,gz\n");
    for (i, v) in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .enumerate()
    {
        let v = v.trim();
        csv += &format!("{i},{v},{v},{v}\n");
    }
    let path = dir.join("phase.csv");
    std::fs::write(&path, csv).unwrap();
    path
}

#[test]
fn phase_input_reproduces_stable32_through_the_program() {
    // The published overlapping ADEV of PHASE.DAT (Stable32 1.60, 5 digits): the program's
    // table, from a file (polars) and from stdin (record reader), must print the same values.
    let dir = scratch("allan-phase");
    let path = phase_dat_csv(&dir);
    let want = [
        (1.0, 2.9223e-01),
        (2.0, 2.0102e-01),
        (4.0, 1.4479e-01),
        (8.0, 1.0570e-01),
        (16.0, 6.1915e-02),
        (32.0, 4.8082e-02),
        (64.0, 3.6237e-02),
        (128.0, 2.7674e-02),
    ];
    let stdin = std::fs::read_to_string(&path).unwrap();
    for out in [
        run(EXE, &["--phase", path.to_str().unwrap()], ""),
        run(EXE, &["--phase"], &stdin),
    ] {
        out.success();
        let lines = out.lines();
        assert_eq!(
            lines[0],
            "tau,adev_gx,adev_gy,adev_gz,lo_gx,hi_gx,lo_gy,hi_gy,lo_gz,hi_gz"
        );
        // Stable32's table stops at tau = 128; ours goes on to the longest tau possible.
        assert!(lines.len() > want.len());
        for (line, (tau, sigma)) in lines[1..].iter().zip(want) {
            let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            assert_eq!(f[0], tau);
            for v in &f[1..=3] {
                assert!((v / sigma - 1.0).abs() < 5e-5, "tau {tau}: {v} vs {sigma}");
            }
            assert!(
                f[4] < f[1] && f[1] < f[5],
                "the interval holds the estimate"
            );
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn parameters_and_imu_yaml_are_written() {
    let dir = scratch("allan-params");
    // White noise only (sigma 0.1 per sample at 100 Hz: N = 0.1 / sqrt(100) = 0.01 /sqrt(Hz)),
    // from a fixed sequence; the N estimate must be near it (within 10 %: 2,000 samples).
    let mut csv = String::from("t,gx,gy,gz\n");
    let mut state: u64 = 42;
    let mut normal = || {
        // Box-Muller on a 64-bit LCG: enough for a smoke test of the output files.
        let mut u = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    for i in 0..2000 {
        csv += &format!(
            "{},{},{},{}\n",
            i as f64 * 0.01,
            0.1 * normal(),
            0.1 * normal(),
            0.1 * normal()
        );
    }
    let (params, yaml, svg) = (
        dir.join("noise.json"),
        dir.join("imu.yaml"),
        dir.join("allan.svg"),
    );
    let out = run(
        EXE,
        &[
            "--params",
            params.to_str().unwrap(),
            "--imu-yaml",
            yaml.to_str().unwrap(),
            "--plot",
            svg.to_str().unwrap(),
        ],
        &csv,
    );
    out.success();
    assert!(
        out.stderr.contains("for gyro-kalman: --r "),
        "{}",
        out.stderr
    );
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&params).unwrap()).unwrap();
    assert_eq!(p["kind"], "gyrocal.noise.v1");
    assert_eq!(p["unit"], "deg/s");
    let n = p["axes"]["gx"]["angle_random_walk_per_rt_hz"]
        .as_f64()
        .unwrap();
    assert!((n / 0.01 - 1.0).abs() < 0.1, "N {n}");
    assert!(
        p["axes"]["gx"]["angle_random_walk_deg_per_rt_h"]
            .as_f64()
            .unwrap()
            > 0.5
    );
    let y = std::fs::read_to_string(&yaml).unwrap();
    assert!(
        y.contains("gyroscope_noise_density: ") && y.contains("update_rate: 100"),
        "{y}"
    );
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_bad_value_in_a_file_names_its_line_and_column() {
    let dir = scratch("allan-bad");
    let path = dir.join("bad.csv");
    std::fs::write(&path, "t,gx,gy,gz\n0,1,2,3\n1,1,x,3\n2,1,2,3\n").unwrap();
    run(EXE, &[path.to_str().unwrap()], "")
        .fails(1, "bad.csv:3: column \"gy\": not a number: \"x\"");
    run(EXE, &["--tau0", "1"], "t,gx,gy,gz\n0,1,2,3\n").fails(1, "too few for an Allan deviation");
    run(EXE, &[], "t,gx,gy,gz\n0,1,2,3\n").fails(1, "cannot find the sampling interval");
    let _ = std::fs::remove_dir_all(dir);
}

/// A dead or degenerate axis is refused with its name, from a file (polars) and
/// from stdin alike; a file that breaks the CSV rules gets the same error either way.
#[test]
fn degenerate_axes_and_broken_files_are_refused_alike() {
    let dir = scratch("allan-degenerate");
    let samples = |gx: &dyn Fn(usize) -> String| {
        let mut s = String::from("t,gx,gy,gz\n");
        for i in 0..2000 {
            s += &format!(
                "{},{},{},{}\n",
                i as f64 * 0.01,
                gx(i),
                (i * 7919) % 11,
                (i * 104729) % 5
            );
        }
        s
    };
    let both = |text: &str, code: i32, needle: &str| {
        let path = dir.join("in.csv");
        std::fs::write(&path, text).unwrap();
        let from_file = run(EXE, &[path.to_str().unwrap()], "");
        let from_stdin = run(EXE, &[], text);
        let file_stderr = from_file.stderr.replace(path.to_str().unwrap(), "<stdin>");
        for (out, stderr) in [
            (&from_file, &file_stderr),
            (&from_stdin, &from_stdin.stderr),
        ] {
            assert_eq!(out.code, Some(code), "{stderr}");
            assert!(stderr.contains(needle), "{stderr:?} lacks {needle:?}");
            assert!(!stderr.contains("panicked"), "{stderr}");
        }
        // The same message but for the input's name: one set of rules either way.
        assert_eq!(file_stderr, from_stdin.stderr);
    };
    // Dead (all zero), stuck, and quantised to rare single counts (which once met a zero
    // deviation inside the fit and panicked in the SVD).
    both(
        &samples(&|_| "0".into()),
        1,
        "axis gx: is constant (0 in every sample)",
    );
    both(
        &samples(&|_| "-17".into()),
        1,
        "axis gx: is constant (-17 in every sample)",
    );
    both(
        &samples(&|i| if i % 997 == 3 { "1".into() } else { "0".into() }),
        0,
        "",
    );
    both(
        &samples(&|i| format!("{}", 1e300 * (i % 2) as f64)),
        1,
        "axis gx: holds values up to 1e300",
    );
    // Broken CSV: a column twice, a ragged row, an unterminated quote (which swallowed all
    // but 5 of 2000 samples without a word).
    let good = samples(&|i| format!("{}", i % 3));
    both(
        &good.replacen("t,gx,gy,gz", "t,gx,gx,gz", 1),
        1,
        "<stdin>:1: column \"gx\" appears twice in the header",
    );
    let mut ragged: Vec<&str> = good.lines().collect();
    ragged[700] = "7.0,1,2";
    both(
        &(ragged.join("\n") + "\n"),
        1,
        "<stdin>:701: row has 3 field(s), the header has 4",
    );
    let mut quote: Vec<String> = good.lines().map(String::from).collect();
    quote[6] = quote[6].replacen(',', ",\"", 1);
    both(
        &(quote.join("\n") + "\n"),
        1,
        "<stdin>:7: a quoted field starts here and is never closed",
    );
    let _ = std::fs::remove_dir_all(dir);
    gyrotest::check_usage_errors(EXE, &[]);
    gyrotest::check_bad_inputs_whole(EXE, &["--tau0", "0.01"]);
}
