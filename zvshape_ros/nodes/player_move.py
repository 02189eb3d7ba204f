"""One move of the player, from the plan to the answer (:class:`MoveRun`).

Kept apart from the node so the sequence reads top to bottom: check the rig and the
evaluator, plan, open the bag, publish the plan, stream the pre-roll and the trajectory
while watching for a cancel, a lost rig, a shutdown request, a lost evaluator or
recorder; then the end event, the report, the bag's STOP and the goal's answer. Every
path answers the goal; nothing here lets an exception reach the executor.
"""

import math
import time
import traceback

from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.msg import MoveEvent, MovePlan
from zvshape_interfaces.srv import Record
from zvshape_ros import names
from zvshape_ros.nodes import common
from zvshape_ros.nodes.stream import MoveProgram, StopRamp, program_stats


def at_time(t):
    """When ``t`` [s after the move's first sample] is, in words, for a result or status:
    ``"at t = 0.19 s"``, ``"in the pre-roll, 0.36 s before the move's start"``.

    >>> at_time(0.19), at_time(-0.36)
    ('at t = 0.19 s', "in the pre-roll, 0.36 s before the move's start")
    """
    if math.isnan(t):
        return "before the stream began"
    if t < 0:
        return f"in the pre-roll, {-t:.2f} s before the move's start"
    return f"at t = {t:.2f} s"



#: After the settle time and 5 s of the suite's clock (the report's gyro data is in), a
#: live evaluator gets this much wall time [s] more for its computation: at load 14 the
#: two-mode rig's reports took 13-30 s.
REPORT_WORK = 30.0

class MoveFailed(Exception):
    """A move that cannot go on; the message is what the action result says."""


#: Outcome of the streaming part: the terminal MoveEvent, or NOT_STARTED (stopped in the
#: pre-roll: nothing moved).
NOT_STARTED = 0
#: After a move the link to the rig was lost in, the bag goes on this long [s]: the rig's
#: own stop and the swing after it are in the bag once the link is back.
RIG_STOP_OBSERVE = 1.5
#: A rig fed the stream this long [s] whose state is still not stamped on the stream's
#: time line stamps its own clock (a driver that does not hold by stamp): not waited for.
FOLLOW_WAIT = 3.0


