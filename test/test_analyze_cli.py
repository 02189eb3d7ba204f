"""zvshape analyze: equality with the live report, numbers against a known signal, bad input.

Bags are written in ``tmp_path`` with :class:`BagRecorder` (a synthetic pendulum whose
angle is known in closed form, the oracle) or are the example bags recorded with the real
node suite (``bags/examples``, see bags/README.md).
"""

import json
import math
import re
import shutil

import numpy as np
import pytest

from helpers import (AMP, CARRIAGE, EXAMPLES, FD, FINISHED, GYRO, PREROLL, SETPOINTS, START,
                     STOPPED, TF, ZETA, make_bag, rate_true, theta_true)
from zvshape_ros.analysis import analyze as A
from zvshape_ros.analysis.report import moves_from_run
from zvshape_ros.bag.run import load_run
from zvshape_ros.bag.types import JOINT_STATE
from zvshape_ros.bag.writer import BagRecorder
from zvshape_ros.cli import main



@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return make_bag(tmp_path_factory.mktemp("bags"))


# ---------------------------------------------------------------------------- numbers

@pytest.mark.parametrize("bag", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_bag_equals_live_report(bag):
    a = A.analyze_bag(bag)
    assert a.moves, "example bag without a move"
    for m in a.moves:
        assert m.live is not None, f"{bag}: no live report recorded for move {m.move_id}"
        assert m.fields is not None, m.error
        # same samples -> the shared functions give the same numbers
        assert m.fields["gyro_samples"] == m.live["gyro_samples"]
        for k in A.ANGLE_FIELDS + ("gyro_bias",):
            assert abs(m.fields[k] - m.live[k]) <= 1e-9, k
        assert m.fields["identified_fd"] == pytest.approx(m.live["identified_fd"], rel=1e-9, nan_ok=True)


def test_synthetic_numbers_against_closed_form(synthetic):
    a = A.analyze_bag(synthetic)
    (m,) = a.moves
    assert m.method == "proposed" and m.outcome == "finished" and m.live is None
    # bias removed over the rest window; the residual is the free swing's amplitude at t_f
    assert m.fields["gyro_bias"] == pytest.approx(0.01, abs=1e-12)
    assert m.fields["residual_amplitude"] == pytest.approx(AMP, rel=2e-3)
    assert m.fields["identified_fd"] == pytest.approx(FD, rel=2e-3)
    assert m.fields["identified_zeta"] == pytest.approx(ZETA, rel=1e-2)
    # independent oracle: trapezoid of the sampled rates (the rate steps at t_f, so the
    # sampled integral differs from the closed form by under A w dt)
    t = np.arange(6000) * 1e-3
    r = rate_true(t)
    theta = np.concatenate([[0.0], np.cumsum((r[1:] + r[:-1]) / 2 * 1e-3)])
    win = (t >= START + TF) & (t <= START + TF + 3.0)
    assert m.fields["residual_peak"] == pytest.approx(np.abs(theta[win]).max(), rel=1e-9)
    assert np.abs(theta - theta_true(t)).max() < AMP * 2 * math.pi * FD * 1e-3
    assert m.fields["peak_transient"] < 1e-9  # nothing moves the pendulum before t_f here
    assert m.setpoints["count"] == 761 and m.setpoints["missing"] == 0
    assert m.setpoints["distance"] == pytest.approx(0.16, abs=1e-3)


def test_cli_writes_json_markdown_and_pngs(synthetic, tmp_path, capsys):
    other = shutil.copytree(synthetic, tmp_path / "copy")
    out, js = tmp_path / "report", tmp_path / "a.json"
    rc = main(["analyze", str(synthetic), str(other), "--out", str(out), "--json", str(js)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "residual amplitude [deg]" in text and "| method | proposed | proposed |" in text
    doc = json.loads(js.read_text())
    assert doc["schema"] == "zvshape.analyze/1" and len(doc["bags"]) == 2
    r = doc["bags"][0]["moves"][0]["report"]
    assert r["residual_amplitude"] == pytest.approx(AMP, rel=2e-3)
    md = (out / "report.md").read_text()
    assert "overlay.png" in md and "Side by side" in md
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 3 and all((out / p).read_bytes()[:4] == b"\x89PNG" for p in pngs)


def test_foreign_bag_with_move_start(tmp_path, capsys):
    bag = make_bag(tmp_path, events=False, gyro_topic="/imu/data")
    rc = main(["analyze", str(bag), "--gyro-topic", "/imu/data", "--move-start", str(START),
               "--duration", str(TF), "--json", "-"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0
    m = doc["bags"][0]["moves"][0]
    assert m["outcome"] == "manual"
    assert m["report"]["residual_amplitude"] == pytest.approx(AMP, rel=2e-3)


def test_foreign_bag_free_oscillation(tmp_path):
    bag = make_bag(tmp_path, events=False)
    a = A.analyze_bag(bag)
    (m,) = a.moves
    assert m.outcome == "free" and any("no move events" in w for w in a.warnings)
    assert m.identification.fd == pytest.approx(FD, rel=1e-2)
    assert m.identification.zeta == pytest.approx(ZETA, rel=5e-2)
    # what its plot draws: the analysis' theta, the gyro bias (0.01 rad/s) removed
    t, theta = m.angle
    ok = np.isfinite(theta)
    assert t[ok][0] == pytest.approx(0.5)  # from the end of the rest window on
    # within one sample of the rate's jump at t_f (the trapezoid over it); the bias
    # left in would be 0.05 rad by the end
    np.testing.assert_allclose(theta[ok], theta_true(t[ok]), atol=AMP * 2 * math.pi * FD * 1e-3)


# ---------------------------------------------------------------------------- bad input

def test_missing_path(tmp_path, capsys):
    rc = main(["analyze", str(tmp_path / "nope")])
    assert rc == 2
    assert f"{tmp_path / 'nope'}: no such file or folder" in capsys.readouterr().err


def test_folder_that_is_not_a_bag(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("hello")
    rc = main(["analyze", str(tmp_path)])
    assert rc == 2
    assert "not a bag" in capsys.readouterr().err


def test_one_bad_bag_among_good_ones(synthetic, tmp_path, capsys):
    rc = main(["analyze", str(synthetic), str(tmp_path / "nope"), "-q"])
    assert rc == 1


def test_truncated_mcap_is_recovered_and_loss_reported(synthetic, tmp_path, capsys):
    src = next(synthetic.glob("*.mcap"))
    cut = tmp_path / "cut.mcap"
    data = src.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.8)])
    rc = main(["analyze", str(cut), "--move-start", str(START), "--duration", str(TF), "-q",
               "--json", "-"])
    out, err = capsys.readouterr()
    assert "truncated MCAP" in err and "lost" in err and str(cut) in err
    # 80 % of 6 s holds the move and its residual window: analysed from what was recovered
    assert rc == 0
    (m,) = json.loads(out)["bags"][0]["moves"]
    assert m["report"]["residual_amplitude"] == pytest.approx(AMP, rel=2e-3)


def test_bag_without_needed_topics_lists_what_it_has(tmp_path, capsys):
    with BagRecorder(tmp_path, "chatter", [("/chatter", "std_msgs/msg/String")]) as rec:
        rec.write_message("/chatter", 1, rec.types["std_msgs/msg/String"](data="hi"))
    rc = main(["analyze", str(rec.path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"topic {GYRO} not found" in err and "/chatter [std_msgs/msg/String, 1]" in err


def test_gyro_topic_of_wrong_type(tmp_path, capsys):
    bag = make_bag(tmp_path, seconds=2.0, gyro_type=JOINT_STATE, gyro_topic="/gyro_js")
    rc = main(["analyze", str(bag), "--gyro-topic", "/gyro_js"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "topic /gyro_js has type sensor_msgs/msg/JointState, expected sensor_msgs/msg/Imu" in err


def test_gap_in_gyro_stream_is_reported_not_integrated_across(tmp_path, capsys):
    bag = make_bag(tmp_path, drop=(2.5, 2.6))
    a = A.analyze_bag(bag)
    assert any("gap(s) in the gyro stream" in w and GYRO in w and "101.0 ms" in w
               for w in a.warnings)
    (m,) = a.moves
    assert m.gaps and m.gaps[0][0] == pytest.approx(2.5 - 1e-3 - START, abs=1e-9)
    # after the gap theta is NaN: the angle is not carried across the hole
    after = m.report.t > m.gaps[0][1]
    assert np.all(np.isnan(m.report.theta[after]))
    rc = main(["analyze", str(bag), "-q"])
    assert "gap" in capsys.readouterr().err
    assert rc == 0


def test_move_start_without_duration(synthetic, capsys):
    assert main(["analyze", str(synthetic), "--move-start", "1"]) == 2
    assert "go together" in capsys.readouterr().err


# ---------------------------------------------------------------------------- moves that did not end normally

MOVE_ID = 1_765_432_100_123_456  # [us since the epoch], as the player makes them (uint64)
BUMP = 0.02  # [rad] peak of the swing during these moves, at t_f / 2
STOP_AT, TF_STOPPED, TF_PLANNED = 1.5, 2.0, 4.0  # [s]: ramp start, rest after it, planned t_f
SHUTDOWN = "shutdown requested at t = 1.50 s"


def stopped_bag(root, after, **kw):
    """A move of planned t_f 4 s stopped at 1.5 s (rest at 2 s); the bag ends ``after`` s later."""
    return make_bag(root, move_id=MOVE_ID, end_event=STOPPED, tf=TF_STOPPED, planned_tf=TF_PLANNED,
                    stop_time=STOP_AT, reason=SHUTDOWN, bump=BUMP, plan=True,
                    seconds=START + TF_STOPPED + after, **kw)


def test_normal_move_of_the_new_layout_equals_the_evaluator_bit_for_bit(tmp_path):
    """MovePlan, pre-roll and uint64 id: analyze's numbers are the evaluator's own call's."""
    from zvshape_ros.analysis.report import evaluate_run, report_to_msg_fields, select_samples, window_for
    bag = make_bag(tmp_path, move_id=MOVE_ID, plan=True, noise=1e-3, bump=BUMP)
    run = load_run(bag)
    (ev,) = [e for e in run.events if e["event"] == FINISHED]
    start = ev["header"]["stamp"]["sec"] * 10**9 + ev["header"]["stamp"]["nanosec"]
    window = window_for(ev["settle_time"], 3.0)  # the evaluator node, as it calls them
    sel = select_samples(run.gyro_stamp_ns, start, ev["duration"], window, 0.5)
    live = report_to_msg_fields(evaluate_run(run.gyro_stamp_ns[sel], run.gyro_rate[sel], start,
                                             ev["duration"], window, rest_window=0.5,
                                             settling_threshold=math.radians(0.5)))
    (m,) = A.analyze_bag(bag).moves
    assert m.move_id == MOVE_ID and m.outcome == "finished" and m.note == "" and m.stop_time is None
    assert m.fields == live  # bit for bit (no NaN here)
    assert m.fields["peak_transient"] == pytest.approx(BUMP, rel=5e-3)  # gyro noise integrated
    # setpoint statistics of the move: its MOVE samples, not the 500 of its pre-roll
    assert m.setpoints["count"] == 761 and m.setpoints["stop_count"] == 0
    assert run.setpoints["phase"][(run.setpoints["move_id"] == MOVE_ID)].tolist().count(PREROLL) == 500


def test_stopped_move_too_short_a_residual_is_nan_and_says_why(tmp_path, capsys):
    bag = stopped_bag(tmp_path, 0.31, custom_data={"move_id": MOVE_ID, "outcome": f"stopped: {SHUTDOWN}"})
    a = A.analyze_bag(bag)
    (m,) = a.moves
    assert (m.outcome, m.reason, m.duration, m.stop_time) == ("stopped", SHUTDOWN, TF_STOPPED, STOP_AT)
    # its numbers up to the stop: the transient is all there ...
    assert m.fields["peak_transient"] == pytest.approx(BUMP, rel=1e-4)
    # ... the residual is not: 0.31 s of the 0.70 s one period of the planned 1.42 Hz needs
    for k in ("residual_amplitude", "residual_peak", "settling_time", "identified_fd", "identified_zeta"):
        assert math.isnan(m.fields[k]), k
    assert m.note == ("residual not evaluated: the gyro data ends 0.31 s after t_f = 2.00 s, the fit "
                      "needs >= 0.70 s (one period of the planned f_d, 1.420 Hz)")
    assert m.setpoints["count"] == 2001 and m.setpoints["stop_count"] == 501
    assert any(f"{GYRO}, {CARRIAGE}, {SETPOINTS} end 2.31 s after "
               "the move start, before the end of its residual window" in x for x in a.lost), a.lost
    assert main(["analyze", str(bag), "--json", str(tmp_path / "a.json")]) == 0
    text = capsys.readouterr().out
    assert f"-- move {MOVE_ID} (stopped)" in text and f"reason: {SHUTDOWN}" in text
    assert f"recorded outcome: stopped: {SHUTDOWN}" in text and "note: residual not evaluated" in text
    assert re.search(r"stop ramp from \[s\] +1\.500", text)
    assert re.search(r"residual amplitude \[deg\] +-", text)
    doc = json.loads((tmp_path / "a.json").read_text())["bags"][0]
    assert doc["recorded_outcome"] == f"stopped: {SHUTDOWN}" and doc["custom_data"]["move_id"] == str(MOVE_ID)
    (jm,) = doc["moves"]
    assert jm["outcome"] == "stopped" and jm["stop_time"] == STOP_AT
    assert jm["report"]["residual_amplitude"] is None
    assert jm["move_id"] == MOVE_ID and jm["note"] == m.note


def test_stopped_move_with_part_of_its_window_is_fitted_over_that_part(tmp_path):
    bag = stopped_bag(tmp_path, 1.5)
    (m,) = A.analyze_bag(bag).moves
    assert m.note == "residual window cut to 1.50 s of 3.00 s after t_f: the gyro data ends there"
    assert m.fields["window_end"] == pytest.approx(TF_STOPPED + 1.5, abs=2e-3)
    assert m.fields["residual_amplitude"] == pytest.approx(AMP, rel=2e-3)
    assert m.fields["identified_fd"] == pytest.approx(FD, rel=2e-3)
    # a longer minimum is refused with the reason
    (strict,) = moves_from_run(load_run(bag), min_residual=2.0)
    assert math.isnan(strict.report.evaluation.residual_amplitude)
    assert strict.note.endswith("the fit needs >= 2.00 s (as asked)")


def test_incomplete_move_of_a_killed_recorder(tmp_path, capsys):
    """STARTED only, the bag cut 0.5 s into a 2 s move, no metadata.yaml, no MCAP summary."""
    bag = make_bag(tmp_path, move_id=MOVE_ID, end_event=None, tf=2.0, bump=BUMP, plan=True,
                   seconds=START + 0.5, abandon=True)
    assert not (bag / "metadata.yaml").exists()
    a = A.analyze_bag(bag)
    (m,) = a.moves
    assert m.outcome == "incomplete" and m.duration == 2.0 and m.reason == ""
    # peak transient up to the end of the data: theta = BUMP sin^2(pi tau / t_f) at tau = 0.499 s
    assert m.data_end == pytest.approx(0.499, abs=1e-9)
    assert m.fields["peak_transient"] == pytest.approx(BUMP * math.sin(math.pi * 0.499 / 2.0) ** 2, rel=1e-4)
    assert math.isnan(m.fields["residual_amplitude"])
    assert m.note.startswith("residual not evaluated: the gyro data ends at 0.50 s, before t_f = 2.00 s")
    kinds = [w.kind for w in a.run.warnings]
    assert kinds == ["no_metadata", "no_summary"] and len(a.lost) == 3 and "incomplete" in a.lost[2]
    assert main(["analyze", str(bag)]) == 0
    cap = capsys.readouterr()
    assert f"-- move {MOVE_ID} (incomplete)" in cap.out and "lost: " in cap.out
    assert "no metadata.yaml" in cap.err and "MCAP without summary" in cap.err


def test_recorder_error_and_missing_start_duration(tmp_path, capsys):
    error = "disk full while recording to /bags/x: [Errno 28] No space left on device"
    bag = make_bag(tmp_path, move_id=MOVE_ID, end_event=None, tf=2.0, plan=True, seconds=START + 1.0,
                   custom_data={"error": error, "outcome": "aborted: disk full"})
    assert main(["analyze", str(bag)]) == 0
    out = capsys.readouterr().out
    assert f"recorder error: {error}" in out and "recorded outcome: aborted: disk full" in out
    # t_f from the MovePlan when the STARTED event has none
    run = load_run(bag)
    run.events[0]["duration"] = 0.0
    (m,) = moves_from_run(run)
    assert m.outcome == "incomplete" and m.duration == pytest.approx(2.0)
    run.plans.clear()
    run.trajectories.clear()
    (m,) = moves_from_run(run)
    assert m.report is None and "t_f unknown" in m.error
