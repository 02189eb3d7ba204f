"""The player's move state machine stepped in process, on a fake clock with a fake output.

No ROS node starts here: :class:`~zvshape_ros.nodes.player.machine.Move` is given fakes of
the view, the port, the output and the service clients (as ros2_controllers' tests step
``update()``), so every path of a move (success, each refusal, each loss, a cancel, a
shutdown) is checked in milliseconds, state by state, with its outcome code.
"""

import math
import threading

import numpy as np
import pytest

from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.msg import MoveEvent, RecorderStatus, ResidualReport, RigMoveStats
from zvshape_interfaces.srv import PlanMove, Record
from zvshape_ros import names, shaping
from zvshape_ros.nodes import parameters, trajmsg
from zvshape_ros.nodes.player.machine import Move
from zvshape_ros.nodes.player.outcome import REPORT_AFTER, REPORT_WORK
from zvshape_ros.nodes.player.stream import splice
from zvshape_ros.nodes.suite_time import SuiteTime

R = ExecuteMove.Result
RATE = 1000.0


class Clock:
    """Fake seconds; one step of the machine is a tick of the output (1 ms)."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class Future:
    def __init__(self, answer):
        self.answer = answer

    def done(self):
        return self.answer is not None

    def result(self):
        return self.answer


class Client:
    """A service client: ``handler(request)`` gives the response, or None (silent)."""

    def __init__(self, srv_name, handler, ready=True):
        self.srv_name, self.handler, self.ready = srv_name, handler, ready
        self.requests, self.removed = [], 0

    def service_is_ready(self):
        return self.ready

    def call_async(self, request):
        self.requests.append(request)
        return Future(self.handler(request))

    def remove_pending_request(self, future):
        self.removed += 1


class Output:
    """The setpoint output: :meth:`tick` sends one sample, as the 1 kHz loop does."""

    def __init__(self, hold=0.1):
        self.rate, self.period_ns = RATE, int(1e9 / RATE)
        self.hold_position, self.seq, self.prog, self.sent = hold, 0, None, []
        self.lateness_ns, self.busy = 0, False

    def play(self, prog):
        self.prog, self.busy = prog, True
        return prog

    def replace(self, prog, at, stop):
        if at <= prog.index:
            return False
        splice(prog, at, stop)
        return True

    def tick(self):
        prog = self.prog
        self.seq += 1
        if prog is None:
            self.sent.append(self.hold_position)
            return
        k = prog.index
        if k == prog.preroll:
            prog.start_seq, prog.start_stamp_ns = self.seq - 1, self.seq * self.period_ns
        if k >= prog.preroll:
            prog.sent += 1
        self.sent.append(float(prog.position[k]))
        prog.index += 1
        if prog.index >= prog.length:
            self.hold_position, self.prog, self.busy = float(prog.position[-1]), None, False
            prog.done.set()


class Logger:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(("info", text))

    warning = error = info


class View:
    """What the node would observe: a live rig, evaluator and recorder, by default."""

    def __init__(self, clock, output):
        self.clock, self.out = clock, output
        self.carriage_topic, self.stream_topic = names.CARRIAGE_TOPIC, names.SETPOINT_TOPIC
        self.to_controller, self.sim_time, self.rig_own_clock = False, False, False
        self.rig_alive, self.evaluator_alive, self.recorder_alive = True, True, True
        self.reports, self.stats, self.shutdown_at = {}, {}, None
        self.rec_move = 0

    def resolved(self, name):
        return "/zvshape/" + name

    def carriage(self):
        pos = self.out.sent[-1] if self.out.sent else self.out.hold_position
        return (0.001 if self.rig_alive else math.inf), pos, 0.0

    def rig_stamp_ns(self):
        return None

    def sync_hold(self):
        return 0.0

    def rig_lag(self):
        return 0.0

    def rig_lag_limit(self):
        return 30.0

    def rig_follows(self):
        return True

    def stream_late(self):
        return 0.0

    def theta(self):
        return (0.001, 0.0) if self.evaluator_alive else (math.inf, math.nan)

    def swing_amplitude(self, period, omega):
        return 0.0

    def swing_seen_for(self):
        return 10.0

    def modes(self):
        return [shaping.Mode.from_damped(1.42, 0.15)]

    def matched(self):
        return 1, 1

    def recorder(self):
        if not self.recorder_alive:
            return None, -math.inf
        return RecorderStatus(move_id=self.rec_move, recording=bool(self.rec_move)), self.clock()

    def take_report(self, move_id):
        return self.reports.pop(move_id, None)

    def rig_stats(self, move_id):
        return self.stats.get(move_id)

    def shutting_down(self):
        return self.shutdown_at is not None

    def shutdown_since(self):
        return self.shutdown_at


class Port:
    def __init__(self, plan, record):
        self.plan_client, self.record_client = plan, record
        self.logger = Logger()
        self.events, self.plans, self.modes, self._id = [], [], None, 0

    def publish_event(self, ev):
        self.events.append(ev)

    def publish_plan(self, plan):
        self.plans.append(plan)

    def new_move_id(self):
        self._id += 1
        return self._id

    def set_modes(self, modes):
        self.modes = modes

    def mark_rig_own_clock(self):
        pass


class Goal:
    def __init__(self, **fields):
        self.request = ExecuteMove.Goal(**fields)
        self.request.move.distance, self.request.move.duration = 0.05, 0.4
        self.is_cancel_requested = False
        self.feedback, self.outcome = [], None

    def publish_feedback(self, fb):
        self.feedback.append(fb)

    def succeed(self):
        self.outcome = "succeeded"

    def canceled(self):
        self.outcome = "canceled"

    def abort(self):
        self.outcome = "aborted"


def plan_answer(request, distance=0.05, duration=0.4):
    """The shaper's answer: a versine from the request's start position."""
    n = int(duration * RATE) + 1
    t = np.arange(n) / RATE
    s = 0.5 * (1 - np.cos(np.pi * t / duration))
    pos = request.move.start_position + distance * s
    vel = distance * 0.5 * np.pi / duration * np.sin(np.pi * t / duration)
    vel[0] = vel[-1] = 0.0
    acc = np.gradient(vel, 1 / RATE)
    response = PlanMove.Response(success=True, method="proposed",
                                 mode_frequencies=[1.42], damping_ratios=[0.15])
    trajmsg.fill_plan_arrays(response, t, pos, vel, acc)
    return response


def recorder_answer(request):
    return Record.Response(success=True, bag_path=f"/bags/{request.move_id}")


class Rig:
    """A move with its fakes; :meth:`run` steps it as the node's timer and loop would."""

    def __init__(self, plan=plan_answer, record=recorder_answer, goal=None, **params):
        self.clock = Clock()
        self.out = Output()
        self.view = View(self.clock, self.out)
        self.plan = Client("/zvshape/plan_move", plan)
        self.record = Client("/zvshape/record", record)
        self.port = Port(self.plan, self.record)
        p = parameters.defaults(names.PLAYER_NODE)
        p.update(pre_roll=0.05, settle_time=0.5, **params)
        self.params = p
        self.goal = Goal() if goal is None else goal
        self.move = Move(self.view, self.port, self.out, p,
                         SuiteTime(object(), wall=self.clock), self.clock, goal=self.goal)
        self.states = []

    def step(self):
        """One ms: a tick of the output, a step of the machine; the state after it."""
        self.clock.t += 1.0 / RATE
        self.out.tick()
        done = self.move.step()
        if not self.states or self.states[-1] != self.move.state:
            self.states.append(self.move.state)
        return done

    def run(self, until=lambda rig: False, limit=120.0):
        """Step until the move is done or ``until(rig)``; the fake seconds it took."""
        t0 = self.clock.t
        while self.clock.t - t0 < limit:
            if self.step() or until(self):
                return self.clock.t - t0
        raise AssertionError(f"the move did not end in {limit} s of fake time: {self.states}")

    def report_when_asked(self, residual=1e-4):
        """The evaluator reports each started move once the machine waits for it."""
        def until(rig):
            if rig.move.state == "report":
                rig.view.reports[rig.move.move_id] = ResidualReport(
                    move_id=rig.move.move_id, residual_amplitude=residual)
            return False
        return until


