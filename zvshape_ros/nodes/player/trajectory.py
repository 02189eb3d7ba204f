"""The player's output to a trajectory controller (parameter ``output: joint_trajectory``).

Instead of streaming setpoints, each move goes out as one ``trajectory_msgs/JointTrajectory``
on ``trajectory_topic`` (a ros2_control ``JointTrajectoryController`` listens on
``<controller>/joint_trajectory``), for every joint of ``joint_names``, with positions,
velocities and accelerations (the controller then interpolates with its quintic spline) at
``trajectory_rate`` points per second, ``header.stamp`` = the move's first sample. A stop
(cancel, lost axis, shutdown) sends a second trajectory that replaces the rest by the
shaped stop ramp, from a sample ahead of now.

:class:`TrajectoryOutput` is a :class:`~zvshape_ros.nodes.player.output.SetpointOutput`, as
:class:`~zvshape_ros.nodes.player.stream.SetpointStream` is: its thread only keeps time (which
sample the controller is at, in the same ``seq`` numbers the stream would use), so
progress, events, the evaluator's time line and the stop splice work unchanged.
Nothing is published while no move runs: the controller holds its last point.

The axis' limits hold on what the controller gets, whatever the player believes: no two
points of a trajectory differ by more than ``max_velocity`` per second (a program that
would is clamped, by the stream's own clamp), and a move that starts away from the last point
sent (a retaken hold: a restarted controller, or a disagreement) starts late enough that
the controller's own spline from its state to the first point stays within the speed and
acceleration limits (:func:`approach_time`).
"""

import math
import threading
import time

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from zvshape_ros.nodes import common, qos
from zvshape_ros.nodes.player.output import SetpointOutput
from zvshape_ros.nodes.player.stream import clamp_step, max_step, splice, spliced

#: The trajectory is stamped at least this far ahead of its publication [s]: the
#: controller must have it before its first point is due.
MIN_LEAD = 0.05
#: A stop ramp is spliced only this far (or more) ahead of the controller's sample [s].
SPLICE_MARGIN = 0.01
#: The bookkeeping thread wakes this often [s].
TICK = 0.002
#: Peak speed and acceleration of the rest-to-rest quintic over a distance d in a time T,
#: in units of d / T and d / T^2 (the controller's spline from rest to a point at rest).
QUINTIC_PEAK_VELOCITY = 15.0 / 8.0
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


def approach_time(distance, max_velocity, max_acceleration):
    """The shortest time [s] in which the controller's rest-to-rest quintic spans
    ``distance`` [m] within ``max_velocity`` [m/s] and ``max_acceleration`` [m/s^2].

    Examples
    --------
    >>> round(approach_time(0.1, 1.5, 20.0), 4)      # acceleration-bound
    0.1699
    >>> approach_time(0.0, 1.5, 20.0)
    0.0
    """
    d = abs(float(distance))
    return max(QUINTIC_PEAK_VELOCITY * d / max_velocity,
               math.sqrt(QUINTIC_PEAK_ACCELERATION * d / max_acceleration))


def limited(position, velocity, acceleration, start, max_velocity, max_acceleration, rate):
    """The arrays with every position within ``max_velocity`` / ``rate`` of the one before
    (``start`` before the first), and the number of positions clamped; where any was, the
    velocities and accelerations are the clamped path's own differences (within the
    limits), so the controller's spline through the points stays on it. Each position is
    clamped as the setpoint stream clamps it
    (:func:`~zvshape_ros.nodes.player.stream.clamp_step`)."""
    if not max_velocity or start is None:
        return position, velocity, acceleration, 0
    step = max_step(max_velocity, rate)
    d = np.diff(np.r_[start, position])
    if np.all(np.abs(d) <= step):
        return position, velocity, acceleration, 0
    out = np.empty(len(position))
    last = start
    for k, p in enumerate(position.tolist()):
        last = clamp_step(p, last, step)[0]
        out[k] = last
    clamped = int(np.count_nonzero(np.abs(out - position) > 0.0))
    v = np.diff(np.r_[start, out]) * rate
    a = np.diff(np.r_[0.0, v]) * rate
    if max_acceleration:
        a = np.clip(a, -max_acceleration, max_acceleration)
    v[-1] = a[-1] = 0.0              # the controller holds the end at rest
    return out, v, a, clamped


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


