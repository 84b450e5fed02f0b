//! The rate test's uncertainty budget (`gyro-fitk --lab`) against a Monte Carlo of the whole
//! chain run outside the fit: simulated rate tests whose table errors are drawn from the
//! distributions the lab file states, each fitted, its expanded uncertainty U set against the
//! simulator's known truth.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{scratch, shell};

/// The simulated instrument's truth: M (counts per deg/s) and w_0 (counts).
const M: [[f64; 3]; 3] = [[17.8, 0.04, -0.02], [0.01, 49.4, 0.03], [-0.05, 0.02, 17.9]];
const W0: [f64; 3] = [-22.7, 100.7, -44.6];
/// The table's standard uncertainties the lab file states, and the errors are drawn from.
const RATE_PPM: f64 = 50.0;
const ALIGN_ARCSEC: f64 = 20.0;

/// An instrument with white noise and whole counts on a table with a rate error and a
/// misalignment of its own (no Earth rate, which the fit would need removed).
fn config(seed: u64, e_ppm: f64, phi: [f64; 3]) -> String {
    format!(
        "seed = {seed}\nrate_hz = 200.0\nstart_epoch_s = 1765630000.0\n\n[gyro]\nmatrix = {M:?}\nbias_counts = {W0:?}\nwhite_dps_rthz = 0.005\nquantise = true\nrange_counts = 32767.0\n\n[accel]\nbias_g = [0.0, 0.0, 0.0]\nnoise_g = 0.002\n\n[table]\naccel_limit_dps2 = 300.0\nnatural_hz = 2.0\ndamping = 0.6\nripple_rel = 1e-5\nripple_hz = 1.3\nstable_tol_dps = 0.01\nstable_hold_s = 0.2\nslew_dps = 60.0\nposition_tol_deg = 0.005\nrate_error_ppm = {e_ppm:?}\nmisalignment_arcsec = {phi:?}\n\n[site]\nearth_rate = false\nlatitude_deg = 29.5\n"
    )
}

fn lab(rate_ppm: f64, align_arcsec: f64) -> String {
    format!(
        "laboratory = \"Inertial Lab\"\naddress = \"1 Example Road\"\nsignatory = \"A. Person\"\ncustomer = \"Example Drones Ltd\"\ncertificate_number = \"2026-0042\"\n\n[table]\nmodel = \"simulated\"\ncalibration_reference = \"the simulator's stated errors\"\nrate_uncertainty_ppm = {rate_ppm:?}\nalignment_uncertainty_arcsec = {align_arcsec:?}\n"
    )
}

/// Standard normal draws from a fixed generator (SplitMix64 and Box-Muller), so that the
/// study is the same on every machine.
struct Normal(u64);

