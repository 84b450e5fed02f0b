//! Magnetometer hard- and soft-iron calibration (contract section 8.2), with the fit kinds of
//! MATLAB's `magcal`.
//!
//! Model: `m_raw = S m + b`, with `m` the field in body axes, of constant strength `F` while the
//! instrument turns. The samples then lie on the ellipsoid `|W (m_raw - b)| = F` with
//! `W = S^-1`. A fit of magnitudes alone cannot tell `W` from `R W` for a rotation `R`, so `W`
//! is taken symmetric (positive definite), and its scale cannot be told from `F`'s, so
//! `det(W) = 1`, as `magcal` normalises it. Fit kinds:
//! - `Eye`: `W = I`, hard iron only: a sphere (4 parameters).
//! - `Diag`: `W` diagonal: an ellipsoid along the body axes (6).
//! - `Sym`: `W` symmetric: any ellipsoid (9).
//!
//! Each fit starts from the closed-form algebraic solution (the quadric through the samples
//! that minimises the algebraic residual, the eigenvector of the smallest eigenvalue of the
//! normalised design's normal matrix) and is then refined by Levenberg-Marquardt on the
//! geometric residual `|W (m_i - b)| / F - 1`, which is what noise on the samples disturbs; the
//! algebraic fit is biased under noise by an amount of the order of the noise squared. The
//! standard errors come from the Jacobian at the solution.

pub use crate::Refusal;
use levenberg_marquardt::LeastSquaresProblem;
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, SymmetricEigen, Vector3};

use crate::linalg::magnitude_problem;

/// Which matrix the fit may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitKind {
    /// Hard iron only: `W` a multiple of the identity.
    Eye,
    /// Hard iron and a scale per axis: `W` diagonal.
    Diag,
    /// Hard and soft iron: `W` symmetric.
    Sym,
}

impl FitKind {
    /// The kind as `--fit` names it.
    pub fn name(self) -> &'static str {
        match self {
            FitKind::Eye => "eye",
            FitKind::Diag => "diag",
            FitKind::Sym => "sym",
        }
    }

    /// Free parameters of the correction (the offset's three not counted).
    fn matrix_params(self) -> usize {
        match self {
            FitKind::Eye => 1,
            FitKind::Diag => 3,
            FitKind::Sym => 6,
        }
    }

    /// The basis matrix of parameter `k` of the correction.
    fn basis(self, k: usize) -> Matrix3<f64> {
        let mut e = Matrix3::zeros();
        match (self, k) {
            (FitKind::Eye, _) => e = Matrix3::identity(),
            (_, 0..=2) => e[(k, k)] = 1.0,
            (_, 3) => (e[(0, 1)], e[(1, 0)]) = (1.0, 1.0),
            (_, 4) => (e[(0, 2)], e[(2, 0)]) = (1.0, 1.0),
            _ => (e[(1, 2)], e[(2, 1)]) = (1.0, 1.0),
        }
        e
    }
}

/// Fewest samples any fit takes: well above the 9 parameters of the richest, so that the
/// residual says something of the noise.
pub const MIN_SAMPLES: usize = 30;

/// Below this ratio of the smallest to the largest spread of the samples about their mean, they
/// lie on a plane (a turn about one axis): no sphere or ellipsoid is determined by them.
pub const MIN_SPREAD_RATIO: f64 = 0.05;

/// The least spread of the samples, relative to the mean field's size, that shows a turn:
/// turned through many attitudes a field spreads by about half its size, held still by its
/// noise (a few thousandths for common magnetometers).
pub const MIN_TURN_SPREAD: f64 = 0.02;

/// A fit is determined when no parameter's dilution of precision exceeds this: the standard
/// error it would have with residuals of 1 per sample, times the square root of the count, in
/// normalised units (the samples about 1 from their mean, the correction about 1). Samples
/// spread over the whole sphere give a few; samples that leave out directions a fit needs
/// (say none with x and y both non-zero, for the xy term of `Sym`, or only a cap of the
/// sphere) give thousands or infinity, and what such a fit returns there is noise. It
/// measures the directions, not the fit: a sphere fitted to an ellipsoid's samples misfits
/// them but is determined.
pub const MAX_DILUTION: f64 = 1000.0;

/// A fitted magnetometer model.
#[derive(Debug, Clone)]
pub struct MagFit {
    /// The kind of matrix fitted.
    pub kind: FitKind,
    /// `b`, the hard-iron offset, in the input unit.
    pub offset: Vector3<f64>,
    /// `W = S^-1`, the soft-iron correction: symmetric, positive definite, determinant 1.
    pub correction: Matrix3<f64>,
    /// `F`, the strength of the corrected field, in the input unit.
    pub field: f64,
    /// RMS of `|W (m - b)| - F` over the samples, in the input unit.
    pub residual: f64,
    /// The standard errors of `offset`'s elements.
    pub offset_std_err: Vector3<f64>,
    /// The standard errors of `correction`'s elements.
    pub correction_std_err: Matrix3<f64>,
    /// The standard error of `field`.
    pub field_std_err: f64,
}

impl MagFit {
    /// The corrected field of a raw sample.
    pub fn correct(&self, m_raw: &Vector3<f64>) -> Vector3<f64> {
        self.correction * (m_raw - self.offset)
    }
}

