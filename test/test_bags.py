"""Tests of zvshape_ros.bag: round trips through real rosbag2/MCAP files.

Messages are serialised by rclpy (the real rmw), as a raw subscription would deliver
them, or by the rosbags typestore; no node is created. Bags are read back with rosbags
and with the mcap library. What a recorder leaves when it is killed (a real SIGKILL of a
child process) or when its disk fills up (a real, small tmpfs) is read back too.
"""

import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers import CARRIAGE, GYRO, PLANNED, PLAN_T, REPORT, REQUEST, SETPOINTS, THETA, tmpfs
from zvshape_ros.bag.errors import BagError, BagWriteError
from zvshape_ros.bag.reader import list_topics, open_bag, read_messages
from zvshape_ros.bag.run import find_gaps, load_run
from zvshape_ros.bag.types import (ANGLE, IMU, JOINT_STATE, PHASE_HOLD, PHASE_MOVE, PHASE_PREROLL,
                                   PHASE_STOP, PLAN, SETPOINT, deserialize, typestore)
from zvshape_ros.bag.writer import FLUSH_INTERVAL, BagRecorder, qos_profile

rclpy_ser = pytest.importorskip("rclpy.serialization")
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402
from zvshape_interfaces.msg import MoveRequest, ResidualReport, Setpoint  # noqa: E402

ser = rclpy_ser.serialize_message
T0 = 1_700_000_000  # [s] epoch of the synthetic run
REPO = Path(__file__).resolve().parent.parent
# the layout of bags recorded before MovePlan: request and planned trajectory on topics of their own
TOPICS = {GYRO: IMU, CARRIAGE: JOINT_STATE,
          SETPOINTS: SETPOINT, REQUEST: "zvshape_interfaces/msg/MoveRequest",
          REPORT: "zvshape_interfaces/msg/ResidualReport",
          PLANNED: "trajectory_msgs/msg/JointTrajectory"}


def stamp(msg, i, rate=1000):
    msg.header.stamp.sec, msg.header.stamp.nanosec = T0 + i // rate, (i % rate) * (10**9 // rate)
    return msg


def imu(i, frame="gyro"):
    m = stamp(Imu(), i)
    m.header.frame_id = frame
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = 0.1 * i, -0.2 * i, np.sin(i / 50)
    m.orientation_covariance[0] = -1.0
    return m


def joint(i, names=("carriage",), vel=True):
    m = stamp(JointState(), i)
    m.name = list(names)
    m.position = [1e-4 * i + k for k in range(len(names))]
    m.velocity = [0.1 + k for k in range(len(names))] if vel else []
    return m


def setpoint(i):
    m = stamp(Setpoint(), i)
    m.seq, m.move_id, m.move_sample = 100 + i, 7, i
    m.position, m.velocity, m.acceleration, m.last = 2e-4 * i, 0.2, -1.5 + i, i == 9
    return m


def request():
    m = MoveRequest(distance=0.22, duration=0.9, method=MoveRequest.METHOD_ZV, unshaped="versine")
    m.mode_frequencies, m.damping_ratios = [1.42, 4.0], [0.15, 0.02]
    return m


def report():
    m = ResidualReport(move_id=7, method="zv", residual_amplitude=1e-3, identified_fd=1.42)
    m.setpoint_stats.planned, m.setpoint_stats.p99_period_error = 900, 1.5e-4
    return m


def trajectory():
    m = JointTrajectory(joint_names=["carriage"])
    for k in range(3):
        p = JointTrajectoryPoint(positions=[0.1 * k], velocities=[0.2 * k], accelerations=[0.3 * k])
        p.time_from_start.nanosec = k * 1_000_000
        m.points.append(p)
    return m


def record(root, n=10, name="run", **kw):
    """A bag of n samples per 1 kHz topic plus one request, trajectory, report."""
    with BagRecorder(root, name, TOPICS, **kw) as rec:
        t = T0 * 10**9
        rec.write(REQUEST, t, ser(request()))
        rec.write(PLANNED, t, ser(trajectory()))
        for i in range(n):
            ti = t + i * 1_000_000 + 50_000
            rec.write(GYRO, ti, ser(imu(i)))
            rec.write(CARRIAGE, ti, ser(joint(i)))
            rec.write(SETPOINTS, ti, ser(setpoint(i)))
        rec.write(REPORT, t + n * 1_000_000, ser(report()))
    return rec.path


