"""Exact sampling of [K ⊗ u_a^(k)] on a uniform grid through a state-space realisation of R.

A regular kernel is K(t) = sum_j w_j R(t - tau_j) (``kernels.Kernel``), so

    K ⊗ u_a^(k) = R ⊗ v,    v(s) = sum_j w_j u_a^(k)(s - tau_j)

and R, the convolution of the single-mode factors (``Kernel.cascade``, e.g. the damped
pulses e^(-a_i t) of eq. 6, twice each for the robust design), is the impulse response of
their *cascade*: one first-order cell x' = lam x + input per rate and power (a Jordan chain
for t^q e^(lam t), a real 2 x 2 block for a complex lam), each factor fed by the one before.
Filtering v through it needs no partial fractions, so equal or near-equal rates (equal
modes, the robust double zero, slow decays against the rate 0 of a polynomial) cost
nothing, unlike the closed forms of ``closedform`` (which divide by rate differences).

The filter is discretised exactly on the sample grid t_k = k h:

    x_{k+1} = e^(A h) x_k + int_{t_k}^{t_{k+1}} e^(A (t_{k+1} - s)) b v(s) ds,

the integral by Gauss-Legendre on every smooth piece of v (intervals that contain a
breakpoint of v are split there; the integrand is entire on each piece, and the number of
nodes, 4 to 16, is chosen from its fastest phase change per sample), and a
Dirac impulse c at s adds e^(A (t - s)) b c.  The cost is O(N D^2) for N samples and D
cells, with the recursion itself run per cell by ``_numeric.first_order`` (e^(A h) is block
lower triangular because each cell only listens to earlier ones).  Two integrator cells
appended after the output give the running integrals (and, over the kernel alone, the
exact moments that fix the amplitude, eqs. 15 and 19).

At a jump of v (a window edge of a u_a^(k) that jumps there) a sample exactly on the jump
takes the right limit; the Dirac impulses follow ``evaluation._impulse_part``'s convention.

This is the fallback of ``design`` where ``closedform.closed_form`` declines (it is the faster
and bit-for-bit established path elsewhere); ``evaluation.shape_derivative_quadrature`` remains
the independent oracle of both.
"""

from __future__ import annotations

import math

import numpy as np

from ._numeric import expm, first_order
from .piecewise import expand_rows
from .quadrature import moments
from .unshaped import ua_elements

_TAYLOR_TERMS = 14  # e^(A d) with ||A d|| <= 1/8: the 14th term is below 1e-20


