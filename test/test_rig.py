"""Rig physics: configs against Sec. 5 / Table 4, the integrator against independent oracles."""

import copy
import math
import shutil
import sys

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.special import ellipk

from zvshape_ros.rig import (RIG_NAMES, MoveTally, RigSimulator, StampHold, closed_loop_response, find_config,
                             load_rig_config, make_simulator, rig_config_from_dict, simulate)
from zvshape_ros.rig import config as cfgmod
from zvshape_ros.errors import InputError

DEG = math.pi / 180


def raw(name):
    return yaml.safe_load(find_config(name).read_text())["rig"]


def custom(name="ideal", **sections):
    """A config dict from a shipped one with some section keys replaced."""
    d = copy.deepcopy(raw(name))
    for sec, changes in sections.items():
        d[sec] = {**d[sec], **changes} if isinstance(changes, dict) else changes
    return rig_config_from_dict(d, "custom")


# ------------------------------------------------------------------ paper's figures
@pytest.mark.parametrize("name, f0, fd, zeta, rtol", [
    ("table4", 1.50, None, 0.157, 5e-3),    # Sec. 5 remark on Table 4 as printed
    ("measured", 1.44, 1.42, 0.15, 5e-3),   # Sec. 5: "measured ... f_d = 1.42 Hz, zeta = 0.15 ... f0 = 1.44 Hz"
    ("ideal", 1.44, 1.42, 0.15, 5e-3),
])
def test_config_frequencies_match_paper(name, f0, fd, zeta, rtol):
    cfg = load_rig_config(name)
    assert_allclose(cfg.f0, f0, rtol=rtol)
    assert_allclose(cfg.zeta, zeta, rtol=rtol)
    if fd is not None:
        assert_allclose(cfg.fd, fd, rtol=1e-12)


def test_table4_by_hand():
    p = load_rig_config("table4").pendulum
    J = 36.20e-3 * 0.110 ** 2 + 2.82e-6
    k = 36.20e-3 * 9.81 * 0.110
    assert_allclose(load_rig_config("table4").f0, math.sqrt(k / J) / (2 * math.pi), rtol=1e-12)
    assert_allclose(p.zeta, 1.30e-3 / (2 * math.sqrt(k * J)), rtol=1e-12)


def test_measured_derivation_is_consistent():
    cfg = load_rig_config("measured")
    p = cfg.pendulum
    assert (p.mass, p.inertia) == (36.20e-3, 2.82e-6)  # kept from Table 4
    w0 = 2 * math.pi * 1.42 / math.sqrt(1 - 0.15 ** 2)
    assert_allclose(p.mass * p.gravity * p.length / (p.mass * p.length ** 2 + p.inertia), w0 ** 2, rtol=1e-12)
    assert 0.11 < p.length < 0.13
    assert_allclose(cfg.length_equivalent, (p.mass * p.length ** 2 + p.inertia) / (p.mass * p.length))


def test_mechanical_and_measured_forms_agree():
    m = load_rig_config("measured").pendulum
    cfg = custom("measured", pendulum={"mass": m.mass, "inertia": m.inertia, "length": m.length,
                                       "damping": m.damping, "fd": None, "zeta": None})
    assert_allclose([cfg.fd, cfg.zeta], [1.42, 0.15], rtol=1e-12)


# --------------------------------------------------------------- integrator oracles
def zoh_oracle(cfg, acc, theta0=0.0):
    """Exact discretisation of the linear eq. (37) with piecewise-constant acceleration."""
    w0, z, leq = 2 * math.pi * cfg.f0, cfg.zeta, cfg.length_equivalent
    A = np.array([[0, 1, 0], [-w0 ** 2, -2 * z * w0, -1 / leq], [0, 0, 0]])
    Phi = expm(A * cfg.dt)
    x, out = np.array([theta0, 0.0, 0.0]), []
    for a in acc:
        x[2] = a
        x = Phi @ x
        out.append(x[:2].copy())
    return np.array(out)


