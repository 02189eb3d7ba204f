"""The rig's end of the setpoint link (numpy only): a hold by sequence number with a fixed
latency, a watchdog on the stream and the shaped stop the rig makes on its own.

A rig that ticks on its own clock and sits on another host than the player cannot compare
the setpoints' stamps with its own clock: the two hosts' clocks differ (by milliseconds
with NTP, by anything without). :class:`SeqHold` therefore never looks at its clock
through the stamps: setpoint ``seq`` is applied by tick ``seq + offset``, where
``offset`` is set from the arrival times (the earliest a setpoint came, relative to its
sequence number, plus the latency budget ``delay``), and every output is stamped on the
player's time line (the stamp of the setpoint due at that tick, plus one period), as the
lockstep rig does. A clock offset between the hosts changes nothing; a rate difference
(clock drift, a few ppm) is followed between moves, a tick at a time.

:class:`LinkWatchdog` notices a stream that stopped in the middle of a move (the link went
down, the player died) and :func:`shaped_stop` gives the trajectory with which the rig
brings the carriage to rest itself: from the carriage's state (position, velocity,
acceleration), the acceleration blended to zero over ``blend`` seconds and a versine
deceleration convolved with an impulse shaper, so that the stop itself leaves no swing (for
the linear pendulum) and its jerk is bounded -- never the dead stop that holding the last
setpoint would command. The shaper's impulses are the caller's: the node glue gives the
positive ZV shaper of every mode of the rig, from :mod:`zvshape_ros.shaping` (this floor
does not import that one).
"""

from __future__ import annotations

import collections
import math

import numpy as np

from zvshape_ros.errors import InputError

PHASE_HOLD = 0   # as Setpoint.PHASE_*: between moves
PHASE_PREROLL = 1
#: Between moves the hold's time line follows the arrivals one tick per this many ticks.
RETIME_EVERY = 100


class SeqHold:
    """Setpoints applied by sequence number, ``offset`` ticks after their number.

    Parameters
    ----------
    delay_ticks : int
        Latency budget [ticks] on top of the earliest arrival seen: jitter below it does not
        change which tick applies a setpoint.
    period_ns : int
        Tick period [ns] (that of the player's stream).
    window : int
        The earliest arrival is taken over the last ``window`` to ``2 window`` setpoints.

    Examples
    --------
    >>> hold = SeqHold(delay_ticks=2, period_ns=1_000_000)
    >>> hold.push(10, 10_000_000, "a", arrival_tick=105.3)   # seq 10 came at tick 105.3
    >>> hold.offset                                          # ceil(95.3) + 2
    98
    >>> hold.take(107), hold.take(108)
    (None, 'a')
    >>> hold.stamp_at(108)                                   # the stamp of seq 10
    10000000
    """

    def __init__(self, delay_ticks, period_ns, window=1000):
        if not delay_ticks >= 0:
            raise InputError("realtime_delay", delay_ticks, ">= 0")
        self.delay = int(delay_ticks)
        self.period_ns = int(period_ns)
        self.window = int(window)
        self.offset = None           # tick = seq + offset
        self.applied = self.held = self.dropped = 0
        self._queue = collections.deque()
        self._ref = None             # (seq, stamp_ns) of the stream's time line
        self._last_seq = None
        self._lag_now = math.inf     # earliest (arrival - seq) of this block and the last one
        self._lag_prev = math.inf
        self._block = 0

    def __len__(self):
        return len(self._queue)

    @property
    def lag(self):
        """The earliest arrival seen lately, as ``arrival_tick - seq`` [ticks]."""
        return min(self._lag_now, self._lag_prev)

    def target(self):
        """The offset the recent arrivals ask for."""
        return math.ceil(self.lag - 1e-9) + self.delay

    def push(self, seq, stamp_ns, item, arrival_tick):
        """Queue setpoint ``seq`` (stamped ``stamp_ns``) that arrived at ``arrival_tick``
        (fractional ticks of the rig's clock). Setpoints of one writer come in order; a
        number that goes back more than one is a new stream (a restarted player)."""
        seq = int(seq)
        if self._last_seq is not None and seq <= self._last_seq:
            if self._last_seq - seq <= 1:
                return                          # a duplicate
            self._queue.clear()
            self.offset = None
        lag = float(arrival_tick) - seq
        if self.offset is None:
            self._lag_now, self._lag_prev, self._block = lag, math.inf, 0
            self.offset = self.target()
        self._lag_now = min(self._lag_now, lag)
        self._block += 1
        if self._block >= self.window:
            self._lag_prev, self._lag_now, self._block = self._lag_now, math.inf, 0
        self._ref = (seq, int(stamp_ns))
        self._last_seq = seq
        self._queue.append((seq, item))

    def idle(self):
        """True if every setpoint queued is a hold between moves (item[2] is its phase)."""
        return all(item[2] == PHASE_HOLD for _, item in self._queue)

    def retime(self):
        """Between moves only: move ``offset`` one tick towards what the arrivals ask for.

        Returns +1 (the next tick repeats a time: publish nothing for it), -1 (one setpoint
        is skipped) or 0."""
        if self.offset is None:
            return 0
        want = self.target()
        step = (want > self.offset) - (want < self.offset)
        self.offset += step
        return step

    def take(self, tick):
        """The item due at ``tick``, or None (none arrived in time: hold the previous one)."""
        if self.offset is None:
            return None
        due = int(tick) - self.offset
        queue = self._queue
        while queue and queue[0][0] < due:
            queue.popleft()
            self.dropped += 1
        if queue and queue[0][0] == due:
            self.applied += 1
            return queue.popleft()[1]
        if self.applied:
            self.held += 1
        return None

    def stamp_at(self, tick):
        """Stamp [ns] of the setpoint due at ``tick`` (arrived or not), or None before any."""
        if self._ref is None:
            return None
        seq, stamp = self._ref
        return stamp + (int(tick) - self.offset - seq) * self.period_ns


