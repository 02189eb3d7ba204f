#!/usr/bin/env python3
"""`make soak`: the node tests and the fuzz tests beside two busy-loop processes.

The CI machine is often busy; a test that fails only under load has found a defect. This
starts two processes that spin on the cores for the whole run, sets ZVSHAPE_SOAK=1 (the
long versions: 10,000 fuzzed PlanMove requests, 200 clients at once) and runs the tests
marked ``ros`` or ``fuzz``. Extra arguments go to pytest. The exit code is pytest's.

``--beside`` (``make soak-beside``) is the shared-machine tier: instead of the busy loops,
a second ``make test`` runs at the same time in a fresh clone of the committed HEAD (its
own venv, its own ROS domains), as when two CI jobs share a machine. Both must pass; the
exit code is the first non-zero one.
"""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def beside(argv):
    """This clone's whole ``make test`` and a second one in a fresh clone, at once."""
    other = Path(tempfile.mkdtemp(prefix="zvshape-soak-beside-"))
    try:
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(other / "repo")], check=True)
        log = open(other / "make-test.log", "w")
        env = {k: v for k, v in os.environ.items()
               if k not in ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "PYTHONPATH", "VIRTUAL_ENV")}
        second = subprocess.Popen(["make", "test"], cwd=other / "repo", env=env, stdout=log,
                                  stderr=subprocess.STDOUT)
        print(f"[soak] a second make test beside this one (pid {second.pid}, log "
              f"{other / 'make-test.log'})", flush=True)
        cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *argv]
        first = subprocess.call(cmd, cwd=ROOT)
        code = second.wait()
        log.close()
        tail = (other / "make-test.log").read_text(errors="replace").splitlines()[-15:]
        print("[soak] the second make test ended with", code, *tail, sep="\n", flush=True)
        return first or code
    finally:
        shutil.rmtree(other, ignore_errors=True)


def main(argv):
    if argv[:1] == ["--beside"]:
        return beside(argv[1:])
    loops = [subprocess.Popen([sys.executable, "-S", "-c", "while True: pass"])
             for _ in range(2)]
    try:
        env = dict(os.environ, ZVSHAPE_SOAK="1")
        cmd = [sys.executable, "-m", "pytest", "-m", "ros or fuzz", "-p", "no:cacheprovider",
               *argv]
        print(f"[soak] 2 busy loops (pids {', '.join(str(p.pid) for p in loops)}); "
              f"{' '.join(cmd[2:])}", flush=True)
        return subprocess.call(cmd, env=env)
    finally:
        for p in loops:
            p.kill()
            p.wait()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
