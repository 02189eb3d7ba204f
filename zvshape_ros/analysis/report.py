"""One move's residual report from gyro samples: shared by the live evaluator and by bags.

The evaluator node and ``zvshape analyze`` both call :func:`select_samples` and then
:func:`evaluate_run` on the same integer stamps and rates, so the numbers computed from a
bag equal the live report recorded in it (bit for bit when no sample was lost).
Times are handled as integer nanoseconds until they are made relative to the move start,
so nothing depends on float resolution at today's epoch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zvshape_ros.analysis.residual import MoveEvaluation, evaluate_move
from zvshape_ros.analysis.theta import integrate_gyro


@dataclass(frozen=True)
class RunReport:
    """Angle series and evaluation of one move (angles in rad, times relative to the start).

    ``message`` is empty for a whole residual window; else it says how the window was
    cut short by the end of the data (see ``min_residual`` of :func:`evaluate_run`).
    """

    t: np.ndarray
    theta: np.ndarray
    bias: float
    bias_samples: int
    gaps: tuple
    evaluation: MoveEvaluation
    message: str = ""


def window_for(settle_time, residual_window):
    """Residual window after t_f [s]: the configured one, capped by the move's settle time."""
    return min(residual_window, settle_time or residual_window)


def select_samples(stamps_ns, start_ns, duration, window, rest_window):
    """Mask of the samples a report uses: ``[start - rest_window, start + t_f + window]``.

    Parameters
    ----------
    stamps_ns : numpy.ndarray of int64
        Gyro stamps [ns].
    start_ns : int
        Move start (stamp of its first setpoint) [ns].
    duration, window, rest_window : float
        t_f, residual window after t_f, bias window before the start [s].
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    lo = int(start_ns) - int(round(rest_window * 1e9))
    hi = int(start_ns) + int(round((duration + window) * 1e9))
    return (stamps_ns >= lo) & (stamps_ns <= hi)


#: the data may end this much before the residual window does and still count as whole [s]
WINDOW_TOLERANCE = 0.01
#: evaluate_move's own minimum: 0.2 s (and 20 samples) of data after t_f
MIN_FIT_SPAN = 0.2


def evaluate_run(stamps_ns, rates, start_ns, duration, window, *, rest_window=0.5,
                 settling_threshold=math.radians(0.5), min_residual=None):
    """Integrate the gyro into theta and evaluate the move.

    Parameters
    ----------
    stamps_ns : numpy.ndarray of int64
        Gyro stamps [ns] (already selected by :func:`select_samples`).
    rates : numpy.ndarray
        Gyro rates [rad/s].
    start_ns : int
        Move start [ns].
    duration : float
        t_f [s].
    window : float
        Residual window after t_f [s].
    rest_window : float
        Bias window before the start [s].
    settling_threshold : float
        [rad].
    min_residual : float, optional
        For data that may end early (a move that was stopped, or a recording that was
        cut): the shortest residual span [s] worth a fit (at least
        :data:`MIN_FIT_SPAN`). If the samples after t_f span less, the report holds
        only what the data before its end gives (``peak_transient`` up to there) and
        the residual fields, settling time, f_d and zeta are NaN; if they span more but
        less than ``window``, the fit uses what there is. ``RunReport.message`` says
        which. None (default, the live evaluator): no such handling (the window is
        clipped to the data; under :data:`MIN_FIT_SPAN` raises).

    Returns
    -------
    RunReport

    Raises
    ------
    zvshape_ros.errors.InputError
        Too few samples, non-increasing stamps, bad arguments.
    """
    t = (np.asarray(stamps_ns, dtype=np.int64) - int(start_ns)) * 1e-9
    gyro = integrate_gyro(t, np.asarray(rates, dtype=float), 0.0, rest_window=rest_window,
                          nominal_period=1e-3)
    message = ""
    have = float(t[-1]) - duration if t.size else -math.inf
    if min_residual is not None and have < window - WINDOW_TOLERANCE:
        need = max(float(min_residual), MIN_FIT_SPAN)
        if have < need:
            why = (f"the gyro data ends {have:.2f} s after t_f = {duration:.2f} s" if have >= 0 else
                   f"the gyro data ends at {have + duration:.2f} s, before t_f = {duration:.2f} s")
            message = f"residual not evaluated: {why}, the fit needs >= {need:.2f} s"
            return RunReport(t, gyro.theta, gyro.bias, gyro.bias_samples, gyro.gaps,
                             _transient_only(t, gyro.theta, duration, window, settling_threshold),
                             message)
        message = (f"residual window cut to {have:.2f} s of {window:.2f} s after t_f: "
                   f"the gyro data ends there")
    evaluation = evaluate_move(t, gyro.theta, 0.0, duration, window=(0.0, window),
                               settle_threshold=settling_threshold)
    return RunReport(t, gyro.theta, gyro.bias, gyro.bias_samples, gyro.gaps, evaluation, message)


def _transient_only(t, theta, duration, window, settling_threshold):
    """A MoveEvaluation of what data ending before a fittable window gives."""
    nan = math.nan
    end = float(t[-1])
    trans = (t >= 0.0) & (t <= duration) & np.isfinite(theta)
    peak = float(np.max(np.abs(theta[trans]))) if trans.any() else nan
    we = min(max(end, duration), duration + window)
    n_window = int(((t >= duration) & (t <= we)).sum())
    return MoveEvaluation(0.0, float(duration), float(duration), float(we), nan, nan, nan, peak,
                          nan, float(settling_threshold), False, nan, nan, False, nan, n_window)


def report_to_msg_fields(report):
    """The ``zvshape_interfaces/ResidualReport`` fields of a :class:`RunReport` (as a dict)."""
    ev = report.evaluation

    def num(x):
        return float(x) if x is not None and math.isfinite(x) else float("nan")

    return {
        "duration": float(ev.duration),
        "residual_amplitude": num(ev.residual_amplitude),
        "residual_peak": num(ev.residual_peak),
        "peak_transient": num(ev.peak_transient),
        "settling_time": num(ev.settling_time),
        "settling_threshold": num(ev.settling_threshold),
        "identified_fd": num(ev.fd),
        "identified_zeta": num(ev.zeta),
        "window_start": float(ev.window_start),
        "window_end": float(ev.window_end),
        "gyro_bias": float(report.bias),
        "gyro_samples": int(report.t.size),
    }


STARTED = 1  # MoveEvent constants
_PHASE_STOP = 3  # Setpoint.PHASE_STOP
TERMINAL_EVENTS = {2: "finished", 3: "cancelled", 4: "aborted", 5: "stopped"}
#: outcome of a move with a STARTED event and no terminal one in the bag
INCOMPLETE = "incomplete"
#: shortest residual span [s] worth a fit when no f_d is known (one period at 1 Hz)
DEFAULT_MIN_RESIDUAL = 1.0


@dataclass(frozen=True)
class RecordedMove:
    """A move found in a bag: its end event, the recomputed report and the live one.

    ``event`` is the terminal MoveEvent, or the STARTED one of an ``incomplete`` move.
    ``stop_time`` [s from the start] is where a stop ramp began (NaN if none is known),
    ``data_end`` [s from the start] where the move's gyro data ends, ``note`` what was
    cut short (the report's message, with where ``min_residual`` [s], the shortest
    residual span fitted, came from).
    """

    move_id: int
    method: str
    outcome: str
    start_ns: int
    duration: float
    window: float
    event: dict
    report: RunReport | None
    live: dict | None
    error: str = ""
    stop_time: float = math.nan
    data_end: float = math.nan
    note: str = ""
    min_residual: float = math.nan


def _stamp(msg):
    stamp = msg["header"]["stamp"]
    return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"])


def _plan_period(run, move_id):
    """One period [s] of the lowest f_d the move was planned for, or None."""
    cands = []
    for p in run.plans:
        if int(p["move_id"]) == move_id:
            cands += [p.get("mode_frequencies", ()), p.get("request", {}).get("mode_frequencies", ())]
    # bags from before MovePlan: their request(s), without move id
    cands += [r.get("mode_frequencies", ()) for r in run.requests if "move_id" not in r]
    for fds in cands:
        fds = [float(f) for f in np.ravel(fds) if f > 0]
        if fds:
            return 1.0 / min(fds)
    return None


def _plan_duration(run, move_id):
    """t_f [s] of the move's planned trajectory (last point), or None."""
    for tr in run.trajectories:
        if tr.get("move_id") == move_id and len(tr.get("points", ())):
            d = tr["points"][-1]["time_from_start"]
            return int(d["sec"]) + int(d["nanosec"]) * 1e-9
    return None


