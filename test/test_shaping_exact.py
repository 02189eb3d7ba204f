"""Consistency of a design's arrays with what they claim: the end is the distance asked
for, and the numbers stay finite without overflowing on the way."""

import warnings

import numpy as np
import pytest

from zvshape_ros.errors import InputError
from zvshape_ros.shaping import Mode, design_move
from zvshape_ros.shaping.request import plan_request

# Fuzzed moves (shaping.fuzz, category high_damping) that ended off the distance: the
# input-i moments were 1.4e-7 off for a 39 /s post-decay, and the OAT correction kept its
# integral only to 4e-9 (ill-conditioned at zeta 0.89).
FUZZED = [
    {"distance": 0.08904108854689147, "unshaped_duration": 3.8795876861451544,
     "method": "proposed_i", "unshaped": "double_harmonic",
     "mode_frequencies": [1.1107270289527398], "damping_ratios": [0.984376985944287],
     "start_position": 0.23084300404777203},
    {"distance": 0.03373808997249536, "unshaped_duration": 3.661863042355174,
     "method": "proposed_i", "unshaped": "double_harmonic",
     "mode_frequencies": [0.9654823286614831], "damping_ratios": [0.9813145300678778],
     "start_position": 0.2624724019985304},
    {"distance": 0.05038972887276775, "unshaped_duration": 3.3592061045503616,
     "method": "oat", "unshaped": "trapezium", "mode_frequencies": [2.1949594139752007],
     "damping_ratios": [0.8855523928766607], "oat_delay": 0.037413733826363774,
     "start_position": 0.16280343316998108},
]


@pytest.mark.parametrize("fields", FUZZED, ids=lambda f: f["method"])
def test_a_move_ends_at_its_distance_to_rounding(fields):
    plan = plan_request(fields)
    end = float(plan.trajectory.position[-1])
    assert abs(end - fields["distance"]) <= 1e-12 * abs(fields["distance"])
    assert abs(float(plan.absolute_position[-1]) - (fields["start_position"] + fields["distance"])) < 1e-14


@pytest.mark.parametrize("method, zeta", [
    (m, z) for m in ("proposed", "proposed_i", "zv", "zvd", "ei", "oat")
    for z in (0.0, 0.15, 0.6, 0.9) if (m, z) != ("ei", 0.9)])
def test_the_end_is_exact_across_damping(method, zeta):
    tr = design_move(method, modes=Mode.from_damped(1.42, zeta), distance=0.16, duration=4.0)
    assert abs(float(tr.position[-1]) - 0.16) <= 1e-12 * 0.16


def test_ei_beyond_its_damping_limit_is_refused_by_name():
    # the EI conditions stop being solvable from zeta ~ 0.67 on
    with pytest.raises(InputError, match="zeta") as err:
        design_move("ei", modes=Mode.from_damped(1.42, 0.9), distance=0.16, duration=4.0)
    assert err.value.field


def test_the_acceleration_use_ends_at_its_velocity_change():
    tr = design_move("oat", use="acceleration", modes=Mode.from_damped(2.19, 0.88),
                     velocity_change=0.01, unshaped_duration=3.36, oat_delay=0.0374)
    assert abs(float(tr.velocity[-1]) - 0.01) <= 1e-12 * 0.01


@pytest.mark.parametrize("method, unshaped, use", [
    ("proposed", "pulse", "velocity"), ("proposed", "trapezium", "displacement"),
    ("proposed_robust", "pulse", "velocity")])
def test_a_fast_decay_designs_without_overflow(method, unshaped, use):
    # the kernel's R was evaluated at tau < 0 (masked afterwards), where e^(lam tau)
    # overflows for a decay of 310 /s (f_d 10 Hz, zeta 0.98) over seconds
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = design_move(method, unshaped=unshaped, use=use, modes=Mode.from_damped(10.0, 0.98),
                         distance=0.1, duration=5.0)
    assert all(np.all(np.isfinite(a)) for a in (tr.position, tr.velocity, tr.acceleration))


def _trapezoid_miss(tr):
    """Running trapezoid integral of the acceleration (impulses added) minus the velocity."""
    h = 1.0 / tr.rate
    a = tr.acceleration
    run = np.concatenate([[0.0], np.cumsum(0.5 * h * (a[1:] + a[:-1]))])
    return run + np.cumsum(tr._jumps()) - tr.velocity


METHODS = ("proposed", "proposed_i", "proposed_robust", "proposed_undamped", "zv",
           "zv_negative", "zv_negative_unity", "zvd", "ei", "oat", "unshaped")


@pytest.mark.parametrize("method, unshaped, use", [
    (m, u, use) for m in METHODS for u in ("versine", "double_harmonic", "trapezium", "pulse")
    for use in ("velocity", "displacement") if (u, use) != ("pulse", "displacement")])
def test_the_trapezoid_integral_of_the_acceleration_is_the_velocity(method, unshaped, use):
    # point values of a stepping acceleration put each step half a sample wrong on average
    # and the errors added up: 1.25e-2 of the peak velocity at the end of a ZV trapezium
    tr = design_move(method, unshaped=unshaped, use=use, modes=Mode.from_damped(1.42, 0.15),
                     distance=0.16, duration=2.0)
    miss = np.abs(_trapezoid_miss(tr)) / tr.peak_velocity
    # the end: no error left over (displacement use: its velocity and acceleration take
    # the sampled-zero correction by finite differences, 2-3e-6 of the peak velocity)
    assert miss[-1] < (1e-6 if use == "velocity" else 5e-6)
    # elsewhere about a quarter sample of the largest step, h / (4 x 0.04 s slope) = 6.25e-3
    assert np.max(miss) < 7e-3


@pytest.mark.parametrize("method", METHODS)
def test_a_position_pulse_is_refused(method):
    with pytest.raises(InputError):
        design_move(method, unshaped="pulse", use="displacement",
                    modes=Mode.from_damped(1.42, 0.15), distance=0.16, duration=2.0)


def test_zv_with_a_trapezium_is_corrected_for_large_swings():
    # the Newton Jacobian broke on acceleration steps that jumped from sample to sample
    # with the design mode: "9.69 deg left after 12 steps"
    from zvshape_ros.rig import load_rig_config
    from zvshape_ros.shaping.large_swing import design_large_swing

    d = design_large_swing("zv", mode=Mode.from_damped(1.42, 0.15),
                           length=load_rig_config("measured").length_equivalent,
                           distance=0.16, duration=0.76, unshaped="trapezium")
    assert d.residual < 1e-7 < d.linear_residual and d.iterations <= 4
