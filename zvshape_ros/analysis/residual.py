"""Residual vibration of one move, from the pendulum angle theta(t).

For a move starting at ``move_start`` and lasting ``duration`` (``t_f``):

* ``peak_transient``: peak ``|theta|`` over ``[move_start, move_start + t_f]``;
* ``residual_peak``: peak ``|theta|`` over the residual window
  ``[t_f + window[0], t_f + window[1]]`` (clipped to the data);
* ``residual_amplitude``: amplitude ``A`` at ``t_f`` of the damped sinusoid
  ``A exp(-sigma (t - t_f)) sin(w (t - t_f) + phi) + baseline`` fitted over the window
  (:func:`zvshape_ros.analysis.identify.best_single_fit`: FFT + damping-grid start,
  ``scipy.optimize.least_squares``; the baseline is offset + drift by default, for the ramp
  a gyro-bias error leaves). The fitted ``fd``, ``zeta`` are reported only when the
  oscillation is identifiable (amplitude >= ``min_snr`` x fit rms and >= 5 standard
  uncertainties, frequency to 5 %); otherwise they are NaN and ``identifiable`` is False
  (a near-perfect move leaves only noise: the amplitude is then small, the frequency meaningless);
* ``settling_time``: time from move start until ``|theta|`` stays below the threshold up to
  the window end; the default threshold is ``settle_fraction`` (5 %) of the larger of the
  two peaks, or give ``settle_threshold`` [rad] (e.g. ``math.radians(0.5)``). NaN (and
  ``settled = False``) if the last analysed sample is still above it.

All angles in rad, times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from zvshape_ros.analysis.identify import SinusoidFit, best_single_fit, is_clear_oscillation
from zvshape_ros.analysis.theta import check_series
from zvshape_ros.errors import InputError


@dataclass(frozen=True)
class MoveEvaluation:
    """What one move left behind (fields as in ``zvshape_interfaces/ResidualReport``).

    ``window_start`` / ``window_end`` are relative to the move start [s], like the message.
    """

    move_start: float
    duration: float
    window_start: float
    window_end: float
    residual_amplitude: float
    residual_phase: float
    residual_peak: float
    peak_transient: float
    settling_time: float
    settling_threshold: float
    settled: bool
    fd: float
    zeta: float
    identifiable: bool
    fit_rms: float
    n_window: int
    fit: SinusoidFit | None = field(default=None, compare=False, repr=False)


def _finite(name, value, limit="a finite number"):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(name, value, limit) from None
    if not math.isfinite(x):
        raise InputError(name, value, limit)
    return x


def evaluate_move(t, theta, move_start, duration, window=(0.0, 3.0), settle_threshold=None,
                  settle_fraction=0.05, baseline=1, f_range=(0.2, 20.0), min_snr=5.0):
    """Evaluate the residual vibration of one move.

    Parameters
    ----------
    t : array_like
        Stamps [s], strictly increasing.
    theta : array_like
        Angle [rad], same length (NaN samples are ignored).
    move_start : float
        Move start [s].
    duration : float
        Move duration t_f [s], > 0.
    window : (float, float)
        Residual window after ``move_start + duration`` [s], ``0 <= window[0] < window[1]``.
    settle_threshold : float, optional
        Absolute settling threshold [rad]; default ``settle_fraction`` x the larger peak.
    settle_fraction : float
        Relative threshold in (0, 1).
    baseline : int
        Baseline polynomial degree of the fit (0 offset, 1 offset + drift).
    f_range : (float, float)
        Frequency range searched by the fit [Hz].
    min_snr : float
        Amplitude / fit-rms ratio needed to call fd, zeta identified.

    Returns
    -------
    MoveEvaluation

    Raises
    ------
    InputError
        Bad arrays, non-finite or out-of-range arguments, or fewer than 20 finite samples
        (or under 0.2 s) in the residual window.

    Examples
    --------
    >>> t = np.arange(0, 5, 1e-3)
    >>> tau = np.clip(t - 1.0, 0, None)
    >>> th = np.where(t > 1.0, 0.02 * np.exp(-1.34 * tau) * np.sin(2 * np.pi * 1.42 * tau), 0.0)
    >>> ev = evaluate_move(t, th, move_start=0.0, duration=1.0)
    >>> round(ev.residual_amplitude, 4), round(ev.fd, 3)
    (0.02, 1.42)
    """
    t, x = check_series(t, theta, "theta")
    t0 = _finite("move_start", move_start)
    tf = _finite("duration", duration, "> 0 s")
    if tf <= 0:
        raise InputError("duration", duration, "> 0 s")
    w0, w1 = (_finite("window", w, "(start, end) with 0 <= start < end") for w in window)
    if not 0 <= w0 < w1:
        raise InputError("window", tuple(window), "(start, end) with 0 <= start < end")
    if not 0 < settle_fraction < 1:
        raise InputError("settle_fraction", settle_fraction, "in (0, 1)")
    t_end = t0 + tf
    ws, we = t_end + w0, min(t_end + w1, float(t[-1]))
    inw = (t >= ws) & (t <= we)
    tw, xw = t[inw], x[inw]
    if tw.size < 20 or tw[-1] - tw[0] < 0.2:
        raise InputError("window", (round(ws, 6), round(we, 6)),
                         ">= 20 samples and 0.2 s of data after t_f", f"{tw.size} samples there")
    trans = (t >= t0) & (t <= t_end)
    peak_transient = float(np.max(np.abs(x[trans]))) if trans.any() else 0.0
    residual_peak = float(np.max(np.abs(xw)))

    fit = best_single_fit(tw, xw, f_range, baseline, t0=t_end)
    m = fit.modes[0]
    identifiable = is_clear_oscillation(m, fit.rms, min_snr) and m.fd_std < 0.05 * m.fd

    thr = float(settle_threshold) if settle_threshold is not None else settle_fraction * max(peak_transient, residual_peak)
    if not thr > 0:
        raise InputError("settle_threshold", settle_threshold, "> 0 rad")
    after = (t >= t0) & (t <= we)
    ta, above = t[after], np.abs(x[after]) > thr
    if not above.any():
        settling, settled = 0.0, True
    elif above[-1]:
        settling, settled = math.nan, False
    else:
        k = int(np.flatnonzero(above)[-1])
        settling, settled = float(ta[k + 1] - t0), True
    return MoveEvaluation(t0, tf, ws - t0, we - t0, m.amplitude, m.phase, residual_peak, peak_transient,
                          settling, thr, settled, m.fd if identifiable else math.nan,
                          m.zeta if identifiable else math.nan, bool(identifiable), fit.rms, int(tw.size), fit)
