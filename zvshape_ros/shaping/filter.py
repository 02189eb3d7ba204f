"""Shape any multi-joint trajectory: its path convolved with a method's kernel (ROS-free).

A trajectory (a ``trajectory_msgs/JointTrajectory`` as plain arrays: waypoint times, one
position per joint and waypoint) is read as the path p(t) that interpolates its positions
*linearly* between waypoints and holds the first and last position before and after
(given velocities are checked but not used: a linear path is what the waypoints alone
say, and it is what the convolution keeps exact).  Each joint is shaped alone,

    y(t) = [K ⊗ p](t) / G,     G = int K                               (eqs. 12, 23)

with K the kernel of ``shapers.build_kernel`` (the proposed method's damped rescaled base
u_b(t) e^(-zeta w0 t) of eq. (6), or a ZV/ZVD/EI/negative ZV/OAT impulse train) for all
the modes at once.  Dividing by G keeps every constant, so the end position is the input's
exactly; the path ends ``added_duration`` = the kernel's length later.

How it is computed: for an impulse train, y = sum_j w_j p(t - tau_j) (exact).  For a regular
kernel, p'' = sum_i dv_i delta(t - t_i) (the slope changes at the waypoints), so

    y(t) = p(t - mu) + sum_i dv_i D(t - t_i) / G,    D(s) = K2(s) - G (s - mu)_+,

K2 the second running integral of K (closed form: the kernel's exponential polynomial
convolved with a ramp, ``kernels.conv_terms``) and mu its centroid; D vanishes outside
[0, L], so only waypoints less than one kernel length back cost anything and nothing
cancels over a long trajectory.

Sampling: t_k = t_0 + k / rate up to the first grid time at or after the path's end.  A
player replays samples with linear interpolation, which is not the continuous path: for
the zero-vibration methods the samples then get the design's sampled-zero correction
(a windowed damped sinusoid per mode, O((w h)^2) of the travel, reported as
``correction``) that makes the first-order-hold replay leave no residual, exactly as
``design_move`` does for its own moves.

Refused with an :class:`~zvshape_ros.errors.InputError` naming the request field
(``trajectory.points[3].time_from_start``, ``trajectory.joint_names[1]``, ``method``, ...):
fewer than 2 points, times not strictly increasing, rows of the wrong length, NaN/inf,
unknown or repeated joint names, and a shaped path beyond the carriage limits of
``request.Limits`` (stroke, velocity, acceleration with a velocity jump counted as jump x
rate, duration, samples) -- the same limits PlanMove applies.
"""

from __future__ import annotations

import dataclasses
import math
from math import factorial

import numpy as np

from zvshape_ros.errors import InputError

from .design import POLE_MERGE, RATE_FACTOR
from .foh import foh_row
from .kernels import conv_terms
from .modes import MEASURED_MODE, Mode
from .request import MAX_REQUEST_IMPULSES, Limits
from .shapers import METHODS, build_kernel

#: Methods that are a linear time-invariant filter of the path (``proposed_i`` multiplies
#: the exponential after the convolution, eq. 11: no kernel to convolve an arbitrary path with).
FILTER_METHODS = tuple(m for m, rec in METHODS.items() if not rec.input_i)
#: Most joints in one trajectory.
MAX_JOINTS = 16
#: Work bound of the regular-kernel sum: (sample, waypoint) pairs within one kernel
#: length, times the kernel's terms (about 1 s of numpy at this bound).
MAX_PAIR_WORK = 30_000_000
_CHUNK = 200_000  # (pair x impulse) elements evaluated at once


