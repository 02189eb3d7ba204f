"""The player's rest check before a move (no ROS): the swing amplitude it reads from the
polled angle stream, against the simulated rigs' gyros at rest and a known swing."""

import math

import pytest

from zvshape_ros.nodes.parameters import spec
from zvshape_ros.nodes.player.rest import SwingMeter
from zvshape_ros.rig import load_rig_config, make_simulator

REST = math.radians(spec("zvshape_player", "rest_amplitude_deg").default)


def polled(sim, seconds, every=20):
    """A meter fed with the gyro of ``sim`` as the player polls it (every ``every`` ms)."""
    meter = SwingMeter()
    for k in range(int(seconds * 1000)):
        s = sim.step(None)
        if k % every == 0:
            meter.add(int(round(s.t * 1e9)), s.gyro_rate)
    return meter


@pytest.mark.parametrize("rig", ["measured", "double_pendulum"])
def test_a_rig_at_rest_is_at_rest_despite_its_gyro_noise_and_bias(rig):
    # the ADXRS300's noise and bias (no bias correction before the first move) stay below
    # the default threshold, or the player would wait rest_wait before every move
    config = load_rig_config(rig)
    w0 = 2 * math.pi * config.f0
    for seed in range(4):
        sim = make_simulator(config, seed=seed)
        sim.reset(position=0.0)
        amp = polled(sim, 2.0).amplitude(1.0 / config.fd, w0)
        assert amp < 0.7 * REST, (seed, math.degrees(amp))


def test_a_free_swing_reads_as_its_amplitude():
    config = load_rig_config("ideal")
    sim = make_simulator(config)
    sim.reset(position=0.0, theta=math.radians(2.0))
    w0 = 2 * math.pi * config.f0
    meter = polled(sim, 1.0)
    # the amplitude over the last period, e^(-zeta w0 t) below the 2 deg it started from
    amp = meter.amplitude(1.0 / config.fd, w0)
    mid = math.radians(2.0) * math.exp(-config.zeta * w0 * (1.0 - 0.5 / config.fd))
    assert amp == pytest.approx(mid, rel=0.1)
    assert meter.amplitude(2.0, w0) is None          # a longer period than seen: unknown
    meter.add(0, 0.0)                                # a stamp back (a restarted rig): afresh
    assert meter.seen_for() == 0.0
