"""What ``zvshape analyze`` computes from recorded bags: per-move summaries and identification.

ROS-free (numpy and the bag reader). The text, Markdown and JSON of the results are written
by :mod:`zvshape_ros.analysis.render`, their figures drawn by :mod:`zvshape_ros.analysis.plots`.
Every number about a move comes from :func:`zvshape_ros.analysis.report.moves_from_run`,
i.e. from :func:`~zvshape_ros.analysis.report.select_samples` and
:func:`~zvshape_ros.analysis.report.evaluate_run`, the functions the live evaluator node
calls: a bag's numbers equal the live report recorded in it when the evaluator received
the same gyro samples as the recorder.

Three kinds of bag are handled:

- ours, with ``MoveEvent`` messages: each move is evaluated from its recorded start stamp
  and t_f, and compared with the live ``ResidualReport``. Moves that did not end normally
  (cancelled, aborted, stopped at shutdown, or ``incomplete``: the recording ended before
  the move) get their numbers up to the end of their data; what the bag lost (a killed
  recorder's missing metadata.yaml and MCAP summary, streams ending early) is listed;
- someone else's bag (an ``Imu`` and a ``JointState`` topic only) with a move the user
  names by ``move_start`` [s after the first gyro sample] and ``duration``;
- a bag without moves and without ``move_start``: the free oscillation is identified
  (see :func:`free_oscillation`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np

from zvshape_ros.analysis import report as _report
from zvshape_ros.analysis.report import (evaluate_run, moves_from_run, report_to_msg_fields,
                                         select_samples)
from zvshape_ros.bag.errors import BagError
from zvshape_ros.bag.run import find_gaps, load_run
from zvshape_ros.bag.types import PHASE_MOVE, PHASE_STOP
from zvshape_ros.names import CARRIAGE_TOPIC, GYRO_TOPIC, SETPOINT_TOPIC

#: ResidualReport fields that are angles [rad]; the live comparison is over these.
ANGLE_FIELDS = ("residual_amplitude", "residual_peak", "peak_transient")
#: Fields compared with the live report (angles [rad], times [s], fd [Hz], zeta, bias, count).
COMPARED = ANGLE_FIELDS + ("settling_time", "identified_fd", "identified_zeta", "window_start",
                           "window_end", "gyro_bias", "gyro_samples")


@dataclasses.dataclass
class MoveSummary:
    """One analysed move (or free oscillation) of a bag.

    Attributes
    ----------
    bag : str
        Bag path as given.
    move_id : int or None
        From the ``MoveEvent``; None for a move named by the user.
    method : str
        Shaping method (``MoveEvent.method``), "" if unknown.
    outcome : str
        ``finished``, ``cancelled``, ``aborted``, ``stopped`` (the player shut down
        mid-move), ``incomplete`` (STARTED event only: the recording ended first),
        ``manual`` (user-named move) or ``free``.
    start_ns : int
        Move start stamp [ns] (times in plots and tables are relative to it).
    duration, window : float
        t_f and residual window after t_f [s].
    fields : dict or None
        ``ResidualReport`` fields (:func:`report_to_msg_fields`); None if not evaluated.
    setpoints : dict
        Setpoint statistics of the move (see :func:`setpoint_statistics`).
    gaps : list of (float, float)
        Gyro gaps inside the evaluated samples, start/end relative to the move start [s].
    live : dict or None
        The ``ResidualReport`` recorded in the bag for this move.
    live_diff : dict or None
        ``|recomputed - live|`` per :data:`COMPARED` field.
    error : str
        Why ``fields`` is None.
    report : RunReport or None
        Angle series (not written to JSON).
    identification : object or None
        :class:`~zvshape_ros.analysis.identify.Identification` (free oscillations).
    angle : (ndarray, ndarray) or None
        A free oscillation's ``(t, theta)``: [s from ``start_ns``], [rad], the angle its
        identification used (gyro bias removed; not written to JSON).
    reason : str
        The terminal event's message (why it was cancelled, aborted, stopped).
    stop_time : float or None
        [s from the start] where the stop ramp began, None if there was none.
    data_end : float or None
        [s from the start] the last gyro sample the evaluation had.
    note : str
        What was cut short: the residual window by the end of the data, or why the
        residual is not evaluated (then its fields are NaN).
    """

    bag: str
    move_id: int | None
    method: str
    outcome: str
    start_ns: int
    duration: float
    window: float
    fields: dict | None
    setpoints: dict
    gaps: list
    live: dict | None = None
    live_diff: dict | None = None
    error: str = ""
    report: object = None
    identification: object = None
    reason: str = ""
    stop_time: float | None = None
    data_end: float | None = None
    note: str = ""
    angle: tuple | None = None

    @property
    def label(self):
        """``<bag name>#<move id>``, or the bag's name for a move without an id."""
        name = Path(self.bag.rstrip("/")).name
        return f"{name}#{self.move_id}" if self.move_id is not None else name

    @property
    def live_max_angle_diff(self):
        """Largest ``|recomputed - live|`` over the angle fields [rad], or None."""
        if not self.live_diff:
            return None
        vals = [self.live_diff[k] for k in ANGLE_FIELDS if k in self.live_diff]
        return max(vals) if vals else None


