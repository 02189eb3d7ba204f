#!/usr/bin/env python3
"""Benchmark of the CLI's start (issue 11 §4): import time on top of the interpreter.

For ``zvshape --help``, ``zvshape plan --help`` (the plan verb parsed, its design not
started) and a whole ``zvshape plan ...`` run, in fresh processes of the venv's Python:
(a) the wall time, median of N runs, minus that of ``python -c pass`` measured in the
same loop (the interpreter, site and the ROS wheels' bootstrap .pth), and (b) the sum of
``python -X importtime`` self times (each module's own import, all of them) minus that
of ``python -c pass``.  Aims (issue 11 §4): under 0.3 s of wall time for --help and
plan's start, and under 0.3 s of import time for the whole plan run (its wall time also
holds the design itself, which is not import).  The design imports numpy only
(zvshape_ros.shaping._numeric in place of scipy's brentq, fsolve, lfilter and expm).
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

from _smoke import size

PLAN = ["plan", "--method", "proposed", "--distance", "0.16", "--duration", "0.76",
        "--mode", "1.42", "0.15", "--freq-kind", "damped"]
CASES = {"zvshape --help": ["--help"], "zvshape plan --help": ["plan", "--help"],
         "zvshape plan ... (whole run)": PLAN}


def _env():
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)  # a fresh start, bootstrap included
    return env


def _cmd(args):
    return [sys.executable, "-c", "import sys; from zvshape_ros.cli import main; "
            f"sys.exit(main({args!r}))"] if args is not None else [sys.executable, "-c", "pass"]


def wall(args, env):
    t0 = time.perf_counter()
    subprocess.run(_cmd(args), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True)
    return time.perf_counter() - t0


def import_seconds(args, env):
    """Sum of -X importtime self times (s) of one start, and the modules imported."""
    cmd = _cmd(args)
    out = subprocess.run([cmd[0], "-X", "importtime"] + cmd[1:], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         check=True).stderr
    total, names = 0, set()
    for line in out.splitlines():
        if line.startswith("import time:") and "self [us]" not in line:
            self_us, _, name = line[len("import time:"):].split("|")
            total += int(self_us)
            names.add(name.strip())
    return total * 1e-6, names


def median_imports(args, env, runs=size(5, 1)):
    """Median over ``runs`` starts of ``import_seconds`` (one start is noisy on a shared
    machine), and the modules of the last."""
    seconds = []
    for _ in range(runs):
        s, names = import_seconds(args, env)
        seconds.append(s)
    return statistics.median(seconds), names


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=size(9, 1))
    args = parser.parse_args(argv)
    env = _env()
    rows = {name: [] for name in CASES}
    base = []
    for _ in range(args.repeat):       # interleaved: the load is the same for all
        base.append(wall(None, env))
        for name, a in CASES.items():
            rows[name].append(wall(a, env))
    b = statistics.median(base)
    ib, base_mods = median_imports(None, env)
    print(f"baseline python -c pass: {b * 1e3:.0f} ms wall (median of {args.repeat}), "
          f"{ib * 1e3:.0f} ms of imports (median of {size(5, 1)})")
    for name, a in CASES.items():
        w = statistics.median(rows[name])
        imp, mods = median_imports(a, env)
        heavy = sorted(m for m in mods - base_mods if m.split(".")[0] in ("numpy", "scipy", "rclpy",
                                                                        "matplotlib", "yaml"))
        tops = sorted({m.split(".")[0] for m in heavy})
        if "whole" in name:
            aim = "  [aim < 300 ms of imports: " + ("met" if imp - ib < 0.3 else "NOT met") + "]"
        else:
            aim = "  [aim < 300 ms wall: " + ("met" if w - b < 0.3 else "NOT met") + "]"
        print(f"{name:30s} +{(w - b) * 1e3:6.0f} ms wall, +{(imp - ib) * 1e3:6.0f} ms of imports "
              f"({len(mods - base_mods)} modules; heavy: {', '.join(tops) or 'none'}){aim}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
