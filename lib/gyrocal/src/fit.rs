//! The installation-error matrix and zero bias from a rate test (the paper's section 2.2).
//!
//! Each plateau p gives an input rate `u_p = rate_p e_axis` (deg/s, in body axes) and the mean
//! sensor output `m_p` (input units). The model of eq. (1), `m_p = M u_p + w_0`, is linear in
//! its 12 parameters; sensor row r reads `m_p[r] = M[r,:] u_p + w_0[r]`, so the 12-parameter
//! least-squares problem is block-diagonal: three 4-parameter problems with the same design
//! rows `(u_p, 1)`, solved together. Each observation is weighted by the inverse variance of
//! its plateau mean (`n / s^2`), and each block is solved by SVD of the weighted design
//! matrix, never by forming normal equations.
//!
//! Standard errors come from the same SVD, `cov = V S^-2 V^T`, scaled by the block's reduced
//! chi-square (the Birge ratio): the plateau scatter underestimates what moves a plateau mean
//! (bias instability, table ripple, Earth's rate), and the residuals between plateaus show it.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::cal::Calibration;
use crate::error::{Error, Result};
use crate::linalg;
use crate::plan::BodyAxis;

/// Earth's rotation rate, deg/s (sidereal: 7.2921159e-5 rad/s).
pub const EARTH_RATE_DPS: f64 = 7.292_115_9e-5 * 180.0 / std::f64::consts::PI;

/// Statistics of one plateau, in the sensor's input unit.
#[derive(Debug, Clone, PartialEq)]
pub struct PlateauStats {
    /// The plateau's seg number (the event log's, or the order `--auto` found them in).
    pub seg: i64,
    /// The body axis the table turned about.
    pub axis: BodyAxis,
    /// The commanded rate, deg/s.
    pub rate_dps: f64,
    /// Samples on the plateau after trimming.
    pub count: usize,
    /// The mean reading of each sensor axis.
    pub mean: [f64; 3],
    /// The standard deviation of each sensor axis's readings.
    pub std: [f64; 3],
    /// The mean body-frame Earth rate over the plateau, deg/s, when it is removed (gyro-fitk
    /// `--latitude`); zero otherwise. It adds to the plateau's input: `w_b = rate e_axis + earth`.
    pub earth_dps: [f64; 3],
}

/// What must hold before a fit is attempted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Fewer samples than this on a plateau is an error.
    pub min_samples: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options { min_samples: 20 }
    }
}

/// The fit: the calibration, its uncertainties and the residual of every plateau.
#[derive(Debug, Clone)]
pub struct Fit {
    /// `M`: rows sensor axes, columns body axes (eq. 1).
    pub matrix: Matrix3<f64>,
    /// `w_0`, the zero bias.
    pub bias: Vector3<f64>,
    /// The standard errors of `M`'s elements.
    pub se_matrix: Matrix3<f64>,
    /// The standard errors of `w_0`'s elements.
    pub se_bias: Vector3<f64>,
    /// Per plateau, measured minus modelled mean (input units).
    pub residuals: Vec<[f64; 3]>,
    /// Per sensor axis, the RMS residual (input units).
    pub rms: [f64; 3],
    /// Per sensor axis, the reduced chi-square of the weighted fit.
    pub chi2_red: [f64; 3],
}

/// Fits `M` and `w_0` to plateaus. The errors say what the data lacks: a plateau with too few
/// samples, too few plateaus, or inputs that do not separate three axes and a bias.
pub fn fit(plateaus: &[PlateauStats], opts: Options) -> Result<Fit> {
    check_plateaus(plateaus, opts)?;
    check_sensor_axes(plateaus)?;
    let n = plateaus.len();
    let design = design(plateaus);
    let design_svd = linalg::svd(design.clone()).map_err(|e| Error::data("plateaus", e.0))?;
    if linalg::rcond(&design_svd) <= 1e-9 {
        return Err(Error::data(
            "plateaus",
            "the rates do not separate scale from bias: give at least two different rates about one axis (or a plateau at rest)",
        ));
    }
    let mut fit = Fit {
        matrix: Matrix3::zeros(),
        bias: Vector3::zeros(),
        se_matrix: Matrix3::zeros(),
        se_bias: Vector3::zeros(),
        residuals: vec![[0.0; 3]; n],
        rms: [0.0; 3],
        chi2_red: [0.0; 3],
    };
    for r in 0..3 {
        fit_row(plateaus, &design, r, &mut fit)?;
    }
    fit.check_rows()?;
    Ok(fit)
}

