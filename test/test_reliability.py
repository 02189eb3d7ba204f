"""A suite you can trust on a rig: controlled shutdown, bags that hold their own move,
identities across restarts, parameters that mean what they say, no lost data under load.

Every test here starts real nodes in real processes over DDS (loopback, a domain of the
test's own) and failed on the suite before these fixes (the issue's "today" column).
"""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import EVENT, PLAN_T, REPORT, RIG_STATS, Busy, spin_until, wait_for, wait_future
from zvshape_ros import names, rosenv

pytestmark = pytest.mark.ros


def _children(pid):
    """PIDs of the direct children of ``pid``."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False  # reaped between the kill(0) and the read


def _bag_moves(bag):
    from zvshape_ros.analysis.analyze import analyze_bag

    return analyze_bag(bag).moves


def test_sigint_mid_move_stops_on_the_ramp_answers_the_goal_and_exits_within_3_s(
        tmp_path, ros_domain, ros_node):
    """SIGINT to `zvshape launch` 4 s into an 8 s move (ros2 launch sends the same SIGINT
    to every node): the player splices its stop ramp, answers the goal, the recorder closes
    the bag marked stopped, and every process exits within 3 s."""
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from zvshape_interfaces.action import ExecuteMove
    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.bag.run import load_run
    from helpers import goal_from

    launch = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "launch", "--rig",
                               "measured", "--bag-root", str(tmp_path / "bags"), "--domain",
                               str(ros_domain), "--no-respawn"], env=rosenv.child_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        client = ActionClient(ros_node, ExecuteMove, names.EXECUTE_ACTION)
        assert spin_until(ros_node, client.server_is_ready, 60.0)
        feedback = []
        handle = wait_future(ros_node, client.send_goal_async(
            goal_from(distance=0.3, duration=8.0, settle_time=1.0),
            feedback_callback=lambda fb: feedback.append(fb.feedback)), 30.0)
        assert handle.accepted
        result = handle.get_result_async()
        assert spin_until(ros_node, lambda: feedback and feedback[-1].elapsed >= 4.0, 60.0)
        nodes = _children(launch.pid)
        assert len(nodes) == 5, nodes
        t0 = time.monotonic()
        launch.send_signal(signal.SIGINT)
        assert spin_until(ros_node, result.done, 10.0), "the goal was never answered"
        answered = time.monotonic() - t0
        assert wait_for(lambda: not any(_alive(p) for p in nodes), 10.0)
        exited = time.monotonic() - t0
        out, _ = launch.communicate(timeout=30)
    finally:
        if launch.poll() is None:
            launch.kill()
    response = result.result()
    assert response.status == GoalStatus.STATUS_ABORTED
    msg = response.result.message
    assert "shutdown requested at t = 4." in msg and "shaped ramp" in msg, msg
    assert exited < 3.0, f"processes exited {exited:.2f} s after SIGINT (answered {answered:.2f})"
    assert "Traceback" not in out and "RCLError" not in out, out
    # the bag: closed, marked stopped, the ramp spliced in -- no dead stop
    bag = Path(response.result.bag_path)
    assert (bag / "metadata.yaml").is_file(), out
    meta = (bag / "metadata.yaml").read_text()
    assert "outcome: 'stopped: shutdown requested at t = 4." in meta, meta
    run = load_run(bag, require=())
    sp = run.setpoints
    mine = (sp["move_id"] == response.result.move_id) & (sp["phase"] >= Setpoint.PHASE_MOVE)
    vel = sp["velocity"][mine]
    assert np.any(sp["phase"][mine] == Setpoint.PHASE_STOP)
    assert abs(vel[-1]) < 1e-9                                  # at rest at the end
    assert np.max(np.abs(np.diff(vel))) < 20.0 * 1e-3           # never beyond 20 m/s^2
    assert 4.0 < vel.size / 1000.0 < 8.0                         # stopped early
    # `zvshape analyze` lists the move as stopped, with its numbers up to the stop
    move, = _bag_moves(bag)
    assert move.outcome == "stopped", move
    assert move.fields is not None and math.isfinite(move.fields["peak_transient"]), move


def test_each_bag_holds_its_own_move_and_a_late_joiner_gets_the_newest_report(suite):
    from zvshape_interfaces.msg import ResidualReport
    from zvshape_ros.bag.reader import list_topics
    from zvshape_ros.nodes import qos

    suite.start("ideal")
    results = []
    for k, distance in enumerate((0.1, -0.1, 0.1)):
        _, result, _ = suite.execute(distance=distance, duration=0.8, settle_time=1.0)
        assert result.success, result.message
        results.append(result)
    for result in results:
        counts = {t: n for t, (_, n) in list_topics(result.bag_path).items()}
        assert counts[PLAN_T] == 1 and counts[EVENT] == 2, counts     # the bag's resolved names
        assert counts[REPORT] == 1 and counts[RIG_STATS] == 1, counts
        moves = _bag_moves(result.bag_path)
        assert [m.move_id for m in moves] == [result.move_id]
        assert moves[0].fields is not None, moves[0].error
    # what `ros2 topic echo --once /zvshape/report` does: a late transient-local reader
    reports = []
    suite.node.create_subscription(ResidualReport, names.REPORT_TOPIC, reports.append,
                                   qos.STATE_QOS)
    assert spin_until(suite.node, lambda: reports, 10.0)
    spin_until(suite.node, lambda: len(reports) > 1, 1.0)
    assert [r.move_id for r in reports] == [results[-1].move_id]


def test_move_ids_stay_unique_and_reports_matched_across_a_player_restart(suite):
    """Issue 14's sequence: move (unshaped, a big residual), restart the player, move
    (proposed): the new move gets its own report, not the old one."""
    suite.start("ideal")
    _, first, _ = suite.execute(method="unshaped", distance=0.1, duration=0.8)
    assert first.success, first.message
    suite.procs["player"].stop()
    suite.launch("player")
    suite.wait_serving("player")
    _, second, _ = suite.execute(method="proposed", distance=-0.1, duration=0.8)
    assert second.success, second.message
    assert second.move_id > first.move_id > 0
    assert second.report.move_id == second.move_id and first.report.move_id == first.move_id
    # its own report: a fraction of the first's (what is left of the first move's swing
    # is in it), not the first's report again
    assert second.residual_amplitude < 0.1 * first.residual_amplitude


def test_a_restarted_player_never_executes_a_stale_trajectory(suite):
    """Issue 14's sequence: a trajectory 0 -> 0.05 m on the topic is streamed; a player
    restarted afterwards neither streams it again nor steps the carriage back to 0."""
    from trajectory_msgs.msg import JointTrajectory

    from zvshape_interfaces.msg import MoveEvent, Setpoint
    from zvshape_ros.nodes import qos
    from zvshape_ros.nodes.common import stamp_ns

    suite.start("ideal")
    node = suite.node
    events, samples, restart_ns, old_ns, arrived = [], [], [None], [0], [time.monotonic()]

    def on_setpoint(sample):
        arrived[0] = time.monotonic()
        # only the new player's (the old one's may still be in our reader): counted as they
        # come, so the wait below costs O(1) per callback on a loaded machine. The stamps
        # are on the rig's clock: the new player's time line starts past the old one's end
        stamp = stamp_ns(sample.header.stamp)
        if restart_ns[0] is None:
            old_ns[0] = max(old_ns[0], stamp)
        elif stamp > restart_ns[0]:
            samples.append(sample)
    node.create_subscription(MoveEvent, names.EVENT_TOPIC, events.append, qos.EVENT_QOS)
    node.create_subscription(Setpoint, names.SETPOINT_TOPIC, on_setpoint, qos.STREAM_IN_QOS)
    pub = node.create_publisher(JointTrajectory, names.TRAJECTORY_IN_TOPIC, qos.COMMAND_QOS)
    ready = suite.plan(method="zv", distance=0.05, duration=0.5)   # consistent, 501 points
    assert ready.success, ready.message
    assert spin_until(node, lambda: pub.get_subscription_count() > 0, 10.0)
    pub.publish(ready.trajectory)
    assert spin_until(node, lambda: any(e.event == MoveEvent.FINISHED for e in events), 20.0)
    suite.procs["player"].stop()
    # the old player's last samples arrive: a reader on a loaded machine may still be
    # seconds behind the stream when the FINISHED event (another topic) is in
    spin_until(node, lambda: time.monotonic() - arrived[0] > 0.5, 30.0)
    restart_ns[0] = old_ns[0]
    suite.launch("player")
    assert spin_until(node, lambda: len(samples) > 3000, 30.0), "the new player never streamed"
    moving = [(s.seq, s.move_id, s.phase, s.move_sample) for s in samples if s.move_id]
    assert not moving, f"the stale trajectory was streamed again: {moving[:3]} ... {len(moving)}"
    positions = np.array([s.position for s in samples])
    assert np.all(np.abs(positions - 0.05) < 1e-3), (positions.min(), positions.max())


def test_a_goal_sent_while_a_move_runs_is_rejected_at_once(suite):
    from action_msgs.msg import GoalStatus

    suite.start("ideal")
    feedback = []
    first = suite.send(feedback, distance=0.2, duration=2.0)
    assert first.accepted
    assert spin_until(suite.node, lambda: feedback and feedback[-1].progress > 0.1, 30.0)
    second = suite.send(distance=-0.1, duration=0.8)
    assert not second.accepted
    response = wait_future(suite.node, first.get_result_async(), 60.0)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.message
    assert "goal rejected: a move is executing" in suite.procs["player"].output()


def _set(node, target, **values):
    """SetParameters on ``target`` (a node name); returns the results."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = node.create_client(SetParameters, names.resolve(f"{target}/set_parameters"))
    assert spin_until(node, client.service_is_ready, 20.0)
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
    return wait_future(node, client.call_async(request), 20.0).results


