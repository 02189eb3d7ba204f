"""Every node parameter of the suite, defined once: default, range, unit, and whether it
applies at run time.

Each parameter is either *dynamic* -- it applies from the next request, move or
recording on, after the node's on-set callback has validated it (a bad value is refused
with the range) -- or *read-only*, so rclpy refuses to change it after start-up.
``config/zvshape.yaml`` is generated from this table (``python -m
zvshape_ros.nodes.parameters > config/zvshape.yaml``; a test checks it is current).

A value out of range or not among the choices at start-up (from a params file or ``-p``)
stops the node with a one-line :class:`ConfigError`, not a traceback.
"""

from __future__ import annotations

import dataclasses
import math

from zvshape_ros import names
from zvshape_ros.errors import InputError
from zvshape_ros.shaping.modes import MEASURED_MODE


class ConfigError(InputError):
    """A node cannot start with its parameters; the message is one line for the user.

    A kind of :class:`~zvshape_ros.errors.InputError`, so whatever catches refused input
    catches it too, but built from a finished sentence (a parameter check's, rclpy's or a
    rig configuration's refusal), which is its message as written.

    Parameters
    ----------
    message : str
        The one line the user sees.
    field : str, optional
        The parameter, where one is to blame.
    value : object, optional
        Its value.

    Examples
    --------
    >>> err = ConfigError("seed = -1: must be in [0, 2147483647]", field="seed", value=-1)
    >>> str(err), err.field, isinstance(err, InputError)
    ('seed = -1: must be in [0, 2147483647]', 'seed', True)
    """

    def __init__(self, message, field=None, value=None):
        ValueError.__init__(self, message)  # not InputError's: the sentence is already made
        self.field, self.value, self.limit, self.detail = field, value, "", ""


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter: ``low``/``high`` for numbers, ``choices`` for strings."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    dynamic: bool = True
    unit: str = ""

    def limit(self):
        """The allowed values in words, e.g. ``"in [0, 60] s"``."""
        if self.choices:
            return "one of " + ", ".join(map(repr, self.choices))
        if self.low is not None:
            fmt = (lambda x: f"{int(x):d}") if isinstance(self.default, int) else (lambda x: f"{x:g}")
            return f"in [{fmt(self.low)}, {fmt(self.high)}]" + (f" {self.unit}" if self.unit else "")
        return ""

    def check(self, value):
        """Why ``value`` is not allowed (a sentence), or "" if it is."""
        if self.choices and value not in self.choices:
            return f"{self.name} = {value!r}: must be {self.limit()}"
        if self.low is not None:
            values = value if isinstance(value, (list, tuple)) else [value]
            for v in values:
                if not (isinstance(v, (int, float)) and math.isfinite(v) and self.low <= v <= self.high):
                    return f"{self.name} = {value!r}: must be {self.limit()}"
        return ""


def _methods():
    from zvshape_ros.shaping import METHODS
    return tuple(METHODS)


def _unshaped():
    from zvshape_ros.shaping import UNSHAPED
    return tuple(UNSHAPED)


def _uses():
    from zvshape_ros.shaping import USES
    return tuple(USES)


SHAPER = (
    Param("mode_frequencies", [MEASURED_MODE.fd], "damped frequencies f_d of the modes to cancel (Sec. 5: "
          "measured)", 0.01, 1000.0, unit="Hz"),
    Param("damping_ratios", [MEASURED_MODE.zeta], "damping ratio of each mode, as many as mode_frequencies",
          0.0, 0.99),
    Param("default_method", "proposed", "method of requests that leave it empty",
          choices=_methods()),
    Param("default_unshaped", "versine", "unshaped function of requests that leave it empty",
          choices=_unshaped()),
    Param("default_use", "velocity", "what the shape drives, for requests that leave it empty",
          choices=_uses()),
    Param("sample_rate", 1000.0, "trajectory sample rate of requests that give 0", 50.0, 10000.0,
          unit="Hz"),
    Param("stroke_min", -0.05, "lowest carriage position", -100.0, 100.0, unit="m"),
    Param("stroke_max", 0.60, "highest carriage position", -100.0, 100.0, unit="m"),
    Param("max_velocity", 1.5, "peak carriage velocity allowed", 0.001, 100.0, unit="m/s"),
    Param("max_acceleration", 20.0, "peak carriage acceleration allowed (a velocity jump counts "
          "as jump x sample rate)", 0.001, 1000.0, unit="m/s^2"),
    Param("max_duration", 30.0, "longest move accepted (given or derived)", 0.01, 3600.0,
          unit="s"),
    Param("max_sample_rate", 10000.0, "highest sample rate a request may ask for", 50.0,
          100000.0, unit="Hz"),
    Param("max_samples", 30001, "most samples in one trajectory (building and sending a "
          "message costs about 20 us a sample in rclpy)", 2, 10_000_001),
    Param("max_modes", 4, "most modes in one request", 1, 16),
    Param("design_timeout", 1.5, "a design still running after this is stopped and refused",
          0.05, 60.0, unit="s"),
    Param("max_pending", 256, "requests accepted at once; beyond, the answer is 'busy'", 1,
          100000),
    Param("design_workers", 2, "design processes (a design that runs over its time is killed "
          "with its process)", 1, 16, dynamic=False),
    # the joints ShapeTrajectory and the trajectory filter accept
    Param("shape_joints", ["carriage"], "joint names a trajectory to shape may name (each is "
          "held to the stroke, velocity and acceleration limits above)"),
)

