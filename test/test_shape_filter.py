"""Shaping any trajectory (issue 11 §1), checked against independent computations.

The oracle is not the filter's code path: each shaped joint is replayed through the
mode's linear model x'' + 2 zeta w0 x' + w0^2 x = -y'' (eq. 2) with ``scipy.signal.lsim``
(first-order hold, as the player's linear interpolation), its residual after the end
compared with that of the unshaped path; the shaped path itself is compared with a direct
numerical convolution (``scipy.integrate.quad`` of K(tau) p(t - tau)); the added duration
with each method's kernel length in closed form.
"""

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal
from numpy.testing import assert_allclose

from zvshape_ros.errors import InputError
from zvshape_ros.shaping.filter import check_trajectory, shape_path
from zvshape_ros.shaping.modes import Mode
from zvshape_ros.shaping.request import Limits
from zvshape_ros.shaping.shapers import build_kernel, oat_delay

WIDE = Limits(stroke_min=-100.0, stroke_max=100.0, max_velocity=100.0, max_acceleration=1e6)
#: The methods that cancel the modes exactly (ZV-type): residual ratio below 1e-9.
ZERO_VIBRATION = ("proposed", "proposed_robust", "zv", "zvd", "zv_negative", "oat")
RATE = 1000.0


def residual(t, y, mode, periods=3.0):
    """Largest |x| after the end of the samples y (held), by lsim of eq. (2)."""
    h = t[1] - t[0]
    extra = int(math.ceil(periods / mode.fd / h))
    yy = np.concatenate([y, np.full(extra, y[-1])]) - y[0]
    tt = np.arange(len(yy)) * h
    w0, z = mode.w0, mode.zeta
    _, x, _ = scipy.signal.lsim(([-1.0, 0.0, 0.0], [1.0, 2 * z * w0, w0 * w0]), yy, tt)
    return float(np.max(np.abs(x[len(y):])))


def unshaped_samples(times, pos, rate=RATE):
    """The unshaped (linear) path sampled from its first to its last waypoint (held after):
    its residual is measured from its own end, not the shaped path's later one."""
    t = times[0] + np.arange(math.ceil((times[-1] - times[0]) * rate - 1e-9) + 1) / rate
    return t, np.interp(t, times, pos)


def kernel_length(method, modes):
    """The added duration in closed form (the methods' own formulas, Sec. 4)."""
    one = {"proposed": lambda m: 1.0 / m.fd, "proposed_robust": lambda m: 2.0 / m.fd,
           "zv": lambda m: 0.5 / m.fd, "zvd": lambda m: 1.0 / m.fd,
           "oat": lambda m: 2 * oat_delay(m)}
    if method in one:
        return sum(one[method](m) for m in modes)
    return sum(build_kernel(method, [m]).length for m in modes)


def random_case(rng):
    n = int(rng.integers(2, 9))
    times = np.concatenate([[rng.uniform(0.0, 0.5)], rng.uniform(0.05, 0.8, n - 1)]).cumsum()
    joints = int(rng.integers(1, 4))
    pos = rng.uniform(-0.5, 0.5, (n, joints))
    modes = [Mode.from_damped(rng.uniform(0.4, 3.0), rng.uniform(0.0, 0.3))
             for _ in range(int(rng.integers(1, 3)))]
    return times, pos, modes


#: 60 seeded trajectories, the methods in turn: the first 12 (two per method) in every run,
#: the other 48 marked slow (about 0.5 s each; all 60 run in `make test`).
FAST_SEEDS = 12
CASES = [pytest.param(seed, ZERO_VIBRATION[seed % 6], id=f"{seed}-{ZERO_VIBRATION[seed % 6]}",
                      marks=() if seed < FAST_SEEDS else pytest.mark.slow)
         for seed in range(60)]


@pytest.mark.parametrize("seed,method", CASES)
def test_random_trajectories_leave_no_residual(seed, method):
    rng = np.random.default_rng(seed)
    times, pos, modes = random_case(rng)
    sp = shape_path(times, pos, method, modes, RATE, WIDE)
    added = kernel_length(method, modes)
    assert sp.added_duration == pytest.approx(added, rel=1e-12, abs=1e-12)
    n = math.ceil((times[-1] - times[0] + added) * RATE - 1e-9)
    assert len(sp.t) == n + 1 and sp.t[0] == times[0]
    assert sp.duration == pytest.approx(n / RATE, abs=1e-12)
    assert np.all(np.abs(sp.positions[-1] - pos[-1]) <= 1e-12)
    assert np.all(np.abs(sp.positions[0] - pos[0]) <= 1e-12)
    # after the kernel's length past the last waypoint the path is at the end, exactly
    assert np.all(sp.positions[sp.t >= times[-1] + added + 1e-9] == pos[-1])
    for j in range(pos.shape[1]):
        unshaped_t, unshaped = unshaped_samples(times, pos[:, j])
        for m in modes:
            r, r0 = residual(sp.t, sp.positions[:, j], m), residual(unshaped_t, unshaped, m)
            assert r0 > 1e-6, "a degenerate case: the unshaped path leaves no residual"
            assert r < 1e-9 * r0, (method, j, m, r / r0)


def direct_convolution(kernel, times, pos, t):
    """(1/G) int K(tau) p(t - tau) dtau by adaptive quadrature, p the linear path."""
    G = scipy.integrate.quad(kernel.evaluate, 0.0, kernel.length, limit=200,
                             points=list(kernel.times))[0]
    def f(tau):
        return kernel.evaluate(np.array([tau]))[0] * np.interp(t - tau, times, pos)
    brk = sorted(set(kernel.times.tolist()) | {t - x for x in times if 0 < t - x < kernel.length})
    return scipy.integrate.quad(f, 0.0, kernel.length, points=brk, limit=400,
                                epsabs=1e-13, epsrel=1e-13)[0] / G


