"""Recorder node: every run becomes a rosbag2 directory (metadata.yaml + .mcap).

Subscribes to all the suite's topics with raw (CDR) subscriptions and, while a bag is
open, writes the bytes as they arrive: nothing is deserialised on the 1 kHz paths. The
player opens and closes bags through ``/zvshape/record``. A bag is closed properly on
STOP, on Ctrl-C and on shutdown; a new bag never overwrites an earlier one.
"""

import threading
import time
from pathlib import Path

import rclpy

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import JointTrajectory

from zvshape_interfaces.msg import (MoveEvent, MoveRequest, PendulumAngle, ResidualReport, RigMoveStats,
                                    Setpoint)
from zvshape_interfaces.srv import Record
from zvshape_ros.analysis.bags import BagRecorder, qos_profile
from zvshape_ros.nodes import common

#: topic -> (rclpy type, bag type name, QoS profile)
TOPICS = {
    common.REQUEST_TOPIC: (MoveRequest, "zvshape_interfaces/msg/MoveRequest", common.LATCHED_QOS),
    common.PLANNED_TOPIC: (JointTrajectory, "trajectory_msgs/msg/JointTrajectory",
                           common.LATCHED_QOS),
    common.EVENT_TOPIC: (MoveEvent, "zvshape_interfaces/msg/MoveEvent", common.LATCHED_QOS),
    common.REPORT_TOPIC: (ResidualReport, "zvshape_interfaces/msg/ResidualReport",
                          common.LATCHED_QOS),
    common.SETPOINT_TOPIC: (Setpoint, "zvshape_interfaces/msg/Setpoint", common.STREAM_QOS),
    common.CARRIAGE_TOPIC: (JointState, "sensor_msgs/msg/JointState", common.STREAM_QOS),
    common.GYRO_TOPIC: (Imu, "sensor_msgs/msg/Imu", common.STREAM_QOS),
    common.THETA_TOPIC: (PendulumAngle, "zvshape_interfaces/msg/PendulumAngle", common.STREAM_QOS),
    common.TRUTH_TOPIC: (JointState, "sensor_msgs/msg/JointState", common.STREAM_QOS),
    common.RIG_STATS_TOPIC: (RigMoveStats, "zvshape_interfaces/msg/RigMoveStats", common.LATCHED_QOS),
}


