"""One move of the player as a state machine (:class:`Move`), stepped by one timer.

The states, in order (each waits within its own deadline, from the parameter table):

============  ====================================================================
``rig``       a fresh carriage state at rest that agrees with the hold, a stream on
              time, a realtime rig not too far behind it (``rig_wait``)
``evaluator`` the evaluator's angle is coming (``rig_wait``)
``plan``      the shaper's ``PlanMove`` (``service_wait``, ``service_timeout``, 2 calls)
``rest``      the pendulum at rest (``rest_wait``, ``swinging_start``)
``match``     the stream reaches every subscriber the graph knows (``service_timeout``)
``follow``    the rig's state is stamped on the stream's time line (:data:`FOLLOW_WAIT`)
``record``    the recorder's START (``service_wait``, ``service_timeout``, 2 calls)
``rematch``   ``match`` again (the recorder's own subscription)
``stream``    the pre-roll and the trajectory; a cancel, a shutdown, a lost or lagging
              rig splice a stop ramp; a lost evaluator or recorder is noted
``rig_word``  the rig was lost mid-move: what it says of the move (``rig_wait``)
``report``    the evaluator's report (``settle_time`` + :data:`REPORT_AFTER`, then
              :data:`REPORT_WORK` of wall time)
``settle``    hold, recording, to the end of the settle time
``close``     the recorder's STOP
``done``      the goal answered (:attr:`Move.result`)
============  ====================================================================

A cancel or a shutdown before the stream ends the move at once ("nothing moved"); a
failure in any state goes to ``close`` (a bag that was opened is closed) and then the
answer. Every outcome is a code of ``ExecuteMove.Result`` (:class:`MoveFailed`).

The machine touches no ROS entity itself: the node hands it a read-only ``view`` of what
it observes, a ``port`` for its services and topics, the setpoint output and its clocks
(:mod:`zvshape_ros.nodes.player.ports` documents both). Each call of :meth:`Move.step`
does the present state's work and returns at once, so the tests step it on a fake clock
with a fake output, as ros2_controllers' tests step ``update()``.
"""

import math
import traceback

from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.msg import MoveEvent, MovePlan
from zvshape_interfaces.srv import PlanMove, Record
from zvshape_ros import names, shaping
from zvshape_ros.nodes import common, trajmsg
from zvshape_ros.nodes.player.outcome import (REPORT_AFTER, REPORT_WORK, answer, bag_stop,
                                               publish_event, stop_reason, watch_evaluator,
                                               watch_recorder)
from zvshape_ros.nodes.player.ports import MoveFailed, ServiceCall
from zvshape_ros.nodes.player.stream import MoveProgram, StopRamp, program_stats

R = ExecuteMove.Result

#: A carriage slower than this at the plan's start and end is at rest [m/s].
REST_SPEED = 1e-4
#: At rest for a move to start: slower than this [m/s] (a PI carriage at rest limit-cycles
#: by an encoder count or two, +-0.3 mm/s seen).
SYNC_REST_SPEED = 2e-3
#: A stream whose newest tick went out later than this [s] is catching up a backlog (a
#: machine too busy for the realtime rig): no move starts until it is on time again.
ON_TIME = 0.01
#: A rig fed the stream this long [s] whose state is still not stamped on the stream's
#: time line stamps its own clock (a driver that does not hold by stamp): not waited for.
FOLLOW_WAIT = 3.0
#: Once shutdown is requested, every wait ends this long after the request [s, wall],
#: whatever the simulation's pace: the goal is answered and the process gone within
#: common.DRAIN_TIMEOUT, below the 5 s after which launch escalates.
SHUTDOWN_WAIT = 2.5
#: Feedback goes out at most this often [s, wall].
FEEDBACK_PERIOD = 0.05

#: Outcome of the streaming part when stopped in the pre-roll: nothing moved.
NOT_STARTED = 0
#: The states before the stream: a cancel or shutdown there ends the move, nothing moved.
BEFORE_STREAM = ("rig", "evaluator", "plan", "rest", "match", "follow", "record", "rematch")