def test_parameters_apply_from_the_next_request_or_are_refused_with_the_reason(suite):
    suite.start("ideal")
    good = suite.plan(distance=0.3, duration=1.0)
    assert good.success and good.peak_velocity > 0.05, good.message
    # a speed limit set at run time applies to the next plan
    result, = _set(suite.node, names.SHAPER_NODE, max_velocity=0.05)
    assert result.successful, result.reason
    slow = suite.plan(distance=0.3, duration=1.0)
    assert not slow.success and "max_velocity" in slow.message, slow.message
    # out of range, refused with the range; read-only, refused by rclpy
    result, = _set(suite.node, names.SHAPER_NODE, max_velocity=-1.0)
    assert not result.successful and "0" in result.reason and "100" in result.reason, result.reason
    result, = _set(suite.node, names.SHAPER_NODE, design_workers=4)
    assert not result.successful and "read-only" in result.reason, result.reason
    result, = _set(suite.node, names.SHAPER_NODE, default_method="bogus")
    assert not result.successful and "default_method" in result.reason, result.reason
    result, = _set(suite.node, names.SHAPER_NODE, stroke_min=1.0)
    assert not result.successful and "stroke_max" in result.reason, result.reason
    # the player's settle time applies to the next goal (its report's window)
    result, = _set(suite.node, names.PLAYER_NODE, settle_time=0.6)
    assert result.successful, result.reason
    _set(suite.node, names.SHAPER_NODE, max_velocity=1.5)
    _, moved, _ = suite.execute(distance=0.1, duration=0.8)
    assert moved.success, moved.message
    assert moved.report.window_end == pytest.approx(0.8 + 0.6, abs=2e-3)


