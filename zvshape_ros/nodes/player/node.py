"""Player node: serves ``ExecuteMove`` and streams setpoints at 1 kHz.

One goal at a time (a second goal is rejected at once, with the reason in the log): plan
through the shaper, open a bag through the recorder, stream the pre-roll and the
trajectory, wait for the evaluator's report and close the bag. A cancel, a lost rig or a
shutdown request (SIGINT/SIGTERM) brings the carriage to rest with a shaped stop ramp
instead of stopping dead, and the goal is answered before the process exits.

The player never commands a position it has not measured: it streams nothing until it
has the carriage's position, takes that as its hold, and takes it again when the rig at
rest disagrees with the hold (a restarted rig). A ready ``trajectory_msgs/JointTrajectory``
on the (volatile) ``joint_trajectory`` topic is streamed too, as trajectory controllers do.
"""

import math
import threading
import time

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import MultiThreadedExecutor
from rclpy.task import Future
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.msg import (MoveEvent, MovePlan, PendulumAngle, RecorderStatus,
                                    ResidualReport, RigMoveStats)
from zvshape_interfaces.srv import PlanMove, Record
from zvshape_ros import names
from zvshape_ros.shaping.modes import MEASURED_MODE
from zvshape_ros.nodes import common, qos, realtime
from zvshape_ros.nodes.parameters import Parameters
from zvshape_ros.nodes.player.machine import SYNC_REST_SPEED, Move
from zvshape_ros.nodes.player.ports import MovePort, MoveView
from zvshape_ros.nodes.player.rest import SwingMeter
from zvshape_ros.nodes.player.outputs import open_output
from zvshape_ros.nodes.player.trajectory import joint_index

#: The rig at rest must disagree with the hold this long before the hold is retaken [s].
SYNC_AFTER = 0.5
#: A realtime rig whose state lags the stream by more than this [s] cannot keep up: the
#: move is stopped, or not started (:meth:`PlayerNode.rig_lag_limit`). Less is a move
#: delayed (the rig applies every setpoint by its number), which still gets its report.
RIG_BEHIND = 30.0
#: The move's state machine is stepped this often [s, steady clock]: the finest of the
#: waits it replaced (5-20 ms), and 1 % of a core for the timer.
STEP = 0.01
#: With no move, the hold is checked against the carriage every this many steps.
IDLE_SYNC_STEPS = 5


class _Polled:
    """The newest message of a subscription on a node nobody spins, and when it came
    (``now``: the player's :class:`~zvshape_ros.nodes.suite_time.SuiteTime`)."""

    def __init__(self, node, msg_type, topic, now):
        self.sub = node.create_subscription(msg_type, topic, lambda m: None, qos.LATEST_QOS)
        self.msg, self.seen, self._now = None, None, now

    def poll(self):
        taken = self.sub.handle.take_message(self.sub.msg_type, False)
        if taken is not None:
            self.msg, self.seen = taken[0], self._now()

    def age(self):
        return math.inf if self.seen is None else self._now() - self.seen