def pulse_setpoints(n=3000, accel=2.0, t_on=0.3):
    t = np.arange(n) / 1000.0
    a = np.where(t < t_on, accel * np.sin(np.pi * t / t_on) ** 2, 0.0)
    v = np.cumsum(a) / 1000.0
    return np.column_stack([np.cumsum(v) / 1000.0, v, a])


def test_ideal_linear_matches_exact_zoh_solution():
    cfg = load_rig_config("ideal")
    sp = pulse_setpoints()
    out = simulate(cfg, sp)
    ref = zoh_oracle(cfg, sp[:, 2])
    assert np.max(np.abs(ref[:, 0])) > 0.05  # a real swing (> 3 deg)
    assert_allclose(out["theta"], ref[:, 0], atol=1e-10)
    assert_allclose(out["theta_dot"], ref[:, 1], atol=1e-9)
    assert_allclose(out["gyro_rate"], out["theta_dot"], atol=1e-12)  # perfect gyro
    assert_allclose(out["carriage_acceleration"], sp[:, 2])


def test_nonlinear_matches_solve_ivp():
    cfg = custom("ideal", pendulum={"nonlinear": True})
    sp = pulse_setpoints(n=600, accel=8.0)
    out = simulate(cfg, sp)
    p = cfg.pendulum
    x, ref = [0.0, 0.0], []
    for a in sp[:, 2]:
        rhs = lambda t, s: [s[1], (-p.damping * s[1] - p.mass * p.gravity * p.length * np.sin(s[0])
                                   - p.mass * p.length * a * np.cos(s[0])) / p.moment]
        x = solve_ivp(rhs, (0, cfg.dt), x, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        ref.append(x)
    ref = np.array(ref)
    assert np.max(np.abs(ref[:, 0])) > 20 * DEG  # deep in the nonlinear range
    assert_allclose(out["theta"], ref[:, 0], atol=1e-9)


def test_energy_conserved_without_damping():
    cfg = custom("ideal", pendulum={"mass": 36.2e-3, "inertia": 2.82e-6, "length": 0.11, "damping": 0.0,
                                    "nonlinear": True, "fd": None, "zeta": None})
    p = cfg.pendulum
    sim = RigSimulator(cfg)
    sim.reset(theta=60 * DEG)
    energy = lambda th, om: 0.5 * p.moment * om ** 2 + p.mass * p.gravity * p.length * (1 - math.cos(th))
    e0 = energy(60 * DEG, 0.0)
    samples = [sim.step() for _ in range(10000)]
    drift = max(abs(energy(s.theta, s.theta_dot) - e0) for s in samples) / e0
    assert drift < 1e-9
    # large-amplitude period from the complete elliptic integral (independent oracle)
    th = np.array([s.theta for s in samples])
    t = np.array([s.t for s in samples])
    up = np.flatnonzero((th[:-1] < 0) & (th[1:] >= 0))
    tc = t[up] - th[up] * (t[up + 1] - t[up]) / (th[up + 1] - th[up])
    period = 4 * math.sqrt(p.moment / (p.mass * p.gravity * p.length)) * ellipk(math.sin(30 * DEG) ** 2)
    assert_allclose(np.diff(tc).mean(), period, rtol=1e-6)


@pytest.mark.parametrize("name", [n for n in RIG_NAMES if not n.startswith("double_pendulum")])
def test_small_angle_frequency_is_configured_fd(name):  # two modes: test_two_mode.py
    cfg = custom(name, gyro={"noise_density_dps_rthz": 0.0, "bias_random_dps": 0.0})
    sim = RigSimulator(cfg)
    sim.reset(theta=0.5 * DEG)
    s = [sim.step() for _ in range(6000)]
    th, t = np.array([x.theta for x in s]), np.array([x.t for x in s])
    # crossings of the true angle: spaced exactly 1/(2 fd) for a damped sinusoid
    i = np.flatnonzero(np.sign(th[:-1]) != np.sign(th[1:]))
    i = i[np.abs(th[i]) < 0.05 * DEG]  # before the oscillation sinks into the carriage's dither
    tc = t[i] - th[i] * (t[i + 1] - t[i]) / (th[i + 1] - th[i])
    assert len(tc) >= 6
    assert_allclose(1 / (2 * np.diff(tc[:6]).mean()), cfg.fd, rtol=1e-3)


# ------------------------------------------------------------------------- carriage
def minus3db(cfg):
    c = cfg.carriage
    f = np.linspace(0.1, 100, 200001)
    mag = np.abs(closed_loop_response(f, c.motor_time_constant, c.kp, c.ki))
    return f[np.argmax(mag < 2 ** -0.5)]


@pytest.mark.parametrize("bw", [14.0, 8.0, 25.0])
def test_carriage_bandwidth_linear_model(bw):
    cfg = custom("measured", carriage={"bandwidth_hz": bw})
    assert abs(minus3db(cfg) / bw - 1) < 0.10


def fitted_gain(cfg, f, amp=0.02, n=4000):
    t = np.arange(1, n + 1) / 1000.0
    ts = t - 1e-3  # setpoint held from the tick start
    sp = np.column_stack([amp * np.sin(2 * np.pi * f * ts), 2 * np.pi * f * amp * np.cos(2 * np.pi * f * ts),
                          -(2 * np.pi * f) ** 2 * amp * np.sin(2 * np.pi * f * ts)])
    y = simulate(cfg, sp, position=0.0)["carriage_position_true"]
    keep = t > 1.0  # after the transient
    M = np.column_stack([np.sin(2 * np.pi * f * ts[keep]), np.cos(2 * np.pi * f * ts[keep]), np.ones(keep.sum())])
    a, b, _ = np.linalg.lstsq(M, y[keep], rcond=None)[0]
    return math.hypot(a, b) / amp


def test_carriage_bandwidth_simulated_discrete_loop():
    cfg = load_rig_config("measured")
    assert abs(fitted_gain(cfg, 14.0) - 2 ** -0.5) < 0.1 * 2 ** -0.5
    assert abs(fitted_gain(cfg, 1.42) - 1) < 0.1


def test_feedforward_improves_tracking():
    sp = pulse_setpoints(n=1500, accel=2.0)
    err = {}
    for ff in ("none", "full"):
        out = simulate(custom("measured", carriage={"feedforward": ff}), sp)
        err[ff] = np.max(np.abs(out["carriage_position_true"] - sp[:, 0]))
    assert err["full"] < 0.2 * err["none"]


def test_encoder_quantum():
    cfg = load_rig_config("measured")
    q = 25.4e-3 / 600
    assert_allclose(cfg.encoder.resolution, q)
    out = simulate(cfg, pulse_setpoints(n=800))
    counts = out["carriage_position"] / q
    assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.max(np.abs(out["carriage_position"] - out["carriage_position_true"])) <= q / 2 + 1e-12
    assert len(np.unique(counts.round())) > 100


# ---------------------------------------------------------------------------- gyro
def test_gyro_saturates_at_300_dps():
    sim = RigSimulator("ideal")
    sim.reset(theta_dot=450 * DEG)
    s = sim.step()
    assert s.theta_dot > 300 * DEG
    assert_allclose(s.gyro_rate, 300 * DEG, rtol=1e-12)
    sim.reset(theta_dot=-450 * DEG)
    assert_allclose(sim.step().gyro_rate, -300 * DEG, rtol=1e-12)


def test_adc_quantisation_step():
    cfg = load_rig_config("measured")
    assert_allclose(cfg.gyro.adc_step_v, 10.0 / 65536)
    out = simulate(cfg, np.zeros((2000, 3)), seed=3)
    volts = 2.5 + 0.005 * out["gyro_rate"] / DEG
    codes = volts / cfg.gyro.adc_step_v
    assert_allclose(codes, np.round(codes), atol=1e-6)
    assert_allclose(cfg.gyro.rate_step, 10.0 / 65536 / 0.005 * DEG)


def test_gyro_noise_and_bias_statistics():
    cfg = custom("measured", gyro={"bias_random_dps": 0.0})
    out = simulate(cfg, np.zeros((20000, 3)), seed=5)
    rate = out["gyro_rate"] / DEG - out["theta_dot"] / DEG
    # first-order filter: noise bandwidth pi/2 * 40 Hz
    assert_allclose(rate.std(), 0.1 * math.sqrt(math.pi / 2 * 40), rtol=0.1)
    assert abs(rate.mean() - 0.5) < 0.05


def test_seeded_reproducibility():
    sp = pulse_setpoints(n=500)
    a, b, c = (simulate("measured", sp, seed=s)["gyro_rate"] for s in (7, 7, 8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_step_and_simulate_are_identical():
    sp = pulse_setpoints(n=700)
    out = simulate("measured", sp, seed=11)
    sim = RigSimulator("measured", seed=11)
    sim.reset(position=sp[0, 0])
    manual = [sim.step(tuple(r)) for r in sp]
    for name, arr in out.items():
        assert np.array_equal(arr, [getattr(m, name) for m in manual]), name


def test_state_round_trip_is_exact():
    sim = RigSimulator("measured", seed=2)
    for k in range(300):
        sim.step((0.001 * k, 0.0, 0.0))
    saved = sim.state
    first = [sim.step((0.3, 0.0, 0.0)) for _ in range(200)]
    sim.state = saved
    again = [sim.step((0.3, 0.0, 0.0)) for _ in range(200)]
    assert first == again
    assert sim.t == pytest.approx(0.5)


def test_missing_setpoint_holds_previous():
    a, b = RigSimulator("measured", seed=0), RigSimulator("measured", seed=0)
    a.step((0.01, 0.0, 0.0)), b.step((0.01, 0.0, 0.0))
    assert a.step(None) == b.step((0.01, 0.0, 0.0))


def run_on_own_clock(setpoints, arrival_ns, delay_ns, phase_ns, period_ns=1_000_000):
    """Replay the realtime rig's loop in simulated time: setpoint k is stamped k periods,
    arrives at arrival_ns[k], and the rig ticks at phase + j periods with a StampHold."""
    hold, sim = StampHold(delay_ns), RigSimulator("measured", seed=3)
    sim.reset(position=setpoints[0][0])
    order = np.argsort(arrival_ns, kind="stable")
    out, i, tick = [], 0, phase_ns
    while i < len(order) or len(hold):
        while i < len(order) and arrival_ns[order[i]] <= tick:
            hold.push(order[i] * period_ns, tuple(setpoints[order[i]]))
            i += 1
        sp = hold.take(tick)
        if sp is not None or hold.applied:
            out.append(sim.step(sp))
        tick += period_ns
    return hold, out


def test_own_clock_with_jitter_below_delay_is_the_lockstep_physics():
    # the issue: "the physics must not depend on message arrival jitter"
    rng = np.random.default_rng(5)
    sp = pulse_setpoints(n=600)
    delay = 20_000_000
    lockstep = simulate("measured", sp, seed=3)
    for phase in (0, 250_000, 999_999):
        # bursts and stalls up to 19 ms, arrivals in stamp order (one DDS writer)
        arrival = np.maximum.accumulate(np.arange(len(sp)) * 1_000_000
                                        + rng.integers(0, delay - 1_000_000, len(sp)))
        hold, out = run_on_own_clock(sp, arrival, delay, phase)
        assert (hold.applied, hold.dropped) == (len(sp), 0)
        assert np.array_equal([o.gyro_rate for o in out[:len(sp)]], lockstep["gyro_rate"])
        assert np.array_equal([o.carriage_position for o in out[:len(sp)]], lockstep["carriage_position"])


def test_own_clock_counts_late_setpoints_and_held_ticks():
    sp = pulse_setpoints(n=200)
    arrival = np.arange(len(sp)) * 1_000_000
    arrival[100:113] = 112_500_000           # a stall: stamps 100 .. 112 ms arrive at 112.5 ms
    hold, out = run_on_own_clock(sp, arrival, 2_000_000, 500_000)
    # the ticks at 102.5 .. 111.5 ms find nothing due and hold; the tick at 112.5 ms finds
    # stamps 100 .. 110 ms due and applies the newest, the other 10 are dropped as late
    assert (hold.held, hold.dropped, hold.applied) == (10, 10, len(sp) - 10)
    assert len(out) == len(sp)


def test_move_tally_counts_what_the_rig_got_of_each_move():
    tally = MoveTally()
    done = []

    def stream(move_id, samples, lost=()):
        for k in range(samples):
            if k not in lost:
                tally.received(move_id)
                done.append(tally.applied(move_id, last=k == samples - 1))
        for _ in range(3):
            done.append(tally.applied(0, last=False))      # holds between moves

    stream(1, 10)
    stream(2, 10, lost=(3, 4))
    stream(3, 10, lost=(9,))          # the last sample lost: the next hold finishes the move
    assert [d for d in done if d] == [(1, 10, 10), (2, 8, 8), (3, 9, 9)]
    tally.received(4)                 # arrived but superseded before any tick applied it
    tally.received(4)
    assert tally.applied(4, last=True) == (4, 2, 1)


def test_stamp_hold_rejects_negative_delay():
    with pytest.raises(InputError, match=r"realtime_delay = -1: must be >= 0"):
        StampHold(-1)


# ------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("section, change, match", [
    ("pendulum", {"mass": -1.0}, r"rig\.pendulum\.mass = -1\.0: must be > 0"),
    ("pendulum", {"zeta": 1.0}, r"rig\.pendulum\.zeta = 1\.0: must be in \[0, 1\)"),
    ("pendulum", {"length": 0.1}, r"exactly one pair"),
    ("pendulum", {"fd": "fast"}, r"rig\.pendulum\.fd = 'fast'"),
    ("pendulum", {"fd": 40.0}, r"rig\.pendulum\.fd = 40\.0: must be <="),
    ("pendulum", {"colour": "red"}, r"rig\.pendulum\.colour"),
    ("carriage", {"bandwidth_hz": 0.0}, r"rig\.carriage\.bandwidth_hz = 0\.0: must be > 0"),
    ("carriage", {"feedforward": "yes"}, r"rig\.carriage\.feedforward"),
    ("carriage", {"integral_ratio": 5.0}, r"rig\.carriage\.integral_ratio = 5\.0: must be <"),
    ("encoder", {"edges_per_line": 3}, r"rig\.encoder\.edges_per_line = 3"),
    ("gyro", {"adc_bits": 0}, r"rig\.gyro\.adc_bits = 0"),
    ("gyro", {"range_dps": float("nan")}, r"rig\.gyro\.range_dps = nan"),
    ("substeps", 0, r"rig\.substeps = 0"),
])
def test_bad_config_names_field(section, change, match):
    d = copy.deepcopy(raw("measured"))
    d["carriage"]["model"] = "pi"
    if isinstance(change, dict):
        d[section].update(change)
    else:
        d[section] = change
    with pytest.raises(InputError, match=match):
        rig_config_from_dict(d)


def test_unknown_config_name_lists_search_path():
    with pytest.raises(InputError, match=r"config = 'nosuch': must be .*\(no rig_nosuch\.yaml in .*config"):
        load_rig_config("nosuch")
    with pytest.raises(InputError, match=r"file not found"):
        load_rig_config("/nonexistent/rig.yaml")


def test_bad_setpoints():
    with pytest.raises(InputError, match=r"setpoints .* shape \(N, 3\)"):
        simulate("ideal", np.zeros((10, 2)))
    with pytest.raises(InputError, match=r"setpoint"):
        RigSimulator("ideal").step((float("nan"), 0.0, 0.0))


def test_find_config_installed_fallback(tmp_path, monkeypatch):
    share = tmp_path / "prefix" / "share" / "zvshape_ros" / "config"
    share.mkdir(parents=True)
    shutil.copy(find_config("table4"), share / "rig_table4.yaml")
    monkeypatch.setattr(cfgmod, "__file__", str(tmp_path / "site" / "zvshape_ros" / "rig" / "config.py"))
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "prefix"))
    assert find_config("table4") == share / "rig_table4.yaml"
    assert_allclose(load_rig_config("table4").fd, load_rig_config(str(share / "rig_table4.yaml")).fd)


