"""The stack is real: installed layout, generated interfaces, nodes in separate processes."""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from helpers import EXECUTE, PLAN_SRV, executable, install_prefix, spin_until, wait_future
from zvshape_ros import rosenv
from zvshape_ros.names import NODE_NAMES

NODES = ("shaper", "player", "rig_simulator", "evaluator", "recorder")



def test_generated_interfaces_import():
    from zvshape_interfaces.action import ExecuteMove
    from zvshape_interfaces.msg import MoveRequest, ResidualReport, Setpoint
    from zvshape_interfaces.srv import PlanMove, Record

    from zvshape_ros.shaping import METHODS

    assert MoveRequest.METHOD_PROPOSED == "proposed"
    # every method the shaper accepts has its constant, and no constant names another
    constants = {v for k, v in vars(MoveRequest).items() if k.startswith("METHOD_")}
    assert constants == set(METHODS), constants ^ set(METHODS)
    assert MoveRequest.USE_VELOCITY == "velocity"
    assert Record.Request.STOP == 2
    goal = ExecuteMove.Goal()
    assert list(goal.move.mode_frequencies) == []
    assert PlanMove.Response().trajectory.points == []
    assert {"seq", "move_id", "position", "velocity", "acceleration"} <= set(
        Setpoint.get_fields_and_field_types())
    assert "setpoint_stats" in ResidualReport.get_fields_and_field_types()


def test_request_fields_are_the_move_request_messages():
    """The library's REQUEST_FIELDS (the one list; the shaper's is derived from it) name the
    fields of MoveRequest in order, each with the message's default."""
    from zvshape_interfaces.msg import MoveRequest

    from zvshape_ros.nodes.shaper.node import REQUEST_FIELDS as SHAPER_FIELDS, request_fields
    from zvshape_ros.shaping.request import REQUEST_FIELDS

    assert list(MoveRequest.get_fields_and_field_types()) == list(REQUEST_FIELDS)
    assert SHAPER_FIELDS == tuple(REQUEST_FIELDS)
    fields = request_fields(MoveRequest())
    assert list(fields) == list(REQUEST_FIELDS)
    for name, default in REQUEST_FIELDS.items():
        value = fields[name]
        assert (list(value) == list(default) if isinstance(default, tuple) else
                value == default and type(value) is type(default)), name


def test_installed_layout_is_what_ros2_run_and_launch_need():
    prefix = install_prefix()
    marker = prefix / "share/ament_index/resource_index/packages/zvshape_ros"
    assert marker.is_file()
    # the interfaces in the same prefix (the venv) or in one of their own (colcon's isolated install)
    assert any((Path(p) / "share/ament_index/resource_index/packages/zvshape_interfaces").is_file()
               for p in [prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)] if p)
    assert (prefix / "share/zvshape_ros/package.xml").is_file()
    assert (prefix / "share/zvshape_ros/config/zvshape.yaml").is_file()
    assert (prefix / "share/zvshape_ros/config/rig_measured.yaml").is_file()
    assert (prefix / "share/zvshape_ros/launch/rig.launch.py").is_file()
    for name in NODES:
        exe = executable(name)
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    # what `ros2 pkg executables zvshape_ros` lists: the nodes, not the command-line tool,
    # which is in the prefix's bin/ (on PATH)
    listed = {p.name for p in (prefix / "lib" / "zvshape_ros").iterdir()
              if p.is_file() and os.access(p, os.X_OK)}
    assert listed == set(NODES) | {"viewer"}
    cli = prefix / "bin" / "zvshape"
    assert cli.is_file() and not cli.is_symlink() and os.access(cli, os.X_OK), cli
    assert "usage: zvshape" in subprocess.run([str(cli), "--help"], capture_output=True,
                                              text=True, env=rosenv.child_env()).stdout


def test_config_yaml_is_generated_from_the_parameter_table():
    from helpers import REPO
    from zvshape_ros.nodes.parameters import render_yaml

    assert (REPO / "config" / "zvshape.yaml").read_text() == render_yaml(), \
        "regenerate with: python -m zvshape_ros.nodes.parameters > config/zvshape.yaml"


@pytest.mark.ros
@pytest.mark.parametrize("name", NODES)
def test_installed_executable_starts_and_stops_on_sigint(name, start_node, ros_node, ros_domain):
    args = ["--ros-args", "-p", "config:=ideal"] if name == "rig_simulator" else []
    proc = start_node(name, *args)

    def visible():
        return NODE_NAMES[name] in ros_node.get_node_names()

    assert spin_until(ros_node, visible, 30.0), proc.output()
    env = Path(f"/proc/{proc.proc.pid}/environ").read_bytes().split(b"\0")
    assert b"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in env
    assert f"ROS_DOMAIN_ID={ros_domain}".encode() in env
    code = proc.stop()
    assert code == 0, f"exit code {code}\n{proc.output()}"


