"""Properties of the shaping library: zeros, residuals, constraints, oracle, errors."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from zvshape_ros.errors import InputError
from zvshape_ros.shaping import (METHODS, Mode, base_kernel, design_move, feasible_slope,
                                 first_spectral_zero, laplace_at_poles, model_response, predict,
                                 proposed_slope_eq35, residual_amplitudes, sensitivity,
                                 zv_slope_eq31)
from zvshape_ros.shaping.unshaped import Trapezium, make_unshaped

MODES2 = (Mode(0.7, 0.05), Mode(2.3, 0.12))
ZERO_METHODS = [m for m, r in METHODS.items() if r.zero_vibration]


@pytest.mark.parametrize("name,nu", [("pulse", 1.0), ("versine", 2.0), ("trapezium", 1 / 0.75)])
def test_first_spectral_zero_known(name, nu):
    assert first_spectral_zero(name) == pytest.approx(nu, rel=1e-12)


@pytest.mark.parametrize("name", ["pulse", "versine", "double_harmonic", "trapezium"])
@pytest.mark.parametrize("zeta", [0.0, 0.3])
def test_rescaled_base_has_zero_at_pole(name, zeta):
    m = Mode(1.3, zeta)
    k = base_kernel(name, m)
    # numerical Laplace transform of the evaluated kernel (independent of the closed form)
    from scipy.integrate import quad

    f = lambda t, part: getattr(k.evaluate(np.array([t]))[0] * np.exp(-m.pole * t), part)
    pts = [p for p in k.times if 0 < p < k.length] or None
    re = quad(f, 0, k.length, args=("real",), points=pts, epsabs=1e-14, limit=200)[0]
    im = quad(f, 0, k.length, args=("imag",), points=pts, epsabs=1e-14, limit=200)[0]
    size = quad(lambda t: abs(k.evaluate(np.array([t]))[0]), 0, k.length, points=pts, limit=200)[0]
    assert abs(complex(re, im)) < 1e-9 * size
    assert abs(k.laplace(m.pole)) < 1e-12
    assert abs(k.laplace(Mode(1.5, zeta).pole)) > 1e-3  # not zero elsewhere


@pytest.mark.parametrize("method", ZERO_METHODS)
@pytest.mark.parametrize("use", ["velocity", "acceleration", "displacement"])
def test_residual_zero_two_modes(method, use):
    if method == "proposed_i":
        modes = (MODES2[0],)
    else:
        modes = MODES2
    tr = design_move(method, use=use, modes=modes, distance=1.0, velocity_change=1.0,
                     duration=None, unshaped_duration=0.3)
    pr = predict(tr)
    assert pr["residual"] < 1e-9 * pr["peak_transient"]
    # and it is the exact-sampled-zero correction that makes it this small
    raw = design_move(method, use=use, modes=modes, unshaped_duration=0.3, exact_sampled_zero=False)
    rr = predict(raw)
    assert rr["residual"] < 1e-4 * rr["peak_transient"]
    assert np.all(np.abs(laplace_at_poles(tr)) < 1e-10 * np.sum(np.abs(tr.command)) / tr.rate)


def test_input_i_and_ii_both_zero_and_differ():
    m = Mode(1.0, 0.2)
    a = design_move("proposed", modes=m, duration=1.5)
    b = design_move("proposed_i", modes=m, duration=1.5)
    for tr in (a, b):
        assert predict(tr)["residual"] < 1e-12
    assert np.max(np.abs(a.velocity - b.velocity)) > 1e-3


def test_undamped_design_leaves_residual_on_damped_mode():
    m = Mode(1.44, 0.15)
    tr = design_move("proposed_undamped", modes=m, distance=0.22, duration=0.9)
    ok = design_move("proposed", modes=m, distance=0.22, duration=0.9)
    assert predict(tr)["residual"] > 1e3 * predict(ok)["residual"] + 1e-4


def test_ei_residual_is_five_percent_of_unshaped():
    m = Mode(1.0, 0.1)
    ei = design_move("ei", unshaped="versine", modes=m, unshaped_duration=0.5)
    un = design_move("unshaped", unshaped="versine", modes=m, unshaped_duration=0.5)
    assert residual_amplitudes(ei)[0] / residual_amplitudes(un)[0] == pytest.approx(0.05, rel=1e-3)


@pytest.mark.parametrize("method", ["zv", "proposed", "oat", "zv_negative"])
def test_fig5_constraints(method):
    m = Mode(1.0, 0.2)
    tr = design_move(method, use="velocity", modes=m, distance=0.7, duration=1.3)
    assert tr.t[-1] == pytest.approx(1.3)
    assert tr.position[-1] == pytest.approx(0.7, rel=1e-12)
    assert tr.velocity[0] == pytest.approx(0.0, abs=1e-12) and abs(tr.velocity[-1]) < 1e-9


def test_eq18_19_acceleration_with_duration():
    m = Mode(1.0, 0.2)
    tr = design_move("proposed", use="acceleration", modes=m, velocity_change=0.5, duration=1.4)
    assert tr.unshaped_duration == pytest.approx(1.4 - 1 / m.fd)  # eq. 18
    assert tr.velocity[-1] == pytest.approx(0.5, rel=1e-12)  # eq. 19


@pytest.mark.parametrize("method", ["proposed", "zv", "proposed_i"])
def test_fig6_constraints(method):
    m = Mode(1.0, 0.2)
    tr = design_move(method, use="acceleration", modes=m, velocity_change=0.4, distance=0.5)
    assert tr.velocity[-1] == pytest.approx(0.4, rel=1e-12)
    # end-of-command position (the grid end may lie after t_f, where v is constant)
    assert tr.position[-1] - tr.velocity[-1] * (tr.t[-1] - tr.duration) == pytest.approx(0.5, rel=1e-9)


def test_feasible_region_closed_forms():
    for z in (0.0, 0.1, 0.2, 0.5):
        m = Mode(1.3, z)
        assert feasible_slope("zv", m) == pytest.approx(zv_slope_eq31(m), rel=1e-12)
        if z > 0:
            assert feasible_slope("proposed", m) == pytest.approx(proposed_slope_eq35(m), rel=1e-9)
    m = Mode(1.0, 0.2)
    limit = 1 / proposed_slope_eq35(m)
    with pytest.raises(InputError, match="distance = .*feasible region"):
        design_move("proposed", use="acceleration", modes=m, velocity_change=1.0, distance=0.99 * limit)


@pytest.mark.parametrize("zeta", [0.05, 0.1, 0.2, 0.5])
def test_feasible_slope_input_i_is_eq35(zeta):
    """Input i multiplies by e^(-zeta w0 t) after the convolution (eq. 11): its boundary is
    the damped pulse's, eq. (35), not 2 f_d (5-21 % above it for zeta = 0.05-0.2)."""
    m = Mode(1.3, zeta)
    assert feasible_slope("proposed_i", m) == pytest.approx(proposed_slope_eq35(m), rel=1e-9)
    assert feasible_slope("proposed_i", m) < 2 * m.fd * (1 - 0.04)
    # the design's own feasible region agrees: just above the boundary is designable
    limit = 1 / proposed_slope_eq35(m)
    design_move("proposed_i", use="acceleration", modes=m, velocity_change=1.0, distance=1.01 * limit)
    with pytest.raises(InputError, match="feasible region"):
        design_move("proposed_i", use="acceleration", modes=m, velocity_change=1.0,
                    distance=0.99 * limit)


