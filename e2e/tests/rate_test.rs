//! The paper's rate test on the simulator: gyro-sim records the Table 1 rates about
//! every axis with testdata/sim/paper.toml, gyro-fitk fits, and the after-calibration errors
//! are compared with the paper's Table 1.

use gyrotest::{scratch, shell, testdata};

#[test]
fn table1_after_calibration_errors_are_below_a_hundredth_of_a_degree_per_second() {
    let dir = scratch("rate-test");
    let d = dir.display();
    let out = shell(&format!(
        "gyro-sim record --config testdata/sim/paper.toml --plan testdata/sim/table1-plan.toml --out {d} && \
         gyro-fitk --events {d}/events.ndjson --trim-s 0.5 --nominal-scale 18.2,50.5,18.2 --nominal-offset=-12,90,-55.8 \
           --report {d}/table1.csv --report-format csv {d}/raw.csv > {d}/cal.json"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let table = std::fs::read_to_string(dir.join("table1.csv")).unwrap();
    let mut rows = 0;
    for line in table.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (axis, input, before_err, after_err): (&str, f64, f64, f64) = (
            f[0],
            f[1].parse().unwrap(),
            f[4].parse().unwrap(),
            f[5].parse().unwrap(),
        );
        // The paper's worst after-calibration Z error is 0.0624 deg/s; ours must stay under
        // 0.01 on every axis. The simulated plateau mean has a noise of about 0.002 deg/s
        // (white 0.005 deg/s/sqrt(Hz) over 9.5 s, plus bias instability), so 0.01 is a 4-5 sigma
        // bound that a wrong model (a transposed M, a lost misalignment) breaks by far.
        assert!(
            after_err.abs() < 0.01,
            "{axis} {input}: after-calibration error {after_err}"
        );
        // Before calibration the datasheet scale leaves errors of Table 1's size (up to ~3).
        assert!(
            before_err.abs() < 3.5,
            "{axis} {input}: before {before_err}"
        );
        rows += 1;
    }
    assert_eq!(rows, 36);
    // The calibration reads back, and applies.
    let apply = shell(&format!(
        "gyro-apply --cal {d}/cal.json {d}/raw.csv | head -3"
    ));
    assert_eq!(apply.code, Some(0), "{}", apply.stderr);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn earth_rate_removal_recovers_the_earth_free_fit() {
    // The same seeded instrument twice, once with Earth's rate (29.5 deg N, the table's axis 2
    // pointing east) and once without, bias instability off so that only Earth's rate differs
    // between the two recordings (the noise draws are the same). Fitted without removal, the
    // biases differ by Earth's rate (as much as 3 standard errors here); with --latitude they
    // must agree within 0.2 of a standard error (what is left: the angles logged at `settled`
    // while the trimmed plateau starts 0.5 s later, and the table's rate ripple).
    let dir = scratch("earth-rate");
    let d = dir.display();
    let base = std::fs::read_to_string(testdata("sim/paper.toml")).unwrap();
    let quiet = base.replace("gm_sigma_dps = 0.002", "gm_sigma_dps = 0.0");
    assert_ne!(quiet, base);
    let no_earth = quiet.replace("earth_rate = true", "earth_rate = false");
    assert_ne!(no_earth, quiet);
    std::fs::write(dir.join("earth.toml"), &quiet).unwrap();
    std::fs::write(dir.join("none.toml"), &no_earth).unwrap();
    let fit = |name: &str, extra: &str| -> serde_json::Value {
        let out = shell(&format!(
            "gyro-fitk --events {d}/{name}/events.ndjson --trim-s 0.5 {extra} {d}/{name}/raw.csv"
        ));
        assert_eq!(out.code, Some(0), "{}", out.stderr);
        serde_json::from_str(&out.stdout).unwrap()
    };
    for name in ["earth", "none"] {
        let out = shell(&format!(
            "gyro-sim record --config {d}/{name}.toml --plan testdata/sim/table1-plan.toml --out {d}/{name}"
        ));
        assert_eq!(out.code, Some(0), "{}", out.stderr);
    }
    let reference = fit("none", "");
    let kept = fit("earth", "");
    let removed = fit("earth", "--latitude 29.5 --table-heading 90");
    let worst = |c: &serde_json::Value| -> f64 {
        (0..3)
            .map(|i| {
                let se = reference["stderr"]["bias"][i].as_f64().unwrap();
                (c["bias"][i].as_f64().unwrap() - reference["bias"][i].as_f64().unwrap()).abs() / se
            })
            .fold(0.0, f64::max)
    };
    assert!(
        worst(&kept) > 2.0,
        "Earth's rate should show without removal: {}",
        worst(&kept)
    );
    assert!(
        worst(&removed) < 0.2,
        "after removal: {} standard errors",
        worst(&removed)
    );
    assert_eq!(removed["earth_rate"]["removed"], true);
    let _ = std::fs::remove_dir_all(dir);
}
