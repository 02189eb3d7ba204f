"""The lockstep rig's time line: the simulation owns the clock, the setpoint stream follows it.

A lockstep rig steps on a time line of its own, a period a step; that line is the suite's
time (the node publishes it on ``/clock`` and every other node runs with
``use_sim_time``). Each step applies the setpoint stamped with the step's time. What
happens at a step when that setpoint is not there (:meth:`LockstepLine.take`):

- the stream is being followed (the step before applied one of its setpoints) and its
  publisher is alive: the rig *waits* for it, so a starved player slows the simulation
  down instead of losing samples. It waits at most ``move_wait`` while a move streams
  (pre-roll, trajectory, stop ramp) and ``hold_wait`` while the player only holds;
- a later setpoint of the followed stream is there: the one due was lost (a gap); the
  step holds the previous setpoint and counts it missing, as a real drive would;
- nothing is followed (no player, a player that stopped streaming or has not started):
  the rig runs free, holding its last setpoint, paced by the wall clock (real-time
  factor 1 at most). A stream that starts ahead of the rig's time is taken up at once:
  the time line jumps forward to its first stamp and follows it from there, so the
  rig's outputs are stamped on the stream's time line whatever clock stamped it.

A setpoint stamped before the step (the rig ran free past it) is dropped and counted
late; the player sees the clock ahead of its stamps and moves its stream's time line
forward (:class:`~zvshape_ros.nodes.player.stream.SetpointStream`). Stamps are matched to the
step to half a period.

No ROS here: the node feeds :meth:`LockstepLine.push` from its subscription and steps
what :meth:`LockstepLine.take` returns in its own thread.

Examples
--------
>>> line = LockstepLine(period_ns=1_000_000, start_ns=5_000_000)
>>> line.push(5_000_000, "a", moving=True)
>>> line.push(7_000_000, "c", moving=True)      # the setpoint for 6 ms is lost
>>> kinds = []
>>> for _ in range(3):
...     kinds.append(line.take(alive=lambda: True)[0])
...     line.advance()
>>> kinds
['setpoint', 'gap', 'setpoint']
>>> line.push(7_000_000, "late", moving=False)  # before the step at 8 ms: dropped
>>> line.take(alive=lambda: False), line.late
(('free', None), 1)
>>> line.advance()
>>> line.push(20_000_000, "new", moving=False)  # a new stream, ahead: taken up
>>> line.take(alive=lambda: True), line.t
(('setpoint', 'new'), 20000000)
"""

import collections
import threading
import time

SETPOINT, GAP, FREE, STOPPED = "setpoint", "gap", "free", "stopped"


class LockstepLine:
    """The grid of steps and the queue of setpoints waiting for their step.

    Parameters
    ----------
    period_ns : int
        Step period [ns].
    start_ns : int
        Time of the first step [ns] (the rig's epoch).
    hold_wait, move_wait : float
        Longest wait [s, wall] for the next setpoint of a followed stream whose last
        setpoint held, or belonged to a move.
    """

    def __init__(self, period_ns, start_ns, hold_wait=0.5, move_wait=10.0):
        self.period_ns = int(period_ns)
        self.t = int(start_ns)         # stamp of the setpoint this step applies [ns]
        self.hold_wait, self.move_wait = float(hold_wait), float(move_wait)
        self.following = False         # the last step applied a setpoint of the stream
        self.late = 0                  # setpoints dropped: stamped before their step
        self.gaps = 0                  # steps of a followed stream without their setpoint
        self._queue = collections.deque()
        self._cv = threading.Condition()
        self._arrival = 0.0            # monotonic time of the newest setpoint
        self._moving = False           # ... and whether it belonged to a move

    def push(self, stamp_ns, item, moving):
        """A setpoint stamped ``stamp_ns`` arrived (any thread)."""
        with self._cv:
            self._queue.append((int(stamp_ns), item))
            self._arrival, self._moving = time.monotonic(), bool(moving)
            self._cv.notify()

    def wake(self):
        """Wake a waiting :meth:`take` (to stop)."""
        with self._cv:
            self._cv.notify_all()

    def advance(self):
        """The step was taken: the next one is a period later."""
        self.t += self.period_ns

    def take(self, alive, on_wait=None, stop=None):
        """What this step does: ``(SETPOINT, item)``, ``(GAP, None)``, ``(FREE, None)``, or
        ``(STOPPED, None)`` once ``stop`` (a threading.Event) is set while waiting.

        ``alive()`` says whether the stream's publisher is still there; ``on_wait()`` is
        called once before the rig starts waiting (the node publishes its clock, so the
        stream, which runs a window ahead of it, can go on).
        """
        half = self.period_ns // 2
        waited = False
        with self._cv:
            while True:
                queue = self._queue
                while queue and queue[0][0] < self.t - half:
                    queue.popleft()
                    self.late += 1
                if queue and queue[0][0] < self.t + half:
                    self.following = True
                    return SETPOINT, queue.popleft()[1]
                if not self.following:
                    if queue:
                        # a stream to take up: the time line jumps forward to its stamp
                        self.t = queue[0][0]
                        self.following = True
                        return SETPOINT, queue.popleft()[1]
                    return FREE, None
                if queue:
                    self.gaps += 1
                    return GAP, None
                limit = self.move_wait if self._moving else self.hold_wait
                if time.monotonic() - self._arrival >= limit or not alive():
                    self.following = False
                    return FREE, None
                if stop is not None and stop.is_set():
                    return STOPPED, None
                if not waited:
                    waited = True
                    if on_wait is not None:
                        self._cv.release()
                        try:
                            on_wait()
                        finally:
                            self._cv.acquire()
                        continue
                self._cv.wait(0.05)