class TrajectoryOutput(SetpointOutput):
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
    max_velocity, max_acceleration : float, optional
        The axis' limits [m/s], [m/s^2]: points are clamped to ``max_velocity`` /
        ``rate`` from the one before, and a move away from the last point sent waits
        :func:`approach_time` for the controller's approach. None: no limit.
    """

    def __init__(self, node, rate, topic, joints, point_rate, logger=None, max_velocity=None,
                 max_acceleration=None):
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
        self._vmax, self._amax = max_velocity, max_acceleration
        self._last = None            # the last position sent to the controller [m]
        self._sent = None            # the move's (position, velocity, acceleration) as sent
        self.clamped = 0             # points clamped to the axis' speed limit
        self._stop = threading.Event()
        self.seq = 0
        self._t0 = time.perf_counter_ns()
        self.epoch_wall_ns = time.time_ns() - (time.perf_counter_ns() - self._t0)
        self.published = 0
        self._thread = threading.Thread(target=self._run, name="trajectory-clock", daemon=True)

    @classmethod
    def for_player(cls, node, params, sim_time):
        """The player's output ``joint_trajectory``: on the node's own publisher, timed by
        the steady clock (``sim_time`` is not used)."""
        p = params
        return cls(node, p["rate"], p["trajectory_topic"], p["joint_names"],
                   p["trajectory_rate"], logger=node.get_logger(),
                   max_velocity=p["max_velocity"], max_acceleration=p["max_acceleration"])

    def subscription_count(self):
        """Subscriptions matched to the trajectory publisher (the controller's)."""
        return self._pub.get_subscription_count()

    def start(self):
        self._thread.start()

    def close(self):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    # --- the rest of the SetpointOutput ---
    @property
    def hold_position(self):
        with self._lock:
            return self._hold

    def set_hold(self, position):
        with self._lock:
            if self._program is not None:
                return False
            self._hold = float(position)
            if self._last is None:       # the controller holds its state: the first hold
                self._last = self._hold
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
            lead_time = MIN_LEAD
            if self._vmax and self._amax and self._last is not None:
                # the controller may still be at the last point sent, or already at the
                # retaken hold: either way its spline to the first point keeps the limits
                lead_time += approach_time(program.position[0] - self._last, self._vmax,
                                           self._amax)
            lead = max(0, int(math.ceil(lead_time * self.rate)) - program.preroll)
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
            now = self._now_seq() - self._first_seq
            if now > at - SPLICE_MARGIN * self.rate:
                return False
            splice(program, at, stop)
        self._send(program, at, self._first_seq + at, at)
        return True

    def _send(self, program, first, seq, at=None):
        """Send the program from sample ``first`` (stamped at ``seq``); ``at``: the sample
        a splice starts at (None: the move's first trajectory)."""
        if at is None:
            # from the pre-roll (the hold); the way from the last point sent to it is
            # the controller's approach (play's lead)
            k, before = program.preroll, program.position[max(program.preroll - 1, 0)]
            old = (program.position, program.velocity, program.acceleration)
        else:
            k, before = at, self._sent[0][at - 1]
            old = self._sent
        pos, vel, acc, clamped = limited(program.position[k:], program.velocity[k:],
                                         program.acceleration[k:], before, self._vmax,
                                         self._amax, self.rate)
        # what the controller has: the program (or what it was sent) before sample k, then
        # the clamped rest: the same splice as the program's
        self._sent = spliced(old, k, (pos, vel, acc))
        if clamped:
            if not self.clamped and self._logger is not None:
                self._logger.error(f"move {program.move_id}: {clamped} points further than "
                                   f"max_velocity {self._vmax:g} m/s from the one before: "
                                   "clamped")
            self.clamped += clamped
        self._last = float(self._sent[0][-1])
        if at is None and k > 0 and (self._sent[1][k] or self._sent[2][k]):
            # a program that starts moving: the controller approaches the hold at rest
            first, seq = k - 1, seq - 1
        msg = trajectory_message(self.joints, self.epoch_wall_ns + seq * self.period_ns,
                                 self.rate, *(arr[first:] for arr in self._sent), self.every)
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
                    self._hold = self._last if self._last is not None else \
                        float(prog.position[-1])
                    self._program = None
                    prog.done.set()
