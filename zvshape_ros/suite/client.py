"""A client of the running suite: plan moves and execute them through the action.

One node in a context of its own, spun by its own executor, so it can live beside other
rclpy users in the process. Used by ``zvshape demo``, ``zvshape identify --excite``, the
example-bag script, the benchmarks and the tests.

Answers are not lost to the Fast DDS service-discovery race once the servers use the
shipped profile (``config/fastdds_profiles.xml``, set by every harness and node
executable): the warm-up goals earlier versions sent before the first real goal are gone.
A client that gets no answer in time says so in one line naming the service; PlanMove,
being idempotent, is called once more first.

Example (it needs a running suite, so it is a code block, not a doctest)::

    with MoveClient("my_tool") as client:
        client.wait_ready(30.0)
        result = client.execute(distance=0.16, duration=0.76, method="proposed")
"""

import signal
import threading
import time

from zvshape_ros import names, rosenv
from zvshape_ros.nodes import qos
from zvshape_ros.nodes.suite_time import wait_until

#: The player publishes feedback at 20 Hz from the goal's start to its answer. None for
#: PLAYER_SILENT_AFTER is reported at once (a warning); none for PLAYER_LOST_AFTER ends the
#: wait with PlayerLost. Within a second a process that is only slow (a loaded machine)
#: cannot be told from a dead one; DDS itself notices a killed process only after its
#: participant's lease (20 s by default) [s].
PLAYER_SILENT_AFTER = 1.0
PLAYER_LOST_AFTER = 3.0


def _check_names(move):
    """Refuse the names rclpy would send cut at a NUL (the server cannot see it)."""
    from zvshape_ros.shaping.request import check_names

    check_names({f: getattr(move, f) for f in ("method", "unshaped", "use")})


class NoAnswer(RuntimeError):
    """A service or action did not answer in time; the message names it."""


class PlayerLost(RuntimeError):
    """The player stopped sending feedback in the middle of a goal (killed?)."""


