//! PX4's parameters for what gyrocal fits (PX4-Autopilot's `sensors` module and its thermal
//! compensation, `src/modules/temperature_compensation`).

use std::fmt::Write as _;

use nalgebra::Vector3;

use crate::thermal::ThermalFit;

/// PX4's gyro thermal calibration parameters (`TC_G0_*`), as `param set` lines for its shell.
/// PX4 subtracts `X0 + X1 dT + X2 dT^2 + X3 dT^3`, `dT = clamp(T, TMIN, TMAX) - TREF`, from
/// the gyro's rad/s: the fitted bias and polynomial times `to_rad` (1 for rad/s, pi/180 for deg/s).
pub fn thermal_params(fit: &ThermalFit, to_rad: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# gyrocal thermal calibration as PX4 gyro thermal compensation (rad/s; deg C).\n# Set TC_G0_ID to the gyro's device id (listed by `sensors status`) before use."
    );
    let _ = writeln!(s, "param set TC_G_ENABLE 1");
    let _ = writeln!(s, "param set TC_G0_TREF {}", fit.t_ref_c);
    let _ = writeln!(s, "param set TC_G0_TMIN {}", fit.t_min_c);
    let _ = writeln!(s, "param set TC_G0_TMAX {}", fit.t_max_c);
    for k in 0..=3 {
        let c = match k {
            0 => Some(fit.bias),
            _ => fit.poly.get(k - 1).copied(),
        }
        .unwrap_or_else(Vector3::zeros);
        for axis in 0..3 {
            let _ = writeln!(s, "param set TC_G0_X{k}_{axis} {:e}", c[axis] * to_rad);
        }
    }
    s
}
