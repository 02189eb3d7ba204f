"""Every output of the player keeps the axis' limits, whatever the player believes.

The same random sequence for each output (the stream thread, the stream process, the
trajectory controller hand-off): retaken holds (a restarted rig, a lagging one, a
disagreement), programs that jump further than a design ever would, splices that start
0.5 m away. What goes out never steps: two consecutive setpoints differ by at most
``max_velocity`` / ``rate``, and what a trajectory controller makes of the trajectories
(its spline from its state to the first point, then through the points) neither.
"""

import time

import numpy as np
import pytest

from helpers import spin_until
from zvshape_ros.nodes.player.stream import MoveProgram, SetpointStream

VMAX, AMAX, RATE = 1.5, 20.0, 1000.0
STEP = VMAX / RATE * (1 + 1e-6)


def _drive(stream, seed, wait):
    """The random sequence; ``wait(predicate, timeout)`` waits (spinning where needed)."""
    rng = np.random.default_rng(seed)
    assert stream.set_hold(0.0)
    for _ in range(6):
        time.sleep(rng.uniform(0.0, 0.05))
        kind = rng.integers(3)
        if kind == 0:                                   # the player retakes its hold
            stream.set_hold(float(rng.uniform(-0.3, 0.3)))
            continue
        n = int(rng.integers(20, 200))                  # a program, maybe jumping
        start = stream.hold_position
        pos = start + np.cumsum(rng.normal(0.0, 0.004 if kind == 1 else 0.0005, n))
        prog = stream.play(MoveProgram.with_preroll(int(rng.integers(1, 1 << 30)), start, 10,
                                                    pos, np.zeros(n), np.zeros(n)))
        if kind == 2:                                   # a splice 0.5 m away
            assert stream.replace(prog, 30, (np.full(20, pos[0] + 0.5), np.zeros(20),
                                             np.zeros(20)))
        assert wait(prog.done.is_set, 10.0), "the program did not end"


class _Recorder:
    def __init__(self):
        self.positions = []

    def publish(self, msg):
        self.positions.append(msg.position)

    def get_subscription_count(self):
        return 1


def _wait(predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    return predicate()


@pytest.mark.parametrize("seed", range(4))
def test_the_stream_thread_never_steps(seed):
    pub = _Recorder()
    stream = SetpointStream(pub, rate=RATE, max_velocity=VMAX, max_acceleration=AMAX)
    stream.start()
    try:
        _drive(stream, seed, _wait)
        time.sleep(0.5)                                 # the last ramp ends
    finally:
        stream.close()
    steps = np.abs(np.diff(pub.positions))
    assert len(pub.positions) > 100
    assert steps.max() <= STEP, steps.max()


@pytest.mark.ros
@pytest.mark.parametrize("seed", range(2))
def test_the_stream_process_never_steps(ros_node, seed):
    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.nodes import qos
    from zvshape_ros.nodes.player.stream_proc import StreamProcess

    got = []
    ros_node.create_subscription(Setpoint, "/test/limits", got.append, qos.STREAM_IN_QOS)
    stream = StreamProcess("/test/limits", "test_limits", "/", RATE, limits=(VMAX, AMAX))
    stream.start()
    try:
        assert spin_until(ros_node, lambda: stream.set_hold(0.0) and got, 30.0)
        _drive(stream, seed, lambda pred, t: spin_until(ros_node, pred, t))
        spin_until(ros_node, lambda: False, 0.5)        # the last ramp ends
    finally:
        stream.close()
    seq = np.array([m.seq for m in got])
    pos = np.array([m.position for m in got])
    consecutive = np.diff(seq) == 1                     # a reader may miss one (best effort)
    assert consecutive.sum() > 100
    steps = np.abs(np.diff(pos))[consecutive]
    assert steps.max() <= STEP, steps.max()


def _path(msg):
    from zvshape_ros.rig.trajectory_axis import JointPath

    pts = msg.points
    return JointPath(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                     np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                               for p in pts]),
                     np.array([p.positions[0] for p in pts]),
                     np.array([p.velocities[0] for p in pts]),
                     np.array([p.accelerations[0] for p in pts]))


class _Published:
    """The trajectory publisher, with the wall time each message went out."""

    def __init__(self, pub):
        self.pub, self.sent = pub, []

    def publish(self, msg):
        self.sent.append((time.time_ns(), msg))
        self.pub.publish(msg)

    def get_subscription_count(self):
        return self.pub.get_subscription_count()


@pytest.mark.ros
@pytest.mark.parametrize("seed", range(6))
def test_the_trajectory_controller_hand_off_never_steps(ros_node, seed):
    """What the controller is given never steps: no two points of a trajectory further
    apart than the limit, and a controller that takes each trajectory when it is
    published (the lead of MIN_LEAD covers the transport) goes from its state to the first
    point within the limit: after a retaken hold (it may be at either position), after a
    program that jumped (clamped, ending at rest), on a splice (its stop clamped from the
    point before it). Between the points, the spline is the controller's own."""
    from trajectory_msgs.msg import JointTrajectory

    from zvshape_ros.nodes import qos
    from zvshape_ros.nodes.player.trajectory import TrajectoryOutput
    from zvshape_ros.rig.trajectory_axis import TrajectoryAxis

    got = []
    ros_node.create_subscription(JointTrajectory, "/test/joint_trajectory", got.append,
                                 qos.COMMAND_QOS)
    out = TrajectoryOutput(ros_node, RATE, "/test/joint_trajectory", ["carriage"], RATE,
                           max_velocity=VMAX, max_acceleration=AMAX)
    out._pub = published = _Published(out._pub)
    out.start()
    try:
        assert spin_until(ros_node, lambda: out.subscription_count() >= 1, 30.0)
        _drive(out, seed, lambda pred, t: spin_until(ros_node, pred, t))
        assert spin_until(ros_node, lambda: len(got) >= len(published.sent), 10.0)
    finally:
        out.close()
    assert [m.header.stamp for m in got] == [m.header.stamp for _, m in published.sent]
    paths = [(t, _path(m)) for t, m in published.sent]
    for _, path in paths:                               # the points themselves
        assert np.abs(np.diff(path.position)).max(initial=0.0) <= STEP
    axis = TrajectoryAxis(position=0.0)                 # the controller, ticking at 1 kHz
    t = paths[0][0] - paths[0][0] % 1_000_000
    end = max(p.end_ns for _, p in paths) + 100_000_000
    approach, k, current, before = [], 0, None, None
    while t <= end:
        while k < len(paths) and paths[k][0] <= t:
            axis.command(paths[k][1])
            current, k = paths[k][1], k + 1
        p = axis.sample(t)[0]
        if current is not None and t <= current.start_ns:   # its spline to the first point
            if before is not None:
                approach.append(abs(p - before))
        before = p
        t += 1_000_000
    assert len(approach) > 40
    assert max(approach) <= STEP * 1.01, max(approach)
