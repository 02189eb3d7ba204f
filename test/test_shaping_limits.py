"""Every limit of a planned move, and every request that crashed or wrongly succeeded.

The requests are those of the reliability issue's fuzz of the shaper (51 crashes, 13 bad
successes, 106 refusals naming the wrong field), checked through ``plan_request`` (what the
shaper node serves) and, where the defect was in the library, through ``design_move``.
Each test asserts the message a client sees.
"""

import math
import time
import types

import numpy as np
import pytest

from zvshape_ros.errors import InputError, echo
from zvshape_ros.shaping import METHODS, Mode, design_move, feasible_slope, predict
from zvshape_ros.shaping import shapers
from zvshape_ros.shaping.request import Defaults, Limits, Plan, check_names, plan_request

MOVE = dict(distance=0.16, duration=2.0)  # a valid velocity move from 0 m, default modes


def plan(**fields):
    return plan_request({**MOVE, **fields})


def refused(match, limits=None, **fields):
    """The InputError plan_request raises for MOVE updated with ``fields``."""
    with pytest.raises(InputError, match=match) as info:
        plan_request({**MOVE, **fields}, limits=limits)
    return info.value


# --------------------------------------------------------------------------- the crashes
def test_oat_delay_1e308_is_refused_not_a_math_domain_error():
    err = refused(r"oat_delay = 1e\+308: must be <= 15 s", method="oat", oat_delay=1e308)
    assert err.field == "oat_delay"
    with pytest.raises(InputError, match=r"oat_delay = 1e\+308: must be <= "):
        design_move("oat", modes=Mode(1.0, 0.1), duration=3.0, oat_delay=1e308)


def test_sample_rate_1e7_is_refused_before_any_allocation():
    err = refused(r"sample_rate = 10000000.0: must be <= 10000 Hz \(max_sample_rate\)",
                  sample_rate=1e7)
    assert err.field == "sample_rate"


def test_50_modes_are_refused_before_the_kernel_is_built():
    err = refused(r"mode_frequencies = \[1.0, 1.1, .*\.\.\. \(347 characters dropped\): must be at "
                  r"most 4 values \(max_modes\) \(50 given\)", mode_frequencies=[1.0 + 0.1 * k for k in range(50)],
                  damping_ratios=[0.1] * 50)
    assert err.field == "mode_frequencies"
    # the library's own bound (2^50 impulses was a 72.8 TiB allocation)
    with pytest.raises(InputError, match=r"modes = 50: must be at most 12 modes for zv"):
        design_move("zv", modes=[Mode(1.0 + 0.1 * k, 0.1) for k in range(50)], duration=30.0)


@pytest.mark.parametrize("ud", [1e10, 1e30, 1e308])
def test_huge_unshaped_duration_is_refused(ud):
    # 1e10: "unable to allocate"; 1e30: float division by zero; 1e308: infinity to integer
    err = refused(rf"unshaped_duration = {ud!r}: must be <= 30 s \(max_duration\)".replace("+", r"\+"),
                  duration=0.0, unshaped_duration=ud)
    assert err.field == "unshaped_duration"


@pytest.mark.parametrize("field", ["sample_rate", "oat_delay", "distance", "start_position"])
def test_1e308_anywhere_is_refused_by_its_own_field(field):
    extra = {"method": "oat"} if field == "oat_delay" else {}
    with pytest.raises(InputError, match=rf"^{field} = 1e\+308: must be") as info:
        plan(**extra, **{field: 1e308})
    assert info.value.field == field


def test_five_equal_zv_modes_design_instead_of_singular_matrix():
    modes = [Mode.from_damped(1.4, 0.1)] * 5
    tr = design_move("zv", modes=modes, distance=0.1, duration=3.0)  # was "Singular matrix"
    pr = predict(tr)
    assert pr["residual"] < 1e-12 * pr["peak_transient"]
    # through the request, with max_modes raised to take five
    p = plan_request({**MOVE, "duration": 3.0, "method": "zv", "mode_frequencies": [1.4] * 5,
                      "damping_ratios": [0.1] * 5}, limits=Limits(max_modes=5))
    assert np.all(np.isfinite(p.trajectory.velocity))


