"""The player's 1 kHz setpoint loop: absolute deadlines in a thread of its own.

The loop only indexes arrays computed beforehand (a move with its pre-roll, a spliced
stop ramp, or the held position); everything slow happens in the action thread. It keeps
absolute deadlines ``epoch + seq * period`` on the steady clock (no drift), sleeps until
shortly before each deadline and spins the last fraction of a millisecond, as measured in
``shared/notes/ros-jazzy-from-pypi.md``. It never drops a late sample while it is less than
``max_catch_up`` behind (by default never); beyond that it resynchronises and counts the
skipped ticks as missed (their seq numbers stay unused, so the rig sees the gap).

Nothing is published until a hold position is known (:meth:`SetpointStream.set_hold`):
a player that does not know where the carriage is never commands it.

On a simulated clock (``follow``: a lockstep rig's ``/clock``) the stream follows the
simulation: its time line starts a window ahead of the clock, a tick goes out only while
its stamp is at most ``follow`` seconds ahead of the clock (a slow simulation slows the
stream down, nothing is lost or skipped), and a clock that passed the time line (the rig
ran free while the stream was silent) moves it forward.
"""

import math
import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from zvshape_interfaces.msg import Setpoint, SetpointStats
from zvshape_ros import names
from zvshape_ros.nodes import qos
from zvshape_ros.nodes.player.output import Program, SetpointOutput
from zvshape_ros.nodes.suite_time import CLOCK_STALL

PREROLL, MOVE, STOP = Setpoint.PHASE_PREROLL, Setpoint.PHASE_MOVE, Setpoint.PHASE_STOP
#: A move waits at most this long [s] for a ramp to a retaken hold to end.
RAMP_WAIT = 5.0
#: Following a clock: how often a stream ahead of it looks at it again [s].
FOLLOW_POLL = 0.0002


@dataclass
class MoveProgram(Program):
    """The samples to stream for one move -- ``preroll`` samples of rest at the start
    position, then the trajectory -- and what happened while streaming them (the members
    are described in :class:`~zvshape_ros.nodes.player.output.Program`).

    Indices are into the whole program; ``move_sample = index - preroll``.
    """

    move_id: int
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    preroll: int = 0
    planned: int = 0             # samples of the trajectory as planned (set in __post_init__)
    start_seq: int = -1          # seq of the first trajectory sample, once it is out
    start_stamp_ns: int = 0
    index: int = 0               # next sample to send
    sent: int = 0                # trajectory (and stop ramp) samples published
    late: int = 0
    missed: int = 0
    max_lateness_ns: int = 0
    publish_ns: list = field(default_factory=list)
    done: threading.Event = field(default_factory=threading.Event)
    stop_index: int = -1         # first sample of a spliced stop ramp, -1 if none

    def __post_init__(self):
        self.planned = len(self.position) - self.preroll

    @classmethod
    def with_preroll(cls, move_id, hold, preroll, position, velocity, acceleration):
        """``preroll`` samples held at ``hold`` [m], then the trajectory arrays."""
        rest = np.full(int(preroll), float(hold))
        zeros = np.zeros(int(preroll))
        return cls(move_id, np.concatenate([rest, position]), np.concatenate([zeros, velocity]),
                   np.concatenate([zeros, acceleration]), preroll=int(preroll))


