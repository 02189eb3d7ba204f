"""zvshape replay: a bag republished into a live graph is consumed by the real evaluator.

The synthetic bag of ``helpers.make_bag`` (known pendulum, a move event) is replayed by the
``zvshape replay`` CLI in its own process; the installed evaluator node integrates the
replayed gyro and publishes a ResidualReport, which must equal what ``zvshape analyze``
computes from the same bag (same samples, same functions) within 1e-9 rad.
"""

import subprocess
import sys

import pytest

from helpers import EVENT, GYRO, PLAN_T, make_bag, spin_until
from zvshape_ros import rosenv
from zvshape_ros.analysis import analyze as A
from zvshape_ros.cli.replay import load_messages


pytest.importorskip("rclpy")


def test_load_messages_selects_topics_and_reads_qos(tmp_path):
    bag = make_bag(tmp_path, seconds=2.0)
    topics, messages, warns = load_messages(bag, [GYRO, EVENT])
    assert set(topics) == {GYRO, EVENT} and not warns
    assert len(messages) == 2000 + 2
    assert all(a[1] <= b[1] for a, b in zip(messages, messages[1:]))  # log-time order
    typ, qos = topics[GYRO]
    assert typ == "sensor_msgs/msg/Imu" and qos is not None


def test_bag_of_a_killed_recorder_replays_with_its_qos(tmp_path):
    # no metadata.yaml, no MCAP summary: the messages, the warnings and the offered QoS
    bag = make_bag(tmp_path, seconds=1.0, plan=True, abandon=True)
    topics, messages, warns = load_messages(bag, [PLAN_T, GYRO])
    assert len(messages) == 1 + 1000 and "no metadata.yaml" in warns[0] and "without summary" in warns[1]
    assert topics[PLAN_T][1].durability.name == "TRANSIENT_LOCAL"  # latched, as offered


def test_unknown_topic_lists_the_bags_topics(tmp_path, capsys):
    from zvshape_ros.cli import main
    bag = make_bag(tmp_path, seconds=1.0)
    assert main(["replay", str(bag), "--topics", "/nope"]) == 1
    err = capsys.readouterr().err
    assert "no topic /nope" in err and f"{GYRO} [sensor_msgs/msg/Imu" in err


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_replay_feeds_a_live_evaluator(tmp_path, start_node, ros_node):
    from zvshape_interfaces.msg import ResidualReport
    from zvshape_ros import names
    from zvshape_ros.nodes import qos

    bag = make_bag(tmp_path, seconds=6.0)
    expected = A.analyze_bag(bag).moves[0].fields
    reports = []
    ros_node.create_subscription(ResidualReport, names.REPORT_TOPIC, reports.append,
                                 qos.STATE_QOS)
    start_node("evaluator")
    # rate 2: 6 s of bag in about 3 s; the evaluator works on header stamps, not arrival
    replay = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "replay", str(bag),
                               "--rate", "2", "--start-delay", "3"], env=rosenv.child_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert spin_until(ros_node, lambda: reports, 60), "no report from the evaluator"
        out, _ = replay.communicate(timeout=60)
    finally:
        if replay.poll() is None:
            replay.kill()
    assert replay.returncode == 0, out
    assert "published 18002 messages" in out  # gyro, carriage, setpoint: 3 x 6000, 2 events
    rep = reports[0]
    assert rep.move_id == 1 and rep.method == "proposed"
    assert rep.gyro_samples == expected["gyro_samples"]
    for k in A.ANGLE_FIELDS:
        assert abs(getattr(rep, k) - expected[k]) <= 1e-9, k
