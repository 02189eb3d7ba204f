"""Faults a rig meets: nodes killed and restarted, a full disk, cancels at odd moments.

Each test reproduces a sequence that went wrong on the earlier suite (the issue's
"today"): a restarted player or rig that moved the carriage, a recorder that kept a dead
player's bag open, a full disk reported as success, a cancel that ended as SUCCEEDED.
"""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import ALL_NODES, CARRIAGE, spin_until, tmpfs, wait_for, wait_future
from zvshape_ros import names, rosenv
from zvshape_ros.nodes.suite_time import CLOCK_STALL


pytestmark = pytest.mark.ros


def _subscribe_setpoints(node):
    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.nodes import qos

    samples = []
    node.create_subscription(Setpoint, names.SETPOINT_TOPIC, samples.append, qos.STREAM_IN_QOS)
    return samples


def test_a_restarted_player_holds_the_measured_position_and_streams_nothing_before(suite):
    """Today a player restarted while the carriage rests at 0.0503 m held its
    start_position 0.0: a 50.3 mm step in one sample."""
    suite.start("ideal")
    _, result, _ = suite.execute(distance=0.0503, duration=0.8)
    assert result.success, result.message
    suite.procs["player"].kill()
    samples = _subscribe_setpoints(suite.node)
    suite.launch("player")
    assert spin_until(suite.node, lambda: len(samples) > 500, 30.0), "no stream after restart"
    positions = np.array([s.position for s in samples])
    assert np.all(np.abs(positions - 0.0503) < 1e-6), (positions.min(), positions.max())
    suite.wait_serving("player")
    _, second, _ = suite.execute(distance=-0.0503, duration=0.8)
    assert second.success, second.message


def test_a_player_without_a_rig_streams_nothing(start_node, ros_node):
    player = start_node("player")
    samples = _subscribe_setpoints(ros_node)
    assert spin_until(ros_node, lambda: ros_node.count_publishers(names.SETPOINT_TOPIC) > 0, 30.0)
    spin_until(ros_node, lambda: samples, 2.0)
    assert samples == [], "a player that does not know the carriage's position streamed"
    assert f"waiting for {CARRIAGE}" in player.output()
    rig = start_node("rig_simulator", "--ros-args", "-p", "config:=ideal",
                     "-p", "start_position:=0.02")
    assert spin_until(ros_node, lambda: samples, 30.0), rig.output()
    assert {s.position for s in samples} == {0.02}


def test_a_restarted_rig_is_brought_to_agreement_before_the_next_move(suite):
    """Today a rig restarted at 0.0 while the player held 0.1616 m: the next move left
    6.83 deg instead of about 0.55 deg. Now the rig refuses the 161.6 mm step and holds,
    the player takes the measured position as its hold, and the next move is clean."""
    from sensor_msgs.msg import JointState

    from zvshape_ros.nodes import qos

    suite.start("ideal")
    _, result, _ = suite.execute(distance=0.1616, duration=0.8)
    assert result.success, result.message
    suite.procs["rig_simulator"].kill()
    truth = []
    suite.node.create_subscription(JointState, names.CARRIAGE_TOPIC,
                                   lambda m: truth.append(m.position[0]), qos.STREAM_IN_QOS)
    rig = suite.launch("rig_simulator")
    assert spin_until(suite.node, lambda: len(truth) > 1000, 30.0), rig.output()
    # the player ramps its stream from the old hold to the measured one (the stream never
    # steps); the rig's guard refuses the ramp until it comes within max_setpoint_step of
    # the carriage, so the carriage follows at most the ramp's last few millimetres
    assert max(abs(p) for p in truth) <= 0.005 + 1e-9, "the restarted rig moved toward the old hold"
    # the player retakes its hold from the restarted rig's carriage; if the old hold's
    # setpoints reach the rig first, its guard refuses them (which comes first depends on
    # how long the player's stream waited for the dead rig's clock)
    assert wait_for(lambda: "holding the measured position" in suite.procs["player"].output(),
                    10.0)
    refused = rig.output().count("refused, holding")
    assert refused <= 1, rig.output()
    _, clean, _ = suite.execute(method="proposed", distance=0.1, duration=0.8)
    assert clean.success, clean.message
    _, unshaped, _ = suite.execute(method="unshaped", distance=-0.1, duration=0.8)
    assert clean.residual_amplitude < 0.01 * unshaped.residual_amplitude


