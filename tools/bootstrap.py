#!/usr/bin/env python3
"""Set up the project's ROS 2 Jazzy environment in ``.venv`` (stdlib only).

Run by ``make test`` / ``make demo`` / ``make bench`` before anything else; a new user
never calls it by hand. Each step is skipped when its inputs have not changed since it
last succeeded (a stamp file with a hash of the inputs), so a second run takes seconds.

Steps:

1. tools     -- CPython 3.11 (the ros-jazzy wheels are cp311), cmake, a C and C++ compiler.
2. venv      -- create ``.venv``; a venv whose interpreter no longer runs is rebuilt.
3. deps      -- ``pip install -r requirements.txt -c constraints.txt`` (pinned, colcon too).
4. verify    -- the pinned packages import; a half-built venv is detected and rebuilt.
5. cmake-fix -- rewrite the wheel builder's include paths in the CMake exports
                (see shared/notes/ros-jazzy-from-pypi.md).
6. build     -- colcon builds zvshape_interfaces and zvshape_ros (the packages whose
                sources changed) into the venv prefix, as on a ROS install: the
                node executables in lib/zvshape_ros, the CLI in bin/, the ament index
                markers, share/zvshape_ros/{package.xml,config,launch}.
"""

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = Path(os.environ.get("ZVSHAPE_VENV", ROOT / ".venv"))
STAMPS = VENV / ".zvshape-stamps"
BUILD = ROOT / "build" / "colcon"
PY = VENV / "bin" / "python"
#: colcon package -> what its build depends on (relative to ROOT)
PACKAGES = {
    "zvshape_interfaces": ("zvshape_interfaces",),
    "zvshape_ros": ("setup.py", "setup.cfg", "package.xml", "resource", "zvshape_ros", "config",
                    "launch"),
}
IMPORT_CHECK = ("import rclpy, rclpy.action, numpy, scipy, matplotlib, yaml, rosbags, mcap, "
                "mcap_ros2, catkin_pkg, colcon_core, pytest, sensor_msgs.msg, trajectory_msgs.msg, "
                "foxglove, websockets")
NETWORK_HINTS = ("Failed to establish a new connection", "Temporary failure in name resolution",
                 "Network is unreachable", "Could not fetch URL", "ConnectionError",
                 "No matching distribution found", "Read timed out")


class StepFailed(Exception):
    def __init__(self, step, what, todo):
        super().__init__(f"setup step '{step}' failed: {what}\n  what to do: {todo}")


def say(msg):
    print(f"[setup] {msg}", flush=True)


