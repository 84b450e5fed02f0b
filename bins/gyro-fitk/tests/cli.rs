//! gyro-fitk run as a program, on small synthetic rate tests.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::run;

const EXE: &str = env!("CARGO_BIN_EXE_gyro-fitk");

/// A rate test from a known model: M = diag(20, 30, 40) with a small misalignment, bias
/// (5, -7, 9); `n` samples a plateau alternating +-1 count of noise so that every plateau has
/// scatter. Each plateau mean is the model exactly.
fn rate_test(axes: &[&str], rates: &[f64], n: usize) -> String {
    let m = [[20.0, 0.1, 0.0], [0.0, 30.0, -0.2], [0.05, 0.0, 40.0]];
    let b = [5.0, -7.0, 9.0];
    let mut s = String::from("t,gx,gy,gz,seg,axis,rate\n");
    let (mut t, mut seg) = (0.0, 0);
    for axis in axes {
        let c = ["x", "y", "z"].iter().position(|a| a == axis).unwrap();
        for &r in rates {
            for k in 0..n {
                let d = if k % 2 == 0 { 1.0 } else { -1.0 };
                let g: Vec<f64> = (0..3).map(|i| m[i][c] * r + b[i] + d).collect();
                s += &format!("{t},{},{},{},{seg},{axis},{r}\n", g[0], g[1], g[2]);
                t += 0.01;
            }
            // a few samples off the plateau, between plateaus
            s += &format!("{t},0,0,0,,,\n");
            t += 0.01;
            seg += 1;
        }
    }
    s
}

#[test]
fn recovers_a_known_model_from_seg_axis_rate_columns() {
    let out = run(
        EXE,
        &[],
        &rate_test(&["x", "y", "z"], &[-100.0, -10.0, 10.0, 100.0], 40),
    );
    out.success();
    let cal: serde_json::Value = serde_json::from_str(&out.stdout).expect("JSON on stdout");
    assert_eq!(cal["kind"], "gyrocal.gyro.v1");
    let m = &cal["matrix"];
    // Exact plateau means: the model to rounding (values of 4,000 counts, 1e-9 relative).
    let want = [[20.0, 0.1, 0.0], [0.0, 30.0, -0.2], [0.05, 0.0, 40.0]];
    for r in 0..3 {
        for c in 0..3 {
            let got = m[r][c].as_f64().unwrap();
            assert!(
                (got - want[r][c]).abs() < 1e-9 * 4000.0,
                "M[{r}][{c}] = {got}"
            );
        }
    }
    assert!((cal["bias"][1].as_f64().unwrap() + 7.0).abs() < 1e-6);
    assert_eq!(cal["plateaus"].as_array().unwrap().len(), 12);
    assert!(cal["stderr"]["matrix"][0][0].is_number());
}

#[test]
fn identifiability_errors_exit_1_and_say_what_is_missing() {
    run(
        EXE,
        &[],
        &rate_test(&["x", "z"], &[-100.0, -10.0, 10.0, 100.0], 40),
    )
    .fails(1, "no plateau turns about body y");
    run(EXE, &[], &rate_test(&["x", "y", "z"], &[50.0], 40))
        .fails(1, "3 plateau(s); the 12-parameter fit needs at least 5");
    run(EXE, &[], &rate_test(&["x", "y", "z"], &[-100.0, 100.0], 10)).fails(
        1,
        "seg 0: 10 samples on this plateau, at least 20 are needed",
    );
    run(
        EXE,
        &["--min-samples", "5"],
        &rate_test(&["x", "y", "z"], &[-100.0, 100.0], 10),
    )
    .success();
    run(EXE, &[], "t,gx,gy,gz\n0,1,2,3\n").fails(1, "column \"seg\": not in the input; give the plateau columns seg, axis, rate or --events FILE");
    run(EXE, &[], "t,gx,gy,gz,seg,axis,rate\n0,1,2,3,,,\n").fails(1, "no samples on any plateau");
    run(EXE, &[], "t,gx,gy,gz,seg,axis,rate\n0,1,2,3,0,w,10\n")
        .fails(1, "<stdin>:2: column \"axis\": not x, y or z: \"w\"");
}

#[test]
fn trim_drops_the_start_of_each_plateau() {
    // 40 samples 10 ms apart; trimming 0.3 s leaves 10 per plateau, too few by default.
    run(
        EXE,
        &["--trim-s", "0.3"],
        &rate_test(&["x", "y", "z"], &[-100.0, 100.0], 40),
    )
    .fails(1, "10 samples on this plateau");
}

