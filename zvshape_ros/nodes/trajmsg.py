"""Sampled trajectories <-> messages, fast.

A 2 s move at 1 kHz is 2,001 ``JointTrajectoryPoint`` messages. Building them through
their constructors took about 25 ms on these machines (each ``__init__`` parses keyword
arguments, imports ``Duration`` and makes four ``array.array``); serialising and, in the
client, deserialising them costs as much again, since rclpy converts each point from and
to a Python object. So:

- :func:`trajectory_to_msg` makes the points without their constructors (``__new__`` and
  the generated slots, exactly what the constructor would store: the result compares
  equal to the constructed message, checked in ``test/test_trajmsg.py``);
- ``PlanMove`` also carries the samples as ``float64[]`` arrays, which rclpy copies as
  one block each way; :func:`double_array` and :func:`arrays_from_plan` convert them.
"""

import array

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from zvshape_ros.names import JOINT


def double_array(values):
    """A ``float64[]`` field value from any 1-D sequence: one copy, no Python float each."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


def trajectory_to_msg(t, position, velocity, acceleration, frame_id=""):
    """Sampled arrays -> ``trajectory_msgs/JointTrajectory`` for the carriage joint."""
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.joint_names = [JOINT]
    ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    secs, nsecs = np.divmod(ns, 1_000_000_000)
    new_point, new_duration = JointTrajectoryPoint.__new__, Duration.__new__
    points = []
    append = points.append
    for s, n, p, v, a in zip(secs.tolist(), nsecs.tolist(), np.asarray(position).tolist(),
                             np.asarray(velocity).tolist(), np.asarray(acceleration).tolist()):
        d = new_duration(Duration)
        d._check_fields = False
        d._sec, d._nanosec = s, n
        pt = new_point(JointTrajectoryPoint)
        pt._check_fields = False
        pt._positions = array.array("d", (p,))
        pt._velocities = array.array("d", (v,))
        pt._accelerations = array.array("d", (a,))
        pt._effort = array.array("d")
        pt._time_from_start = d
        append(pt)
    msg.points = points
    return msg


def fill_plan_arrays(response, t, position, velocity, acceleration):
    """Set the ``PlanMove`` response's sample arrays."""
    response.time_from_start = double_array(t)
    response.positions = double_array(position)
    response.velocities = double_array(velocity)
    response.accelerations = double_array(acceleration)


def arrays_from_plan(response):
    """(t, position, velocity, acceleration) numpy arrays of a ``PlanMove`` response.

    Raises
    ------
    ValueError
        Arrays of unequal length, fewer than two samples, times not increasing, or
        values that are not finite.
    """
    arrays = [np.frombuffer(getattr(response, name), dtype=np.float64) if len(getattr(response, name))
              else np.zeros(0) for name in ("time_from_start", "positions", "velocities",
                                            "accelerations")]
    if len({a.size for a in arrays}) != 1:
        raise ValueError("time_from_start, positions, velocities, accelerations: must have "
                         f"equal lengths (got {[a.size for a in arrays]})")
    if arrays[0].size < 2:
        raise ValueError(f"positions: {arrays[0].size} samples given, at least 2 needed")
    if np.any(np.diff(arrays[0]) <= 0):
        raise ValueError("time_from_start: must be strictly increasing")
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ValueError("positions/velocities/accelerations: must be finite")
    return tuple(arrays)