def test_reseeded_noise_repeats_bit_for_bit_and_fresh_noise_differs():
    """The rig restarts its noise at each move's pre-roll: what follows depends only on
    the setpoints, not on how long the rig idled before."""
    from zvshape_ros.rig import move_seed

    def record(idle, seed):
        sim = RigSimulator("measured", seed=0)
        for _ in range(idle):
            sim.step((0.0, 0.0, 0.0))
        sim.reseed_noise(seed)
        return [sim.step((0.001 * k, 0.001, 0.0)).gyro_rate for k in range(200)]

    assert record(10, move_seed(0, 1797000000000001, False)) == \
        record(1234, move_seed(0, 1797000000000002, False))
    assert record(10, move_seed(0, 1797000000000001, True)) != \
        record(10, move_seed(0, 1797000000000002, True))


def test_setpoint_guard_never_follows_a_jump_however_long_it_is_sent():
    from zvshape_ros.rig import SetpointGuard

    guard = SetpointGuard(0.005)
    assert not any(guard.accept(0.1616, position=0.0) for _ in range(10_000))
    assert guard.refused == 10_000
    assert guard.accept(0.004, position=0.0)
    for _ in range(3):          # three ticks lost in a gap: 4 x 5 mm allowed
        guard.tick()
    assert guard.accept(0.023, position=0.0) and not guard.accept(0.035, position=0.0)