def test_metadata_is_rosbag2_jazzy(tmp_path):
    path = record(tmp_path)
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [path.name + ".mcap"] and info["message_count"] == 33
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    gyro = topics[GYRO]
    assert gyro["message_count"] == 10
    assert gyro["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert gyro["topic_metadata"]["type_description_hash"].startswith("RIHS01_")


def test_round_trip_rosbags(tmp_path):
    path = record(tmp_path)
    got = {}
    for topic, t, msg in read_messages(path):
        got.setdefault(topic, []).append((t, msg))
    assert {k: len(v) for k, v in got.items()} == {**{k: 10 for k in TOPICS}, **dict.fromkeys(
        [REQUEST, REPORT, PLANNED], 1)}
    g = got[GYRO][3][1]
    assert (g.header.stamp.sec, g.header.stamp.nanosec, g.header.frame_id) == (T0, 3_000_000, "gyro")
    assert g.angular_velocity.z == np.sin(3 / 50) and g.orientation_covariance[0] == -1.0
    s = got[SETPOINTS][9][1]
    assert (s.seq, s.move_id, s.move_sample, s.acceleration, s.last) == (109, 7, 9, 7.5, True)
    j = got[CARRIAGE][5][1]
    assert j.name == ["carriage"] and j.position.tolist() == [5e-4] and j.effort.size == 0
    r = got[REQUEST][0][1]
    assert (r.method, r.unshaped, r.distance) == ("zv", "versine", 0.22)
    assert r.mode_frequencies.tolist() == [1.42, 4.0]
    rep = got[REPORT][0][1]
    assert rep.setpoint_stats.planned == 900 and rep.setpoint_stats.p99_period_error == 1.5e-4
    tr = got[PLANNED][0][1]
    assert [p.positions.tolist() for p in tr.points] == [[0.0], [0.1], [0.2]]
    assert got[GYRO][3][0] == T0 * 10**9 + 3_050_000  # log time as written


def test_round_trip_mcap_library(tmp_path):
    """A different reader: mcap + mcap_ros2 decode with the schemas rosbags embedded."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = record(tmp_path)
    with open(path / (path.name + ".mcap"), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = {}
        for schema, channel, message, msg in reader.iter_decoded_messages():
            got.setdefault(channel.topic, []).append(msg)
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
    assert len(got[GYRO]) == 10
    assert got[GYRO][4].angular_velocity.z == np.sin(4 / 50)
    s = got[SETPOINTS][9]
    assert (s.seq, s.move_id, s.move_sample, s.last) == (109, 7, 9, True)
    r = got[REQUEST][0]
    assert r.method == "zv" and list(r.mode_frequencies) == [1.42, 4.0]
    rep = got[REPORT][0]
    assert rep.setpoint_stats.planned == 900 and rep.identified_fd == 1.42
    assert list(got[PLANNED][0].points[2].accelerations) == [0.3 * 2]


def test_constants_without_comments():
    # rosbags keeps '# ...' in string constants; we strip comments as rosidl does
    store = typestore()
    assert store.types["zvshape_interfaces/msg/MoveRequest"].METHOD_ZV == MoveRequest.METHOD_ZV == "zv"


def test_never_overwrites(tmp_path, monkeypatch):
    monkeypatch.setattr(time, "strftime", lambda fmt: "20260101-000000")
    recs = [BagRecorder(tmp_path, "same") for _ in range(3)]
    for r in recs:
        r.close()
    assert [r.path.name for r in recs] == ["20260101-000000_same", "20260101-000000_same_2",
                                           "20260101-000000_same_3"]
    assert all((r.path / "metadata.yaml").exists() for r in recs)


def test_closes_on_exception(tmp_path):
    with pytest.raises(RuntimeError, match="move failed"):
        with BagRecorder(tmp_path, "fail", {GYRO: IMU}) as rec:
            rec.write(GYRO, 5, ser(imu(0)))
            raise RuntimeError("move failed")
    assert rec.closed and list_topics(rec.path) == {GYRO: (IMU, 1)}
    rec.close()  # idempotent
    assert rec.write(GYRO, 6, ser(imu(1))) is False and rec.dropped == 1


def test_recorder_errors(tmp_path):
    with BagRecorder(tmp_path, "e", {"/a": IMU}) as rec:
        with pytest.raises(BagError, match="topic /b was not added"):
            rec.write("/b", 0, b"")
        with pytest.raises(BagError, match="topic /a added twice"):
            rec.add_topic("/a", IMU)
        with pytest.raises(BagError, match="unknown message type 'no/msg/Such'"):
            rec.add_topic("/c", "no/msg/Such")


def test_threads_write_concurrently(tmp_path):
    raw = ser(imu(0))
    with BagRecorder(tmp_path, "mt", {f"/t{k}": IMU for k in range(4)}) as rec:
        def work(k):
            for i in range(500):
                rec.write(f"/t{k}", i, raw)
        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        [t.start() for t in threads]
        [t.join() for t in threads]
    assert list_topics(rec.path) == {f"/t{k}": (IMU, 500) for k in range(4)}



def test_messages_without_a_log_time_wait_and_a_close_meanwhile_loses_none(tmp_path):
    """A recorder on use_sim_time before its first /clock has no log time: the messages
    wait for one. Its STOP closes the bag from another thread while messages still come;
    the recorder kept the waiting list outside the bag's lock, so one arriving while the
    close wrote the waiting ones went to a list nobody wrote. Now the bag holds them:
    every write that returned True is in it, with the close's log time."""
    from mcap.reader import make_reader

    rec = BagRecorder(tmp_path, "waiting", {GYRO: IMU})
    accepted, refused = [], []

    def arriving():
        for i in range(200_000):
            if not rec.write(GYRO, None, ser(imu(i))):
                refused.append(i)
                return
            accepted.append(i)

    writer = threading.Thread(target=arriving)
    writer.start()
    while len(accepted) < 20_000 and writer.is_alive():
        time.sleep(0.001)
    assert rec.waiting > 0 and rec.message_count >= 20_000
    rec.close(log_time_ns=T0 * 10**9)     # while messages still arrive
    writer.join(60)
    assert refused and rec.dropped == 1
    with open(next(rec.path.glob("*.mcap")), "rb") as f:
        messages = list(make_reader(f).iter_messages())
    assert len(messages) == len(accepted) == open_bag(rec.path).topics[GYRO][1]
    assert {m.log_time for _, _, m in messages} == {T0 * 10**9}
    store = typestore()
    rates = [deserialize(store, m.data, IMU).angular_velocity.x for _, _, m in messages]
    np.testing.assert_allclose(rates, 0.1 * np.arange(len(accepted)))   # in order, none lost


def test_waiting_messages_take_the_first_log_time(tmp_path):
    with BagRecorder(tmp_path, "first", {GYRO: IMU}) as rec:
        assert rec.write(GYRO, None, ser(imu(0))) and rec.write(GYRO, None, ser(imu(1)))
        assert rec.waiting == 2 and rec.flush(force=True) is False   # no time yet: kept
        assert rec.write(GYRO, 5, ser(imu(2))) and rec.waiting == 0
    bag = open_bag(rec.path)
    assert [t for _, _, t, _ in bag.raw_messages()] == [5, 5, 5]

def test_qos_profile_from_rclpy():
    from rclpy.qos import qos_profile_sensor_data
    q = qos_profile(qos_profile_sensor_data)
    assert (q.reliability.name, q.history.name, q.depth) == ("BEST_EFFORT", "KEEP_LAST", 5)
    assert qos_profile({"reliability": "best_effort"}).reliability.name == "BEST_EFFORT"


def test_single_mcap_and_folder_without_metadata(tmp_path):
    path = record(tmp_path, custom_data={"move_id": 2**40 + 7, "outcome": "finished"})
    mcap = path / (path.name + ".mcap")
    assert list_topics(mcap)[GYRO] == (IMU, 10)
    run = load_run(mcap)  # a single file: nothing is missing
    assert not run.warnings and run.has_metadata is None and run.custom_data["outcome"] == "finished"
    (path / "metadata.yaml").unlink()  # as when the recorder could not write it
    with pytest.warns(RuntimeWarning, match="no metadata.yaml"):
        run = load_run(path)
    (w,) = run.warnings
    assert run.gyro_t.size == 10 and w.kind == "no_metadata" and run.has_metadata is False
    assert not run.recovered and "custom data read from the MCAP" in str(w)
    # the MCAP was finished: its own rosbag2 record still has the custom data
    assert run.custom_data == {"move_id": str(2**40 + 7), "outcome": "finished"}


def test_load_run(tmp_path):
    run = load_run(record(tmp_path))
    np.testing.assert_array_equal(run.gyro_stamp_ns, T0 * 10**9 + np.arange(10) * 1_000_000)
    np.testing.assert_array_equal(run.gyro_rate, np.sin(np.arange(10) / 50))
    assert run.gyro_t.dtype == np.float64 and run.gyro_t[1] - run.gyro_t[0] == pytest.approx(1e-3, abs=1e-6)
    np.testing.assert_array_equal(run.carriage_position, 1e-4 * np.arange(10))
    assert run.carriage_joint == "carriage" and run.carriage_velocity[0] == 0.1
    sp = run.setpoints
    np.testing.assert_array_equal(sp["seq"], 100 + np.arange(10))
    assert sp["last"].dtype == bool and sp["last"].tolist() == [False] * 9 + [True]
    assert run.reports[0]["setpoint_stats"]["planned"] == 900 and run.requests[0]["method"] == "zv"
    # old layout: request and planned trajectory from their own topics
    assert len(run.trajectories[0]["points"]) == 3 and run.events == [] and run.angle["t"].size == 0
    assert run.plans == [] and "move_id" not in run.requests[0]
    assert sp["phase"].tolist() == [0] * 10  # rclpy's default: PHASE_HOLD
    x = load_run(record(tmp_path, name="x"), gyro_axis="x")
    np.testing.assert_array_equal(x.gyro_rate, 0.1 * np.arange(10))


def test_fast_path_equals_deserialize(tmp_path):
    """Mixed frame_id lengths, joint lists, an empty velocity and big-endian CDR."""
    store = typestore()
    with BagRecorder(tmp_path, "mixed", {"/g": IMU, "/j": JOINT_STATE,
                                              "/s": SETPOINT}) as rec:
        for i in range(60):
            rec.write("/g", i, ser(imu(i, frame="g" * (i % 7))))
            rec.write("/j", i, ser(joint(i, names=("carriage", "hook")[: 1 + i % 2][::-1], vel=i % 5 > 0)))
            rec.write("/s", i, ser(setpoint(i)))
        be = store.deserialize_cdr(ser(imu(99)), IMU)  # a big-endian message too
        rec.write("/g", 99, store.serialize_cdr(be, IMU, little_endian=False))
    kw = dict(gyro_topic="/g", carriage_topic="/j", setpoint_topic="/s")
    fast, slow = load_run(rec.path, **kw), load_run(rec.path, fast=False, **kw)
    for f in ("gyro_stamp_ns", "gyro_t", "gyro_rate", "carriage_t", "carriage_position", "carriage_velocity"):
        np.testing.assert_array_equal(getattr(fast, f), getattr(slow, f), err_msg=f)
    for k in slow.setpoints:
        np.testing.assert_array_equal(fast.setpoints[k], slow.setpoints[k], err_msg=k)
    assert fast.gyro_rate[-1] == np.sin(99 / 50)
    assert np.isnan(fast.carriage_velocity[::5]).all() and fast.carriage_position[1] == 1e-4 + 1  # "carriage" by name


def test_rmw_padding_tolerated():
    raw = ser(joint(1, vel=False))  # rmw_fastrtps adds padding rosbags' strict check refuses
    msg = deserialize(typestore(), raw, JOINT_STATE)
    assert msg.position.tolist() == [1e-4] and msg.velocity.size == 0


def test_truncated_mcap_recovers(tmp_path):
    path = record(tmp_path, n=6000)  # about 2.8 MB in 0.25 s chunks
    mcap = path / (path.name + ".mcap")
    whole = mcap.read_bytes()
    mcap.write_bytes(whole[: int(len(whole) * 0.6)])
    with pytest.warns(RuntimeWarning, match="truncated"):
        bag = open_bag(path)
    (w,) = bag.warnings
    assert bag.recovered and w.messages_expected == 18003 and w.kind == "truncated"
    assert 9000 < w.messages_recovered < 18003 and w.bytes_recovered + w.bytes_lost == len(whole) * 6 // 10
    assert f"recovered {w.messages_recovered} messages of 18003" in str(w) and str(mcap) in str(w)
    with pytest.warns(RuntimeWarning):
        run = load_run(path)
    n = run.gyro_t.size
    assert 3000 < n < 6000 and run.warnings
    np.testing.assert_array_equal(run.gyro_rate, np.sin(np.arange(n) / 50))  # the first n, intact
    assert run.requests[0]["method"] == "zv"


def test_bad_paths(tmp_path):
    with pytest.raises(BagError, match="nothere: no such file"):
        open_bag(tmp_path / "nothere")
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "readme.txt").write_text("x")
    with pytest.raises(BagError, match=r"notabag: not a bag .*readme.txt"):
        open_bag(tmp_path / "notabag")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello world, not an mcap")
    with pytest.raises(BagError, match="junk.mcap: not an MCAP file"):
        open_bag(junk)


