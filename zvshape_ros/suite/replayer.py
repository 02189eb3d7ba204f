"""Replayer: republish a bag's recorded topics to a live graph with their original timing.

Like ``ros2 bag play`` (not on PyPI): the CDR bytes are published as they were recorded
(``Publisher.publish`` takes ``bytes`` and publishes them raw), with the QoS the bag's
``offered_qos_profiles`` name, at the bag's log-time spacing divided by ``rate``. The
publishing loop runs in its own thread on absolute deadlines of the steady clock, so the
timing error does not accumulate; the executor only serves discovery. With ``clock``
(``zvshape replay --clock``, as ``ros2 bag play --clock``) it also publishes the log time
of the message about to go on ``/clock``, every 10 ms of bag time, so nodes started with
``use_sim_time:=true`` run on the bag's time.
"""

from __future__ import annotations

import importlib
import threading
import time

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from zvshape_ros import names
from zvshape_ros.nodes.qos import CLOCK_QOS


#: Bag time between two /clock messages [ns]: 100 Hz (``ros2 bag play --clock`` uses 40 Hz);
#: every message of the bag at 1 kHz would double what a sim-time node receives.
CLOCK_PERIOD_NS = 10_000_000


def message_class(msgtype):
    """The rclpy message class of ``"pkg/msg/Name"``.

    Raises
    ------
    ValueError
        The package is not importable (not built into this environment).
    """
    pkg, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"message type {msgtype} is not available here ({err})") from None


def qos_from_bag(qos):
    """rclpy QoSProfile of a rosbags ``Qos`` (the bag's offered profile); None -> default."""
    if qos is None:
        return QoSProfile(depth=10)
    depth = max(int(qos.depth), 1)
    prof = QoSProfile(history=HistoryPolicy(int(qos.history.value)) if int(qos.history.value) in (1, 2)
                      else HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy(int(qos.reliability.value)) if int(qos.reliability.value) in (1, 2)
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy(int(qos.durability.value)) if int(qos.durability.value) in (1, 2)
                      else DurabilityPolicy.VOLATILE)
    if int(qos.liveliness.value) in (1, 3):
        prof.liveliness = LivelinessPolicy(int(qos.liveliness.value))
    for name in ("deadline", "lifespan", "liveliness_lease_duration"):
        t = getattr(qos, name)
        # rosbag2 writes "infinite" as 9223372036 s 854775807 ns; leave those at default
        if 0 < t.sec < 2**31:
            setattr(prof, name, Duration(seconds=t.sec, nanoseconds=t.nsec))
    return prof


#: History of a volatile replayed topic at least this deep [messages]: a reliable writer
#: keeping the last 10 only (a bag without offered QoS) loses what a subscriber stalled
#: for 10 ms on a loaded machine had not acknowledged (seen: a 0.7 s gap in a 1 kHz gyro).
REPLAY_DEPTH = 2000


def _deep(profile):
    if profile.durability == DurabilityPolicy.VOLATILE:
        profile.depth = max(profile.depth, REPLAY_DEPTH)
    return profile


class ReplayerNode(Node):
    """Publishes ``messages`` (list of ``(topic, log_time_ns, bytes)``) on ``publishers``.

    Parameters
    ----------
    topics : dict
        topic -> (msgtype, rosbags Qos or None).
    messages : list of (str, int, bytes)
        In log-time order.
    rate : float
        Speed factor (2 = twice as fast).
    loop : bool
        Start again after the last message.
    start_delay : float
        Wait this long after creating the publishers, so subscribers can match [s].
    clock : bool
        Publish the log time of each message on ``/clock`` (rosgraph_msgs/Clock) first.
    remap : dict, optional
        topic -> the name to publish it under (``zvshape replay --namespace``: the suite's
        topics moved to another namespace); topics not in it keep their names.
    **kwargs
        For :class:`rclpy.node.Node` (``namespace``, ``context``, ...).
    """

    def __init__(self, topics, messages, rate=1.0, loop=False, start_delay=1.0,
                 name="zvshape_replayer", clock=False, remap=None, **kwargs):
        super().__init__(name, **kwargs)
        self.clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock

            self._clock_msg = Clock()
            self.clock_pub = self.create_publisher(Clock, names.CLOCK_TOPIC, CLOCK_QOS)
        remap = remap or {}
        # keyed by the bag's topic (as the messages are), each on its published name
        self.pubs = {t: self.create_publisher(message_class(typ), remap.get(t, t),
                                              _deep(qos_from_bag(q)))
                     for t, (typ, q) in topics.items()}
        self.messages, self.rate, self.loop, self.start_delay = messages, rate, loop, start_delay
        self.published = 0
        self.max_lateness = 0.0
        self.passes = 0
        self._stop = threading.Event()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._play, name="replay", daemon=True)

    def start(self):
        self.thread.start()
        return self

    def stop(self):
        self._stop.set()
        self.thread.join(5.0)

    def _publish_clock(self, t_ns):
        c = self._clock_msg.clock
        c.sec, c.nanosec = divmod(t_ns, 1_000_000_000)
        self.clock_pub.publish(self._clock_msg)

    def _wait_start(self):
        """Wait ``start_delay``; True if stopped meanwhile. With ``clock`` the bag's first
        log time goes on ``/clock`` every 10 ms meanwhile (as ``ros2 bag play`` publishes
        its time while paused), so that a node on ``use_sim_time`` has a time before the
        first message reaches it."""
        deadline = time.monotonic() + self.start_delay
        while self.clock_pub is not None and self.messages:
            left = deadline - time.monotonic()
            if left <= 0:
                return self._stop.is_set()
            self._publish_clock(self.messages[0][1])
            if self._stop.wait(min(left, CLOCK_PERIOD_NS * 1e-9)):
                return True
        return self._stop.wait(max(deadline - time.monotonic(), 0.0))

    def _play(self):
        try:
            if self._wait_start() or not self.messages:
                return
            while not self._stop.is_set():
                t0_bag = self.messages[0][1]
                self._clock_ns = None
                t0 = time.perf_counter_ns()
                for topic, t_ns, raw in self.messages:
                    deadline = t0 + (t_ns - t0_bag) / self.rate
                    while True:
                        now = time.perf_counter_ns()
                        if now >= deadline or self._stop.is_set():
                            break
                        # sleep until ~0.3 ms before the deadline, then spin
                        wait = (deadline - now) / 1e9 - 3e-4
                        if wait > 0:
                            self._stop.wait(wait)
                    if self._stop.is_set():
                        return
                    self.max_lateness = max(self.max_lateness, (time.perf_counter_ns() - deadline) / 1e9)
                    if self.clock_pub is not None and (self._clock_ns is None or
                                                       t_ns - self._clock_ns >= CLOCK_PERIOD_NS):
                        self._clock_ns = t_ns
                        self._publish_clock(t_ns)
                    self.pubs[topic].publish(bytes(raw))
                    self.published += 1
                self.passes += 1
                if not self.loop:
                    return
        finally:
            self.done.set()
