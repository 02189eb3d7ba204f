"""The rig's end of the setpoint link, in simulated time (no ROS): hold by sequence number
whatever the hosts' clocks, the watchdog, and the rig's own shaped stop; and that stop in a
real rig process on the two-mode crane (marked ros)."""

import math
import time

import numpy as np
import pytest

from zvshape_ros.errors import InputError
from zvshape_ros.rig import RigSimulator, simulate
from zvshape_ros.rig.link import LinkWatchdog, RealtimeLink, SeqHold, check_shaper, shaped_stop
from zvshape_ros.shaping import Mode, build_kernel

PERIOD = 1_000_000


def zv(*modes):
    """(times, amplitudes) of the shaping library's positive ZV shaper of ``modes``."""
    kernel = build_kernel("zv", [Mode.from_damped(fd, zeta) for fd, zeta in modes])
    return kernel.times, kernel.weights


ZV = zv((1.42, 0.15))


def pulse(n=600):
    t = np.arange(n) / 1000.0
    a = np.where(t < 0.3, np.sin(2 * np.pi * t / 0.3), 0.0)
    v = np.cumsum(a) / 1000.0
    p = np.cumsum(v) / 1000.0
    return np.column_stack([p, v, a])


@pytest.mark.parametrize("clock_offset_ms", [-200, 0, 200, 12345])
def test_seq_hold_is_the_lockstep_physics_whatever_the_clock_offset(clock_offset_ms):
    # setpoint k stamped on the player's clock, arriving with up to 19 ms of jitter, the
    # rig's ticks on its own clock, offset by clock_offset_ms and a fraction of a period
    rng = np.random.default_rng(2)
    sp = pulse()
    lockstep = simulate("measured", sp, seed=3)
    hold, sim = SeqHold(delay_ticks=20, period_ns=PERIOD), RigSimulator("measured", seed=3)
    sim.reset(position=0.0)
    stamp0 = 1_797_000_000_000_000_000
    arrival = np.maximum.accumulate(np.arange(len(sp)) + rng.uniform(0, 19, len(sp)))
    arrival += clock_offset_ms + 0.37          # in ticks of the rig's clock
    out, stamps, i, tick = [], [], 0, int(math.floor(arrival[0]))
    while len(out) < len(sp):
        while i < len(sp) and arrival[i] <= tick:
            hold.push(i, stamp0 + i * PERIOD, tuple(sp[i]), arrival[i])
            i += 1
        item = hold.take(tick)
        if item is not None or hold.applied:
            out.append(sim.step(item))
            stamps.append(hold.stamp_at(tick) + PERIOD)
        tick += 1
    assert (hold.applied, hold.dropped, hold.held) == (len(sp), 0, 0)
    assert np.array_equal([o.gyro_rate for o in out], lockstep["gyro_rate"])
    # outputs on the setpoints' time line, as the lockstep rig stamps them
    assert np.array_equal(stamps, stamp0 + (np.arange(len(sp)) + 1) * PERIOD)


def test_seq_hold_counts_late_setpoints_and_follows_a_new_stream():
    hold = SeqHold(delay_ticks=2, period_ns=PERIOD)
    for k in range(5):
        hold.push(k, k * PERIOD, k, arrival_tick=k + 0.5)
    assert hold.offset == 3 and [hold.take(t) for t in range(3, 8)] == [0, 1, 2, 3, 4]
    hold.push(5, 5 * PERIOD, 5, arrival_tick=20.0)       # a stall: due at tick 8
    assert hold.take(20) is None and hold.dropped == 1   # ticks 8..19 held, then too late
    hold.push(0, 0, "new", arrival_tick=30.0)            # seq went back: a restarted player
    assert hold.offset == 32 and hold.take(32) == "new"
    with pytest.raises(InputError, match=r"realtime_delay = -1: must be >= 0"):
        SeqHold(-1, PERIOD)


