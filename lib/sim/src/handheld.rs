//! A hand-held multi-position session in simulation (the imu_tk method's recording): a first
//! rest, then rests in random orientations joined by turns about random axes, each with a
//! smooth rate profile, sampled through the instrument's whole error model. Tests have in it
//! sessions with known answers for `gyrocal::multipos`.

use nalgebra::{Rotation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;

use crate::rig::TruthSample;
use crate::{Instrument, SimConfig};
use gyrocal::error::{Error, Result};

/// Hands one sample (attitude, body rate in deg/s) out and advances the sample count.
type Emit<'a> = dyn FnMut(&UnitQuaternion<f64>, Vector3<f64>, &mut u64) + 'a;

/// The session's shape.
#[derive(Debug, Clone, Copy)]
pub struct Session {
    /// The first rest, s (imu_tk's default asks for 30 s at least).
    pub first_rest_s: f64,
    /// Each later rest, s.
    pub rest_s: f64,
    /// Each turn, s.
    pub turn_s: f64,
    /// Turns (the session has one rest more).
    pub turns: usize,
    /// The smallest and largest angle of a turn, deg.
    pub angle_deg: (f64, f64),
    /// Seed of the turns (the instrument's noise has the config's).
    pub seed: u64,
}

impl Default for Session {
    fn default() -> Self {
        Session {
            first_rest_s: 35.0,
            rest_s: 3.0,
            turn_s: 1.5,
            turns: 24,
            angle_deg: (60.0, 150.0),
            seed: 1,
        }
    }
}

/// A rest's time span, s on the recording's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestSpan {
    /// Where the rest begins.
    pub start_t: f64,
    /// Where it ends.
    pub end_t: f64,
}

/// Runs the session, handing every sample to `out`; returns the rests' spans.
pub fn run(
    cfg: &SimConfig,
    session: &Session,
    out: &mut dyn FnMut(&TruthSample),
) -> Result<Vec<RestSpan>> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !(ok(session.first_rest_s) && ok(session.rest_s) && ok(session.turn_s)) {
        return Err(Error::usage_msg(
            "the session's rests and turns must last a positive time",
        ));
    }
    if !(session.angle_deg.0 >= 0.0 && session.angle_deg.1 >= session.angle_deg.0) {
        return Err(Error::usage_msg(
            "the turns' angles must be a range of non-negative degrees",
        ));
    }
    let mut inst = Instrument::new(cfg)?;
    let mut rng = ChaCha12Rng::seed_from_u64(session.seed);
    let dt = 1.0 / cfg.rate_hz;
    let mut k: u64 = 0;
    // The start: a random attitude, so that the first rest is not always level.
    let mut q = UnitQuaternion::from_scaled_axis(
        random_axis(&mut rng).into_inner() * rng.random_range(0.0..std::f64::consts::PI),
    );
    let mut spans = Vec::new();
    let mut emit = |q: &UnitQuaternion<f64>, w_dps: Vector3<f64>, k: &mut u64| {
        let c_bn: Rotation3<f64> = q.to_rotation_matrix();
        let sample = inst.sample(w_dps, &c_bn, dt);
        let s = TruthSample {
            t: cfg.start_epoch_s + *k as f64 * dt,
            sample,
            rate_dps: w_dps,
            attitude: *q,
        };
        *k += 1;
        out(&s);
    };
    let rest = |seconds: f64, q: &UnitQuaternion<f64>, k: &mut u64, emit: &mut Emit<'_>| {
        let start_t = cfg.start_epoch_s + *k as f64 * dt;
        for _ in 0..(seconds / dt).round() as usize {
            emit(q, Vector3::zeros(), k);
        }
        RestSpan {
            start_t,
            end_t: cfg.start_epoch_s + (*k - 1) as f64 * dt,
        }
    };
    spans.push(rest(session.first_rest_s, &q, &mut k, &mut emit));
    let steps = ((session.turn_s / dt).round() as usize).max(1);
    for _ in 0..session.turns {
        let axis = random_axis(&mut rng);
        let angle = rng
            .random_range(session.angle_deg.0..=session.angle_deg.1)
            .to_radians();
        // A sine-squared rate profile: zero at both ends, integrating to `angle` (the mean of
        // sin^2 over the turn is 1/2). The body turns about a fixed body axis, so the
        // attitude advances exactly by each step's rotation.
        let duration = steps as f64 * dt;
        for i in 0..steps {
            let s = (std::f64::consts::PI * (i as f64 + 0.5) / steps as f64).sin();
            let rate = 2.0 * angle / duration * s * s;
            let w = axis.into_inner() * rate;
            emit(&q, w.map(f64::to_degrees), &mut k);
            q *= UnitQuaternion::from_scaled_axis(w * dt);
        }
        spans.push(rest(session.rest_s, &q, &mut k, &mut emit));
    }
    Ok(spans)
}

/// A direction uniform on the sphere.
fn random_axis(rng: &mut ChaCha12Rng) -> Unit<Vector3<f64>> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return Unit::new_normalize(v);
        }
    }
}
