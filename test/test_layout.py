"""The package's floors, read from the source: who may import whom, no cycles, module sizes;
inside ``nodes/``, the shared glue and one subpackage per node, which import each other's
modules only where :data:`CROSS_NODE` lists it.

Every import statement counts, the ones inside functions included (a function-level
import hides a cycle from Python, not from this test).
"""

import ast
import sys
from pathlib import Path

import pytest

from zvshape_ros.errors import InputError

PACKAGE = Path(__file__).resolve().parents[1] / "zvshape_ros"
#: Third-party imports the pure floors may use (the rig reads its YAML configuration).
PURE_FLOORS = {"zvshape_ros.shaping": {"numpy", "scipy"},
               "zvshape_ros.rig": {"numpy", "scipy", "yaml"},
               "zvshape_ros.jobs": {"numpy", "scipy"}}
#: The package's floors a pure floor may use besides itself and the error type: the
#: shaper's design jobs run the shaping library in worker processes without ROS.
PURE_USES = {"zvshape_ros.jobs": ("zvshape_ros.shaping",)}
MAX_LINES = 600
#: The floors, bottom up: a module may import its own floor and the floors below it only.
FLOORS = {"zvshape_ros.errors": 0, "zvshape_ros.names": 0, "zvshape_ros.rosenv": 0,
          "zvshape_ros.shaping": 1, "zvshape_ros.rig": 1, "zvshape_ros.jobs": 1,
          "zvshape_ros.bag": 2, "zvshape_ros.analysis": 3,
          "zvshape_ros.nodes": 4, "zvshape_ros.cli": 5, "zvshape_ros.suite": 5}
#: The ROS glue every node may use: the modules at the top of ``zvshape_ros/nodes/``.
NODE_GLUE = ("common", "parameters", "qos", "realtime", "start", "suite_time", "trajmsg",
             "two_mode")
#: The nodes, each a subpackage of ``zvshape_ros/nodes/`` (the recorder: one module).
NODE_UNITS = ("evaluator", "player", "recorder", "rig", "shaper", "viewer")
#: What one node imports of another, and why; nothing else crosses between nodes. None:
#: what two nodes share is glue (the two-mode glue serves the rig simulator's payload gyro
#: and the evaluator's modal report; a message's stamp is read by common).
CROSS_NODE = set()
#: Floors that run without ROS (a bag is read and analysed on a machine without rclpy).
WITHOUT_ROS = ("zvshape_ros.errors", "zvshape_ros.names", "zvshape_ros.shaping",
               "zvshape_ros.rig", "zvshape_ros.jobs", "zvshape_ros.bag", "zvshape_ros.analysis")


def _modules():
    """{dotted name: (path, is_package)} of every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


MODULES = _modules()


def _imports(name):
    """Absolute names of everything module ``name`` imports (a submodule where one is named)."""
    path, is_package = MODULES[name]
    here = name.split(".") if is_package else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module != "__future__":
            base = node.module or ""
            if node.level:
                base = ".".join(here[:len(here) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                out.add(sub if sub in MODULES else base)
    return out


def _package_edges(name):
    """The package's own modules that ``name`` imports."""
    edges = set()
    for target in _imports(name):
        while target and target not in MODULES:
            target = target.rpartition(".")[0]
        if target and target != name:
            edges.add(target)
    return edges


def test_no_import_cycle_in_the_package():
    graph = {name: _package_edges(name) for name in MODULES}
    done, path = set(), []

    def visit(name):
        if name in path:
            cycle = path[path.index(name):] + [name]
            pytest.fail("import cycle: " + " -> ".join(cycle))
        if name in done:
            return
        path.append(name)
        for target in sorted(graph[name]):
            visit(target)
        path.pop()
        done.add(name)

    for name in sorted(graph):
        visit(name)


