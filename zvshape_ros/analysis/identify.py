"""Identify f_d and zeta of a free oscillation, as the paper did on its rig (Sec. 5).

Two independent estimates, each with a standard uncertainty:

* **Logarithmic decrement.** Extrema of a damped sinusoid are exactly half a period apart
  and the differences of consecutive extrema ``d_k = e_{k+1} - e_k`` shrink by
  ``r = exp(-sigma T / 2)`` per half period, whatever the offset. Linear regressions of the
  extremum times and of ``ln|d_k|`` on ``k`` give ``T`` and ``ln r`` with their standard
  errors; ``delta = -2 ln r`` and ``zeta = delta / sqrt(4 pi^2 + delta^2)``.
* **Damped-sinusoid least squares** (:func:`fit_damped_sinusoids`):
  ``x = sum_k exp(-sigma_k tau) (a_k cos w_k tau + b_k sin w_k tau) + poly(tau)``,
  ``tau = t - t_start``, by ``scipy.optimize.least_squares`` from an FFT / damping-grid
  initial guess; the covariance is ``s^2 (J^T J)^-1``. The polynomial baseline absorbs the
  ramp an imperfect gyro-bias estimate leaves and the slow random-walk wander of an
  integrated gyro. A second mode is fitted when the
  one-mode residual has a significant spectral peak and the two-mode fit is clearly better.

The uncertainties assume white residuals; integrated gyro noise is correlated, so treat
them as lower bounds.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import least_squares
from scipy.signal import butter, sosfiltfilt

from zvshape_ros.analysis.theta import check_series
from zvshape_ros import names
from zvshape_ros.errors import InputError

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Mode:
    """One identified mode: ``fd`` [Hz], ``zeta`` [-], ``amplitude`` [rad] at ``t_start``, with std."""

    fd: float
    fd_std: float
    zeta: float
    zeta_std: float
    amplitude: float
    amplitude_std: float
    phase: float = math.nan  # [rad] of A sin(w tau + phase)


@dataclass(frozen=True)
class SinusoidFit:
    """Result of :func:`fit_damped_sinusoids`; ``modes`` sorted by amplitude, largest first.

    ``baseline`` holds the polynomial coefficients in ``(t - t0) / span``; ``rms`` the root
    mean square of the fit residual [signal unit].
    """

    modes: tuple
    baseline: tuple
    span: float
    rms: float
    n: int
    t0: float
    params: np.ndarray
    cov: np.ndarray

    @property
    def offset(self):
        """Baseline value at ``t0``."""
        return self.baseline[0]

    def evaluate_baseline(self, t):
        """Baseline polynomial at ``t`` [s]."""
        u = (np.asarray(t, dtype=float) - self.t0) / self.span
        return sum(c * u ** j for j, c in enumerate(self.baseline))

    def evaluate(self, t, modes=None):
        """Model at ``t`` [s] (baseline + the given modes, default all)."""
        tau = np.asarray(t, dtype=float) - self.t0
        x = self.evaluate_baseline(t) + np.zeros_like(tau)
        for m in self.modes if modes is None else modes:
            w = TWO_PI * m.fd
            s = w * m.zeta / math.sqrt(1 - m.zeta ** 2)
            x = x + m.amplitude * np.exp(-s * tau) * np.sin(w * tau + m.phase)
        return x


@dataclass(frozen=True)
class Identification:
    """Result of :func:`identify_free_oscillation`.

    ``fd``, ``zeta`` (and ``_std``) are the least-squares values of the largest mode;
    ``modes`` all fitted modes; ``log_decrement`` the decrement estimate of the largest mode
    (``None`` when fewer than 4 clear extrema); ``n_extrema`` the extrema it used.
    ``clear`` is False when the record shows no clear oscillation (the fitted swing is
    under ``MIN_SNR`` times the fit residual); ``fd`` and ``zeta`` then describe noise.
    ``warnings`` says why, and notes poorly determined values.
    """

    fd: float
    fd_std: float
    zeta: float
    zeta_std: float
    modes: tuple
    log_decrement: Mode | None
    n_extrema: int
    t_start: float
    t_end: float
    n_samples: int
    rms_residual: float
    clear: bool = True
    warnings: tuple = ()


MIN_SNR = 5.0  # a swing under 5x the fit residual rms is not a clear oscillation


def is_clear_oscillation(mode, rms, min_snr=MIN_SNR):
    """Whether a fitted mode is a real oscillation: amplitude >= ``min_snr`` x the fit
    residual rms and > 5 standard uncertainties (the evaluator's test, too)."""
    return bool(mode.amplitude >= min_snr * rms and mode.amplitude > 5 * mode.amplitude_std)


def quality_warnings(mode, rms, n_extrema, min_snr=MIN_SNR):
    """``(clear, warnings)`` for a fitted mode: is it a real oscillation, is it well determined?

    Parameters
    ----------
    mode : Mode
        The largest fitted mode.
    rms : float
        Root mean square of the fit residual [rad].
    n_extrema : int
        Alternating extrema that :func:`log_decrement` found above the noise; a swing shows
        at least 3 (one period). Integrated gyro noise alone is a random walk, which a
        damped sinusoid plus baseline can fit at 4-5 times its residual: the extrema tell
        it apart (it shows one or two).
    min_snr : float
        The swing amplitude must exceed this many times ``rms``.

    Returns
    -------
    (bool, tuple of str)
    """
    notes = []
    clear = is_clear_oscillation(mode, rms, min_snr) and n_extrema >= 3
    if n_extrema < 3:
        notes.append(f"no clear oscillation: {n_extrema} alternating extrema above the noise "
                     f"(a swing shows 3 or more); f_d and zeta describe noise, not the pendulum")
    elif not clear:
        snr = mode.amplitude / rms if rms > 0 else math.inf
        notes.append(f"no clear oscillation: the fitted swing ({math.degrees(mode.amplitude):.3g} "
                     f"+- {math.degrees(mode.amplitude_std):.2g} deg) is {snr:.2g} times the fit "
                     f"residual (rms {math.degrees(rms):.3g} deg; needs {min_snr:g} and 5 std); "
                     f"f_d and zeta describe noise, not the pendulum")
    if not mode.fd_std <= 0.01 * mode.fd:
        notes.append(f"f_d is poorly determined: {mode.fd:.4g} +- {mode.fd_std:.2g} Hz (over 1 %)")
    if not mode.zeta_std <= max(0.1 * mode.zeta, 1e-3):
        notes.append(f"zeta is poorly determined: {mode.zeta:.4g} +- {mode.zeta_std:.2g} (over 10 %)")
    return clear, tuple(notes)


def _uniform(t, x):
    dt = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return tu, np.interp(tu, t, x), dt


def spectral_peak(t, x, f_range, exclude=()):
    """Frequency [Hz] of the largest periodogram peak of detrended ``x`` in ``f_range``.

    ``exclude`` holds ``(f_lo, f_hi)`` bands to skip. Returns ``(f, peak_power / median_power)``.
    """
    tu, xu, dt = _uniform(t, x)
    xu = xu - np.polyval(np.polyfit(tu - tu[0], xu, 1), tu - tu[0])
    nfft = 1 << int(math.ceil(math.log2(max(16 * xu.size, 4096))))
    spec = np.abs(np.fft.rfft(xu * np.hanning(xu.size), nfft)) ** 2
    f = np.fft.rfftfreq(nfft, dt)
    band = (f >= f_range[0]) & (f <= f_range[1])
    for lo, hi in exclude:
        band &= ~((f > lo) & (f < hi))
    if not band.any():
        return math.nan, 0.0
    k = np.flatnonzero(band)[np.argmax(spec[band])]
    if 0 < k < spec.size - 1:  # parabolic interpolation of the log spectrum
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        den = a - 2 * b + c
        k = k + (0.5 * (a - c) / den if den < 0 else 0.0)
    return float(k * (f[1] - f[0])), float(spec[band].max() / max(np.median(spec[band]), 1e-300))


def _poly(tau, deg, span):
    # baseline columns 1, u, u^2, ... on u = tau / span (well conditioned)
    u = tau / span
    return [u ** j for j in range(deg + 1)]


def _model(p, tau, nmodes, deg, span):
    x = np.column_stack(_poly(tau, deg, span)) @ p[4 * nmodes:]
    for k in range(nmodes):
        w, s, a, b = p[4 * k:4 * k + 4]
        e = np.exp(-s * tau)
        x = x + e * (a * np.cos(w * tau) + b * np.sin(w * tau))
    return x


def _jac(p, tau, nmodes, deg, span):
    cols = []
    for k in range(nmodes):
        w, s, a, b = p[4 * k:4 * k + 4]
        e = np.exp(-s * tau)
        c, sn = np.cos(w * tau), np.sin(w * tau)
        cols += [e * tau * (-a * sn + b * c), -tau * e * (a * c + b * sn), e * c, e * sn]
    return np.column_stack(cols + _poly(tau, deg, span))


def fit_damped_sinusoids(t, x, guesses, t0=None, baseline=1, f_range=(0.1, 50.0)):
    """Least-squares fit of ``len(guesses)`` damped sinusoids plus a polynomial baseline.

    Parameters
    ----------
    t, x : numpy.ndarray
        Stamps [s] and signal (e.g. angle [rad]).
    guesses : sequence of (fd [Hz], zeta [-])
        Initial guesses, one per mode.
    t0 : float, optional
        Time origin of the amplitudes and phases [s]; default ``t[0]``.
    baseline : int
        Degree of the baseline polynomial in ``t - t0``: 0 offset, 1 offset + drift, ...
    f_range : (float, float)
        Bounds on each mode's fd [Hz]; sigma is bounded to ``[0, 0.98 * 2 pi f_range[1]]``.

    Returns
    -------
    SinusoidFit
    """
    t0 = float(t[0]) if t0 is None else float(t0)
    tau = t - t0
    span = max(float(tau[-1]), 1e-9)
    nm, deg = len(guesses), int(baseline)
    # fit x / scale: the solver's tolerances are absolute in places, and a residual of
    # 1e-9 rad (a noise-free simulated rig) would otherwise stop it at the first guess
    scale = float(np.max(np.abs(x - np.mean(x)))) or 1.0
    x = x / scale
    nl = [(TWO_PI * f, TWO_PI * f * z / math.sqrt(1 - z ** 2)) for f, z in guesses]
    cols = []
    for w, s in nl:  # linear parameters for the guessed (w, sigma): a good start
        e = np.exp(-s * tau)
        cols += [e * np.cos(w * tau), e * np.sin(w * tau)]
    lin = np.linalg.lstsq(np.column_stack(cols + _poly(tau, deg, span)), x, rcond=None)[0]
    p0, lo, hi = [], [], []
    wlo, whi = TWO_PI * f_range[0], TWO_PI * f_range[1]
    for k, (w, s) in enumerate(nl):
        p0 += [min(max(w, wlo * 1.0001), whi * 0.9999), max(s, 0.0), lin[2 * k], lin[2 * k + 1]]
        lo += [wlo, 0.0, -np.inf, -np.inf]
        hi += [whi, 0.98 * whi, np.inf, np.inf]
    p0 += list(lin[2 * nm:])
    lo += [-np.inf] * (deg + 1)
    hi += [np.inf] * (deg + 1)
    res = least_squares(lambda p: _model(p, tau, nm, deg, span) - x, np.clip(p0, lo, hi),
                        jac=lambda p: _jac(p, tau, nm, deg, span),
                        bounds=(lo, hi), x_scale="jac", method="trf", max_nfev=200)
    J = res.jac
    S = np.full(res.x.size, scale)  # the linear parameters scale with x, w and sigma do not
    for k in range(nm):
        S[4 * k:4 * k + 2] = 1.0
    p = res.x * S
    ssr = float(res.fun @ res.fun) * scale ** 2
    cov = np.linalg.pinv(J.T @ J) * (float(res.fun @ res.fun) / max(x.size - p.size, 1)) * np.outer(S, S)
    modes = []
    for k in range(nm):
        w, s, a, b = p[4 * k:4 * k + 4]
        C = cov[4 * k:4 * k + 4, 4 * k:4 * k + 4]
        wn = math.hypot(w, s)
        amp = math.hypot(a, b)
        # delta method: zeta = s / hypot(w, s); A = hypot(a, b)
        gz = np.array([-s * w / wn ** 3, w * w / wn ** 3])
        ga = np.array([a, b]) / amp if amp > 0 else np.zeros(2)
        modes.append(Mode(float(w / TWO_PI), math.sqrt(max(C[0, 0], 0.0)) / TWO_PI, float(s / wn),
                          math.sqrt(max(gz @ C[:2, :2] @ gz, 0.0)), amp,
                          math.sqrt(max(ga @ C[2:, 2:] @ ga, 0.0)), math.atan2(a, b)))
    order = sorted(range(nm), key=lambda k: -modes[k].amplitude)
    return SinusoidFit(tuple(modes[k] for k in order), tuple(float(c) for c in p[4 * nm:]), span,
                       math.sqrt(ssr / x.size), int(x.size), t0, p, cov)


def best_single_fit(t, x, f_range=(0.1, 50.0), baseline=1, t0=None):
    """One-mode fit from an FFT frequency guess and a damping grid (the best start wins)."""
    f_lo = max(f_range[0], 1.0 / (t[-1] - t[0]))
    f_guess = spectral_peak(t, x, (f_lo, f_range[1]))[0]
    if not math.isfinite(f_guess):
        f_guess = 2.0 * f_lo
    fits = [fit_damped_sinusoids(t, x, [(f_guess, z)], t0=t0, baseline=baseline, f_range=(f_lo, f_range[1]))
            for z in (0.02, 0.08, 0.2, 0.4)]
    return min(fits, key=lambda f: f.rms)


def _linfit(y, w=None):
    """Weighted LS line of ``y`` on ``k = 0..n-1`` (``w`` = 1/std): slope, intercept, slope std."""
    k = np.arange(y.size, dtype=float)
    w2 = np.ones_like(y) if w is None else np.asarray(w, dtype=float) ** 2
    X = np.column_stack([k, np.ones_like(k)])
    A = X.T @ (w2[:, None] * X)
    slope, icpt = np.linalg.solve(A, X.T @ (w2 * y))
    dof = y.size - 2
    s2 = float(np.sum(w2 * (y - slope * k - icpt) ** 2)) / dof if dof > 0 else math.nan
    return float(slope), float(icpt), math.sqrt(max(s2 * np.linalg.inv(A)[0, 0], 0.0))


def log_decrement(t, x, fd_guess, min_fraction=0.03):
    """Log-decrement estimate from the extrema of ``x``; ``None`` with fewer than 4 extrema.

    Parameters
    ----------
    t, x : numpy.ndarray
        Stamps [s] and signal.
    fd_guess : float
        Rough oscillation frequency [Hz] (extremum search and smoothing scale).
    min_fraction : float
        Extrema differences below this fraction of the first, or below 10 noise std, are
        not used (noise would dominate the logarithm).

    Returns
    -------
    (Mode or None, int)
        The estimate (amplitude: half the first extremum difference) and the extrema count.
    """
    tu, xu, dt = _uniform(t, x)
    cutoff = min(4.0 * fd_guess, 0.4 / dt)
    sm = sosfiltfilt(butter(2, cutoff, fs=1.0 / dt, output="sos"), xu)
    noise = float(np.std(xu - sm))
    d = np.diff(sm)
    idx = np.flatnonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0) + 1
    half = max(int(round(0.125 / fd_guess / dt)), 2)
    ext_t, ext_x = [], []
    for i in idx:
        if i - half < 0 or i + half >= xu.size:
            continue  # cut by the record edge
        seg = slice(i - half, i + half + 1)
        c2, c1, c0 = np.polyfit(tu[seg] - tu[i], xu[seg], 2)
        if c2 == 0:
            continue
        tv = -c1 / (2 * c2)
        ext_t.append(tu[i] + tv)
        ext_x.append(c0 - c1 * c1 / (4 * c2))
    ext_t, ext_x = np.array(ext_t), np.array(ext_x)
    # keep alternating extrema half a period apart (drop noise wiggles)
    keep = [0] if ext_t.size else []
    for k in range(1, ext_t.size):
        if ext_t[k] - ext_t[keep[-1]] > 0.3 / fd_guess:
            keep.append(k)
    ext_t, ext_x = ext_t[keep], ext_x[keep]
    dd = np.abs(np.diff(ext_x))
    if dd.size:
        good = dd > max(min_fraction * dd[0], 10 * noise)
        n = int(np.argmin(good)) if not good.all() else good.size
        dd, ext_t = dd[:n], ext_t[:n + 1]
    if dd.size < 3:
        return None, int(ext_t.size)
    half_T, _, half_T_std = _linfit(ext_t, w=np.append(dd, dd[-1]))  # timing std ~ noise / amplitude
    lnr, lnd0, lnr_std = _linfit(np.log(dd), w=dd)  # std(ln d) ~ noise / d
    T, T_std = 2 * half_T, 2 * half_T_std
    delta, delta_std = -2 * lnr, 2 * lnr_std
    zeta = delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)
    zeta_std = delta_std * 4 * math.pi ** 2 / (4 * math.pi ** 2 + delta ** 2) ** 1.5
    r = math.exp(lnr)
    amp = math.exp(lnd0) / (1 + r)
    return Mode(1 / T, T_std / T ** 2, zeta, zeta_std, amp, math.nan), int(ext_t.size)


