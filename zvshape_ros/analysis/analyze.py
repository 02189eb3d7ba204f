"""What ``zvshape analyze`` computes from recorded bags: per-move summaries, tables, reports.

ROS-free (numpy, the bag reader, matplotlib only when plotting, with the Agg backend).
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
import json
import math
import os
import warnings
from pathlib import Path

import numpy as np

from zvshape_ros.analysis import bags as _bags
from zvshape_ros.analysis import report as _report
from zvshape_ros.analysis.report import (evaluate_run, moves_from_run, report_to_msg_fields,
                                         select_samples)

SCHEMA = "zvshape.analyze/1"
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
    run : zvshape_ros.analysis.bags.Run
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
        sel = (sp["move_id"] == move_id) & np.isin(sp["phase"], (_bags.PHASE_MOVE, _bags.PHASE_STOP))
    elif t_lo is not None:
        sel = (sp["stamp_ns"] >= t_lo) & (sp["stamp_ns"] <= t_hi)
    else:
        sel = np.zeros(sp["t"].size, bool)
    n = int(sel.sum())
    out = {"count": n, "stop_count": int((sel & (sp["phase"] == _bags.PHASE_STOP)).sum()),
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
    idx = _bags.find_gaps(t, period, factor)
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
    run : zvshape_ros.analysis.bags.Run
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


def identify_bag(path, *, gyro_topic="/zvshape/gyro", gyro_axis="z",
                 carriage_topic="/zvshape/carriage/joint_states", rest_window=0.5,
                 t_start=None, t_end=None, after=0.3, max_modes=2):
    """Identify f_d and zeta from the free oscillation in a bag.

    With move events and no ``t_start``: theta is integrated as the evaluator does for
    the last finished move (bias over ``rest_window`` before its start) and the span
    runs from ``t_f + after`` to the next move start or the end of the record.
    Otherwise the whole gyro stream is integrated (:func:`free_oscillation`).

    Parameters
    ----------
    path : str or os.PathLike
    gyro_topic, gyro_axis, carriage_topic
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
    zvshape_ros.analysis.bags.BagError
        Unreadable bag, missing or mistyped gyro topic.
    zvshape_ros.errors.InputError
        Too short a free oscillation.
    """
    from zvshape_ros.analysis.identify import identify_free_oscillation
    from zvshape_ros.analysis.report import TERMINAL_EVENTS
    from zvshape_ros.analysis.theta import integrate_gyro

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run = _bags.load_run(path, gyro_topic, carriage_topic, None, gyro_axis=gyro_axis,
                             angle_topic=None, require=("gyro",))
    if run.gyro_t.size == 0:
        raise _bags.BagError(f"{path}: topic {gyro_topic} has no message")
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


def analyze_bag(path, *, gyro_topic="/zvshape/gyro", carriage_topic="/zvshape/carriage/joint_states",
                setpoint_topic="/zvshape/setpoint", gyro_axis="z", move_start=None, duration=None,
                window=3.0, rest_window=0.5, settling_threshold=math.radians(0.5)):
    """Analyse one bag.

    Parameters
    ----------
    path : str or os.PathLike
        rosbag2 folder or ``.mcap`` file.
    gyro_topic, carriage_topic, setpoint_topic : str
        ``sensor_msgs/msg/Imu``, ``sensor_msgs/msg/JointState`` and (optional)
        ``zvshape_interfaces/msg/Setpoint`` topics.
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
    zvshape_ros.analysis.bags.BagError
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
        run = _bags.load_run(path, gyro_topic, carriage_topic,
                             setpoint_topic if setpoint_topic else None, gyro_axis=gyro_axis,
                             angle_topic=None)  # theta is recomputed, the evaluator's is not read
    if run.gyro_t.size == 0:
        raise _bags.BagError(f"{path}: topic {gyro_topic} has no message")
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
        notes.append(f"{path}: no move events (topic /zvshape/move_event); analysing the free "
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
                                     identification=ident))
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
    run : zvshape_ros.analysis.bags.Run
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


# ---------------------------------------------------------------------------- text output

def _deg(x):
    return "-" if x is None or not math.isfinite(x) else f"{math.degrees(x):.4f}"


def _f(x, fmt):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