@dataclasses.dataclass
class BagAnalysis:
    """Everything :func:`analyze_bag` found in one bag.

    ``warnings`` holds every note (as the CLI prints them); ``lost`` those that say what
    the bag lost: no metadata.yaml, an MCAP recovered without summary or truncated,
    streams that end before a move's residual window does. ``custom_data`` is what the
    recorder stored in metadata.yaml (``move_id``, ``outcome``, ``error`` ...).
    """

    path: str
    topics: dict
    run: object
    moves: list
    warnings: list
    gyro_topic: str
    carriage_topic: str
    lost: list = dataclasses.field(default_factory=list)
    custom_data: dict = dataclasses.field(default_factory=dict)


def _num(x):
    return float(x) if x is not None and math.isfinite(float(x)) else None


def setpoint_statistics(run, move_id=None, t_lo=None, t_hi=None, event=None):
    """Statistics of the setpoint stream of one move.

    Parameters
    ----------
    run : zvshape_ros.bag.run.Run
    move_id : int, optional
        Setpoints carrying this ``move_id`` in phase PHASE_MOVE or PHASE_STOP (not its
        pre-roll); None: those with stamps in ``[t_lo, t_hi]`` [ns].
    t_lo, t_hi : int, optional
        Stamp range [ns] used without ``move_id``.
    event : dict, optional
        The terminal ``MoveEvent``; its ``setpoint_stats`` (as the player counted them:
        planned, sent, late, missed, period error, lateness) are copied as ``player_*``.

    Returns
    -------
    dict
        ``count``, ``stop_count`` (of them in the stop ramp), ``missing`` (gaps in
        ``seq``), ``mean_period``, ``max_period`` [s], ``distance`` [m] (last - first
        position), ``max_velocity`` [m/s], ``max_acceleration`` [m/s^2]; values None
        where there are no setpoints.
    """
    sp = run.setpoints
    if move_id is not None:
        sel = (sp["move_id"] == move_id) & np.isin(sp["phase"], (PHASE_MOVE, PHASE_STOP))
    elif t_lo is not None:
        sel = (sp["stamp_ns"] >= t_lo) & (sp["stamp_ns"] <= t_hi)
    else:
        sel = np.zeros(sp["t"].size, bool)
    n = int(sel.sum())
    out = {"count": n, "stop_count": int((sel & (sp["phase"] == PHASE_STOP)).sum()),
           "missing": None, "mean_period": None, "max_period": None,
           "distance": None, "max_velocity": None, "max_acceleration": None}
    if n:
        seq = sp["seq"][sel].astype(np.int64)
        stamps = sp["stamp_ns"][sel]
        dt = np.diff(stamps) * 1e-9
        out.update(missing=int(np.clip(np.diff(seq) - 1, 0, None).sum()),
                   mean_period=_num(dt.mean()) if dt.size else None,
                   max_period=_num(dt.max()) if dt.size else None,
                   distance=_num(sp["position"][sel][-1] - sp["position"][sel][0]),
                   max_velocity=_num(np.abs(sp["velocity"][sel]).max()),
                   max_acceleration=_num(np.abs(sp["acceleration"][sel]).max()))
    if event is not None:
        for k, v in event.get("setpoint_stats", {}).items():
            if not k.startswith("__"):
                out[f"player_{k}"] = v
    return out


