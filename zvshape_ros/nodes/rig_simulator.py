"""Rig simulator node: the paper's test bed (Sec. 5) driven by the setpoint stream.

Publishes the gyro as ``sensor_msgs/Imu`` (rate about z, in rad/s) and the encoder as
``sensor_msgs/JointState`` once per tick, plus the true pendulum angle for tests.

Two clocks:

- ``lockstep`` (default): the simulator steps exactly once per setpoint, in sequence
  order, and stamps its outputs with the setpoint's intended time. A gap in the sequence
  is stepped with the previous setpoint held and counted as missing. The physics does
  not depend on when messages arrive, so runs are deterministic.
- ``realtime``: a 1 kHz loop on the steady clock; the tick at time ``T`` applies the newest
  setpoint stamped at or before ``T - realtime_delay`` (:class:`~zvshape_ros.rig.StampHold`)
  and stamps its outputs ``T - realtime_delay + period``, on the setpoints' time line. A
  setpoint that arrives within ``realtime_delay`` of its stamp is applied by exactly one
  tick, so arrival jitter below the delay does not change the physics. A tick without a
  new setpoint holds the previous one (held); a setpoint superseded before a tick applied
  it is dropped. Both are counted and logged.
"""

import threading
import time

from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from zvshape_interfaces.msg import RigMoveStats, Setpoint
from zvshape_ros.nodes import common
from zvshape_ros.rig import MoveTally, RigSimulator, StampHold, load_rig_config


