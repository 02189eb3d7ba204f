"""A client of the running suite: plan moves and execute them through the action.

One node in a context of its own, spun by its own executor, so it can live beside other
rclpy users in the process. Used by ``zvshape demo``, ``zvshape identify --excite``, the
example-bag script and the player benchmark.

>>> with MoveClient("my_tool") as client:                       # doctest: +SKIP
...     client.wait_ready(30.0)
...     result = client.execute(distance=0.16, duration=0.76, method="proposed")
"""

import signal
import threading
import time

from zvshape_ros.nodes import common

WARM_UP_GOALS = 3


def warm_up_goal_path(action, spin_until, attempts=WARM_UP_GOALS):
    """Make sure goal responses reach this action client before real goals are sent.

    Right after discovery Fast DDS can drop the server's goal response ("failed to send
    response (timeout)") while the client's reader is not matched on the server's side
    yet; the player would then execute a real goal whose handle never arrives. A goal the
    player refuses at once (``settle_time < 0``) exercises the goal and result paths
    without moving anything; it is repeated until answered.

    Parameters
    ----------
    action : rclpy.action.ActionClient
        Of ``ExecuteMove``.
    spin_until : callable
        ``spin_until(done, timeout)``: spins the client's node until ``done()`` or the
        timeout [s], returns ``done()``.
    attempts : int
        Goals sent at most.

    Returns
    -------
    bool
        True once a warm-up goal was answered.
    """
    from zvshape_interfaces.action import ExecuteMove

    for _ in range(attempts):
        future = action.send_goal_async(ExecuteMove.Goal(settle_time=-1.0))
        if spin_until(future.done, 5.0):
            result = future.result().get_result_async()
            if spin_until(result.done, 10.0):
                return True
    return False


class MoveClient:
    """Action client of ``/zvshape/execute_move`` and client of ``/zvshape/plan_move``.

    Parameters
    ----------
    name : str
        Node name.
    handle_sigint : bool
        Install a SIGINT handler that sets a flag; the next wait raises KeyboardInterrupt.
        (Python's own handler can raise inside a callback called from C.)
    """

    def __init__(self, name, handle_sigint=False):
        import rclpy
        import rclpy.signals
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor

        from zvshape_interfaces.action import ExecuteMove
        from zvshape_interfaces.srv import PlanMove, Record

        self.ExecuteMove, self.PlanMove = ExecuteMove, PlanMove
        self.interrupted = threading.Event()
        self.context = rclpy.Context()
        rclpy.init(context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        if handle_sigint:
            signal.signal(signal.SIGINT, lambda *_: self.interrupted.set())
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.action = ActionClient(self.node, ExecuteMove, common.EXECUTE_ACTION)
        self.plan_client = self.node.create_client(PlanMove, common.PLAN_SERVICE)
        self.record_client = self.node.create_client(Record, common.RECORD_SERVICE)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def spin_until(self, done, timeout):
        """Spin until ``done()`` is true or ``timeout`` [s] passes; return ``done()``."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            if self.interrupted.is_set():
                raise KeyboardInterrupt
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def wait(self, future, timeout, what):
        """The future's result, or RuntimeError naming ``what`` after ``timeout`` [s]."""
        if not self.spin_until(future.done, timeout):
            raise RuntimeError(f"{what}: no answer within {timeout:g} s")
        return future.result()

    def wait_ready(self, timeout, record=True, warm_up=True):
        """Wait for the action server, the plan service (and the record service).

        Then, with ``warm_up``, :func:`warm_up_goal_path`.

        Returns
        -------
        str
            ``""`` when ready, else what is missing.
        """
        needs = [("the /zvshape/execute_move action server (is the player running?)",
                  self.action.server_is_ready),
                 ("the /zvshape/plan_move service (is the shaper running?)",
                  self.plan_client.service_is_ready)]
        if record:
            needs.append(("the /zvshape/record service (is the recorder running?)",
                          self.record_client.service_is_ready))
        deadline = time.monotonic() + timeout
        for what, ready in needs:
            if not self.spin_until(ready, max(deadline - time.monotonic(), 0.0)):
                return f"no {what} within {timeout:g} s"
        if not warm_up or warm_up_goal_path(self.action, self.spin_until):
            return ""
        return f"the action server never answered {WARM_UP_GOALS} warm-up goals"

    def plan(self, move, timeout=30.0):
        """``PlanMove`` response for a ``MoveRequest``."""
        return self.wait(self.plan_client.call_async(self.PlanMove.Request(move=move)),
                         timeout, "plan_move")

    def execute(self, goal=None, timeout=None, **move):
        """Execute one move; return the ``ExecuteMove`` result.

        Parameters
        ----------
        goal : ExecuteMove.Goal, optional
            The whole goal; or give the ``MoveRequest`` fields as keywords (``distance``,
            ``duration``, ``method``, ...) and the goal's own ones (``settle_time``,
            ``skip_recording``, ``bag_name``).
        timeout : float, optional
            For the result [s]; default 60 s + the move's duration and settle time.
        """
        if goal is None:
            goal = self.ExecuteMove.Goal()
            for key, value in move.items():
                target = goal if key in ("settle_time", "skip_recording", "bag_name") else goal.move
                setattr(target, key, value)
        handle = self.wait(self.action.send_goal_async(goal), 30.0, "execute_move goal")
        if not handle.accepted:
            raise RuntimeError("execute_move goal rejected")
        if timeout is None:
            timeout = 60.0 + max(goal.move.duration, 0.0) + max(goal.settle_time, 0.0)
        return self.wait(handle.get_result_async(), timeout, "execute_move result").result

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
