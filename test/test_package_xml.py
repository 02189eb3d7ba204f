"""package.xml declares what the code imports (issue 11 §4b), read from the source.

Every third-party import of the package's code (zvshape_ros/, launch/) must be an
exec_depend (or depend), every one of its tests' (test/) a test_depend too at least;
the ROS key of a PyPI module is its rosdep name (``MODULE_KEYS``).  A full colcon build
and test of both packages in a scratch workspace is test_colcon.py's.
"""

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
#: Python module -> its key in package.xml (rosdep's name for it); ROS packages are their own.
MODULE_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy",
               "matplotlib": "python3-matplotlib", "yaml": "python3-yaml",
               "rosbags": "python3-rosbags", "mcap": "python3-mcap",
               "mcap_ros2": "python3-mcap-ros2-support", "pytest": "python3-pytest",
               "setuptools": "python3-setuptools", "websockets": "python3-websockets",
               "foxglove": "python3-foxglove-sdk-pip"}
#: Modules of the repository itself (the package, the test modules and helpers the tests import).
OWN = {"zvshape_ros"} | {p.stem for p in (REPO / "test").glob("*.py")}


def imports(*folders):
    """Top-level names of every absolute import under ``folders`` (function-level ones too)."""
    out = {}
    for folder in folders:
        for path in sorted((REPO / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module] if isinstance(node, ast.ImportFrom) and not node.level
                         and node.module else [])
                for name in names:
                    out.setdefault(name.split(".")[0], str(path.relative_to(REPO)))
    tests = {p.stem for p in (REPO / "test").glob("test_*.py")}
    return {m: where for m, where in out.items()
            if m not in sys.stdlib_module_names and m not in OWN and m not in tests}


def declared(*tags):
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for tag in tags for e in root.iter(tag)}


def test_every_import_of_the_code_is_an_exec_dependency():
    have = declared("depend", "exec_depend")
    missing = {m: w for m, w in imports("zvshape_ros", "launch").items()
               if MODULE_KEYS.get(m, m) not in have}
    assert not missing, f"not in package.xml as exec_depend: {missing}"


def test_every_import_of_the_tests_is_declared():
    have = declared("depend", "exec_depend", "test_depend")
    missing = {m: w for m, w in imports("test").items() if MODULE_KEYS.get(m, m) not in have}
    assert not missing, f"not in package.xml as test_depend: {missing}"


def test_setup_py_imports_are_build_dependencies():
    have = declared("build_depend", "buildtool_depend", "depend")
    tree = ast.parse((REPO / "setup.py").read_text())
    mods = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert {MODULE_KEYS.get(m, m) for m in mods - set(sys.stdlib_module_names)} <= have


@pytest.mark.parametrize("pkg", ["zvshape_ros", "zvshape_interfaces"])
def test_package_xml_is_valid_for_catkin_pkg(pkg):
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    # the interfaces live inside the repository, or beside it in a colcon workspace's src/
    path = REPO / "package.xml" if pkg == "zvshape_ros" else next(
        p for p in (REPO / pkg / "package.xml", REPO.parent / pkg / "package.xml") if p.is_file())
    package = catkin_pkg.parse_package(str(path))
    package.validate()
    assert package.name == pkg
