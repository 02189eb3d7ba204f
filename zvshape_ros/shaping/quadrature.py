"""Gauss-Legendre quadrature of piecewise-smooth functions, exact to rounding.

Every integral of the library without a closed form is taken piece by piece between the
breakpoints where the integrand jumps or kinks, 12 nodes on each half of a piece: the DC
gain of a kernel and the spectrum of a base (``kernels``), the per-sample oracle of
``evaluation``, and here the moments that fix a command's amplitude (eqs. 15, 19) and the
running integrals that give position and velocity from the designed shape.
"""

from __future__ import annotations

import numpy as np

# Gauss-Legendre rule used for every integral of a smooth piece.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)
SUBPIECES = 2  # each smooth piece split in 2 x 12 nodes: rounding-level here (tested)


def gl_nodes(a, b, sub=SUBPIECES):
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


def support_nodes(edges):
    """Gauss nodes and weights, flat, on every piece between the distinct ``edges``."""
    edges = np.unique(edges)
    x, w = gl_nodes(edges[:-1], edges[1:])
    return x.ravel(), w.ravel()


def moments(fun, breakpoints, t_end):
    """(int_0^T f, int_0^T (T - t) f) of a piecewise-smooth f, exact to rounding."""
    edges = np.unique(np.concatenate([[0.0, t_end], np.clip(breakpoints, 0.0, t_end)]))
    t, w = support_nodes(edges)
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

