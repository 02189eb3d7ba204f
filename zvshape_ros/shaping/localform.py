"""Closed form of [K ⊗ u_a^(k)] from finite local pieces: the fallback of ``closedform``.

The one-sided form of ``closedform`` cancels in two ways that the amplification check
catches:

(a) partial fractions of a slow rate a against rate 0 (the trapezium's polynomials, the
    trig functions' constant) give terms ~ q!/a^(q+1) for a result ~ x^(q+1)/(q+1)!
    (zeta = 0.01: a span ~ 0.2);
(b) one-sided copies grow over the whole support and cancel to a compact result: the
    trapezium's x_+/r copies reach span/r ~ 50 for a result ~ 1.

``closed_form_local`` avoids both.  K and u_a^(k) are cut into finite local pieces (an
exponential polynomial in the distance from the piece start, expanded once from the
copies: their cancellation is bounded by one piece, not the support), and every pair of
pieces is convolved directly on its three sub-pieces (rise, plateau, fall).  Within a
sub-piece of width m, two terms x^q1 e^(lam x), x^q2 e^(nu x) with |lam - nu| m below
the radius 1 + 0.4 (q1 + q2) are convolved through the Taylor series of e^((lam - nu) x)
(an entire function: no division by lam - nu, so slow decays against rate 0 and
near-equal rates cost nothing); farther apart, partial fractions are well conditioned.
At that radius both branches lose the same (measured over complex lam - nu: max bound
/ max |result| on [0, m] is 3, 6, 15, 33, 75 for q1 + q2 = 0..4), and it grows away
from it on either side.  Every term carries a bound on the absolute values summed into
it, so ``checked`` still sees whatever cancellation remains.  It is the fallback of the
one-sided form, which ``closed_form`` tries first; rates closer than
CLOSED_FORM_SEPARATION / span are still sent to the quadrature before either is tried.
"""

from __future__ import annotations

from math import comb, factorial

import numpy as np

from .kernels import partial_fractions
from .piecewise import PiecewiseExpPoly, expand_rows, rate_table
from .unshaped import Trig, ua_elements

LOCAL_TAYLOR_RADIUS = (1.0, 0.4)  # radius = [0] + [1] x (q1 + q2)
_TAYLOR_TOL = 1e-18  # series truncated once a term bound is below this x the first one


def _add_term(acc, c, q, rate, mag):
    key = (q, rate)
    old = acc.get(key)
    acc[key] = (c, mag) if old is None else (old[0] + c, old[1] + mag)


def _terms(acc):
    """(c, q, rate, mag) list of a term accumulator, exact zeros dropped."""
    return [(c, q, rate, mag) for (q, rate), (c, mag) in acc.items() if c != 0]


def _piece_terms(C, M, rates, p):
    """Piece p of an expansion as terms (c, r, rate, mag) of c u^r e^(rate u) / r!
    (``expand_rows`` gives the coefficients of u^r); exact zeros are dropped."""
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
    a plain polynomial there).  Otherwise partial fractions (``kernels.partial_fractions``).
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
            for coef, q, side in partial_fractions(q1 + 1, q2 + 1, d):
                _add_term(acc, c * coef, q, (l1, l2)[side], mag * abs(coef))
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
    rates, table = rate_table([lam for _, _, lam in kernel.terms], fold=True)
    rows = []
    for tau, w in zip(taus, ws):
        for c, q, lam in kernel.terms:
            c = w * c
            if lam.imag < 0.0:
                c, lam = np.conj(c), np.conj(lam)
            rows.append((np.searchsorted(edges, tau), tau, c, q, table[complex(lam)], abs(c)))
    first, shift, c, q, g, mag = (np.array(v) for v in zip(*rows))
    C, M = expand_rows(edges, first, np.full(len(rows), len(edges)), shift, c, q, g, rates, mag)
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
    elems = ua_elements(ua, k)
    if elems is None:
        return None
    if isinstance(ua, Trig):  # the window [0, t_a) of the copy at 0
        return [(0.0, ua.ta, [(c, q, nu, abs(c)) for c, q, nu in elems[0][1]])]
    copies = [(s, c, q, nu) for s, terms in elems for c, q, nu in terms]
    if not copies:
        return []
    edges = np.unique([e[0] for e in copies])
    rates, table = rate_table([e[3] for e in copies], fold=False)
    shift, c, q, g = (np.array(v) for v in zip(*[(s, c, q, table[complex(nu)])
                                                   for s, c, q, nu in copies]))
    C, M = expand_rows(edges, np.searchsorted(edges, shift), np.full(len(copies), len(edges)),
                       shift, c, q, g, rates, np.abs(c))
    if np.max(np.abs(C[-1]), initial=0.0) > 1e-12 * np.max(M[-1], initial=0.0):
        return None
    pieces = []
    for p in range(len(edges) - 1):
        terms = _piece_terms(C, M, rates, p)
        if terms:  # (the trapezium's u_a' is 0 on its plateau)
            pieces.append((float(edges[p]), float(edges[p + 1] - edges[p]), terms))
    return pieces


def closed_form_local(kernel, ua, k):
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
    rates, table = rate_table([nu for _, _, terms in subs for _, _, nu, _ in terms], fold=True)
    rows = []  # (first piece, end piece, start, c, q, rate index, mag)
    for s, e, terms in subs:
        i0, i1 = gid[np.searchsorted(bps, s)], gid[np.searchsorted(bps, e)]
        for c, q, nu, mag in terms:
            if nu.imag < 0.0:  # Re(c e^(conj(nu) u)) = Re(conj(c) e^(nu u))
                c, nu = np.conj(c), np.conj(nu)
            rows.append((i0, i1, s, c, q, table[complex(nu)], mag))
    first, end, shift, c, q, g, mag = (np.array(v) for v in zip(*rows))
    C, M = expand_rows(edges, first, end, shift, c, q, g, rates, mag)
    coeffs = [C[:, i].real.copy() if nu.imag == 0.0 else C[:, i].copy() for i, nu in enumerate(rates)]
    mags = [M[:, i] for i in range(len(rates))]
    return PiecewiseExpPoly(edges, rates, coeffs, mags, span).checked()

