//! gyro-cal run as a program: `show` against closed forms of a file's numbers, `diff` on
//! simulated rate tests of one instrument and of two.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{Table, num, run, scratch, shell, testdata};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-cal");

/// The row of `show`'s table for (part, quantity, axis, unit).
fn row<'a>(
    t: &'a Table,
    part: &str,
    quantity: &str,
    axis: &str,
    unit: &str,
) -> &'a csv::StringRecord {
    t.rows
        .iter()
        .find(|r| &r[1] == part && &r[2] == quantity && &r[3] == axis && &r[6] == unit)
        .unwrap_or_else(|| panic!("no {part} {quantity} {axis} {unit}"))
}

/// The paper's eq. (2) file: each reading a closed form of its numbers, worked out here.
#[test]
fn show_reads_scale_misalignment_and_bias_from_the_matrix() {
    let path = testdata("cal/paper-eq2.json");
    let out = run(EXE, &["show", path.to_str().unwrap()], "");
    out.success();
    let t = Table::parse(&out.stdout);
    let m = [
        [0.05628079, 1.0794006e-05, 0.00071179],
        [0.00046929, 0.02025715, 0.00037781],
        [0.00022129, 0.00027298, 0.05610513],
    ];
    let w0 = [-22.67454166, 100.7170000, -44.60041666];
    let axes = ["x", "y", "z"];
    for r in 0..3 {
        assert_eq!(
            num(&row(&t, "gyro", "scale", axes[r], "counts per deg/s")[4]),
            m[r][r]
        );
        for c in (0..3).filter(|&c| c != r) {
            let v = num(&row(
                &t,
                "gyro",
                "misalignment",
                &format!("{}{}", axes[r], axes[c]),
                "mrad",
            )[4]);
            // A ratio times 1000, as here: values of tens of mrad, so 1e-12 is a few ulp.
            assert!((v - m[r][c] / m[r][r] * 1e3).abs() < 1e-12, "{v}");
        }
    }
    // The bias as a rate is M^-1 w_0: Cramer's rule, here.
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    for r in 0..3 {
        let mut a = m;
        for (k, row) in a.iter_mut().enumerate() {
            row[r] = w0[k];
        }
        let want = det(a) / det(m);
        // Cramer's rule against the program's inverse: the matrix's condition number is about
        // 3, so the two differ by a few 1e-15 relative; 1e-9 is room, not a guess.
        let got = num(&row(&t, "gyro", "bias_rate", axes[r], "deg/s")[4]);
        assert!((got - want).abs() < 1e-9 * want.abs(), "{got} vs {want}");
        let h = num(&row(&t, "gyro", "bias_rate", axes[r], "deg/h")[4]);
        assert!((h - want * 3600.0).abs() < 1e-9 * h.abs());
    }
    // Counts have no nominal scale, so no error in ppm of it.
    assert!(!t.rows.iter().any(|r| &r[2] == "scale_error"));
}

/// A simulated rate test's calibration (gyro-sim record, gyro-kalman, gyro-fitk) of an
/// instrument whose bias does not wander (no Gauss-Markov drift, no rate random walk), so that
/// the fit's standard errors cover all that differs between two runs.
fn rate_test(dir: &std::path::Path, seed: u64, scale_x: f64) -> std::path::PathBuf {
    let config = std::fs::read_to_string(testdata("golden/sim-rate-test/sim.toml"))
        .unwrap()
        .replace("seed = 2018", &format!("seed = {seed}"))
        .replace("gm_sigma_dps = 0.002", "gm_sigma_dps = 0.0")
        .replace("rrw_dps_rts = 1e-5", "rrw_dps_rts = 0.0")
        .replace(
            "[0.05628079, 1.0794006e-05, 0.00071179]",
            &format!("[{}, 1.0794006e-05, 0.00071179]", 0.05628079 * scale_x),
        );
    let d = dir.join(format!("run-{seed}-{scale_x}"));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("sim.toml"), config).unwrap();
    let p = d.display();
    let out = shell(&format!(
        "gyro-sim record --config {p}/sim.toml --plan testdata/golden/sim-rate-test/plan.toml --idle-s 2 --out {p} && \
         gyro-kalman --r 1 --events {p}/events.ndjson {p}/raw.csv \
         | gyro-fitk --events {p}/events.ndjson --trim-s 0.2 > {p}/cal.json"
    ));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    d.join("cal.json")
}

#[test]
fn diff_of_two_runs_of_one_instrument_stays_within_its_errors_and_flags_another() {
    let dir = scratch("gyro-cal-diff");
    let (a, b) = (rate_test(&dir, 11, 1.0), rate_test(&dir, 12, 1.0));
    let diff = |x: &std::path::Path, y: &std::path::Path| {
        run(
            EXE,
            &[
                "diff",
                x.to_str().unwrap(),
                y.to_str().unwrap(),
                "--max-z",
                "4",
            ],
            "",
        )
    };
    let out = diff(&a, &b);
    out.success();
    let t = Table::parse(&out.stdout);
    let z: Vec<f64> = t
        .rows
        .iter()
        .filter(|r| !r[7].is_empty())
        .map(|r| num(&r[7]))
        .collect();
    // The 12 fitted parameters, each with its standard error in both files.
    assert_eq!(z.len(), 12, "{}", out.stdout);
    assert!(z.iter().all(|z| z.abs() < 4.0), "{z:?}");
    // Another instrument: x's scale 0.2 % larger (the correction's x row 1.002 times; M's x
    // row smaller by as much). Its x-row elements change far beyond their errors; the rest
    // do not.
    let c = rate_test(&dir, 13, 1.002);
    let out = diff(&a, &c);
    out.fails(1, "matrix[x][x]");
    let t = Table::parse(&out.stdout);
    let z = |name: &str| num(&t.rows.iter().find(|r| &r[1] == name).unwrap()[7]);
    // 0.2 % of M's x scale (17.8 counts per deg/s) is 0.036, some 60 of the two runs'
    // combined errors (6e-4): 20 leaves room for the noise of either fit.
    assert!(z("matrix[x][x]").abs() > 20.0, "{}", z("matrix[x][x]"));
    for other in ["matrix[y][y]", "matrix[z][z]", "bias[y]"] {
        assert!(z(other).abs() < 4.0, "{other}: {}", z(other));
    }
}

#[test]
fn a_part_in_one_file_only_is_named_and_no_error_no_judgement() {
    let (a, b) = (
        testdata("cal/paper-eq2.json"),
        testdata("cal/identity.json"),
    );
    let out = run(EXE, &["diff", a.to_str().unwrap(), b.to_str().unwrap()], "");
    out.success();
    // Neither file states errors: --max-z cannot judge and says so.
    run(
        EXE,
        &[
            "diff",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--max-z",
            "4",
        ],
        "",
    )
    .fails(1, "no change can be judged");
    run(EXE, &["show", "/no/such.json"], "").fails(2, "/no/such.json");
}
