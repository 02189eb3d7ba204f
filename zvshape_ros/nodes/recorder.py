"""Recorder node: every run becomes a rosbag2 directory (metadata.yaml + .mcap).

Subscribes to all the suite's topics with raw (CDR) subscriptions and, while a bag is
open, writes the bytes as they arrive: nothing is deserialised on the 1 kHz paths. The
player opens and closes bags through ``/zvshape/record``. A bag is closed properly on
STOP, on Ctrl-C and on shutdown; a new bag never overwrites an earlier one.
"""

import time
from pathlib import Path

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
        self.report_wait = common.float_param(
            self, "report_wait", 2.0, 0.0, 60.0,
            "after STOP, keep the bag open this long for the move's report if it is not in yet [s]")
        self.bag = None
        self.move_id = 0
        self._subs = []
        self._reported = False
        self._close_at = None       # monotonic deadline of a STOP waiting for the report
        self.create_service(Record, common.RECORD_SERVICE, self._on_record)
        self.create_timer(0.05, self._check_deferred_close)
        self.get_logger().info(f"recording runs under {self.root.resolve()}")

    def _writer_for(self, topic):
        is_report = topic == common.REPORT_TOPIC

        def write(data):
            bag = self.bag
            if bag is None:
                return
            bag.write(topic, time.time_ns(), data)
            if is_report and deserialize_message(data, ResidualReport).move_id == self.move_id:
                self._reported = True
                self._check_deferred_close()
        return write

    def _on_record(self, request, response):
        if request.command == Record.Request.START:
            if self.bag is not None:
                self._close("a new START arrived")
            try:
                bag = BagRecorder(self.root, request.label or "run", custom_data={
                    "move_id": request.move_id, "recorder": "zvshape_ros"})
                for topic, (_, type_name, qos) in TOPICS.items():
                    bag.add_topic(topic, type_name, qos_profile(qos))
            except Exception as err:  # noqa: BLE001 - any failure is the answer
                response.success = False
                response.message = f"cannot open a bag under {self.root}: {err}"
                return response
            self.bag, self.move_id, self._reported = bag, request.move_id, False
            # Subscribed only while recording: raw 1 kHz callbacks cost CPU even when
            # nothing is written. The player's pre-roll covers the matching time.
            self._subs = [self.create_subscription(msg_type, topic, self._writer_for(topic),
                                                   qos, raw=True)
                          for topic, (msg_type, _, qos) in TOPICS.items()]
            response.success, response.bag_path = True, str(bag.path)
            self.get_logger().info(f"recording move {request.move_id} to {bag.path}")
        elif request.command == Record.Request.STOP:
            if self.bag is None:
                response.success, response.message = False, "not recording"
                return response
            response.success, response.bag_path = True, str(self.bag.path)
            # the report normally arrived before the STOP; if not, close when it does
            self._close_at = time.monotonic() + self.report_wait
            self._check_deferred_close()
        else:
            response.success = False
            response.message = f"command = {request.command}: must be START (1) or STOP (2)"
        return response

    def _check_deferred_close(self):
        if self._close_at is not None and (self._reported or time.monotonic() >= self._close_at):
            self._close("STOP" if self._reported else "STOP (report did not arrive)")

    def _close(self, why):
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []
        self._close_at = None
        bag, self.bag = self.bag, None
        if bag is not None:
            bag.close()
            self.get_logger().info(f"closed {bag.path} ({why})")

    def spin(self):
        common.spin(self)

    def close(self):
        self._close("shutdown")


def main(args=None):
    common.run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