def _gaps(report):
    return [(float(g.start), float(g.end)) for g in report.gaps] if report is not None else []


def _live_diff(fields, live):
    if fields is None or live is None:
        return None
    out = {}
    for k in COMPARED:
        a, b = fields.get(k), live.get(k)
        if a is None or b is None:
            continue
        a, b = float(a), float(b)
        if math.isnan(a) and math.isnan(b):
            out[k] = 0.0
        else:
            out[k] = abs(a - b)
    return out


def stream_gap_warnings(run, topic, factor=3.0):
    """Warnings for gaps in the whole gyro stream of a bag (list of str)."""
    t = run.gyro_t
    if t.size < 3:
        return []
    period = float(np.median(np.diff(t)))
    idx = find_gaps(t, period, factor)
    if not idx.size:
        return []
    longest = float(np.max(t[idx + 1] - t[idx]))
    first = float(t[idx[0]] - t[0])
    return [f"{run.path}: topic {topic}: {idx.size} gap(s) in the gyro stream (longest "
            f"{longest * 1e3:.1f} ms, first {first:.3f} s after its start, nominal period "
            f"{period * 1e3:.3g} ms); the angle is not integrated across a gap (NaN after it)"]


#: the free-oscillation fit uses at most this many points (block means beyond)
FIT_POINTS = 5000


