"""zvshape replay: a bag republished into a live graph is consumed by the real evaluator.

The synthetic bag of ``helpers.make_bag`` (known pendulum, a move event) is replayed by the
``zvshape replay`` CLI in its own process; the installed evaluator node integrates the
replayed gyro and publishes a ResidualReport, which must equal what ``zvshape analyze``
computes from the same bag (same samples, same functions) within 1e-9 rad. With
``--namespace`` the suite's topics of a bag recorded under /zvshape reach a subscriber in
another namespace, and nothing goes out under /zvshape.
"""

import subprocess
import sys

import pytest

from helpers import EVENT, GYRO, PLAN_T, make_bag, spin_until
from zvshape_ros import rosenv
from zvshape_ros.analysis import analyze as A
from zvshape_ros.bag.errors import BagError
from zvshape_ros.bag.run import load_run
from zvshape_ros.cli.replay import load_messages, load_replay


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
    # the evaluator up and subscribed before the replay starts (a slow start on a loaded
    # machine missed the move's STARTED event, and no report came)
    assert spin_until(ros_node, lambda: ros_node.count_subscribers(GYRO) and
                      ros_node.count_subscribers(EVENT), 60), "the evaluator did not subscribe"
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


def test_namespace_moves_the_suites_topics_and_picks_the_suite(tmp_path):
    # a bag recorded under /zvshape: --namespace other republishes its topics as /other/...
    one = make_bag(tmp_path / "one", seconds=2.0)
    r = load_replay(one, namespace="other")
    assert r.remap == {t: "/other" + t[len("/zvshape"):] for t in r.topics}
    assert r.remap[GYRO] == "/other/gyro" and len(r.messages) == 3 * 2000 + 2
    assert load_replay(one, namespace="/zvshape").remap == {}    # its own: nothing moves
    assert load_replay(one).remap == {}
    # several suites: --namespace of one of them replays that one where it was (as before)
    two = make_bag(tmp_path / "two", name="two", suites={"/crane_a": 0.05, "/crane_b": 0.02})
    r = load_replay(two, namespace="crane_b")
    assert r.remap == {} and {t.split("/")[1] for t in r.topics} == {"crane_b"}
    # ... another namespace needs the suite named; then only its topics move
    with pytest.raises(BagError, match=r"republish under /other \(--from-namespace crane_a\)"):
        load_replay(two, namespace="other")
    r = load_replay(two, ["gyro"], from_namespace="crane_a", namespace="other")
    assert r.remap == {"/crane_a/gyro": "/other/gyro"} and list(r.topics) == ["/crane_a/gyro"]


def test_namespace_without_a_topic_of_the_suite_is_refused(tmp_path, capsys):
    from zvshape_ros.cli import main
    bag = make_bag(tmp_path, seconds=1.0, gyro_topic="/imu/data")   # another recorder's gyro
    assert main(["replay", str(bag), "--topics", "/imu/data", "--namespace", "other"]) == 1
    assert "nothing to republish under /other" in capsys.readouterr().err


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_replay_republishes_under_another_namespace(tmp_path, ros_node, ros_context):
    import rclpy
    from sensor_msgs.msg import Imu
    from zvshape_interfaces.msg import MoveEvent
    from zvshape_ros import names
    from zvshape_ros.nodes import qos
    from zvshape_ros.nodes.common import destroy_node

    bag = make_bag(tmp_path, seconds=2.0)         # recorded under /zvshape
    stamps = load_run(bag).gyro_stamp_ns.tolist()
    # a subscriber in the target namespace, by the suite's relative names
    other = rclpy.create_node("listener", namespace="/other", context=ros_context)
    ros_node.executor_for_test.add_node(other)
    gyro, events, stray = [], [], []
    other.create_subscription(Imu, names.GYRO_TOPIC, gyro.append, qos.STREAM_IN_QOS)
    other.create_subscription(MoveEvent, names.EVENT_TOPIC, events.append, qos.EVENT_QOS)
    # ... and one where the bag was recorded: nothing may arrive there
    ros_node.create_subscription(Imu, names.GYRO_TOPIC, stray.append, qos.STREAM_IN_QOS)
    replay = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "replay", str(bag),
                               "--namespace", "other", "--rate", "2", "--start-delay", "3"],
                              env=rosenv.child_env(), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        assert spin_until(ros_node, lambda: replay.poll() is not None, 60), "the replay did not end"
        out, _ = replay.communicate(timeout=30)
        spin_until(ros_node, lambda: len(events) == 2 and len(gyro) == len(stamps), 5)
    finally:
        if replay.poll() is None:
            replay.kill()
        ros_node.executor_for_test.remove_node(other)
        destroy_node(other)
    assert replay.returncode == 0, out
    assert "the suite under /other" in out and "published 6002 messages" in out, out
    # every gyro sample, in order, as recorded (the bytes are the bag's)
    assert [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in gyro] == stamps
    assert [e.move_id for e in events] == [1, 1]
    assert not stray, f"{len(stray)} gyro messages under /zvshape"
