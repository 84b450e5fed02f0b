//! gyro-magfit run as a program.

use gyrotest::{check_bad_inputs_whole_as, check_usage_errors, run, testdata};
use serde_json::Value;

const EXE: &str = env!("CARGO_BIN_EXE_gyro-magfit");

/// MATLAB's `ellipsoid(xc, yc, zc, xr, yr, zr, n)` points as records `t mx my mz`.
fn matlab_ellipsoid(c: [f64; 3], r: [f64; 3], n: usize) -> String {
    let pi = std::f64::consts::PI;
    let mut s = String::from("t,mx,my,mz\n");
    let mut k = 0;
    for i in 0..=n {
        let phi = (-(n as f64) + 2.0 * i as f64) / n as f64 * pi / 2.0;
        for j in 0..=n {
            let theta = (-(n as f64) + 2.0 * j as f64) / n as f64 * pi;
            s += &format!(
                "{},{},{},{}\n",
                k as f64 * 0.01,
                c[0] + r[0] * phi.cos() * theta.cos(),
                c[1] + r[1] * phi.cos() * theta.sin(),
                c[2] + r[2] * phi.sin()
            );
            k += 1;
        }
    }
    s
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).expect("JSON on stdout")
}

fn num(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

#[test]
fn matlab_documented_example_through_the_program() {
    // MATLAB's magcal documentation: offset (-50, 20, 100), correction diag(1.035744,
    // 1.553616, 0.621447) (the file holds its inverse, S), field 30000^(1/3); to 1e-6.
    let out = run(
        EXE,
        &[],
        &matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20),
    );
    out.success();
    let v = json(&out.stdout);
    assert_eq!(v["kind"], "gyrocal.mag.v1");
    let bias: Vec<f64> = v["mag"]["bias"]
        .as_array()
        .unwrap()
        .iter()
        .map(num)
        .collect();
    for (b, want) in bias.iter().zip([-50.0, 20.0, 100.0]) {
        assert!((b - want).abs() < 1e-6, "bias {bias:?}");
    }
    let want = [1.035744, 1.553616, 0.621447];
    for (r, w) in want.iter().enumerate() {
        let s = num(&v["mag"]["matrix"][r][r]);
        assert!((1.0 / s - w).abs() < 1e-6, "S[{r}][{r}] = {s}");
        assert!((num(&v["mag_fit"]["correction"][r][r]) - w).abs() < 1e-6);
    }
    assert!((num(&v["mag"]["field"]) - 30000f64.cbrt()).abs() < 1e-6);
    assert_eq!(v["mag_fit"]["fit"], "diag");
    assert!(
        v["mag_fit"]["why"]
            .as_str()
            .unwrap()
            .contains("diag chosen")
    );
    assert_eq!(num(&v["mag_fit"]["coverage"]), 1.0);
    assert_eq!(num(&v["mag_fit"]["samples"]), 441.0);
}

