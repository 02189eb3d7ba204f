"""The compare and plan verbs, driven through their own argparse wiring."""

import argparse
import json

import numpy as np
import pytest

from zvshape_ros.cli import compare, plan


def _args(module, argv):
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


@pytest.mark.timeout(300)
def test_compare_writes_tables_plots_json(tmp_path, capsys):
    out, js = tmp_path / "figs", tmp_path / "cells.json"
    assert compare.run(_args(compare, ["--out", str(out), "--json", str(js)])) == 0
    text = capsys.readouterr().out
    assert "Table 1" in text and "rel diff" in text
    assert (out / "fig10_xmax_vs_ta.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "fig12_xmax_vs_duration.png").stat().st_size > 1000
    data = json.loads(js.read_text())
    assert data["schema_version"] == 1
    keys = {"zeta", "use", "unshaped", "method", "metric", "value", "paper", "rel_diff"}
    assert all(set(r) == keys for r in data["records"])
    assert len(data["records"]) == 72 + 144 + 18
    cell = [r for r in data["records"] if (r["zeta"], r["use"], r["unshaped"], r["method"], r["metric"])
            == (0.2, "velocity", "versine", "proposed", "xmax_table1")][0]
    assert cell["paper"] == 0.17 and abs(cell["rel_diff"]) < 0.05


def test_plan_json_roundtrip(tmp_path, capsys):
    js = tmp_path / "move.json"
    argv = ["--method", "proposed", "--distance", "0.16", "--duration", "0.76", "--mode", "1.42", "0.15",
            "--freq-kind", "damped", "--json", str(js)]
    assert plan.run(_args(plan, argv)) == 0
    assert "acceleration_sign_changes" in capsys.readouterr().out
    d = json.loads(js.read_text())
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
