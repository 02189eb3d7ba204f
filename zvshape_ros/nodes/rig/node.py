"""Rig simulator node: the paper's test bed (Sec. 5) driven by the setpoint stream.

Publishes the gyro as ``sensor_msgs/Imu`` (rate about z, in rad/s) and the encoder as
``sensor_msgs/JointState`` once per tick, plus the true pendulum angle for tests.

Two clocks:

- ``lockstep`` (default): the simulation owns the suite's clock. It steps on a grid of
  its own and publishes that time on ``/clock`` (every other node of the suite runs with
  ``use_sim_time``); each step applies the setpoint stamped with the step's time and
  waits for it while the player streams, so a starved player slows the simulation down
  instead of losing samples (:class:`~zvshape_ros.rig.lockstep.LockstepLine`). A setpoint
  lost on the way is stepped with the previous one held and counted as missing. The
  physics does not depend on when messages arrive, so runs are deterministic at any
  load. Without a stream (no player yet, or a player gone) the rig runs free, holding,
  at the wall clock's pace at most, and publishes its state at every step.
- ``realtime``: a 1 kHz loop on the steady clock; setpoint ``seq`` is applied by tick
  ``seq + offset``, the offset set from the arrivals plus ``realtime_delay``, and the outputs
  are stamped on the setpoints' time line (:class:`~zvshape_ros.rig.link.SeqHold`): the
  rig's clock may differ from the player's host's by any offset. A watchdog
  (:class:`~zvshape_ros.rig.link.RealtimeLink`) brings the carriage to rest with a ZV-shaped
  stop of its own when the setpoints stop for ``link_timeout`` in the middle of a move, and
  says why on ``rig/move_stats``; it takes setpoints again when a new move starts.

The rig's own stops (the watchdog's, and the lockstep rig's when the followed stream stops
mid-move) are shaped for every mode of the rig (:func:`~zvshape_ros.nodes.rig.link.stop_shaper`).

Either way a setpoint that jumps further than ``max_setpoint_step`` per tick from the one
before (or, for the first, from the carriage) is refused and the rig holds
(:class:`~zvshape_ros.rig.SetpointGuard`): a restarted player or a restarted rig never
moves the carriage in one step. The noise restarts from ``seed`` at each move's pre-roll,
so the same lockstep move gives the same gyro record to the last bit.
"""

import collections
import threading
import time

from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from zvshape_interfaces.msg import RigMoveStats, Setpoint
from zvshape_ros import names
from zvshape_ros.nodes import common, qos
from zvshape_ros.nodes.parameters import ConfigError, Parameters, load_rig
from zvshape_ros.nodes.rig.trajectory import TrajectoryInput
from zvshape_ros.nodes.two_mode import PayloadGyro, is_two_mode
from zvshape_ros.rig import MoveTally, SetpointGuard, make_simulator, move_seed
from zvshape_ros.rig.link import RealtimeLink, shaped_stop
from zvshape_ros.rig.lockstep import FREE, GAP, SETPOINT, STOPPED, LockstepLine
from zvshape_ros.nodes.rig.link import rig_clock_offset_ns, stop_shaper

HOLD, PREROLL = Setpoint.PHASE_HOLD, Setpoint.PHASE_PREROLL
#: Lockstep: /clock goes out every this many steps (200 Hz at 1 kHz: each node on
#: use_sim_time takes a Python callback per message), and whenever the rig waits for a
#: setpoint, so the stream, which runs a window ahead of the clock, never waits for it.
CLOCK_EVERY = 5
#: Lockstep, running free: a rig this far behind the wall clock's pace [ns] (the machine
#: was busy) starts pacing from now instead of catching up in a burst.
FREE_RESYNC_NS = 50_000_000



#: The realtime loop says so when it runs this far behind its deadlines [ns].
BEHIND_WARNING = 100_000_000

