//! The accelerometer's fit: `a = C (a_raw - b_a)`, every rest reading one g, from a
//! closed-form ellipsoid start.

use super::*;

/// The accelerometer part: `a = C (a_raw - b)`.
#[derive(Debug, Clone, PartialEq)]
pub struct AccelFit {
    /// `C`, upper triangular, g per input unit.
    pub correction: Matrix3<f64>,
    /// `b`, input units.
    pub bias: Vector3<f64>,
    /// Standard errors of the six upper elements of `C` (row by row: c00 c01 c02 c11 c12 c22).
    pub correction_std_err: [f64; 6],
    /// Standard errors of the bias.
    pub bias_std_err: Vector3<f64>,
    /// `|a| - 1` per rest at the closed-form start, g.
    pub residual_before: Vec<f64>,
    /// `|a| - 1` per rest after the fit, g.
    pub residual_after: Vec<f64>,
}

impl AccelFit {
    /// RMS of `|a| - 1` over the rests after the fit, g.
    pub fn rms_g(&self) -> f64 {
        rms(&self.residual_after)
    }

    /// imu_tk's factors `C = T K`: the scales `K` (g per input unit) and the misalignment
    /// angles `[a_yz, a_zy, a_zx]` (rad) of `T = [[1, -a_yz, a_zy], [0, 1, -a_zx], [0, 0, 1]]`.
    pub fn scales_and_angles(&self) -> (Vector3<f64>, [f64; 3]) {
        let c = &self.correction;
        let k = Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]);
        (
            k,
            [
                -c[(0, 1)] / c[(1, 1)],
                c[(0, 2)] / c[(2, 2)],
                -c[(1, 2)] / c[(2, 2)],
            ],
        )
    }

    /// The corrected specific force of a raw reading, g.
    pub fn correct(&self, a_raw: &Vector3<f64>) -> Vector3<f64> {
        self.correction * (a_raw - self.bias)
    }
}

// ---------------------------------------------------------------------------------------------
// Accelerometer

/// The six upper elements of an upper triangular matrix, row by row.
pub(super) const UPPER: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

pub(super) struct AccelProblem<'a> {
    pub(super) means: &'a [Vector3<f64>],
    /// c00 c01 c02 c11 c12 c22, then the bias, all in normalised units.
    pub(super) p: DVector<f64>,
}

impl AccelProblem<'_> {
    pub(super) fn c(&self) -> Matrix3<f64> {
        let mut c = Matrix3::zeros();
        for (k, &(i, j)) in UPPER.iter().enumerate() {
            c[(i, j)] = self.p[k];
        }
        c
    }

    pub(super) fn b(&self) -> Vector3<f64> {
        Vector3::new(self.p[6], self.p[7], self.p[8])
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for AccelProblem<'_> {
    crate::lsq::lsq_parameters!();

    fn residuals(&self) -> Option<DVector<f64>> {
        let (c, b) = (self.c(), self.b());
        Some(DVector::from_iterator(
            self.means.len(),
            self.means.iter().map(|m| (c * (m - b)).norm() - 1.0),
        ))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        // r = |C v| - 1 with v = m - b: dr/dC_ij = n_i v_j, dr/db = -n' C, n = C v / |C v|.
        let (c, b) = (self.c(), self.b());
        let mut j = DMatrix::zeros(self.means.len(), 9);
        for (row, m) in self.means.iter().enumerate() {
            let v = m - b;
            let y = c * v;
            let norm = y.norm();
            if norm == 0.0 {
                return None;
            }
            let nv = y / norm;
            for (k, &(a, e)) in UPPER.iter().enumerate() {
                j[(row, k)] = nv[a] * v[e];
            }
            let db = -(c.transpose() * nv);
            for k in 0..3 {
                j[(row, 6 + k)] = db[k];
            }
        }
        Some(j)
    }
}

