"""The player's three outputs behind one protocol (no ROS node is started).

Every output the player can choose (:data:`~zvshape_ros.nodes.player.outputs.OUTPUTS`) is a
:class:`~zvshape_ros.nodes.player.output.SetpointOutput` with every member the player uses; the
factory builds the one the parameters ask for, with the player's arguments; what an
output's ``play`` returns is a :class:`~zvshape_ros.nodes.player.output.Program`; a splice and the
speed clamp are the same whichever output does them.
"""

import time
from types import SimpleNamespace

import numpy as np
import pytest

from zvshape_ros import names
from zvshape_ros.nodes import parameters, qos
from zvshape_ros.nodes.player.output import Program, SetpointOutput
from zvshape_ros.nodes.player.outputs import OUTPUTS, open_output, output_kind
from zvshape_ros.nodes.player.trajectory import TrajectoryOutput, limited
from zvshape_ros.nodes.player.stream import MoveProgram, SetpointStream, splice
from zvshape_ros.nodes.player.stream_proc import (EPOCH, INDEX, PROG_ID, SENT, START_SEQ,
                                           START_STAMP, RemoteProgram, StreamProcess, _Status)

#: What the player reads and calls on its output (player/node.py, machine.py, ports.py).
ATTRIBUTES = ("rate", "period_ns", "seq", "epoch_wall_ns", "late_threshold", "max_catch_up",
              "lateness_ns", "hold_position", "busy")
METHODS = ("start", "close", "play", "replace", "set_hold", "subscription_count",
           "on_time_line", "stop_following")
#: What the player reads of a program an output plays (player/machine.py, outcome.py, program_stats).
PROGRAM = ("move_id", "position", "velocity", "acceleration", "preroll", "planned",
           "stop_index", "done", "index", "start_seq", "start_stamp_ns", "sent", "late",
           "missed", "max_lateness_ns", "publish_ns", "length", "started", "move_index")


class _Publisher:
    def __init__(self, msg_type=None, topic=None, qos_profile=None):
        self.msg_type, self.topic, self.qos = msg_type, topic, qos_profile
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)

    def get_subscription_count(self):
        return 1


class _Logger:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(text)

    warning = error = info


class _Node:
    """What the outputs' ``for_player`` ask of the player node."""

    def __init__(self):
        self.publishers, self.logger, self.clock_ns = [], _Logger(), 42

    def create_publisher(self, msg_type, topic, qos_profile):
        pub = _Publisher(msg_type, topic, qos_profile)
        self.publishers.append(pub)
        return pub

    def get_logger(self):
        return self.logger

    def get_clock(self):
        return SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=self.clock_ns))

    def get_namespace(self):
        return "/ns"

    def resolve_topic_name(self, topic):
        return "/ns/" + topic


def _params(**changed):
    p = parameters.defaults(names.PLAYER_NODE)
    p.update(changed)
    return p


def _open(kind, sim_time=False, **changed):
    node = _Node()
    out = open_output(node, _params(**changed), sim_time, kind)
    return node, out


def _close(out):
    if isinstance(out, StreamProcess):      # never started: its end of the socket pair too
        out._child_sock.close()
    out.close()


@pytest.mark.parametrize("kind", sorted(OUTPUTS))
def test_every_output_is_a_setpoint_output_with_what_the_player_uses(kind):
    cls = OUTPUTS[kind]
    assert issubclass(cls, SetpointOutput) and not cls.__abstractmethods__
    node, out = _open(kind)
    try:
        missing = [name for name in ATTRIBUTES if not hasattr(out, name)]
        missing += [name for name in METHODS if not callable(getattr(out, name, None))]
        assert not missing
        assert out.rate == 1000.0 and out.period_ns == 1_000_000
        assert out.hold_position is None and not out.busy
        assert isinstance(out.lateness_ns, int)
        assert out.on_time_line(0) is False
        out.stop_following()
    finally:
        _close(out)