def _shaper_default(name):
    return next(p.default for p in SHAPER if p.name == name)


PLAYER = (
    Param("rate", 1000.0, "setpoint rate", 50.0, 10000.0, dynamic=False, unit="Hz"),
    Param("max_velocity", _shaper_default("max_velocity"), "the axis' speed limit between two "
          "setpoints: a retaken hold is a ramp within it and max_acceleration, and a setpoint "
          "further from the one before than it allows is clamped (default: the shaper's)",
          0.001, 100.0, dynamic=False, unit="m/s"),
    Param("max_acceleration", _shaper_default("max_acceleration"), "the axis' acceleration "
          "limit for a ramp to a retaken hold (default: the shaper's)", 0.001, 1000.0,
          dynamic=False, unit="m/s^2"),
    Param("settle_time", 3.0, "observation after t_f when the goal gives 0", 0.0, 60.0, unit="s"),
    Param("pre_roll", 0.6, "rest streamed before a move (the evaluator's bias window)", 0.0, 10.0,
          unit="s"),
    Param("rest_amplitude_deg", 0.5, "the pendulum is at rest when its swing amplitude is below "
          "this: sqrt(2) x the standard deviation of the rate theta' in the evaluator's angle "
          "stream over the last period of the plan's lowest mode, divided by that mode's "
          "angular frequency w0 (above the simulated gyros' noise: 0.12 deg on the paper's "
          "pendulum, 0.24 deg on the two-mode crane)", 0.001, 90.0, unit="deg"),
    Param("rest_wait", 10.0, "before a move's pre-roll the player waits up to this long for the "
          "pendulum to be at rest (rest_amplitude_deg); then it does what swinging_start says",
          0.0, 600.0, unit="s"),
    Param("swinging_start", "start", "a pendulum still swinging after rest_wait: start (the move "
          "starts and its result says so: the residual includes that swing) | refuse (the goal "
          "is aborted, nothing moved)", choices=("start", "refuse")),
    Param("rig_timeout", 0.5, "no carriage state for this long means the rig is gone", 0.05,
          10.0, unit="s"),
    Param("rig_wait", 5.0, "a goal waits this long for a rig that is not publishing, or whose "
          "position does not agree with the hold yet", 0.0, 60.0, unit="s"),
    Param("evaluator_timeout", 1.0, "no angle for this long means the evaluator is gone", 0.05,
          10.0, unit="s"),
    Param("recorder_timeout", 1.0, "no recorder status for this long while recording means the "
          "recorder is gone", 0.05, 10.0, unit="s"),
    Param("stop_time", 0.0, "duration of the ZV-shaped stop ramp (cancel, lost rig, shutdown); "
          "0 = 1/(2 f_d) + 0.2 s", 0.0, 10.0, unit="s"),
    Param("service_wait", 10.0, "a goal waits this long for the shaper and recorder services "
          "to be there (a restarted node is back in a few seconds)", 0.0, 120.0, unit="s"),
    Param("service_timeout", 5.0, "wait for a shaper/recorder answer (each call is made once "
          "more if it is not answered: PlanMove is idempotent, Record is by move id)", 0.1,
          60.0, unit="s"),
    Param("late_threshold", 0.0005, "a setpoint later than this after its deadline is late",
          0.0, 0.1, unit="s"),
    Param("max_catch_up", 10.0, "beyond this lateness ticks are skipped and counted missed; the "
          "default never skips (lockstep rigs need every sample)", 0.001, 3600.0, unit="s"),
    Param("sync_tolerance", 0.001, "largest difference between the held setpoint and the "
          "measured carriage position at rest; beyond it the player takes the measured position "
          "as its hold", 1e-6, 1.0, unit="m"),
    Param("realtime_priority", 0, "SCHED_FIFO priority of the setpoint loop thread; 0 = normal "
          "scheduling (needs root or CAP_SYS_NICE)", 0, 99, dynamic=False),
    Param("output", "stream", "stream: setpoints at `rate` on the setpoint topic | "
          "joint_trajectory: each move as one trajectory_msgs/JointTrajectory on "
          "trajectory_topic, for a ros2_control JointTrajectoryController, observed through "
          "JointState on joint_state_topic", choices=("stream", "joint_trajectory"),
          dynamic=False),
    Param("trajectory_topic", names.CONTROLLER_TRAJECTORY_TOPIC, "output joint_trajectory: the "
          "controller's command topic (<controller>/joint_trajectory)", dynamic=False),
    Param("joint_state_topic", names.JOINT_STATES_TOPIC, "output joint_trajectory: the "
          "sensor_msgs/JointState the joint_state_broadcaster publishes", dynamic=False),
    Param("joint_names", [names.JOINT], "output joint_trajectory: the joints the shaped carriage "
          "path is sent to (all of them get it: e.g. the two drives of a gantry); the first is "
          "the one observed in joint_state_topic", dynamic=False),
    Param("trajectory_rate", 1000.0, "output joint_trajectory: points per second in the message "
          "(the controller interpolates between them with its quintic spline)", 1.0, 10000.0,
          dynamic=False, unit="Hz"),
    Param("lockstep_window", 0.02, "on use_sim_time (a lockstep rig's /clock): the stream runs "
          "at most this far ahead of the clock, so a slow simulation slows the stream down "
          "instead of losing setpoints", 0.001, 1.0, dynamic=False, unit="s"),
    Param("stream_process", True, "true: the setpoint loop runs in a process of its own (node "
          "player_stream) that holds only the publisher, so no other thread of the player "
          "delays it (the GIL); false: a thread of the player (so is it with use_sim_time: the "
          "stamps then follow the node clock)", dynamic=False),
)

