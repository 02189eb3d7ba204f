"""ShapeTrajectory and the trajectory filter of the real shaper node (issue 11 §1).

The shaped trajectory that comes back over DDS is checked against the library's own
``shape_path`` of the same input (the node adds no shaping of its own) and, independently,
by replaying it through the mode's linear model with ``scipy.signal.lsim``; bad requests
are refused with the field, and the node goes on serving.
"""

import math

import numpy as np
import pytest

from helpers import ros_args, spin_until, wait_future
from test_shape_filter import residual, unshaped_samples
from zvshape_ros import names
from zvshape_ros.shaping.modes import Mode

pytestmark = pytest.mark.ros

TIMES = [0.0, 0.8, 1.3, 2.4]
POS = [[0.0, 0.0], [0.15, 0.05], [0.2, 0.05], [0.35, -0.02]]


def trajectory(times=TIMES, pos=POS, joints=("carriage", "hoist")):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(joints))
    msg.header.frame_id = "gantry"
    for t, p in zip(times, pos):
        ns = int(round(t * 1e9))
        msg.points.append(JointTrajectoryPoint(
            positions=[float(x) for x in p],
            time_from_start=Duration(sec=ns // 10**9, nanosec=ns % 10**9)))
    return msg


def start_shaper(suite, **params):
    """The shaper alone, as ``suite.start`` starts it, waiting longer for it to serve: on a
    loaded machine its design processes can take over 30 s to import the library."""
    from zvshape_ros.suite.launcher import params_file, run_parameters

    params = {**run_parameters("ideal", "lockstep", suite.bag_root).get("shaper", {}), **params}
    suite.args["shaper"] = ["--ros-args", "--params-file", str(params_file()),
                            *ros_args(params)[1:]]
    suite.launch("shaper")
    suite.wait_serving("shaper", 180.0)


def arrays(msg):
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    return t, np.array([list(p.positions) for p in msg.points])


@pytest.fixture
def shaper(suite):
    from zvshape_interfaces.srv import ShapeTrajectory
    from zvshape_ros.nodes import qos

    start_shaper(suite, shape_joints=["carriage", "hoist"], max_acceleration=200.0)
    client = suite.node.create_client(ShapeTrajectory, names.SHAPE_SERVICE,
                                      qos_profile=qos.SERVICE_QOS)
    assert spin_until(suite.node, client.service_is_ready, 120.0)

    def call(traj=None, **fields):
        request = ShapeTrajectory.Request(trajectory=traj or trajectory())
        for k, v in fields.items():
            setattr(request, k, v)
        return wait_future(suite.node, client.call_async(request), 120.0)
    return call


@pytest.mark.parametrize("method", ["proposed", "zv", "oat"])
def test_the_service_shapes_a_two_joint_trajectory(shaper, method):
    from zvshape_ros.shaping.filter import shape_path
    from zvshape_ros.shaping.request import Limits

    r = shaper(method=method, mode_frequencies=[1.42], damping_ratios=[0.15], sample_rate=500.0)
    assert r.success, r.message
    t, y = arrays(r.trajectory)
    assert r.trajectory.joint_names == ["carriage", "hoist"] and r.trajectory.header.frame_id == "gantry"
    mode = Mode.from_damped(1.42, 0.15)
    want = shape_path(TIMES, POS, method, [mode], 500.0, Limits(max_acceleration=200.0))
    assert r.added_duration == want.added_duration and r.method == method
    assert r.duration == pytest.approx(math.ceil((2.4 + want.added_duration) * 500 - 1e-9) / 500)
    assert np.allclose(t, want.t, atol=1e-9) and np.array_equal(y, want.positions)
    assert y[-1].tolist() == POS[-1]
    for j in range(2):
        unshaped = residual(*unshaped_samples(TIMES, np.array(POS)[:, j]), mode)
        assert residual(t, y[:, j], mode) < 1e-9 * unshaped
    has_acc = method == "proposed"
    assert all(len(p.accelerations) == (2 if has_acc else 0) for p in r.trajectory.points)


@pytest.mark.parametrize("change,field", [
    (lambda tr: tr.points.reverse(), "trajectory.points[1].time_from_start"),
    (lambda tr: tr.points[2].positions.pop(), "trajectory.points[2].positions"),
    (lambda tr: tr.points[1].positions.__setitem__(0, float("inf")),
     "trajectory.points[1].positions[0]"),
    (lambda tr: tr.joint_names.__setitem__(1, "slew"), "trajectory.joint_names[1]"),
    (lambda tr: tr.points[3].positions.__setitem__(0, 2.0), "trajectory.points[*].positions[0]"),
])
def test_bad_trajectories_are_refused_and_the_node_keeps_serving(shaper, change, field):
    bad = trajectory()
    change(bad)
    r = shaper(bad)
    assert not r.success and r.field == field, (r.field, r.message)
    assert "must be" in r.message
    assert shaper().success  # still serving, with its defaults


def test_bad_options_are_refused_with_the_field(shaper):
    for fields, field in (({"method": "proposed_i"}, "method"),
                          ({"mode_frequencies": [1.4, 2.0], "damping_ratios": [0.1]},
                           "damping_ratios"),
                          ({"sample_rate": 10.0}, "sample_rate"),
                          ({"oat_delay": 0.1, "method": "zv"}, "oat_delay")):
        r = shaper(**fields)
        assert not r.success and r.field == field, (fields, r.field, r.message)


def test_the_filter_topic_publishes_the_shaped_trajectory(suite):
    from trajectory_msgs.msg import JointTrajectory

    from zvshape_ros.nodes import qos

    start_shaper(suite, default_method="zvd", sample_rate=250.0, max_acceleration=200.0)
    node = suite.node
    got = []
    node.create_subscription(JointTrajectory, names.SHAPE_OUT_TOPIC, got.append, qos.COMMAND_QOS)
    pub = node.create_publisher(JointTrajectory, names.SHAPE_IN_TOPIC, qos.COMMAND_QOS)
    assert spin_until(node, lambda: pub.get_subscription_count() > 0 and
                      node.count_publishers(names.SHAPE_OUT_TOPIC) > 0, 120.0)
    bad = trajectory(joints=("carriage", "hoist"))  # hoist is not a joint of this shaper
    pub.publish(bad)
    good = trajectory(pos=[[p[0]] for p in POS], joints=("carriage",))
    pub.publish(good)
    assert spin_until(node, lambda: got, 120.0)
    spin_until(node, lambda: len(got) > 1, 2.0)
    assert len(got) == 1  # the refused one published nothing
    t, y = arrays(got[0])
    mode = Mode.from_damped(1.42, 0.15)
    assert got[0].joint_names == ["carriage"] and y[-1, 0] == POS[-1][0]
    assert np.allclose(np.diff(t), 1 / 250.0, atol=1e-9)
    assert t[-1] == pytest.approx(math.ceil((2.4 + 1 / mode.fd) * 250 - 1e-9) / 250)
    unshaped = residual(*unshaped_samples(TIMES, np.array(POS)[:, 0]), mode)
    assert residual(t, y[:, 0], mode) < 1e-9 * unshaped
    assert "not shaped" in suite.procs["shaper"].output()
