"""The unshaped functions u_a of Sec. 2.3: versine, double harmonic (eqs. 26-27),
the paper's trapezium and the rectangular pulse.

Each u_a on [0, t_a] gives its value and first two derivatives (the regular part, and the
Dirac impulses where it jumps or kinks), and its structure (``ua_elements``): a sum of
shifted one-sided exponential polynomials, which the closed forms (``closedform``) and the
state-space sampler (``statespace``) convolve with the kernel.

The pulse, the versine and the double harmonic are also base functions u_b (``kernels``);
their cosine series (``COSINE_SERIES``) and the trapezium's knots (``trapezium_knots``)
are written here once, for both uses.
"""

from __future__ import annotations

import math
from math import factorial

import numpy as np

from zvshape_ros.errors import InputError

from .modes import finite_positive

#: b_m of u(s) = sum_m b_m cos(2 pi m s), m = 0, 1, ..., on s in [0, 1]: the rectangular
#: pulse (b_0 alone), the versine 1 - cos 2 pi s (eq. 26) and the double harmonic
#: [1 - cos 2 pi s] - [1 - cos 4 pi s]/4 (eq. 27).  Used as u_a (``Trig``) and as the base
#: functions u_b of the proposed method (``kernels.base_kernel``).
COSINE_SERIES = {"pulse": (1.0,), "versine": (1.0, -1.0), "double_harmonic": (0.75, -1.0, 0.25)}


def cosine_series(coeffs, s):
    """u(s) = sum_m b_m cos(2 pi m s) for b = ``coeffs`` (see COSINE_SERIES), s in [0, 1].

    Summed as u(0) - sum_(m >= 1) b_m [1 - cos(2 pi m s)], the paper's sum of versines
    (eqs. 26-27): near s = 0 and 1, where u is small, nothing large cancels.

    Examples
    --------
    >>> s = np.array([0.0, 0.5, 1.0])
    >>> cosine_series(COSINE_SERIES["versine"], s).tolist()
    [0.0, 2.0, 0.0]
    >>> cosine_series(COSINE_SERIES["double_harmonic"], s).tolist()
    [0.0, 2.0, 0.0]
    """
    out = np.full_like(s, sum(coeffs))
    for m, b in enumerate(coeffs[1:], 1):
        out = out - b * (1 - np.cos(2 * np.pi * m * s))
    return out


def trapezium_knots(rise, length):
    """Knots s_i and weights c_i of a trapezium of height 1 on [0, length] with linear
    slopes of ``rise`` (s): sum_i c_i (t - s_i)_+ (a truncated-power spline of power 1)."""
    return np.array([0.0, rise, length - rise, length]), np.array([1.0, -1.0, -1.0, 1.0]) / rise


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


class Trig(Unshaped):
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


class Versine(Trig):
    """Versine, eq. (26): u_a(s) = 1 - cos(2 pi s); C1 at both ends."""

    name = "versine"
    coeffs = COSINE_SERIES["versine"]


class DoubleHarmonic(Trig):
    """Double harmonic, eq. (27): [1 - cos 2 pi s] - [1 - cos 4 pi s]/4; C2 at both ends."""

    name = "double_harmonic"
    coeffs = COSINE_SERIES["double_harmonic"]


class Spline(Unshaped):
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


class Pulse(Spline):
    """Rectangular pulse of height 1 on [0, t_a)."""

    name = "pulse"
    power = 0

    def knots(self):
        return np.array([0.0, self.ta]), np.array([1.0, -1.0])

    def integral(self):
        return self.ta


class Trapezium(Spline):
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
        return trapezium_knots(self.rise, self.ta)

    def integral(self):
        return self.ta - self.rise


UNSHAPED_CLASSES = {c.name: c for c in (Versine, DoubleHarmonic, Trapezium, Pulse)}
UNSHAPED = tuple(UNSHAPED_CLASSES)


def make_unshaped(name, ta):
    """Instantiate the unshaped function ``name`` with duration ``ta`` (s)."""
    if name not in UNSHAPED_CLASSES:
        raise InputError("unshaped", name, f"one of {', '.join(UNSHAPED)}")
    cls = UNSHAPED_CLASSES[name]
    ta = finite_positive("unshaped_duration", ta, " (s)")
    return cls(ta)


def ua_elements(ua, k):
    """Regular part of u_a^(k) as [(shift, terms)], terms (c, q, nu): c x^q e^(nu x)/q! H(x).

    Returns None for an unshaped function of unknown structure (quadrature then).
    """
    if isinstance(ua, Trig):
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
    if isinstance(ua, Spline):
        s, c = ua.knots()
        p = ua.power - k
        if p < 0:
            return []
        return [(float(si), ((complex(ci), p, 0j),)) for si, ci in zip(s, c)]
    return None

