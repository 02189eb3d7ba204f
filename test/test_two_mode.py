"""Issue 13: the two-mode crane's physics and modal residual, large swings, the FF carriage.

Physics against independent checks: energy of the undamped double pendulum, the
closed-form frequencies of the undamped double pendulum, the nonlinear equations'
Jacobian and a small-angle free swing against the linearised eigenproblem.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

from zvshape_ros import names
from zvshape_ros.analysis.identify import identify_free_oscillation
from zvshape_ros.analysis.modal import modal_residual, modal_residual_from_gyros
from zvshape_ros.analysis.residual import evaluate_move
from zvshape_ros.errors import InputError
from zvshape_ros.rig import (DoublePendulumSimulator, load_rig_config, make_simulator,
                             simulate, simulate_double)
from zvshape_ros.rig.double_pendulum import double_pendulum_config_from_dict
from zvshape_ros.shaping import Mode, design_move
from zvshape_ros.shaping.large_swing import design_large_swing, end_state

DEG = math.pi / 180


def dp_dict(**pend):
    d = {"double_pendulum": {"hook_mass": 0.1, "cable_length": 0.3, "payload_mass": 0.3,
                             "rigging_length": 0.15, "cable_damping": 0.01,
                             "rigging_damping": 0.0012, "nonlinear": True},
         "carriage": {"model": "ideal"}, "encoder": {"quantise": False},
         "gyro": {"noise_density_dps_rthz": 0.0, "bandwidth_hz": None, "bias_dps": 0.0,
                  "bias_random_dps": 0.0, "adc_bits": None}}
    d["double_pendulum"].update(pend)
    return d


def test_config_loads_with_the_documented_modes():
    cfg = load_rig_config("double_pendulum")
    m1, m2 = cfg.modes
    assert round(m1.fd, 3) == 0.766 and round(m2.fd, 2) == 3.05
    assert round(m1.zeta, 3) == 0.014 and round(m2.zeta, 3) == 0.061
    assert abs(m1.shape[0]) > 0.85 and m2.shape[0].real < -0.4  # in phase / against
    assert isinstance(make_simulator(cfg), DoublePendulumSimulator)
    assert cfg.fd == m1.fd


def test_bad_double_pendulum_field_is_named():
    with pytest.raises(InputError, match=r"rig\.double_pendulum\.payload_mass"):
        double_pendulum_config_from_dict(dp_dict(payload_mass=-1.0))
    with pytest.raises(InputError, match=r"rig\.double_pendulum\.hook_length"):
        double_pendulum_config_from_dict(dp_dict(hook_length=1.0))


def test_undamped_closed_form_frequencies():
    """w^2 = g / (2 m1 l1 l2) [(m1+m2)(l1+l2) -+ sqrt((m1+m2)^2 (l1+l2)^2 - 4 m1 (m1+m2) l1 l2)]."""
    cfg = double_pendulum_config_from_dict(dp_dict(cable_damping=0.0, rigging_damping=0.0))
    m1, m2, l1, l2, g = 0.1, 0.3, 0.3, 0.15, 9.81
    a = (m1 + m2) * (l1 + l2)
    r = math.sqrt(a * a - 4 * m1 * (m1 + m2) * l1 * l2)
    w = [math.sqrt(g / (2 * m1 * l1 * l2) * (a - r)), math.sqrt(g / (2 * m1 * l1 * l2) * (a + r))]
    assert_allclose([m.fd * 2 * math.pi for m in cfg.modes], w, rtol=1e-12)
    assert all(m.zeta == pytest.approx(0.0, abs=1e-12) for m in cfg.modes)


def test_energy_is_conserved_without_damping_at_large_angles():
    cfg = double_pendulum_config_from_dict(dp_dict(cable_damping=0.0, rigging_damping=0.0))
    sim = DoublePendulumSimulator(cfg)
    sim.reset(theta=40 * DEG, theta2=-30 * DEG, theta_dot=0.5)
    p = cfg.pendulum
    e0 = p.energy(40 * DEG, -30 * DEG, 0.5, 0.0)
    energies, angles = [], []
    for _ in range(10_000):  # 10 s, carriage held
        s = sim.step((0.0, 0.0, 0.0))
        energies.append(p.energy(s.theta, s.theta2, s.theta_dot, s.theta2_dot))
        angles.append(s.theta2)
    assert max(abs(e - e0) for e in energies) < 1e-9 * e0
    assert max(angles) > 30 * DEG  # chaotic-ish, far from the linear range


def test_damping_dissipates_energy():
    cfg = double_pendulum_config_from_dict(dp_dict())
    sim = DoublePendulumSimulator(cfg)
    sim.reset(theta=10 * DEG)
    e0 = cfg.pendulum.energy(10 * DEG, 0.0, 0.0, 0.0)
    for _ in range(5000):
        s = sim.step((0.0, 0.0, 0.0))
    assert cfg.pendulum.energy(s.theta, s.theta2, s.theta_dot, s.theta2_dot) < 0.9 * e0


def test_jacobian_of_the_nonlinear_equations_is_the_linearised_eigenproblem():
    cfg = double_pendulum_config_from_dict(dp_dict())
    sim = DoublePendulumSimulator(cfg)
    h = 1e-6
    J = np.zeros((4, 4))
    for j in range(4):
        x = np.zeros(4)
        x[j] = h
        up = sim.angular_acceleration(*x, 0.0)
        dn = sim.angular_acceleration(*(-x), 0.0)
        J[2:, j] = (np.array(up) - np.array(dn)) / (2 * h)
    J[0, 2] = J[1, 3] = 1.0
    lam = np.sort_complex(np.linalg.eigvals(J))
    poles = np.sort_complex(np.array([m.pole for m in cfg.modes] + [m.pole.conjugate() for m in cfg.modes]))
    assert_allclose(lam, poles, rtol=1e-6)


def test_small_angle_free_swing_follows_the_eigenproblem():
    """Nonlinear simulation, 0.01 deg: theta(t) = expm(A t) x0 to 1e-6 of the amplitude."""
    cfg = double_pendulum_config_from_dict(dp_dict())
    A, _ = cfg.pendulum.state_matrix()
    x0 = np.array([0.01 * DEG, -0.008 * DEG, 0.0, 0.0])
    sim = DoublePendulumSimulator(cfg)
    sim.reset(theta=x0[0], theta2=x0[1])
    err = 0.0
    for k in range(1, 3001):
        s = sim.step((0.0, 0.0, 0.0))
        if k % 100 == 0:
            ref = scipy.linalg.expm(A * k * 1e-3) @ x0
            err = max(err, abs(s.theta - ref[0]), abs(s.theta2 - ref[1]))
    assert err < 1e-6 * 0.01 * DEG


def test_modal_residual_separates_the_modes():
    cfg = load_rig_config("double_pendulum_ideal")
    m1, m2 = cfg.modes
    t = np.arange(0, 4000) * 1e-3
    tf = 1.0
    tau = np.clip(t - tf, 0, None)
    c1, c2 = 0.01 * np.exp(0.3j), 0.002 * np.exp(-1.0j)  # amplitudes 2|c|
    th = [sum(2 * (m.shape[j] * c * np.exp(m.pole * tau)).real for m, c in ((m1, c1), (m2, c2)))
          + 1e-4 for j in range(2)]
    res = modal_residual(t, th, tf, cfg.modes, window=3.0)
    assert_allclose(res.mode_residual, [0.02, 0.004], rtol=1e-6)
    assert_allclose(res.angle_residual[1], 0.024, rtol=1e-6)


def _exp3(rig, method, modes, tf=1.8, distance=0.30):
    cfg = load_rig_config(rig)
    tr = design_move(method, modes=[Mode(m.f0, m.zeta) for m in modes], unshaped="versine",
                     distance=distance, duration=tf)
    pre, n = 500, len(tr.t)
    sp = np.zeros((pre + n + 3000, 3))
    sp[pre:pre + n] = np.column_stack([tr.position, tr.velocity, tr.acceleration])
    sp[pre + n:, 0] = tr.position[-1]
    r = simulate_double(cfg, sp)
    stamps = (r["t"] * 1e9).astype(np.int64)
    start = int(round(pre * 1e6))
    return modal_residual_from_gyros([stamps, stamps], [r["gyro_rate"], r["gyro_rate2"]], start,
                                     tf, cfg.modes, 3.0)


@pytest.mark.slow
def test_two_mode_design_removes_both_modes_on_the_ideal_carriage():
    modes = load_rig_config("double_pendulum_ideal").modes
    unshaped = _exp3("double_pendulum_ideal", "unshaped", modes[:1])
    one = _exp3("double_pendulum_ideal", "proposed", modes[:1])
    both = _exp3("double_pendulum_ideal", "proposed", modes)
    zvzv = _exp3("double_pendulum_ideal", "zv", modes)
    for k in range(2):
        assert both.mode_residual[k] < 0.01 * unshaped.mode_residual[k]
        assert zvzv.mode_residual[k] < 0.01 * unshaped.mode_residual[k]
    assert one.mode_residual[0] < 0.01 * unshaped.mode_residual[0]
    assert one.mode_residual[1] > 50 * both.mode_residual[1]       # mode 2 left
    assert one.mode_residual[1] > 1.0 * unshaped.mode_residual[1]


def test_identification_finds_both_modes_of_a_free_swing():
    """The measured-like rig (gyro noise, bias, filter, ADC; PI carriage): a short unshaped
    kick, then the free swing integrated from the hook gyro, as `zvshape identify` does."""
    from zvshape_ros.analysis.theta import integrate_gyro

    cfg = load_rig_config("double_pendulum")
    tr = design_move("unshaped", modes=Mode(1.0, 0.0), unshaped="versine", distance=0.05,
                     duration=0.3)
    pre, n = 500, len(tr.t)
    sp = np.zeros((pre + n + 12000, 3))
    sp[pre:pre + n] = np.column_stack([tr.position, tr.velocity, tr.acceleration])
    sp[pre + n:, 0] = tr.position[-1]
    r = simulate_double(cfg, sp, seed=3)
    g = integrate_gyro(r["t"], r["gyro_rate"], pre * 1e-3, rest_window=0.4)
    ident = identify_free_oscillation(r["t"], g.theta, t_start=(pre + n) * 1e-3 + 0.3, max_modes=2)
    found = sorted(ident.modes, key=lambda m: m.fd)
    assert len(found) == 2, ident
    for got, true in zip(found, cfg.modes):
        assert abs(got.fd / true.fd - 1) < 0.01, (got, true)
        assert abs(got.zeta / true.zeta - 1) < 0.05, (got, true)


# ------------------------------------------------------------------ large swings (eq. 36)
def _exp2(rig, method, modes):
    cfg = load_rig_config(rig)
    tr = design_move(method, modes=modes, unshaped="versine", distance=0.16, duration=0.76)
    pre, n = 500, len(tr.t)
    sp = np.zeros((pre + n + 3000, 3))
    sp[pre:pre + n] = np.column_stack([tr.position, tr.velocity, tr.acceleration])
    sp[pre + n:, 0] = tr.position[-1]
    r = simulate(cfg, sp)
    ev = evaluate_move(r["t"], r["theta"], pre * 1e-3, tr.duration, window=(0.0, 3.0))
    return ev, tr


@pytest.mark.parametrize("method, linear_min", [("proposed", 0.1), ("zv", 0.5)])
def test_large_swing_design_is_zero_vibration_for_eq36(method, linear_min):
    cfg = load_rig_config("ideal_nonlinear")
    mode = Mode.from_damped(cfg.fd, cfg.zeta)
    d = design_large_swing(method, mode=mode, length=cfg.length_equivalent, distance=0.16,
                           duration=0.76, unshaped="versine")
    linear, tr0 = _exp2("ideal_nonlinear", method, mode)
    corrected, tr = _exp2("ideal_nonlinear", method, d.design_mode)
    assert math.degrees(linear.residual_amplitude) > linear_min
    assert math.degrees(corrected.residual_amplitude) <= 0.02
    assert tr.duration == tr0.duration == 0.76
    assert tr.position[-1] == pytest.approx(0.16, abs=1e-12)
    assert d.residual < 1e-6 and d.simulations <= 12


def test_end_state_of_a_small_move_is_the_linear_one():
    mode = Mode.from_damped(1.42, 0.15)
    tr = design_move("unshaped", modes=mode, unshaped="versine", distance=1e-5, duration=0.5)
    th, om = end_state(tr.acceleration, 1000.0, mode, 0.12)
    th3, om3 = end_state(tr.acceleration * 3, 1000.0, mode, 0.12)
    assert_allclose([th3, om3], [3 * th, 3 * om], rtol=1e-6)


def test_large_swing_needs_a_duration():
    with pytest.raises(InputError, match="duration"):
        design_large_swing("proposed", mode=Mode(1.4, 0.1), length=0.12, distance=0.16,
                           unshaped_duration=0.3)


# ------------------------------------------------------------- feed-forward carriage
def test_feed_forward_rig_and_default_stays_plain_pi():
    assert load_rig_config("measured").carriage.feedforward == "none"
    ff = load_rig_config("measured_ff")
    assert ff.carriage.feedforward == "full" and ff.fd == pytest.approx(1.42)


@pytest.mark.slow
def test_feed_forward_carriage_meets_the_targets_and_the_nonlinear_order():
    mode = Mode.from_damped(1.42, 0.15)
    methods = ("proposed", "zv", "zv_negative", "oat")
    ff = {m: math.degrees(_exp2("measured_ff", m, mode)[0].residual_amplitude) for m in methods}
    nl = {m: math.degrees(_exp2("ideal_nonlinear", m, mode)[0].residual_amplitude) for m in methods}
    assert ff["proposed"] <= 0.3
    assert sorted(methods, key=ff.get) == sorted(methods, key=nl.get)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(280)
def test_identify_excite_finds_both_modes_and_writes_the_shaper_file(tmp_path, ros_domain, capsys):
    """`zvshape identify --excite` on the two-mode crane (own simulated suite, the hook's
    gyro): both modes within 1 % f_d and 5 % zeta, written as the shaper's modes."""
    import json

    import yaml

    from zvshape_ros.cli import main

    rc = main(["identify", "--excite", "--rig", "double_pendulum", "--settle", "12",
               "--bag-root", str(tmp_path), "--json", "-", "--write", str(tmp_path / "m.yaml")])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    found = sorted(json.loads(captured.out)["identification"]["modes"], key=lambda m: m["fd"])
    truth = load_rig_config("double_pendulum").modes
    assert len(found) == 2, found
    for got, true in zip(found, truth):
        assert got["fd"] == pytest.approx(true.fd, rel=0.01)
        assert got["zeta"] == pytest.approx(true.zeta, rel=0.05)
    key = names.parameter_key(names.SHAPER_NODE)
    params = yaml.safe_load((tmp_path / "m.yaml").read_text())[key]["ros__parameters"]
    assert sorted(params["mode_frequencies"]) == pytest.approx([m.fd for m in truth], rel=0.01)