@pytest.mark.parametrize("name", ["ideal", "measured"])
def test_carriage_left_mid_move_holds_where_a_new_stream_says(name):
    # a player killed mid-move, then a new one holding the measured carriage: the carriage
    # must come to rest there, not coast on at the speed it had (the ideal carriage did)
    sim = RigSimulator(name, seed=0)
    sp = pulse_setpoints(n=400, t_on=0.6, accel=2.0)
    for row in sp:
        sample = sim.step(tuple(row))
    assert abs(sample.carriage_velocity) > 0.2
    hold = sample.carriage_position
    for _ in range(5000):
        sample = sim.step((hold, 0.0, 0.0))
    assert abs(sample.carriage_velocity) < 1e-3
    assert abs(sample.carriage_position - hold) < 2e-3, (sample.carriage_position, hold)


@pytest.mark.parametrize("name", [n for n in RIG_NAMES if n.startswith("double_pendulum")])
def test_one_pendulum_simulator_refuses_a_two_mode_config_by_name(name):
    # it said "'DoublePendulumConfig' object has no attribute 'moment'" (bench_rig.py hit it)
    with pytest.raises(InputError, match=r"config = .*must be a rig with one pendulum.*make_simulator"):
        RigSimulator(name)
    with pytest.raises(InputError, match="make_simulator"):
        simulate(name, np.zeros((10, 3)))
    assert type(make_simulator(load_rig_config(name))).__name__ == "DoublePendulumSimulator"
