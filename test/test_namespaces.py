"""Several suites in one graph: relative names, a namespace per rig (issue 10 §2).

Two suites, crane_a and crane_b, run in one ROS domain as real processes; crane_b's rig
has a longer pendulum (f_d = 1.00 Hz instead of 1.42 Hz) while both shapers design for
1.42 Hz. A move sent to each runs on its own rig only, each bag holds its own suite's
topics only, and the reports differ as the rigs do. The bag side: the analysis finds a
suite's topics whatever its namespace and asks which one when a bag holds several.
"""

import json
import re
import shutil

import numpy as np
import pytest

from helpers import EXAMPLES, REPO, SuiteUnderTest, make_bag, spin_until
from zvshape_ros import names
from zvshape_ros.bag.errors import BagError
from zvshape_ros.bag.reader import list_topics
from zvshape_ros.bag.run import load_run, suite_namespace
from zvshape_ros.cli import main
from zvshape_ros.cli.replay import load_messages
from zvshape_ros.nodes.recorder import PER_MOVE, STREAMS

FD_B = 1.00  # [Hz] crane_b's pendulum (crane_a: the ideal rig's 1.42 Hz)


#: [Hz] setpoints and rig ticks: half the shipped 1 kHz, so that two suites (ten node
#: processes) fit a shared 2-core machine; the evaluator's gap limit is 3 ms, so 2 ms
#: samples are a gap-free stream to it
RATE = 500.0


def ideal_rig(tmp_path, fd):
    """The ideal rig's config at :data:`RATE` with damped frequency ``fd`` (1.42 Hz as
    shipped; lower: a longer pendulum)."""
    text = (REPO / "config" / "rig_ideal.yaml").read_text()
    text, n = re.subn(r"(?m)^(\s+fd:\s*)1\.42\b", rf"\g<1>{fd}", text)
    text, m = re.subn(r"(?m)^(\s+rate_hz:\s*)1000\.0(?=\s|$)", rf"\g<1>{RATE}", text)
    assert n == m == 1, "config/rig_ideal.yaml has no 'fd: 1.42' / 'rate_hz: 1000.0' line any more"
    path = tmp_path / f"rig_fd{fd}.yaml"
    path.write_text(text)
    return path


@pytest.mark.ros
def test_two_suites_in_one_domain_each_move_runs_on_its_own_rig(start_node, ros_node, tmp_path):
    from action_msgs.msg import GoalStatus
    from rclpy.qos import HistoryPolicy, QoSProfile
    from sensor_msgs.msg import JointState

    from zvshape_ros.nodes import qos

    a = SuiteUnderTest(start_node, ros_node, tmp_path / "crane_a", namespace="crane_a")
    b = SuiteUnderTest(start_node, ros_node, tmp_path / "crane_b", namespace="crane_b")
    # ten node processes on a shared machine: generous start-up bounds, 500 Hz, no truth
    # (and a recorder that waits 5 s, not 1 s, before it takes a starved player for lost)
    light = {"rig_simulator": {"publish_truth": False}, "player": {"rate": RATE},
             "recorder": {"player_timeout": 5.0}}
    a.start(rig=ideal_rig(tmp_path, 1.42), serve_timeout=120.0, **light)
    b.start(rig=ideal_rig(tmp_path, FD_B), serve_timeout=120.0, **light)
    # each rig's carriage, watched from outside both suites: the newest sample whenever the
    # test spins (depth 1: a Python test node does not keep up with two 1 kHz streams)
    seen = {"a": [], "b": []}
    newest = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                        reliability=qos.STREAM_IN_QOS.reliability,
                        durability=qos.STREAM_IN_QOS.durability)
    for key, suite in (("a", a), ("b", b)):
        ros_node.create_subscription(JointState, suite.name(names.CARRIAGE_TOPIC),
                                     lambda m, k=key: seen[k].append(m.position[0]), newest)
    assert spin_until(ros_node, lambda: seen["a"] and seen["b"], 60.0)
    # the same move designed by each suite's shaper for 1.42 Hz, in opposite directions,
    # one after the other: while one suite moves, the other rig stays where it is
    res = {}
    for key, suite, distance in (("a", a, 0.10), ("b", b, -0.05)):
        mark = {k: len(v) for k, v in seen.items()}
        status, res[key], _ = suite.execute(timeout=120.0, method="proposed", distance=distance,
                                            duration=0.8, settle_time=3.0)
        assert status == GoalStatus.STATUS_SUCCEEDED, (key, res[key].message)
        # the newest samples after the result: a test node starved beside ten nodes and two
        # busy loops takes them seconds late, so wait for the move's end position to show
        spin_until(ros_node, lambda: abs(seen[key][-1] - seen[key][mark[key]] - distance) < 1e-6,
                   30.0)
        spin_until(ros_node, lambda: False, 1.0)
        other = "b" if key == "a" else "a"
        still = seen[other][mark[other]:]
        assert len(still) > 20 and np.ptp(still) < 1e-9, (other, len(still), np.ptp(still))
        assert seen[key][-1] - seen[key][mark[key]] == pytest.approx(distance, abs=1e-6)
    ra, rb = res["a"], res["b"]
    assert ra.move_id != rb.move_id
    # each rig followed its own setpoints: the final positions are its own move's
    assert np.mean(seen["a"][-50:]) == pytest.approx(0.10, abs=1e-6)
    assert np.mean(seen["b"][-50:]) == pytest.approx(-0.05, abs=1e-6)
    # the rig of each counted exactly its own move's setpoints
    for r in (ra, rb):
        assert r.setpoint_stats.received == r.setpoint_stats.sent == 0.8 * RATE + 1
        assert r.setpoint_stats.missing == 0
    # reports differ as the rigs do: crane_a is the rig the shaper designs for, crane_b
    # swings at its own, lower frequency after the mis-tuned move
    assert ra.residual_amplitude < 1e-3 * rb.residual_amplitude, (ra.residual_amplitude,
                                                                   rb.residual_amplitude)
    assert rb.report.identified_fd == pytest.approx(FD_B, rel=0.02)
    # each bag holds its own suite's topics, resolved in its namespace, and nothing else
    expected = {suite: {names.resolve(t, suite.namespace) for t in (*STREAMS, *PER_MOVE)}
                for suite in (a, b)}
    for suite, r in ((a, ra), (b, rb)):
        assert r.bag_path.startswith(str(suite.bag_root))
        topics = set(list_topics(r.bag_path))
        assert topics == expected[suite], topics ^ expected[suite]
        run = load_run(r.bag_path, require=("gyro", "carriage", "setpoint"))
        assert run.namespace == suite.namespace
        moving = run.setpoints["move_id"][run.setpoints["move_id"] != 0]
        assert moving.size and set(moving.tolist()) == {r.move_id}
        assert [p["move_id"] for p in run.plans] == [r.move_id]
        assert [rep["move_id"] for rep in run.reports] == [r.move_id]
    # the analysis of each bag finds its suite by the names' ends and agrees with its report
    for r in (ra, rb):
        out = tmp_path / f"{r.move_id}.json"
        assert main(["analyze", r.bag_path, "--json", str(out), "--quiet"]) == 0
        doc = json.loads(out.read_text())
        move, = doc["bags"][0]["moves"]
        assert move["report"]["residual_amplitude"] == pytest.approx(r.residual_amplitude, rel=1e-6,
                                                                     abs=1e-12)