def test_a_restarted_evaluator_reports_no_old_move(suite):
    from zvshape_interfaces.msg import ResidualReport
    from zvshape_ros.nodes import qos

    suite.start("ideal")
    _, result, _ = suite.execute(distance=0.1, duration=0.8)
    assert result.success, result.message
    suite.procs["evaluator"].stop()
    evaluator = suite.launch("evaluator")
    reports = []
    suite.node.create_subscription(ResidualReport, names.REPORT_TOPIC, reports.append,
                                   qos.STATE_QOS)
    spin_until(suite.node, lambda: reports, 4.0)
    assert reports == [], [r.move_id for r in reports]
    assert "ended" not in evaluator.output()


def _kill_mid_move(suite, name):
    """Start a 3 s move, SIGKILL ``name`` 1 s into it; return (status, result, feedback,
    seconds from the kill to the first feedback that says what was lost). The seconds are
    the move's (the suite's clock: a busy machine slows them down with the simulation),
    from the newest feedback before the kill; for the rig, whose clock stops with it, the
    wall clock's."""
    feedback = []
    handle = suite.send(feedback, distance=0.2, duration=3.0, settle_time=1.0)
    assert handle.accepted
    result = handle.get_result_async()
    assert spin_until(suite.node, lambda: feedback and feedback[-1].elapsed >= 1.0, 30.0)
    seen = len(feedback)
    suite.procs[name].kill()
    killed = time.monotonic()
    said = [None]

    before = feedback[seen - 1].elapsed

    def told():
        if said[0] is None:
            lost = next((fb for fb in feedback[seen:] if "lost" in fb.status), None)
            if lost is not None:
                said[0] = time.monotonic() - killed if name == "rig_simulator" else \
                    lost.elapsed - before
        return result.done()
    if name == "player":
        spin_until(suite.node, lambda: False, 3.0)
        return None, None, feedback, None
    assert spin_until(suite.node, told, 60.0), "no result"
    response = result.result()
    return response.status, response.result, feedback, said[0]


#: How soon the player's feedback names the lost part: rig_timeout 0.5 s, the evaluator's
#: and recorder's timeouts 1 s (0.75 s gave false losses of a starved recorder under heavy
#: load), feedback at 20 Hz, plus this test node's own scheduling on a loaded machine.
SAID_WITHIN = 1.5


@pytest.mark.parametrize("name", ["shaper", "rig_simulator", "evaluator", "recorder", "player"])
def test_kill_9_of_a_node_mid_move_is_a_clear_failure_and_the_suite_heals(suite, name):
    from action_msgs.msg import GoalStatus

    from zvshape_ros.analysis.analyze import analyze_bag

    suite.start("ideal")
    status, result, feedback, said = _kill_mid_move(suite, name)
    if name == "shaper":
        # the trajectory is already in the player: the move completes
        assert status == GoalStatus.STATUS_SUCCEEDED, result.message
    elif name == "rig_simulator":
        assert status == GoalStatus.STATUS_ABORTED and "rig lost at t = " in result.message
        # the rig's last state, applied a window (20 ms) behind the stream the kill came by
        lost_t = float(result.message.split("rig lost at t = ")[1].split(" s")[0])
        assert 0.9 < lost_t < 1.5, result.message
        # the lockstep rig is the suite's clock: its clock is taken for stopped (rather
        # than slowed down by a busy machine) after CLOCK_STALL, then rig_timeout counts
        assert said is not None and said < CLOCK_STALL + SAID_WITHIN, said
    elif name == "evaluator":
        assert status == GoalStatus.STATUS_ABORTED, result.message
        assert "the evaluator was lost at t = " in result.message and "not evaluated" in \
            result.message, result.message
        assert said is not None and said < SAID_WITHIN, said
    elif name == "recorder":
        assert status == GoalStatus.STATUS_ABORTED, result.message
        assert "the recorder was lost at t = " in result.message, result.message
        assert said is not None and said < SAID_WITHIN, said
        bag = Path(result.bag_path)
        assert not (bag / "metadata.yaml").exists()
        analysis = analyze_bag(bag)
        move, = analysis.moves
        assert move.move_id == result.move_id and move.outcome == "incomplete", move
        assert any("metadata" in w or "recover" in w for w in analysis.warnings), \
            analysis.warnings
    else:
        # the recorder closes the dead player's bag by itself (player_timeout 1 s)
        recorder = suite.procs["recorder"]
        # a chain of the suite's clock and DDS's lease (3 s): seconds, more on a busy machine
        assert wait_for(lambda: "player lost" in recorder.output(), 30.0), recorder.output()
        bag = Path(recorder.output().split("closed ")[1].split(" (move")[0])
        assert "player lost" in (bag / "metadata.yaml").read_text()
    # the node comes back and the next move succeeds
    suite.launch(name)
    suite.wait_serving(name)
    status, result, _ = suite.execute(distance=0.05, duration=0.8)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.message
    assert result.bag_path and Path(result.bag_path, "metadata.yaml").is_file()


