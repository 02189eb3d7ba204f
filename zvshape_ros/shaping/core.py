"""Building blocks: modes, unshaped functions u_a, base functions u_b and kernels.

Every shaped command of this package has the form (Sec. 2.3, eqs. 11-12, 23)

    s(t) = A * [K ⊗ u_a](t),     K(t) = sum_j w_j R(t - tau_j)

where ``K`` is the *shaper kernel*: an impulse train (times ``tau_j``, weights
``w_j``) convolved with ``R``, either a Dirac delta (impulse shapers: ZV, ZVD, EI,
OAT) or a real exponential polynomial ``R(t) = Re sum c t^q e^(lam t) / q!`` for
``t >= 0`` (the proposed method).  The damped rescaled pulse of eq. (6),
``e^(-a t)`` on ``[0, 1/f_d)``, is ``E_a ⊗ (delta - e^(-a t_b) delta_(t_b))`` with
``E_a(t) = e^(-a t) H(t)``, so convolving single-mode designs (eq. 23) stays in this
class and the convolution with u_a is one smooth quadrature: exact to rounding.
"""

from __future__ import annotations

import dataclasses
import math
from math import comb, factorial

import numpy as np

from zvshape_ros.errors import InputError

# Gauss-Legendre rule used for every integral of a smooth piece.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)
_SUBPIECES = 2  # each smooth piece split in 2 x 12 nodes: rounding-level here (tested)


def _finite_positive(field, value, unit=""):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(field, value, f"a positive finite number{unit}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise InputError(field, value, f"a positive finite number{unit}")
    return v


@dataclasses.dataclass(frozen=True)
class Mode:
    """One vibration mode of the Fig. 2 system, x'' + 2 zeta w0 x' + w0^2 x = -y'' (eq. 2).

    Parameters
    ----------
    f0 : float
        Natural frequency (Hz), > 0 and finite.
    zeta : float
        Damping ratio in [0, 1).

    Raises
    ------
    InputError
        If ``f0`` is not positive and finite or ``zeta`` is outside [0, 1).

    Examples
    --------
    >>> m = Mode.from_damped(1.42, 0.15)
    >>> round(m.f0, 3), round(m.fd, 3)
    (1.436, 1.42)
    """

    f0: float
    zeta: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "f0", _finite_positive("f0", self.f0, " (Hz)"))
        try:
            z = float(self.zeta)
        except (TypeError, ValueError):
            raise InputError("zeta", self.zeta, "in [0, 1)") from None
        if not (0.0 <= z < 1.0):
            raise InputError("zeta", self.zeta, "in [0, 1)", "an oscillating mode needs 0 <= zeta < 1")
        object.__setattr__(self, "zeta", z)

    @classmethod
    def from_damped(cls, fd, zeta):
        """Mode from its damped (oscillation) frequency f_d = f0 sqrt(1 - zeta^2) (Hz)."""
        fd = _finite_positive("fd", fd, " (Hz)")
        z = cls(1.0, zeta).zeta  # validates zeta
        return cls(fd / math.sqrt(1.0 - z * z), z)

    @property
    def fd(self):
        """Damped frequency f_d = f0 sqrt(1 - zeta^2) (Hz)."""
        return self.f0 * math.sqrt(1.0 - self.zeta ** 2)

    @property
    def w0(self):
        """Natural angular frequency (rad/s)."""
        return 2.0 * math.pi * self.f0

    @property
    def wd(self):
        """Damped angular frequency (rad/s)."""
        return 2.0 * math.pi * self.fd

    @property
    def decay(self):
        """zeta * w0 (1/s): the exponent of eq. (6)."""
        return self.zeta * self.w0

    @property
    def pole(self):
        """The pole s1 = -zeta w0 + j w_d (eq. 3)."""
        return complex(-self.decay, self.wd)


def as_modes(modes):
    """Normalise ``modes`` (a Mode, or a non-empty sequence of Modes) to a tuple."""
    if isinstance(modes, Mode):
        return (modes,)
    try:
        out = tuple(modes)
    except TypeError:
        raise InputError("modes", modes, "a Mode or a non-empty sequence of Mode") from None
    if not out or not all(isinstance(m, Mode) for m in out):
        raise InputError("modes", modes, "a Mode or a non-empty sequence of Mode")
    return out


# --------------------------------------------------------------------------- u_a
class Unshaped:
    """An unshaped function u_a on [0, t_a] and its first two derivatives.

    ``value(sigma, k)`` is the regular part of d^k u_a / dsigma^k (k = 0, 1, 2);
    ``impulses(k)`` lists the Dirac impulses (sigma_i, c_i) of that derivative, which
    exist for the pulse (k >= 1) and the trapezium (k = 2).
    """

    name = ""
    min_duration = 0.0

    def __init__(self, ta):
        self.ta = float(ta)

    def breakpoints(self):
        return np.array([0.0, self.ta])

    def impulses(self, k):
        return np.empty(0), np.empty(0)

    def integral(self):
        """Integral of u_a over [0, t_a]."""
        raise NotImplementedError


class _Trig(Unshaped):
    """u_a(s) = sum_m b_m cos(2 pi m s) for s = sigma/t_a in [0, 1] (eqs. 26-27)."""

    coeffs = ()

    def value(self, sigma, k):
        w = 2.0 * math.pi / self.ta
        inside = (sigma >= 0.0) & (sigma <= self.ta)
        out = np.zeros_like(sigma)
        for m, b in enumerate(self.coeffs):
            if m == 0:
                if k == 0:
                    out = out + b
                continue
            out = out + b * (m * w) ** k * np.cos(m * w * sigma + k * math.pi / 2)
        return np.where(inside, out, 0.0)

    def integral(self):
        return self.coeffs[0] * self.ta


class Versine(_Trig):
    """Versine, eq. (26): u_a(s) = 1 - cos(2 pi s); C1 at both ends."""

    name = "versine"
    coeffs = (1.0, -1.0)


class DoubleHarmonic(_Trig):
    """Double harmonic, eq. (27): [1 - cos 2 pi s] - [1 - cos 4 pi s]/4; C2 at both ends."""

    name = "double_harmonic"
    coeffs = (0.75, -1.0, 0.25)


class _Spline(Unshaped):
    """u_a(sigma) = sum_i c_i (sigma - s_i)_+^p / p!  (a truncated-power spline)."""

    power = 0

    def knots(self):
        raise NotImplementedError

    def breakpoints(self):
        return self.knots()[0]

    def value(self, sigma, k):
        s, c = self.knots()
        p = self.power - k
        if p < 0:
            return np.zeros_like(sigma)  # only impulses (or worse, rejected by impulses())
        d = sigma[..., None] - s
        base = (d >= 0.0) if p == 0 else np.where(d > 0.0, d, 0.0) ** p / factorial(p)
        return np.sum(c * base, axis=-1)

    def impulses(self, k):
        s, c = self.knots()
        p = self.power - k
        if p == -1:
            return s, c
        if p < -1:
            raise InputError(
                "unshaped", self.name, "smooth enough for this use",
                f"derivative {k} of a {self.name} contains derivatives of Dirac impulses; "
                "use it as a velocity or acceleration command")
        return np.empty(0), np.empty(0)