class RigSimulatorNode(Node):
    def __init__(self):
        super().__init__("zvshape_rig_simulator")
        name = common.param(self, "config", "measured",
                            "rig config: measured | table4 | ideal, or a YAML path")
        self.clock_mode = common.param(self, "clock", "lockstep", "lockstep | realtime")
        seed = common.int_param(self, "seed", 0, 0, 2**31 - 1, "noise seed")
        start = common.float_param(self, "start_position", 0.0, -100.0, 100.0,
                                   "carriage position at start-up [m]")
        delay = common.float_param(
            self, "realtime_delay", 0.05, 0.0, 1.0,
            "realtime clock: a tick at time T uses setpoints stamped <= T - this delay, "
            "the latency budget of the transport [s]")
        self.publish_truth = common.param(self, "publish_truth", False,
                                          f"publish the true pendulum angle on {common.TRUTH_TOPIC}")
        if self.clock_mode not in ("lockstep", "realtime"):
            raise ValueError(f"clock = {self.clock_mode!r}: must be 'lockstep' or 'realtime'")
        self.config = load_rig_config(name)
        self.sim = RigSimulator(self.config, seed=seed)
        self.sim.reset(position=start)
        self.period_ns = int(round(1e9 / self.config.rate_hz))
        self.gyro_pub = self.create_publisher(Imu, common.GYRO_TOPIC, common.STREAM_QOS)
        self.carriage_pub = self.create_publisher(JointState, common.CARRIAGE_TOPIC,
                                                  common.STREAM_QOS)
        self.truth_pub = self.create_publisher(JointState, common.TRUTH_TOPIC, common.STREAM_QOS)
        self.stats_pub = self.create_publisher(RigMoveStats, common.RIG_STATS_TOPIC,
                                               common.LATCHED_QOS)
        self._tally = MoveTally()
        self._imu = Imu()
        self._imu.header.frame_id = "pendulum_gyro"
        self._imu.orientation_covariance[0] = -1.0          # no orientation estimate
        self._imu.linear_acceleration_covariance[0] = -1.0  # no accelerometer
        sigma = self.config.gyro.noise_density_dps_rthz * (self.config.rate_hz / 2) ** 0.5
        self._imu.angular_velocity_covariance[8] = (sigma * 0.017453292519943295) ** 2
        self._js = JointState(name=[common.JOINT])
        self._truth = JointState(name=["pendulum"])
        self.expected_seq = None
        self.received = 0
        self.missing = 0
        self._lock = threading.Lock()
        self._hold = StampHold(int(round(delay * 1e9)))
        self.create_subscription(Setpoint, common.SETPOINT_TOPIC, self._on_setpoint,
                                 common.STREAM_QOS)
        self._stop = threading.Event()
        self._thread = None
        if self.clock_mode == "realtime":
            self._thread = threading.Thread(target=self._realtime_loop, daemon=True)
            self._thread.start()
        self.get_logger().info(
            f"rig '{self.config.name}' (f_d={self.config.fd:.3f} Hz, zeta={self.config.zeta:.3f}), "
            f"clock {self.clock_mode}, {self.config.rate_hz:g} Hz")

    def _publish(self, sample, stamp_ns):
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        imu = self._imu
        imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nsec
        imu.angular_velocity.z = sample.gyro_rate
        self.gyro_pub.publish(imu)
        js = self._js
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
        js.position = [sample.carriage_position]
        js.velocity = [sample.carriage_velocity]
        self.carriage_pub.publish(js)
        if self.publish_truth:
            tr = self._truth
            tr.header.stamp.sec, tr.header.stamp.nanosec = sec, nsec
            tr.position = [sample.theta]
            tr.velocity = [sample.theta_dot]
            self.truth_pub.publish(tr)

    def _applied(self, move_id, last):
        done = self._tally.applied(move_id, last)
        if done is not None:
            stats = RigMoveStats(move_id=done[0], received=done[1], applied=done[2])
            stats.header.stamp = self.get_clock().now().to_msg()
            self.stats_pub.publish(stats)

    def _on_setpoint(self, msg):
        self.received += 1
        if self.clock_mode == "realtime":
            with self._lock:
                self._tally.received(msg.move_id)
                self._hold.push(common.stamp_ns(msg.header.stamp),
                                ((msg.position, msg.velocity, msg.acceleration),
                                 msg.move_id, msg.last))
            return
        if self.expected_seq is not None and msg.seq < self.expected_seq:
            if self.expected_seq - msg.seq > 1:
                # the stream restarted (a new player): follow it from here
                self.get_logger().warning(f"setpoint seq went back from {self.expected_seq} "
                                          f"to {msg.seq}: player restarted, resynchronising")
            else:
                return  # a duplicate
        elif self.expected_seq is not None and msg.seq > self.expected_seq:
            gap = msg.seq - self.expected_seq
            self.missing += gap
            stamp = common.stamp_ns(msg.header.stamp) - gap * self.period_ns
            for k in range(gap):
                self._publish(self.sim.step(None), stamp + (k + 1) * self.period_ns)
        self._tally.received(msg.move_id)
        sample = self.sim.step((msg.position, msg.velocity, msg.acceleration))
        self._publish(sample, common.stamp_ns(msg.header.stamp) + self.period_ns)
        self._applied(msg.move_id, msg.last)
        self.expected_seq = msg.seq + 1

    def _realtime_loop(self):
        period = self.period_ns
        t0 = time.perf_counter_ns()
        wall0 = time.time_ns()
        k = 0
        while not self._stop.is_set():
            deadline = t0 + k * period
            now = time.perf_counter_ns()
            if deadline - now > 250_000:
                time.sleep((deadline - now - 250_000) * 1e-9)
            while time.perf_counter_ns() < deadline:
                pass
            tick_wall = wall0 + k * period
            with self._lock:
                item = self._hold.take(tick_wall)
                if item is not None:
                    self._applied(item[1], item[2])
            self._publish(self.sim.step(None if item is None else item[0]),
                          tick_wall - self._hold.delay_ns + period)
            k += 1

    def spin(self):
        common.spin(self)

    def close(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.clock_mode == "realtime":
            hold = self._hold
            self.get_logger().info(
                f"setpoints received {self.received}, applied {hold.applied}, "
                f"ticks held {hold.held}, dropped as late {hold.dropped}")
        else:
            self.get_logger().info(f"setpoints received {self.received}, missing {self.missing}")


def main(args=None):
    common.run_node(RigSimulatorNode, args)


if __name__ == "__main__":
    main()