class Realisation:
    """Real state-space (A, b, c) of the cascade of ``factors`` (plus integrators).

    Parameters
    ----------
    factors : tuple of terms tuples
        Each ``((c, q, lam), ...)`` meaning Re sum c t^q e^(lam t) / q! (``Kernel.cascade``);
        empty for an impulse shaper (R = delta), whose output is v itself.
    integrators : int
        Integrator cells appended after the output (0, 1 or 2): the running integrals.

    Attributes
    ----------
    A : ndarray (D, D)
    b : ndarray (D,)
        Input vector (the input v enters the first factor).
    c : ndarray (D,)
        Output row: R ⊗ v = c x.
    cells : list of (start, size)
        State cells in order; size 2 is a complex rate as a real 2 x 2 block.
    """

    def __init__(self, factors, integrators=0):
        groups = []
        for factor in factors:
            g = {}
            for c, q, lam in factor:
                lam = complex(lam)
                g.setdefault(lam, {})
                g[lam][int(q)] = g[lam].get(int(q), 0j) + complex(c)
            groups.append(g)
        dim = sum((max(qs) + 1) * (1 if lam.imag == 0 else 2)
                  for g in groups for lam, qs in g.items()) + integrators
        A = np.zeros((dim, dim))
        b = np.zeros(dim)
        cells = []
        feed = None  # output row of the previous factor (None: the input v)
        pos = 0
        for g in groups:
            out = np.zeros(dim)
            for lam, qs in g.items():
                size = 1 if lam.imag == 0 else 2
                prev = None
                for q in range(max(qs) + 1):
                    s = pos
                    A[s, s] = lam.real
                    if size == 2:
                        A[s, s + 1], A[s + 1, s], A[s + 1, s + 1] = -lam.imag, lam.imag, lam.real
                    if prev is None:  # the chain's input: real, into the real part
                        if feed is None:
                            b[s] = 1.0
                        else:
                            A[s] += feed
                    else:  # t^q e^(lam t)/q! = e^(lam t) ⊗ t^(q-1) e^(lam t)/(q-1)!
                        A[s, prev] += 1.0
                        if size == 2:
                            A[s + 1, prev + 1] += 1.0
                    if q in qs:  # Re(c z) = Re(c) Re(z) - Im(c) Im(z)
                        out[s] += qs[q].real
                        if size == 2:
                            out[s + 1] -= qs[q].imag
                    cells.append((s, size))
                    prev = s
                    pos += size
            feed = out
        c = feed
        for _ in range(integrators):  # z1' = y, z2' = z1
            if c is None:  # no factors (R = delta): the input itself is integrated
                b[pos] = 1.0
            else:
                A[pos] += c
            c = np.zeros(dim)
            c[pos] = 1.0
            cells.append((pos, 1))
            pos += 1
        self.A, self.b, self.cells = A, b, cells
        self.output = feed  # y = R ⊗ v
        self.integrators = integrators
        self.dim = dim

    def exp_action(self, taus, h):
        """e^(A tau) b for each tau in [0, h] (anchored Taylor series, rounding level)."""
        taus = np.asarray(taus, dtype=float)
        out = np.zeros((len(taus), self.dim))
        if not len(taus):
            return out
        norm = float(np.max(np.sum(np.abs(self.A), axis=0), initial=0.0))
        m = max(1, int(math.ceil(4.0 * norm * h)))  # anchors h/m apart: ||A d|| <= 1/8
        step = h / m
        anchors = np.arange(m + 1) * step
        E = expm(anchors[:, None, None] * self.A[None])
        idx = np.clip(np.rint(taus / step).astype(int), 0, m)
        d = taus - anchors[idx]
        powers = [self.b]
        for _ in range(_TAYLOR_TERMS):
            powers.append(self.A @ powers[-1])
        P = np.zeros((len(taus), self.dim))
        coef = np.ones(len(taus))
        for n, vec in enumerate(powers):
            if n:
                coef = coef * d / n
            P += coef[:, None] * vec[None, :]
        for a in np.unique(idx):
            sel = idx == a
            out[sel] = P[sel] @ E[a].T
        return out


def _train_rows(kernel, ua, k):
    """Rows (shift, end, c, q, nu) of v = sum_j w_j u_a^(k)(s - tau_j), regular part.

    Each row is c (s - shift)^q e^(nu (s - shift)) / q!, active from ``shift`` to the end of
    its copy's window (tau_j + t_a): inside a window only the copies that start in it are
    summed (``unshaped.ua_elements``), so no one-sided copy grows past its window to cancel.
    """
    elems = ua_elements(ua, k)
    if elems is None:
        raise ValueError(f"no element form for {type(ua).__name__}")  # pragma: no cover
    rows = []
    live = kernel.weights != 0.0
    for tau, w in zip(kernel.times[live], kernel.weights[live]):
        for shift, terms in elems:
            if shift >= ua.ta:  # only active past the window, where the copies cancel
                continue
            for c, q, nu in terms:
                rows.append((tau + shift, tau + ua.ta, w * c, q, complex(nu)))
    return rows