/// How much of the sphere the samples' directions from `center` cover: the fraction of 20
/// equal cells (the faces of an icosahedron, each direction counted in the cell of the nearest
/// face centre) that hold at least one sample.
pub fn coverage(samples: &[Vector3<f64>], center: &Vector3<f64>) -> f64 {
    // The 20 face centres of an icosahedron are the vertices of a dodecahedron:
    // (+-1, +-1, +-1), (0, +-1/phi, +-phi) and its cyclic permutations.
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    let mut cells: Vec<Vector3<f64>> = Vec::with_capacity(20);
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                cells.push(Vector3::new(sx, sy, sz));
            }
            let (a, b) = (sx / phi, sy * phi);
            cells.push(Vector3::new(0.0, a, b));
            cells.push(Vector3::new(a, b, 0.0));
            cells.push(Vector3::new(b, 0.0, a));
        }
    }
    let cells: Vec<[f64; 3]> = cells
        .iter()
        .map(|c| {
            let c = c.normalize();
            [c.x, c.y, c.z]
        })
        .collect();
    let mut hit = [false; 20];
    for m in samples {
        let d = m - center;
        if !d.iter().all(|v| v.is_finite()) {
            continue;
        }
        // The nearest face centre is the one of largest dot product (a plain loop: this
        // runs a million times for a large recording).
        let (mut best, mut best_dot) = (0, f64::NEG_INFINITY);
        for (i, c) in cells.iter().enumerate() {
            let dot = c[0] * d.x + c[1] * d.y + c[2] * d.z;
            if dot > best_dot {
                (best, best_dot) = (i, dot);
            }
        }
        hit[best] = true;
    }
    hit.iter().filter(|&&h| h).count() as f64 / 20.0
}

