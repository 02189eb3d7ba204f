"""The player's 1 kHz setpoint loop: absolute deadlines in a thread of its own.

The loop only indexes arrays computed beforehand (a move, a stop ramp, or the held
position); everything slow happens in the action thread. It keeps absolute deadlines
``epoch + seq * period`` on the steady clock (no drift), sleeps until shortly before each
deadline and spins the last fraction of a millisecond, as measured in
``shared/notes/ros-jazzy-from-pypi.md``. It never drops a late sample while it is less than
``max_catch_up`` behind; beyond that it resynchronises and counts the skipped ticks as
missed (their seq numbers stay unused, so the rig sees the gap).
"""

import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from zvshape_interfaces.msg import Setpoint, SetpointStats


@dataclass
class MoveProgram:
    """Arrays to stream for one move, and what happened while streaming them."""

    move_id: int
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    start_seq: int = -1          # set by the loop when the first sample goes out
    start_stamp_ns: int = 0
    index: int = 0               # next sample to send
    sent: int = 0
    late: int = 0
    missed: int = 0
    max_lateness_ns: int = 0
    publish_ns: list = field(default_factory=list)
    done: threading.Event = field(default_factory=threading.Event)
    replaced: bool = False       # a stop ramp took over (cancel / abort)

    @property
    def planned(self):
        return len(self.position)


class SetpointStream:
    """Publishes one ``Setpoint`` per tick from its own thread.

    Parameters
    ----------
    publisher : rclpy Publisher of ``zvshape_interfaces/Setpoint``
    rate : float
        Stream rate [Hz].
    position : float
        Initial held position [m].
    late_threshold : float
        A sample published more than this after its deadline counts as late [s].
    max_catch_up : float
        Beyond this lateness the loop skips ahead and counts missed ticks [s].
    spin_margin : float
        The loop sleeps until this long before a deadline, then spins [s].
    """

    def __init__(self, publisher, rate=1000.0, position=0.0, late_threshold=0.5e-3,
                 max_catch_up=0.05, spin_margin=0.25e-3, priority=0, logger=None):
        self._pub = publisher
        self._priority = int(priority)
        self._logger = logger
        self.period_ns = int(round(1e9 / rate))
        self.rate = rate
        self._late_ns = int(late_threshold * 1e9)
        self._catch_up_ns = int(max_catch_up * 1e9)
        self._margin_ns = int(spin_margin * 1e9)
        self._lock = threading.Lock()
        self._program = None
        self._hold = (float(position), 0.0, 0.0)
        self._stop = threading.Event()
        self.seq = 0
        self.epoch_wall_ns = 0
        self._thread = threading.Thread(target=self._run, name="setpoint-stream", daemon=True)

    # --- control, from other threads ---
    def start(self):
        self._thread.start()

    def close(self):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    @property
    def hold_position(self):
        with self._lock:
            return self._hold[0]

    @property
    def busy(self):
        with self._lock:
            return self._program is not None

    def play(self, program):
        """Stream ``program`` from the next tick on; returns it (wait on ``program.done``)."""
        with self._lock:
            if self._program is not None:
                raise RuntimeError(f"move {self._program.move_id} is still streaming")
            self._program = program
        return program

    def replace(self, program, at, stop):
        """From sample ``at`` on, stream the ``stop`` arrays (a ramp to rest) instead.

        ``stop`` must start from the program's state at sample ``at``. Returns False (and
        changes nothing) if the loop has already passed ``at`` or the program is over.
        """
        with self._lock:
            if self._program is not program or program.index > at:
                return False
            program.position = np.concatenate([program.position[:at], stop[0]])
            program.velocity = np.concatenate([program.velocity[:at], stop[1]])
            program.acceleration = np.concatenate([program.acceleration[:at], stop[2]])
            program.replaced = True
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

    def _run(self):
        self._set_priority()
        msg = Setpoint()
        period = self.period_ns
        t0 = time.perf_counter_ns()
        self.epoch_wall_ns = time.time_ns() - (time.perf_counter_ns() - t0)
        seq = 0
        while not self._stop.is_set():
            deadline = t0 + seq * period
            now = time.perf_counter_ns()
            if deadline - now > self._margin_ns:
                time.sleep((deadline - now - self._margin_ns) * 1e-9)
            while time.perf_counter_ns() < deadline:
                pass
            now = time.perf_counter_ns()
            lateness = now - deadline
            with self._lock:
                prog = self._program
                if lateness > self._catch_up_ns:
                    skipped = lateness // period
                    seq += skipped
                    if prog is not None and prog.start_seq >= 0:
                        skip = min(skipped, prog.planned - prog.index - 1)
                        if skip > 0:
                            prog.index += skip
                            prog.missed += skip
                    deadline = t0 + seq * period
                    lateness = now - deadline
                if prog is None:
                    p, v, a = self._hold
                    move_id, sample, last = 0, 0, False
                else:
                    if prog.start_seq < 0:
                        prog.start_seq = seq
                        prog.start_stamp_ns = self.epoch_wall_ns + seq * period
                    k = prog.index
                    p = float(prog.position[k])
                    v = float(prog.velocity[k])
                    a = float(prog.acceleration[k])
                    move_id, sample, last = prog.move_id, k, k == prog.planned - 1
            stamp = self.epoch_wall_ns + seq * period
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.seq = seq
            msg.move_id = move_id
            msg.move_sample = sample
            msg.position, msg.velocity, msg.acceleration = p, v, a
            msg.last = last
            self._pub.publish(msg)
            seq += 1
            self.seq = seq
            if prog is not None:
                sent_ns = time.perf_counter_ns()
                with self._lock:
                    prog.sent += 1
                    prog.publish_ns.append(sent_ns)
                    if lateness > self._late_ns:
                        prog.late += 1
                    prog.max_lateness_ns = max(prog.max_lateness_ns, lateness)
                    prog.index += 1
                    if prog.index >= prog.planned:
                        self._hold = (p, 0.0, 0.0)
                        self._program = None
                        prog.done.set()


def program_stats(prog, period_ns):
    """``SetpointStats`` of a finished (or stopped) program."""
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