def test_the_defaults_are_what_an_output_without_them_has_to_say():
    _, out = _open("joint_trajectory")
    try:
        assert out.lateness_ns == 0                     # nothing streamed: never late
        assert type(out).on_time_line is SetpointOutput.on_time_line
        assert type(out).stop_following is SetpointOutput.stop_following
    finally:
        out.close()
    assert StreamProcess.on_time_line is SetpointOutput.on_time_line
    assert SetpointStream.on_time_line is not SetpointOutput.on_time_line
    assert SetpointStream.stop_following is not SetpointOutput.stop_following


def _player_rig_follows(stream, stamp):
    """PlayerNode.rig_follows as it stands, for a rig state stamped ``stamp``."""
    epoch = stream.epoch_wall_ns
    if not epoch:
        return False
    sent = getattr(stream, "sent_stamps", None)
    if sent is not None:
        first, last = sent()
        return first is not None and first <= stamp - stream.period_ns <= last
    return stamp > epoch and (stamp - epoch) % stream.period_ns == 0


@pytest.mark.parametrize("kind", sorted(OUTPUTS))
def test_on_time_line_answers_what_the_player_asks_today(kind):
    """The rig's state stamped ``s`` follows the output iff the setpoint it comes from,
    stamped ``s - period_ns``, is on the output's time line: the player's getattr on
    ``sent_stamps`` and its grid test become one call."""
    _, out = _open(kind)
    try:
        if kind == "thread":
            assert out.set_hold(0.0)
            out.start()
            deadline = time.monotonic() + 5.0
            while out.seq < 20 and time.monotonic() < deadline:
                time.sleep(0.005)
            out.close()
            assert out.sent_stamps()[0] == out.epoch_wall_ns
        elif kind == "process":
            out._status.a[EPOCH] = 1_700_000_000_123_000_000    # as the child writes it
        epoch, period = out.epoch_wall_ns, out.period_ns
        assert epoch
        rng = np.random.default_rng(5)
        stamps = epoch + np.r_[rng.integers(-5, 60, 200) * period,
                               rng.integers(-5 * period, 60 * period, 200)]
        for stamp in [0, epoch, *stamps.tolist()]:
            assert out.on_time_line(stamp - period) == _player_rig_follows(out, stamp), stamp
    finally:
        _close(out)


@pytest.mark.parametrize("output,stream_process,sim_time,kind", [
    ("stream", True, False, "process"),
    ("stream", True, True, "thread"),                   # only a thread follows a clock
    ("stream", False, False, "thread"),
    ("stream", False, True, "thread"),
    ("joint_trajectory", True, False, "joint_trajectory"),
    ("joint_trajectory", False, True, "joint_trajectory"),
])
def test_the_factory_picks_the_output_the_parameters_ask_for(output, stream_process, sim_time,
                                                            kind):
    params = _params(output=output, stream_process=stream_process)
    assert output_kind(params, sim_time) == kind
    out = open_output(_Node(), params, sim_time)
    try:
        assert type(out) is OUTPUTS[kind]
    finally:
        _close(out)


@pytest.mark.parametrize("sim_time", [False, True])
def test_the_thread_is_built_as_the_player_built_it(sim_time):
    from zvshape_interfaces.msg import Setpoint

    node, out = _open("thread", sim_time, rate=500.0, lockstep_window=0.03, max_velocity=1.2,
                      max_acceleration=15.0, late_threshold=0.001, max_catch_up=2.0)
    (pub,) = node.publishers
    assert (pub.msg_type, pub.topic, pub.qos) == (Setpoint, names.SETPOINT_TOPIC, qos.STREAM_QOS)
    assert out._pub is pub and out.rate == 500.0 and out.period_ns == 2_000_000
    assert (out.late_threshold, out.max_catch_up) == (0.001, 2.0)
    assert (out._vmax, out._amax) == (1.2, 15.0) and out._priority == 0
    assert out._logger is node.logger and out._clock_ns() == 42
    assert out._window_ns == (30_000_000 if sim_time else None)


