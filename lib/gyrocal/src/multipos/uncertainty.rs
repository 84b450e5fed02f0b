//! The standard errors of the fits: covariances propagated from the noise of the rests and
//! the rates to the parameters.

use super::*;

/// What the gyro's standard errors are propagated from: the rests' scatter, the accelerometer
/// fit made from it, and the first rest's rate noise (raw units).
pub(super) struct Noise<'a> {
    pub(super) rests: &'a [Rest],
    pub(super) accel: &'a AccelFit,
    pub(super) rate_cov: Matrix3<f64>,
    pub(super) init_samples: usize,
}

/// The gyro parameters' covariance, propagated to first order from the noise that makes the
/// residuals, which is not independent from turn to turn: each rest's mean enters two turns
/// (the end of one, the start of the next) and, through the accelerometer fit, every turn;
/// the first rest's mean is every turn's bias; the rate noise is integrated along each turn.
/// With `L` the residuals' derivatives by those noises (covariance `N`), the least-squares
/// estimate's covariance is `A J' Omega J A`, `Omega = L N L'`, `A = (J'J)^-1`. It is scaled
/// so that `Omega` accounts for the residuals the fit left (`r'r` against its expectation
/// `tr(Omega) - tr(A J' Omega J)`): the model gives the structure, the data the level (an
/// unmodelled error, a rest not quite still, raises both). `None` if the expectation is not
/// positive.
pub(super) fn propagated_cov(
    p: &GyroProblem<'_>,
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    a: &DMatrix<f64>,
    noise: &Noise<'_>,
) -> Option<DMatrix<f64>> {
    let rests = noise.rests;
    let (nr, nt) = (rests.len(), p.turns.len());
    let RestDerivatives { us, ws, d, ja } = RestDerivatives::of(rests, noise.accel);
    let aa = (ja.transpose() * &ja).try_inverse()?;
    // The accelerometer parameters' response to the rests' means: -A_a J_a' D (9 x 3 nr).
    let mut dmat = DMatrix::<f64>::zeros(nr, 3 * nr);
    for (k, row) in d.iter().enumerate() {
        dmat.view_mut((k, 3 * k), (1, 3)).copy_from(row);
    }
    let theta_by_mean = -(&aa * ja.transpose() * dmat);
    // The residuals' derivatives by the rests' means (direct and through the accelerometer),
    // by each turn's integrated rate noise, and by the bias.
    let m = 3 * nt;
    let mut l_mean = DMatrix::<f64>::zeros(m, 3 * nr);
    let mut e_accel = DMatrix::<f64>::zeros(m, 9);
    let mut omega = DMatrix::<f64>::zeros(m, m);
    let g = p.g();
    let rate_cov = g * noise.rate_cov * g.transpose();
    for (k, turn) in p.turns.iter().enumerate() {
        let (c, psi_cov) = p.turn_noise(turn, &rate_cov);
        let u = c.transpose() * turn.up_from;
        let ux = u.cross_matrix();
        l_mean
            .view_mut((3 * k, 3 * k), (3, 3))
            .copy_from(&(c.transpose() * us[k]));
        l_mean
            .view_mut((3 * k, 3 * (k + 1)), (3, 3))
            .copy_from(&(-us[k + 1]));
        e_accel
            .view_mut((3 * k, 0), (3, 9))
            .copy_from(&(c.transpose() * &ws[k] - &ws[k + 1]));
        omega
            .view_mut((3 * k, 3 * k), (3, 3))
            .copy_from(&(ux * psi_cov * ux.transpose()));
    }
    let l_mean = l_mean + e_accel * theta_by_mean;
    omega += &l_mean * means_covariance(rests) * l_mean.transpose();
    if p.p.len() == 9 {
        omega += fixed_bias_term(p, noise)?;
    }
    let b = j.transpose() * &omega * j;
    let expected = omega.trace() - (a * &b).trace();
    if !(expected.is_finite() && expected > 0.0) {
        return None;
    }
    let level = r.norm_squared() / expected;
    let cov = a * b * a * level;
    cov.iter().all(|v| v.is_finite()).then_some(cov)
}

/// Per rest, the derivatives of its corrected gravity direction by its raw mean (`us`) and by
/// the accelerometer's nine parameters (`ws`), and of the accelerometer residual by the mean
/// (`d`, a row each) and by the parameters (`ja`, a row each), all in raw units.
struct RestDerivatives {
    us: Vec<Matrix3<f64>>,
    ws: Vec<DMatrix<f64>>,
    d: Vec<nalgebra::RowVector3<f64>>,
    ja: DMatrix<f64>,
}

impl RestDerivatives {
    fn of(rests: &[Rest], accel: &AccelFit) -> RestDerivatives {
        let (ca, ba) = (accel.correction, accel.bias);
        let nr = rests.len();
        let mut out = RestDerivatives {
            us: Vec::with_capacity(nr),
            ws: Vec::with_capacity(nr),
            d: Vec::with_capacity(nr),
            ja: DMatrix::<f64>::zeros(nr, 9),
        };
        for (k, rest) in rests.iter().enumerate() {
            let v = rest.accel_mean - ba;
            let y = ca * v;
            let norm = y.norm();
            let n = y / norm;
            let across = (Matrix3::identity() - n * n.transpose()) / norm;
            out.us.push(across * ca);
            let mut w = DMatrix::<f64>::zeros(3, 9);
            for (col, &(i, e)) in UPPER.iter().enumerate() {
                w.set_column(col, &(across.column(i) * v[e]));
                out.ja[(k, col)] = n[i] * v[e];
            }
            let db = -(across * ca);
            let dr_db = -(ca.transpose() * n);
            for c in 0..3 {
                w.set_column(6 + c, &db.column(c));
                out.ja[(k, 6 + c)] = dr_db[c];
            }
            out.ws.push(w);
            out.d.push((ca.transpose() * n).transpose());
        }
        out
    }
}

/// The covariance of the rests' means, block diagonal: each rest's scatter over its length.
fn means_covariance(rests: &[Rest]) -> DMatrix<f64> {
    let nr = rests.len();
    let mut cov = DMatrix::<f64>::zeros(3 * nr, 3 * nr);
    for (k, rest) in rests.iter().enumerate() {
        let n = (rest.end - rest.start) as f64;
        cov.view_mut((3 * k, 3 * k), (3, 3))
            .copy_from(&(rest.accel_cov / n));
    }
    cov
}

/// The residuals' covariance from the bias when it is the first rest's mean, held fixed: its
/// error is every turn's. `None` if the Jacobian by the bias cannot be evaluated.
fn fixed_bias_term(p: &GyroProblem<'_>, noise: &Noise<'_>) -> Option<DMatrix<f64>> {
    let mut full = DVector::zeros(12);
    full.rows_mut(0, 9).copy_from(&p.p);
    full.rows_mut(9, 3).copy_from(&p.fixed_bias);
    let with_bias = GyroProblem {
        rec: p.rec,
        turns: p.turns,
        p: full,
        fixed_bias: p.fixed_bias,
        integration: p.integration,
    };
    let jb = with_bias.jacobian()?.columns(9, 3).into_owned();
    let bias_cov = noise.rate_cov / noise.init_samples as f64;
    Some(&jb * bias_cov * jb.transpose())
}