def test_missing_topic_lists_topics(tmp_path):
    path = record(tmp_path)
    with pytest.raises(BagError, match=r"topic /imu not found; the bag has .*" + re.escape(GYRO) + r" \[sensor_msgs/msg/Imu, 10\]"):
        load_run(path, gyro_topic="/imu")
    run = load_run(path, setpoint_topic="/absent")  # optional topics may be absent
    assert run.setpoints["seq"].size == 0 and run.setpoints["seq"].dtype == np.uint64


def test_wrong_gyro_type(tmp_path):
    path = record(tmp_path)
    with pytest.raises(BagError, match=str(path) + ".*topic " + re.escape(SETPOINTS) + " has type "
                       r"zvshape_interfaces/msg/Setpoint, expected sensor_msgs/msg/Imu"):
        load_run(path, gyro_topic=SETPOINTS)


def test_find_gaps():
    t = np.arange(100) * 1e-3
    t[50:] += 0.0025  # one step of 3.5 periods
    assert find_gaps(t, 1e-3).tolist() == [49]
    assert find_gaps(t, 1e-3, factor=4).size == 0
    with pytest.raises(ValueError, match="nominal_period"):
        find_gaps(t, 0)


# ---------------------------------------------------------------------------- new interfaces

MOVE_ID = 1_765_432_100_123_456  # [us since the epoch], as the player makes them: beyond uint32