@pytest.mark.ros
def test_a_client_of_one_namespace_does_not_reach_another(start_node, ros_node, tmp_path):
    """The shaper of crane_a serves /crane_a/plan_move only: a client of /zvshape (the
    default) and one of crane_b see no server."""
    a = SuiteUnderTest(start_node, ros_node, tmp_path, namespace="crane_a")
    a.start(nodes=("shaper",), serve_timeout=120.0)
    from zvshape_interfaces.srv import PlanMove

    from zvshape_ros.nodes import qos
    other = {ns: ros_node.create_client(PlanMove, names.resolve(names.PLAN_SERVICE, ns),
                                        qos_profile=qos.SERVICE_QOS)
             for ns in (None, "crane_b")}
    response = a.plan(distance=0.1, duration=0.8)
    assert response.success, response.message
    assert not spin_until(ros_node, lambda: any(c.service_is_ready() for c in other.values()), 3.0)
    assert "/crane_a/plan_move" in {n for n, _ in ros_node.get_service_names_and_types()}


# ------------------------------------------------------------------------ bags, no ROS graph

def test_example_bags_are_found_in_the_default_namespace():
    assert EXAMPLES, "no example bags in bags/examples"
    for bag in EXAMPLES:
        assert suite_namespace(list_topics(bag)) == names.DEFAULT_NAMESPACE
        run = load_run(bag)
        assert run.namespace == names.DEFAULT_NAMESPACE
        assert run.resolved["gyro"] == names.resolve(names.GYRO_TOPIC) and run.gyro_t.size > 1000


@pytest.fixture(scope="module")
def two_suites_bag(tmp_path_factory):
    """A bag of two suites, /crane_a swinging 0.05 rad and /crane_b 0.02 rad (written once,
    about 2.5 s; the tests only read it)."""
    return make_bag(tmp_path_factory.mktemp("two"), name="two",
                    suites={"/crane_a": 0.05, "/crane_b": 0.02})


def test_a_bag_of_another_namespace_is_analysed_as_the_default_one(tmp_path):
    plain = make_bag(tmp_path / "plain", name="plain")
    moved = make_bag(tmp_path / "moved", name="moved", namespace="/plant/crane_a")
    assert "/plant/crane_a/carriage/joint_states" in list_topics(moved)
    got = {}
    for key, bag in (("plain", plain), ("moved", moved)):
        out = tmp_path / f"{key}.json"
        assert main(["analyze", str(bag), "--json", str(out), "--quiet"]) == 0
        got[key] = json.loads(out.read_text())["bags"][0]
    assert got["moved"]["gyro_topic"] == "/plant/crane_a/gyro"
    assert got["moved"]["moves"] == got["plain"]["moves"]
    # identify finds it too
    assert main(["identify", str(moved), "--json", str(tmp_path / "id.json")]) == 0
    ident = json.loads((tmp_path / "id.json").read_text())["identification"]
    assert ident["modes"][0]["fd"] == pytest.approx(1.42, rel=0.01)