def test_the_number_of_modes_changes_at_run_time_as_ros2_param_load_sets_it(suite, tmp_path):
    # `ros2 param load` (ros2cli 0.32) sends the file in one SetParameters call, which rclpy
    # applies one parameter at a time: going from one mode to two passes through lists of
    # unequal length. Both used to be refused ("set both at once, e.g. with a parameters
    # file"); no ros2cli verb of Jazzy sets parameters atomically.
    from rclpy.parameter_client import AsyncParameterClient

    suite.start("ideal", nodes=("shaper",))
    client = AsyncParameterClient(suite.node, names.resolve(names.SHAPER_NODE))
    assert client.wait_for_services(20.0)
    two = tmp_path / "two_modes.yaml"
    two.write_text(f"{names.parameter_key(names.SHAPER_NODE)}:\n  ros__parameters:\n"
                   "    mode_frequencies: [0.766, 3.052]\n    damping_ratios: [0.014, 0.061]\n")
    # what `ros2 param load /zvshape/zvshape_shaper two_modes.yaml` calls
    results = wait_future(suite.node, client.load_parameter_file(str(two), True), 20.0).results
    assert all(r.successful for r in results), [r.reason for r in results]
    plan = suite.plan(distance=0.3, duration=1.8)
    assert plan.success, plan.message
    assert list(plan.mode_frequencies) == pytest.approx([0.766, 3.052]), plan.mode_frequencies
    # set one list alone (as `ros2 param set` does): accepted; a request on the shaper's
    # modes is refused until the other one agrees, one with its own modes is designed
    result, = _set(suite.node, names.SHAPER_NODE, mode_frequencies=[1.42])
    assert result.successful, result.reason
    refused = suite.plan(distance=0.3, duration=1.8)
    assert not refused.success and "hold 1 and 2 values" in refused.message, refused.message
    own = suite.plan(distance=0.3, duration=1.8, mode_frequencies=[1.0], damping_ratios=[0.1])
    assert own.success and list(own.mode_frequencies) == pytest.approx([1.0]), own.message
    result, = _set(suite.node, names.SHAPER_NODE, damping_ratios=[0.15])
    assert result.successful, result.reason
    plan = suite.plan(distance=0.3, duration=1.8)
    assert plan.success and list(plan.mode_frequencies) == pytest.approx([1.42]), plan.message
    # the atomic path (set_parameters_atomically) works as well
    atomic = wait_future(suite.node, client.load_parameter_file_atomically(str(two), True),
                         20.0).result
    assert atomic.successful, atomic.reason
    assert list(suite.plan(distance=0.3, duration=1.8).mode_frequencies) == \
        pytest.approx([0.766, 3.052])
    # each list keeps its range and the max_modes cap
    result, = _set(suite.node, names.SHAPER_NODE, damping_ratios=[0.1] * 5)
    assert not result.successful and "max_modes = 4" in result.reason, result.reason


