"""Pendulum angle from the gyro rate: one implementation for the live evaluator and for bags.

The gyro measures ``theta'`` plus a bias. Before a move the pendulum hangs at rest, so the
bias is the mean rate over the ``rest_window`` seconds before the move start; from then on
the bias is frozen and ``theta`` is the trapezoidal integral of ``rate - bias``, starting
from ``theta = 0`` at the last sample before the move start. Integration acts as the
low-pass the paper mentions (Sec. 5, after Fig. 16).

:class:`GyroIntegrator` is the streaming form (feed samples one by one, call
:meth:`GyroIntegrator.begin_move` when a move starts, even late: samples already fed after
the move start are re-integrated from a short history). :func:`integrate_gyro` is the batch
form; it literally drives a :class:`GyroIntegrator`, so both give the same numbers bit for bit.

Gaps
----
A sample interval longer than ``gap_factor`` nominal periods is a gap. It is always
reported (:class:`Gap`); it is never integrated across. With ``on_gap="nan"`` (default) the
angle is NaN from the gap until the next move start, because the angle change during the
gap is unknown; with ``on_gap="hold"`` integration resumes after the gap from the last
angle, i.e. the gap's contribution is taken as zero (biased by ``rate * gap``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from zvshape_ros.errors import InputError


@dataclass(frozen=True)
class Gap:
    """A hole in the gyro stream: samples at ``start`` and ``end`` [s], ``end - start`` apart."""

    start: float
    end: float

    @property
    def duration(self):
        """Length of the hole [s]."""
        return self.end - self.start


@dataclass(frozen=True)
class GyroTheta:
    """Result of :func:`integrate_gyro`.

    Attributes
    ----------
    theta : numpy.ndarray
        Angle [rad] per sample; NaN before the move reference sample and after a gap
        (``on_gap="nan"``).
    rate : numpy.ndarray
        Bias-corrected rate [rad/s].
    bias : float
        Bias removed [rad/s].
    bias_samples : int
        Rest samples the bias was averaged over (0: bias taken as 0).
    gaps : tuple of Gap
    """

    theta: np.ndarray
    rate: np.ndarray
    bias: float
    bias_samples: int
    gaps: tuple


class GyroIntegrator:
    """Streaming gyro-to-angle integrator.

    Parameters
    ----------
    rest_window : float
        Length [s] of the at-rest span before the move start used for the bias (> 0).
    nominal_period : float
        Expected sample period [s] (1 kHz gyro: 1e-3).
    gap_factor : float
        An interval above ``gap_factor * nominal_period`` is a gap (> 1).
    on_gap : {"nan", "hold"}
        What to do after a gap (see the module docstring).

    Raises
    ------
    InputError
        For a bad parameter; from :meth:`update`, for a non-finite or non-increasing stamp.

    Examples
    --------
    >>> g = GyroIntegrator(rest_window=0.01)
    >>> for k in range(10):
    ...     _ = g.update(k * 1e-3, 0.5)          # at rest, bias 0.5 rad/s
    >>> g.begin_move(0.0095)
    []
    >>> round(g.update(0.010, 1.5), 6)           # 1 rad/s for half a period after the reference
    0.0005
    """

    def __init__(self, rest_window=0.5, nominal_period=1e-3, gap_factor=3.0, on_gap="nan"):
        for field, val in (("rest_window", rest_window), ("nominal_period", nominal_period)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise InputError(field, val, "> 0 s")
        if not (isinstance(gap_factor, (int, float)) and gap_factor > 1):
            raise InputError("gap_factor", gap_factor, "> 1")
        if on_gap not in ("nan", "hold"):
            raise InputError("on_gap", on_gap, "'nan' or 'hold'")
        self.rest_window = float(rest_window)
        self.gap_limit = gap_factor * nominal_period
        self.on_gap = on_gap
        # history long enough to re-integrate a late begin_move()
        self._hist = deque()
        self._keep = 2.0 * rest_window + 100 * nominal_period
        self.gaps = []
        self.bias = 0.0
        self.bias_samples = 0
        self._moving = False
        self._valid = False
        self._angle = math.nan
        self._last = None  # (stamp, rate) of the previous sample

    @property
    def angle(self):
        """Current angle [rad] (NaN before a move start or after a gap)."""
        return self._angle

    @property
    def moving(self):
        """True once :meth:`begin_move` has frozen the bias."""
        return self._moving

    def update(self, stamp, rate):
        """Add one sample and return the angle at ``stamp``.

        Parameters
        ----------
        stamp : float
            Sample time [s], strictly increasing.
        rate : float
            Measured angular rate [rad/s] (``sensor_msgs/Imu.angular_velocity``).

        Returns
        -------
        float
            Angle [rad]; NaN before the move starts.
        """
        stamp, rate = float(stamp), float(rate)
        if not math.isfinite(stamp):
            raise InputError("stamp", stamp, "finite")
        if self._last is not None and not stamp > self._last[0]:
            raise InputError("stamp", stamp, f"> previous stamp {self._last[0]!r} (strictly increasing)")
        self._hist.append((stamp, rate))
        while self._hist and self._hist[0][0] < stamp - self._keep:
            self._hist.popleft()
        return self._advance(stamp, rate)

    def _advance(self, stamp, rate):
        last, self._last = self._last, (stamp, rate)
        if last is not None and stamp - last[0] > self.gap_limit:
            self.gaps.append(Gap(last[0], stamp))
            if self._moving and self.on_gap == "nan":
                self._valid = False
            last = None  # never integrate across a gap
        if self._moving and self._valid:
            if last is not None:
                self._angle += 0.5 * ((last[1] - self.bias) + (rate - self.bias)) * (stamp - last[0])
        else:
            self._angle = math.nan
        return self._angle

    def begin_move(self, move_start):
        """Freeze the bias from the rest window before ``move_start`` [s] and start integrating.

        Returns
        -------
        list of float
            Angles of the samples already fed with stamp >= ``move_start`` (re-integrated),
            so a late call still yields the same series as a timely one.
        """
        move_start = float(move_start)
        rest = [r for (s, r) in self._hist if move_start - self.rest_window <= s < move_start]
        self.bias_samples = len(rest)
        self.bias = math.fsum(rest) / len(rest) if rest else 0.0
        before = [h for h in self._hist if h[0] < move_start]
        after = [h for h in self._hist if h[0] >= move_start]
        self._moving = True
        self._valid = bool(before) or bool(after)
        # a gap inside the replayed part is found again; drop its earlier report
        self.gaps = [g for g in self.gaps if g.end <= (before[-1][0] if before else -math.inf)]
        self._last = before[-1] if before else None
        self._angle = 0.0
        return [self._advance(s, r) for (s, r) in after]

    def corrected_rate(self, rate):
        """``rate - bias`` [rad/s] with the current bias."""
        return float(rate) - self.bias


def check_series(t, x, name="rate", drop_nan=True):
    """Validate a sampled series; returns float arrays ``(t, x)`` (NaN samples of x dropped).

    Raises
    ------
    InputError
        Empty or not 1-D, mismatched lengths, non-finite or non-increasing stamps.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise InputError("t", f"array of shape {t.shape}", "a non-empty 1-D array")
    if x.shape != t.shape:
        raise InputError(name, f"array of shape {x.shape}", f"the shape of t, {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputError("t", "non-finite stamps", "finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmax(~(np.diff(t) > 0)))
        raise InputError("t", f"t[{k + 1}] = {float(t[k + 1])!r} after t[{k}] = {float(t[k])!r}", "strictly increasing")
    if drop_nan:
        ok = np.isfinite(x)
        t, x = t[ok], x[ok]
        if t.size == 0:
            raise InputError(name, "no finite samples", "at least one finite sample",
                             "a gap in the stream leaves the angle unknown after it")
    return t, x