RIG = (
    Param("config", "measured", "rig config: measured | table4 | ideal | measured_ff | "
          "ideal_nonlinear | double_pendulum | double_pendulum_ideal, or a YAML path",
          dynamic=False),
    Param("clock", "lockstep", "lockstep (one step per setpoint, deterministic) | realtime (own "
          "1 kHz clock)", choices=("lockstep", "realtime"), dynamic=False),
    Param("seed", 0, "noise seed; the noise restarts from it at each move's pre-roll, so the same "
          "lockstep move gives the same gyro record", 0, 2**31 - 1),
    Param("fresh_noise", False, "true: mix the move id into the seed (new noise every move)"),
    Param("start_position", 0.0, "carriage position at start-up", -100.0, 100.0, dynamic=False,
          unit="m"),
    Param("realtime_delay", 0.05, "realtime clock: setpoint seq is applied this long after the "
          "earliest a setpoint of the stream arrived relative to its seq (the transport's latency "
          "budget; the two hosts' clocks may differ)", 0.0, 1.0, dynamic=False, unit="s"),
    Param("link_timeout", 0.05, "realtime clock: setpoints silent this long in the middle of a "
          "move trip the watchdog, which brings the carriage to rest itself with a ZV-shaped stop "
          "and takes setpoints again from the next move on", 0.002, 10.0, dynamic=False, unit="s"),
    Param("max_setpoint_step", 0.005, "a setpoint further than this per tick from the one before "
          "is refused and the rig holds (a restarted player or rig never jumps the carriage)",
          1e-6, 10.0, unit="m"),
    Param("hold_wait", 5.0, "lockstep clock: while the player only holds, the rig waits this "
          "long (wall clock) for the stream's next setpoint while the stream's publisher is in "
          "the graph, then runs free", 0.0, 60.0, dynamic=False, unit="s"),
    Param("move_wait", 10.0, "lockstep clock: during a move the rig waits this long (wall clock) "
          "for the next setpoint while the stream's publisher is in the graph: a starved player "
          "slows the simulation down instead of losing samples", 0.0, 600.0, dynamic=False,
          unit="s"),
    Param("publish_truth", False, f"publish the true pendulum angle on {names.TRUTH_TOPIC}"),
    Param("input", "setpoint", "setpoint: the player's setpoint stream | joint_trajectory: act "
          "as an axis under a JointTrajectoryController (trajectories on trajectory_topic, "
          "interpolated at each tick, JointState on joint_state_topic; needs clock realtime)",
          choices=("setpoint", "joint_trajectory"), dynamic=False),
    Param("trajectory_topic", names.CONTROLLER_TRAJECTORY_TOPIC, "input joint_trajectory: the "
          "command topic", dynamic=False),
    Param("joint_state_topic", names.JOINT_STATES_TOPIC, "input joint_trajectory: where the "
          "carriage state is published as a joint_state_broadcaster would", dynamic=False),
    Param("joint_names", [names.JOINT], "input joint_trajectory: the joint names; the first is "
          "the carriage, all get its state in joint_state_topic", dynamic=False),
)