# --------------------------------------------------------------------------- bad successes
def test_duration_derived_from_unshaped_duration_is_checked():
    # 40.7 s moves were answered "success" with max_duration 30 s
    err = refused(r"unshaped_duration = 29.5: must be <= 29.29\d+ s \(the move would last "
                  r"0.704225 s of proposed shaper \+ 29.5 s = 30.20\d+ s > max_duration 30 s\)",
                  duration=0.0, unshaped_duration=29.5)
    assert err.field == "unshaped_duration"


def test_zeta_near_one_is_refused_before_the_design():
    # all-NaN trajectories at 40 Hz
    err = refused(r"damping_ratios\[0\] = 0.999999: must be <= 0.99 for proposed",
                  mode_frequencies=[40.0], damping_ratios=[0.999999])
    assert err.field == "damping_ratios[0]"


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_carries_its_damping_limit(method):
    rec = METHODS[method]
    assert 0 < rec.max_damping_ratio < 1
    z = min(0.999, rec.max_damping_ratio + 0.005)
    with pytest.raises(InputError, match=rf"zeta = {z!r}: must be <= {rec.max_damping_ratio:g} "
                       f"for {method}"):
        design_move(method, modes=Mode.from_damped(1.0, z), unshaped_duration=1.0)
    # and at the limit itself the design is finite (and zero-vibration where it should be)
    tr = design_move(method, modes=Mode.from_damped(1.0, rec.max_damping_ratio),
                     distance=0.1, unshaped_duration=1.0)
    assert all(np.all(np.isfinite(a)) for a in (tr.position, tr.velocity, tr.acceleration))
    if rec.zero_vibration:
        pr = predict(tr)
        assert pr["residual"] < 1e-6 * pr["peak_transient"]


@pytest.mark.parametrize("method", ["ei", "zv_negative", "zv_negative_unity"])
def test_damping_limit_refuses_before_any_solver_runs(monkeypatch, method):
    # the methods whose kernels come from a solver: beyond max_damping_ratio none is tried
    # (shapers.newton, numpy only, replaced scipy.optimize.fsolve: issue 11 §4)
    def no_solver(*args, **kwargs):
        raise AssertionError("a solver ran for a refused damping ratio")

    monkeypatch.setattr(shapers, "newton", no_solver)
    rec = METHODS[method]
    z = round(rec.max_damping_ratio + 0.01, 6)
    limit = rf"must be <= {rec.max_damping_ratio:g} for {method}"
    err = refused(rf"damping_ratios\[0\] = {z!r}: {limit}", method=method,
                  mode_frequencies=[1.0], damping_ratios=[z])
    assert (err.field, err.value) == ("damping_ratios[0]", z)
    mode = Mode.from_damped(1.0, z)
    with pytest.raises(InputError, match=rf"zeta = {z!r}: {limit}"):
        design_move(method, modes=mode, unshaped_duration=1.0)
    with pytest.raises(InputError, match=rf"zeta = {z!r}: {limit}"):
        shapers.build_kernel(method, [mode])
    with pytest.raises(InputError, match=rf"zeta = {z!r}: {limit}"):
        feasible_slope(method, mode)


def test_negative_zv_refused_beyond_its_limit_not_by_fsolve():
    with pytest.raises(InputError, match=r"zeta = 0.97: must be <= 0.95 for zv_negative \(the "
                       r"negative ZV impulse times have no solution"):
        design_move("zv_negative", modes=Mode(1.0, 0.97), duration=3.0)