@pytest.mark.parametrize("method,base", [("proposed", "pulse"), ("proposed", "versine"),
                                         ("proposed_robust", "pulse"),
                                         ("proposed_undamped", "trapezium")])
def test_regular_kernel_path_is_the_convolution(method, base):
    rng = np.random.default_rng(7)
    times = np.array([0.0, 0.3, 0.5, 1.4, 1.6])
    pos = rng.uniform(-0.3, 0.3, (5, 1))
    modes = [Mode.from_damped(1.42, 0.15)]
    sp = shape_path(times, pos, method, modes, RATE, WIDE, base=base)
    kernel = build_kernel(method, modes, base=base)
    for k in rng.integers(0, len(sp.t), 12):
        want = direct_convolution(kernel, times, pos[:, 0], sp.t[k])
        assert sp.positions[k, 0] == pytest.approx(want, abs=1e-9 + sp.correction)
    v = np.gradient(sp.positions[:, 0], sp.t)
    assert_allclose(sp.velocities[1:-1, 0], v[1:-1], atol=2e-3)


def test_impulse_shaper_path_is_the_weighted_sum():
    times = np.array([0.0, 1.0, 1.5, 3.0])
    pos = np.array([[0.0], [0.2], [0.1], [0.4]])
    mode = Mode(1.0, 0.1)
    sp = shape_path(times, pos, "zvd", [mode], 200.0, WIDE)
    K = math.exp(-0.1 * math.pi / math.sqrt(1 - 0.01))
    w = np.array([1.0, 2 * K, K * K]) / (1 + K) ** 2
    tau = np.array([0.0, 0.5, 1.0]) / mode.fd
    want = sum(wi * np.interp(sp.t - ti, times, pos[:, 0]) for wi, ti in zip(w, tau))
    assert np.max(np.abs(sp.positions[:, 0] - want)) <= sp.correction + 1e-15
    assert sp.correction < 1e-3 * 0.4


def test_non_zero_vibration_methods_are_not_corrected():
    times, pos = np.array([0.0, 1.0]), np.array([[0.0], [0.3]])
    for method in ("ei", "proposed_undamped", "unshaped"):
        sp = shape_path(times, pos, method, [Mode(1.0, 0.1)], RATE, WIDE)
        assert sp.correction == 0.0 and sp.positions[-1, 0] == 0.3


GOOD = [(0.0, [0.0], []), (1.0, [0.1], [0.0])]


@pytest.mark.parametrize("names,points,field,match", [
    (["carriage"], [(0.0, [0.0], [])], "trajectory.points", "2 to"),
    (["carriage"], [(0.0, [0.0], []), (0.5, [0.1], []), (0.4, [0.2], [])],
     "trajectory.points[2].time_from_start", "strictly increasing"),
    (["carriage"], [(0.0, [0.0], []), (1.0, [0.1, 0.2], [])], "trajectory.points[1].positions",
     "1 values, one per joint"),
    (["carriage"], [(0.0, [0.0], []), (1.0, [0.1], [0.0, 0.0])],
     "trajectory.points[1].velocities", "or none"),
    (["carriage"], [(0.0, [0.0], []), (1.0, [float("nan")], [])],
     "trajectory.points[1].positions[0]", "finite"),
    (["carriage"], [(0.0, [0.0], []), (float("inf"), [0.1], [])],
     "trajectory.points[1].time_from_start", "finite"),
    (["carriage"], [(0.0, [0.0], [float("inf")]), (1.0, [0.1], [0.0])],
     "trajectory.points[0].velocities[0]", "finite"),
    (["trolley"], GOOD, "trajectory.joint_names[0]", "shaper's joints"),
    (["carriage", "carriage"], [(0.0, [0.0, 0.0], []), (1.0, [0.1, 0.1], [])],
     "trajectory.joint_names[1]", "not given before"),
    ([], GOOD, "trajectory.joint_names", "1 to 16"),
])
def test_bad_trajectories_are_refused_with_the_field(names, points, field, match):
    with pytest.raises(InputError, match=match) as err:
        check_trajectory(names, points, ["carriage"])
    assert err.value.field == field


@pytest.mark.parametrize("kwargs,field,match", [
    ({"method": "proposed_i"}, "method", "not a filter"),
    ({"method": "nope"}, "method", "one of"),
    ({"rate": 20.0}, "sample_rate", ">= 28.4 Hz"),
    ({"rate": 1e6}, "sample_rate", "10000"),
    ({"limits": Limits()}, "trajectory.points[*].positions[0]", "stroke"),
    ({"limits": Limits(stroke_min=-5, stroke_max=5, max_velocity=0.1)},
     "trajectory.points[*].positions[0]", "max_velocity"),
    ({"limits": Limits(stroke_min=-5, stroke_max=5), "method": "zv"},
     "trajectory.points[*].positions[0]", "max_acceleration"),
    ({"limits": Limits(stroke_min=-5, stroke_max=5, max_duration=2.0)}, "trajectory.points",
     "max_duration"),
])
def test_limits_are_those_of_plan_move(kwargs, field, match):
    times, pos = np.array([0.0, 1.0, 2.0]), np.array([[0.0], [1.0], [0.5]])
    args = {"method": "proposed", "rate": RATE, "limits": WIDE} | kwargs
    with pytest.raises(InputError, match=match) as err:
        shape_path(times, pos, args["method"], [Mode.from_damped(1.42, 0.15)], args["rate"],
                   args["limits"])
    assert err.value.field == field
