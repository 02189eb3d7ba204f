"""No service answer is lost: many fresh clients at once, a busy machine, a full queue.

Before: N fresh PlanMove clients calling at once got 10 of 10, 11 of 20, 11 of 50 answers
(the default service QoS keeps 10 requests; the rest were dropped without a word), and on a
loaded machine a new client's first answer was lost to the Fast DDS discovery race
("failed to send response (timeout)"). ``make soak`` runs the 200-client version beside two
busy loops.
"""

import os

import pytest

from helpers import SOAK, Busy, spin_until
from zvshape_ros import names
from zvshape_ros.nodes import qos

pytestmark = pytest.mark.ros


def _call_at_once(ros_context, n, timeout):
    """``n`` fresh nodes, each with a new PlanMove client, all calling at once; returns the
    answered responses and the nodes' count."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from zvshape_interfaces.srv import PlanMove

    executor = SingleThreadedExecutor(context=ros_context)
    nodes, clients = [], []
    for k in range(n):
        node = rclpy.create_node(f"many_{os.getpid()}_{k}", context=ros_context)
        executor.add_node(node)
        nodes.append(node)
        clients.append(node.create_client(PlanMove, names.resolve(names.PLAN_SERVICE),
                                          qos_profile=qos.SERVICE_QOS))
    ready = spin_executor(executor, lambda: all(c.service_is_ready() for c in clients), 60.0)
    assert ready, "not every client saw the service"
    request = PlanMove.Request()
    request.move.distance, request.move.duration = 0.16, 0.76
    futures = [c.call_async(request) for c in clients]
    spin_executor(executor, lambda: all(f.done() for f in futures), timeout)
    answered = [f.result() for f in futures if f.done()]
    for node in nodes:
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()
    return answered


def spin_executor(executor, predicate, timeout):
    import time

    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


@pytest.mark.parametrize("n", [200 if SOAK else 20])
def test_fresh_clients_calling_at_once_all_get_their_answer(suite, ros_context, n):
    suite.start(nodes=("shaper",))
    with Busy(2 if SOAK else 0):
        answered = _call_at_once(ros_context, n, timeout=120.0)
    assert len(answered) == n, f"{n - len(answered)} of {n} clients got no answer"
    assert all(r.success for r in answered), [r.message for r in answered if not r.success][:3]
    assert "failed to send response" not in suite.procs["shaper"].output()


def test_beyond_max_pending_the_client_hears_busy(suite):
    from zvshape_interfaces.srv import PlanMove

    suite.start(nodes=("shaper",), shaper={"max_pending": 2})
    request = PlanMove.Request()
    request.move.distance, request.move.duration = 0.16, 0.76
    futures = [suite.plan_client.call_async(request) for _ in range(30)]
    assert spin_until(suite.node, lambda: all(f.done() for f in futures), 60.0), \
        f"{sum(not f.done() for f in futures)} of 30 unanswered"
    answers = [f.result() for f in futures]
    busy = [a for a in answers if not a.success]
    assert busy and all("busy" in a.message and "max_pending = 2" in a.message for a in busy)
    assert any(a.success for a in answers)


@pytest.mark.parametrize("field, value", [("method", "zv\x00garbage"), ("method", "\x00"),
                                          ("unshaped", "versine\x00"), ("use", "\x00x")])
def test_the_client_refuses_a_name_rclpy_would_cut_at_a_nul(ros_domain, field, value):
    """rclpy sends a string up to its first NUL, so the shaper would serve "zv\\x00garbage"
    as zv: the client refuses it, naming the field, before anything is sent."""
    from zvshape_ros.errors import InputError
    from zvshape_ros.suite.client import MoveClient

    with MoveClient("nul_client") as client:
        with pytest.raises(InputError, match="NUL") as err:
            client.execute(**{field: value, "distance": 0.1, "duration": 0.8})
        assert err.value.field == field
        with pytest.raises(InputError, match="NUL"):
            move = client.ExecuteMove.Goal().move
            setattr(move, field, value)
            client.plan(move)
