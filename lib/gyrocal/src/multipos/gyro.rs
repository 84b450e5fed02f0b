//! The gyro's fit: `w = G (w_raw - b_g)`, the rates integrated over each turn carrying the
//! gravity one rest saw into the next.

use super::*;

/// The gyro part: `w = G (w_raw - b)` in deg/s.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroFit {
    /// `G`, deg/s per input unit.
    pub correction: Matrix3<f64>,
    /// `b`, input units.
    pub bias: Vector3<f64>,
    /// Row by row.
    pub correction_std_err: Matrix3<f64>,
    /// Zero unless the bias was refined (it is then the fit's; else see `bias_rest_std_err`).
    pub bias_std_err: Vector3<f64>,
    /// The standard error of the first rest's mean (white noise assumed).
    pub bias_rest_std_err: Vector3<f64>,
    /// The nominal scale the fit started from, input units per deg/s.
    pub nominal_scale: f64,
    /// True when that scale was found from the data, not given.
    pub nominal_from_data: bool,
    /// The angle (deg) between each turn's predicted and measured gravity at the nominal
    /// start.
    pub residual_before_deg: Vec<f64>,
    /// The same angles after the fit.
    pub residual_after_deg: Vec<f64>,
}

impl GyroFit {
    /// RMS over the turns of the angle between predicted and measured gravity after the fit,
    /// deg.
    pub fn rms_deg(&self) -> f64 {
        rms(&self.residual_after_deg)
    }
}

// ---------------------------------------------------------------------------------------------
// Gyro

/// A turn between two rests: the samples `from..to` are integrated (each rate held until the
/// next sample), from the last sample of one rest to the first of the next.
#[derive(Debug, Clone, Copy)]
pub(super) struct Turn {
    pub(super) from: usize,
    pub(super) to: usize,
    pub(super) up_from: Vector3<f64>,
    pub(super) up_to: Vector3<f64>,
}

pub(super) struct GyroProblem<'a> {
    pub(super) rec: &'a Recording,
    pub(super) turns: &'a [Turn],
    /// G row by row (9), then the bias (3) when it is refined.
    pub(super) p: DVector<f64>,
    pub(super) fixed_bias: Vector3<f64>,
    pub(super) integration: Integration,
}

