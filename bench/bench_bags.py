#!/usr/bin/env python3
"""Benchmark of zvshape_ros.analysis.bags: recorder writes and load_run vs plain rosbags.

Builds a 60 s bag with three 1 kHz topics (sensor_msgs/Imu gyro, sensor_msgs/JointState
carriage, zvshape Setpoint; 180 000 messages) in a temporary folder, then times
(a) a plain rosbags AnyReader loop that deserialises every message with deserialize_cdr
and (b) load_run, and prints messages/s for both, their ratio, and us per recorder write.
No ROS install needed: messages are serialised with the rosbags typestore.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from zvshape_ros.analysis import bags  # noqa: E402


def build(root, seconds, rate=1000):
    """Write the bag; return (path, seconds spent in BagRecorder.write, writes)."""
    ts = bags.typestore()
    T = ts.types
    hdr = lambda i: T["std_msgs/msg/Header"](  # noqa: E731
        stamp=T["builtin_interfaces/msg/Time"](sec=1_700_000_000 + i // rate, nanosec=(i % rate) * (10**9 // rate)),
        frame_id="gyro")
    v3, q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    cov = np.zeros(9)
    n = int(seconds * rate)
    raws = []
    for i in range(n):
        imu = T[bags.IMU](header=hdr(i), orientation=q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=cov,
                          angular_velocity=v3(x=0.0, y=0.0, z=np.sin(i / 100)), angular_velocity_covariance=cov,
                          linear_acceleration=v3(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=cov)
        js = T[bags.JOINT_STATE](header=hdr(i), name=["carriage"], position=np.array([i * 1e-5]),
                                 velocity=np.array([0.01]), effort=np.zeros(0))
        sp = T[bags.SETPOINT](header=hdr(i), seq=i, move_id=1, move_sample=i, position=i * 1e-5,
                              velocity=0.01, acceleration=0.0, last=False)
        raws.append((ts.serialize_cdr(imu, bags.IMU), ts.serialize_cdr(js, bags.JOINT_STATE),
                     ts.serialize_cdr(sp, bags.SETPOINT)))
    topics = {"/zvshape/gyro": bags.IMU, "/zvshape/carriage/joint_states": bags.JOINT_STATE,
              "/zvshape/setpoint": bags.SETPOINT}
    with bags.BagRecorder(root, "bench", topics) as rec:
        write, t_write = rec.write, 0.0
        for i, (a, b, c) in enumerate(raws):
            t = 1_700_000_000_000_000_000 + i * 1_000_000
            t0 = time.perf_counter()
            write("/zvshape/gyro", t, a)
            write("/zvshape/carriage/joint_states", t, b)
            write("/zvshape/setpoint", t, c)
            t_write += time.perf_counter() - t0
    return rec.path, t_write, 3 * n


def plain(path):
    """The baseline: rosbags AnyReader + deserialize_cdr of every message."""
    from rosbags.highlevel import AnyReader
    n = 0
    with AnyReader([Path(path)]) as reader:
        deser = reader.typestore.deserialize_cdr
        for conn, _, raw in reader.messages(reader.connections):
            deser(raw, conn.msgtype)
            n += 1
    return n


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def parse_args(doc, argv):
    """--seconds and --repeat, the options of both bag benchmarks."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="bag length [s] (default 60)")
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats, best taken (default 3)")
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(__doc__, argv)
    with tempfile.TemporaryDirectory() as tmp:
        path, t_write, writes = build(tmp, args.seconds)
        size = sum(f.stat().st_size for f in path.iterdir())
        t_plain, n = best(lambda: plain(path), args.repeat)
        t_load, run = best(lambda: bags.load_run(path), args.repeat)
        t_slow, _ = best(lambda: bags.load_run(path, fast=False), 1)
        assert run.gyro_t.size + run.carriage_t.size + run.setpoints["t"].size == n
    print(f"bag: {args.seconds:g} s, {n} messages, {size / 1e6:.1f} MB")
    print(f"recorder write:               {t_write / writes * 1e6:8.2f} us/message")
    print(f"(a) rosbags read+deserialize: {t_plain:8.3f} s  {n / t_plain:10.0f} msg/s")
    print(f"(b) load_run (fast path):     {t_load:8.3f} s  {n / t_load:10.0f} msg/s")
    print(f"    load_run (fast=False):    {t_slow:8.3f} s  {n / t_slow:10.0f} msg/s")
    print(f"ratio load_run / plain:       {t_load / t_plain:8.2f}  (aim <= 1.5, and < 10 s)")


if __name__ == "__main__":
    main()
