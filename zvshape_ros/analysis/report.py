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
    """Angle series and evaluation of one move (angles in rad, times relative to the start)."""

    t: np.ndarray
    theta: np.ndarray
    bias: float
    bias_samples: int
    gaps: tuple
    evaluation: MoveEvaluation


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


def evaluate_run(stamps_ns, rates, start_ns, duration, window, *, rest_window=0.5,
                 settling_threshold=math.radians(0.5)):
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

    Returns
    -------
    RunReport

    Raises
    ------
    zvshape_ros.shaping.errors.ShapingError
        Too few samples, non-increasing stamps, bad arguments.
    """
    t = (np.asarray(stamps_ns, dtype=np.int64) - int(start_ns)) * 1e-9
    gyro = integrate_gyro(t, np.asarray(rates, dtype=float), 0.0, rest_window=rest_window,
                          nominal_period=1e-3)
    evaluation = evaluate_move(t, gyro.theta, 0.0, duration, window=(0.0, window),
                               settle_threshold=settling_threshold)
    return RunReport(t, gyro.theta, gyro.bias, gyro.bias_samples, gyro.gaps, evaluation)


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


TERMINAL_EVENTS = {2: "finished", 3: "cancelled", 4: "aborted"}  # MoveEvent constants


@dataclass(frozen=True)
class RecordedMove:
    """A move found in a bag: its end event, the recomputed report and the live one."""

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


def _stamp(msg):
    stamp = msg["header"]["stamp"]
    return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"])


def moves_from_run(run, *, rest_window=0.5, residual_window=3.0,
                   settling_threshold=math.radians(0.5)):
    """Re-evaluate every move of a loaded bag (:func:`zvshape_ros.analysis.bags.load_run`).

    Uses the move events the player recorded (start stamp, t_f, settle time) and the same
    sample selection and evaluation as the live evaluator node.

    Returns
    -------
    list of RecordedMove
        One per terminal move event, in bag order; ``report`` is None (and ``error`` says
        why) where the samples do not allow an evaluation.
    """
    from zvshape_ros.shaping.errors import ShapingError

    live = {int(r["move_id"]): r for r in run.reports}
    moves = []
    for ev in run.events:
        if int(ev["event"]) not in TERMINAL_EVENTS:
            continue
        start_ns = _stamp(ev)
        window = window_for(float(ev["settle_time"]), residual_window)
        sel = select_samples(run.gyro_stamp_ns, start_ns, float(ev["duration"]), window,
                             rest_window)
        report, error = None, ""
        try:
            report = evaluate_run(run.gyro_stamp_ns[sel], run.gyro_rate[sel], start_ns,
                                  float(ev["duration"]), window, rest_window=rest_window,
                                  settling_threshold=settling_threshold)
        except ShapingError as err:
            error = str(err)
        moves.append(RecordedMove(int(ev["move_id"]), ev["method"],
                                  TERMINAL_EVENTS[int(ev["event"])], start_ns,
                                  float(ev["duration"]), window, ev, report,
                                  live.get(int(ev["move_id"])), error))
    return moves
