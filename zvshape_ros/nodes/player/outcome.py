"""What a move found, as the player says it: the losses watched while streaming, the bag's
STOP and the goal's result (codes of ``ExecuteMove.Result`` and a sentence each).

The functions take the :class:`~zvshape_ros.nodes.player.machine.Move` they report on.
"""

import math

from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.msg import MoveEvent
from zvshape_ros import names
from zvshape_ros.nodes import common
from zvshape_ros.nodes.player.ports import at_time
from zvshape_ros.nodes.player.stream import program_stats

R = ExecuteMove.Result

#: After a move the link to the rig was lost in, the bag goes on this long [s]: the rig's
#: own stop and the swing after it are in the bag once the link is back.
RIG_STOP_OBSERVE = 1.5
#: The evaluator's gyro data for a move is in this long [s of the suite's clock] after the
#: settle time (its residual window ends within the settle time; the rest is delivery).
REPORT_AFTER = 5.0
#: Then a live evaluator gets this much wall time [s] more for its computation: at load
#: 14 the two-mode rig's reports took 13-30 s.
REPORT_WORK = 30.0


def watch_recorder(m):
    """Note in ``m.lost`` a recorder that reports an error, stopped recording, or went
    silent for ``recorder_timeout`` (and a link that came back)."""
    if not m.recording or ("recorder" in m.lost and m.rec_lost_at is None):
        return
    view, timeout = m.view, m.params["recorder_timeout"]
    st, seen = view.recorder()
    if st is not None and st.move_id == m.move_id and seen >= m.rec_started:
        m.rec_seen = True
        if st.error:
            m.lose("recorder", R.RECORDER_FAILED,
                      f"recording failed {at_time(m.t())}: {st.error}")
            return
        if not st.recording:
            m.lose("recorder", R.RECORDER_FAILED, f"the recorder stopped recording "
                                                     f"{at_time(m.t())} (bag {m.bag_path})")
            return
    age = m.time.now() - seen if m.rec_seen else \
        m.time.now() - m.rec_started - 1.0
    status = view.resolved(names.RECORDER_STATUS_TOPIC)
    if m.rec_lost_at is not None and age < timeout and st is not None \
            and st.move_id == m.move_id and st.recording:
        # the same recording is alive again: it was the network, not the recorder
        gap = m.t() - m.rec_lost_at
        m.lost["recorder"] = (R.RECORDER_FAILED, (
            f"link to the recorder lost {at_time(m.rec_lost_at)} for {gap:.1f} s (no "
            f"{status} meanwhile; the recording went on): the bag {m.bag_path} may lack "
            "what was sent meanwhile"))
        m.rec_lost_at = None
        return
    if age > timeout:
        if "recorder" not in m.lost and m.rec_seen:
            m.rec_lost_at = m.t() - age
        m.lose("recorder", R.RECORDER_FAILED,
                  f"the recorder was lost {at_time(m.t())} (no {status} for {timeout:g} "
                  f"s): the bag {m.bag_path} lacks what came after")


def watch_evaluator(m):
    """Note in ``m.lost`` an evaluator silent for ``evaluator_timeout``."""
    if "evaluator" in m.lost or m.rig_lost \
            or m.view.carriage()[0] > m.params["rig_timeout"]:
        return  # no gyro without the rig (or the link to it): not the evaluator's fault
    age = m.view.theta()[0]
    if age > m.params["evaluator_timeout"]:
        m.lose("evaluator", R.EVALUATOR_LOST,
                  f"the evaluator was lost {at_time(m.t())} (no "
                  f"{m.view.resolved(names.THETA_TOPIC)} for {age:.1f} s): the move is not "
                  "evaluated")


def bag_stop(m):
    """(outcome, end stamp [ns]) for the recorder's STOP of move ``m``: the outcome in
    words with every problem; the bag ends with the settle time of a finished move, the
    rig's own stop after a lost link (RIG_STOP_OBSERVE), else just after the stop."""
    prog, kind = m.prog, m.kind
    outcome = {MoveEvent.FINISHED: "finished", MoveEvent.CANCELLED: "cancelled",
               MoveEvent.ABORTED: "aborted", MoveEvent.STOPPED: "stopped"}.get(kind, "failed")
    message = m.failure[1] if m.failure else ""
    notes = [message] + [text for _, text in m.lost.values() if text != message]
    if any(notes):
        outcome += ": " + "; ".join(n for n in notes if n)
    end_ns = 0
    if prog is not None and prog.started:
        moved = (prog.length - prog.preroll - 1) / m.out.rate
        # a finished move is recorded to the end of its settle time (or as far as it
        # got); a rig that stopped on its own (the link lost) is recorded while it stops
        observe = (min(m.settle, max(m.t() - moved, 0.05))
                   if kind == MoveEvent.FINISHED
                   else RIG_STOP_OBSERVE if m.rig_lost else 0.05)
        end_ns = prog.start_stamp_ns + int(round((moved + observe) * 1e9))
    return outcome, end_ns


