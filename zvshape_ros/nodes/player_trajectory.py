"""The player's output to a trajectory controller (parameter ``output: joint_trajectory``).

Instead of streaming setpoints, each move goes out as one ``trajectory_msgs/JointTrajectory``
on ``trajectory_topic`` (a ros2_control ``JointTrajectoryController`` listens on
``<controller>/joint_trajectory``), for every joint of ``joint_names``, with positions,
velocities and accelerations (the controller then interpolates with its quintic spline) at
``trajectory_rate`` points per second, ``header.stamp`` = the move's first sample. A stop
(cancel, lost axis, shutdown) sends a second trajectory that replaces the rest by the
shaped stop ramp, from a sample ahead of now.

:class:`TrajectoryOutput` has the interface of :class:`~zvshape_ros.nodes.stream.SetpointStream`
that the move sequence (:mod:`zvshape_ros.nodes.player_move`) uses: its thread only keeps
time (which sample the controller is at, in the same ``seq`` numbers the stream would
use), so progress, events, the evaluator's time line and the stop splice work unchanged.
Nothing is published while no move runs: the controller holds its last point.
"""

import math
import threading
import time

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from zvshape_ros.nodes import common, qos

#: The trajectory is stamped at least this far ahead of its publication [s]: the
#: controller must have it before its first point is due.
MIN_LEAD = 0.05
#: A stop ramp is spliced only this far (or more) ahead of the controller's sample [s].
SPLICE_MARGIN = 0.01
#: The bookkeeping thread wakes this often [s].
TICK = 0.002


def joint_index(msg, name):
    """Index of joint ``name`` in a ``JointState`` (``None`` if it is not there)."""
    try:
        return list(msg.name).index(name)
    except ValueError:
        return None


def trajectory_message(joints, start_ns, rate, position, velocity, acceleration, every=1):
    """One ``JointTrajectory``: samples at ``rate`` [Hz] from ``start_ns``, every ``every``-th
    (and the last), the same path for each joint of ``joints``."""
    n = len(position)
    keep = np.unique(np.r_[np.arange(0, n, max(int(every), 1)), n - 1])
    msg = JointTrajectory()
    msg.header.stamp = common.time_msg_ns(start_ns)
    msg.joint_names = list(joints)
    m = len(joints)
    points = []
    for k, p, v, a in zip(keep.tolist(), position[keep].tolist(), velocity[keep].tolist(),
                          acceleration[keep].tolist()):
        ns = int(round(k * 1e9 / rate))
        points.append(JointTrajectoryPoint(
            positions=[p] * m, velocities=[v] * m, accelerations=[a] * m,
            time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
    msg.points = points
    return msg


class TrajectoryOutput:
    """Publishes each move as one ``JointTrajectory`` and follows its time line.

    Parameters
    ----------
    node : rclpy Node (the player)
    rate : float
        Sample rate of the move's arrays (the player's ``rate``) [Hz].
    topic : str
        The controller's command topic.
    joints : list of str
        Joint names of the message.
    point_rate : float
        Points per second in the message [Hz] (at most ``rate``).
    """

    def __init__(self, node, rate, topic, joints, point_rate, logger=None):
        self._pub = node.create_publisher(JointTrajectory, topic, qos.COMMAND_QOS)
        self.topic = topic
        self.joints = list(joints)
        self.rate = float(rate)
        self.period_ns = int(round(1e9 / rate))
        self.every = max(1, int(round(rate / min(point_rate, rate))))
        self.late_threshold = self.max_catch_up = 0.0   # nothing is streamed
        self._logger = logger
        self._lock = threading.Lock()
        self._program = None
        self._first_seq = 0          # seq of the program's sample 0
        self._hold = None
        self._stop = threading.Event()
        self.seq = 0
        self._t0 = time.perf_counter_ns()
        self.epoch_wall_ns = time.time_ns() - (time.perf_counter_ns() - self._t0)
        self.published = 0
        self._thread = threading.Thread(target=self._run, name="trajectory-clock", daemon=True)

    def subscription_count(self):
        """Subscriptions matched to the trajectory publisher (the controller's)."""
        return self._pub.get_subscription_count()

    def start(self):
        self._thread.start()

    def close(self):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    # --- the interface of SetpointStream ---
    @property
    def hold_position(self):
        with self._lock:
            return self._hold

    def set_hold(self, position):
        with self._lock:
            if self._program is not None:
                return False
            self._hold = float(position)
            return True

    @property
    def busy(self):
        with self._lock:
            return self._program is not None

    def _now_seq(self):
        return (time.perf_counter_ns() - self._t0) // self.period_ns

    def play(self, program):
        """Send ``program``'s trajectory (after its pre-roll) and follow it."""
        with self._lock:
            if self._hold is None:
                raise RuntimeError("no hold position yet")
            if self._program is not None:
                raise RuntimeError(f"move {self._program.move_id} is still running")
            lead = max(0, int(math.ceil(MIN_LEAD * self.rate)) - program.preroll)
            self._first_seq = self._now_seq() + 1 + lead
            program.start_seq = -1
            start_seq = self._first_seq + program.preroll
            self._program = program
        self._send(program, program.preroll, start_seq)
        return program

    def replace(self, program, at, stop):
        """Replace the program from sample ``at`` on by ``stop`` and send that part."""
        with self._lock:
            if self._program is not program:
                return False
            if self._now_seq() - self._first_seq > at - SPLICE_MARGIN * self.rate:
                return False
            program.position = np.concatenate([program.position[:at], stop[0]])
            program.velocity = np.concatenate([program.velocity[:at], stop[1]])
            program.acceleration = np.concatenate([program.acceleration[:at], stop[2]])
            program.stop_index = at
        self._send(program, at, self._first_seq + at)
        return True

    def _send(self, program, first, seq):
        msg = trajectory_message(
            self.joints, self.epoch_wall_ns + seq * self.period_ns, self.rate,
            program.position[first:], program.velocity[first:], program.acceleration[first:],
            self.every)
        self._pub.publish(msg)
        self.published += 1

    # --- time keeping ---
    def _run(self):
        while not self._stop.wait(TICK):
            now = self._now_seq()
            self.seq = now + 1
            with self._lock:
                prog = self._program
                if prog is None:
                    continue
                k = int(now - self._first_seq)
                if k < 0:
                    continue
                if k >= prog.preroll and prog.start_seq < 0:
                    prog.start_seq = self._first_seq + prog.preroll
                    prog.start_stamp_ns = self.epoch_wall_ns + prog.start_seq * self.period_ns
                index = min(k + 1, prog.length)
                prog.sent = max(index - prog.preroll, 0)
                prog.index = index
                if index >= prog.length:
                    self._hold = float(prog.position[-1])
                    self._program = None
                    prog.done.set()