class MoveRun:
    """Execute one goal (``goal_handle``) or one trajectory from the topic (None)."""

    def __init__(self, node, goal_handle):
        self.node, self.goal = node, goal_handle
        self.params = node.params
        self.result = ExecuteMove.Result()
        self.move_id = 0
        self.prog = None
        self.method = "trajectory"
        self.settle = node.params["settle_time"]
        self.bag_path = ""
        self.recording = False
        self._rec_started = 0.0
        self._rec_seen = False
        self.lost = {}                 # part -> what was lost, in words
        self._rig_lost = False         # the carriage state stopped coming mid-move
        self._rec_lost_at = None       # move time the recorder's status stopped coming
        self.status = "starting"
        self._stop_ramp = None         # the unit stop ramp (_unit_stop)
        self._next_feedback = 0.0
        self.swinging = ""             # the move started with the pendulum swinging, in words

    # --- helpers ---
    def t(self):
        """Time since the move's first sample [s] (negative in the pre-roll)."""
        prog, stream = self.prog, self.node.stream
        if prog is None:
            return math.nan
        if prog.started:
            return (stream.seq - 1 - prog.start_seq) / stream.rate
        return (prog.index - prog.preroll) / stream.rate

    def lose(self, part, text):
        if part not in self.lost:
            self.lost[part] = text
            self.status = text
            self.node.get_logger().error(f"move {self.move_id}: {text}")

    def feedback(self, force=False):
        if self.goal is None:
            return
        now = time.monotonic()
        if not force and now < self._next_feedback:
            return
        self._next_feedback = now + 0.05
        fb = ExecuteMove.Feedback()
        prog = self.prog
        if prog is not None:
            fb.progress = min(1.0, prog.move_index / max(prog.planned, 1))
            fb.elapsed = prog.sent / self.node.stream.rate
            fb.setpoints_sent = prog.sent
        theta = self.node._theta.msg
        fb.angle = float(theta.angle) if theta is not None else math.nan
        fb.carriage_position = float(self.node._carriage_state()[1])
        fb.status = self.status
        self.goal.publish_feedback(fb)

    def _event(self, kind, message="", stats=None, stop_time=math.nan):
        prog = self.prog
        ev = MoveEvent()
        ev.header.stamp = common.time_msg_ns(prog.start_stamp_ns)
        ev.move_id = self.move_id
        ev.event = kind
        ev.start_seq = max(prog.start_seq, 0)
        ev.method = self.method
        ev.duration = (prog.length - prog.preroll - 1) / self.node.stream.rate
        ev.start_position = float(prog.position[prog.preroll])
        ev.distance = float(prog.position[-1] - prog.position[prog.preroll])
        ev.settle_time = self.settle
        ev.stop_time = stop_time
        ev.message = message
        if stats is not None:
            ev.setpoint_stats = stats
        self.node.event_pub.publish(ev)

    # --- the goal ---
    def execute(self):
        node, goal = self.node, self.goal.request
        kind, message = NOT_STARTED, ""
        report = None
        try:
            settle = goal.settle_time
            if not math.isfinite(settle) or settle < 0 or settle > 60:
                raise MoveFailed(f"settle_time = {settle!r}: must be in [0, 60] s "
                                 "(0 = the player's default)")
            self.settle = settle or self.params["settle_time"]
            self.status = "waiting for the rig"
            node._wait_for_rig(self.feedback)
            self._check_evaluator()
            self.status = "planning"
            move, plan, (pos, vel, acc) = node._plan(goal.move, self.feedback)
            node._check_playable(pos, vel)
            self._wait_for_rest()
            self.method = plan.method
            self.move_id = node._new_move_id()
            self.result.move_id = self.move_id
            self.prog = MoveProgram.with_preroll(
                self.move_id, node.stream.hold_position,
                int(round(self.params["pre_roll"] * node.stream.rate)), pos, vel, acc)
            self._wait_followed()
            if not goal.skip_recording:
                self._start_recording(goal.bag_name or plan.method)
            plan_msg = MovePlan(
                move_id=self.move_id, request=move, trajectory=plan.trajectory,
                mode_frequencies=plan.mode_frequencies, damping_ratios=plan.damping_ratios,
                predicted_peak=plan.predicted_peak, predicted_residual=plan.predicted_residual)
            plan_msg.header.stamp = node.get_clock().now().to_msg()
            node.plan_pub.publish(plan_msg)
            self._wait_matched()
            kind, message = self._stream_and_watch()
            if self._rig_lost:
                message = self._rig_word(message)
            if kind == MoveEvent.FINISHED:
                report = self._wait_report()
                if report is not None:
                    self._hold_settle()
        except MoveFailed as err:
            message = str(err)
            node.get_logger().error(f"move {self.move_id or '(not started)'} failed: {err}")
        except Exception as err:  # noqa: BLE001 - a goal always gets an answer
            node.get_logger().error(traceback.format_exc())
            message = f"internal error of the player: {type(err).__name__}: {err}"
        finally:
            self._stop_recording(kind, message)
        return self._answer(kind, message, report)

    def stream_ready(self, pos, vel, acc):
        """A trajectory from the topic: stream it (no plan, no recording, no report)."""
        node = self.node
        node._wait_for_rig()
        node._check_playable(pos, vel)
        self._wait_matched()
        self.move_id = node._new_move_id()
        self.prog = MoveProgram(self.move_id, pos, vel, acc)
        self._stream_and_watch()

    def _check_evaluator(self):
        """The evaluator's angle is coming (within ``rig_wait``: a just started suite)."""
        node, limit = self.node, self.params["evaluator_timeout"]
        deadline = node.suite_time.deadline(self.params["rig_wait"])
        while node._theta.age() > limit and not deadline.passed() \
                and not node._shutting_down.is_set():
            time.sleep(0.02)
            node._poll()
            self.feedback()
        age = node._theta.age()
        if age > limit:
            raise MoveFailed(f"no evaluator: no {self.node.resolved(names.THETA_TOPIC)} for "
                             f"{'ever' if math.isinf(age) else f'{age:.1f} s'}; start the "
                             "evaluator first (it reports the residual)")

    def _wait_for_rest(self):
        """Before the pre-roll: the pendulum at rest (swing amplitude below
        ``rest_amplitude_deg``, :class:`~zvshape_ros.nodes.player_rest.SwingMeter` over the
        lowest mode of the plan), waited for up to ``rest_wait``. Still swinging then: start
        and say so in the result, or refuse (``swinging_start``)."""
        node, p = self.node, self.params
        mode = min(node._modes, key=lambda m: m.fd)
        limit = math.radians(p["rest_amplitude_deg"])
        deadline = node.suite_time.deadline(p["rest_wait"])
        while True:
            node._poll()
            amp = node.swing.amplitude(1.0 / mode.fd, mode.w0)
            if amp is not None and amp < limit:
                return
            if node._shutting_down.is_set() or self.goal.is_cancel_requested:
                why = "shutdown" if node._shutting_down.is_set() else "cancel"
                raise MoveFailed(f"{why} requested while waiting for the pendulum to come to "
                                 "rest: nothing moved")
            if deadline.passed():
                break
            self.status = ("waiting for the pendulum to come to rest" if amp is None else
                           f"waiting for the pendulum to come to rest (swinging "
                           f"{math.degrees(amp):.2f} deg, at rest below {p['rest_amplitude_deg']:g} deg)")
            time.sleep(0.02)
            self.feedback()
        if amp is None:
            swing = (f"the swing unknown ({node.resolved(names.THETA_TOPIC)} seen for "
                     f"{node.swing.seen_for():.2f} s, less than the mode's period "
                     f"{1.0 / mode.fd:.2f} s)")
        else:
            swing = (f"the pendulum swinging {math.degrees(amp):.2f} deg (at rest below "
                     f"rest_amplitude_deg = {p['rest_amplitude_deg']:g} deg)")
        waited = f"rest_wait = {p['rest_wait']:g} s"
        if p["swinging_start"] == "refuse":
            raise MoveFailed(f"not starting with {swing} after {waited} (swinging_start = "
                             "refuse): nothing moved")
        self.swinging = (f"started with {swing} after {waited}: the residual includes that "
                         "swing")
        node.get_logger().warning(self.swinging)

    # --- recording ---
    def _start_recording(self, label):
        node = self.node
        self.status = "opening the bag"
        rec = node._call(node.record_client, Record.Request(
            command=Record.Request.START, move_id=self.move_id, label=label),
            "the recorder service", attempts=2, on_wait=self.feedback)  # idempotent by move_id
        if not rec.success:
            raise MoveFailed(f"recorder refused to start: {rec.message}")
        self.bag_path, self.recording = rec.bag_path, True
        self._rec_started = node.suite_time.now()
        if rec.message:
            node.get_logger().warning(f"recorder: {rec.message}")

    def _wait_followed(self):
        """Before the recording starts: the stream reaches every subscriber, and the rig's
        state is stamped on the stream's time line (:meth:`PlayerNode.rig_follows`), so
        that the bag's stamps do not jump back where the rig switched from its own clock.

        A rig that stays off the time line for ``FOLLOW_WAIT`` s after the match (a driver
        that stamps its own clock, as real ones may) is remembered as such, with a warning
        once, and not waited for again."""
        node = self.node
        self._wait_matched()
        if node.to_controller or node.rig_own_clock:
            return
        deadline = node.suite_time.deadline(FOLLOW_WAIT)
        while not node.rig_follows() and not deadline.passed() \
                and not node._shutting_down.is_set():
            time.sleep(0.01)
            self.feedback()
        if not node.rig_follows() and not node._shutting_down.is_set():
            node.rig_own_clock = True
            node.get_logger().warning(
                f"the rig's {node.resolved(node.carriage_topic)} is not stamped on the "
                f"setpoint stream's time line {FOLLOW_WAIT:g} s after the stream reached it: "
                "it stamps its own clock (bags of its moves are on that clock); not waiting "
                "for it again")

    def _wait_matched(self):
        """Our side of the match with every subscriber of the stream the graph knows (the
        rig's, the recorder's raw one), and with one at least, within ``service_timeout``.

        The stream is volatile: a sample published before a subscription matched is not
        delivered to it. A rig whose state the player gets may still not be matched the
        other way (discovery runs per endpoint; seen on a loaded machine: the rig got a
        move from its middle and refused the 31 mm step)."""
        node = self.node
        topic = node.stream_topic

        def matched():
            return node.stream.subscription_count() >= max(1, node.count_subscribers(topic))
        deadline = node.suite_time.deadline(self.params["service_timeout"])
        while not matched() and not deadline.passed() and not node._shutting_down.is_set():
            time.sleep(0.01)
            self.feedback()
        if not matched():
            raise MoveFailed(
                f"{node.resolved(topic)} is matched to {node.stream.subscription_count()} of "
                f"the {node.count_subscribers(topic)} subscriptions the graph knows within "
                f"service_timeout = {self.params['service_timeout']:g} s: the rig (or "
                "controller) would not get the move; nothing moved")

    def _watch_recorder(self):
        if not self.recording or ("recorder" in self.lost and self._rec_lost_at is None):
            return
        polled = self.node._recorder
        st = polled.msg
        if st is not None and st.move_id == self.move_id and polled.seen >= self._rec_started:
            self._rec_seen = True
            if st.error:
                self.lose("recorder", f"recording failed {at_time(self.t())}: {st.error}")
                return
            if not st.recording:
                self.lose("recorder", f"the recorder stopped recording {at_time(self.t())} "
                                      f"(bag {self.bag_path})")
                return
        timeout = self.params["recorder_timeout"]
        age = polled.age() if self._rec_seen else \
            self.node.suite_time.now() - self._rec_started - 1.0
        if self._rec_lost_at is not None and age < timeout and st is not None \
                and st.move_id == self.move_id and st.recording:
            # the same recording is alive again: it was the network, not the recorder
            gap = self.t() - self._rec_lost_at
            self.lost["recorder"] = (
                f"link to the recorder lost {at_time(self._rec_lost_at)} for {gap:.1f} s "
                f"(no {self.node.resolved(names.RECORDER_STATUS_TOPIC)} meanwhile; the recording went on): the bag "
                f"{self.bag_path} may lack what was sent meanwhile")
            self._rec_lost_at = None
            return
        if age > timeout:
            status = self.node.resolved(names.RECORDER_STATUS_TOPIC)
            if "recorder" not in self.lost and self._rec_seen:
                self._rec_lost_at = self.t() - age
            self.lose("recorder", f"the recorder was lost {at_time(self.t())} (no "
                                  f"{status} for {timeout:g} s): the bag "
                                  f"{self.bag_path} lacks what came after")

    def _watch_evaluator(self):
        node = self.node
        if "evaluator" in self.lost or self._rig_lost \
                or node.rig_age() > self.params["rig_timeout"]:
            return  # no gyro without the rig (or the link to it): not the evaluator's fault
        age = node._theta.age()
        if age > self.params["evaluator_timeout"]:
            theta = self.node.resolved(names.THETA_TOPIC)
            self.lose("evaluator", f"the evaluator was lost {at_time(self.t())} (no "
                                   f"{theta} for {age:.1f} s): the move is not evaluated")

    def _stop_recording(self, kind, message):
        if not self.recording:
            return
        prog, node = self.prog, self.node
        outcome = {MoveEvent.FINISHED: "finished", MoveEvent.CANCELLED: "cancelled",
                   MoveEvent.ABORTED: "aborted", MoveEvent.STOPPED: "stopped"}.get(kind, "failed")
        notes = [message] + [text for text in self.lost.values() if text != message]
        if any(notes):
            outcome += ": " + "; ".join(n for n in notes if n)
        end_ns = 0
        if prog is not None and prog.started:
            moved = (prog.length - prog.preroll - 1) / node.stream.rate
            # a finished move is recorded to the end of its settle time (or as far as it
            # got: a cancel or shutdown while holding); a rig that stopped on its own (the
            # link lost) is recorded while it stops
            observe = (min(self.settle, max(self.t() - moved, 0.05)) if kind == MoveEvent.FINISHED
                       else RIG_STOP_OBSERVE if self._rig_lost else 0.05)
            end_ns = prog.start_stamp_ns + int(round((moved + observe) * 1e9))
        try:
            self.status = "closing the bag"
            rec = node._call(node.record_client, Record.Request(
                command=Record.Request.STOP, move_id=self.move_id,
                end_stamp=common.time_msg_ns(end_ns), outcome=outcome), "the recorder service",
                attempts=2, on_wait=self.feedback)
            if not rec.success:
                self.lose("recorder", f"recording failed: {rec.message}")
            elif rec.message and kind == MoveEvent.FINISHED:
                self.lose("recorder", f"the bag {self.bag_path} is incomplete: {rec.message}")
        except MoveFailed as err:
            self.lose("recorder", f"recording failed: {err}; the bag {self.bag_path} may lack "
                                  "its end and metadata.yaml")

    # --- streaming ---
    def _stream_and_watch(self):
        """Stream the program; returns (terminal event kind or NOT_STARTED, message)."""
        node = self.node
        self._unit_stop()
        # the stream's view of the program (another process's, with stream_process)
        prog = self.prog = node.stream.play(self.prog)
        self.status = "pre-roll" if prog.preroll else "moving"
        kind, message, published_start = None, "", False
        stop_time = math.nan
        while True:
            finished = prog.done.wait(0.01)
            if prog.started and not published_start:
                self._event(MoveEvent.STARTED)
                published_start = True
                if kind is None:
                    self.status = "moving"
            if finished:
                break
            if kind is None:
                kind, message = self._why_stop()
                if kind is not None:
                    stop_time = self.t()
                    self.status = f"stopping: {message}"
                    node.get_logger().warning(f"move {self.move_id}: {message}; stopping with "
                                              "a shaped ramp")
                    self._splice_stop()
            if self.goal is not None:
                self._watch_evaluator()
                self._watch_recorder()
            self.feedback()
        if not prog.started:
            return NOT_STARTED, message + "; the move had not started: nothing moved"
        if kind is None:
            kind = MoveEvent.FINISHED
        else:
            message += "; carriage brought to rest with a shaped ramp"
        self.status = "settling" if kind == MoveEvent.FINISHED else self.status
        self._event(kind, message, program_stats(prog, node.stream.period_ns), stop_time)
        self.feedback(force=True)
        return kind, message

    def _why_stop(self):
        node = self.node
        if self.goal is not None and self.goal.is_cancel_requested:
            return MoveEvent.CANCELLED, f"cancel requested {at_time(self.t())}"
        if node._shutting_down.is_set():
            return MoveEvent.STOPPED, f"shutdown requested {at_time(self.t())}"
        age = node.rig_age()
        if age > self.params["rig_timeout"]:
            carriage = node.resolved(node.carriage_topic)
            self._rig_lost = True
            return MoveEvent.ABORTED, (f"link to the rig lost {at_time(self._rig_last_t(age))}: no "
                                       f"{carriage} for {age:.2f} s (the rig stopped or "
                                       "restarted, or the network to it is down)")
        lag = node.rig_lag()
        if lag > node.rig_lag_limit():
            return MoveEvent.ABORTED, (f"the rig's state is {lag:.2f} s behind the stream at "
                                       f"t = {self.t():.2f} s (more than "
                                       f"{node.rig_lag_limit():g} s): the machine is too "
                                       "slow for the realtime rig, which applies the setpoints "
                                       "late")
        return None, ""

    def _rig_last_t(self, age):
        """The move's time when the rig was last heard of: on a lockstep rig's clock (which
        stands still once it is gone, and with it the move's time) from its newest state's
        stamp (the setpoint it applied, stamped a period later); on the wall clock the
        move's time ``age`` ago (a realtime rig's states lag by its latency budget)."""
        node, prog = self.node, self.prog
        msg = node._carriage.msg
        if msg is not None and prog is not None and prog.started and node._sim_time \
                and node.rig_follows():
            stamp = common.stamp_ns(msg.header.stamp)
            return (stamp - prog.start_stamp_ns - node.stream.period_ns) * 1e-9
        return self.t() - age

    def _splice_stop(self):
        """Splice a ramp to rest a little ahead of the loop (no jump in position or velocity).

        The ramp starts from the planned state at the splice sample, ``lead`` ahead of the
        sample being sent; if the design took longer than that, try again further ahead.
        """
        prog, stream = self.prog, self.node.stream
        ramp = self._unit_stop()
        for lead in (0.02, 0.1, 0.5):
            at = min(prog.index + int(lead * stream.rate), prog.length - 1)
            if stream.replace(prog, at, ramp.from_state(prog.position[at], prog.velocity[at])):
                return True
        return False

    def _unit_stop(self):
        """This move's :class:`~zvshape_ros.nodes.stream.StopRamp`, designed once, before
        the move streams: a cancel on a busy machine is spliced at once."""
        if self._stop_ramp is None:
            self._stop_ramp = StopRamp(self.node._modes, self.params["stop_time"],
                                       self.node.stream.rate)
        return self._stop_ramp

    def _rig_word(self, message):
        """The rig was lost mid-move: wait (``rig_wait``) for what the rig says of the move
        once the link is back (its watchdog's stop, on ``rig/move_stats``)."""
        node = self.node
        deadline = node.suite_time.deadline(self.params["rig_wait"])
        self.status = f"{message}; waiting for the rig to say what it did"
        while not deadline.passed() and not node._shutting_down.is_set():
            stats = node._rig_stats.get(self.move_id)
            if stats is not None:
                return message + (f"; the rig reports: {stats.message}" if stats.message else
                                  "; the rig reports the move ran to its end")
            time.sleep(0.02)
            self.feedback()
        back = node.rig_age() <= self.params["rig_timeout"]
        return message + ("; the rig is back but said nothing of the move" if back else
                          f"; no word from the rig within {self.params['rig_wait']:g} s")

    # --- after the move ---
    def _wait_report(self):
        """The evaluator's report for this move, or None (cancel, shutdown, lost, timeout)."""
        node = self.node
        deadline = node.suite_time.deadline(self.settle + 5.0)
        working = None          # wall-clock end of the evaluator's work, once the data is in
        while True:
            with node._report_cv:
                if self.move_id in node._reports:
                    return node._reports.pop(self.move_id)
                node._report_cv.wait(0.05)
            if self.goal.is_cancel_requested or node._shutting_down.is_set():
                return None
            self._watch_evaluator()
            self._watch_recorder()
            if "evaluator" in self.lost:
                return None
            if deadline.passed():
                # the gyro data is in; what is left is the evaluator's computation, CPU work
                # on the wall clock (as the shaper's design_timeout), which a busy machine
                # stretches: a live evaluator gets REPORT_WORK more
                working = working or time.monotonic() + REPORT_WORK
                if time.monotonic() > working:
                    return None
            self.feedback()

    def _hold_settle(self):
        """Hold at rest, recording, to the end of the move's settle time.

        The evaluator reports after its residual window, which may be shorter than the
        settle time the goal asked for; the bag still gets the whole settle (a free decay
        that ``zvshape identify`` fits). Ends early on a cancel, a shutdown or a lost recorder.
        """
        prog, node = self.prog, self.node
        end = (prog.length - prog.preroll - 1) / node.stream.rate + self.settle
        while self.t() < end:
            if self.goal.is_cancel_requested or node._shutting_down.is_set():
                return
            self._watch_recorder()
            if "recorder" in self.lost:
                return
            time.sleep(0.02)
            self.feedback()

    def _answer(self, kind, message, report):
        node, goal, result = self.node, self.goal, self.result
        prog = self.prog
        result.bag_path = self.bag_path
        if prog is not None:
            result.setpoint_stats = program_stats(prog, node.stream.period_ns)
        if report is not None:
            result.report = report
            result.residual_amplitude = report.residual_amplitude
            result.residual_peak = report.residual_peak
            result.peak_transient = report.peak_transient
            result.setpoint_stats = report.setpoint_stats
        problems = [message] if message else []
        cancelled = kind == MoveEvent.CANCELLED
        if kind == MoveEvent.FINISHED and report is None:
            if goal.is_cancel_requested:
                cancelled = True
                problems.append("cancel requested during the settle phase: the move had "
                                "finished, its report was not awaited")
            elif node._shutting_down.is_set():
                problems.append(f"shutdown requested during the settle phase "
                                f"{at_time(self.t())}: the move had finished, not evaluated")
            elif "evaluator" not in self.lost:
                report_topic = self.node.resolved(names.REPORT_TOPIC)
                problems.append(f"move streamed but no {report_topic} for move "
                                f"{self.move_id} within settle_time + 5 s and {REPORT_WORK:g} s "
                                "of the evaluator's work: is the evaluator running?")
        elif report is not None and not math.isfinite(report.residual_amplitude):
            problems.append(f"move streamed but not evaluated: {report.message}")
        if report is not None and report.setpoint_stats.missing:
            st = report.setpoint_stats
            problems.append(f"the rig missed {st.missing} of {st.planned} setpoints (received "
                            f"{st.received}; late or lost on the way: is the link fast "
                            "enough?)")
            said = self.node._rig_stats.get(self.move_id)
            if said is not None and said.message and said.message not in "; ".join(problems):
                problems.append(f"the rig reports: {said.message}")   # its own stop
        problems += [text for text in self.lost.values() if text not in problems]
        result.success = kind == MoveEvent.FINISHED and not problems
        # a swinging start is said, not failed: the move ran as asked (swinging_start)
        result.message = "; ".join(problems + ([self.swinging] if self.swinging else []))
        if result.success:
            goal.succeed()
        elif cancelled and goal.is_cancel_requested:
            goal.canceled()
        else:
            goal.abort()
        self.status = result.message or "succeeded"
        return result