def test_the_process_is_built_as_the_player_built_it():
    node, out = _open("process", rate=500.0, max_velocity=1.2, max_acceleration=15.0,
                      late_threshold=0.001, max_catch_up=2.0)
    try:
        assert out._args[5:] == ["/ns/" + names.SETPOINT_TOPIC, names.PLAYER_STREAM_NODE, "/ns",
                                 "500.0", "0.001", "2.0", repr(0.25e-3), "0", "1.2", "15.0"]
        assert out.rate == 500.0 and out._logger is node.logger and not node.publishers
    finally:
        _close(out)


def test_the_trajectory_output_is_built_as_the_player_built_it():
    from trajectory_msgs.msg import JointTrajectory

    node, out = _open("joint_trajectory", rate=1000.0, trajectory_rate=250.0,
                      trajectory_topic="/arm/joint_trajectory", joint_names=["a", "b"],
                      max_velocity=1.2, max_acceleration=15.0)
    (pub,) = node.publishers
    assert (pub.msg_type, pub.topic, pub.qos) == (JointTrajectory, "/arm/joint_trajectory",
                                                  qos.COMMAND_QOS)
    assert out.joints == ["a", "b"] and out.every == 4 and out.rate == 1000.0
    assert (out._vmax, out._amax) == (1.2, 15.0) and out._logger is node.logger


# --- one program interface ---

def test_a_remote_program_is_a_program_read_from_the_status_block(tmp_path):
    assert "__getattr__" not in vars(RemoteProgram)
    status = _Status(str(tmp_path / "status"), create=True)
    n = 100
    prog = MoveProgram.with_preroll(7, 0.1, 10, np.linspace(0.1, 0.2, n), np.zeros(n),
                                    np.zeros(n))
    remote = RemoteProgram(prog, status)
    assert isinstance(prog, Program) and isinstance(remote, Program)
    for name in PROGRAM:                                # before the child says anything
        if name in ("position", "velocity", "acceleration", "done"):
            assert getattr(remote, name) is not None
        else:
            assert getattr(remote, name) == getattr(prog, name), name
    assert remote.position is prog.position and not remote.started and remote.length == 110
    with pytest.raises(AttributeError):
        remote.no_such_member                           # noqa: B018
    status.a[PROG_ID] = 6                               # the move before: not ours
    status.a[INDEX] = 50
    assert remote.index == 0
    status.a[PROG_ID], status.a[INDEX], status.a[START_SEQ] = 7, 30, 1000
    status.a[START_STAMP], status.a[SENT] = 5_000, 20
    assert (remote.index, remote.start_seq, remote.start_stamp_ns, remote.sent) == \
        (30, 1000, 5_000, 20)
    assert remote.started and remote.move_index == 20
    assert (remote.late, remote.missed, remote.max_lateness_ns, remote.publish_ns) == (0, 0, 0, [])
    remote.finish({"index": 110, "start_seq": 1000, "start_stamp_ns": 5_000, "sent": 100,
                   "late": 2, "missed": 1, "max_lateness_ns": 900, "publish_ns": [1, 2]})
    status.a[INDEX] = 0                                 # the block moves on: the figures stay
    assert remote.done.is_set() and remote.index == 110 and remote.move_index == 100
    assert (remote.late, remote.missed, remote.max_lateness_ns, remote.publish_ns) == \
        (2, 1, 900, [1, 2])
    # a child that died: the live four only, the rest as before
    lost = RemoteProgram(prog, status)
    lost.finish({"index": 3, "start_seq": -1, "start_stamp_ns": 0, "sent": 0})
    assert (lost.index, lost.started, lost.late, lost.publish_ns) == (3, False, 0, [])


# --- one splice, one clamp ---

def _program(n=400, preroll=20, seed=3, jumps=False):
    rng = np.random.default_rng(seed)
    pos = 0.1 + np.cumsum(rng.normal(0.0, 0.004 if jumps else 0.0002, n))
    pos[0] = 0.1
    return MoveProgram.with_preroll(9, 0.1, preroll, pos, rng.normal(0.0, 0.1, n),
                                    rng.normal(0.0, 1.0, n))


def _stop(prog, at):
    return (np.linspace(prog.position[at], prog.position[at] + 0.001, 30),
            np.linspace(prog.velocity[at], 0.0, 30), np.zeros(30))