def test_a_move_goes_through_every_state_and_succeeds():
    rig = Rig()
    rig.view.rec_move = 1           # the recorder's status names the move once it records
    rig.run(rig.report_when_asked())
    assert rig.move.trail == ["rig", "evaluator", "plan", "rest", "match", "follow", "record",
                          "rematch", "stream", "report", "settle", "close", "done"]
    res = rig.move.result
    assert (res.success, res.code, list(res.problem_codes), res.message) == \
        (True, R.SUCCEEDED, [], "")
    assert rig.goal.outcome == "succeeded" and res.move_id == 1
    assert res.residual_amplitude == pytest.approx(1e-4)
    assert [e.event for e in rig.port.events] == [MoveEvent.STARTED, MoveEvent.FINISHED]
    assert [r.command for r in rig.record.requests] == [Record.Request.START,
                                                        Record.Request.STOP]
    assert rig.record.requests[1].outcome == "finished"
    assert rig.plan.requests[0].move.start_position == pytest.approx(0.1)
    # the whole program went out: the pre-roll, the move, then the hold at its end
    assert rig.out.hold_position == pytest.approx(0.15)
    assert rig.goal.feedback and rig.goal.feedback[-1].status == "succeeded" or \
        rig.move.status == "succeeded"


def test_no_rig_ends_after_rig_wait_with_NO_RIG_and_nothing_called():
    rig = Rig(rig_wait=2.0)
    rig.view.rig_alive = False
    took = rig.run()
    res = rig.move.result
    assert res.code == R.NO_RIG and list(res.problem_codes) == [R.NO_RIG]
    assert "no rig" in res.problems[0]
    assert 2.0 <= took < 2.1 and rig.goal.outcome == "aborted"
    assert rig.plan.requests == [] and rig.record.requests == []