/// Refuses plateaus that cannot give the 12 parameters: too few samples on one, no turn
/// about a body axis, fewer than five, or statistics that are not numbers.
fn check_plateaus(plateaus: &[PlateauStats], opts: Options) -> Result<()> {
    for p in plateaus {
        if p.count < opts.min_samples {
            return Err(Error::data(
                format!("seg {}", p.seg),
                format!(
                    "{} samples on this plateau, at least {} are needed (a longer dwell or a smaller --trim-s)",
                    p.count, opts.min_samples
                ),
            ));
        }
    }
    let mut missing: Vec<&str> = Vec::new();
    for a in [BodyAxis::X, BodyAxis::Y, BodyAxis::Z] {
        if !plateaus.iter().any(|p| p.axis == a && p.rate_dps != 0.0) {
            missing.push(a.name());
        }
    }
    if !missing.is_empty() {
        return Err(Error::data(
            "plateaus",
            format!(
                "no plateau turns about body {}: the matrix column(s) of that axis cannot be found",
                missing.join(", ")
            ),
        ));
    }
    let n = plateaus.len();
    // 4 unknowns per row, and at least one degree of freedom for the uncertainties.
    if n < 5 {
        return Err(Error::data(
            "plateaus",
            format!(
                "{n} plateau(s); the 12-parameter fit needs at least 5 (4 per sensor row, and one more to judge the fit)"
            ),
        ));
    }
    for p in plateaus {
        let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        if !(p.rate_dps.is_finite() && finite(&p.mean) && finite(&p.std) && finite(&p.earth_dps)) {
            return Err(Error::data(
                format!("seg {}", p.seg),
                "the plateau's statistics are not finite numbers",
            ));
        }
    }
    Ok(())
}

/// Refuses a sensor axis whose means leave the range of f64 or that reads the same on
/// every plateau.
fn check_sensor_axes(plateaus: &[PlateauStats]) -> Result<()> {
    for (r, name) in SENSOR_AXES.iter().enumerate() {
        let largest = plateaus.iter().map(|p| p.mean[r].abs()).fold(0.0, f64::max);
        if let Some(what) = linalg::magnitude_problem(largest) {
            return Err(Error::data(
                "plateaus",
                format!("sensor axis {name}: the plateau means {what}"),
            ));
        }
        let first = plateaus[0].mean[r];
        if plateaus
            .iter()
            .all(|p| p.mean[r] == first && p.std[r] == 0.0)
        {
            return Err(Error::data(
                "plateaus",
                format!(
                    "sensor axis {name} does not respond: constant ({first}) on every plateau (a dead axis, or a cable that lost it)"
                ),
            ));
        }
    }
    Ok(())
}

/// The weight of each plateau in the fit of sensor axis `r`: one over the standard error of
/// its mean. A plateau with no scatter at all (a noiseless simulation, a quantised constant)
/// would get an infinite weight, so that error is floored at a small fraction of the
/// largest; when no plateau has any scatter, all weigh the same.
pub fn row_weights(plateaus: &[PlateauStats], r: usize) -> Vec<f64> {
    let sigma: Vec<f64> = plateaus
        .iter()
        .map(|p| p.std[r] / (p.count as f64).sqrt())
        .collect();
    let largest = sigma.iter().cloned().fold(0.0, f64::max);
    if largest > 0.0 {
        let floor = largest * 1e-6;
        sigma.iter().map(|s| 1.0 / s.max(floor)).collect()
    } else {
        vec![1.0; plateaus.len()]
    }
}

/// The rate test's design: one row a plateau, the body rate about x, y, z (the table's rate
/// about the plateau's axis plus Earth's) and 1 for the bias.
pub fn design(plateaus: &[PlateauStats]) -> DMatrix<f64> {
    DMatrix::from_fn(plateaus.len(), 4, |i, j| {
        let p = &plateaus[i];
        if j == 3 {
            1.0
        } else if j == p.axis.index() {
            p.rate_dps + p.earth_dps[j]
        } else {
            p.earth_dps[j]
        }
    })
}

