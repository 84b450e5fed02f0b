#!/usr/bin/env python3
"""Writes the ROS recordings that gyro-bag's tests read, once, from a cut of BROAD.

Run from the repository root (needs `pip install rosbags mcap lz4 zstandard`):

    python3 testdata/bag/make_fixtures.py

It takes 300 samples of testdata/broad/slow_rotation_B_cut.csv (from t = 40 s, inside the
movement phase) and publishes them on five topics:

  /imu/data   sensor_msgs/Imu            every sample (rates rad/s, acceleration m/s^2)
  /imu/mag    sensor_msgs/MagneticField  every 3rd sample (tesla)
  /imu/temp   sensor_msgs/Temperature    every 40th sample (synthetic: BROAD has none)
  /cam/gyro   sensor_msgs/Imu            every sample, rates only (as a RealSense publishes)
  /cam/accel  sensor_msgs/Imu            every 3rd sample, acceleration only
  /chatter    std_msgs/String            a few messages, a topic of another type

The header stamps are the samples' times; every 60th pair of neighbouring stamps is swapped,
so the stamps are not in file order. The log time is the stamp plus a latency of 1 to 5 ms
that changes from message to message, so the log times are not in file order either.

Every message's values and times go to messages.csv (repr of the float written, times in
integer nanoseconds), which the tests compare gyro-bag's output with. The recordings:

  ros1_plain.bag ros1_bz2.bag ros1_lz4.bag    ROS 1 bag 2.0, chunks of about 16 KiB
  ros2_sqlite3/  ros2_mcap/                   ROS 2 bag folders (rosbags, metadata v9)
  mcap_none.mcap mcap_zstd.mcap mcap_lz4.mcap bare MCAP, CDR little-endian, ros2 profile
  mcap_be.mcap                                bare MCAP, CDR big-endian, uncompressed
  mcap_nosummary.mcap                         bare MCAP, zstd chunks, no index or summary

and rest_lz4.bag: the cut's first 10 s (the instrument at rest), /imu/data alone, for the
README's noise example (gyro-bag | gyro-allan).
"""

import csv
import shutil
from pathlib import Path

from mcap.writer import CompressionType, IndexType, Writer as McapWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin, Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).resolve().parent
SOURCE = HERE.parent / "broad" / "slow_rotation_B_cut.csv"
G = 9.80665  # m/s^2 per g, the contract's conversion
N = 300
START_T = 40.0


def load_samples(start=START_T, n=N):
    rows = []
    with SOURCE.open() as f:
        for r in csv.DictReader(f):
            if float(r["t"]) >= start:
                rows.append(r)
            if len(rows) == n:
                break
    return rows


