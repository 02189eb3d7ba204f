"""Issue 11 §2: the shaped move handed to a trajectory controller.

The interpolation (:mod:`zvshape_ros.rig.trajectory_axis`) against polynomials it must
reproduce exactly; the rig simulator as an axis under a JointTrajectoryController and the
player's ``output: joint_trajectory``, end to end, against the streamed path.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from zvshape_ros.errors import InputError
from zvshape_ros.rig.trajectory_axis import JointPath, TrajectoryAxis, spline

RNG = np.random.default_rng(11)


@pytest.mark.parametrize("degree,fields", [(5, "pva"), (3, "pv"), (1, "p")])
def test_spline_reproduces_the_polynomial_of_its_degree(degree, fields):
    # a quintic through (p, v, a) at both ends is the quintic itself; a cubic through
    # (p, v) the cubic; a line through two positions the line (upstream's three cases)
    for _ in range(20):
        c = RNG.normal(size=degree + 1)           # numpy polyval order: highest first
        t0, t1 = sorted(RNG.uniform(-1, 1, 2))
        d = [np.polyder(c, k) if k else c for k in range(3)]

        def state(t):
            return (np.polyval(d[0], t), np.polyval(d[1], t) if "v" in fields else None,
                    np.polyval(d[2], t) if "a" in fields else None)

        for t in np.linspace(t0, t1, 7):
            # the spline is in time since t0: shift the polynomial
            got = spline(t - t0, 0.0, t1 - t0, state(t0), state(t1))
            assert_allclose(got[0], np.polyval(d[0], t), atol=1e-9, rtol=1e-9)
            if degree > 1:
                assert_allclose(got[1], np.polyval(d[1], t), atol=1e-8, rtol=1e-8)


def test_axis_samples_a_trajectory_between_points_and_holds_its_end():
    # points of a smooth path at 10 ms, sampled at 1 ms ticks off the points' grid: the
    # quintic through position, velocity, acceleration is within 1e-9 m of the path
    w = 2 * np.pi * 1.3
    t = np.arange(0, 1.0001, 0.01)
    path = JointPath(5_000_000_000, t, np.sin(w * t), w * np.cos(w * t), -w * w * np.sin(w * t))
    axis = TrajectoryAxis(position=0.0)
    axis.command(path)
    ticks = 5_000_000_000 + 300_000 + np.arange(1000) * 1_000_000   # 0.3 ms off the grid
    got = np.array([axis.sample(int(k))[0] for k in ticks])
    assert_allclose(got, np.sin(w * (ticks - 5_000_000_000) * 1e-9), atol=2e-9)
    assert axis.sample(7_000_000_000) == pytest.approx((np.sin(w), w * np.cos(w), -w * w * np.sin(w)))
    assert not axis.active(7_000_000_000)


def test_axis_before_the_start_goes_from_its_state_to_the_first_point():
    axis = TrajectoryAxis(position=0.2)
    axis.command(JointPath(1_000_000_000, np.array([0.0, 0.5]), np.array([0.2, 0.3]),
                           np.zeros(2), np.zeros(2)))
    assert axis.sample(500_000_000) == (0.2, 0.0, 0.0)        # taken: rest to the same rest
    assert axis.sample(900_000_000)[0] == pytest.approx(0.2)
    assert axis.sample(1_250_000_000)[0] == pytest.approx(0.25)
    # a new trajectory (stamp 0: from the tick that takes it) replaces it, starting from
    # the state the old one had at that tick: the quintic at s = 0.6 of the segment
    axis.command(JointPath(0, np.array([0.1]), np.array([0.0]), np.zeros(1), np.zeros(1)))
    s = 0.6
    assert axis.sample(1_300_000_000)[0] == pytest.approx(0.2 + 0.1 * (10 * s**3 - 15 * s**4 + 6 * s**5))
    assert axis.sample(1_400_000_000) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("kwargs,match", [
    (dict(time=np.array([0.0, 0.0]), position=np.zeros(2)), "time_from_start"),
    (dict(time=np.array([0.0, 1.0]), position=np.array([0.0, np.nan])), "non-finite"),
    (dict(time=np.array([0.0, 1.0]), position=np.zeros(2), velocity=np.zeros(3)), "velocity"),
])
def test_bad_paths_are_refused_naming_the_field(kwargs, match):
    with pytest.raises(InputError, match=match):
        JointPath(0, **kwargs)


def test_axis_on_the_points_grid_gives_the_streamed_samples():
    # ticks on the points' own 1 kHz grid: the controller's spline returns each point as
    # it is, so the controller path equals the streamed one (bench_controller.py: the same
    # residual to 1e-15 rad); off the grid it differs by the interpolation only
    from zvshape_ros import shaping

    d = shaping.design_move("proposed", unshaped="versine", distance=0.16, duration=0.76,
                            modes=[shaping.Mode.from_damped(1.42, 0.15)], rate=1000.0)
    n = len(d.position)
    axis = TrajectoryAxis(0.0)
    axis.command(JointPath(10**9, np.arange(n) / 1000.0, d.position, d.velocity, d.acceleration))
    got = np.array([axis.sample(10**9 + k * 10**6) for k in range(n)])
    assert_allclose(got, np.column_stack([d.position, d.velocity, d.acceleration]), atol=1e-12)


def _known_positions(feedback):
    """The feedback's carriage positions once the player knows one: NaN only in the
    feedback sent while it waits for the rig's first state (a loaded machine)."""
    positions = [fb.carriage_position for fb in feedback]
    known = [p for p in positions if np.isfinite(p)]
    assert known and positions[len(positions) - len(known):] == known, positions
    return known