class SetpointStream(SetpointOutput):
    """Publishes one ``Setpoint`` per tick from its own thread, once a hold is known.

    Parameters
    ----------
    publisher : rclpy Publisher of ``zvshape_interfaces/Setpoint``
    rate : float
        Stream rate [Hz].
    late_threshold : float
        A sample published more than this after its deadline counts as late [s].
    max_catch_up : float
        Beyond this lateness the loop skips ahead and counts missed ticks [s].
    spin_margin : float
        The loop sleeps until this long before a deadline, then spins [s].
    priority : int
        SCHED_FIFO priority of the loop thread, 0 = normal scheduling.
    clock_ns : callable
        The node's clock [ns]: the stamps' epoch.
    follow : float, optional
        Follow ``clock_ns`` (a simulation's clock), at most this far ahead of it [s];
        None: pace by the steady clock only.
    max_velocity, max_acceleration : float, optional
        The axis' limits [m/s], [m/s^2]: a new hold is reached by a ramp within them
        (:func:`retake_ramp`), and no setpoint goes out further than ``max_velocity`` /
        ``rate`` from the one before, whatever the program says (it is clamped and
        counted in :attr:`clamped`). None: no limit.
    """

    def __init__(self, publisher, rate=1000.0, late_threshold=0.5e-3, max_catch_up=10.0,
                 spin_margin=0.25e-3, priority=0, logger=None, clock_ns=time.time_ns,
                 follow=None, max_velocity=None, max_acceleration=None):
        self._pub = publisher
        self._clock_ns = clock_ns
        self._window_ns = None if follow is None else int(round(follow * 1e9))
        self._clock_seen = (0, time.monotonic())   # the clock's newest value, and since when
        self._priority = int(priority)
        self._logger = logger
        self.period_ns = int(round(1e9 / rate))
        self.rate = rate
        self.late_threshold = late_threshold
        self.max_catch_up = max_catch_up
        self._margin_ns = int(spin_margin * 1e9)
        self._lock = threading.Lock()
        self._program = None
        self._hold = None            # (position, velocity, acceleration) or None: silent
        self._vmax, self._amax = max_velocity, max_acceleration
        self._step = max_step(max_velocity, rate) if max_velocity else None
        self._ramp = None            # positions of a ramp to a new hold, streamed first
        self._ramp_done = threading.Event()
        self._ramp_done.set()
        self.clamped = 0             # setpoints clamped to the axis' speed limit
        self._last_position = None   # the position of the setpoint sent last
        self._line_first = self._line_last = None   # stamps of the present time line
        self._stop = threading.Event()
        self.seq = 0
        self.lateness_ns = 0         # how late the newest tick went out [ns]
        self.epoch_wall_ns = 0
        self._thread = threading.Thread(target=self._run, name="setpoint-stream", daemon=True)

    @classmethod
    def for_player(cls, node, params, sim_time):
        """The player's stream thread; on ``use_sim_time`` (a lockstep rig's clock) it
        follows the simulation."""
        p = params
        return cls(node.create_publisher(Setpoint, names.SETPOINT_TOPIC, qos.STREAM_QOS),
                   p["rate"], p["late_threshold"], p["max_catch_up"],
                   priority=p["realtime_priority"], logger=node.get_logger(),
                   clock_ns=lambda: node.get_clock().now().nanoseconds,
                   follow=p["lockstep_window"] if sim_time else None,
                   max_velocity=p["max_velocity"], max_acceleration=p["max_acceleration"])

    # --- control, from other threads ---
    def start(self):
        self._thread.start()

    def close(self):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def sent_stamps(self):
        """``(first, last)`` stamps [ns] of the present time line (since the start or the
        newest move forward past a clock), ``(None, None)`` before the first tick."""
        with self._lock:
            return self._line_first, self._line_last

    def on_time_line(self, stamp_ns):
        """True if ``stamp_ns`` lies within the stamps sent on the present time line
        (:meth:`sent_stamps`): following a clock, a rig running free steps on the same
        grid, so the grid alone does not tell."""
        first, last = self.sent_stamps()
        return bool(self.epoch_wall_ns) and first is not None and first <= stamp_ns <= last

    def stop_following(self):
        """From now on pace by the steady clock only (a shutdown: the stop ramp must go
        out whatever the simulation's pace)."""
        self._window_ns = None

    def subscription_count(self):
        """Subscriptions matched by the setpoint publisher."""
        return self._pub.get_subscription_count()

    @property
    def hold_position(self):
        """The held position [m], or None before one is known."""
        with self._lock:
            return None if self._hold is None else self._hold[0]

    def set_hold(self, position):
        """Hold ``position`` [m] between moves (from the next tick). Refused while a move
        streams: returns False then."""
        with self._lock:
            if self._program is not None:
                return False
            old = None if self._hold is None else self._hold[0]
            if self._ramp is not None:
                old = float(self._ramp[-1])   # a ramp under way ends where it was going
            self._hold = (float(position), 0.0, 0.0)
            if old is not None and self._vmax and self._amax \
                    and abs(position - old) * self.rate > self._vmax:
                # never a step: the new hold is reached by a ramp within the limits
                start = old if self._ramp is None else self._last_position
                self._ramp = retake_ramp(start, float(position), self._vmax, self._amax,
                                         self.rate)
                self._ramp_done.clear()
            return True

    @property
    def busy(self):
        with self._lock:
            return self._program is not None

    def play(self, program):
        """Stream ``program`` from the next tick on; returns it (wait on ``program.done``)."""
        # a ramp to a retaken hold (a fraction of a second) ends first
        self._ramp_done.wait(RAMP_WAIT)
        with self._lock:
            if self._hold is None:
                raise RuntimeError("no hold position yet: the stream has not started")
            if self._program is not None:
                raise RuntimeError(f"move {self._program.move_id} is still streaming")
            if self._ramp is not None:
                raise RuntimeError("the stream is still ramping to its new hold")
            self._program = program
        return program

    def replace(self, program, at, stop):
        """From program sample ``at`` on, stream the ``stop`` arrays (a ramp to rest).

        ``stop`` must start from the program's state at sample ``at``. Returns False (and
        changes nothing) if the loop has already passed ``at`` or the program is over.
        """
        with self._lock:
            if self._program is not program or program.index > at:
                return False
            splice(program, at, stop)
            return True

    # --- the loop ---
    def _set_priority(self):
        """SCHED_FIFO for this thread (Linux: pid 0 is the calling thread); needs privileges."""
        if self._priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._priority))
        except (PermissionError, OSError) as err:
            if self._logger is not None:
                self._logger.warning(f"realtime_priority {self._priority} not granted ({err}); "
                                     "streaming with normal scheduling")

    def _limited(self, p):
        """``p`` [m], or the nearest position within ``max_velocity`` / ``rate`` of the
        setpoint before (under the lock)."""
        last = self._last_position
        if self._step and last is not None:
            q, clamped = clamp_step(p, last, self._step)
            if clamped:
                if not self.clamped and self._logger is not None:
                    self._logger.error(f"setpoint {p:.5f} m is {abs(p - last) * 1e3:.2f} mm from "
                                       f"the one before: clamped to max_velocity "
                                       f"{self._vmax:g} m/s")
                self.clamped += 1
            p = q
        self._last_position = p
        return p

    def _follow(self, seq, window):
        """Following a clock: ``(seq, skipped, waited)`` for the next tick, once its stamp
        is at most the window ahead of the clock; ``seq`` is None once the loop stops.

        The time line starts a window ahead of the clock, on the period's grid; a clock
        that passed it moves it ``skipped`` ticks forward (the seq numbers stay unused). A
        clock that has stood still for :data:`~zvshape_ros.nodes.suite_time.CLOCK_STALL`
        (the simulation is gone) is not waited for: the stream goes on at the steady
        clock's pace, so a stop ramp still reaches its end."""
        period = self.period_ns
        waited = False
        while not self._stop.is_set():
            clock = self._clock_ns()
            if clock != self._clock_seen[0]:
                self._clock_seen = (clock, time.monotonic())
            if clock > 0:        # 0: no /clock yet
                if not self.epoch_wall_ns:
                    self.epoch_wall_ns = -(-(clock + window) // period) * period - seq * period
                stamp = self.epoch_wall_ns + seq * period
                if stamp < clock:
                    skipped = -(-(clock + window - stamp) // period)
                    return seq + skipped, skipped, waited
                if stamp <= clock + window or \
                        time.monotonic() - self._clock_seen[1] > CLOCK_STALL:
                    return seq, 0, waited
            waited = True
            time.sleep(FOLLOW_POLL)
        return None, 0, waited

    def _run(self):
        self._set_priority()
        msg = Setpoint()
        period = self.period_ns
        t0 = time.perf_counter_ns()
        if self._window_ns is None:
            self.epoch_wall_ns = self._clock_ns() - (time.perf_counter_ns() - t0)
        seq = 0
        while not self._stop.is_set():
            window = self._window_ns        # None once stop_following() was called
            following, skipped = window is not None, 0
            deadline = t0 + seq * period
            now = time.perf_counter_ns()
            if deadline - now > self._margin_ns:
                time.sleep((deadline - now - self._margin_ns) * 1e-9)
            while time.perf_counter_ns() < deadline:
                pass
            now = time.perf_counter_ns()
            lateness = now - deadline
            if following:
                with self._lock:
                    silent = self._program is None and self._hold is None
                if silent:       # nothing to say yet: the time line starts with the hold
                    t0 = now - seq * period + period
                    continue
                seq, skipped, waited = self._follow(seq, window)
                if seq is None:
                    break
                if waited or skipped or lateness > window:
                    # the simulation sets the pace: no lateness, no burst to catch up
                    now = time.perf_counter_ns()
                    t0, lateness = now - seq * period, 0
            with self._lock:
                prog = self._program
                if following:
                    if skipped and prog is not None and prog.index > prog.preroll:
                        # the clock ran past a move being streamed: it has a gap in time
                        prog.missed += skipped
                elif lateness > int(self.max_catch_up * 1e9):
                    skipped = lateness // period
                    seq += skipped
                    if prog is not None:
                        skip = min(skipped, prog.length - prog.index - 1)
                        if skip > 0:
                            moving = max(0, prog.index + skip - max(prog.index, prog.preroll))
                            prog.index += skip
                            prog.missed += moving
                    deadline = t0 + seq * period
                    lateness = now - deadline
                if prog is None:
                    if self._hold is None:
                        seq += 1
                        continue
                    p, v, a = self._hold
                    if self._ramp is not None:
                        p, self._ramp = float(self._ramp[0]), self._ramp[1:]
                        v = (p - self._last_position) * self.rate
                        if not len(self._ramp):
                            self._ramp = None
                            self._ramp_done.set()
                    move_id, sample, phase, last = 0, 0, Setpoint.PHASE_HOLD, False
                else:
                    k = prog.index
                    if k >= prog.preroll and prog.start_seq < 0:
                        # the trajectory's sample 0 (skipped ticks keep their seq numbers)
                        prog.start_seq = seq - (k - prog.preroll)
                        prog.start_stamp_ns = self.epoch_wall_ns + prog.start_seq * period
                    p = float(prog.position[k])
                    v = float(prog.velocity[k])
                    a = float(prog.acceleration[k])
                    phase = (PREROLL if k < prog.preroll else
                             STOP if 0 <= prog.stop_index <= k else MOVE)
                    move_id, sample, last = prog.move_id, max(k - prog.preroll, 0), k == prog.length - 1
                p = self._limited(p)
                stamp = self.epoch_wall_ns + seq * period
                if self._line_first is None or skipped:
                    self._line_first = stamp
                self._line_last = stamp
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.seq = seq
            msg.move_id = move_id
            msg.move_sample = sample
            msg.phase = phase
            msg.position, msg.velocity, msg.acceleration = p, v, a
            msg.last = last
            self.lateness_ns = lateness
            self._pub.publish(msg)
            seq += 1
            self.seq = seq
            if prog is not None:
                sent_ns = time.perf_counter_ns()
                with self._lock:
                    if phase != PREROLL:
                        prog.sent += 1
                        prog.publish_ns.append(sent_ns)
                        if lateness > int(self.late_threshold * 1e9):
                            prog.late += 1
                        prog.max_lateness_ns = max(prog.max_lateness_ns, lateness)
                    prog.index += 1
                    if prog.index >= prog.length:
                        self._hold = (p, 0.0, 0.0)
                        self._program = None
                        prog.done.set()


def max_step(max_velocity, rate):
    """The furthest [m] a setpoint may be from the one before within ``max_velocity``
    [m/s] at ``rate`` [Hz] (and 1e-9 of it more, for rounding)."""
    return max_velocity / rate * (1.0 + 1e-9)


def clamp_step(position, last, step):
    """``(position, False)`` [m], or, if it is further than ``step`` from ``last``, the
    nearest position that is not and True: the one clamp of every output.

    >>> clamp_step(0.5, 0.0, 0.1), clamp_step(-0.5, 0.0, 0.1), clamp_step(0.05, 0.0, 0.1)
    ((0.1, True), (-0.1, True), (0.05, False))
    """
    if abs(position - last) > step:
        return (last + step if position > last else last - step), True
    return position, False


def retake_ramp(start, end, max_velocity, max_acceleration, rate):
    """Positions from ``start`` to ``end`` [m], one per tick after ``start``: a cycloid
    (velocity a versine, acceleration a full sine) as short as the limits allow.

    Examples
    --------
    >>> r = retake_ramp(0.0, 0.1, 1.5, 20.0, 1000.0)
    >>> len(r), float(r[-1]), bool(np.max(np.abs(np.diff(r))) * 1000 <= 1.5)
    (178, 0.1, True)
    """
    d = end - start
    duration = max(2.0 * abs(d) / max_velocity, math.sqrt(2.0 * math.pi * abs(d) / max_acceleration))
    n = max(1, int(math.ceil(duration * rate)))
    tau = np.arange(1, n + 1) / n
    ramp = start + d * (tau - np.sin(2.0 * math.pi * tau) / (2.0 * math.pi))
    ramp[-1] = end
    return ramp


class StopRamp:
    """The stop ramp a move is brought to rest with (cancel, lost rig, shutdown): a
    ZV-shaped versine deceleration for every mode, as short as zero vibration allows
    (1/(2 f_d) per mode plus 0.2 s of versine, or ``stop_time`` [s]), smooth in velocity,
    no swing after it. Designed once from 1 m/s; a stop from v is v times it (the design
    is linear in the velocity change).

    Examples
    --------
    >>> from zvshape_ros.shaping import Mode
    >>> ramp = StopRamp([Mode.from_damped(1.42, 0.15)], 0.0, 1000.0)
    >>> p, v, a = ramp.from_state(0.1, 0.2)
    >>> float(v[0]), abs(float(v[-1])) < 1e-12, bool(p[-1] > 0.1)
    (0.2, True, True)
    """

    def __init__(self, modes, stop_time, rate):
        from zvshape_ros import shaping

        duration = stop_time or 0.2 + sum(0.5 / m.fd for m in modes)
        duration = math.ceil(duration * rate) / rate
        self.unit = shaping.design_move("zv", unshaped="versine", use="acceleration",
                                        modes=modes, velocity_change=-1.0, duration=duration,
                                        rate=rate)

    def from_state(self, position, velocity):
        """(position, velocity, acceleration) arrays from that state [m], [m/s] to rest."""
        p, v, u = float(position), float(velocity), self.unit
        if abs(v) < 1e-9:
            return np.array([p]), np.array([0.0]), np.array([0.0])
        return p + v * (u.t + u.position), v * (1.0 + u.velocity), v * u.acceleration


def spliced(arrays, at, stop):
    """``(position, velocity, acceleration)``: the ``arrays`` before sample ``at``, then
    the three ``stop`` arrays."""
    return tuple(np.concatenate([old[:at], new]) for old, new in zip(arrays, stop))


def splice(program, at, stop):
    """Samples ``at`` and after of ``program``'s arrays replaced by the ``stop`` arrays."""
    program.position, program.velocity, program.acceleration = spliced(
        (program.position, program.velocity, program.acceleration), at, stop)
    program.stop_index = at


def program_stats(prog, period_ns):
    """``SetpointStats`` of a finished (or stopped) program: its trajectory samples only."""
    stats = SetpointStats()
    stats.planned = prog.planned
    stats.sent = prog.sent
    stats.late = prog.late
    stats.missed = prog.missed
    if len(prog.publish_ns) > 1:
        periods = np.diff(np.asarray(prog.publish_ns, dtype=np.int64)) * 1e-9
        stats.mean_period = float(np.mean(periods))
        stats.p99_period_error = float(np.percentile(np.abs(periods - period_ns * 1e-9), 99))
    stats.max_lateness = prog.max_lateness_ns * 1e-9
    return stats
