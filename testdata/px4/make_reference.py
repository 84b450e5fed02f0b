#!/usr/bin/env python3
"""Writes reference/: pyulog's parse of the two ULog files here, for the ULog reader's tests.

Run once with pyulog 1.3.0 (`pip install pyulog==1.3.0`); the tests read only what it wrote.
For each file, one CSV per (topic, instance) of the topics gyro-import reads, every field that
pyulog gives (padding left out, as pyulog leaves it out), floats written with Python's repr of
the value widened to double (so the text names the stored float exactly), and params.csv: the
initial parameters, name, type and value.
"""
import csv
import importlib.metadata
import os
import sys

import numpy as np
import pyulog

TOPICS = ("sensor_combined", "sensor_gyro", "sensor_accel", "sensor_mag",
          "vehicle_magnetometer", "vehicle_attitude")
HERE = os.path.dirname(os.path.abspath(__file__))


def text(v):
    if isinstance(v, (np.floating, float)):
        return repr(float(v))
    return str(int(v))


def main():
    version = importlib.metadata.version("pyulog")
    assert version == "1.3.0", version
    for name in ("sample_logging_tagged_and_default_params.ulg", "sample_appended_multiple.ulg"):
        log = pyulog.ULog(os.path.join(HERE, name))
        out = os.path.join(HERE, "reference", name[:-4])
        os.makedirs(out, exist_ok=True)
        for d in log.data_list:
            if d.name not in TOPICS:
                continue
            fields = [f.field_name for f in d.field_data]
            with open(os.path.join(out, f"{d.name}_{d.multi_id}.csv"), "w", newline="") as f:
                w = csv.writer(f, lineterminator="\n")
                w.writerow(fields)
                for i in range(len(d.data["timestamp"])):
                    w.writerow([text(d.data[k][i]) for k in fields])
        with open(os.path.join(out, "params.csv"), "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(["name", "type", "value"])
            for k in sorted(log.initial_parameters):
                v = log.initial_parameters[k]
                w.writerow([k, "float" if isinstance(v, float) else "int32_t", text(v) if not isinstance(v, float) else repr(v)])
        print(name, "corrupt:", log.file_corruption, file=sys.stderr)


if __name__ == "__main__":
    main()
