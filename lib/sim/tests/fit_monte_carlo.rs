//! gyrocal's fit on whole simulated rate tests (table dynamics, quantised counts, white noise),
//! with a different random instrument each run.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]
use gyrocal::fit::*;
use gyrocal::plan::{BodyAxis, Plan};
use gyrocal_sim::SimConfig;
use gyrocal_sim::rig;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};

const PLAN: &str = r#"
    max_rate_dps = 200.0
    settle_s = 0.5
    dwell_s = 2.0
    [[step]]
    axis = "z"
    table_axis = 1
    rates_dps = [-100.0, -50.0, -10.0, 10.0, 50.0, 100.0]
    [[step]]
    axis = "x"
    table_axis = 2
    position = { axis = 1, deg = 0.0 }
    rates_dps = [-100.0, -50.0, -10.0, 10.0, 50.0, 100.0]
    [[step]]
    axis = "y"
    table_axis = 2
    position = { axis = 1, deg = -90.0 }
    rates_dps = [-100.0, -50.0, -10.0, 10.0, 50.0, 100.0]
"#;

/// Runs the plan on an instrument and returns the plateau statistics, from the event log
/// as gyro-fitk would find them.
fn rate_test(cfg: &SimConfig, plan: &Plan) -> Vec<PlateauStats> {
    let mut samples = Vec::new();
    let mut events = Vec::new();
    rig::run_plan(
        cfg,
        plan,
        0.5,
        &mut |s| samples.push((s.t, s.sample.gyro)),
        &mut |e| events.push(e.clone()),
    )
    .unwrap();
    let mut out = Vec::new();
    for e in events
        .iter()
        .filter(|e| e.event == gyrocal::events::Kind::Settled)
    {
        let end = events
            .iter()
            .find(|d| d.event == gyrocal::events::Kind::DwellEnd && d.seg == e.seg)
            .unwrap()
            .t;
        let vals: Vec<[f64; 3]> = samples
            .iter()
            .filter(|(t, _)| *t >= e.t && *t < end)
            .map(|(_, g)| *g)
            .collect();
        let n = vals.len() as f64;
        let mean: [f64; 3] = std::array::from_fn(|r| vals.iter().map(|v| v[r]).sum::<f64>() / n);
        let std: [f64; 3] = std::array::from_fn(|r| {
            (vals.iter().map(|v| (v[r] - mean[r]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        });
        out.push(PlateauStats {
            seg: i64::from(e.seg.unwrap()),
            axis: BodyAxis::parse(e.axis.as_deref().unwrap()).unwrap(),
            rate_dps: e.rate.unwrap(),
            count: vals.len(),
            mean,
            std,
            earth_dps: [0.0; 3],
        });
    }
    out
}

#[test]
fn estimates_are_unbiased_and_their_standard_errors_are_right() {
    // 200 runs, each a random instrument: scales 10 to 60 counts per deg/s, misalignments up
    // to 1 %, biases up to 100 counts, white noise 0.02 to 0.05 deg/s/sqrt(Hz) at 100 Hz,
    // output rounded to counts. Per parameter the normalised error z = (estimate - truth) /
    // reported standard error must have mean 0 within 3 standard errors of a mean
    // (3/sqrt(200) = 0.21) and spread 1 within 20 %. With 18 plateaus the Birge-scaled error
    // has 14 degrees of freedom, so z follows Student's t: spread sqrt(14/12) = 1.08; the
    // spread of a 200-sample standard deviation is about 5 %.
    let plan = Plan::from_toml_str(PLAN, "plan").unwrap();
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(20181213);
    let runs = 200;
    let mut z: Vec<[f64; 12]> = Vec::with_capacity(runs);
    for run in 0..runs {
        let scale = [
            rng.random_range(10.0..60.0),
            rng.random_range(10.0..60.0),
            rng.random_range(10.0..60.0),
        ];
        let m = Matrix3::from_fn(|r, c| {
            if r == c {
                scale[r]
            } else {
                scale[r] * rng.random_range(-0.01..0.01)
            }
        });
        let b = Vector3::from_fn(|_, _| rng.random_range(-100.0..100.0));
        let toml = format!(
            "seed = {run}\nrate_hz = 100.0\n[gyro]\nmatrix = {:?}\nbias_counts = {:?}\nwhite_dps_rthz = {}\nquantise = true\n",
            [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
            ],
            [b.x, b.y, b.z],
            rng.random_range(0.02..0.05),
        );
        let cfg = SimConfig::from_toml_str(&toml, "mc").unwrap();
        let stats = rate_test(&cfg, &plan);
        assert_eq!(stats.len(), 18);
        let f = fit(&stats, Options::default()).unwrap();
        let mut zr = [0.0; 12];
        for r in 0..3 {
            for c in 0..3 {
                zr[r * 4 + c] = (f.matrix[(r, c)] - m[(r, c)]) / f.se_matrix[(r, c)];
            }
            zr[r * 4 + 3] = (f.bias[r] - b[r]) / f.se_bias[r];
        }
        z.push(zr);
    }
    for k in 0..12 {
        let mean = z.iter().map(|v| v[k]).sum::<f64>() / runs as f64;
        let sd =
            (z.iter().map(|v| (v[k] - mean).powi(2)).sum::<f64>() / (runs as f64 - 1.0)).sqrt();
        assert!(
            mean.abs() < 3.0 * sd / (runs as f64).sqrt(),
            "parameter {k}: mean z {mean} (sd {sd})"
        );
        assert!((sd - 1.0).abs() < 0.2, "parameter {k}: spread of z {sd}");
    }
}