def answer(m):
    """The goal's result: codes and sentences of every problem, in the order found."""
    goal, result, report, prog = m.goal, m.result, m.report, m.prog
    result.bag_path = m.bag_path
    if prog is not None:
        result.setpoint_stats = program_stats(prog, m.out.period_ns)
    if report is not None:
        result.report = report
        result.residual_amplitude = report.residual_amplitude
        result.residual_peak = report.residual_peak
        result.peak_transient = report.peak_transient
        result.setpoint_stats = report.setpoint_stats
    problems = [m.failure[:2]] if m.failure else []
    if m.kind == MoveEvent.FINISHED and report is None:
        if goal.is_cancel_requested:
            problems.append((R.CANCELLED, "cancel requested during the settle phase: the "
                                          "move had finished, its report was not awaited"))
        elif m.view.shutting_down():
            problems.append((R.SHUTDOWN, f"shutdown requested during the settle phase "
                                         f"{at_time(m.t())}: the move had finished, not "
                                         "evaluated"))
        elif "evaluator" not in m.lost:
            problems.append((R.NOT_EVALUATED, (
                f"move streamed but no {m.view.resolved(names.REPORT_TOPIC)} for move "
                f"{m.move_id} within settle_time + {REPORT_AFTER:g} s and {REPORT_WORK:g} "
                "s of the evaluator's work: is the evaluator running?")))
    elif report is not None and not math.isfinite(report.residual_amplitude):
        problems.append((R.NOT_EVALUATED, f"move streamed but not evaluated: {report.message}"))
    if report is not None and report.setpoint_stats.missing:
        st = report.setpoint_stats
        problems.append((R.SETPOINTS_MISSED, f"the rig missed {st.missing} of {st.planned} "
                         f"setpoints (received {st.received}; late or lost on the way: is the "
                         "link fast enough?)"))
        said = m.view.rig_stats(m.move_id)
        if said is not None and said.message and \
                said.message not in "; ".join(t for _, t in problems):
            problems.append((R.SETPOINTS_MISSED, f"the rig reports: {said.message}"))
    texts = [t for _, t in problems]
    problems += [(c, t) for c, t in m.lost.values() if t not in texts]
    result.success = m.kind == MoveEvent.FINISHED and not problems
    result.problem_codes = [c for c, _ in problems]
    result.problems = [t for _, t in problems]
    result.code = problems[0][0] if problems else R.SUCCEEDED
    result.field = m.failure[2] if m.failure else ""
    # a swinging start is said, not failed: the move ran as asked (swinging_start)
    result.message = "; ".join(result.problems + ([m.swinging] if m.swinging else []))
    if result.success:
        goal.succeed()
    elif result.code == R.CANCELLED and goal.is_cancel_requested:
        goal.canceled()
    else:
        goal.abort()
    m.status = result.message or "succeeded"


def stop_reason(m):
    """(terminal MoveEvent kind, sentence) of a reason to stop now, or (None, "");
    the reason is kept as the move's failure."""
    view, p = m.view, m.params
    found = None
    if m.goal is not None and m.goal.is_cancel_requested:
        found = MoveEvent.CANCELLED, R.CANCELLED, f"cancel requested {at_time(m.t())}"
    elif view.shutting_down():
        found = MoveEvent.STOPPED, R.SHUTDOWN, f"shutdown requested {at_time(m.t())}"
    else:
        age = view.carriage()[0]
        lag, limit = view.rig_lag(), view.rig_lag_limit()
        if age > p["rig_timeout"]:
            m.rig_lost = True
            found = MoveEvent.ABORTED, R.RIG_LOST, (
                f"link to the rig lost {at_time(rig_last_t(m, age))}: no "
                f"{view.resolved(view.carriage_topic)} for {age:.2f} s (the rig stopped or "
                "restarted, or the network to it is down)")
        elif lag > limit:
            found = MoveEvent.ABORTED, R.RIG_TOO_SLOW, (
                f"the rig's state is {lag:.2f} s behind the stream at t = {m.t():.2f} s "
                f"(more than {limit:g} s): the machine is too slow for the realtime rig, "
                "which applies the setpoints late")
    if found is None:
        return None, ""
    m.failure = (found[1], found[2], "")
    return found[0], found[2]


def rig_last_t(m, age):
    """The move's time when the rig was last heard of: on a lockstep rig's clock (which
    stands still once it is gone, and with it the move's time) from its newest state's
    stamp (the setpoint it applied, stamped a period later); on the wall clock the
    move's time ``age`` ago (a realtime rig's states lag by its latency budget)."""
    view, prog = m.view, m.prog
    stamp = view.rig_stamp_ns()
    if stamp is not None and prog is not None and prog.started and view.sim_time \
            and view.rig_follows():
        return (stamp - prog.start_stamp_ns - m.out.period_ns) * 1e-9
    return m.t() - age


def publish_event(m, kind, message="", stats=None, stop_time=math.nan):
        prog = m.prog
        ev = MoveEvent()
        ev.header.stamp = common.time_msg_ns(prog.start_stamp_ns)
        ev.move_id = m.move_id
        ev.event = kind
        ev.start_seq = max(prog.start_seq, 0)
        ev.method = m.method
        ev.duration = (prog.length - prog.preroll - 1) / m.out.rate
        ev.start_position = float(prog.position[prog.preroll])
        ev.distance = float(prog.position[-1] - prog.position[prog.preroll])
        ev.settle_time = m.settle
        ev.stop_time = stop_time
        ev.message = message
        if stats is not None:
            ev.setpoint_stats = stats
        m.port.publish_event(ev)

    # --- what is watched while streaming and after ---
