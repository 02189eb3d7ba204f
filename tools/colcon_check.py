#!/usr/bin/env python3
"""`make colcon-check`: colcon build + colcon test of both packages in a scratch workspace.

What a ROS maintainer would run (issue 11 §4b): a throwaway venv gets the pinned
dependencies, colcon from PyPI included (the set-up's own steps, tools/bootstrap.py, with
pip's cache: no network beyond the package index); the two packages are copied into
``<scratch>/ws/src`` side by side; ``colcon build`` builds them into ``ws/install`` (an
isolated install, not the venv), ``colcon test`` runs the interfaces' (none) and the
Python package's tests through colcon's pytest step, and ``colcon test-result`` says
whether any failed.  The tests run are those of ``make test-fast`` (``-m "not ros and not
slow"``; the node tests start the executables of the project's own venv, not of this
install) unless --pytest-args says otherwise.  Exit status 0 when all passed.

Usage: python3 tools/colcon_check.py [--scratch DIR] [--keep] [--pytest-args ARGS]
"""

import argparse
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Not copied into the workspace: build products, venvs, recorded runs, VCS data.
SKIP = {".git", ".venv", "build", "install", "log", "__pycache__", ".pytest_cache", "runs",
        "demo", "zvshape_interfaces"}


def _bootstrap(venv, logs):
    """tools/bootstrap.py as a module, pointed at ``venv``, its logs in ``logs``."""
    spec = importlib.util.spec_from_file_location("zvshape_bootstrap", ROOT / "tools" / "bootstrap.py")
    b = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(b)
    # (BUILD: what step_venv clears when it makes a venv; nothing of ours is there)
    b.VENV, b.STAMPS, b.PY = venv, venv / ".zvshape-stamps", venv / "bin" / "python"
    b.BUILD = logs.parent / "bootstrap-build"

    def run(step, cmd, todo, env=None, log_name=None, capture=True):
        logs.mkdir(parents=True, exist_ok=True)
        log = logs / f"setup-{log_name or step}.log"
        with open(log, "w") as fh:
            proc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT)
        if proc.returncode:
            tail = "\n".join(log.read_text(errors="replace").splitlines()[-15:])
            raise b.StepFailed(step, f"exit {proc.returncode} (log {log})\n{tail}",
                               todo(log.read_text()) if callable(todo) else todo)
        return log

    b.run = run
    return b


def _copy(src, dst):
    shutil.copytree(src, dst, ignore=lambda d, names: [n for n in names if n in SKIP
                                                       or n.endswith(".pyc")])


def _step(what, cmd, cwd, env):
    print(f"[colcon-check] {what}: {' '.join(map(str, cmd))}", flush=True)
    t0 = time.monotonic()
    code = subprocess.call(cmd, cwd=cwd, env=env)
    print(f"[colcon-check] {what}: exit {code} after {time.monotonic() - t0:.0f} s", flush=True)
    return code


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scratch", default=None, help="folder to work in (default: a temp one)")
    parser.add_argument("--keep", action="store_true", help="keep the scratch folder")
    parser.add_argument("--pytest-args", default="-m 'not ros and not slow' -p no:cacheprovider",
                        help="what colcon test passes to pytest")
    args = parser.parse_args(argv)
    scratch = Path(args.scratch or tempfile.mkdtemp(prefix="zvshape-colcon-"))
    scratch.mkdir(parents=True, exist_ok=True)
    venv, logs, ws = scratch / "venv", scratch / "logs", scratch / "ws"
    logs.mkdir(exist_ok=True)
    for var in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH", "PYTHONPATH"):
        os.environ.pop(var, None)  # nothing of the venv that started us
    try:
        b = _bootstrap(venv, logs)
        try:
            print(f"[colcon-check] a throwaway venv in {venv} (pinned; colcon from PyPI)", flush=True)
            b.step_tools()
            b.step_venv()
            b.step_cmake_fix(b.step_deps())
        except b.StepFailed as err:
            print(f"[colcon-check] ERROR: {err}", file=sys.stderr)
            return 1
        shutil.rmtree(ws, ignore_errors=True)
        _copy(ROOT / "zvshape_interfaces", ws / "src" / "zvshape_interfaces")
        _copy(ROOT, ws / "src" / "zvshape_ros")
        env = b.clean_env()
        env["AMENT_PREFIX_PATH"] = env["CMAKE_PREFIX_PATH"] = str(venv)
        env["MAKEFLAGS"] = f"-j{os.cpu_count() or 2}"
        colcon = str(venv / "bin" / "colcon")
        steps = [("build", [colcon, "build", "--cmake-args", f"-DPython3_EXECUTABLE={b.PY}"]),
                 ("test", [colcon, "test", "--pytest-args", *_split(args.pytest_args)]),
                 ("test-result", [colcon, "test-result", "--verbose"])]
        for what, cmd in steps:
            if _step(what, cmd, ws, env):
                print(f"[colcon-check] FAILED at colcon {what} (logs: {ws / 'log'})", file=sys.stderr)
                return 1
        print("[colcon-check] both packages built and tested with colcon: OK")
        return 0
    finally:
        if not args.keep and not args.scratch:
            shutil.rmtree(scratch, ignore_errors=True)


def _split(text):
    import shlex

    return shlex.split(text)


if __name__ == "__main__":
    sys.exit(main())
