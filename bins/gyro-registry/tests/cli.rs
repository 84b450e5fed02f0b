//! gyro-registry against what a lab would check by hand and with SQLite alone.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use gyrotest::{Table, num, run, scratch};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-registry");

/// Three calibrations of one instrument, diagonal (so that each axis's bias rate is simply
/// `w_0 / M`): scale factors in counts per deg/s and biases in counts.
const RUNS: [([f64; 3], [f64; 3]); 3] = [
    ([18.2, 50.5, 18.3], [-12.0, 90.0, -55.8]),
    ([18.21, 50.49, 18.3], [-11.9, 90.3, -55.7]),
    ([18.195, 50.52, 18.31], [-12.2, 89.8, -55.9]),
];

fn cal_text(scale: [f64; 3], bias: [f64; 3]) -> String {
    format!(
        r#"{{"kind": "gyrocal.gyro.v1", "matrix": [[{}, 0, 0], [0, {}, 0], [0, 0, {}]], "bias": [{}, {}, {}],
"input_unit": "counts", "output_unit": "deg/s",
"stderr": {{"matrix": [[0.001, 0, 0], [0, 0.002, 0], [0, 0, 0.001]], "bias": [0.01, 0.02, 0.01]}}}}"#,
        scale[0], scale[1], scale[2], bias[0], bias[1], bias[2]
    )
}

/// A registry with the three runs, dated a month apart, the second with a certificate.
fn registry(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch(name);
    let db = dir.join("lab.db");
    for (i, (s, b)) in RUNS.iter().enumerate() {
        let cal = dir.join(format!("cal{i}.json"));
        std::fs::write(&cal, cal_text(*s, *b)).unwrap();
        let date = format!("2026-{:02}-01", 10 + i);
        let mut args = vec![
            "--db",
            db.to_str().unwrap(),
            "add",
            cal.to_str().unwrap(),
            "--instrument",
            "SN-0042",
            "--date",
            &date,
        ];
        let cert = dir.join("certificate.html");
        if i == 1 {
            std::fs::write(&cert, "<html><body>certificate 2026-0042</body></html>").unwrap();
            args.extend([
                "--certificate",
                cert.to_str().unwrap(),
                "--ambient-c",
                "22.5",
            ]);
        }
        let out = run(EXE, &args, "");
        out.success();
        assert!(
            out.stderr.contains(&format!("added as run {}", i + 1)),
            "{}",
            out.stderr
        );
    }
    (dir, db)
}

fn sample_sd(v: &[f64]) -> (f64, f64) {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
    (var.sqrt(), mean)
}

/// IEEE Std 1431's repeatabilities, by hand from the three files: the sample standard
/// deviation of each axis's bias rate (w_0 / M in deg/s, times 3600 for deg/h) and of its scale
/// factor (in ppm of the mean), over three runs.
#[test]
fn repeatability_of_three_runs_equals_a_computation_by_hand() {
    let (_, db) = registry("registry-repeat");
    let out = run(
        EXE,
        &[
            "--db",
            db.to_str().unwrap(),
            "repeatability",
            "--instrument",
            "SN-0042",
        ],
        "",
    );
    out.success();
    let t = Table::parse(&out.stdout);
    let (q, a, v, u, n) = (
        t.col("quantity"),
        t.col("axis"),
        t.col("value"),
        t.col("unit"),
        t.col("runs"),
    );
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let bias: Vec<f64> = RUNS
            .iter()
            .map(|(s, b)| b[axis] / s[axis] * 3600.0)
            .collect();
        let scale: Vec<f64> = RUNS.iter().map(|(s, _)| s[axis]).collect();
        let (sd_b, _) = sample_sd(&bias);
        let (sd_s, mean_s) = sample_sd(&scale);
        let row = |quantity: &str| {
            t.rows
                .iter()
                .find(|r| &r[q] == quantity && &r[a] == *name && &r[0] == "gyro")
                .unwrap_or_else(|| panic!("{quantity} {name}: {}", out.stdout))
        };
        let b = row("bias_repeatability");
        assert_eq!((&b[u], &b[n]), ("deg/h", "3"));
        // The same arithmetic in another order: a few ulp of values of order 10-100.
        assert!(
            (num(&b[v]) - sd_b).abs() <= 1e-9 * sd_b.max(1.0),
            "{name}: {} vs {sd_b}",
            &b[v]
        );
        let s = row("scale_factor_repeatability");
        assert_eq!(&s[u], "ppm");
        let want = sd_s / mean_s * 1e6;
        assert!(
            (num(&s[v]) - want).abs() <= 1e-9 * want.max(1.0),
            "{name}: {} vs {want}",
            &s[v]
        );
    }
}

