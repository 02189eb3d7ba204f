"""A small process launcher for the node suite (``ros2 launch`` is not on PyPI).

Each node runs as its own process, in its own session, with the parameters file and
overrides on its ``--ros-args`` command line. Children get ``PR_SET_PDEATHSIG`` so they die
with the launcher even if it is killed with SIGKILL: no orphan processes. A node that
exits can be respawned (``respawn``). On a ROS install ``launch/rig.launch.py`` starts the
same set with the same parameters (:func:`run_parameters`).
"""

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from zvshape_ros import names, rosenv
from zvshape_ros.nodes.start import MODULES as NODE_MODULES
from zvshape_ros.rig.config import RIG_NAMES, config_dirs

NODES = ("shaper", "player", "rig_simulator", "evaluator", "recorder")
#: started only on request (``zvshape launch --view``)
OPTIONAL = ("viewer",)
#: executable -> its node's module (``python -m`` where no executable is installed)
MODULES = {name: NODE_MODULES[name] for name in NODES + OPTIONAL}
#: executable -> node name (the parameter table's key)
NODE_NAMES = {"shaper": names.SHAPER_NODE, "player": names.PLAYER_NODE,
              "rig_simulator": names.RIG_NODE, "evaluator": names.EVALUATOR_NODE,
              "recorder": names.RECORDER_NODE, "viewer": names.VIEWER_NODE}
_PR_SET_PDEATHSIG = 1

#: The arguments of ``launch/rig.launch.py``: name -> (default, description), as
#: ``ros2 launch zvshape_ros rig.launch.py --show-args`` lists them
LAUNCH_ARGUMENTS = {
    "rig": ("measured", "rig the simulator runs: " + ", ".join(RIG_NAMES) + ", or a rig YAML "
            "path"),
    "clock": ("lockstep", "lockstep: the rig steps once per setpoint and owns the suite's "
              "clock (deterministic) | realtime: the rig runs on its own 1 kHz clock"),
    "bag_root": ("bags/runs", "folder that receives one rosbag2 directory per move "
                 "(the recorder's bag_root)"),
    "respawn": ("true", "true: a node that exits is started again after 1 s | false: it "
                "stays down"),
    "namespace": (names.DEFAULT_NAMESPACE.lstrip("/"), "namespace of every node, topic, "
                  "service and the action (crane_a: /crane_a/...; one per rig in a shared "
                  "graph)"),
    "view": ("false", "true: also start the live view (viewer, a Foxglove WebSocket server "
             "on 127.0.0.1:view_port)"),
    "view_port": ("8765", "TCP port of the live view on 127.0.0.1 (0: a free one, printed "
                  "at start)"),
}


def params_file(name="zvshape.yaml"):
    """The suite's parameters file: the repository's ``config/`` or the installed share."""
    for folder in config_dirs():
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(f"{name} not found in " + ", ".join(map(str, config_dirs())))


def node_command(name):
    """How to start node ``name``: the installed ``lib/zvshape_ros/<name>`` if present."""
    exe = Path(sys.prefix) / "lib" / "zvshape_ros" / name
    if exe.is_file() and os.access(exe, os.X_OK):
        return [str(exe)]
    return [sys.executable, "-m", MODULES[name]]


#: The nice value of the nodes that keep a realtime clock's pace (:data:`REALTIME_NODES`):
#: the realtime rig cannot slow down, so on a shared machine its loop, the stream and what
#: reads the 1 kHz topics take the CPU before normal work, as a rig computer's realtime
#: processes do. Needs CAP_SYS_NICE (root); without it they run at the normal priority.
REALTIME_NICE = -10
REALTIME_NODES = ("rig_simulator", "player", "evaluator", "recorder")


def nice_for(name, clock):
    """The nice increment node ``name`` is started with on ``clock``."""
    return REALTIME_NICE if clock == "realtime" and name in REALTIME_NODES else 0


def _die_with_parent():
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def child_setup(nice=0):
    """A ``preexec_fn``: die with the parent, and ``os.nice(nice)`` where permitted."""
    def setup():
        _die_with_parent()
        if nice:
            try:
                os.nice(nice)
            except OSError:
                pass              # not permitted: the normal priority
    return setup


def spawn(cmd, log=None, env=None, nice=0):
    """Start ``cmd`` in a session of its own that dies with this process.

    ``log`` is an open file for its stdout and stderr (default: inherit the terminal).
    ``env`` (default this process's environment) is the child's environment; the wheels'
    bootstrap marker is removed from it, so the child sets its own library paths up.
    ``nice``: the child's nice increment (:func:`nice_for`), where permitted.
    """
    return subprocess.Popen(cmd, env=rosenv.child_env(env), stdout=log,
                            stderr=subprocess.STDOUT if log else None,
                            start_new_session=True, preexec_fn=child_setup(nice))


def stop_processes(procs, timeout=8.0):
    """SIGINT each process group (as Ctrl-C would), then SIGKILL after ``timeout`` [s].

    Returns the exit codes, in the order of ``procs``.
    """
    for proc in procs:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + timeout
    codes = []
    for proc in procs:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)
        codes.append(proc.returncode)
    return codes