@pytest.mark.parametrize("zeta", [0.117, 0.145, 0.175, 0.4, 0.6])
def test_ei_solves_where_fsolve_stalled(zeta):
    # the undamped guess alone stalled at scattered zeta (a valid request was refused)
    tr = design_move("ei", modes=Mode(1.0, zeta), unshaped="versine", unshaped_duration=0.5)
    un = design_move("unshaped", modes=Mode(1.0, zeta), unshaped="versine", unshaped_duration=0.5)
    from zvshape_ros.shaping import residual_amplitudes

    assert residual_amplitudes(tr)[0] / residual_amplitudes(un)[0] == pytest.approx(0.05, rel=2e-3)


def test_ei_cache_is_bounded():
    for z in np.linspace(0.0, 0.5, shapers.EI_CACHE_SIZE + 20):
        shapers.ei_kernel(Mode(1.0, float(z)))
    assert len(shapers._EI_CACHE) == shapers.EI_CACHE_SIZE


def test_million_sample_trajectories_are_refused():
    # sample_rate 1e6 gave 2,000,001 points after 40-52 s
    refused(r"sample_rate = 1000000.0: must be <= 10000 Hz", sample_rate=1e6)
    # within the rate, the samples of the (derived) duration are capped too
    err = refused(r"sample_rate = 10000.0: must be such that the move has at most 100001 "
                  r"samples \(max_samples\) \(15.7\d+ s at 10000 Hz is 157\d+ samples\)",
                  duration=0.0, unshaped_duration=15.0, sample_rate=10000.0)
    assert err.field == "sample_rate"
    with pytest.raises(InputError, match=r"rate = 1000000000.0: must be <= 5e\+06 Hz for a 2 s "
                       r"move \(2000000001 samples > the 10000001 allowed\)"):
        design_move("zv", modes=Mode(1.0, 0.1), duration=2.0, rate=1e9)


def test_velocity_jump_counts_as_acceleration():
    # a pulse as velocity with ZV: two velocity steps
    tr = design_move("zv", unshaped="pulse", use="velocity", modes=Mode(1.0, 0.0),
                     distance=0.113, duration=1.5, rate=1000.0)
    # (the regular part is only the smooth sampled-zero correction)
    assert float(np.max(np.abs(tr.acceleration))) < 1e-3 * tr.peak_jump * 1000.0
    assert tr.peak_jump == pytest.approx(0.113 / 1.0 / 2, rel=1e-9)  # A/2 per ZV impulse
    assert tr.peak_streamed_acceleration == pytest.approx(tr.peak_jump * 1000.0, rel=1e-5)
    err = refused(r"unshaped = 'pulse': must be continuous in velocity for this move \(zv with a "
                  r"pulse as velocity steps the velocity by 0.0\d+ m/s in one sample, \d+\.?\d* "
                  r"m/s\^2 > max_acceleration 20 m/s\^2", method="zv", unshaped="pulse")
    assert err.field == "unshaped"


def test_peak_acceleration_is_what_the_arrays_hold():
    # PlanMove documents peak_acceleration as max |acceleration|: it reported 2.73 m/s^2
    # (the velocity steps x rate) for arrays that peak at 0.0127 m/s^2
    tr = design_move("zv", unshaped="pulse", use="velocity", modes=Mode.from_damped(1.42, 0.15),
                     distance=0.005, duration=2.0, rate=1000.0)
    assert tr.peak_acceleration == float(np.max(np.abs(tr.acceleration)))
    assert tr.peak_streamed_acceleration > 100 * tr.peak_acceleration
    metrics = tr.metrics()
    assert (metrics["peak_acceleration"], metrics["peak_streamed_acceleration"]) == (
        tr.peak_acceleration, tr.peak_streamed_acceleration)
    smooth = design_move("proposed", modes=Mode.from_damped(1.42, 0.15), distance=0.16,
                         duration=2.0)
    assert smooth.peak_acceleration == smooth.peak_streamed_acceleration