#[test]
fn sqlite_reads_the_registry_without_gyrocal_and_history_cannot_be_rewritten() {
    let (dir, db) = registry("registry-sqlite");
    let conn = rusqlite::Connection::open(&db).unwrap();
    let runs: Vec<(i64, String, String)> = conn
        .prepare("SELECT id, instrument, run_date FROM runs ORDER BY id")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(runs.len(), 3);
    assert_eq!(
        runs[2],
        (3, "SN-0042".into(), "2026-12-01T00:00:00Z".into())
    );
    // Each file is kept byte for byte, with its SHA-256.
    let kept: String = conn
        .query_row("SELECT cal_json FROM runs WHERE id = 1", [], |r| r.get(0))
        .unwrap();
    assert_eq!(kept, cal_text(RUNS[0].0, RUNS[0].1));
    // The readings are there for SQL alone: run 2's x scale.
    let sx: f64 = conn
        .query_row(
            "SELECT value FROM quantities WHERE run = 2 AND part = 'gyro' AND quantity = 'scale' AND axis = 'x'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(sx, 18.21);
    for sql in [
        "DELETE FROM runs",
        "UPDATE quantities SET value = 0",
        "UPDATE runs SET instrument = 'x'",
    ] {
        let e = conn.execute(sql, []).unwrap_err().to_string();
        assert!(e.contains("keeps its history"), "{sql}: {e}");
    }
    drop(conn);
    // The same file again adds nothing.
    let again = run(
        EXE,
        &[
            "--db",
            db.to_str().unwrap(),
            "add",
            dir.join("cal0.json").to_str().unwrap(),
            "--instrument",
            "SN-0042",
        ],
        "",
    );
    again.success();
    assert!(
        again.stderr.contains("already run 1: nothing added"),
        "{}",
        again.stderr
    );
    let list = run(EXE, &["--db", db.to_str().unwrap(), "list"], "");
    list.success();
    assert_eq!(list.lines().len(), 4, "{}", list.stdout);
    // show gives the file and the certificate back as they were added.
    let show = run(EXE, &["--db", db.to_str().unwrap(), "show", "1"], "");
    assert_eq!(show.stdout, cal_text(RUNS[0].0, RUNS[0].1));
    let cert = run(
        EXE,
        &["--db", db.to_str().unwrap(), "show", "2", "--certificate"],
        "",
    );
    assert_eq!(
        cert.stdout,
        "<html><body>certificate 2026-0042</body></html>"
    );
    run(
        EXE,
        &["--db", db.to_str().unwrap(), "show", "1", "--certificate"],
        "",
    )
    .fails(2, "without one");
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap()
}

/// A file that is no registry (random bytes, a registry cut short, another program's
/// database) is exit 1 for every command, and is left exactly as it was.
#[test]
fn a_corrupt_or_foreign_database_is_refused_and_left_as_it_was() {
    let (dir, db) = registry("registry-corrupt");
    let whole = bytes(&db);
    let cut = dir.join("cut.db");
    std::fs::write(&cut, &whole[..whole.len() / 2]).unwrap();
    let garbage = dir.join("garbage.db");
    std::fs::write(&garbage, "not a database at all\n".repeat(100)).unwrap();
    let foreign = dir.join("foreign.db");
    rusqlite::Connection::open(&foreign)
        .unwrap()
        .execute_batch("CREATE TABLE t (x); INSERT INTO t VALUES (1);")
        .unwrap();
    let cal = dir.join("cal0.json");
    for bad in [&cut, &garbage, &foreign] {
        let before = bytes(bad);
        for args in [
            vec!["add", cal.to_str().unwrap(), "--instrument", "SN-1"],
            vec!["list"],
            vec!["repeatability", "--instrument", "SN-0042"],
        ] {
            let mut all = vec!["--db", bad.to_str().unwrap()];
            all.extend(args);
            let out = run(EXE, &all, "");
            assert_eq!(out.code, Some(1), "{}: {}", bad.display(), out.stderr);
            assert!(out.stderr.contains(bad.to_str().unwrap()), "{}", out.stderr);
        }
        assert_eq!(bytes(bad), before, "{} was changed", bad.display());
    }
    // A registry that does not exist yet is made only by add.
    let none = dir.join("none.db");
    run(EXE, &["--db", none.to_str().unwrap(), "list"], "").fails(2, "no registry here yet");
    assert!(!none.exists());
}

#[test]
fn trend_gives_every_reading_of_every_run_and_draws_them() {
    let (dir, db) = registry("registry-trend");
    let svg = dir.join("trend.svg");
    let out = run(
        EXE,
        &[
            "--db",
            db.to_str().unwrap(),
            "trend",
            "--instrument",
            "SN-0042",
            "--plot",
            svg.to_str().unwrap(),
        ],
        "",
    );
    out.success();
    let t = Table::parse(&out.stdout);
    let runs: std::collections::BTreeSet<&str> = t.rows.iter().map(|r| &r[0]).collect();
    assert_eq!(runs.len(), 3);
    // Run 3's z bias rate, deg/h, as the file gives it.
    let (q, a, u, v) = (
        t.col("quantity"),
        t.col("axis"),
        t.col("unit"),
        t.col("value"),
    );
    let z = t
        .rows
        .iter()
        .find(|r| &r[0] == "3" && &r[q] == "bias_rate" && &r[a] == "z" && &r[u] == "deg/h")
        .unwrap();
    let want = RUNS[2].1[2] / RUNS[2].0[2] * 3600.0;
    assert!((num(&z[v]) - want).abs() <= 1e-9 * want.abs());
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in [
        "days since the first run",
        "scale factor from its mean, ppm",
        "bias from its mean, deg/h",
        "2 standard errors",
    ] {
        assert!(text.contains(label), "{label}");
    }
    // An instrument with one run has no repeatability; one with none, no trend.
    run(
        EXE,
        &[
            "--db",
            db.to_str().unwrap(),
            "trend",
            "--instrument",
            "SN-9",
        ],
        "",
    )
    .fails(2, "no run of");
    let cal = dir.join("cal0.json");
    let other = dir.join("other.json");
    std::fs::write(
        &other,
        std::fs::read_to_string(&cal)
            .unwrap()
            .replace("18.2,", "18.25,"),
    )
    .unwrap();
    run(
        EXE,
        &[
            "--db",
            db.to_str().unwrap(),
            "add",
            other.to_str().unwrap(),
            "--instrument",
            "SN-7",
        ],
        "",
    )
    .success();
    run(
        EXE,
        &[
            "--db",
            db.to_str().unwrap(),
            "repeatability",
            "--instrument",
            "SN-7",
        ],
        "",
    )
    .fails(1, "two or more");
}
