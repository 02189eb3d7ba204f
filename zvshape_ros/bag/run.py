"""Loading a run: the columnar loader the analysis uses (:func:`load_run` -> :class:`Run`).

The streams of one recorded run as numpy arrays, the per-move messages as dicts, and
what was lost; :func:`find_gaps` finds gaps in a sample stream.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from zvshape_ros.bag.columns import STAMP, decode, flat_fields
from zvshape_ros.bag.errors import BagError
from zvshape_ros.bag.reader import open_bag
from zvshape_ros.bag.types import (ANGLE, IMU, JOINT_STATE, PHASE_HOLD, PHASE_MOVE, PLAN, SETPOINT,
                                   deserialize, to_dict, typestore)
from zvshape_ros import names as _names
from zvshape_ros.names import (CARRIAGE_TOPIC, EVENT_TOPIC, GYRO_TOPIC, JOINT, LEGACY_REQUEST_TOPIC,
                               LEGACY_TRAJECTORY_TOPIC, PLAN_TOPIC, REPORT_TOPIC, SETPOINT_TOPIC,
                               THETA_TOPIC)


def suite_namespace(topics, namespace=None, path=""):
    """The namespace of the node suite whose topics a bag holds.

    Parameters
    ----------
    topics : iterable of str
        The bag's topics.
    namespace : str, optional
        The one the user chose (``"crane_a"`` or ``"/crane_a"``).
    path : str
        For messages.

    Returns
    -------
    str
        ``namespace`` (absolute) if given; else the one namespace under which the bag holds
        the suite's topics (found by suffix against :mod:`zvshape_ros.names`), or
        :data:`~zvshape_ros.names.DEFAULT_NAMESPACE` if it holds none (a bag of another
        recorder: its topics are then named by the user).

    Raises
    ------
    BagError
        ``namespace`` is not a valid namespace, or the bag holds the suite's topics under
        another one only, or under several and none was chosen (the message lists them).

    Examples
    --------
    >>> suite_namespace(["/crane_a/gyro", "/crane_a/setpoint", "/rosout"])
    '/crane_a'
    >>> suite_namespace(["/crane_a/gyro", "/crane_b/gyro"], "crane_b")
    '/crane_b'
    """
    found = _names.namespaces_in(topics)
    where = f"{path}: " if path else ""
    if namespace is not None:
        try:
            ns = _names.namespace(namespace)
        except ValueError as err:
            raise BagError(f"{where}{err}") from None
        if found and ns not in found:
            raise BagError(f"{where}no topic of the suite under namespace {ns}; the bag holds "
                           f"them under {', '.join(found)}")
        return ns
    if len(found) > 1:
        raise BagError(f"{where}the bag holds the topics of {len(found)} suites, under the "
                       f"namespaces {', '.join(found)}: choose one (--namespace "
                       f"{found[0].lstrip('/')})")
    return found[0] if found else _names.DEFAULT_NAMESPACE


def recorded_namespace(bag, namespace=None):
    """``namespace`` if given, else the one zvshape_ros's recorder wrote in the bag's
    ``custom_data`` (its own), else None (found from the topics)."""
    return namespace if namespace is not None else (bag.custom_data.get("namespace") or None)


def resolve_topics(bag_topics, topics, namespace=None, path=""):
    """``(namespace, topics)`` with each relative name of ``topics`` resolved in the suite's
    namespace in a bag (:func:`suite_namespace`); absolute names and None stay as they are.

    The namespace is looked up only when ``namespace`` is given or some name is relative;
    otherwise it is ``""``.

    >>> resolve_topics(["/crane_a/gyro"], ["gyro", "/imu", None])
    ('/crane_a', ['/crane_a/gyro', '/imu', None])
    """
    if namespace is None and all(not t or t.startswith("/") for t in topics):
        return "", list(topics)
    ns = suite_namespace(bag_topics, namespace, path)
    return ns, [_names.resolve(t, ns) if t else t for t in topics]


def _stamp_fields(msg):
    return {"sec": msg.header.stamp.sec, "nanosec": msg.header.stamp.nanosec}


def _ns(cols):
    return cols["sec"][:, 0].astype(np.int64) * 1_000_000_000 + cols["nanosec"][:, 0].astype(np.int64)


@dataclasses.dataclass
class Run:
    """The arrays of one recorded run, as :func:`load_run` returns them.

    Stamps are header stamps: ``*_stamp_ns`` exact int64 [ns since epoch], ``*_t`` the
    same in float64 seconds (about 0.2 us resolution at present epoch values).
    Absent optional topics give empty arrays / lists.

    Attributes
    ----------
    path : str
    topics : dict
        topic -> (msgtype, count) of the whole bag.
    gyro_stamp_ns, gyro_t, gyro_rate : ndarray
        Gyro samples; ``gyro_rate`` [rad/s] is ``angular_velocity.<gyro_axis>``.
    gyro_axis : str
    carriage_stamp_ns, carriage_t, carriage_position, carriage_velocity : ndarray
        Carriage joint state [m], [m/s] (NaN where the message has no velocity).
    carriage_joint : str or None
        Name of the joint used.
    setpoints : dict of ndarray
        ``stamp_ns, t, seq, move_id, move_sample, phase, position, velocity,
        acceleration, last``. Bags recorded before ``Setpoint.phase`` existed get
        ``phase`` = PHASE_MOVE where ``move_id`` is set, else PHASE_HOLD.
    angle : dict of ndarray
        Evaluator's PendulumAngle stream (``theta``): ``stamp_ns, t, angle,
        rate, bias``.
    events, reports, plans : list of dict
        MoveEvent, ResidualReport and MovePlan messages as nested dicts, each with an
        added ``"log_time_ns"`` (bag receive time).
    requests, trajectories : list of dict
        MoveRequest and JointTrajectory of each move: from the MovePlan messages (with
        an added ``"move_id"``), or, in bags recorded before MovePlan, from the old
        request and planned-trajectory topics (no ``"move_id"``).
    warnings : list of BagWarning
    custom_data : dict of str
        metadata.yaml ``custom_data`` (``move_id``, ``outcome``, ``error`` ... as the
        recorder stored them; from the MCAP if metadata.yaml is missing), {} if unknown.
    recovered : bool
        The MCAP was read by the damage-tolerant parser (see ``warnings``).
    namespace : str
        The suite's namespace the relative topic names were resolved in ("" if none was).
    resolved : dict
        role (``"gyro"``, ``"carriage"``, ``"setpoint"``, ``"angle"``, ``"event"``,
        ``"report"``, ``"plan"``, ...) -> the absolute topic read (None: not read).
    has_metadata : bool or None
        The bag folder has a readable metadata.yaml; None for a single ``.mcap`` file.
    """

    path: str
    topics: dict
    gyro_stamp_ns: np.ndarray
    gyro_t: np.ndarray
    gyro_rate: np.ndarray
    gyro_axis: str
    carriage_stamp_ns: np.ndarray
    carriage_t: np.ndarray
    carriage_position: np.ndarray
    carriage_velocity: np.ndarray
    carriage_joint: str | None
    setpoints: dict
    angle: dict
    events: list
    reports: list
    requests: list
    trajectories: list
    warnings: list
    plans: list = dataclasses.field(default_factory=list)
    custom_data: dict = dataclasses.field(default_factory=dict)
    recovered: bool = False
    has_metadata: bool | None = None
    namespace: str = ""
    resolved: dict = dataclasses.field(default_factory=dict)


def _stream(raws, msgtype, store, extract, fast):
    cols = decode(raws, msgtype, store, lambda m: {**_stamp_fields(m), **extract(m)}, fast) if raws else None
    if cols is None:
        return None
    ns = _ns(cols)
    return {"stamp_ns": ns, "t": cols["sec"][:, 0] + cols["nanosec"][:, 0] * 1e-9,
            **{k: v for k, v in cols.items() if k not in STAMP}}


def _flat_stream(raws, msgtype, store, fast, squeeze=False):
    """Columns of a header + fixed-size message stream: ``stamp_ns``, ``t`` and each
    field by dotted path (``angular_velocity.z``); None without messages unless
    ``squeeze`` (then empty 1-D arrays, and every column 1-D)."""
    if msgtype not in store.fielddefs:  # not in the bag: our definitions give the empty columns
        store = typestore()
    flat = flat_fields(store, msgtype, skip=1) or []

    def extract(m):
        out = {}
        for path, _, _ in flat:
            v = m
            for part in path.split("."):
                v = getattr(v, part)
            out[path] = np.ravel(v)
        return out
    d = _stream(raws, msgtype, store, extract, fast)
    if not squeeze:
        return d
    if d is None:
        d = {"stamp_ns": np.zeros(0, np.int64), "t": np.zeros(0)}
        d.update({p: np.zeros(0, np.dtype(dt)) for p, dt, _ in flat})
    d = {k: (v[:, 0] if v.ndim == 2 and v.shape[1] == 1 else v) for k, v in d.items()}
    return d


def load_run(path, gyro_topic=GYRO_TOPIC, carriage_topic=CARRIAGE_TOPIC,
             setpoint_topic=SETPOINT_TOPIC, *, gyro_axis="z", carriage_joint=None,
             angle_topic=THETA_TOPIC, event_topic=EVENT_TOPIC,
             report_topic=REPORT_TOPIC, plan_topic=PLAN_TOPIC,
             request_topic=LEGACY_REQUEST_TOPIC, trajectory_topic=LEGACY_TRAJECTORY_TOPIC,
             require=("gyro", "carriage"), fast=True, namespace=None):
    """Load the streams of one run into numpy arrays.

    The topics default to those the node suite publishes (:mod:`zvshape_ros.names`). A
    relative topic name (as those defaults) is resolved within the suite's namespace in
    the bag (:func:`suite_namespace`: the only one it holds, or ``namespace``); an
    absolute one (``/imu/data``) is read as it is.

    Parameters
    ----------
    path : str or os.PathLike
        Bag folder or ``.mcap`` file (see :func:`open_bag`).
    gyro_topic : str
        ``sensor_msgs/msg/Imu`` topic of the pendulum gyro.
    carriage_topic : str
        ``sensor_msgs/msg/JointState`` topic of the carriage.
    setpoint_topic : str
        ``zvshape_interfaces/msg/Setpoint`` topic.
    gyro_axis : {"x", "y", "z"}
        Component of ``angular_velocity`` that is the pendulum rate. Default "z": the
        rig's gyro frame has z perpendicular to the swing plane (the pendulum's hinge
        axis), so a planar swing appears only on z. Choose another for bags whose gyro
        is mounted otherwise.
    carriage_joint : str or None
        Joint name in the JointState; None takes the suite's (``"carriage"``,
        :data:`zvshape_ros.names.JOINT`) if present, else the first joint.
    angle_topic, event_topic, report_topic, plan_topic : str or None
        Optional topics (None or absent: empty result): the evaluator's PendulumAngle,
        MoveEvent, ResidualReport and the player's MovePlan.
    request_topic, trajectory_topic : str or None
        The MoveRequest and JointTrajectory topics of bags recorded before MovePlan
        replaced them; read only if the bag has no ``plan_topic``.
    require : tuple of {"gyro", "carriage", "setpoint"}
        Streams that must be present.
    namespace : str, optional
        The suite's namespace to read when the bag holds several (``"crane_a"``).
    fast : bool
        Decode the 1 kHz streams with :mod:`zvshape_ros.bag.columns`, from the CDR bytes
        at computed offsets (exact, with per-message fallback to ``deserialize_cdr``);
        False deserialises every message, at about 5x the time (bench/bench_decode.py).

    Returns
    -------
    Run

    Raises
    ------
    BagError
        Unreadable bag, a required topic missing (the message lists the bag's topics),
        a topic of the wrong type (the message names expected and actual types), or the
        bag holds several suites and ``namespace`` does not say which.
    """
    if gyro_axis not in ("x", "y", "z"):
        raise BagError(f"{path}: gyro_axis must be x, y or z, not {gyro_axis!r}")
    bag = open_bag(path)
    ns, (gyro_topic, carriage_topic, setpoint_topic, angle_topic, event_topic, report_topic,
         plan_topic, request_topic, trajectory_topic) = resolve_topics(
        bag.topics, (gyro_topic, carriage_topic, setpoint_topic, angle_topic, event_topic,
                     report_topic, plan_topic, request_topic, trajectory_topic),
        recorded_namespace(bag, namespace), str(path))
    spec = {"gyro": (gyro_topic, IMU), "carriage": (carriage_topic, JOINT_STATE),
            "setpoint": (setpoint_topic, SETPOINT), "angle": (angle_topic, ANGLE),
            "event": (event_topic, "zvshape_interfaces/msg/MoveEvent"),
            "report": (report_topic, "zvshape_interfaces/msg/ResidualReport"),
            "plan": (plan_topic, PLAN),
            "request": (request_topic, "zvshape_interfaces/msg/MoveRequest"),
            "trajectory": (trajectory_topic, "trajectory_msgs/msg/JointTrajectory")}
    for role in require:
        bag.require(spec[role][0], spec[role][1])
    use = {}
    for role, (topic, typ) in spec.items():
        if role in ("request", "trajectory") and plan_topic in bag.topics:
            continue  # the plan holds both
        if topic and topic in bag.topics:
            bag.require(topic, typ)
            use[topic] = role
    raws = {role: [] for role in spec}
    logs = {role: [] for role in spec}
    for topic, _, t, raw in bag.raw_messages(use):
        raws[use[topic]].append(raw)
        logs[use[topic]].append(t)
    store = bag.store
    gyro = _flat_stream(raws["gyro"], IMU, store, fast)
    joint, car = None, None
    if raws["carriage"]:
        names = list(deserialize(store, raws["carriage"][0], JOINT_STATE).name)
        joint = carriage_joint or (JOINT if JOINT in names else (names[0] if names else None))
        if carriage_joint and carriage_joint not in names:
            raise BagError(f"{path}: topic {carriage_topic}: no joint {carriage_joint!r}, it has {names}")

        def ext(m):
            mn = list(m.name)
            idx = [mn.index(n) if n in mn else -1 for n in names] if names else range(len(m.position))
            return {f: [getattr(m, f)[i] if 0 <= i < len(getattr(m, f)) else np.nan for i in idx]
                    for f in ("position", "velocity", "effort")}
        car = _stream(raws["carriage"], JOINT_STATE, store, ext, fast)
    j = names.index(joint) if joint in (names if car else []) else 0

    def col(d, k, i=0):
        if d is None or d[k].shape[1] <= i:
            return np.full(len(d["t"]) if d else 0, np.nan)
        return d[k][:, i].astype(np.float64)

    setpoints = _flat_stream(raws["setpoint"], SETPOINT, store, fast, squeeze=True)
    if "phase" not in setpoints:  # recorded before Setpoint.phase: a move id meant moving
        setpoints["phase"] = np.where(setpoints["move_id"] != 0, PHASE_MOVE, PHASE_HOLD).astype(np.uint8)
    angle = _flat_stream(raws["angle"], ANGLE, store, fast, squeeze=True)

    def dicts(role):
        typ = spec[role][1]
        return [{**to_dict(deserialize(store, r, typ)), "log_time_ns": t} for r, t in zip(raws[role], logs[role])]

    plans = dicts("plan")
    if plans:
        requests = [{**p["request"], "move_id": p["move_id"], "log_time_ns": p["log_time_ns"]} for p in plans]
        trajectories = [{**p["trajectory"], "move_id": p["move_id"], "log_time_ns": p["log_time_ns"]}
                        for p in plans]
    else:
        requests, trajectories = dicts("request"), dicts("trajectory")
    empty_i = np.zeros(0, np.int64)
    return Run(str(path), dict(bag.topics),
               gyro["stamp_ns"] if gyro else empty_i, gyro["t"] if gyro else np.zeros(0),
               col(gyro, "angular_velocity." + gyro_axis), gyro_axis,
               car["stamp_ns"] if car else empty_i, car["t"] if car else np.zeros(0),
               col(car, "position", j), col(car, "velocity", j), joint, setpoints, angle,
               dicts("event"), dicts("report"), requests, trajectories, list(bag.warnings),
               plans, dict(bag.custom_data), bag.recovered,
               (bag.metadata is not None) if Path(path).is_dir() else None,
               ns, {role: topic for role, (topic, _) in spec.items()})


def find_gaps(stamps, nominal_period, factor=3.0):
    """Indices where a sample stream has a gap.

    Parameters
    ----------
    stamps : array_like
        Sample times [s], ascending.
    nominal_period : float
        Expected sample period [s], > 0.
    factor : float
        A step longer than ``factor * nominal_period`` is a gap.

    Returns
    -------
    ndarray of int
        ``i`` such that a gap lies between ``stamps[i]`` and ``stamps[i + 1]``.

    Examples
    --------
    >>> find_gaps([0.0, 0.001, 0.002, 0.010, 0.011], 0.001)
    array([2])
    """
    if not nominal_period > 0:
        raise ValueError(f"nominal_period must be > 0, got {nominal_period}")
    return np.flatnonzero(np.diff(np.asarray(stamps, dtype=float)) > factor * nominal_period)