class Pulse(_Spline):
    """Rectangular pulse of height 1 on [0, t_a)."""

    name = "pulse"
    power = 0

    def knots(self):
        return np.array([0.0, self.ta]), np.array([1.0, -1.0])

    def integral(self):
        return self.ta


class Trapezium(_Spline):
    """Trapezium of height 1 with 0.04 s linear slopes (the paper's "fast" one, Sec. 4).

    Shorter than 0.08 s it becomes a triangle (slopes t_a/2): Table 3's proposed cell at
    t_f = 1.1 s, zeta = 0.2 needs t_a = 1.1 - 1/f_d = 0.0794 s.
    """

    name = "trapezium"
    power = 1
    slope = 0.04

    @property
    def rise(self):
        return min(self.slope, self.ta / 2)

    def knots(self):
        r, ta = self.rise, self.ta
        return np.array([0.0, r, ta - r, ta]), np.array([1.0, -1.0, -1.0, 1.0]) / r

    def integral(self):
        return self.ta - self.rise


UNSHAPED_CLASSES = {c.name: c for c in (Versine, DoubleHarmonic, Trapezium, Pulse)}
UNSHAPED = tuple(UNSHAPED_CLASSES)


def make_unshaped(name, ta):
    """Instantiate the unshaped function ``name`` with duration ``ta`` (s)."""
    if name not in UNSHAPED_CLASSES:
        raise InputError("unshaped", name, f"one of {', '.join(UNSHAPED)}")
    cls = UNSHAPED_CLASSES[name]
    ta = _finite_positive("unshaped_duration", ta, " (s)")
    return cls(ta)


# --------------------------------------------------------------------------- kernels
@dataclasses.dataclass(frozen=True)
class Kernel:
    """K(t) = sum_j w_j R(t - tau_j); ``terms`` empty means R = Dirac delta.

    Attributes
    ----------
    times, weights : ndarray
        Impulse train (s, dimensionless).
    terms : tuple of (complex c, int q, complex lam)
        R(t) = Re sum c t^q e^(lam t) / q! for t >= 0.
    length : float
        Support [0, length] of K (s).
    factors : tuple of terms tuples, optional
        R as the convolution of these factors, each ``Re sum c t^q e^(lam t) / q!`` like
        ``terms`` (``convolve`` keeps them): ``statespace`` realises R as their cascade,
        which needs no partial fractions, so near-equal rates cost nothing there.  Empty
        means the single factor ``terms``.
    """

    times: np.ndarray
    weights: np.ndarray
    terms: tuple = ()
    length: float = 0.0
    factors: tuple = ()

    @property
    def is_impulsive(self):
        return not self.terms

    @property
    def cascade(self):
        """The factors of R (``(terms,)`` when none were recorded); () for impulse shapers."""
        if self.is_impulsive:
            return ()
        return self.factors or (self.terms,)

    def R(self, tau):
        """R(tau) for tau >= 0 (regular kernels only)."""
        tau = np.asarray(tau, dtype=float)
        out = np.zeros(tau.shape, dtype=complex)
        for c, q, lam in self.terms:
            out += c * tau ** q * np.exp(lam * tau) / factorial(q)
        return np.where(tau >= 0.0, out.real, 0.0)

    def laplace(self, s):
        """Laplace transform of K at complex ``s`` (closed form)."""
        train = np.sum(self.weights * np.exp(-s * self.times))
        if self.is_impulsive:
            return complex(train)
        # Re-part of R is taken by pairing each complex term with its conjugate in s.
        rs = sum(c / (s - lam) ** (q + 1) for c, q, lam in self.terms)
        rc = sum(np.conj(c) / (s - np.conj(lam)) ** (q + 1) for c, q, lam in self.terms)
        return complex(train * 0.5 * (rs + rc))

    def integral(self):
        """Integral of K over its support (the DC gain)."""
        if self.is_impulsive:
            return float(np.sum(self.weights))
        t, w = _support_nodes(np.concatenate([[0.0, self.length], self.times]))
        return float(np.sum(w * self.evaluate(t)))

    def evaluate(self, t):
        """K(t) (regular kernels only)."""
        t = np.asarray(t, dtype=float)
        return np.sum(self.weights * self.R(t[..., None] - self.times), axis=-1)


def _gl_nodes(a, b, sub=_SUBPIECES):
    """Gauss nodes/weights on pieces [a, b] (arrays of the same shape), split ``sub`` times."""
    a = np.asarray(a)[..., None]
    b = np.asarray(b)[..., None]
    m = np.arange(sub)
    lo = a + (b - a) * m / sub
    hi = a + (b - a) * (m + 1) / sub
    x = 0.5 * (lo + hi)[..., None] + 0.5 * (hi - lo)[..., None] * _GL_X
    w = 0.5 * (hi - lo)[..., None] * _GL_W
    shape = x.shape[:-2] + (-1,)
    return x.reshape(shape), w.reshape(shape)


def _support_nodes(edges):
    edges = np.unique(edges)
    x, w = _gl_nodes(edges[:-1], edges[1:])
    return x.ravel(), w.ravel()


def _merge_terms(terms):
    merged = {}
    for c, q, lam in terms:
        key = (q, round(lam.real, 12), round(lam.imag, 12))
        merged[key] = merged.get(key, (0j, q, lam))
        merged[key] = (merged[key][0] + c, q, lam)
    return tuple(v for v in merged.values() if abs(v[0]) > 0.0)


def _conv_terms(t1, t2):
    """Convolve two exponential polynomials term by term (Laplace partial fractions).

    t^(m-1) e^(lam t)/(m-1)! <-> 1/(s - lam)^m, so the product of two terms is
    expanded in partial fractions; equal rates give t^(m+n-1) e^(lam t)/(m+n-1)!.
    The real part is taken at evaluation, so complex terms and their conjugates are
    both carried (see ``base_kernel``).
    """
    out = []
    for c1, q1, l1 in t1:
        for c2, q2, l2 in t2:
            m, n, c = q1 + 1, q2 + 1, c1 * c2
            if abs(l1 - l2) <= 1e-12 * max(1.0, abs(l1)):
                out.append((c, m + n - 1, l1))
                continue
            d = l1 - l2
            for i in range(1, m + 1):  # coefficient of 1/(s - l1)^i
                coef = (-1) ** (m - i) * comb(n + m - i - 1, m - i) / d ** (n + m - i)
                out.append((c * coef, i - 1, l1))
            for j in range(1, n + 1):
                coef = (-1) ** (n - j) * comb(m + n - j - 1, n - j) / (-d) ** (m + n - j)
                out.append((c * coef, j - 1, l2))
    return _merge_terms(out)