def _oracle(tr, mode):
    """Independent oracle: absolute-coordinate ODE z'' + 2 zw z' + w^2 z = 2 zw y' + w^2 y."""
    w, z = mode.w0, mode.zeta
    t = tr.t
    if tr.use == "acceleration":
        acc = lambda s: np.interp(s, t, tr.command)
        rhs = lambda s, q: [q[1], -2 * z * w * q[1] - w * w * q[0] - acc(s)]
        sol = solve_ivp(rhs, (0, t[-1]), [0, 0], t_eval=t, rtol=1e-11, atol=1e-14, max_step=1e-3)
        return sol.y[0]
    # position/velocity of the linearly interpolated command, exactly
    if tr.use == "velocity":
        v = tr.command
        y = np.concatenate([[0], np.cumsum(0.5 * (v[1:] + v[:-1]) / tr.rate)])
        k = lambda s: np.clip((s * tr.rate).astype(int) if np.ndim(s) else int(s * tr.rate), 0, len(t) - 2)

        def yv(s):
            i = k(s)
            f = s - t[i]
            slope = (v[i + 1] - v[i]) * tr.rate
            return y[i] + v[i] * f + 0.5 * slope * f * f, v[i] + slope * f
    else:
        p = tr.command

        def yv(s):
            i = min(max(int(s * tr.rate), 0), len(t) - 2)
            slope = (p[i + 1] - p[i]) * tr.rate
            return p[i] + slope * (s - t[i]), slope

    def rhs(s, q):
        yy, vv = yv(s)
        return [q[1], 2 * z * w * vv + w * w * yy - 2 * z * w * q[1] - w * w * q[0]]

    sol = solve_ivp(rhs, (0, t[-1]), [0, 0], t_eval=t, rtol=1e-11, atol=1e-14, max_step=1e-3)
    return sol.y[0] - np.array([yv(s)[0] for s in t])


@pytest.mark.timeout(120)
@pytest.mark.parametrize("use", ["acceleration", "velocity",
                                 pytest.param("displacement", marks=pytest.mark.slow)])  # ~4 s quiet
