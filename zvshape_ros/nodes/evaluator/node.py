"""Evaluator node: pendulum angle from the gyro, and a residual report after each move.

θ is published for every gyro sample (``GyroIntegrator``, bias frozen at the move start).
The report is computed on a worker thread, so θ keeps flowing while it is fitted (the
player takes a θ stream silent for 1 s as a lost evaluator). It is made by :func:`zvshape_ros.analysis.report.evaluate_run` on exactly the gyro
samples this node received, selected by :func:`zvshape_ros.analysis.report.select_samples`
-- the same two functions ``zvshape analyze`` applies to a bag, so a bag's numbers equal
the live report recorded in it.
"""

import collections
import math
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from sensor_msgs.msg import Imu

from zvshape_interfaces.msg import MoveEvent, PendulumAngle, ResidualReport, RigMoveStats
from zvshape_ros import names
from zvshape_ros.analysis.report import (evaluate_run, report_to_msg_fields, select_samples,
                                          window_for)
from zvshape_ros.analysis.theta import GyroIntegrator
from zvshape_ros.nodes import common, qos
from zvshape_ros.nodes.parameters import Parameters
from zvshape_ros.nodes.two_mode import ModalEvaluator
from zvshape_ros.errors import InputError


class EvaluatorNode(common.SuiteNode):
    def __init__(self):
        super().__init__(names.EVALUATOR_NODE)
        self.params = Parameters(self)
        self.gyro = collections.deque(maxlen=int(self.params["history"] * 1000) + 1)
        self.integrator = GyroIntegrator(rest_window=self.params["rest_window"])
        self.active = {}           # move_id -> start stamp [ns], STARTED seen, no end yet
        self.pending = {}          # move_id -> end event, until its window is complete
        self._last_gyro = 0.0
        self.theta_pub = self.create_publisher(PendulumAngle, names.THETA_TOPIC, qos.STREAM_QOS)
        self.report_pub = self.create_publisher(ResidualReport, names.REPORT_TOPIC, qos.STATE_QOS)
        self.create_subscription(Imu, names.GYRO_TOPIC, self._on_gyro, qos.STREAM_IN_QOS)
        self.create_subscription(MoveEvent, names.EVENT_TOPIC, self._on_event, qos.EVENT_QOS)
        # what the rig got of each move (a rig driver without this topic leaves them 0)
        self.rig_stats = collections.OrderedDict()
        self._stats_lock = threading.Lock()
        self._reporter = ThreadPoolExecutor(max_workers=1, thread_name_prefix="report")
        self._reports = []         # futures of the reports submitted
        self.create_subscription(RigMoveStats, names.RIG_STATS_TOPIC, self._on_rig_stats,
                                 qos.EVENT_QOS)
        self._angle = PendulumAngle()
        # per-angle and per-mode report on a two-mode rig (None otherwise)
        self.modal = ModalEvaluator.create(self, self.params["rig_config"], self.params["history"])
        self.get_logger().info(f"integrating {self.resolved(names.GYRO_TOPIC)} into {self.resolved(names.THETA_TOPIC)}")

    @property
    def rest_window(self):
        return self.params["rest_window"]

    @property
    def residual_window(self):
        return self.params["residual_window"]

    @property
    def threshold(self):
        return math.radians(self.params["settling_threshold_deg"])

    def _on_event(self, msg):
        if msg.event == MoveEvent.STARTED:
            # samples already received after the start are re-integrated inside
            self.integrator.rest_window = self.rest_window
            self.integrator.begin_move(common.from_time_msg(msg.header.stamp))
            self.active[msg.move_id] = common.stamp_ns(msg.header.stamp)
        else:
            self.active.pop(msg.move_id, None)
            self.pending[msg.move_id] = msg
            window = window_for(msg.settle_time, self.residual_window)
            self.get_logger().info(f"move {msg.move_id} ended (event {msg.event}); report "
                                   f"after {msg.duration + window:.2f} s of gyro data")

    def _on_rig_stats(self, msg):
        with self._stats_lock:
            self.rig_stats[msg.move_id] = common.merge_rig_stats(
                self.rig_stats.get(msg.move_id), msg)
            while len(self.rig_stats) > 64:
                self.rig_stats.popitem(last=False)

    def _on_gyro(self, msg):
        stamp_ns = common.stamp_ns(msg.header.stamp)
        self._last_gyro = time.monotonic()
        t = stamp_ns * 1e-9
        rate = msg.angular_velocity.z
        if self.gyro and stamp_ns <= self.gyro[-1][0]:
            # an older stamp: the rig restarted; start a fresh history
            self.get_logger().warning("gyro stamps went back: rig restarted, history cleared")
            self.gyro.clear()
            self.integrator = GyroIntegrator(rest_window=self.rest_window)
        self.gyro.append((stamp_ns, rate))
        angle = self.integrator.update(t, rate)
        a = self._angle
        a.header.stamp = msg.header.stamp
        a.angle = angle
        a.rate = rate - self.integrator.bias
        a.bias = self.integrator.bias
        self.theta_pub.publish(a)
        if self.pending:
            self._report_ready(t)

    def _report_ready(self, now):
        for move_id, end in list(self.pending.items()):
            start_ns = common.stamp_ns(end.header.stamp)
            window = window_for(end.settle_time, self.residual_window)
            if now < start_ns * 1e-9 + end.duration + window:
                continue
            del self.pending[move_id]
            stamps = np.fromiter((s for s, _ in self.gyro), dtype=np.int64, count=len(self.gyro))
            rates = np.fromiter((r for _, r in self.gyro), dtype=float, count=len(self.gyro))
            sel = select_samples(stamps, start_ns, end.duration, window, self.rest_window)
            # one report thread runs them in order: the ModalReport goes out before the
            # ResidualReport, on which the recorder closes the move's bag
            if self.modal is not None:
                payload = self.modal.snapshot(start_ns, end.duration, window, self.rest_window)
                self._reports.append(self._reporter.submit(
                    self.modal.report, move_id, end, (stamps[sel], rates[sel]), payload,
                    start_ns, window, self.rest_window))
            future = self._reporter.submit(self._report, move_id, end, stamps[sel], rates[sel],
                                           start_ns, window)
            self._reports = [f for f in self._reports if not f.done()] + [future]

    def _report(self, move_id, end, stamps, rates, start_ns, window):
        """Evaluate one move and publish its report (on the report thread)."""
        msg = ResidualReport()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.move_id = move_id
        msg.method = end.method
        msg.duration = end.duration
        try:
            report = evaluate_run(stamps, rates, start_ns, end.duration, window,
                                  rest_window=self.rest_window,
                                  settling_threshold=self.threshold)
        except Exception as err:  # noqa: BLE001 - a report must go out, the node must live
            if not isinstance(err, InputError):
                self.get_logger().error(traceback.format_exc())
            msg.message = f"no evaluation from {len(stamps)} gyro samples: {err}"
            for key in ("residual_amplitude", "residual_peak", "peak_transient",
                        "settling_time", "identified_fd", "identified_zeta"):
                setattr(msg, key, math.nan)
            self.get_logger().error(f"move {move_id}: {msg.message}")
        else:
            for key, value in report_to_msg_fields(report).items():
                setattr(msg, key, value)
            if report.gaps:
                msg.message = (f"{len(report.gaps)} gap(s) in {self.resolved(names.GYRO_TOPIC)}, the "
                               f"longest {max(g.duration for g in report.gaps) * 1e3:.1f} ms")
        msg.setpoint_stats = end.setpoint_stats  # the player's, plus what the rig got:
        with self._stats_lock:
            rig = self.rig_stats.pop(move_id, None)
        if rig is not None:
            msg.setpoint_stats.received = rig.received
            msg.setpoint_stats.missing = max(int(end.setpoint_stats.planned) - int(rig.applied), 0)
            missing = msg.setpoint_stats.missing
            words = [msg.message] if msg.message else []
            if missing:
                words.append(f"the rig missed {missing} of {end.setpoint_stats.planned} "
                             f"setpoints (received {rig.received})")
            if rig.message:
                words.append(f"the rig: {rig.message}")
            msg.message = "; ".join(words)
        self.report_pub.publish(msg)
        self.get_logger().info(
            f"move {move_id} ({end.method}): residual {math.degrees(msg.residual_amplitude):.3f} "
            f"deg, peak {math.degrees(msg.peak_transient):.3f} deg")

    def drained(self):
        # a move still streaming (its stop ramp, on shutdown): its angle must be published
        # as long as the gyro comes
        # as long as the gyro comes; a report being computed goes out
        streaming = self.active and time.monotonic() - self._last_gyro <= 0.2
        return not streaming and all(f.done() for f in self._reports)

    def close(self):
        self._reporter.shutdown(wait=True, cancel_futures=False)


def main(args=None):
    common.run_node(EvaluatorNode, args)


if __name__ == "__main__":
    main()
