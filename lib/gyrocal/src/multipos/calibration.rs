//! A solution written as the contract's calibration file.

use super::*;

impl Solution {
    /// The contract's calibration file: `matrix = G^-1`, `bias`, `accel` = `C^-1` and its
    /// bias, and the fit's figures under `multi_position`; `source` names the recording.
    pub fn calibration(&self, input_unit: &str, source: &str) -> crate::Result<Calibration> {
        let sol = self;
        let place = "multi-position fit";
        let inverse = |m: &Matrix3<f64>, what: &str| {
            m.try_inverse().ok_or_else(|| {
                crate::Error::data(place, format!("the {what} correction is singular"))
            })
        };
        let mut cal = Calibration::fitted(
            inverse(&sol.gyro.correction, "gyro")?,
            sol.gyro.bias,
            input_unit,
            place,
        )?;
        let mut a_model = inverse(&sol.accel.correction, "accelerometer")?;
        // The inverse of an upper triangular matrix is upper triangular: zero what rounding left.
        for (r, c) in [(1, 0), (2, 0), (2, 1)] {
            a_model[(r, c)] = 0.0;
        }
        cal.accel = Some(AccelModel::new(a_model, sol.accel.bias, place)?);
        let (k, angles) = sol.accel.scales_and_angles();
        let c_se = sol.accel.correction_std_err;
        cal.extra.insert(
        "multi_position".into(),
        json!({
            "method": "Tedaldi, Pretto and Menegatti (ICRA 2014), as imu_tk: accel a = C (a_raw - b_a), C upper triangular; gyro w = G (w_raw - b_g) in deg/s, integrated between rests",
            "source": source,
            "sample_interval_s": sol.sample_interval_s,
            "integration": match sol.integration {
                Integration::Exact => "exact",
                Integration::Coning => "coning",
            },
            "threshold_multiple": sol.multiple,
            "init_variance_norm": sol.init_variance_norm,
            "thresholds": sol.thresholds.iter().map(|t| json!({
                "multiple": t.multiple,
                "threshold": t.threshold,
                "rests": t.rests,
                "accel_rms_g": t.accel_residual.as_ref().ok(),
                "refused": t.accel_residual.as_ref().err(),
            })).collect::<Vec<_>>(),
            "rests": sol.rests.iter().zip(&sol.accel.residual_after).map(|(r, res)| json!({
                "start_t": r.start_t,
                "end_t": r.end_t,
                "samples": r.end - r.start,
                "accel_residual_g": res,
            })).collect::<Vec<_>>(),
            "turns_residual_deg": sol.gyro.residual_after_deg,
            "accel": {
                "correction": matrix_json(&sol.accel.correction),
                "correction_std_err": [[c_se[0], c_se[1], c_se[2]], [0.0, c_se[3], c_se[4]], [0.0, 0.0, c_se[5]]],
                "bias_std_err": vector_json(&sol.accel.bias_std_err),
                "scale_g_per_unit": vector_json(&k),
                "misalignment_rad": {"yz": angles[0], "zy": angles[1], "zx": angles[2]},
                "rms_g": sol.accel.rms_g(),
            },
            "gyro": {
                "correction": matrix_json(&sol.gyro.correction),
                "correction_std_err": matrix_json(&sol.gyro.correction_std_err),
                "bias_std_err": vector_json(if sol.gyro.bias_std_err.norm() > 0.0 {
                    &sol.gyro.bias_std_err
                } else {
                    &sol.gyro.bias_rest_std_err
                }),
                "bias_refined": sol.gyro.bias_std_err.norm() > 0.0,
                "nominal_scale": sol.gyro.nominal_scale,
                "nominal_scale_from_data": sol.gyro.nominal_from_data,
                "rms_deg": sol.gyro.rms_deg(),
            },
        }),
    );
        Ok(cal)
    }
}
