"""Recorder node: every run becomes a rosbag2 directory (metadata.yaml + .mcap).

Subscribes once, at start-up, to all the suite's topics with raw (CDR) subscriptions --
subscriptions made afresh at each recording would miss what their publishers sent before
they matched -- and writes the bytes while a bag is open: nothing is deserialised on the
1 kHz paths. The per-move topics (plan, events, report, the rig's statistics) are written
only for the move being recorded (filtered by ``move_id``), so each bag holds its own
move and nothing else.

The player opens and closes bags through ``record``. STOP closes a bag only once every
live stream has been written up to the move's end stamp (``end_stamp``) and the move's
report is in, then writes metadata.yaml with the move's outcome. A recording whose
player has gone (neither a setpoint nor feedback of its move for ``player_timeout``) is
closed by the recorder itself; a full disk fails the recording, not the recorder.

A move the player hands to a trajectory controller (its ``output: joint_trajectory``) has
no setpoint stream: its bag holds the ``JointTrajectory`` messages sent on
``trajectory_topic`` and the axis's ``JointState`` on ``joint_state_topic`` (a stream like
the others), and the player is known to be alive by its action feedback (20 Hz).

A heartbeat (``recorder/status``, 5 Hz) tells the player the recording is alive; it is
published by a thread of its own, not by the writer's executor, so a writer that runs
behind on a loaded machine (its queue holds 10 s of every stream) is not taken for a dead
one. That thread also watches the writer: a call into the bag that has not returned for
``WRITE_STUCK`` (a disk that hangs) fails the recording as a full disk does -- the error
in the status, in STOP's answer -- without waiting for the call: STOP, START and the
shutdown never block on a stuck writer. Once the call returns the bag is closed.
"""

import contextlib
import itertools
import threading
import time
import traceback
from pathlib import Path

from rclpy.experimental import EventsExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import JointTrajectory

from zvshape_interfaces.msg import (ModalReport, MoveEvent, MovePlan, PendulumAngle, RecorderStatus,
                                    ResidualReport, RigMoveStats, Setpoint)
from zvshape_interfaces.action import ExecuteMove
from zvshape_interfaces.srv import Record
from zvshape_ros import names
from zvshape_ros.bag.errors import BagError
from zvshape_ros.bag.writer import BagRecorder, qos_profile
from zvshape_ros.nodes import common, qos
from zvshape_ros.nodes.parameters import Parameters
from zvshape_ros.nodes.suite_time import wait_until

#: 1 kHz streams: relative topic -> (rclpy type, bag type name)
STREAMS = {
    names.SETPOINT_TOPIC: (Setpoint, "zvshape_interfaces/msg/Setpoint"),
    names.CARRIAGE_TOPIC: (JointState, "sensor_msgs/msg/JointState"),
    names.GYRO_TOPIC: (Imu, "sensor_msgs/msg/Imu"),
    names.THETA_TOPIC: (PendulumAngle, "zvshape_interfaces/msg/PendulumAngle"),
    names.TRUTH_TOPIC: (JointState, "sensor_msgs/msg/JointState"),
    names.PAYLOAD_GYRO_TOPIC: (Imu, "sensor_msgs/msg/Imu"),  # two-mode rig only
}
#: Per-move messages (each carries move_id): relative topic -> (type, bag type name, QoS)
PER_MOVE = {
    names.PLAN_TOPIC: (MovePlan, "zvshape_interfaces/msg/MovePlan", qos.STATE_QOS),
    names.EVENT_TOPIC: (MoveEvent, "zvshape_interfaces/msg/MoveEvent", qos.EVENT_QOS),
    names.REPORT_TOPIC: (ResidualReport, "zvshape_interfaces/msg/ResidualReport", qos.STATE_QOS),
    names.RIG_STATS_TOPIC: (RigMoveStats, "zvshape_interfaces/msg/RigMoveStats", qos.EVENT_QOS),
    names.MODAL_REPORT_TOPIC: (ModalReport, "zvshape_interfaces/msg/ModalReport", qos.STATE_QOS),
}
#: Shutting down, a STOP waits at most this long [s, wall] for the streams' end.
SHUTDOWN_WAIT = 1.0
#: On use_sim_time before the first /clock: at most this many messages wait for its time.
EARLY_LIMIT = 60_000
#: A call into a bag (a write, a flush, the close) that has not returned for this long
#: [s, suite time] is stuck: a disk that hangs. Well above a slow disk's stall (an SD card,
#: a network disk: 1.5 s is recorded whole, test_faults.py).
WRITE_STUCK = 3.0