/// The accelerometer fit over the rests' means.
pub(super) fn fit_accel(rests: &[Rest]) -> Result<AccelFit, Refusal> {
    let (centre, scale, us) = normalised(rests)?;
    let start = AccelProblem {
        means: &us,
        p: ellipsoid_start(&us)?,
    };
    let before: Vec<f64> = start
        .residuals()
        .map(|r| r.iter().copied().collect())
        .unwrap_or_default();
    let Minimum {
        problem,
        residuals: r,
        jacobian: jac,
    } = minimise(
        start,
        "the accelerometer fit",
        "a rest sits at the fitted centre",
    )?;
    let unit_cov = unit_covariance(&jac)
        .ok_or_else(|| Refusal("the rests do not determine the accelerometer's 9 parameters: add rests in other orientations".into()))?;
    let cov = accel_covariance(&problem, rests, scale, &r, &jac, &unit_cov);
    // Back to raw units: u = (m - centre) / scale, so C_raw = C / scale, b_raw = centre + scale b.
    let c = problem.c() / scale;
    let b = centre + problem.b() * scale;
    if c[(0, 0)] <= 0.0 || c[(1, 1)] <= 0.0 || c[(2, 2)] <= 0.0 {
        return refuse(
            "the accelerometer fit gave a negative scale: the rests do not determine it",
        );
    }
    let mut correction_std_err = [0.0; 6];
    for (k, se) in correction_std_err.iter_mut().enumerate() {
        *se = cov[(k, k)].max(0.0).sqrt() / scale;
    }
    let bias_std_err = Vector3::from_fn(|k, _| cov[(6 + k, 6 + k)].max(0.0).sqrt() * scale);
    let fit = AccelFit {
        correction: c,
        bias: b,
        correction_std_err,
        bias_std_err,
        residual_before: before,
        residual_after: r.iter().copied().collect(),
    };
    if !(fit
        .correction
        .iter()
        .chain(fit.bias.iter())
        .all(|v| v.is_finite()))
    {
        return refuse("the accelerometer fit gave a result that is not finite");
    }
    Ok(fit)
}

/// The rests' means about their centre, in units of their RMS distance from it: (centre,
/// scale, normalised means).
type Normalised = (Vector3<f64>, f64, Vec<Vector3<f64>>);

/// [`Normalised`] means of the rests; means that do not spread in all three directions are
/// refused.
fn normalised(rests: &[Rest]) -> Result<Normalised, Refusal> {
    let raw: Vec<Vector3<f64>> = rests.iter().map(|r| r.accel_mean).collect();
    let centre = mean(&raw);
    let scale =
        (raw.iter().map(|m| (m - centre).norm_squared()).sum::<f64>() / raw.len() as f64).sqrt();
    if !(scale.is_finite() && scale > 0.0) {
        return refuse("the rests all read the same: the instrument was not turned between them");
    }
    let us: Vec<Vector3<f64>> = raw.iter().map(|m| (m - centre) / scale).collect();
    let spread =
        SymmetricEigen::new(us.iter().map(|u| u * u.transpose()).sum::<Matrix3<f64>>()).eigenvalues;
    let (lo, hi) = (spread.min(), spread.max());
    if lo.is_nan() || lo < MIN_SPREAD_RATIO * hi {
        return refuse(format!(
            "the rests' gravity directions lie near a plane (spread out of it {:.3} of the spread in it, at least {MIN_SPREAD_RATIO} needed): add rests with the instrument tilted out of that plane, face up, face down and on its sides",
            (lo / hi).max(0.0)
        ));
    }
    Ok((centre, scale, us))
}

/// The fit's start from the closed-form ellipsoid: C upper triangular with C'C = W'W (W
/// symmetric, |W (u - b)| = 1), the Cholesky factor, then the centre.
fn ellipsoid_start(us: &[Vector3<f64>]) -> Result<DVector<f64>, Refusal> {
    let (b0, w0) = ellipsoid(us)?;
    let chol = (w0.transpose() * w0)
        .cholesky()
        .ok_or_else(|| Refusal("the rests do not lie on an ellipsoid".into()))?;
    let c0 = chol.l().transpose();
    let mut p0 = DVector::zeros(9);
    for (k, &(i, j)) in UPPER.iter().enumerate() {
        p0[k] = c0[(i, j)];
    }
    p0.rows_mut(6, 3).copy_from(&b0);
    Ok(p0)
}

