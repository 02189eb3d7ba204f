"""The compare and plan verbs, driven through their own argparse wiring."""

import argparse
import json
import re

import numpy as np
import pytest

from zvshape_ros.cli import compare, plan
from zvshape_ros.cli.shaper_defaults import limits as shaper_limits
from zvshape_ros.cli.shaper_defaults import request_defaults
from zvshape_ros.shaping import paper


def _args(module, argv):
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


@pytest.mark.timeout(300)
@pytest.mark.slow  # paper_cells: the duration scans, about 5 s, which no other fast test needs
def test_compare_writes_tables_plots_json(tmp_path, capsys, monkeypatch, paper_cells):
    # the verb's tables, plots and JSON of the session's cells (paper.reproduce runs once
    # per test run; test_paper_tables checks the cells themselves)
    asked = []
    monkeypatch.setattr(paper, "reproduce", lambda scan: asked.append(scan) or paper_cells)
    out, js = tmp_path / "figs", tmp_path / "cells.json"
    assert compare.run(_args(compare, ["--out", str(out), "--json", str(js)])) == 0
    assert asked == [True]
    text = capsys.readouterr().out
    assert "Table 1" in text and "rel diff" in text
    assert (out / "fig10_xmax_vs_ta.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "fig12_xmax_vs_duration.png").stat().st_size > 1000
    data = json.loads(js.read_text(), parse_constant=_no_constant)  # strict JSON
    assert data["schema_version"] == 2
    keys = {"zeta", "use", "unshaped", "method", "metric", "value", "paper", "rel_diff",
            "known_difference", "known_tolerance", "known_reason"}
    assert all(set(r) == keys for r in data["records"])
    assert len(data["records"]) == 72 + 144 + 18
    cell = [r for r in data["records"] if (r["zeta"], r["use"], r["unshaped"], r["method"], r["metric"])
            == (0.2, "velocity", "versine", "proposed", "xmax_table1")][0]
    assert cell["paper"] == 0.17 and abs(cell["rel_diff"]) < 0.05
    assert cell["known_difference"] is False and cell["known_reason"] is None
    # every cell the project lists as a known difference is flagged, with its reason
    flagged = {(r["zeta"], r["use"], r["unshaped"], r["method"], r["metric"]): r
               for r in data["records"] if r["known_difference"]}
    assert set(flagged) == set(paper.KNOWN_DIFFERENCES)
    for key, (wide, reason) in paper.KNOWN_DIFFERENCES.items():
        assert flagged[key]["known_reason"] == reason and flagged[key]["known_tolerance"] == wide
    assert "(known, see paper.KNOWN_DIFFERENCES)" in text


def _no_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def test_plan_json_roundtrip(tmp_path, capsys):
    js = tmp_path / "move.json"
    argv = ["--method", "proposed", "--distance", "0.16", "--duration", "0.76", "--mode", "1.42", "0.15",
            "--freq-kind", "damped", "--json", str(js)]
    assert plan.run(_args(plan, argv)) == 0
    assert "acceleration_sign_changes" in capsys.readouterr().out
    d = json.loads(js.read_text(), parse_constant=_no_constant)
    t, pos = np.array(d["t"]), np.array(d["position"])
    assert t[-1] == pytest.approx(0.76) and pos[-1] == pytest.approx(0.16)
    assert d["modes"][0]["f0"] == pytest.approx(1.42 / np.sqrt(1 - 0.15 ** 2))
    assert d["metrics"]["residual"] < 1e-12


def test_plan_error_exit_code(capsys):
    argv = ["--method", "zv", "--duration", "0.2", "--mode", "1.0", "0.0"]
    assert plan.run(_args(plan, argv)) == 2
    assert "duration = 0.2: must be >= 0.5" in capsys.readouterr().err


def test_plan_rejects_nonpositive_rate():
    with pytest.raises(SystemExit):
        _args(plan, ["--mode", "1", "0", "--rate", "0"])


@pytest.mark.parametrize("distance, match", [
    ("0", r"^zvshape plan: error: distance = 0.0: must be non-zero and within \+-1e\+06 m "),
    ("1e308", r"^zvshape plan: error: distance = 1e\+308: must be non-zero and within \+-1e\+06 m "),
])
def test_plan_refuses_no_move_and_overflow(tmp_path, capsys, distance, match):
    # both exited 0 with an empty or NaN trajectory and NaN/-Infinity in the JSON
    js = tmp_path / "move.json"
    argv = ["--distance", distance, "--duration", "2", "--mode", "1", "0.1", "--json", str(js)]
    assert plan.run(_args(plan, argv)) == 2
    err = capsys.readouterr().err
    assert re.search(match, err) and err.count("\n") == 1  # one line
    assert not js.exists()


def test_plan_json_is_strict_with_null_for_non_finite():
    assert plan.strict({"a": [1.0, float("nan")], "b": {"c": float("-inf")}, "d": 2}) == \
        {"a": [1.0, None], "b": {"c": None}, "d": 2}


def test_plan_rejects_infinite_options():
    with pytest.raises(SystemExit):
        _args(plan, ["--mode", "1", "0", "--duration", "inf"])


def test_plan_without_mode_designs_for_the_shapers_mode(tmp_path, capsys):
    # --mode was required: `zvshape plan` failed where the shaper uses its own mode
    js = tmp_path / "move.json"
    assert plan.run(_args(plan, ["--distance", "0.16", "--duration", "2", "--json", str(js)])) == 0
    d = json.loads(js.read_text())
    mode = request_defaults().modes[0]
    assert len(d["modes"]) == 1 and d["modes"][0]["f0"] == pytest.approx(mode.f0, rel=1e-12)
    assert round(mode.fd, 12) == 1.42 and mode.zeta == 0.15
    assert (d["method"], d["unshaped"], d["use"], d["rate"]) == ("proposed", "versine", "velocity",
                                                                  1000.0)


def test_plan_holds_the_shapers_limits(capsys):
    # a ZV trapezium move needing 22 m/s^2 was accepted, where the shaper allows 20
    argv = ["--method", "zv", "--unshaped", "trapezium", "--distance", "0.3", "--duration", "0.6"]
    assert plan.run(_args(plan, argv)) == 2
    err = capsys.readouterr().err
    assert re.search(r"^zvshape plan: error: duration = 0.6: must be long enough for "
                     r"max_acceleration 20 m/s\^2 \(peak acceleration 22.\d+ m/s\^2", err)
    assert plan.run(_args(plan, argv + ["--max-acceleration", "25"])) == 0
    assert plan.run(_args(plan, ["--distance", "0.7", "--duration", "3"])) == 2
    assert "must be a move that stays inside the stroke [-0.05, 0.6] m" in capsys.readouterr().err


def test_plan_and_the_shaper_share_one_set_of_limits():
    from zvshape_ros import names
    from zvshape_ros.nodes.parameters import defaults

    table = defaults(names.SHAPER_NODE)
    lim = shaper_limits()
    for key in ("stroke_min", "stroke_max", "max_velocity", "max_acceleration", "max_duration",
                "max_sample_rate", "max_samples", "max_modes"):
        assert getattr(lim, key) == table[key], key