/// Checks the samples every fit needs: enough of them, finite and of a usable size, not on a
/// plane. Returns their mean and RMS distance from it (the normalisation).
fn check_samples(samples: &[Vector3<f64>]) -> Result<(Vector3<f64>, f64), Refusal> {
    if samples.len() < MIN_SAMPLES {
        return Err(Refusal(format!(
            "{} samples: a fit needs at least {MIN_SAMPLES}, taken while the instrument turns through many attitudes",
            samples.len()
        )));
    }
    let largest = samples.iter().map(|m| m.amax()).fold(0.0, f64::max);
    if samples.iter().any(|m| m.iter().any(|v| !v.is_finite())) {
        return Err(Refusal("the field holds a value that is not finite".into()));
    }
    if let Some(what) = magnitude_problem(largest) {
        return Err(Refusal(format!("the field {what}")));
    }
    // An axis that reads the same in every sample, bit for bit, is stuck or dead: a real axis
    // has noise even when the instrument turns about it. (All three at once is said below.)
    let constant: Vec<usize> = (0..3)
        .filter(|&i| samples.iter().all(|m| m[i] == samples[0][i]))
        .collect();
    if let [i] | [i, _] = constant.as_slice() {
        return Err(Refusal(format!(
            "axis {} reads {} in every sample: a stuck or dead magnetometer axis (an axis that works shows noise even when the instrument turns about it)",
            ["mx", "my", "mz"][*i],
            samples[0][*i]
        )));
    }
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<Vector3<f64>>() / n;
    let scatter = samples
        .iter()
        .map(|m| (m - mean) * (m - mean).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    let ev = SymmetricEigen::new(scatter).eigenvalues;
    let (lo, hi) = (ev.min().max(0.0), ev.max());
    if hi <= 0.0 {
        return Err(Refusal("the field is the same in every sample: the instrument did not turn, or the magnetometer is dead".into()));
    }
    // Turned through many attitudes, the samples spread over a good part of the field's size;
    // held in one orientation, they spread by the noise alone.
    let spread = hi.sqrt() / mean.norm();
    if spread < MIN_TURN_SPREAD {
        return Err(Refusal(format!(
            "the field hardly changes over the samples (its largest spread is {spread:.4} of its size, at least {MIN_TURN_SPREAD} is needed): the instrument stayed in one orientation; turn it through many attitudes, about all three axes"
        )));
    }
    let ratio = (lo / hi).sqrt();
    if ratio < MIN_SPREAD_RATIO {
        return Err(Refusal(format!(
            "the samples lie close to a plane (their smallest spread is {ratio:.3} of the largest, at least {MIN_SPREAD_RATIO} is needed): a turn about one axis only determines no sphere or ellipsoid; turn the instrument through many attitudes, about all three axes"
        )));
    }
    Ok((mean, scatter.trace().sqrt()))
}

/// Columns of the algebraic design for a sample `u` (normalised): the quadric
/// `u' A u + g' u + c = 0` with A diagonal (Eye: a multiple of I) or symmetric.
fn design_row(kind: FitKind, u: &Vector3<f64>, row: &mut [f64]) -> usize {
    let (x, y, z) = (u.x, u.y, u.z);
    let quad: &[f64] = match kind {
        FitKind::Eye => &[x * x + y * y + z * z],
        FitKind::Diag => &[x * x, y * y, z * z],
        FitKind::Sym => &[x * x, y * y, z * z, 2.0 * x * y, 2.0 * x * z, 2.0 * y * z],
    };
    let k = quad.len();
    row[..k].copy_from_slice(quad);
    row[k..k + 4].copy_from_slice(&[x, y, z, 1.0]);
    k + 4
}

fn undetermined(kind: FitKind) -> Refusal {
    Refusal(format!(
        "the samples do not determine a {} fit: they leave out directions it needs; turn the instrument through more attitudes, about all three axes",
        kind.name()
    ))
}

/// The sums of products of the algebraic fit's design rows (of `P` elements, which the
/// compiler then unrolls: a million rows a pass).
fn gram<const P: usize>(kind: FitKind, us: &[Vector3<f64>]) -> DMatrix<f64> {
    let mut m = [[0.0; P]; P];
    let mut row = [0.0; 10];
    for u in us {
        design_row(kind, u, &mut row);
        for i in 0..P {
            for j in i..P {
                m[i][j] += row[i] * row[j];
            }
        }
    }
    DMatrix::from_fn(P, P, |i, j| m[i.min(j)][i.max(j)])
}

/// The algebraic fit in normalised units: (offset, W with |W (u - b)| = 1).
fn algebraic(kind: FitKind, us: &[Vector3<f64>]) -> Result<(Vector3<f64>, Matrix3<f64>), Refusal> {
    let p = design_row(kind, &Vector3::zeros(), &mut [0.0; 10]);
    let normal = match p {
        5 => gram::<5>(kind, us),
        7 => gram::<7>(kind, us),
        _ => gram::<10>(kind, us),
    };
    let eig = SymmetricEigen::new(normal);
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let sv = |i: usize| eig.eigenvalues[order[i]].max(0.0).sqrt();
    // Two quadrics (or more) through the samples: the second smallest singular value is zero
    // to rounding. (With noise the check after the refinement, on standard errors, decides.)
    let second = sv(1);
    if second.is_nan() || second <= 1e-7 * sv(p - 1) {
        return Err(undetermined(kind));
    }
    // The quadric minimising the algebraic residual with the trace of A held fixed (a plane,
    // whose A is zero, is thereby excluded: without the constraint a plane through a flat
    // ellipsoid beats every ellipsoid). By Lagrange, p is proportional to N^-1 t, t the trace
    // selector; eigenvalues are floored at 1e-15 of the largest, so that exact data (N
    // singular, the true quadric its null vector) gives that null vector.
    let floor = 1e-15 * sv(p - 1).powi(2);
    let mut t = DVector::<f64>::zeros(p);
    for i in 0..if kind == FitKind::Eye { 1 } else { 3 } {
        t[i] = 1.0;
    }
    let mut v = DVector::<f64>::zeros(p);
    for i in 0..p {
        let e = eig.eigenvectors.column(i);
        v += e * (e.dot(&t) / eig.eigenvalues[i].max(floor));
    }
    let q = p - 4;
    let mut a = Matrix3::zeros();
    match kind {
        FitKind::Eye => a = Matrix3::identity() * v[0],
        FitKind::Diag => {
            for i in 0..3 {
                a[(i, i)] = v[i];
            }
        }
        FitKind::Sym => {
            for i in 0..3 {
                a[(i, i)] = v[i];
            }
            (a[(0, 1)], a[(1, 0)]) = (v[3], v[3]);
            (a[(0, 2)], a[(2, 0)]) = (v[4], v[4]);
            (a[(1, 2)], a[(2, 1)]) = (v[5], v[5]);
        }
    }
    let g = Vector3::new(v[q], v[q + 1], v[q + 2]);
    let c = v[q + 3];
    // The eigenvector's sign is arbitrary: an ellipsoid's A is positive definite.
    let (a, g, c) = if a.trace() < 0.0 {
        (-a, -g, -c)
    } else {
        (a, g, c)
    };
    let not_ellipsoid = || {
        Refusal(format!(
            "the {} fit is not an ellipsoid (its matrix is not positive definite): the samples cover too little of the sphere for it, or the field was not steady (a magnet or iron moving with the instrument); turn it through more attitudes, about all three axes",
            kind.name()
        ))
    };
    let Some(inv) = a.try_inverse() else {
        return Err(not_ellipsoid());
    };
    let center = -0.5 * inv * g;
    let k = (center.transpose() * a * center)[(0, 0)] - c;
    let w = sqrt_pd(&(a / k)).ok_or_else(not_ellipsoid)?;
    Ok((center, w))
}

/// The symmetric square root of a symmetric positive definite matrix, or None if it is not.
fn sqrt_pd(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let e = SymmetricEigen::new(*m);
    if e.eigenvalues.iter().any(|&l| l.is_nan() || l <= 0.0) {
        return None;
    }
    let d = Matrix3::from_diagonal(&e.eigenvalues.map(f64::sqrt));
    Some(e.eigenvectors * d * e.eigenvectors.transpose())
}

/// The geometric least-squares problem in normalised units: parameters `b` (3) then the
/// correction's (1, 3 or 6), residuals `|W (u_i - b)| - 1`.
struct Geometric<'a> {
    kind: FitKind,
    us: &'a [Vector3<f64>],
    p: DVector<f64>,
}