#[test]
fn with_cal_every_other_part_is_kept() {
    let input = matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20);
    let gyro = testdata("cal/paper-eq2.json").display().to_string();
    let out = run(EXE, &["--cal", &gyro, "--fit", "sym"], &input);
    out.success();
    let v = json(&out.stdout);
    let before: Value =
        serde_json::from_str(&std::fs::read_to_string(testdata("cal/paper-eq2.json")).unwrap())
            .unwrap();
    assert_eq!(v["kind"], "gyrocal.gyro.v1");
    for key in ["matrix", "bias", "input_unit", "output_unit"] {
        assert_eq!(v[key], before[key], "{key} kept");
    }
    assert_eq!(v["mag_fit"]["fit"], "sym");
    // A magnetometer file given again: its part is replaced.
    let dir = gyrotest::scratch("magfit-recal");
    let mag = dir.join("mag.json");
    std::fs::write(&mag, &out.stdout).unwrap();
    let again = run(
        EXE,
        &["--cal", mag.to_str().unwrap(), "--fit", "eye"],
        &input,
    );
    again.success();
    let w = json(&again.stdout);
    assert_eq!(w["mag_fit"]["fit"], "eye");
    assert_eq!(w["matrix"], before["matrix"], "the gyro part is still kept");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn refusals_name_what_to_do_and_write_nothing() {
    let ellipsoid = matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20);
    let few: String = ellipsoid
        .lines()
        .take(11)
        .map(|l| format!("{l}\n"))
        .collect();
    let out = run(EXE, &[], &few);
    out.fails(1, "<stdin>: 10 samples: a fit needs at least 30");
    assert!(out.stdout.is_empty());
    // A turn about z only.
    let mut circle = String::from("t,mx,my,mz\n");
    for k in 0..200 {
        let a = k as f64 * 0.0314;
        // mz with a little noise, as a working axis has.
        circle += &format!(
            "{},{},{},{}\n",
            k as f64 * 0.01,
            20.0 * a.cos() + 3.0,
            20.0 * a.sin(),
            -40.0 + 0.01 * ((k * 7919) % 13) as f64 / 13.0
        );
    }
    let out = run(EXE, &["--fit", "eye"], &circle);
    out.fails(
        1,
        "a turn about one axis only determines no sphere or ellipsoid",
    );
    assert!(out.stdout.is_empty());
    run(EXE, &[], "t,gx,gy,gz\n0,1,2,3\n").fails(1, "column \"mx\": not in the input");
    run(EXE, &["--fit", "round"], &ellipsoid).fails(2, "invalid value 'round'");
    run(EXE, &["--cal", "/nonexistent/cal.json"], &ellipsoid).fails(2, "/nonexistent/cal.json");
    let bad = testdata("cal/bad-json.json").display().to_string();
    run(EXE, &["--cal", &bad], &ellipsoid).fails(2, "not valid JSON");
}

#[test]
fn bad_inputs_stop_with_line_and_column() {
    check_bad_inputs_whole_as(EXE, &[], ["mx", "my", "mz"]);
    check_usage_errors(EXE, &[]);
}

#[test]
fn plot_draws_six_panels_and_leaves_the_file_unchanged() {
    let input = matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20);
    let dir = gyrotest::scratch("magfit-plot");
    let svg = dir.join("mag.svg");
    let with = run(EXE, &["--plot", svg.to_str().unwrap()], &input);
    with.success();
    let without = run(EXE, &[], &input);
    assert_eq!(
        with.stdout, without.stdout,
        "the plot changes nothing on stdout"
    );
    let text = std::fs::read_to_string(&svg).expect("the figure");
    assert!(text.starts_with("<svg"), "an SVG");
    // Three projections before (the fitted ellipse) and after (the field's circle).
    assert_eq!(text.matches("raw, with the fitted ellipse").count(), 3);
    assert_eq!(
        text.matches("corrected, with the circle of the field")
            .count(),
        3
    );
    assert!(
        text.matches("<polyline").count() >= 6,
        "an outline in every panel"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_real_recording_that_turns_little_about_two_axes_gets_a_sphere() {
    // x-io's hand-held recording (testdata/fusion/) turns mostly about its z axis: its field
    // covers 35 % of the sphere's cells. A symmetric fit is not an ellipsoid there, a diagonal
    // one is not determined (its z offset would be known to tens of uT), so `auto` falls back
    // on the sphere, and says why; the refusals advise only the sphere.
    let file = testdata("fusion/sensor_data.csv").display().to_string();
    let out = run(EXE, &["--fit", "sym", &file], "");
    out.fails(
        1,
        "the sym fit is not an ellipsoid (its matrix is not positive definite)",
    );
    // Only the fit these samples determine is advised.
    assert!(
        out.stderr.contains("or ask for a simpler fit (--fit eye)"),
        "{}",
        out.stderr
    );
    assert!(out.stdout.is_empty());
    run(EXE, &["--fit", "diag", &file], "")
        .fails(1, "the samples do not determine a diag fit")
        .fails(1, "or ask for a simpler fit (--fit eye)");
    let out = run(EXE, &[&file], "");
    out.success();
    let v = json(&out.stdout);
    assert_eq!(v["mag_fit"]["fit"], "eye");
    let why = v["mag_fit"]["why"].as_str().unwrap();
    assert!(
        why.contains("diag refused") && why.contains("sym refused"),
        "{why}"
    );
    assert_eq!(num(&v["mag_fit"]["coverage"]), 0.35);
}