def test_typestore_has_the_new_interfaces():
    store = typestore()
    fields = lambda t: dict(store.fielddefs[t][1])  # noqa: E731
    assert {"MovePlan", "RecorderStatus"} <= {t.rsplit("/", 1)[1] for t in store.fielddefs
                                              if t.startswith("zvshape_interfaces/")}
    assert fields(SETPOINT)["phase"] == (1, ("uint8", 0))
    for t in ("Setpoint", "MoveEvent", "MovePlan", "ResidualReport", "RigMoveStats", "RecorderStatus"):
        assert fields(f"zvshape_interfaces/msg/{t}")["move_id"] == (1, ("uint64", 0)), t
    assert fields("zvshape_interfaces/msg/MoveEvent")["stop_time"] == (1, ("float64", 0))
    assert store.types[SETPOINT].PHASE_STOP == PHASE_STOP == 3
    assert store.types["zvshape_interfaces/msg/MoveEvent"].STOPPED == 5


def new_layout_bag(root, n=20):
    """MovePlan, phased setpoints with a uint64 id, the evaluator's theta."""
    store = typestore()
    T = store.types
    hdr = lambda i: T["std_msgs/msg/Header"](  # noqa: E731
        stamp=T["builtin_interfaces/msg/Time"](sec=T0, nanosec=i * 1_000_000), frame_id="")
    req = T["zvshape_interfaces/msg/MoveRequest"](
        distance=0.16, velocity_change=0.0, duration=0.76, unshaped_duration=0.0, method="zv",
        unshaped="versine", use="velocity", mode_frequencies=np.array([1.42]),
        damping_ratios=np.array([0.15]), oat_delay=0.0, sample_rate=1000.0, start_position=0.05)
    pt = T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=np.array([0.05]), velocities=np.zeros(1), accelerations=np.zeros(1),
        effort=np.zeros(0), time_from_start=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0))
    plan = T[PLAN](header=hdr(0), move_id=MOVE_ID, request=req,
                        trajectory=T["trajectory_msgs/msg/JointTrajectory"](
                            header=hdr(0), joint_names=["carriage"], points=[pt, pt]),
                        mode_frequencies=np.array([1.42]), damping_ratios=np.array([0.15]),
                        predicted_peak=0.01, predicted_residual=1e-6)
    phases = [PHASE_HOLD] * 2 + [PHASE_PREROLL] * 5 + [PHASE_MOVE] * 8 + [PHASE_STOP] * 5
    with BagRecorder(root, "new", {PLAN_T: PLAN, SETPOINTS: SETPOINT,
                                        THETA: ANGLE}) as rec:
        rec.write_message(PLAN_T, T0 * 10**9, plan)
        for i in range(n):
            ph = phases[i]
            rec.write_message(SETPOINTS, T0 * 10**9 + i, T[SETPOINT](
                header=hdr(i), seq=2**33 + i, move_id=MOVE_ID if ph else 0,
                move_sample=max(i - 7, 0) if ph >= PHASE_MOVE else 0, phase=ph,
                position=0.05 + 1e-3 * i, velocity=0.1, acceleration=0.0, last=i == n - 1))
            rec.write_message(THETA, T0 * 10**9 + i, T[ANGLE](
                header=hdr(i), angle=1e-3 * i, rate=0.5, bias=0.01))
    return rec.path