def digest(*paths, extra=""):
    """Hash of the contents of the given files and folders (recursively)."""
    h = hashlib.sha256(extra.encode())
    for base in paths:
        base = Path(base)
        files = sorted(p for p in base.rglob("*") if p.is_file()) if base.is_dir() else [base]
        for p in files:
            if "__pycache__" in p.parts or p.suffix == ".pyc":
                continue
            h.update(str(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def done(step, key):
    stamp = STAMPS / step
    return stamp.is_file() and stamp.read_text() == key


def mark(step, key):
    STAMPS.mkdir(parents=True, exist_ok=True)
    (STAMPS / step).write_text(key)


def run(step, cmd, todo, env=None, log_name=None, capture=True):
    """Run a command; on failure raise StepFailed with the tail of its output."""
    log = ROOT / "build" / f"setup-{log_name or step}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as fh:
        proc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        text = log.read_text(errors="replace")
        tail = "\n".join("    " + line for line in text.splitlines()[-15:])
        raise StepFailed(step, f"`{' '.join(map(str, cmd))}` exited {proc.returncode} "
                         f"(full log: {log})\n{tail}", todo(text) if callable(todo) else todo)
    return log


def clean_env():
    """Environment for child tools: no leftovers of another bootstrapped ROS venv."""
    env = dict(os.environ)
    for var in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "PYTHONPATH", "PYTHONHOME"):
        env.pop(var, None)
    env["VIRTUAL_ENV"] = str(VENV)
    env["PATH"] = f"{VENV / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def step_tools():
    if sys.version_info[:2] != (3, 11):
        raise StepFailed("tools", f"this is Python {sys.version.split()[0]}; the ros-jazzy "
                         "wheels exist for CPython 3.11 only",
                         "install python3.11 and run `make PYTHON=python3.11 test`")
    missing = []
    if not shutil.which("cmake"):
        missing.append("cmake (>= 3.8)")
    if not (shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")):
        missing.append("a C compiler (cc/gcc)")
    if not (shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")):
        missing.append("a C++ compiler (c++/g++)")
    if not (shutil.which("make") or shutil.which("ninja")):
        missing.append("make or ninja")
    if missing:
        raise StepFailed("tools", "missing " + ", ".join(missing),
                         "install them, e.g. `apt-get install cmake build-essential`, "
                         "then run the command again")


def venv_python_works():
    if not PY.exists():
        return False
    try:
        out = subprocess.run([str(PY), "-c", "import sys; print(sys.version_info[:2])"],
                             env=clean_env(), capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0 and out.stdout.strip() == "(3, 11)"


def rebuild_venv(reason):
    say(f"{reason}: rebuilding {VENV}")
    shutil.rmtree(VENV, ignore_errors=True)
    shutil.rmtree(BUILD, ignore_errors=True)


def step_venv():
    if VENV.exists() and not venv_python_works():
        rebuild_venv("the existing .venv has no working Python 3.11")
    if not VENV.exists():
        say(f"creating {VENV}")
        shutil.rmtree(BUILD, ignore_errors=True)  # its CMake caches belong to the old venv
        run("venv", [sys.executable, "-m", "venv", str(VENV)],
            "check that the Python venv module is installed (Debian: python3-venv)")


def pip_todo(text):
    if any(hint in text for hint in NETWORK_HINTS):
        return ("pip could not reach the package index it is configured for; check the "
                "network, a proxy (HTTPS_PROXY) or PIP_INDEX_URL, then run the command again")
    return "read the log above; if a pin is wrong, fix constraints.txt (see `make lock`)"


def step_deps():
    key = digest(ROOT / "requirements.txt", ROOT / "constraints.txt")
    if done("deps", key):
        return key
    say("installing pinned dependencies (first run: about a minute)")
    run("deps", [str(PY), "-m", "pip", "install", "--retries", "2", "--timeout", "30",
                 "-r", "requirements.txt", "-c", "constraints.txt"], pip_todo, env=clean_env())
    mark("deps", key)
    return key


def imports_ok():
    out = subprocess.run([str(PY), "-c", IMPORT_CHECK], env=clean_env(),
                         capture_output=True, text=True, timeout=120)
    return out.returncode == 0, (out.stderr.strip().splitlines() or [""])[-1]


def step_verify():
    ok, why = imports_ok()
    if ok:
        return
    rebuild_venv(f"the .venv is half-built or broken ({why})")
    step_venv()
    step_deps()
    ok, why = imports_ok()
    if not ok:
        raise StepFailed("verify", f"a fresh .venv still cannot import its pinned packages: {why}",
                         "report this with build/setup-deps.log")


def step_cmake_fix(deps_key):
    if done("cmake-fix", deps_key):
        return
    say("rewriting the wheel builder's include paths in the CMake exports")
    script = (
        "import numpy, pathlib, sys, sysconfig\n"
        "new = {'/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include':"
        " numpy.get_include(), '/opt/python/cp311-cp311/include/python3.11':"
        " sysconfig.get_paths()['include']}\n"
        "n = 0\n"
        "for p in (pathlib.Path(sys.prefix) / 'share').rglob('*.cmake'):\n"
        "    t = p.read_text(errors='replace')\n"
        "    if any(k in t for k in new):\n"
        "        for k, v in new.items():\n"
        "            t = t.replace(k, v)\n"
        "        p.write_text(t)\n"
        "        n += 1\n"
        "print(n, 'files rewritten')\n")
    run("cmake-fix", [str(PY), "-c", script], "report this with the log", env=clean_env())
    mark("cmake-fix", deps_key)


def drop_pip_install():
    """A venv set up by an earlier bootstrap has zvshape_ros from pip and its executables
    linked from lib/zvshape_ros to bin/: remove both, so that colcon's install (which would
    write through the links) is the only one."""
    if not any(VENV.glob("lib/python3.*/site-packages/zvshape_ros-*.dist-info")):
        return
    run("build", [str(PY), "-m", "pip", "uninstall", "-y", "zvshape_ros"], "read the log",
        env=clean_env(), log_name="build-uninstall")
    for link in (VENV / "lib" / "zvshape_ros").glob("*"):
        if link.is_symlink():
            link.unlink()


def step_build(deps_key):
    keys = {pkg: digest(*(ROOT / p for p in inputs), extra=deps_key)
            for pkg, inputs in PACKAGES.items()}
    stale = [pkg for pkg, key in keys.items() if not done(pkg, key)]
    if not stale:
        return
    say(f"building {' and '.join(stale)} with colcon (first run: about a minute)")
    if "zvshape_ros" in stale:
        drop_pip_install()
        # setup.py installs the CLI in bin/ and only the nodes in lib/zvshape_ros; an
        # earlier set-up put the CLI among the nodes and linked it from bin/ (a link the
        # install would write through): remove both
        for old in (VENV / "bin" / "zvshape", VENV / "lib" / "zvshape_ros" / "zvshape"):
            if old.is_symlink() or old.is_file():
                old.unlink()
    env = clean_env()
    env["AMENT_PREFIX_PATH"] = env["CMAKE_PREFIX_PATH"] = str(VENV)
    # all cores, no load limit (colcon's default adds -l<cores>, which on a busy machine
    # builds one file at a time)
    env["MAKEFLAGS"] = f"-j{os.cpu_count() or 2}"
    # colcon does not look for packages inside a package folder: both base paths
    run("build", [str(VENV / "bin" / "colcon"), "--log-base", str(BUILD / "log"), "build",
                  "--base-paths", "zvshape_interfaces", ".", "--packages-select", *stale,
                  "--build-base", str(BUILD), "--install-base", str(VENV), "--merge-install",
                  "--cmake-args", f"-DPython3_EXECUTABLE={PY}", "-DBUILD_TESTING=OFF"],
        "read the log; a stale build folder can be removed with `rm -rf build`", env=env)
    for pkg in stale:
        mark(pkg, keys[pkg])


def main():
    try:
        step_tools()
        step_venv()
        deps_key = step_deps()
        step_verify()
        step_cmake_fix(deps_key)
        step_build(deps_key)
    except StepFailed as err:
        print(f"\n[setup] ERROR: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