/// Row R of `M` and `w_0[R]`: the weighted least-squares solution of DESIGN against the
/// plateau means of sensor axis R, its standard errors scaled by the Birge ratio, written
/// into FIT with the row's residuals, RMS and reduced chi-square.
fn fit_row(
    plateaus: &[PlateauStats],
    design: &DMatrix<f64>,
    r: usize,
    fit: &mut Fit,
) -> Result<()> {
    let n = plateaus.len();
    let refused =
        |e: linalg::Refused| Error::data("fit", format!("sensor axis {}: {e}", SENSOR_AXES[r]));
    let w = row_weights(plateaus, r);
    let a = DMatrix::from_fn(n, 4, |i, j| design[(i, j)] * w[i]);
    let b = DVector::from_fn(n, |i, _| plateaus[i].mean[r] * w[i]);
    let svd = linalg::svd(a).map_err(refused)?;
    let x = linalg::lstsq(&svd, &b, 1e-12).map_err(refused)?;
    let mut ss = 0.0;
    let mut rss = 0.0;
    for (i, p) in plateaus.iter().enumerate() {
        let model = (0..3).map(|c| design[(i, c)] * x[c]).sum::<f64>() + x[3];
        fit.residuals[i][r] = p.mean[r] - model;
        ss += fit.residuals[i][r].powi(2);
        rss += (fit.residuals[i][r] * w[i]).powi(2);
    }
    let dof = (n - 4) as f64;
    fit.chi2_red[r] = rss / dof;
    // cov = V S^-2 V^T of the weighted problem, times the Birge ratio.
    let v_t = svd
        .v_t
        .as_ref()
        .ok_or_else(|| Error::data("fit", "SVD without V"))?;
    let s_inv2 = svd.singular_values.map(|s| 1.0 / (s * s));
    let cov = v_t.transpose() * DMatrix::from_diagonal(&s_inv2) * v_t * fit.chi2_red[r];
    for c in 0..3 {
        fit.matrix[(r, c)] = x[c];
        fit.se_matrix[(r, c)] = cov[(c, c)].sqrt();
    }
    fit.bias[r] = x[3];
    fit.se_bias[r] = cov[(3, 3)].sqrt();
    fit.rms[r] = (ss / n as f64).sqrt();
    Ok(())
}

/// The sensor axes' names, in row order.
const SENSOR_AXES: [&str; 3] = ["x", "y", "z"];

impl Fit {
    /// Refuses a sensor axis that moves with nothing (noise about a constant): it fits a row
    /// of `M` near zero, and the correction would divide by it; and parameters or errors
    /// that are not finite.
    fn check_rows(&self) -> Result<()> {
        // The largest element, not the Euclidean norm, which underflows on tiny rows.
        let row_norm = |r: usize| self.matrix.row(r).amax();
        let strongest = (0..3).map(row_norm).fold(0.0, f64::max);
        for (r, name) in SENSOR_AXES.iter().enumerate() {
            if row_norm(r).is_nan() || row_norm(r) <= 1e-6 * strongest {
                return Err(Error::data(
                    "fit",
                    format!(
                        "sensor axis {name} does not respond to rate: the largest element of its row of M is {:.3e}, against {:.3e} for the strongest axis",
                        row_norm(r),
                        strongest
                    ),
                ));
            }
        }
        let all_finite = self
            .matrix
            .iter()
            .chain(self.bias.iter())
            .all(|v| v.is_finite())
            && self
                .se_matrix
                .iter()
                .chain(self.se_bias.iter())
                .all(|v| v.is_finite());
        if !all_finite {
            return Err(Error::data(
                "fit",
                "the fit's parameters or their errors are not finite numbers",
            ));
        }
        Ok(())
    }

    /// The calibration of this fit.
    pub fn calibration(&self, input_unit: &str) -> Result<Calibration> {
        Calibration::fitted(self.matrix, self.bias, input_unit, "fit")
    }
}

/// What gyro-fitk writes of a rate-test fit into the calibration file beside `matrix` and
/// `bias` (extra keys, contract section 2): one type, so that no program assembles the file's
/// sections by hand and a reader can take them back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RateTestSections {
    /// Standard errors of `matrix` and `bias`.
    pub stderr: StdErrors,
    /// How the fit was made and how well it fits.
    pub fit: FitSummary,
    /// Every plateau's statistics and residual.
    pub plateaus: Vec<PlateauRecord>,
    /// The recording fitted, as errors name it.
    pub source: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// Earth's rate, when it was removed from the inputs.
    pub earth_rate: Option<EarthRateRemoved>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// The plateaus, when `--auto` found them.
    pub auto: Option<AutoPlateaus>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