def test_move_plan_phases_and_uint64_ids(tmp_path):
    run = load_run(new_layout_bag(tmp_path), require=())
    (plan,) = run.plans
    assert plan["move_id"] == MOVE_ID and plan["predicted_peak"] == 0.01
    # the plan is the request and the planned trajectory of its move
    assert run.requests[0]["method"] == "zv" and run.requests[0]["move_id"] == MOVE_ID
    assert run.requests[0]["start_position"] == 0.05 and len(run.trajectories[0]["points"]) == 2
    sp = run.setpoints
    assert sp["move_id"].dtype == np.uint64 and sp["seq"][0] == 2**33
    assert sp["move_id"][5] == MOVE_ID and sp["phase"].tolist()[:8] == [0, 0, 1, 1, 1, 1, 1, 2]
    np.testing.assert_array_equal(sp["move_sample"][7:10], [0, 1, 2])
    # the evaluator's angle stream is where the suite publishes it
    np.testing.assert_allclose(run.angle["angle"], 1e-3 * np.arange(20))
    assert run.angle["bias"][0] == 0.01


# ---------------------------------------------------------------------------- SIGKILL

CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from zvshape_ros.bag.types import IMU, JOINT_STATE, SETPOINT, typestore
    from zvshape_ros.bag.writer import BagRecorder
    root, n, flush = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "flush"
    st = typestore()
    T = st.types
    v3, cov = T["geometry_msgs/msg/Vector3"], np.zeros(9)
    def hdr(i):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=1_700_000_000 + i // 1000, nanosec=(i % 1000) * 1_000_000), frame_id="gyro")
    rec = BagRecorder(root, "killed", {"/g": IMU, "/j": JOINT_STATE, "/s": SETPOINT})
    for i in range(n):  # three 1 kHz streams, as the suite records them
        log = (1_700_000_000_000 + i) * 1_000_000
        rec.write_message("/g", log, T[IMU](
            header=hdr(i), orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=cov, angular_velocity=v3(x=0.0, y=0.0, z=float(i)),
            angular_velocity_covariance=cov, linear_acceleration=v3(x=0.0, y=0.0, z=9.81),
            linear_acceleration_covariance=cov))
        rec.write_message("/j", log, T[JOINT_STATE](header=hdr(i), name=["carriage"],
            position=np.array([i * 1e-5]), velocity=np.zeros(1), effort=np.zeros(0)))
        rec.write_message("/s", log, T[SETPOINT](header=hdr(i), seq=i, move_id=7, move_sample=i,
            phase=2, position=i * 1e-5, velocity=0.01, acceleration=0.0, last=False))
    if flush:  # the node's timer, 0.3 s after the streams stopped
        rec.flush((1_700_000_000_000 + n - 1) * 1_000_000 + 300_000_000)
    print(rec.path, flush=True)
    time.sleep(60)