impl GyroProblem<'_> {
    /// Step `i` (from sample `i` to `i + 1`): its rotation vector, and the raw rate less the
    /// bias whose product with `G` the step's derivatives by `G` follow (the mean of the two
    /// samples' for [`Integration::Coning`]).
    pub(super) fn step(
        &self,
        i: usize,
        g: &Matrix3<f64>,
        b: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let rec = self.rec;
        let k_dt = std::f64::consts::PI / 180.0 * (rec.t[i + 1] - rec.t[i]);
        let w = rec.gyro[i] - b;
        match self.integration {
            Integration::Exact => (g * w * k_dt, w),
            Integration::Coning => {
                let next = rec.gyro[i + 1] - b;
                let (a, c) = (g * w * k_dt, g * next * k_dt);
                (0.5 * (a + c) + a.cross(&c) / 12.0, 0.5 * (w + next))
            }
        }
    }

    pub(super) fn g(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.p[3 * r + c])
    }

    pub(super) fn bias(&self) -> Vector3<f64> {
        if self.p.len() == 12 {
            Vector3::new(self.p[9], self.p[10], self.p[11])
        } else {
            self.fixed_bias
        }
    }

    /// The gravity a turn predicts at its end, and with `jac` the derivatives of it by the
    /// parameters (3 x p, into `jac`).
    pub(super) fn predict(&self, turn: &Turn, jac: Option<&mut DMatrix<f64>>) -> Vector3<f64> {
        let (g, b) = (self.g(), self.bias());
        let k = std::f64::consts::PI / 180.0;
        let rec = self.rec;
        let Some(jac) = jac else {
            // The attitude of the end in the start's frame: q = q_1 q_2 ... q_N.
            let mut q = Quaternion::identity();
            for i in turn.from..turn.to {
                q *= rotation_vector_quat(self.step(i, &g, &b).0);
            }
            let r = nalgebra::UnitQuaternion::new_unchecked(q);
            return r.inverse_transform_vector(&turn.up_from);
        };
        // Backwards: P_i = R_{i+1} ... R_N, so that a change d(theta_i) of step i turns the
        // end's attitude by psi = P_i' J_r(theta_i) d(theta_i), and the predicted gravity u by
        // u x psi. The sums T_ab = sum_i V_i[:, a] w_ib and S = sum_i V_i, with
        // V_i = k dt_i P_i' J_r(theta_i), give the derivatives by G and by the bias.
        let mut p: Matrix3<f64> = Matrix3::identity();
        let mut t = [[Vector3::zeros(); 3]; 3];
        let mut s: Matrix3<f64> = Matrix3::zeros();
        for i in (turn.from..turn.to).rev() {
            let dt = rec.t[i + 1] - rec.t[i];
            let (theta, w) = self.step(i, &g, &b);
            let v = p.transpose() * right_jacobian(&theta) * (k * dt);
            for (a, ta) in t.iter_mut().enumerate() {
                let col = v.column(a).into_owned();
                for (tc, wc) in ta.iter_mut().zip(w.iter()) {
                    *tc += col * *wc;
                }
            }
            s += v;
            let r = nalgebra::UnitQuaternion::new_unchecked(rotation_vector_quat(theta));
            p = r.to_rotation_matrix().into_inner() * p;
        }
        let u = p.transpose() * turn.up_from;
        let ux = u.cross_matrix();
        for (a, ta) in t.iter().enumerate() {
            for (c, tc) in ta.iter().enumerate() {
                jac.set_column(3 * a + c, &(ux * tc));
            }
        }
        if self.p.len() == 12 {
            let db = -(ux * s * g);
            for c in 0..3 {
                jac.set_column(9 + c, &db.column(c));
            }
        }
        u
    }
}

impl GyroProblem<'_> {
    /// A turn's rotation `C` (the end's attitude in the start's frame) and the covariance of
    /// the turn `psi` that white rate noise of covariance `rate_cov` ((deg/s)^2 a sample)
    /// adds at its end: `sum_i V_i rate_cov V_i'` with `V_i` as in [`GyroProblem::predict`].
    pub(super) fn turn_noise(
        &self,
        turn: &Turn,
        rate_cov: &Matrix3<f64>,
    ) -> (Matrix3<f64>, Matrix3<f64>) {
        let (g, b) = (self.g(), self.bias());
        let k = std::f64::consts::PI / 180.0;
        let rec = self.rec;
        let mut p: Matrix3<f64> = Matrix3::identity();
        let mut psi: Matrix3<f64> = Matrix3::zeros();
        for i in (turn.from..turn.to).rev() {
            let dt = rec.t[i + 1] - rec.t[i];
            let theta = self.step(i, &g, &b).0;
            let v = p.transpose() * right_jacobian(&theta) * (k * dt);
            psi += v * rate_cov * v.transpose();
            let r = nalgebra::UnitQuaternion::new_unchecked(rotation_vector_quat(theta));
            p = r.to_rotation_matrix().into_inner() * p;
        }
        (p, psi)
    }
}

