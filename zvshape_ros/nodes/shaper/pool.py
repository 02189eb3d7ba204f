"""Worker processes that design moves for the shaper node, each job with a hard time limit.

The shaping library refuses what it knows to be unbounded before it allocates or solves
(:mod:`zvshape_ros.shaping.request`); this pool is the second line: a design still
running after ``timeout`` seconds is stopped by killing its process (a Python thread
cannot be stopped), and a worker that dies (out of memory, a crash in a native library)
is replaced. Either way the job gets an answer, the node keeps serving, and the other
worker goes on with the next request meanwhile. Workers import numpy/scipy and the
shaping library only -- never rclpy -- and run with an address-space limit, so a runaway
allocation is a MemoryError in the worker, not the OOM killer in the node.
"""

from __future__ import annotations

import os
import queue
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection

#: Address space of one design worker [bytes]: far above any capped design (100,001
#: samples), far below what would push the machine into swap.
MEMORY_LIMIT = 3 << 30


def _worker_main(fd, memory_limit):
    """Worker process: design each job received on socket ``fd``; send the outcome back.

    It runs in a process group of its own and ignores SIGINT/SIGTERM (the node stops its
    workers itself) and dies with its node (``PR_SET_PDEATHSIG``, and EOF on the socket).
    """
    import ctypes
    import resource
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    ctypes.CDLL(None).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    if memory_limit:
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))
    from zvshape_ros.jobs.design import WARM_UP, run_job

    run_job(WARM_UP)
    conn = Connection(fd)
    conn.send(("ready",))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        conn.send(run_job(job))


class _Worker:
    """One design process, started as ``python -m zvshape_ros.nodes.shaper.pool`` (not by
    multiprocessing, whose spawn would import the node's main module -- rclpy -- again)."""

    def __init__(self, memory_limit):
        parent, child = socket.socketpair()
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", __name__, str(child.fileno()), str(int(memory_limit))],
            pass_fds=(child.fileno(),), env=env, stdin=subprocess.DEVNULL,
            # a group of its own: a Ctrl-C to the node's group must not reach a worker
            # still importing, before it ignores SIGINT (the node stops its workers)
            process_group=0)
        child.close()
        self.conn = Connection(parent.detach())
        self.ready = False

    def wait_ready(self, timeout):
        if not self.ready and self.conn.poll(timeout):
            try:
                self.ready = self.conn.recv() == ("ready",)
            except (EOFError, OSError):
                self.ready = False
        return self.ready

    @property
    def exitcode(self):
        return self.proc.poll()

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
        try:
            self.proc.wait(2.0)
        except subprocess.TimeoutExpired:
            pass
        self.conn.close()


class DesignPool:
    """A fixed number of design processes fed from one queue.

    Parameters
    ----------
    workers : int
        Processes (default 2, the cores of the machines this runs on).
    timeout : float
        Longest a job may run [s]; a settable attribute.
    memory_limit : int
        Address-space limit of each worker [bytes], 0 for none.

    ``submit(job, done)`` queues ``job`` (a dict for
    :func:`zvshape_ros.jobs.design.run_job`); ``done(outcome)`` is called from a
    pool thread with the worker's outcome tuple, or ``("failed", reason)`` if the job ran
    out of time or its worker died.
    """

    def __init__(self, workers=2, timeout=1.5, memory_limit=MEMORY_LIMIT, logger=None):
        self.timeout = float(timeout)
        self._memory_limit = memory_limit
        self._logger = logger
        self._jobs = queue.Queue()
        self._closed = threading.Event()
        self._busy = 0
        self._lock = threading.Lock()
        self.restarts = 0
        self._ready = threading.Event()
        self._threads = [threading.Thread(target=self._serve, name=f"design-{i}", daemon=True)
                         for i in range(int(workers))]
        for th in self._threads:
            th.start()

    def wait_ready(self, timeout):
        """Wait until a worker has its library loaded (about 1 s); True if one has."""
        return self._ready.wait(timeout)

    def pending(self):
        """Jobs queued or running."""
        with self._lock:
            return self._jobs.qsize() + self._busy

    def submit(self, job, done):
        self._jobs.put((job, done))

    def close(self):
        self._closed.set()
        for _ in self._threads:
            self._jobs.put(None)
        for th in self._threads:
            th.join(3.0)

    def _log(self, text):
        if self._logger is not None:
            self._logger.warning(text)

    def _serve(self):
        worker = _Worker(self._memory_limit)
        if worker.wait_ready(60.0):
            self._ready.set()
        try:
            while not self._closed.is_set():
                item = self._jobs.get()
                if item is None:
                    return
                job, done = item
                with self._lock:
                    self._busy += 1
                try:
                    outcome, worker = self._run(worker, job)
                finally:
                    with self._lock:
                        self._busy -= 1
                done(outcome)
        finally:
            try:
                worker.conn.send(None)
            except (OSError, ValueError):
                pass
            worker.kill()

    def _run(self, worker, job):
        """One job on ``worker``; returns (outcome, the worker to use next)."""
        start = time.monotonic()
        # a fresh worker imports numpy/scipy first: that is not the job's time
        if not worker.wait_ready(30.0):
            worker.kill()
            return ("failed", "the design process did not start"), self._replace(worker)
        try:
            worker.conn.send(job)
            if worker.conn.poll(self.timeout):
                return worker.conn.recv(), worker
        except (EOFError, OSError, BrokenPipeError):
            code = worker.exitcode
            self._log(f"design process died (exit code {code}); replaced")
            return ("failed", f"the design process died (exit code {code}); the shaper "
                              "replaced it"), self._replace(worker)
        elapsed = time.monotonic() - start
        self._log(f"design stopped after {elapsed:.2f} s (design_timeout {self.timeout:g} s); "
                  "its process was replaced")
        return ("failed", f"the design did not finish within design_timeout = {self.timeout:g} s "
                          "(stopped); ask for fewer modes, a lower sample_rate or a shorter "
                          "move"), self._replace(worker)

    def _replace(self, worker):
        worker.kill()
        self.restarts += 1
        return _Worker(self._memory_limit)


if __name__ == "__main__":
    _worker_main(int(sys.argv[1]), int(sys.argv[2]))
