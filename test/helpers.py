"""Helpers the tests share (imported by conftest.py and test modules; no test lives here)."""

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from zvshape_ros.nodes.launcher import spawn, stop_processes

REPO = Path(__file__).resolve().parent.parent
#: `make soak` sets this: the long versions of the fuzz and many-clients tests
SOAK = os.environ.get("ZVSHAPE_SOAK", "") not in ("", "0")
GOAL_FIELDS = ("settle_time", "skip_recording", "bag_name")


def wait_for(predicate, timeout, period=0.02):
    """Poll ``predicate`` on a steady clock until true or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    return predicate()


def executable(name):
    """Path of an installed node executable, where ``ros2 run zvshape_ros NAME`` looks."""
    return Path(sys.prefix) / "lib" / "zvshape_ros" / name


def ros_args(params):
    """``--ros-args -p k:=v ...`` for a dict of parameters ([] if empty)."""
    out = []
    for key, value in params.items():
        out += ["-p", f"{key}:={str(value).lower() if isinstance(value, bool) else value}"]
    return ["--ros-args", *out] if out else []


class NodeProcess:
    """A node executable in its own process group; stopped with SIGINT, then SIGKILL."""

    def __init__(self, name, *args, log_dir):
        self.name, self.args = name, args
        self.log_path = Path(log_dir) / f"{name}-{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")
        self.proc = spawn([str(executable(name)), *map(str, args)], self._log)

    @property
    def pid(self):
        return self.proc.pid

    def alive(self):
        return self.proc.poll() is None

    def output(self):
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def kill(self):
        """SIGKILL the process group (as a crash would); returns the exit code."""
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)
        self._log.close()
        return self.proc.returncode

    def stop(self, timeout=10.0):
        """SIGINT the process group; return the exit code (SIGKILL after ``timeout``)."""
        code, = stop_processes([self.proc], timeout)
        if not self._log.closed:
            self._log.close()
        return code


def spin_until(node, predicate, timeout):
    """Spin the test node's executor until ``predicate()`` is true or ``timeout`` passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        node.executor_for_test.spin_once(timeout_sec=0.05)
    return bool(predicate())


def wait_future(node, future, timeout):
    """Spin until ``future`` is done; return its result or fail the test with a reason."""
    if not spin_until(node, future.done, timeout):
        pytest.fail(f"no answer within {timeout} s")
    return future.result()


def goal_from(**fields):
    """An ``ExecuteMove.Goal``: MoveRequest fields and the goal's own ones as keywords."""
    from zvshape_interfaces.action import ExecuteMove

    goal = ExecuteMove.Goal()
    for key, value in fields.items():
        setattr(goal if key in GOAL_FIELDS else goal.move, key, value)
    return goal


class Busy:
    """``n`` busy-loop processes (the loaded CI machine), stopped on exit."""

    def __init__(self, n=2):
        self.n = n
        self.procs = []

    def __enter__(self):
        self.procs = [subprocess.Popen([sys.executable, "-S", "-c", "while True: pass"],
                                       env={"PATH": os.environ.get("PATH", "")})
                      for _ in range(self.n)]
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            p.kill()
            p.wait(5)
        return False


def finite(x):
    return x is not None and math.isfinite(x)


@contextlib.contextmanager
def tmpfs(folder, size):
    """A real small filesystem (tmpfs of ``size``, e.g. "2m") mounted on ``folder``, so
    ENOSPC happens for real. The tests run as root here; if mounting is refused the test
    fails with the reason (it is not skipped)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if done.returncode:
        pytest.fail(f"the full-disk tests need a small tmpfs and `mount -t tmpfs` failed (run the "
                    f"tests as root, or in a container with CAP_SYS_ADMIN): {done.stderr.strip()}")
    try:
        yield folder
    finally:
        if subprocess.run(["umount", str(folder)]).returncode:
            subprocess.run(["umount", "-l", str(folder)])