impl Geometric<'_> {
    fn w(&self) -> Matrix3<f64> {
        (0..self.kind.matrix_params()).fold(Matrix3::zeros(), |acc, k| {
            acc + self.kind.basis(k) * self.p[3 + k]
        })
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Geometric<'_> {
    crate::lsq::lsq_parameters!();

    fn residuals(&self) -> Option<DVector<f64>> {
        let (w, b) = (self.w(), Vector3::new(self.p[0], self.p[1], self.p[2]));
        Some(DVector::from_iterator(
            self.us.len(),
            self.us.iter().map(|u| (w * (u - b)).norm() - 1.0),
        ))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let (w, b) = (self.w(), Vector3::new(self.p[0], self.p[1], self.p[2]));
        let np = 3 + self.kind.matrix_params();
        let mut j = DMatrix::zeros(self.us.len(), np);
        let mut row = [0.0; 9];
        for (i, u) in self.us.iter().enumerate() {
            jacobian_row(self.kind, &w, &b, u, &mut row[..np])?;
            for (c, v) in row[..np].iter().enumerate() {
                j[(i, c)] = *v;
            }
        }
        Some(j)
    }
}

impl Geometric<'_> {
    /// `J'J` and `J'r` and `r'r` over every sample, without the n x p Jacobian: what the
    /// normal equations of a Gauss-Newton step and the standard errors need.
    fn normal_equations(&self) -> Option<(DMatrix<f64>, DVector<f64>, f64)> {
        match self.kind {
            FitKind::Eye => self.normal_equations_of::<4>(),
            FitKind::Diag => self.normal_equations_of::<6>(),
            FitKind::Sym => self.normal_equations_of::<9>(),
        }
    }

    /// [`Geometric::normal_equations`] with the parameter count `P` known to the compiler,
    /// which then unrolls the sums of products (a million rows a pass).
    fn normal_equations_of<const P: usize>(&self) -> Option<(DMatrix<f64>, DVector<f64>, f64)> {
        debug_assert_eq!(P, 3 + self.kind.matrix_params());
        let (w, b) = (self.w(), Vector3::new(self.p[0], self.p[1], self.p[2]));
        let mut m = [[0.0; P]; P];
        let mut rhs = [0.0; P];
        let mut rr = 0.0;
        let mut row = [0.0; P];
        for u in self.us {
            let r = jacobian_row(self.kind, &w, &b, u, &mut row)?;
            for i in 0..P {
                for j in i..P {
                    m[i][j] += row[i] * row[j];
                }
                rhs[i] += row[i] * r;
            }
            rr += r * r;
        }
        Some((
            DMatrix::from_fn(P, P, |i, j| m[i.min(j)][i.max(j)]),
            DVector::from_fn(P, |i, _| rhs[i]),
            rr,
        ))
    }
}

/// The residual `|W (u - b)| - 1` of one sample and its derivatives by the parameters (into
/// `row`): `d|W v| / db = -n' W`, `d|W v| / dW_k = n' E_k v` with `n` the unit vector along
/// `W v` and `E_k` the parameter's basis matrix (written out: `n.v` for Eye, `n_k v_k` on
/// the diagonal, `n_i v_j + n_j v_i` off it). None for a sample at the centre, where the
/// direction is not defined.
fn jacobian_row(
    kind: FitKind,
    w: &Matrix3<f64>,
    b: &Vector3<f64>,
    u: &Vector3<f64>,
    row: &mut [f64],
) -> Option<f64> {
    let v = u - b;
    let y = w * v;
    let norm = y.norm();
    if norm == 0.0 {
        return None;
    }
    let n = y / norm;
    let db = -(w.transpose() * n);
    row[..3].copy_from_slice(db.as_slice());
    match kind {
        FitKind::Eye => row[3] = n.dot(&v),
        FitKind::Diag | FitKind::Sym => {
            for k in 0..3 {
                row[3 + k] = n[k] * v[k];
            }
            if kind == FitKind::Sym {
                row[6] = n[0] * v[1] + n[1] * v[0];
                row[7] = n[0] * v[2] + n[2] * v[0];
                row[8] = n[1] * v[2] + n[2] * v[1];
            }
        }
    }
    Some(norm - 1.0)
}

/// The most samples Levenberg-Marquardt works on (every k-th of a larger set): its QR of the
/// n x p Jacobian is the cost of a fit. The Gauss-Newton steps that follow, and the standard
/// errors, use every sample through the p x p normal equations.
pub const LM_SAMPLES: usize = 20_000;

/// The fit's settings: the matrix it may use, or none to choose among them (`auto`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Options {
    /// The kind of matrix; `None` tries each and keeps the simplest that fits well (see
    /// [`AUTO_MIN_GAIN`]).
    pub kind: Option<FitKind>,
}

/// Fits the samples (raw field vectors in any unit) as OPTS asks; the fit, and why its kind
/// is the one.
pub fn fit(samples: &[Vector3<f64>], opts: &Options) -> Result<(MagFit, String), Refusal> {
    match opts.kind {
        None => fit_auto(samples),
        Some(kind) => {
            let f = fit_kind(kind, samples)?;
            Ok((f, format!("asked for (--fit {})", kind.name())))
        }
    }
}

/// Fits one kind.
fn fit_kind(kind: FitKind, samples: &[Vector3<f64>]) -> Result<MagFit, Refusal> {
    let norm = Normalised::new(samples)?;
    fit_normalised(kind, &norm).map_err(|e| advise_simpler(kind, &norm, e))
}

