"""Single-mode shaper kernels and the registry of methods (one frozen record each).

Impulse shapers (K = impulse train, convolved with u_a):

- ``zv``: positive ZV, Singer & Seering (1990): A = [1, K]/(1+K) at [0, T_d/2],
  K = exp(-zeta pi / sqrt(1 - zeta^2)).
- ``zv_negative``: negative ZV with P = 1 (Singhose, Seering & Singer 1997), amplitudes
  [1, -2, 2] (the shaped step's partial sums 1, -1, 1 stay within +-1), impulse times
  solved for zero vibration including damping.  Table 1 selects this reading: it
  reproduces the paper's negative-ZV column (e.g. 24.0 m, displacement/versine/zeta 0),
  whereas the unity-magnitude reading gives about 11 m there.
- ``zv_negative_unity``: the unity-magnitude negative ZV (UM-ZV), amplitudes [1, -1, 1],
  at [0, T/6, T/3] undamped; times solved with damping.  Not the paper's reading.
- ``oat``: optimal arbitrary time-delay filter (Magee & Book 1998) for one mode: impulses
  at 0, T, 2T with A proportional to [1, -2 e^(-zeta w0 T) cos(w_d T), e^(-2 zeta w0 T)],
  the numerator that cancels the discrete poles e^(s_{1,2} T), normalised to unit DC
  gain.  T = 0.2/f0 by default (the paper's T = 0.2 T0).
- ``zvd``: [1, 2K, K^2]/(1+K)^2 at [0, T_d/2, T_d].
- ``ei``: extra-insensitive shaper, 5 % tolerance: residual V(w0) = 0.05 with zero slope
  at w0 and exact zeros at two neighbouring frequencies, solved numerically with damping.

Proposed method (regular kernels, Sec. 2): ``proposed`` input ii (eq. 12), ``proposed_i``
input i (eq. 11), ``proposed_robust`` (design convolved with itself) and
``proposed_undamped`` (zeta forced to 0 in the design, eq. 38).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Callable

import numpy as np

from zvshape_ros.errors import InputError

from ._numeric import newton
from .kernels import base_duration, base_kernel, convolve, impulse_kernel
from .modes import Mode

EI_TOLERANCE = 0.05
OAT_DELAY_FACTOR = 0.2  # T = 0.2 T0 = 0.2 / f0 (Sec. 4, item 1)
#: Smallest DC gain of the OAT numerator accepted: the impulses are its coefficients over
#: the gain, so 0.1 keeps them within about +-40 (the paper's T = 0.2/f0 has gain ~1.4).
OAT_MIN_GAIN = 0.1
#: Solved EI shapers kept (per damping ratio): a client sending many ratios cannot grow it.
EI_CACHE_SIZE = 256
#: Hard cap on the impulses of a multi-mode kernel (their number is the product over the
#: modes, eq. 23: 50 ZV modes would be 2^50), checked before it is built.
MAX_KERNEL_IMPULSES = 4096
#: Steps in zeta of the negative ZV shapers' fallback continuation (``_solve_times``).
CONTINUATION_STEPS = 16


def _zv_K(mode):
    return math.exp(-mode.zeta * math.pi / math.sqrt(1.0 - mode.zeta ** 2))


def zv_kernel(mode, **_):
    """Positive ZV shaper (Singer & Seering 1990)."""
    K = _zv_K(mode)
    return impulse_kernel([0.0, 0.5 / mode.fd], np.array([1.0, K]) / (1 + K))


def zvd_kernel(mode, **_):
    """ZVD shaper: ZV convolved with itself."""
    K = _zv_K(mode)
    return impulse_kernel([0.0, 0.5 / mode.fd, 1.0 / mode.fd], np.array([1.0, 2 * K, K * K]) / (1 + K) ** 2)


def _solve_times(mode, amps, guess_periods):
    """Times t2, t3 (s) making sum A_j exp(-s1 t_j) = 0 for fixed amplitudes (eq. 3).

    Newton steps of at most 0.02 periods from the undamped guess; where they end on
    another root (heavy damping: t2 and t3 close in), by continuation in zeta from 0.
    """
    amps = np.asarray(amps, dtype=float)

    def equations(p, scale):
        def eq(x):
            t = np.concatenate([[0.0], x * scale])
            z = np.sum(amps * np.exp(-p * t))
            return [z.real, z.imag]
        return eq

    def good(x, res):
        return res <= 1e-11 and 0 < x[0] < x[1]

    eq = equations(mode.pole, 1.0 / mode.fd)
    with np.errstate(all="ignore"):  # wild iterates overflow; judged by the residual
        x, msg = newton(eq, guess_periods, xtol=1e-14, max_step=0.02)
        res = max(abs(v) for v in eq(x))
        if not good(x, res):
            x = np.asarray(guess_periods, dtype=float)
            for z in np.linspace(0.0, mode.zeta, CONTINUATION_STEPS + 1)[1:-1]:
                x, _ = newton(equations(Mode.from_damped(1.0, float(z)).pole, 1.0), x,
                              xtol=1e-14, max_step=0.02)
            x, msg = newton(eq, x, xtol=1e-14, max_step=0.02)
            res = max(abs(v) for v in eq(x))
    # judged by the residual, whatever made the iteration stop
    if not good(x, res):
        raise InputError("zeta", mode.zeta, "a damping ratio the negative shaper can be solved for",
                         f"Newton iteration: {msg}, residual {res:.3g}")
    return np.concatenate([[0.0], x / mode.fd])


def zv_negative_kernel(mode, **_):
    """Negative ZV with P = 1, amplitudes [1, -2, 2] (Singhose et al. 1997) - the paper's."""
    th2 = math.acos(0.25)  # undamped solution: |2 e^(-j th2) - 1| = 2
    th3 = -np.angle(np.exp(-1j * th2) - 0.5)
    amps = [1.0, -2.0, 2.0]
    return impulse_kernel(_solve_times(mode, amps, [th2 / (2 * math.pi), th3 / (2 * math.pi)]), amps)


