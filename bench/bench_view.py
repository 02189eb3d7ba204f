"""Benchmark: the live view's cost. Prints figures; asserts nothing.

In one run, on one suite (shaper, lockstep ideal rig, evaluator, player):

1. a 10 s move with the view off (baseline);
2. the same move with the viewer running and a WebSocket client subscribed to every
   channel (as the Foxglove app with the shipped layout): the player's setpoint timing,
   the viewer's CPU (user + system time of its process over the move) and the samples
   the client got per second;
3. the view off again (how much the two baselines differ is the noise of the figure).

DDS stays on loopback with a domain id of this run (zvshape_ros.rosenv).
"""

import re
import tempfile
import time
from pathlib import Path

from _smoke import size
from _suite import wait_ready

from zvshape_ros import rosenv

SECONDS = size(10.0, 0.5)
#: of each move [m] (within the shaper's limits in SECONDS)
DISTANCE = size(0.3, 0.05)
NODES = ("shaper", "rig_simulator", "evaluator", "player")


def cpu_seconds(pid):
    """User + system CPU time of process ``pid`` (and its threads) [s]."""
    import os

    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


_sign = [1.0]


def move(client):
    """One SECONDS long, DISTANCE m ZV move, back and forth; its setpoint statistics."""
    time.sleep(size(2.0, 0.5))     # a loaded machine: let the lockstep rig catch up with the hold
    result = client.execute(skip_recording=True, settle_time=0.5, distance=DISTANCE * _sign[0],
                            duration=SECONDS, method="zv")
    _sign[0] = -_sign[0]
    if not result.success:      # the setpoint statistics are there all the same
        print(f"  (move not successful: {result.message})")
    return result.setpoint_stats


def line(label, st):
    rate = 1.0 / st.mean_period if st.mean_period else float("nan")
    return (f"  {label:22s} rate {rate:8.2f} Hz, p99 |period error| {st.p99_period_error * 1e3:.3f} ms, "
            f"max lateness {st.max_lateness * 1e3:6.2f} ms, late {st.late}, missed {st.missed}")


def main():
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters
    from zvshape_ros.nodes.viewer.foxglove_client import ViewClient

    _, domain = rosenv.apply_for_run()
    print(f"bench_view: ROS_DOMAIN_ID={domain}, loopback; {SECONDS:g} s moves, lockstep ideal rig")
    logs = Path(tempfile.mkdtemp(prefix="bench_view_"))
    suite = Suite(run_parameters("ideal", "lockstep"), nodes=NODES).start()
    try:
        with MoveClient("bench_view_client") as client:
            missing = wait_ready(client, 120.0, record=False)
            assert not missing, missing
            move(client)                                  # warm-up
            off1 = move(client)
            viewer = Suite({"viewer": {"port": 0}}, nodes=("viewer",), log_dir=logs).start()
            try:
                log = logs / "viewer.log"
                deadline = time.monotonic() + 30
                while "live view on" not in (log.read_text() if log.exists() else "") \
                        and time.monotonic() < deadline:
                    time.sleep(0.1)
                port = int(re.search(r"ws://127\.0\.0\.1:(\d+)", log.read_text()).group(1))
                view = ViewClient(port)
                while len(view.channels) < 6 and time.monotonic() < deadline:
                    time.sleep(0.05)
                view.subscribe(*view.channels)
                time.sleep(1.0)
                pid = viewer.procs["viewer"].pid
                frames0, cpu0, t0 = view.frames, cpu_seconds(pid), time.monotonic()
                on = move(client)
                cpu, wall = cpu_seconds(pid) - cpu0, time.monotonic() - t0
                frames = view.frames - frames0
                theta = sum(1 for t in view.arrived.get("/theta", []) if t >= t0)
                view.close()
            finally:
                viewer.stop()
            off2 = move(client)
    finally:
        suite.stop()
    print(f"\nplayer setpoint stream, {SECONDS:g} s move (p99 ratio against the view-off runs):")
    print(line("view off", off1))
    print(line("view on, 1 client", on))
    print(line("view off again", off2))
    base = min(off1.p99_period_error, off2.p99_period_error) or float("nan")
    print(f"  p99 period error, view on / view off: {on.p99_period_error / base:.2f}x "
          f"(the two view-off runs differ by {max(off1.p99_period_error, off2.p99_period_error) / base:.2f}x)")
    print(f"\nviewer process over the move ({wall:.1f} s): CPU {cpu / wall * 100:.1f} % of a core; "
          f"client got {frames / wall:.0f} messages/s in all, /theta {theta / wall:.1f}/s "
          "(view_rate 50 Hz)")


if __name__ == "__main__":
    main()