def test_zvshape_launch_respawns_a_killed_node(tmp_path, ros_domain, ros_node):
    import os
    import signal

    from rclpy.action import ActionClient

    from zvshape_interfaces.action import ExecuteMove
    from zvshape_interfaces.msg import PendulumAngle
    from helpers import goal_from
    from zvshape_ros.nodes import qos

    launch = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "launch", "--rig",
                               "ideal", "--bag-root", str(tmp_path / "bags"), "--domain",
                               str(ros_domain)], env=rosenv.child_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              start_new_session=True,
                              # as a script's background job: SIGINT inherited ignored
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        client = ActionClient(ros_node, ExecuteMove, names.EXECUTE_ACTION)
        assert spin_until(ros_node, client.server_is_ready, 60.0)
        assert spin_until(ros_node, lambda: names.EVALUATOR_NODE in ros_node.get_node_names(),
                          30.0)
        before = set(int(p) for p in subprocess.run(["pgrep", "-P", str(launch.pid)],
                                                     capture_output=True, text=True).stdout.split())
        evaluator = [p for p in before if "evaluator" in Path(f"/proc/{p}/cmdline").read_text()]
        os.killpg(evaluator[0], signal.SIGKILL)
        after = lambda: set(int(p) for p in subprocess.run(   # noqa: E731
            ["pgrep", "-P", str(launch.pid)], capture_output=True, text=True).stdout.split())
        assert wait_for(lambda: len(after() - before) == 1, 20.0), "not respawned"
        # rejoined: the respawned evaluator publishes theta again (it may take seconds to
        # start on a loaded machine; a goal sent before that is refused, "no evaluator")
        angles = []
        ros_node.create_subscription(PendulumAngle, names.THETA_TOPIC, angles.append,
                                     qos.STREAM_IN_QOS)
        assert spin_until(ros_node, lambda: len(angles) > 10, 60.0), "no theta after respawn"
        handle = wait_future(ros_node, client.send_goal_async(goal_from(distance=0.1,
                                                                        duration=0.8)), 30.0)
        response = wait_future(ros_node, handle.get_result_async(), 60.0)
        assert response.result.success, response.result.message
    finally:
        launch.send_signal(signal.SIGINT)
        try:
            out, _ = launch.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(launch.pid, signal.SIGKILL)   # never leave a suite behind for the next test
            out, _ = launch.communicate(timeout=10)
            pytest.fail(f"zvshape launch did not stop within 30 s of SIGINT:\n{out}")
    assert launch.returncode == 0, out
    assert "evaluator exited with -9; respawning" in out, out


@pytest.fixture
def small_disk(tmp_path):
    """A 6 MiB tmpfs: room for one move's bag, then a full disk for real."""
    with tmpfs(tmp_path / "disk", "6m") as disk:
        yield disk