def convolve(k1, k2):
    """Kernel of k1 ⊗ k2 (eq. 23)."""
    times = (k1.times[:, None] + k2.times[None, :]).ravel()
    weights = (k1.weights[:, None] * k2.weights[None, :]).ravel()
    factors = k1.cascade + k2.cascade
    if k1.is_impulsive or k2.is_impulsive:
        terms = k1.terms or k2.terms
    else:
        # Re(a) * Re(b) convolutions: carry conjugates so that Re of the product is right.
        full1 = k1.terms + tuple((np.conj(c), q, np.conj(l)) for c, q, l in k1.terms)
        full2 = k2.terms + tuple((np.conj(c), q, np.conj(l)) for c, q, l in k2.terms)
        # full1 = 2 Re R1, full2 = 2 Re R2, so Re R1 ⊗ Re R2 is a quarter of their product.
        terms = tuple((0.25 * c, q, l) for c, q, l in _conv_terms(full1, full2))
    order = np.argsort(times, kind="stable")
    return Kernel(times[order], weights[order], terms, k1.length + k2.length, factors)


def impulse_kernel(times, weights):
    """Impulse-shaper kernel (R = delta)."""
    times = np.asarray(times, dtype=float)
    return Kernel(times, np.asarray(weights, dtype=float), (), float(times.max()))


# --------------------------------------------------------------------------- u_b
BASES = ("pulse", "versine", "double_harmonic", "trapezium")
TRAPEZIUM_BASE_RISE = 0.25  # rise fraction of the trapezium used as a *base* function


def _base_prototype(name):
    """Prototype b(s) on [0, 1] as a callable."""
    if name == "pulse":
        return lambda s: np.ones_like(s)
    if name == "versine":
        return lambda s: 1.0 - np.cos(2 * np.pi * s)
    if name == "double_harmonic":
        return lambda s: (1 - np.cos(2 * np.pi * s)) - 0.25 * (1 - np.cos(4 * np.pi * s))
    if name == "trapezium":
        r = TRAPEZIUM_BASE_RISE
        return lambda s: np.clip(np.minimum(s, 1 - s) / r, 0.0, 1.0)
    raise InputError("base", name, f"one of {', '.join(BASES)}")


def first_spectral_zero(name):
    """First zero (cycles per unit duration) of the spectrum of a symmetric prototype.

    The prototype b(s) lives on [0, 1] and is symmetric about s = 1/2, so its Fourier
    transform times e^(j pi nu) is the real cosine transform of eq. (8); its first sign
    change is found by scanning and refined with ``brentq``.  Rescaling the prototype to
    a duration t_b = nu_1 / f_d puts the zero at f_d (Sec. 2.2).

    Examples
    --------
    >>> round(first_spectral_zero("pulse"), 9), round(first_spectral_zero("versine"), 9)
    (1.0, 2.0)
    """
    from scipy.optimize import brentq

    b = _base_prototype(name)
    edges = np.array([0.0, TRAPEZIUM_BASE_RISE, 1 - TRAPEZIUM_BASE_RISE, 1.0])
    s, w = _support_nodes(edges)
    bs = b(s)

    def ct(nu):
        return float(np.sum(w * bs * np.cos(2 * np.pi * nu * (s - 0.5))))

    grid = np.arange(0.25, 8.0, 0.01)
    vals = np.array([ct(v) for v in grid])
    idx = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) <= 0)[0]
    if not idx.size:
        raise InputError("base", name, "a function with a spectral zero")
    i = idx[0]
    return brentq(ct, grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15)


_ZERO_CACHE = {}


def base_duration(name, fd):
    """Duration t_b (s) of base ``name`` rescaled so its first spectral zero is at f_d."""
    if name not in _ZERO_CACHE:
        _ZERO_CACHE[name] = first_spectral_zero(name)
    return _ZERO_CACHE[name] / fd


def base_kernel(name, mode, decay=None):
    """The damped, rescaled base function u_b(t) e^(-a t) of eq. (6) as a Kernel.

    Parameters
    ----------
    name : {"pulse", "versine", "double_harmonic", "trapezium"}
        Base function u_b.
    mode : Mode
        The mode whose damped frequency f_d receives the spectral zero.
    decay : float, optional
        The exponent a (1/s); default ``mode.decay`` = zeta 2 pi f0 (eq. 6).  0 gives
        the undamped design of eq. (38).

    Examples
    --------
    >>> k = base_kernel("pulse", Mode(1.0, 0.2))
    >>> abs(k.laplace(Mode(1.0, 0.2).pole)) < 1e-15
    True
    """
    a = mode.decay if decay is None else float(decay)
    tb = base_duration(name, mode.fd)
    e = math.exp(-a * tb)
    if name == "trapezium":
        r = TRAPEZIUM_BASE_RISE * tb
        s = np.array([0.0, r, tb - r, tb])
        c = np.array([1.0, -1.0, -1.0, 1.0]) / r * np.exp(-a * s)
        return Kernel(s, c, ((1.0 + 0j, 1, complex(-a)),), tb)
    # pulse/versine/double harmonic: sum_m b_m cos(m w t) e^(-a t) on [0, tb), w tb = 2 pi,
    # so every harmonic is truncated by the same pair of impulses (delta - e^(-a tb) delta_tb).
    coeffs = {"pulse": (1.0,), "versine": (1.0, -1.0), "double_harmonic": (0.75, -1.0, 0.25)}[name]
    w = 2 * math.pi / tb
    terms = tuple((complex(b), 0, complex(-a, m * w)) for m, b in enumerate(coeffs))
    return Kernel(np.array([0.0, tb]), np.array([1.0, -e]), terms, tb)


# --------------------------------------------------------------------------- evaluation
def _conv_R_with(kernel, ua, k, x, sub=_SUBPIECES):
    """F(x) = int_0^x R(tau) u_a^(k)(x - tau) dtau, by Gauss quadrature between breakpoints."""
    x = np.asarray(x, dtype=float)
    lo = np.clip(x - ua.ta, 0.0, None)
    hi = np.clip(x, 0.0, None)
    lo = np.minimum(lo, hi)
    bps = np.clip(x[:, None] - ua.breakpoints()[None, :], lo[:, None], hi[:, None])
    edges = np.sort(np.concatenate([lo[:, None], bps, hi[:, None]], axis=1), axis=1)
    tau, w = _gl_nodes(edges[:, :-1], edges[:, 1:], sub)
    tau = tau.reshape(len(x), -1)
    w = w.reshape(len(x), -1)
    val = np.sum(w * kernel.R(tau) * ua.value(x[:, None] - tau, k), axis=1)
    s_i, c_i = ua.impulses(k)
    for s, c in zip(s_i, c_i):
        val = val + c * kernel.R(x - s)
    return val


_AUTO = object()


