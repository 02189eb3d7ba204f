"""Analysis core: gyro integration, residual evaluation, identification (no ROS)."""

import math

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

from zvshape_ros.analysis.identify import identify_free_oscillation, write_modes_yaml
from zvshape_ros.analysis.residual import evaluate_move
from zvshape_ros import names
from zvshape_ros.analysis.theta import GyroIntegrator, integrate_gyro
from zvshape_ros.rig import find_config, load_rig_config, rig_config_from_dict, simulate
from zvshape_ros.errors import InputError

DEG = math.pi / 180


def excited_run(name, seed=0, amp_deg=8.0, n=7000, t_move=1.0):
    """Rig run: at rest, a half-sine acceleration pulse of half a period, then free swing."""
    cfg = load_rig_config(name)
    t = np.arange(n) / 1000.0
    T = 0.5 / cfg.fd
    a = np.where((t >= t_move) & (t < t_move + T), np.sin(np.pi * (t - t_move) / T), 0.0)
    a *= amp_deg * DEG * cfg.length_equivalent * (2 * math.pi * cfg.f0) ** 2 / 2
    v = np.cumsum(a) / 1000.0
    out = simulate(cfg, np.column_stack([np.cumsum(v) / 1000.0, v, a]), seed=seed)
    return cfg, out, t_move + T


def damped(t, t0, amp, fd, zeta, phase=0.3):
    w = 2 * math.pi * fd
    s = w * zeta / math.sqrt(1 - zeta ** 2)
    tau = t - t0
    return np.where(tau >= 0, amp * np.exp(-s * tau) * np.sin(w * tau + phase), 0.0)


# --------------------------------------------------------------------------- theta
def test_streaming_equals_batch_exactly_even_with_late_begin_move():
    _, out, _ = excited_run("measured", seed=4)
    t, rate = out["t"], out["gyro_rate"]
    batch = integrate_gyro(t, rate, move_start=1.0)
    live, g = [], GyroIntegrator(rest_window=0.5, nominal_period=1e-3)
    late = int(np.searchsorted(t, 1.0)) + 37  # the move-start event arrives 37 samples late
    for k in range(t.size):
        live.append(g.update(t[k], rate[k]))
        if k == late:
            n = g.begin_move(1.0)
            live[len(live) - len(n):] = n
    assert np.array_equal(np.array(live), batch.theta, equal_nan=True)
    assert g.bias == batch.bias and g.bias_samples == batch.bias_samples == 500


def test_bias_removed_no_drift():
    t = np.arange(0, 6, 1e-3)
    true = np.where(t > 1, 0.2 * np.sin(2 * np.pi * 1.42 * (t - 1)), 0.0)  # rad/s
    res = integrate_gyro(t, true + 0.0123, move_start=1.0)
    assert_allclose(res.bias, 0.0123, rtol=1e-12)
    ref = np.where(t > 1, 0.2 / (2 * np.pi * 1.42) * (1 - np.cos(2 * np.pi * 1.42 * (t - 1))), np.nan)
    ok = t >= 1.0
    assert_allclose(res.theta[ok], np.nan_to_num(ref[ok]), atol=2e-6)
    assert np.all(np.isnan(res.theta[~ok]))
    naive = np.cumsum(true + 0.0123) * 1e-3  # without the bias removal it drifts 0.06 rad
    assert abs(naive[-1] - ref[-1]) > 0.05