def run_parameters(rig="measured", clock="lockstep", bag_root="bags/runs"):
    """Per-node parameter overrides of a simulated rig run: the one place that builds them
    (``zvshape launch``, ``zvshape demo``, ``identify --excite``, the tests and
    ``launch/rig.launch.py`` all call it). Everything else comes from the parameter table
    (:mod:`zvshape_ros.nodes.parameters`); the player's defaults never skip a sample, so
    lockstep runs are deterministic by every launch path.

    On the lockstep clock the rig simulator owns the suite's time (it publishes
    ``/clock``): every other node runs with ``use_sim_time``, so a busy machine slows the
    whole suite down instead of making its waits trip.
    """
    params = {"rig_simulator": {"config": str(rig), "clock": clock},
              "evaluator": {"rig_config": str(rig)},  # a per-mode report on a two-mode rig
              "recorder": {"bag_root": str(bag_root)}}
    if clock == "lockstep":
        for name in NODES + OPTIONAL:
            if name != "rig_simulator":
                params.setdefault(name, {})["use_sim_time"] = True
    return params


def check_parameters(overrides):
    """Refuse, before anything starts, the parameters a node would stop with.

    ``overrides`` maps a node (executable) name to its parameters, as
    :func:`run_parameters` builds them. Each node's own start-up checks decide
    (:func:`zvshape_ros.nodes.parameters.start_refusal`): a launcher that checks first does
    not start the other nodes and then respawn the refusing one forever.

    Raises
    ------
    ConfigError
        ``"<node>: <the node's one line>"``, e.g. ``rig_simulator: clock = 'fast': must
        be one of 'lockstep', 'realtime'``.
    """
    from zvshape_ros.nodes.parameters import ConfigError, start_refusal

    for name, values in overrides.items():
        why = start_refusal(NODE_NAMES[name], values)
        if why:
            raise ConfigError(f"{name}: {why}", name)


def launch_flag(name, text):
    """A true/false launch argument ``name`` given as ``text``.

    Raises
    ------
    ConfigError
        For anything but true/false (also 1/0, yes/no; any case).
    """
    from zvshape_ros.nodes.parameters import ConfigError

    value = str(text).strip().lower()
    if value not in ("true", "false", "1", "0", "yes", "no"):
        raise ConfigError(f"{name} = {text!r}: must be true or false", name, text)
    return value in ("true", "1", "yes")


def launch_port(text):
    """The launch argument ``view_port``: the viewer's parameter ``port`` as a number
    where it is one (the viewer's check names a value that is not)."""
    try:
        return int(text)
    except ValueError:
        return str(text)


class Suite:
    """The node processes of one run.

    Parameters
    ----------
    overrides : dict of str -> dict
        Per node name, parameters given as ``-p name:=value``.
    nodes : iterable of str
        Which nodes to start (default all).
    log_dir : path, optional
        Each node's output goes to ``<log_dir>/<node>.log``; default: inherit the terminal.
    respawn : bool
        Restart a node that exited (as ``ros2 launch``'s ``respawn``), after
        ``respawn_delay`` seconds; see :meth:`watch`.
    namespace : str, optional
        Put every node in this namespace (``-r __ns:=/crane_a``); default: the nodes' own,
        :data:`zvshape_ros.names.DEFAULT_NAMESPACE`.
    """

    def __init__(self, overrides=None, nodes=NODES, log_dir=None, params=None, respawn=False,
                 respawn_delay=1.0, namespace=None):
        self.overrides = overrides or {}
        self.namespace = names.namespace(namespace)
        self.names = tuple(nodes)
        self.log_dir = Path(log_dir) if log_dir else None
        self.params = Path(params) if params else params_file()
        self.respawn = respawn
        self.respawn_delay = respawn_delay
        self.procs = {}
        self._died = {}
        self.respawned = {}

    def command(self, name):
        cmd = node_command(name) + ["--ros-args", "--params-file", str(self.params),
                                    "-r", names.CLOCK_REMAP, "-r", f"__ns:={self.namespace}"]
        for key, value in self.overrides.get(name, {}).items():
            if isinstance(value, bool):
                value = str(value).lower()
            cmd += ["-p", f"{key}:={value}"]
        return cmd

    def start(self, name=None):
        for n in ([name] if name else self.names):
            out = None
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                out = open(self.log_dir / f"{n}.log", "a")
            clock = self.overrides.get("rig_simulator", {}).get("clock", "lockstep")
            self.procs[n] = spawn(self.command(n), out, nice=nice_for(n, clock))
            if out is not None:
                out.close()
        return self

    def dead(self):
        """Names of nodes that exited, with their exit codes."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def watch(self, log=print):
        """Respawn nodes that exited (with ``respawn``); returns the dead ones left.

        Call it periodically. A node that exited is started again ``respawn_delay`` after
        its exit was seen, and says so through ``log``.
        """
        dead = self.dead()
        if not self.respawn:
            return dead
        now = time.monotonic()
        for name, code in dead.items():
            first = self._died.setdefault(name, now)
            if first == now:
                log(f"zvshape: {name} exited with {code}; respawning in {self.respawn_delay:g} s")
            if now - first >= self.respawn_delay:
                del self._died[name]
                self.respawned[name] = self.respawned.get(name, 0) + 1
                self.start(name)
        return {}

    def stop(self, name=None, timeout=8.0):
        """SIGINT (as Ctrl-C would), then SIGKILL after ``timeout``; returns exit codes."""
        names = [name] if name else list(self.procs)
        return dict(zip(names, stop_processes([self.procs[n] for n in names], timeout)))

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False
