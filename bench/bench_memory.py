"""Benchmark: memory of the shaper and the player over many moves. Prints figures;
asserts nothing. Target (issue 12): each node's RSS after 1,000 moves within 10 MB of its
RSS after 10.

1. Shaper: ``--plans`` PlanMove calls for a 2 s move at 1 kHz from a client in another
   process, alternately with and without ``arrays_only`` (2,001 points); the shaper node's
   RSS (and its design processes') after 10 and after all of them.
2. Player: ``--moves`` short moves (0.8 s, 0.02 m, proposed, pre-roll 0.05 s, settle 0.25 s,
   unrecorded; about 20 min for 1,000) through ``ExecuteMove`` with the ideal lockstep rig; the player's RSS after
   10 and after all of them, and every 100 moves (and its stream process's).

RSS is ``VmRSS`` of ``/proc/<pid>/status``. DDS stays on loopback with a domain id of
this run (zvshape_ros.rosenv).
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

from _smoke import size
from _suite import wait_ready

from zvshape_ros import rosenv


def rss_mb(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def children(pid):
    """Child processes of ``pid``, started by any of its threads."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(p) for p in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plans", type=int, default=size(1000, 3))
    ap.add_argument("--moves", type=int, default=size(1000, 2))
    a = ap.parse_args()
    from zvshape_interfaces.msg import MoveRequest
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters

    _, domain = rosenv.apply_for_run()
    root = Path(tempfile.mkdtemp(prefix="zvshape-bench-memory-"))
    print(f"bench_memory: ROS_DOMAIN_ID={domain}, loopback; {a.plans} plans, {a.moves} moves")
    overrides = run_parameters("ideal", "lockstep")
    overrides["player"]["pre_roll"] = 0.05
    suite = Suite(overrides, nodes=("shaper", "rig_simulator", "evaluator", "player"),
                  log_dir=root / "logs").start()
    try:
        with MoveClient("bench_memory") as client:
            missing = wait_ready(client, 120.0, record=False)
            assert not missing, missing
            shaper = suite.procs["shaper"].pid
            player = suite.procs["player"].pid
            move = MoveRequest(method="proposed", distance=0.3, duration=2.0)
            marks = {}
            early = min(10, a.plans)      # the first mark (fewer calls than 10: after all)
            t0 = time.monotonic()
            refused = 0
            for k in range(1, a.plans + 1):
                refused += not client.plan(move, arrays_only=bool(k % 2)).success
                if k in (early, a.plans):
                    marks[k] = (rss_mb(shaper), sum(rss_mb(c) for c in children(shaper)))
            took = time.monotonic() - t0
            (s10, w10), (s_end, w_end) = marks[early], marks[a.plans]
            print(f"shaper, {a.plans} PlanMove calls (2 s at 1 kHz, half with points) in "
                  f"{took:.0f} s ({refused} refused): RSS after {early} {s10:.1f} MB, after {a.plans} {s_end:.1f} MB: "
                  f"{s_end - s10:+.1f} MB (target within 10 MB); design processes "
                  f"{w10:.1f} -> {w_end:.1f} MB")
            curve = []
            early = min(10, a.moves)
            t0 = time.monotonic()
            failed = 0
            for k in range(1, a.moves + 1):
                try:
                    result = client.execute(skip_recording=True, settle_time=0.25,
                                            distance=0.02 if k % 2 else -0.02, duration=0.8)
                    if not result.success:
                        failed += 1
                        if failed <= 3:
                            print(f"  move {k} failed: {result.message}")
                except Exception as err:  # noqa: BLE001 - a benchmark reports, it goes on
                    failed += 1
                    print(f"  move {k}: {err}")
                if k == early or k % 100 == 0 or k == a.moves:
                    curve.append((k, rss_mb(player), sum(rss_mb(c) for c in children(player))))
            took = time.monotonic() - t0
            (_, first, child0), (_, last, child1) = curve[0], curve[-1]
            print(f"player, {a.moves} moves in {took:.0f} s ({failed} failed): RSS after {early} "
                  f"{first:.1f} MB, after {a.moves} {last:.1f} MB: {last - first:+.1f} MB "
                  f"(target within 10 MB); its stream process {child0:.1f} -> {child1:.1f} MB")
            print("  RSS by moves (player, stream process): "
                  + ", ".join(f"{k}: {m:.1f}/{c:.1f}" for k, m, c in curve))
    finally:
        suite.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
