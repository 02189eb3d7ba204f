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
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import JointTrajectory

from zvshape_interfaces.msg import MoveEvent, MoveRequest, PendulumAngle, ResidualReport, Setpoint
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
}


class RecorderNode(Node):
    def __init__(self):
        super().__init__("zvshape_recorder")
        self.root = Path(common.param(self, "bag_root", "bags/runs",
                                      "folder that receives one rosbag2 directory per run"))
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self.bag = None
        self.move_id = 0
        self._reported = set()
        self._io = ReentrantCallbackGroup()
        for topic, (msg_type, _, qos) in TOPICS.items():
            self.create_subscription(msg_type, topic, self._writer_for(topic), qos, raw=True,
                                     callback_group=self._io)
        self.create_service(Record, common.RECORD_SERVICE, self._on_record,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(f"recording runs under {self.root.resolve()}")

    def _writer_for(self, topic):
        is_report = topic == common.REPORT_TOPIC

        def write(data):
            bag = self.bag
            if bag is None:
                return
            bag.write(topic, time.time_ns(), data)
            if is_report:
                move_id = deserialize_message(data, ResidualReport).move_id
                with self._cv:
                    self._reported.add(move_id)
                    self._cv.notify_all()
        return write

    def _on_record(self, request, response):
        if request.command == Record.Request.START:
            with self._lock:
                if self.bag is not None:
                    self._close_locked("a new START arrived")
                try:
                    bag = BagRecorder(self.root, request.label or "run", custom_data={
                        "move_id": request.move_id, "recorder": "zvshape_ros"})
                    for topic, (_, type_name, qos) in TOPICS.items():
                        bag.add_topic(topic, type_name, qos_profile(qos))
                except Exception as err:  # noqa: BLE001 - any failure is the answer
                    response.success = False
                    response.message = f"cannot open a bag under {self.root}: {err}"
                    return response
                self.bag, self.move_id = bag, request.move_id
            response.success, response.bag_path = True, str(bag.path)
            self.get_logger().info(f"recording move {request.move_id} to {bag.path}")
        elif request.command == Record.Request.STOP:
            with self._cv:
                if self.bag is None:
                    response.success, response.message = False, "not recording"
                    return response
                # the report usually arrives here before STOP does; give it a moment
                self._cv.wait_for(lambda: self.move_id in self._reported, timeout=1.0)
                response.bag_path = str(self.bag.path)
                self._close_locked("STOP")
            response.success = True
        else:
            response.success = False
            response.message = f"command = {request.command}: must be START (1) or STOP (2)"
        return response

    def _close_locked(self, why):
        bag, self.bag = self.bag, None
        if bag is not None:
            bag.close()
            self.get_logger().info(f"closed {bag.path} ({why})")

    def spin(self):
        executor = MultiThreadedExecutor(num_threads=3)
        executor.add_node(self)
        try:
            executor.spin()
        finally:
            executor.shutdown()

    def close(self):
        with self._lock:
            self._close_locked("shutdown")


def main(args=None):
    common.run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
