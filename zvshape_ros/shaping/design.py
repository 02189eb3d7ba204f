"""design_move: one shaped command, sampled, as consistent position/velocity/acceleration."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from zvshape_ros.errors import InputError

from . import closedform, evaluation, quadrature, statespace
from ._numeric import brentq
from .foh import foh_integral_rows, foh_row
from .foh import trapezoid_consistent as foh_trapezoid
from .kernels import BASES
from .modes import Mode, as_modes, finite_positive  # noqa: F401 - Mode: the doctests
from .shapers import METHODS, build_kernel
from .unshaped import UNSHAPED, UNSHAPED_CLASSES, make_unshaped

USES = ("velocity", "acceleration", "displacement")
RATE_FACTOR = 20.0  # the sample rate must be >= 20 x the highest f_d (>= 20 samples per period)
SIGN_TOL = 1e-4  # acceleration values below 1e-4 x its scale count as zero for sign changes
#: Largest |amount| (distance m, m s, or velocity_change m/s) design_move takes: the command
#: is linear in it, and far larger ones overflow the arrays of short designs (1e308 -> inf).
AMOUNT_LIMIT = 1e6
#: Hard cap on the samples of one design, before anything is allocated (a request layer
#: such as ``request.plan_request`` sets a tighter one).
MAX_SAMPLES = 10_000_001
#: Kernels of more factors than this (three or more modes, two or more for the robust
#: design) skip the closed form: it declines most of them after a costly attempt (about a
#: second for four robust modes), and ``statespace`` samples them exactly in O(N).
CLOSED_FORM_MAX_FACTORS = 2
#: Impulse shapers with more impulses than this (multi-mode kernels, eq. 23) are sampled
#: through ``statespace`` (one pass over the samples, whatever the impulses) instead of one
#: pass per impulse; single-mode ones keep the per-impulse sum (the paper's tables).
IMPULSE_LOOP_MAX = 8
#: Poles closer than this (relative) are one constraint of the sampled-zero correction: the
#: kernel has a (near) double zero there already, and two near-equal constraints would make
#: its small linear system singular ("Singular matrix" for equal modes).
POLE_MERGE = 1e-5


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A sampled command, t_k = k / rate for k = 0..N with t_N = ceil(duration*rate)/rate.

    The designed shape is the array named by ``use``; it is what a 1 kHz player replays
    with linear interpolation (first-order hold).  For zero-vibration methods its samples
    carry an exact discrete zero at every pole under that interpolation (see
    ``design_move``).  The other two arrays are the analytic integrals/derivatives of the
    continuous design (integrals by Gauss quadrature between breakpoints, derivatives on
    u_a, Sec. 3.1); where a derived acceleration steps between two samples, those samples
    are its cell means (``foh.trapezoid_consistent``), so the trapezoid rule over
    ``acceleration`` gives ``velocity`` back (to a quarter sample of a step locally,
    exactly at the end).  Where the acceleration contains Dirac impulses (an impulse shaper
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
        """Peak |acceleration| (m/s^2) of the ``acceleration`` array, what it documents.

        Acceleration impulses (velocity steps) are not in the array, so not in this figure
        either; ``peak_streamed_acceleration`` counts them as a 1 kHz stream makes them.
        """
        return float(np.max(np.abs(self.acceleration)))

    @property
    def peak_streamed_acceleration(self):
        """Peak |acceleration| (m/s^2) of the streamed samples, a velocity jump as jump x rate.

        A Dirac impulse J (m/s) of the acceleration -- a velocity step, as a pulse used as
        velocity or a trapezium used as displacement makes -- is streamed as a step of J in
        one sample, i.e. J x rate for one sample: impulses in one sample interval add, and
        the larger neighbouring regular value is added to that.  This is the figure held
        to a carriage's ``max_acceleration``; without impulses it is ``peak_acceleration``.
        """
        regular = np.abs(self.acceleration)
        jump = np.abs(self._jumps())
        hit = np.nonzero(jump)[0]
        near = np.maximum(regular[hit], regular[np.maximum(hit - 1, 0)])
        return max(float(np.max(regular)), float(np.max(jump[hit] * self.rate + near, initial=0.0)))

    @property
    def peak_jump(self):
        """Largest velocity step in one sample interval from acceleration impulses (m/s)."""
        return float(np.max(np.abs(self._jumps()), initial=0.0))

    def _jumps(self):
        """Sum of the acceleration impulses (m/s) in each interval (t_{k-1}, t_k], at k."""
        jump = np.zeros(len(self.t))
        imp = np.array(self.acceleration_impulses, dtype=float).reshape(-1, 2)
        if len(imp):
            k = np.clip(np.searchsorted(self.t, imp[:, 0], side="left"), 0, len(self.t) - 1)
            np.add.at(jump, k, imp[:, 1])
        return jump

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
                "peak_streamed_acceleration": self.peak_streamed_acceleration,
                "acceleration_sign_changes": self.acceleration_sign_changes}


def _check_name(field, value, valid):
    if value not in valid:
        raise InputError(field, value, f"one of {', '.join(valid)}")


def _finite(field, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(field, value, "a finite number") from None
    if not math.isfinite(v):
        raise InputError(field, value, "a finite number")
    return v


#: Sample shapes the closed form declines through ``statespace`` (False: the per-sample
#: quadrature, as before; for tests that compare the two).
USE_STATE_SPACE = True


class _Shape:
    """Evaluator of d^k/dt^k of the (unit-amplitude) designed shape, k = 0, 1, 2."""

    def __init__(self, kernel, ua, post_decay=0.0, cache=None):
        self.kernel, self.ua, self.a = kernel, ua, post_decay
        self.length = kernel.length + ua.ta
        bps = evaluation.shape_breakpoints(kernel, ua)
        self.breakpoints = bps
        self._forms = {}  # closed forms of d^k/dt^k [K ⊗ u_a] (Dirac part excluded)
        self._full = {}  # closed forms of d^k/dt^k of the whole shape, or None
        self._cache = {} if cache is None else cache  # kernel moments, shared by Fig. 6
        self._closed = (not kernel.is_impulsive
                        and len(kernel.cascade) <= CLOSED_FORM_MAX_FACTORS)

    def state_space(self, k):
        """True where order k is sampled by ``statespace``: where ``__call__`` would have
        no closed form and fall back to the per-sample quadrature."""
        if not USE_STATE_SPACE or self.kernel.is_impulsive or self.a != 0.0:
            return False
        if self.form(k) is not None:
            return False
        if k not in self._forms:
            self._forms[k] = closedform.closed_form(self.kernel, self.ua, k) if self._closed else None
        return self._forms[k] is None

    def sample(self, k, rate, n):
        """d^k/dt^k of the unit shape at t_j = j / rate, j = 0..n."""
        if USE_STATE_SPACE and self.kernel.is_impulsive and len(self.kernel.times) > IMPULSE_LOOP_MAX:
            return statespace.sample(self.kernel, self.ua, k, rate, n)
        if not self.state_space(k):
            out = self(np.arange(n + 1) / rate, k)
            if np.all(np.isfinite(out)) or not USE_STATE_SPACE or self.a != 0.0 \
                    or self.kernel.is_impulsive:
                return out
            # a closed form can overflow where the cascade does not (fast decays)
        return statespace.sample(self.kernel, self.ua, k, rate, n)

    def moments(self):
        """(int s, int (T - t) s) of the unit shape over [0, T], T = its length."""
        if self.state_space(0):
            if "kernel" not in self._cache:
                self._cache["kernel"] = statespace.kernel_moments(self.kernel)
            return statespace.shape_moments(self._cache["kernel"], self.kernel.length, self.ua)
        bps = self.breakpoints
        if self.a * self.length > 1.0:
            # input i's e^(-a t) falls e-fold per 1/a: 24 Gauss nodes per piece no longer
            # reach rounding level beyond that (1.4e-7 off at a = 39/s over 0.9 s)
            bps = np.concatenate([bps, np.linspace(0.0, self.length,
                                                   int(math.ceil(self.a * self.length)) + 1)])
        return quadrature.moments(self, bps, self.length)

    def form(self, k):
        """Closed form of d^k/dt^k of the shape (post-decay included), or None.

        k = 0 from ``closedform.closed_form`` (times e^(-a t) for input i); k >= 1 by exact
        differentiation of the coefficients while u_a^(k) has no Dirac impulses (those
        make the derivative of the k-1 form differ from the regular part returned here).
        """
        if k not in self._full:
            f = None
            if self._closed:
                if k == 0:
                    f = closedform.closed_form(self.kernel, self.ua, 0)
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
        f = self.form(0) if self._closed else None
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
            return evaluation.shape_derivative(self.kernel, self.ua, k, t)
        if k not in self._forms:
            self._forms[k] = closedform.closed_form(self.kernel, self.ua, k) if self._closed else None
        return evaluation.shape_derivative(self.kernel, self.ua, k, t, form=self._forms[k])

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
        times, w = evaluation.shape_impulses(self.kernel, self.ua, k)
        return times, w * np.exp(-self.a * times)


def _sampled_zero_correction(g, t, modes, rows_extra):
    """Smallest smooth change of the samples g giving an exact discrete zero at every pole.

    A first-order-hold replay of samples g_j leaves the free mode amplitude
    eta_N = sum_j c_j g_j (see ``response``); the correction is a combination of windowed
    damped sinusoids (one pair per mode) plus windowed 1 and t, chosen so that every
    eta_N vanishes and the integral (and, for acceleration use, the first moment) of the
    interpolated command is unchanged.  Its size is the interpolation error, O((w h)^2).
    """
    h = t[1] - t[0]
    T = t[-1]
    win = np.sin(np.pi * t / T) ** 2
    cols, rows, rhs = [], [], []
    distinct = []
    for m in modes:
        if any(abs(m.pole - p) <= POLE_MERGE * abs(p) for p in distinct):
            continue  # an equal (or near-equal) mode: its zero is the same constraint
        distinct.append(m.pole)
        c = foh_row(len(t), h, m.pole)
        val = c @ g
        rows += [c.real, c.imag]
        rhs += [-val.real, -val.imag]
        # the column's scale is immaterial; shift the growing envelope where it would overflow
        env = np.exp(m.decay * (t - (T if m.decay * T > 300.0 else 0.0)))
        cols += [win * env * np.cos(m.wd * t), win * env * np.sin(m.wd * t)]
    for r, basis in rows_extra:
        rows.append(r)
        rhs.append(0.0)
        cols.append(win * basis)
    R = np.array(rows)
    Phi = np.array(cols).T
    M = R @ Phi
    if np.linalg.cond(M) < 1e12:
        coef = np.linalg.solve(M, np.array(rhs))
    else:  # poles just beyond POLE_MERGE: least squares keeps the correction small
        coef = np.linalg.lstsq(M, np.array(rhs), rcond=1e-13)[0]
    return Phi @ coef


def design_move(method="proposed", *, unshaped="versine", use="velocity", modes, distance=None,
                velocity_change=None, duration=None, unshaped_duration=None, rate=1000.0,
                oat_delay=None, base="pulse", exact_sampled_zero=True, command_only=False,
                max_duration=None, max_samples=MAX_SAMPLES):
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
    max_duration : float, optional
        Longest t_f (s) accepted, checked as soon as t_f is known (a t_f derived from
        ``unshaped_duration`` or the Fig. 6 design included), before any sampling.
    max_samples : int
        Most samples accepted (checked before any array is allocated).

    The amount (``distance``/``velocity_change``) defaults to 1.

    Returns
    -------
    Trajectory

    Raises
    ------
    InputError
        Unknown names, bad modes, rate too low, duration below the method minimum,
        zero, non-finite or huge (> AMOUNT_LIMIT) amounts, a velocity/distance pair outside
        the feasible region (eqs. 31, 35), a t_f beyond ``max_duration``, more samples than
        ``max_samples``, or a kernel beyond ``shapers.MAX_KERNEL_IMPULSES``.

    Examples
    --------
    >>> tr = design_move("proposed", modes=Mode(1.0, 0.2), distance=1.0, duration=1.1)
    >>> round(float(tr.position[-1]), 12), tr.acceleration_sign_changes
    (1.0, 1)
    """
    _check_name("method", method, tuple(METHODS))
    _check_name("unshaped", unshaped, UNSHAPED)
    _check_name("use", use, USES)
    _check_name("base", base, BASES)
    modes = as_modes(modes)
    rec = METHODS[method]
    rate = finite_positive("rate", rate, " (Hz)")
    fmax = max(m.fd for m in modes)
    if rate < RATE_FACTOR * fmax:
        raise InputError("rate", rate, f">= {RATE_FACTOR * fmax:g} Hz (20 x the highest f_d {fmax:g} Hz)")
    if rec.input_i and len(modes) > 1:
        raise InputError("modes", len(modes), "1 for proposed_i",
                         "input i multiplies by one exponential; use 'proposed' for several modes")
    if rec.max_modes is not None and len(modes) > rec.max_modes:
        raise InputError("modes", len(modes), f"at most {rec.max_modes} for {method}")
    for m in modes:  # the method's damping limit, before any solver runs
        rec.check_mode(m)
    if use == "displacement" and unshaped == "pulse":
        raise InputError("unshaped", unshaped, "continuous for use='displacement'",
                         "a position pulse jumps; choose versine, double_harmonic or trapezium")
    if velocity_change is not None:
        velocity_change = _amount("velocity_change", velocity_change, " m/s")
    if distance is not None:
        distance = _amount("distance", distance, " m" if use == "velocity" else "")
    kernel = build_kernel(method, modes, base, oat_delay)
    L = kernel.length
    min_ta = max(UNSHAPED_CLASSES[unshaped].min_duration, 2.0 / rate)
    post = modes[0].decay if rec.input_i else 0.0

    fig6 = (use == "acceleration" and velocity_change is not None and distance is not None
            and duration is None and unshaped_duration is None)
    if fig6:
        max_ta = None if max_duration is None else max_duration - L
        ta = _fig6_ta(kernel, unshaped, post, velocity_change, distance, min_ta, method, max_ta)
        source = "distance"
    elif duration is not None:
        duration = finite_positive("duration", duration, " (s)")
        ta = duration - L
        if ta < min_ta - 1e-12:
            raise InputError("duration", duration, f">= {L + min_ta:.6g} s",
                             f"{method} needs {L:.6g} s for its shaper ({rec.description}) plus "
                             f"t_a >= {min_ta:g} s for the {unshaped}")
        if unshaped_duration is not None and abs(unshaped_duration - ta) > 1e-9:
            raise InputError("unshaped_duration", unshaped_duration, f"= duration - {L:.6g} s = {ta:.6g} s",
                             "give duration or unshaped_duration, not both")
        source = "duration"
    elif unshaped_duration is not None:
        ta = finite_positive("unshaped_duration", unshaped_duration, " (s)")
        if ta < min_ta:
            raise InputError("unshaped_duration", ta, f">= {min_ta:g} s")
        source = "unshaped_duration"
    else:
        raise InputError("duration", None, "given (or unshaped_duration, or for use='acceleration' "
                         "both velocity_change and distance)")
    tf = L + ta
    # Bounds on the work, before anything is allocated.
    if max_duration is not None and tf > max_duration + 1e-9:
        value = {"distance": distance, "duration": duration, "unshaped_duration": ta}[source]
        raise InputError(source, value, f"a move of at most {max_duration:g} s",
                         f"{method} lasts {L:.6g} s + t_a {ta:.6g} s = {tf:.6g} s")
    n = int(math.ceil(tf * rate - 1e-9))
    if n + 1 > max_samples:
        raise InputError("rate", rate, f"<= {(max_samples - 1) / tf:.6g} Hz for a {tf:.6g} s move",
                         f"{n + 1} samples > the {max_samples} allowed")
    ua = make_unshaped(unshaped, ta)
    shape = _Shape(kernel, ua, post)

    # amplitude A from the integral constraint (eqs. 15, 19)
    if use == "acceleration":
        amount = velocity_change if velocity_change is not None else 1.0
    else:
        amount = distance if distance is not None else 1.0
    i0, _ = shape.moments()
    A = amount / i0

    t = np.arange(n + 1) / rate
    orders = {"displacement": (0, 1, 2), "velocity": (None, 0, 1), "acceleration": (None, None, 0)}[use]
    arrays = [None, None, None]
    if command_only:
        nan = np.full(len(t), np.nan)
        arrays = [nan, nan, nan]
        arrays[{"displacement": 0, "velocity": 1, "acceleration": 2}[use]] = A * shape.sample(0, rate, n)
        return Trajectory(t, *arrays, float(tf), float(ta), rate, method, unshaped, use, modes,
                          float(A), (), base)
    running = None
    for slot, k in enumerate(orders):
        if k is None:
            continue
        if k == 0 and use != "displacement" and (shape.state_space(0) or (
                USE_STATE_SPACE and kernel.is_impulsive and len(kernel.times) > IMPULSE_LOOP_MAX)):
            # one pass of the cascade gives the shape and its running integrals
            y, j1, j2 = statespace.sample(kernel, ua, 0, rate, n, integrals=True)
            arrays[slot], running = A * y, (A * j1, A * j2)
        else:
            arrays[slot] = A * shape.sample(k, rate, n)
    imp_t, imp_w = shape.impulses(orders[2])
    if use == "velocity" and len(shape.impulses(0)[0]):
        raise InputError("unshaped", unshaped, "regular as a velocity")
    if use != "displacement":
        vp = running if running is not None else shape.running_integrals(t, A)
        if vp is None:
            vp = quadrature.cumulative_integrals(lambda x: A * shape(x, 0), shape.breakpoints, t)
        v, p = vp
        if use == "velocity":
            arrays[0] = v
        else:
            arrays[1], arrays[0] = v, p
    if use != "acceleration":  # (use="acceleration": the samples are the designed command)
        kv = 0 if use == "velocity" else 1
        arrays[2] = foh_trapezoid(arrays[2], arrays[1], t, lambda x: A * shape(x, kv),
                                  shape.breakpoints, imp_t, A * imp_w)
    slot = {"displacement": 0, "velocity": 1, "acceleration": 2}[use]
    if exact_sampled_zero and (rec.zero_vibration or (method == "proposed_undamped"
                                                       and all(m.zeta == 0 for m in modes))):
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
    if use != "displacement":
        # The end is what the player holds: make it the amount to rounding.  The moments that
        # fixed A and the running integrals of the arrays are two quadratures, and an
        # ill-conditioned sampled-zero correction keeps its integral only to ~1e-9; the
        # command is linear in A, so a rescale keeps every discrete zero.
        end = arrays[0][-1] if use == "velocity" else arrays[1][-1]
        scale = amount / end if end else math.nan
        if math.isfinite(scale) and scale > 0:
            arrays = [x * scale for x in arrays]
            A *= scale
    impulses = tuple((float(a), float(b)) for a, b in zip(imp_t, A * imp_w))
    if not (all(np.all(np.isfinite(x)) for x in arrays) and math.isfinite(A)
            and all(math.isfinite(b) for _, b in impulses)):
        # every bound above keeps the numbers finite; this is the last line of defence
        zmax = max(modes, key=lambda m: m.zeta)
        raise InputError("zeta", zmax.zeta, f"a damping ratio {method} stays finite for",
                         "the sampled command over- or underflows")
    return Trajectory(t, arrays[0], arrays[1], arrays[2], float(tf), float(ta), rate, method,
                      unshaped, use, modes, float(A), impulses, base)