/// The standard errors of a calibration's matrix and bias.
pub struct StdErrors {
    /// Of each element of `matrix`, in its place.
    pub matrix: [[f64; 3]; 3],
    /// Of each element of `bias`.
    pub bias: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
/// How a rate-test fit was made and how well it fits.
pub struct FitSummary {
    /// The method, in words ([`FIT_METHOD`]).
    pub method: String,
    /// Per sensor axis, input units.
    pub rms: [f64; 3],
    /// Per sensor axis, the reduced chi-square.
    pub chi2_red: [f64; 3],
    /// Seconds trimmed from each end of every plateau.
    pub trim_s: f64,
}

/// One plateau's statistics and residual (input units), as the file lists them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlateauRecord {
    /// The plateau's seg number.
    pub seg: i64,
    /// The body axis turned about.
    pub axis: BodyAxis,
    /// The commanded rate, deg/s.
    pub rate: f64,
    /// Samples on the plateau.
    pub n: usize,
    /// The mean reading of each sensor axis.
    pub mean: [f64; 3],
    /// The standard deviation of each sensor axis's readings.
    pub std: [f64; 3],
    /// Measured minus modelled mean, each sensor axis.
    pub residual: [f64; 3],
}

/// Earth's rate as it was removed (gyro-fitk `--latitude`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EarthRateRemoved {
    /// Always true: the record exists when the rate was removed.
    pub removed: bool,
    /// The site's latitude, degrees north.
    pub latitude_deg: f64,
    /// The heading of the table's outer axis, degrees clockwise from north.
    pub table_heading_deg: f64,
    /// Per plateau, body frame, deg/s.
    pub per_plateau_dps: Vec<[f64; 3]>,
}

/// The plateaus `--auto` found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AutoPlateaus {
    /// How the plateaus were found, in words.
    pub method: String,
    /// The plateaus, in order.
    pub windows: Vec<AutoWindow>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
/// One plateau `--auto` found.
pub struct AutoWindow {
    /// Its seg number, in the order found.
    pub seg: u32,
    /// The body axis it was taken to turn about.
    pub axis: BodyAxis,
    /// The rate it was taken to be, deg/s.
    pub rate: f64,
    /// Where it starts, seconds of the recording.
    pub start_t: f64,
    /// Where it ends, seconds of the recording.
    pub end_t: f64,
}

/// The method a [`FitSummary`] names.
pub const FIT_METHOD: &str = "weighted least squares by SVD, 12 parameters, weights n/s^2 per plateau, errors scaled by reduced chi-square";

impl RateTestSections {
    /// The sections of `fit` on `plateaus` (in the order the fit took them).
    pub fn new(fit: &Fit, plateaus: &[PlateauStats], trim_s: f64, source: &str) -> Self {
        let rows = |m: &Matrix3<f64>| std::array::from_fn(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]]);
        RateTestSections {
            stderr: StdErrors {
                matrix: rows(&fit.se_matrix),
                bias: [fit.se_bias.x, fit.se_bias.y, fit.se_bias.z],
            },
            fit: FitSummary {
                method: FIT_METHOD.to_string(),
                rms: fit.rms,
                chi2_red: fit.chi2_red,
                trim_s,
            },
            plateaus: plateaus
                .iter()
                .zip(&fit.residuals)
                .map(|(p, r)| PlateauRecord {
                    seg: p.seg,
                    axis: p.axis,
                    rate: p.rate_dps,
                    n: p.count,
                    mean: p.mean,
                    std: p.std,
                    residual: *r,
                })
                .collect(),
            source: source.to_string(),
            earth_rate: None,
            auto: None,
        }
    }

    /// Writes the sections into `cal`'s extra keys, in the order of this type's fields.
    pub fn write_into(&self, cal: &mut Calibration) {
        // Plain data with finite numbers: it serialises to an object.
        if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(self) {
            cal.extra.extend(m);
        }
    }
}

