"""What the nodes share: names, QoS profiles, conversions and the Jazzy ``main`` pattern."""

import faulthandler
import math
import signal
import threading

import numpy as np
import rclpy
import rclpy.signals
from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from zvshape_ros import rosenv

# --- names (all under /zvshape so several rigs can be remapped side by side) ---
PLAN_SERVICE = "/zvshape/plan_move"
EXECUTE_ACTION = "/zvshape/execute_move"
RECORD_SERVICE = "/zvshape/record"
RIG_STATS_TOPIC = "/zvshape/rig/move_stats"
SETPOINT_TOPIC = "/zvshape/setpoint"
TRAJECTORY_IN_TOPIC = "/zvshape/joint_trajectory"
PLANNED_TOPIC = "/zvshape/planned_trajectory"
REQUEST_TOPIC = "/zvshape/request"
EVENT_TOPIC = "/zvshape/move_event"
GYRO_TOPIC = "/zvshape/gyro"
CARRIAGE_TOPIC = "/zvshape/carriage/joint_states"
TRUTH_TOPIC = "/zvshape/rig/pendulum_truth"
THETA_TOPIC = "/zvshape/theta"
REPORT_TOPIC = "/zvshape/report"
JOINT = "carriage"

# --- QoS profiles, named as in ros2/demos talker_qos.py ---
#: 1 kHz streams: reliable with a deep queue, so a busy moment loses no setpoint or gyro sample.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: Polled state (the player's view of the rig): only the newest sample matters.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
#: Per-move messages (request, trajectory, events, reports): reliable and latched.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def float_param(node, name, default, low, high, description, step=0.0):
    """Declare a float parameter with a range and a description; return its value."""
    desc = ParameterDescriptor(description=description, floating_point_range=[
        FloatingPointRange(from_value=float(low), to_value=float(high), step=step)])
    return node.declare_parameter(name, float(default), desc).value


def int_param(node, name, default, low, high, description):
    desc = ParameterDescriptor(description=description, integer_range=[
        IntegerRange(from_value=int(low), to_value=int(high), step=1)])
    return node.declare_parameter(name, int(default), desc).value


def param(node, name, default, description, read_only=False):
    """Declare a parameter without a numeric range (strings, bools, arrays)."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    return node.declare_parameter(name, default, desc).value


def to_time_msg(seconds):
    ns = int(round(seconds * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time_msg(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def trajectory_to_msg(t, position, velocity, acceleration, frame_id=""):
    """Sampled arrays -> ``trajectory_msgs/JointTrajectory`` for the carriage joint."""
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.joint_names = [JOINT]
    points = []
    for ti, p, v, a in zip(np.asarray(t).tolist(), np.asarray(position).tolist(),
                           np.asarray(velocity).tolist(), np.asarray(acceleration).tolist()):
        ns = int(round(ti * 1e9))
        points.append(JointTrajectoryPoint(
            positions=[p], velocities=[v], accelerations=[a],
            time_from_start=DurationMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
    msg.points = points
    return msg


def trajectory_from_msg(msg):
    """``JointTrajectory`` (carriage joint) -> (t, position, velocity, acceleration) arrays.

    Missing velocities/accelerations are derived from the positions (central differences).

    Raises
    ------
    ValueError
        No carriage joint, fewer than two points or non-increasing times.
    """
    if JOINT not in msg.joint_names:
        raise ValueError(f"joint_names = {list(msg.joint_names)!r}: must contain {JOINT!r}")
    j = list(msg.joint_names).index(JOINT)
    if len(msg.points) < 2:
        raise ValueError(f"points: {len(msg.points)} given, at least 2 needed")
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    if np.any(np.diff(t) <= 0):
        raise ValueError("points.time_from_start: must be strictly increasing")
    pos = np.array([p.positions[j] for p in msg.points], dtype=float)
    vel = (np.array([p.velocities[j] for p in msg.points], dtype=float)
           if all(len(p.velocities) > j for p in msg.points) else np.gradient(pos, t))
    acc = (np.array([p.accelerations[j] for p in msg.points], dtype=float)
           if all(len(p.accelerations) > j for p in msg.points) else np.gradient(vel, t))
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))):
        raise ValueError("points: positions/velocities/accelerations must be finite")
    return t, pos, vel, acc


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


def spin(node, executor=None):
    """Spin ``node`` until SIGINT/SIGTERM or context shutdown, then return normally.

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
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown()


def run_node(node_class, args=None):
    """The Jazzy main pattern (demo_nodes_py add_two_ints_server.py), DDS confined first."""
    rosenv.apply()
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 <pid>`: dump threads
    node = None
    try:
        node = node_class()
        node.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
