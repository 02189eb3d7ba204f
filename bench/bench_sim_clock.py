"""Simulated suites on their rigs' clocks: 1, 2 and 3 at once, and idle beside busy loops.

Per configuration: the real-time factor of the lockstep suite during a move (simulated
seconds on its /clock per wall second), the wall time of the move (goal to answer), the
residual (which must equal the idle run's to the last bit), setpoints missing, and the
time from SIGINT mid-move to the goal's answer and to every process gone. Figures only:
nothing is asserted (tests never assert timings).

    python bench/bench_sim_clock.py [--suites 1 2 3] [--busy 16]
"""

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _smoke import SMOKE
from _suite import wait_ready


def _one(ns, root, out, move=0.76, sigint_at=None):
    """One suite in namespace ``ns``: a move from rest; with ``sigint_at`` [s of move
    progress], SIGINT to every node once the move got there."""
    from rosgraph_msgs.msg import Clock

    from zvshape_ros import names
    from zvshape_ros.nodes import qos
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters, stop_processes

    suite = Suite(run_parameters("measured", "lockstep", root / "bags"), namespace=ns,
                  log_dir=root / f"logs_{ns}")
    suite.start()
    rec = {}
    try:
        with MoveClient(f"bench_{ns}", namespace=ns) as client:
            clock = []
            client.node.create_subscription(
                Clock, names.resolve(names.SUITE_CLOCK_TOPIC, ns),
                lambda m: clock.append((time.monotonic(), m.clock.sec + m.clock.nanosec * 1e-9)),
                qos.CLOCK_QOS)
            why = wait_ready(client, 180.0)
            if why:
                out[ns] = {"error": why}
                return
            fired = threading.Event()

            def progress(fb):
                if sigint_at is not None and fb.elapsed >= sigint_at and not fired.is_set():
                    fired.set()
                    rec["sigint"] = time.monotonic()
                    for proc in suite.procs.values():
                        os.killpg(proc.pid, signal.SIGINT)
            t0 = time.monotonic()
            n0 = len(clock)
            try:
                result = client.execute(distance=0.16, duration=move, method="proposed",
                                        settle_time=1.5, timeout=900.0, progress=progress)
            except Exception as err:  # noqa: BLE001 - a benchmark reports, it goes on
                out[ns] = {"error": str(err)}
                return
            t1 = time.monotonic()
            rec.update(wall=t1 - t0, result=result)
            seen = [c for c in clock[n0:] if t0 <= c[0] <= t1]
            if len(seen) > 1:
                rec["rtf"] = (seen[-1][1] - seen[0][1]) / (seen[-1][0] - seen[0][0])
            if sigint_at is not None:
                rec["answered"] = t1 - rec["sigint"]
                deadline = time.monotonic() + 30
                while any(p.poll() is None for p in suite.procs.values()) \
                        and time.monotonic() < deadline:
                    time.sleep(0.01)
                rec["exited"] = time.monotonic() - rec["sigint"]
        out[ns] = rec
    finally:
        stop_processes(list(suite.procs.values()), 10.0)


def _run(count, root, sigint_at=None):
    out = {}
    threads = [threading.Thread(target=_one, args=(f"sim_{count}_{k}", root, out),
                                kwargs={"sigint_at": sigint_at, "move": 3.0 if sigint_at else 0.76})
               for k in range(count)]
    t0 = time.monotonic()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return out, time.monotonic() - t0


def _row(label, out, total, reference=None):
    for ns, rec in sorted(out.items()):
        if "error" in rec:
            print(f"  {label:<22} {ns:<12} failed: {rec['error']}")
            continue
        res = rec["result"]
        same = "" if reference is None else \
            (" same bits" if res.residual_amplitude == reference else " DIFFERENT")
        shut = (f", SIGINT->answer {rec['answered']:.2f} s, ->gone {rec['exited']:.2f} s"
                if "exited" in rec else "")
        print(f"  {label:<22} {ns:<12} RTF {rec.get('rtf', float('nan')):.2f}, move "
              f"{rec['wall']:.1f} s wall, residual {res.residual_amplitude!r}{same}, "
              f"missing {res.setpoint_stats.missing}, success {res.success}{shut}")
    print(f"  {label:<22} wall time of the configuration: {total:.1f} s")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suites", type=int, nargs="+", default=[1] if SMOKE else [1, 2, 3])
    parser.add_argument("--busy", type=int, default=1 if SMOKE else 16)
    args = parser.parse_args()
    from zvshape_ros import rosenv

    _, domain = rosenv.apply_for_run()
    root = Path(tempfile.mkdtemp(prefix="zvshape-bench-simclock-"))
    print(f"bench_sim_clock: ROS_DOMAIN_ID={domain}, loopback, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}")
    idle, total = _run(1, root)
    reference = next(iter(idle.values())).get("result")
    reference = None if reference is None else reference.residual_amplitude
    _row("idle", idle, total)
    busy = [subprocess.Popen([sys.executable, "-S", "-c", "while True: pass"])
            for _ in range(args.busy)]
    try:
        out, total = _run(1, root)
        _row(f"beside {args.busy} busy loops", out, total, reference)
    finally:
        for p in busy:
            p.kill()
            p.wait()
    for count in args.suites:
        if count > 1:
            out, total = _run(count, root)
            _row(f"{count} suites at once", out, total, reference)
    for count in sorted({1, max(args.suites)}):
        out, total = _run(count, root, sigint_at=1.0)
        _row(f"SIGINT, {count} suite(s)", out, total)
    return 0


if __name__ == "__main__":
    sys.exit(main())