def shape_derivative(kernel, ua, k, t, form=_AUTO):
    """Regular part of d^k/dt^k [K ⊗ u_a](t) = [K ⊗ u_a^(k)](t), k in {0, 1, 2}.

    Derivatives fall on u_a (analytic), never on samples (Sec. 3.1).  Regular kernels are
    evaluated in closed form (``closed_form``; pass its result as ``form`` to reuse it)
    where it applies, else by quadrature (``shape_derivative_quadrature``).
    """
    t = np.asarray(t, dtype=float)
    out = np.zeros_like(t)
    if kernel.is_impulsive:
        for tau, w in zip(kernel.times, kernel.weights):
            out += w * ua.value(t - tau, k)
        ua.impulses(k)  # raises if the derivative needs Dirac derivatives
        return out
    if form is _AUTO:
        form = closed_form(kernel, ua, k)
    if form is None:
        return shape_derivative_quadrature(kernel, ua, k, t)
    out = form(t)
    return _impulse_part(kernel, ua, k, t, out)


def shape_impulses(kernel, ua, k):
    """Dirac impulses (times, weights) of d^k/dt^k [K ⊗ u_a] (impulse shapers only)."""
    s_i, c_i = ua.impulses(k)
    if not kernel.is_impulsive or not len(s_i):
        return np.empty(0), np.empty(0)
    times = (kernel.times[:, None] + s_i[None, :]).ravel()
    weights = (kernel.weights[:, None] * c_i[None, :]).ravel()
    order = np.argsort(times)
    times, weights = times[order], weights[order]
    # coincident impulses add (e.g. ZV impulse landing on a trapezium corner)
    keep_t, keep_w = [], []
    for tt, ww in zip(times, weights):
        if keep_t and abs(tt - keep_t[-1]) < 1e-12:
            keep_w[-1] += ww
        else:
            keep_t.append(tt)
            keep_w.append(ww)
    keep_w = np.array(keep_w)
    scale = np.max(np.abs(weights))
    sel = np.abs(keep_w) > 1e-12 * scale
    return np.array(keep_t)[sel], keep_w[sel]


def shape_breakpoints(kernel, ua):
    """Times where [K ⊗ u_a] or its derivatives may be non-smooth."""
    pts = (kernel.times[:, None] + ua.breakpoints()[None, :]).ravel()
    if not kernel.is_impulsive:
        pts = np.concatenate([pts, kernel.times])
    return np.unique(pts)


def moments(fun, breakpoints, t_end):
    """(int_0^T f, int_0^T (T - t) f) of a piecewise-smooth f, exact to rounding."""
    edges = np.unique(np.concatenate([[0.0, t_end], np.clip(breakpoints, 0.0, t_end)]))
    t, w = _support_nodes(edges)
    f = fun(t)
    return float(np.sum(w * f)), float(np.sum(w * (t_end - t) * f))


def cumulative_integrals(fun, breakpoints, grid):
    """First and second running integrals of f at ``grid`` (grid[0] = 0), exact to rounding.

    Gauss quadrature on every interval of the grid merged with the breakpoints, so a
    kink or jump between samples costs no accuracy.
    """
    edges = np.unique(np.concatenate([grid, np.clip(breakpoints, grid[0], grid[-1])]))
    a, b = edges[:-1], edges[1:]
    # 1 ms pieces: a 4-point rule (exact to degree 7) is at rounding level
    x4, w4 = np.polynomial.legendre.leggauss(4)
    t = 0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * x4
    w = 0.5 * (b - a)[:, None] * w4
    f = fun(t.ravel()).reshape(t.shape)
    i1 = np.sum(w * f, axis=1)
    i2 = np.sum(w * (b[:, None] - t) * f, axis=1)
    v = np.concatenate([[0.0], np.cumsum(i1)])
    # p(b) = p(a) + (b - a) v(a) + int_a^b (b - t) f dt
    p = np.concatenate([[0.0], np.cumsum((b - a) * v[:-1] + i2)])
    idx = np.searchsorted(edges, grid)
    return v[idx], p[idx]


# --------------------------------------------------------------------------- closed form
# The regular part of u_a^(k) is a sum of shifted one-sided exponential polynomials
# (the trig functions are periodic in t_a, so the window [0, t_a] is the difference of two
# one-sided copies; the splines are truncated powers), and so is R.  Their convolution is
# again one (Laplace partial fractions, ``_conv_terms``), so K ⊗ u_a^(k) is, between
# breakpoints, a finite sum  Re sum_nu e^(nu u) P_nu(u)  in u = t - (piece start): one
# exponential per distinct rate and sample instead of a quadrature per sample.
#
# Partial fractions of two rates lam1 != lam2 divide by (lam1 - lam2)^n: near-equal rates
# would cancel.  Rates closer than CLOSED_FORM_SEPARATION / (support length), without
# being equal to rounding, fall back to the quadrature (``shape_derivative_quadrature``),
# which bounds the amplification of rounding error by 10^3 at the highest order used.
CLOSED_FORM_SEPARATION = 0.1
# ... and so does a sum of one-sided copies whose magnitudes exceed the result by more
# than this factor (e.g. robust multi-mode trapezium bases): rounding ~ 1e-16 x factor.
CLOSED_FORM_AMPLIFICATION = 1e3


def _ua_elements(ua, k):
    """Regular part of u_a^(k) as [(shift, terms)], terms (c, q, nu): c x^q e^(nu x)/q! H(x).

    Returns None for an unshaped function of unknown structure (quadrature then).
    """
    if isinstance(ua, _Trig):
        w = 2.0 * math.pi / ua.ta
        terms = []
        for m, b in enumerate(ua.coeffs):
            if m == 0:
                if k == 0:
                    terms.append((complex(b), 0, 0j))
                continue
            c = b * (1j * m * w) ** k  # b_m d^k/ds^k cos(m w s) = Re[b_m (j m w)^k e^(j m w s)]
            terms.append((0.5 * c, 0, complex(0.0, m * w)))
            terms.append((0.5 * np.conj(c), 0, complex(0.0, -m * w)))
        terms = tuple(terms)
        neg = tuple((-c, q, nu) for c, q, nu in terms)
        return [(0.0, terms), (ua.ta, neg)]  # window = copy at 0 minus copy at t_a (period t_a)
    if isinstance(ua, _Spline):
        s, c = ua.knots()
        p = ua.power - k
        if p < 0:
            return []
        return [(float(si), ((complex(ci), p, 0j),)) for si, ci in zip(s, c)]
    return None


def _rates_separated(l1s, l2s, span):
    for l1 in l1s:
        for l2 in l2s:
            d = abs(l1 - l2)
            if d <= 1e-12 * max(1.0, abs(l1)):  # _conv_terms treats these as equal
                continue
            if d * span < CLOSED_FORM_SEPARATION:
                return False
    return True


