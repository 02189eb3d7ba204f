"""What the nodes share: conversions, the base node and the Jazzy ``main`` pattern with a
controlled shutdown.

SIGINT and SIGTERM only set a flag (:func:`stop_requested`). The node then gets
:meth:`SuiteNode.begin_shutdown` and is spun on until :meth:`SuiteNode.drained` says its
work is finished -- the player brings a running move to rest with its stop ramp and
answers the goal, the rig steps the ramp, the recorder closes the bag -- for at most
:data:`DRAIN_TIMEOUT` seconds, below the 5 s after which ``ros2 launch`` escalates.
"""

import faulthandler
import math
import os
import signal
import struct
import sys
import threading
import time

import numpy as np
import rclpy
import rclpy.signals
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from zvshape_ros import rosenv
from zvshape_ros import names
from zvshape_ros.names import JOINT
from zvshape_ros.nodes.parameters import ConfigError
from zvshape_ros.nodes import trajmsg
from zvshape_ros.nodes.suite_time import SuiteTime

#: Longest a node keeps working after SIGINT/SIGTERM [s] (then it exits regardless).
DRAIN_TIMEOUT = 4.0


def to_time_msg(seconds):
    ns = int(round(seconds * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_msg_ns(ns):
    return TimeMsg(sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000)


def from_time_msg(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


_STAMP = struct.Struct("<iI")


def header_stamp_ns(data):
    """Stamp of a serialised message that starts with a ``std_msgs/Header`` (CDR little
    endian: 4 bytes of encapsulation, then ``int32 sec, uint32 nanosec``)."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


#: Sampled arrays -> ``JointTrajectory`` (built fast: :mod:`zvshape_ros.nodes.trajmsg`).
trajectory_to_msg = trajmsg.trajectory_to_msg


def trajectory_from_msg(msg):
    """``JointTrajectory`` (carriage joint) -> (t, position, velocity, acceleration) arrays.

    Missing velocities/accelerations are derived from the positions (central differences).

    Raises
    ------
    ValueError
        No carriage joint, fewer than two points, non-increasing times, or non-finite values.
    """
    if JOINT not in msg.joint_names:
        raise ValueError(f"joint_names = {list(msg.joint_names)!r}: must contain {JOINT!r}")
    j = list(msg.joint_names).index(JOINT)
    if len(msg.points) < 2:
        raise ValueError(f"points: {len(msg.points)} given, at least 2 needed")
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    if np.any(np.diff(t) <= 0):
        raise ValueError("points.time_from_start: must be strictly increasing")
    if not all(len(p.positions) > j for p in msg.points):
        raise ValueError(f"points.positions: every point must have {len(msg.joint_names)} values")
    pos = np.array([p.positions[j] for p in msg.points], dtype=float)
    vel = (np.array([p.velocities[j] for p in msg.points], dtype=float)
           if all(len(p.velocities) > j for p in msg.points) else np.gradient(pos, t))
    acc = (np.array([p.accelerations[j] for p in msg.points], dtype=float)
           if all(len(p.accelerations) > j for p in msg.points) else np.gradient(vel, t))
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))):
        raise ValueError("points: positions/velocities/accelerations must be finite")
    return t, pos, vel, acc


def merge_rig_stats(old, new):
    """``RigMoveStats`` of one move that came in two parts: the rig's own stop (its
    watchdog's, with the reason) closes a move's count, and setpoints of that move that
    come afterwards (a stream that was stalled, catching up) open a second one. Counts are
    summed, the reasons kept."""
    if old is None or old.move_id != new.move_id:
        return new
    new.received += old.received
    new.applied += old.applied
    new.refused += old.refused
    new.message = "; ".join(m for m in (old.message, new.message) if m)
    return new


def resample(t, values, rate):
    """Linear interpolation of ``values`` (rows) onto the grid k / rate, 0 <= k/rate <= t[-1]."""
    n = int(math.floor(t[-1] * rate + 1e-9)) + 1
    grid = np.arange(n) / rate
    return grid, [np.interp(grid, t, v) for v in values]


_stop_requested = threading.Event()


def _request_stop(signum, frame):
    # Only set a flag: raising KeyboardInterrupt here could land inside a callback
    # invoked from C++ and abort the process before bags are closed.
    _stop_requested.set()


def stop_requested():
    """True once SIGINT/SIGTERM asked this node process to stop."""
    return _stop_requested.is_set()


class SuiteNode(Node):
    """A node of the suite: spun by :func:`spin`, drained on shutdown, closed by :func:`run_node`.

    Created in :data:`zvshape_ros.names.DEFAULT_NAMESPACE` (``/zvshape``); a ``__ns``
    remap on the command line (``--ros-args -r __ns:=/crane_a``, a launch file's
    ``namespace``) wins over it, as rcl applies remaps after the name given in code. Its
    topics, services and action are relative names, so they follow the namespace.
    """

    def __init__(self, node_name, **kwargs):
        kwargs.setdefault("namespace", names.DEFAULT_NAMESPACE)
        super().__init__(node_name, **kwargs)
        #: what every wait, timeout and age of the node counts on (use_sim_time: the
        #: simulation's time, which a busy machine slows down)
        self.suite_time = SuiteTime(self.get_clock())

    def resolved(self, name):
        """The absolute name of the suite's relative ``name`` in this node's namespace (for
        messages a user reads, and for the graph queries that need one)."""
        return names.resolve(name, self.get_namespace())

    def helper_node(self, suffix):
        """A second node of this process (its own callbacks and executor) in this node's
        namespace: ``<name><suffix>``. Its clock is the wall clock: read the main node's
        clock (``self.get_clock()``, thread-safe) for stamps (``use_sim_time``)."""
        return rclpy.create_node(self.get_name() + suffix, namespace=self.get_namespace(),
                                 context=self.context)

    def begin_shutdown(self):
        """SIGINT/SIGTERM arrived: finish what must be finished (see :meth:`drained`)."""

    def drained(self):
        """True once the node may exit (checked while it is still being spun)."""
        return True

    def close(self):
        """Release threads and helper nodes, after spinning ended."""

    def spin(self):
        spin(self)


def spin(node, executor=None):
    """Spin ``node`` until SIGINT/SIGTERM or context shutdown, then drain it and return.

    ``executor`` defaults to rclpy's C++ events executor: its cost per callback is about
    half the Python executors', which decides whether the 1 kHz streams fit on two cores
    (measured idle: rig 23 % vs 48 % of a core). Control returns to Python every 0.1 s,
    so a stop request is seen promptly even when no callback runs.
    """
    from rclpy.experimental import EventsExecutor

    executor = executor or EventsExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok() and not _stop_requested.is_set():
            executor.spin_once(timeout_sec=0.1)
        if node.context.ok() and isinstance(node, SuiteNode):
            node.begin_shutdown()
            deadline = time.monotonic() + DRAIN_TIMEOUT
            while node.context.ok() and not node.drained() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
            if not node.drained():
                node.get_logger().warning(f"shutdown: not drained after {DRAIN_TIMEOUT} s; "
                                          "exiting anyway")
            # answers already computed (an action result, a STOP response) go out
            flush = time.monotonic() + 0.1
            while node.context.ok() and time.monotonic() < flush:
                executor.spin_once(timeout_sec=0.02)
    except ExternalShutdownException:
        pass
    finally:
        # rclpy 7.1's Executor.shutdown() means to wait for callbacks in flight but never
        # does (its `if not self._is_shutdown` follows setting it), so a callback of a
        # multi-threaded executor could trigger the guard condition just destroyed
        # ("cannot use Destroyable because destruction was requested"): wait first.
        # The multi-threaded executor's handlers already handed to its thread pool
        # (``_futures``) are what may still run.
        deadline = time.monotonic() + 1.0
        while any(not f.done() for f in getattr(executor, "_futures", ())) \
                and time.monotonic() < deadline:
            time.sleep(0.005)
        executor.shutdown()


def destroy_node(node):
    """``node.destroy_node()``, its action servers and clients first.

    rclpy destroys a node's publishers, clients, timers ... eagerly (ros2/build_cop#248)
    but leaves its waitables to the garbage collector, whose finaliser of an action client
    or server can deadlock with Fast DDS's event thread (seen: ``rcl_action_client_fini``
    waiting in ``DataReaderImpl::stop`` with the GIL held, in a later, unrelated test).
    """
    from rclpy.action import ActionClient, ActionServer

    for waitable in list(node.waitables):
        if isinstance(waitable, (ActionClient, ActionServer)):
            waitable.destroy()
    node.destroy_node()


def run_node(node_class, args=None):
    """The Jazzy main pattern (demo_nodes_py add_two_ints_server.py), with a drained shutdown.

    A :class:`~zvshape_ros.nodes.parameters.ConfigError` at start-up (a parameter out of
    range, an unknown choice, an unreadable rig config) is printed as one line and the
    process exits with status 2.

    The node obeys the ROS environment it is started in (``ROS_DOMAIN_ID``,
    ``ROS_AUTOMATIC_DISCOVERY_RANGE``, ``ROS_STATIC_PEERS``, ``RMW_IMPLEMENTATION``), as
    every ROS node does; confining DDS to loopback is the job of the project's harnesses
    (tests, ``zvshape launch``/``demo``, benchmarks), which set it before starting nodes.
    """
    rosenv.use_service_profile()
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 <pid>`: dump threads
    node, code = None, 0
    try:
        node = node_class()
        node.spin()
    except ConfigError as err:
        print(f"{os.path.basename(sys.argv[0])}: error: {err}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            destroy_node(node)
        rclpy.try_shutdown()
    if code:
        sys.exit(code)