/// The figures a gyro test report gives per axis (IEEE Std 952-style), from a fit and its
/// plateaus.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisFigures {
    /// The body axis of these figures.
    pub axis: BodyAxis,
    /// M's diagonal element: input units per deg/s.
    pub scale: f64,
    /// Largest residual of the axis's own plateaus from the fitted line, ppm of full scale.
    pub nonlinearity_ppm: f64,
    /// Scale fitted on positive rates minus that on negative ones, over their mean, in ppm;
    /// `None` unless the axis was measured at both signs.
    pub asymmetry_ppm: Option<f64>,
    /// Misalignment of this sensor axis towards the two other body axes, mrad (`M[r][c] / M[r][r]`).
    pub misalignment_mrad: [(BodyAxis, f64); 2],
    /// Zero bias, input units.
    pub bias: f64,
    /// Zero bias, deg/s.
    pub bias_dps: f64,
}

/// The figures of every body axis.
pub fn axis_figures(fit: &Fit, plateaus: &[PlateauStats]) -> Vec<AxisFigures> {
    let axes = [BodyAxis::X, BodyAxis::Y, BodyAxis::Z];
    axes.iter()
        .map(|&a| {
            let r = a.index();
            let scale = fit.matrix[(r, r)];
            let own: Vec<(usize, &PlateauStats)> = plateaus
                .iter()
                .enumerate()
                .filter(|(_, p)| p.axis == a)
                .collect();
            let full_scale = own
                .iter()
                .map(|(_, p)| p.rate_dps.abs())
                .fold(0.0, f64::max)
                * scale.abs();
            let worst = own
                .iter()
                .map(|(i, _)| fit.residuals[*i][r].abs())
                .fold(0.0, f64::max);
            let nonlinearity_ppm = if full_scale > 0.0 {
                worst / full_scale * 1e6
            } else {
                0.0
            };
            // Slopes through the fitted bias, each side alone: sum(u (m - b)) / sum(u^2).
            let side = |positive: bool| -> Option<f64> {
                let (mut num, mut den) = (0.0, 0.0);
                for (_, p) in own
                    .iter()
                    .filter(|(_, p)| (p.rate_dps > 0.0) == positive && p.rate_dps != 0.0)
                {
                    num += p.rate_dps * (p.mean[r] - fit.bias[r]);
                    den += p.rate_dps * p.rate_dps;
                }
                (den > 0.0).then(|| num / den)
            };
            let asymmetry_ppm = match (side(true), side(false)) {
                (Some(kp), Some(kn)) => Some((kp - kn) / ((kp + kn) / 2.0) * 1e6),
                _ => None,
            };
            let others: Vec<BodyAxis> = axes.iter().copied().filter(|&b| b != a).collect();
            let mis = [
                (others[0], fit.matrix[(r, others[0].index())] / scale * 1e3),
                (others[1], fit.matrix[(r, others[1].index())] / scale * 1e3),
            ];
            AxisFigures {
                axis: a,
                scale,
                nonlinearity_ppm,
                asymmetry_ppm,
                misalignment_mrad: mis,
                bias: fit.bias[r],
                bias_dps: fit.bias[r] / scale,
            }
        })
        .collect()
}

/// One row of the paper's Table 1 for one axis: the input, the reading with a nominal scale
/// ("before") and with the fitted calibration ("after"), and both errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableRow {
    /// The body axis turned about.
    pub axis: BodyAxis,
    /// The rate the table turned at, deg/s.
    pub input_dps: f64,
    /// The reading with the nominal scale, deg/s.
    pub before_dps: f64,
    /// The reading with the fitted calibration, deg/s.
    pub after_dps: f64,
}

impl TableRow {
    /// The reading's error with the nominal scale, deg/s.
    pub fn before_error(&self) -> f64 {
        self.before_dps - self.input_dps
    }
    /// The reading's error with the fitted calibration, deg/s.
    pub fn after_error(&self) -> f64 {
        self.after_dps - self.input_dps
    }
}