@pytest.mark.parametrize("first_lag,later_lag", [(40.3, 2.3), (2.3, 40.3)])
def test_realtime_link_retimes_between_moves_without_a_sample_missing(first_lag, later_lag):
    # the first setpoints of a hold came late (a loaded start) and the later ones early, or
    # the other way round: the hold's time line walks a tick per RETIME_EVERY towards the
    # arrivals, and the outputs, stamped on the stream's time line, keep one per period
    link = RealtimeLink(delay_ticks=5, period_ns=PERIOD, timeout_ticks=50, shaper=ZV,
                        rate=1000.0)
    n, stamps, kinds = 6000, [], []
    arrivals = {k: k + (first_lag if k < 200 else later_lag) for k in range(n)}
    pending = sorted(arrivals, key=arrivals.get)
    offset0 = None
    for tick in range(n + 100):
        while pending and arrivals[pending[0]] <= tick:
            k = pending.pop(0)
            link.push(k, k * PERIOD, ((0.0, 0.0, 0.0), 0, 0, False, 0), arrival_tick=arrivals[k])
        offset0 = link.hold.offset if offset0 is None else offset0
        kind, _ = link.next(tick, lambda: (0.0, 0.0, 0.0))
        kinds.append(kind)
        if kind == "catch-up":
            stamps.append(link.hold.stamp_at(tick - 1) + PERIOD)
            kind, _ = link.next(tick, lambda: (0.0, 0.0, 0.0), retime=False)
        if kind != "skip" and link.hold.stamp_at(tick) is not None:
            stamps.append(link.hold.stamp_at(tick) + PERIOD)
    # it did retime: a tick passed over (arrivals got earlier) or a tick repeated (later)
    walked = kinds.count("catch-up") if later_lag < first_lag else kinds.count("skip")
    assert walked == abs(link.hold.offset - offset0) > 30, (walked, link.hold.offset, offset0)
    assert np.all(np.diff(stamps) == PERIOD), np.unique(np.diff(stamps))


def test_after_its_stop_the_rig_applies_no_hold_setpoint_even_when_it_retimes():
    # the two-host link test: after the rig's own stop the link came back and the player's
    # hold setpoints (at the end of its own stop ramp, 39 mm further) arrived late, then
    # on time; the hold's time line walked forward, and the setpoint a catch-up passed
    # over went to the carriage unfiltered (a 39 mm step, a 15 deg swing). Now a catch-up
    # passes the watchdog too: nothing but a new move's pre-roll is applied.
    link = RealtimeLink(delay_ticks=5, period_ns=PERIOD, timeout_ticks=50, shaper=ZV,
                        rate=1000.0)
    state = (0.26, 0.1, 0.0)
    for k in range(300):
        link.push(k, k * PERIOD, ((0.2 + k * 1e-4, 0.1, 0.0), 3, 2, False, k), arrival_tick=k + 0.2)
    kinds = [link.next(tick, lambda: state)[0] for tick in range(1000)]
    assert link.trip is not None and "stop" in kinds
    hold = ((0.3036, 0.0, 0.0), 0, 0, False, 0)
    arrivals = {k: k + (300.2 if k < 1500 else 5.2) for k in range(1000, 6000)}
    pending = sorted(arrivals, key=arrivals.get)
    out = []
    for tick in range(1000, 6000):
        while pending and arrivals[pending[0]] <= tick:
            k = pending.pop(0)
            link.push(k, k * PERIOD, hold, arrival_tick=arrivals[k])
        kind, payload = link.next(tick, lambda: state)
        out.append((kind, payload))
        if kind == "catch-up":
            out.append(link.next(tick, lambda: state, retime=False))
    catch_ups = [p for k, p in out if k == "catch-up"]
    assert len(catch_ups) > 30                               # it did walk the time line
    assert all(p is None for p in catch_ups), catch_ups[:3]
    assert not [k for k, _ in out if k == "setpoint"]        # no hold applied after the stop
    assert link.ignored > 3500                              # every hold that came


def test_guard_checks_the_first_setpoint_after_a_reset_against_the_carriage():
    from zvshape_ros.rig import SetpointGuard

    guard = SetpointGuard(0.005)
    assert guard.accept(0.26, position=0.26)
    guard.reset()                              # the rig's own stop ended here
    for _ in range(1000):                      # held for a second: no widening now
        guard.tick()
    assert not guard.accept(0.3036, position=0.2647)     # a 39 mm step
    assert guard.accept(0.2650, position=0.2647)         # where the carriage is
    for _ in range(10):                        # lost setpoints mid-move still widen it
        guard.tick()
    assert guard.accept(0.2650 + 0.04, position=0.2650)


def test_watchdog_trips_only_in_a_move_and_waits_for_a_new_one():
    dog = LinkWatchdog(timeout_ticks=50)
    assert not any(dog.tick(None) for _ in range(500))          # between moves: nothing
    dog.tick((9, 1, False))                                      # pre-roll of move 9
    assert [dog.tick(None) for _ in range(51)].index(True) == 50
    assert not dog.accepts(9, 2) and not dog.accepts(0, 0)      # the rest of move 9, holds
    assert dog.accepts(10, 1) and dog.accepts(0, 0)              # a new move's pre-roll
    dog.tick((10, 2, True))                                      # its last sample
    assert not any(dog.tick(None) for _ in range(500))