class _PiecewiseInput:
    """v on pieces between its breakpoints: Re sum_g e^(nu_g u) sum_r C_g[p, r] u^r.

    u is the time from the start of piece p.  Conjugate rates are folded into the upper
    half plane (Re(c e^(conj(nu) u)) = Re(conj(c) e^(nu u)) for real u), and real rates
    keep real coefficients.
    """

    def __init__(self, rows):
        rows = [(s0, s1, np.conj(c), q, nu.conjugate()) if nu.imag < 0 else (s0, s1, c, q, nu)
                for s0, s1, c, q, nu in rows]
        self.edges = np.unique(np.array([[r[0], r[1]] for r in rows]).ravel()) if rows \
            else np.array([0.0])
        rates = sorted({r[4] for r in rows}, key=lambda z: (z.real, z.imag))
        self.rates = rates
        self.coeffs = []  # v = 0 without rows
        if rows:
            shift = np.array([r[0] for r in rows])
            index = {z: i for i, z in enumerate(rates)}
            C, _ = expand_rows(self.edges, np.searchsorted(self.edges, shift),
                               np.searchsorted(self.edges, np.array([r[1] for r in rows])), shift,
                               [r[2] for r in rows], [r[3] for r in rows],
                               np.array([index[r[4]] for r in rows]), rates, bounds=False,
                               budget=400_000)
            self.coeffs = [C[:, gi].real.copy() if z.imag == 0 else C[:, gi].copy()
                           for gi, z in enumerate(rates)]

    def fastest(self):
        """Largest |rate| of v (1/s)."""
        return max((abs(z) for z in self.rates), default=0.0)

    def _piece(self, s):
        return np.clip(np.searchsorted(self.edges, s, side="right") - 1, 0, len(self.edges) - 1)

    def __call__(self, s):
        """v at arbitrary times ``s`` (s)."""
        s = np.asarray(s, dtype=float)
        p = self._piece(s)
        u = s - self.edges[p]
        out = np.zeros(s.shape)
        for nu, C in zip(self.rates, self.coeffs):
            Cp = C[p]
            poly = Cp[..., -1]
            for r in range(Cp.shape[-1] - 2, -1, -1):
                poly = poly * u + Cp[..., r]
            out += _times_exp(nu, poly, u)
        return np.where(s >= self.edges[0], out, 0.0)

    def grid(self, t0, delta):
        """v at t0[i] + delta[j] where each row lies in the piece of t0[i] (n x m)."""
        p = self._piece(t0)
        u0 = t0 - self.edges[p]
        u = u0[:, None] + delta[None, :]
        out = np.zeros(u.shape)
        for nu, C in zip(self.rates, self.coeffs):
            Cp = C[p]
            if Cp.shape[1] > 1 and np.any(Cp[:, 1:]):
                poly = Cp[:, -1][:, None]
                for r in range(Cp.shape[1] - 2, -1, -1):
                    poly = poly * u + Cp[:, r][:, None]
                out += _times_exp(nu, poly, u)
                continue
            c0 = Cp[:, 0]  # constant per piece: an outer product, one exp per row
            if nu == 0:
                out += c0.real[:, None]
            elif nu.imag == 0:
                out += (c0 * np.exp(nu.real * u0))[:, None] * np.exp(nu.real * delta)[None, :]
            else:
                a = c0 * np.exp(nu * u0)
                e = np.exp(nu * delta)
                out += np.outer(a.real, e.real) - np.outer(a.imag, e.imag)
        return out


def _times_exp(nu, poly, u):
    """Re(e^(nu u) poly) for a rate folded into the upper half plane (real arithmetic for
    real rates, none for rate 0)."""
    if nu == 0:
        return poly.real
    if nu.imag == 0:
        return np.exp(nu.real * u) * poly
    return (poly * np.exp(nu * u)).real


def _fastest(A):
    """Largest |eigenvalue| bound of A (1/s): its max absolute column sum."""
    return float(np.max(np.sum(np.abs(A), axis=0), initial=0.0))


def _gauss_for(phase):
    """Fewest Gauss-Legendre nodes at rounding level for a phase change ``phase`` (rad)
    per interval: the n-point rule errs by about (e phase / (8 n))^(2 n) on e^(j w s)."""
    for n in (4, 6, 8, 12, 16):
        if (math.e * phase / (8 * n)) ** (2 * n) < 1e-18:
            break
    return np.polynomial.legendre.leggauss(n)


