"""Glue of the two-mode crane for the rig simulator and the evaluator nodes.

- :class:`PayloadGyro`: the rig simulator's second ``sensor_msgs/Imu`` (the payload's
  gyro, :data:`~zvshape_ros.names.PAYLOAD_GYRO_TOPIC`), published beside the hook's.
- :class:`ModalEvaluator`: the evaluator's per-angle and per-mode report
  (``ModalReport`` on :data:`~zvshape_ros.names.MODAL_REPORT_TOPIC`), from the hook's gyro
  samples the evaluator keeps and the payload's kept here, with the modes of the rig
  config named by the evaluator's ``rig_config`` parameter
  (:func:`zvshape_ros.analysis.modal.modal_residual_from_gyros`).
"""

import collections
import math

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu

from zvshape_interfaces.msg import ModalReport
from zvshape_ros import names
from zvshape_ros.analysis.modal import ANGLES, modal_residual_from_gyros
from zvshape_ros.analysis.report import select_samples
from zvshape_ros.errors import InputError
from zvshape_ros.nodes import qos
from zvshape_ros.nodes.common import header_stamp_ns
from zvshape_ros.rig import DoublePendulumRigConfig, load_rig_config

DEG = 0.017453292519943295


def is_two_mode(config):
    return isinstance(config, DoublePendulumRigConfig)


class PayloadGyro:
    """Publishes ``sample.gyro_rate2`` of a two-mode rig as the payload's Imu."""

    def __init__(self, node, config):
        self.pub = node.create_publisher(Imu, names.PAYLOAD_GYRO_TOPIC, qos.STREAM_QOS)
        self.msg = Imu()
        self.msg.header.frame_id = "payload_gyro"
        self.msg.orientation_covariance[0] = -1.0
        self.msg.linear_acceleration_covariance[0] = -1.0
        sigma = config.gyro.noise_density_dps_rthz * (config.rate_hz / 2) ** 0.5
        self.msg.angular_velocity_covariance[8] = (sigma * DEG) ** 2

    def publish(self, sample, sec, nsec):
        m = self.msg
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.angular_velocity.z = sample.gyro_rate2
        self.pub.publish(m)


class ModalEvaluator:
    """Keeps the payload gyro and publishes one ModalReport per move of a two-mode rig.

    Made only when the evaluator's ``rig_config`` names a two-mode rig (else
    :meth:`create` returns None and nothing is subscribed).
    """

    @classmethod
    def create(cls, node, rig_config, history_s):
        if not rig_config or rig_config == "none":
            return None
        try:
            config = load_rig_config(rig_config)
        except (InputError, OSError, ValueError) as err:
            node.get_logger().warning(f"rig_config = {rig_config!r}: {err}; no modal report")
            return None
        return cls(node, config, history_s) if is_two_mode(config) else None

    def __init__(self, node, config, history_s):
        self.node = node
        self.modes = config.modes
        self.payload = collections.deque(maxlen=int(history_s * 1000) + 1)
        self.pub = node.create_publisher(ModalReport, names.MODAL_REPORT_TOPIC, qos.STATE_QOS)
        # raw: the 1 kHz callback only keeps the bytes; they are decoded once per report
        node.create_subscription(Imu, names.PAYLOAD_GYRO_TOPIC, self._on_gyro, qos.STREAM_IN_QOS,
                                 raw=True)
        node.get_logger().info(
            f"two-mode rig '{config.name}': modes " + ", ".join(
                f"{m.fd:.3f} Hz / zeta {m.zeta:.3f}" for m in self.modes)
            + f"; modal reports on {names.MODAL_REPORT_TOPIC}")

    def _on_gyro(self, data):
        stamp = header_stamp_ns(data)
        if self.payload and stamp <= self.payload[-1][0]:
            self.payload.clear()
        self.payload.append((stamp, data))

    def snapshot(self, start_ns, duration, window, rest_window):
        """The payload samples of one move (taken with the hook's, on the node's thread)."""
        items = list(self.payload)
        stamps = np.fromiter((s for s, _ in items), dtype=np.int64, count=len(items))
        sel = select_samples(stamps, start_ns, duration, window, rest_window)
        return stamps[sel], [items[k][1] for k in np.flatnonzero(sel)]

    def report(self, move_id, end, hook, payload, start_ns, window, rest_window):
        """Evaluate and publish (on the evaluator's report thread)."""
        msg = ModalReport(move_id=move_id, method=end.method, duration=end.duration,
                          angles=list(ANGLES))
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.mode_frequencies = [float(m.fd) for m in self.modes]
        msg.damping_ratios = [float(m.zeta) for m in self.modes]
        payload = (payload[0], np.array([deserialize_message(d, Imu).angular_velocity.z
                                         for d in payload[1]], dtype=float))
        try:
            res = modal_residual_from_gyros([hook[0], payload[0]], [hook[1], payload[1]],
                                            start_ns, end.duration, self.modes, window, rest_window)
        except (InputError, ValueError, IndexError) as err:
            msg.message = f"no modal evaluation ({len(payload[0])} payload gyro samples): {err}"
            nan = [math.nan, math.nan]
            msg.angle_residual, msg.angle_peak, msg.mode_residual = nan, nan, nan
        else:
            msg.angle_residual = [float(x) for x in res.angle_residual]
            msg.angle_peak = [float(x) for x in res.angle_peak]
            msg.mode_residual = [float(x) for x in res.mode_residual]
        self.pub.publish(msg)
        self.node.get_logger().info(
            f"move {move_id} ({end.method}): residual per mode "
            + ", ".join(f"{math.degrees(x):.4f}" for x in msg.mode_residual) + " deg")