@pytest.mark.parametrize("node, params, words", [
    ("rig_simulator", {"clock": "fast"}, "clock = 'fast': must be one of 'lockstep', 'realtime'"),
    ("rig_simulator", {"config": "no_such_rig"}, "config = 'no_such_rig'"),
    ("shaper", {"default_method": "bogus"}, "default_method = 'bogus': must be one of"),
    ("shaper", {"mode_frequencies": [1.0, 2.0]},
     "damping_ratios has 1 values and mode_frequencies 2: must be as many"),
    ("player", {"pre_roll": -1.0}, "pre_roll"),
])
def test_a_bad_parameter_at_start_is_one_line_not_a_traceback(start_node, node, params, words):
    from helpers import ros_args

    proc = start_node(node, *ros_args(params))
    assert wait_for(lambda: not proc.alive(), 30.0), proc.output()
    out = proc.output()
    assert proc.proc.returncode == 2, out
    assert words in out and "Traceback" not in out, out
    assert len([line for line in out.splitlines() if "error" in line.lower()]) == 1, out


def _theta_record(suite, distance):
    """One lockstep move on a fresh suite: (report, relative gyro stamps, rates)."""
    from zvshape_ros.bag.run import load_run

    _, result, _ = suite.execute(method="proposed", distance=distance, duration=0.76)
    assert result.success, result.message
    run = load_run(result.bag_path, require=("gyro",))
    start = [e for e in run.events if int(e["event"]) == 1][0]["header"]["stamp"]
    start_ns = int(start["sec"]) * 1_000_000_000 + int(start["nanosec"])
    rel = run.gyro_stamp_ns - start_ns
    keep = (rel >= -500_000_000) & (rel <= 2_260_000_000)          # bias window .. t_f + settle
    return result, rel[keep], run.gyro_rate[keep]


def test_lockstep_gives_the_same_gyro_and_theta_with_and_without_load(suite, tmp_path):
    """The noise restarts from the seed at each move's pre-roll and the player never
    skips: the same lockstep move on the measured rig (noise, quantisation) gives the same
    gyro record and report to the last bit, idle or beside two busy loops."""
    suite.start("measured")
    idle, t_idle, g_idle = _theta_record(suite, 0.16)
    for name in list(suite.procs):
        suite.procs[name].stop()
    suite.bag_root = tmp_path / "bags_loaded"
    with Busy(2):
        suite.start("measured")
        loaded, t_loaded, g_loaded = _theta_record(suite, 0.16)
    assert np.array_equal(t_idle, t_loaded) and t_idle.size == 500 + 760 + 1500 + 1
    assert np.array_equal(g_idle, g_loaded)
    for key in ("residual_amplitude", "residual_peak", "peak_transient", "gyro_bias"):
        assert getattr(idle.report, key) == getattr(loaded.report, key), key
    assert loaded.setpoint_stats.missed == 0 and loaded.setpoint_stats.missing == 0


def test_no_sample_is_lost_in_a_bag_beside_two_busy_loops(suite, busy):
    """Today 2,109 of 2,800 gyro samples reached a bag on a loaded machine: the recorder
    subscribed afresh at each START. Now every stream is in the bag without a gap from the
    pre-roll to the end of the settle time."""
    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.bag.run import load_run

    suite.start("ideal")
    for distance in (0.1, -0.1):
        _, result, _ = suite.execute(method="zv", distance=distance, duration=0.8)
        assert result.success, result.message
        run = load_run(result.bag_path, require=("gyro", "carriage"))
        sp = run.setpoints
        assert np.all(np.diff(sp["seq"]) == 1), "a setpoint is missing"
        assert np.all(np.diff(run.gyro_stamp_ns) == 1_000_000), "a gyro sample is missing"
        start = int(np.argmax(sp["phase"] == Setpoint.PHASE_MOVE))
        first = int(np.argmax(sp["phase"] != Setpoint.PHASE_HOLD))
        assert start - first == 600                       # the whole pre-roll is in the bag
        end_ns = int(sp["stamp_ns"][start]) + int((0.8 + 1.5) * 1e9)
        assert run.gyro_stamp_ns[-1] >= end_ns and run.gyro_stamp_ns[0] <= sp["stamp_ns"][first]
        assert result.report.gyro_samples == 500 + 800 + 1500 + 1