def test_a_full_disk_fails_the_recording_not_the_recorder(suite, small_disk):
    from action_msgs.msg import GoalStatus

    from zvshape_ros.bag.reader import list_topics

    suite.bag_root = small_disk / "bags"
    suite.start("ideal")
    _, first, _ = suite.execute(distance=0.1, duration=0.8)
    assert first.success, first.message
    first_topics = list_topics(first.bag_path)
    filler = small_disk / "filler"
    with open(filler, "wb") as fh:         # leave about 300 kB: half a second of data
        free = subprocess.run(["df", "--output=avail", "-B1", str(small_disk)],
                              capture_output=True, text=True).stdout.split()[-1]
        fh.write(b"\0" * max(int(free) - 300_000, 0))
    status, full, _ = suite.execute(distance=-0.1, duration=0.8)
    assert status == GoalStatus.STATUS_ABORTED
    assert "disk full while recording to" in full.message, full.message
    assert suite.procs["recorder"].alive()
    assert list_topics(first.bag_path) == first_topics          # earlier bag intact
    filler.unlink()
    status, again, _ = suite.execute(distance=0.1, duration=0.8)
    assert status == GoalStatus.STATUS_SUCCEEDED, again.message
    assert Path(again.bag_path, "metadata.yaml").is_file()


_SLOW_DISK = """\
# Loaded by the recorder process of the slow-disk test only (PYTHONPATH): its bag
# writes stall once for {stall} s, as an SD card or a network disk does now and then.
import time
from zvshape_ros.bag import writer


_write, _count = writer.BagRecorder.write, [0]


def write(self, *args, **kwargs):
    _count[0] += 1
    if _count[0] == {after}:
        time.sleep({stall})
    return _write(self, *args, **kwargs)


writer.BagRecorder.write = write
"""


def test_a_recorder_whose_disk_stalls_is_not_taken_for_a_dead_one(suite, tmp_path, monkeypatch):
    """Found by CI beside two busy loops: the recorder's writer ran behind, its heartbeat
    (published by the writer's own executor) waited in the queue behind the streams, and
    the player aborted a move whose bag was complete ("the recorder was lost"). Here the
    writer stalls for 1.5 s on one write, a slow disk: the move succeeds and the bag has
    every sample (the writer catches up from its 10 s queue)."""
    from zvshape_ros.bag.run import load_run

    hook = tmp_path / "slow_disk"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_SLOW_DISK.format(after=1500, stall=1.5))
    suite.start("ideal", nodes=[n for n in ALL_NODES if n != "recorder"])
    with monkeypatch.context() as env:
        env.setenv("PYTHONPATH", str(hook))
        suite.start("ideal", nodes=["recorder"])
    _, result, _ = suite.execute(method="zv", distance=0.1, duration=0.8)
    assert result.success, result.message
    run = load_run(result.bag_path, require=("gyro", "carriage"))
    assert np.all(np.diff(run.setpoints["seq"]) == 1), "a setpoint is missing"
    assert np.all(np.diff(run.gyro_stamp_ns) == 1_000_000), "a gyro sample is missing"
    assert result.report.gyro_samples == 500 + 800 + 1500 + 1


def test_a_move_that_would_end_moving_is_refused(suite):
    """Today use=acceleration moves ended with a velocity step (up to 0.115 m/s -> 0) in the
    stream. The shaper refuses a velocity change the carriage cannot drop in one sample
    within max_acceleration; the player refuses any trajectory that does not end at rest."""
    from action_msgs.msg import GoalStatus

    suite.start("ideal")
    status, result, _ = suite.execute(use="acceleration", velocity_change=0.1, duration=1.0,
                                      method="zv")
    assert status == GoalStatus.STATUS_ABORTED
    assert "velocity_change = 0.1: must be" in result.message, result.message
    status, result, _ = suite.execute(use="acceleration", velocity_change=0.01, duration=1.0,
                                      method="zv")
    assert status == GoalStatus.STATUS_ABORTED
    assert "velocity at the end = 0.01 m/s: must be 0" in result.message, result.message


def test_a_cancel_in_the_settle_phase_ends_canceled(suite):
    from action_msgs.msg import GoalStatus

    suite.start("ideal")
    feedback = []
    handle = suite.send(feedback, distance=0.1, duration=0.8, settle_time=3.0)
    assert spin_until(suite.node, lambda: feedback and feedback[-1].status == "settling", 30.0)
    wait_future(suite.node, handle.cancel_goal_async(), 10.0)
    response = wait_future(suite.node, handle.get_result_async(), 30.0)
    assert response.status == GoalStatus.STATUS_CANCELED, response.result.message
    assert "cancel requested during the settle phase" in response.result.message
    assert response.result.setpoint_stats.sent == 801


