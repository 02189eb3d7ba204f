"""zvshape identify: f_d and zeta of simulated rigs within 1 % / 5 % of their known truth.

Truth is the rig config's own derived values (RigConfig.fd / .zeta), never a number
written here. The example bags were recorded with the real suite on those rigs; the
--excite test starts its own simulated suite (table4, the paper's printed values).
"""

import json
import math

import pytest
import yaml

from helpers import EXAMPLES, FD, GYRO, ZETA, make_bag
from zvshape_ros import names
from zvshape_ros.cli import main
from zvshape_ros.rig.config import load_rig_config


RIGS = {"measured_unshaped": "measured", "table4_zv": "table4"}


def check(doc, rig):
    truth = load_rig_config(rig)
    ident = doc["identification"]
    assert ident["fd"] == pytest.approx(truth.fd, rel=0.01)
    assert ident["zeta"] == pytest.approx(truth.zeta, rel=0.05)
    dec = ident["log_decrement"]
    # the decrement is the second, rougher estimate: within the tolerance or 5 of its own std
    assert abs(dec["fd"] - truth.fd) <= max(0.01 * truth.fd, 5 * dec["fd_std"])
    assert abs(dec["zeta"] - truth.zeta) <= max(0.05 * truth.zeta, 5 * dec["zeta_std"])
    assert 0 < ident["fd_std"] < 0.01 * truth.fd and 0 < ident["zeta_std"] < 0.05 * truth.zeta
    assert ident["clear"] is True and ident["warnings"] == []


@pytest.mark.parametrize("name", sorted(RIGS))
def test_identify_example_bag(name, tmp_path, capsys):
    (bag,) = [p for p in EXAMPLES if p.name == name]  # a missing example bag fails here
    out = tmp_path / "modes.yaml"
    assert main(["identify", str(bag), "--write", str(out), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    check(doc, RIGS[name])
    params = yaml.safe_load(out.read_text())[names.parameter_key(names.SHAPER_NODE)]["ros__parameters"]
    assert params["mode_frequencies"][0] == pytest.approx(doc["identification"]["fd"])
    assert params["damping_ratios"][0] == pytest.approx(doc["identification"]["zeta"])


def test_identify_free_oscillation_of_a_foreign_bag(tmp_path, capsys):
    bag = make_bag(tmp_path, events=False)
    assert main(["identify", str(bag), "--json", "-"]) == 0
    ident = json.loads(capsys.readouterr().out)["identification"]
    assert ident["fd"] == pytest.approx(FD, rel=0.01) and ident["zeta"] == pytest.approx(ZETA, rel=0.05)


def test_identify_refuses_a_record_without_oscillation(tmp_path, capsys):
    # a pendulum at rest: the gyro shows white noise only (0.1 deg/s per sample)
    bag = make_bag(tmp_path, events=False, amp=0.0, noise=math.radians(0.1))
    out = tmp_path / "modes.yaml"
    assert main(["identify", str(bag), "--write", str(out), "--json", "-"]) == 1
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["identification"]["clear"] is False and doc["written"] is None
    assert any(w.startswith("no clear oscillation") for w in doc["warnings"]), doc["warnings"]
    assert "not writing" in captured.err and "--force" in captured.err
    assert not out.exists()
    # --force writes the values anyway, and the exit code still says they are not trusted
    assert main(["identify", str(bag), "--write", str(out), "--force"]) == 1
    assert "no clear oscillation" in capsys.readouterr().err
    assert out.is_file()


def test_a_small_clear_swing_is_identified(tmp_path, capsys):
    # 0.5 deg swing in the same noise: still 5x clear
    bag = make_bag(tmp_path, events=False, amp=math.radians(0.5), noise=math.radians(0.1))
    assert main(["identify", str(bag), "--json", "-"]) == 0
    ident = json.loads(capsys.readouterr().out)["identification"]
    assert ident["clear"] is True
    assert ident["fd"] == pytest.approx(FD, rel=0.01) and ident["zeta"] == pytest.approx(ZETA, rel=0.05)


def test_free_swing_after_a_stopped_move(tmp_path, capsys):
    # a move stopped at shutdown (MoveEvent STOPPED) is a move that ended: its free swing is fitted
    bag = make_bag(tmp_path, move_id=2**40, end_event=5, tf=2.0, planned_tf=4.0, stop_time=1.5, seconds=8.0)
    assert main(["identify", str(bag), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["span"].startswith(f"free swing after move {2**40} (proposed, t_f 2.000 s)")
    ident = doc["identification"]
    assert ident["fd"] == pytest.approx(FD, rel=0.01) and ident["zeta"] == pytest.approx(ZETA, rel=0.05)


def test_identify_needs_bag_or_excite(capsys):
    assert main(["identify"]) == 2
    assert "give a BAG or --excite" in capsys.readouterr().err


def test_identify_bag_without_gyro(tmp_path, capsys):
    from zvshape_ros.bag.writer import BagRecorder
    with BagRecorder(tmp_path, "chatter", [("/chatter", "std_msgs/msg/String")]) as rec:
        rec.write_message("/chatter", 1, rec.types["std_msgs/msg/String"](data="hi"))
    assert main(["identify", str(rec.path)]) == 1
    assert f"topic {GYRO} not found" in capsys.readouterr().err


@pytest.mark.ros
@pytest.mark.timeout(280)
def test_identify_excite_table4(tmp_path, ros_domain, capsys):
    rc = main(["identify", "--excite", "--rig", "table4", "--bag-root", str(tmp_path),
               "--json", "-", "--write", str(tmp_path / "m.yaml")])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    check(json.loads(captured.out), "table4")