ROWS = (  # (label, getter) for the per-run block and the side-by-side table
    ("method", lambda m: m.method or "-"),
    ("outcome", lambda m: m.outcome),
    ("t_f [s]", lambda m: _f(m.duration, ".3f")),
    ("stop ramp from [s]", lambda m: _f(m.stop_time, ".3f")),
    ("gyro data until [s]", lambda m: _f(m.data_end, ".3f")),
    ("residual amplitude [deg]", lambda m: _deg((m.fields or {}).get("residual_amplitude"))),
    ("residual peak [deg]", lambda m: _deg((m.fields or {}).get("residual_peak"))),
    ("peak transient |theta| [deg]", lambda m: _deg((m.fields or {}).get("peak_transient"))),
    ("settling time [s]", lambda m: _f((m.fields or {}).get("settling_time"), ".3f")),
    ("identified f_d [Hz]", lambda m: _f((m.fields or {}).get("identified_fd"), ".4f")),
    ("identified zeta", lambda m: _f((m.fields or {}).get("identified_zeta"), ".4f")),
    ("gyro samples", lambda m: _f((m.fields or {}).get("gyro_samples"), "d")),
    ("gyro gaps", lambda m: str(len(m.gaps))),
    ("setpoints (missing)", lambda m: f"{m.setpoints['count']} ({_f(m.setpoints['missing'], 'd')})"),
    ("setpoint mean/max period [ms]", lambda m: (
        f"{_f(m.setpoints['mean_period'] and m.setpoints['mean_period'] * 1e3, '.3f')}/"
        f"{_f(m.setpoints['max_period'] and m.setpoints['max_period'] * 1e3, '.2f')}")),
    ("setpoint distance [m]", lambda m: _f(m.setpoints["distance"], ".4f")),
    ("max |v|, |a| setpoint", lambda m: (f"{_f(m.setpoints['max_velocity'], '.3f')} m/s, "
                                         f"{_f(m.setpoints['max_acceleration'], '.2f')} m/s^2")),
    ("player late/missed", lambda m: (f"{m.setpoints.get('player_late', '-')}/"
                                      f"{m.setpoints.get('player_missed', '-')}")),
    ("|analysis - live| max [rad]", lambda m: (_f(m.live_max_angle_diff, ".2e")
                                               if m.live_diff is not None else
                                               ("not compared" if m.live else "no live report"))),
)


def _label(m):
    name = Path(m.bag.rstrip("/")).name
    return f"{name}#{m.move_id}" if m.move_id is not None else name


def format_text(analyses):
    """Human-readable summary: a block per move, then a side-by-side table if several.

    Parameters
    ----------
    analyses : list of BagAnalysis

    Returns
    -------
    str
    """
    lines = []
    moves = [m for a in analyses for m in a.moves]
    for a in analyses:
        lines.append(f"== {a.path}")
        lines += [f"   {line}" for line in recording_lines(a)]
        for w in a.warnings:
            if w not in a.lost:
                lines.append(f"   warning: {w}")
        for m in a.moves:
            lines.append(f"-- move {m.move_id if m.move_id is not None else '-'} ({m.outcome})")
            if m.reason:
                lines.append(f"   reason: {m.reason}")
            if m.error:
                lines.append(f"   not evaluated: {m.error}")
            if m.note:
                lines.append(f"   note: {m.note}")
            if m.outcome == "free" and m.identification is not None:
                lines += ["   " + s for s in format_identification(m.identification).splitlines()]
                continue
            width = max(len(r[0]) for r in ROWS)
            lines += [f"   {label:<{width}}  {get(m)}" for label, get in ROWS]
    if len(moves) > 1:
        lines.append("")
        lines.append(markdown_table(moves))
    return "\n".join(lines)


def recording_lines(a):
    """What the recorder stored about a bag and what the bag lost (list of str)."""
    cd = a.custom_data
    out = []
    if "outcome" in cd:
        out.append(f"recorded outcome: {cd['outcome']}")
    if cd.get("error"):
        out.append(f"recorder error: {cd['error']}")
    out += [f"lost: {x}" for x in a.lost]
    return out


def _md(text):
    return str(text).replace("|", "\\|")


def markdown_table(moves):
    """Side-by-side Markdown table, one column per move."""
    head = "| | " + " | ".join(_md(_label(m)) for m in moves) + " |"
    sep = "|---|" + "---|" * len(moves)
    body = [f"| {_md(label)} | " + " | ".join(_md(get(m)) for m in moves) + " |" for label, get in ROWS]
    return "\n".join([head, sep, *body])


def format_identification(ident):
    """Text lines of an :class:`~zvshape_ros.analysis.identify.Identification`."""
    lines = [f"span {ident.t_start:.3f}..{ident.t_end:.3f} s, {ident.n_samples} samples, "
             f"fit rms {math.degrees(ident.rms_residual):.3g} deg"]
    for i, m in enumerate(sorted(ident.modes, key=lambda m: m.fd), 1):
        lines.append(f"mode {i} (fit):  f_d = {m.fd:.5f} +- {m.fd_std:.2g} Hz, "
                     f"zeta = {m.zeta:.5f} +- {m.zeta_std:.2g}, amplitude {math.degrees(m.amplitude):.3f} deg")
    d = ident.log_decrement
    if d is not None:
        lines.append(f"log decrement ({ident.n_extrema} extrema): f_d = {d.fd:.5f} +- {d.fd_std:.2g} Hz, "
                     f"zeta = {d.zeta:.5f} +- {d.zeta_std:.2g}")
    else:
        lines.append(f"log decrement: not available ({ident.n_extrema} clear extrema)")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- JSON