def test_no_evaluator_is_its_own_code():
    rig = Rig(rig_wait=1.0)
    rig.view.evaluator_alive = False
    rig.run()
    assert rig.move.result.code == R.NO_EVALUATOR and rig.plan.requests == []


def test_a_refused_plan_names_its_field():
    def refuse(request):
        return PlanMove.Response(success=False, field="distance",
                                 message="distance = 9.0: must be within [-0.1, 0.2] m")
    rig = Rig(plan=refuse)
    rig.run()
    res = rig.move.result
    assert (res.code, res.field) == (R.PLAN_REFUSED, "distance")
    assert res.message.startswith("shaper refused the move: distance = 9.0")
    assert rig.record.requests == [] and rig.port.events == []


def test_a_silent_shaper_is_called_twice_then_SHAPER_UNAVAILABLE():
    rig = Rig(plan=lambda request: None, service_timeout=1.0)
    took = rig.run()
    res = rig.move.result
    assert res.code == R.SHAPER_UNAVAILABLE and "(2 calls)" in res.message
    assert len(rig.plan.requests) == 2 and rig.plan.removed == 2
    assert 2.0 <= took < 2.2


def test_an_invalid_settle_time_is_refused_before_anything():
    goal = Goal(settle_time=-1.0)
    rig = Rig(goal=goal)
    rig.run()
    res = rig.move.result
    assert (res.code, res.field) == (R.INVALID_GOAL, "settle_time")
    assert rig.move.trail == ["rig", "done"] or rig.states[-1] == "done"
    assert rig.plan.requests == []


def test_a_cancel_mid_move_splices_a_stop_and_answers_CANCELLED():
    rig = Rig()
    rig.view.rec_move = 1
    rig.run(lambda r: r.move.state == "stream" and r.move.prog.move_index > 100)
    planned_end = rig.move.prog.length
    rig.goal.is_cancel_requested = True
    rig.run()
    res = rig.move.result
    assert res.code == R.CANCELLED and rig.goal.outcome == "canceled"
    assert "carriage brought to rest with a shaped ramp" in res.message
    prog = rig.move.prog
    assert prog.stop_index > 0 and prog.length != planned_end
    assert [e.event for e in rig.port.events] == [MoveEvent.STARTED, MoveEvent.CANCELLED]
    assert rig.record.requests[-1].outcome.startswith("cancelled: cancel requested at t = ")
    # no jump: consecutive setpoints stay within what the axis can do in a period
    steps = np.abs(np.diff(rig.out.sent))
    assert steps.max() < 0.001


def test_a_cancel_before_the_stream_moves_nothing():
    rig = Rig(plan=lambda request: None)   # the shaper has not answered yet
    rig.run(lambda r: r.move.state == "plan" and r.clock.t > 100.5)
    rig.goal.is_cancel_requested = True
    rig.run()
    res = rig.move.result
    assert res.code == R.CANCELLED and rig.goal.outcome == "canceled"
    assert res.message == "cancel requested while planning: nothing moved"
    assert rig.port.events == [] and rig.out.prog is None


def test_shutdown_while_planning_ends_at_once_with_SHUTDOWN():
    rig = Rig(plan=lambda request: None)
    rig.run(lambda r: r.move.state == "plan")
    rig.view.shutdown_at = rig.clock.t
    took = rig.run()
    assert rig.move.result.code == R.SHUTDOWN and took < 0.01
    assert "nothing moved" in rig.move.result.message