def integrate_gyro(t, rate, move_start, rest_window=0.5, nominal_period=None, gap_factor=3.0, on_gap="nan"):
    """Batch angle from a recorded gyro series (same arithmetic as :class:`GyroIntegrator`).

    Parameters
    ----------
    t : array_like
        Sample stamps [s], strictly increasing.
    rate : array_like
        Measured rate [rad/s], same length.
    move_start : float
        Move start [s]; the bias is the mean rate in ``[move_start - rest_window, move_start)``.
    rest_window : float
        [s], > 0.
    nominal_period : float, optional
        [s]; default the median sample interval.
    gap_factor, on_gap
        As in :class:`GyroIntegrator`.

    Returns
    -------
    GyroTheta

    Raises
    ------
    InputError
        Empty or mismatched arrays, non-increasing or non-finite stamps, bad parameters.
    """
    t, rate = check_series(t, rate, drop_nan=False)
    if not np.all(np.isfinite(rate)):
        raise InputError("rate", "non-finite values", "finite (drop bad samples first)")
    if nominal_period is None:
        nominal_period = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    g = GyroIntegrator(rest_window, nominal_period, gap_factor, on_gap)
    theta = np.empty(t.size)
    started = False
    for k, (s, r) in enumerate(zip(t.tolist(), rate.tolist())):
        if not started and s >= move_start:
            g.begin_move(move_start)  # nothing after move_start has been fed yet
            started = True
        theta[k] = g.update(s, r)
    if not started:
        g.begin_move(move_start)
    return GyroTheta(theta, rate - g.bias, g.bias, g.bias_samples, tuple(g.gaps))
