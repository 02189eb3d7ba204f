"""What the user reads when something is refused: each refusal says once what was given
and what is allowed, and a launcher refuses what a node would stop with before it starts
any node (real node executables and ``zvshape launch`` in processes of their own)."""

import os
import signal
import subprocess
from pathlib import Path

import pytest

from helpers import executable, install_prefix, ros_args, spin_until, wait_for, wait_future
from zvshape_ros import rosenv
from zvshape_ros.rig.config import RIG_NAMES

def _refusal(start_node, node, params):
    """The one error line node ``node`` stops with for ``params`` (and its exit code 2)."""
    proc = start_node(node, *ros_args(params))
    assert wait_for(lambda: not proc.alive(), 60.0), proc.output()
    out = proc.output()
    assert proc.proc.returncode == 2, out
    lines = [line for line in out.splitlines() if "error" in line.lower()]
    assert len(lines) == 1 and "Traceback" not in out, out
    return lines[0]


def _bad_rig(tmp_path):
    path = tmp_path / "rig_heavy.yaml"
    path.write_text("rig:\n  pendulum:\n    mass: -1.0\n")
    return str(path)


@pytest.mark.ros
def test_an_unknown_rig_is_named_once_with_the_rigs_there_are(start_node):
    line = _refusal(start_node, "rig_simulator", {"config": "nosuchrig"})
    share = executable("rig_simulator").parents[2] / "share" / "zvshape_ros" / "config"
    assert line == ("rig_simulator: error: config = 'nosuchrig': must be a YAML file or one "
                    f"of {', '.join(RIG_NAMES)} (no rig_nosuchrig.yaml in {share})"), line


@pytest.mark.ros
def test_a_bad_field_of_a_rig_file_is_named_with_the_file(start_node, tmp_path):
    path = _bad_rig(tmp_path)
    line = _refusal(start_node, "rig_simulator", {"config": path})
    assert line.startswith(f"rig_simulator: error: config = '{path}': rig.pendulum.mass = "), line
    assert line.count("config = ") == 1, line


@pytest.mark.ros
@pytest.mark.parametrize("node, params, says", [
    ("player", {"max_velocity": -1.0}, "max_velocity = -1.0: must be in [0.001, 100] m/s"),
    ("shaper", {"max_velocity": -1.0}, "max_velocity = -1.0: must be in [0.001, 100] m/s"),
    ("player", {"pre_roll": 11.0}, "pre_roll = 11.0: must be in [0, 10] s"),
    ("rig_simulator", {"seed": -1}, "seed = -1: must be in [0, 2147483647]"),
])
def test_a_value_out_of_range_is_refused_with_the_value_and_the_range(start_node, node,
                                                                       params, says):
    assert _refusal(start_node, node, params) == f"{node}: error: {says}"


@pytest.mark.ros
def test_a_value_of_the_wrong_type_names_the_parameter_once(start_node):
    line = _refusal(start_node, "player", {"max_velocity": "fast"})
    assert line.count("max_velocity") == 1 and "'fast'" in line, line


def _zvshape_launch(tmp_path, *args):
    """The installed ``zvshape launch ARGS`` (which, like the nodes, reads the installed
    package): (exit code, stdout, stderr); stopped after 60 s."""
    proc = subprocess.Popen([str(install_prefix() / "bin" / "zvshape"), "launch", "--bag-root",
                             str(tmp_path / "bags"), *args], env=rosenv.child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    return proc.returncode, out, err


@pytest.mark.ros
@pytest.mark.parametrize("case", ["unknown rig", "bad rig file"])
def test_zvshape_launch_refuses_a_rig_the_simulator_would_stop_with_and_starts_nothing(
        start_node, tmp_path, case):
    rig = "bogus" if case == "unknown rig" else _bad_rig(tmp_path)
    node_says = _refusal(start_node, "rig_simulator", {"config": rig}).split(": error: ", 1)[1]
    code, out, err = _zvshape_launch(tmp_path, "--rig", rig)
    assert code == 2, (code, out, err)
    assert err.strip() == f"zvshape launch: error: rig_simulator: {node_says}", err
    assert out == "", out                     # no node started (each would print its start)


def test_launch_arguments_are_checked_by_the_nodes_own_rules():
    """What ``launch/rig.launch.py`` calls before it starts a node (the ``launch``
    package is not on PyPI: the file itself is checked by ``test_docs``)."""
    from zvshape_ros.suite.launcher import check_parameters, launch_flag, launch_port, run_parameters
    from zvshape_ros.nodes.parameters import ConfigError

    with pytest.raises(ConfigError, match=r"^rig_simulator: clock = 'fast': must be one of "
                                          r"'lockstep', 'realtime'$"):
        check_parameters(run_parameters("ideal", "fast"))
    with pytest.raises(ConfigError, match=r"^rig_simulator: config = 'bogus': must be a YAML "
                                          r"file or one of measured, "):
        check_parameters(run_parameters("bogus", "lockstep"))
    with pytest.raises(ConfigError, match=r"^viewer: port = 'abc': must be in \[0, 65535\]$"):
        check_parameters({"viewer": {"port": launch_port("abc")}})
    with pytest.raises(ConfigError, match=r"^respawn = 'maybe': must be true or false$"):
        launch_flag("respawn", "maybe")
    check_parameters(run_parameters("ideal", "realtime", Path("bags")))
    assert launch_flag("view", "True") is True and launch_flag("respawn", "false") is False


@pytest.mark.ros
def test_a_cancel_in_the_pre_roll_says_so_in_words(suite):
    """A time before the move's start is not given as a negative t."""
    suite.start("ideal", player={"pre_roll": 10.0})
    feedback = []
    handle = suite.send(feedback, distance=0.1, duration=0.8)
    assert handle.accepted, "goal rejected"
    assert spin_until(suite.node, lambda: feedback and feedback[-1].status == "pre-roll", 60.0), \
        [fb.status for fb in feedback[-3:]]
    wait_future(suite.node, handle.cancel_goal_async(), 10.0)
    message = wait_future(suite.node, handle.get_result_async(), 60.0).result.message
    assert message.startswith("cancel requested in the pre-roll, "), message
    assert "s before the move's start; the move had not started: nothing moved" in message, message
    assert "t = " not in message, message