class Move:
    """One goal (``goal``, a ``ServerGoalHandle``) or one ready trajectory from the topic
    (``goal`` None, ``ready`` its (position, velocity, acceleration) arrays), stepped by
    :meth:`step` until :attr:`done`.

    ``view``, ``port``: see :mod:`zvshape_ros.nodes.player.ports`; ``output``: the
    setpoint output; ``time``: a :class:`~zvshape_ros.nodes.suite_time.SuiteTime`;
    ``wall``: the steady clock [s] (feedback, the shutdown and report allowances).
    """

    def __init__(self, view, port, output, params, time, wall, goal=None, ready=None):
        self.view, self.port, self.out, self.params = view, port, output, params
        self.time, self.wall, self.goal, self.ready = time, wall, goal, ready
        self.log = port.logger
        self.result = R()
        self.state, self.status = None, "starting"
        self.trail = []                # the states entered, in order
        self.done = False
        self.move_id = 0
        self.prog = None
        self.method = "trajectory"
        self.settle = params["settle_time"]
        self.bag_path, self.recording = "", False
        self.rec_started, self.rec_seen, self.rec_lost_at = 0.0, False, None
        self.lost = {}                 # part -> (code, what was lost, in words)
        self.failure = None            # (code, text, field): why the move ended early
        self.kind = NOT_STARTED        # the stream's terminal MoveEvent kind
        self.report = None
        self.swinging = ""             # the move started with the pendulum swinging, in words
        self.rig_lost = False
        self._stop_ramp = None
        self._next_feedback = 0.0
        self._deadline = self._call = self._planned = None
        self._stop_kind, self._stop_time, self._published_start = None, math.nan, False
        self._working = None
        self._after_match = "stream"

    # --- the loop ---
    def step(self):
        """Do the present state's work once; True once the move is over."""
        if self.done:
            return True
        try:
            if self.state is None:
                self._go("rig")
            self._checked()
            nxt = getattr(self, "_" + self.state)()
            if nxt is not None:
                self._go(nxt)
        except MoveFailed as err:
            self._fail(err.code, str(err), err.field)
        except Exception as err:  # noqa: BLE001 - a goal always gets an answer
            self.log.error(traceback.format_exc())
            self._fail(R.INTERNAL_ERROR, f"internal error of the player: {type(err).__name__}: "
                                         f"{err}")
        self.feedback()
        return self.done

    def _checked(self):
        """What ends a move in any state before the stream: a cancel, a shutdown."""
        if self.state not in BEFORE_STREAM:
            return
        if self.view.shutting_down():
            raise MoveFailed(R.SHUTDOWN, f"shutdown requested while {self.status}: nothing "
                                         "moved")
        if self.goal is not None and self.goal.is_cancel_requested:
            raise MoveFailed(R.CANCELLED, f"cancel requested while {self.status}: nothing moved")

    def _go(self, state):
        self.state = state
        self.trail.append(state)
        enter = getattr(self, "_enter_" + state, None)
        if enter is not None:
            enter()

    def _fail(self, code, text, field=""):
        self.failure = self.failure or (code, text, field)
        self.log.error(f"move {self.move_id or '(not started)'} failed: {text}")
        if self.state in ("close", "done"):
            self._go("done")
        else:
            self._go("close")

    def expired(self, deadline):
        """``deadline`` passed, or shutdown requested SHUTDOWN_WAIT of wall time ago."""
        if deadline.passed():
            return True
        since = self.view.shutdown_since()
        return since is not None and self.wall() - since > SHUTDOWN_WAIT

    def t(self):
        """Time since the move's first sample [s] (negative in the pre-roll)."""
        prog, out = self.prog, self.out
        if prog is None:
            return math.nan
        if prog.started:
            return (out.seq - 1 - prog.start_seq) / out.rate
        return (prog.index - prog.preroll) / out.rate

    def lose(self, part, code, text):
        if part not in self.lost:
            self.lost[part] = (code, text)
            self.status = text
            self.log.error(f"move {self.move_id}: {text}")

    def feedback(self, force=False):
        if self.goal is None or self.done:
            return
        now = self.wall()
        if not force and now < self._next_feedback:
            return
        self._next_feedback = now + FEEDBACK_PERIOD
        fb = ExecuteMove.Feedback()
        prog = self.prog
        if prog is not None:
            fb.progress = min(1.0, prog.move_index / max(prog.planned, 1))
            fb.elapsed = prog.sent / self.out.rate
            fb.setpoints_sent = prog.sent
        fb.angle = float(self.view.theta()[1])
        fb.carriage_position = float(self.view.carriage()[1])
        fb.status = self.status
        self.goal.publish_feedback(fb)

    # --- before the stream ---
    def _enter_rig(self):
        self.status = "waiting for the rig"
        self._deadline = self.time.deadline(self.params["rig_wait"])
        if self.goal is not None:
            settle = self.goal.request.settle_time
            if not math.isfinite(settle) or settle < 0 or settle > 60:
                raise MoveFailed(R.INVALID_GOAL, f"settle_time = {settle!r}: must be in [0, 60] s "
                                                 "(0 = the player's default)", "settle_time")
            self.settle = settle or self.params["settle_time"]

    def _rig(self):
        p, view = self.params, self.view
        off = view.sync_hold()
        age, pos, vel = view.carriage()
        lag, limit = view.rig_lag(), view.rig_lag_limit()
        late = view.stream_late()
        if age <= p["rig_timeout"] and off <= p["sync_tolerance"] and abs(vel) <= SYNC_REST_SPEED \
                and late <= ON_TIME and lag <= limit:
            return "evaluator" if self.goal is not None else self._playable(*self.ready)
        if not self.expired(self._deadline):
            return None
        wait = f"{p['rig_wait']:g} s (rig_wait) after the goal came"
        if age > p["rig_timeout"]:
            raise MoveFailed(R.NO_RIG, f"no rig: no {view.resolved(view.carriage_topic)} received "
                             f"for {'ever' if math.isinf(age) else f'{age:.1f} s'}"
                             + ("" if self.out.hold_position is not None else
                                " (the player streams nothing before it knows where the "
                                "carriage is)")
                             + "; start the rig simulator (or the rig driver) first")
        if lag > limit:
            raise MoveFailed(R.RIG_TOO_SLOW, f"the rig's state is {lag:.2f} s behind the stream "
                             f"(more than {limit:g} s) {wait}: the machine is too slow for the "
                             "realtime rig; not moving until it keeps up")
        if abs(vel) > SYNC_REST_SPEED:
            raise MoveFailed(R.RIG_NOT_READY, f"the carriage still moves at {vel:.4f} m/s {wait}: "
                                              "not starting a move from motion")
        if late > ON_TIME:
            raise MoveFailed(R.RIG_NOT_READY, f"the setpoint stream runs {late * 1e3:.0f} ms behind "
                             f"its deadlines (more than {ON_TIME * 1e3:g} ms) {wait}: the machine "
                             "is too busy for the realtime rig; not moving until the stream is "
                             "on time")
        raise MoveFailed(R.RIG_NOT_READY, f"the carriage is at {pos:.5f} m but the player holds "
                         f"{self.out.hold_position:.5f} m (more than sync_tolerance "
                         f"{p['sync_tolerance']:g} m apart, and not at rest): not moving until "
                         "the two agree")

    def _enter_evaluator(self):
        self.status = "waiting for the evaluator"
        self._deadline = self.time.deadline(self.params["rig_wait"])

    def _evaluator(self):
        age, limit = self.view.theta()[0], self.params["evaluator_timeout"]
        if age <= limit:
            return "plan"
        if not self.expired(self._deadline):
            return None
        raise MoveFailed(R.NO_EVALUATOR, f"no evaluator: no {self.view.resolved(names.THETA_TOPIC)} "
                         f"for {'ever' if math.isinf(age) else f'{age:.1f} s'}; start the "
                         "evaluator first (it reports the residual)")

    def _enter_plan(self):
        self.status = "planning"
        request = PlanMove.Request()
        request.move = self.goal.request.move
        request.move.start_position = self.out.hold_position
        request.move.sample_rate = self.out.rate
        request.arrays_only = True     # no message per sample: answered in milliseconds
        self._call = ServiceCall(self, self.port.plan_client, request, "the shaper service",
                                 R.SHAPER_UNAVAILABLE)

    def _plan(self):
        plan = self._call.poll()
        if plan is None:
            return None
        if not plan.success:
            raise MoveFailed(R.PLAN_REFUSED, f"shaper refused the move: {plan.message}",
                             plan.field)
        if plan.mode_frequencies:
            self.port.set_modes([shaping.Mode.from_damped(f, z) for f, z in
                                 zip(plan.mode_frequencies, plan.damping_ratios)])
        try:
            t, pos, vel, acc = trajmsg.arrays_from_plan(plan)
        except ValueError as err:
            raise MoveFailed(R.INTERNAL_ERROR, f"the shaper's plan is unusable: {err}") from None
        # the MovePlan topic (and its bag) carries the points
        stamp = plan.trajectory.header.stamp
        plan.trajectory = trajmsg.trajectory_to_msg(t, pos, vel, acc)
        plan.trajectory.header.stamp = stamp
        self._planned, self.method = (self._call.request.move, plan, (pos, vel, acc)), plan.method
        self._check_playable(pos, vel)
        return "rest"

    def _check_playable(self, pos, vel):
        hold, tol = self.out.hold_position, self.params["sync_tolerance"]
        if abs(pos[0] - hold) > tol:
            raise MoveFailed(R.NOT_PLAYABLE, f"points[0].positions = {pos[0]:.5f} m: must start at "
                             f"the held position {hold:.5f} m (within sync_tolerance {tol:g} m)")
        for k in (0, -1):
            if abs(vel[k]) > REST_SPEED:
                raise MoveFailed(
                    R.NOT_PLAYABLE, f"velocity at the {'start' if k == 0 else 'end'} = "
                    f"{vel[k]:.4g} m/s: must be 0 (a move goes from rest to rest; a use = "
                    "acceleration design changes the velocity by velocity_change and ends moving)")

    def _playable(self, pos, vel, acc):
        """A ready trajectory from the topic: checked, then matched and streamed."""
        self._check_playable(pos, vel)
        self.move_id = self.port.new_move_id()
        self.prog = MoveProgram(self.move_id, pos, vel, acc)
        self._after_match = "stream"
        return "match"

    def _enter_rest(self):
        self.status = "waiting for the pendulum to come to rest"
        self._deadline = self.time.deadline(self.params["rest_wait"])

    def _rest(self):
        """The pendulum at rest (swing amplitude below ``rest_amplitude_deg`` over the
        lowest mode of the plan), waited for up to ``rest_wait``; still swinging then:
        start and say so in the result, or refuse (``swinging_start``)."""
        p, view = self.params, self.view
        mode = min(view.modes(), key=lambda m: m.fd)
        limit = math.radians(p["rest_amplitude_deg"])
        amp = view.swing_amplitude(1.0 / mode.fd, mode.w0)
        if amp is None or amp >= limit:
            if not self.expired(self._deadline):
                if amp is not None:
                    self.status = (f"waiting for the pendulum to come to rest (swinging "
                                   f"{math.degrees(amp):.2f} deg, at rest below "
                                   f"{p['rest_amplitude_deg']:g} deg)")
                return None
            if amp is None:
                swing = (f"the swing unknown ({view.resolved(names.THETA_TOPIC)} seen for "
                         f"{view.swing_seen_for():.2f} s, less than the mode's period "
                         f"{1.0 / mode.fd:.2f} s)")
            else:
                swing = (f"the pendulum swinging {math.degrees(amp):.2f} deg (at rest below "
                         f"rest_amplitude_deg = {p['rest_amplitude_deg']:g} deg)")
            waited = f"rest_wait = {p['rest_wait']:g} s"
            if p["swinging_start"] == "refuse":
                raise MoveFailed(R.SWINGING, f"not starting with {swing} after {waited} "
                                             "(swinging_start = refuse): nothing moved")
            self.swinging = (f"started with {swing} after {waited}: the residual includes "
                             "that swing")
            self.log.warning(self.swinging)
        _, _, (pos, vel, acc) = self._planned
        self.move_id = self.port.new_move_id()
        self.result.move_id = self.move_id
        self.prog = MoveProgram.with_preroll(
            self.move_id, self.out.hold_position,
            int(round(self.params["pre_roll"] * self.out.rate)), pos, vel, acc)
        self._after_match = "follow"
        return "match"

    def _enter_match(self):
        self.status = "waiting for the stream to reach the rig"
        self._deadline = self.time.deadline(self.params["service_timeout"])

    def _match(self):
        """Our side of the match with every subscriber of the stream the graph knows (the
        rig's, the recorder's raw one), and with one at least, within ``service_timeout``.
        The stream is volatile: a sample published before a subscription matched is not
        delivered to it (a rig that got a move from its middle refuses the step)."""
        ours, known = self.view.matched()
        if ours >= max(1, known):
            return self._after_match
        if not self.expired(self._deadline):
            return None
        raise MoveFailed(R.NOT_MATCHED, f"{self.view.resolved(self.view.stream_topic)} is matched "
                         f"to {ours} of the {known} subscriptions the graph knows within "
                         f"service_timeout = {self.params['service_timeout']:g} s: the rig (or "
                         "controller) would not get the move; nothing moved")

    _enter_rematch = _enter_match
    _rematch = _match

    def _enter_follow(self):
        self._deadline = self.time.deadline(FOLLOW_WAIT)

    def _follow(self):
        """The rig's state stamped on the stream's time line, so that the bag's stamps do
        not jump back where the rig switched from its own clock. A rig that stays off it
        for FOLLOW_WAIT (a driver that stamps its own clock) is remembered as such, with a
        warning once, and not waited for again."""
        view = self.view
        if view.to_controller or view.rig_own_clock or view.rig_follows():
            return "record"
        if not self.expired(self._deadline):
            return None
        self.port.mark_rig_own_clock()
        self.log.warning(f"the rig's {view.resolved(view.carriage_topic)} is not stamped on the "
                         f"setpoint stream's time line {FOLLOW_WAIT:g} s after the stream reached "
                         "it: it stamps its own clock (bags of its moves are on that clock); not "
                         "waiting for it again")
        return "record"

    def _enter_record(self):
        self._call = None
        if not self.goal.request.skip_recording:
            self.status = "opening the bag"
            self._call = ServiceCall(self, self.port.record_client, Record.Request(
                command=Record.Request.START, move_id=self.move_id,
                label=self.goal.request.bag_name or self.method),
                "the recorder service", R.RECORDER_FAILED)   # idempotent by move_id

    def _record(self):
        if self._call is not None:
            rec = self._call.poll()
            if rec is None:
                return None
            if not rec.success:
                raise MoveFailed(R.RECORDER_FAILED, f"recorder refused to start: {rec.message}")
            self.bag_path, self.recording = rec.bag_path, True
            self.rec_started = self.time.now()
            if rec.message:
                self.log.warning(f"recorder: {rec.message}")
        move, plan, _ = self._planned
        self.port.publish_plan(MovePlan(
            move_id=self.move_id, request=move, trajectory=plan.trajectory,
            mode_frequencies=plan.mode_frequencies, damping_ratios=plan.damping_ratios,
            predicted_peak=plan.predicted_peak, predicted_residual=plan.predicted_residual))
        self._after_match = "stream"
        return "rematch"

    # --- the stream ---
    def _enter_stream(self):
        self._unit_stop()    # designed before the move streams: a cancel is spliced at once
        self.prog = self.out.play(self.prog)   # the output's view of the program
        self.status = "pre-roll" if self.prog.preroll else "moving"

    def _stream(self):
        prog = self.prog
        finished = prog.done.is_set()
        if prog.started and not self._published_start:
            publish_event(self, MoveEvent.STARTED)
            self._published_start = True
            if self._stop_kind is None:
                self.status = "moving"
        if not finished:
            if self._stop_kind is None:
                kind, message = stop_reason(self)
                if kind is not None:
                    self._stop_kind, self._stop_time = kind, self.t()
                    self.status = f"stopping: {message}"
                    self.log.warning(f"move {self.move_id}: {message}; stopping with a shaped "
                                     "ramp")
                    self._splice_stop()
            if self.goal is not None:
                watch_evaluator(self)
                watch_recorder(self)
            return None
        if not prog.started:
            code, text, _ = self.failure or (R.INTERNAL_ERROR, "the stream ended", "")
            self.failure = (code, text + "; the move had not started: nothing moved", "")
        elif self._stop_kind is None:
            self.kind = MoveEvent.FINISHED
        else:
            self.kind = self._stop_kind
            code, text, _ = self.failure
            self.failure = (code, text + "; carriage brought to rest with a shaped ramp", "")
        if prog.started:
            publish_event(self, self.kind, self.failure[1] if self.failure else "",
                        program_stats(prog, self.out.period_ns), self._stop_time)
        if self.goal is None:
            return "done"
        self.status = "settling" if self.kind == MoveEvent.FINISHED else self.status
        self.feedback(force=True)
        if self.rig_lost:
            return "rig_word"
        return "report" if self.kind == MoveEvent.FINISHED else "close"

    def _splice_stop(self):
        """Splice a ramp to rest a little ahead of the loop (no jump in position or
        velocity), from the planned state at the splice sample; if the splice came too
        late for that sample, further ahead."""
        prog, out = self.prog, self.out
        ramp = self._unit_stop()
        for lead in (0.02, 0.1, 0.5):
            at = min(prog.index + int(lead * out.rate), prog.length - 1)
            if out.replace(prog, at, ramp.from_state(prog.position[at], prog.velocity[at])):
                return True
        return False

    def _unit_stop(self):
        """This move's :class:`~zvshape_ros.nodes.player.stream.StopRamp`, designed once."""
        if self._stop_ramp is None:
            self._stop_ramp = StopRamp(self.view.modes(), self.params["stop_time"], self.out.rate)
        return self._stop_ramp

    def _cancel_or_shutdown(self):
        return self.goal.is_cancel_requested or self.view.shutting_down()

    # --- after the stream ---
    def _enter_rig_word(self):
        self._deadline = self.time.deadline(self.params["rig_wait"])
        self.status = f"{self.failure[1]}; waiting for the rig to say what it did"

    def _rig_word(self):
        """The rig was lost mid-move: what it says of the move once the link is back (its
        watchdog's stop, on ``rig/move_stats``), within ``rig_wait``."""
        code, text, _ = self.failure
        stats = self.view.rig_stats(self.move_id)
        if stats is not None:
            text += (f"; the rig reports: {stats.message}" if stats.message else
                     "; the rig reports the move ran to its end")
        elif self.expired(self._deadline) or self.view.shutting_down():
            back = self.view.carriage()[0] <= self.params["rig_timeout"]
            text += ("; the rig is back but said nothing of the move" if back else
                     f"; no word from the rig within {self.params['rig_wait']:g} s")
        else:
            return None
        self.failure = (code, text, "")
        return "close"

    def _enter_report(self):
        self._deadline = self.time.deadline(self.settle + REPORT_AFTER)

    def _report(self):
        """The evaluator's report for this move; without one (cancel, shutdown, lost,
        timeout) the bag is closed."""
        report = self.view.take_report(self.move_id)
        if report is not None:
            self.report = report
            return "settle"
        if self._cancel_or_shutdown():
            return "close"
        watch_evaluator(self)
        watch_recorder(self)
        if "evaluator" in self.lost:
            return "close"
        if self._deadline.passed():
            # the gyro data is in; what is left is the evaluator's computation, CPU work
            # on the wall clock, which a busy machine stretches
            self._working = self._working or self.wall() + REPORT_WORK
            if self.wall() > self._working:
                return "close"
        return None

    def _settle(self):
        """Hold at rest, recording, to the end of the move's settle time: the evaluator
        reports after its residual window, which may be shorter; the bag still gets the
        whole settle (a free decay that ``zvshape identify`` fits)."""
        prog = self.prog
        end = (prog.length - prog.preroll - 1) / self.out.rate + self.settle
        if self.t() >= end or self._cancel_or_shutdown():
            return "close"
        watch_recorder(self)
        return "close" if "recorder" in self.lost else None

    def _enter_close(self):
        self._call = None
        if self.goal is None or not self.recording:
            return
        outcome, end_ns = bag_stop(self)
        self.status = "closing the bag"
        self._call = ServiceCall(self, self.port.record_client, Record.Request(
            command=Record.Request.STOP, move_id=self.move_id,
            end_stamp=common.time_msg_ns(end_ns), outcome=outcome), "the recorder service",
            R.RECORDER_FAILED)

    def _close(self):
        if self._call is not None:
            try:
                rec = self._call.poll()
            except MoveFailed as err:
                self.lose("recorder", R.RECORDER_FAILED, f"recording failed: {err}; the bag "
                          f"{self.bag_path} may lack its end and metadata.yaml")
                return "done"
            if rec is None:
                return None
            if not rec.success:
                self.lose("recorder", R.RECORDER_FAILED, f"recording failed: {rec.message}")
            elif rec.message and self.kind == MoveEvent.FINISHED:
                self.lose("recorder", R.RECORDER_FAILED,
                          f"the bag {self.bag_path} is incomplete: {rec.message}")
        return "done"

    def _enter_done(self):
        if self.goal is not None:
            answer(self)
        self.done = True

    def _done(self):
        return None