class RigSimulatorNode(common.SuiteNode):
    def __init__(self):
        super().__init__(names.RIG_NODE)
        self.params = p = Parameters(self, on_change=self._on_change)
        self.clock_mode = p["clock"]
        self.config = load_rig(p["config"])
        self.sim = make_simulator(self.config, seed=p["seed"])
        self.sim.reset(position=p["start_position"])
        self.period_ns = int(round(1e9 / self.config.rate_hz))
        self.gyro_pub = self.create_publisher(Imu, names.GYRO_TOPIC, qos.STREAM_QOS)
        self.carriage_pub = self.create_publisher(JointState, names.CARRIAGE_TOPIC, qos.STREAM_QOS)
        self.truth_pub = self.create_publisher(JointState, names.TRUTH_TOPIC, qos.STREAM_QOS)
        # a hook and a payload gyro on the two-mode crane
        self.payload_gyro = PayloadGyro(self, self.config) if is_two_mode(self.config) else None
        self.stats_pub = self.create_publisher(RigMoveStats, names.RIG_STATS_TOPIC, qos.EVENT_QOS)
        self._tally = MoveTally()
        self._refused = {}
        self._guard = SetpointGuard(p["max_setpoint_step"])
        self._refusing = False
        self._noise_move = 0
        self._imu = Imu()
        self._imu.header.frame_id = "pendulum_gyro"
        self._imu.orientation_covariance[0] = -1.0          # no orientation estimate
        self._imu.linear_acceleration_covariance[0] = -1.0  # no accelerometer
        sigma = self.config.gyro.noise_density_dps_rthz * (self.config.rate_hz / 2) ** 0.5
        self._imu.angular_velocity_covariance[8] = (sigma * 0.017453292519943295) ** 2
        self._js = JointState(name=[names.JOINT])
        self._truth = JointState(name=["pendulum"])
        self.received = 0
        self.missing = 0
        self._last_moving = 0.0       # ... of the last setpoint of a move
        self._lock = threading.Lock()
        rate = self.config.rate_hz
        # the rig's own stop, ZV-shaped for every mode of the rig
        self._stop_shaper = stop_shaper(self.config)
        # the setpoint stream held by sequence number, watched by the link watchdog
        self._link = RealtimeLink(int(round(p["realtime_delay"] * rate)), self.period_ns,
                                  max(1, int(round(p["link_timeout"] * rate))),
                                  self._stop_shaper, rate)
        self._hold = self._link.hold
        self._t0 = time.perf_counter_ns()
        self._traj = None             # the trajectory input (input joint_trajectory)
        if p["input"] == "joint_trajectory":
            if self.clock_mode != "realtime":
                raise ConfigError("input = 'joint_trajectory' needs clock = 'realtime' (an axis "
                                  "under a trajectory controller ticks on its own clock)", "clock")
            self._traj = TrajectoryInput(self, p["start_position"])
        else:
            self._setpoint_sub = self.create_subscription(
                Setpoint, names.SETPOINT_TOPIC, self._on_setpoint, qos.STREAM_IN_QOS)
        self._stop = threading.Event()
        self._line = None
        if self.clock_mode == "realtime":
            self._thread = threading.Thread(target=self._realtime_loop, daemon=True)
        else:
            # the grid starts at the wall time (whole periods), so stamps read as dates
            start = time.time_ns() // self.period_ns * self.period_ns
            self._line = LockstepLine(self.period_ns, start, p["hold_wait"], p["move_wait"])
            self.clock_pub = self.create_publisher(Clock, names.CLOCK_TOPIC, qos.CLOCK_QOS)
            self._clock_msg = Clock()
            self._thread = threading.Thread(target=self._lockstep_loop, daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"rig '{self.config.name}' (f_d={self.config.fd:.3f} Hz, zeta={self.config.zeta:.3f}), "
            f"clock {self.clock_mode}, {self.config.rate_hz:g} Hz, carriage at "
            f"{p['start_position']:g} m"
            + (f"; following trajectories on {p['trajectory_topic']}" if self._traj else ""))

    def _on_change(self, changed):
        self._guard.max_step = self.params["max_setpoint_step"]

    # --- outputs ---
    def _publish(self, sample, stamp_ns, gyro=True):
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        if gyro:
            imu = self._imu
            imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nsec
            imu.angular_velocity.z = sample.gyro_rate
            self.gyro_pub.publish(imu)
            if self.payload_gyro is not None:
                self.payload_gyro.publish(sample, sec, nsec)
        js = self._js
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
        js.position = [sample.carriage_position]
        js.velocity = [sample.carriage_velocity]
        self.carriage_pub.publish(js)
        if self._traj is not None:
            self._traj.publish(sample, stamp_ns)
        if gyro and self.params["publish_truth"]:
            tr = self._truth
            tr.header.stamp.sec, tr.header.stamp.nanosec = sec, nsec
            tr.position = [sample.theta]
            tr.velocity = [sample.theta_dot]
            self.truth_pub.publish(tr)

    # --- one setpoint, applied or refused ---
    def _publish_stats(self, done, message=""):
        stats = RigMoveStats(move_id=done[0], received=done[1], applied=done[2],
                             refused=self._refused.pop(done[0], 0), message=message)
        stats.header.stamp = self.get_clock().now().to_msg()
        self.stats_pub.publish(stats)

    def _apply(self, setpoint, move_id, phase, last, sample=0):
        """The setpoint tuple to step with (None = hold); counts the move's statistics."""
        if phase != HOLD:
            self._last_moving = time.monotonic()
        if phase == PREROLL and move_id != self._noise_move:
            self._noise_move = move_id
            self.sim.reseed_noise(move_seed(self.params["seed"], move_id,
                                            self.params["fresh_noise"]))
        counted = move_id if phase > PREROLL else 0
        if self._guard.accept(setpoint[0], self.sim.position):
            if self._refusing:
                self._refusing = False
                self.get_logger().info(f"setpoints accepted again at {setpoint[0]:.5f} m")
            done = self._tally.applied(counted, last)
            if done is not None:
                self._publish_stats(done)
            return setpoint
        if counted:
            self._refused[counted] = self._refused.get(counted, 0) + 1
        if not self._refusing:
            self._refusing = True
            self.get_logger().warning(
                f"setpoint {setpoint[0]:.5f} m is {abs(setpoint[0] - self.sim.position) * 1e3:.1f} "
                f"mm from the carriage at {self.sim.position:.5f} m (max_setpoint_step "
                f"{self._guard.max_step * 1e3:g} mm per tick): refused, holding (a restarted "
                "player or rig?)")
        return None

    def _on_setpoint(self, msg):
        self.received += 1
        counted = msg.move_id if msg.phase > PREROLL else 0
        setpoint = (msg.position, msg.velocity, msg.acceleration)
        if self.clock_mode == "realtime":
            with self._lock:
                self._tally.received(counted)
                arrival = (time.perf_counter_ns() - self._t0) / self.period_ns
                self._link.push(msg.seq, common.stamp_ns(msg.header.stamp),
                                (setpoint, msg.move_id, msg.phase, msg.last, msg.move_sample),
                                arrival)
            return
        with self._lock:
            self._tally.received(counted)
        self._line.push(common.stamp_ns(msg.header.stamp),
                        (setpoint, msg.move_id, msg.phase, msg.last, msg.move_sample),
                        moving=msg.phase != HOLD)

    def _publish_clock(self):
        """The rig's time (the end of the newest step) on /clock."""
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(self._line.t,
                                                                          1_000_000_000)
        self.clock_pub.publish(self._clock_msg)

    def _stream_alive(self):
        return self._setpoint_sub.get_publisher_count() > 0

    def _lockstep_loop(self):
        """Step on the rig's grid: with the stream's setpoints while it comes, free
        otherwise (:class:`LockstepLine`); the time after each step goes on /clock."""
        line, period = self._line, self.period_ns
        anchor, k, free = None, 0, False
        last, stop = None, collections.deque()     # the last setpoint applied; own stop
        self._publish_clock()
        while not self._stop.is_set():
            kind, item = line.take(self._stream_alive, self._publish_clock, self._stop)
            if kind == STOPPED:
                break
            applied = None
            if kind == FREE:
                now = time.perf_counter_ns()
                if anchor is None or now - (anchor + k * period) > FREE_RESYNC_NS:
                    anchor, k = now, 0
                deadline = anchor + k * period
                k += 1
                if deadline > now:
                    self._stop.wait((deadline - now) * 1e-9)
                if not free and last is not None:
                    stop.extend(self._own_stop(*last))
                    last = None
                free = True
                if stop:
                    # the stream stopped mid-move (a killed player): the rig's own shaped
                    # stop, as the realtime rig's watchdog does; then the first setpoint
                    # taken must lie within a step of where the carriage came to rest
                    applied = tuple(stop.popleft())
                    self._guard.reset()
            else:
                anchor = None
                with self._lock:
                    if kind == GAP:
                        self.missing += 1
                        self._guard.tick()
                    else:
                        if free:
                            # a stream taken up after running free: its first setpoint is
                            # checked against the carriage, not against what was held
                            self._guard.reset()
                            free = False
                        applied = self._apply(*item[:4])
                        if applied is not None:
                            last = (item, applied)
            self._publish(self.sim.step(applied), line.t + period)
            line.advance()
            if (line.t // period) % CLOCK_EVERY == 0:
                self._publish_clock()

    def _own_stop(self, item, held):
        """Rows (position, velocity, acceleration) of the rig's own ZV-shaped stop from the
        setpoint ``held`` of ``item``'s move, if it moves; reported on rig/move_stats."""
        p, v, a = held
        if abs(v) < 1e-9 and abs(a) < 1e-9:
            return []
        rate = self.config.rate_hz
        rows = shaped_stop(p, v, a, self._stop_shaper, rate)
        move_id = item[1]
        message = (f"the setpoint stream stopped at t = {item[4] / rate:.2f} s of the move (no "
                   "setpoint within move_wait, or its publisher left the graph); the rig "
                   f"brought the carriage to rest itself with a ZV-shaped stop from {v:.3f} "
                   f"m/s at {p:.4f} m")
        with self._lock:
            done = self._tally.applied(0, False)
            self._publish_stats(done or (move_id, 0, 0), message)
        self.get_logger().warning(f"move {move_id}: {message}")
        return rows

    def _realtime_loop(self):
        from zvshape_ros.nodes.rig.link import realtime_tick

        period, t0 = self.period_ns, self._t0
        # the node's clock (use_sim_time), shifted by the two-host tests' offset hook
        wall0 = self.get_clock().now().nanoseconds + rig_clock_offset_ns()
        k = 0
        while not self._stop.is_set():
            deadline = t0 + k * period
            now = time.perf_counter_ns()
            if deadline - now > 250_000:
                time.sleep((deadline - now - 250_000) * 1e-9)
            while time.perf_counter_ns() < deadline:
                pass
            if now - deadline > BEHIND_WARNING and not k % 1000:
                self.get_logger().warning(
                    f"the realtime loop runs {(now - deadline) * 1e-9:.2f} s behind its "
                    "deadlines: the machine is too slow for the realtime rig (the lockstep "
                    "clock slows down instead)", throttle_duration_sec=5.0)
            tick_wall = wall0 + k * period
            if self._traj is None:
                realtime_tick(self, k, tick_wall)
            else:
                with self._lock:
                    item = self._traj.take(tick_wall)
                    applied = self._apply(*item) if item is not None else None
                    if item is None:
                        self._guard.tick()
                self._publish(self.sim.step(applied), tick_wall + period)
            k += 1

    # --- life cycle ---
    def drained(self):
        # a move's setpoints (its stop ramp, on shutdown) are still coming: keep stepping
        return time.monotonic() - self._last_moving > 0.2

    def close(self):
        self._stop.set()
        if self._line is not None:
            self._line.wake()
        self._thread.join(2.0)
        if self.clock_mode == "realtime":
            hold = self._hold
            self.get_logger().info(
                f"setpoints received {self.received}, applied {hold.applied}, "
                f"ticks held {hold.held}, dropped as late {hold.dropped}, refused "
                f"{self._guard.refused}, watchdog stops {self._link.watchdog.trips}")
        else:
            self.get_logger().info(f"setpoints received {self.received}, missing {self.missing}, "
                                   f"late {self._line.late}, refused {self._guard.refused}")


def main(args=None):
    common.run_node(RigSimulatorNode, args)


if __name__ == "__main__":
    main()
