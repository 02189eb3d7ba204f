"""use_sim_time (issue 11 §4a): a bag replayed with its time on /clock drives the real
evaluator and recorder started with ``use_sim_time:=true``; the evaluator's report is
stamped on the bag's time and the recorder's new bag has its log times on it too.

The synthetic bag of ``helpers.make_bag`` lives at T0 = 1.7e9 s (November 2023): a stamp
from the wall clock instead of the node's would be years off.
"""

import subprocess
import sys
import time

import pytest

from helpers import GYRO, T0, THETA, make_bag, spin_until, wait_future
from zvshape_ros import names, rosenv

pytestmark = pytest.mark.ros
SECONDS = 6.0


@pytest.mark.timeout(600)
def test_evaluator_and_recorder_run_on_the_bags_time(tmp_path, start_node, ros_node):
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    from zvshape_interfaces.msg import ResidualReport
    from zvshape_interfaces.srv import Record
    from zvshape_ros.bag.reader import open_bag
    from zvshape_ros.nodes import qos

    bag = make_bag(tmp_path / "in", seconds=SECONDS)
    reports, clocks = [], []
    ros_node.create_subscription(ResidualReport, names.REPORT_TOPIC, reports.append, qos.STATE_QOS)
    ros_node.create_subscription(Clock, names.CLOCK_TOPIC, clocks.append, QoSProfile(depth=1))
    sim = ["--ros-args", "-p", "use_sim_time:=true"]
    evaluator = start_node("evaluator", *sim)
    recorder = start_node("recorder", *sim, "-p", f"bag_root:={tmp_path / 'out'}",
                          "-p", "player_timeout:=60.0")
    record = ros_node.create_client(Record, names.RECORD_SERVICE, qos_profile=qos.SERVICE_QOS)
    assert spin_until(ros_node, lambda: record.service_is_ready() and "serving" in evaluator.output()
                      or record.service_is_ready(), 180.0), recorder.output()
    replay = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "replay", str(bag),
                               "--clock", "--start-delay", "10"],
                              env=rosenv.child_env(), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        assert spin_until(ros_node, lambda: ros_node.count_publishers(names.GYRO_TOPIC) > 0, 60.0)
        start = wait_future(ros_node, record.call_async(Record.Request(
            command=Record.Request.START, move_id=1, label="simtime")), 60.0)
        assert start.success, start.message
        assert spin_until(ros_node, lambda: reports, 180.0), evaluator.output()
        out, _ = replay.communicate(timeout=120)
    finally:
        if replay.poll() is None:
            replay.kill()
    assert replay.returncode == 0 and "bag time on /clock" in out, out
    stop = wait_future(ros_node, record.call_async(Record.Request(
        command=Record.Request.STOP, move_id=1, outcome="stopped: test")), 60.0)
    assert stop.success, stop.message

    lo, hi = T0 * 10**9, int((T0 + SECONDS + 1.0) * 1e9)
    assert clocks and lo <= clocks[-1].clock.sec * 10**9 + clocks[-1].clock.nanosec <= hi
    rep = reports[0]
    stamp = rep.header.stamp.sec * 10**9 + rep.header.stamp.nanosec
    assert lo <= stamp <= hi, f"report stamped {stamp * 1e-9:.3f} s, not on the bag's time"
    assert abs(stamp * 1e-9 - time.time()) > 86400.0
    assert rep.move_id == 1 and rep.gyro_samples > 0, (rep.message, evaluator.output())

    recorded = open_bag(stop.bag_path)
    assert GYRO in recorded.topics and THETA in recorded.topics
    log_times = [t for _, _, t, _ in recorded.raw_messages()]
    assert len(log_times) > 1000
    assert lo <= min(log_times) and max(log_times) <= hi, \
        (min(log_times) * 1e-9, max(log_times) * 1e-9)


@pytest.mark.timeout(300)
def test_recorder_on_sim_time_keeps_what_came_before_the_first_clock(tmp_path, start_node, ros_node):
    """Messages that reach the recorder before its first /clock (another topic: no order
    between the two) are written with the clock's first time, not dropped and not at 0."""
    from builtin_interfaces.msg import Time
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    from zvshape_interfaces.srv import Record
    from zvshape_ros.bag.reader import open_bag
    from zvshape_ros.nodes import qos

    recorder = start_node("recorder", "--ros-args", "-p", "use_sim_time:=true",
                          "-p", f"bag_root:={tmp_path / 'out'}", "-p", "player_timeout:=60.0",
                          "-p", "match_wait:=0.5")
    gyro = ros_node.create_publisher(Imu, names.GYRO_TOPIC, qos.STREAM_QOS)
    clock = ros_node.create_publisher(Clock, names.CLOCK_TOPIC, QoSProfile(depth=1))
    record = ros_node.create_client(Record, names.RECORD_SERVICE, qos_profile=qos.SERVICE_QOS)
    assert spin_until(ros_node, lambda: record.service_is_ready() and gyro.get_subscription_count()
                      and clock.get_subscription_count(), 180.0), recorder.output()
    start = wait_future(ros_node, record.call_async(Record.Request(
        command=Record.Request.START, move_id=7, label="early")), 60.0)
    assert start.success, start.message

    def send(n, first):
        for k in range(n):
            msg = Imu()
            msg.header.stamp = Time(sec=T0, nanosec=(first + k) * 1_000_000)
            gyro.publish(msg)
            spin_until(ros_node, lambda: False, 0.002)

    send(50, 0)                                   # the recorder has no time yet
    spin_until(ros_node, lambda: False, 0.5)
    for _ in range(25):                           # the clock starts at T0 + 0.5 s
        clock.publish(Clock(clock=Time(sec=T0, nanosec=500_000_000)))
        spin_until(ros_node, lambda: False, 0.02)
    send(50, 50)
    spin_until(ros_node, lambda: False, 1.0)
    stop = wait_future(ros_node, record.call_async(Record.Request(
        command=Record.Request.STOP, move_id=7, outcome="stopped: test")), 60.0)
    assert stop.success, stop.message

    recorded = open_bag(stop.bag_path)
    log_times = [t for topic, _, t, _ in recorded.raw_messages() if topic == GYRO]
    assert len(log_times) == 100, (len(log_times), recorder.output())
    assert min(log_times) == T0 * 10**9 + 500_000_000, min(log_times)