class PlayerNode(common.SuiteNode):
    def __init__(self):
        super().__init__(names.PLAYER_NODE)
        self.params = p = Parameters(self, on_change=self._on_change)
        if not p["stream_process"]:
            # the loop shares the GIL: before any thread is created, they inherit it
            realtime.realtime_process(p["realtime_priority"], self.get_logger())
        self._cb = ReentrantCallbackGroup()
        self._io = MutuallyExclusiveCallbackGroup()
        self.event_pub = self.create_publisher(MoveEvent, names.EVENT_TOPIC, qos.EVENT_QOS)
        self.plan_pub = self.create_publisher(MovePlan, names.PLAN_TOPIC, qos.STATE_QOS)
        self.plan_client = self.create_client(PlanMove, names.PLAN_SERVICE, callback_group=self._cb,
                                              qos_profile=qos.SERVICE_QOS)
        self.record_client = self.create_client(Record, names.RECORD_SERVICE, callback_group=self._cb,
                                                qos_profile=qos.SERVICE_QOS)
        self._lock = threading.Lock()
        self._reserved = False        # a goal (or topic trajectory) holds the stream
        self._shutdown_at = None      # steady time shutdown was requested
        self._last_id = 0
        self._mismatch_since = None
        self._reports = {}
        self._move, self._move_done = None, None   # the move being stepped, its answer
        self._idle_steps = 0
        # The 1 kHz carriage and angle streams are only polled (newest sample) on a node no
        # executor spins: a callback per message would take the GIL 2000 times a second
        # away from the setpoint loop.
        self.monitor = self.helper_node("_monitor")
        # output joint_trajectory: the axis is seen as its joint_state_broadcaster shows it
        self.to_controller = p["output"] == "joint_trajectory"
        self.carriage_topic = p["joint_state_topic"] if self.to_controller else names.CARRIAGE_TOPIC
        self.stream_topic = p["trajectory_topic"] if self.to_controller else names.SETPOINT_TOPIC
        self._joint = p["joint_names"][0] if self.to_controller else None
        now = self.suite_time.now
        self._carriage = _Polled(self.monitor, JointState, self.carriage_topic, now)
        self._theta = _Polled(self.monitor, PendulumAngle, names.THETA_TOPIC, now)
        self._recorder = _Polled(self.monitor, RecorderStatus, names.RECORDER_STATUS_TOPIC, now)
        self.swing = SwingMeter()     # the angle's rates as polled: is the pendulum at rest?
        self._poll_lock = threading.Lock()
        #: set once the rig showed it stamps its own clock, not the stream's (a move's
        #: ``follow`` state)
        self.rig_own_clock = False
        self.create_subscription(ResidualReport, names.REPORT_TOPIC, self._on_report,
                                 qos.STATE_QOS, callback_group=self._io)
        # what the rig says of each move (its watchdog's stop); kept for the newest moves
        self._rig_stats = {}
        self.create_subscription(RigMoveStats, names.RIG_STATS_TOPIC, self._on_rig_stats,
                                 qos.EVENT_QOS, callback_group=self._io)
        self.create_subscription(JointTrajectory, names.TRAJECTORY_IN_TOPIC, self._on_trajectory,
                                 qos.COMMAND_QOS, callback_group=self._cb)
        #: the modes of the latest plan (a stop ramp, the rest meter): the shaper's default
        self.modes = [MEASURED_MODE]
        sim_time = self.sim_time = self.get_parameter("use_sim_time").value
        # the output chosen from outputs.OUTPUTS: on use_sim_time (a lockstep rig's
        # clock) the stream thread follows the simulation
        self.stream = open_output(self, p, sim_time)
        self.stream.start()
        if not p["stream_process"]:
            realtime.tune_interpreter()
        self.create_timer(STEP, self._step, callback_group=self._io,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.action = ActionServer(
            self, ExecuteMove, names.EXECUTE_ACTION, execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda handle: CancelResponse.ACCEPT,
            callback_group=self._cb, goal_service_qos_profile=qos.SERVICE_QOS,
            result_service_qos_profile=qos.SERVICE_QOS, cancel_service_qos_profile=qos.SERVICE_QOS)
        out = (f"sending each move to {self.resolved(p['trajectory_topic'])} (joints {p['joint_names']})"
               if self.to_controller else f"streaming {self.resolved(names.SETPOINT_TOPIC)} at {p['rate']:g} Hz")
        self.get_logger().info(f"serving {self.resolved(names.EXECUTE_ACTION)}; waiting for "
                               f"{self.resolved(self.carriage_topic)} to take the hold position before {out}")

    def _on_change(self, changed):
        self.stream.late_threshold = self.params["late_threshold"]
        self.stream.max_catch_up = self.params["max_catch_up"]

    # --- what the player sees of the rig, the evaluator and the recorder ---
    def _poll(self):
        with self._poll_lock:
            for polled in (self._carriage, self._theta, self._recorder):
                polled.poll()
            theta = self._theta.msg
            if theta is not None:
                self.swing.add(common.stamp_ns(theta.header.stamp), theta.rate)

    def carriage_state(self):
        """(age [s], position [m], velocity [m/s]) of the newest carriage state."""
        self._poll()
        msg = self._carriage.msg
        j = 0 if msg is None or self._joint is None else joint_index(msg, self._joint)
        if msg is None or j is None or len(msg.position) <= j:
            return math.inf, math.nan, math.nan
        vel = msg.velocity[j] if len(msg.velocity) > j else 0.0
        return self._carriage.age(), msg.position[j], vel

    def carriage_stamp_ns(self):
        msg = self._carriage.msg
        return None if msg is None else common.stamp_ns(msg.header.stamp)

    def theta_state(self):
        """(age [s], angle [rad]) of the newest pendulum angle (NaN without one)."""
        self._poll()
        msg = self._theta.msg
        return self._theta.age(), (math.nan if msg is None else float(msg.angle))

    def recorder_state(self):
        """(newest RecorderStatus or None, when it came [s of the suite's time] or None)."""
        self._poll()
        return self._recorder.msg, self._recorder.seen

    def rig_follows(self):
        """True if the newest carriage state is stamped on the stream's time line (one of
        its ticks, ``epoch + n period``): the rig steps with our setpoints. A realtime rig
        stamps its own clock until the stream reaches it, then switches to the stream's
        stamps, a jump as large as the two hosts' clock offset; a recording started before
        would hold it."""
        self._poll()
        msg = self._carriage.msg
        # the state comes from the setpoint stamped a period earlier: following a clock, the
        # rig's own steps lie on the same grid, so it follows us when that setpoint is one of
        # the stream's present time line, not one it ran past while running free
        return msg is not None and self.stream.on_time_line(
            common.stamp_ns(msg.header.stamp) - self.stream.period_ns)

    def rig_lag(self):
        """How far [s] the rig's newest state lags the stream's present tick, where the
        rig stamps on the stream's time line on the wall clock (a realtime rig); 0
        otherwise. A lockstep rig sets the pace itself (the stream waits for it); a
        realtime rig on a host too slow for it falls behind and applies setpoints late."""
        if self.sim_time or not self.rig_follows():
            return 0.0
        stamp = common.stamp_ns(self._carriage.msg.header.stamp)
        now = self.stream.epoch_wall_ns + self.stream.seq * self.stream.period_ns
        return max(0.0, (now - stamp) * 1e-9)

    def rig_lag_limit(self):
        """How far [s] the rig's state may lag the stream: a realtime rig applies each
        setpoint its latency budget (``realtime_delay``) late on purpose, more after a
        starved start; ``rig_timeout``, but at least RIG_BEHIND."""
        return max(self.params["rig_timeout"], RIG_BEHIND)

    def sync_hold(self):
        """Take the measured position as the hold when there is none, or when the rig at
        rest has disagreed with it for SYNC_AFTER (a restarted rig, a refused step).
        Only while nothing streams. Returns the disagreement [m] (NaN without a state)."""
        age, pos, vel = self.carriage_state()
        if age > self.params["rig_timeout"] or self.stream.busy:
            self._mismatch_since = None
            return math.nan
        hold = self.stream.hold_position
        if hold is None:
            if self.stream.set_hold(pos):
                self.get_logger().info(f"hold position {pos:.5f} m, taken from the measured "
                                       "carriage; streaming")
            return 0.0
        off = abs(pos - hold)
        if off <= self.params["sync_tolerance"] or abs(vel) > SYNC_REST_SPEED:
            self._mismatch_since = None
            return off
        now = self.suite_time.now()
        self._mismatch_since = self._mismatch_since or now
        if now - self._mismatch_since >= SYNC_AFTER and self.stream.set_hold(pos):
            self.get_logger().warning(
                f"the carriage rests at {pos:.5f} m but the player held {hold:.5f} m "
                "(the rig restarted, or refused the hold): holding the measured position")
            self._mismatch_since = None
            return 0.0
        return off

    def _on_rig_stats(self, msg):
        self._rig_stats[msg.move_id] = common.merge_rig_stats(self._rig_stats.get(msg.move_id),
                                                              msg)
        while len(self._rig_stats) > 16:
            self._rig_stats.pop(next(iter(self._rig_stats)))

    def rig_stats(self, move_id):
        return self._rig_stats.get(move_id)

    def _on_report(self, msg):
        with self._lock:
            self._reports[msg.move_id] = msg
            while len(self._reports) > 16:
                self._reports.pop(next(iter(self._reports)))

    def take_report(self, move_id):
        with self._lock:
            return self._reports.pop(move_id, None)

    def shutdown_since(self):
        return self._shutdown_at

    # --- moves ---
    def _reserve(self):
        """Reserve the stream for one move; the reason it is not free, or ""."""
        with self._lock:
            if self._shutdown_at is not None:
                return "the player is shutting down"
            if self._reserved:
                return "a move is executing (one goal at a time)"
            self._reserved = True
            return ""

    def _on_goal(self, goal_request):
        why = self._reserve()
        if why:
            self.get_logger().warning(f"goal rejected: {why}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def new_move_id(self):
        """Microseconds since the epoch, strictly increasing: unique across restarts."""
        with self._lock:
            self._last_id = max(self._last_id + 1, time.time_ns() // 1000)
            return self._last_id

    def _begin(self, goal=None, ready=None, done=None):
        """Hand the reserved stream to a move; the step timer runs it to its end."""
        move = Move(MoveView(self), MovePort(self), self.stream, self.params, self.suite_time,
                    time.monotonic, goal=goal, ready=ready)
        with self._lock:
            self._move, self._move_done = move, done

    def _step(self):
        """The one place a move advances: one step of its state machine."""
        move = self._move
        if move is None:
            self._idle_steps += 1
            if self._idle_steps % IDLE_SYNC_STEPS == 0 and not self._reserved:
                self.sync_hold()
            return
        if not move.step():
            return
        with self._lock:
            done, self._move, self._move_done = self._move_done, None, None
            self._reserved = False
        if done is not None:
            done.set_result(move.result)
        elif move.failure is not None:
            self.get_logger().error(f"trajectory on {self.resolved(names.TRAJECTORY_IN_TOPIC)} "
                                    f"refused: {move.failure[1]}")

    async def _execute(self, goal_handle):
        done = Future(executor=self.executor)
        done.add_done_callback(lambda _: None)  # completing it from the step timer wakes us
        self._begin(goal=goal_handle, done=done)
        return await done

    def _on_trajectory(self, msg):
        """Stream a ready trajectory (positions absolute) if no move is running."""
        try:
            t, pos, vel, acc = common.trajectory_from_msg(msg)
            _, (pos, vel, acc) = common.resample(t, (pos, vel, acc), self.stream.rate)
        except ValueError as err:
            self.get_logger().error(f"trajectory on {self.resolved(names.TRAJECTORY_IN_TOPIC)} refused: {err}")
            return
        why = self._reserve()
        if why:
            self.get_logger().error(f"trajectory on {self.resolved(names.TRAJECTORY_IN_TOPIC)} refused: {why}")
            return
        self._begin(ready=(pos, vel, acc))

    # --- life cycle ---
    def spin(self):
        common.spin(self, MultiThreadedExecutor(num_threads=4, context=self.context))

    def begin_shutdown(self):
        with self._lock:
            self._shutdown_at = time.monotonic()
            reserved = self._reserved
        # the stop ramp goes out at the wall clock's pace, whatever the simulation's: the
        # goal is answered and the process gone within launch's few seconds at any load
        # (the rig, draining too, steps what it got)
        self.stream.stop_following()
        if reserved:
            self.get_logger().warning("shutdown requested: bringing the move to rest and "
                                      "answering its goal first")

    def drained(self):
        with self._lock:
            return not self._reserved

    def close(self):
        self.stream.close()
        self.monitor.destroy_node()


def main(args=None):
    common.run_node(PlayerNode, args)


if __name__ == "__main__":
    main()