/// A refusal of a fit the samples do not determine advises the simpler fits only when the same
/// samples determine them: advice that is then refused too helps nobody.
fn advise_simpler(kind: FitKind, norm: &Normalised, e: Refusal) -> Refusal {
    if kind == FitKind::Eye {
        return e;
    }
    let simpler: Vec<&str> = [FitKind::Diag, FitKind::Eye]
        .into_iter()
        .filter(|k| k.matrix_params() < kind.matrix_params())
        .filter(|k| fit_normalised(*k, norm).is_ok())
        .map(FitKind::name)
        .collect();
    let advice = match simpler.as_slice() {
        [] => "; no simpler fit is determined by these samples either".to_string(),
        names => format!(", or ask for a simpler fit (--fit {})", names.join(" or ")),
    };
    Refusal(format!("{}{advice}", e.0))
}

/// Checked samples moved to their mean and scaled by their RMS distance from it, so that the
/// fits' sums are of numbers near 1; made once for all the fits `auto` tries.
struct Normalised {
    mean: Vector3<f64>,
    scale: f64,
    us: Vec<Vector3<f64>>,
}

impl Normalised {
    fn new(samples: &[Vector3<f64>]) -> Result<Self, Refusal> {
        let (mean, scale) = check_samples(samples)?;
        let us = samples.iter().map(|m| (m - mean) / scale).collect();
        Ok(Normalised { mean, scale, us })
    }
}

fn fit_normalised(kind: FitKind, norm: &Normalised) -> Result<MagFit, Refusal> {
    let (mean, scale, us) = (norm.mean, norm.scale, &norm.us);
    let (b0, w0) = algebraic(kind, us)?;
    let np = 3 + kind.matrix_params();
    let (problem, jtj, rr) = geometric(kind, us, start_params(kind, &b0, &w0))?;
    let w = problem.w();
    let b = Vector3::new(problem.p[0], problem.p[1], problem.p[2]);
    if sqrt_pd(&w).is_none() {
        return Err(Refusal(format!(
            "the {} fit is not an ellipsoid (its matrix is not positive definite): the samples cover too little of the sphere for it; turn the instrument through more attitudes",
            kind.name()
        )));
    }
    let dof = (us.len() - np) as f64;
    let s2 = rr / dof;
    let unit_cov = jtj.try_inverse().ok_or_else(|| undetermined(kind))?;
    let n = us.len() as f64;
    let scale_w = w.norm() / 3f64.sqrt();
    let diluted = |k: usize, unit: f64| {
        let d = (n * unit_cov[(k, k)]).sqrt();
        d.is_nan() || d > MAX_DILUTION * unit
    };
    if (0..3).any(|k| diluted(k, 1.0)) || (3..np).any(|k| diluted(k, scale_w)) {
        return Err(undetermined(kind));
    }
    let cov = unit_cov * s2;
    // Back to input units: u = (m - mean) / scale, so b_m = mean + scale b and the correction
    // applied to m is W / scale; normalised to det 1, F = scale det(W)^(-1/3).
    let det = w.determinant();
    let f_u = det.powf(-1.0 / 3.0);
    let field = scale * f_u;
    let correction = w * f_u;
    let (field_unit_std_err, correction_std_err) = delta_method(kind, &w, f_u, &cov);
    let field_std_err = scale * field_unit_std_err;
    let offset_std_err =
        Vector3::new(cov[(0, 0)], cov[(1, 1)], cov[(2, 2)]).map(|v| scale * v.max(0.0).sqrt());
    let result = MagFit {
        kind,
        offset: mean + b * scale,
        correction,
        field,
        residual: field * (rr / us.len() as f64).sqrt(),
        offset_std_err,
        correction_std_err,
        field_std_err,
    };
    let finite = result
        .offset
        .iter()
        .chain(result.correction.iter())
        .all(|v| v.is_finite())
        && result.field.is_finite()
        && result.field > 0.0;
    if !finite {
        return Err(Refusal(format!(
            "the {} fit gave a result that is not finite",
            kind.name()
        )));
    }
    Ok(result)
}

/// The geometric fit's parameters from the algebraic fit's centre B0 and matrix W0.
fn start_params(kind: FitKind, b0: &Vector3<f64>, w0: &Matrix3<f64>) -> DVector<f64> {
    let mut p0 = DVector::zeros(3 + kind.matrix_params());
    p0.rows_mut(0, 3).copy_from(b0);
    match kind {
        FitKind::Eye => p0[3] = w0.trace() / 3.0,
        FitKind::Diag => {
            for k in 0..3 {
                p0[3 + k] = w0[(k, k)];
            }
        }
        FitKind::Sym => {
            for k in 0..3 {
                p0[3 + k] = w0[(k, k)];
            }
            (p0[6], p0[7], p0[8]) = (w0[(0, 1)], w0[(0, 2)], w0[(1, 2)]);
        }
    }
    p0
}