def _amount(field, value, unit):
    """A finite, non-zero amount within +-AMOUNT_LIMIT."""
    v = _finite(field, value)
    if v == 0.0 or abs(v) > AMOUNT_LIMIT:
        raise InputError(field, value, f"non-zero and within +-{AMOUNT_LIMIT:g}{unit}",
                         "a zero amount designs no move; larger ones overflow the arrays")
    return v


def _fig6_ta(kernel, unshaped, post, dv, dy, min_ta, method, max_ta=None):
    """Fig. 6: t_a such that Delta y / Delta v (eqs. 15-17) equals the request.

    ``max_ta`` (s) bounds the search: a request that would need a longer t_a is refused
    before the root is sought (Delta y / Delta v grows with t_a).
    """
    if dv == 0 or dy / dv <= 0:
        raise InputError("distance", dy, "of the same sign as velocity_change and non-zero",
                         f"velocity_change = {dv!r}")
    target = dy / dv
    cache = {}  # the kernel's moments, the same for every t_a

    def ratio(ta):
        sh = _Shape(kernel, make_unshaped(unshaped, ta), post, cache=cache)
        i0, i1 = sh.moments()
        return i1 / i0

    lo = min_ta
    rmin = ratio(lo)
    if target <= rmin:
        raise InputError("distance", dy, f"> {rmin * dv:.6g} m for velocity_change = {dv:g} m/s",
                         f"distance/velocity_change = {target:.6g} s is below {rmin:.6g} s, the "
                         f"shortest {method} with a {unshaped} reaches (feasible region, Sec. 4.3)")
    top = 1e4 if max_ta is None else max_ta
    if top <= lo or ratio(top) < target:
        rmax = ratio(top) if top > lo else rmin
        raise InputError("distance", dy, f"<= {rmax * dv:.6g} m for velocity_change = {dv:g} m/s",
                         f"a longer Fig. 6 design would need t_a > {top:.6g} s"
                         + ("" if max_ta is None else ", beyond max_duration"))
    hi = min(max(2 * lo, 1.0), top)
    while ratio(hi) < target:
        hi = min(2 * hi, top)
    return brentq(lambda x: ratio(x) - target, lo, hi, xtol=1e-13, rtol=1e-14)
