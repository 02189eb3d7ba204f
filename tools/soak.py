#!/usr/bin/env python3
"""`make soak`: the node tests and the fuzz tests beside two busy-loop processes.

The CI machine is often busy; a test that fails only under load has found a defect. This
starts two processes that spin on the cores for the whole run, sets ZVSHAPE_SOAK=1 (the
long versions: 10,000 fuzzed PlanMove requests, 200 clients at once) and runs the tests
marked ``ros`` or ``fuzz``. Extra arguments go to pytest. The exit code is pytest's.
"""

import os
import subprocess
import sys


def main(argv):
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