def _impulses(kernel, ua, k):
    """(time, weight, left) of the Dirac impulses of v; ``left``: left-continuous at it.

    The convention is ``evaluation._impulse_part``'s: the copy of an impulse of u_a^(k) at
    s_i > 0 counts from t >= tau_j + s_i on, the one at s_i = 0 only for t > tau_j.
    """
    s_i, c_i = ua.impulses(k)
    live = kernel.weights != 0.0
    out = []
    for tau, w in zip(kernel.times[live], kernel.weights[live]):
        for s, c in zip(s_i, c_i):
            out.append((tau, float(s), w * c))
    return out


def sample(kernel, ua, k, rate, n, integrals=False):
    """[K ⊗ u_a^(k)](t_j), t_j = j / rate for j = 0..n, and optionally its running integrals.

    Parameters
    ----------
    kernel : kernels.Kernel
        A regular kernel, or an impulse shaper (R = delta: the shape is v, sampled
        directly, its Dirac impulses left out as ``evaluation.shape_derivative`` leaves them).
    ua : unshaped.Unshaped
    k : int
        Derivative order of u_a (0, 1, 2); its Dirac impulses are included as
        ``evaluation.shape_derivative`` includes them.
    rate : float
        Sample rate (Hz).
    n : int
        Last sample index.
    integrals : bool
        Also return int_0^t and int_0^t int_0 of the shape (k = 0 only).

    Returns
    -------
    ndarray, or (ndarray, ndarray, ndarray) with ``integrals``

    Raises
    ------
    InputError
        If u_a^(k) contains derivatives of Dirac impulses (``Unshaped.impulses``).
    """
    h = 1.0 / rate
    t = np.arange(n + 1) / rate
    impulses = _impulses(kernel, ua, k)  # raises for derivatives of Dirac impulses
    if not kernel.cascade:
        impulses = []  # R = delta: they are Dirac impulses of the shape, not of samples
    sys_ = Realisation(kernel.cascade, integrators=2 if integrals else 0)
    v = _PiecewiseInput(_train_rows(kernel, ua, k))
    D = sys_.dim
    gx, gw = _gauss_for(h * (_fastest(sys_.A) + v.fastest()))
    # regular intervals: the same nodes in each
    nodes = 0.5 * h * (1.0 + gx)
    gamma = sys_.exp_action(h - nodes, h) * (0.5 * h * gw)[:, None]
    U = v.grid(t[:-1], nodes) @ gamma if n else np.zeros((0, D))
    # intervals split by breakpoints of v: integrated piece by piece (a breakpoint on a
    # grid point splits nothing)
    inner = v.edges[(v.edges > 0.0) & (v.edges < t[-1])]
    if n and len(inner):
        kb = np.clip(np.searchsorted(t, inner, side="right") - 1, 0, n - 1)
        cut = inner > t[kb]
        inner, kb = inner[cut], kb[cut]
    if n and len(inner):
        owners = np.unique(kb)
        pts = np.concatenate([inner, t[owners], t[owners + 1]])
        own = np.concatenate([kb, owners, owners])
        order = np.lexsort((pts, own))
        pts, own = pts[order], own[order]
        same = own[1:] == own[:-1]  # consecutive points of one interval bound a piece
        lo, hi, piece_owner = pts[:-1][same, None], pts[1:][same, None], own[:-1][same]
        sn = 0.5 * (lo + hi) + 0.5 * (hi - lo) * gx
        wts = (0.5 * (hi - lo) * gw).ravel()
        lag = (t[piece_owner + 1][:, None] - sn).ravel()
        contrib = sys_.exp_action(lag, h) * (wts * v(sn.ravel()))[:, None]
        row_owner = np.repeat(piece_owner, len(gx))  # sorted by interval
        starts = np.concatenate([[0], np.nonzero(np.diff(row_owner))[0] + 1])
        U[row_owner[starts]] = np.add.reduceat(contrib, starts, axis=0)
    x0 = np.zeros(D)
    if impulses:
        tau = np.array([i[0] for i in impulses])
        off = np.array([i[1] for i in impulses])
        wgt = np.array([i[2] for i in impulses])
        # first sample index j where the impulse counts (the predicate of _impulse_part)
        j = np.searchsorted(t, tau + off - 4 * np.finfo(float).eps * max(1.0, t[-1]))
        for _ in range(3):
            jj = np.minimum(j, n)
            ok = (t[jj] > tau) & ((t[jj] - tau) - off >= 0.0)
            j = np.where(ok | (j > n), j, j + 1)
        keep = j <= n
        j, tau, off, wgt = j[keep], tau[keep], off[keep], wgt[keep]
        lag = np.clip(t[j] - (tau + off), 0.0, h)
        contrib = sys_.exp_action(lag, h) * wgt[:, None]
        at0 = j == 0
        if np.any(at0):
            x0 += contrib[at0].sum(axis=0)
        if np.any(~at0):
            np.add.at(U, j[~at0] - 1, contrib[~at0])
    X = _recur(expm(sys_.A * h), U, x0, sys_.cells)
    y = X @ sys_.output if kernel.cascade else v(t)
    if integrals:
        return y, X[:, -2], X[:, -1]
    return y


