"""Benchmark: where the player's late ticks come from. Prints figures; asserts nothing.

The suite (ideal rig, lockstep) runs with the player replaced by ``traced_player.py``
(the same node, its loop traced from inside: see that file), streams one 10 s move,
unrecorded, with normal scheduling and (as root) SCHED_FIFO 50, each idle and beside two
busy loops. For each run: the distribution of the lateness at publication
(p50/p99/p99.9/max) and, for the ticks more than ``LATE`` late, what accounts for most
of their lateness:

- ``run queue``: the thread was runnable but another task had the CPU (schedstat);
- ``gc``: a garbage collection ran meanwhile (it holds the GIL);
- ``gil/sleep``: ``time.sleep`` came back late while the thread was not waiting for a
  CPU: the GIL held by another thread of the player (or the kernel timer);
- ``publish``: ``publish()`` itself took it;
- ``page faults`` is the count of faults during late ticks (they cost time in the rest).

DDS stays on loopback with a domain id of this run (zvshape_ros.rosenv).
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from _smoke import SMOKE, size
from _suite import wait_ready

from zvshape_ros import rosenv

HERE = Path(__file__).resolve().parent
SECONDS = size(10.0, 0.5)
#: of the move [m] (within the shaper's limits in SECONDS)
DISTANCE = size(0.3, 0.05)
LATE = 0.2e-3


def busy(n=2):
    return [subprocess.Popen([sys.executable, "-S", "-c", "while True: pass"]) for _ in range(n)]


def traced_run(priority, loaded, root, in_process=True):
    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters

    trace = root / f"trace_{priority}_{int(loaded)}_{int(in_process)}.npz"

    class TracedSuite(Suite):
        def command(self, name):
            cmd = super().command(name)
            if name == "player":
                cmd = [sys.executable, str(HERE / "traced_player.py")] + cmd[cmd.index("--ros-args"):]
            return cmd

    overrides = run_parameters("ideal", "lockstep")
    # the stream's own timing is measured: the player paces by the steady clock (no
    # use_sim_time), which a lockstep rig takes up as it does any stream
    overrides["player"] = {"realtime_priority": priority, "stream_process": in_process,
                           "use_sim_time": False}
    if SMOKE:
        # the stream on the rig's clock: paced by the wall clock, a machine too busy to keep
        # 1 kHz makes the player refuse the move (the smoke run is to see the path works)
        overrides["player"]["use_sim_time"] = True
    os.environ["ZVSHAPE_TICK_TRACE"] = str(trace)
    suite = TracedSuite(overrides, nodes=("shaper", "rig_simulator", "evaluator", "player"),
                        log_dir=root / "logs").start()
    loops = []
    try:
        with MoveClient("bench_ticks") as client:
            missing = wait_ready(client, 120.0, record=False)
            assert not missing, missing
            loops = busy() if loaded else []
            try:
                result = client.execute(skip_recording=True, settle_time=0.5, distance=DISTANCE,
                                        duration=SECONDS, method="zv")
            except Exception as err:  # noqa: BLE001 - a benchmark reports, it goes on
                print(f"  (no result: {err})")
                return None, None
            if not result.success:
                print(f"  (the move did not succeed: {result.message})")
    finally:
        for p in loops:
            p.kill()
            p.wait()
        suite.stop()
    if not trace.exists():
        print("  (no trace written)")
        return None, None
    data = np.load(trace)
    cols = {name: data["rows"][:, k] for k, name in enumerate(data["columns"])}
    move = (cols["phase"] == Setpoint.PHASE_MOVE) | (cols["phase"] == Setpoint.PHASE_STOP)
    return {k: v[move] for k, v in cols.items()}, result.setpoint_stats


CAUSES = ("run queue", "gil after sleep", "gil/lock while spinning", "gc", "publish")


def attribute(c):
    """Ticks that added more than LATE to the lateness of the one before (a late tick's
    successors are late too, catching up) and the largest of their causes."""
    added = np.diff(c["late"], prepend=c["late"][:1])
    worse = added > LATE * 1e9
    stack = np.vstack([c["runq"], c["gil_wake"], c["blocked"], c["gc"], c["pub"]])[:, worse]
    main_cause = np.argmax(stack, axis=0) if worse.any() else np.zeros(0, int)
    share = {k: int(np.sum(main_cause == i)) for i, k in enumerate(CAUSES)}
    totals = {k: float(np.maximum(v, 0).sum()) * 1e-6 for k, v in zip(CAUSES, stack)}
    return int(worse.sum()), share, totals, int(c["faults"][worse].sum())


def main():
    _, domain = rosenv.apply_for_run()
    root = Path(tempfile.mkdtemp(prefix="zvshape-bench-ticks-"))
    print(f"bench_ticks: ROS_DOMAIN_ID={domain}, loopback; one {SECONDS:g} s move per run, "
          f"ticks later than {LATE * 1e3:g} ms attributed")
    rt = [50] if os.geteuid() == 0 else []
    runs = [(p, loaded, True) for p in rt + [0] for loaded in (False, True)] + \
        [(p, True, False) for p in rt + [0]]
    if SMOKE:               # each way of running the loop once, one of them beside busy loops
        runs = [(0, True, True), (0, False, False)]
    if len(sys.argv) > 1:   # e.g. `bench_ticks.py 50:1:1`: priority 50, busy loops, process
        runs = [tuple(int(x) for x in a.split(":")) for a in sys.argv[1:]]
    for priority, loaded, in_process in runs:
        c, stats = traced_run(priority, loaded, root, bool(in_process))
        if c is None or c["late"].size < 2:
            continue
        late = c["late"] * 1e-6
        p50, p99, p999 = np.percentile(late, [50, 99, 99.9])
        n, share, totals, faults = attribute(c)
        period_err = np.abs(np.diff(c["late"])) * 1e-6
        e50, e99, e999 = np.percentile(period_err, [50, 99, 99.9])
        how = f"SCHED_FIFO {priority}" if priority else "normal scheduling"
        where = "stream process" if in_process else "loop thread in the player (stream_process false)"
        print(f"\n{how}, {'2 busy loops' if loaded else 'no busy loops'}, {where}: {late.size} ticks "
              f"(player's own: p99 {stats.p99_period_error * 1e3:.3f} ms, max lateness "
              f"{stats.max_lateness * 1e3:.2f} ms, missed {stats.missed})")
        print(f"  |period error| p50 {e50:.3f}, p99 {e99:.3f}, p99.9 {e999:.3f}, max "
              f"{period_err.max():.3f} ms; lateness p50 {p50:.3f}, p99 {p99:.3f}, p99.9 "
              f"{p999:.3f}, max {late.max():.3f} ms")
        print(f"  {n} ticks added > {LATE * 1e3:g} ms; main cause: "
              + ", ".join(f"{k} {v}" for k, v in share.items())
              + f" (page faults in them: {faults})")
        print("  in those ticks, ms: " + ", ".join(f"{k} {v:.1f}" for k, v in totals.items()))
        print(f"  whole move: gc {c['gc'].sum() * 1e-6:.1f} ms, run-queue wait "
              f"{c['runq'].sum() * 1e-6:.1f} ms, gil/lock {np.maximum(c['blocked'], 0).sum() * 1e-6:.1f} ms, "
              f"page faults {int(c['faults'].sum())}, involuntary switches {int(c['nivcsw'].sum())}, "
              f"publish p99 {np.percentile(c['pub'], 99) * 1e-6:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
