"""Tests of zvshape_ros.analysis.bags: round trips through real rosbag2/MCAP files.

Messages are serialised by rclpy (the real rmw), as a raw subscription would deliver
them; no node is created. Bags are read back with rosbags and with the mcap library.
"""

import threading

import numpy as np
import pytest
import yaml

from zvshape_ros.analysis import bags

rclpy_ser = pytest.importorskip("rclpy.serialization")
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402
from zvshape_interfaces.msg import MoveRequest, ResidualReport, Setpoint  # noqa: E402

ser = rclpy_ser.serialize_message
T0 = 1_700_000_000  # [s] epoch of the synthetic run
TOPICS = {"/zvshape/gyro": bags.IMU, "/zvshape/carriage/joint_states": bags.JOINT_STATE,
          "/zvshape/setpoint": bags.SETPOINT, "/zvshape/request": "zvshape_interfaces/msg/MoveRequest",
          "/zvshape/report": "zvshape_interfaces/msg/ResidualReport",
          "/zvshape/trajectory": "trajectory_msgs/msg/JointTrajectory"}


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
    with bags.BagRecorder(root, name, TOPICS, **kw) as rec:
        t = T0 * 10**9
        rec.write("/zvshape/request", t, ser(request()))
        rec.write("/zvshape/trajectory", t, ser(trajectory()))
        for i in range(n):
            ti = t + i * 1_000_000 + 50_000
            rec.write("/zvshape/gyro", ti, ser(imu(i)))
            rec.write("/zvshape/carriage/joint_states", ti, ser(joint(i)))
            rec.write("/zvshape/setpoint", ti, ser(setpoint(i)))
        rec.write("/zvshape/report", t + n * 1_000_000, ser(report()))
    return rec.path


