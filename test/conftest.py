"""Test-session isolation (loopback DDS, a domain id of our own, logs in a temp folder) and
the fixtures that start real nodes in real processes.

This runs before any test module imports rclpy, so every node started by a test (in
this process or as a child process) inherits the confinement from ``zvshape_ros.rosenv``
and the Fast DDS service profile (``config/fastdds_profiles.xml``).
"""

import os
import tempfile
import time

import pytest

from helpers import Busy, NodeProcess, SuiteUnderTest
from zvshape_ros import rosenv

_MODE, DOMAIN_ID = rosenv.apply_for_run(network="loopback")
os.environ.setdefault("ROS_HOME", tempfile.mkdtemp(prefix="zvshape-test-roshome-"))
os.environ["ROS_LOG_DIR"] = os.path.join(os.environ["ROS_HOME"], "log")
os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")

#: Fixtures that start nodes or join the test's own ROS domain (tests that run
#: `zvshape launch` / `zvshape demo` take ros_domain too): a test using one is marked ros.
ROS_FIXTURES = frozenset({"start_node", "suite", "ros_node", "ros_context", "ros_domain"})


def pytest_report_header(config):
    return (f"zvshape_ros: ROS_DOMAIN_ID={DOMAIN_ID}, ROS_AUTOMATIC_DISCOVERY_RANGE="
            f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}, FASTRTPS_DEFAULT_PROFILES_FILE="
            f"{os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')}")


def pytest_collection_modifyitems(config, items):
    """`make test-fast` (-m "not ros") must not start nodes: refuse an unmarked node test."""
    unmarked = [item.nodeid for item in items
                if ROS_FIXTURES & set(getattr(item, "fixturenames", ()))
                and item.get_closest_marker("ros") is None]
    if unmarked:
        raise pytest.UsageError(f"tests using {', '.join(sorted(ROS_FIXTURES))} must be marked "
                                "ros (they start nodes); these are not:\n  " + "\n  ".join(unmarked))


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

    def start(name, *args, env=None, nice=0):
        node = NodeProcess(name, *args, log_dir=tmp_path, env=env, nice=nice)
        started.append(node)
        return node

    yield start
    for node in reversed(started):
        if node.alive():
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
    """A node in the test's own context with an executor spun by ``spin_until``, in the
    suite's default namespace: the relative names of ``zvshape_ros.names`` resolve as the
    nodes' do."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from zvshape_ros import names

    node = rclpy.create_node(f"test_client_{os.getpid()}_{time.monotonic_ns()}",
                             namespace=names.DEFAULT_NAMESPACE, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    node.executor_for_test = executor
    yield node
    from zvshape_ros.nodes.common import destroy_node

    executor.remove_node(node)
    executor.shutdown()
    destroy_node(node)  # its action clients too (a garbage collector's finaliser can hang)


@pytest.fixture
def suite(start_node, ros_node, tmp_path):
    """Start the suite with ``suite.start(rig, nodes, **overrides)`` (ideal rig by default)."""
    return SuiteUnderTest(start_node, ros_node, tmp_path)


@pytest.fixture
def busy():
    """Two busy-loop processes on the cores for the whole test (a loaded CI machine)."""
    with Busy(2) as loops:
        yield loops


@pytest.fixture(scope="session")
def paper_cells():
    """``paper.reproduce(scan=True)``: every Section 4 cell, computed once per test run
    (the slowest computation of the suite), shared by the table and the compare tests."""
    from zvshape_ros.shaping import paper

    return paper.reproduce(scan=True)