""")


def killed_bag(root, n, mode):
    """Run a recorder in a child process, SIGKILL it once it wrote ``n`` ms of 3 streams."""
    with subprocess.Popen([sys.executable, "-c", CHILD, str(root), str(n), mode], cwd=REPO,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as child:
        try:
            line = child.stdout.readline().strip()
            assert line, f"the recording child died: {child.stderr.read()}"
        finally:
            child.send_signal(signal.SIGKILL)
            child.wait(10)
    assert child.returncode == -signal.SIGKILL
    return Path(line)


@pytest.mark.parametrize("mode", ["write", "flush"])
def test_sigkill_loses_at_most_the_flush_interval(tmp_path, mode):
    n = 3000  # 3 s of 3 streams, 1.9 MB: with rosbags' 1 MiB chunks alone 0.9 MB (1.4 s) were lost
    path = killed_bag(tmp_path, n, mode)
    assert sorted(p.name for p in path.iterdir()) == [path.name + ".mcap"]  # no metadata.yaml
    with pytest.warns(RuntimeWarning, match="no metadata.yaml"):
        run = load_run(path, "/g", "/j", "/s")
    kinds = [w.kind for w in run.warnings]
    assert kinds == ["no_metadata", "no_summary"] and run.recovered and run.has_metadata is False
    assert "MCAP without summary" in str(run.warnings[1]) and run.warnings[1].bytes_lost == 0
    k = run.gyro_t.size
    np.testing.assert_array_equal(run.gyro_rate, np.arange(k))  # the first k samples, intact
    np.testing.assert_array_equal(run.setpoints["seq"], np.arange(run.setpoints["t"].size))
    lost = [n - run.gyro_t.size, n - run.carriage_t.size, n - run.setpoints["t"].size]
    if mode == "write":
        # the bound: a write closes the pending chunk once its oldest message is 0.25 s old,
        # so at most 0.25 s of each stream was still in memory
        assert all(0 < x <= FLUSH_INTERVAL * 1000 + 1 for x in lost), lost
    else:
        assert lost == [0, 0, 0]  # the timer's flush put the quiet tail on disk


# ---------------------------------------------------------------------------- a full disk

@pytest.fixture
def small_disk(tmp_path):
    """A real filesystem of 2 MiB (tmpfs): ENOSPC happens for real."""
    with tmpfs(tmp_path / "disk", "2m") as mnt:
        yield mnt


def fill(disk, leave):
    """A file that leaves ``leave`` bytes free on ``disk``."""
    st = os.statvfs(disk)
    (disk / "filler").write_bytes(b"\0" * max(st.f_bavail * st.f_frsize - leave, 0))
    return disk / "filler"


def write_until_full(rec, limit=100_000):
    """Write 1 kHz gyro messages until the recorder raises; return (error, messages written)."""
    raw = ser(imu(0))
    for i in range(limit):
        try:
            rec.write(GYRO, T0 * 10**9 + i * 1_000_000, raw)
        except BagWriteError as err:
            return err, i + 1
    pytest.fail(f"{limit} writes and no BagWriteError")


def test_full_disk_fails_once_then_drops_and_closes_what_it_can(small_disk):
    earlier = record(small_disk, n=200, name="earlier")
    before = list_topics(earlier)
    fill(small_disk, 300_000)
    rec = BagRecorder(small_disk, "full", {GYRO: IMU}, custom_data={"move_id": MOVE_ID})
    err, n = write_until_full(rec)
    assert re.fullmatch(rf"disk full while recording to {re.escape(str(rec.path))}: "
                        rf"\[Errno 28\] No space left on device", str(err))
    assert isinstance(err, BagError) and err.os_error.errno == 28 and rec.failed
    assert rec.error == str(err) and rec.message_count == n
    # failed-closed: dropped and counted, never raised again
    assert rec.write(GYRO, 1, ser(imu(1))) is False
    assert rec.flush(force=True) is False and rec.dropped == 1
    rec.close()  # the disk is still full: no summary; never raises
    rec.close()
    assert rec.closed and rec.mcap_complete is False and rec.error == str(err)
    assert any("the MCAP has no summary" in f for f in rec.failures), rec.failures
    # what was written before the failure is readable: whole chunks, then nothing
    with pytest.warns(RuntimeWarning):
        bag = open_bag(rec.path)
    assert bag.recovered and bag.warnings[-1].kind == "no_summary"
    got = bag.topics[GYRO][1]
    assert 0 < got < n
    if rec.metadata_written:  # the space the failed chunk took back may hold metadata.yaml
        assert bag.custom_data["error"] == rec.error and bag.custom_data["move_id"] == str(MOVE_ID)
        assert f"of {n} in metadata.yaml" in str(bag.warnings[-1])
    else:
        assert not (rec.path / "metadata.yaml.tmp").exists() and bag.warnings[0].kind == "no_metadata"
    # a disk with no byte free: no bag can start, and none is left behind
    (small_disk / "filler2").write_bytes(b"")
    with open(small_disk / "filler2", "ab") as f, pytest.raises(OSError):
        while True:
            f.write(b"\0" * 65536)
            f.flush()
    names = sorted(p.name for p in small_disk.iterdir())
    with pytest.raises(BagWriteError, match="disk full while recording to"):
        BagRecorder(small_disk, "nospace", {GYRO: IMU})
    assert sorted(p.name for p in small_disk.iterdir()) == names
    # space back: earlier bags are intact, the next recording is normal
    (small_disk / "filler").unlink()
    (small_disk / "filler2").unlink()
    assert list_topics(earlier) == before and not open_bag(earlier).warnings
    nxt = record(small_disk, n=200, name="next")
    assert list_topics(nxt) == before and not open_bag(nxt).warnings


def test_full_disk_then_space_back_before_close_finishes_the_bag(small_disk):
    filler = fill(small_disk, 300_000)
    rec = BagRecorder(small_disk, "full", {GYRO: IMU})
    err, n = write_until_full(rec)
    assert rec.write(GYRO, 1, ser(imu(1))) is False
    filler.unlink()
    rec.close()
    assert rec.mcap_complete and rec.metadata_written and rec.failures == [str(err)]
    bag = open_bag(rec.path)  # read by rosbags, no recovery needed
    assert not bag.warnings and not bag.recovered
    assert bag.topics[GYRO][1] == n  # everything up to the failing write
    assert bag.custom_data == {"error": str(err), "dropped_messages": "1"}
    from mcap.reader import make_reader  # another reader agrees
    with open(next(rec.path.glob("*.mcap")), "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == n


def test_recorder_arguments_are_checked(tmp_path):
    with pytest.raises(BagError, match=r"flush_interval = 0: must be a number > 0 \[s\] or None"):
        BagRecorder(tmp_path, "x", flush_interval=0)
    with pytest.raises(BagError, match="chunk_bytes = 1.5: must be an integer > 0"):
        BagRecorder(tmp_path, "x", chunk_bytes=1.5)
    rec = BagRecorder(tmp_path, "x", {"/g": IMU}, flush_interval=None)
    rec.write("/g", 0, ser(imu(0)))
    assert rec.flush(10**18) is False  # no age limit: only rosbags' 1 MiB, or a forced flush
    assert rec.flush(force=True) is True
    rec.set_custom_data("outcome", "cancelled")
    rec.close()
    with pytest.raises(BagError, match="recorder is closed, cannot set custom data 'error'"):
        rec.set_custom_data("error", "late")
    assert open_bag(rec.path).custom_data == {"outcome": "cancelled"}
