"""The README's lists against the code that holds the facts: the interfaces, the nodes in
the graph, the recorded topics, the launch file's arguments; docs/parameters.md against the
parameter table it is generated from."""

import ast
import re
import subprocess
import sys

import pytest

from helpers import REPO, spin_until

README = (REPO / "README.md").read_text()
LAUNCH_FILE = REPO / "launch" / "rig.launch.py"


def _section(title):
    """The README's ``## title`` section."""
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start:end if end > 0 else None]


def test_the_interface_list_names_every_interface_file():
    listed = re.search(r"Interfaces \(`zvshape_interfaces/`\):(.*?);", README, re.S).group(1)
    # the interface package beside the package: inside the checkout, or beside it in a
    # colcon workspace's src/
    interfaces = next(d for d in (REPO / "zvshape_interfaces", REPO.parent / "zvshape_interfaces")
                      if d.is_dir())
    files = {f"{p.parent.name}/{p.stem}" for kind in ("msg", "srv", "action")
             for p in (interfaces / kind).glob(f"*.{kind}")}
    assert files and set(re.findall(r"`(\w+/\w+)`", listed)) == files


def test_the_number_of_topics_in_a_bag_is_the_recorders():
    from zvshape_ros.nodes.recorder import PER_MOVE, STREAMS

    said = re.search(r"each bag holds its own (\d+) topics \(the recorder's (\d+) streams and "
                     r"(\d+)\s+per-move topics", README)
    assert said, "the namespaces section no longer says how many topics a bag holds"
    assert tuple(map(int, said.groups())) == (len(STREAMS) + len(PER_MOVE), len(STREAMS),
                                              len(PER_MOVE))


def test_the_parameter_reference_is_generated_from_the_table():
    from zvshape_ros.nodes.parameters import TABLE, markdown

    text = markdown()
    assert (REPO / "docs" / "parameters.md").read_text() == text, \
        "regenerate with: python -m zvshape_ros.nodes.parameters --markdown > docs/parameters.md"
    for node_name, specs in TABLE.items():
        start = text.index(f"## {node_name}\n")
        rows = re.findall(r"^\| `(\w+)` \|", text[start:text.find("\n## ", start + 1)], re.M)
        assert rows == [p.name for p in specs], node_name


def test_the_module_writes_the_reference_with_markdown_and_the_yaml_without():
    from zvshape_ros import rosenv

    def run(*args):
        return subprocess.run([sys.executable, "-m", "zvshape_ros.nodes.parameters", *args],
                              cwd=REPO, capture_output=True, text=True, check=True,
                              env=rosenv.child_env()).stdout

    assert run("--markdown") == (REPO / "docs" / "parameters.md").read_text()
    assert run() == (REPO / "config" / "zvshape.yaml").read_text()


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


def test_the_node_tables_name_every_helper_node_in_the_source():
    """Each ``helper_node(suffix)`` of a node module is ``<its node name><suffix>``."""
    from zvshape_ros import names
    from zvshape_ros.nodes.launcher import NODE_NAMES

    section = _section("Nodes, topics, services, action")
    expected = {names.PLAYER_STREAM_NODE}
    for exe, node_name in NODE_NAMES.items():
        source = (REPO / "zvshape_ros" / "nodes" / f"{exe}.py").read_text()
        expected |= {node_name + s for s in re.findall(r'helper_node\("(\w+)"\)', source)}
    assert {"zvshape_player_monitor", "zvshape_recorder_writer"} <= expected
    for node_name in expected | set(NODE_NAMES.values()):
        assert f"`{node_name}`" in section, node_name


@pytest.mark.ros
def test_every_node_of_a_running_suite_is_in_the_readme(suite):
    from zvshape_ros import names

    suite.start("ideal")
    section = _section("Nodes, topics, services, action")

    def graph():
        return {n for n, ns in suite.node.get_node_names_and_namespaces()
                if ns == names.DEFAULT_NAMESPACE and not n.startswith("test_client_")}

    # (player_stream is not there: on a lockstep rig's clock the loop is a thread of the player)
    assert spin_until(suite.node, lambda: {"zvshape_player_monitor",
                                           "zvshape_recorder_writer"} <= graph(), 60.0), \
        ", ".join(sorted(graph()))
    missing = sorted(n for n in graph() if f"`{n}`" not in section)
    assert not missing, "nodes in the graph that the README does not name: " + ", ".join(missing)
