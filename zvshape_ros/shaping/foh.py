"""First-order-hold sampling: what a mode keeps of linearly interpolated samples.

A player replays samples u_j (t_j = j h) with linear interpolation between them.  A mode
split into the complex first-order system eta' = p eta + u (p = -zeta w0 + j w_d, the pole
of eq. 3) is discretised exactly for such a u:

    eta_{j+1} = lam eta_j + alpha u_j + beta u_{j+1},   lam = e^(p h),

so after N samples eta_N = sum_j c_j u_j is one row of coefficients: what ``response``
uses for the residual of a command and ``design`` for the sampled-zero correction that
makes it vanish.  Numpy only, nothing of the package.
"""

from __future__ import annotations

import numpy as np


def foh_coeffs(p, h):
    """(lam, alpha, beta) of one sample step h (s) of eta' = p eta + u, u linear in it.

    With c1 = int_0^h e^(p (h - s)) ds = (lam - 1)/p, the weight of the end value is
    beta = (c1 - h)/(p h) and that of the start value alpha = c1 - beta.
    """
    lam = np.exp(p * h)
    c1 = (lam - 1.0) / p
    beta = (c1 - h) / (p * h)
    return lam, c1 - beta, beta


def foh_row(n, h, p):
    """Coefficients c_j with eta_N = sum_j c_j u_j for linearly interpolated samples u_j.

    Parameters
    ----------
    n : int
        Number of samples u_0..u_(n-1) (N = n - 1).
    h : float
        Sample period (s).
    p : complex
        The mode's pole (1/s).

    Returns
    -------
    ndarray of complex, shape (n,)

    Examples
    --------
    >>> c = foh_row(3, 0.5, -1.0 + 0j)  # eta' = -eta + 1 from 0: eta(1 s) = 1 - e^(-1)
    >>> bool(abs(c.sum() - (1 - np.exp(-1.0))) < 1e-15)
    True
    """
    lam, alpha, beta = foh_coeffs(p, h)
    N = n - 1
    # c_j = alpha lam^(N-1-j) (j < N) + beta lam^(N-j) (j > 0): both use lam^(N-1), ..., lam^0,
    # computed as e^(p h k) (one exp per sample; a complex power is several times slower)
    back = np.exp(np.arange(N - 1, -1, -1) * (p * h))
    c = np.zeros(n, dtype=complex)
    c[:-1] += alpha * back
    c[1:] += beta * back
    return c


def foh_integral_rows(t, first_moment=False):
    """Rows (and basis functions) giving the integral/first moment of the interpolated samples.

    Parameters
    ----------
    t : ndarray
        The uniform sample times, t[0] = 0.
    first_moment : bool
        Also the row of int_0^T (T - t) u(t) dt (for acceleration use, eq. 19).

    Returns
    -------
    list of (row, basis)
        ``row @ u`` is the integral (then the first moment) of the interpolated u; ``basis``
        is the function of t the correction of ``design`` windows for that constraint.
    """
    h = t[1] - t[0]
    T = t[-1]
    r0 = np.full(len(t), h)
    r0[[0, -1]] = h / 2
    out = [(r0, np.ones_like(t))]
    if first_moment:
        r1 = h * (T - t)
        r1[0] = h * T / 2 - h * h / 6
        r1[-1] = h * h / 6
        out.append((r1, t))
    return out
