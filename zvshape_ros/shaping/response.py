"""Response of the Fig. 2 system (eq. 2) and of n-mode modal systems; metrics (Sec. 4).

The command is replayed as a player would: the designed array (``trajectory.use``)
linearly interpolated between samples (first-order hold).  Each mode is split into
the complex first-order system eta' = p eta + u (p = -zeta w0 + j w_d), discretised
exactly for piecewise-linear u, and

    x = D u + 2 Re(r eta),  r = -p^n / (p - conj p),  D = -1 if n = 2 else 0,

where n = 0, 1, 2 for acceleration, velocity, displacement use: X(s) = -s^n U(s) /
(s^2 + 2 zeta w0 s + w0^2) is proper for each, so a displacement command needs no
numerical second derivative.  After the command, x is the free response 2 Re(r eta_N
e^(p t)): its amplitude 2 |r eta_N| equals sqrt(x^2 + ((x' + zeta w0 x)/w_d)^2).
"""

from __future__ import annotations

import numpy as np

from zvshape_ros.errors import InputError

from ._numeric import first_order
from .foh import foh_coeffs, foh_row
from .modes import Mode, as_modes
from .quadrature import moments
from .shapers import METHODS, build_kernel

_ORDER = {"acceleration": 0, "velocity": 1, "displacement": 2}


def _mode_eta(u, h, p):
    lam, alpha, beta = foh_coeffs(p, h)
    eta = first_order(beta, alpha, lam, u.astype(complex))
    # the recursion starts from eta_0 = beta u_0; the true state at t = 0 is 0.
    if u[0] == 0:
        return eta
    return eta - beta * u[0] * np.exp(np.arange(len(u)) * (p * h))


def _input(trajectory, t_end):
    u = np.asarray(trajectory.command, dtype=float)
    h = 1.0 / trajectory.rate
    t = trajectory.t
    if t_end is not None and t_end > t[-1]:
        extra = int(np.ceil((t_end - t[-1]) * trajectory.rate - 1e-9))
        u = np.concatenate([u, np.zeros(extra)])
        t = np.arange(len(u)) * h
    return t, u, h


def model_response(trajectory, modes=None, t_end=None, weights=None):
    """Relative response x(t) of each mode to the command (eq. 2 per mode).

    Parameters
    ----------
    trajectory : Trajectory
    modes : Mode or sequence of Mode, optional
        The system (default: the design's modes).
    t_end : float, optional
        End of the simulation (s); the command is zero (held) after t_f.
    weights : sequence of float, optional
        Modal participation factors for the summed output (default 1 each).

    Returns
    -------
    t : ndarray
    x : ndarray, shape (n_modes, len(t))
        Per-mode responses; ``x.T @ weights`` is the summed output.

    Examples
    --------
    >>> from zvshape_ros.shaping import design_move, Mode
    >>> tr = design_move("zv", modes=Mode(1.0, 0.1), duration=1.2)
    >>> t, x = model_response(tr, t_end=3.0)
    >>> x.shape[0], bool(abs(x[0, -1]) < 1e-12)
    (1, True)
    """
    modes = as_modes(trajectory.modes if modes is None else modes)
    t, u, h = _input(trajectory, t_end)
    n = _ORDER[trajectory.use]
    xs = []
    for m in modes:
        p = m.pole
        eta = _mode_eta(u, h, p)
        r = -p ** n / (p - np.conj(p))
        x = 2.0 * (r * eta).real
        if n == 2:
            x = x - u
        xs.append(x)
    return t, np.array(xs)


def residual_amplitudes(trajectory, modes=None):
    """Free-vibration amplitude of each mode at the end of the command, 2 |r eta_N| (m)."""
    modes = as_modes(trajectory.modes if modes is None else modes)
    u = np.asarray(trajectory.command, dtype=float)
    h = 1.0 / trajectory.rate
    n = _ORDER[trajectory.use]
    out = []
    for m in modes:
        p = m.pole
        eta_n = foh_row(len(u), h, p) @ u
        out.append(2.0 * abs(p ** n / (p - np.conj(p)) * eta_n))
    return np.array(out)


