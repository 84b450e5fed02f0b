#!/usr/bin/env python3
"""Reference results of x-io's Fusion AHRS for gyro-attitude --fusion, made once.

Needs the PyPI packages imufusion==1.3.3 and numpy (run from the repository's top):

    python3 -m venv /tmp/fusion && /tmp/fusion/bin/pip install imufusion==1.3.3 numpy
    /tmp/fusion/bin/python testdata/fusion/make_reference.py

Writes, beside this script:
- reference_ahrs_enu.csv: the plain AHRS (no gyro bias module) in ENU with Fusion's
  recommended settings on sensor_data.csv: gain 0.5, gyro range 2000 deg/s, acceleration and
  magnetic rejection 10 deg, rejection timeout 5 s, nominal rate 100 Hz, and the interval of
  each update from the time column (0 for the first record, as Fusion's examples do).
  Columns t, q0..q3 (body to ENU, scalar first) and the two "ignored" flags.
- reference_ahrs_enu_no_mag.csv: the same without the magnetometer (update_no_magnetometer),
  every tenth record.
- broad_imufusion.json: the same filter on the BROAD cut (testdata/broad/), nominal rate
  2000/7 Hz, gyro converted from rad/s to deg/s: its RMS inclination and heading errors
  against the optical truth over the movement rows after t = 45 s, split as
  gyrocal::attitude::inclination_heading_error splits them.
"""

import csv
import json
import math
import pathlib

import imufusion
import numpy as np

HERE = pathlib.Path(__file__).resolve().parent


def read(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows


def ahrs(sample_rate):
    settings = imufusion.AhrsSettings(
        sample_rate=sample_rate,
        gain=0.5,
        gyroscope_range=2000.0,
        acceleration_rejection=10.0,
        magnetic_rejection=10.0,
        rejection_timeout=5.0,
    )
    # imufusion 1.3.3 reads a `convention` keyword of AhrsSettings() but never stores it (the
    # filter then runs in NWU, heading 90 deg off ENU's); the property's setter does store it.
    settings.convention = imufusion.CONVENTION_ENU
    assert settings.convention == imufusion.CONVENTION_ENU
    a = imufusion.Ahrs()
    a.set_settings(settings)
    return a


def run(rows, sample_rate, gyro_scale=1.0, mag=True):
    a = ahrs(sample_rate)
    out = []
    prev = None
    for r in rows:
        t = float(r["t"])
        a.set_sample_period(0.0 if prev is None else t - prev)
        prev = t
        g = np.array([float(r[k]) for k in ("gx", "gy", "gz")]) * gyro_scale
        acc = np.array([float(r[k]) for k in ("ax", "ay", "az")])
        if mag:
            m = np.array([float(r[k]) for k in ("mx", "my", "mz")])
            a.update(g, acc, m)
        else:
            a.update_no_magnetometer(g, acc)
        s = a.get_internal_states()
        out.append((t, a.get_quaternion(), s.accelerometer_ignored, s.magnetometer_ignored))
    return out


def write(path, results, every=1):
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t", "q0", "q1", "q2", "q3", "accel_rejected", "mag_rejected"])
        for i, (t, q, ai, mi) in enumerate(results):
            if i % every == 0:
                w.writerow([repr(t)] + ["%.9g" % v for v in q] + [int(ai), int(mi)])


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def split_error(est, ref):
    """Inclination and heading parts of est * conj(ref), as the project's test splits them."""
    n = math.sqrt(sum(v * v for v in est))
    est = tuple(v / n for v in est)
    n = math.sqrt(sum(v * v for v in ref))
    ref = tuple(v / n for v in ref)
    d = qmul(est, (ref[0], -ref[1], -ref[2], -ref[3]))
    w, z = d[0], d[3]
    heading = 2.0 * math.atan2(abs(z), abs(w))
    inclination = 2.0 * math.acos(min(1.0, max(0.0, math.sqrt(w * w + z * z))))
    return inclination, heading


def main():
    rows = read(HERE / "sensor_data.csv")
    write(HERE / "reference_ahrs_enu.csv", run(rows, 100.0))
    write(HERE / "reference_ahrs_enu_no_mag.csv", run(rows, 100.0, mag=False), every=10)

    broad = read(HERE.parent / "broad" / "slow_rotation_B_cut.csv")
    res = run(broad, 2000.0 / 7.0, gyro_scale=180.0 / math.pi)
    si = sh = 0.0
    n = 0
    for r, (t, q, _, _) in zip(broad, res):
        if r["movement"] != "1" or r["ref_q0"] == "" or t < 45.0:
            continue
        ref = tuple(float(r[k]) for k in ("ref_q0", "ref_q1", "ref_q2", "ref_q3"))
        i, h = split_error(tuple(float(v) for v in q), ref)
        si += i * i
        sh += h * h
        n += 1
    figures = {
        "package": "imufusion " + getattr(imufusion, "__version__", "1.3.3"),
        "input": "testdata/broad/slow_rotation_B_cut.csv",
        "samples": n,
        "from_t_s": 45.0,
        "rms_inclination_deg": math.degrees(math.sqrt(si / n)),
        "rms_heading_deg": math.degrees(math.sqrt(sh / n)),
    }
    with open(HERE / "broad_imufusion.json", "w") as f:
        json.dump(figures, f, indent=2)
        f.write("\n")
    print(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