@pytest.mark.ros
@pytest.mark.parametrize("name", ("shaper", "rig_simulator"))
def test_ctrl_c_while_a_node_is_still_importing_prints_no_traceback(name, start_node):
    """Ctrl-C of a launcher right after it respawned a node reaches the node in its
    imports: it exits as quietly as a running node does."""
    import signal

    from helpers import wait_for

    proc = start_node(name)
    maps = Path(f"/proc/{proc.pid}/maps")

    def importing():   # re-executed by the wheels' bootstrap and loading numpy
        try:
            return "numpy" in maps.read_text()
        except OSError:
            return False

    assert wait_for(importing, 60.0, period=0.002), proc.output()
    os.killpg(proc.pid, signal.SIGINT)
    assert wait_for(lambda: not proc.alive(), 30.0), proc.output()
    out = proc.output()
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out
    assert proc.proc.returncode == 0, out


@pytest.mark.ros
def test_plan_move_request_response_between_processes(start_node, ros_node):
    from zvshape_interfaces.srv import PlanMove

    shaper = start_node("shaper")
    client = ros_node.create_client(PlanMove, PLAN_SRV)
    assert spin_until(ros_node, client.service_is_ready, 30.0), shaper.output()
    request = PlanMove.Request()
    request.move.distance = 0.16
    request.move.duration = 0.76
    request.move.method = "proposed"
    response = wait_future(ros_node, client.call_async(request), 20.0)
    assert response.success, response.message
    points = response.trajectory.points
    assert response.trajectory.joint_names == ["carriage"]
    assert len(points) == 761
    assert points[-1].positions[0] == pytest.approx(0.16, abs=1e-9)
    assert points[-1].velocities[0] == pytest.approx(0.0, abs=1e-9)
    assert points[-1].time_from_start.nanosec == 760_000_000
    assert response.predicted_residual < 1e-6 * response.predicted_peak
    # the samples also come as arrays (issue 12), the same values as the points
    np.testing.assert_array_equal(response.positions, [p.positions[0] for p in points])
    np.testing.assert_array_equal(response.accelerations, [p.accelerations[0] for p in points])
    assert response.time_from_start[-1] == pytest.approx(0.76, abs=1e-12)
    # arrays_only: no message per sample, the same arrays
    request.arrays_only = True
    compact = wait_future(ros_node, client.call_async(request), 20.0)
    assert compact.success and compact.trajectory.points == []
    assert compact.trajectory.joint_names == ["carriage"]
    for name in ("time_from_start", "positions", "velocities", "accelerations"):
        np.testing.assert_array_equal(getattr(compact, name), getattr(response, name))


@pytest.mark.ros
def test_execute_move_goal_feedback_result_between_processes(start_node, ros_node, tmp_path):
    from rclpy.action import ActionClient

    from zvshape_interfaces.action import ExecuteMove
    from zvshape_interfaces.srv import PlanMove

    start_node("shaper")
    start_node("rig_simulator", "--ros-args", "-p", "config:=ideal")
    evaluator = start_node("evaluator")
    start_node("recorder", "--ros-args", "-p", f"bag_root:={tmp_path / 'bags'}")
    player = start_node("player")
    client = ActionClient(ros_node, ExecuteMove, EXECUTE)
    assert spin_until(ros_node, client.server_is_ready, 30.0), player.output()
    plan = ros_node.create_client(PlanMove, PLAN_SRV)
    assert spin_until(ros_node, plan.service_is_ready, 30.0)
    # the rig is up (the player took its hold from it): a goal before that waits rig_wait,
    # which test_sim_clock tests; this one is about the action between processes
    assert spin_until(ros_node, lambda: "hold position" in player.output(), 60.0), player.output()
    feedback = []
    goal = ExecuteMove.Goal()
    goal.move.distance = 0.16
    goal.move.duration = 0.76
    goal.settle_time = 1.0
    handle = wait_future(ros_node, client.send_goal_async(
        goal, feedback_callback=lambda fb: feedback.append(fb.feedback)), 20.0)
    assert handle.accepted
    result = wait_future(ros_node, handle.get_result_async(), 60.0).result
    assert result.success, "\n".join([result.message, player.output(), evaluator.output()])
    assert feedback and feedback[-1].progress == pytest.approx(1.0, abs=0.05)
    stats = result.setpoint_stats
    assert stats.planned == 761 and stats.sent + stats.missed == 761
    assert Path(result.bag_path, "metadata.yaml").is_file()
