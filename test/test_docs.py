"""The README's lists against the code that holds the facts: the launch file's arguments."""

import ast
import re

from helpers import REPO

README = (REPO / "README.md").read_text()
LAUNCH_FILE = REPO / "launch" / "rig.launch.py"


def _section(title):
    """The README's ``## title`` section."""
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start:end if end > 0 else None]


def _launch_calls():
    """The launch file's calls, as (function name, call node)."""
    tree = ast.parse(LAUNCH_FILE.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            yield getattr(func, "id", getattr(func, "attr", None)), node


def test_every_launch_argument_has_a_description_and_every_one_used_is_declared():
    """``--show-args`` says "no description given" for an argument declared without one
    (the ``launch`` package is not on PyPI: the file is read, not run)."""
    from zvshape_ros.nodes.launcher import LAUNCH_ARGUMENTS

    declared = [call for name, call in _launch_calls() if name == "DeclareLaunchArgument"]
    assert declared and all("description" in {k.arg for k in call.keywords} for call in declared)
    used = {call.args[1].value for name, call in _launch_calls()
            if name == "_arg" and isinstance(call.args[1], ast.Constant)}
    assert used == set(LAUNCH_ARGUMENTS)
    assert len(LAUNCH_ARGUMENTS) == 7
    for name, (default, text) in LAUNCH_ARGUMENTS.items():
        assert isinstance(default, str) and len(text) > 20, name


def test_the_readme_documents_every_launch_argument_with_its_default():
    from zvshape_ros.nodes.launcher import LAUNCH_ARGUMENTS

    rows = dict(re.findall(r"^\| `(\w+)` \| `([^`]*)` \|", _section("On a machine with ROS 2 "
                                                                      "Jazzy installed"), re.M))
    assert rows == {name: default for name, (default, _) in LAUNCH_ARGUMENTS.items()}
