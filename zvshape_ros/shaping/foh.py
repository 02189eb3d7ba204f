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


def trapezoid_consistent(acceleration, velocity, t, velocity_at, breakpoints,
                         impulse_times=(), impulse_weights=(), rel_tol=1e-3):
    """Acceleration samples whose trapezoid-rule integral follows the velocity samples.

    Point values of an acceleration that steps between two samples (the trapezium's
    slopes through an impulse shaper, a base pulse's ends) make the trapezoid rule place
    the step half a sample wrong on average, and the error adds up from step to step.
    Each sample of an interval where the rule misses the velocity increment by more than
    ``rel_tol`` x h x peak |acceleration| is replaced by the mean acceleration over its
    cell [t_k - h/2, t_k + h/2] (a half cell at either end, so nothing before 0 or after
    t_N is counted).  With cell means the running trapezoid integral at t_n is the mean
    of the velocity at t_n +- h/2 (the exact velocity at the end): its error is local, at
    most h |step| / 4 next to a step, and it moves continuously with the steps.

    Parameters
    ----------
    acceleration, velocity : ndarray
        The regular acceleration (m/s^2) and the velocity (m/s) at ``t``.
    t : ndarray
        Sample times t_k = k h (s).
    velocity_at : callable
        The velocity at any times in [0, t_N] (its regular part, as ``velocity``).
    breakpoints : array_like
        Times where the acceleration may step (s).
    impulse_times, impulse_weights : array_like
        Dirac impulses of the acceleration (s, m/s), not part of the samples.

    Returns
    -------
    ndarray
        A copy of ``acceleration``, changed in the cells of its steps only.

    Examples
    --------
    >>> t = np.arange(5) * 0.1
    >>> v_at = lambda x: np.maximum(np.asarray(x) - 0.22, 0.0)  # a step of 1 m/s^2 at 0.22 s
    >>> a = trapezoid_consistent(np.array([0., 0, 0, 1, 1]), v_at(t), t, v_at, [0.22])
    >>> np.round(a, 12).tolist()
    [0.0, 0.0, 0.3, 1.0, 1.0]
    """
    a = np.array(acceleration, dtype=float)
    h = t[1] - t[0]
    n = len(t) - 1
    imp_t = np.asarray(impulse_times, dtype=float)
    imp_w = np.asarray(impulse_weights, dtype=float)
    steps = np.zeros(n + 1)  # impulses in (t_{k-1}, t_k], at k
    if len(imp_t):
        np.add.at(steps, np.clip(np.searchsorted(t, imp_t, side="left"), 0, n), imp_w)
    miss = 0.5 * h * (a[1:] + a[:-1]) - (np.diff(velocity) - steps[1:])
    scale = max(float(np.max(np.abs(a))), float(np.max(np.abs(steps))) / h, 1e-300)
    bad = np.abs(miss) > rel_tol * h * scale
    bp = np.asarray(breakpoints, dtype=float)
    bp = bp[(bp >= 0.0) & (bp <= t[-1])]
    if not np.any(bad) or not len(bp):
        return a
    near = np.unique(np.clip(np.rint(bp / h).astype(np.int64)[:, None] + np.arange(-1, 2), 0, n))
    # only the cells next to an interval the rule misses
    near = near[bad[np.clip(near, 0, n - 1)] | bad[np.clip(near - 1, 0, n - 1)]]
    if not len(near):
        return a
    lo = np.maximum(t[near] - 0.5 * h, 0.0)
    hi = np.minimum(t[near] + 0.5 * h, t[-1])
    v = np.asarray(velocity_at(np.concatenate([lo, hi])), dtype=float)
    jump = np.zeros(len(near))
    for tau, w in zip(imp_t, imp_w):
        jump += np.where((lo < tau) & (tau <= hi), w, 0.0)
    a[near] = (v[len(near):] - v[:len(near)] - jump) / (hi - lo)
    return a