def _stop_from_setpoints(run, move_id, start_ns):
    """[s from the start] of the move's first PHASE_STOP setpoint, or NaN."""
    sp = run.setpoints
    if "phase" not in sp or not sp["t"].size:
        return math.nan
    idx = np.flatnonzero((sp["move_id"] == move_id) & (sp["phase"] == _PHASE_STOP))
    return float((int(sp["stamp_ns"][idx[0]]) - start_ns) * 1e-9) if idx.size else math.nan


def moves_from_run(run, *, rest_window=0.5, residual_window=3.0,
                   settling_threshold=math.radians(0.5), min_residual=None):
    """Re-evaluate every move of a loaded bag (:func:`zvshape_ros.bag.run.load_run`).

    Uses the move events the player recorded (start stamp, t_f, settle time) and the same
    sample selection and evaluation as the live evaluator node: for a move whose gyro
    data covers its residual window the numbers are the live evaluator's, bit for bit.

    A move's outcome is its terminal event's (finished, cancelled, aborted, stopped), or
    ``incomplete`` if the bag has its STARTED event only (the recording ended before the
    move did: recorder or player killed); t_f is then the STARTED event's (or the
    MovePlan's). Where the data ends before the residual window does, the move gets the
    numbers up to the end of its data (:func:`evaluate_run` with ``min_residual``).

    Parameters
    ----------
    run : zvshape_ros.bag.run.Run
    rest_window, residual_window, settling_threshold
        As the evaluator node's parameters ([s], [s], [rad]).
    min_residual : float, optional
        Shortest residual span [s] that is fitted; default one period of the lowest
        f_d the move was planned for (MovePlan or MoveRequest), else
        :data:`DEFAULT_MIN_RESIDUAL`.

    Returns
    -------
    list of RecordedMove
        One per move id, in bag order; ``report`` is None (and ``error`` says why)
        where the samples do not allow an evaluation.
    """
    from zvshape_ros.errors import InputError

    live = {int(r["move_id"]): r for r in run.reports}
    started, ended, order = {}, {}, []
    for ev in run.events:
        mid, kind = int(ev["move_id"]), int(ev["event"])
        if kind == STARTED:
            started.setdefault(mid, ev)
        elif kind in TERMINAL_EVENTS:
            ended.setdefault(mid, ev)  # a repeated (latched) copy is the same move
        else:
            continue
        if mid not in order:
            order.append(mid)
    moves = []
    for mid in order:
        ev = ended.get(mid) or started[mid]
        outcome = TERMINAL_EVENTS[int(ev["event"])] if mid in ended else INCOMPLETE
        start_ns = _stamp(ev)
        duration, error = float(ev["duration"]), ""
        if not (math.isfinite(duration) and duration > 0):
            duration = _plan_duration(run, mid) or math.nan
        stop_time = float(ev.get("stop_time", math.nan)) if mid in ended else math.nan
        if not math.isfinite(stop_time):
            stop_time = _stop_from_setpoints(run, mid, start_ns)
        window = window_for(float(ev["settle_time"]), residual_window)
        period = _plan_period(run, mid)
        if min_residual is not None:
            need, basis = float(min_residual), "as asked"
        elif period is not None:
            need, basis = period, f"one period of the planned f_d, {1 / period:.3f} Hz"
        else:
            need, basis = DEFAULT_MIN_RESIDUAL, "the default without a planned f_d"
        sel = select_samples(run.gyro_stamp_ns, start_ns, duration, window, rest_window) \
            if math.isfinite(duration) else np.zeros(run.gyro_stamp_ns.size, bool)
        data_end = float((int(run.gyro_stamp_ns[sel][-1]) - start_ns) * 1e-9) if sel.any() else math.nan
        report = None
        if not math.isfinite(duration):
            error = "t_f unknown: the event has no duration and the bag no MovePlan of the move"
        elif not sel.any():
            error = "no gyro sample in the bag around the move"
        else:
            try:
                report = evaluate_run(run.gyro_stamp_ns[sel], run.gyro_rate[sel], start_ns,
                                      duration, window, rest_window=rest_window,
                                      settling_threshold=settling_threshold, min_residual=need)
            except InputError as err:
                error = str(err)
            except (IndexError, ValueError) as err:
                error = (f"no finite angle to evaluate ({type(err).__name__}: {err}); "
                         f"see the gap warnings")
        note = report.message if report is not None else ""
        if note and not math.isfinite(report.evaluation.residual_amplitude):  # not fitted
            note += f" ({basis})"
        moves.append(RecordedMove(mid, ev["method"], outcome, start_ns, duration, window, ev,
                                  report, live.get(mid), error, stop_time, data_end, note,
                                  float(need)))
    return moves