/// Table 1 for every plateau: "before" is `(mean - offset) / scale` per sensor axis with the
/// nominal (datasheet) scale and offset; "after" applies the calibration to the plateau mean
/// (less Earth's rate along the axis when it was removed, so that it compares with the table's).
pub fn table1(
    cal: &Calibration,
    plateaus: &[PlateauStats],
    nominal_scale: [f64; 3],
    nominal_offset: [f64; 3],
) -> Vec<TableRow> {
    plateaus
        .iter()
        .map(|p| {
            let r = p.axis.index();
            let after = cal.correct_gyro(p.mean, None);
            TableRow {
                axis: p.axis,
                input_dps: p.rate_dps,
                before_dps: (p.mean[r] - nominal_offset[r]) / nominal_scale[r],
                after_dps: after[r] - p.earth_dps[r],
            }
        })
        .collect()
}

/// Where a dual-axis table stands, for Earth-rate removal: its site's latitude and the heading
/// (azimuth, clockwise from north) of its outer axis 2. The table's frame has axis 2 along x,
/// the inner axis 1 along z (up when axis 2 is at 0 deg), and y = z x x; the body frame is the
/// table's rotated as `Rx(angle2) Rz(angle1)` (the mounting of `lib/sim/src/lib.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    /// The site's latitude, degrees north.
    pub latitude_deg: f64,
    /// The heading of the outer axis 2, degrees clockwise from north.
    pub table_heading_deg: f64,
}

/// The mean body-frame Earth rate, deg/s, over `[from_s, to_s]` seconds after a plateau's
/// `settled`, when table axis `table_axis` turns at `rate_dps` from `angles_deg` (both axes at
/// `settled`). The component along the turning axis is constant; the two across it turn with
/// the table and average out only over whole turns, which is why the angles are needed.
pub fn plateau_earth_rate(
    site: Site,
    table_axis: u8,
    angles_deg: [f64; 2],
    rate_dps: f64,
    from_s: f64,
    to_s: f64,
) -> [f64; 3] {
    use nalgebra::Rotation3;
    let (lat, psi) = (
        site.latitude_deg.to_radians(),
        site.table_heading_deg.to_radians(),
    );
    let earth_enu = Vector3::new(0.0, lat.cos(), lat.sin()) * EARTH_RATE_DPS;
    // Table frame in ENU: x = axis 2 at azimuth psi, z = up.
    let h = Matrix3::from_columns(&[
        Vector3::new(psi.sin(), psi.cos(), 0.0),
        Vector3::new(-psi.cos(), psi.sin(), 0.0),
        Vector3::z(),
    ]);
    let earth_table = h.transpose() * earth_enu;
    // The midpoint rule over 2,000 steps: below 1e-7 of the rate for any plateau.
    const STEPS: usize = 2000;
    let mut sum = Vector3::zeros();
    for k in 0..STEPS {
        let t = from_s + (to_s - from_s) * (k as f64 + 0.5) / STEPS as f64;
        let mut a = angles_deg;
        a[usize::from(table_axis == 2)] += rate_dps * t;
        let c = Rotation3::from_axis_angle(&Vector3::x_axis(), a[1].to_radians())
            * Rotation3::from_axis_angle(&Vector3::z_axis(), a[0].to_radians());
        sum += c.inverse() * earth_table;
    }
    let m = sum / STEPS as f64;
    [m.x, m.y, m.z]
}

