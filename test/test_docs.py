"""The README and the pages of docs/ against the code that holds the facts: the
interfaces, the nodes in the graph, the recorded topics, the launch file's arguments, the
parameter table (docs/parameters.md is generated from it); and the README's shape: short,
the two commands, links that resolve. No test here starts a ROS node but the one marked
``ros``."""

import ast
import re
import subprocess
import sys
import unicodedata

import pytest

from helpers import REPO, spin_until

README = (REPO / "README.md").read_text()
DOCS = REPO / "docs"
LAUNCH_FILE = REPO / "launch" / "rig.launch.py"
#: The README is read in five minutes: what it is, the two commands, the graph, the node
#: tables, the layout, where to go next. The rest is in docs/.
README_MAX_LINES = 150
#: Words that tell history, which belongs in the commit log ("issue 13", "as before").
HISTORY = re.compile(r"\bissues? \d+|\bas before\b|\(was [^)]*\)", re.I)


def _page(name):
    return (DOCS / name).read_text()


def _section(title, text=README):
    """The ``## title`` section of ``text`` (the README by default)."""
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def _pages():
    """The README and every page of docs/, as (path, text)."""
    return [(REPO / "README.md", README)] + [(p, p.read_text()) for p in sorted(DOCS.glob("*.md"))]


def _links(text):
    """The targets of the markdown links in ``text``, code blocks and spans left out."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    return re.findall(r"\]\(([^)\s]+)\)", text)


def _anchor(heading):
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces as '-'."""
    text = re.sub(r"[`*]", "", heading.strip().lower())
    text = "".join(c for c in text if c in "-_ " or unicodedata.category(c)[0] in "LN")
    return text.replace(" ", "-")


def _anchors(text):
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return {_anchor(h) for h in re.findall(r"^#+ (.+)$", text, re.M)}


def test_the_readme_is_short_and_gives_the_two_commands():
    lines = README.count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines: move the detail to docs/"
    commands = re.search(r"```sh\n(.*?)```", _section("The two commands"), re.S).group(1)
    assert [line.split()[:2] for line in commands.splitlines()] == [["make", "demo"],
                                                                     ["make", "test"]]


def test_the_readme_links_every_page_of_docs():
    linked = {target.partition("#")[0] for target in _links(README)}
    pages = {f"docs/{p.name}" for p in DOCS.glob("*.md")}
    assert len(pages) >= 7 and pages <= linked, sorted(pages - linked)


@pytest.mark.parametrize("path, text", [pytest.param(p, t, id=p.name) for p, t in _pages()])
def test_every_relative_link_resolves_to_a_file_and_heading(path, text):
    bad = []
    for target in _links(text):
        if re.match(r"[a-z]+:", target):          # https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.is_file():
            bad.append(f"{target}: no file {dest}")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest.read_text()):
            bad.append(f"{target}: no heading #{anchor} in {dest.name}")
    assert not bad, f"{path.name}: " + "; ".join(bad)


@pytest.mark.parametrize("path, text", [pytest.param(p, t, id=p.name) for p, t in _pages()])
def test_the_docs_tell_no_history(path, text):
    found = [m.group(0) for m in HISTORY.finditer(text)]
    assert not found, f"{path.name}: {found} (history belongs in the commit log)"


def test_the_parameter_reference_is_generated_from_the_table():
    from zvshape_ros.nodes.parameters import TABLE, markdown

    text = markdown()
    assert _page("parameters.md") == text, \
        "regenerate with: python -m zvshape_ros.nodes.parameters --markdown > docs/parameters.md"
    for node_name, specs in TABLE.items():
        rows = re.findall(r"^\| `(\w+)` \|", _section(node_name, text), re.M)
        assert rows == [p.name for p in specs], node_name


def test_the_module_writes_the_reference_with_markdown_and_the_yaml_without():
    from zvshape_ros import rosenv

    def run(*args):
        return subprocess.run([sys.executable, "-m", "zvshape_ros.nodes.parameters", *args],
                              cwd=REPO, capture_output=True, text=True, check=True,
                              env=rosenv.child_env()).stdout

    assert run("--markdown") == _page("parameters.md")
    assert run() == (REPO / "config" / "zvshape.yaml").read_text()


def test_the_interface_list_names_every_interface_file():
    listed = re.search(r"Interfaces \(`zvshape_interfaces/`\):(.*?);", _page("architecture.md"),
                       re.S).group(1)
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
                     r"(\d+)\s+per-move topics", _section("Namespaces", _page("deploying.md")))
    assert said, "docs/deploying.md's Namespaces no longer says how many topics a bag holds"
    assert tuple(map(int, said.groups())) == (len(STREAMS) + len(PER_MOVE), len(STREAMS),
                                              len(PER_MOVE))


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
    from zvshape_ros.suite.launcher import LAUNCH_ARGUMENTS

    declared = [call for name, call in _launch_calls() if name == "DeclareLaunchArgument"]
    assert declared and all("description" in {k.arg for k in call.keywords} for call in declared)
    used = {call.args[1].value for name, call in _launch_calls()
            if name == "_arg" and isinstance(call.args[1], ast.Constant)}
    assert used == set(LAUNCH_ARGUMENTS)
    assert len(LAUNCH_ARGUMENTS) == 7
    for name, (default, text) in LAUNCH_ARGUMENTS.items():
        assert isinstance(default, str) and len(text) > 20, name


def test_the_deploying_page_documents_every_launch_argument_with_its_default():
    from zvshape_ros.suite.launcher import LAUNCH_ARGUMENTS

    rows = dict(re.findall(r"^\| `(\w+)` \| `([^`]*)` \|", _section("Launch", _page("deploying.md")),
                           re.M))
    assert rows == {name: default for name, (default, _) in LAUNCH_ARGUMENTS.items()}


@pytest.mark.parametrize("page", ["README.md", "docs/architecture.md"])
def test_the_node_tables_name_every_helper_node_in_the_source(page):
    """Each ``helper_node(suffix)`` of a node module is ``<its node name><suffix>``; the
    README's tables and the architecture's name them all."""
    from zvshape_ros import names
    from zvshape_ros.suite.launcher import MODULES, NODE_NAMES

    text = (REPO / page).read_text()
    section = _section("Nodes, topics, services, action") if page == "README.md" else \
        _section("The nodes", text)
    expected = {names.PLAYER_STREAM_NODE}
    for exe, node_name in NODE_NAMES.items():
        source = (REPO / (MODULES[exe].replace(".", "/") + ".py")).read_text()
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