def decimate(t, x, lo=None, hi=None, max_points=FIT_POINTS):
    """Block means of ``x`` over ``[lo, hi]`` so that at most ``max_points`` remain.

    A block mean is a linear time-invariant filter: a damped sinusoid stays one with the
    same f_d and zeta (its amplitude is scaled by about ``sinc(f_d k dt)``, 0.9999 for
    1.4 Hz and 6 ms blocks), so identification over a long record costs O(max_points)
    least-squares points instead of O(samples). Blocks holding a NaN (gyro gap) are dropped.

    Returns
    -------
    (t, x) : ndarray
        Block-centre stamps [s] and means.
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    sel = np.ones(t.size, bool)
    if lo is not None:
        sel &= t >= lo
    if hi is not None:
        sel &= t <= hi
    t, x = t[sel], x[sel]
    k = int(math.ceil(t.size / max_points)) if t.size > max_points else 1
    if k == 1:
        return t, x
    n = (t.size // k) * k
    tb, xb = t[:n].reshape(-1, k).mean(axis=1), x[:n].reshape(-1, k).mean(axis=1)
    ok = np.isfinite(xb)
    return tb[ok], xb[ok]


def free_oscillation(run, t_start=None, t_end=None, rest_window=0.5, max_modes=2):
    """Angle of a bag's whole gyro stream and its free-oscillation identification.

    The gyro is integrated like the evaluator does (bias = mean over the first
    ``rest_window`` seconds, trapezoidal, NaN after a gap), then
    :func:`~zvshape_ros.analysis.identify.identify_free_oscillation` is applied.

    Parameters
    ----------
    run : zvshape_ros.bag.run.Run
    t_start, t_end : float, optional
        Span analysed [s after the first gyro sample]; default: from the largest |theta|
        in the first half of the record (the start of the free decay) to the end.
    rest_window : float
        [s].
    max_modes : {1, 2}

    Returns
    -------
    (t, theta, Identification)
        ``t`` relative to the first gyro sample [s].

    Raises
    ------
    zvshape_ros.errors.InputError
        Too few samples or periods in the span.
    """
    from zvshape_ros.analysis.identify import identify_free_oscillation
    from zvshape_ros.analysis.theta import integrate_gyro

    t = (run.gyro_stamp_ns - run.gyro_stamp_ns[0]) * 1e-9
    g = integrate_gyro(t, run.gyro_rate, rest_window, rest_window=rest_window)
    if t_start is None:
        # the free decay runs from the largest swing on (before it: rest or excitation);
        # looked for in the first half, so a record that does not decay keeps a span
        ok = np.isfinite(g.theta) & (t >= rest_window) & (t <= rest_window + 0.5 * (t[-1] - rest_window))
        lo = float(t[ok][np.argmax(np.abs(g.theta[ok]))]) if ok.any() else rest_window
    else:
        lo = t_start
    ident = identify_free_oscillation(*decimate(t, g.theta, lo, t_end), lo, t_end, max_modes=max_modes)
    return t, g.theta, ident


def identify_bag(path, *, gyro_topic=GYRO_TOPIC, gyro_axis="z", carriage_topic=CARRIAGE_TOPIC,
                 rest_window=0.5,
                 t_start=None, t_end=None, after=0.3, max_modes=2, namespace=None):
    """Identify f_d and zeta from the free oscillation in a bag.

    With move events and no ``t_start``: theta is integrated as the evaluator does for
    the last finished move (bias over ``rest_window`` before its start) and the span
    runs from ``t_f + after`` to the next move start or the end of the record.
    Otherwise the whole gyro stream is integrated (:func:`free_oscillation`).

    Parameters
    ----------
    path : str or os.PathLike
    gyro_topic, gyro_axis, carriage_topic, namespace
        As in :func:`analyze_bag`; the carriage topic is optional here.
    rest_window : float
        Gyro bias window [s].
    t_start, t_end : float, optional
        Span [s after the first gyro sample].
    after : float
        Skip after t_f, while the carriage settles [s].
    max_modes : {1, 2}

    Returns
    -------
    dict
        ``identification`` (Identification), ``span`` (str), ``warnings`` (list of str),
        ``t`` and ``theta`` (arrays, s after the reference, rad).

    Raises
    ------
    zvshape_ros.bag.errors.BagError
        Unreadable bag, missing or mistyped gyro topic.
    zvshape_ros.errors.InputError
        Too short a free oscillation.
    """
    from zvshape_ros.analysis.identify import identify_free_oscillation
    from zvshape_ros.analysis.report import TERMINAL_EVENTS
    from zvshape_ros.analysis.theta import integrate_gyro

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run = load_run(path, gyro_topic, carriage_topic, None, gyro_axis=gyro_axis,
                       angle_topic=None, require=("gyro",), namespace=namespace)
    gyro_topic = run.resolved["gyro"]
    if run.gyro_t.size == 0:
        raise BagError(f"{path}: topic {gyro_topic} has no message")
    notes = [str(w) for w in run.warnings] + stream_gap_warnings(run, gyro_topic)
    ends = [e for e in run.events if int(e["event"]) in TERMINAL_EVENTS]
    if ends and t_start is None:
        ev = ends[-1]
        start_ns = int(ev["header"]["stamp"]["sec"]) * 1_000_000_000 + int(ev["header"]["stamp"]["nanosec"])
        t = (run.gyro_stamp_ns - start_ns) * 1e-9
        g = integrate_gyro(t, run.gyro_rate, 0.0, rest_window=rest_window)
        lo = float(ev["duration"]) + after
        later = [e for e in run.events if int(e["event"]) == 1 and e["move_id"] != ev["move_id"]
                 and e["log_time_ns"] > ev["log_time_ns"]]
        hi = t_end
        if later:
            s = later[0]["header"]["stamp"]
            nxt = (int(s["sec"]) * 1_000_000_000 + int(s["nanosec"]) - start_ns) * 1e-9
            hi = nxt if hi is None else min(hi, nxt)
        ident = identify_free_oscillation(*decimate(t, g.theta, lo, hi), lo, hi, max_modes=max_modes)
        span = (f"free swing after move {ev['move_id']} ({ev['method']}, t_f {float(ev['duration']):.3f} s): "
                f"{ident.t_start:.3f}..{ident.t_end:.3f} s after its start")
        theta = g.theta
    else:
        t, theta, ident = free_oscillation(run, t_start, t_end, rest_window, max_modes)
        span = f"{ident.t_start:.3f}..{ident.t_end:.3f} s after the first gyro sample"
    notes += list(ident.warnings)
    return {"identification": ident, "span": span, "warnings": notes, "t": t, "theta": theta}


def analyze_bag(path, *, gyro_topic=GYRO_TOPIC, carriage_topic=CARRIAGE_TOPIC,
                setpoint_topic=SETPOINT_TOPIC, gyro_axis="z", move_start=None, duration=None,
                window=3.0, rest_window=0.5, settling_threshold=math.radians(0.5),
                namespace=None):
    """Analyse one bag.

    Parameters
    ----------
    path : str or os.PathLike
        rosbag2 folder or ``.mcap`` file.
    gyro_topic, carriage_topic, setpoint_topic : str
        ``sensor_msgs/msg/Imu``, ``sensor_msgs/msg/JointState`` and (optional)
        ``zvshape_interfaces/msg/Setpoint`` topics; relative names (the defaults) are
        resolved within the suite's namespace in the bag (see ``namespace``).
    namespace : str, optional
        Which suite to analyse when the bag holds several (``"crane_a"``); default: the
        only one it holds.
    gyro_axis : {"x", "y", "z"}
        Component of ``angular_velocity`` that is the pendulum rate.
    move_start : float, optional
        Start of a move [s after the first gyro sample], for bags without move events
        (then ``duration`` is required). Given, it overrides the bag's events.
    duration : float, optional
        t_f of that move [s].
    window : float
        Residual window after t_f [s] (the evaluator's ``residual_window``; for recorded
        moves it is capped by the move's settle time, as live).
    rest_window : float
        Gyro bias window before the move start [s].
    settling_threshold : float
        [rad].

    Returns
    -------
    BagAnalysis

    Raises
    ------
    zvshape_ros.bag.errors.BagError
        Unreadable bag, missing topic or wrong type (the message names file and topic),
        no gyro sample.
    ValueError
        ``move_start`` without ``duration``.
    """
    from zvshape_ros.errors import InputError

    if (move_start is None) != (duration is None):
        raise ValueError("--move-start and --duration go together (the move's start [s after "
                         "the first gyro sample] and its t_f [s])")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # recoveries are in run.warnings
        run = load_run(path, gyro_topic, carriage_topic,
                       setpoint_topic if setpoint_topic else None, gyro_axis=gyro_axis,
                       angle_topic=None,  # theta is recomputed, the evaluator's is not read
                       namespace=namespace)
    gyro_topic, carriage_topic = run.resolved["gyro"], run.resolved["carriage"]
    setpoint_topic, event_topic = run.resolved["setpoint"], run.resolved["event"]
    if run.gyro_t.size == 0:
        raise BagError(f"{path}: topic {gyro_topic} has no message")
    notes = [str(w) for w in run.warnings] + stream_gap_warnings(run, gyro_topic)
    moves = []
    if move_start is not None:
        start_ns = int(run.gyro_stamp_ns[0]) + int(round(float(move_start) * 1e9))
        sel = select_samples(run.gyro_stamp_ns, start_ns, duration, window, rest_window)
        report, fields, error = None, None, ""
        try:
            report = evaluate_run(run.gyro_stamp_ns[sel], run.gyro_rate[sel], start_ns, duration,
                                  window, rest_window=rest_window,
                                  settling_threshold=settling_threshold)
            fields = report_to_msg_fields(report)
        except InputError as err:
            error = str(err)
        hi = start_ns + int(round((duration + window) * 1e9))
        moves.append(MoveSummary(str(path), None, "", "manual", start_ns, float(duration),
                                 float(window), fields,
                                 setpoint_statistics(run, t_lo=start_ns, t_hi=hi),
                                 _gaps(report), error=error, report=report))
    elif run.events:
        for m in moves_from_run(run, rest_window=rest_window, residual_window=window,
                                settling_threshold=settling_threshold):
            fields = report_to_msg_fields(m.report) if m.report is not None else None
            moves.append(MoveSummary(
                str(path), m.move_id, m.method, m.outcome, m.start_ns, m.duration, m.window,
                fields, setpoint_statistics(run, m.move_id, event=m.event), _gaps(m.report),
                m.live, _live_diff(fields, m.live), m.error, m.report,
                reason=m.event.get("message", "") if m.outcome != "incomplete" else "",
                stop_time=_num(m.stop_time), data_end=_num(m.data_end), note=m.note))
        if not moves:
            notes.append(f"{path}: the move events in the bag hold no started or ended move")
    else:
        notes.append(f"{path}: no move events (topic {event_topic}); analysing the free "
                     f"oscillation of {gyro_topic} (give --move-start and --duration for a move)")
        try:
            t, theta, ident = free_oscillation(run, rest_window=rest_window)
        except InputError as err:
            moves.append(MoveSummary(str(path), None, "", "free", int(run.gyro_stamp_ns[0]), 0.0,
                                     0.0, None, setpoint_statistics(run), [], error=str(err)))
        else:
            fields = {"identified_fd": ident.fd, "identified_zeta": ident.zeta,
                      "residual_amplitude": float(np.nanmax(np.abs(theta))),
                      "gyro_samples": int(t.size)}
            moves.append(MoveSummary(str(path), None, "", "free", int(run.gyro_stamp_ns[0]), 0.0,
                                     float(t[-1]), fields, setpoint_statistics(run), [],
                                     identification=ident, angle=(t, theta)))
            notes += [f"{path}: {w}" for w in ident.warnings]
    for m in moves:
        if m.gaps:
            notes.append(f"{path}: topic {gyro_topic}: move {m.move_id}: {len(m.gaps)} gap(s) in the "
                         f"evaluated samples, first at {m.gaps[0][0]:.3f} s")
    lost = [str(w) for w in run.warnings if getattr(w, "kind", "")]
    lost += streams_ending_early(run, moves, {"gyro": gyro_topic, "carriage": carriage_topic,
                                              "setpoint": setpoint_topic})
    notes += [x for x in lost if x not in notes]
    return BagAnalysis(str(path), dict(run.topics), run, moves, notes, gyro_topic, carriage_topic,
                       lost, dict(run.custom_data))


def streams_ending_early(run, moves, topics):
    """Notes on the 1 kHz streams that end before a recorded move's residual window does.

    Parameters
    ----------
    run : zvshape_ros.bag.run.Run
    moves : list of MoveSummary
    topics : dict
        ``{"gyro": topic, "carriage": topic, "setpoint": topic or None}`` (None: not read).

    Returns
    -------
    list of str
    """
    ends = {"gyro": run.gyro_stamp_ns, "carriage": run.carriage_stamp_ns,
            "setpoint": run.setpoints["stamp_ns"]}
    tol = int(_report.WINDOW_TOLERANCE * 1e9)
    out = []
    for m in moves:
        if m.move_id is None or not math.isfinite(m.duration):
            continue
        need = m.start_ns + int(round((m.duration + m.window) * 1e9))
        short = {}  # how it ends -> topics
        for role, stamps in ends.items():
            if not topics.get(role) or topics[role] not in run.topics:
                continue
            if not stamps.size:
                short.setdefault("without messages", []).append(topics[role])
            elif int(stamps[-1]) < need - tol:
                short.setdefault(round((int(stamps[-1]) - m.start_ns) * 1e-9, 2), []).append(topics[role])
        if short:
            what = "; ".join(
                f"{', '.join(ts)} {how}" if isinstance(how, str) else
                f"{', '.join(ts)} {'end' if len(ts) > 1 else 'ends'} {how:.2f} s after the move start"
                for how, ts in short.items())
            out.append(f"{run.path}: move {m.move_id} ({m.outcome}): {what}, before the end of its "
                       f"residual window (t_f + {m.window:.2f} s = {m.duration + m.window:.2f} s)")
    return out


__all__ = ["ANGLE_FIELDS", "BagAnalysis", "MoveSummary", "analyze_bag", "decimate", "free_oscillation",
           "identify_bag", "setpoint_statistics", "stream_gap_warnings", "streams_ending_early"]