/// The rotation's right Jacobian: `exp(theta + d) = exp(theta) exp(J_r(theta) d)` to first
/// order in `d`.
pub(super) fn right_jacobian(theta: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = theta.norm_squared();
    // (1 - cos t) / t^2 and (t - sin t) / t^3, by their series below 0.25 rad (exact to
    // rounding there: the first term left out is below t^8 / 3.6e6) and free of 0/0.
    let (a, b) = if t2 < 0.0625 {
        (
            0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 / 40_320.0)),
            1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5_040.0 - t2 / 362_880.0)),
        )
    } else {
        let t = t2.sqrt();
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let x = theta.cross_matrix();
    Matrix3::identity() - x * a + x * x * b
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for GyroProblem<'_> {
    crate::lsq::lsq_parameters!();

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut r = DVector::zeros(3 * self.turns.len());
        for (k, turn) in self.turns.iter().enumerate() {
            let u = self.predict(turn, None) - turn.up_to;
            r.rows_mut(3 * k, 3).copy_from(&u);
        }
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let np = self.p.len();
        let mut j = DMatrix::zeros(3 * self.turns.len(), np);
        let mut block = DMatrix::zeros(3, np);
        for (k, turn) in self.turns.iter().enumerate() {
            self.predict(turn, Some(&mut block));
            j.rows_mut(3 * k, 3).copy_from(&block);
        }
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

/// The angle between two unit vectors, deg.
pub(super) fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

pub(super) fn fit_gyro(
    rec: &Recording,
    turns: &[Turn],
    rest_bias: Vector3<f64>,
    bias_rest_std_err: Vector3<f64>,
    noise: &Noise<'_>,
    opts: &Options,
) -> Result<GyroFit, Refusal> {
    let np = if opts.refine_gyro_bias { 12 } else { 9 };
    let problem = |g: Matrix3<f64>| GyroProblem {
        rec,
        turns,
        p: gyro_parameters(&g, &rest_bias, np),
        fixed_bias: rest_bias,
        integration: opts.integration,
    };
    let (scales, from_data) = match opts.gyro_scale {
        Some(s) => (vec![s], false),
        None => (nominal_scales(rec, turns, &rest_bias)?, true),
    };
    let (start_g, nominal) = best_start(&scales, |g| {
        problem(g)
            .residuals()
            .map_or(f64::INFINITY, |r| r.norm_squared())
    })?;
    let start = problem(start_g);
    let before = turn_angles(&start);
    check_step_rates(rec, turns, &start_g, &rest_bias)?;
    let Minimum {
        problem: fitted,
        residuals: r,
        jacobian: jac,
    } = minimise(
        start,
        "the gyro fit",
        "the gyro fit's residuals or Jacobian are not finite",
    )?;
    let dof = r.len() as f64 - np as f64;
    if dof < 1.0 {
        return refuse(format!(
            "{} turns give {} residuals, too few for the gyro's {np} parameters: add rests",
            turns.len(),
            r.len()
        ));
    }
    let undetermined = || {
        Refusal("the turns do not determine the gyro matrix: turn the instrument about all three of its axes between rests".into())
    };
    let unit_cov = unit_covariance(&jac).ok_or_else(undetermined)?;
    let g = fitted.g();
    let cov = propagated_cov(&fitted, &jac, &r, &unit_cov, noise)
        .unwrap_or_else(|| unit_cov * (r.norm_squared() / dof));
    check_step_rates(rec, turns, &g, &fitted.bias())?;
    let after = turn_angles(&fitted);
    let fit = GyroFit {
        correction: g,
        bias: fitted.bias(),
        correction_std_err: Matrix3::from_fn(|r, c| cov[(3 * r + c, 3 * r + c)].max(0.0).sqrt()),
        bias_std_err: if np == 12 {
            Vector3::from_fn(|k, _| cov[(9 + k, 9 + k)].max(0.0).sqrt())
        } else {
            Vector3::zeros()
        },
        bias_rest_std_err,
        nominal_scale: nominal,
        nominal_from_data: from_data,
        residual_before_deg: before,
        residual_after_deg: after,
    };
    if g.try_inverse().is_none() || !g.iter().all(|v| v.is_finite()) {
        return refuse("the gyro fit gave a singular matrix");
    }
    Ok(fit)
}

pub(super) fn turn_angles(p: &GyroProblem<'_>) -> Vec<f64> {
    p.turns
        .iter()
        .map(|t| angle_deg(&p.predict(t, None), &t.up_to))
        .collect()
}

/// Refuses turns faster than the sampling can follow ([`MAX_STEP_DEG`] in one sample).
pub(super) fn check_step_rates(
    rec: &Recording,
    turns: &[Turn],
    g: &Matrix3<f64>,
    b: &Vector3<f64>,
) -> Result<(), Refusal> {
    for turn in turns {
        for i in turn.from..turn.to {
            let step = (g * (rec.gyro[i] - b)).norm() * (rec.t[i + 1] - rec.t[i]);
            if step > MAX_STEP_DEG {
                return refuse(format!(
                    "sample {} (t = {:.3} s) turns {step:.1} deg in one interval, more than {MAX_STEP_DEG} deg: the motion is too fast for the sampling rate; turn more slowly or sample faster",
                    i + 1,
                    rec.t[i] - rec.t[0]
                ));
            }
        }
    }
    Ok(())
}

/// The parameters of the gyro fit: G row by row, then the bias when it is refined (NP 12).
fn gyro_parameters(g: &Matrix3<f64>, bias: &Vector3<f64>, np: usize) -> DVector<f64> {
    let mut p = DVector::zeros(np);
    for r in 0..3 {
        for c in 0..3 {
            p[3 * r + c] = g[(r, c)];
        }
    }
    if np == 12 {
        p.rows_mut(9, 3).copy_from(bias);
    }
    p
}

/// The nominal scales, input units per deg/s, to try when none is given, found from the
/// data: a turn's rotation is at least the angle between its rests' gravity directions, so
/// the raw rates' integrated magnitude over that angle bounds the scale from above;
/// candidates down to a quarter of the bound are tried.
fn nominal_scales(
    rec: &Recording,
    turns: &[Turn],
    rest_bias: &Vector3<f64>,
) -> Result<Vec<f64>, Refusal> {
    let mut bound = f64::INFINITY;
    for turn in turns {
        let angle = angle_deg(&turn.up_from, &turn.up_to);
        if angle < 20.0 {
            continue;
        }
        let raw: f64 = (turn.from..turn.to)
            .map(|i| (rec.gyro[i] - rest_bias).norm() * (rec.t[i + 1] - rec.t[i]))
            .sum();
        bound = bound.min(raw / angle);
    }
    if !(bound.is_finite() && bound > 0.0) {
        return refuse(
            "no turn between rests changes the gravity direction by 20 deg or more: turn the instrument further between rests",
        );
    }
    Ok((0..16)
        .map(|k| bound * 0.25f64.powf(f64::from(k) / 15.0))
        .collect())
}

/// The start of the gyro fit: of the axes' signs (a gyro axis may point against the
/// accelerometer's) and the nominal SCALES, the diagonal G of lowest COST, and its scale.
fn best_start(
    scales: &[f64],
    cost: impl Fn(Matrix3<f64>) -> f64,
) -> Result<(Matrix3<f64>, f64), Refusal> {
    let signs = |k: u32| Vector3::from_fn(|i, _| if k >> i & 1 == 1 { -1.0 } else { 1.0 });
    let (mut start_g, mut start_cost, mut nominal) = (Matrix3::identity(), f64::INFINITY, 1.0);
    for &s in scales {
        for k in 0..8 {
            let g = Matrix3::from_diagonal(&signs(k)) / s;
            let c = cost(g);
            if c < start_cost {
                (start_g, start_cost, nominal) = (g, c, s);
            }
        }
    }
    if !start_cost.is_finite() {
        return refuse("the gyro readings cannot be integrated at the nominal scale");
    }
    Ok((start_g, nominal))
}

/// The turns between consecutive rests, each from the last sample of one rest to the first
/// of the next, with the gravity directions the corrected accelerometer saw at both.
pub(super) fn turns_between(rests: &[Rest], accel: &AccelFit) -> Vec<Turn> {
    let ups: Vec<Vector3<f64>> = rests
        .iter()
        .map(|r| accel.correct(&r.accel_mean).normalize())
        .collect();
    rests
        .windows(2)
        .zip(ups.windows(2))
        .map(|(r, u)| Turn {
            from: r[0].end - 1,
            to: r[1].start,
            up_from: u[0],
            up_to: u[1],
        })
        .collect()
}