def zv_negative_unity_kernel(mode, **_):
    """Unity-magnitude negative ZV, amplitudes [1, -1, 1] (UM-ZV); not the paper's reading."""
    amps = [1.0, -1.0, 1.0]
    return impulse_kernel(_solve_times(mode, amps, [1 / 6, 1 / 3]), amps)


def oat_gain(mode, T):
    """DC gain 1 - 2 e^(-a T) cos(w_d T) + e^(-2 a T) of the un-normalised OAT numerator."""
    e = math.exp(-mode.decay * T)
    return 1.0 - 2.0 * e * math.cos(mode.wd * T) + e * e


def oat_delay(mode, delay=None):
    """OAT time delay T (s): ``delay`` checked, or 0.2/f0 if it is None.

    Raises
    ------
    InputError
        If T is not a positive finite number, or the filter's DC gain (``oat_gain``) is
        below OAT_MIN_GAIN: the impulses, normalised by it, would be huge (T -> 0, or T
        near a multiple of 1/f_d on a lightly damped mode, where the numerator degenerates
        to (1 - e^(-aT) z^-1)^2).
    """
    if delay is None:
        return OAT_DELAY_FACTOR / mode.f0
    try:
        T = float(delay)
    except (TypeError, ValueError):
        raise InputError("oat_delay", delay, "a positive finite number (s)") from None
    if not math.isfinite(T) or T <= 0:
        raise InputError("oat_delay", delay, "a positive finite number (s)")
    if T * mode.wd > 1e9:  # sin/cos of it would be meaningless (and inf a domain error)
        raise InputError("oat_delay", delay, f"<= {1e9 / mode.wd:.4g} s")
    if abs(math.sin(mode.wd * T)) < 1e-6 and math.cos(mode.wd * T) > 0:
        raise InputError("oat_delay", delay, "not a multiple of 1/f_d",
                         "the filter numerator degenerates to (1 - e^(-aT) z^-1)^2")
    gain = oat_gain(mode, T)
    if gain < OAT_MIN_GAIN:
        near = round(T * mode.fd)
        why = (f"T is close to {near}/f_d" if near >= 1 else "T is much shorter than 1/f0")
        raise InputError("oat_delay", delay, "a delay whose OAT filter has a DC gain >= "
                         f"{OAT_MIN_GAIN:g}", f"gain {gain:.3g}: {why}, and the impulses, "
                         f"divided by the gain, would be ~{2 / max(gain, 1e-300):.3g}")
    return T


def oat_kernel(mode, delay=None, **_):
    """OAT filter (Magee & Book 1998): zeros of the 3-tap FIR on the discrete poles."""
    T = oat_delay(mode, delay)
    e = math.exp(-mode.decay * T)
    a = np.array([1.0, -2.0 * e * math.cos(mode.wd * T), e * e])
    return impulse_kernel([0.0, T, 2 * T], a / a.sum())