/// The geometric fit from P0 over the samples US: Levenberg-Marquardt on at most
/// [`LM_SAMPLES`] of them, then one Gauss-Newton step over all. The problem at its end, with
/// its J'J and residual sum of squares over all samples.
fn geometric<'a>(
    kind: FitKind,
    us: &'a [Vector3<f64>],
    p0: DVector<f64>,
) -> Result<(Geometric<'a>, DMatrix<f64>, f64), Refusal> {
    let step = us.len().div_ceil(LM_SAMPLES).max(1);
    let sub: Vec<Vector3<f64>> = us.iter().step_by(step).copied().collect();
    let start = Geometric {
        kind,
        us: &sub,
        p: p0,
    };
    // A stop short of convergence (patience, no improvement possible) is polished by the
    // Gauss-Newton step and judged by the fit's checks.
    let at_centre = "a sample sits at the fitted centre";
    let what = format!("the {} fit", kind.name());
    let p = crate::lsq::minimise(start, &what, at_centre)?.problem.p;
    let mut problem = Geometric { kind, us, p };
    let (mut jtj, jtr, mut rr) = problem
        .normal_equations()
        .ok_or_else(|| Refusal(at_centre.into()))?;
    if step > 1 {
        // From the subsample's optimum to all samples': the two differ by the subsample's
        // statistical error, a small step in which Gauss-Newton converges quadratically, so
        // one step leaves nothing of it to the digits that matter. Kept only if it lowers the
        // residual. (Each pass over a million samples is a tenth of a second.)
        if let Some(delta) = jtj.clone().cholesky().map(|c| c.solve(&jtr)) {
            let before = problem.p.clone();
            problem.p -= &delta;
            match problem.normal_equations() {
                Some(next) if next.2 < rr => (jtj, _, rr) = next,
                _ => problem.p = before,
            }
        }
    }
    Ok((problem, jtj, rr))
}

/// Standard errors of the normalised field `F_u = det(W)^(-1/3)` and of the correction
/// `F_u W`, from the parameters' covariance COV by the delta method:
/// `d F_u = -(F_u / 3) tr(W^-1 dW)` and `d(F_u W) = dF_u W + F_u dW` for each basis direction.
fn delta_method(
    kind: FitKind,
    w: &Matrix3<f64>,
    f_u: f64,
    cov: &DMatrix<f64>,
) -> (f64, Matrix3<f64>) {
    let np = 3 + kind.matrix_params();
    let w_inv = w.try_inverse().unwrap_or_else(Matrix3::zeros);
    let mut grad_f = DVector::zeros(np);
    let mut grad_c: Vec<DVector<f64>> = vec![DVector::zeros(np); 9];
    for k in 0..kind.matrix_params() {
        let e = kind.basis(k);
        let df = -(f_u / 3.0) * (w_inv * e).trace();
        grad_f[3 + k] = df;
        let dc = w * df + e * f_u;
        for (idx, g) in grad_c.iter_mut().enumerate() {
            g[3 + k] = dc[(idx % 3, idx / 3)];
        }
    }
    let var = |g: &DVector<f64>| (g.transpose() * cov * g)[(0, 0)].max(0.0);
    let mut correction_std_err = Matrix3::zeros();
    for (idx, g) in grad_c.iter().enumerate() {
        correction_std_err[(idx % 3, idx / 3)] = var(g).sqrt();
    }
    (var(&grad_f).sqrt(), correction_std_err)
}

/// A richer fit is chosen over a simpler one only when it lowers the residual (relative to its
/// field) by more than this fraction: nested fits always lower it a little, by fitting noise.
pub const AUTO_MIN_GAIN: f64 = 0.01;

