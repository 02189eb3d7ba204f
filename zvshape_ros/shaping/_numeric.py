"""Numpy-only numerics of the shaping library, so that ``zvshape plan`` imports no scipy.

Four small replacements, each checked against scipy in ``test/test_numeric.py``:

- ``brentq``: Brent's bracketing root finder, the algorithm of scipy's ``brentq``
  (Charles Harris' ``brentq.c``) with its stopping rule |step| < (xtol + rtol |x|) / 2.
- ``newton``: a damped Newton solver (central-difference Jacobian, backtracking on |F|)
  in place of ``fsolve`` for the small square systems of the negative ZV and EI shapers.
- ``first_order``: y_k = b0 x_k + b1 x_(k-1) + lam y_(k-1), what
  ``lfilter([b0, b1], [1, -lam], x, zi=[zi])[0]`` returns, vectorised by blocks.
- ``expm``: the matrix exponential by scaling and squaring of a Pade approximant of
  degree 3 to 13 (Higham 2005), for one matrix or a stack of them; no eigenvectors, so
  defective matrices (the Jordan chains of ``statespace``) are as accurate as any other.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = float(np.finfo(float).eps)


def brentq(f, a, b, xtol=2e-12, rtol=4 * _EPS, maxiter=100):
    """A root of ``f`` in [a, b], where f(a) and f(b) differ in sign (Brent's method).

    Parameters
    ----------
    f : callable
        Scalar function of one float.
    a, b : float
        The bracket.
    xtol, rtol : float
        The root is returned once the bracket is below xtol + rtol |x| (as scipy's brentq).
    maxiter : int

    Raises
    ------
    ValueError
        If f(a) and f(b) have the same sign, or a tolerance is not positive.
    RuntimeError
        If the bracket is not small enough after ``maxiter`` iterations.

    Examples
    --------
    >>> round(brentq(lambda x: x * x - 2.0, 0.0, 2.0, xtol=1e-15), 15)
    1.414213562373095
    """
    if not (xtol > 0 and rtol >= 4 * _EPS):
        raise ValueError(f"xtol = {xtol!r} must be > 0 and rtol = {rtol!r} >= {4 * _EPS:g}")
    xpre, xcur = float(a), float(b)
    fpre, fcur = float(f(xpre)), float(f(xcur))
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    if math.copysign(1.0, fpre) == math.copysign(1.0, fcur):
        raise ValueError("f(a) and f(b) must have different signs")
    xblk = fblk = spre = scur = 0.0
    for _ in range(maxiter):
        if fpre != 0 and fcur != 0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre  # the root lies between xcur and xblk
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):  # keep the better end in xcur
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur
        step = sbis  # bisection unless interpolation is safe and short
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # secant
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # inverse quadratic extrapolation
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre, scur, step = scur, stry, None
        if step is not None:
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = float(f(xcur))
    raise RuntimeError(f"brentq: no convergence in {maxiter} iterations (bracket "
                       f"{min(xcur, xblk)!r} .. {max(xcur, xblk)!r})")


def _jacobian(fun, x, f0):
    """Central-difference Jacobian of ``fun`` at ``x`` (steps eps^(1/3) max(|x_j|, 1))."""
    J = np.empty((len(f0), len(x)))
    for j in range(len(x)):
        h = _EPS ** (1 / 3) * max(abs(x[j]), 1.0)
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        J[:, j] = (np.asarray(fun(xp), dtype=float) - np.asarray(fun(xm), dtype=float)) / (xp[j] - xm[j])
    return J


def newton(fun, x0, xtol=1e-13, maxiter=100, max_step=math.inf):
    """Solve the square system fun(x) = 0 from ``x0`` by damped Newton steps.

    Each step solves J dx = -F (J by central differences, least squares if J is
    singular) and takes the first of dx, dx/2, ..., dx/256 and then Levenberg-Marquardt
    steps of growing damping that decreases |F| (``_trial_points``).  It stops when a
    step is below xtol (|x| + xtol) or F is exactly zero; the caller judges the result by
    its residual, as it did with scipy's ``fsolve``.

    Parameters
    ----------
    fun : callable
        x (1-D float array) -> sequence of len(x) floats.
    x0 : array_like
    xtol : float
        Relative step size at which the iteration stops.
    maxiter : int
    max_step : float
        Largest change of any component in one step (a longer Newton step is shortened):
        keeps the iteration in the basin of the root nearest the guess, where an
        undamped step could jump to another root.

    Returns
    -------
    x : ndarray
        The last iterate.
    message : str
        How it stopped (for an error message when the residual is not small).

    Examples
    --------
    >>> x, msg = newton(lambda x: [x[0] ** 2 - 2.0, x[0] * x[1] - 1.0], [1.0, 1.0])
    >>> bool(abs(x[0] - 2 ** 0.5) < 1e-15 and abs(x[1] - 0.5 ** 0.5) < 1e-15), msg[:9]
    (True, 'converged')
    """
    x = np.array(x0, dtype=float)
    F = np.asarray(fun(x), dtype=float)
    norm = float(np.linalg.norm(F))
    for _ in range(maxiter):
        if norm == 0.0:
            return x, "converged (the residual is zero)"
        if not math.isfinite(norm):
            return x, f"the residual is not finite at x = {x.tolist()}"
        J = _jacobian(fun, x, F)
        if not np.all(np.isfinite(J)):
            return x, f"the Jacobian is not finite at x = {x.tolist()}"
        try:
            dx = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            dx = np.linalg.lstsq(J, -F, rcond=None)[0]
        tiny = xtol * (float(np.linalg.norm(x)) + xtol)
        if float(np.linalg.norm(dx)) <= tiny:  # the Newton step is at rounding level
            xn = x + dx
            Fn = np.asarray(fun(xn), dtype=float)
            nn = float(np.linalg.norm(Fn))
            if nn <= norm:
                return xn, "converged (the step is below xtol)"
            return x, f"stalled at |F| = {norm:.3g} (no decrease within xtol)"
        for xn in _trial_points(x, dx, J, F, max_step):
            Fn = np.asarray(fun(xn), dtype=float)
            nn = float(np.linalg.norm(Fn))
            if nn < norm:
                break
        else:
            return x, f"no decrease of |F| = {norm:.3g} along the Newton or gradient steps"
        step = float(np.linalg.norm(xn - x))
        x, F, norm = xn, Fn, nn
        if step <= tiny:
            return x, "converged (the step is below xtol)"
    return x, f"no convergence in {maxiter} iterations (|F| = {norm:.3g})"


def _trial_points(x, dx, J, F, max_step):
    """Points to try from x: the Newton step, halved up to 8 times, then Levenberg-Marquardt
    steps (J^T J + mu I) d = -J^T F of growing mu, which turn towards steepest descent of |F|
    where the Newton direction does not decrease it (near a singular J); each step is
    shortened to ``max_step`` in its largest component."""
    def clip(d):
        longest = float(np.max(np.abs(d)))
        return d * (max_step / longest) if longest > max_step else d

    d = clip(dx)
    for k in range(9):
        yield x + d * 0.5 ** k
    JtJ, g = J.T @ J, J.T @ F
    scale = float(np.max(np.diag(JtJ))) or 1.0
    for mu in 10.0 ** np.arange(-8, 7):
        try:
            d = np.linalg.solve(JtJ + mu * scale * np.eye(len(x)), -g)
        except np.linalg.LinAlgError:  # pragma: no cover - positive definite for mu > 0
            continue
        yield x + clip(d)


def first_order(b0, b1, lam, x, zi=0.0):
    """y_k = b0 x_k + b1 x_(k-1) + lam y_(k-1), with x_(-1) = 0 and lam y_(-1) = zi.

    The same as ``scipy.signal.lfilter([b0, b1], [1, -lam], x, zi=[zi])[0]``.  The samples
    are cut into about sqrt(n) blocks of B: the recursion runs across all blocks at once
    (B steps), then each block adds lam^(j+1) times the end value of the block before
    (those end values follow the same recursion with lam^B, done the same way).  With
    |lam| <= 1 every factor is at most 1, so nothing grows that the recursion does not.

    Parameters
    ----------
    b0, b1, lam, zi : float or complex
    x : 1-D array

    Returns
    -------
    ndarray of the result type of the coefficients and x

    Examples
    --------
    >>> first_order(1.0, 0.0, 0.5, np.array([1.0, 0.0, 0.0, 2.0]))
    array([1.   , 0.5  , 0.25 , 2.125])
    """
    x = np.asarray(x)
    w = np.array(b0 * x, dtype=np.result_type(x, b0, b1, lam, zi))
    if len(x) > 1 and b1 != 0:
        w[1:] += b1 * x[:-1]
    if len(w):
        w[0] += zi
    return _recursion(lam, w)


def _recursion(lam, w):
    """y_k = w_k + lam y_(k-1), y_(-1) = 0 (``first_order``'s blocked recursion)."""
    n = len(w)
    if n <= 64:
        y = w.copy()
        for k in range(1, n):
            y[k] += lam * y[k - 1]
        return y
    B = int(math.ceil(math.sqrt(n)))
    nb = -(-n // B)
    Y = np.zeros(nb * B, dtype=w.dtype)
    Y[:n] = w
    Y = np.ascontiguousarray(Y.reshape(nb, B).T)  # row j: sample j of every block
    for j in range(1, B):
        Y[j] += lam * Y[j - 1]
    # lam^(j+1), |.| <= 1 for |lam| <= 1, from the given lam in extended precision: the
    # carry multiplies by lam^B n/B times, so its rounding must stay at half an ulp (where
    # long double is double, as on Windows, the error grows towards n eps instead)
    ext = np.clongdouble if np.iscomplexobj(w) else np.longdouble
    powers = np.cumprod(np.full(B, lam, dtype=ext)).astype(w.dtype)
    carry = _recursion(powers[-1], Y[-1].copy())  # the true end value of each block
    Y[:, 1:] += np.outer(powers, carry[:-1])
    return Y.T.reshape(-1)[:n]


# Pade coefficients b_k of degree m (Higham 2005, eq. 2.3) and the largest ||A||_1 for
# which degree m reaches unit roundoff without scaling (ibid., Table 2.3).
_PADE = {
    3: (1.495585217958292e-2, (120.0, 60.0, 12.0, 1.0)),
    5: (2.539398330063230e-1, (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0)),
    7: (9.504178996162932e-1, (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0,
                               56.0, 1.0)),
    9: (2.097847961257068e0, (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                              30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0)),
    13: (5.371920351148152e0, (64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                               1187353796428800.0, 129060195264000.0, 10559470521600.0,
                               670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                               960960.0, 16380.0, 182.0, 1.0)),
}


def expm(A):
    """e^A of a real or complex square matrix, or of each matrix of a stack (..., n, n).

    Scaling and squaring (Higham 2005): the smallest Pade degree m in 3, 5, 7, 9 whose
    bound covers the largest 1-norm of the stack, else degree 13 on A / 2^s with s per
    matrix, then s squarings.

    Examples
    --------
    >>> expm(np.array([[0.0, 1.0], [0.0, 0.0]]))  # defective: e^A = I + A
    array([[1., 1.],
           [0., 1.]])
    """
    A = np.asarray(A)
    if not np.issubdtype(A.dtype, np.inexact):
        A = A.astype(float)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"expm needs square matrices, got shape {A.shape}")
    if A.size == 0:
        return np.zeros(A.shape, dtype=A.dtype)
    stack = A.reshape((-1,) + A.shape[-2:])
    n = stack.shape[-1]
    norms = np.max(np.sum(np.abs(stack), axis=-2), axis=-1)  # 1-norm of each matrix
    top = float(np.max(norms))
    if not math.isfinite(top):
        raise ValueError("expm of a matrix that is not finite")
    eye = np.eye(n, dtype=stack.dtype)
    for m in (3, 5, 7, 9):
        if top <= _PADE[m][0]:
            U, V = _pade(stack, m, eye)
            return np.linalg.solve(V - U, V + U).reshape(A.shape)
    theta, _ = _PADE[13]
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norms, 1e-300) / theta))).astype(int)
    scaled = stack * np.ldexp(1.0, -s)[:, None, None]
    U, V = _pade(scaled, 13, eye)
    R = np.linalg.solve(V - U, V + U)
    for k in range(int(s.max())):
        sel = s > k
        R[sel] = R[sel] @ R[sel]
    return R.reshape(A.shape)


def _pade(A, m, eye):
    """(U, V) of the degree-m Pade approximant (V - U)^-1 (V + U) of e^A (Higham 2005)."""
    b = _PADE[m][1]
    A2 = A @ A
    if m == 13:
        A4 = A2 @ A2
        A6 = A4 @ A2
        U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4
                 + b[3] * A2 + b[1] * eye)
        V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 \
            + b[0] * eye
        return U, V
    powers = [eye, A2]
    for _ in range(2, m // 2 + 1):
        powers.append(powers[-1] @ A2)
    U = A @ sum(b[2 * k + 1] * P for k, P in enumerate(powers))
    V = sum(b[2 * k] * P for k, P in enumerate(powers))
    return U, V
