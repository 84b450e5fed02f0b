#!/usr/bin/env python3
"""Writes thermal.ulg.params and thermal.ulg.sha256: PX4's thermal calibration of the log that
e2e/tests/px4_thermal.rs writes, computed the way PX4-Autopilot's Tools/process_sensor_caldata.py
(commit 00f5c319563d03d2ce482dbd1b53dff25b5a7f34) computes its gyro 0 and accel 0 parameters:

- the log read with pyulog, the sensor_gyro and sensor_accel instance 0;
- TMIN and TMAX the lowest and highest reported temperature, TREF their middle;
- each axis median-filtered over 31 samples (scipy.signal.medfilt);
- the accelerometer's axes less their median (so that gravity is not a bias);
- each axis resampled into 2000 equal bins of temperature (the mean of each bin's
  temperatures and readings, empty bins dropped);
- a cubic fitted with numpy.polyfit to the bins, X3..X0 its coefficients highest first.

PX4's script is not a PyPI package and this machine cannot fetch it, so its steps are
followed here, in this project's words, rather than the script run. The output is the
script's: QGroundControl's tab-separated `1 1 NAME VALUE TYPE` lines.

Usage: `gyro-sim static --config testdata/sim/px4-thermal.toml --duration 2700 --ulog
thermal.ulg > /dev/null` (what e2e/tests/px4_thermal.rs runs), then
`python3 make_px4_reference.py thermal.ulg` with pyulog 1.3.0, numpy and scipy installed.
"""
import hashlib
import os
import sys

import numpy as np
import pyulog
from scipy.signal import medfilt

HERE = os.path.dirname(os.path.abspath(__file__))


def bins(x, y, n=2000):
    """Means of x and y in n equal bins of x, the empty ones dropped."""
    lo, hi = np.amin(x), np.amax(x)
    width = (hi - lo) / n
    k = np.minimum(((x - lo) / width).astype(int), n - 1)
    k[x < lo] = 0
    count = np.bincount(k, minlength=n)
    sx = np.bincount(k, weights=x, minlength=n)
    sy = np.bincount(k, weights=y, minlength=n)
    keep = count != 0
    return sx[keep] / count[keep], sy[keep] / count[keep]


def sensor(data, kind, less_median):
    temp = data["temperature"]
    tmin, tmax = float(np.amin(temp)), float(np.amax(temp))
    tref = 0.5 * (tmin + tmax)
    rel = temp - tref
    out = {f"TC_{kind}0_ID": int(np.median(data["device_id"])),
           f"TC_{kind}0_TMIN": tmin, f"TC_{kind}0_TMAX": tmax, f"TC_{kind}0_TREF": tref}
    for axis, name in enumerate("xyz"):
        v = medfilt(data[name], 31)
        if less_median:
            v = v - np.median(v)
        t, s = bins(rel, v)
        c = np.polyfit(t, s, 3)
        for k in range(4):
            out[f"TC_{kind}0_X{k}_{axis}"] = float(c[3 - k])
    return out


def main():
    path = sys.argv[1]
    log = pyulog.ULog(path, ["sensor_gyro", "sensor_accel"])
    data = {(d.name, d.multi_id): d.data for d in log.data_list}
    params = {}
    params.update(sensor(data[("sensor_accel", 0)], "A", True))
    params.update(sensor(data[("sensor_gyro", 0)], "G", False))
    with open(os.path.join(HERE, "thermal.ulg.params"), "w") as f:
        f.write("# Sensor thermal compensation parameters\n#\n# Vehicle-Id Component-Id Name Value Type\n")
        for name, value in params.items():
            kind = "6" if name.endswith("_ID") else "9"
            f.write(f"1\t1\t{name}\t{value!r}\t{kind}\n")
    digest = hashlib.sha256(open(path, "rb").read()).hexdigest()
    with open(os.path.join(HERE, "thermal.ulg.sha256"), "w") as f:
        f.write(f"{digest}  thermal.ulg\n")


if __name__ == "__main__":
    main()
