"""The node suite in separate processes over DDS (lockstep rig clock): moves, bags, faults."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import spin_until, wait_for, wait_future, warm_up_action
from zvshape_ros import rosenv

pytestmark = pytest.mark.ros


def _args(params):
    out = []
    for key, value in params.items():
        out += ["-p", f"{key}:={str(value).lower() if isinstance(value, bool) else value}"]
    return ["--ros-args", *out] if out else []


@pytest.fixture
def suite(start_node, ros_node, tmp_path):
    """Start the suite (ideal rig by default); returns a dict of node processes + clients."""
    from rclpy.action import ActionClient

    from zvshape_interfaces.action import ExecuteMove
    from zvshape_interfaces.srv import PlanMove
    from zvshape_ros.nodes.launcher import params_file

    params = str(params_file())

    def start(rig="ideal", nodes=("shaper", "rig_simulator", "evaluator", "recorder", "player"),
              **overrides):
        base = {"rig_simulator": {"config": rig, "publish_truth": True},
                "recorder": {"bag_root": tmp_path / "bags"},
                "player": {"max_catch_up": 10.0, "settle_time": 1.5}}
        procs = {}
        for name in nodes:
            p = {**base.get(name, {}), **overrides.get(name, {})}
            procs[name] = start_node(name, "--ros-args", "--params-file", params,
                                     *_args(p)[1:])
        client = ActionClient(ros_node, ExecuteMove, "/zvshape/execute_move")
        plan = ros_node.create_client(PlanMove, "/zvshape/plan_move")
        if "player" in nodes:
            assert spin_until(ros_node, client.server_is_ready, 30.0), procs["player"].output()
            warm_up_action(ros_node, client)
        if "shaper" in nodes:
            assert spin_until(ros_node, plan.service_is_ready, 30.0), procs["shaper"].output()
        return procs, client, plan

    return start


def execute(ros_node, client, timeout=60.0, cancel_after=None, **fields):
    from zvshape_interfaces.action import ExecuteMove

    goal = ExecuteMove.Goal()
    for key, value in fields.items():
        target = goal if key in ("settle_time", "skip_recording", "bag_name") else goal.move
        setattr(target, key, value)
    feedback = []
    handle = wait_future(ros_node, client.send_goal_async(
        goal, feedback_callback=lambda fb: feedback.append(fb.feedback)), 20.0)
    assert handle.accepted
    result_future = handle.get_result_async()
    if cancel_after is not None:
        assert spin_until(ros_node, lambda: feedback and feedback[-1].progress >= cancel_after,
                          30.0), "the move never reached the cancel point"
        wait_future(ros_node, handle.cancel_goal_async(), 10.0)
    response = wait_future(ros_node, result_future, timeout)
    return response.status, response.result, feedback


def plan(ros_node, client, **fields):
    from zvshape_interfaces.srv import PlanMove

    request = PlanMove.Request()
    for key, value in fields.items():
        setattr(request.move, key, value)
    return wait_future(ros_node, client.call_async(request), 20.0)


def test_ideal_rig_proposed_residual_below_one_percent_of_unshaped(suite, ros_node):
    from action_msgs.msg import GoalStatus

    _, client, _ = suite("ideal")
    results = {}
    for method, distance in (("proposed", 0.16), ("unshaped", -0.16)):
        status, result, _ = execute(ros_node, client, method=method, unshaped="versine",
                                    distance=distance, duration=0.76)
        assert status == GoalStatus.STATUS_SUCCEEDED, result.message
        results[method] = result
    prop, base = results["proposed"], results["unshaped"]
    assert prop.setpoint_stats.missed == 0 and prop.setpoint_stats.sent == 761
    # the rig's side of the count (RigMoveStats, through the evaluator's report)
    assert (prop.setpoint_stats.received, prop.setpoint_stats.missing) == (761, 0)
    assert prop.residual_amplitude < 0.01 * base.residual_amplitude, (
        prop.residual_amplitude, base.residual_amplitude)
    assert math.radians(1.0) < base.residual_amplitude
    # the ideal rig is the linear model: identified free oscillation of the unshaped move
    assert base.report.identified_fd == pytest.approx(1.42, rel=0.01)
    assert base.report.identified_zeta == pytest.approx(0.15, rel=0.05)


def test_bags_open_with_rosbags_and_the_mcap_reader(suite, ros_node):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from zvshape_ros.analysis.bags import typestore

    procs, client, _ = suite("ideal")
    _, result, _ = execute(ros_node, client, method="zv", distance=0.1, duration=0.8)
    assert result.success, result.message + procs["evaluator"].output()
    bag = Path(result.bag_path)
    assert wait_for(lambda: (bag / "metadata.yaml").is_file(), 10.0)
    counts = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        reader.typestore.register({k: v for k, v in typestore().fielddefs.items()
                                   if k.startswith("zvshape_interfaces/")})
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/zvshape/report":
                report = reader.deserialize(raw, conn.msgtype)
    assert report.move_id == result.report.move_id
    assert report.residual_amplitude == result.residual_amplitude
    # the bag alone must hold the bias window (0.5 s), the move (0.8 s) and the residual
    # window (1.5 s): the gyro at 1 kHz
    assert counts["/zvshape/gyro"] >= 500 + 800 + 1500
    # the recorder answered START once every topic was matched: the bag alone gives the
    # live report, from the same gyro samples (bias window included)
    from zvshape_ros.analysis.analyze import analyze_bag
    move, = analyze_bag(bag).moves
    assert move.fields["gyro_samples"] == result.report.gyro_samples
    assert move.fields["residual_amplitude"] == pytest.approx(result.residual_amplitude, abs=1e-9)
    assert counts["/zvshape/request"] == 1 and counts["/zvshape/planned_trajectory"] == 1
    mcap_file = next(bag.glob("*.mcap"))
    seen = {}
    with open(mcap_file, "rb") as fh:
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages(topics=["/zvshape/request", "/zvshape/setpoint"]):
            seen.setdefault(channel.topic, msg)
    assert seen["/zvshape/request"].method == "zv"
    assert seen["/zvshape/request"].distance == pytest.approx(0.1)
    assert hasattr(seen["/zvshape/setpoint"], "move_sample")


@pytest.mark.parametrize("fields, field_name", [
    ({"duration": float("nan")}, "duration"),
    ({"duration": -1.0}, "duration"),
    ({"duration": 0.3}, "duration"),                     # below 1/f_d for the proposed method
    ({"method": "bogus"}, "method"),
    ({"distance": 5.0}, "distance"),                     # beyond the stroke
    ({"duration": 0.71, "distance": 0.5}, "duration"),   # velocity/acceleration limits
    ({"mode_frequencies": [1.42], "damping_ratios": [1.0]}, "damping_ratios[0]"),
    ({"mode_frequencies": [-1.0], "damping_ratios": [0.1]}, "mode_frequencies[0]"),
    ({"mode_frequencies": [1.42, 2.0], "damping_ratios": [0.1]}, "damping_ratios"),
    ({"sample_rate": 10.0}, "sample_rate"),
])
def test_bad_plan_requests_are_refused_naming_the_field_and_the_shaper_keeps_serving(
        suite, ros_node, fields, field_name):
    _, _, client = suite(nodes=("shaper",))
    request = {"distance": 0.16, "duration": 0.76, **fields}
    response = plan(ros_node, client, **request)
    assert not response.success
    assert field_name in response.message and "must be" in response.message, response.message
    good = plan(ros_node, client, distance=0.16, duration=0.76)
    assert good.success, good.message


def test_bad_goals_abort_with_the_field_and_the_player_keeps_serving(suite, ros_node):
    from action_msgs.msg import GoalStatus

    _, client, _ = suite("ideal")
    for fields, name in (({"duration": float("nan")}, "duration"),
                         ({"method": "nonsense"}, "method"),
                         ({"settle_time": -2.0}, "settle_time")):
        status, result, _ = execute(ros_node, client, **{"distance": 0.1, "duration": 0.8,
                                                         **fields})
        assert status == GoalStatus.STATUS_ABORTED
        assert name in result.message, result.message
    status, result, _ = execute(ros_node, client, distance=0.1, duration=0.8)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.message


def test_player_without_a_simulator_says_so(suite, ros_node):
    from action_msgs.msg import GoalStatus

    _, client, _ = suite(nodes=("shaper", "evaluator", "recorder", "player"),
                         player={"rig_wait": 1.0})
    status, result, _ = execute(ros_node, client, distance=0.1, duration=0.8)
    assert status == GoalStatus.STATUS_ABORTED
    assert "no rig" in result.message and "/zvshape/carriage/joint_states" in result.message
    assert result.bag_path == ""


def _setpoints(bag):
    from zvshape_ros.analysis.bags import load_run

    run = load_run(bag, require=())
    return run, run.setpoints


def test_cancel_mid_move_brings_the_carriage_to_rest_smoothly(suite, ros_node):
    from action_msgs.msg import GoalStatus

    _, client, _ = suite("ideal")
    status, result, _ = execute(ros_node, client, cancel_after=0.4, distance=0.3, duration=1.5)
    assert status == GoalStatus.STATUS_CANCELED, result.message
    assert "cancel" in result.message
    bag = Path(result.bag_path)
    assert wait_for(lambda: (bag / "metadata.yaml").is_file(), 10.0)
    run, sp = _setpoints(bag)
    moving = sp["move_id"] == result.report.move_id
    pos, vel, acc = sp["position"][moving], sp["velocity"][moving], sp["acceleration"][moving]
    assert abs(vel[-1]) < 1e-9 and abs(acc[-1]) < 1e-6        # at rest at the end
    assert pos.size < 1501                                   # ended before the plan
    assert np.max(np.abs(np.diff(pos))) < 1e-3 * np.max(np.abs(vel)) * 1.01  # no jump
    assert np.max(np.abs(np.diff(vel))) < 1e-3 * 20.0        # nor in velocity (a < 20 m/s^2)
    assert [e["event"] for e in run.events][-1] == 3         # CANCELLED was recorded


def test_simulator_restarted_mid_move_aborts_and_the_bag_stays_readable(suite, ros_node):
    from action_msgs.msg import GoalStatus

    from zvshape_ros.analysis.bags import list_topics

    procs, client, _ = suite("ideal")
    from zvshape_interfaces.action import ExecuteMove

    goal = ExecuteMove.Goal()
    goal.move.distance, goal.move.duration = 0.2, 2.0
    feedback = []
    handle = wait_future(ros_node, client.send_goal_async(
        goal, feedback_callback=lambda fb: feedback.append(fb.feedback)), 20.0)
    assert spin_until(ros_node, lambda: feedback and feedback[-1].progress > 0.1, 30.0)
    assert procs["rig_simulator"].stop() == 0
    response = wait_future(ros_node, handle.get_result_async(), 60.0)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert "rig lost" in response.result.message
    bag = Path(response.result.bag_path)
    assert wait_for(lambda: (bag / "metadata.yaml").is_file(), 10.0)
    assert list_topics(bag)["/zvshape/move_event"][1] == 2   # STARTED and ABORTED


def _children_of(pattern):
    out = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split() if int(p) != os.getpid()]


def test_ctrl_c_of_the_demo_leaves_no_process_and_readable_bags(tmp_path, ros_domain):
    from zvshape_ros.analysis.bags import list_topics

    out = tmp_path / "demo"
    demo = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "demo", "--out", str(out),
                             "--rig", "ideal"], env=rosenv.child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    bags = out / "bags"
    assert wait_for(lambda: bags.is_dir() and any(bags.iterdir()), 90.0), "no bag started"
    time.sleep(1.0)
    os.killpg(demo.pid, signal.SIGINT)
    output, _ = demo.communicate(timeout=60)
    assert demo.returncode == 130, output
    assert "interrupted" in output
    assert wait_for(lambda: not _children_of(str(out)), 15.0), _children_of(str(out))
    for bag in bags.iterdir():
        assert (bag / "metadata.yaml").is_file(), (
            f"{bag}\n{output}\n" + (out / "logs" / "recorder.log").read_text())
        assert "/zvshape/gyro" in list_topics(bag)


def test_demo_runs_end_to_end_with_table_plots_and_report(tmp_path, ros_domain):
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "zvshape_ros.cli", "demo", "--out", str(out),
                           "--rig", "ideal", "--only", "1"], env=rosenv.child_env(),
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "damped design (eq. 39)" in proc.stdout
    rows = {r["method"]: r for r in json.loads((out / "results.json").read_text())}
    undamped = float(rows["undamped design (eq. 38)"]["residual [deg]"])
    damped = float(rows["damped design (eq. 39)"]["residual [deg]"])
    assert damped < 0.01 * undamped          # eq. 39 leaves (almost) no residual, eq. 38 does
    report = (out / "report.md").read_text()
    assert "| 1 | damped design (eq. 39) |" in report
    for name in ("exp1_commands.png", "exp1_theta.png"):
        assert (out / name).stat().st_size > 10_000
    assert len(list((out / "bags").iterdir())) == 2


def test_a_ready_trajectory_on_the_topic_is_streamed(suite, ros_node):
    from trajectory_msgs.msg import JointTrajectory

    from zvshape_interfaces.msg import MoveEvent, Setpoint
    from zvshape_ros.nodes.common import LATCHED_QOS, STREAM_QOS, trajectory_to_msg

    suite("ideal")
    events, samples = [], []
    ros_node.create_subscription(MoveEvent, "/zvshape/move_event", events.append, LATCHED_QOS)
    ros_node.create_subscription(Setpoint, "/zvshape/setpoint",
                                 lambda m: m.move_id and samples.append(m), STREAM_QOS)
    pub = ros_node.create_publisher(JointTrajectory, "/zvshape/joint_trajectory", LATCHED_QOS)
    t = np.linspace(0.0, 0.5, 11)                      # 50 ms points, resampled to 1 kHz
    pos = 0.05 * (1 - np.cos(np.pi * t / 0.5)) / 2
    msg = trajectory_to_msg(t, pos, np.gradient(pos, t), np.zeros_like(t))
    assert spin_until(ros_node, lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(msg)
    assert spin_until(ros_node, lambda: any(e.event == MoveEvent.FINISHED for e in events), 20.0)
    assert spin_until(ros_node, lambda: samples and samples[-1].last, 5.0)
    got = [s.move_sample for s in samples]
    assert got == list(range(501)), sorted(set(range(501)) - set(got))
    assert samples[-1].position == pytest.approx(0.05, abs=1e-12)


def test_realtime_clock_rig_holds_setpoints_by_stamp(suite, ros_node):
    # The rig ticks on its own 1 kHz clock and applies setpoints by stamp, 0.25 s late: any
    # setpoint the player publishes at most 0.2 s behind its deadline (beyond that it skips)
    # is applied by exactly one tick, so scheduling stalls on a loaded machine do not change
    # the physics (StampHold's own test checks this exactly, in simulated time). With a
    # 2 ms budget (a first default) a loaded CI machine lost 17 % of the ticks.
    _, client, _ = suite("ideal", rig_simulator={"clock": "realtime", "realtime_delay": 0.25},
                         player={"max_catch_up": 0.2})
    residual, stats = {}, {}
    for method, distance in (("proposed", 0.16), ("unshaped", -0.16)):
        _, result, _ = execute(ros_node, client, method=method, distance=distance, duration=0.76)
        assert result.success, result.message
        residual[method] = result.residual_amplitude
        st = result.setpoint_stats
        stats[method] = (st.sent, st.missed, st.received, st.missing, round(st.max_lateness, 4))
        assert st.received == st.sent > 0 and st.missing == st.missed, stats
    assert residual["unshaped"] > 0.2, residual          # about 21 deg: the rig did move
    # the same bound as lockstep (measured: 1.3e-7 rad against 0.37 rad)
    assert residual["proposed"] < 0.01 * residual["unshaped"], (residual, stats)
