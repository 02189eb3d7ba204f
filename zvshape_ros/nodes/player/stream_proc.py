"""The player's setpoint loop in a process of its own, holding only the publisher.

Traced from inside (``bench/bench_ticks.py``), the loop's late ticks in the player's
process were ticks waiting for the GIL, held by the player's other threads (the action
thread watching the move, the executor): with SCHED_FIFO the loop was runnable at once,
but the holder, an ordinary thread, was not. Here the loop runs the same
:class:`~zvshape_ros.nodes.player.stream.SetpointStream` in a child process whose only other
Python thread sleeps on its control socket; with ``realtime_priority`` the whole child
(its DDS threads too) runs SCHED_FIFO and locks its memory.

:class:`StreamProcess` is the player's side, a
:class:`~zvshape_ros.nodes.player.output.SetpointOutput` as ``SetpointStream`` is; its programs
(:class:`RemoteProgram`) show the loop's progress through a small shared status block the
loop updates after each publication (one tick behind at most) and get their final
figures when the loop reports them done. Commands (play, a
splice, a hold) are answered by the child within a tick. The child ignores SIGINT and
SIGTERM -- the player still streams its stop ramp after them -- and dies with the player
(``PR_SET_PDEATHSIG``, and EOF on its socket).
"""

import mmap
import os
import queue
import socket
import subprocess
import sys
import tempfile
import threading
from multiprocessing.connection import Connection

import numpy as np

from zvshape_ros import names
from zvshape_ros.nodes.player.output import Program, SetpointOutput
from zvshape_ros.nodes.player.stream import PREROLL as _PREROLL
from zvshape_ros.nodes.player.stream import splice

# status block: int64 slots
SEQ, INDEX, START_SEQ, START_STAMP, SENT, PROG_ID, SUBS, EPOCH, LATENESS = range(9)
SLOTS = 9
#: Longest the child may take to start streaming (imports, DDS) [s].
START_TIMEOUT = 60.0


class RemoteProgram(Program):
    """A move program streamed by the child: the arrays here, the progress from the child.

    The :class:`~zvshape_ros.nodes.player.output.Program` of a
    :class:`~zvshape_ros.nodes.player.stream.MoveProgram` sent to the child: ``index``,
    ``start_seq``, ``start_stamp_ns`` and ``sent`` from the status block while it streams
    (one tick behind at most), every count from the child's final figures once it is done
    (``late``, ``missed``, ``max_lateness_ns`` and ``publish_ns`` only then: 0 and []
    before)."""

    def __init__(self, program, status):
        self.move_id, self.preroll = program.move_id, program.preroll
        self.position, self.velocity = program.position, program.velocity
        self.acceleration = program.acceleration
        self.planned = program.planned
        self.stop_index = -1
        self.done = threading.Event()
        self._status = status
        self._final = None

    def _live(self, slot, default):
        if self._final is not None:
            return self._final[slot]
        st = self._status
        return int(st[slot]) if int(st[PROG_ID]) == self.move_id else default

    def _when_done(self, name, default):
        final = self._final
        return final[name] if final is not None and name in final else default

    @property
    def index(self):
        return self._live("index", 0)

    @property
    def start_seq(self):
        return self._live("start_seq", -1)

    @property
    def start_stamp_ns(self):
        return self._live("start_stamp_ns", 0)

    @property
    def sent(self):
        return self._live("sent", 0)

    @property
    def late(self):
        return self._when_done("late", 0)

    @property
    def missed(self):
        return self._when_done("missed", 0)

    @property
    def max_lateness_ns(self):
        return self._when_done("max_lateness_ns", 0)

    @property
    def publish_ns(self):
        return self._when_done("publish_ns", [])

    def finish(self, final):
        """The child's final figures (all of them, or the live four if the child died)."""
        self._final = final
        self.done.set()


_LIVE = {"index": INDEX, "start_seq": START_SEQ, "start_stamp_ns": START_STAMP, "sent": SENT}


class _Status:
    """The shared status block (a file in /dev/shm, mapped by both processes)."""

    def __init__(self, path, create=False):
        fd = os.open(path, os.O_RDWR | (os.O_CREAT if create else 0), 0o600)
        if create:
            os.ftruncate(fd, SLOTS * 8)
        self.map = mmap.mmap(fd, SLOTS * 8)
        os.close(fd)
        self.a = np.frombuffer(self.map, dtype=np.int64)
        if create:
            self.a[:] = 0
            self.a[START_SEQ] = -1

    def __getitem__(self, key):
        return self.a[_LIVE.get(key, key)]


