"""design_move: one shaped command, sampled, as consistent position/velocity/acceleration."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq

from . import core
from .core import Mode, as_modes, make_unshaped  # noqa: F401 - Mode: the doctests
from .errors import ShapingError
from .shapers import METHODS

USES = ("velocity", "acceleration", "displacement")
RATE_FACTOR = 20.0  # the sample rate must be >= 20 x the highest f_d (>= 20 samples per period)
SIGN_TOL = 1e-4  # acceleration values below 1e-4 x its scale count as zero for sign changes


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A sampled command, t_k = k / rate for k = 0..N with t_N = ceil(duration*rate)/rate.

    The designed shape is the array named by ``use``; it is what a 1 kHz player replays
    with linear interpolation (first-order hold).  For zero-vibration methods its samples
    carry an exact discrete zero at every pole under that interpolation (see
    ``design_move``).  The other two arrays are the analytic integrals/derivatives of the
    continuous design (integrals by Gauss quadrature between breakpoints, derivatives on
    u_a, Sec. 3.1).  Where the acceleration contains Dirac impulses (an impulse shaper
    with a trapezium used as displacement, or a pulse used as velocity) ``acceleration``
    holds the regular part and ``acceleration_impulses`` the (time, m/s) impulses.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    duration: float
    unshaped_duration: float
    rate: float
    method: str
    unshaped: str
    use: str
    modes: tuple
    amplitude: float
    acceleration_impulses: tuple = ()
    base: str = "pulse"

    @property
    def command(self):
        """The designed (used) array."""
        return {"displacement": self.position, "velocity": self.velocity,
                "acceleration": self.acceleration}[self.use]

    @property
    def peak_velocity(self):
        return float(np.max(np.abs(self.velocity)))

    @property
    def peak_acceleration(self):
        return float(np.max(np.abs(self.acceleration)))

    @property
    def acceleration_sign_changes(self):
        """Sign changes of the command acceleration, impulses included in time order.

        Values with magnitude <= 1e-4 x scale count as zero (they neither start nor break
        a run), scale = max(peak regular acceleration, largest impulse x rate).
        """
        imp = np.array(self.acceleration_impulses, dtype=float).reshape(-1, 2)
        scale = max(float(np.max(np.abs(self.acceleration))),
                    float(np.max(np.abs(imp[:, 1]), initial=0.0)) * self.rate)
        ev_t = np.concatenate([self.t, imp[:, 0]])
        ev_v = np.concatenate([self.acceleration, imp[:, 1] * self.rate])
        order = np.argsort(ev_t, kind="stable")
        v = ev_v[order]
        s = np.sign(v[np.abs(v) > SIGN_TOL * scale])
        return int(np.count_nonzero(s[1:] != s[:-1]))

    def metrics(self):
        """Dict of scalar metrics of the command itself."""
        return {"duration": self.duration, "unshaped_duration": self.unshaped_duration,
                "final_position": float(self.position[-1]), "final_velocity": float(self.velocity[-1]),
                "peak_velocity": self.peak_velocity, "peak_acceleration": self.peak_acceleration,
                "acceleration_sign_changes": self.acceleration_sign_changes}


def _check_name(field, value, valid):
    if value not in valid:
        raise ShapingError(field, value, f"one of {', '.join(valid)}")


def _finite(field, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ShapingError(field, value, "a finite number") from None
    if not math.isfinite(v):
        raise ShapingError(field, value, "a finite number")
    return v


def build_kernel(method, modes, base="pulse", oat_delay=None):
    """The multi-mode kernel of ``method``: the single-mode kernels convolved (eq. 23)."""
    rec = METHODS[method]
    k = None
    for m in modes:
        km = rec.kernel(m, base=base, oat_delay=oat_delay)
        k = km if k is None else core.convolve(k, km)
    return k


class _Shape:
    """Evaluator of d^k/dt^k of the (unit-amplitude) designed shape, k = 0, 1, 2."""

    def __init__(self, kernel, ua, post_decay=0.0):
        self.kernel, self.ua, self.a = kernel, ua, post_decay
        self.length = kernel.length + ua.ta
        bps = core.shape_breakpoints(kernel, ua)
        self.breakpoints = bps
        self._forms = {}  # closed forms of d^k/dt^k [K ⊗ u_a] (Dirac part excluded)
        self._full = {}  # closed forms of d^k/dt^k of the whole shape, or None

    def form(self, k):
        """Closed form of d^k/dt^k of the shape (post-decay included), or None.

        k = 0 from ``core.closed_form`` (times e^(-a t) for input i); k >= 1 by exact
        differentiation of the coefficients while u_a^(k) has no Dirac impulses (those
        make the derivative of the k-1 form differ from the regular part returned here).
        """
        if k not in self._full:
            f = None
            if not self.kernel.is_impulsive:
                if k == 0:
                    f = core.closed_form(self.kernel, self.ua, 0)
                    self._forms[0] = f
                    if f is not None and self.a != 0.0:
                        f = f.times_exp(self.a).checked()
                elif not len(self.ua.impulses(k)[0]):
                    prev = self.form(k - 1)
                    f = None if prev is None else prev.derivative().checked()
            self._full[k] = f
        return self._full[k]

    def running_integrals(self, t, scale=1.0):
        """(int_0^t s, int_0^t int_0 s) at ``t`` for s = scale x shape, closed form, or None."""
        f = self.form(0)
        j1 = None if f is None else f.integral()
        j1 = None if j1 is None else j1.checked()
        j2 = None if j1 is None else j1.integral()
        j2 = None if j2 is None else j2.checked()
        if j2 is None:
            return None
        return scale * j1(t), scale * j2(t)

    def _g(self, k, t):
        """d^k/dt^k [K ⊗ u_a] (closed form built once per k, else quadrature)."""
        if self.kernel.is_impulsive:
            return core.shape_derivative(self.kernel, self.ua, k, t)
        if k not in self._forms:
            self._forms[k] = core.closed_form(self.kernel, self.ua, k)
        return core.shape_derivative(self.kernel, self.ua, k, t, form=self._forms[k])

    def __call__(self, t, k=0):
        t = np.asarray(t, dtype=float)
        f = self.form(k)
        if f is not None:
            return f(t)
        if self.a == 0.0:
            return self._g(k, t)
        # input i, eq. (11): e^(-a t) g(t); Leibniz puts derivatives on g = u_b ⊗ u_a.
        e = np.exp(-self.a * t)
        out = np.zeros_like(t)
        for i in range(k + 1):
            out += math.comb(k, i) * (-self.a) ** (k - i) * self._g(i, t)
        return e * out

    def impulses(self, k):
        times, w = core.shape_impulses(self.kernel, self.ua, k)
        return times, w * np.exp(-self.a * times)


def _sampled_zero_correction(g, t, modes, rows_extra):
    """Smallest smooth change of the samples g giving an exact discrete zero at every pole.

    A first-order-hold replay of samples g_j leaves the free mode amplitude
    eta_N = sum_j c_j g_j (see ``response``); the correction is a combination of windowed
    damped sinusoids (one pair per mode) plus windowed 1 and t, chosen so that every
    eta_N vanishes and the integral (and, for acceleration use, the first moment) of the
    interpolated command is unchanged.  Its size is the interpolation error, O((w h)^2).
    """
    from .response import foh_row

    h = t[1] - t[0]
    T = t[-1]
    win = np.sin(np.pi * t / T) ** 2
    cols, rows, rhs = [], [], []
    for m in modes:
        c = foh_row(len(t), h, m.pole)
        val = c @ g
        rows += [c.real, c.imag]
        rhs += [-val.real, -val.imag]
        env = np.exp(m.decay * t)
        cols += [win * env * np.cos(m.wd * t), win * env * np.sin(m.wd * t)]
    for r, basis in rows_extra:
        rows.append(r)
        rhs.append(0.0)
        cols.append(win * basis)
    R = np.array(rows)
    Phi = np.array(cols).T
    M = R @ Phi
    coef = np.linalg.solve(M, np.array(rhs))
    return Phi @ coef


def design_move(method="proposed", *, unshaped="versine", use="velocity", modes, distance=None,
                velocity_change=None, duration=None, unshaped_duration=None, rate=1000.0,
                oat_delay=None, base="pulse", exact_sampled_zero=True, command_only=False):
    """Design one residual-vibration-free command (Secs. 2-3).

    Parameters
    ----------
    method : str
        A key of ``METHODS``: "proposed" (input ii, eq. 12), "proposed_i" (input i,
        eq. 11), "proposed_robust", "proposed_undamped" (eq. 38), "zv", "zv_negative"
        (P = 1, amplitudes 1, -2, 2: the reading Table 1 selects), "zv_negative_unity",
        "zvd", "ei", "oat", "unshaped".
    unshaped : {"versine", "double_harmonic", "trapezium", "pulse"}
        u_a (eqs. 26-27; trapezium with 0.04 s slopes).
    use : {"velocity", "acceleration", "displacement"}
        Which kinematic quantity the designed shape is (Sec. 3.1).
    modes : Mode or sequence of Mode
        Modes to cancel (eq. 23 for several).
    distance : float, optional
        use="velocity": net travel (m), the integral of the velocity shape.
        use="displacement": the integral of the position shape (m s); the shape is a bump
        that returns to 0 (the paper's Sec. 4 normalisation "integral fixed to unity").
        use="acceleration": with ``velocity_change`` and no duration, the Fig. 6 design.
    velocity_change : float, optional
        use="acceleration": the velocity increment (m/s), eq. (19).
    duration : float, optional
        Total duration t_f (s), criterion ii; then t_a = t_f - t_b (Fig. 5, eq. 18).
    unshaped_duration : float, optional
        t_a (s), criterion i; then t_f = t_b + t_a.
    rate : float
        Sample rate (Hz), >= 20 x the highest f_d.
    oat_delay : float, optional
        OAT delay T (s), default 0.2/f0.
    base : {"pulse", "versine", "double_harmonic", "trapezium"}
        Base function u_b of the proposed methods, rescaled so its first spectral zero
        is at f_d (Sec. 2.2).
    exact_sampled_zero : bool
        For zero-vibration methods, apply the O((w h)^2) correction that makes the
        linearly interpolated samples cancel every mode exactly.
    command_only : bool
        Compute only the designed array (the others are left as NaN) - for fast scans.

    The amount (``distance``/``velocity_change``) defaults to 1.

    Returns
    -------
    Trajectory

    Raises
    ------
    ShapingError
        Unknown names, bad modes, rate too low, duration below the method minimum,
        non-finite amounts, or a velocity/distance pair outside the feasible region
        (eqs. 31, 35).

    Examples
    --------
    >>> tr = design_move("proposed", modes=Mode(1.0, 0.2), distance=1.0, duration=1.1)
    >>> round(float(tr.position[-1]), 12), tr.acceleration_sign_changes
    (1.0, 1)
    """
    _check_name("method", method, tuple(METHODS))
    _check_name("unshaped", unshaped, core.UNSHAPED)
    _check_name("use", use, USES)
    _check_name("base", base, core.BASES)
    modes = as_modes(modes)
    rec = METHODS[method]
    rate = core._finite_positive("rate", rate, " (Hz)")
    fmax = max(m.fd for m in modes)
    if rate < RATE_FACTOR * fmax:
        raise ShapingError("rate", rate, f">= {RATE_FACTOR * fmax:g} Hz (20 x the highest f_d {fmax:g} Hz)")
    if rec.input_i and len(modes) > 1:
        raise ShapingError("modes", len(modes), "1 for proposed_i",
                           "input i multiplies by one exponential; use 'proposed' for several modes")
    if use == "displacement" and unshaped == "pulse":
        raise ShapingError("unshaped", unshaped, "continuous for use='displacement'",
                           "a position pulse jumps; choose versine, double_harmonic or trapezium")
    kernel = build_kernel(method, modes, base, oat_delay)
    L = kernel.length
    min_ta = max(core.UNSHAPED_CLASSES[unshaped].min_duration, 2.0 / rate)
    post = modes[0].decay if rec.input_i else 0.0
    if velocity_change is not None:
        velocity_change = _finite("velocity_change", velocity_change)
    if distance is not None:
        distance = _finite("distance", distance)

    fig6 = (use == "acceleration" and velocity_change is not None and distance is not None
            and duration is None and unshaped_duration is None)
    if fig6:
        ta = _fig6_ta(kernel, unshaped, post, velocity_change, distance, min_ta, method)
    elif duration is not None:
        duration = core._finite_positive("duration", duration, " (s)")
        ta = duration - L
        if ta < min_ta - 1e-12:
            raise ShapingError("duration", duration, f">= {L + min_ta:.6g} s",
                               f"{method} needs {L:.6g} s for its shaper ({rec.description}) plus "
                               f"t_a >= {min_ta:g} s for the {unshaped}")
        if unshaped_duration is not None and abs(unshaped_duration - ta) > 1e-9:
            raise ShapingError("unshaped_duration", unshaped_duration, f"= duration - {L:.6g} s = {ta:.6g} s",
                               "give duration or unshaped_duration, not both")
    elif unshaped_duration is not None:
        ta = core._finite_positive("unshaped_duration", unshaped_duration, " (s)")
        if ta < min_ta:
            raise ShapingError("unshaped_duration", ta, f">= {min_ta:g} s")
    else:
        raise ShapingError("duration", None, "given (or unshaped_duration, or for use='acceleration' "
                           "both velocity_change and distance)")
    ua = make_unshaped(unshaped, ta)
    shape = _Shape(kernel, ua, post)
    tf = shape.length

    # amplitude A from the integral constraint (eqs. 15, 19)
    if use == "acceleration":
        amount = velocity_change if velocity_change is not None else 1.0
    else:
        amount = distance if distance is not None else 1.0
    i0, _ = core.moments(shape, shape.breakpoints, tf)
    A = amount / i0

    n = int(math.ceil(tf * rate - 1e-9))
    t = np.arange(n + 1) / rate
    orders = {"displacement": (0, 1, 2), "velocity": (None, 0, 1), "acceleration": (None, None, 0)}[use]
    arrays = [None, None, None]
    if command_only:
        nan = np.full(len(t), np.nan)
        arrays = [nan, nan, nan]
        arrays[{"displacement": 0, "velocity": 1, "acceleration": 2}[use]] = A * shape(t, 0)
        return Trajectory(t, *arrays, float(tf), float(ta), rate, method, unshaped, use, modes,
                          float(A), (), base)
    for slot, k in enumerate(orders):
        if k is not None:
            arrays[slot] = A * shape(t, k)
    imp_t, imp_w = shape.impulses(orders[2])
    if use == "velocity" and len(shape.impulses(0)[0]):
        raise ShapingError("unshaped", unshaped, "regular as a velocity")
    if use != "displacement":
        vp = shape.running_integrals(t, A)
        if vp is None:
            vp = core.cumulative_integrals(lambda x: A * shape(x, 0), shape.breakpoints, t)
        v, p = vp
        if use == "velocity":
            arrays[0] = v
        else:
            arrays[1], arrays[0] = v, p
    slot = {"displacement": 0, "velocity": 1, "acceleration": 2}[use]
    if exact_sampled_zero and (rec.zero_vibration or (method == "proposed_undamped"
                                                       and all(m.zeta == 0 for m in modes))):
        from .response import foh_integral_rows

        g = arrays[slot]
        extra = foh_integral_rows(t, first_moment=(use == "acceleration"))
        d = _sampled_zero_correction(g, t, modes, extra)
        arrays[slot] = g + d
        h = 1.0 / rate
        # The correction is smooth and ~1e-6 of the command: finite differences and the
        # trapezoid rule are exact enough for its derivatives/integrals (error ~1e-12).
        if use == "displacement":
            d1 = np.gradient(d, h, edge_order=2)
            arrays[1] = arrays[1] + d1
            arrays[2] = arrays[2] + np.gradient(d1, h, edge_order=2)
        elif use == "velocity":
            arrays[2] = arrays[2] + np.gradient(d, h, edge_order=2)
            arrays[0] = arrays[0] + np.concatenate([[0.0], np.cumsum(0.5 * h * (d[1:] + d[:-1]))])
        else:
            dv = np.concatenate([[0.0], np.cumsum(0.5 * h * (d[1:] + d[:-1]))])
            arrays[1] = arrays[1] + dv
            arrays[0] = arrays[0] + np.concatenate(
                [[0.0], np.cumsum(h * dv[:-1] + h * h * (2 * d[:-1] + d[1:]) / 6)])
    impulses = tuple((float(a), float(b)) for a, b in zip(imp_t, A * imp_w))
    return Trajectory(t, arrays[0], arrays[1], arrays[2], float(tf), float(ta), rate, method,
                      unshaped, use, modes, float(A), impulses, base)


def _fig6_ta(kernel, unshaped, post, dv, dy, min_ta, method):
    """Fig. 6: t_a such that Delta y / Delta v (eqs. 15-17) equals the request."""
    if dv == 0 or dy / dv <= 0:
        raise ShapingError("distance", dy, "of the same sign as velocity_change and non-zero",
                           f"velocity_change = {dv!r}")
    target = dy / dv

    def ratio(ta):
        sh = _Shape(kernel, make_unshaped(unshaped, ta), post)
        i0, i1 = core.moments(sh, sh.breakpoints, sh.length)
        return i1 / i0

    lo = min_ta
    rmin = ratio(lo)
    if target <= rmin:
        raise ShapingError("distance", dy, f"> {rmin * dv:.6g} m for velocity_change = {dv:g} m/s",
                           f"distance/velocity_change = {target:.6g} s is below {rmin:.6g} s, the "
                           f"shortest {method} with a {unshaped} reaches (feasible region, Sec. 4.3)")
    hi = max(2 * lo, 1.0)
    while ratio(hi) < target:
        hi *= 2
        if hi > 1e4:
            raise ShapingError("distance", dy, "reachable")
    return brentq(lambda x: ratio(x) - target, lo, hi, xtol=1e-13, rtol=1e-14)
