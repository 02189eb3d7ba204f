"""The player node with its setpoint loop traced, for bench_ticks.py (a benchmark aid, not
part of the suite). Started like the player (``--ros-args ...``); writes one row per
published setpoint to ``$ZVSHAPE_TICK_TRACE`` (a .npz) when it exits. With
``stream_process`` (the default) its stream process runs this file too
(``--stream-child``) and writes the trace.

What it records per tick, from inside the loop thread (nothing in the node changes; the
stream module's ``time`` and the publisher are wrapped):

- ``late``: publish end minus the tick's deadline [ns];
- ``pub``: duration of ``publish()`` [ns];
- ``gil_wake``: how much later than asked ``time.sleep`` returned, less the run-queue wait
  during it [ns]: taking the GIL back after the sleep (and the kernel's timer slack);
- ``runq``: the thread's run-queue wait since the previous tick (``schedstat`` field 2)
  [ns]: runnable, but another task had the CPU;
- ``blocked``: wall time since the previous tick that was neither in ``time.sleep``, nor
  on a CPU, nor in the run queue [ns]: waiting for the GIL (forced out of it by another
  thread's request while spinning) or for a lock;
- ``nivcsw``, ``faults``: the thread's involuntary context switches and page faults
  (``getrusage(RUSAGE_THREAD)``);
- ``gc``: ns of garbage collection (any thread of the process) since the previous tick.
"""

import gc
import os
import resource
import sys
import threading
import time as _time

import numpy as np

from zvshape_ros.nodes import common
from zvshape_ros.nodes.player import node as player, stream, stream_proc

ROWS = []
GC_NS = [0, 0]          # total collected ns, start of the running collection


def _gc_callback(phase, info):
    if phase == "start":
        GC_NS[1] = _time.perf_counter_ns()
    elif GC_NS[1]:
        GC_NS[0] += _time.perf_counter_ns() - GC_NS[1]
        GC_NS[1] = 0


def _schedstat(fd):
    """(ns on a CPU, ns runnable waiting for one) of the thread."""
    run, wait = os.pread(fd, 128, 0).split()[:2]
    return int(run), int(wait)


class _TracedTime:
    """The ``time`` module as the stream loop sees it, with ``sleep`` measured."""

    def __init__(self):
        self.fd = None
        self.slept = self.over = self.runq = 0

    def __getattr__(self, name):
        return getattr(_time, name)

    def sleep(self, seconds):
        if self.fd is None:
            self.fd = os.open(f"/proc/self/task/{threading.get_native_id()}/schedstat", os.O_RDONLY)
        _, q0 = _schedstat(self.fd)
        t = _time.perf_counter_ns()
        _time.sleep(seconds)
        took = _time.perf_counter_ns() - t
        _, q1 = _schedstat(self.fd)
        self.slept += took
        self.over += took - int(seconds * 1e9)
        self.runq += q1 - q0


class _TracedPublisher:
    def __init__(self, pub, clock):
        self._pub, self._clock = pub, clock
        self._last = None

    def __getattr__(self, name):
        return getattr(self._pub, name)

    def publish(self, msg):
        clock = self._clock
        if clock.fd is None:
            clock.fd = os.open(f"/proc/self/task/{threading.get_native_id()}/schedstat", os.O_RDONLY)
        t = _time.perf_counter_ns()
        self._pub.publish(msg)
        end = _time.perf_counter_ns()
        late = _time.time_ns() - (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        cpu, runq = _schedstat(clock.fd)
        ru = resource.getrusage(resource.RUSAGE_THREAD)
        now = (end, cpu, runq, ru.ru_nivcsw, ru.ru_minflt + ru.ru_majflt, GC_NS[0])
        if self._last is not None:
            wall, dcpu, drunq, dnivcsw, dflt, dgc = (a - b for a, b in zip(now, self._last))
            # off-CPU, not runnable, outside time.sleep: waiting for the GIL (or a lock)
            blocked = wall - clock.slept - dcpu - (drunq - clock.runq)
            ROWS.append((msg.seq, msg.phase, late, end - t, clock.over - clock.runq, drunq,
                         dnivcsw, dflt, dgc, blocked))
        self._last = now
        clock.slept = clock.over = clock.runq = 0


def install():
    """Trace the loop of every SetpointStream made in this process."""
    clock = _TracedTime()
    stream.time = clock
    original = stream.SetpointStream.__init__

    def init(self, publisher, *args, **kwargs):
        original(self, _TracedPublisher(publisher, clock), *args, **kwargs)

    stream.SetpointStream.__init__ = init
    gc.callbacks.append(_gc_callback)


def save():
    if ROWS:          # the process that ran the loop (the player, or its stream process)
        rows = np.array(ROWS, dtype=np.int64).reshape(-1, 10)
        np.savez(os.environ["ZVSHAPE_TICK_TRACE"], rows=rows,
                 columns=np.array(["seq", "phase", "late", "pub", "gil_wake", "runq", "nivcsw",
                                   "faults", "gc", "blocked"]))


def main():
    install()
    if sys.argv[1:2] == ["--stream-child"]:       # the player's stream process, traced
        try:
            stream_proc._child_main(sys.argv[2:])
        finally:
            save()
        return
    original = stream_proc.StreamProcess.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self._args = [sys.executable, __file__, "--stream-child"] + self._args[3:]

    stream_proc.StreamProcess.__init__ = init
    try:
        common.run_node(player.PlayerNode, sys.argv)
    finally:
        save()


if __name__ == "__main__":
    main()