def test_response_against_solve_ivp(use):
    m = Mode(1.0, 0.2)
    tr = design_move("zv", unshaped="versine", use=use, modes=m, duration=1.1)
    _, x = model_response(tr)
    ref = _oracle(tr, m)
    assert_allclose(x[0], ref, atol=1e-6 * np.max(np.abs(ref)))


def test_arrays_consistent():
    m = Mode(1.0, 0.2)
    for use in ("displacement", "velocity", "acceleration"):
        tr = design_move("proposed", unshaped="double_harmonic", use=use, modes=m, duration=1.4)
        h = 1 / tr.rate
        assert_allclose(np.gradient(tr.position, h), tr.velocity, atol=1e-4 * tr.peak_velocity)
        assert_allclose(np.gradient(tr.velocity, h), tr.acceleration, atol=2e-3 * tr.peak_acceleration)


def test_sensitivity_robust_flatter():
    m = Mode(1.0, 0.1)
    r = design_move("proposed_robust", modes=m, duration=2.5)
    p = design_move("proposed", modes=m, duration=2.5)
    ratios = [0.9, 1.1]
    assert np.all(sensitivity(r, ratios) < sensitivity(p, ratios))
    assert sensitivity(p, [1.0])[0] < 1e-12


def test_trapezium_triangle_below_two_slopes():
    u = make_unshaped("trapezium", 0.06)
    assert u.rise == pytest.approx(0.03) and u.integral() == pytest.approx(0.03)
    assert make_unshaped("trapezium", 0.3).rise == Trapezium.slope


@pytest.mark.parametrize("kwargs,match", [
    (dict(modes=Mode(1.0, 0.2), duration=0.5), r"duration = 0.5: must be >= 1.0\d+ s"),
    (dict(modes=Mode(1.0, 0.0), duration=0.4, method="zv"), r"duration = 0.4: must be >= 0.50\d* s"),
    (dict(modes=Mode(1.0, 0.2), duration=1.2, method="nope"), "method = 'nope': must be one of proposed"),
    (dict(modes=Mode(1.0, 0.2), duration=1.2, unshaped="sinc"), "unshaped = 'sinc': must be one of versine"),
    (dict(modes=Mode(1.0, 0.2), duration=1.2, use="jerk"), "use = 'jerk': must be one of velocity"),
    (dict(modes=Mode(1.0, 0.2), duration=1.2, rate=15.0), r"rate = 15.0: must be >= 19.59\d* Hz \(20 x the highest f_d"),
    (dict(modes=Mode(1.0, 0.2), duration=1.2, distance=float("nan")), "distance = nan: must be a finite"),
    (dict(modes=Mode(1.0, 0.2), duration=float("inf")), "duration = inf: must be a positive finite"),
    (dict(modes=Mode(1.0, 0.2)), "duration = None: must be given"),
    (dict(modes=MODES2, duration=3.0, method="proposed_i"), "modes = 2: must be 1 for proposed_i"),
    (dict(modes=Mode(1.0, 0.2), duration=1.2, use="displacement", unshaped="pulse"), "unshaped = 'pulse'"),
    (dict(modes=Mode(1.0, 0.2), duration=1.2, method="oat", oat_delay=-1), "oat_delay = -1"),
    (dict(modes=[], duration=1.2), "modes = \\[\\]: must be a Mode"),
])
def test_bad_input(kwargs, match):
    kwargs = dict(kwargs)
    method = kwargs.pop("method", "proposed")
    with pytest.raises(InputError, match=match):
        design_move(method, **kwargs)


@pytest.mark.parametrize("args,match", [
    ((1.0, 1.0), r"zeta = 1.0: must be in \[0, 1\)"),
    ((1.0, -0.1), r"zeta = -0.1: must be in \[0, 1\)"),
    ((0.0, 0.1), "f0 = 0.0: must be a positive finite"),
    ((float("nan"), 0.1), "f0 = nan: must be a positive finite"),
])
def test_bad_mode(args, match):
    with pytest.raises(InputError, match=match):
        Mode(*args)
    if args[0] <= 0 or args[0] != args[0]:
        with pytest.raises(InputError, match="fd = "):
            Mode.from_damped(*args)


def test_mode_properties():
    m = Mode.from_damped(1.42, 0.15)
    assert m.fd == pytest.approx(1.42) and m.wd == pytest.approx(2 * np.pi * 1.42)
    assert m.w0 == pytest.approx(2 * np.pi * m.f0)


def test_min_durations_registry():
    m = Mode(1.0, 0.2)
    assert METHODS["proposed"].min_duration(m) == pytest.approx(1 / m.fd)
    assert METHODS["zv"].min_duration(m) == pytest.approx(0.5 / m.fd)
    assert METHODS["oat"].min_duration(m) == pytest.approx(0.4)
    assert METHODS["oat"].min_duration(m, delay=0.3) == pytest.approx(0.6)