impl Normal {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn draw(&mut self) -> f64 {
        let (u1, u2) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

fn run(dir: &std::path::Path, cfg: &str, lab_text: &str, extra: &str) -> serde_json::Value {
    std::fs::write(dir.join("c.toml"), cfg).unwrap();
    std::fs::write(dir.join("lab.toml"), lab_text).unwrap();
    let d = dir.display();
    shell(&format!(
        "rm -rf {d}/rt && gyro-sim record --config {d}/c.toml --plan testdata/sim/table1-plan.toml --out {d}/rt > /dev/null && gyro-fitk --events {d}/rt/events.ndjson --trim-s 0.5 --lab {d}/lab.toml {extra} {d}/rt/raw.csv > {d}/cal.json"
    ))
    .success();
    serde_json::from_str(&std::fs::read_to_string(dir.join("cal.json")).unwrap()).unwrap()
}

/// Over 200 simulated rate tests (table errors drawn anew for each from the stated normal
/// distributions: one rate error, three misalignment angles), U must hold the true scale
/// factors, misalignments and biases 93 % to 97 % of the time for each kind, as a 95 %
/// interval should. The bounds are the issue's; with 200 tests (the three scale factors of a
/// test share its one rate error) a correct budget meets them most of the time, and one that
/// leaves out the table (Type A alone held the scale factors 0 % of the time in a trial) or
/// counts it twice fails them.
#[test]
fn the_budget_covers_the_true_parameters_of_simulated_rate_tests() {
    let dir = scratch("uncertainty-coverage");
    let mut rng = Normal(20_261_222);
    let (mut scale, mut mis, mut bias) = ((0, 0), (0, 0), (0, 0));
    for seed in 1..=200 {
        let e = rng.draw() * RATE_PPM;
        let phi = [0, 1, 2].map(|_| rng.draw() * ALIGN_ARCSEC);
        let cal = run(
            &dir,
            &config(seed, e, phi),
            &lab(RATE_PPM, ALIGN_ARCSEC),
            "--resolution 1",
        );
        let u = &cal["uncertainty"];
        for r in 0..3 {
            for c in 0..3 {
                let inside = (cal["matrix"][r][c].as_f64().unwrap() - M[r][c]).abs()
                    <= u["matrix"][r][c].as_f64().unwrap();
                let tally = if r == c { &mut scale } else { &mut mis };
                tally.0 += usize::from(inside);
                tally.1 += 1;
            }
            let inside =
                (cal["bias"][r].as_f64().unwrap() - W0[r]).abs() <= u["bias"][r].as_f64().unwrap();
            bias.0 += usize::from(inside);
            bias.1 += 1;
        }
    }
    for (name, (inside, n)) in [
        ("scale factors", scale),
        ("misalignments", mis),
        ("biases", bias),
    ] {
        let share = inside as f64 / n as f64;
        eprintln!("{name}: U held {inside} of {n}");
        assert!(
            (0.93..=0.97).contains(&share),
            "{name}: U held {inside} of {n}"
        );
    }
}

/// With no table uncertainty given, the budget is the fit's alone and the file says so: U is
/// k times the fit's standard error, k Student's t for 95 % at the fit's 32 degrees of
/// freedom (36 plateaus, 4 parameters a row): 2.037 by the tables.
#[test]
fn without_table_uncertainty_u_is_the_type_a_part_and_the_file_says_so() {
    let dir = scratch("uncertainty-type-a");
    let cal = run(&dir, &config(5, 0.0, [0.0; 3]), &lab(0.0, 0.0), "");
    let u = &cal["uncertainty"];
    assert_eq!(u["type_a_only"], true);
    for r in 0..3 {
        for c in 0..3 {
            let se = cal["stderr"]["matrix"][r][c].as_f64().unwrap();
            let big_u = u["matrix"][r][c].as_f64().unwrap();
            assert!(
                (big_u - 2.0369 * se).abs() <= 1e-3 * big_u,
                "{r}{c}: {big_u} vs {se}"
            );
        }
    }
    // Each parameter's budget names its one contribution.
    let first = &u["budget"][0];
    assert_eq!(
        first["contributions"].as_array().unwrap().len(),
        1,
        "{first}"
    );
}

/// `--monte-carlo N` propagates the same inputs through the fit itself (JCGM 101). The model
/// is linear in them to first order, so its 95 % half-widths must agree with the budget's U:
/// within 10 %, which holds the two effects that part them (the budget's Student t of 32
/// degrees of freedom against the Monte Carlo's normal draws, 4 % on a parameter whose U is
/// mostly Type A; 20,000 trials fix a 95 % half-width to about 1 %).
#[test]
fn the_monte_carlo_of_the_fit_agrees_with_the_budget() {
    let dir = scratch("uncertainty-monte-carlo");
    let cal = run(
        &dir,
        &config(3, 30.0, [5.0, -10.0, 3.0]),
        &lab(RATE_PPM, ALIGN_ARCSEC),
        "--resolution 1 --monte-carlo 20000",
    );
    let u = &cal["uncertainty"];
    let mc = &u["monte_carlo"];
    assert_eq!(mc["trials"], 20000);
    for r in 0..3 {
        for c in 0..3 {
            let (a, b) = (
                mc["matrix"][r][c].as_f64().unwrap(),
                u["matrix"][r][c].as_f64().unwrap(),
            );
            assert!(
                (a / b - 1.0).abs() < 0.1,
                "matrix {r}{c}: {a} against U {b}"
            );
        }
        let (a, b) = (
            mc["bias"][r].as_f64().unwrap(),
            u["bias"][r].as_f64().unwrap(),
        );
        assert!((a / b - 1.0).abs() < 0.1, "bias {r}: {a} against U {b}");
    }
}
