"""Replayer: republish a bag's recorded topics to a live graph with their original timing.

Like ``ros2 bag play`` (not on PyPI): the CDR bytes are published as they were recorded
(``Publisher.publish`` takes ``bytes`` and publishes them raw), with the QoS the bag's
``offered_qos_profiles`` name, at the bag's log-time spacing divided by ``rate``. The
publishing loop runs in its own thread on absolute deadlines of the steady clock, so the
timing error does not accumulate; the executor only serves discovery.
"""

from __future__ import annotations

import importlib
import threading
import time

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy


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
    """

    def __init__(self, topics, messages, rate=1.0, loop=False, start_delay=1.0,
                 name="zvshape_replayer", **kwargs):
        super().__init__(name, **kwargs)
        self.pubs = {t: self.create_publisher(message_class(typ), t, qos_from_bag(q))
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

    def _play(self):
        try:
            if self._stop.wait(self.start_delay) or not self.messages:
                return
            while not self._stop.is_set():
                t0_bag = self.messages[0][1]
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
                    self.pubs[topic].publish(bytes(raw))
                    self.published += 1
                self.passes += 1
                if not self.loop:
                    return
        finally:
            self.done.set()