def laplace_at_poles(trajectory, modes=None):
    """Y(s1) = int y(t) e^(-s1 t) dt of the designed (interpolated) command, eq. (3).

    Zero at every pole is the necessary and sufficient condition for zero residual.
    """
    modes = as_modes(trajectory.modes if modes is None else modes)
    u = np.asarray(trajectory.command, dtype=float)
    h = 1.0 / trajectory.rate
    T = trajectory.t[-1]
    return np.array([np.exp(-m.pole * T) * (foh_row(len(u), h, m.pole) @ u) for m in modes])


def predict(trajectory, modes=None):
    """Peak |x| during the command and residual amplitude after it, per mode and worst.

    Returns
    -------
    dict
        ``peak_transient`` (max over modes of max |x| on 0 <= t <= t_N), ``residual``
        (max over modes), and per-mode lists ``peak_transient_modes``, ``residual_modes``.
    """
    _, x = model_response(trajectory, modes)
    peaks = np.max(np.abs(x), axis=1)
    res = residual_amplitudes(trajectory, modes)
    return {"peak_transient": float(peaks.max()), "residual": float(res.max()),
            "peak_transient_modes": peaks.tolist(), "residual_modes": res.tolist()}


def sensitivity(trajectory, ratios, mode=None):
    """Residual amplitude (m) when the true f0 is ``ratio`` x the design's (same zeta).

    Parameters
    ----------
    trajectory : Trajectory
    ratios : array_like
        Frequency ratios f_true / f_design.
    mode : Mode, optional
        The design mode to perturb (default the first).

    Returns
    -------
    ndarray
        Residual amplitude for each ratio.
    """
    mode = trajectory.modes[0] if mode is None else mode
    return np.array([residual_amplitudes(trajectory, Mode(mode.f0 * r, mode.zeta))[0]
                     for r in np.atleast_1d(ratios)])


def feasible_slope(method, mode, unshaped="versine", **options):
    """Boundary dy/dt(t_f) / y(t_f) of the velocity-distance region (Sec. 4.3), 1/s.

    Computed from the method's kernel with an impulse as u_a: Delta v = int K and
    Delta y = int (L - t) K.  For input i (``proposed_i``, eq. 11) the design multiplies
    by e^(-zeta w0 t) after the convolution, so the limit shape is K(t) e^(-zeta w0 t): the
    damped pulse of eq. (32), the same boundary as ``proposed``.  Closed forms: eq. (31)
    for ZV, eq. (35) for the proposed pulse designs; designs are feasible when
    distance/velocity_change > 1/slope.
    """
    k = build_kernel(method, (mode,), options.get("base", "pulse"), options.get("oat_delay"))
    post = mode.decay if METHODS[method].input_i else 0.0
    if k.is_impulsive:
        i0 = np.sum(k.weights)
        i1 = np.sum(k.weights * (k.length - k.times))
    else:
        i0, i1 = moments(lambda t: k.evaluate(t) * np.exp(-post * t), k.times, k.length)
    if i1 <= 0:
        raise InputError("method", method, "a shaper with positive first moment")
    return float(i0 / i1)


def zv_slope_eq31(mode):
    """Eq. (31): dy/dt(t_f) = 2 f0 sqrt(1 - zeta^2) (1 + e^(-pi zeta/sqrt(1-zeta^2))) y(t_f)."""
    q = np.sqrt(1 - mode.zeta ** 2)
    return 2 * mode.f0 * q * (1 + np.exp(-np.pi * mode.zeta / q))


def proposed_slope_eq35(mode):
    """Eq. (35) for the damped pulse (zeta > 0); the zeta -> 0 limit is 2 f_d."""
    z = mode.zeta
    q = np.sqrt(1 - z * z)
    if z == 0:
        return 2 * mode.fd
    e = np.exp(2 * np.pi * z / q)
    return z * 2 * np.pi * mode.f0 * q * (e - 1) / ((2 * np.pi * z - q) * e + q)