def messages(rows):
    """The messages in file order: (kind, topic, stamp_ns, log_ns, values)."""
    stamps = [round(float(r["t"]) * 1e9) for r in rows]
    for i in range(0, N - 1, 60):
        stamps[i], stamps[i + 1] = stamps[i + 1], stamps[i]
    out = []
    k = 0
    for i, r in enumerate(rows):
        w = tuple(float(r[c]) for c in ("gx", "gy", "gz"))  # BROAD's rates are rad/s
        a = tuple(float(r[c]) * G for c in ("ax", "ay", "az"))
        m = tuple(float(r[c]) * 1e-6 for c in ("mx", "my", "mz"))  # BROAD's field is uT
        s = stamps[i]

        def log():
            nonlocal k
            k += 1
            return s + 1_000_000 + (k * 7919 * 1013) % 4_000_000

        out.append(("imu", "/imu/data", s, log(), w + a))
        out.append(("imu", "/cam/gyro", s, log(), w + (0.0, 0.0, 0.0)))
        if i % 3 == 1:
            out.append(("imu", "/cam/accel", s + 400_000, log(), (0.0, 0.0, 0.0) + a))
        if i % 3 == 0:
            out.append(("mag", "/imu/mag", s, log(), m))
        if i % 40 == 5:
            out.append(("temp", "/imu/temp", s, log(), (24.0 + 0.0625 * (i // 40),)))
        if i % 100 == 50:
            out.append(("text", "/chatter", s, log(), ()))
    return out


TYPES = {
    "imu": "sensor_msgs/msg/Imu",
    "mag": "sensor_msgs/msg/MagneticField",
    "temp": "sensor_msgs/msg/Temperature",
    "text": "std_msgs/msg/String",
}


def build(ts, kind, topic, stamp_ns, values, seq):
    T = ts.types
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    time = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    hdr_fields = {"stamp": time, "frame_id": "imu_link"}
    if "seq" in ts.fielddefs["std_msgs/msg/Header"][1][0]:
        hdr_fields = {"seq": seq, **hdr_fields}
    header = T["std_msgs/msg/Header"](**hdr_fields)
    V = T["geometry_msgs/msg/Vector3"]
    import numpy as np

    if kind == "imu":
        cov = np.zeros(9, dtype=np.float64)
        no_orientation = np.zeros(9, dtype=np.float64)
        no_orientation[0] = -1.0
        return T[TYPES[kind]](
            header=header,
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=no_orientation,
            angular_velocity=V(x=values[0], y=values[1], z=values[2]),
            angular_velocity_covariance=cov,
            linear_acceleration=V(x=values[3], y=values[4], z=values[5]),
            linear_acceleration_covariance=cov,
        )
    if kind == "mag":
        return T[TYPES[kind]](
            header=header,
            magnetic_field=V(x=values[0], y=values[1], z=values[2]),
            magnetic_field_covariance=np.zeros(9, dtype=np.float64),
        )
    if kind == "temp":
        return T[TYPES[kind]](header=header, temperature=values[0], variance=0.01)
    return T[TYPES[kind]](data="not an IMU")


def write_ros1(path, msgs, compression):
    ts = get_typestore(Stores.ROS1_NOETIC)
    path.unlink(missing_ok=True)
    w = Ros1Writer(path)
    if compression:
        w.set_compression(compression)
    w.chunk_threshold = 16 * 1024
    conns = {}
    with w:
        for seq, (kind, topic, stamp, log, values) in enumerate(msgs):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, TYPES[kind], typestore=ts)
            msg = build(ts, kind, topic, stamp, values, seq)
            w.write(conns[topic], log, ts.serialize_ros1(msg, TYPES[kind]))


def write_ros2(path, msgs, plugin):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    shutil.rmtree(path, ignore_errors=True)
    conns = {}
    with Ros2Writer(path, version=9, storage_plugin=plugin) as w:
        for seq, (kind, topic, stamp, log, values) in enumerate(msgs):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, TYPES[kind], typestore=ts)
            msg = build(ts, kind, topic, stamp, values, seq)
            w.write(conns[topic], log, ts.serialize_cdr(msg, TYPES[kind]))


def write_mcap(path, msgs, compression, little_endian=True, summary=True):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    opts = {}
    if not summary:
        opts = dict(
            index_types=IndexType.NONE,
            repeat_channels=False,
            repeat_schemas=False,
            use_statistics=False,
            use_summary_offsets=False,
        )
    with path.open("wb") as f:
        w = McapWriter(f, chunk_size=16 * 1024, compression=compression, **opts)
        w.start(profile="ros2", library="gyrocal make_fixtures.py")
        channels = {}
        for seq, (kind, topic, stamp, log, values) in enumerate(msgs):
            if topic not in channels:
                name = TYPES[kind]
                schema = w.register_schema(
                    name=name,
                    encoding="ros2msg",
                    data=ts.generate_msgdef(name, ros_version=2)[0].encode(),
                )
                channels[topic] = w.register_channel(
                    topic=topic, message_encoding="cdr", schema_id=schema
                )
            msg = build(ts, kind, topic, stamp, values, seq)
            data = ts.serialize_cdr(msg, TYPES[kind], little_endian=little_endian)
            w.add_message(channels[topic], log_time=log, data=bytes(data), publish_time=log, sequence=seq)
        w.finish()


def main():
    msgs = messages(load_samples())
    with (HERE / "messages.csv").open("w", newline="") as f:
        out = csv.writer(f, lineterminator="\n")
        out.writerow(["kind", "topic", "stamp_ns", "log_ns", "v0", "v1", "v2", "v3", "v4", "v5"])
        for kind, topic, stamp, log, values in msgs:
            vals = [repr(v) for v in values] + [""] * (6 - len(values))
            out.writerow([kind, topic, stamp, log, *vals])
    write_ros1(HERE / "ros1_plain.bag", msgs, None)
    write_ros1(HERE / "ros1_bz2.bag", msgs, Ros1Writer.CompressionFormat.BZ2)
    write_ros1(HERE / "ros1_lz4.bag", msgs, Ros1Writer.CompressionFormat.LZ4)
    write_ros2(HERE / "ros2_sqlite3", msgs, StoragePlugin.SQLITE3)
    write_ros2(HERE / "ros2_mcap", msgs, StoragePlugin.MCAP)
    write_mcap(HERE / "mcap_none.mcap", msgs, CompressionType.NONE)
    write_mcap(HERE / "mcap_zstd.mcap", msgs, CompressionType.ZSTD)
    write_mcap(HERE / "mcap_lz4.mcap", msgs, CompressionType.LZ4)
    write_mcap(HERE / "mcap_be.mcap", msgs, CompressionType.NONE, little_endian=False)
    write_mcap(HERE / "mcap_nosummary.mcap", msgs, CompressionType.ZSTD, summary=False)
    rest = [r for r in load_samples(start=0.0, n=100_000) if float(r["t"]) < 40.0]
    rest_msgs = []
    for i, r in enumerate(rest):
        s = round(float(r["t"]) * 1e9)
        w = tuple(float(r[c]) for c in ("gx", "gy", "gz"))
        a = tuple(float(r[c]) * G for c in ("ax", "ay", "az"))
        rest_msgs.append(("imu", "/imu/data", s, s + 1_000_000, w + a))
    write_ros1(HERE / "rest_lz4.bag", rest_msgs, Ros1Writer.CompressionFormat.LZ4)


if __name__ == "__main__":
    main()
