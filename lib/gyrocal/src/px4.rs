//! PX4's parameters for what gyrocal fits (PX4-Autopilot's `sensors` module and its thermal
//! compensation, `src/modules/temperature_compensation`).

use std::fmt::Write as _;

use nalgebra::Vector3;

use crate::thermal::ThermalFit;

/// m/s^2 per g: PX4's accelerometer parameters are in m/s^2 (contract section 9.2's factor).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// PX4's thermal calibration parameters, as `param set` lines for its shell: the gyro's
/// (`TC_G0_*`) and, with `accel`, the accelerometer's (`TC_A0_*`). PX4 subtracts
/// `X0 + X1 dT + X2 dT^2 + X3 dT^3`, `dT = clamp(T, TMIN, TMAX) - TREF`, from the sensor's
/// reading in SI units: for the gyro the fitted bias and polynomial times `to_rad` (1 for
/// rad/s, pi/180 for deg/s). For the accelerometer, whose reading at rest holds gravity as
/// well as its bias, only the change with temperature: `X0` is 0 (the bias at `TREF` stays for
/// the accelerometer's own calibration, as PX4's script leaves it by fitting each axis less its
/// median) and the polynomial is in g times 9.80665, so that PX4's correction is gyro-apply's.
pub fn thermal_params(fit: &ThermalFit, to_rad: f64, accel: Option<&ThermalFit>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# gyrocal thermal calibration as PX4 thermal compensation (rad/s and m/s^2; deg C).\n# Set TC_G0_ID (and TC_A0_ID) to the sensor's device id (listed by `sensors status`) before use."
    );
    write_sensor(&mut s, "G", fit, fit.bias, to_rad);
    if let Some(a) = accel {
        write_sensor(&mut s, "A", a, Vector3::zeros(), STANDARD_GRAVITY);
    }
    s
}

fn write_sensor(s: &mut String, kind: &str, fit: &ThermalFit, x0: Vector3<f64>, to_si: f64) {
    let _ = writeln!(s, "param set TC_{kind}_ENABLE 1");
    let _ = writeln!(s, "param set TC_{kind}0_TREF {}", fit.t_ref_c);
    let _ = writeln!(s, "param set TC_{kind}0_TMIN {}", fit.t_min_c);
    let _ = writeln!(s, "param set TC_{kind}0_TMAX {}", fit.t_max_c);
    for k in 0..=3 {
        let c = match k {
            0 => Some(x0),
            _ => fit.poly.get(k - 1).copied(),
        }
        .unwrap_or_else(Vector3::zeros);
        for axis in 0..3 {
            let _ = writeln!(s, "param set TC_{kind}0_X{k}_{axis} {:e}", c[axis] * to_si);
        }
    }
}