@dataclasses.dataclass(frozen=True)
class ShapedPath:
    """A shaped multi-joint path sampled at ``rate``.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times (s), t[0] = the input's first waypoint time, spacing 1/rate.
    positions, velocities : ndarray, shape (n, joints)
        Shaped positions (m; the correction included) and the continuous path's
        velocities (m/s).
    accelerations : ndarray, shape (n, joints), or None
        The continuous path's accelerations (m/s^2); None for impulse shapers, whose path
        has velocity steps (Dirac accelerations).
    added_duration : float
        What the shaper adds to the input's duration (s): the kernel's length.
    input_duration : float
        Last minus first waypoint time (s).
    correction : float
        Largest |sampled-zero correction| applied to a position (m); 0 if none.
    method, base : str
    modes : tuple of Mode
    rate : float
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray | None
    added_duration: float
    input_duration: float
    correction: float
    method: str
    base: str
    modes: tuple
    rate: float

    @property
    def duration(self):
        """Shaped duration, first to last sample (s): input + added, rounded up to a sample."""
        return float(self.t[-1] - self.t[0])


# --------------------------------------------------------------------------- checks
def check_trajectory(joint_names, points, known_joints=None, max_points=100_001):
    """Validated arrays of a trajectory given as plain Python values, or an InputError.

    Parameters
    ----------
    joint_names : sequence of str
    points : sequence of (float, sequence, sequence)
        Per waypoint: time from start (s), positions (one per joint), velocities (empty or
        one per joint).
    known_joints : sequence of str, optional
        The joints the shaper drives; None accepts any name.
    max_points : int

    Returns
    -------
    (times, positions) : ndarray (m,), ndarray (m, joints)

    Examples
    --------
    >>> check_trajectory(["carriage"], [(0.0, [0.0], []), (0.0, [0.1], [])])
    Traceback (most recent call last):
    ...
    zvshape_ros.errors.InputError: trajectory.points[1].time_from_start = 0.0: must be > 0.0 s, the time of point 0 (times strictly increasing)
    """
    names = list(joint_names)
    if not 1 <= len(names) <= MAX_JOINTS:
        raise InputError("trajectory.joint_names", names, f"1 to {MAX_JOINTS} joint names")
    for i, n in enumerate(names):
        if known_joints is not None and n not in known_joints:
            raise InputError(f"trajectory.joint_names[{i}]", n,
                             f"one of the shaper's joints {list(known_joints)}")
        if names.index(n) != i:
            raise InputError(f"trajectory.joint_names[{i}]", n, "a name not given before")
    if not 2 <= len(points) <= max_points:
        raise InputError("trajectory.points", f"{len(points)} points",
                         f"2 to {max_points} points (the start and the end at least)")
    times = np.empty(len(points))
    pos = np.empty((len(points), len(names)))
    for k, (tk, p, v) in enumerate(points):
        where = f"trajectory.points[{k}]"
        if not math.isfinite(tk):
            raise InputError(f"{where}.time_from_start", tk, "finite")
        if k and tk <= times[k - 1]:
            raise InputError(f"{where}.time_from_start", tk, f"> {float(times[k - 1])!r} s, the time "
                             f"of point {k - 1} (times strictly increasing)")
        times[k] = tk
        for field, row, optional in (("positions", p, False), ("velocities", v, True)):
            if len(row) != len(names) and not (optional and len(row) == 0):
                raise InputError(f"{where}.{field}", f"{len(row)} values",
                                 f"{len(names)} values, one per joint"
                                 + (" (or none)" if optional else ""))
            for j, x in enumerate(row):
                if not math.isfinite(x):
                    raise InputError(f"{where}.{field}[{j}]", x, "finite")
        pos[k] = p
    return times, pos


def _check_request(method, modes, rate, limits, base):
    if method not in METHODS:
        raise InputError("method", method, f"one of {', '.join(FILTER_METHODS)}")
    if method not in FILTER_METHODS:
        raise InputError("method", method, f"one of {', '.join(FILTER_METHODS)}",
                         "input i (eq. 11) applies the exponential after the convolution: "
                         "not a filter of an arbitrary path")
    if not 1 <= len(modes) <= limits.max_modes:
        raise InputError("mode_frequencies", [m.fd for m in modes],
                         f"1 to max_modes = {limits.max_modes} modes")
    if not (math.isfinite(rate) and 0 < rate <= limits.max_sample_rate):
        raise InputError("sample_rate", rate, f"in (0, {limits.max_sample_rate:g}] Hz")
    fmax = max(m.fd for m in modes)
    if rate < RATE_FACTOR * fmax:
        raise InputError("sample_rate", rate, f">= {RATE_FACTOR * fmax:g} Hz "
                         f"({RATE_FACTOR:g} x the highest f_d {fmax:g} Hz)")
    count = METHODS[method].impulses_per_mode(base) ** len(modes)
    if count > MAX_REQUEST_IMPULSES:
        raise InputError("mode_frequencies", [m.fd for m in modes], f"fewer modes for {method}",
                         f"its kernel would have {count} impulses > {MAX_REQUEST_IMPULSES}")


# --------------------------------------------------------------------------- kernel sums
def _eval_terms(terms, s):
    """Re sum c s^q e^(lam s) / q! for s >= 0, 0 before (s: any shape)."""
    out = np.zeros(s.shape)
    pos = s >= 0.0
    sp = np.where(pos, s, 0.0)
    for c, q, lam in terms:
        out += (c * sp ** q * np.exp(lam * sp)).real / factorial(q)
    return np.where(pos, out, 0.0)


class _Integrals:
    """K and its running integrals K1, K2 of a regular kernel, in closed form."""

    def __init__(self, kernel):
        self.k = kernel
        self.terms = {0: kernel.terms,
                      1: conv_terms(kernel.terms, ((1.0 + 0j, 0, 0j),)),   # ⊗ step
                      2: conv_terms(kernel.terms, ((1.0 + 0j, 1, 0j),))}   # ⊗ ramp
        L = np.array([kernel.length])
        self.G = float(self(1, L)[0])
        self.mu = kernel.length - float(self(2, L)[0]) / self.G

    def __call__(self, order, s):
        s = np.asarray(s, dtype=float)
        out = np.zeros(s.shape)
        for tau, w in zip(self.k.times, self.k.weights):
            out += w * _eval_terms(self.terms[order], s - tau)
        return out

    def D(self, order, s):
        """d^order/ds^order of D(s) = K2(s) - G (s - mu)_+ (order 0, 1; 2 gives K)."""
        if order == 0:
            return self(2, s) - self.G * np.maximum(s - self.mu, 0.0)
        if order == 1:
            return self(1, s) - self.G * (s >= self.mu)
        return self(0, s)

    @property
    def work(self):
        return len(self.k.times) * max(len(t) for t in self.terms.values())


def _interp(t, times, values, slope=False):
    """p(t) (or p'(t), right-continuous) of the linear path, held outside the waypoints."""
    if not slope:
        return np.stack([np.interp(t, times, values[:, j]) for j in range(values.shape[1])], 1)
    v = np.diff(values, axis=0) / np.diff(times)[:, None]
    v = np.vstack([np.zeros((1, values.shape[1])), v, np.zeros((1, values.shape[1]))])
    return v[np.searchsorted(times, t, side="right")]


def _pairs(t, times, L):
    """(sample index, waypoint index) of every sample within (t_i, t_i + L) of a waypoint."""
    lo = np.searchsorted(t, times, side="right")
    hi = np.searchsorted(t, times + L, side="left")
    n = np.maximum(hi - lo, 0)
    wp = np.repeat(np.arange(len(times)), n)
    start = np.repeat(lo - np.concatenate([[0], np.cumsum(n)[:-1]]), n)
    return start + np.arange(n.sum()), wp


def _regular(t, times, pos, integrals, orders):
    """(y, y', y'') at t of the regular-kernel path (the orders asked for, else None)."""
    I = integrals
    out = {0: _interp(t - I.mu, times, pos), 1: _interp(t - I.mu, times, pos, slope=True),
           2: np.zeros((len(t), pos.shape[1]))}
    v = np.diff(pos, axis=0) / np.diff(times)[:, None]
    dv = np.diff(np.vstack([np.zeros((1, pos.shape[1])), v, np.zeros((1, pos.shape[1]))]), axis=0)
    si, wi = _pairs(t, times, I.k.length)
    step = max(1, _CHUNK // len(I.k.times))
    for a in range(0, len(si), step):
        s_idx, w_idx = si[a:a + step], wi[a:a + step]
        s = t[s_idx] - times[w_idx]
        for order in orders:
            d = I.D(order, s) / I.G
            for j in range(pos.shape[1]):
                out[order][:, j] += np.bincount(s_idx, weights=d * dv[w_idx, j], minlength=len(t))
    return [out[k] if k in orders else None for k in range(3)]


# --------------------------------------------------------------------------- correction
def _zero_residual(y, t, modes):
    """Windowed damped sinusoids added to y (n, joints) so that a first-order-hold replay
    of the samples leaves every mode at rest after the end (see ``foh``).

    With eta' = p eta + y the mode's complex state, at rest on y_0 before the start and
    wanted at rest on y_e after the end: sum_j c_j y_j = (e^(p T) y_0 - y_e) / p.
    """
    h = t[1] - t[0]
    tt = t - t[0]
    T = tt[-1]
    win = np.sin(np.pi * tt / T) ** 2
    rows, cols, poles = [], [], []
    for m in modes:
        if any(abs(m.pole - p) <= POLE_MERGE * abs(p) for p in poles):
            continue
        poles.append(m.pole)
        c = foh_row(len(t), h, m.pole)
        rows.append(c)
        env = np.exp(m.decay * (tt - (T if m.decay * T > 300.0 else 0.0)))
        cols += [win * env * np.cos(m.wd * tt), win * env * np.sin(m.wd * tt)]
    R = np.concatenate([[c.real, c.imag] for c in rows])
    Phi = np.array(cols).T
    M = R @ Phi
    out = y.copy()
    for j in range(y.shape[1]):
        want = []
        for c, p in zip(rows, poles):
            e = (np.exp(p * T) * y[0, j] - y[-1, j]) / p - c @ y[:, j]
            want += [e.real, e.imag]
        if np.linalg.cond(M) < 1e12:
            coef = np.linalg.solve(M, np.array(want))
        else:  # near-equal poles beyond POLE_MERGE: least squares keeps it small
            coef = np.linalg.lstsq(M, np.array(want), rcond=1e-13)[0]
        out[:, j] += Phi @ coef
    return out


# --------------------------------------------------------------------------- the filter
def shape_path(times, positions, method="proposed", modes=(MEASURED_MODE,),
               rate=1000.0, limits=None, base="pulse", oat_delay=None):
    """The path through ``positions`` at ``times`` shaped by ``method`` for ``modes``.

    Parameters
    ----------
    times : array_like, shape (m,)
        Waypoint times (s), strictly increasing (``check_trajectory`` checks).
    positions : array_like, shape (m, joints)
        Positions per waypoint and joint (m).
    method : str
        One of ``FILTER_METHODS``.
    modes : sequence of Mode
        Default: ``MEASURED_MODE`` (f_d = 1.42 Hz, zeta = 0.15).
    rate : float
        Sample rate of the result (Hz), >= 20 x the highest f_d.
    limits : request.Limits, optional
        Carriage limits every joint's shaped path must keep (default ``Limits()``).
    base : str
        Base u_b of the proposed methods.
    oat_delay : float, optional
        OAT delay T (s), default 0.2/f0.

    Returns
    -------
    ShapedPath

    Raises
    ------
    InputError
        A method that is not a filter, bad modes or rate, too much work or a path beyond
        the limits (field named as in the ShapeTrajectory request).

    Examples
    --------
    >>> sp = shape_path([0.0, 1.0, 2.0], [[0.0], [0.2], [0.3]], "zv", [Mode(1.0, 0.0)], 100.0)
    >>> sp.added_duration, sp.duration, float(sp.positions[-1, 0])
    (0.5, 2.5, 0.3)
    """
    limits = Limits() if limits is None else limits
    times = np.asarray(times, dtype=float)
    pos = np.asarray(positions, dtype=float).reshape(len(times), -1)
    modes = tuple(modes)
    rate = float(rate)
    _check_request(method, modes, rate, limits, base)
    kernel = build_kernel(method, modes, base=base, delay=oat_delay)
    L = float(kernel.length)
    span = float(times[-1] - times[0])
    n = int(math.ceil((span + L) * rate - 1e-9)) + 1
    if n > limits.max_samples or (n - 1) / rate > limits.max_duration + 1e-9:
        raise InputError("trajectory.points", f"{span:.6g} s", "a shorter trajectory or a lower "
                         "sample_rate", f"shaped: {(n - 1) / rate:.6g} s, {n} samples; limits "
                         f"max_duration {limits.max_duration:g} s, max_samples {limits.max_samples}")
    t = times[0] + np.arange(n) / rate
    if kernel.is_impulsive:
        w = kernel.weights / np.sum(kernel.weights)
        y = sum(wj * _interp(t - tj, times, pos) for tj, wj in zip(kernel.times, w))
        vel = sum(wj * _interp(t - tj, times, pos, slope=True) for tj, wj in zip(kernel.times, w))
        acc = None
    else:
        integrals = _Integrals(kernel)
        pairs = int(np.sum(np.searchsorted(t, times + L) - np.searchsorted(t, times, "right")))
        if pairs * integrals.work > MAX_PAIR_WORK:
            raise InputError("trajectory.points", f"{len(times)} points", "fewer waypoints "
                             f"within one kernel length ({L:.4g} s) of each other",
                             f"{pairs} sample-waypoint pairs x {integrals.work} kernel terms > "
                             f"{MAX_PAIR_WORK}; resample the trajectory or use an impulse shaper")
        y, vel, acc = _regular(t, times, pos, integrals, (0, 1, 2))
    y[t >= times[-1] + L] = pos[-1]  # the continuous path is there, exactly
    correction = 0.0
    if METHODS[method].zero_vibration and n > 2:
        shaped = _zero_residual(y, t, modes)
        correction = float(np.max(np.abs(shaped - y)))
        y = shaped
    y[0], y[-1] = pos[0], pos[-1]
    out = ShapedPath(t, y, vel, acc, L, span, correction, method, base, modes, rate)
    check_limits(out, limits)
    return out


def check_limits(sp, limits):
    """The shaped samples of every joint within the carriage limits, as PlanMove's.

    Velocity and acceleration are those of the first-order-hold replay, one held sample
    before and after included (the carriage starts and ends at rest): a velocity jump
    counts as jump x rate.
    """
    y = np.vstack([sp.positions[:1], sp.positions, sp.positions[-1:]])
    v = np.diff(y, axis=0) * sp.rate
    a = np.diff(v, axis=0) * sp.rate
    for j in range(y.shape[1]):
        where = f"trajectory.points[*].positions[{j}]"
        low, high = float(np.min(y[:, j])), float(np.max(y[:, j]))
        if low < limits.stroke_min - 1e-12 or high > limits.stroke_max + 1e-12:
            raise InputError(where, f"[{low:.4g}, {high:.4g}] m shaped", "inside the stroke "
                             f"[{limits.stroke_min:g}, {limits.stroke_max:g}] m",
                             f"{sp.method} reaches them")
        pv = float(np.max(np.abs(v[:, j])))
        if pv > limits.max_velocity:
            k = int(np.argmax(np.abs(v[:, j])))
            raise InputError(where, f"{pv:.4g} m/s shaped at t = {sp.t[min(k, len(sp.t) - 1)]:.4g} s",
                             f"<= max_velocity {limits.max_velocity:g} m/s", "a slower trajectory")
        pa = float(np.max(np.abs(a[:, j])))
        if pa > limits.max_acceleration:
            k = int(np.argmax(np.abs(a[:, j])))
            raise InputError(where, f"{pa:.4g} m/s^2 shaped at t = {sp.t[k]:.4g} s",
                             f"<= max_acceleration {limits.max_acceleration:g} m/s^2",
                             "a velocity step of the linear path counts as step x rate; a "
                             "smoother trajectory, or the proposed method, whose kernel "
                             "smooths the steps")