def _moves(suite, **goal):
    residual = {}
    for method, distance in (("proposed", 0.16), ("unshaped", -0.16)):
        status, result, feedback = suite.execute(method=method, distance=distance, duration=0.76,
                                                 **goal)
        assert result.success, result.message
        residual[method] = result.residual_amplitude
        progress = [fb.progress for fb in feedback]
        assert progress == sorted(progress) and progress[-1] == 1.0, progress
        assert any(0.2 < p < 0.8 for p in progress), progress      # seen moving, not jumped
        positions = _known_positions(feedback)
        assert positions[-1] == pytest.approx(positions[0] + distance, abs=1e-6), positions
    return residual, result


@pytest.mark.ros
def test_rig_as_controller_axis_gives_the_streamed_residual(suite):
    # First the streamed path (lockstep), then the same moves with the player sending each
    # as one JointTrajectory to carriage_controller/joint_trajectory and watching
    # joint_states, as with a ros2_control JointTrajectoryController and its
    # joint_state_broadcaster; the rig simulator plays that axis (quintic interpolation of
    # the 1 kHz points at its own 1 kHz tick, which lies a fraction of a tick off the
    # points' grid). The action still gives progress, the result and the residual.
    suite.start("ideal")
    streamed, _ = _moves(suite, skip_recording=True)   # the bags are not what is compared
    for proc in suite.procs.values():
        proc.stop()
    joints = "['carriage', 'carriage_mirror']"          # a gantry driven on both sides
    suite.start("ideal", clock="realtime",
                rig_simulator={"input": "joint_trajectory", "joint_names": joints},
                player={"output": "joint_trajectory", "joint_names": joints,
                        # a realtime rig on a loaded machine can stall for a second
                        "rig_timeout": 3.0, "evaluator_timeout": 5.0})
    controlled, result = _moves(suite)
    # the bag of a controller-run move: the trajectory sent, the axis's JointState, the
    # gyro, and what the live evaluator reported, reproduced from the bag
    from zvshape_ros import names
    from zvshape_ros.analysis.report import moves_from_run
    from zvshape_ros.bag.run import load_run

    run = load_run(result.bag_path, carriage_topic=names.JOINT_STATES_TOPIC)
    assert {suite.name(names.CONTROLLER_TRAJECTORY_TOPIC), suite.name(names.JOINT_STATES_TOPIC),
            suite.name(names.GYRO_TOPIC)} <= set(run.topics), run.topics
    assert run.custom_data.get("outcome") == "finished", run.custom_data
    assert run.carriage_position[-1] == pytest.approx(
        run.carriage_position[0] - 0.16, abs=1e-6)                      # the unshaped move
    (recorded,) = moves_from_run(run)
    assert recorded.report.evaluation.residual_amplitude == pytest.approx(
        result.residual_amplitude, rel=1e-9)
    # a cancel sends a second trajectory: the shaped stop ramp from a sample ahead of now
    from action_msgs.msg import GoalStatus

    status, result, feedback = suite.execute(method="proposed", distance=0.3, duration=2.0,
                                             cancel_after=0.3)
    assert status == GoalStatus.STATUS_CANCELED, result.message
    assert "carriage brought to rest with a shaped ramp" in result.message
    start, end = _known_positions(feedback)[0], feedback[-1].carriage_position
    assert start < end < start + 0.3, (start, end)      # stopped on the way
    suite.procs["rig_simulator"].stop()
    rig = suite.procs["rig_simulator"].output()
    assert "following trajectories on carriage_controller/joint_trajectory" in rig, rig
    assert "setpoints received 0," in rig, rig         # the trajectories moved it
    assert "refused 0" in rig, rig                     # no jump, the stop splice included
    # the sub-tick phase of the sampling changes the proposed residual between 0.6e-7 and
    # 3.9e-7 rad (bench_controller.py; streamed 1.1e-7) and the unshaped one by 4e-7 rad
    # of 0.365: bounds at 2.5x and 25x that
    assert controlled["proposed"] < 1e-6, (streamed, controlled)
    assert streamed["proposed"] < 1e-6, (streamed, controlled)
    assert controlled["unshaped"] == pytest.approx(streamed["unshaped"], abs=1e-5), \
        (streamed, controlled)
    assert controlled["unshaped"] > 0.3, (streamed, controlled)  # the rig did move


@pytest.mark.ros
@pytest.mark.parametrize("node, params, words", [
    ("rig_simulator", {"input": "joint_trajectory"},
     "input = 'joint_trajectory' needs clock = 'realtime'"),
    ("player", {"output": "trajectory"}, "output = 'trajectory': must be one of 'stream', "
                                         "'joint_trajectory'"),
])
def test_a_contradictory_controller_setting_stops_the_node_in_one_line(start_node, node, params,
                                                                        words):
    from helpers import ros_args, wait_for

    proc = start_node(node, *ros_args(params))
    assert wait_for(lambda: not proc.alive(), 30.0), proc.output()
    out = proc.output()
    assert proc.proc.returncode == 2, out
    assert words in out and "Traceback" not in out, out
