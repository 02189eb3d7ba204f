"""Entry points of the node executables (``setup.py``): each imports its node module only
after SIGINT ends the process quietly.

A node is interrupted while it is still starting more often than one would think: its
imports (rclpy, numpy, scipy) take a second or more on a busy machine, and Ctrl-C of
``ros2 launch`` or ``zvshape launch`` right after a node was respawned lands there. Python's
default handler then prints a KeyboardInterrupt traceback from deep inside some import.
Until :func:`zvshape_ros.nodes.common.run_node` installs the node's own handlers (a
drained shutdown), SIGINT exits with status 0, as a node stopped by Ctrl-C does.
"""

import importlib
import signal
import sys

#: executable -> the module of its node, whose ``main()`` runs it (``python -m`` too)
MODULES = {"shaper": "zvshape_ros.nodes.shaper.node",
           "player": "zvshape_ros.nodes.player.node",
           "rig_simulator": "zvshape_ros.nodes.rig.node",
           "evaluator": "zvshape_ros.nodes.evaluator.node",
           "recorder": "zvshape_ros.nodes.recorder",
           "viewer": "zvshape_ros.nodes.viewer.node"}


def _exit_quietly(signum, frame):
    sys.exit(0)


def _run(name):
    signal.signal(signal.SIGINT, _exit_quietly)
    return importlib.import_module(MODULES[name]).main()


def shaper():
    return _run("shaper")


def player():
    return _run("player")


def rig_simulator():
    return _run("rig_simulator")


def evaluator():
    return _run("evaluator")


def recorder():
    return _run("recorder")


def viewer():
    return _run("viewer")