def _ei_solve(zeta, x0, vtol):
    """One Newton solve of the EI conditions from ``x0``: (x, max residual, message)."""
    q = math.sqrt(1 - zeta ** 2)
    w0 = 2 * math.pi / q  # f_d = 1

    def unpack(x):
        A = np.array([x[0], x[1], 1.0 - x[0] - x[1]])
        return A, np.array([0.0, x[2], x[3]])

    def vib(A, t, w, deriv=False):
        # V(w) = sum A_j e^(w beta_j): residual of the shaped impulse at frequency w
        beta = zeta * (t - t[-1]) - 1j * q * t
        e = A * np.exp(w * beta)
        return (np.sum(e), np.sum(beta * e)) if deriv else np.sum(e)

    def eqs(x):
        A, t = unpack(x)
        v, dv = vib(A, t, w0, deriv=True)
        zl, zh = vib(A, t, x[4] * w0), vib(A, t, x[5] * w0)
        # |V(w0)| = vtol with d|V|/dw = Re(conj(V) V') / |V| = 0 there (analytic)
        return [abs(v) - vtol, (np.conj(v) * dv).real / max(abs(v), 1e-300),
                zl.real, zl.imag, zh.real, zh.imag]

    with np.errstate(all="ignore"):  # wild iterates overflow; judged by the residual
        x, msg = newton(eqs, x0, xtol=1e-13)
        res = max(map(abs, eqs(x)))
    return x, (res if np.isfinite(res) else math.inf), f"Newton iteration: {msg}"


_EI_TABLE = []  # (zeta, x) every EI_TABLE_STEP from 0 (by continuation), built on first use
EI_TABLE_STEP = 0.02


def _ei_guess(zeta, vtol):
    """Solution at the tabulated zeta nearest below ``zeta`` (the table is built once)."""
    if not _EI_TABLE:
        r = math.acos(-(1 - vtol) / (1 + vtol)) / math.pi
        x = [(1 + vtol) / 4, (1 - vtol) / 2, 0.5, 1.0, r, 2 - r]  # undamped solution
        for z in np.arange(0.0, 0.6 + 1e-9, EI_TABLE_STEP):
            x, res, _ = _ei_solve(float(z), x, vtol)
            if res > 1e-8:  # pragma: no cover - the table is checked by the tests
                break
            _EI_TABLE.append((float(z), x))
    below = [e for e in _EI_TABLE if e[0] <= zeta] or _EI_TABLE[:1]
    return below[-1]


def _ei_solution(zeta, vtol=EI_TOLERANCE):
    """EI amplitudes and times in units of T_d = 1/f_d for f_d = 1 (cached per zeta).

    From the tabulated solution nearest below zeta (from the undamped guess alone scipy's
    fsolve stalled at scattered zeta in [0.1, 0.7]); failing that, by continuation from it.
    """
    z0, x0 = _ei_guess(zeta, vtol)
    x, res, msg = _ei_solve(zeta, x0, vtol)
    if res > 1e-8:
        x = x0
        for z in list(np.linspace(z0, zeta, 9)[1:]):
            x, res, msg = _ei_solve(float(z), x, vtol)
            if res > 1e-8:
                break
    if res > 1e-8:
        raise InputError("zeta", zeta, "a damping ratio the EI shaper can be solved for", msg)
    return np.array([x[0], x[1], 1.0 - x[0] - x[1]]), np.array([0.0, x[2], x[3]])


_EI_CACHE = collections.OrderedDict()


def ei_kernel(mode, **_):
    """Extra-insensitive shaper with 5 % tolerance (Singhose et al.), solved with damping."""
    key = round(mode.zeta, 12)
    if key in _EI_CACHE:
        _EI_CACHE.move_to_end(key)
    else:
        _EI_CACHE[key] = _ei_solution(mode.zeta)
        while len(_EI_CACHE) > EI_CACHE_SIZE:
            _EI_CACHE.popitem(last=False)
    A, t = _EI_CACHE[key]
    return impulse_kernel(t / mode.fd, A)


def proposed_kernel(mode, base="pulse", **_):
    """Input ii, eq. (12): the damped rescaled base u_b(t) e^(-zeta w0 t) (eq. 6)."""
    return base_kernel(base, mode)


def proposed_undamped_kernel(mode, base="pulse", **_):
    """Eq. (38): the rescaled base with zeta omitted from the design (a = 0)."""
    return base_kernel(base, mode, decay=0.0)


