//! gyro-fitk --auto on a simulated rate test recorded without using its event log
//! (`testdata/golden/sim-rate-test`: the Table 1 rates about z, x, y at 20 Hz, seed 2018).
//! The event log and the simulator's own matrix are the independent truth.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{run, testdata};
use serde_json::Value;

const EXE: &str = env!("CARGO_BIN_EXE_gyro-fitk");
const RATES: &str = "--rates=-100,-80,-60,-40,-20,-10,10,20,40,60,80,100";

fn auto(extra: &[&str]) -> gyrotest::Output {
    let raw = testdata("golden/sim-rate-test/raw.csv");
    let mut args = vec!["--auto", RATES, "--trim-s", "0.2"];
    args.extend_from_slice(extra);
    args.push(raw.to_str().unwrap());
    run(EXE, &args, "")
}

/// (settled, dwell_end, axis, rate) of each plateau of the event log.
fn logged() -> Vec<(f64, f64, String, f64)> {
    let text = std::fs::read_to_string(testdata("golden/sim-rate-test/events.ndjson")).unwrap();
    let ev: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut out = Vec::new();
    for (i, e) in ev.iter().enumerate() {
        if e["event"] == "settled" {
            let end = ev[i + 1..]
                .iter()
                .find(|x| x["event"] == "dwell_end")
                .unwrap();
            out.push((
                e["t"].as_f64().unwrap(),
                end["t"].as_f64().unwrap(),
                e["axis"].as_str().unwrap().to_string(),
                e["rate"].as_f64().unwrap(),
            ));
        }
    }
    out
}

fn inverse(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let c = |r: usize, k: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        m[r1][k1] * m[r2][k2] - m[r1][k2] * m[r2][k1]
    };
    let det: f64 = (0..3).map(|k| m[0][k] * c(0, k)).sum();
    let mut inv = [[0.0; 3]; 3];
    for (r, row) in inv.iter_mut().enumerate() {
        for (k, x) in row.iter_mut().enumerate() {
            *x = c(k, r) / det;
        }
    }
    inv
}

#[test]
fn plateaus_found_without_the_log_are_the_logged_ones_and_the_fit_holds() {
    let out = auto(&["--axis-order", "z,x,y"]);
    out.success();
    let cal: Value = serde_json::from_str(&out.stdout).unwrap();
    let found = cal["auto"]["windows"].as_array().unwrap();
    let truth = logged();
    assert_eq!(found.len(), 36);
    assert_eq!(truth.len(), 36);
    for (w, (settled, end, axis, rate)) in found.iter().zip(&truth) {
        // The same plateau: its axis and rate, and it covers the logged dwell but for one 0.2 s
        // block at its end (the blocks do not line up with the plateau).
        assert_eq!(w["axis"].as_str(), Some(axis.as_str()));
        assert_eq!(w["rate"].as_f64(), Some(*rate));
        let (a, b) = (w["start_t"].as_f64().unwrap(), w["end_t"].as_f64().unwrap());
        assert!(
            a <= settled + 1e-6 && b >= end - 0.2 - 1e-6,
            "{w} vs {settled}..{end}"
        );
    }
    // The simulator's M is the inverse of sim.toml's correction matrix. Each element within 4
    // of its standard errors (with 12 elements, a 4-sigma miss by chance is unlikely).
    let m = inverse([
        [0.05628079, 1.0794006e-05, 0.00071179],
        [0.00046929, 0.02025715, 0.00037781],
        [0.00022129, 0.00027298, 0.05610513],
    ]);
    for (r, row) in m.iter().enumerate() {
        for (c, want) in row.iter().enumerate() {
            let got = cal["matrix"][r][c].as_f64().unwrap();
            let se = cal["stderr"]["matrix"][r][c].as_f64().unwrap();
            assert!(
                (got - want).abs() < 4.0 * se,
                "M[{r}][{c}] {got} vs {want} (se {se})"
            );
        }
    }
}

#[test]
fn what_does_not_fit_the_recording_is_refused() {
    // One rate too few: 33 plateaus expected, 36 found.
    let raw = testdata("golden/sim-rate-test/raw.csv");
    run(
        EXE,
        &[
            "--auto",
            "--rates=-100,-80,-60,-40,-20,-10,10,20,40,60,80",
            "--axis-order",
            "z,x,y",
            raw.to_str().unwrap(),
        ],
        "",
    )
    .fails(1, "found 36 steady runs away from rest");
    // The axes in the wrong order: the first twelve move sensor z, not x.
    auto(&["--axis-order", "x,z,y"]).fails(1, "move sensor axis z most");
    // Rates listed out of order.
    let raw = raw.to_str().unwrap();
    run(
        EXE,
        &[
            "--auto",
            "--rates=-100,-80,-60,-40,-20,10,-10,20,40,60,80,100",
            "--axis-order",
            "z,x,y",
            raw,
        ],
        "",
    )
    .fails(1, "do not follow the listed rates");
    // Usage: an axis twice, an unknown axis, --auto with --events.
    auto(&["--axis-order", "z,z,y"]).fails(2, "twice");
    auto(&["--axis-order", "z,q,y"]).fails(2, "--axis-order");
    auto(&["--axis-order", "z,x,y", "--events", "e.ndjson"]).fails(2, "--events");
}