@pytest.mark.parametrize("a0", [0.0, 1.2, -2.0])
def test_shaped_stop_is_continuous_with_bounded_jerk(a0):
    p0, v0, rate = 0.25, 0.08, 1000.0
    stop = shaped_stop(p0, v0, a0, ZV, rate=rate)
    full = np.vstack([[p0, v0, a0], stop])
    assert np.all(np.abs(np.diff(full[:, 0])) < 1e-3)              # no position step
    assert np.all(np.abs(np.diff(full[:, 1])) < 2.5e-3)            # nor velocity step
    jerk = np.abs(np.diff(full[:, 2])) * rate
    dv = v0 + a0 * 0.05
    assert jerk.max() <= abs(a0) * math.pi / 0.2 + abs(dv) * 2 * math.pi / 0.2 ** 2 + 1e-6
    assert tuple(stop[-1, 1:]) == (0.0, 0.0)
    # the velocity is the integral of the acceleration, the position that of the velocity
    assert np.allclose(np.diff(full[:, 1]) * rate, (full[1:, 2] + full[:-1, 2]) / 2, atol=2e-3)


def swing_after(stop_rows, v0, settle=3000):
    """Swing amplitude [rad] left on the measured rig after running at v0 and stopping."""
    sim = RigSimulator("measured", seed=0)
    cfg = sim.config
    sim.reset(0.0)
    n = 3000
    ramp = np.clip(np.arange(n) / 2000.0, 0, 1)      # a slow start: little swing of its own
    p = np.cumsum(v0 * ramp) / 1000.0
    for k in range(n):
        sim.step((p[k], v0 * ramp[k], 0.0))
    swing_at_stop = sim.state
    for row in stop_rows(p[-1]):
        sim.step(tuple(row))
    w = 2 * math.pi * cfg.fd
    amp = 0.0
    for _ in range(settle):
        s = sim.step(None)
        amp = max(amp, math.hypot(s.theta, s.theta_dot / w))
    return amp, swing_at_stop


def test_rig_stop_leaves_far_less_swing_than_a_dead_stop():
    v0 = 0.08
    cfg = RigSimulator("measured").config
    shaped, _ = swing_after(lambda p: shaped_stop(p, v0, 0.0, zv((cfg.fd, cfg.zeta)), 1000.0), v0)
    dead, _ = swing_after(lambda p: [(p, 0.0, 0.0)], v0)
    # a dead stop at 0.08 m/s swings the pendulum by degrees; the shaped stop adds little
    assert dead > math.radians(1.0), dead
    assert shaped < 0.1 * dead, (shaped, dead)


def test_realtime_link_stops_on_its_own_and_takes_the_next_move():
    link = RealtimeLink(delay_ticks=5, period_ns=PERIOD, timeout_ticks=50, shaper=ZV,
                        rate=1000.0)
    state = (0.1, 0.05, 0.0)
    kinds = []
    for k in range(300):                       # move 3 streams 300 samples, then silence
        link.push(k, k * PERIOD, ((0.1, 0.05, 0.0), 3, 2, False, k), arrival_tick=k + 0.2)
    for tick in range(2000):
        kind, row = link.next(tick, lambda: state)
        kinds.append(kind)
    assert kinds.count("setpoint") == 300 and link.trip[0] == 3
    assert link.trip[1] == pytest.approx(0.350, abs=0.002)     # 299 samples + 51 silent ticks
    assert kinds.count("stop") == len(shaped_stop(*state, ZV, 1000.0))
    # the link is back: the old move's samples are ignored, a new move's are applied
    for k in range(2000, 2100):
        link.push(k, k * PERIOD, ((0.2, 0.0, 0.0), 3, 2, False, k), arrival_tick=k + 100.2)
    for k in range(2100, 2200):
        link.push(k, k * PERIOD, ((0.2, 0.0, 0.0), 4, 1, False, 0), arrival_tick=k + 100.2)
    later = [link.next(t, lambda: state)[0] for t in range(2000, 2400)]
    assert link.ignored == 100 and later.count("setpoint") == 100


def test_a_shaper_that_would_not_stop_the_carriage_is_refused():
    with pytest.raises(InputError, match=r"shaper = \[0.5, 0.4\]: must be amplitudes summing to 1"):
        shaped_stop(0.1, 0.2, 0.0, ([0.0, 0.3], [0.5, 0.4]), rate=1000.0)
    with pytest.raises(InputError, match=r"times from 0 s on, increasing"):
        check_shaper(([0.1, 0.3], [0.5, 0.5]))


#: The move of the node test below: a ZV-shaped (both modes) start to V0, then cruising.
V0 = 0.1