def test_rig_angle_from_gyro_tracks_true_angle():
    # noise-free gyro with the 0.5 deg/s bias, 40 Hz filter and ADC: only the filter lag remains
    d = yaml.safe_load(find_config("measured").read_text())["rig"]
    d["gyro"].update(noise_density_dps_rthz=0.0, bias_random_dps=0.0)
    cfg = rig_config_from_dict(d)
    t = np.arange(7000) / 1000.0
    a = np.where((t >= 1.0) & (t < 1.35), 1.5, 0.0)
    v = np.cumsum(a) / 1000.0
    out = simulate(cfg, np.column_stack([np.cumsum(v) / 1000.0, v, a]))
    res = integrate_gyro(out["t"], out["gyro_rate"], move_start=1.0)
    assert_allclose(res.bias, 0.5 * DEG, atol=cfg.gyro.rate_step)
    ok = out["t"] >= 1.0
    lag = 1 / (2 * math.pi * 40.0)  # first-order filter group delay at low frequency [s]
    assert np.max(np.abs(out["theta"])) > 4 * DEG
    assert np.max(np.abs(res.theta[ok] - out["theta"][ok])) < 1.5 * lag * np.max(np.abs(out["theta_dot"]))


@pytest.mark.parametrize("on_gap", ["nan", "hold"])
def test_gap_is_reported_and_not_integrated_across(on_gap):
    t = np.arange(0, 3, 1e-3)
    keep = np.ones(t.size, bool)
    keep[2000:2010] = False  # 11 ms hole during the move
    rate = 0.1 * np.ones(t.size)
    res = integrate_gyro(t[keep], rate[keep], move_start=1.0, rest_window=0.5, on_gap=on_gap)
    assert len(res.gaps) == 1
    assert_allclose([res.gaps[0].start, res.gaps[0].end], [t[1999], t[2010]])
    after = t[keep] >= t[2010]
    if on_gap == "nan":
        assert np.all(np.isnan(res.theta[after]))
    else:
        assert np.all(np.isfinite(res.theta[after]))
        assert res.theta[after][0] == res.theta[~after][-1]  # nothing added for the hole


def test_streaming_rejects_backwards_stamp():
    g = GyroIntegrator()
    g.update(1.0, 0.0)
    with pytest.raises(InputError, match=r"stamp = 0\.5: must be > previous stamp 1\.0"):
        g.update(0.5, 0.0)


