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
from rclpy.executors import MultiThreadedExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.msg import (MoveEvent, MovePlan, PendulumAngle, RecorderStatus,
                                    ResidualReport, RigMoveStats, Setpoint)
from zvshape_interfaces.srv import PlanMove, Record
from zvshape_ros import names, shaping
from zvshape_ros.nodes import common, qos, realtime, trajmsg
from zvshape_ros.nodes.parameters import Parameters
from zvshape_ros.nodes.player_move import MoveFailed, MoveRun
from zvshape_ros.nodes.player_rest import SwingMeter
from zvshape_ros.nodes.player_trajectory import TrajectoryOutput, joint_index
from zvshape_ros.nodes.stream import SetpointStream
from zvshape_ros.nodes.stream_proc import StreamProcess

#: A carriage slower than this is at rest (for taking its position as the hold) [m/s].
REST_SPEED = 1e-4
#: The rig at rest must disagree with the hold this long before the hold is retaken [s].
SYNC_AFTER = 0.5
#: At rest for retaking the hold: slower than this [m/s]. A PI carriage at rest
#: limit-cycles by an encoder count or two (seen: +-0.3 mm/s about where the rig's own stop
#: left it), which REST_SPEED would take for motion forever.
SYNC_REST_SPEED = 2e-3
#: A stream whose newest tick went out later than this [s] is catching up a backlog (a
#: machine too busy for the realtime rig): no move starts until it is on time again.
ON_TIME = 0.01
#: A realtime rig whose state lags the stream by more than this [s] cannot keep up: the
#: move is stopped, or not started (:meth:`rig_lag_limit`). Less is a move delayed (the
#: rig applies every setpoint by its number), which still gets its report (the settle
#: time, 5 s and the evaluator's REPORT_WORK).
RIG_BEHIND = 30.0
#: Once shutdown is requested, every wait of the move ends this long after the request
#: [s, wall], whatever the simulation's pace: the goal is answered and the process gone
#: within common.DRAIN_TIMEOUT, below the 5 s after which launch escalates.
SHUTDOWN_WAIT = 2.5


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
        self._shutting_down = threading.Event()
        self._shutdown_at = math.inf  # monotonic time shutdown was requested
        self._last_id = 0
        self._mismatch_since = None
        self._reports = {}
        self._report_cv = threading.Condition()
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
        #: set once the rig showed it stamps its own clock, not the stream's (MoveRun)
        self.rig_own_clock = False
        self.create_subscription(ResidualReport, names.REPORT_TOPIC, self._on_report,
                                 qos.STATE_QOS, callback_group=self._io)
        # what the rig says of each move (its watchdog's stop); kept for the newest moves
        self._rig_stats = {}
        self.create_subscription(RigMoveStats, names.RIG_STATS_TOPIC, self._on_rig_stats,
                                 qos.EVENT_QOS, callback_group=self._io)
        self.create_subscription(JointTrajectory, names.TRAJECTORY_IN_TOPIC, self._on_trajectory,
                                 qos.COMMAND_QOS, callback_group=self._cb)
        self._modes = [shaping.Mode.from_damped(1.42, 0.15)]
        sim_time = self._sim_time = self.get_parameter("use_sim_time").value
        if self.to_controller:
            self.stream = TrajectoryOutput(self, p["rate"], p["trajectory_topic"], p["joint_names"],
                                           p["trajectory_rate"], logger=self.get_logger(),
                                           max_velocity=p["max_velocity"],
                                           max_acceleration=p["max_acceleration"])
        elif p["stream_process"] and not sim_time:
            self.stream = StreamProcess(self.resolve_topic_name(names.SETPOINT_TOPIC),
                                        names.PLAYER_STREAM_NODE, self.get_namespace(),
                                        p["rate"], p["late_threshold"], p["max_catch_up"],
                                        priority=p["realtime_priority"], logger=self.get_logger(),
                                        limits=(p["max_velocity"], p["max_acceleration"]))
        else:
            # on use_sim_time (a lockstep rig's clock) the stream follows the simulation
            self.stream = SetpointStream(
                self.create_publisher(Setpoint, names.SETPOINT_TOPIC, qos.STREAM_QOS), p["rate"],
                p["late_threshold"], p["max_catch_up"], priority=p["realtime_priority"],
                logger=self.get_logger(), clock_ns=lambda: self.get_clock().now().nanoseconds,
                follow=p["lockstep_window"] if sim_time else None,
                max_velocity=p["max_velocity"], max_acceleration=p["max_acceleration"])
        self.stream.start()
        if not p["stream_process"]:
            realtime.tune_interpreter()
        self.create_timer(0.05, self._tick, callback_group=self._io)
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

    def _carriage_state(self):
        """(age [s], position [m], velocity [m/s]) of the newest carriage state."""
        self._poll()
        msg = self._carriage.msg
        j = 0 if msg is None or self._joint is None else joint_index(msg, self._joint)
        if msg is None or j is None or len(msg.position) <= j:
            return math.inf, math.nan, math.nan
        vel = msg.velocity[j] if len(msg.velocity) > j else 0.0
        return self._carriage.age(), msg.position[j], vel

    def rig_age(self):
        return self._carriage_state()[0]

    def rig_follows(self):
        """True if the newest carriage state is stamped on the stream's time line (one of
        its ticks, ``epoch + n period``): the rig steps with our setpoints. A realtime rig
        stamps its own clock until the stream reaches it, then switches to the stream's
        stamps, a jump as large as the two hosts' clock offset; a recording started before
        would hold it."""
        self._poll()
        msg, epoch = self._carriage.msg, self.stream.epoch_wall_ns
        if msg is None or not epoch:
            return False
        stamp = common.stamp_ns(msg.header.stamp)
        sent = getattr(self.stream, "sent_stamps", None)
        if sent is not None:
            # following a clock, the rig's own steps lie on the same grid: it follows us
            # when the setpoint its state comes from (stamped a period earlier) is one of
            # the stream's present time line, not one it ran past while running free
            first, last = sent()
            return first is not None and first <= stamp - self.stream.period_ns <= last
        return stamp > epoch and (stamp - epoch) % self.stream.period_ns == 0

    def rig_lag(self):
        """How far [s] the rig's newest state lags the stream's present tick, where the
        rig stamps on the stream's time line on the wall clock (a realtime rig); 0
        otherwise. A lockstep rig sets the pace itself (the stream waits for it); a
        realtime rig on a host too slow for it falls behind and applies setpoints late."""
        if self._sim_time or not self.rig_follows():
            return 0.0
        stamp = common.stamp_ns(self._carriage.msg.header.stamp)
        now = self.stream.epoch_wall_ns + self.stream.seq * self.stream.period_ns
        return max(0.0, (now - stamp) * 1e-9)

    def rig_lag_limit(self):
        """How far [s] the rig's state may lag the stream: a realtime rig applies each
        setpoint its latency budget (``realtime_delay``) late on purpose, more after a
        starved start; ``rig_timeout``, but at least RIG_BEHIND."""
        return max(self.params["rig_timeout"], RIG_BEHIND)

    def _sync_hold(self):
        """Take the measured position as the hold when there is none, or when the rig at
        rest has disagreed with it for SYNC_AFTER (a restarted rig, a refused step).
        Only while nothing streams. Returns the disagreement [m] (NaN without a state)."""
        age, pos, vel = self._carriage_state()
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

    def _tick(self):
        if not self._reserved:
            self._sync_hold()

    def _on_rig_stats(self, msg):
        self._rig_stats[msg.move_id] = common.merge_rig_stats(self._rig_stats.get(msg.move_id),
                                                              msg)
        while len(self._rig_stats) > 16:
            self._rig_stats.pop(next(iter(self._rig_stats)))

    def _on_report(self, msg):
        with self._report_cv:
            self._reports[msg.move_id] = msg
            while len(self._reports) > 16:
                self._reports.pop(next(iter(self._reports)))
            self._report_cv.notify_all()

    # --- goals ---
    def _reserve(self):
        """Reserve the stream for one move; the reason it is not free, or ""."""
        with self._lock:
            if self._shutting_down.is_set():
                return "the player is shutting down"
            if self._reserved:
                return "a move is executing (one goal at a time)"
            self._reserved = True
            return ""

    def _release(self):
        with self._lock:
            self._reserved = False

    def _on_goal(self, goal_request):
        why = self._reserve()
        if why:
            self.get_logger().warning(f"goal rejected: {why}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _wait(self, done, timeout, on_wait=None):
        """Wait for ``done()`` for at most ``timeout`` [s] (less once shutting down),
        calling ``on_wait()`` every 50 ms (the goal's feedback goes on meanwhile)."""
        deadline = self.suite_time.deadline(timeout)
        while not done() and not deadline.passed():
            if self._shutting_down.is_set() and \
                    time.monotonic() > self._shutdown_at + SHUTDOWN_WAIT:
                break
            time.sleep(0.005)
            if on_wait is not None:
                on_wait()
        return done()

    def _call(self, client, request, what, attempts=1, on_wait=None):
        """Call a service; MoveFailed in one line naming it if it does not answer.

        Each attempt waits for the service to be there first (within ``service_wait`` in
        all): a request sent to a server that died is lost, and a killed node stays in
        the graph for the discovery lease (3 s with the shipped profile)."""
        timeout = self.params["service_timeout"]
        deadline = self.suite_time.deadline(self.params["service_wait"])
        for attempt in range(attempts):
            if not self._wait(client.service_is_ready, max(deadline.remaining(), 0.1), on_wait):
                raise MoveFailed(f"{what} {client.srv_name} is not available: is its node "
                                 "running?")
            future = client.call_async(request)
            if self._wait(future.done, timeout, on_wait):
                return future.result()
            client.remove_pending_request(future)
            if attempt + 1 < attempts:
                self.get_logger().warning(f"{what} {client.srv_name} did not answer within "
                                          f"{timeout:g} s; calling it once more")
        raise MoveFailed(f"{what} {client.srv_name} did not answer within {timeout:g} s"
                         + (f" ({attempts} calls)" if attempts > 1 else ""))

    def _stream_late(self):
        """How late the stream's newest tick went out [s] (0 on a simulated clock, which
        sets the pace itself, and for a trajectory controller)."""
        return getattr(self.stream, "lateness_ns", 0) * 1e-9

    def _wait_for_rig(self, on_wait=None):
        """A fresh carriage state at rest that agrees with the hold, and a stream on time
        (not catching up: the machine keeps up with the realtime rig again), within
        ``rig_wait``."""
        deadline = self.suite_time.deadline(self.params["rig_wait"])
        while True:
            off = self._sync_hold()
            age, _, vel = self._carriage_state()
            lag = self.rig_lag()
            if age <= self.params["rig_timeout"] and off <= self.params["sync_tolerance"] \
                    and abs(vel) <= SYNC_REST_SPEED and self._stream_late() <= ON_TIME \
                    and lag <= self.rig_lag_limit():
                return
            if deadline.passed() or self._shutting_down.is_set():
                break
            time.sleep(0.02)
            if on_wait is not None:
                on_wait()
        if age > self.params["rig_timeout"]:
            raise MoveFailed(f"no rig: no {self.resolved(self.carriage_topic)} received for "
                             f"{'ever' if math.isinf(age) else f'{age:.1f} s'}"
                             + ("" if self.stream.hold_position is not None else
                                " (the player streams nothing before it knows where the "
                                "carriage is)")
                             + "; start the rig simulator (or the rig driver) first")
        if lag > self.rig_lag_limit():
            raise MoveFailed(f"the rig's state is {lag:.2f} s behind the stream (more than "
                             f"{self.rig_lag_limit():g} s) "
                             f"{self.params['rig_wait']:g} s (rig_wait) after the goal came: the "
                             "machine is too slow for the realtime rig; not moving until it "
                             "keeps up")
        _, pos, vel = self._carriage_state()
        if abs(vel) > SYNC_REST_SPEED:
            raise MoveFailed(f"the carriage still moves at {vel:.4f} m/s {self.params['rig_wait']:g} "
                             "s (rig_wait) after the goal came: not starting a move from motion")
        if self._stream_late() > ON_TIME:
            raise MoveFailed(f"the setpoint stream runs {self._stream_late() * 1e3:.0f} ms behind "
                             f"its deadlines (more than {ON_TIME * 1e3:g} ms) {self.params['rig_wait']:g} s "
                             "(rig_wait) after the goal came: the machine is too busy for the "
                             "realtime rig; not moving until the stream is on time")
        raise MoveFailed(f"the carriage is at {pos:.5f} m but the player holds "
                         f"{self.stream.hold_position:.5f} m (more than sync_tolerance "
                         f"{self.params['sync_tolerance']:g} m apart, and not at rest): not "
                         "moving until the two agree")

    def _plan(self, move, on_wait=None):
        request = PlanMove.Request()
        request.move = move
        request.move.start_position = self.stream.hold_position
        request.move.sample_rate = self.stream.rate
        request.arrays_only = True     # no message per sample: answered in milliseconds
        plan = self._call(self.plan_client, request, "the shaper service", attempts=2,
                          on_wait=on_wait)
        if not plan.success:
            raise MoveFailed(f"shaper refused the move: {plan.message}")
        if plan.mode_frequencies:
            self._modes = [shaping.Mode.from_damped(f, z) for f, z in
                           zip(plan.mode_frequencies, plan.damping_ratios)]
        try:
            t, pos, vel, acc = trajmsg.arrays_from_plan(plan)
        except ValueError as err:
            raise MoveFailed(f"the shaper's plan is unusable: {err}") from None
        # the MovePlan topic (and its bag) carries the points, as before
        stamp = plan.trajectory.header.stamp
        plan.trajectory = trajmsg.trajectory_to_msg(t, pos, vel, acc)
        plan.trajectory.header.stamp = stamp
        return request.move, plan, (pos, vel, acc)

    def _check_playable(self, pos, vel):
        hold, tol = self.stream.hold_position, self.params["sync_tolerance"]
        if abs(pos[0] - hold) > tol:
            raise MoveFailed(f"points[0].positions = {pos[0]:.5f} m: must start at the held "
                             f"position {hold:.5f} m (within sync_tolerance {tol:g} m)")
        for k in (0, -1):
            if abs(vel[k]) > REST_SPEED:
                raise MoveFailed(
                    f"velocity at the {'start' if k == 0 else 'end'} = {vel[k]:.4g} m/s: must be 0 "
                    "(a move goes from rest to rest; a use = acceleration design changes the "
                    "velocity by velocity_change and ends moving)")

    def _new_move_id(self):
        """Microseconds since the epoch, strictly increasing: unique across restarts."""
        with self._lock:
            self._last_id = max(self._last_id + 1, time.time_ns() // 1000)
            return self._last_id

    def _execute(self, goal_handle):
        try:
            return MoveRun(self, goal_handle).execute()
        finally:
            self._release()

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
        try:
            MoveRun(self, None).stream_ready(pos, vel, acc)
        except MoveFailed as err:
            self.get_logger().error(f"trajectory on {self.resolved(names.TRAJECTORY_IN_TOPIC)} refused: {err}")
        finally:
            self._release()

    # --- life cycle ---
    def spin(self):
        common.spin(self, MultiThreadedExecutor(num_threads=4, context=self.context))

    def begin_shutdown(self):
        self._shutdown_at = time.monotonic()
        self._shutting_down.set()
        # the stop ramp goes out at the wall clock's pace, whatever the simulation's: the
        # goal is answered and the process gone within launch's few seconds at any load
        # (the rig, draining too, steps what it got)
        getattr(self.stream, "stop_following", lambda: None)()
        with self._lock:
            if self._reserved:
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
