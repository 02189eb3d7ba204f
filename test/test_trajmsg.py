"""The fast trajectory messages (issue 12) are the messages the constructors make."""

import array

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from zvshape_interfaces.srv import PlanMove
from zvshape_ros.nodes import trajmsg


def constructed(t, pos, vel, acc):
    """The oracle: every point through its constructor, as rclpy users write it."""
    msg = JointTrajectory(joint_names=["carriage"])
    for ti, p, v, a in zip(t, pos, vel, acc):
        ns = int(round(ti * 1e9))
        msg.points.append(JointTrajectoryPoint(
            positions=[p], velocities=[v], accelerations=[a],
            time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
    return msg


def samples(n=2501, rate=1000.0):
    t = np.arange(n) / rate
    return t, 0.3 * np.sin(t), np.cos(t) * 1e-3, -np.sin(3 * t)


def test_fast_points_equal_constructed_ones_and_serialise_as_they_do():
    t, pos, vel, acc = samples()
    fast = trajmsg.trajectory_to_msg(t, pos, vel, acc)
    slow = constructed(t, pos, vel, acc)
    assert fast == slow
    assert fast.points[2500].time_from_start.sec == 2
    assert fast.points[2500].time_from_start.nanosec == 500_000_000
    # (serialised bytes may differ in CDR padding, which is not initialised)
    raw = serialize_message(fast)
    assert len(raw) == len(serialize_message(slow))
    assert deserialize_message(raw, JointTrajectory) == slow
    # the fast points behave as ordinary messages afterwards
    fast.points[0].positions = [1.5]
    assert fast.points[0].positions[0] == 1.5 and "positions" in repr(fast.points[0])


def test_plan_arrays_round_trip_and_checks():
    t, pos, vel, acc = samples(11)
    response = PlanMove.Response()
    trajmsg.fill_plan_arrays(response, t, pos, vel, acc)
    assert isinstance(response.positions, array.array)
    back = deserialize_message(serialize_message(response), PlanMove.Response)
    for got, want in zip(trajmsg.arrays_from_plan(back), (t, pos, vel, acc)):
        np.testing.assert_array_equal(got, want)
    response.velocities = response.velocities[:-1]
    with pytest.raises(ValueError, match="equal lengths"):
        trajmsg.arrays_from_plan(response)
    trajmsg.fill_plan_arrays(response, t[::-1], pos, vel, acc)
    with pytest.raises(ValueError, match="time_from_start: must be strictly increasing"):
        trajmsg.arrays_from_plan(response)
    trajmsg.fill_plan_arrays(response, t, pos * np.nan, vel, acc)
    with pytest.raises(ValueError, match="must be finite"):
        trajmsg.arrays_from_plan(response)
    with pytest.raises(ValueError, match="at least 2"):
        trajmsg.arrays_from_plan(PlanMove.Response())