#[test]
fn report_formats_and_plot() {
    let dir = gyrotest::scratch("fitk-report");
    let input = rate_test(&["x", "y", "z"], &[-100.0, -10.0, 10.0, 100.0], 40);
    for (fmt, want) in [
        ("md", "## Table 1, z axis (deg/s)"),
        (
            "csv",
            "axis,input_dps,before_dps,after_dps,before_error_dps,after_error_dps\nx,-100,",
        ),
        ("json", "\"table1\""),
    ] {
        let path = dir.join(format!("report.{fmt}"));
        let svg = dir.join("errors.svg");
        let out = run(
            EXE,
            &[
                "--report",
                path.to_str().unwrap(),
                "--report-format",
                fmt,
                "--plot",
                svg.to_str().unwrap(),
                "--nominal-scale",
                "20,30,40",
            ],
            &input,
        );
        out.success();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(want), "{fmt}: {text}");
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(
            svg_text.starts_with("<svg") && svg_text.contains("After calibration"),
            "an SVG with both panels"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Degenerate rate tests and impossible event logs end with exit 1 and a message
/// that names the axis or the line; usage errors are exit 2 with the program's name.
#[test]
fn degenerate_rate_tests_and_logs_are_refused() {
    let good = rate_test(&["x", "y", "z"], &[-100.0, -10.0, 10.0, 100.0], 40);
    // A dead sensor axis x: every sample 0 (the fit once spun for ever in the SVD here).
    let dead: String = good
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                return format!("{l}\n");
            }
            let mut f: Vec<&str> = l.split(',').collect();
            f[1] = "0";
            f.join(",") + "\n"
        })
        .collect();
    run(EXE, &[], &dead).fails(
        1,
        "sensor axis x does not respond: constant (0) on every plateau",
    );
    // A wild value on a plateau is named at its line and column, with exit 1.
    let mut lines: Vec<String> = good.lines().map(String::from).collect();
    let mut f: Vec<String> = lines[30].split(',').map(String::from).collect();
    f[2] = "1e300".into();
    lines[30] = f.join(",");
    let wild = lines.join("\n") + "\n";
    run(EXE, &[], &wild).fails(1, "<stdin>:31: column \"gy\": 1e300 is too large");
    // Usage: ranges are checked by the flag's parser, named by clap under our prefix.
    run(EXE, &["--trim-s=-1"], &good)
        .fails(2, "gyro-fitk: invalid value '-1' for '--trim-s <SECONDS>'");
    run(EXE, &["--min-samples", "0"], &good).fails(2, "must be a whole number >= 1");
    gyrotest::check_usage_errors(EXE, &[]);
}

#[test]
fn event_logs_no_run_could_write_are_refused() {
    let dir = gyrotest::scratch("fitk-events");
    let raw = dir.join("raw.csv");
    let mut csv = String::from("t,gx,gy,gz\n");
    for k in 0..400 {
        csv += &format!("{},{},2,3\n", k as f64 * 0.01, k % 2);
    }
    std::fs::write(&raw, csv).unwrap();
    let settled = |t: f64, seg: u32| {
        format!("{{\"t\":{t},\"event\":\"settled\",\"seg\":{seg},\"axis\":\"z\",\"rate\":10.0}}")
    };
    let end = |t: f64, seg: u32| {
        format!("{{\"t\":{t},\"event\":\"dwell_end\",\"seg\":{seg},\"axis\":\"z\",\"rate\":10.0}}")
    };
    for (log, want) in [
        (
            vec![settled(0.0, 0), settled(1.0, 1), end(2.0, 0), end(3.0, 1)],
            "events.ndjson:2: seg 1 settles while seg 0 (settled on line 1) has not ended",
        ),
        (
            vec![settled(0.0, 0), end(1.0, 0), settled(1.5, 1)],
            "events.ndjson:3: seg 1 settles here and has no dwell_end",
        ),
    ] {
        let ev = dir.join("events.ndjson");
        std::fs::write(&ev, log.join("\n") + "\n").unwrap();
        run(
            EXE,
            &["--events", ev.to_str().unwrap(), raw.to_str().unwrap()],
            "",
        )
        .fails(1, want);
    }
    // Records that go back in time against an event log.
    let ev = dir.join("events.ndjson");
    std::fs::write(&ev, [settled(0.0, 0), end(3.0, 0)].join("\n") + "\n").unwrap();
    let back = "t,gx,gy,gz\n0,1,2,3\n0.5,1,2,3\n0.25,1,2,3\n";
    run(EXE, &["--events", ev.to_str().unwrap()], back)
        .fails(1, "<stdin>:4: column \"t\": time goes back (0.5 then 0.25)");
    let _ = std::fs::remove_dir_all(dir);
}
