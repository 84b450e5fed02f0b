//! The magnetometer calibrated by gyro-magfit makes gyro-attitude's initial heading
//! right. A distorted magnetometer (full soft iron, hard iron, noise) is turned through many
//! attitudes; gyro-magfit fits it; then the instrument stands level at eight headings, and
//! gyro-attitude takes its initial heading from the field, raw and corrected by gyro-apply.

use gyrotest::{scratch, shell};
use nalgebra::{Matrix3, Vector3};

/// The board's distortion: full soft iron and hard iron, in uT. Soft iron is symmetric, as
/// the induced magnetisation of the board's iron is: a fit of magnitudes determines S only up
/// to a rotation (`lib/gyrocal/src/magfit.rs`), so a magnetometer turned in its mount would
/// need the accelerometer's frame to be aligned with, which is not this fit's job.
fn distortion() -> (Matrix3<f64>, Vector3<f64>) {
    let soft = Matrix3::new(1.25, 0.12, -0.06, 0.12, 0.85, 0.09, -0.06, 0.09, 1.1);
    (soft, Vector3::new(18.0, -27.0, 9.0))
}

/// Deterministic noise in [-a, a]: the fractional part of a large multiple of sin(k).
fn noise(k: usize, a: f64) -> f64 {
    let x = (k as f64 * 12.9898).sin() * 43_758.545_3;
    (2.0 * (x - x.floor()) - 1.0) * a
}

/// The raw reading of a body-frame field.
fn raw(body: Vector3<f64>, k: usize) -> Vector3<f64> {
    let (s, b) = distortion();
    s * body
        + b
        + Vector3::new(
            noise(3 * k, 0.3),
            noise(3 * k + 1, 0.3),
            noise(3 * k + 2, 0.3),
        )
}

/// The local field: 20 uT north, 40 uT down (ENU).
const NORTH: f64 = 20.0;
const DOWN: f64 = 40.0;

#[test]
fn a_calibrated_magnetometer_gives_the_initial_heading_within_half_a_degree() {
    let dir = scratch("magfit-heading");
    // The turn-around: the field's direction in body axes over a Fibonacci lattice of 1500
    // points, as many attitudes as a careful figure-of-eight gives.
    let strength = NORTH.hypot(DOWN);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut turn = String::from("t,mx,my,mz\n");
    for k in 0..1500 {
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / 1500.0;
        let r = (1.0 - z * z).sqrt();
        let d = Vector3::new(
            r * (golden * k as f64).cos(),
            r * (golden * k as f64).sin(),
            z,
        );
        let m = raw(d * strength, k);
        turn += &format!("{},{},{},{}\n", k as f64 * 0.01, m.x, m.y, m.z);
    }
    std::fs::write(dir.join("turn.csv"), turn).unwrap();
    let fit = shell(&format!(
        "gyro-magfit {0}/turn.csv > {0}/mag.json",
        dir.display()
    ));
    assert_eq!(fit.code, Some(0), "{}", fit.stderr);

    // Level at eight headings, 3 s at 100 Hz each: heading h (counter-clockwise from north, as
    // eq. (8) has it) puts the field's north part at (N sin h, N cos h) in body axes.
    let (mut worst_raw, mut worst_cal) = (0.0f64, 0.0f64);
    for (i, h) in [0.0, 45.0, 90.0, 135.0, 180.0, -135.0, -90.0, -45.0]
        .iter()
        .enumerate()
    {
        let hr = f64::to_radians(*h);
        let body = Vector3::new(NORTH * hr.sin(), NORTH * hr.cos(), -DOWN);
        let mut rest = String::from("t,gx,gy,gz,ax,ay,az,mx,my,mz\n");
        for k in 0..300 {
            let m = raw(body, 10_000 * (i + 1) + k);
            rest += &format!("{},0,0,0,0,0,1,{},{},{}\n", k as f64 * 0.01, m.x, m.y, m.z);
        }
        let path = dir.join(format!("rest{i}.csv"));
        std::fs::write(&path, rest).unwrap();
        let heading = |pipeline: &str| -> f64 {
            let out = shell(&format!(
                "{pipeline} | gyro-attitude --init-s 2 | sed -n 2p"
            ));
            assert_eq!(out.code, Some(0), "{}", out.stderr);
            // The last column of the first record is the heading.
            out.stdout
                .trim()
                .rsplit(',')
                .next()
                .unwrap()
                .parse()
                .unwrap()
        };
        let off = |x: f64| (x - h + 540.0).rem_euclid(360.0) - 180.0;
        let e_raw = off(heading(&format!("cat {}", path.display())));
        let e_cal = off(heading(&format!(
            "gyro-apply --cal {}/mag.json {}",
            dir.display(),
            path.display()
        )));
        eprintln!("heading {h:7.1}: error raw {e_raw:8.3} deg, calibrated {e_cal:7.4} deg");
        worst_raw = worst_raw.max(e_raw.abs());
        worst_cal = worst_cal.max(e_cal.abs());
    }
    eprintln!("largest heading error: raw {worst_raw:.2} deg, calibrated {worst_cal:.4} deg");
    // The bound; the rest window's 200 samples of 0.3 uT noise average to a few
    // hundredths of a degree, and the fit's own errors (1500 samples) to less.
    assert!(worst_cal < 0.5, "calibrated heading error {worst_cal} deg");
    // Without the correction the hard iron alone (a third of the field's horizontal part)
    // turns the heading by tens of degrees: the test would fail if gyro-apply did nothing.
    assert!(worst_raw > 10.0, "raw heading error only {worst_raw} deg");
    let _ = std::fs::remove_dir_all(dir);
}
