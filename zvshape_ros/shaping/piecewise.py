"""Piecewise exponential polynomials: the form every closed form of the library takes.

``PiecewiseExpPoly`` is f(t) = Re sum_nu e^(nu u) P_nu(u) on each piece, u the time from the
piece start, with a bound on the magnitudes summed into each coefficient, so that the
rounding of a form that was built by cancellation is known (``checked``); it
differentiates, multiplies by e^(-a t) and integrates exactly on its coefficients.
``expand_rows`` builds such coefficients from shifted one-sided terms, ``rate_table``
folds conjugate rates into one.  CLOSED_FORM_SEPARATION and CLOSED_FORM_AMPLIFICATION say
when a form is not to be trusted (and the quadrature is used instead).
"""

from __future__ import annotations

import math
from math import factorial

import numpy as np

# Partial fractions of two rates lam1 != lam2 divide by (lam1 - lam2)^n: near-equal rates
# would cancel.  Rates closer than CLOSED_FORM_SEPARATION / (support length), without
# being equal to rounding, fall back to the quadrature (``shape_derivative_quadrature``),
# which bounds the amplification of rounding error by 10^3 at the highest order used.
CLOSED_FORM_SEPARATION = 0.1
# ... and so does a sum of one-sided copies whose magnitudes exceed the result by more
# than this factor (e.g. robust multi-mode trapezium bases): rounding ~ 1e-16 x factor.
CLOSED_FORM_AMPLIFICATION = 1e3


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


def expand_rows(edges, first, end, shift, c, q, g, rates, mag=None, bounds=True, budget=None):
    """Coefficients on pieces of terms c (t - shift)^q e^(nu_g (t - shift))/q! that are
    active on the pieces first <= p < end, re-expanded about each piece start edges[p].

    Parameters
    ----------
    edges : ndarray
        Piece starts (s), increasing; every shift is one of them.
    first, end : array_like of int
        Per term (row), the pieces it is active on: first <= p < end.
    shift, c, q, g : array_like
        Per term: its start (s), coefficient, power and index into ``rates``.
    rates : sequence of complex
        The distinct rates nu_g.
    mag : array_like, optional
        Per term, a bound on |c|; by default each summand is bounded by its own magnitude.
    bounds : bool
        Also return M (the rounding bounds); False skips them.
    budget : int, optional
        Most elements of a (pieces x terms) work array: the pieces are expanded in chunks
        of at most ``budget // len(c)``; by default all at once.

    Returns
    -------
    C : ndarray (pieces, rates, qmax + 1) of complex
        C[p, g, r], the coefficient of u^r e^(nu_g u) in u = t - edges[p] (as in
        PiecewiseExpPoly): the sum of c e^(nu d) d^(q - r) / (r! (q - r)!) over the terms
        active on p, d = edges[p] - shift >= 0.
    M : ndarray (pieces, rates, qmax + 1) or None
        The same sums of magnitudes (``mag`` in place of |c|), for the rounding bound.
    """
    c = np.asarray(c, dtype=complex)
    q = np.asarray(q, dtype=int)
    first, end, shift = np.asarray(first), np.asarray(end), np.asarray(shift)
    nu = np.asarray(rates, dtype=complex)[g]
    qmax = int(q.max())
    inv_fact = np.array([1.0 / factorial(i) for i in range(qmax + 1)])
    onehot = np.zeros((len(c), len(rates)))
    onehot[np.arange(len(c)), g] = 1.0
    P = len(edges)
    C = np.zeros((P, len(rates), qmax + 1), dtype=complex)
    M = np.zeros((P, len(rates), qmax + 1)) if bounds else None
    chunk = P if budget is None else max(1, budget // len(c))
    for p0 in range(0, P, chunk):
        p = np.arange(p0, min(P, p0 + chunk))[:, None]
        rows = slice(p0, p0 + chunk)
        active = (first[None, :] <= p) & (p < end[None, :])
        d = np.where(active, np.clip(edges[p] - shift[None, :], 0.0, None), 0.0)
        ex = np.exp(nu * d)
        base = np.where(active, c * ex, 0.0)
        if bounds and mag is not None:
            bmag = np.where(active, np.asarray(mag) * np.abs(ex), 0.0)
        for r in range(qmax + 1):
            pw = np.clip(q - r, 0, None)
            fac = np.where(q >= r, d ** pw * (inv_fact[r] * inv_fact[pw]), 0.0)
            v = base * fac
            C[rows, :, r] = v @ onehot
            if bounds:
                M[rows, :, r] = (np.abs(v) if mag is None else bmag * fac) @ onehot
    return C, M


def rate_table(rates, fold):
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