def _clean(x):
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items() if not str(k).startswith("__")}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def identification_to_dict(ident):
    """JSON-ready dict of an Identification."""
    mode = lambda m: None if m is None else {  # noqa: E731
        "fd": m.fd, "fd_std": m.fd_std, "zeta": m.zeta, "zeta_std": m.zeta_std,
        "amplitude": m.amplitude, "amplitude_std": m.amplitude_std}
    return _clean({"fd": ident.fd, "fd_std": ident.fd_std, "zeta": ident.zeta,
                   "zeta_std": ident.zeta_std, "modes": [mode(m) for m in ident.modes],
                   "log_decrement": mode(ident.log_decrement), "n_extrema": ident.n_extrema,
                   "t_start": ident.t_start, "t_end": ident.t_end, "n_samples": ident.n_samples,
                   "rms_residual": ident.rms_residual, "clear": ident.clear,
                   "warnings": list(ident.warnings)})


def to_json(analyses):
    """The ``--json`` document (schema :data:`SCHEMA`); NaN and inf become null.

    Angles are in rad, times in s, frequencies in Hz, stamps in ns since the epoch.
    """
    out = {"schema": SCHEMA, "bags": []}
    for a in analyses:
        moves = []
        for m in a.moves:
            d = {"move_id": m.move_id, "method": m.method, "outcome": m.outcome,
                 "reason": m.reason, "start_ns": m.start_ns, "duration": m.duration,
                 "window": m.window, "stop_time": m.stop_time, "data_end": m.data_end,
                 "report": m.fields, "note": m.note, "setpoints": m.setpoints, "gaps": m.gaps,
                 "live": m.live, "live_diff": m.live_diff, "error": m.error}
            if m.identification is not None:
                d["identification"] = identification_to_dict(m.identification)
            moves.append(d)
        out["bags"].append({"path": a.path, "gyro_topic": a.gyro_topic,
                            "carriage_topic": a.carriage_topic,
                            "topics": {t: {"type": v[0], "count": v[1]} for t, v in a.topics.items()},
                            "custom_data": a.custom_data,
                            "recorded_outcome": a.custom_data.get("outcome"),
                            "recorder_error": a.custom_data.get("error"),
                            "recovered": bool(getattr(a.run, "recovered", False)),
                            "has_metadata": getattr(a.run, "has_metadata", None),
                            "lost": a.lost, "warnings": a.warnings, "moves": moves})
    return _clean(out)


def write_json(path, analyses):
    """Write :func:`to_json` to ``path`` ("-" for stdout is handled by the CLI)."""
    Path(path).write_text(json.dumps(to_json(analyses), indent=2) + "\n")


# ---------------------------------------------------------------------------- plots

def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _series(a, m):
    """Command, carriage and angle of a move, times relative to its start [s]."""
    run, t0 = a.run, m.start_ns
    sp = run.setpoints
    sel = sp["move_id"] == m.move_id if m.move_id is not None else np.ones(sp["t"].size, bool)
    lo = t0 - int(1e9)
    tf = m.duration if math.isfinite(m.duration) else 0.0
    hi = t0 + int((tf + max(m.window, 0.5) + 0.5) * 1e9)
    sel &= (sp["stamp_ns"] >= lo) & (sp["stamp_ns"] <= hi)
    csel = (run.carriage_stamp_ns >= lo) & (run.carriage_stamp_ns <= hi)
    return {"sp_t": (sp["stamp_ns"][sel] - t0) * 1e-9, "sp_pos": sp["position"][sel],
            "sp_vel": sp["velocity"][sel],
            "car_t": (run.carriage_stamp_ns[csel] - t0) * 1e-9,
            "car_pos": run.carriage_position[csel]}