/// The covariance of the fit's nine normalised parameters. Each rest's residual has the
/// variance its mean's scatter gives it (through the correction, along the corrected
/// direction): with those independent, the estimate's covariance is A J' Omega J A,
/// A = (J'J)^-1. The residuals' own level is taken instead where it is higher (a rest not
/// quite still, an error the model lacks): r'r against its expectation
/// tr(Omega) - tr(A J' Omega J). (From the residuals alone, 16 degrees of freedom for 25
/// rests, the standard errors would scatter by a fifth from session to session.)
fn accel_covariance(
    problem: &AccelProblem<'_>,
    rests: &[Rest],
    scale: f64,
    r: &DVector<f64>,
    jac: &DMatrix<f64>,
    unit_cov: &DMatrix<f64>,
) -> DMatrix<f64> {
    let cn = problem.c();
    let variances: Vec<f64> = rests
        .iter()
        .zip(problem.means)
        .map(|(rest, u)| {
            let y = cn * (u - problem.b());
            let n = y / y.norm();
            let cov_u = rest.accel_cov / ((rest.end - rest.start) as f64 * scale * scale);
            (n.transpose() * cn * cov_u * cn.transpose() * n)[(0, 0)]
        })
        .collect();
    let jt_omega_j = DMatrix::from_fn(9, 9, |a, b| {
        (0..rests.len())
            .map(|k| jac[(k, a)] * variances[k] * jac[(k, b)])
            .sum::<f64>()
    });
    let expected = variances.iter().sum::<f64>() - (unit_cov * &jt_omega_j).trace();
    let level = if expected.is_finite() && expected > 0.0 {
        (r.norm_squared() / expected).max(1.0)
    } else {
        r.norm_squared() / (rests.len() as f64 - 9.0).max(1.0)
    };
    unit_cov * jt_omega_j * unit_cov * level
}

/// A closed-form ellipsoid through normalised points: centre `b` and symmetric `W` with
/// `|W (u - b)| = 1`, from the quadric minimising the algebraic residual with the trace of its
/// matrix fixed.
pub(super) fn ellipsoid(us: &[Vector3<f64>]) -> Result<(Vector3<f64>, Matrix3<f64>), Refusal> {
    let mut n = DMatrix::<f64>::zeros(10, 10);
    for u in us {
        let (x, y, z) = (u.x, u.y, u.z);
        let row = DVector::from_row_slice(&[
            x * x,
            y * y,
            z * z,
            2.0 * x * y,
            2.0 * x * z,
            2.0 * y * z,
            x,
            y,
            z,
            1.0,
        ]);
        n += &row * row.transpose();
    }
    let eig = SymmetricEigen::new(n);
    let top = eig.eigenvalues.max().max(f64::MIN_POSITIVE);
    let mut t = DVector::<f64>::zeros(10);
    t.rows_mut(0, 3).fill(1.0);
    let mut v = DVector::<f64>::zeros(10);
    for i in 0..10 {
        let e = eig.eigenvectors.column(i);
        v += e * (e.dot(&t) / eig.eigenvalues[i].max(1e-15 * top));
    }
    let a = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
    let g = Vector3::new(v[6], v[7], v[8]);
    let not_ellipsoid = || {
        Refusal(
            "the rests' readings do not lie on an ellipsoid: the rests cover too few directions, or the instrument was not still; add rests in other orientations".into(),
        )
    };
    let inv = a.try_inverse().ok_or_else(not_ellipsoid)?;
    let centre = -0.5 * inv * g;
    let k = (centre.transpose() * a * centre)[(0, 0)] - v[9];
    let m = a / k;
    let e = SymmetricEigen::new(m);
    if !e.eigenvalues.iter().all(|&l| l.is_finite() && l > 0.0) {
        return Err(not_ellipsoid());
    }
    let w = e.eigenvectors
        * Matrix3::from_diagonal(&e.eigenvalues.map(f64::sqrt))
        * e.eigenvectors.transpose();
    Ok((centre, w))
}
