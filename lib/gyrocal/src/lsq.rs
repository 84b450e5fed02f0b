//! The least-squares machinery the fits share: the parameter plumbing every problem gives the
//! levenberg-marquardt crate, one minimisation that refuses what did not converge, and the
//! covariance per unit residual variance.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

use crate::Refusal;

/// The parameter storage and accessors that every least-squares problem of this crate gives
/// the levenberg-marquardt crate's `LeastSquaresProblem` (dynamic sizes, the parameters in a
/// field `p`), written once.
macro_rules! lsq_parameters {
    () => {
        type ResidualStorage = nalgebra::Owned<f64, nalgebra::Dyn>;
        type JacobianStorage = nalgebra::Owned<f64, nalgebra::Dyn, nalgebra::Dyn>;
        type ParameterStorage = nalgebra::Owned<f64, nalgebra::Dyn>;

        fn set_params(&mut self, x: &nalgebra::DVector<f64>) {
            self.p.copy_from(x);
        }

        fn params(&self) -> nalgebra::DVector<f64> {
            self.p.clone()
        }
    };
}
pub(crate) use lsq_parameters;

/// A least-squares problem at its minimum, with its residuals and Jacobian there.
pub(crate) struct Minimum<P> {
    pub problem: P,
    pub residuals: DVector<f64>,
    pub jacobian: DMatrix<f64>,
}

/// Minimises from START with Levenberg-Marquardt. A problem the solver could not take, or
/// parameters that are not finite, are refused as "WHAT did not converge"; residuals or a
/// Jacobian that cannot be evaluated at the minimum are refused with NOT_EVALUATED (what that
/// means for the problem: a sample at the fitted centre, a turn that cannot be integrated).
pub(crate) fn minimise<P>(start: P, what: &str, not_evaluated: &str) -> Result<Minimum<P>, Refusal>
where
    P: LeastSquaresProblem<
            f64,
            Dyn,
            Dyn,
            ResidualStorage = Owned<f64, Dyn>,
            JacobianStorage = Owned<f64, Dyn, Dyn>,
            ParameterStorage = Owned<f64, Dyn>,
        >,
{
    let (problem, report) = LevenbergMarquardt::new().minimize(start);
    if report.termination.was_usage_issue() || !problem.params().iter().all(|v| v.is_finite()) {
        return Err(Refusal(format!(
            "{what} did not converge ({:?})",
            report.termination
        )));
    }
    let residuals = problem
        .residuals()
        .ok_or_else(|| Refusal(not_evaluated.into()))?;
    let jacobian = problem
        .jacobian()
        .ok_or_else(|| Refusal(not_evaluated.into()))?;
    Ok(Minimum {
        problem,
        residuals,
        jacobian,
    })
}

/// `(J'J)^-1`: the parameters' covariance per unit residual variance, if `J'J` is well enough
/// conditioned to invert.
pub(crate) fn unit_covariance(j: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    crate::linalg::inverse_spd(&(j.transpose() * j))
}