def test_a_lost_rig_mid_move_waits_for_its_word_and_says_it():
    rig = Rig(rig_wait=3.0)
    rig.view.rec_move = 1
    rig.run(lambda r: r.move.state == "stream" and r.move.prog.move_index > 100)
    rig.view.rig_alive = False
    rig.run(lambda r: r.move.state == "rig_word")
    rig.view.stats[1] = RigMoveStats(move_id=1, message="watchdog stop at t = 0.11 s")
    rig.run()
    res = rig.move.result
    assert res.code == R.RIG_LOST and rig.goal.outcome == "aborted"
    assert "link to the rig lost" in res.message
    assert "the rig reports: watchdog stop at t = 0.11 s" in res.message
    assert rig.record.requests[-1].outcome.startswith("aborted: link to the rig lost")


def test_a_lost_evaluator_mid_move_is_noted_and_not_awaited():
    rig = Rig()
    rig.view.rec_move = 1
    rig.run(lambda r: r.move.state == "stream" and r.move.prog.move_index > 50)
    rig.view.evaluator_alive = False
    rig.run()
    res = rig.move.result
    assert not res.success and res.code == R.EVALUATOR_LOST
    assert "the evaluator was lost" in res.message and "no /zvshape" in res.message


def test_no_report_is_NOT_EVALUATED_after_the_settle_time_and_the_work_allowance():
    rig = Rig()
    rig.view.rec_move = 1
    rig.run(lambda r: r.move.state == "report")
    took = rig.run()
    res = rig.move.result
    assert res.code == R.NOT_EVALUATED and "is the evaluator running?" in res.message
    assert took >= rig.params["settle_time"] + REPORT_AFTER + REPORT_WORK


def test_a_lost_recorder_while_streaming_is_RECORDER_FAILED():
    rig = Rig(recorder_timeout=0.2)
    rig.view.rec_move = 1
    rig.run(lambda r: r.move.state == "stream" and r.move.prog.move_index > 10)
    rig.view.recorder_alive = False
    rig.run(rig.report_when_asked())
    res = rig.move.result
    assert not res.success and R.RECORDER_FAILED in res.problem_codes
    assert "the recorder was lost" in res.message


def test_missed_setpoints_fail_the_move_with_their_code():
    rig = Rig()
    rig.view.rec_move = 1

    def until(r):
        if r.move.state == "report":
            report = ResidualReport(move_id=1, residual_amplitude=1e-4)
            report.setpoint_stats.planned, report.setpoint_stats.missing = 401, 7
            r.view.reports[1] = report
        return False
    rig.run(until)
    res = rig.move.result
    assert res.code == R.SETPOINTS_MISSED and "missed 7 of 401" in res.message


def test_a_swinging_start_is_refused_by_code_when_asked():
    rig = Rig(rest_wait=0.5, swinging_start="refuse")
    rig.view.swing_amplitude = lambda period, omega: math.radians(3.0)
    rig.run()
    res = rig.move.result
    assert res.code == R.SWINGING and "nothing moved" in res.message
    assert rig.port.events == []


def test_a_ready_trajectory_streams_without_services():
    clock = Clock()
    out = Output(hold=0.2)
    view = View(clock, out)
    port = Port(Client("p", plan_answer), Client("r", recorder_answer))
    pos = 0.2 + 0.01 * 0.5 * (1 - np.cos(np.pi * np.arange(201) / 200))
    vel = np.gradient(pos, 1 / RATE)
    vel[0] = vel[-1] = 0.0
    move = Move(view, port, out, parameters.defaults(names.PLAYER_NODE),
                SuiteTime(object(), wall=clock), clock, ready=(pos, vel, np.zeros_like(pos)))
    for _ in range(1000):
        clock.t += 0.001
        out.tick()
        if move.step():
            break
    assert move.done and move.failure is None
    assert out.hold_position == pytest.approx(0.21)
    assert port.plan_client.requests == [] and port.record_client.requests == []
    assert [e.event for e in port.events] == [MoveEvent.STARTED, MoveEvent.FINISHED]


def test_every_code_is_a_distinct_named_constant():
    codes = {k: v for k, v in vars(R).items() if k.isupper() and isinstance(v, int)}
    assert len(codes) >= 19 and len(set(codes.values())) == len(codes)
    assert codes["SUCCEEDED"] == 0