class PiecewiseExpPoly:
    """f(t) = Re sum_nu e^(nu u) sum_r C[nu][p, r] u^r, u = t - edges[p], on piece p.

    Zero before ``edges[0]``; the last piece extends to +inf.  Conjugate rates are folded
    into one (Re(c e^(conj(nu) u)) = Re(conj(c) e^(nu u))), real rates use real arithmetic.
    ``mags`` bound the magnitudes summed into each coefficient (for the rounding estimate)
    and ``span`` is the end of the support that matters.
    """

    amplification = 1.0  # rounding amplification estimate (set by ``checked``)

    def __init__(self, edges, rates, coeffs, mags=None, span=None):
        self.edges = edges
        self.rates = rates  # list of complex
        self.coeffs = coeffs  # list of (n_pieces, r_max + 1) arrays, real for real rates
        self.mags = mags if mags is not None else [np.abs(C) for C in coeffs]
        self.span = float(edges[-1]) if span is None else float(span)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        flat = t.ravel()
        idx = np.searchsorted(self.edges, flat, side="right") - 1
        valid = idx >= 0
        idx = np.where(valid, idx, 0)
        u = flat - self.edges[idx]
        out = np.zeros(flat.shape)
        for nu, C in zip(self.rates, self.coeffs):
            Ci = C[idx]
            poly = Ci[:, -1]
            for r in range(C.shape[1] - 2, -1, -1):
                poly = poly * u + Ci[:, r]
            if nu.imag == 0.0:
                out += poly if nu.real == 0.0 else np.exp(nu.real * u) * poly
            else:
                out += (np.exp(nu * u) * poly).real
        return np.where(valid, out, 0.0).reshape(t.shape)

    def _lengths(self):
        return np.diff(np.append(self.edges, max(self.span, self.edges[-1])))

    def checked(self, limit=None):
        """self if its rounding amplification is below ``limit`` (default
        CLOSED_FORM_AMPLIFICATION), else None.

        The coefficients are sums of one-sided copies that cancel to a compact-support
        result: rounding ~ eps * (sum of magnitudes over the piece), compared here with
        the result's size on the support (9 probes per piece).
        """
        limit = CLOSED_FORM_AMPLIFICATION if limit is None else limit
        lengths = self._lengths()
        bound = np.zeros(len(self.edges))
        for M in self.mags:
            bound += np.polynomial.polynomial.polyval(lengths, M.T, tensor=False)
        probe = self.edges[:, None] + lengths[:, None] * np.linspace(0.0, 1.0, 9)
        size = float(np.max(np.abs(self(probe)), initial=0.0))
        self.amplification = float(np.max(bound, initial=0.0)) / size if size > 0 else math.inf
        if size == 0.0 and float(np.max(bound, initial=0.0)) == 0.0:
            self.amplification = 1.0  # identically zero
        return self if self.amplification <= limit else None

    def derivative(self):
        """d/dt: e^(nu u) (nu P + P') per rate (exact on the coefficients)."""
        coeffs, mags = [], []
        for nu, C, M in zip(self.rates, self.coeffs, self.mags):
            n = nu.real if nu.imag == 0.0 else nu
            D = n * C
            D[:, :-1] += np.arange(1, C.shape[1]) * C[:, 1:]
            B = abs(nu) * M
            B[:, :-1] += np.arange(1, C.shape[1]) * M[:, 1:]
            coeffs.append(D)
            mags.append(B)
        return PiecewiseExpPoly(self.edges, self.rates, coeffs, mags, self.span)

    def times_exp(self, a):
        """f(t) e^(-a t): every rate shifted by -a, piece p scaled by e^(-a edges[p])."""
        e = np.exp(-a * self.edges)[:, None]
        rates = [complex(nu.real - a, nu.imag) for nu in self.rates]
        return PiecewiseExpPoly(self.edges, rates, [C * e for C in self.coeffs],
                                [M * e for M in self.mags], self.span)

    def integral(self):
        """The running integral int_{edges[0]}^t f as a PiecewiseExpPoly, or None.

        Per rate nu != 0 the antiderivative e^(nu u) Q(u) solves nu Q + Q' = P; for
        nu = 0 it is the polynomial antiderivative.  Dividing by nu loses about
        1/(|nu| span) digits, so a rate closer to 0 than CLOSED_FORM_SEPARATION / span
        (without being 0) returns None (use a quadrature instead).
        """
        span = max(self.span, self.edges[-1] - self.edges[0])
        for nu in self.rates:
            if nu != 0 and abs(nu) * span < CLOSED_FORM_SEPARATION:
                return None
        P = len(self.edges)
        npc = self.coeffs[0].shape[1] if self.coeffs else 1
        lengths = np.diff(self.edges)  # the last piece is open: no end value needed
        a0 = np.zeros(P)  # A_p(0): the antiderivative at the start of each piece
        inc = np.zeros(P - 1)  # A_p(L_p) - A_p(0)
        rates, coeffs, mags = [], [], []
        for nu, C, M in zip(self.rates, self.coeffs, self.mags):
            Q = np.zeros((P, npc + 1), dtype=C.dtype)
            B = np.zeros((P, npc + 1))
            if nu == 0:
                Q[:, 1:] = C / np.arange(1, npc + 1)
                B[:, 1:] = M / np.arange(1, npc + 1)
                end = np.polynomial.polynomial.polyval(lengths, Q[:-1].T, tensor=False)
            else:
                n = nu.real if nu.imag == 0.0 else nu
                for r in range(npc - 1, -1, -1):
                    Q[:, r] = (C[:, r] - (r + 1) * Q[:, r + 1]) / n
                    B[:, r] = (M[:, r] + (r + 1) * B[:, r + 1]) / abs(nu)
                end = np.exp(n * lengths) * np.polynomial.polynomial.polyval(
                    lengths, Q[:-1].T, tensor=False)
            start = Q[:, 0].real
            a0 += start
            inc += end.real - start[:-1]
            rates.append(nu)
            coeffs.append(Q)
            mags.append(B)
        # J(edges[p]) = sum of the increments before p; on piece p add J(edges[p]) - A_p(0)
        J = np.concatenate([[0.0], np.cumsum(inc)])
        const = J - a0
        if 0j in rates:
            i0 = rates.index(0j)
        else:
            i0 = len(rates)
            rates.append(0j)
            coeffs.append(np.zeros((P, npc + 1)))
            mags.append(np.zeros((P, npc + 1)))
        coeffs[i0] = coeffs[i0].copy()
        coeffs[i0][:, 0] += const
        mags[i0] = mags[i0].copy()
        mags[i0][:, 0] += np.abs(J) + np.abs(a0)
        return PiecewiseExpPoly(self.edges, rates, coeffs, mags, self.span)