class LinkWatchdog:
    """Trips when the setpoints stop in the middle of a move for more than ``timeout_ticks``.

    Call :meth:`tick` once per rig tick with what the tick applied: ``(move_id, phase,
    last)`` of the setpoint, or None for a tick that held. A move is running from its first
    pre-roll setpoint until its ``last`` one. After a trip, :meth:`accepts` refuses every
    setpoint until one of another move's pre-roll comes (the stream is back and a new move
    starts).

    Examples
    --------
    >>> dog = LinkWatchdog(timeout_ticks=3)
    >>> [dog.tick((7, 2, False)), dog.tick(None), dog.tick(None), dog.tick(None), dog.tick(None)]
    [False, False, False, False, True]
    >>> dog.stopped_move, dog.accepts(7, 2), dog.accepts(8, 1)
    (7, False, True)
    """

    def __init__(self, timeout_ticks):
        if not timeout_ticks >= 1:
            raise InputError("link_timeout", timeout_ticks, ">= 1 tick")
        self.timeout = int(timeout_ticks)
        self.moving = 0              # id of the move running, 0 between moves
        self.silent = 0              # ticks held in a row during a move
        self.stopped_move = 0        # the move the watchdog stopped, until a new one starts
        self.trips = 0

    def tick(self, applied):
        """Count one tick; True when the stream has just been silent for too long."""
        if applied is not None:
            move_id, phase, last = applied
            self.silent = 0
            self.moving = move_id if (phase != PHASE_HOLD and not last) else 0
            return False
        if not self.moving:
            return False
        self.silent += 1
        if self.silent > self.timeout:
            self.stopped_move, self.moving, self.silent = self.moving, 0, 0
            self.trips += 1
            return True
        return False

    def accepts(self, move_id, phase):
        """Whether a setpoint may be applied (after a trip: only a new move's)."""
        if not self.stopped_move:
            return True
        if phase == PHASE_PREROLL and move_id != self.stopped_move:
            self.stopped_move = 0
            return True
        return False


def check_shaper(shaper):
    """``(times, amplitudes)`` of an impulse shaper as float arrays, checked: as many of each,
    at least one, finite, times from 0 on and increasing, amplitudes summing to 1 (so the
    shaped pulse keeps its area: the stop removes exactly the velocity it must).

    Raises
    ------
    InputError
        Naming what is wrong.

    Examples
    --------
    >>> times, amps = check_shaper(([0.0, 0.35], [0.55, 0.45]))
    >>> times.tolist(), amps.tolist()
    ([0.0, 0.35], [0.55, 0.45])
    >>> check_shaper(([0.0, 0.35], [0.5, 0.4]))
    Traceback (most recent call last):
    ...
    zvshape_ros.errors.InputError: shaper = [0.5, 0.4]: must be amplitudes summing to 1
    """
    try:
        times, amps = (np.asarray(x, dtype=float).ravel() for x in shaper)
    except (TypeError, ValueError):
        raise InputError("shaper", shaper, "(times, amplitudes) of an impulse shaper") from None
    if not (times.size == amps.size >= 1 and np.all(np.isfinite(times))
            and np.all(np.isfinite(amps))):
        raise InputError("shaper", shaper, "as many finite times as amplitudes, at least one")
    if times[0] != 0.0 or np.any(np.diff(times) < 0.0):
        raise InputError("shaper", times.tolist(), "times from 0 s on, increasing")
    if abs(math.fsum(amps) - 1.0) > 1e-9:
        raise InputError("shaper", amps.tolist(), "amplitudes summing to 1")
    return times, amps


