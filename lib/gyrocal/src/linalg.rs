//! Checked linear algebra: decompositions that refuse what they cannot do.
//!
//! nalgebra's SVD iterates until it converges, which a matrix holding an infinity or a NaN
//! never does (gyro-fitk once spun for ever on a sensor axis with no scatter), and its
//! results are not checked for being finite. Every decomposition of data goes through here:
//! the input must be finite, the iterations are bounded, and the result must be finite.

use nalgebra::{DMatrix, DVector, Dyn, SVD, Vector3};

/// The largest magnitude a reading may have: beyond it, squares and products of readings
/// (variances, normal sums, weights) leave the range of f64. No sensor unit comes near it.
pub const MAX_READING: f64 = 1e150;

/// The smallest largest-magnitude a set of readings may have: below it their squares
/// underflow, and scatter and weights are lost.
pub const MIN_READING: f64 = 1e-100;

/// What is wrong with readings whose largest magnitude is `largest`, if anything: too large or
/// too small for the squares that every statistic takes (zero, a constant axis, is the
/// caller's to judge).
pub fn magnitude_problem(largest: f64) -> Option<String> {
    if !largest.is_finite() {
        Some(format!("holds a value that is not finite ({largest})"))
    } else if largest > MAX_READING {
        Some(format!(
            "holds values up to {largest:e}, beyond {MAX_READING:e}: too large for its statistics (their squares overflow); give them in a larger unit"
        ))
    } else if largest > 0.0 && largest < MIN_READING {
        Some(format!(
            "holds values no larger than {largest:e}, below {MIN_READING:e}: too small for its statistics (their squares underflow); give them in a smaller unit"
        ))
    } else {
        None
    }
}

/// Iterations allowed to the SVD: LAPACK's bound is 6 sweeps per singular value; a few
/// hundred is far past anything a finite, well-scaled matrix of this toolkit's size needs.
const MAX_SVD_ITERATIONS: usize = 10_000;

/// Why a decomposition was refused; `what` names the problem for the caller's message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused(pub String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

/// The thin SVD of `a` with U and V, checked as the module says.
pub fn svd(a: DMatrix<f64>) -> Result<SVD<f64, Dyn, Dyn>, Refused> {
    if let Some(v) = a.iter().find(|v| !v.is_finite()) {
        return Err(Refused(format!(
            "the matrix holds a non-finite value ({v})"
        )));
    }
    let svd = a
        .try_svd(true, true, f64::EPSILON, MAX_SVD_ITERATIONS)
        .ok_or_else(|| Refused("the singular value decomposition did not converge".into()))?;
    if svd.singular_values.iter().any(|s| !s.is_finite()) {
        return Err(Refused("a singular value is not finite".into()));
    }
    Ok(svd)
}

/// Least squares `a x ~ b` by SVD, singular values below `rcond` times the largest treated as
/// zero; the solution must be finite.
pub fn lstsq(
    svd: &SVD<f64, Dyn, Dyn>,
    b: &DVector<f64>,
    rcond: f64,
) -> Result<DVector<f64>, Refused> {
    if b.iter().any(|v| !v.is_finite()) {
        return Err(Refused(
            "the right-hand side holds a non-finite value".into(),
        ));
    }
    let eps = rcond * svd.singular_values.max();
    let x = svd.solve(b, eps).map_err(|e| Refused(e.to_string()))?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Refused("the solution is not finite".into()));
    }
    Ok(x)
}

/// The reciprocal condition number (smallest over largest singular value), 0 for a zero
/// matrix.
pub fn rcond(svd: &SVD<f64, Dyn, Dyn>) -> f64 {
    let max = svd.singular_values.max();
    if max > 0.0 {
        svd.singular_values.min() / max
    } else {
        0.0
    }
}

/// The checks every fit of a whole recording makes first: time finite and increasing, each
/// sample's vectors finite and within [`MAX_READING`]. `Err` says which sample (from 1) and
/// what is wrong with it.
pub fn check_timed_samples(t: &[f64], series: &[&[Vector3<f64>]]) -> Result<(), String> {
    for (i, &ti) in t.iter().enumerate() {
        let bad = |v: &Vector3<f64>| !v.iter().all(|x| x.is_finite() && x.abs() <= MAX_READING);
        if !ti.is_finite() || series.iter().any(|s| s.get(i).is_some_and(bad)) {
            return Err(format!(
                "sample {}: a reading that is not finite or beyond {MAX_READING:e}",
                i + 1
            ));
        }
        if i > 0 && ti <= t[i - 1] {
            return Err(format!(
                "sample {}: time does not increase ({} then {ti})",
                i + 1,
                t[i - 1]
            ));
        }
    }
    Ok(())
}

/// The inverse of a symmetric positive definite matrix (the normal matrix `J'J` of a fit),
/// scaled to a unit diagonal before it is inverted: `None` when an element is not finite, a
/// diagonal element is not positive, or the scaled matrix's condition passes 1e12 (the
/// parameters are then not determined by the data).
pub fn inverse_spd(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let d = m.diagonal().map(|v| v.max(0.0).sqrt());
    if d.iter().any(|&v| !(v > 0.0 && v.is_finite())) {
        return None;
    }
    let scaled = DMatrix::from_fn(m.nrows(), m.ncols(), |a, b| m[(a, b)] / (d[a] * d[b]));
    let eig = nalgebra::SymmetricEigen::new(scaled.clone());
    let (lo, hi) = (eig.eigenvalues.min(), eig.eigenvalues.max());
    if lo.is_nan() || lo <= 1e-12 * hi {
        return None;
    }
    let inv = scaled.try_inverse()?;
    let out = DMatrix::from_fn(inv.nrows(), inv.ncols(), |a, b| inv[(a, b)] / (d[a] * d[b]));
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_matrices_are_refused_before_the_iteration() {
        for bad in [f64::INFINITY, f64::NAN, f64::NEG_INFINITY] {
            let a = DMatrix::from_row_slice(3, 2, &[1.0, 2.0, bad, 4.0, 5.0, 6.0]);
            let e = svd(a).unwrap_err();
            assert!(e.0.contains("non-finite"), "{e}");
        }
    }

    #[test]
    fn degenerate_but_finite_matrices_decompose() {
        // Zero, rank one, and entries near the ends of the f64 range: each gives finite
        // singular values (or a refusal), never a hang.
        let cases = [
            DMatrix::zeros(4, 3),
            DMatrix::from_fn(4, 3, |i, j| ((i + 1) * (j + 1)) as f64),
            DMatrix::from_element(4, 3, 1e300),
            DMatrix::from_element(4, 3, 1e-300),
        ];
        for a in cases {
            if let Ok(s) = svd(a.clone()) {
                assert!(rcond(&s) < 1e-12, "{a}: every case is rank-deficient");
                let b = DVector::from_element(4, 1.0);
                if let Ok(x) = lstsq(&s, &b, 1e-12) {
                    assert!(x.iter().all(|v| v.is_finite()));
                }
            }
        }
    }

    #[test]
    fn least_squares_solves_a_well_posed_problem() {
        // y = 2 + 3 x at x = 0..4: exact, to rounding.
        let a = DMatrix::from_fn(5, 2, |i, j| if j == 0 { 1.0 } else { i as f64 });
        let b = DVector::from_fn(5, |i, _| 2.0 + 3.0 * i as f64);
        let x = lstsq(&svd(a).unwrap(), &b, 1e-12).unwrap();
        assert!(
            (x[0] - 2.0).abs() < 1e-12 && (x[1] - 3.0).abs() < 1e-12,
            "{x}"
        );
    }
}