# ------------------------------------------------------------------------ residual
@pytest.mark.parametrize("amp, phase, seed", [(0.02, 0.3, 0), (0.005, -1.2, 1), (0.05, 2.5, 2)])
def test_residual_fit_amplitude_within_2_percent(amp, phase, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(0, 5, 1e-3)
    th = damped(t, 1.2, amp, 1.42, 0.15, phase) + 1e-4 * rng.standard_normal(t.size)
    ev = evaluate_move(t, th, move_start=0.2, duration=1.0)
    assert abs(ev.residual_amplitude / amp - 1) < 0.02
    assert ev.identifiable
    assert abs(ev.fd / 1.42 - 1) < 0.01 and abs(ev.zeta / 0.15 - 1) < 0.05
    assert ev.window_start == pytest.approx(1.0) and ev.window_end == pytest.approx(4.0)
    assert_allclose(ev.residual_peak, np.max(np.abs(th[(t >= 1.2) & (t <= 4.2)])))


def test_residual_noise_only_is_small_and_not_identified():
    rng = np.random.default_rng(9)
    t = np.arange(0, 5, 1e-3)
    th = 2e-4 * rng.standard_normal(t.size)
    ev = evaluate_move(t, th, 0.0, 1.0)
    assert ev.residual_amplitude < 3 * 2e-4
    assert not ev.identifiable and math.isnan(ev.fd) and math.isnan(ev.zeta)


@pytest.mark.parametrize("amp", [1e-9, 1e-3, 1.0])
def test_fit_is_scale_free(amp):
    # a noise-free rig after a zero-vibration move leaves a clean swing of ~1e-9 rad; the
    # solver once stopped at its first guess there (zeta 0.2 exactly) and called it a fit
    t = np.arange(0, 5, 1e-3)
    swing = np.where(t < 1.0, 0.2 * amp * np.sin(np.pi * t) ** 2, 0.0)
    ev = evaluate_move(t, swing + damped(t, 1.0, amp, 1.42, 0.15), 0.0, 1.0)
    assert ev.identifiable
    assert ev.fd == pytest.approx(1.42, rel=1e-6) and ev.zeta == pytest.approx(0.15, rel=1e-6)
    assert ev.residual_amplitude == pytest.approx(amp, rel=1e-6)


def test_settling_time_of_exponential_decay():
    t = np.arange(0, 6, 1e-3)
    sigma, A = 1.3, 0.1
    th = np.where(t >= 0.5, A * np.exp(-sigma * (t - 0.5)), 0.0) + damped(t, 1.5, 1e-6, 1.42, 0.15)
    thr = math.radians(0.5)
    ev = evaluate_move(t, th, 0.5, 1.0, settle_threshold=thr)
    assert ev.settled
    assert ev.settling_time == pytest.approx(math.log(A / thr) / sigma, abs=2e-3)
    rel = evaluate_move(t, th, 0.5, 1.0)  # default: 5 % of the peak
    assert rel.settling_threshold == pytest.approx(0.05 * A, rel=1e-3)
    assert rel.settling_time == pytest.approx(math.log(1 / 0.05) / sigma, abs=2e-3)


def test_residual_of_a_simulated_move_matches_true_angle():
    cfg, out, t_end = excited_run("measured", seed=2)
    res = integrate_gyro(out["t"], out["gyro_rate"], 1.0)
    ev = evaluate_move(out["t"], res.theta, 1.0, t_end - 1.0, window=(0.0, 3.0))
    truth = evaluate_move(out["t"], out["theta"], 1.0, t_end - 1.0, window=(0.0, 3.0))
    assert abs(ev.residual_amplitude / truth.residual_amplitude - 1) < 0.03
    assert abs(ev.fd / cfg.fd - 1) < 0.01


# ------------------------------------------------------------------- identification
@pytest.mark.slow
@pytest.mark.parametrize("name", ["measured", "table4", "ideal"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_identification_accuracy_on_simulated_rigs(name, seed):
    cfg, out, t_end = excited_run(name, seed=seed)
    res = integrate_gyro(out["t"], out["gyro_rate"], 1.0)
    idn = identify_free_oscillation(out["t"], res.theta, t_start=t_end + 0.05)
    assert len(idn.modes) == 1
    assert abs(idn.fd / cfg.fd - 1) < 0.01, (idn.fd, cfg.fd)
    assert abs(idn.zeta / cfg.zeta - 1) < 0.05, (idn.zeta, cfg.zeta)
    d = idn.log_decrement
    assert d is not None and idn.n_extrema >= 6
    assert abs(d.fd / cfg.fd - 1) < 0.01, (d.fd, cfg.fd)
    assert abs(d.zeta / cfg.zeta - 1) < 0.05, (d.zeta, cfg.zeta)
    assert 0 < idn.fd_std < 0.01 * idn.fd and 0 < idn.zeta_std < 0.05 * idn.zeta


@pytest.mark.slow
@pytest.mark.parametrize("zeta", [0.05, 0.2, 0.4])
def test_a_swing_is_clear_and_integrated_noise_is_not(zeta):
    t = np.arange(0, 5, 1e-3)
    walk = np.cumsum(math.radians(0.1) * np.random.default_rng(0).standard_normal(t.size)) * 1e-3
    idn = identify_free_oscillation(t, damped(t, 0, 0.05, 1.42, zeta) + walk)
    assert idn.clear and idn.warnings == () and abs(idn.zeta / zeta - 1) < 0.05

@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_integrated_gyro_noise_is_never_a_clear_oscillation(seed):
    # the gyro noise alone, integrated: a random walk, which the fit takes for a slow swing;
    # the answer is either "not clear" or, for a swing too slow for the span, an error
    t = np.arange(0, 4, 1e-3)
    walk = np.cumsum(math.radians(0.1) * np.random.default_rng(seed).standard_normal(t.size)) * 1e-3
    try:
        noise = identify_free_oscillation(t, walk)
    except InputError as err:
        assert "no clear oscillation" in str(err)
    else:
        assert not noise.clear
        assert noise.warnings[0].startswith("no clear oscillation"), noise.warnings


def test_table4_and_measured_are_told_apart():
    fds = [identify_free_oscillation(o["t"], o["theta"], t_start=te).fd
           for _, o, te in (excited_run("measured"), excited_run("table4"))]
    assert_allclose(fds[1] / fds[0], load_rig_config("table4").fd / 1.42, rtol=2e-3)


def test_large_amplitude_swings_slower():
    fd = {}
    for amp in (5.0, 60.0):  # peak ~3 deg and ~40 deg
        _, out, t_end = excited_run("measured", amp_deg=amp)
        fd[amp] = identify_free_oscillation(out["t"], out["theta"], t_start=t_end, t_end=t_end + 1.5).fd
    assert fd[60.0] < 0.995 * fd[5.0]  # nonlinear eq. (36): the period grows with amplitude


def test_second_mode_identified():
    rng = np.random.default_rng(3)
    t = np.arange(0, 6, 1e-3)
    th = damped(t, 0, 0.05, 1.42, 0.15) + damped(t, 0, 0.015, 4.3, 0.03, 1.0) + 1e-4 * rng.standard_normal(t.size)
    idn = identify_free_oscillation(t, th)
    assert len(idn.modes) == 2
    lo, hi = sorted(idn.modes, key=lambda m: m.fd)
    assert abs(lo.fd / 1.42 - 1) < 0.01 and abs(lo.zeta / 0.15 - 1) < 0.05
    assert abs(hi.fd / 4.3 - 1) < 0.01 and abs(hi.zeta / 0.03 - 1) < 0.05
    one = identify_free_oscillation(t, th, max_modes=1)
    assert len(one.modes) == 1


def test_write_modes_yaml_round_trip(tmp_path):
    cfg, out, t_end = excited_run("table4")
    idn = identify_free_oscillation(out["t"], out["theta"], t_start=t_end)
    path = write_modes_yaml(tmp_path / "modes.yaml", idn, source="sim table4 seed 0")
    text = path.read_text()
    assert text.startswith("# Modes identified") and "# source: sim table4 seed 0" in text
    doc = yaml.safe_load(text)
    params = doc[names.parameter_key(names.SHAPER_NODE)]["ros__parameters"]
    assert_allclose(params["mode_frequencies"], [idn.fd])
    assert_allclose(params["damping_ratios"], [idn.zeta])


# ------------------------------------------------------------------------ bad input
T5 = np.arange(0, 5, 1e-3)


@pytest.mark.parametrize("call", [
    lambda t, x: integrate_gyro(t, x, 1.0),
    lambda t, x: evaluate_move(t, x, 0.0, 1.0),
    lambda t, x: identify_free_oscillation(t, x),
], ids=["integrate_gyro", "evaluate_move", "identify"])
@pytest.mark.parametrize("t, x, match", [
    (np.array([]), np.array([]), r"t = 'array of shape \(0,\)': must be a non-empty 1-D array"),
    (T5, np.zeros(10), r"must be the shape of t, \(5000,\)"),
    (np.r_[T5[:100], T5[99:4999]], np.zeros(5000), r"t = 't\[100\] = 0\.099 after t\[99\] = 0\.099': must be strictly increasing"),
])
def test_bad_series(call, t, x, match):
    with pytest.raises(InputError, match=match):
        call(t, x)


@pytest.mark.parametrize("kwargs, match", [
    ({"duration": 0.0}, r"duration = 0\.0: must be > 0 s"),
    ({"duration": float("nan")}, r"duration = nan"),
    ({"window": (2.0, 1.0)}, r"window = \(2\.0, 1\.0\)"),
    ({"duration": 4.95}, r"window = .*>= 20 samples"),
])
def test_bad_evaluate_arguments(kwargs, match):
    args = {"move_start": 0.0, "duration": 1.0, **kwargs}
    with pytest.raises(InputError, match=match):
        evaluate_move(T5, np.sin(T5), **args)


def test_bad_integrator_arguments():
    with pytest.raises(InputError, match=r"rest_window = 0: must be > 0 s"):
        GyroIntegrator(rest_window=0)
    with pytest.raises(InputError, match=r"on_gap = 'skip'"):
        integrate_gyro(T5, T5, 1.0, on_gap="skip")


# ------------------------------------------------------------- data that ends early
def gyro_run(t_end, tf=1.0, amp=0.02, bump=0.01, seed=5):
    """Stamps [ns] and rates of a move starting at 1 s: a bump of ``bump`` rad during t_f,
    then a damped 1.42 Hz swing; the record ends ``t_end`` s after the move start."""
    t = np.arange(0.0, 1.0 + t_end + 1e-9, 1e-3)
    tau = t - 1.0
    theta = (np.where((tau >= 0) & (tau <= tf), bump * np.sin(np.pi * tau / tf) ** 2, 0.0)
             + damped(t, 1.0 + tf, amp, 1.42, 0.15, 0.0))
    rate = np.gradient(theta, t) + 1e-4 * np.random.default_rng(seed).standard_normal(t.size)
    return 1_700_000_000 * 10**9 + np.round(t * 1e9).astype(np.int64), rate


START_NS = 1_700_000_001 * 10**9


def test_evaluate_run_default_is_unchanged_and_min_residual_keeps_whole_windows_bit_identical():
    from zvshape_ros.analysis.report import evaluate_run, report_to_msg_fields
    stamps, rate = gyro_run(5.0)
    plain = evaluate_run(stamps, rate, START_NS, 1.0, 3.0)
    guarded = evaluate_run(stamps, rate, START_NS, 1.0, 3.0, min_residual=0.7)
    assert plain.message == guarded.message == ""
    assert report_to_msg_fields(plain) == report_to_msg_fields(guarded)
    assert np.array_equal(plain.theta, guarded.theta, equal_nan=True)


def test_evaluate_run_with_a_residual_window_cut_short():
    from zvshape_ros.analysis.report import evaluate_run
    stamps, rate = gyro_run(1.0 + 0.3)  # 0.3 s after t_f
    # default (the live evaluator): the window is clipped to the data, as always
    assert evaluate_run(stamps, rate, START_NS, 1.0, 3.0).evaluation.window_end == pytest.approx(1.3)
    r = evaluate_run(stamps, rate, START_NS, 1.0, 3.0, min_residual=0.7)
    ev = r.evaluation
    assert r.message == ("residual not evaluated: the gyro data ends 0.30 s after t_f = 1.00 s, "
                         "the fit needs >= 0.70 s")
    assert math.isnan(ev.residual_amplitude) and math.isnan(ev.residual_peak) and math.isnan(ev.fd)
    assert math.isnan(ev.settling_time) and not ev.settled
    assert ev.peak_transient == pytest.approx(0.01, rel=1e-3)  # all of the move is there
    assert (ev.window_start, ev.window_end) == (1.0, pytest.approx(1.3))
    long = evaluate_run(*gyro_run(1.0 + 1.2), START_NS, 1.0, 3.0, min_residual=0.7)
    assert long.message == "residual window cut to 1.20 s of 3.00 s after t_f: the gyro data ends there"
    assert long.evaluation.residual_amplitude == pytest.approx(0.02, rel=0.02)


def test_evaluate_run_with_data_ending_inside_the_move():
    from zvshape_ros.analysis.report import evaluate_run
    stamps, rate = gyro_run(0.25)
    with pytest.raises(InputError, match="window"):  # default: as the evaluator, no evaluation
        evaluate_run(stamps, rate, START_NS, 1.0, 3.0)
    r = evaluate_run(stamps, rate, START_NS, 1.0, 3.0, min_residual=0.7)
    assert r.message.startswith("residual not evaluated: the gyro data ends at 0.25 s, before t_f = 1.00 s")
    # peak |theta| up to the end of the data: bump sin^2(pi 0.25)
    assert r.evaluation.peak_transient == pytest.approx(0.01 * math.sin(math.pi * 0.25) ** 2, rel=2e-3)
    assert r.evaluation.window_end == 1.0 and r.evaluation.n_window == 0