def _demo(tmp_path, *args):
    import json
    import subprocess
    import sys

    from zvshape_ros import rosenv

    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "zvshape_ros.cli", "demo", "--out", str(out),
                           *args], env=rosenv.child_env(), capture_output=True, text=True,
                          timeout=400)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {r["method"]: r for r in json.loads((out / "results.json").read_text())}, out


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(420)
def test_demo_experiment_3_on_the_ideal_two_mode_crane(tmp_path, ros_domain):
    rows, out = _demo(tmp_path, "--rig", "ideal", "--only", "3")
    res = {k: (float(r["mode 1 residual [deg]"]), float(r["mode 2 residual [deg]"]))
           for k, r in rows.items()}
    unshaped = res["unshaped versine"]
    for design in ("proposed, both modes (eq. 23)", "positive ZV x ZV, both modes"):
        assert res[design][0] < 0.01 * unshaped[0] and res[design][1] < 0.01 * unshaped[1], res
    one = res["proposed, mode 1 only"]
    assert one[0] < 0.01 * unshaped[0] and one[1] > unshaped[1] > 0, res  # mode 2 is left
    assert "| 3 | proposed, both modes (eq. 23) |" in (out / "report.md").read_text()
    for part in ("hook", "payload"):
        assert (out / f"exp3_{part}.png").stat().st_size > 10_000


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(420)
def test_demo_feed_forward_and_large_swing_rows_meet_the_targets(tmp_path, ros_domain):
    rows, _ = _demo(tmp_path / "nl", "--rig", "ideal", "--only", "2-NL")
    nl = {k: float(v["residual [deg]"]) for k, v in rows.items()}
    assert nl["proposed (eq. 40)"] > 0.1 and nl["proposed, large-swing design"] <= 0.02
    assert nl["positive ZV"] > 0.5 and nl["positive ZV, large-swing design"] <= 0.02
    rows, _ = _demo(tmp_path / "ff", "--rig", "measured", "--only", "2-FF")
    ff = {k: float(v["residual [deg]"]) for k, v in rows.items()}
    assert ff["proposed (eq. 40)"] <= 0.3
    shaped = ("proposed (eq. 40)", "positive ZV", "negative ZV (P = 1)", "OAT filter")
    assert sorted(shaped, key=ff.get) == sorted(shaped, key=nl.get), (ff, nl)  # eq. (36)'s order