def _recur(Phi, U, x0, cells):
    """x_{k+1} = Phi x_k + U_k from x_0, cell by cell (Phi block lower triangular).

    Returns X with X[k] = x_k, shape (n + 1, D).
    """
    n, D = U.shape
    X = np.zeros((D, n + 1))  # one contiguous row per state
    X[:, 0] = x0
    Ut = np.ascontiguousarray(U.T)
    for s, size in cells:
        W = Ut[s:s + size].copy()
        if s:
            W += Phi[s:s + size, :s] @ X[:s, :-1]
        if size == 1:
            phi = Phi[s, s]
            X[s, 1:] = first_order(1.0, 0.0, phi, W[0], zi=phi * x0[s])
        else:  # the diagonal block is multiplication by phi = e^(lam h)
            phi = complex(Phi[s, s], Phi[s + 1, s])
            z0 = complex(x0[s], x0[s + 1])
            y = first_order(1.0, 0.0, phi, W[0] + 1j * W[1], zi=phi * z0)
            X[s, 1:], X[s + 1, 1:] = y.real, y.imag
    return X.T


def kernel_moments(kernel):
    """(int K, int t K) over the support, exact: the cascade driven by the impulse train.

    Between impulses the state only evolves (x <- e^(A gap) x), so two integrator cells
    after the output hold int_0^L K and int_0^L (L - t) K at t = L, the kernel length.
    """
    sys_ = Realisation(kernel.cascade, integrators=2)
    order = np.argsort(kernel.times, kind="stable")
    times, weights = kernel.times[order], kernel.weights[order]
    L = float(kernel.length)
    gaps = np.diff(np.concatenate([[0.0], times, [L]]))
    E = expm(np.clip(gaps, 0.0, None)[:, None, None] * sys_.A[None])
    x = np.zeros(sys_.dim)
    for i, w in enumerate(weights):
        x = E[i] @ x + sys_.b * w
    x = E[-1] @ x
    m0, m2 = float(x[-2]), float(x[-1])
    return m0, L * m0 - m2


def shape_moments(kmom, kernel_length, ua):
    """(int s, int (T - t) s) for s = K ⊗ u_a over [0, T], T = L + t_a (eqs. 15-17).

    Moments of a convolution: int s = int K int u_a and int t s = int t K int u_a +
    int K int t u_a.
    """
    u0, u_rest = moments(lambda x: ua.value(x, 0), ua.breakpoints(), ua.ta)
    u1 = ua.ta * u0 - u_rest
    k0, k1 = kmom
    i0 = k0 * u0
    first = k1 * u0 + k0 * u1
    return i0, (kernel_length + ua.ta) * i0 - first