def test_a_bag_of_two_suites_needs_namespace_and_it_picks_one(two_suites_bag, tmp_path, capsys):
    bag = two_suites_bag
    assert names.namespaces_in(list_topics(bag)) == ["/crane_a", "/crane_b"]
    with pytest.raises(BagError, match=r"2 suites, under the namespaces /crane_a, /crane_b: "
                                       r"choose one \(--namespace crane_a\)"):
        load_run(bag)
    assert main(["analyze", str(bag)]) == 2
    assert "namespaces /crane_a, /crane_b" in capsys.readouterr().err
    with pytest.raises(BagError, match=r"no topic of the suite under namespace /crane_c; the "
                                       r"bag holds them under /crane_a, /crane_b"):
        load_run(bag, namespace="crane_c")
    amp = {}
    for ns in ("crane_a", "crane_b"):
        out = tmp_path / f"{ns}.json"
        assert main(["analyze", str(bag), "--namespace", ns, "--json", str(out), "--quiet"]) == 0
        doc = json.loads(out.read_text())["bags"][0]
        assert doc["gyro_topic"] == f"/{ns}/gyro"
        amp[ns] = doc["moves"][0]["report"]["residual_amplitude"]
    assert amp["crane_a"] == pytest.approx(0.05, rel=0.02)   # each suite's own swing
    assert amp["crane_b"] == pytest.approx(0.02, rel=0.02)
    # the top-level option does the same
    assert main(["--namespace", "crane_b", "analyze", str(bag), "--json", str(tmp_path / "g.json"),
                 "--quiet"]) == 0
    assert json.loads((tmp_path / "g.json").read_text())["bags"][0]["gyro_topic"] == "/crane_b/gyro"
    # identify: the same choice, the same error without it
    assert main(["identify", str(bag)]) == 1
    assert "choose one (--namespace crane_a)" in capsys.readouterr().err
    assert main(["identify", str(bag), "--namespace", "crane_b", "--json",
                 str(tmp_path / "id.json")]) == 0
    assert json.loads((tmp_path / "id.json").read_text())["bag"] == str(bag)
    # absolute topics need no namespace
    run = load_run(bag, "/crane_b/gyro", "/crane_b/carriage/joint_states", "/crane_b/setpoint",
                   angle_topic=None, event_topic="/crane_b/move_event", report_topic=None,
                   plan_topic=None, request_topic=None, trajectory_topic=None)
    assert run.resolved["gyro"] == "/crane_b/gyro" and run.namespace == ""


def test_replay_resolves_relative_topics_in_the_bags_suite(two_suites_bag, tmp_path):
    bag = two_suites_bag
    with pytest.raises(BagError, match="choose one"):
        load_messages(bag, ["gyro"])
    topics, messages, _ = load_messages(bag, ["gyro", "move_event"], namespace="crane_b")
    assert set(topics) == {"/crane_b/gyro", "/crane_b/move_event"}
    assert {t for t, _, _ in messages} == set(topics)
    # --namespace alone: that suite's topics, minus --exclude
    topics, _, _ = load_messages(bag, exclude=["setpoint"], namespace="/crane_a")
    assert set(topics) == {"/crane_a/gyro", "/crane_a/carriage/joint_states", "/crane_a/move_event"}
    # a one-suite bag needs no namespace for relative names
    one = tmp_path / "one"
    shutil.copytree(EXAMPLES[0], one)
    topics, _, _ = load_messages(one, ["gyro"])
    assert set(topics) == {names.resolve(names.GYRO_TOPIC)}


def test_names_are_relative_and_namespaces_validated():
    relative = [v for k, v in vars(names).items()
                if k.endswith(("_TOPIC", "_SERVICE", "_ACTION")) and isinstance(v, str)]
    # /clock is ROS-wide (rclpy's TimeSource listens there), the one absolute name
    assert relative and not [v for v in relative if v.startswith("/") and v != names.CLOCK_TOPIC]
    assert names.namespace("crane_a") == names.namespace("/crane_a/") == "/crane_a"
    assert names.resolve("gyro", "/") == "/gyro"
    for bad in ("9crane", "crane-a", "a//b", "crâne"):
        with pytest.raises(ValueError, match="namespace"):
            names.namespace(bad)
    with pytest.raises(SystemExit):
        main(["launch", "--namespace", "crane-a"])


def test_the_launcher_puts_every_node_in_the_namespace_asked_for():
    from zvshape_ros.suite.launcher import NODES, Suite

    default, moved = Suite(), Suite(namespace="crane_a")
    for name in NODES:
        assert default.command(name)[-2:] == ["-r", f"__ns:={names.DEFAULT_NAMESPACE}"]
        assert moved.command(name)[-2:] == ["-r", "__ns:=/crane_a"]
