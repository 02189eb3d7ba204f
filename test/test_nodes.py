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

from helpers import (CARRIAGE, EVENT, GYRO, PLAN_T, REPORT, RIG_STATS, SETPOINTS, spin_until,
                     wait_for)
from zvshape_ros import rosenv


pytestmark = pytest.mark.ros


def test_ideal_rig_proposed_residual_below_one_percent_of_unshaped(suite):
    from action_msgs.msg import GoalStatus

    suite.start("ideal")
    results = {}
    for method, distance in (("proposed", 0.16), ("unshaped", -0.16)):
        status, result, _ = suite.execute(method=method, unshaped="versine",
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


def test_a_move_waits_for_the_pendulum_at_rest_and_says_when_it_starts_swinging(suite):
    # the player used to start a move whatever the pendulum did; the rest check is the
    # evaluator's angle stream, waited for before the pre-roll (rest_wait, on the node clock)
    from action_msgs.msg import GoalStatus
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from helpers import wait_future
    from zvshape_ros import names

    suite.start("ideal")
    client = AsyncParameterClient(suite.node, names.resolve(names.PLAYER_NODE))
    assert client.wait_for_services(20.0)

    def set_player(**values):
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert all(r.successful for r in wait_future(suite.node, future, 20.0).results)

    # an unshaped move leaves the ideal pendulum swinging (about 40 deg; zeta 0.15 takes
    # about 3 s to bring it below rest_amplitude_deg = 0.5 deg)
    _, first, _ = suite.execute(method="unshaped", distance=0.3, duration=0.76, settle_time=0.3)
    assert first.success, first.message
    # refused at once, nothing moved
    set_player(rest_wait=0.0, swinging_start="refuse")
    status, refused, _ = suite.execute(distance=-0.16, duration=0.76, settle_time=0.3)
    assert status == GoalStatus.STATUS_ABORTED and refused.move_id == 0, refused.message
    assert refused.code == refused.SWINGING, refused.message
    assert "not starting with the pendulum swinging" in refused.message, refused.message
    assert "swinging_start = refuse" in refused.message and "nothing moved" in refused.message
    # started, and said so (the move itself succeeded)
    set_player(swinging_start="start")
    _, started, _ = suite.execute(distance=-0.16, duration=0.76, settle_time=0.3)
    assert started.success and started.code == started.SUCCEEDED, started.message
    assert list(started.problems) == []     # a note, not a problem
    assert "started with the pendulum swinging" in started.message, started.message
    # waited for: the next move starts once the swing has died down, and says nothing
    set_player(rest_wait=30.0)
    _, swung, _ = suite.execute(method="unshaped", distance=0.3, duration=0.76, settle_time=0.3)
    assert swung.success, swung.message
    status, calm, feedback = suite.execute(distance=-0.16, duration=0.76, settle_time=0.3)
    assert status == GoalStatus.STATUS_SUCCEEDED and calm.message == "", calm.message
    assert any(f.status.startswith("waiting for the pendulum to come to rest") for f in feedback)
    # its residual is what rest left, not the swing of the move before
    assert calm.residual_amplitude < math.radians(0.5), calm.residual_amplitude


def test_bags_open_with_rosbags_and_the_mcap_reader(suite):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from zvshape_ros.bag.types import typestore

    suite.start("ideal")
    _, result, _ = suite.execute(method="zv", distance=0.1, duration=0.8)
    assert result.success, result.message
    bag = Path(result.bag_path)
    assert wait_for(lambda: (bag / "metadata.yaml").is_file(), 10.0)
    counts = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        reader.typestore.register({k: v for k, v in typestore().fielddefs.items()
                                   if k.startswith("zvshape_interfaces/")})
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == REPORT:
                report = reader.deserialize(raw, conn.msgtype)
    assert report.move_id == result.report.move_id
    assert report.residual_amplitude == result.residual_amplitude
    # the bag alone must hold the bias window (0.5 s), the move (0.8 s) and the residual
    # window (1.5 s): the gyro at 1 kHz
    assert counts[GYRO] >= 500 + 800 + 1500
    # the recorder answered START once every topic was matched: the bag alone gives the
    # live report, from the same gyro samples (bias window included)
    from zvshape_ros.analysis.analyze import analyze_bag
    move, = analyze_bag(bag).moves
    assert move.fields["gyro_samples"] == result.report.gyro_samples
    assert move.fields["residual_amplitude"] == pytest.approx(result.residual_amplitude, abs=1e-9)
    # the bag holds its own move: one plan, its two events, one report, one rig statistics
    assert counts[PLAN_T] == 1 and counts[EVENT] == 2
    assert counts[REPORT] == 1 and counts[RIG_STATS] == 1
    mcap_file = next(bag.glob("*.mcap"))
    seen = {}
    with open(mcap_file, "rb") as fh:
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages(topics=[PLAN_T, SETPOINTS]):
            seen.setdefault(channel.topic, msg)
    assert seen[PLAN_T].request.method == "zv"
    assert seen[PLAN_T].request.distance == pytest.approx(0.1)
    assert seen[PLAN_T].move_id == result.move_id
    assert len(seen[PLAN_T].trajectory.points) == 801
    assert hasattr(seen[SETPOINTS], "phase")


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
        suite, fields, field_name):
    suite.start(nodes=("shaper",))
    response = suite.plan(**{"distance": 0.16, "duration": 0.76, **fields})
    assert not response.success
    assert response.field.split("[")[0] == field_name.split("[")[0], (response.field, response.message)
    assert field_name in response.message and "must be" in response.message, response.message
    good = suite.plan(distance=0.16, duration=0.76)
    assert good.success, good.message