def test_a_slow_design_does_not_block_other_clients(suite):
    """Today a 3-mode proposed_robust design took 28-31 s while the shaper served no one."""
    from zvshape_interfaces.srv import PlanMove

    suite.start(nodes=("shaper",))
    slow = PlanMove.Request()
    slow.move.method, slow.move.distance, slow.move.duration = "proposed_robust", 0.1, 6.0
    slow.move.mode_frequencies, slow.move.damping_ratios = [1.42, 2.6, 3.9], [0.1, 0.05, 0.02]
    pending = suite.plan_client.call_async(slow)
    quick = suite.plan(distance=0.1, duration=0.8)
    assert quick.success, quick.message
    answer = wait_future(suite.node, pending, 20.0)
    assert answer.success or "must be" in answer.message or "design_timeout" in answer.message, \
        answer.message


def _stream_child(player_pid):
    """The pid of the player's stream process (a child running stream_proc)."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == player_pid and b"stream_proc" in cmdline:
            return int(entry.name)
    return None


def test_a_host_too_slow_for_the_realtime_rig_fails_the_move_safely_and_waits_to_be_on_time(suite):
    """The realtime clock cannot slow down. A stream starved for 1 s (its process stopped,
    as a machine too busy to run it would) ends the move with the rig's own stop, said in
    the result; on a machine too busy to run the realtime rig at all, the player sees the
    rig's state fall behind the stream and fails the move before anything moves, saying
    so. Either way no other reason is given, and the next move starts only once the
    carriage rests and the stream and the rig are on time again: then it runs cleanly,
    or it is refused with that reason and nothing moves."""
    import os
    import signal

    from action_msgs.msg import GoalStatus

    too_slow = ("behind the stream", "behind its deadlines", "too slow for the realtime rig")
    suite.start("ideal", clock="realtime")
    child = _stream_child(suite.procs["player"].pid)
    assert child is not None, "the player streams from a process of its own on realtime"
    feedback = []
    handle = suite.send(feedback, distance=0.2, duration=2.0)
    assert handle.accepted
    result = handle.get_result_async()
    assert spin_until(suite.node, lambda: result.done() or (
        feedback and feedback[-1].progress >= 0.3), 60.0), "neither moving nor ended"
    known = [f.carriage_position for f in feedback if np.isfinite(f.carriage_position)]
    stopped = not result.done()
    if stopped:
        os.kill(child, signal.SIGSTOP)
        try:
            time.sleep(1.0)
        finally:
            os.kill(child, signal.SIGCONT)
    response = wait_future(suite.node, result, 60.0)
    first = response.result
    print(f"stream stopped: {stopped}; first move: {first.message!r}\nthe rig: "
          + " | ".join(ln for ln in suite.procs["rig_simulator"].output().splitlines()
                       if "behind" in ln or "link" in ln))
    assert "is the evaluator running" not in first.message, first.message
    if stopped and response.status == GoalStatus.STATUS_SUCCEEDED:
        # Fast DDS's shared memory couples the processes: a stopped participant stalls the
        # rig's writers too (for up to its port timeout, about 1 s), so the rig may have
        # stalled with the stream and caught up: then nothing may be lost
        stats = first.setpoint_stats
        assert stats.missing == 0 and stats.received == stats.planned, first.message
    elif stopped:
        assert response.status == GoalStatus.STATUS_ABORTED, first.message
        # the rig stopped the carriage itself (its watchdog saw the stream stop), or the
        # player saw the rig fall behind and stopped it
        assert "brought the carriage to rest itself" in first.message \
            or any(w in first.message for w in too_slow), first.message
        assert known[0] <= feedback[-1].carriage_position < known[0] + 0.2
    else:
        assert response.status == GoalStatus.STATUS_ABORTED, first.message
        assert any(w in first.message for w in too_slow), first.message
        assert "nothing moved" in first.message or "not moving" in first.message, first.message
    # the next move waits for rest and an on-time stream and rig
    status, second, _ = suite.execute(distance=0.05, duration=1.0)
    print(f"second move: {second.message}")
    if status == GoalStatus.STATUS_SUCCEEDED:
        assert second.setpoint_stats.missed == 0 and second.setpoint_stats.missing == 0
    else:
        assert any(w in second.message for w in too_slow + ("behind its deadlines",)), \
            second.message