@pytest.mark.ros
@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_the_rigs_own_stop_leaves_no_mode_of_the_two_mode_crane_swinging(suite, clock):
    # The setpoints stop in the middle of a move at 0.1 m/s: the realtime rig's watchdog,
    # or the lockstep rig once move_wait has passed, brings the ideal two-mode crane to rest
    # itself. Shaped for mode 1 only, that stop left the payload swinging in mode 2 (0.35
    # deg, 0.12 rad/s); shaped for both modes the crane is still after it.
    import rclpy
    from sensor_msgs.msg import Imu, JointState

    from helpers import spin_until
    from zvshape_interfaces.msg import RigMoveStats, Setpoint
    from zvshape_ros import names
    from zvshape_ros.nodes import qos
    from zvshape_ros.rig import load_rig_config
    from zvshape_ros.shaping import design_move

    rig = "double_pendulum_ideal"
    suite.start(rig, nodes=("rig_simulator",), clock=clock,
                rig_simulator={"move_wait": 0.5, "hold_wait": 0.5})
    node = suite.node
    stats = []
    node.create_subscription(RigMoveStats, names.RIG_STATS_TOPIC, stats.append, qos.EVENT_QOS)
    pub = node.create_publisher(Setpoint, names.SETPOINT_TOPIC, qos.STREAM_QOS)
    # the three 1 kHz streams are taken in bulk from a node no executor spins (a callback
    # per message would fall behind the rig)
    side = rclpy.create_node(f"stop_watch_{time.monotonic_ns()}", context=node.context,
                             namespace=names.DEFAULT_NAMESPACE)
    subs = {topic: side.create_subscription(kind, topic, lambda m: None, qos.STREAM_IN_QOS)
            for topic, kind in ((names.CARRIAGE_TOPIC, JointState), (names.GYRO_TOPIC, Imu),
                                (names.PAYLOAD_GYRO_TOPIC, Imu))}
    seen = {topic: [] for topic in subs}      # (stamp [ns], velocity or rate)

    def drain():
        for topic, sub in subs.items():
            while (taken := sub.handle.take_message(sub.msg_type, False)) is not None:
                msg = taken[0]
                value = msg.velocity[0] if topic == names.CARRIAGE_TOPIC else \
                    msg.angular_velocity.z
                seen[topic].append((stamp_ns(msg), value))
        return True

    try:
        assert spin_until(node, lambda: drain() and seen[names.CARRIAGE_TOPIC]
                          and pub.get_subscription_count() >= 1
                          and all(sub.get_publisher_count() for sub in subs.values()), 30.0)
        modes = [Mode.from_damped(m.fd, m.zeta) for m in load_rig_config(rig).modes]
        start = design_move("zv", unshaped="versine", use="acceleration", modes=modes,
                            velocity_change=V0, duration=1.5, rate=1000.0)
        cruise = np.arange(1, 501) / 1000.0
        pos = np.concatenate([np.zeros(200), start.position, start.position[-1] + V0 * cruise])
        vel = np.concatenate([np.zeros(200), start.velocity, np.full(cruise.size, V0)])
        acc = np.concatenate([np.zeros(200), start.acceleration, np.zeros(cruise.size)])
        # stamped a second ahead of the rig's clock, on its grid: the lockstep rig takes the
        # stream up there; the realtime rig applies it by sequence number
        t0 = seen[names.CARRIAGE_TOPIC][-1][0] // 1_000_000 * 1_000_000 + 1_000_000_000
        for k in range(pos.size):
            sp = Setpoint(seq=k, move_id=7, phase=Setpoint.PHASE_PREROLL if k < 200 else
                          Setpoint.PHASE_MOVE, move_sample=max(k - 200, 0),
                          position=float(pos[k]), velocity=float(vel[k]),
                          acceleration=float(acc[k]))
            sp.header.stamp.sec, sp.header.stamp.nanosec = divmod(t0 + k * 1_000_000,
                                                                  1_000_000_000)
            pub.publish(sp)
        # ... and then none: the stream stopped mid-move

        def rest_after_cruise():
            """Stamp of the first carriage state at rest after the cruise, or None."""
            samples = seen[names.CARRIAGE_TOPIC]
            cruising = [i for i, (_, v) in enumerate(samples) if v > 0.5 * V0]
            rest = next((t for t, v in samples[cruising[-1]:] if v == 0.0), None) \
                if cruising else None
            return rest

        assert spin_until(node, lambda: drain() and any("rest itself" in s.message
                                                        for s in stats), 60.0), stats
        assert f"from {V0:.3f} m/s" in stats[-1].message, stats[-1].message
        assert spin_until(node, lambda: drain() and rest_after_cruise() is not None, 30.0), \
            "the carriage never came to rest"
        end = rest_after_cruise()
        gyros = (names.GYRO_TOPIC, names.PAYLOAD_GYRO_TOPIC)
        assert spin_until(node, lambda: drain() and min(
            sum(t > end for t, _ in seen[g]) for g in gyros) >= 3000, 60.0)
    finally:
        side.destroy_node()
    swing = {g: max(abs(r) for t, r in seen[g] if t > end) for g in gyros}
    assert max(swing.values()) < 2e-3, swing       # [rad/s] (shaped for mode 1 only: 0.12)


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