@pytest.mark.parametrize("method", ["proposed", "proposed_i", "proposed_robust", "proposed_undamped", "zv"])
def test_a_pulse_as_displacement_is_refused(method):
    with pytest.raises(InputError, match=r"^unshaped = 'pulse': must be continuous for "
                       r"use='displacement' \(a position pulse jumps; choose versine, "
                       r"double_harmonic or trapezium\)$"):
        design_move(method, unshaped="pulse", use="displacement", modes=Mode(1.0, 0.2), duration=3.0)


def test_acceleration_use_must_end_at_rest():
    # the stream stepped from 0.115 m/s to rest in one sample
    err = refused(r"velocity_change = 0.115: must be within \+-0.02 m/s \(max_acceleration / "
                  r"sample_rate\) for use='acceleration'", use="acceleration",
                  velocity_change=0.115, distance=0.0)
    assert err.field == "velocity_change"
    p = plan_request({"use": "acceleration", "velocity_change": 0.01, "duration": 2.0})
    assert abs(p.trajectory.velocity[-1]) * 1000.0 <= 20.0


def test_fig6_duration_is_checked_before_the_root_search():
    limits = Limits(end_at_rest=False)
    err = refused(r"distance = 0.5: must be <= \d+\.\d+ m for velocity_change = 0.01 m/s \(a longer "
                  r"Fig. 6 design would need t_a > 29.29\d+ s, beyond max_duration\)", limits=limits,
                  use="acceleration", velocity_change=0.01, distance=0.5, duration=0.0)
    assert err.field == "distance"


# --------------------------------------------------------------------------- right field
def test_zero_velocity_change_is_named_not_distance():
    err = refused(r"velocity_change = 0.0: must be non-zero \(m/s\) for use='acceleration'",
                  use="acceleration", velocity_change=0.0, duration=0.0)
    assert err.field == "velocity_change"


def test_tiny_oat_delay_is_named_not_duration():
    # its impulses were ~1e5 and the velocity limit named "duration"
    err = refused(r"oat_delay = 0.001: must be a delay whose OAT filter has a DC gain >= 0.1 "
                  r"\(gain 8.\d+e-05: T is much shorter than 1/f0", method="oat", oat_delay=1e-3)
    assert err.field == "oat_delay"


def test_fields_that_do_not_apply_must_be_zero():
    assert refused(r"oat_delay = 0.2: must be 0 for method 'proposed'", oat_delay=0.2).field \
        == "oat_delay"
    assert refused(r"velocity_change = 0.3: must be 0 for use='velocity'",
                   velocity_change=0.3).field == "velocity_change"


def test_limit_refusals_name_the_timing_field_the_client_gave():
    err = refused(r"unshaped_duration = 0.01: must be long enough for max_acceleration 20 m/s\^2 "
                  r"\(peak acceleration \d+\.\d m/s\^2; a longer move", duration=0.0,
                  unshaped_duration=0.01, distance=0.5)
    assert err.field == "unshaped_duration"  # was "duration" = 0
    err = refused(r"duration = 1.5: must be long enough for max_velocity 0.2 m/s \(peak velocity "
                  r"0.\d+ m/s; a longer move or a shorter distance\)", limits=Limits(max_velocity=0.2),
                  duration=1.5, distance=0.5)
    assert err.field == "duration"


def test_mode_refusals_carry_the_index():
    assert refused(r"mode_frequencies\[1\] = inf: must be a finite number \(Hz\)",
                   mode_frequencies=[1.0, math.inf], damping_ratios=[0.1, 0.1]).field \
        == "mode_frequencies[1]"
    assert refused(r"damping_ratios\[0\] = 1.0: must be in \[0, 1\)", mode_frequencies=[1.0],
                   damping_ratios=[1.0]).field == "damping_ratios[0]"
    assert refused(r"mode_frequencies\[0\] = 1000000.0: must be <= 500 Hz",
                   mode_frequencies=[1e6], damping_ratios=[0.1]).field == "mode_frequencies[0]"
    assert refused(r"mode_frequencies\[0\] = 0.01: must be >= 0.03333 Hz \(a period longer than "
                   r"max_duration 30 s",
                   mode_frequencies=[0.01], damping_ratios=[0.1]).field == "mode_frequencies[0]"
    assert refused(r"damping_ratios = \[0.1\]: must be as many values as mode_frequencies \(2\)",
                   mode_frequencies=[1.0, 2.0], damping_ratios=[0.1]).field == "damping_ratios"


