"""The CLI's start (issue 11 §4) and the shape verb (issue 11 §1).

``zvshape --help`` must list every verb without importing any verb module, and neither it
nor ``zvshape plan --help`` may import rclpy (sys.modules of a fresh interpreter is
checked; the start's time is measured in bench/bench_cli.py, not asserted here).
"""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from zvshape_ros.cli import VERBS, main
from zvshape_ros.cli.shape import read

CHECK = ("import sys; from zvshape_ros.cli import main\n"
         "try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
         "print(' '.join(sorted(sys.modules)), file=sys.stderr)")


def _modules_after(argv):
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    out = subprocess.run([sys.executable, "-c", CHECK.format(argv=argv)], env=env,
                         capture_output=True, text=True, timeout=120, check=True)
    return out.stdout, set(out.stderr.strip().splitlines()[-1].split())


def test_help_lists_every_verb_and_imports_no_verb_module():
    text, mods = _modules_after(["--help"])
    assert all(verb in text for verb in VERBS)
    heavy = {m for m in mods if m.split(".")[0] in ("numpy", "scipy", "rclpy", "matplotlib", "yaml")}
    assert not heavy, sorted(heavy)[:10]
    assert not {m for m in mods if m.startswith("zvshape_ros.cli.") and m != "zvshape_ros.cli"}


def test_plan_start_imports_plan_only_and_no_rclpy():
    text, mods = _modules_after(["plan", "--help"])
    assert "--method" in text
    assert "rclpy" not in mods and "matplotlib" not in mods
    verbs = {m for m in mods if m.startswith("zvshape_ros.cli.")}
    assert verbs == {"zvshape_ros.cli.plan"}, verbs


def test_network_option_before_the_verb_still_finds_it(capsys):
    with pytest.raises(SystemExit):
        main(["--network", "loopback", "plan", "--help"])
    assert "--unshaped" in capsys.readouterr().out


TRAJ = {"joint_names": ["carriage", "hoist"],
        "points": [{"time_from_start": 0.0, "positions": [0.0, 0.1]},
                   {"time_from_start": {"sec": 1, "nanosec": 500000000},
                    "positions": [0.2, 0.15], "velocities": [0.0, 0.0]},
                   {"time_from_start": 2.5, "positions": [0.3, 0.0]}]}


@pytest.mark.parametrize("ext", ["yaml", "json"])
def test_shape_writes_the_trajectory_and_a_plot(tmp_path, capsys, ext):
    src = tmp_path / f"in.{ext}"
    src.write_text(yaml.safe_dump(TRAJ) if ext == "yaml" else json.dumps(TRAJ))
    assert main(["shape", str(src), "--mode", "1.42", "0.15", "--rate", "500"]) == 0
    assert "0.7042 s added" in capsys.readouterr().out
    doc = json.loads((tmp_path / "in_shaped.json").read_text())
    t = np.array([p["time_from_start"] for p in doc["points"]])
    pos = np.array([p["positions"] for p in doc["points"]])
    assert doc["joint_names"] == TRAJ["joint_names"] and doc["method"] == "proposed"
    assert doc["added_duration"] == pytest.approx(1 / 1.42, rel=1e-12)
    assert t[-1] == pytest.approx(np.ceil((2.5 + 1 / 1.42) * 500) / 500, abs=1e-12)
    assert np.allclose(np.diff(t), 1 / 500, atol=1e-12)
    assert pos[-1].tolist() == [0.3, 0.0] and pos[0].tolist() == [0.0, 0.1]
    assert (tmp_path / "in_shaped.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    names, points, _ = read(str(tmp_path / "in_shaped.json"))  # its output reads back
    assert names == TRAJ["joint_names"] and len(points) == len(t)


@pytest.mark.parametrize("change,match", [
    (lambda d: d["points"].reverse(), r"points\[1\]\.time_from_start .* strictly increasing"),
    (lambda d: d["points"][1]["positions"].pop(), r"points\[1\]\.positions .* one per joint"),
    (lambda d: d["points"][2].update(positions=[0.3, float("nan")]),
     r"points\[2\]\.positions\[1\] = nan: must be finite"),
    (lambda d: d["points"][2].update(positions=[5.0, 0.0]), "stroke"),
])
def test_shape_refuses_with_the_field(tmp_path, capsys, change, match):
    doc = json.loads(json.dumps(TRAJ))
    change(doc)
    src = tmp_path / "bad.yaml"
    src.write_text(yaml.safe_dump(doc))
    assert main(["shape", str(src)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("zvshape shape: error: ") and len(err.strip().splitlines()) == 1
    assert re.search(match, err), err
    assert not (tmp_path / "bad_shaped.json").exists()


def test_shape_refuses_unknown_joints(tmp_path, capsys):
    src = tmp_path / "in.json"
    src.write_text(json.dumps(TRAJ))
    assert main(["shape", str(src), "--joints", "carriage"]) == 2
    assert "joint_names[1] = 'hoist'" in capsys.readouterr().err