def test_metadata_is_rosbag2_jazzy(tmp_path):
    path = record(tmp_path)
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [path.name + ".mcap"] and info["message_count"] == 33
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    gyro = topics["/zvshape/gyro"]
    assert gyro["message_count"] == 10
    assert gyro["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert gyro["topic_metadata"]["type_description_hash"].startswith("RIHS01_")


def test_round_trip_rosbags(tmp_path):
    path = record(tmp_path)
    got = {}
    for topic, t, msg in bags.read_messages(path):
        got.setdefault(topic, []).append((t, msg))
    assert {k: len(v) for k, v in got.items()} == {**{k: 10 for k in TOPICS}, **dict.fromkeys(
        ["/zvshape/request", "/zvshape/report", "/zvshape/trajectory"], 1)}
    g = got["/zvshape/gyro"][3][1]
    assert (g.header.stamp.sec, g.header.stamp.nanosec, g.header.frame_id) == (T0, 3_000_000, "gyro")
    assert g.angular_velocity.z == np.sin(3 / 50) and g.orientation_covariance[0] == -1.0
    s = got["/zvshape/setpoint"][9][1]
    assert (s.seq, s.move_id, s.move_sample, s.acceleration, s.last) == (109, 7, 9, 7.5, True)
    j = got["/zvshape/carriage/joint_states"][5][1]
    assert j.name == ["carriage"] and j.position.tolist() == [5e-4] and j.effort.size == 0
    r = got["/zvshape/request"][0][1]
    assert (r.method, r.unshaped, r.distance) == ("zv", "versine", 0.22)
    assert r.mode_frequencies.tolist() == [1.42, 4.0]
    rep = got["/zvshape/report"][0][1]
    assert rep.setpoint_stats.planned == 900 and rep.setpoint_stats.p99_period_error == 1.5e-4
    tr = got["/zvshape/trajectory"][0][1]
    assert [p.positions.tolist() for p in tr.points] == [[0.0], [0.1], [0.2]]
    assert got["/zvshape/gyro"][3][0] == T0 * 10**9 + 3_050_000  # log time as written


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
    assert len(got["/zvshape/gyro"]) == 10
    assert got["/zvshape/gyro"][4].angular_velocity.z == np.sin(4 / 50)
    s = got["/zvshape/setpoint"][9]
    assert (s.seq, s.move_id, s.move_sample, s.last) == (109, 7, 9, True)
    r = got["/zvshape/request"][0]
    assert r.method == "zv" and list(r.mode_frequencies) == [1.42, 4.0]
    rep = got["/zvshape/report"][0]
    assert rep.setpoint_stats.planned == 900 and rep.identified_fd == 1.42
    assert list(got["/zvshape/trajectory"][0].points[2].accelerations) == [0.3 * 2]


def test_constants_without_comments():
    # rosbags keeps '# ...' in string constants; we strip comments as rosidl does
    store = bags.typestore()
    assert store.types["zvshape_interfaces/msg/MoveRequest"].METHOD_ZV == MoveRequest.METHOD_ZV == "zv"


def test_never_overwrites(tmp_path, monkeypatch):
    monkeypatch.setattr(bags.time, "strftime", lambda fmt: "20260101-000000")
    recs = [bags.BagRecorder(tmp_path, "same") for _ in range(3)]
    for r in recs:
        r.close()
    assert [r.path.name for r in recs] == ["20260101-000000_same", "20260101-000000_same_2",
                                           "20260101-000000_same_3"]
    assert all((r.path / "metadata.yaml").exists() for r in recs)


def test_closes_on_exception(tmp_path):
    with pytest.raises(RuntimeError, match="move failed"):
        with bags.BagRecorder(tmp_path, "fail", {"/zvshape/gyro": bags.IMU}) as rec:
            rec.write("/zvshape/gyro", 5, ser(imu(0)))
            raise RuntimeError("move failed")
    assert rec.closed and bags.list_topics(rec.path) == {"/zvshape/gyro": (bags.IMU, 1)}
    rec.close()  # idempotent
    assert rec.write("/zvshape/gyro", 6, ser(imu(1))) is False and rec.dropped == 1


def test_recorder_errors(tmp_path):
    with bags.BagRecorder(tmp_path, "e", {"/a": bags.IMU}) as rec:
        with pytest.raises(bags.BagError, match="topic /b was not added"):
            rec.write("/b", 0, b"")
        with pytest.raises(bags.BagError, match="topic /a added twice"):
            rec.add_topic("/a", bags.IMU)
        with pytest.raises(bags.BagError, match="unknown message type 'no/msg/Such'"):
            rec.add_topic("/c", "no/msg/Such")


def test_threads_write_concurrently(tmp_path):
    raw = ser(imu(0))
    with bags.BagRecorder(tmp_path, "mt", {f"/t{k}": bags.IMU for k in range(4)}) as rec:
        def work(k):
            for i in range(500):
                rec.write(f"/t{k}", i, raw)
        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        [t.start() for t in threads]
        [t.join() for t in threads]
    assert bags.list_topics(rec.path) == {f"/t{k}": (bags.IMU, 500) for k in range(4)}


def test_qos_profile_from_rclpy():
    from rclpy.qos import qos_profile_sensor_data
    q = bags.qos_profile(qos_profile_sensor_data)
    assert (q.reliability.name, q.history.name, q.depth) == ("BEST_EFFORT", "KEEP_LAST", 5)
    assert bags.qos_profile({"reliability": "best_effort"}).reliability.name == "BEST_EFFORT"


def test_single_mcap_and_folder_without_metadata(tmp_path):
    path = record(tmp_path)
    mcap = path / (path.name + ".mcap")
    assert bags.list_topics(mcap)["/zvshape/gyro"] == (bags.IMU, 10)
    (path / "metadata.yaml").unlink()
    run = bags.load_run(path)
    assert run.gyro_t.size == 10 and not run.warnings


def test_load_run(tmp_path):
    run = bags.load_run(record(tmp_path))
    np.testing.assert_array_equal(run.gyro_stamp_ns, T0 * 10**9 + np.arange(10) * 1_000_000)
    np.testing.assert_array_equal(run.gyro_rate, np.sin(np.arange(10) / 50))
    assert run.gyro_t.dtype == np.float64 and run.gyro_t[1] - run.gyro_t[0] == pytest.approx(1e-3, abs=1e-6)
    np.testing.assert_array_equal(run.carriage_position, 1e-4 * np.arange(10))
    assert run.carriage_joint == "carriage" and run.carriage_velocity[0] == 0.1
    sp = run.setpoints
    np.testing.assert_array_equal(sp["seq"], 100 + np.arange(10))
    assert sp["last"].dtype == bool and sp["last"].tolist() == [False] * 9 + [True]
    assert run.reports[0]["setpoint_stats"]["planned"] == 900 and run.requests[0]["method"] == "zv"
    assert len(run.trajectories[0]["points"]) == 3 and run.events == [] and run.angle["t"].size == 0
    x = bags.load_run(record(tmp_path, name="x"), gyro_axis="x")
    np.testing.assert_array_equal(x.gyro_rate, 0.1 * np.arange(10))


def test_fast_path_equals_deserialize(tmp_path):
    """Mixed frame_id lengths, joint lists, an empty velocity and big-endian CDR."""
    store = bags.typestore()
    with bags.BagRecorder(tmp_path, "mixed", {"/g": bags.IMU, "/j": bags.JOINT_STATE,
                                              "/s": bags.SETPOINT}) as rec:
        for i in range(60):
            rec.write("/g", i, ser(imu(i, frame="g" * (i % 7))))
            rec.write("/j", i, ser(joint(i, names=("carriage", "hook")[: 1 + i % 2][::-1], vel=i % 5 > 0)))
            rec.write("/s", i, ser(setpoint(i)))
        be = store.deserialize_cdr(ser(imu(99)), bags.IMU)  # a big-endian message too
        rec.write("/g", 99, store.serialize_cdr(be, bags.IMU, little_endian=False))
    kw = dict(gyro_topic="/g", carriage_topic="/j", setpoint_topic="/s")
    fast, slow = bags.load_run(rec.path, **kw), bags.load_run(rec.path, fast=False, **kw)
    for f in ("gyro_stamp_ns", "gyro_t", "gyro_rate", "carriage_t", "carriage_position", "carriage_velocity"):
        np.testing.assert_array_equal(getattr(fast, f), getattr(slow, f), err_msg=f)
    for k in slow.setpoints:
        np.testing.assert_array_equal(fast.setpoints[k], slow.setpoints[k], err_msg=k)
    assert fast.gyro_rate[-1] == np.sin(99 / 50)
    assert np.isnan(fast.carriage_velocity[::5]).all() and fast.carriage_position[1] == 1e-4 + 1  # "carriage" by name


def test_rmw_padding_tolerated():
    raw = ser(joint(1, vel=False))  # rmw_fastrtps adds padding rosbags' strict check refuses
    msg = bags.deserialize(bags.typestore(), raw, bags.JOINT_STATE)
    assert msg.position.tolist() == [1e-4] and msg.velocity.size == 0


def test_truncated_mcap_recovers(tmp_path):
    path = record(tmp_path, n=6000)  # about 2.8 MB: three 1 MiB chunks
    mcap = path / (path.name + ".mcap")
    whole = mcap.read_bytes()
    mcap.write_bytes(whole[: int(len(whole) * 0.6)])
    with pytest.warns(RuntimeWarning, match="truncated"):
        bag = bags.open_bag(path)
    (w,) = bag.warnings
    assert bag.recovered and w.messages_expected == 18003
    assert 9000 < w.messages_recovered < 18003 and w.bytes_recovered + w.bytes_lost == len(whole) * 6 // 10
    assert f"recovered {w.messages_recovered} messages of 18003" in str(w) and str(mcap) in str(w)
    with pytest.warns(RuntimeWarning):
        run = bags.load_run(path)
    n = run.gyro_t.size
    assert 3000 < n < 6000 and run.warnings
    np.testing.assert_array_equal(run.gyro_rate, np.sin(np.arange(n) / 50))  # the first n, intact
    assert run.requests[0]["method"] == "zv"


def test_bad_paths(tmp_path):
    with pytest.raises(bags.BagError, match="nothere: no such file"):
        bags.open_bag(tmp_path / "nothere")
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "readme.txt").write_text("x")
    with pytest.raises(bags.BagError, match=r"notabag: not a bag .*readme.txt"):
        bags.open_bag(tmp_path / "notabag")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello world, not an mcap")
    with pytest.raises(bags.BagError, match="junk.mcap: not an MCAP file"):
        bags.open_bag(junk)


def test_missing_topic_lists_topics(tmp_path):
    path = record(tmp_path)
    with pytest.raises(bags.BagError, match=r"topic /imu not found; the bag has .*/zvshape/gyro \[sensor_msgs/msg/Imu, 10\]"):
        bags.load_run(path, gyro_topic="/imu")
    run = bags.load_run(path, setpoint_topic="/absent")  # optional topics may be absent
    assert run.setpoints["seq"].size == 0 and run.setpoints["seq"].dtype == np.uint64


def test_wrong_gyro_type(tmp_path):
    path = record(tmp_path)
    with pytest.raises(bags.BagError, match=str(path) + r".*topic /zvshape/setpoint has type "
                       r"zvshape_interfaces/msg/Setpoint, expected sensor_msgs/msg/Imu"):
        bags.load_run(path, gyro_topic="/zvshape/setpoint")


def test_find_gaps():
    t = np.arange(100) * 1e-3
    t[50:] += 0.0025  # one step of 3.5 periods
    assert bags.find_gaps(t, 1e-3).tolist() == [49]
    assert bags.find_gaps(t, 1e-3, factor=4).size == 0
    with pytest.raises(ValueError, match="nominal_period"):
        bags.find_gaps(t, 0)