EVALUATOR = (
    Param("rest_window", 0.5, "gyro bias averaged over this rest before the move", 0.01, 10.0,
          unit="s"),
    Param("residual_window", 3.0, "residual evaluated over this after t_f (capped by the move's "
          "settle time)", 0.1, 60.0, unit="s"),
    Param("settling_threshold_deg", 0.5, "settled below this |theta|", 0.0, 90.0, unit="deg"),
    Param("history", 60.0, "gyro samples kept", 1.0, 3600.0, dynamic=False, unit="s"),
    Param("rig_config", "none", "rig config whose modes decompose a two-mode crane's hook and "
          "payload gyros into a per-mode report; none or a one-mode rig: no report",
          dynamic=False),
)

RECORDER = (
    Param("bag_root", "bags/runs", "folder that receives one rosbag2 directory per run (applies "
          "from the next recording)"),
    Param("match_wait", 3.0, "START waits this long for every topic in the graph to be matched",
          0.0, 60.0, unit="s"),
    Param("report_wait", 2.0, "STOP waits this long for the move's report", 0.0, 60.0, unit="s"),
    Param("stream_wait", 2.5, "STOP waits this long for every live stream to reach its end stamp "
          "(keep report_wait + stream_wait below the player's service_timeout)", 0.0, 60.0,
          unit="s"),
    Param("player_timeout", 1.0, "no setpoint and no feedback of the player's move for this "
          "long while recording: the player is gone and the bag is closed", 0.05, 60.0,
          unit="s"),
    Param("max_recording", 600.0, "a recording still open after this is closed", 1.0, 86400.0,
          unit="s"),
    Param("flush_interval", 0.25, "written data reaches the file at least this often (what a "
          "killed recorder can lose)", 0.01, 10.0, unit="s"),
    Param("trajectory_topic", names.CONTROLLER_TRAJECTORY_TOPIC, "the player's output "
          "joint_trajectory: the controller's command topic, recorded (set as the player's)",
          dynamic=False),
    Param("joint_state_topic", names.JOINT_STATES_TOPIC, "the player's output joint_trajectory: "
          "the axis's JointState, recorded as a stream (set as the player's)", dynamic=False),
)

VIEWER = (
    Param("port", 8765, "TCP port of the live view's WebSocket server on 127.0.0.1 (0: a free "
          "one, printed at start)", 0, 65535, dynamic=False),
    Param("view_rate", 50.0, "the 1 kHz streams are shown at this rate (the newest sample at "
          "each tick)", 1.0, 200.0, dynamic=False, unit="Hz"),
    Param("plan_points", 500, "most points of a planned trajectory sent to the view", 10, 100000),
)

TABLE = {names.SHAPER_NODE: SHAPER, names.PLAYER_NODE: PLAYER, names.RIG_NODE: RIG,
         names.EVALUATOR_NODE: EVALUATOR, names.RECORDER_NODE: RECORDER,
         names.VIEWER_NODE: VIEWER}


def spec(node_name, name):
    """The :class:`Param` ``name`` of node ``node_name``."""
    for p in TABLE[node_name]:
        if p.name == name:
            return p
    raise KeyError(f"{node_name} has no parameter {name!r}")


