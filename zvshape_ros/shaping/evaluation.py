"""d^k/dt^k [K ⊗ u_a](t), k = 0, 1, 2: the shaped command at arbitrary times.

Derivatives fall on u_a (analytic), never on samples (Sec. 3.1).  ``shape_derivative``
takes the closed form of the regular part where it applies (``closedform``), else Gauss
quadrature per sample (``shape_derivative_quadrature``, also the tests' independent
oracle), and adds the copies of R that the Dirac impulses of u_a^(k) make.
``shape_impulses`` gives the impulses of an impulse shaper's command and
``shape_breakpoints`` the times where the command may be non-smooth.
"""

from __future__ import annotations

import numpy as np

from . import closedform
from .quadrature import SUBPIECES, gl_nodes


def _conv_R_with(kernel, ua, k, x, sub=SUBPIECES):
    """F(x) = int_0^x R(tau) u_a^(k)(x - tau) dtau, by Gauss quadrature between breakpoints."""
    x = np.asarray(x, dtype=float)
    lo = np.clip(x - ua.ta, 0.0, None)
    hi = np.clip(x, 0.0, None)
    lo = np.minimum(lo, hi)
    bps = np.clip(x[:, None] - ua.breakpoints()[None, :], lo[:, None], hi[:, None])
    edges = np.sort(np.concatenate([lo[:, None], bps, hi[:, None]], axis=1), axis=1)
    tau, w = gl_nodes(edges[:, :-1], edges[:, 1:], sub)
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
        form = closedform.closed_form(kernel, ua, k)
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


def shape_derivative_quadrature(kernel, ua, k, t, sub=SUBPIECES):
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