def test_sample_rate_too_low_names_the_rate_only_if_given():
    assert refused(r"sample_rate = 20.0: must be >= 28.4 Hz", sample_rate=20.0).field == "sample_rate"
    assert refused(r"mode_frequencies\[0\] = 60.0: must be <= 50 Hz for the default sample rate",
                   mode_frequencies=[60.0], damping_ratios=[0.0]).field == "mode_frequencies[0]"


def test_stroke_is_checked_on_the_endpoint_and_the_excursion():
    assert refused(r"distance = 0.7: must be within \[-0.05, 0.6\] m from start_position 0 m",
                   distance=0.7).field == "distance"
    assert refused(r"start_position = 0.61: must be within the stroke", start_position=0.61).field \
        == "start_position"


@pytest.mark.parametrize("value, match", [
    (0.0, r"distance = 0.0: must be non-zero \(m\)"),
    (-0.0, r"distance = 0.0: must be non-zero \(m\)"),
    (math.nan, r"distance = nan: must be a finite number"),
])
def test_no_move_is_no_success(value, match):
    assert refused(match, distance=value).field == "distance"


# --------------------------------------------------------------------------- echo, types
def test_refused_values_are_echoed_in_80_characters():
    err = refused(r"method = 'x{79}\.\.\. \(999922 characters dropped\): must be one of proposed",
                  method="x" * 1_000_000)
    assert len(str(err)) < 400 and err.field == "method"
    assert echo("y" * 100) == "'" + "y" * 79 + "... (22 characters dropped)"
    assert echo(list(range(10_000))).endswith("(10000 values in all)")


@pytest.mark.parametrize("field, value, match", [
    ("duration", "2.0", r"duration = '2.0': must be a number"),
    ("duration", True, r"duration = True: must be a number"),
    ("distance", None, r"distance = None: must be a number"),
    ("method", 3, r"method = 3: must be a string"),
    ("mode_frequencies", "1.42", r"mode_frequencies = '1.42': must be a list of numbers"),
    ("mode_frequencies", [None], r"mode_frequencies\[0\] = None: must be a number"),
])
def test_wrong_types_are_refused(field, value, match):
    fields = {**MOVE, field: value}
    if field.startswith("mode"):
        fields["damping_ratios"] = [0.1] * (len(value) if isinstance(value, list) else 1)
    with pytest.raises(InputError, match=match):
        plan_request(fields)


@pytest.mark.parametrize("field", ["method", "unshaped", "use"])
@pytest.mark.parametrize("value", ["zv\x00garbage", "\x00", "velocity\x00", "versine\x00x"])
def test_a_name_with_a_nul_is_refused_by_its_field_before_it_is_sent(field, value):
    # rclpy sends a string up to its first NUL: the server would see "zv" or "" (the
    # default), so the sender's check is the only one that can refuse it
    with pytest.raises(InputError, match=r"contains a NUL character") as info:
        check_names({field: value})
    assert info.value.field == field
    assert refused(r"contains a NUL character", **{field: value}).field == field


@pytest.mark.parametrize("value", ["ZV", " zv", "zv ", "zv\n", "z\u200bv", "zv;", "pr0posed"])
def test_a_name_outside_the_spelling_is_refused(value):
    with pytest.raises(InputError, match=r"method = .*: must be one of proposed") as info:
        check_names({"method": value})
    assert info.value.field == "method"


