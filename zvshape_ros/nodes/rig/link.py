"""The realtime rig simulator's tick: the setpoint link (:mod:`zvshape_ros.rig.link`) glued
to the simulator and its topics. Kept out of ``rig_simulator.py`` so the node stays small.

Test hook: the environment variable ``ZVSHAPE_TEST_CLOCK_OFFSET`` [s] shifts the realtime
rig's own wall clock by that much, as a rig computer whose clock is off would be (the
two-host tests set +-0.2 s). The rig never compares the setpoints' stamps with its clock,
so nothing but the stamps it publishes before the first setpoint depends on it.
"""

import os

from zvshape_ros.shaping import Mode, build_kernel
from zvshape_ros.nodes.two_mode import is_two_mode

CLOCK_OFFSET_VARIABLE = "ZVSHAPE_TEST_CLOCK_OFFSET"


def stop_shaper(config):
    """The impulse shaper of the rig's own stop (its watchdog's, and the lockstep rig's when
    the followed stream stops mid-move): the positive ZV shaper of every mode of the rig,
    convolved (eq. 23), as the shaping library builds it; ``(times [s], amplitudes)``.

    Examples
    --------
    >>> from zvshape_ros.rig import load_rig_config
    >>> times, amps = stop_shaper(load_rig_config("double_pendulum_ideal"))
    >>> len(times), round(float(times[-1]), 3)                  # 1/(2 f_1) + 1/(2 f_2)
    (4, 0.816)
    """
    modes = config.modes if is_two_mode(config) else (config,)
    kernel = build_kernel("zv", [Mode.from_damped(m.fd, m.zeta) for m in modes])
    return kernel.times, kernel.weights


def rig_clock_offset_ns(environ=None):
    """The test hook's clock offset [ns] (0 unless ``ZVSHAPE_TEST_CLOCK_OFFSET`` is set)."""
    text = (os.environ if environ is None else environ).get(CLOCK_OFFSET_VARIABLE, "").strip()
    try:
        return int(round(float(text) * 1e9)) if text else 0
    except ValueError:
        return 0


def trip_message(trip, timeout_s):
    """The sentence a watchdog stop (:attr:`RealtimeLink.trip`) is reported with
    (``RigMoveStats.message``)."""
    move_id, moved, (position, velocity, _) = trip
    return (f"link to the player lost at t = {moved:.2f} s: no setpoint for "
            f"{timeout_s * 1e3:.0f} ms (link_timeout); the rig brought the carriage to rest "
            f"itself with a ZV-shaped stop from {velocity:.3f} m/s at {position:.4f} m")


def realtime_tick(node, k, tick_wall_ns):
    """One tick of the realtime rig: take what is due, step the physics, publish."""
    link, sim = node._link, node.sim

    def state():
        now = sim.current()
        return sim.position, now.carriage_velocity, now.carriage_acceleration

    applied, caught = None, None
    with node._lock:
        kind, payload = link.next(k, state)
        if kind == "catch-up":
            # the time line moved a tick forward between moves: the tick it passed over
            # is stepped and published now too (no sample missing from the record)
            if payload is None:
                node._guard.tick()
            caught = (sim.step(None if payload is None else node._apply(*payload)),
                      link.hold.stamp_at(k - 1) + node.period_ns)
            kind, payload = link.next(k, state, retime=False)
        if kind == "setpoint":
            applied = node._apply(*payload)
        elif kind == "stop":
            # the rig's own stop: afterwards the first setpoint applied must lie within one
            # tick's step of where the carriage came to rest (however long it held)
            node._guard.reset()
            applied = payload
        elif kind == "extrapolate":
            node._guard.tick()
            applied = payload
        else:
            node._guard.tick()
        trip = link.trip
        link.trip = None
        if trip is not None:
            message = trip_message(trip, node.params["link_timeout"])
            done = node._tally.applied(0, False)
            node._publish_stats(done or (trip[0], 0, 0), message)
            node.get_logger().warning(f"move {trip[0]}: {message}")
    stamp = link.hold.stamp_at(k)
    stamp = (tick_wall_ns - link.hold.delay * node.period_ns if stamp is None else stamp) \
        + node.period_ns
    if caught is not None:
        node._publish(*caught)
    sample = sim.step(applied)
    if kind != "skip":
        node._publish(sample, stamp)