class StreamProcess(SetpointOutput):
    """The loop in a child process; the interface of ``SetpointStream`` for the player.

    Parameters are those of ``SetpointStream``, with the topic (its resolved name) and the
    node name and namespace of the child instead of a publisher, and ``limits`` as
    ``(max_velocity, max_acceleration)``.
    """

    def __init__(self, topic, node_name, namespace="/", rate=1000.0, late_threshold=0.5e-3,
                 max_catch_up=10.0, spin_margin=0.25e-3, priority=0, logger=None,
                 limits=(None, None)):
        self.rate = rate
        self.period_ns = int(round(1e9 / rate))
        self._late, self._catch_up = late_threshold, max_catch_up
        self._logger = logger
        self._dir = tempfile.mkdtemp(prefix="zvshape-stream-", dir="/dev/shm" if
                                     os.path.isdir("/dev/shm") else None)
        path = os.path.join(self._dir, "status")
        self._status = _Status(path, create=True)
        parent, child = socket.socketpair()
        self._args = [sys.executable, "-m", __name__, str(child.fileno()), path, topic,
                      node_name, namespace, repr(rate), repr(late_threshold),
                      repr(max_catch_up), repr(spin_margin), str(int(priority)),
                      repr(limits[0]), repr(limits[1])]
        self._child_sock = child
        self.conn = Connection(parent.detach())
        self.proc = None
        self._replies = queue.Queue()
        self._send_lock = threading.Lock()
        self._current = None
        self._hold = None
        self._ready = threading.Event()
        self._lost = False
        self._reader = threading.Thread(target=self._read, name="stream-process-reader",
                                        daemon=True)

    @classmethod
    def for_player(cls, node, params, sim_time):
        """The player's stream process (node ``player_stream`` in the player's namespace);
        it cannot follow a simulated clock: ``sim_time`` is not used."""
        p = params
        return cls(node.resolve_topic_name(names.SETPOINT_TOPIC), names.PLAYER_STREAM_NODE,
                   node.get_namespace(), p["rate"], p["late_threshold"], p["max_catch_up"],
                   priority=p["realtime_priority"], logger=node.get_logger(),
                   limits=(p["max_velocity"], p["max_acceleration"]))

    # --- life cycle ---
    def start(self):
        """Start the child; returns at once (commands wait until it is streaming)."""
        self.proc = subprocess.Popen(self._args, pass_fds=(self._child_sock.fileno(),),
                                     stdin=subprocess.DEVNULL, process_group=0)
        self._child_sock.close()
        self._reader.start()

    def _unlink(self):
        # both sides have the block mapped: nothing is left behind, even after a SIGKILL
        try:
            os.unlink(os.path.join(self._dir, "status"))
            os.rmdir(self._dir)
        except OSError:
            pass

    def close(self):
        if self._ready.is_set() and not self._lost:
            try:
                self._request(("close",), timeout=3.0)
            except (RuntimeError, OSError, queue.Empty):
                pass
        if self.proc is not None:
            try:
                self.proc.wait(3.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(2.0)
        self.conn.close()
        self._unlink()

    def _read(self):
        while True:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                self._lost = True
                self._ready.set()
                self._replies.put(("lost",))
                prog, self._current = self._current, None
                if prog is not None:    # the move ends where the stream ended
                    st = self._status
                    prog.finish({key: int(st[key]) for key in _LIVE})
                return
            if msg[0] == "ready":
                self._unlink()
                self._ready.set()
            elif msg[0] == "done":
                _, move_id, final, hold = msg
                self._hold = hold
                prog, self._current = self._current, None
                if prog is not None and prog.move_id == move_id:
                    prog.finish(final)
            elif msg[0] == "log":
                if self._logger is not None:
                    self._logger.warning(msg[1])
            else:
                self._replies.put(msg)

    def _request(self, command, timeout=10.0):
        if not self._ready.wait(START_TIMEOUT):
            raise RuntimeError(f"the setpoint stream process did not start within "
                               f"{START_TIMEOUT:g} s")
        if self._lost:
            raise RuntimeError("the setpoint stream process exited")
        with self._send_lock:
            self.conn.send(command)
            reply = self._replies.get(timeout=timeout)
        if reply[0] == "lost":
            raise RuntimeError("the setpoint stream process exited")
        return reply

    # --- the rest of the SetpointOutput ---
    @property
    def seq(self):
        return int(self._status.a[SEQ])

    @property
    def epoch_wall_ns(self):
        return int(self._status.a[EPOCH])

    @property
    def lateness_ns(self):
        return int(self._status.a[LATENESS])

    def subscription_count(self):
        return int(self._status.a[SUBS])

    @property
    def late_threshold(self):
        return self._late

    @late_threshold.setter
    def late_threshold(self, value):
        self._late = value
        self._request(("params", value, self._catch_up))

    @property
    def max_catch_up(self):
        return self._catch_up

    @max_catch_up.setter
    def max_catch_up(self, value):
        self._catch_up = value
        self._request(("params", self._late, value))

    @property
    def hold_position(self):
        return self._hold

    @property
    def busy(self):
        return self._current is not None

    def set_hold(self, position):
        ok = self._request(("hold", float(position)))[1]
        if ok:
            self._hold = float(position)
        return ok

    def play(self, program):
        if self._current is not None:
            raise RuntimeError(f"move {self._current.move_id} is still streaming")
        remote = RemoteProgram(program, self._status)
        self._current = remote      # before the answer: a short program's end may follow it
        reply = self._request(("play", program.move_id, program.preroll, program.position,
                               program.velocity, program.acceleration))
        if reply[1]:
            self._current = None
            raise RuntimeError(reply[1])
        return remote

    def replace(self, program, at, stop):
        if not self._request(("replace", program.move_id, int(at),
                              [np.asarray(s, dtype=float) for s in stop]))[1]:
            return False
        splice(program, at, stop)       # the same splice in this process's copy
        return True


# --- the child ---
class _Mirror:
    """The child's publisher: after each publication, the loop's progress into the status
    block (from the loop thread itself: no other thread wakes per tick)."""

    def __init__(self, pub, status):
        self._pub, self._st = pub, status.a
        self.stream = None

    def publish(self, msg):
        self._pub.publish(msg)
        st, prog = self._st, self.stream._program
        st[SEQ] = msg.seq + 1
        st[LATENESS] = self.stream.lateness_ns
        if prog is not None:
            if int(st[PROG_ID]) != prog.move_id:
                st[PROG_ID] = prog.move_id
            st[INDEX] = prog.index + 1
            st[START_SEQ] = prog.start_seq
            st[START_STAMP] = prog.start_stamp_ns
            st[SENT] = prog.sent + (msg.phase != _PREROLL)

    def get_subscription_count(self):
        return self._pub.get_subscription_count()


def _child_main(argv):
    import ctypes
    import signal

    fd, path, topic, node_name, namespace = int(argv[0]), argv[1], argv[2], argv[3], argv[4]
    rate, late, catch_up, margin = (float(a) for a in argv[5:9])
    priority = int(argv[9])
    vmax, amax = (None if a == "None" else float(a) for a in argv[10:12])
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the player stops us, after its ramp
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    ctypes.CDLL(None).prctl(1, signal.SIGKILL)       # PR_SET_PDEATHSIG
    conn = Connection(fd)
    send_lock = threading.Lock()

    def send(msg):
        with send_lock:
            conn.send(msg)

    from zvshape_ros.nodes import realtime

    # the whole process (DDS threads included, created by rclpy.init) below the loop
    error = realtime.realtime_process(priority)
    if error:
        send(("log", f"realtime_priority {priority} not granted ({error}); streaming with "
                     "normal scheduling"))

    import rclpy
    import rclpy.signals

    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.nodes import qos
    from zvshape_ros.nodes.player.stream import MoveProgram, SetpointStream

    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(node_name, namespace=namespace)
    status = _Status(path)
    mirror = _Mirror(node.create_publisher(Setpoint, topic, qos.STREAM_QOS), status)
    stream = SetpointStream(mirror, rate, late, catch_up, margin, priority=priority,
                            max_velocity=vmax, max_acceleration=amax)
    mirror.stream = stream
    stream.start()
    while not stream.epoch_wall_ns:
        threading.Event().wait(0.001)
    status.a[EPOCH] = stream.epoch_wall_ns
    realtime.tune_interpreter()
    send(("ready",))

    def report_done(prog):
        prog.done.wait()
        final = {"index": prog.index, "start_seq": prog.start_seq,
                 "start_stamp_ns": prog.start_stamp_ns, "sent": prog.sent, "late": prog.late,
                 "missed": prog.missed, "max_lateness_ns": prog.max_lateness_ns,
                 "publish_ns": prog.publish_ns}
        send(("done", prog.move_id, final, stream.hold_position))

    programs = {}
    try:
        while True:
            if not conn.poll(0.1):
                status.a[SUBS] = mirror.get_subscription_count()
                continue
            try:
                cmd = conn.recv()
            except (EOFError, OSError):
                break
            kind = cmd[0]
            if kind == "close":
                send(("closed",))
                break
            if kind == "hold":
                send(("hold", stream.set_hold(cmd[1])))
            elif kind == "params":
                stream.late_threshold, stream.max_catch_up = cmd[1], cmd[2]
                send(("params",))
            elif kind == "play":
                _, move_id, preroll, position, velocity, acceleration = cmd
                prog = MoveProgram(move_id, position, velocity, acceleration, preroll=preroll)
                try:
                    stream.play(prog)
                except RuntimeError as err:
                    send(("play", str(err)))
                    continue
                programs = {move_id: prog}
                threading.Thread(target=report_done, args=(prog,), daemon=True).start()
                send(("play", ""))
            elif kind == "replace":
                _, move_id, at, stop = cmd
                prog = programs.get(move_id)
                send(("replace", prog is not None and stream.replace(prog, at, stop)))
    finally:
        stream.close()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    _child_main(sys.argv[1:])