def test_check_names_resolves_the_defaults():
    assert check_names({}) == ("proposed", "versine", "velocity")
    assert check_names(types.SimpleNamespace(method="zv", unshaped="", use="")) == (
        "zv", "versine", "velocity")


def test_unknown_keys_are_refused_and_objects_are_read_by_attribute():
    with pytest.raises(InputError, match=r"distanse = 0.16: must be a MoveRequest field"):
        plan_request({"distanse": 0.16, "duration": 2.0})
    p = plan_request(types.SimpleNamespace(**MOVE))
    assert isinstance(p, Plan) and p.trajectory.position[-1] == pytest.approx(0.16, rel=1e-12)


def test_limits_and_defaults_validate_themselves():
    with pytest.raises(InputError, match=r"stroke_min = 1.0: must be < stroke_max = 0.0"):
        Limits(stroke_min=1.0, stroke_max=0.0)
    with pytest.raises(InputError, match=r"max_samples = 1: must be an integer in \[2, 10000001\]"):
        Limits(max_samples=1)
    with pytest.raises(InputError, match=r"max_velocity = nan: must be a finite number"):
        Limits(max_velocity=math.nan)
    with pytest.raises(InputError, match=r"method = 'nope': must be one of proposed"):
        Defaults(method="nope")
    with pytest.raises(InputError, match=r"modes = \(\): must be a non-empty sequence of Mode"):
        Defaults(modes=())


# --------------------------------------------------------------------------- near-equal modes
@pytest.mark.parametrize("method", ["proposed", "proposed_robust", "zv", "ei"])
@pytest.mark.parametrize("eps", [0.0, 1e-12, 1e-7, 1e-5, 1e-3])
def test_equal_and_near_equal_modes_are_designed_exactly(method, eps):
    m1 = Mode.from_damped(1.3, 0.1)
    m2 = Mode.from_damped(1.3 * (1 + eps), 0.1)
    tr = design_move(method, modes=(m1, m2), distance=0.1, unshaped_duration=1.0)
    pr = predict(tr)
    tol = 1e-9 if METHODS[method].zero_vibration else 1.0
    assert pr["residual"] <= tol * pr["peak_transient"]
    ref = design_move(method, modes=(m1, m1), distance=0.1, unshaped_duration=1.0)
    # continuous in the spacing: the near-equal design is the equal one, to O(eps)
    n = min(len(tr.t), len(ref.t))
    assert np.max(np.abs(tr.velocity[:n] - ref.velocity[:n])) <= (10 * eps + 1e-9) * tr.peak_velocity


def test_robust_multi_mode_is_fast_now():
    """proposed_robust with 3 modes took 22-31 s (per-sample quadrature); now O(N)."""
    fields = {**MOVE, "method": "proposed_robust", "duration": 8.0,
              "mode_frequencies": [1.42, 3.1, 5.3], "damping_ratios": [0.15, 0.05, 0.02]}
    start = time.process_time()
    p = plan_request(fields)
    assert time.process_time() - start < 5.0  # generous: a benchmark reports the figure
    assert p.predicted["residual"] < 1e-9 * p.predicted["peak_transient"]


def test_kernel_bound_per_method():
    assert METHODS["proposed_robust"].impulses_per_mode() == 4
    assert METHODS["proposed_robust"].max_modes_for(256) == 4
    assert METHODS["proposed_i"].max_modes_for(256) == 1
    with pytest.raises(InputError, match=r"modes = 7: must be at most 6 modes for proposed_robust"):
        shapers.build_kernel("proposed_robust", [Mode(1.0 + k, 0.1) for k in range(7)])


def test_acceleration_use_ignores_no_distance():
    # with a duration, design_move took velocity_change alone: the distance was silently dropped
    err = refused(r"distance = 0.1: must be 0 when a duration is given for use='acceleration'",
                  limits=Limits(end_at_rest=False), use="acceleration", velocity_change=0.1,
                  distance=0.1)
    assert err.field == "distance"