def test_bad_goals_abort_with_the_field_and_the_player_keeps_serving(suite):
    from action_msgs.msg import GoalStatus

    suite.start("ideal")
    for fields, name in (({"duration": float("nan")}, "duration"),
                         ({"method": "nonsense"}, "method"),
                         ({"settle_time": -2.0}, "settle_time")):
        status, result, _ = suite.execute(**{"distance": 0.1, "duration": 0.8, **fields})
        assert status == GoalStatus.STATUS_ABORTED
        assert result.field.split("[")[0] == name, (result.field, result.message)
        assert result.code in (result.INVALID_GOAL, result.PLAN_REFUSED), result.message
        assert name in result.message, result.message
    status, result, _ = suite.execute(distance=0.1, duration=0.8)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.message


def test_player_without_a_simulator_says_so(suite):
    from action_msgs.msg import GoalStatus

    suite.start(nodes=("shaper", "evaluator", "recorder", "player"), player={"rig_wait": 1.0})
    status, result, _ = suite.execute(distance=0.1, duration=0.8)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.code == result.NO_RIG and list(result.problem_codes) == [result.NO_RIG]
    assert "no rig" in result.message and CARRIAGE in result.message
    assert result.bag_path == ""


def _setpoints(bag):
    from zvshape_ros.bag.run import load_run

    run = load_run(bag, require=())
    return run, run.setpoints


def test_cancel_mid_move_brings_the_carriage_to_rest_smoothly(suite):
    from action_msgs.msg import GoalStatus

    # the cancel goes out when the test sees 25 % progress in the feedback; the move runs
    # on the rig's clock meanwhile, so the move is long enough (3 s) that a starved test
    # process's round trip still lands in it
    suite.start("ideal")
    status, result, _ = suite.execute(cancel_after=0.25, distance=0.3, duration=3.0)
    assert status == GoalStatus.STATUS_CANCELED, result.message
    assert result.code == result.CANCELLED, result.message
    assert "cancel requested at t = " in result.message, result.message
    said = float(result.message.split("cancel requested at t = ")[1].split(" s")[0])
    bag = Path(result.bag_path)
    assert wait_for(lambda: (bag / "metadata.yaml").is_file(), 10.0)
    run, sp = _setpoints(bag)
    moving = (sp["move_id"] == result.move_id) & (sp["phase"] >= 2)   # MOVE and STOP
    pos, vel, acc = sp["position"][moving], sp["velocity"][moving], sp["acceleration"][moving]
    assert abs(vel[-1]) < 1e-9 and abs(acc[-1]) < 1e-6        # at rest at the end
    phase = sp["phase"][moving]
    stop = int(np.argmax(phase == 3))                        # the stop ramp's first sample
    assert phase[stop] == 3 and stop < 3001                  # spliced before the plan's end
    assert abs(stop * 1e-3 - said) < 0.05, (stop, said)      # where the cancel came
    assert pos.size < 3001                                   # ended before the plan
    assert np.max(np.abs(np.diff(pos))) < 1e-3 * np.max(np.abs(vel)) * 1.01  # no jump
    assert np.max(np.abs(np.diff(vel))) < 1e-3 * 20.0        # nor in velocity (a < 20 m/s^2)
    assert [e["event"] for e in run.events][-1] == 3         # CANCELLED was recorded


