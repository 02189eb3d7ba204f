"""zvshape analyze: equality with the live report, numbers against a known signal, bad input.

Bags are written in ``tmp_path`` with :class:`BagRecorder` (a synthetic pendulum whose
angle is known in closed form, the oracle) or are the example bags recorded with the real
node suite (``bags/examples``, see bags/README.md).
"""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from zvshape_ros.analysis import analyze as A
from zvshape_ros.analysis import bags
from zvshape_ros.cli import main

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = sorted(p for p in (REPO / "bags" / "examples").glob("*") if (p / "metadata.yaml").is_file())
T0 = 1_700_000_000  # [s] epoch of the synthetic bags
FD, ZETA, AMP = 1.42, 0.15, 0.05  # synthetic pendulum: f_d [Hz], zeta, amplitude [rad]
START, TF = 1.0, 0.76  # move start [s after the first sample], t_f [s]


def theta_true(t):
    """Closed-form angle: at rest before the move end, then a free decaying swing."""
    w = 2 * math.pi * FD
    s = w * ZETA / math.sqrt(1 - ZETA ** 2)
    tau = np.clip(t - START - TF, 0.0, None)
    return np.where(t > START + TF, AMP * np.exp(-s * tau) * np.sin(w * tau), 0.0)


def rate_true(t, amp=AMP):
    w = 2 * math.pi * FD
    s = w * ZETA / math.sqrt(1 - ZETA ** 2)
    tau = np.clip(t - START - TF, 0.0, None)
    return np.where(t > START + TF, amp * np.exp(-s * tau) * (w * np.cos(w * tau) - s * np.sin(w * tau)), 0.0)


def make_bag(root, *, seconds=6.0, events=True, drop=(), gyro_type=bags.IMU, name="synthetic",
             gyro_topic="/zvshape/gyro", bias=0.01, amp=AMP, noise=0.0):
    """A bag with a 1 kHz gyro (Imu, rate on z), carriage JointState, setpoints and events.

    ``drop`` is a (t_lo, t_hi) span [s] with no gyro message (a gap); ``amp`` the swing
    [rad]; ``noise`` the std of white gyro noise [rad/s] (seeded).
    """
    store = bags.typestore()
    T = store.types
    n = int(seconds * 1000)
    t = np.arange(n) * 1e-3
    rate = rate_true(t, amp) + bias + noise * np.random.default_rng(1).standard_normal(n)

    def hdr(i):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=T0 + i // 1000, nanosec=(i % 1000) * 1_000_000), frame_id="gyro")
    v3, q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    cov = np.zeros(9)
    topics = {gyro_topic: gyro_type, "/zvshape/carriage/joint_states": bags.JOINT_STATE,
              "/zvshape/setpoint": bags.SETPOINT}
    if events:
        topics["/zvshape/move_event"] = "zvshape_interfaces/msg/MoveEvent"
    # offered QoS as the suite's recorder stores it: per-move messages latched
    topics = [(k, v, {"durability": "transient_local", "depth": 20} if k.endswith("move_event") else None)
              for k, v in topics.items()]
    pos = np.clip((t - START) / TF, 0, 1) * 0.16
    with bags.BagRecorder(root, name, topics) as rec:
        for i in range(n):
            log = (T0 * 1000 + i) * 1_000_000 + 200_000
            if not (drop and drop[0] <= t[i] < drop[1]):
                if gyro_type == bags.IMU:
                    msg = T[bags.IMU](header=hdr(i), orientation=q(x=0.0, y=0.0, z=0.0, w=1.0),
                                      orientation_covariance=cov,
                                      angular_velocity=v3(x=0.0, y=0.0, z=float(rate[i])),
                                      angular_velocity_covariance=cov,
                                      linear_acceleration=v3(x=0.0, y=0.0, z=9.81),
                                      linear_acceleration_covariance=cov)
                else:
                    msg = T[gyro_type](header=hdr(i), name=["x"], position=np.array([rate[i]]),
                                       velocity=np.zeros(0), effort=np.zeros(0))
                rec.write_message(gyro_topic, log, msg)
            rec.write_message("/zvshape/carriage/joint_states", log, T[bags.JOINT_STATE](
                header=hdr(i), name=["carriage"], position=np.array([pos[i]]),
                velocity=np.array([0.0]), effort=np.zeros(0)))
            moving = START <= t[i] <= START + TF
            rec.write_message("/zvshape/setpoint", log, T[bags.SETPOINT](
                header=hdr(i), seq=i, move_id=1 if moving else 0, move_sample=0,
                position=float(pos[i]), velocity=0.16 / TF if moving else 0.0, acceleration=0.0,
                last=False))
            if events and i in (int(START * 1000), int((START + TF) * 1000)):
                stats = T["zvshape_interfaces/msg/SetpointStats"](
                    planned=761, sent=761, late=0, missed=0, received=0, missing=0,
                    mean_period=1e-3, p99_period_error=0.0, max_lateness=0.0)
                rec.write_message("/zvshape/move_event", log, T["zvshape_interfaces/msg/MoveEvent"](
                    header=hdr(int(START * 1000)), move_id=1, event=1 if t[i] < START + TF / 2 else 2,
                    start_seq=int(START * 1000), method="proposed", duration=TF, start_position=0.0,
                    distance=0.16, settle_time=3.0, message="", setpoint_stats=stats))
    return rec.path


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
    rc = main(["analyze", str(cut), "--move-start", str(START), "--duration", str(TF), "-q"])
    err = capsys.readouterr().err
    assert "truncated MCAP" in err and "lost" in err and str(cut) in err
    assert rc in (0, 2)  # 80 % of 6 s holds the move and most of its window


def test_bag_without_needed_topics_lists_what_it_has(tmp_path, capsys):
    with bags.BagRecorder(tmp_path, "chatter", [("/chatter", "std_msgs/msg/String")]) as rec:
        rec.write_message("/chatter", 1, rec.types["std_msgs/msg/String"](data="hi"))
    rc = main(["analyze", str(rec.path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "topic /zvshape/gyro not found" in err and "/chatter [std_msgs/msg/String, 1]" in err


def test_gyro_topic_of_wrong_type(tmp_path, capsys):
    bag = make_bag(tmp_path, seconds=2.0, gyro_type=bags.JOINT_STATE, gyro_topic="/gyro_js")
    rc = main(["analyze", str(bag), "--gyro-topic", "/gyro_js"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "topic /gyro_js has type sensor_msgs/msg/JointState, expected sensor_msgs/msg/Imu" in err


def test_gap_in_gyro_stream_is_reported_not_integrated_across(tmp_path, capsys):
    bag = make_bag(tmp_path, drop=(2.5, 2.6))
    a = A.analyze_bag(bag)
    assert any("gap(s) in the gyro stream" in w and "/zvshape/gyro" in w and "101.0 ms" in w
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