@pytest.mark.parametrize("floor", sorted(PURE_FLOORS))
def test_pure_floors_import_numpy_scipy_and_the_error_type_only(floor):
    allowed = PURE_FLOORS[floor] | set(sys.stdlib_module_names)
    uses = ("zvshape_ros.errors", floor) + PURE_USES.get(floor, ())
    wrong = {}
    for name in MODULES:
        if name != floor and not name.startswith(floor + "."):
            continue
        for target in _imports(name):
            if target.split(".")[0] == "zvshape_ros":
                ok = any(target == use or target.startswith(use + ".") for use in uses)
            else:
                ok = target.split(".")[0] in allowed
            if not ok:
                wrong.setdefault(name, []).append(target)
    assert not wrong, wrong


def _floor(name):
    for top, level in FLOORS.items():
        if name == top or name.startswith(top + "."):
            return top, level
    return None, None


def test_every_module_stands_on_a_floor():
    assert {name for name in MODULES if _floor(name)[0] is None} == {"zvshape_ros"}


def test_no_floor_imports_one_above_it():
    wrong = []
    for name in MODULES:
        top, level = _floor(name)
        if top is None:
            continue
        for target in _package_edges(name):
            their, above = _floor(target)
            if their is not None and above > level:
                wrong.append(f"{name} -> {target}")
    assert not wrong, wrong


def _node_part(name):
    """``name``'s part of ``zvshape_ros/nodes/``: a node of :data:`NODE_UNITS`, a glue
    module of :data:`NODE_GLUE`, or None (outside nodes/, or the package itself)."""
    parts = name.split(".")
    return parts[2] if parts[:2] == ["zvshape_ros", "nodes"] and len(parts) > 2 else None


def test_every_module_of_the_nodes_is_glue_or_of_one_node():
    parts = {_node_part(name) for name in MODULES} - {None}
    assert parts == set(NODE_GLUE) | set(NODE_UNITS)
    assert not [unit for unit in NODE_UNITS if unit != "recorder"
                and not MODULES[f"zvshape_ros.nodes.{unit}"][1]]


def test_the_glue_imports_no_node():
    wrong = [f"{name} -> {target}" for name in MODULES if _node_part(name) in NODE_GLUE
             for target in _package_edges(name) if _node_part(target) in NODE_UNITS]
    assert not wrong, wrong


def test_a_node_imports_another_only_where_listed():
    crossing = {(name, target) for name in MODULES if _node_part(name) in NODE_UNITS
                for target in _package_edges(name)
                if _node_part(target) in NODE_UNITS and _node_part(target) != _node_part(name)}
    assert crossing == CROSS_NODE


@pytest.mark.parametrize("unit", [u for u in NODE_UNITS if u != "recorder"])
def test_a_node_package_imports_nothing(unit):
    """``python -m zvshape_ros.nodes.player.stream_proc`` (and the shaper's pool workers)
    import the package first: it must stay free of rclpy and of the node."""
    path = MODULES[f"zvshape_ros.nodes.{unit}"][0]
    tree = ast.parse(path.read_text(), str(path))
    assert not [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]


@pytest.mark.parametrize("floor", WITHOUT_ROS)
def test_the_floors_below_the_nodes_never_import_rclpy(floor):
    users = [name for name in MODULES if (name == floor or name.startswith(floor + "."))
             and any(t.split(".")[0] in ("rclpy", "rosbag2_py") for t in _imports(name))]
    assert not users, users


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_stay_small(name):
    path = MODULES[name][0]
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f"{name} has {lines} lines > {MAX_LINES}: split it along a seam"


def test_one_error_type():
    from zvshape_ros.nodes.parameters import ConfigError

    err = ConfigError("seed = -1: must be in [0, 2147483647]", "seed", -1)
    assert isinstance(err, InputError) and isinstance(err, ValueError)
    assert (str(err), err.field, err.value) == ("seed = -1: must be in [0, 2147483647]", "seed", -1)
    assert not (PACKAGE / "shaping" / "errors.py").exists()
