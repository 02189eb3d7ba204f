"""The time every wait, timeout and age of the suite counts on (:class:`SuiteTime`).

On a lockstep rig the simulation owns the clock (``/clock``, ``use_sim_time``): a busy
machine slows it down, and every deadline counted on it stretches with it instead of
tripping. A clock that does not move at all is another matter -- the simulation is not
there yet, or it died -- and a wait for it must still end: after :data:`CLOCK_STALL` of
wall time without the clock moving, the wall clock counts on (and the stream stops
waiting for it, :class:`~zvshape_ros.nodes.player.stream.SetpointStream`).

No rclpy import: a node hands in its clock (``node.get_clock()``).

Examples
--------
>>> class Clock:                       # a stand-in with the two members used
...     ros_time_is_active, ns = True, 0
...     def now(self):
...         return self
...     @property
...     def nanoseconds(self):
...         return self.ns
>>> clock, wall = Clock(), [100.0]
>>> st = SuiteTime(clock, stall=2.0, wall=lambda: wall[0])
>>> clock.ns = 5_000_000_000; t0 = st.now()
>>> clock.ns += 250_000_000; wall[0] += 1.0      # the simulation at a quarter of real time
>>> st.now() - t0
0.25
>>> wall[0] += 3.0                               # the clock stopped: 1 s beyond the stall
>>> st.now() - t0
1.25
>>> clock.ns += 60_000_000_000; wall[0] += 1.0   # a restarted rig's clock, far ahead
>>> round(st.now() - t0, 9)                      # counted as the wall's 1 s (+ slack)
2.35
>>> clock.ns = 0; st = SuiteTime(clock, stall=2.0, wall=lambda: wall[0]); t0 = st.now()
>>> clock.ns = 1_800_000_000_000_000_000; wall[0] += 0.5   # the first /clock: no step
>>> st.now() - t0
0.0
"""

import threading
import time

#: A simulated clock that has not moved for this long [s, wall] has stopped: the wall
#: clock counts from then on. Long enough that a starved simulation (3 suites on 2 cores)
#: or a rig whose writers Fast DDS holds up for a reader that died (seen: 1-3 s) is not
#: taken for a stopped one; a lost lockstep rig is seen this much later.
CLOCK_STALL = 5.0
#: A simulated clock counts no faster than the wall clock plus this [s] per look at it.
JUMP_SLACK = 0.1


class SuiteTime:
    """Seconds for deadlines and ages: the steady clock, or the node's simulated time.

    Parameters
    ----------
    clock : rclpy.clock.Clock
        The node's clock (``node.get_clock()``); while its ROS time is active
        (``use_sim_time`` and a ``/clock``), that time counts, else the steady clock.
    stall : float
        See :data:`CLOCK_STALL` [s].
    wall : callable
        The steady clock [s] (for tests).
    """

    def __init__(self, clock, stall=CLOCK_STALL, wall=time.monotonic):
        self._clock, self.stall, self._wall_now = clock, float(stall), wall
        self._lock = threading.Lock()
        self._c = None                # the clock's newest time [s]
        self._wall = 0.0              # wall time it was first seen
        self._base = 0.0              # suite time then
        self._out = 0.0               # the latest time handed out (never goes back)
        self._looked = 0.0            # wall time of the latest look at the clock

    @property
    def simulated(self):
        """True while the node runs on a simulated clock (use_sim_time)."""
        return bool(getattr(self._clock, "ros_time_is_active", False))

    def now(self):
        """Seconds on the suite's time line (an arbitrary origin; never goes back)."""
        wall = self._wall_now()
        if not self.simulated:
            return wall
        c = self._clock.now().nanoseconds * 1e-9
        with self._lock:
            looked, self._looked = self._looked, wall
            if self._c is None or (self._c <= 0.0 < c):
                # the first time (0 until the first /clock: a start, not a step forward)
                if self._c is None:
                    self._base = self._out = max(self._out, wall)
                self._c, self._wall = c, wall
            elif c > self._c:
                # never faster than the wall clock (plus a little): a clock that jumps
                # ahead (a restarted rig starts at the wall time) is a new origin, not
                # seconds gone by for every age and deadline
                step = min(c - self._c, wall - looked + JUMP_SLACK)
                self._base = max(self._out, self._base) + step
                self._c, self._wall = c, wall
                self._out = self._base
            else:
                if c < self._c:     # the clock went back (a replay restarted): follow it
                    self._c = c
                extra = max(0.0, wall - self._wall - self.stall)
                self._out = max(self._out, self._base + extra)
            return self._out

    def deadline(self, timeout):
        """A :class:`Deadline` ``timeout`` seconds from now on this time line."""
        return Deadline(self, timeout)


class Deadline:
    """``timeout`` seconds of :class:`SuiteTime` from its creation."""

    def __init__(self, suite_time, timeout):
        self._st = suite_time
        self.end = suite_time.now() + float(timeout)

    def remaining(self):
        return self.end - self._st.now()

    def passed(self):
        return self.remaining() <= 0.0


class WallTime:
    """The steady clock as a time line (:meth:`now`, :meth:`deadline`), for what waits on
    wall time: a client, a test, a start-up."""

    def now(self):
        return time.monotonic()

    def deadline(self, timeout):
        return Deadline(self, timeout)


WALL = WallTime()


def wait_until(done, timeout, step, give_up=None, on=WALL):
    """The one blocking wait: call ``step()`` (sleep a little, or spin an executor once)
    until ``done()`` is true, ``timeout`` [s on the time line ``on``] passes or
    ``give_up()`` is true; return ``done()``'s last value.

    A node's own work never blocks on this (the player's move is a state machine); what
    must block does: a client waiting for an answer, a test, a node's start-up, the
    recorder's STOP while the writer catches up.

    >>> calls = []
    >>> wait_until(lambda: len(calls) >= 3, 1.0, lambda: calls.append(1))
    True
    >>> wait_until(lambda: False, 0.01, lambda: time.sleep(0.001))
    False
    >>> wait_until(lambda: 0, 10.0, lambda: None, give_up=lambda: True)
    0
    """
    deadline = on.deadline(timeout)
    while True:
        value = done()
        if value or deadline.passed() or (give_up is not None and give_up()):
            return value
        step()
