"""What a move (:class:`~zvshape_ros.nodes.player.machine.Move`) gets of the player node.

:class:`MoveView` is what the move reads: the newest carriage state, angle and recorder
status the node polled, the reports and rig statistics it received, the stream's match,
shutdown. :class:`MovePort` is what the move may do: call the shaper and the recorder
(``rclpy`` clients: ``service_is_ready``, ``call_async``, ``remove_pending_request``,
``srv_name``), publish its event and plan, take an id, keep the modes of its plan.
Both wrap a :class:`~zvshape_ros.nodes.player.node.PlayerNode` through its public members
only; the machine's tests give their own objects with the same members.
"""

import math


class MoveView:
    """Read-only: what the player node observes, for one move."""

    def __init__(self, node):
        self._n = node
        self.carriage_topic = node.carriage_topic
        self.stream_topic = node.stream_topic
        self.to_controller = node.to_controller
        self.sim_time = node.sim_time
        self.resolved = node.resolved

    @property
    def rig_own_clock(self):
        """True once the rig showed that it stamps its own clock, not the stream's."""
        return self._n.rig_own_clock

    def carriage(self):
        """(age [s], position [m], velocity [m/s]) of the newest carriage state."""
        return self._n.carriage_state()

    def rig_stamp_ns(self):
        """The newest carriage state's stamp [ns], or None."""
        return self._n.carriage_stamp_ns()

    def sync_hold(self):
        """The node's hold rule, applied now (:meth:`PlayerNode.sync_hold`): the
        disagreement [m] of the carriage with the hold."""
        return self._n.sync_hold()

    def rig_lag(self):
        return self._n.rig_lag()

    def rig_lag_limit(self):
        return self._n.rig_lag_limit()

    def rig_follows(self):
        return self._n.rig_follows()

    def stream_late(self):
        """How late the stream's newest tick went out [s]."""
        return self._n.stream.lateness_ns * 1e-9

    def theta(self):
        """(age [s], angle [rad]) of the newest pendulum angle (NaN without one)."""
        return self._n.theta_state()

    def swing_amplitude(self, period, omega):
        return self._n.swing.amplitude(period, omega)

    def swing_seen_for(self):
        return self._n.swing.seen_for()

    def modes(self):
        """The modes of the latest plan (the shaper's default before the first)."""
        return self._n.modes

    def matched(self):
        """(subscriptions our stream is matched to, subscriptions the graph knows)."""
        n = self._n
        return n.stream.subscription_count(), n.count_subscribers(n.stream_topic)

    def recorder(self):
        """(newest RecorderStatus or None, when it came [s of the suite's time, -inf])."""
        msg, seen = self._n.recorder_state()
        return msg, -math.inf if seen is None else seen

    def take_report(self, move_id):
        """The evaluator's report of ``move_id`` (taken: given once), or None."""
        return self._n.take_report(move_id)

    def rig_stats(self, move_id):
        """What the rig said of ``move_id`` (RigMoveStats), or None."""
        return self._n.rig_stats(move_id)

    def shutting_down(self):
        return self._n.shutdown_since() is not None

    def shutdown_since(self):
        """Steady time [s] shutdown was requested, or None."""
        return self._n.shutdown_since()


class MovePort:
    """What a move may do through the player node."""

    def __init__(self, node):
        self._n = node
        self.plan_client = node.plan_client
        self.record_client = node.record_client
        self.logger = node.get_logger()

    def publish_event(self, event):
        self._n.event_pub.publish(event)

    def publish_plan(self, plan):
        """Publish ``plan`` (latched), stamped now on the node's clock."""
        plan.header.stamp = self._n.get_clock().now().to_msg()
        self._n.plan_pub.publish(plan)

    def new_move_id(self):
        return self._n.new_move_id()

    def set_modes(self, modes):
        self._n.modes = list(modes)

    def mark_rig_own_clock(self):
        self._n.rig_own_clock = True


def at_time(t):
    """When ``t`` [s after the move's first sample] is, in words, for a result or status.

    >>> at_time(0.19), at_time(-0.36)
    ('at t = 0.19 s', "in the pre-roll, 0.36 s before the move's start")
    """
    if math.isnan(t):
        return "before the stream began"
    if t < 0:
        return f"in the pre-roll, {-t:.2f} s before the move's start"
    return f"at t = {t:.2f} s"


class MoveFailed(Exception):
    """A move that cannot go on: its ``ExecuteMove.Result`` code, the sentence the result
    says, and the refused field (INVALID_GOAL, PLAN_REFUSED)."""

    def __init__(self, code, text, field=""):
        super().__init__(text)
        self.code, self.field = code, field


class ServiceCall:
    """A service call as the steps of a state: wait for the server (within
    ``service_wait`` in all), send, wait for the answer (``service_timeout``), send once
    more if ``attempts`` allow. :meth:`poll` returns the response, None while pending, or
    raises MoveFailed(``code``) naming the service.

    A request sent to a server that died is lost, and a killed node stays in the graph for
    the discovery lease: each attempt waits for the server first.
    """

    def __init__(self, move, client, request, what, code, attempts=2):
        self.m, self.client, self.request, self.what = move, client, request, what
        self.code, self.attempts = code, attempts
        p = move.params
        self.timeout = p["service_timeout"]
        self.ready_by = move.time.deadline(p["service_wait"])
        self.answer_by = None
        self.future, self.sent = None, 0

    def poll(self):
        m, client = self.m, self.client
        if self.future is None:
            if client.service_is_ready():
                self.future = client.call_async(self.request)
                self.sent += 1
                self.answer_by = m.time.deadline(self.timeout)
            elif m.expired(self.ready_by):
                raise MoveFailed(self.code, f"{self.what} {client.srv_name} is not available: "
                                            "is its node running?")
            return None
        if self.future.done():
            return self.future.result()
        if not m.expired(self.answer_by):
            return None
        client.remove_pending_request(self.future)
        self.future = None
        if self.sent >= self.attempts:
            raise MoveFailed(self.code, f"{self.what} {client.srv_name} did not answer within "
                                        f"{self.timeout:g} s"
                             + (f" ({self.sent} calls)" if self.sent > 1 else ""))
        m.log.warning(f"{self.what} {client.srv_name} did not answer within "
                      f"{self.timeout:g} s; calling it once more")
        self.ready_by = m.time.deadline(max(self.ready_by.remaining(), 0.1))
        return None