class _Recording:
    """One open (or just closed) bag and what was written to it."""

    def __init__(self, bag, move_id, topics, now):
        self.bag, self.move_id, self.topics = bag, move_id, topics
        self.path = str(bag.path)
        self.reported = False
        self.last_stamp = {}          # stream topic -> header stamp of the last written [ns]
        self.last_arrival = {}        # stream topic -> suite time it was written
        self.messages = 0
        self.error = ""
        self.closed_why = ""
        self.stuck = False            # a call into the bag did not return (WRITE_STUCK)
        self.stopped = None           # (success, message) of the STOP that closed it
        self.opened = self.last_player = now   # last setpoint or feedback (suite time)


class RecorderNode(common.SuiteNode):
    """``record`` service on this node; the subscriptions, the writing, the heartbeat and
    the watchdog on a writer node spun by the events executor in a thread of its own."""

    def __init__(self):
        super().__init__(names.RECORDER_NODE)
        self.params = Parameters(self)
        self._cv = threading.Condition()
        self.rec = None               # the current _Recording (open, or the last closed one)
        #: held around every call into the open bag (the writer thread's writes and
        #: flushes, a close from any thread); taken by _close with a bound
        self._bag_lock = threading.RLock()
        self._busy = {}               # thread id -> (serial, _Recording) of a bag call
        self._serial = itertools.count()
        self._busy_seen = {}          # serial -> suite time the heartbeat first saw it
        self._shutting_down = False
        # the bags' log times come from the recorder's own clock (use_sim_time), read here
        self.writer = self.helper_node("_writer")
        # the suite's topics resolved in this recorder's namespace: a bag holds its own
        # suite's messages only, under the names they had in the graph (/crane_a/gyro)
        self.streams = {self.resolved(t): v for t, v in STREAMS.items()}
        joint_states = self.resolved(self.params["joint_state_topic"])
        #: written only to the bags of moves sent to a trajectory controller
        self.controller_only = set() if joint_states in self.streams else {joint_states}
        self.streams.setdefault(joint_states, (JointState, "sensor_msgs/msg/JointState"))
        self.per_move = {self.resolved(t): v for t, v in PER_MOVE.items()}
        #: the commands to a trajectory controller: written, not followed (no move id)
        self.commands = {self.resolved(self.params["trajectory_topic"]):
                         (JointTrajectory, "trajectory_msgs/msg/JointTrajectory")}
        self.controller_only |= set(self.commands)
        self._subs = [self.writer.create_subscription(msg_type, topic, self._stream_fn(topic),
                                                      qos.STREAM_IN_QOS, raw=True)
                      for topic, (msg_type, _) in self.streams.items()]
        self._subs += [self.writer.create_subscription(msg_type, topic, self._move_fn(topic, msg_type),
                                                       profile, raw=True)
                       for topic, (msg_type, _, profile) in self.per_move.items()]
        self._subs += [self.writer.create_subscription(msg_type, topic, self._command_fn(topic),
                                                       qos.COMMAND_QOS, raw=True)
                       for topic, (msg_type, _) in self.commands.items()]
        # the player's action feedback: alive while it runs a move without setpoints
        self._feedback_sub = self.writer.create_subscription(
            ExecuteMove.Impl.FeedbackMessage,
            self.resolved(names.EXECUTE_ACTION) + "/_action/feedback",
            self._guarded(self._on_feedback), qos.LATEST_QOS, raw=True)
        self.status_pub = self.writer.create_publisher(RecorderStatus, names.RECORDER_STATUS_TOPIC,
                                                       qos.HEARTBEAT_QOS)
        self.writer.create_timer(0.2, self._guarded(self._writer_tick))
        self._writer_stop = threading.Event()
        self._writer_thread = threading.Thread(target=self._spin_writer, name="writer",
                                               daemon=True)
        self._heartbeat_thread = threading.Thread(target=self._heartbeat, name="heartbeat",
                                                  daemon=True)
        self.create_service(Record, names.RECORD_SERVICE, self._on_record,
                            qos_profile=qos.SERVICE_QOS)
        self.get_logger().info(f"recording runs under {Path(self.params['bag_root']).resolve()}")

    # --- writer thread ---
    def _write(self, rec, topic, data):
        """Write ``data`` with this node's time as its log time.

        On ``use_sim_time`` that time is 0 until the first ``/clock`` arrives, which may
        be after a message published on it (another topic: no order between the two).
        Such a message waits in the bag (at most ``EARLY_LIMIT``) and is written with the
        clock's first time, not with 0, before the whole run -- or by ``_close`` with
        the clock's time then. The bag keeps that list under its own lock: a message
        that arrives while STOP closes the bag is either in it or refused (False)."""
        bag = rec.bag      # one look: a STOP on the main thread may close it meanwhile
        if bag is None or rec.stuck:
            return False
        now = self.get_clock().now().nanoseconds
        key = threading.get_ident()
        try:
            with self._bag_lock:
                self._busy[key] = (next(self._serial), rec)   # _in_bag, at 1 kHz per stream
                try:
                    written = bag.write(topic, None if now == 0 and bag.waiting < EARLY_LIMIT
                                        else now, data)    # False once the bag is closed
                finally:
                    del self._busy[key]
        except (BagError, OSError) as err:
            self._fail(rec, f"{err}")
            return False
        rec.messages += written
        return written

    @contextlib.contextmanager
    def _in_bag(self, rec):
        """Around each call into ``rec``'s bag: the heartbeat sees one that does not return
        (cheap: a serial number; the heartbeat reads the clock)."""
        key = threading.get_ident()
        outer = key in self._busy
        if not outer:
            self._busy[key] = (next(self._serial), rec)
        try:
            yield
        finally:
            if not outer:
                self._busy.pop(key, None)

    def _guarded(self, fn):
        """A writer-thread callback that logs an unexpected error instead of ending the
        thread (the heartbeat and the other topics go on)."""
        def call(*args):
            try:
                fn(*args)
            except Exception:  # noqa: BLE001
                self.get_logger().error(traceback.format_exc())
        return call

    def _stream_fn(self, topic):
        is_setpoint = topic == self.resolved(names.SETPOINT_TOPIC)

        def write(data):
            rec = self.rec
            if rec is None or rec.bag is None or topic not in rec.topics:
                return
            if self._write(rec, topic, data):
                rec.last_stamp[topic] = common.header_stamp_ns(data)
                rec.last_arrival[topic] = now = self.suite_time.now()
                if is_setpoint:
                    rec.last_player = now
        return self._guarded(write)

    def _command_fn(self, topic):
        def write(data):
            rec = self.rec
            if rec is not None and rec.bag is not None and topic in rec.topics:
                self._write(rec, topic, data)
        return self._guarded(write)

    def _on_feedback(self, data):
        rec = self.rec
        if rec is not None:
            rec.last_player = self.suite_time.now()

    def _move_fn(self, topic, msg_type):
        is_report = topic == self.resolved(names.REPORT_TOPIC)

        def write(data):
            rec = self.rec
            if rec is None or rec.bag is None:
                return
            if deserialize_message(data, msg_type).move_id != rec.move_id:
                return   # another move's (a latched plan or report from before)
            if self._write(rec, topic, data) and is_report:
                with self._cv:
                    rec.reported = True
                    self._cv.notify_all()
        return self._guarded(write)

    def _fail(self, rec, reason):
        """A write failed (a full disk): fail the recording, keep the recorder."""
        if rec.error:
            return
        rec.error = reason if "disk full" in reason else f"recording to {rec.path} failed: {reason}"
        self.get_logger().error(rec.error)
        self._close(rec, "failed: " + rec.error)

    def _writer_tick(self):
        rec = self.rec
        now = self.suite_time.now()
        bag = None if rec is None else rec.bag
        if bag is not None:
            if rec.stuck:         # the call that hung has returned: finish the failed bag
                self._close(rec, "failed: " + rec.error)
                return
            try:
                with self._bag_lock, self._in_bag(rec):
                    bag.flush(self.get_clock().now().nanoseconds)  # log times' clock
            except (BagError, OSError) as err:   # a full disk found by the flush
                self._fail(rec, f"{err}")
                return
            silent = now - rec.last_player
            timeout = min(self.params["player_timeout"], 0.3) if self._shutting_down \
                else self.params["player_timeout"]
            if silent > timeout:
                self._close(rec, f"player lost: no {self.resolved(names.SETPOINT_TOPIC)} and no "
                                 f"move feedback for {silent:.1f} s")
            elif now - rec.opened > self.params["max_recording"]:
                self._close(rec, f"closed after max_recording = {self.params['max_recording']:g} s")

    def _heartbeat(self):
        watch = self._guarded(self._watch_writer)
        publish = self._guarded(lambda: self.status_pub.publish(self.status()))
        while not self._writer_stop.wait(0.2) and self.context.ok():
            watch()
            publish()

    def _watch_writer(self):
        """A call into a bag that has not returned for ``WRITE_STUCK`` fails its recording."""
        now = self.suite_time.now()
        seen = {serial: (self._busy_seen.get(serial, now), rec)
                for serial, rec in list(self._busy.values())}
        self._busy_seen = {serial: since for serial, (since, _) in seen.items()}
        for since, rec in seen.values():
            if not rec.stuck and now - since > WRITE_STUCK:
                rec.error = rec.error or (
                    f"the bag writer is stuck: a write to {rec.path} has not returned for "
                    f"{now - since:.1f} s (a disk that hangs?)")
                rec.stuck = True
                self.get_logger().error(rec.error)
                with self._cv:
                    self._cv.notify_all()

    def _stuck(self):
        """The recording whose bag call is stuck (it has not returned yet), or None."""
        return next((rec for _, rec in list(self._busy.values()) if rec.stuck), None)

    def status(self):
        rec, st = self.rec, RecorderStatus()
        st.header.stamp = self.get_clock().now().to_msg()
        if rec is not None:
            st.recording = rec.bag is not None
            st.move_id, st.bag_path, st.messages, st.error = (rec.move_id, rec.path,
                                                              rec.messages, rec.error)
        return st

    def _close(self, rec, outcome, short=""):
        """Close ``rec``'s bag (once), with ``outcome`` (and ``short``: what it lacks of
        the move) in its metadata.

        Returns
        -------
        bool
            True if this call closed it; False if it was closed before (then
            ``rec.closed_why`` and ``rec.error`` say why), by whichever thread, or if its
            writer is stuck in a call into it (``rec.error``), which this call does not
            wait for.
        """
        if not self._take_bag_lock(rec):
            return False
        try:
            bag = rec.bag
            if bag is None:
                return False
            rec.closed_why = outcome
            bag.set_custom_data("outcome", outcome)
            if short:
                bag.set_custom_data("short", short)
            if rec.error:
                bag.set_custom_data("error", rec.error)
            # metadata.yaml is written before STOP is answered; messages still waiting for
            # the clock's first time (use_sim_time, no /clock ever) get its time now
            with self._in_bag(rec):
                bag.close(log_time_ns=self.get_clock().now().nanoseconds)
            if bag.error and not rec.error:
                rec.error = f"closing {rec.path} failed: {bag.error}"
            with self._cv:
                rec.bag = None
                self._cv.notify_all()
        finally:
            self._bag_lock.release()
        text = f"closed {rec.path} (move {rec.move_id}: {outcome})"
        if rec.error or not outcome.startswith("finished"):
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)
        return True

    def _take_bag_lock(self, rec):
        """Take ``_bag_lock``; False (not taken) once the call holding it is found stuck,
        or shutting down after ``SHUTDOWN_WAIT`` [s, wall]."""
        wall_end = time.monotonic() + SHUTDOWN_WAIT
        while not self._bag_lock.acquire(timeout=0.05):
            if rec.stuck or (self._shutting_down and time.monotonic() > wall_end):
                return False
        return True

    # --- service (main thread) ---
    def _unmatched(self, essential=()):
        """Topics whose subscription has not matched every publisher in the graph yet, or
        (``essential``) no publisher at all: this node's view of the graph can lag the
        player's, which already streams to the rig (seen: a first bag whose gyro began
        0.6 s late, after the pre-roll, while the evaluator had it all)."""
        return [sub.topic_name for sub in self._subs
                if sub.get_publisher_count() < max(self.count_publishers(sub.topic_name),
                                                   int(sub.topic_name in essential))]

    def _wait(self, predicate, timeout):
        wall_end = time.monotonic() + SHUTDOWN_WAIT
        # closing on shutdown: what came is in the bag
        return wait_until(predicate, timeout, lambda: time.sleep(0.005),
                          give_up=lambda: self._shutting_down and time.monotonic() > wall_end,
                          on=self.suite_time)

    def _start(self, request, response):
        stuck = self._stuck()
        if stuck is not None:       # a new bag would be on the same disk, never written
            response.success = False
            response.message = f"cannot record: {stuck.error}"
            return response
        rec = self.rec
        if rec is not None and rec.bag is not None:
            if rec.move_id == request.move_id:   # a retried START: the same recording
                response.success, response.bag_path = True, rec.path
                return response
            response.success = False
            response.message = f"already recording move {rec.move_id} to {rec.path}; STOP it first"
            return response
        root = Path(self.params["bag_root"])
        try:
            bag = BagRecorder(root, request.label or "run", custom_data={
                "move_id": request.move_id, "recorder": "zvshape_ros",
                "namespace": self.get_namespace()})
            # a move sent to a trajectory controller (someone publishes its command topic)
            # gets the controller's topics too; a streamed one does not
            controller = any(self.count_publishers(t) for t in self.commands)
            topics = set(self.streams) | set(self.per_move) | set(self.commands)
            if not controller:
                topics -= self.controller_only
            for topic, (_, type_name) in self.streams.items():
                if topic in topics:
                    bag.add_topic(topic, type_name, qos_profile(qos.STREAM_QOS))
            for topic, (_, type_name, profile) in self.per_move.items():
                bag.add_topic(topic, type_name, qos_profile(profile))
            for topic, (_, type_name) in self.commands.items():
                if topic in topics:
                    bag.add_topic(topic, type_name, qos_profile(qos.COMMAND_QOS))
        except (BagError, OSError) as err:
            response.success = False
            response.message = f"cannot open a bag under {root}: {err}"
            self.get_logger().error(response.message)
            return response
        with self._cv:
            self.rec = _Recording(bag, request.move_id, topics, self.suite_time.now())
        # the streams every move has: the gyro, the carriage, the command
        essential = {self.resolved(names.GYRO_TOPIC)} | (
            set(self.commands) | (self.controller_only & set(self.streams)) if controller else
            {self.resolved(names.CARRIAGE_TOPIC), self.resolved(names.SETPOINT_TOPIC)})
        late = [] if self._wait(lambda: not self._unmatched(essential), self.params["match_wait"]) \
            else self._unmatched(essential)
        response.success, response.bag_path = True, str(bag.path)
        self.get_logger().info(f"recording move {request.move_id} to {bag.path}")
        if late:
            response.message = (f"not matched within {self.params['match_wait']:g} s (their "
                                f"first samples may be missing): {', '.join(late)}")
            self.get_logger().warning(response.message)
        return response

    def _stop(self, request, response):
        rec = self.rec
        if rec is None or rec.move_id != request.move_id:
            response.success = False
            response.message = (f"not recording move {request.move_id}" +
                                (f" (the last recording was of move {rec.move_id})" if rec else ""))
            return response
        response.bag_path = rec.path
        if rec.stopped is not None:          # a retried STOP: the same answer
            response.success, response.message = rec.stopped
            return response
        # the writer thread may close the bag while STOP waits (a full disk, a lost
        # player): rec.bag is only looked at here; _close decides, under its lock
        notes, closed = [], False
        if rec.bag is not None:
            if request.outcome.startswith("finished"):
                self._wait(lambda: rec.reported or rec.bag is None or rec.stuck,
                           self.params["report_wait"])
            end_ns = common.stamp_ns(request.end_stamp)

            def flowing():
                # written to this bag, and arriving still: a stream whose node died (a lost
                # rig) is not waited for; one that paused for less than a node's loss
                # timeout (1 s) on a loaded machine is
                now = self.suite_time.now()
                return [t for t in self.streams if now - rec.last_arrival.get(t, -1e9) < 1.0]

            def written():
                return rec.bag is None or rec.stuck or all(rec.last_stamp[t] >= end_ns
                                                           for t in flowing())
            if end_ns:
                self._wait(written, self.params["stream_wait"])
                notes = [f"{t} ends {(end_ns - rec.last_stamp[t]) * 1e-9:.3f} s before the "
                         "move's end" for t in sorted(rec.last_stamp) if rec.last_stamp[t] < end_ns]
            if request.outcome.startswith("finished") and not rec.reported:
                notes.append(f"no {self.resolved(names.REPORT_TOPIC)} within report_wait")
            closed = self._close(rec, request.outcome or "stopped", short="; ".join(notes))
        problems = [rec.error] if rec.error else []
        if not closed:
            notes = []       # of a bag closed without them
            if rec.error:
                pass                 # a full disk, a stuck writer: said above
            elif rec.closed_why:
                problems.append(f"the recording was closed before STOP: {rec.closed_why}")
            else:                    # _close gave up on a call into the bag (shutting down)
                problems.append(f"{rec.path} was not closed: a call into it did not return "
                                f"within {SHUTDOWN_WAIT:g} s of the shutdown")
        # success: the bag is written and closed; the notes say what it lacks of the move
        response.success = not problems
        response.message = "; ".join(problems + notes)
        rec.stopped = (response.success, response.message)
        return response

    def _on_record(self, request, response):
        if request.command == Record.Request.START:
            if self._shutting_down:
                response.success, response.message = False, "the recorder is shutting down"
                return response
            return self._start(request, response)
        if request.command == Record.Request.STOP:
            return self._stop(request, response)
        response.success = False
        response.message = f"command = {request.command}: must be START (1) or STOP (2)"
        return response

    # --- life cycle ---
    def _spin_writer(self):
        # its own loop, not common.spin: it must go on writing while the node drains
        executor = EventsExecutor(context=self.context)
        executor.add_node(self.writer)
        try:
            while self.context.ok() and not self._writer_stop.is_set():
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.shutdown()

    def spin(self):
        self._writer_thread.start()
        self._heartbeat_thread.start()
        try:
            common.spin(self)
        finally:
            self._writer_stop.set()
            self._writer_thread.join(2.0)
            self._heartbeat_thread.join(1.0)

    def begin_shutdown(self):
        self._shutting_down = True

    def drained(self):
        rec = self.rec
        return rec is None or rec.bag is None or rec.stuck

    def close(self):
        self._shutting_down = True    # every wait below bounded (SHUTDOWN_WAIT)
        rec = self.rec
        if rec is not None and not self._close(
                rec, "stopped: the recorder shut down before the move's STOP") \
                and rec.bag is not None:
            # its writer is stuck in a call into it: the bag stays as a killed recorder's
            why = rec.error or "its writer did not return"
            self.get_logger().warning(f"{rec.path} left as it is on disk: {why}")
            rec.bag.abandon()
        self.writer.destroy_node()


def main(args=None):
    common.run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
