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

from helpers import ALL_NODES, Busy, NodeProcess, goal_from, ros_args, spin_until, wait_future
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

    def start(name, *args):
        node = NodeProcess(name, *args, log_dir=tmp_path)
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


class SuiteUnderTest:
    """The node suite in separate processes and the test node's clients of it.

    ``namespace`` given: every node is started with ``-r __ns:=<namespace>`` and the
    clients use the names resolved in it; None: the nodes' own default namespace.
    """

    def __init__(self, start_node, ros_node, tmp_path, namespace=None):
        from rclpy.action import ActionClient

        from zvshape_interfaces.action import ExecuteMove
        from zvshape_interfaces.srv import PlanMove
        from zvshape_ros import names
        from zvshape_ros.nodes import qos

        self._start_node, self.node, self.tmp = start_node, ros_node, tmp_path
        self.remap = [] if namespace is None else ["-r", f"__ns:={names.namespace(namespace)}"]
        self.namespace = names.namespace(namespace)
        self.bag_root = tmp_path / "bags"
        self.procs, self.args = {}, {}
        self.action = ActionClient(ros_node, ExecuteMove, self.name(names.EXECUTE_ACTION),
                                   **qos.action_client_profiles())
        self.plan_client = ros_node.create_client(PlanMove, self.name(names.PLAN_SERVICE),
                                                  qos_profile=qos.SERVICE_QOS)

    def name(self, relative):
        """A name of the suite, resolved in its namespace (``/zvshape/gyro``)."""
        from zvshape_ros import names

        return names.resolve(relative, self.namespace)

    def start(self, rig="ideal", nodes=ALL_NODES, clock="lockstep", **overrides):
        """Start ``nodes``; ``overrides`` maps a node name to its extra parameters."""
        from zvshape_ros.nodes.launcher import params_file, run_parameters

        base = run_parameters(rig, clock, self.bag_root)
        base.setdefault("rig_simulator", {})["publish_truth"] = True
        base.setdefault("player", {})["settle_time"] = 1.5
        for name in nodes:
            params = {**base.get(name, {}), **overrides.get(name, {})}
            self.args[name] = ["--ros-args", "--params-file", str(params_file()),
                               *ros_args(params)[1:], *self.remap]
            self.launch(name)
        for name in nodes:
            self.wait_serving(name)
        return self

    def launch(self, name, *extra):
        self.procs[name] = self._start_node(name, *self.args[name], *extra)
        return self.procs[name]

    def wait_serving(self, name, timeout=30.0):
        """Wait until the (re)started ``name`` serves and the test node sees it (a dead
        server's entry can linger in the graph for its lease: the log line is the proof)."""
        ready = {"player": self.action.server_is_ready,
                 "shaper": self.plan_client.service_is_ready}.get(name)
        if ready is None:
            return
        proc = self.procs[name]
        assert spin_until(self.node, lambda: "serving" in proc.output() and ready(), timeout), \
            proc.output()

    def send(self, feedback=None, **fields):
        """Send a goal; return its handle (``feedback`` collects the feedback messages)."""
        cb = None if feedback is None else (lambda fb: feedback.append(fb.feedback))
        return wait_future(self.node, self.action.send_goal_async(goal_from(**fields),
                                                                  feedback_callback=cb), 20.0)

    def execute(self, timeout=60.0, cancel_after=None, **fields):
        """One goal to its end: (status, result, feedback)."""
        feedback = []
        handle = self.send(feedback, **fields)
        assert handle.accepted, "goal rejected"
        result_future = handle.get_result_async()
        if cancel_after is not None:
            assert spin_until(self.node, lambda: feedback and feedback[-1].progress >= cancel_after,
                              30.0), "the move never reached the cancel point"
            wait_future(self.node, handle.cancel_goal_async(), 10.0)
        response = wait_future(self.node, result_future, timeout)
        return response.status, response.result, feedback

    def plan(self, timeout=20.0, **fields):
        from zvshape_interfaces.srv import PlanMove

        request = PlanMove.Request()
        for key, value in fields.items():
            setattr(request.move, key, value)
        return wait_future(self.node, self.plan_client.call_async(request), timeout)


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
