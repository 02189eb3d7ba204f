"""Residual per angle and per mode of a two-mode crane, from its two gyros.

After t_f the carriage is at rest and the linearised hook/payload system swings freely:

    theta_j(t) = sum_i 2 Re(V_ji c_i exp(lambda_i tau)) + o_j + d_j tau,    tau = t - t_f,

with the modes' poles ``lambda_i`` and angle shapes ``V_i`` (largest component 1) of
:meth:`zvshape_ros.rig.double_pendulum.DoublePendulumConfig.modes`, and a per-angle offset
and drift (the integrated gyros' bias error). :func:`modal_residual` fits the complex
amplitudes ``c_i`` to both angles at once by linear least squares over the residual
window, so mode 1 and mode 2 are separated by their shapes *and* frequencies. Reported:

- per mode: ``2 |c_i|``, the amplitude at t_f of that mode in the angle it swings most [rad];
- per angle: ``sum_i 2 |V_ji c_i|``, the largest swing that angle can make right after t_f
  (its modal parts in phase) [rad]; for one mode this is the single pendulum's residual
  amplitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zvshape_ros.analysis.theta import integrate_gyro
from zvshape_ros.errors import InputError

ANGLES = ("hook", "payload")


@dataclass(frozen=True)
class ModalResidual:
    """Per-angle and per-mode residual of one move (angles in rad)."""

    angle_residual: tuple
    angle_peak: tuple
    mode_frequencies: tuple
    mode_residual: tuple
    rms: float


def modal_residual(t, thetas, duration, modes, window=3.0, start=0.0):
    """Fit the free two-mode swing after t_f.

    Parameters
    ----------
    t : array_like
        Times [s] (same for every angle), relative to the move start.
    thetas : sequence of array_like
        The angles (hook, payload) [rad].
    duration : float
        t_f [s].
    modes : sequence of PendulumMode
        Poles and shapes (``DoublePendulumConfig.modes()``).
    window : float
        Residual window after t_f [s].
    start : float
        Move start [s] (peaks are taken over ``[start, start + duration]``).

    Returns
    -------
    ModalResidual

    Raises
    ------
    InputError
        Fewer than 20 finite samples in the window.
    """
    t = np.asarray(t, dtype=float)
    th = [np.asarray(x, dtype=float) for x in thetas]
    tf = start + duration
    sel = (t >= tf) & (t <= tf + window)
    for x in th:
        sel &= np.isfinite(x)
    if sel.sum() < 20:
        raise InputError("residual_window", window, "with >= 20 finite samples after t_f")
    tau = t[sel] - tf
    nang = len(th)
    cols = []
    for m in modes:
        e = np.exp(complex(m.pole) * tau)
        for part in (1.0, 1j):  # c = a + j b: 2 Re(V c e) = 2 Re(V e) a - 2 Im(V e) b
            cols.append([2.0 * (complex(v) * part * e).real for v in m.shape[:nang]])
    nm = len(cols)
    n = tau.size
    A = np.zeros((nang * n, nm + 2 * nang))
    for k, col in enumerate(cols):
        for j in range(nang):
            A[j * n:(j + 1) * n, k] = col[j]
    for j in range(nang):
        A[j * n:(j + 1) * n, nm + 2 * j] = 1.0
        A[j * n:(j + 1) * n, nm + 2 * j + 1] = tau
    b = np.concatenate([x[sel] for x in th])
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    rms = float(np.sqrt(np.mean((A @ coef - b) ** 2)))
    c = [complex(coef[2 * i], coef[2 * i + 1]) for i in range(len(modes))]
    mode_res = tuple(2.0 * abs(ci) for ci in c)
    angle_res = tuple(sum(2.0 * abs(complex(m.shape[j]) * ci) for m, ci in zip(modes, c))
                      for j in range(nang))
    move = (t >= start) & (t <= tf)
    peaks = tuple(float(np.nanmax(np.abs(x[move]))) if move.any() else math.nan for x in th)
    return ModalResidual(angle_res, peaks, tuple(float(m.fd) for m in modes), mode_res, rms)


def modal_residual_from_gyros(stamps_ns, rates, start_ns, duration, modes, window=3.0,
                              rest_window=0.5):
    """:func:`modal_residual` from the two gyros' records.

    Parameters
    ----------
    stamps_ns : sequence of numpy.ndarray of int64
        Per gyro, its stamps [ns].
    rates : sequence of numpy.ndarray
        Per gyro, its rates [rad/s].
    start_ns : int
        Move start [ns].

    Each gyro is integrated as the evaluator does (bias from the rest before the start),
    then both angles are put on the hook gyro's time line.
    """
    angles, t_ref = [], None
    for st, r in zip(stamps_ns, rates):
        t = (np.asarray(st, dtype=np.int64) - int(start_ns)) * 1e-9
        g = integrate_gyro(t, np.asarray(r, dtype=float), 0.0, rest_window=rest_window,
                           nominal_period=1e-3)
        if t_ref is None:
            t_ref = t
            angles.append(g.theta)
        else:
            angles.append(np.interp(t_ref, t, g.theta, left=np.nan, right=np.nan))
    if t_ref is None:
        raise InputError("gyros", 0, "two gyro records")
    return modal_residual(t_ref, angles, duration, modes, window)
