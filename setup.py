import os
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install_scripts import install_scripts

package_name = "zvshape_ros"
#: The command-line tool: installed in the prefix's bin/ (on PATH, `.venv/bin/zvshape`), not
#: among the node executables in lib/zvshape_ros (setup.cfg), which `ros2 run` and
#: `ros2 pkg executables` list.
CLI = "zvshape"


class InstallScripts(install_scripts):
    """The entry points in lib/zvshape_ros (setup.cfg's install_scripts), the CLI in bin/."""

    def write_script(self, script_name, contents, mode="t", *ignored):
        if script_name != CLI:
            return super().write_script(script_name, contents, mode, *ignored)
        node_dir = self.install_dir
        self.install_dir = os.path.join(self.get_finalized_command("install").install_base, "bin")
        try:
            return super().write_script(script_name, contents, mode, *ignored)
        finally:
            self.install_dir = node_dir

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, package_name + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml") + glob("config/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    # colcon test runs pytest for a package that declares it as a test dependency
    extras_require={"test": ["pytest", "pytest-timeout"]},
    zip_safe=True,
    maintainer="zvshape_ros maintainers",
    maintainer_email="maintainers@zvshape-ros.org",
    description="Time-domain zero-vibration command generation for carriage-pendulum rigs",
    license="Apache-2.0",
    python_requires=">=3.10",
    cmdclass={"install_scripts": InstallScripts},
    entry_points={
        "console_scripts": [
            f"{CLI} = zvshape_ros.cli:main",
            # each node's module is imported once Ctrl-C ends it quietly (nodes/start.py)
            *(f"{node} = zvshape_ros.nodes.start:{node}" for node in
              ("shaper", "player", "rig_simulator", "evaluator", "recorder", "viewer")),
        ],
    },
)