def defaults(node_name):
    """``{name: default}`` of one node."""
    return {p.name: p.default for p in TABLE[node_name]}


def start_refusal(node_name, values):
    """The one line node ``node_name`` stops with at start-up for the parameters ``values``
    (``{name: value}``, as a launcher passes them), or "" if it would start with them.

    The table's checks, and for the rig simulator's ``config`` the loading of that rig
    (:func:`load_rig`); parameters the table does not hold (``use_sim_time``) are rclpy's.

    >>> start_refusal("zvshape_rig_simulator", {"clock": "fast", "use_sim_time": True})
    "clock = 'fast': must be one of 'lockstep', 'realtime'"
    >>> start_refusal("zvshape_rig_simulator", {"config": "ideal", "clock": "realtime"})
    ''
    """
    specs = {p.name: p for p in TABLE[node_name]}
    for name, value in values.items():
        why = specs[name].check(value) if name in specs else ""
        if why:
            return why
    if node_name == names.RIG_NODE and "config" in values:
        try:
            load_rig(values["config"])
        except ConfigError as err:
            return str(err)
    return ""


def load_rig(config):
    """The rig the rig simulator's parameter ``config`` names (a name in
    :data:`~zvshape_ros.rig.config.RIG_NAMES` or a YAML path), loaded.

    Raises
    ------
    ConfigError
        The rig cannot be loaded: one line naming the field and its limit, e.g.
        ``config = 'nosuchrig': must be a YAML file or one of measured, ...``, or for a
        field of the file ``config = 'my.yaml': rig.pendulum.mass = -1: must be > 0``.
    """
    from zvshape_ros.rig import load_rig_config

    try:
        return load_rig_config(config)
    except InputError as err:
        # the file's own fields are named with the file; the config's refusal names itself
        text = str(err) if err.field == "config" else f"config = {str(config)!r}: {err}"
        raise ConfigError(text.splitlines()[0], "config", config) from None
    except (OSError, ValueError) as err:
        raise ConfigError(f"config = {str(config)!r}: {err}".splitlines()[0], "config",
                          config) from None


def _rclpy_reason(err, name):
    """rclpy's refusal of parameter ``name`` as one line that names it once (rclpy appends
    ``": <name>"`` to a sentence that may name it already)."""
    text = str(err).splitlines()[0]
    if text.endswith(f": {name}"):
        text = text[:-len(name) - 2]
    return text if f"'{name}'" in text or text.startswith(name) else f"{name}: {text}"


class Parameters:
    """The declared parameters of one node, kept current by an on-set callback.

    ``params[name]`` is always a value that passed the checks. ``check(values)``, if
    given, validates the whole set after a change (e.g. ``stroke_min < stroke_max``) and
    returns a reason, or ""; ``on_change(names)`` runs after a change was accepted.

    Raises
    ------
    ConfigError
        At start-up, for a value out of range or not among the choices.
    """

    def __init__(self, node, node_name=None, check=None, on_change=None):
        from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                        SetParametersResult)
        from rclpy.exceptions import ParameterException

        self._result = SetParametersResult
        self._specs = {p.name: p for p in TABLE[node_name or node.get_name()]}
        self._check, self._on_change = check, on_change
        self._values = {}
        for p in self._specs.values():
            text = p.description + (f" [{p.unit}]" if p.unit else "")
            if p.choices:
                text += f"; {p.limit()}"
            desc = ParameterDescriptor(description=text, read_only=not p.dynamic)
            if p.low is not None and isinstance(p.default, float):
                desc.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                                to_value=float(p.high))]
            elif p.low is not None and isinstance(p.default, int) and not isinstance(p.default, bool):
                desc.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high),
                                                   step=1)]
            # declared without its range and writable first, so that a value out of range
            # is refused by the table's check (naming value and limit) rather than by
            # rclpy's ("Invalid parameter value (-1.0) for parameter...: max_velocity")
            try:
                value = node.declare_parameter(p.name, p.default,
                                               ParameterDescriptor(description=text)).value
                if isinstance(p.default, list):
                    value = list(value)
                why = p.check(value)
                if why:
                    raise ConfigError(why, p.name, value)
                desc.type = node.describe_parameter(p.name).type   # the declared value's
                node.set_descriptor(p.name, desc)
            except ParameterException as err:
                raise ConfigError(_rclpy_reason(err, p.name), p.name) from None
            self._values[p.name] = value
        why = check(self._values) if check else ""
        if why:
            raise ConfigError(why)
        node.add_on_set_parameters_callback(self._on_set)

    def __getitem__(self, name):
        return self._values[name]

    def _on_set(self, params):
        new = dict(self._values)
        for param in params:
            p = self._specs.get(param.name)
            if p is None:       # use_sim_time and other rclpy-declared parameters
                continue
            value = list(param.value) if isinstance(p.default, list) else param.value
            why = p.check(value)
            if why:
                return self._result(successful=False, reason=why)
            new[param.name] = value
        why = self._check(new) if self._check else ""
        if why:
            return self._result(successful=False, reason=why)
        changed = [n for n in new if new[n] != self._values[n]]
        self._values = new
        if changed and self._on_change:
            self._on_change(changed)
        return self._result(successful=True)