def plot_move(a, m, path):
    """PNG of one move: command, carriage motion and theta(t) with the residual window.

    Parameters
    ----------
    a : BagAnalysis
    m : MoveSummary
    path : str or os.PathLike
        PNG file written.

    Returns
    -------
    pathlib.Path
    """
    plt = _pyplot()
    s = _series(a, m)
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    try:
        ax[0].plot(s["sp_t"], s["sp_vel"], label="setpoint velocity")
        ax[0].set_ylabel("command v [m/s]")
        ax[1].plot(s["sp_t"], s["sp_pos"], "--", label="setpoint")
        ax[1].plot(s["car_t"], s["car_pos"], label="carriage (encoder)")
        ax[1].set_ylabel("position [m]")
        ax[1].legend(loc="lower right")
        if m.report is not None:
            ax[2].plot(m.report.t, np.degrees(m.report.theta), lw=0.8, label="theta (from gyro)")
        elif m.identification is not None:
            t = (a.run.gyro_stamp_ns - m.start_ns) * 1e-9
            ax[2].plot(t, np.degrees(np.cumsum(a.run.gyro_rate) * 1e-3), lw=0.8, label="integrated rate")
        if m.fields and m.outcome != "free":
            ws, we = _num(m.fields.get("window_start")), _num(m.fields.get("window_end"))
            if ws is not None and we is not None and we > ws:
                ax[2].axvspan(ws, we, color="orange", alpha=0.2, label="residual window")
        for g0, g1 in m.gaps:
            ax[2].axvspan(g0, g1, color="red", alpha=0.4)
        for x in ax:
            x.axvline(0.0, color="grey", lw=0.5)
            if m.duration and math.isfinite(m.duration):
                x.axvline(m.duration, color="grey", lw=0.5, ls=":")
            if m.stop_time is not None:
                x.axvline(m.stop_time, color="red", lw=0.5, ls="--")
            x.grid(alpha=0.3)
        ax[2].set_ylabel("theta [deg]")
        ax[2].set_xlabel("time from move start [s]")
        ax[2].legend(loc="upper right")
        ax[0].set_title(f"{_label(m)}: {m.method or m.outcome}")
        fig.tight_layout()
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)
    return Path(path)


def plot_overlay(analyses, path):
    """PNG overlaying command and theta(t) of all evaluated moves (relative to their start)."""
    plt = _pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    try:
        for a in analyses:
            for m in a.moves:
                if m.report is None:
                    continue
                s = _series(a, m)
                ax[0].plot(s["sp_t"], s["sp_vel"], label=_label(m))
                ax[1].plot(m.report.t, np.degrees(m.report.theta), lw=0.8, label=_label(m))
        ax[0].set_ylabel("command v [m/s]")
        ax[1].set_ylabel("theta [deg]")
        ax[1].set_xlabel("time from move start [s]")
        for x in ax:
            x.grid(alpha=0.3)
        ax[1].legend(fontsize="small")
        fig.tight_layout()
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)
    return Path(path)


def _slug(m):
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in _label(m))


def write_report(analyses, out_dir, plots=True):
    """Write ``report.md`` (and PNGs unless ``plots`` is False) into ``out_dir``.

    Returns
    -------
    list of pathlib.Path
        Files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, lines = [], ["# zvshape analyze report", ""]
    moves = [m for a in analyses for m in a.moves]
    if len(moves) > 1:
        lines += ["## Side by side", "", markdown_table(moves), ""]
        if plots and any(m.report is not None for m in moves):
            written.append(plot_overlay(analyses, out / "overlay.png"))
            lines += ["![overlay](overlay.png)", ""]
    for a in analyses:
        lines += [f"## {a.path}", "", f"gyro `{a.gyro_topic}`, carriage `{a.carriage_topic}`; "
                  f"{sum(n for _, n in a.topics.values())} messages on {len(a.topics)} topics", ""]
        lines += [f"- {x}" for x in recording_lines(a)]
        lines += [f"- warning: {w}" for w in a.warnings if w not in a.lost]
        for m in a.moves:
            lines += ["", f"### {_label(m)} ({m.outcome})", ""]
            if m.reason:
                lines.append(f"Reason: {m.reason}")
            if m.error:
                lines.append(f"Not evaluated: {m.error}")
            if m.note:
                lines.append(f"Note: {m.note}")
            if m.identification is not None:
                lines += ["```", format_identification(m.identification), "```"]
            else:
                lines += ["| | |", "|---|---|"] + [f"| {_md(label)} | {_md(get(m))} |" for label, get in ROWS]
            if plots and (m.report is not None or m.identification is not None):
                png = plot_move(a, m, out / f"{_slug(m)}.png")
                written.append(png)
                lines += ["", f"![{_label(m)}]({png.name})"]
    md = out / "report.md"
    md.write_text("\n".join(lines) + "\n")
    return [md, *written]


__all__ = ["ANGLE_FIELDS", "BagAnalysis", "MoveSummary", "SCHEMA", "analyze_bag", "format_text",
           "free_oscillation", "identify_bag", "markdown_table", "plot_move", "plot_overlay",
           "recording_lines", "setpoint_statistics", "streams_ending_early", "to_json", "write_json",
           "write_report"]
del os
