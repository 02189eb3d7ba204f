"""Shaper kernels K, their convolution (eq. 23) and the base functions u_b (eq. 6).

Every shaped command of this package has the form (Sec. 2.3, eqs. 11-12, 23)

    s(t) = A * [K ⊗ u_a](t),     K(t) = sum_j w_j R(t - tau_j)

where ``K`` is the *shaper kernel*: an impulse train (times ``tau_j``, weights
``w_j``) convolved with ``R``, either a Dirac delta (impulse shapers: ZV, ZVD, EI,
OAT) or a real exponential polynomial ``R(t) = Re sum c t^q e^(lam t) / q!`` for
``t >= 0`` (the proposed method).  The damped rescaled pulse of eq. (6),
``e^(-a t)`` on ``[0, 1/f_d)``, is ``E_a ⊗ (delta - e^(-a t_b) delta_(t_b))`` with
``E_a(t) = e^(-a t) H(t)``, so convolving single-mode designs (eq. 23) stays in this
class (``convolve``, by partial fractions: ``conv_terms``) and the convolution with u_a
is one smooth quadrature: exact to rounding.  ``base_kernel`` is the proposed method's
single-mode kernel for each base u_b, rescaled so that its first spectral zero
(``first_spectral_zero``) is at f_d (Sec. 2.2); ``impulse_kernel`` that of an impulse
shaper (``shapers`` gives their times and weights).
"""

from __future__ import annotations

import dataclasses
import math
from math import comb, factorial

import numpy as np

from zvshape_ros.errors import InputError

from ._numeric import brentq
from .quadrature import support_nodes
from .unshaped import COSINE_SERIES, cosine_series, trapezium_knots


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
        # R is 0 before 0: evaluated there, e^(lam tau) of a fast decay overflows (tau = -3 s
        # at 310 /s) only to be masked out
        inside = np.where(tau >= 0.0, tau, 0.0)
        out = np.zeros(tau.shape, dtype=complex)
        for c, q, lam in self.terms:
            out += c * inside ** q * np.exp(lam * inside) / factorial(q)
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
        t, w = support_nodes(np.concatenate([[0.0, self.length], self.times]))
        return float(np.sum(w * self.evaluate(t)))

    def evaluate(self, t):
        """K(t) (regular kernels only)."""
        t = np.asarray(t, dtype=float)
        return np.sum(self.weights * self.R(t[..., None] - self.times), axis=-1)


def _merge_terms(terms):
    merged = {}
    for c, q, lam in terms:
        key = (q, round(lam.real, 12), round(lam.imag, 12))
        merged[key] = merged.get(key, (0j, q, lam))
        merged[key] = (merged[key][0] + c, q, lam)
    return tuple(v for v in merged.values() if abs(v[0]) > 0.0)


def partial_fractions(m, n, d):
    """1 / ((s - l1)^m (s - l2)^n) in partial fractions, for d = l1 - l2 != 0.

    Yields (coef, q, side) for the terms coef / (s - l)^(q + 1), l = l1 (side 0) or l2
    (side 1), i.e. coef t^q e^(l t) / q! in time: first the m powers of l1, then the n of l2.

    Examples
    --------
    >>> [(coef, q, side) for coef, q, side in partial_fractions(1, 1, 2.0)]
    [(0.5, 0, 0), (-0.5, 0, 1)]
    """
    for i in range(1, m + 1):  # coefficient of 1/(s - l1)^i
        yield (-1) ** (m - i) * comb(n + m - i - 1, m - i) / d ** (n + m - i), i - 1, 0
    for j in range(1, n + 1):  # coefficient of 1/(s - l2)^j
        yield (-1) ** (n - j) * comb(m + n - j - 1, n - j) / (-d) ** (m + n - j), j - 1, 1


def conv_terms(t1, t2):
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
            for coef, q, side in partial_fractions(m, n, l1 - l2):
                out.append((c * coef, q, (l1, l2)[side]))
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
        terms = tuple((0.25 * c, q, l) for c, q, l in conv_terms(full1, full2))
    order = np.argsort(times, kind="stable")
    return Kernel(times[order], weights[order], terms, k1.length + k2.length, factors)


def impulse_kernel(times, weights):
    """Impulse-shaper kernel (R = delta)."""
    times = np.asarray(times, dtype=float)
    return Kernel(times, np.asarray(weights, dtype=float), (), float(times.max()))


BASES = ("pulse", "versine", "double_harmonic", "trapezium")
TRAPEZIUM_BASE_RISE = 0.25  # rise fraction of the trapezium used as a *base* function


def _base_prototype(name):
    """Prototype b(s) on [0, 1] as a callable."""
    if name in COSINE_SERIES:
        return lambda s: cosine_series(COSINE_SERIES[name], s)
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
    b = _base_prototype(name)
    edges = np.array([0.0, TRAPEZIUM_BASE_RISE, 1 - TRAPEZIUM_BASE_RISE, 1.0])
    s, w = support_nodes(edges)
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
    >>> from zvshape_ros.shaping.modes import Mode
    >>> k = base_kernel("pulse", Mode(1.0, 0.2))
    >>> abs(k.laplace(Mode(1.0, 0.2).pole)) < 1e-15
    True
    """
    a = mode.decay if decay is None else float(decay)
    tb = base_duration(name, mode.fd)
    e = math.exp(-a * tb)
    if name == "trapezium":
        s, c = trapezium_knots(TRAPEZIUM_BASE_RISE * tb, tb)
        return Kernel(s, c * np.exp(-a * s), ((1.0 + 0j, 1, complex(-a)),), tb)
    # pulse/versine/double harmonic: sum_m b_m cos(m w t) e^(-a t) on [0, tb), w tb = 2 pi,
    # so every harmonic is truncated by the same pair of impulses (delta - e^(-a tb) delta_tb).
    w = 2 * math.pi / tb
    terms = tuple((complex(b), 0, complex(-a, m * w)) for m, b in enumerate(COSINE_SERIES[name]))
    return Kernel(np.array([0.0, tb]), np.array([1.0, -e]), terms, tb)