class RecorderNode(Node):
    """``/zvshape/record`` service (this node) and the raw subscriptions (a writer node).

    The writer node is spun by the events executor in a thread of its own, and it alone
    creates and destroys the subscriptions (from a timer, in its own thread). So STOP can
    wait for the move's report to be written and close the bag before it answers: when
    the player's action result arrives, the bag is complete.
    """

    def __init__(self):
        super().__init__("zvshape_recorder")
        self.root = Path(common.param(self, "bag_root", "bags/runs",
                                      "folder that receives one rosbag2 directory per run"))
        self.report_wait = common.float_param(
            self, "report_wait", 2.0, 0.0, 60.0,
            "on STOP, wait this long for the move's report to be recorded [s]")
        self.match_wait = common.float_param(
            self, "match_wait", 3.0, 0.0, 60.0,
            "on START, wait this long for every subscription to match the publishers the "
            "graph knows, so the bag holds the whole pre-roll [s]")
        self._cv = threading.Condition()
        self.bag = None             # open bag (written by the writer thread)
        self.move_id = 0
        self._reported = False
        self._want = None           # what the writer thread should do next: "subscribe" | "close"
        self._subs = []
        self._close_lock = threading.Lock()
        self.writer = rclpy.create_node("zvshape_recorder_writer", context=self.context)
        self.writer.create_timer(0.005, self._writer_tick)
        self._writer_thread = threading.Thread(target=common.spin, args=(self.writer,),
                                               name="writer", daemon=True)
        self.create_service(Record, common.RECORD_SERVICE, self._on_record)
        self.get_logger().info(f"recording runs under {self.root.resolve()}")

    # --- writer thread ---
    def _write_fn(self, topic):
        is_report = topic == common.REPORT_TOPIC

        def write(data):
            bag = self.bag
            if bag is None:
                return
            bag.write(topic, time.time_ns(), data)
            if is_report and deserialize_message(data, ResidualReport).move_id == self.move_id:
                with self._cv:
                    self._reported = True
                    self._cv.notify_all()
        return write

    def _writer_tick(self):
        with self._cv:
            want, self._want = self._want, None
        if want == "subscribe" and not self._subs:
            # subscribed only while recording: raw 1 kHz callbacks cost CPU even when
            # nothing is written; the player waits for the match before its pre-roll
            self._subs = [self.writer.create_subscription(msg_type, topic, self._write_fn(topic),
                                                          qos, raw=True)
                          for topic, (msg_type, _, qos) in TOPICS.items()]
        elif want == "close":
            self._close("STOP" if self._reported else "STOP, report not recorded in time")

    def _close(self, why):
        with self._close_lock:  # the writer thread, or the service at shutdown
            subs, self._subs = self._subs, []
            for sub in subs:
                self.writer.destroy_subscription(sub)
            self._close_bag(why)

    def _close_bag(self, why):
        bag = self.bag
        if bag is not None:
            bag.close()  # metadata.yaml is written before STOP is answered
            self.get_logger().info(f"closed {bag.path} ({why})")
        with self._cv:
            self.bag = None
            self._cv.notify_all()

    # --- service (main thread) ---
    def _unmatched(self):
        """Topics whose subscription has not matched every publisher in the graph yet."""
        return [sub.topic_name for sub in list(self._subs)
                if sub.get_publisher_count() < self.count_publishers(sub.topic_name)]

    def _wait_for_match(self):
        """Wait for the subscriptions (made by the writer thread) and their matches.

        Each topic matches its publishers on its own; the player's pre-roll, the
        evaluator's bias window, must be in the bag on every topic, not only on the
        setpoint topic the player can see the match of.
        """
        deadline = time.monotonic() + self.match_wait
        with self._cv:
            self._wait(lambda: bool(self._subs), self.match_wait)
        while time.monotonic() < deadline and not common.stop_requested():
            if self._subs and not self._unmatched():
                return []
            time.sleep(0.005)
        return self._unmatched() if self._subs else sorted(TOPICS)

    def _wait(self, predicate, timeout):
        """Wait (holding ``_cv``) until ``predicate()``, a stop request or ``timeout``."""
        deadline = time.monotonic() + timeout
        while not (predicate() or common.stop_requested()) and time.monotonic() < deadline:
            self._cv.wait(0.05)

    def _on_record(self, request, response):
        if request.command == Record.Request.START:
            with self._cv:
                busy = self.bag is not None
            if busy:
                response.success = False
                response.message = f"already recording move {self.move_id}; STOP it first"
                return response
            try:
                bag = BagRecorder(self.root, request.label or "run", custom_data={
                    "move_id": request.move_id, "recorder": "zvshape_ros"})
                for topic, (_, type_name, qos) in TOPICS.items():
                    bag.add_topic(topic, type_name, qos_profile(qos))
            except Exception as err:  # noqa: BLE001 - any failure is the answer
                response.success = False
                response.message = f"cannot open a bag under {self.root}: {err}"
                return response
            with self._cv:
                self.bag, self.move_id, self._reported = bag, request.move_id, False
                self._want = "subscribe"
            late = self._wait_for_match()
            response.success, response.bag_path = True, str(bag.path)
            self.get_logger().info(f"recording move {request.move_id} to {bag.path}")
            if late:
                response.message = (f"not matched within {self.match_wait:g} s (their first "
                                    f"samples may be missing): {', '.join(late)}")
                self.get_logger().warning(response.message)
        elif request.command == Record.Request.STOP:
            with self._cv:
                bag = self.bag
                if bag is None:
                    response.success, response.message = False, "not recording"
                    return response
                # the report normally is in already; else give it report_wait to arrive
                self._wait(lambda: self._reported, self.report_wait)
                self._want = "close"
                self._wait(lambda: self.bag is None or not self._writer_thread.is_alive(), 10.0)
            if self.bag is not None:  # shutting down: the writer thread is gone
                self._close("STOP during shutdown")
            response.success, response.bag_path = True, str(bag.path)
        else:
            response.success = False
            response.message = f"command = {request.command}: must be START (1) or STOP (2)"
        return response

    def spin(self):
        self._writer_thread.start()
        try:
            common.spin(self)
        finally:
            self._writer_thread.join(2.0)

    def close(self):
        self._close("shutdown")
        self.writer.destroy_node()


def main(args=None):
    common.run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
