"""Closed form of the regular part of [K ⊗ u_a^(k)]: one exponential per rate and sample.

The regular part of u_a^(k) is a sum of shifted one-sided exponential polynomials (the
trig functions are periodic in t_a, so the window [0, t_a] is the difference of two
one-sided copies; the splines are truncated powers), and so is R.  Their convolution is
again one (Laplace partial fractions, ``kernels.conv_terms``), so K ⊗ u_a^(k) is, between
breakpoints, a finite sum  Re sum_nu e^(nu u) P_nu(u)  in u = t - (piece start): one
exponential per distinct rate and sample instead of a quadrature per sample.
``closed_form`` builds it from the one-sided copies and, where their cancellation is too
large, from local pieces (``localform``); where neither is trustworthy it returns None and
the caller samples another way (``evaluation``'s quadrature, ``statespace``).
"""

from __future__ import annotations

import numpy as np

from .kernels import conv_terms
from .localform import closed_form_local
from .piecewise import CLOSED_FORM_SEPARATION, PiecewiseExpPoly, expand_rows
from .unshaped import ua_elements


def _rates_separated(l1s, l2s, span):
    """False if a rate of ``l1s`` and one of ``l2s`` are near-equal but not equal (see
    CLOSED_FORM_SEPARATION): their partial fractions would cancel over ``span``."""
    for l1 in l1s:
        for l2 in l2s:
            d = abs(l1 - l2)
            if d <= 1e-12 * max(1.0, abs(l1)):  # conv_terms treats these as equal
                continue
            if d * span < CLOSED_FORM_SEPARATION:
                return False
    return True


def closed_form(kernel, ua, k):
    """Regular part of [K ⊗ u_a^(k)] without its Dirac part, as a PiecewiseExpPoly.

    The one-sided form (copies of R ⊗ E_i) is tried first; if its rounding amplification
    is too large, the local-piece form (``closed_form_local``).  Returns None when the
    closed form does not apply (impulsive kernel, unknown u_a, near-equal rates: see
    CLOSED_FORM_SEPARATION) or both forms are ill-conditioned; the impulses of u_a^(k),
    which give w_j c_i R(t - tau_j - s_i), are left to ``shape_derivative``.
    """
    if kernel.is_impulsive:
        return None
    elems = ua_elements(ua, k)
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
        for c, q, nu in conv_terms(kernel.terms, terms):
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
    S = (tau[:, None] + np.array(s_e)[None, :]).ravel()
    Cw = (w[:, None] * np.array(c_e, dtype=complex)[None, :]).ravel()
    edges = np.unique(S)
    # each copy is active from its shift on, to the end; summands bound themselves
    C, M = expand_rows(edges, np.searchsorted(edges, S), np.full(len(S), len(edges)), S, Cw,
                       np.tile(np.array(q_e), len(tau)), np.tile(np.array(g_e), len(tau)), rates,
                       budget=200_000)
    coeffs = [C[:, g, :].real.copy() if nu.imag == 0.0 else C[:, g, :].copy()
              for g, nu in enumerate(rates)]
    mag = [M[:, g, :] for g in range(len(rates))]
    form = PiecewiseExpPoly(edges, rates, coeffs, mag, span).checked()
    return form if form is not None else closed_form_local(kernel, ua, k)