def proposed_robust_kernel(mode, base="pulse", **_):
    """The eq. (6) design convolved with itself: a double spectral zero at f_d."""
    k = base_kernel(base, mode)
    return convolve(k, k)


@dataclasses.dataclass(frozen=True)
class Method:
    """One row of the registry (cf. Klipper's ``INPUT_SHAPERS``), with its limits.

    Attributes
    ----------
    name : str
    kernel : callable
        ``kernel(mode, base=..., delay=...) -> Kernel`` for one mode (``base``: the base
        u_b of the proposed methods; ``delay``: the OAT delay T in s, None for 0.2/f0;
        each method ignores what it does not use); several modes are handled by
        convolving the kernels (eq. 23).
    min_duration : callable
        ``min_duration(mode, base=..., delay=...) -> float``: the shortest total command
        for one mode (s), reached as t_a -> 0; the multi-mode minimum is the sum.
    description : str
    zero_vibration : bool
        True if the method cancels the nominal mode exactly (EI deliberately leaves 5 %;
        ``proposed_undamped`` leaves residual unless zeta = 0; ``unshaped`` shapes nothing).
    input_i : bool
        True for eq. (11): the exponential multiplies u_b ⊗ u_a after the convolution.
    max_damping_ratio : float
        Largest zeta the method is designed for (as Klipper's shaper definitions carry
        one): beyond it the solver may not converge or the design is numerically
        meaningless; a request beyond it is refused before the solver runs.
    max_modes : int or None
        Most modes the method takes (None: as many as the kernel bound allows).
    impulses : int
        Impulses of the single-mode kernel (impulse shapers; 0 for the proposed ones,
        see ``base_power``): a kernel of n modes has impulses ** n of them (eq. 23).
    base_power : int
        How many rescaled bases one mode's kernel convolves (1 proposed, 2 robust; 0 for
        impulse shapers).
    options : tuple of str
        Request options the method uses besides the modes (``"oat_delay"``, passed to
        ``kernel`` and ``min_duration`` as ``delay``).
    """

    name: str
    kernel: Callable
    min_duration: Callable
    description: str
    zero_vibration: bool = True
    input_i: bool = False
    max_damping_ratio: float = 0.99
    max_modes: int | None = None
    impulses: int = 0
    base_power: int = 0
    options: tuple = ()

    def impulses_per_mode(self, base="pulse"):
        """Impulses of one mode's kernel for ``base`` (the trapezium base has 4, others 2)."""
        if self.base_power:
            return (4 if base == "trapezium" else 2) ** self.base_power
        return self.impulses

    def max_modes_for(self, max_impulses, base="pulse"):
        """Most modes whose kernel stays within ``max_impulses`` (and ``max_modes``)."""
        per = self.impulses_per_mode(base)
        n = 64 if per <= 1 else int(math.floor(math.log(max_impulses) / math.log(per) + 1e-9))
        return n if self.max_modes is None else min(n, self.max_modes)

    def check_mode(self, mode):
        """Raise InputError("zeta", ...) if ``mode`` is beyond this method's damping limit."""
        if mode.zeta > self.max_damping_ratio:
            raise InputError("zeta", mode.zeta, f"<= {self.max_damping_ratio:g} for {self.name}",
                             MAX_DAMPING_WHY.get(self.name, MAX_DAMPING_WHY_DEFAULT))


def _unit_kernel(mode, **_):
    return impulse_kernel([0.0], [1.0])


def _len(fn):
    return lambda mode, **kw: fn(mode, **kw).length


#: Why each method's damping limit is where it is (measured by scanning zeta at f_d = 0.2,
#: 1 and 40 Hz; tests/test_shaping_limits.py keeps the scan).
MAX_DAMPING_WHY_DEFAULT = ("beyond 0.99, f0 = f_d / sqrt(1 - zeta^2) > 7 f_d: the mode's decay "
                           "outruns the 20 x f_d sample rate and e^(-zeta w0 t) spans > 44 "
                           "e-folds in one period")
MAX_DAMPING_WHY = {
    "ei": "the EI conditions stop being solvable from zeta ~ 0.67 on, even by continuation "
          "in zeta (scipy's fsolve stopped at ~0.655, the Newton solver at ~0.67)",
    "zv_negative": "the negative ZV impulse times have no solution from zeta ~ 0.96 on",
    "zv_negative_unity": "the UM-ZV impulse times stop converging from zeta ~ 0.76 on",
    "oat": "from zeta ~ 0.94 on f0 = f_d / sqrt(1 - zeta^2) outruns the 20 x f_d sample "
           "rate and the sampled filter no longer cancels the mode",
}