def identify_free_oscillation(t, theta, t_start=None, t_end=None, max_modes=2, f_range=(0.1, 20.0), baseline=3):
    """Identify f_d and zeta of a free (decaying) oscillation.

    Parameters
    ----------
    t : array_like
        Stamps [s], strictly increasing.
    theta : array_like
        Angle [rad] (NaN samples, e.g. after a gyro gap, are dropped).
    t_start, t_end : float, optional
        Analysed span [s]; default the whole record. Start it after the excitation ended.
    max_modes : int
        1 or 2: whether a second mode may be fitted. It is kept only if it shows a
        spectral peak 30x above the median of the one-mode residual, lies >10 % away from
        the first mode, completes >= 3 periods in the span, at least halves the residual
        rms and its amplitude exceeds 5 standard uncertainties.
    f_range : (float, float)
        Frequency search range [Hz].
    baseline : int
        Degree of the polynomial baseline (default 3: an integrated gyro angle wanders
        like a random walk, and a cubic soaks up most of that slow wander).

    Returns
    -------
    Identification

    Raises
    ------
    InputError
        Bad arrays (see :func:`zvshape_ros.analysis.theta.check_series`), fewer than 50
        samples or under 1.5 periods in the span, bad ``max_modes``.
    """
    t, x = check_series(t, theta, "theta")
    if max_modes not in (1, 2):
        raise InputError("max_modes", max_modes, "1 or 2")
    lo = t[0] if t_start is None else t_start
    hi = t[-1] if t_end is None else t_end
    sel = (t >= lo) & (t <= hi)
    t, x = t[sel], x[sel]
    if t.size < 50:
        raise InputError("theta", f"{t.size} samples in [{lo}, {hi}] s", ">= 50 samples")
    span = float(t[-1] - t[0])
    fit = best_single_fit(t, x, f_range, baseline)
    m1 = fit.modes[0]
    if span < 1.5 / m1.fd:
        raise InputError("t_end - t_start", span, f">= 1.5 periods ({1.5 / m1.fd:.3g} s)",
                         f"the best fit is a {m1.fd:.3g} Hz swing; a record with no clear "
                         f"oscillation gives such a slow one")
    if max_modes == 2:
        f2, ratio = spectral_peak(t, x - fit.evaluate(t), (max(f_range[0], 3.0 / span), f_range[1]),
                                  [(m1.fd / 1.25, m1.fd * 1.25)])
        if math.isfinite(f2) and ratio > 30.0:
            two = fit_damped_sinusoids(t, x, [(m1.fd, m1.zeta), (f2, 0.05)], baseline=baseline, f_range=f_range)
            a, b = sorted(two.modes, key=lambda m: m.fd)
            weak = min(two.modes, key=lambda m: m.amplitude / max(m.amplitude_std, 1e-300))
            if (b.fd > 1.1 * a.fd and min(a.fd, b.fd) * span >= 3.0 and two.rms < 0.5 * fit.rms
                    and weak.amplitude > 5 * weak.amplitude_std):
                fit = two
    main = fit.modes[0]
    # log decrement on the signal with the fitted baseline and other modes removed
    clean = x - fit.evaluate(t, modes=fit.modes[1:])
    dec, n_ext = log_decrement(t, clean, main.fd)
    clear, notes = quality_warnings(main, fit.rms, n_ext)
    return Identification(main.fd, main.fd_std, main.zeta, main.zeta_std, fit.modes, dec, n_ext,
                          float(t[0]), float(t[-1]), int(t.size), fit.rms, clear, notes)