class MoveClient:
    """Action client of ``execute_move`` and client of ``plan_move`` and ``record``.

    Parameters
    ----------
    name : str
        Node name.
    handle_sigint : bool
        Install a SIGINT handler that sets a flag; the next wait raises KeyboardInterrupt.
        (Python's own handler can raise inside a callback called from C.)
    namespace : str, optional
        The suite's namespace (``"crane_a"``); default :data:`names.DEFAULT_NAMESPACE`.
    """

    def __init__(self, name, handle_sigint=False, namespace=None):
        import rclpy
        import rclpy.signals
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor

        from zvshape_interfaces.action import ExecuteMove
        from zvshape_interfaces.srv import PlanMove, Record

        rosenv.use_service_profile()
        self.ExecuteMove, self.PlanMove = ExecuteMove, PlanMove
        self.interrupted = threading.Event()
        self.context = rclpy.Context()
        rclpy.init(context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        if handle_sigint:
            signal.signal(signal.SIGINT, lambda *_: self.interrupted.set())
        self.namespace = names.namespace(namespace)
        self.node = rclpy.create_node(name, namespace=self.namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.action = ActionClient(self.node, ExecuteMove, names.EXECUTE_ACTION,
                                   **qos.action_client_profiles())
        self.plan_client = self.node.create_client(PlanMove, names.PLAN_SERVICE,
                                                   qos_profile=qos.SERVICE_QOS)
        self.record_client = self.node.create_client(Record, names.RECORD_SERVICE,
                                                     qos_profile=qos.SERVICE_QOS)
        self.feedback = []

    def _name(self, name):
        return names.resolve(name, self.namespace)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def spin_until(self, done, timeout):
        """Spin until ``done()`` is true or ``timeout`` [s] passes; return ``done()``."""
        def step():
            if self.interrupted.is_set():
                raise KeyboardInterrupt
            self.executor.spin_once(timeout_sec=0.05)
        return bool(wait_until(done, timeout, step))

    def wait(self, future, timeout, what):
        """The future's result, or :class:`NoAnswer` naming ``what`` after ``timeout`` [s]."""
        if not self.spin_until(future.done, timeout):
            raise NoAnswer(f"{what}: no answer within {timeout:g} s")
        return future.result()

    def wait_ready(self, timeout, record=True):
        """Wait for the action server, the plan service (and the record service).

        Returns
        -------
        str
            ``""`` when ready, else what is missing.
        """
        needs = [(f"the {self._name(names.EXECUTE_ACTION)} action server (is the player running?)",
                  self.action.server_is_ready),
                 (f"the {self._name(names.PLAN_SERVICE)} service (is the shaper running?)",
                  self.plan_client.service_is_ready)]
        if record:
            needs.append((f"the {self._name(names.RECORD_SERVICE)} service (is the recorder running?)",
                          self.record_client.service_is_ready))
        deadline = time.monotonic() + timeout
        for what, ready in needs:
            if not self.spin_until(ready, max(deadline - time.monotonic(), 0.0)):
                return f"no {what} within {timeout:g} s"
        return ""

    def plan(self, move, timeout=10.0, arrays_only=False):
        """``PlanMove`` response for a ``MoveRequest``; called once more if unanswered.

        ``arrays_only``: the samples only as arrays (``positions`` ...), no
        ``trajectory.points`` (much faster for long moves). A method, unshaped or use name
        that rclpy would cut (a NUL) or that is no spelling raises
        :class:`~zvshape_ros.errors.InputError` before anything is sent."""
        _check_names(move)
        for attempt in (1, 2):
            future = self.plan_client.call_async(self.PlanMove.Request(move=move,
                                                                       arrays_only=arrays_only))
            if self.spin_until(future.done, timeout):
                return future.result()
            self.plan_client.remove_pending_request(future)
        raise NoAnswer(f"{self._name(names.PLAN_SERVICE)}: no answer within {timeout:g} s (called twice)")

    def execute(self, goal=None, timeout=None, progress=None, **move):
        """Execute one move; return the ``ExecuteMove`` result.

        Parameters
        ----------
        goal : ExecuteMove.Goal, optional
            The whole goal; or give the ``MoveRequest`` fields as keywords (``distance``,
            ``duration``, ``method``, ...) and the goal's own ones (``settle_time``,
            ``skip_recording``, ``bag_name``).
        timeout : float, optional
            For the result [s]; default 60 s + the move's duration and settle time.
        progress : callable, optional
            Called with each feedback message (e.g. :class:`zvshape_ros.cli.progress.MoveProgress`).

        Raises
        ------
        NoAnswer
            The goal or its result did not come in time.
        PlayerLost
            The player stopped sending feedback mid-goal (within ``PLAYER_LOST_AFTER``).
        RuntimeError
            The player rejected the goal (one goal at a time; see its log for why).
        InputError
            A method, unshaped or use name with a NUL (rclpy would send it cut there) or
            that is no spelling: nothing is sent.
        """
        if goal is None:
            goal = self.ExecuteMove.Goal()
            for key, value in move.items():
                target = goal if key in ("settle_time", "skip_recording", "bag_name") else goal.move
                setattr(target, key, value)
        _check_names(goal.move)
        self.feedback = []
        seen = [None]

        def on_feedback(msg):
            self.feedback.append(msg.feedback)
            seen[0] = time.monotonic()
            if progress is not None:
                progress(msg.feedback)

        handle = self.wait(self.action.send_goal_async(goal, feedback_callback=on_feedback),
                           30.0, f"{self._name(names.EXECUTE_ACTION)} goal")
        if not handle.accepted:
            raise RuntimeError(f"{self._name(names.EXECUTE_ACTION)} goal rejected: the player runs one goal "
                               "at a time, and none while it shuts down (its log says which)")
        if timeout is None:
            timeout = 60.0 + max(goal.move.duration, 0.0) + max(goal.settle_time, 0.0)
        result = handle.get_result_async()
        warned = [False]

        def done_or_lost():
            if result.done() or seen[0] is None:
                return result.done()
            silent = time.monotonic() - seen[0]
            if silent > PLAYER_SILENT_AFTER and not warned[0]:
                warned[0] = True
                self.node.get_logger().warning(
                    f"no feedback from the player for {PLAYER_SILENT_AFTER:g} s: it may have "
                    "been lost (killed?); waiting "
                    f"{PLAYER_LOST_AFTER - PLAYER_SILENT_AFTER:g} s more")
            return silent > PLAYER_LOST_AFTER
        if not self.spin_until(done_or_lost, timeout):
            raise NoAnswer(f"{self._name(names.EXECUTE_ACTION)} result: no answer within {timeout:g} s")
        if not result.done():
            last = self.feedback[-1]
            raise PlayerLost(f"the player was lost mid-move: no feedback for "
                             f"{PLAYER_LOST_AFTER:g} s (last: {last.progress:.0%} streamed, "
                             f"'{last.status}'); the carriage holds its last setpoint")
        return result.result().result

    def close(self):
        from zvshape_ros.nodes.common import destroy_node

        self.executor.shutdown()
        destroy_node(self.node)  # the action client too (the garbage collector's can hang)
        self.context.try_shutdown()
