#!/usr/bin/env python3
"""Benchmark of zvshape_ros.bag's writer: us per recorder write, and the bag the others read.

Builds a 60 s bag with three 1 kHz topics (sensor_msgs/Imu gyro, sensor_msgs/JointState
carriage, zvshape Setpoint; 180 000 messages) in a temporary folder as the recorder node
writes it and prints us per write. :func:`build` and :func:`plain` (the baseline read: a
rosbags AnyReader loop that deserialises every message) serve bench_decode.py (load_run
against that read) and bench_analyze.py.

Writes are timed in the same run three ways, on the same messages and log times:
the rosbags Writer behind a lock (what BagRecorder was before it bounded the loss of a
SIGKILL: 1 MiB chunks, buffered file), BagRecorder with ``flush_interval=None`` (1 MiB
chunks, each written to the OS when closed) and BagRecorder as the recorder node uses it
(chunks closed every 0.25 s of log time and written to the OS): the cost of the bound.
No ROS install needed: messages are serialised with the rosbags typestore.
"""

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _smoke import size  # noqa: E402
from zvshape_ros import names  # noqa: E402
from zvshape_ros.bag.types import IMU, JOINT_STATE, PHASE_MOVE, SETPOINT, typestore  # noqa: E402
from zvshape_ros.bag.writer import BAG_VERSION, FLUSH_INTERVAL, BagRecorder  # noqa: E402


def messages(seconds, rate=1000):
    """CDR bytes of ``seconds`` of the three streams: list of (imu, joint_state, setpoint)."""
    ts = typestore()
    T = ts.types
    hdr = lambda i: T["std_msgs/msg/Header"](  # noqa: E731
        stamp=T["builtin_interfaces/msg/Time"](sec=1_700_000_000 + i // rate, nanosec=(i % rate) * (10**9 // rate)),
        frame_id="gyro")
    v3, q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    cov = np.zeros(9)
    n = int(seconds * rate)
    raws = []
    for i in range(n):
        imu = T[IMU](header=hdr(i), orientation=q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=cov,
                          angular_velocity=v3(x=0.0, y=0.0, z=np.sin(i / 100)), angular_velocity_covariance=cov,
                          linear_acceleration=v3(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=cov)
        js = T[JOINT_STATE](header=hdr(i), name=["carriage"], position=np.array([i * 1e-5]),
                                 velocity=np.array([0.01]), effort=np.zeros(0))
        sp = T[SETPOINT](header=hdr(i), seq=i, move_id=1, move_sample=i, phase=PHASE_MOVE,
                              position=i * 1e-5, velocity=0.01, acceleration=0.0, last=False)
        raws.append((ts.serialize_cdr(imu, IMU), ts.serialize_cdr(js, JOINT_STATE),
                     ts.serialize_cdr(sp, SETPOINT)))
    return raws


GYRO, CARRIAGE, SETPOINTS = (names.resolve(t) for t in (names.GYRO_TOPIC, names.CARRIAGE_TOPIC,
                                                          names.SETPOINT_TOPIC))
TOPICS = {GYRO: IMU, CARRIAGE: JOINT_STATE, SETPOINTS: SETPOINT}


def _timed_writes(write, raws):
    t_write = 0.0
    for i, (a, b, c) in enumerate(raws):
        t = 1_700_000_000_000_000_000 + i * 1_000_000  # log times 1 ms apart, as received
        t0 = time.perf_counter()
        write(GYRO, t, a)
        write(CARRIAGE, t, b)
        write(SETPOINTS, t, c)
        t_write += time.perf_counter() - t0
    return t_write


def record(root, raws, name="bench", **kw):
    """Write ``raws`` with a BagRecorder(**kw); return (path, seconds in write, chunks)."""
    with BagRecorder(root, name, TOPICS, **kw) as rec:
        t_write = _timed_writes(rec.write, raws)
    return rec.path, t_write, len(rec._storage.chunks)


def record_plain_rosbags(root, raws):
    """The same with the rosbags Writer behind a lock: BagRecorder.write before the bound."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    writer = Writer(Path(root) / "plain", version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    store, lock = typestore(), threading.Lock()
    conns = {t: writer.add_connection(t, m, typestore=store) for t, m in TOPICS.items()}

    def write(topic, t, data):
        with lock:
            writer.write(conns[topic], t, data)
    t_write = _timed_writes(write, raws)
    storage = writer.storage
    writer.close()
    return t_write, len(storage.chunks)


def build(root, seconds, rate=1000):
    """Write the bag as the recorder node does; return (path, seconds in write, writes)."""
    raws = messages(seconds, rate)
    path, t_write, _ = record(root, raws)
    return path, t_write, 3 * len(raws)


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
    ap.add_argument("--seconds", type=float, default=size(60.0, 3.0),
                    help="bag length [s] (default 60)")
    ap.add_argument("--repeat", type=int, default=size(3, 1),
                    help="timing repeats, best taken (default 3)")
    return ap.parse_args(argv)


def write_costs(root, seconds, repeat):
    """Best-of-``repeat`` us/message of the three ways of writing (same messages, same run)."""
    raws = messages(seconds)
    n = 3 * len(raws)
    best_of = {"plain": [], "1mib": [], "bounded": []}
    chunks = {}
    for k in range(repeat):  # interleaved, so that load changes hit all three alike
        t, chunks["plain"] = record_plain_rosbags(Path(root) / f"p{k}", raws)
        best_of["plain"].append(t)
        _, t, chunks["1mib"] = record(root, raws, f"m{k}", flush_interval=None)
        best_of["1mib"].append(t)
        _, t, chunks["bounded"] = record(root, raws, f"b{k}")
        best_of["bounded"].append(t)
    return {k: min(v) / n * 1e6 for k, v in best_of.items()}, chunks


def main(argv=None):
    args = parse_args(__doc__, argv)
    with tempfile.TemporaryDirectory() as tmp:
        costs, chunks = write_costs(tmp, min(args.seconds, 20.0), args.repeat)
    with tempfile.TemporaryDirectory() as tmp:
        path, t_write, writes = build(tmp, args.seconds)
        size = sum(f.stat().st_size for f in path.iterdir())
    print(f"bag: {args.seconds:g} s, {writes} messages, {size / 1e6:.1f} MB")
    print(f"recorder write:               {t_write / writes * 1e6:8.2f} us/message")
    s = min(args.seconds, 20.0)
    print(f"writes, {s:g} s of 3 streams, best of {args.repeat} (us/message, chunks):")
    print(f"  rosbags Writer + lock (before):      {costs['plain']:6.2f}  {chunks['plain']:4d}  "
          f"(SIGKILL loses up to 1 MiB, about {2**20 / (size / args.seconds):.1f} s)")
    print(f"  BagRecorder, 1 MiB chunks:           {costs['1mib']:6.2f}  {chunks['1mib']:4d}")
    print(f"  BagRecorder, {FLUSH_INTERVAL:g} s chunks (after):  {costs['bounded']:6.2f}  "
          f"{chunks['bounded']:4d}  (SIGKILL loses at most {FLUSH_INTERVAL:g} s; "
          f"{costs['bounded'] / costs['plain']:.2f}x before)")


if __name__ == "__main__":
    main()