def _versine_integrals(t, width):
    """Unit-area versine pulse of ``width`` from t = 0: (pulse, integral, double integral)."""
    t = np.asarray(t, dtype=float)
    inside = (t > 0) & (t < width)
    w = 2.0 * math.pi / width
    q0 = np.where(inside, (1.0 - np.cos(w * t)) / width, 0.0)
    tc = np.clip(t, 0.0, width)
    q1 = tc / width - np.sin(w * tc) / (2.0 * math.pi)
    q2 = tc * tc / (2.0 * width) + (np.cos(w * tc) - 1.0) / (w * w * width)
    q2 = q2 + np.maximum(t - width, 0.0)   # after the pulse: integral 1
    return q0, q1, q2


def _blend_integrals(t, width):
    """Half-cosine fade from 1 to 0 over ``width``: (value, integral, double integral)."""
    t = np.asarray(t, dtype=float)
    w = math.pi / width
    tc = np.clip(t, 0.0, width)
    b0 = np.where(t < width, 0.5 * (1.0 + np.cos(w * tc)), 0.0)
    b1 = 0.5 * tc + np.sin(w * tc) / (2.0 * w)
    b2 = 0.25 * tc * tc + (1.0 - np.cos(w * tc)) / (2.0 * w * w)
    b2 = b2 + 0.5 * width * np.maximum(t - width, 0.0)
    return b0, b1, b2


def shaped_stop(position, velocity, acceleration, shaper, rate, ramp=0.2, blend=0.1):
    """A trajectory to rest from a moving state, shaped, with bounded jerk.

    The acceleration fades from ``acceleration`` to 0 over ``blend`` seconds (half cosine)
    while a versine deceleration pulse of width ``ramp``, convolved with ``shaper`` (the ZV
    shaper of every mode of the rig, say), takes the velocity (plus what the fade adds) to
    zero. Position, velocity and acceleration are continuous at the start and the end; the
    jerk never exceeds ``|a0| pi / (2 blend) + |dv| 2 pi / ramp^2`` (positive amplitudes).

    Parameters
    ----------
    position, velocity, acceleration : float
        State at the start [m], [m/s], [m/s^2].
    shaper : (array_like, array_like)
        Times [s] and amplitudes of the impulse shaper (:func:`check_shaper`).
    rate : float
        Sample rate [Hz]; sample k is at time (k + 1) / rate after the start.
    ramp, blend : float
        Widths of the deceleration pulse and of the acceleration fade [s].

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        ``(position, velocity, acceleration)`` per tick; the last row is at rest.

    Examples
    --------
    >>> k = math.exp(-0.15 * math.pi / math.sqrt(1 - 0.15 ** 2))   # ZV of 1.42 Hz, zeta 0.15
    >>> stop = shaped_stop(0.1, 0.2, 0.0, ([0.0, 0.5 / 1.42], [1 / (1 + k), k / (1 + k)]),
    ...                    rate=1000.0)
    >>> len(stop), float(stop[-1, 1]), round(float(stop[-1, 0]), 4)
    (553, 0.0, 0.147)
    """
    for name, value in (("position", position), ("velocity", velocity),
                        ("acceleration", acceleration)):
        if not math.isfinite(value):
            raise InputError(name, value, "finite")
    if not (rate > 0 and ramp > 0 and blend > 0):
        raise InputError("rate/ramp/blend", (rate, ramp, blend), "> 0")
    times, amps = check_shaper(shaper)
    end = max(times[-1] + ramp, blend)
    n = int(math.ceil(end * rate - 1e-9))
    t = np.arange(1, n + 1) / rate
    b0, b1, b2 = _blend_integrals(t, blend)
    dv = velocity + acceleration * 0.5 * blend            # what the decelerating pulse removes
    acc = acceleration * b0
    vel = velocity + acceleration * b1
    pos = position + velocity * t + acceleration * b2
    for tj, aj in zip(times, amps):                       # the pulse convolved with the shaper
        q0, q1, q2 = _versine_integrals(t - tj, ramp)
        acc = acc - dv * aj * q0
        vel = vel - dv * aj * q1
        pos = pos - dv * aj * q2
    vel[-1], acc[-1] = 0.0, 0.0                           # at rest (to rounding already)
    return np.column_stack([pos, vel, acc])