# --------------------------------------------------------------------------- local pieces
# The one-sided form above cancels in two ways that the amplification check catches:
#   (a) partial fractions of a slow rate a against rate 0 (the trapezium's polynomials, the
#       trig functions' constant) give terms ~ q!/a^(q+1) for a result ~ x^(q+1)/(q+1)!
#       (zeta = 0.01: a span ~ 0.2);
#   (b) one-sided copies grow over the whole support and cancel to a compact result: the
#       trapezium's x_+/r copies reach span/r ~ 50 for a result ~ 1.
# ``_closed_form_local`` avoids both.  K and u_a^(k) are cut into finite local pieces (an
# exponential polynomial in the distance from the piece start, expanded once from the
# copies: their cancellation is bounded by one piece, not the support), and every pair of
# pieces is convolved directly on its three sub-pieces (rise, plateau, fall).  Within a
# sub-piece of width m, two terms x^q1 e^(lam x), x^q2 e^(nu x) with |lam - nu| m below
# the radius 1 + 0.4 (q1 + q2) are convolved through the Taylor series of e^((lam - nu) x)
# (an entire function: no division by lam - nu, so slow decays against rate 0 and
# near-equal rates cost nothing); farther apart, partial fractions are well conditioned.
# At that radius both branches lose the same (measured over complex lam - nu: max bound
# / max |result| on [0, m] is 3, 6, 15, 33, 75 for q1 + q2 = 0..4), and it grows away
# from it on either side.  Every term carries a bound on the absolute values summed into
# it, so ``checked`` still sees whatever cancellation remains.  It is the fallback of the
# one-sided form, which ``closed_form`` tries first; rates closer than
# CLOSED_FORM_SEPARATION / span are still sent to the quadrature before either is tried.
LOCAL_TAYLOR_RADIUS = (1.0, 0.4)  # radius = [0] + [1] x (q1 + q2)
_TAYLOR_TOL = 1e-18  # series truncated once a term bound is below this x the first one


def _add_term(acc, c, q, rate, mag):
    key = (q, rate)
    old = acc.get(key)
    acc[key] = (c, mag) if old is None else (old[0] + c, old[1] + mag)


def _terms(acc):
    """(c, q, rate, mag) list of a term accumulator, exact zeros dropped."""
    return [(c, q, rate, mag) for (q, rate), (c, mag) in acc.items() if c != 0]


def _expand_rows(edges, first, end, shift, c, q, g, mag, rates):
    """Coefficients on pieces of terms c (t - shift)^q e^(nu_g (t - shift))/q! that are
    active on the pieces first <= p < end, re-expanded about each piece start edges[p].

    Returns C[p, g, r] (complex), the coefficient of u^r e^(nu_g u) in u = t - edges[p]
    (as in PiecewiseExpPoly): the sum of c e^(nu d) d^(q - r) / (r! (q - r)!) with
    d = edges[p] - shift >= 0, and M[p, g, r], the same sum of absolute values (for the
    rounding bound; ``mag`` bounds |c|).
    """
    c = np.asarray(c, dtype=complex)
    q = np.asarray(q, dtype=int)
    nu = np.asarray(rates, dtype=complex)[g]
    qmax = int(q.max())
    inv_fact = np.array([1.0 / factorial(i) for i in range(qmax + 1)])
    p = np.arange(len(edges))[:, None]
    active = (np.asarray(first)[None, :] <= p) & (p < np.asarray(end)[None, :])
    d = np.where(active, np.clip(edges[:, None] - np.asarray(shift)[None, :], 0.0, None), 0.0)
    ex = np.where(active, np.exp(nu * d), 0.0)
    base, bmag = c * ex, np.asarray(mag) * np.abs(ex)
    onehot = np.zeros((len(c), len(rates)))
    onehot[np.arange(len(c)), g] = 1.0
    C = np.zeros((len(edges), len(rates), qmax + 1), dtype=complex)
    M = np.zeros((len(edges), len(rates), qmax + 1))
    for r in range(qmax + 1):
        pw = np.clip(q - r, 0, None)
        fac = np.where(q >= r, d ** pw * (inv_fact[r] * inv_fact[pw]), 0.0)
        C[:, :, r] = (base * fac) @ onehot
        M[:, :, r] = (bmag * fac) @ onehot
    return C, M


def _rate_table(rates, fold):
    """(distinct rates, {rate: index}); ``fold`` maps lower-half-plane rates to their
    conjugates (valid where the real part of the sum is taken and the coefficient is
    conjugated too, see ``closed_form``)."""
    table, out = {}, []
    for nu in rates:
        nu = complex(nu)
        if fold and nu.imag < 0.0:
            nu = nu.conjugate()
        if nu not in table:
            table[nu] = len(out)
            out.append(nu)
    return out, table


def _piece_terms(C, M, rates, p):
    """Piece p of an expansion as terms (c, r, rate, mag) of c u^r e^(rate u) / r!
    (``_expand_rows`` gives the coefficients of u^r); exact zeros are dropped."""
    return [(C[p, g, r] * factorial(r), r, rates[g], M[p, g, r] * factorial(r))
            for g in range(C.shape[1]) for r in range(C.shape[2]) if C[p, g, r] != 0]


def _value(terms, x):
    """(value, bound) of sum c x^q e^(rate x)/q! and of the same with the mags."""
    val, mag = 0j, 0.0
    for c, q, rate, m in terms:
        f = x ** q / factorial(q)
        e = np.exp(rate * x)
        val += c * e * f
        mag += m * abs(e) * f
    return val, mag


def _reverse(terms, width):
    """f(width - x) for f = sum c x^q e^(rate x)/q!: the same form with rates -rate."""
    acc = {}
    for c, q, rate, m in terms:
        e = np.exp(rate * width)
        for r in range(q + 1):
            f = width ** (q - r) / factorial(q - r)
            _add_term(acc, c * e * f * (-1) ** r, r, -rate, m * abs(e) * f)
    return _terms(acc)