def write_modes_yaml(path, identification, source="", node=names.SHAPER_NODE, all_modes=True):
    """Write a shaper parameter file with the identified modes.

    Parameters
    ----------
    path : str or pathlib.Path
        Output YAML file (overwritten).
    identification : Identification
    source : str
        Where the data came from (bag path, rig), written in the header comment.
    node : str
        Node name key of the ROS 2 parameter file.
    all_modes : bool
        Write every fitted mode (by frequency), else only the largest.

    Returns
    -------
    pathlib.Path
    """
    modes = sorted(identification.modes, key=lambda m: m.fd) if all_modes else [identification.modes[0]]
    lines = [f"# Modes identified by zvshape_ros.analysis.identify on "
             f"{datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')}",
             f"# source: {source or 'unknown'}",
             f"# span {identification.t_start:.3f}..{identification.t_end:.3f} s, "
             f"{identification.n_samples} samples, fit rms {identification.rms_residual:.3g} rad"]
    for m in modes:
        lines.append(f"# fit: fd = {m.fd:.5f} +- {m.fd_std:.2g} Hz, zeta = {m.zeta:.5f} +- {m.zeta_std:.2g}")
    d = identification.log_decrement
    if d is not None:
        lines.append(f"# log decrement ({identification.n_extrema} extrema): fd = {d.fd:.5f} +- {d.fd_std:.2g} Hz, "
                     f"zeta = {d.zeta:.5f} +- {d.zeta_std:.2g}")
    body = {names.parameter_key(node): {"ros__parameters": {"mode_frequencies": [float(m.fd) for m in modes],
                                       "damping_ratios": [float(m.zeta) for m in modes]}}}
    path = Path(path)
    path.write_text("\n".join(lines) + "\n" + yaml.safe_dump(body, default_flow_style=None, sort_keys=False))
    return path