def render_yaml():
    """``config/zvshape.yaml``: every node's parameters with their defaults and ranges."""
    lines = ["# Parameters of the zvshape_ros node suite, with their defaults (generated by",
             "# `python -m zvshape_ros.nodes.parameters`; the table is zvshape_ros/nodes/parameters.py).",
             "# Copy it, edit the values and pass it with --ros-args --params-file FILE.",
             "# 'read-only' parameters are fixed at start-up; the others apply from the next",
             "# request, move or recording on when changed with `ros2 param set`."]
    for node_name, specs in TABLE.items():
        lines += [f"{names.parameter_key(node_name)}:", "  ros__parameters:"]
        for p in specs:
            value = p.default
            if isinstance(value, bool):
                text = str(value).lower()
            elif isinstance(value, str):
                text = value
            else:
                text = repr(value)
            note = p.limit() or ""
            note = (f"[{p.unit}] " if p.unit and not note else "") + note
            if not p.dynamic:
                note = (note + "; " if note else "") + "read-only"
            lines.append(f"    # {p.description}" + (f" ({note})" if note else ""))
            lines.append(f"    {p.name}: {text}")
        lines.append("")
    return "\n".join(lines)


def _md_cell(text):
    """``text`` as one cell of a markdown table: ``|`` and the characters markdown would
    take for markup (``<controller>`` as an HTML tag) escaped."""
    for char in "\\|<>*":
        text = text.replace(char, "\\" + char)
    return text


def _md_type(value):
    """The ROS parameter type of ``value``, as ``ros2 param describe`` names it."""
    if isinstance(value, list):
        return _md_type(value[0]) + " array" if value else "array"
    return {bool: "boolean", int: "integer", float: "double", str: "string"}[type(value)]


def markdown():
    """``docs/parameters.md``: every node's parameters, their type, default, allowed
    values, whether they apply at run time, and what they do (generated by ``python -m
    zvshape_ros.nodes.parameters --markdown``; a test checks it is current)."""
    lines = ["# Parameters", "",
             "Generated from the table in `zvshape_ros/nodes/parameters.py` by",
             "`python -m zvshape_ros.nodes.parameters --markdown > docs/parameters.md`;",
             "edit the table, not this file. `config/zvshape.yaml` is generated from the same",
             "table and holds every default; pass a copy with `--ros-args --params-file FILE`.",
             "",
             "*Run time*: the parameter applies from the next request, move or recording on",
             "when changed with `ros2 param set`; the node checks the new value first and",
             "refuses a bad one with the reason. *Read-only*: fixed at start-up; rclpy refuses",
             "to change it. A value out of range at start-up stops the node with one line and",
             "exit status 2.", ""]
    for node_name, specs in TABLE.items():
        lines += [f"## {node_name}", "",
                  f"Block `{names.parameter_key(node_name)}` of a parameters file.", "",
                  "| parameter | type | default | allowed | applies | description |",
                  "|---|---|---|---|---|---|"]
        for p in specs:
            value = p.default
            text = str(value).lower() if isinstance(value, bool) else \
                value if isinstance(value, str) else repr(value)
            allowed = p.limit() or (f"[{p.unit}]" if p.unit else "")
            cells = [f"`{p.name}`", _md_type(value), f"`{text}`" if text else "",
                     _md_cell(allowed), "run time" if p.dynamic else "read-only",
                     _md_cell(p.description)]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(markdown() if "--markdown" in sys.argv[1:] else render_yaml(), end="")