def _onesided_local(f_terms, g_terms, width):
    """int_0^x f(tau) g(x - tau) dtau for x in [0, width] (f, g exponential polynomials).

    For one pair c1 tau^q1 e^(lam tau)/q1! and c2 y^q2 e^(nu y)/q2!, with delta = lam - nu:
    if |delta| width is within the radius (LOCAL_TAYLOR_RADIUS) the integrand is
    e^(nu x) e^(delta tau) tau^q1 (x - tau)^q2 / (q1! q2!), and
    e^(delta tau) tau^q1/q1! = sum_k delta^k C(q1 + k, k) tau^(q1 + k)/(q1 + k)!, whose
    convolution with y^q2/q2! is x^(q1 + q2 + k + 1)/(q1 + q2 + k + 1)!: a series in
    (delta x)^k / k! (rate 0 is kept as the base where there is one, so that the result is
    a plain polynomial there).  Otherwise partial fractions, as in ``_conv_terms``.
    """
    acc = {}
    for tf in f_terms:
        for tg in g_terms:
            if tf[2] == 0 and tg[2] != 0:  # convolution commutes: put the rate 0 in the base
                (c1, q1, l1, m1), (c2, q2, l2, m2) = tg, tf
            else:
                (c1, q1, l1, m1), (c2, q2, l2, m2) = tf, tg
            c, mag, d = c1 * c2, m1 * m2, l1 - l2
            if abs(d) * width <= LOCAL_TAYLOR_RADIUS[0] + LOCAL_TAYLOR_RADIUS[1] * (q1 + q2):
                n0 = q1 + q2 + 1
                first = width ** n0 / factorial(n0)
                for k in range(200):
                    n = n0 + k
                    coef = comb(q1 + k, k) * d ** k
                    _add_term(acc, c * coef, n, l2, mag * abs(coef))
                    if abs(coef) * width ** n / factorial(n) <= _TAYLOR_TOL * first:
                        break
                else:  # pragma: no cover - consecutive terms shrink by <= radius / (k + 1)
                    raise AssertionError("Taylor series did not converge")
                continue
            m, n = q1 + 1, q2 + 1
            for i in range(1, m + 1):
                coef = (-1) ** (m - i) * comb(n + m - i - 1, m - i) / d ** (n + m - i)
                _add_term(acc, c * coef, i - 1, l1, mag * abs(coef))
            for j in range(1, n + 1):
                coef = (-1) ** (n - j) * comb(m + n - j - 1, n - j) / (-d) ** (m + n - j)
                _add_term(acc, c * coef, j - 1, l2, mag * abs(coef))
    return _terms(acc)


def _plateau(short, long_, width):
    """int_0^width s(tau) l(width + u - tau) dtau in u >= 0 (s has width ``width``).

    l(u + width - tau) = sum_j u^j/j! e^(nu u) l_j(width - tau), l_j the term with power
    q - j, so the coefficient of u^j e^(nu u)/j! is (s ⊗ l_j)(width).
    """
    acc = {}
    for c, q, rate, m in long_:
        for j in range(q + 1):
            val, mag = _value(_onesided_local(short, [(c, q - j, rate, m)], width), width)
            _add_term(acc, val, j, rate, mag)
    return _terms(acc)


def _pair_pieces(f_terms, f_len, g_terms, g_len):
    """f ⊗ g for f, g on [0, f_len), [0, g_len): [(start, end, terms in u = t - start)]."""
    m, M = min(f_len, g_len), max(f_len, g_len)
    out = [(0.0, m, _onesided_local(f_terms, g_terms, m))]
    if M > m:
        short, long_ = (f_terms, g_terms) if f_len <= g_len else (g_terms, f_terms)
        out.append((m, M, _plateau(short, long_, m)))
    # fall: t = f_len + g_len - v, and f ⊗ g there is (f(f_len - .) ⊗ g(g_len - .))(v)
    fall = _onesided_local(_reverse(f_terms, f_len), _reverse(g_terms, g_len), m)
    out.append((M, f_len + g_len, _reverse(fall, m)))
    return out


def _kernel_pieces(kernel):
    """K on [0, length) as [(start, width, terms)], or None.

    The pieces are expanded from the one-sided copies w_j R(t - tau_j); None if they
    cancel by more than CLOSED_FORM_AMPLIFICATION already (as for the robust multi-mode
    trapezium kernels) or do not cancel to rounding past ``length`` (K is compact).
    Conjugate rates are folded (Re is taken of R, and u_a is real).
    """
    live = kernel.weights != 0.0
    taus, ws = kernel.times[live], kernel.weights[live]
    edges = np.unique(taus)
    edges = np.append(edges[edges < kernel.length], kernel.length)
    if len(edges) < 2:
        return []
    rates, table = _rate_table([lam for _, _, lam in kernel.terms], fold=True)
    rows = []
    for tau, w in zip(taus, ws):
        for c, q, lam in kernel.terms:
            c = w * c
            if lam.imag < 0.0:
                c, lam = np.conj(c), np.conj(lam)
            rows.append((np.searchsorted(edges, tau), tau, c, q, table[complex(lam)], abs(c)))
    first, shift, c, q, g, mag = (np.array(v) for v in zip(*rows))
    C, M = _expand_rows(edges, first, np.full(len(rows), len(edges)), shift, c, q, g, mag, rates)
    if np.max(np.abs(C[-1]), initial=0.0) > 1e-12 * np.max(M[-1], initial=0.0):
        return None  # not compact: the last copies must cancel past the support
    C[-1], M[-1] = 0.0, 0.0
    coeffs = [C[:, i].real if nu.imag == 0.0 else C[:, i] for i, nu in enumerate(rates)]
    form = PiecewiseExpPoly(edges, rates, coeffs, [M[:, i] for i in range(len(rates))], kernel.length)
    if form.checked() is None:
        return None
    return [(float(edges[p]), float(edges[p + 1] - edges[p]), _piece_terms(C, M, rates, p))
            for p in range(len(edges) - 1)]


def _ua_pieces(ua, k):
    """Regular part of u_a^(k) as [(start, width, terms)] (terms summing to a real u_a),
    or None for an unknown u_a or a spline that does not end at its last knot."""
    elems = _ua_elements(ua, k)
    if elems is None:
        return None
    if isinstance(ua, _Trig):  # the window [0, t_a) of the copy at 0
        return [(0.0, ua.ta, [(c, q, nu, abs(c)) for c, q, nu in elems[0][1]])]
    copies = [(s, c, q, nu) for s, terms in elems for c, q, nu in terms]
    if not copies:
        return []
    edges = np.unique([e[0] for e in copies])
    rates, table = _rate_table([e[3] for e in copies], fold=False)
    shift, c, q, g = (np.array(v) for v in zip(*[(s, c, q, table[complex(nu)])
                                                   for s, c, q, nu in copies]))
    C, M = _expand_rows(edges, np.searchsorted(edges, shift), np.full(len(copies), len(edges)),
                        shift, c, q, g, np.abs(c), rates)
    if np.max(np.abs(C[-1]), initial=0.0) > 1e-12 * np.max(M[-1], initial=0.0):
        return None
    pieces = []
    for p in range(len(edges) - 1):
        terms = _piece_terms(C, M, rates, p)
        if terms:  # (the trapezium's u_a' is 0 on its plateau)
            pieces.append((float(edges[p]), float(edges[p + 1] - edges[p]), terms))
    return pieces