class RealtimeLink:
    """What a realtime rig applies at each tick: the stream held by sequence number
    (:class:`SeqHold`), watched by :class:`LinkWatchdog`, replaced by the rig's own
    :func:`shaped_stop` once the watchdog trips.

    Parameters
    ----------
    delay_ticks, period_ns : int
        As :class:`SeqHold`.
    timeout_ticks : int
        As :class:`LinkWatchdog`.
    shaper : (array_like, array_like)
        The impulse shaper of the stop (:func:`shaped_stop`).
    rate : float
        Tick rate [Hz].
    """

    def __init__(self, delay_ticks, period_ns, timeout_ticks, shaper, rate):
        self.hold = SeqHold(delay_ticks, period_ns)
        self.watchdog = LinkWatchdog(timeout_ticks)
        self.shaper, self.rate = check_shaper(shaper), rate
        self.ignored = 0             # setpoints of a move the watchdog stopped
        self.trip = None             # (move_id, move time [s], state) of the newest trip
        self._stop = None
        self._last = None            # (move_sample, tick) of the newest setpoint applied

    def push(self, seq, stamp_ns, item, arrival_tick):
        """Queue ``item = (setpoint, move_id, phase, last, move_sample)``."""
        self.hold.push(seq, stamp_ns, item, arrival_tick)

    @property
    def stopping(self):
        return self._stop is not None

    def next(self, tick, state, retime=True):
        """What tick ``tick`` applies: ``("setpoint", item)``, ``("stop", row)`` (a row of
        the rig's own stop), ``("extrapolate", row)`` (in a move, the setpoint due has not
        come: the last one carried on), ``("hold", None)``, ``("skip", None)`` (between
        moves, the time line was moved one tick back: publish nothing for this tick) or
        ``("catch-up", item or None)`` (between moves, the time line was moved one tick
        forward: the setpoint it passes over, to be applied and published now, before this
        tick's own, which ``next(tick, state, retime=False)`` then gives; so the outputs
        keep one sample per period of the stream's time line).

        ``state()`` gives the carriage's ``(position, velocity, acceleration)``, the start
        of a stop if the watchdog trips at this tick (then :attr:`trip` is set)."""
        if self._stop is not None:
            row = next(self._stop, None)
            if row is not None:
                if self.hold.take(tick) is not None:   # what comes meanwhile is dropped
                    self.ignored += 1
                return "stop", tuple(row)
            self._stop = None
        if retime and tick % RETIME_EVERY == 0 and not self.watchdog.moving and self.hold.idle():
            step = self.hold.retime()
            if step > 0:
                return "skip", None
            if step < 0:
                passed = self.hold.take(tick - 1)
                if passed is not None and not self.watchdog.accepts(passed[1], passed[2]):
                    self.ignored += 1          # after a trip, as at any tick
                    passed = None
                self.watchdog.tick(None if passed is None else passed[1:4])
                return "catch-up", passed
        item = self.hold.take(tick)
        if item is not None and not self.watchdog.accepts(item[1], item[2]):
            self.ignored += 1
            item = None
        elif item is not None:
            self._last = (item[4], tick, item[0])
        if self.watchdog.tick(None if item is None else item[1:4]):
            sample, at, _ = self._last or (0, tick, None)
            moved = (sample + tick - at) / self.rate
            now = tuple(state())
            self.trip = (self.watchdog.stopped_move, moved, now)
            self._stop = iter(shaped_stop(*now, self.shaper, self.rate))
            return "stop", tuple(next(self._stop))
        if item is not None:
            return "setpoint", item
        if self.watchdog.moving and self._last is not None and self._last[2] is not None:
            # a setpoint missing in the middle of a move: carry on along the last one (at
            # constant acceleration) rather than hold its position, which would be a
            # command to stop dead
            tau = (tick - self._last[1]) / self.rate
            p, v, a = self._last[2]
            return "extrapolate", (p + v * tau + 0.5 * a * tau * tau, v + a * tau, a)
        return "hold", None