METHODS = {m.name: m for m in (
    Method("proposed", proposed_kernel, lambda m, base="pulse", **_: base_duration(base, m.fd),
           "Proposed, input ii (eq. 12): [u_b e^(-zeta w0 t)] ⊗ u_a; minimum 1/f_d for the pulse base",
           base_power=1),
    Method("proposed_i", proposed_undamped_kernel, lambda m, base="pulse", **_: base_duration(base, m.fd),
           "Proposed, input i (eq. 11): [u_b ⊗ u_a] e^(-zeta w0 t); minimum 1/f_d; single mode",
           input_i=True, max_modes=1, base_power=1),
    Method("proposed_robust", proposed_robust_kernel,
           lambda m, base="pulse", **_: 2 * base_duration(base, m.fd),
           "Proposed design convolved with itself (double zero, robust); minimum 2/f_d",
           base_power=2),
    Method("proposed_undamped", proposed_undamped_kernel,
           lambda m, base="pulse", **_: base_duration(base, m.fd),
           "Proposed with zeta omitted (eq. 38); leaves residual on damped modes", zero_vibration=False,
           base_power=1),
    Method("zv", zv_kernel, lambda m, **_: 0.5 / m.fd,
           "Positive ZV shaper (Singer & Seering 1990); minimum 1/(2 f_d)", impulses=2),
    Method("zv_negative", zv_negative_kernel, _len(zv_negative_kernel),
           "Negative ZV, P = 1, amplitudes 1, -2, 2 (Singhose et al. 1997): the paper's, per Table 1",
           max_damping_ratio=0.95, impulses=3),
    Method("zv_negative_unity", zv_negative_unity_kernel, _len(zv_negative_unity_kernel),
           "Unity-magnitude negative ZV, amplitudes 1, -1, 1 (not the paper's reading)", max_damping_ratio=0.75, impulses=3),
    Method("zvd", zvd_kernel, lambda m, **_: 1.0 / m.fd, "ZVD shaper; minimum 1/f_d", impulses=3),
    Method("ei", ei_kernel, _len(ei_kernel), "EI shaper, 5 % tolerance; minimum ~1/f_d",
           zero_vibration=False, max_damping_ratio=0.6, impulses=3),
    Method("oat", oat_kernel, lambda m, delay=None, **_: 2 * oat_delay(m, delay),
           "OAT filter (Magee & Book 1998), 3 impulses at 0, T, 2T; T = 0.2/f0 by default; minimum 2T",
           max_damping_ratio=0.9, impulses=3, options=("oat_delay",)),
    Method("unshaped", _unit_kernel, lambda m, **_: 0.0,
           "The unshaped function alone (baseline)", zero_vibration=False, impulses=1),
)}


def build_kernel(method, modes, base="pulse", delay=None):
    """The multi-mode kernel of ``method``: the single-mode kernels convolved (eq. 23).

    Parameters
    ----------
    method : str
        A key of ``METHODS``.
    modes : sequence of Mode
        The modes to cancel.
    base : str
        Base function u_b of the proposed methods (ignored by impulse shapers).
    delay : float, optional
        OAT delay T (s), default 0.2/f0 (ignored by the other methods).

    Returns
    -------
    Kernel

    Raises
    ------
    InputError
        If a mode is beyond the method's damping limit (``Method.check_mode``, field
        "zeta") or the kernel would have more than MAX_KERNEL_IMPULSES impulses: both are
        checked before any kernel is built, so no solver runs for a refused request.
    """
    rec = METHODS[method]
    for m in modes:
        rec.check_mode(m)
    count = rec.impulses_per_mode(base) ** len(modes)
    if count > MAX_KERNEL_IMPULSES:
        raise InputError("modes", len(modes), f"at most {rec.max_modes_for(MAX_KERNEL_IMPULSES, base)} "
                         f"modes for {method}", f"its kernel would have {count:.3g} impulses "
                         f"(the product over the modes, eq. 23) > {MAX_KERNEL_IMPULSES}")
    k = None
    for m in modes:
        km = rec.kernel(m, base=base, delay=delay)
        k = km if k is None else convolve(k, km)
    return k