/// `auto`: the fits in order eye, diag, sym; each that succeeds replaces the choice when its
/// residual is lower by more than [`AUTO_MIN_GAIN`]. Returns the choice and why.
fn fit_auto(samples: &[Vector3<f64>]) -> Result<(MagFit, String), Refusal> {
    let norm = Normalised::new(samples)?;
    let mut best: Option<MagFit> = None;
    let mut notes = Vec::new();
    let mut last_refusal = None;
    // The three fits are independent passes over the same samples: the two richer ones run
    // on threads of their own while this one does the simplest, and the choice is made in
    // order afterwards, so the result is the same as one fit after another.
    let fits = std::thread::scope(|scope| {
        let norm = &norm;
        let diag = scope.spawn(move || fit_normalised(FitKind::Diag, norm));
        let sym = scope.spawn(move || fit_normalised(FitKind::Sym, norm));
        let eye = fit_normalised(FitKind::Eye, norm);
        let joined = |h: std::thread::ScopedJoinHandle<'_, Result<MagFit, Refusal>>,
                      kind: FitKind| {
            h.join().unwrap_or_else(|_| {
                Err(Refusal(format!(
                    "the {} fit failed unexpectedly",
                    kind.name()
                )))
            })
        };
        [
            (FitKind::Eye, eye),
            (FitKind::Diag, joined(diag, FitKind::Diag)),
            (FitKind::Sym, joined(sym, FitKind::Sym)),
        ]
    });
    for (kind, fitted) in fits {
        match fitted {
            Ok(f) => {
                notes.push(format!(
                    "{} residual {:.6} ({:.5} of its field)",
                    kind.name(),
                    f.residual,
                    f.residual / f.field
                ));
                // Compared relative to each fit's field: that is what the fits minimise, so a
                // richer fit's is never above a simpler one's.
                let rel = |m: &MagFit| m.residual / m.field;
                let better = best
                    .as_ref()
                    .is_none_or(|b| rel(&f) < (1.0 - AUTO_MIN_GAIN) * rel(b));
                if better {
                    best = Some(f);
                }
            }
            Err(e) => {
                notes.push(format!("{} refused: {e}", kind.name()));
                last_refusal = Some(e);
            }
        }
    }
    match best {
        Some(f) => {
            let why = format!(
                "{} chosen: the lowest residual of the fits that succeeded, a richer fit counting only if it lowers it by more than {} % ({})",
                f.kind.name(),
                AUTO_MIN_GAIN * 100.0,
                notes.join("; ")
            );
            Ok((f, why))
        }
        None => Err(last_refusal.unwrap_or_else(|| Refusal("no fit succeeded".into()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// MATLAB's `ellipsoid(xc, yc, zc, xr, yr, zr, n)`: the (n+1)^2 points of a unit sphere
    /// on an n x n grid of longitude and latitude (`sphere(n)`), scaled by the radii and moved
    /// to the centre.
    fn matlab_ellipsoid(c: [f64; 3], r: [f64; 3], n: usize) -> Vec<Vector3<f64>> {
        let pi = std::f64::consts::PI;
        let mut pts = Vec::new();
        for i in 0..=n {
            let phi = (-(n as f64) + 2.0 * i as f64) / n as f64 * pi / 2.0;
            for j in 0..=n {
                let theta = (-(n as f64) + 2.0 * j as f64) / n as f64 * pi;
                pts.push(Vector3::new(
                    c[0] + r[0] * phi.cos() * theta.cos(),
                    c[1] + r[1] * phi.cos() * theta.sin(),
                    c[2] + r[2] * phi.sin(),
                ));
            }
        }
        pts
    }

    #[test]
    fn matlab_documented_example() {
        // MATLAB's magcal documentation: the 441 points of ellipsoid(-50,20,100,30,20,50,20)
        // give the offset (-50, 20, 100), the correction diag(1.035744, 1.553616, 0.621447) and
        // the field 30000^(1/3) (the semi-axes' geometric mean). Exact data: 1e-6.
        let pts = matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20);
        assert_eq!(pts.len(), 441);
        for kind in [FitKind::Diag, FitKind::Sym] {
            let f = fit_kind(kind, &pts).expect("fits");
            let want = Matrix3::from_diagonal(&Vector3::new(1.035744, 1.553616, 0.621447));
            assert!(
                (f.offset - Vector3::new(-50.0, 20.0, 100.0)).amax() < 1e-6,
                "{kind:?} {:?}",
                f.offset
            );
            assert!(
                (f.correction - want).amax() < 1e-6,
                "{kind:?} {}",
                f.correction
            );
            assert!(
                (f.field - 30000f64.cbrt()).abs() < 1e-6,
                "{kind:?} {}",
                f.field
            );
            assert!(f.residual < 1e-9);
        }
        let (f, why) = fit_auto(&pts).expect("fits");
        assert_eq!(f.kind, FitKind::Diag, "{why}");
        // A sphere cannot fit it: the eye fit's residual is large.
        let e = fit_kind(FitKind::Eye, &pts).expect("a sphere is always some fit");
        assert!(e.residual > 1.0, "{}", e.residual);
    }

    #[test]
    fn a_stuck_axis_is_named_as_one_not_as_a_turn_about_one_axis() {
        let mut pts = matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20);
        for p in &mut pts {
            p.y = 17.0;
        }
        for kind in [FitKind::Eye, FitKind::Diag, FitKind::Sym] {
            let e = fit_kind(kind, &pts).unwrap_err();
            assert!(e.0.contains("axis my reads 17 in every sample"), "{e}");
            assert!(!e.0.contains("one axis only"), "{e}");
        }
    }

    #[test]
    fn one_orientation_is_named_and_no_refused_fit_is_advised() {
        // Held still: the field of one attitude with noise of 0.2 % of its size.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0, 0.1).expect("valid");
        let pts: Vec<Vector3<f64>> = (0..500)
            .map(|_| {
                Vector3::new(20.0, -5.0, 45.0)
                    + Vector3::new(
                        noise.sample(&mut rng),
                        noise.sample(&mut rng),
                        noise.sample(&mut rng),
                    )
            })
            .collect();
        for kind in [FitKind::Eye, FitKind::Diag, FitKind::Sym] {
            let e = fit_kind(kind, &pts).unwrap_err();
            assert!(e.0.contains("stayed in one orientation"), "{e}");
            assert!(!e.0.contains("--fit"), "{e}");
        }
        // Where a simpler fit is advised, it is one that these samples determine.
        let pts = matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20);
        let norm = Normalised::new(&pts).unwrap();
        let advised = advise_simpler(FitKind::Sym, &norm, undetermined(FitKind::Sym));
        assert!(advised.0.contains("--fit diag or eye"), "{advised}");
    }

    /// A distorted field: truth W (symmetric, det 1), offset, strength, and unit directions
    /// spread over the sphere, with Gaussian noise of `sigma` on each axis.
    fn distorted(
        rng: &mut rand_chacha::ChaCha8Rng,
        n: usize,
        s: &Matrix3<f64>,
        b: &Vector3<f64>,
        f: f64,
        sigma: f64,
    ) -> Vec<Vector3<f64>> {
        let unit = Normal::new(0.0, 1.0).expect("valid");
        let noise = Normal::new(0.0, sigma).expect("valid");
        (0..n)
            .map(|_| {
                let d =
                    Vector3::new(unit.sample(rng), unit.sample(rng), unit.sample(rng)).normalize();
                s * (d * f)
                    + b
                    + Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng))
            })
            .collect()
    }

    #[test]
    fn monte_carlo_recovers_offset_shape_and_field_within_their_standard_errors() {
        // Full soft iron (a rotation times a stretch: only its symmetric part is
        // determinable), hard iron, 0.3 uT noise on a 48 uT field, 400 samples, 150 seeded
        // runs. Each estimate's error divided by its standard error should be a standard
        // normal: the RMS of those z-scores within 0.75..1.3 (150 runs give the RMS of a
        // standard normal to about +-6 %; the delta method's and the Jacobian's
        // approximations are allowed the rest), and no |z| beyond 5.
        let rot = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.5).into_inner();
        let stretch = Matrix3::new(1.2, 0.1, -0.05, 0.1, 0.9, 0.08, -0.05, 0.08, 1.05);
        let s = rot * stretch;
        let b = Vector3::new(12.0, -30.0, 5.0);
        let f_true = 48.0;
        // What a fit of magnitudes determines: W = sqrt(S^-T S^-1) = sqrt((S S')^-1)
        // normalised to det 1, and
        // F scaled by det(S)^(1/3).
        let q = (s * s.transpose()).try_inverse().expect("regular");
        let w_true = sqrt_pd(&q).expect("pd");
        let scale = w_true.determinant().cbrt();
        let (w_true, f_eff) = (w_true / scale, f_true / scale);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        let (mut zs_b, mut zs_w, mut zs_f) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..150 {
            let pts = distorted(&mut rng, 400, &s, &b, f_true, 0.3);
            let fit = fit_kind(FitKind::Sym, &pts).expect("fits");
            for i in 0..3 {
                zs_b.push((fit.offset[i] - b[i]) / fit.offset_std_err[i]);
            }
            for i in 0..9 {
                zs_w.push((fit.correction[i] - w_true[i]) / fit.correction_std_err[i]);
            }
            zs_f.push((fit.field - f_eff) / fit.field_std_err);
            // Corrected magnitudes within the noise of the field: RMS of |m| - F about 0.3.
            assert!(
                fit.residual < 0.4 && fit.residual > 0.2,
                "residual {}",
                fit.residual
            );
        }
        for (name, zs) in [("offset", &zs_b), ("correction", &zs_w), ("field", &zs_f)] {
            let rms = (zs.iter().map(|z| z * z).sum::<f64>() / zs.len() as f64).sqrt();
            let worst = zs.iter().map(|z| z.abs()).fold(0.0, f64::max);
            eprintln!(
                "{name}: z RMS {rms:.3}, largest |z| {worst:.2} over {} estimates",
                zs.len()
            );
            assert!(
                (0.75..1.3).contains(&rms) && worst < 5.0,
                "{name}: z RMS {rms}, largest {worst}"
            );
        }
    }

    #[test]
    fn refusals_say_what_to_do() {
        let pts = matlab_ellipsoid([-50.0, 20.0, 100.0], [30.0, 20.0, 50.0], 20);
        let few = fit_kind(FitKind::Sym, &pts[..10]).expect_err("too few");
        assert!(
            few.0.contains("10 samples: a fit needs at least 30"),
            "{few}"
        );
        // A turn about z only: a circle, on a plane (mz with a little noise, as a working
        // axis has).
        let circle: Vec<_> = (0..200)
            .map(|k| {
                let a = k as f64 * 0.0314;
                let noise = 0.01 * ((k * 7919) % 13) as f64 / 13.0;
                Vector3::new(20.0 * a.cos() + 3.0, 20.0 * a.sin(), -40.0 + noise)
            })
            .collect();
        for kind in [FitKind::Eye, FitKind::Diag, FitKind::Sym] {
            let e = fit_kind(kind, &circle).expect_err("planar");
            assert!(e.0.contains("lie close to a plane"), "{e}");
        }
        // Two circles (turns about x and about y): the diagonal ellipsoid is determined,
        // the xy term of the symmetric one is not.
        let mut two = Vec::new();
        for k in 0..200 {
            let a = k as f64 * std::f64::consts::TAU / 200.0;
            two.push(Vector3::new(0.0, 20.0 * a.cos(), 30.0 * a.sin()));
            two.push(Vector3::new(25.0 * a.cos(), 0.0, 30.0 * a.sin()));
        }
        assert!(fit_kind(FitKind::Diag, &two).is_ok());
        let e = fit_kind(FitKind::Sym, &two).expect_err("undetermined");
        assert!(e.0.contains("do not determine a sym fit"), "{e}");
        let (f, _) = fit_auto(&two).expect("auto falls back on what is determined");
        assert_eq!(f.kind, FitKind::Diag);
        // Dead magnetometer; values beyond the range of its statistics.
        let dead = vec![Vector3::new(1.0, 2.0, 3.0); 50];
        assert!(
            fit_kind(FitKind::Eye, &dead)
                .expect_err("dead")
                .0
                .contains("the same in every sample")
        );
        let huge: Vec<_> = pts.iter().map(|p| p * 1e160).collect();
        assert!(
            fit_kind(FitKind::Eye, &huge)
                .expect_err("huge")
                .0
                .contains("beyond")
        );
    }

    #[test]
    fn coverage_counts_the_cells_the_directions_reach() {
        let pts = matlab_ellipsoid([0.0; 3], [1.0; 3], 20);
        assert_eq!(coverage(&pts, &Vector3::zeros()), 1.0);
        let one = vec![Vector3::new(1.0, 0.2, 0.1); 5];
        assert_eq!(coverage(&one, &Vector3::zeros()), 0.05);
    }
}
