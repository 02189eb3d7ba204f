"""The benchmarks still run: every script of ``make bench`` (bench/run_all.py) in its smoke
mode (``ZVSHAPE_BENCH_SMOKE=1``: the same code path with tiny sizes, bench/_smoke.py).

Each must exit 0 and print its figures (checked by a line only it prints). Nothing is timed
or compared: the figures of a smoke run mean nothing, and tests assert no timings. The
scripts that start nodes confine DDS themselves (``rosenv.apply_for_run``: loopback, a
domain id of their own); they get this session's confined environment besides.
"""

import importlib.util
import re
import subprocess
import sys

import pytest

from helpers import REPO
from zvshape_ros import rosenv

BENCH = REPO / "bench"


def _run_all():
    spec = importlib.util.spec_from_file_location("run_all", BENCH / "run_all.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


BENCHES = _run_all().BENCHES
#: a line of each script's figures, which only it prints
FIGURES = {
    "bench_cli.py": "zvshape plan ... (whole run)",
    "bench_filter.py": "baseline design_move (PlanMove-like",
    "bench_shaping.py": "full compare run:",
    "bench_rig.py": "identify_free_oscillation (4.5 s):",
    "bench_bags.py": "recorder write:",
    "bench_decode.py": "(c) load_run(fast=True)",
    "bench_analyze.py": "ratio analyze / plain:",
    "bench_player.py": "shaper PlanMove round trip",
    "bench_ticks.py": "main cause:",
    "bench_memory.py": "RSS by moves",
    "bench_soak.py": "fuzzed PlanMove through the service (",
    "bench_two_mode.py": "rig tick (PI carriage",
    "bench_controller.py": "controller, points",
    "bench_view.py": "viewer process over the move",
    "bench_two_hosts.py": "across the link / one host:",
    "bench_sim_clock.py": "SIGINT, 1 suite(s)",
    "bench_reader_death.py": "SHM + UDPv4 (default)    idle",
    "bench_many_clients.py": "processes, discovery server",
}
#: the ones that start ROS nodes
ROS = {"bench_player.py", "bench_ticks.py", "bench_memory.py", "bench_soak.py", "bench_view.py",
       "bench_two_hosts.py", "bench_sim_clock.py", "bench_reader_death.py",
       "bench_many_clients.py"}


#: what a benchmark prints when a part of it did not work (it reports and goes on)
TROUBLE = re.compile(r"did not succeed|not successful|\(no result|no trace written|failed: |"
                     r"move \d+ failed|failed moves [1-9]|Traceback")


def test_make_bench_runs_every_bench_script():
    scripts = {p.name for p in BENCH.glob("bench_*.py")}
    assert set(BENCHES) == scripts, f"not in run_all.BENCHES: {sorted(scripts - set(BENCHES))}"
    assert set(FIGURES) == scripts, "a bench script without its figure line here"


def _param(name):
    marks = [pytest.mark.slow] + ([pytest.mark.ros, pytest.mark.timeout(600)] if name in ROS else [])
    return pytest.param(name, marks=marks, id=name[:-3])


@pytest.mark.parametrize("name", [_param(n) for n in BENCHES])
def test_bench_script_runs_in_smoke_mode(name):
    env = rosenv.child_env()
    env["ZVSHAPE_BENCH_SMOKE"] = "1"
    env.pop("PYTHONPATH", None)          # as make bench runs it
    done = subprocess.run([sys.executable, str(BENCH / name)], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=540)
    out = done.stdout + done.stderr
    assert done.returncode == 0, f"{name} exited {done.returncode}:\n{out[-6000:]}"
    lines = [ln for ln in done.stdout.splitlines() if FIGURES[name] in ln]
    assert lines, f"{name} did not print its figures ({FIGURES[name]!r}):\n{out[-6000:]}"
    assert any(c.isdigit() for c in "".join(lines)), lines
    trouble = [ln for ln in out.splitlines() if TROUBLE.search(ln)]
    assert not trouble, f"{name}: " + "\n".join(trouble)