def _closed_form_local(kernel, ua, k):
    """``closed_form`` from finite local pieces (see above), or None."""
    kp = _kernel_pieces(kernel)
    up = None if kp is None else _ua_pieces(ua, k)
    if up is None:
        return None
    span = kernel.length + ua.ta
    subs = []  # (start, end, terms) in absolute time
    for a, la, terms_a in kp:
        for b, lb, terms_b in up:
            for s, e, terms in _pair_pieces(terms_a, la, terms_b, lb):
                if terms:
                    subs.append((a + b + s, a + b + e, terms))
    if not subs:
        return PiecewiseExpPoly(np.array([0.0]), [], [], [], span)
    # Breakpoints from different pairs that agree to rounding are one edge: every pair's
    # sum is continuous, but a gap of one ulp between two sub-pieces would drop both.
    bps = np.unique(np.array([[s, e] for s, e, _ in subs]).ravel())
    group = np.concatenate([[True], np.diff(bps) > 1e-14 * max(1.0, span)])
    edges = bps[group]
    gid = np.cumsum(group) - 1
    rates, table = _rate_table([nu for _, _, terms in subs for _, _, nu, _ in terms], fold=True)
    rows = []  # (first piece, end piece, start, c, q, rate index, mag)
    for s, e, terms in subs:
        i0, i1 = gid[np.searchsorted(bps, s)], gid[np.searchsorted(bps, e)]
        for c, q, nu, mag in terms:
            if nu.imag < 0.0:  # Re(c e^(conj(nu) u)) = Re(conj(c) e^(nu u))
                c, nu = np.conj(c), np.conj(nu)
            rows.append((i0, i1, s, c, q, table[complex(nu)], mag))
    first, end, shift, c, q, g, mag = (np.array(v) for v in zip(*rows))
    C, M = _expand_rows(edges, first, end, shift, c, q, g, mag, rates)
    coeffs = [C[:, i].real.copy() if nu.imag == 0.0 else C[:, i].copy() for i, nu in enumerate(rates)]
    mags = [M[:, i] for i in range(len(rates))]
    return PiecewiseExpPoly(edges, rates, coeffs, mags, span).checked()


def closed_form(kernel, ua, k):
    """Regular part of [K ⊗ u_a^(k)] without its Dirac part, as a PiecewiseExpPoly.

    The one-sided form (copies of R ⊗ E_i) is tried first; if its rounding amplification
    is too large, the local-piece form (``_closed_form_local``).  Returns None when the
    closed form does not apply (impulsive kernel, unknown u_a, near-equal rates: see
    CLOSED_FORM_SEPARATION) or both forms are ill-conditioned; the impulses of u_a^(k),
    which give w_j c_i R(t - tau_j - s_i), are left to ``shape_derivative``.
    """
    if kernel.is_impulsive:
        return None
    elems = _ua_elements(ua, k)
    if elems is None:
        return None
    span = kernel.length + ua.ta
    lam_k = [lam for _, _, lam in kernel.terms]
    lam_u = [nu for _, terms in elems for _, _, nu in terms]
    if not _rates_separated(lam_k, lam_u, span):
        return None
    # one-sided pieces G_i = R_c ⊗ E_i, then copies at tau_j + s_i with weight w_j
    # every term of every copy: shift tau_j + s_i, coefficient w_j c, power q, rate nu
    # (conjugate rates folded into the upper half plane)
    keys, rates = {}, []
    s_e, c_e, q_e, g_e = [], [], [], []
    for s_i, terms in elems:
        for c, q, nu in _conv_terms(kernel.terms, terms):
            if nu.imag < 0.0:
                c, nu = np.conj(c), np.conj(nu)
            key = (nu.real, nu.imag)
            if key not in keys:
                keys[key] = len(rates)
                rates.append(complex(nu))
            s_e.append(s_i)
            c_e.append(c)
            q_e.append(q)
            g_e.append(keys[key])
    live = kernel.weights != 0.0
    if not s_e or not np.any(live):
        return PiecewiseExpPoly(np.array([0.0]), [], [], [], span)
    tau, w = kernel.times[live], kernel.weights[live]
    n_t = len(s_e)
    S = (tau[:, None] + np.array(s_e)[None, :]).ravel()
    Cw = (w[:, None] * np.array(c_e, dtype=complex)[None, :]).ravel()
    Q = np.tile(np.array(q_e), len(tau))
    NU = np.tile(np.array([rates[g] for g in g_e]), len(tau))
    onehot = np.zeros((n_t, len(rates)))
    onehot[np.arange(n_t), g_e] = 1.0
    onehot = np.tile(onehot, (len(tau), 1))
    edges = np.unique(S)
    qmax = int(Q.max())
    inv_fact = np.array([1.0 / factorial(i) for i in range(qmax + 1)])
    # C[p, g, r] = sum over active terms e of rate g: w c e^(nu d) d^(q-r) / (r! (q-r)!),
    # d = edges[p] - shift >= 0; M the same with absolute values (for the rounding bound)
    C = np.zeros((len(edges), len(rates), qmax + 1), dtype=complex)
    M = np.zeros((len(edges), len(rates), qmax + 1))
    chunk = max(1, 200000 // len(S))
    for p0 in range(0, len(edges), chunk):
        d = edges[p0:p0 + chunk, None] - S[None, :]
        active = d >= 0.0
        d = np.where(active, d, 0.0)
        base = np.where(active, Cw * np.exp(NU * d), 0.0)
        for r in range(qmax + 1):
            pw = np.clip(Q - r, 0, None)
            fac = np.where(Q >= r, d ** pw * (inv_fact[r] * inv_fact[pw]), 0.0)
            v = base * fac
            C[p0:p0 + chunk, :, r] = v @ onehot
            M[p0:p0 + chunk, :, r] = np.abs(v) @ onehot
    coeffs = [C[:, g, :].real.copy() if nu.imag == 0.0 else C[:, g, :].copy()
              for g, nu in enumerate(rates)]
    mag = [M[:, g, :] for g in range(len(rates))]
    form = PiecewiseExpPoly(edges, rates, coeffs, mag, span).checked()
    return form if form is not None else _closed_form_local(kernel, ua, k)


def shape_derivative_quadrature(kernel, ua, k, t, sub=_SUBPIECES):
    """``shape_derivative`` by Gauss quadrature per sample (the independent oracle).

    Each smooth piece gets ``sub`` x 12 Gauss nodes.  The default 2 x 12 is not always at
    rounding level: over a long t_a, R of a multi-mode or versine-based kernel oscillates
    too often for 24 nodes (relative errors up to ~1e-11 for k <= 1, ~1e-9 for k = 2).
    """
    t = np.asarray(t, dtype=float)
    out = np.zeros_like(t)
    for tau, w in zip(kernel.times, kernel.weights):
        mask = t > tau
        if np.any(mask):
            out[mask] += w * _conv_R_with(kernel, ua, k, t[mask] - tau, sub)
    return out


def _impulse_part(kernel, ua, k, t, out):
    """Adds sum_j w_j sum_i c_i R(t - tau_j - s_i) (impulses of u_a^(k)) to ``out``."""
    s_i, c_i = ua.impulses(k)
    if not len(s_i):
        return out
    for tau, w in zip(kernel.times, kernel.weights):
        mask = t > tau
        if np.any(mask):
            x = t[mask] - tau
            val = np.zeros_like(x)
            for s, c in zip(s_i, c_i):
                val = val + c * kernel.R(x - s)
            out[mask] += w * val
    return out
