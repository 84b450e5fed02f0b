//! The paper's rate test on the simulator (issue #4): gyro-sim records the Table 1 rates about
//! every axis with testdata/sim/paper.toml, gyro-fitk fits, and the after-calibration errors
//! are compared with the paper's Table 1.

use gyrotest::{scratch, shell};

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