/// The paper's Table 1 (Cao & Zhang, Z axis, deg/s): input, before, after.
pub const PAPER_TABLE1: [(f64, f64, f64); 12] = [
    (-100.0, -97.2562, -100.0052),
    (-80.0, -78.9821, -80.0624),
    (-60.0, -59.1321, -60.0451),
    (-40.0, -38.6261, -40.0405),
    (-20.0, -17.2652, -19.9959),
    (-10.0, -9.1515, -10.0024),
    (10.0, 9.7265, 10.0168),
    (20.0, 18.6247, 20.0025),
    (40.0, 39.1675, 40.0068),
    (60.0, 59.1564, 60.0054),
    (80.0, 79.4298, 79.9926),
    (100.0, 98.4871, 100.0098),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn earth_rate_over_whole_turns_is_its_component_along_the_axis() {
        // At 45 deg N with axis 2 pointing east, the table's z is up: a whole number of turns
        // about axis 1 leaves only the vertical component, sin(45) of Earth's rate; about
        // axis 2 (east), nothing. Half a turn about axis 1 from 0 deg averages the north
        // component over 180 deg: (2/pi) of it, along body x.
        let site = Site {
            latitude_deg: 45.0,
            table_heading_deg: 90.0,
        };
        let we = EARTH_RATE_DPS;
        let s45 = std::f64::consts::FRAC_1_SQRT_2;
        let z = plateau_earth_rate(site, 1, [0.0, 0.0], 36.0, 0.0, 20.0);
        assert!((z[0]).abs() < 1e-9 * we && z[1].abs() < 1e-9 * we, "{z:?}");
        assert!((z[2] - we * s45).abs() < 1e-9 * we);
        let x = plateau_earth_rate(site, 2, [0.0, 0.0], -72.0, 0.0, 10.0);
        assert!(x.iter().all(|v| v.abs() < 1e-9 * we), "{x:?}");
        let half = plateau_earth_rate(site, 1, [0.0, 0.0], 18.0, 0.0, 10.0);
        // In the body the north component is N (sin a1, cos a1, 0): over a1 from 0 to 180 deg
        // its mean is (2/pi) N along x and nothing along y.
        assert!(
            (half[0] - we * s45 * 2.0 / std::f64::consts::PI).abs() < 1e-7 * we,
            "{half:?}"
        );
        assert!(half[1].abs() < 1e-7 * we, "{half:?}");
    }

    fn plateaus(m: &Matrix3<f64>, b: &Vector3<f64>, rates: &[f64]) -> Vec<PlateauStats> {
        let mut out = Vec::new();
        for a in [BodyAxis::X, BodyAxis::Y, BodyAxis::Z] {
            for &r in rates {
                let mut u = Vector3::zeros();
                u[a.index()] = r;
                let mean = m * u + b;
                out.push(PlateauStats {
                    seg: out.len() as i64,
                    axis: a,
                    rate_dps: r,
                    count: 2000,
                    mean: [mean.x, mean.y, mean.z],
                    std: [1.0; 3],
                    earth_dps: [0.0; 3],
                });
            }
        }
        out
    }

    #[test]
    fn exact_plateaus_give_the_model_back() {
        // Noiseless plateau means of a known instrument: the fit must return it to rounding
        // (the weighted design is well conditioned: relative 1e-10 is far above rounding).
        let m = Matrix3::new(17.77, 0.01, -0.2, 0.3, 49.4, 0.05, -0.07, 0.12, 17.82);
        let b = Vector3::new(-22.67, 100.717, -44.6);
        let p = plateaus(&m, &b, &[-100.0, -50.0, 10.0, 100.0]);
        let f = fit(&p, Options::default()).unwrap();
        assert!(
            (f.matrix - m).abs().max() < 1e-10 * 50.0,
            "{}",
            f.matrix - m
        );
        // The means reach 5,000 counts: 1e-10 of that for the bias.
        assert!((f.bias - b).abs().max() < 1e-10 * 5000.0);
        assert!(f.rms.iter().all(|r| *r < 1e-10 * 5000.0), "{:?}", f.rms);
    }

    #[test]
    fn identifiability_errors_say_what_is_missing() {
        let m = Matrix3::identity() * 10.0;
        let b = Vector3::zeros();
        let mut p = plateaus(&m, &b, &[-100.0, 100.0]);
        let few = [p[0].clone(), p[1].clone(), p[2].clone(), p[5].clone()];
        assert!(
            fit(&few, Options::default())
                .unwrap_err()
                .what()
                .contains("4 plateau(s); the 12-parameter fit needs at least 5")
        );
        let no_y: Vec<_> = p
            .iter()
            .filter(|q| q.axis != BodyAxis::Y)
            .cloned()
            .collect();
        assert!(
            fit(&no_y, Options::default())
                .unwrap_err()
                .what()
                .contains("no plateau turns about body y")
        );
        let one_rate = plateaus(&m, &b, &[50.0]);
        let mut one_rate_more = one_rate.clone();
        one_rate_more.extend(one_rate.iter().cloned());
        assert!(
            fit(&one_rate_more, Options::default())
                .unwrap_err()
                .what()
                .contains("do not separate scale from bias")
        );
        p[3].count = 5;
        let e = fit(&p, Options::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "seg 3: 5 samples on this plateau, at least 20 are needed (a longer dwell or a smaller --trim-s)"
        );
    }

    /// Degenerate plateaus (zero, constant, quantised, huge, tiny, rank-deficient)
    /// end in a message that names the sensor axis and what is wrong, or in a finite fit;
    /// never a hang in the SVD (the constant axis with no scatter once spun for ever there).
    #[test]
    fn degenerate_plateaus_are_refused_or_fitted() {
        let m = Matrix3::new(17.77, 0.01, -0.2, 0.3, 49.4, 0.05, -0.07, 0.12, 17.82);
        let b = Vector3::new(-22.67, 100.717, -44.6);
        let rates = [-100.0, -50.0, 10.0, 100.0];
        let refused = |p: &[PlateauStats], want: &str| {
            let e = fit(p, Options::default()).expect_err(want);
            assert_eq!(e.kind(), crate::error::Kind::Data, "{e}");
            assert!(e.to_string().contains(want), "got {e}, want {want}");
        };
        // A dead sensor axis y: zero, or stuck at a constant, with no scatter.
        for stuck in [0.0, 812.0] {
            let mut p = plateaus(&m, &b, &rates);
            for q in &mut p {
                q.mean[1] = stuck;
                q.std[1] = 0.0;
            }
            refused(
                &p,
                &format!("sensor axis y does not respond: constant ({stuck}) on every plateau"),
            );
        }
        // A sensor axis z that is only noise about a constant: its row of M is nothing.
        let mut p = plateaus(&m, &b, &rates);
        for (k, q) in p.iter_mut().enumerate() {
            q.mean[2] = 3.0 + 1e-12 * (k % 3) as f64;
        }
        refused(&p, "sensor axis z does not respond to rate");
        // Every plateau without scatter (a quantised, noiseless instrument): equal weights,
        // the model back to rounding (means up to 5,000 counts: rounding is about 1e-12 of
        // them, and 1e-9 leaves a wide margin, as in `exact_plateaus_give_the_model_back`).
        let mut p = plateaus(&m, &b, &rates);
        for q in &mut p {
            q.std = [0.0; 3];
        }
        let f = fit(&p, Options::default()).unwrap();
        assert!((f.matrix - m).abs().max() < 1e-9, "{}", f.matrix - m);
        // Readings beyond what their squares allow, either way.
        let huge = plateaus(&(m * 1e200), &(b * 1e200), &rates);
        refused(&huge, "sensor axis x: the plateau means holds values up to");
        let tiny = plateaus(&(m * 1e-200), &(b * 1e-200), &rates);
        refused(
            &tiny,
            "sensor axis x: the plateau means holds values no larger than",
        );
        // Large and small but within range: the same fit, scaled (exact means again, so the
        // same rounding margin).
        for scale in [1e100, 1e-80] {
            let p = plateaus(&(m * scale), &(b * scale), &rates);
            let f = fit(&p, Options::default()).unwrap();
            assert!(
                (f.matrix / scale - m).abs().max() < 1e-9,
                "{scale}: {}",
                f.matrix / scale - m
            );
        }
        // Non-finite statistics (a library caller's, not the accumulator's).
        let mut p = plateaus(&m, &b, &rates);
        p[4].std[0] = f64::INFINITY;
        refused(&p, "seg 4: the plateau's statistics are not finite numbers");
        // Rank-deficient: every plateau of one axis at the same rate as the others' (the
        // design cannot separate scale from bias).
        refused(
            &plateaus(&m, &b, &[20.0, 20.0]),
            "do not separate scale from bias",
        );
    }

    #[test]
    fn figures_of_a_known_instrument() {
        // Misalignment M[r][c]/M[r][r]; no nonlinearity or asymmetry in a linear model.
        let m = Matrix3::new(20.0, 0.02, 0.0, 0.0, 50.0, 0.0, 0.0, 0.0, 10.0);
        let p = plateaus(
            &m,
            &Vector3::new(5.0, 0.0, 0.0),
            &[-100.0, -10.0, 10.0, 100.0],
        );
        let f = fit(&p, Options::default()).unwrap();
        let figs = axis_figures(&f, &p);
        assert!(
            (figs[0].misalignment_mrad[0].1 - 1.0).abs() < 1e-9,
            "{:?}",
            figs[0]
        );
        assert_eq!(figs[0].misalignment_mrad[0].0, BodyAxis::Y);
        assert!(figs[0].nonlinearity_ppm < 1e-6 && figs[0].asymmetry_ppm.unwrap().abs() < 1e-6);
        assert!((figs[0].bias_dps - 0.25).abs() < 1e-12);
    }
}
