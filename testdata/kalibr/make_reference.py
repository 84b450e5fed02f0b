"""PyYAML's reading of gyro-cal's imu.yaml, for bins/gyro-cal/tests/vio.rs.

Run once (pip install PyYAML==6.0.3) from the repository's root:
    python3 testdata/kalibr/make_reference.py
Kalibr reads its IMU file with PyYAML (yaml.safe_load); the test asserts that gyro-cal still
writes imu.yaml byte for byte and that the values PyYAML read are the ones gyro-cal meant.
"""

import json
import yaml

with open("testdata/kalibr/imu.yaml") as f:
    data = yaml.safe_load(f)
out = {k: [type(v).__name__, v] for k, v in data.items()}
with open("testdata/kalibr/pyyaml_reference.json", "w") as f:
    json.dump({"pyyaml": yaml.__version__, "keys": out}, f, indent=1, sort_keys=True)
    f.write("\n")