def test_simulator_killed_mid_move_aborts_and_the_bag_stays_readable(suite):
    from action_msgs.msg import GoalStatus

    from helpers import wait_future
    from zvshape_ros.bag.reader import list_topics

    suite.start("ideal")
    feedback = []
    handle = suite.send(feedback, distance=0.2, duration=2.0)
    assert spin_until(suite.node, lambda: feedback and feedback[-1].progress > 0.1, 30.0)
    suite.procs["rig_simulator"].kill()
    response = wait_future(suite.node, handle.get_result_async(), 60.0)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.code == response.result.RIG_LOST, response.result.message
    assert "rig lost" in response.result.message
    bag = Path(response.result.bag_path)
    assert wait_for(lambda: (bag / "metadata.yaml").is_file(), 10.0)
    assert list_topics(bag)[EVENT][1] == 2   # STARTED and ABORTED


def _children_of(pattern):
    out = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split() if int(p) != os.getpid()]


def test_ctrl_c_of_the_demo_leaves_no_process_and_readable_bags(tmp_path, ros_domain):
    from zvshape_ros.bag.reader import list_topics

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
        assert GYRO in list_topics(bag)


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


def test_a_ready_trajectory_on_the_topic_is_streamed(suite):
    from trajectory_msgs.msg import JointTrajectory

    from zvshape_interfaces.msg import MoveEvent, Setpoint
    from zvshape_ros import names
    from zvshape_ros.nodes import qos
    from zvshape_ros.nodes.common import trajectory_to_msg

    suite.start("ideal")
    ros_node = suite.node
    events, samples = [], []
    ros_node.create_subscription(MoveEvent, names.EVENT_TOPIC, events.append, qos.EVENT_QOS)
    ros_node.create_subscription(Setpoint, names.SETPOINT_TOPIC,
                                 lambda m: m.move_id and samples.append(m), qos.STREAM_IN_QOS)
    pub = ros_node.create_publisher(JointTrajectory, names.TRAJECTORY_IN_TOPIC, qos.COMMAND_QOS)
    t = np.linspace(0.0, 0.5, 11)                      # 50 ms points, resampled to 1 kHz
    pos = 0.05 * (1 - np.cos(np.pi * t / 0.5)) / 2
    vel = 0.05 * np.pi / 1.0 * np.sin(np.pi * t / 0.5)    # exact: at rest at both ends
    msg = trajectory_to_msg(t, pos, vel, np.zeros_like(t))
    assert spin_until(ros_node, lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(msg)
    assert spin_until(ros_node, lambda: any(e.event == MoveEvent.FINISHED for e in events), 20.0)
    assert spin_until(ros_node, lambda: samples and samples[-1].last, 5.0)
    got = [s.move_sample for s in samples]
    assert got == list(range(501)), sorted(set(range(501)) - set(got))
    assert samples[-1].position == pytest.approx(0.05, abs=1e-12)


def test_realtime_clock_rig_holds_setpoints_by_stamp(suite):
    # The rig ticks on its own 1 kHz clock and applies setpoints by stamp, 0.25 s late: any
    # setpoint the player publishes at most 0.2 s behind its deadline (beyond that it skips)
    # is applied by exactly one tick, so scheduling stalls on a loaded machine do not change
    # the physics (StampHold's own test checks this exactly, in simulated time). With a
    # 2 ms budget (a first default) a loaded CI machine lost 17 % of the ticks.
    suite.start("ideal", clock="realtime", rig_simulator={"realtime_delay": 0.25},
                player={"max_catch_up": 0.2})
    residual, stats = {}, {}
    for method, distance in (("proposed", 0.16), ("unshaped", -0.16)):
        _, result, _ = suite.execute(method=method, distance=distance, duration=0.76)
        assert result.success, result.message
        residual[method] = result.residual_amplitude
        st = result.setpoint_stats
        stats[method] = (st.sent, st.missed, st.received, st.missing, round(st.max_lateness, 4))
        assert st.received == st.sent > 0 and st.missing == st.missed, stats
    assert residual["unshaped"] > 0.2, residual          # about 21 deg: the rig did move
    # the same bound as lockstep (measured: 1.3e-7 rad against 0.37 rad)
    assert residual["proposed"] < 0.01 * residual["unshaped"], (residual, stats)