def _expected(at):
    prog = _program()
    splice(prog, at, _stop(prog, at))
    return prog


def _same_arrays(a, b):
    for name in ("position", "velocity", "acceleration", "stop_index"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_the_thread_splices_with_the_one_splice():
    stream = SetpointStream(_Publisher())              # not started: it stays at sample 0
    assert stream.set_hold(0.1)
    prog = stream.play(_program())
    at = 200
    assert stream.replace(prog, at, _stop(prog, at))
    _same_arrays(prog, _expected(at))
    assert not stream.replace(_program(), at, _stop(prog, at))   # not the one playing


def test_the_process_splices_its_copy_with_the_one_splice():
    _, out = _open("process")
    try:
        sent = []

        def request(command, timeout=10.0):             # the child, which says yes
            sent.append(command)
            return (command[0], True)

        out._request = request
        prog = _program()
        remote = RemoteProgram(prog, out._status)
        at = 200
        assert out.replace(remote, at, _stop(prog, at))
        _same_arrays(remote, _expected(at))
        assert sent[0][:3] == ("replace", 9, at)
        np.testing.assert_array_equal(sent[0][3][0], _stop(prog, at)[0])
    finally:
        _close(out)


def test_the_trajectory_output_splices_program_and_sent_points_with_the_one_splice():
    node = _Node()
    out = TrajectoryOutput(node, 1000.0, "/jt", ["carriage"], 1000.0)
    out._now_seq = lambda: 0        # the controller's clock held still: never past the splice
    assert out.set_hold(0.1)
    prog = out.play(_program())
    at = 300
    assert out.replace(prog, at, _stop(prog, at))
    expected = _expected(at)
    _same_arrays(prog, expected)
    for sent, want in zip(out._sent, (expected.position, expected.velocity,
                                      expected.acceleration)):
        np.testing.assert_array_equal(sent, want)      # no limits: the points as spliced
    (pub,) = node.publishers
    assert len(pub.sent) == 2
    splice_msg = pub.sent[1]
    assert [p.positions[0] for p in splice_msg.points] == list(expected.position[at:])


def test_the_stream_and_the_trajectory_output_clamp_alike():
    vmax, rate = 1.5, 1000.0
    prog = _program(jumps=True)
    start, pos = 0.1, prog.position[prog.preroll:]
    stream = SetpointStream(_Publisher(), rate=rate, max_velocity=vmax, max_acceleration=20.0,
                            logger=_Logger())
    stream._last_position = start
    ticked = np.array([stream._limited(float(p)) for p in pos])
    clamped_pos, _, _, clamped = limited(pos, np.zeros(len(pos)), np.zeros(len(pos)), start,
                                         vmax, 20.0, rate)
    assert clamped > 10 and stream.clamped == clamped
    np.testing.assert_array_equal(ticked, clamped_pos)
    assert np.abs(np.diff(np.r_[start, ticked])).max() <= vmax / rate * (1 + 1e-6)


def test_the_running_stream_sends_what_the_trajectory_output_would():
    from zvshape_interfaces.msg import Setpoint

    vmax, rate = 1.5, 1000.0

    class Pub(_Publisher):                              # the loop reuses one message
        def publish(self, msg):
            self.sent.append((msg.move_id, msg.phase, msg.position))

    pub = Pub()
    stream = SetpointStream(pub, rate=rate, max_velocity=vmax, max_acceleration=20.0,
                            logger=_Logger())
    stream.start()
    try:
        assert stream.set_hold(0.1)
        prog = stream.play(_program(n=300, jumps=True))
        assert prog.done.wait(10.0)
        time.sleep(0.01)
    finally:
        stream.close()
    move = np.array([p for move_id, phase, p in pub.sent
                     if move_id == 9 and phase != Setpoint.PHASE_PREROLL])
    pos = prog.position[prog.preroll:]
    want = limited(pos, prog.velocity[prog.preroll:], prog.acceleration[prog.preroll:],
                   prog.position[prog.preroll - 1], vmax, 20.0, rate)[0]
    np.testing.assert_array_equal(move, want)
