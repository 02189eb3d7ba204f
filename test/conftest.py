"""Test-session isolation: loopback DDS, a domain id of our own, logs in a temp folder.

This runs before any test module imports rclpy, so every node started by a test (in
this process or as a child process) inherits the confinement from ``zvshape_ros.rosenv``.
"""

import os
import sys
import tempfile
import time
from pathlib import Path

import pytest

from zvshape_ros import rosenv
from zvshape_ros.nodes.launcher import spawn, stop_processes

REPO = Path(__file__).resolve().parent.parent
_MODE, DOMAIN_ID = rosenv.apply_for_run(network="loopback")
os.environ.setdefault("ROS_HOME", tempfile.mkdtemp(prefix="zvshape-test-roshome-"))
os.environ["ROS_LOG_DIR"] = os.path.join(os.environ["ROS_HOME"], "log")
os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")


def pytest_report_header(config):
    return (f"zvshape_ros: ROS_DOMAIN_ID={DOMAIN_ID}, ROS_AUTOMATIC_DISCOVERY_RANGE="
            f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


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


class NodeProcess:
    """A node executable in its own process group; stopped with SIGINT, then SIGKILL."""

    def __init__(self, name, *args, log_dir):
        self.name = name
        self.log_path = Path(log_dir) / f"{name}-{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")
        self.proc = spawn([str(executable(name)), *map(str, args)], self._log)

    def output(self):
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout=10.0):
        """SIGINT the process group; return the exit code (SIGKILL after ``timeout``)."""
        code, = stop_processes([self.proc], timeout)
        self._log.close()
        return code


@pytest.fixture
def ros_domain():
    """A domain id of this test's own: nodes of earlier tests (still in DDS discovery
    caches after they stopped) are never seen."""
    session = os.environ["ROS_DOMAIN_ID"]
    domain = rosenv.claim_domain()
    yield domain
    os.environ["ROS_DOMAIN_ID"] = session
    rosenv.release_domain(domain)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    report = yield
    setattr(item, f"rep_{report.when}", report)
    return report


@pytest.fixture
def start_node(request, tmp_path, ros_domain):
    """Start installed node executables; all are stopped at the end of the test.

    If the test failed, every node's output is printed (pytest shows it with the failure).
    """
    started = []

    def start(name, *args):
        node = NodeProcess(name, *args, log_dir=tmp_path)
        started.append(node)
        return node

    yield start
    for node in reversed(started):
        node.stop()
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        for node in started:
            print(f"----- {node.name} (exit {node.proc.returncode}) -----\n{node.output()}")


@pytest.fixture
def ros_context(ros_domain):
    """A fresh rclpy Context for this test, shut down afterwards."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    context.try_shutdown()


@pytest.fixture
def ros_node(ros_context):
    """A node in the test's own context with an executor spun by ``spin_until``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node(f"test_client_{os.getpid()}_{time.monotonic_ns()}",
                             context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    node.executor_for_test = executor
    yield node
    executor.remove_node(node)
    executor.shutdown()
    node.destroy_node()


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


def warm_up_action(node, client):
    """The test node's action client warmed up (``nodes.client.warm_up_goal_path``)."""
    from zvshape_ros.nodes.client import WARM_UP_GOALS, warm_up_goal_path

    if not warm_up_goal_path(client, lambda done, timeout: spin_until(node, done, timeout)):
        pytest.fail(f"the action server never answered {WARM_UP_GOALS} warm-up goals")
