"""Player node: serves ``ExecuteMove`` and streams setpoints at 1 kHz.

One goal at a time: plan through the shaper service, open a bag through the recorder,
stream the trajectory (the held position before and after), wait for the evaluator's
report and close the bag. A cancel or a lost rig brings the carriage to rest with a shaped
stop ramp instead of stopping dead. A ready ``trajectory_msgs/JointTrajectory`` on
``/zvshape/joint_trajectory`` is streamed too, as trajectory controllers do.
"""

import itertools
import math
import threading
import time

import numpy as np
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.msg import MoveEvent, MoveRequest, PendulumAngle, ResidualReport, Setpoint
from zvshape_interfaces.srv import PlanMove, Record
from zvshape_ros import shaping
from zvshape_ros.nodes import common
from zvshape_ros.nodes.stream import MoveProgram, SetpointStream, program_stats
from zvshape_ros.shaping.errors import ShapingError


class MoveFailed(Exception):
    """A move that cannot go on; the message is what the action result says."""


class PlayerNode(Node):
    def __init__(self):
        super().__init__("zvshape_player")
        rate = common.float_param(self, "rate", 1000.0, 50.0, 10000.0, "setpoint rate [Hz]")
        self.settle_default = common.float_param(
            self, "settle_time", 3.0, 0.0, 60.0, "observation after t_f when the goal gives 0 [s]")
        self.pre_roll = common.float_param(
            self, "pre_roll", 0.6, 0.0, 10.0,
            "held position recorded before the move starts (the evaluator's bias window) [s]")
        self.rig_timeout = common.float_param(
            self, "rig_timeout", 1.0, 0.05, 10.0,
            "no carriage state for this long means the rig is gone [s]")
        self.rig_wait = common.float_param(
            self, "rig_wait", 5.0, 0.0, 60.0,
            "a goal waits this long for a rig that is not publishing yet [s]")
        self.stop_time = common.float_param(
            self, "stop_time", 0.0, 0.0, 10.0,
            "duration of the ZV-shaped stop ramp on cancel; 0 = 1/(2 f_d) + 0.2 s [s]")
        self.service_timeout = common.float_param(
            self, "service_timeout", 5.0, 0.1, 60.0, "wait for the shaper/recorder answers [s]")
        late = common.float_param(self, "late_threshold", 0.5e-3, 0.0, 0.1,
                                  "a setpoint later than this after its deadline is late [s]")
        catch_up = common.float_param(self, "max_catch_up", 0.05, 0.001, 10.0,
                                      "beyond this lateness ticks are skipped (missed) [s]")
        start = common.float_param(self, "start_position", 0.0, -100.0, 100.0,
                                   "held carriage position at start-up [m]")

        self._cb = ReentrantCallbackGroup()
        self._io = MutuallyExclusiveCallbackGroup()
        self.setpoint_pub = self.create_publisher(Setpoint, common.SETPOINT_TOPIC,
                                                  common.STREAM_QOS)
        self.event_pub = self.create_publisher(MoveEvent, common.EVENT_TOPIC, common.LATCHED_QOS)
        self.request_pub = self.create_publisher(MoveRequest, common.REQUEST_TOPIC,
                                                 common.LATCHED_QOS)
        self.planned_pub = self.create_publisher(JointTrajectory, common.PLANNED_TOPIC,
                                                 common.LATCHED_QOS)
        self.plan_client = self.create_client(PlanMove, common.PLAN_SERVICE, callback_group=self._cb)
        self.record_client = self.create_client(Record, common.RECORD_SERVICE,
                                                callback_group=self._cb)
        self._state_lock = threading.Lock()
        self._last_carriage = (None, 0.0)     # (monotonic time seen, position)
        self._angle = float("nan")
        self._reports = {}
        self._report_cv = threading.Condition()
        # The 1 kHz carriage and angle streams are only polled (latest sample, depth 1)
        # from the action thread, on a node no executor spins: a callback per message
        # would take the GIL 2000 times a second away from the setpoint loop.
        self.monitor = rclpy.create_node("zvshape_player_monitor", context=self.context)
        self._polled = [
            self.monitor.create_subscription(JointState, common.CARRIAGE_TOPIC, lambda m: None,
                                             common.LATEST_QOS),
            self.monitor.create_subscription(PendulumAngle, common.THETA_TOPIC, lambda m: None,
                                             common.LATEST_QOS)]
        self.create_subscription(ResidualReport, common.REPORT_TOPIC, self._on_report,
                                 common.LATCHED_QOS, callback_group=self._io)
        self.create_subscription(JointTrajectory, common.TRAJECTORY_IN_TOPIC,
                                 self._on_trajectory, common.LATCHED_QOS, callback_group=self._cb)
        self._ids = itertools.count(1)
        self._busy = threading.Lock()
        self._modes = [shaping.Mode.from_damped(1.42, 0.15)]
        priority = common.int_param(
            self, "realtime_priority", 0, 0, 99,
            "SCHED_FIFO priority of the setpoint loop thread; 0 = normal scheduling "
            "(needs root or CAP_SYS_NICE)")
        self.stream = SetpointStream(self.setpoint_pub, rate, start, late, catch_up,
                                     priority=priority, logger=self.get_logger())
        self.stream.start()
        self.action = ActionServer(self, ExecuteMove, common.EXECUTE_ACTION,
                                   execute_callback=self._execute,
                                   goal_callback=lambda goal: GoalResponse.ACCEPT,
                                   cancel_callback=lambda handle: CancelResponse.ACCEPT,
                                   callback_group=self._cb)
        self.get_logger().info(f"streaming {common.SETPOINT_TOPIC} at {rate:g} Hz; serving "
                               f"{common.EXECUTE_ACTION}")

    # --- subscriptions ---
    def _poll(self):
        """Take the newest carriage state and angle, if any arrived since the last poll."""
        carriage, angle = self._polled
        taken = carriage.handle.take_message(carriage.msg_type, False)
        if taken is not None and taken[0].position:
            with self._state_lock:
                self._last_carriage = (time.monotonic(), taken[0].position[0])
        taken = angle.handle.take_message(angle.msg_type, False)
        if taken is not None:
            self._angle = taken[0].angle

    def _on_report(self, msg):
        with self._report_cv:
            self._reports[msg.move_id] = msg
            self._report_cv.notify_all()

    def rig_age(self):
        self._poll()
        with self._state_lock:
            seen, _ = self._last_carriage
        return math.inf if seen is None else time.monotonic() - seen

    # --- helpers ---
    def _wait_for_rig(self):
        """Wait up to ``rig_wait`` for a fresh carriage state, else raise MoveFailed.

        A suite that is just starting needs a moment: the rig may be up while this node's
        subscription is not matched with its publisher yet.
        """
        deadline = time.monotonic() + self.rig_wait
        while self.rig_age() > self.rig_timeout and time.monotonic() < deadline:
            time.sleep(0.05)
        if self.rig_age() > self.rig_timeout:
            raise MoveFailed(f"no rig: no {common.CARRIAGE_TOPIC} received for "
                             f"{self.rig_age():.1f} s; start the rig simulator (or the "
                             "rig driver) first")

    def _call(self, client, request, what):
        if not client.wait_for_service(timeout_sec=self.service_timeout):
            raise MoveFailed(f"{what} is not available ({client.srv_name}): is the node running?")
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(self.service_timeout):
            client.remove_pending_request(future)
            raise MoveFailed(f"{what} did not answer within {self.service_timeout} s")
        return future.result()

    def _event(self, kind, prog, plan, settle, message="", stats=None):
        ev = MoveEvent()
        ev.header.stamp.sec, ev.header.stamp.nanosec = divmod(prog.start_stamp_ns, 1_000_000_000)
        ev.move_id = prog.move_id
        ev.event = kind
        ev.start_seq = max(prog.start_seq, 0)
        ev.method = plan.method if plan is not None else "trajectory"
        ev.duration = (len(prog.position) - 1) / self.stream.rate
        ev.start_position = float(prog.position[0])
        ev.distance = float(prog.position[-1] - prog.position[0])
        ev.settle_time = settle
        ev.message = message
        if stats is not None:
            ev.setpoint_stats = stats
        self.event_pub.publish(ev)

    def _stop(self, prog):
        """Splice a ramp to rest into ``prog`` a little ahead of the loop (no jump).

        The ramp starts from the planned state at the splice sample, which is chosen
        ``lead`` ahead of the sample being sent; if the design took longer than that, try
        again further ahead.
        """
        for lead in (0.02, 0.1, 0.5):
            at = min(prog.index + int(lead * self.stream.rate), prog.planned - 1)
            p, v = float(prog.position[at]), float(prog.velocity[at])
            if abs(v) < 1e-9:
                stop = (np.array([p]), np.array([0.0]), np.array([0.0]))
            else:
                # A ZV-shaped versine deceleration: as short as zero vibration allows
                # (1/(2 f_d) plus 0.2 s of versine), smooth in velocity, no swing after it.
                duration = self.stop_time or 0.2 + sum(0.5 / m.fd for m in self._modes)
                duration = math.ceil(duration * self.stream.rate) / self.stream.rate
                ramp = shaping.design_move("zv", unshaped="versine", use="acceleration",
                                           modes=self._modes, velocity_change=-v,
                                           duration=duration, rate=self.stream.rate)
                stop = (p + v * ramp.t + ramp.position, v + ramp.velocity, ramp.acceleration)
            if self.stream.replace(prog, at, stop):
                return True
        return False

    def _stream_and_watch(self, prog, on_start, goal_handle=None):
        """Stream ``prog``; handle cancel and a lost rig. Returns (event kind, message).

        ``on_start()`` runs once the first sample is out (its stamp is then known).
        """
        self.stream.play(prog)
        while prog.sent == 0 and not prog.done.wait(0.001):
            pass
        on_start()
        kind, message = MoveEvent.FINISHED, ""
        next_feedback = time.monotonic()
        while not prog.done.wait(0.01):
            if kind == MoveEvent.FINISHED:
                if goal_handle is not None and goal_handle.is_cancel_requested:
                    kind, message = MoveEvent.CANCELLED, "cancel requested"
                elif self.rig_age() > self.rig_timeout:
                    kind = MoveEvent.ABORTED
                    message = (f"rig lost mid-move: no {common.CARRIAGE_TOPIC} for "
                               f"{self.rig_age():.2f} s (simulator stopped or restarted)")
                if kind != MoveEvent.FINISHED:
                    self.get_logger().warning(f"move {prog.move_id}: {message}; stopping "
                                              "with a shaped ramp")
                    self._stop(prog)
            if goal_handle is not None and time.monotonic() >= next_feedback:
                next_feedback += 0.05
                self._feedback(goal_handle, prog)
        if goal_handle is not None:
            self._feedback(goal_handle, prog)
        return kind, message

    def _feedback(self, goal_handle, prog):
        fb = ExecuteMove.Feedback()
        fb.progress = min(1.0, prog.index / max(prog.planned, 1))
        fb.elapsed = prog.sent / self.stream.rate
        fb.angle = float(self._angle)
        with self._state_lock:
            fb.carriage_position = float(self._last_carriage[1])
        fb.setpoints_sent = prog.sent
        goal_handle.publish_feedback(fb)

    def _wait_report(self, move_id, timeout):
        deadline = time.monotonic() + timeout
        with self._report_cv:
            while move_id not in self._reports:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._report_cv.wait(left)
            return self._reports.pop(move_id)

    # --- the action ---
    def _execute(self, goal_handle):
        goal = goal_handle.request
        result = ExecuteMove.Result()
        if not self._busy.acquire(blocking=False):
            result.message = "another move is executing; one goal at a time"
            goal_handle.abort()
            return result
        bag_path = ""
        move_id = next(self._ids)
        try:
            settle = goal.settle_time
            if not math.isfinite(settle) or settle < 0 or settle > 60:
                raise MoveFailed(f"settle_time = {settle!r}: must be in [0, 60] s "
                                 "(0 = the player's default)")
            settle = settle or self.settle_default
            self._wait_for_rig()
            request = PlanMove.Request()
            request.move = goal.move
            request.move.start_position = self.stream.hold_position
            request.move.sample_rate = self.stream.rate
            plan = self._call(self.plan_client, request, "the shaper service")
            if not plan.success:
                raise MoveFailed(f"shaper refused the move: {plan.message}")
            if plan.mode_frequencies:
                self._modes = [shaping.Mode.from_damped(f, z) for f, z in
                               zip(plan.mode_frequencies, plan.damping_ratios)]
            t, pos, vel, acc = common.trajectory_from_msg(plan.trajectory)
            prog = MoveProgram(move_id, pos, vel, acc)
            if not goal.skip_recording:
                readers = self.setpoint_pub.get_subscription_count()
                rec = self._call(self.record_client, Record.Request(
                    command=Record.Request.START, move_id=move_id,
                    label=goal.bag_name or plan.method), "the recorder service")
                if not rec.success:
                    raise MoveFailed(f"recorder refused to start: {rec.message}")
                bag_path = rec.bag_path
                # The recorder subscribes when it starts and answers once its readers have
                # matched; the pre-roll (the evaluator's bias window, needed to analyse
                # the bag alone) counts from the match. A writer sees a reader a moment
                # after the reader sees it, and a setpoint published before that is not
                # delivered: wait for this writer's side of the match too.
                deadline = time.monotonic() + self.service_timeout
                while (self.setpoint_pub.get_subscription_count() <= readers
                       and time.monotonic() < deadline):
                    time.sleep(0.01)
            self.request_pub.publish(request.move)
            self.planned_pub.publish(plan.trajectory)
            time.sleep(self.pre_roll)
            kind, message = self._stream_and_watch(
                prog, lambda: self._event(MoveEvent.STARTED, prog, plan, settle), goal_handle)
            stats = program_stats(prog, self.stream.period_ns)
            self._event(kind, prog, plan, settle, message, stats)
            report = self._wait_report(move_id, settle + 5.0)
            result.setpoint_stats = stats
            if report is not None:
                result.report = report
                result.residual_amplitude = report.residual_amplitude
                result.residual_peak = report.residual_peak
                result.peak_transient = report.peak_transient
                result.setpoint_stats = report.setpoint_stats
            if kind == MoveEvent.CANCELLED:
                result.message = "cancelled; carriage brought to rest with a shaped ramp"
                goal_handle.canceled()
            elif kind == MoveEvent.ABORTED:
                result.message = message
                goal_handle.abort()
            elif report is None:
                result.message = (f"move streamed but no {common.REPORT_TOPIC} for move "
                                  f"{move_id}: is the evaluator running?")
                goal_handle.abort()
            elif not math.isfinite(report.residual_amplitude):
                result.message = f"move streamed but not evaluated: {report.message}"
                goal_handle.abort()
            else:
                result.success = True
                goal_handle.succeed()
        except (MoveFailed, ShapingError, ValueError) as err:
            result.message = str(err)
            self.get_logger().error(f"move {move_id} failed: {err}")
            goal_handle.abort()
        finally:
            if bag_path:
                try:
                    self._call(self.record_client, Record.Request(
                        command=Record.Request.STOP, move_id=move_id), "the recorder service")
                except MoveFailed as err:
                    result.message += f"; bag may be incomplete: {err}"
            result.bag_path = bag_path
            self._busy.release()
        return result

    def _on_trajectory(self, msg):
        """Stream a ready trajectory (positions absolute) if no move is running."""
        try:
            t, pos, vel, acc = common.trajectory_from_msg(msg)
            _, (pos, vel, acc) = common.resample(t, (pos, vel, acc), self.stream.rate)
            if abs(pos[0] - self.stream.hold_position) > 1e-3:
                raise ValueError(f"points[0].positions = {pos[0]:.4f} m: must start at the held "
                                 f"position {self.stream.hold_position:.4f} m (within 1 mm)")
        except ValueError as err:
            self.get_logger().error(f"trajectory on {common.TRAJECTORY_IN_TOPIC} refused: {err}")
            return
        if not self._busy.acquire(blocking=False):
            self.get_logger().error("trajectory refused: a move is executing")
            return
        try:
            try:
                self._wait_for_rig()
            except MoveFailed as err:
                self.get_logger().error(f"trajectory on {common.TRAJECTORY_IN_TOPIC} refused: {err}")
                return
            prog = MoveProgram(next(self._ids), pos, vel, acc)
            kind, message = self._stream_and_watch(
                prog, lambda: self._event(MoveEvent.STARTED, prog, None, self.settle_default))
            self._event(kind, prog, None, self.settle_default, message,
                        program_stats(prog, self.stream.period_ns))
        finally:
            self._busy.release()

    def spin(self):
        common.spin(self, MultiThreadedExecutor(num_threads=4, context=self.context))

    def close(self):
        self.stream.close()
        self.monitor.destroy_node()


def main(args=None):
    common.run_node(PlayerNode, args)


if __name__ == "__main__":
    main()
