"""Benchmark: the player's 1 kHz setpoint stream beside a plain rclpy 1 ms timer, and the
shaper service round trip. Prints figures; asserts nothing.

1. Baselines, measured in this run: a plain rclpy 1 ms timer publishing
   ``sensor_msgs/JointState`` for 10 s to a subscriber in another process, alone and
   beside the running suite (the player streams its hold setpoints to the rig at 1 kHz
   between moves, so the suite loads the 2 cores as much as during a move): the second
   is the fair comparison for the player.
2. The player streaming a 10 s move (``ExecuteMove``, not recorded) to the lockstep rig,
   with its own statistics (periods measured at publication).
3. ``PlanMove`` round trip for a 2 s, 1 kHz trajectory (proposed and ZV), p50/p99, with
   ``arrays_only`` (the samples as float64[] arrays) and with the 2,001 points, beside the
   design time alone (the design share of the round trip).

DDS stays on loopback with a domain id of this run (zvshape_ros.rosenv).
"""

import os
import subprocess
import sys
import time

import numpy as np
from _smoke import size
from _suite import wait_ready

from zvshape_ros import rosenv

SECONDS = size(10.0, 0.5)
#: of the streamed move [m] (within the shaper's limits in SECONDS)
DISTANCE = size(0.3, 0.05)
#: PlanMove calls per case
CALLS = size(30, 2)
SUBSCRIBER = r"""
import sys, time, rclpy
from sensor_msgs.msg import JointState
from zvshape_ros.nodes.qos import STREAM_QOS
rclpy.init()
node = rclpy.create_node("bench_sub")
count = [0]
node.create_subscription(JointState, "/bench/js", lambda m: count.__setitem__(0, count[0] + 1), STREAM_QOS)
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(count[0], flush=True)
"""


def period_stats(stamps_ns, nominal=1e-3):
    periods = np.diff(np.asarray(stamps_ns, dtype=np.int64)) * 1e-9
    err = np.abs(periods - nominal)
    return {"rate": 1.0 / periods.mean(), "mean": periods.mean(), "p99": np.percentile(err, 99),
            "max": periods.max(), "over_1.5ms": float(np.mean(periods > 1.5e-3))}


def plain_timer():
    import rclpy
    from sensor_msgs.msg import JointState

    from zvshape_ros.nodes.qos import STREAM_QOS

    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(SECONDS + 3)], env=rosenv.child_env(),
                           stdout=subprocess.PIPE, text=True)
    assert sub.stdout.readline().strip() == "ready"
    rclpy.init()
    node = rclpy.create_node("bench_timer")
    pub = node.create_publisher(JointState, "/bench/js", STREAM_QOS)
    stamps = []
    msg = JointState(name=["carriage"], position=[0.0], velocity=[0.0])

    def tick():
        stamps.append(time.perf_counter_ns())
        pub.publish(msg)

    time.sleep(1.0)  # matching
    node.create_timer(1e-3, tick)
    end = time.monotonic() + SECONDS
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    node.destroy_node()
    rclpy.try_shutdown()
    received = int(sub.communicate(timeout=30)[0].strip())
    stats = period_stats(stamps)
    stats.update(sent=len(stamps), received=received)
    return stats


def plain_timer_beside_suite():
    """The plain timer while shaper, player, rig and evaluator run (idle, streaming holds)."""
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters

    suite = Suite(run_parameters("ideal", "lockstep"),
                  nodes=("shaper", "rig_simulator", "evaluator", "player")).start()
    try:
        with MoveClient("bench_wait") as client:     # up and streaming its hold
            missing = wait_ready(client, 120.0, record=False)
            assert not missing, missing
        time.sleep(size(2.0, 0.5))
        return plain_timer()
    finally:
        suite.stop()


def player_and_shaper(priority=0):
    from zvshape_interfaces.msg import MoveRequest
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters

    overrides = run_parameters("ideal", "lockstep")
    overrides.setdefault("player", {})["realtime_priority"] = priority
    suite = Suite(overrides, nodes=("shaper", "rig_simulator", "evaluator", "player")).start()
    try:
        with MoveClient("bench_client") as client:
            missing = wait_ready(client, 120.0, record=False)
            assert not missing, missing
            trips = {}
            for method in ("zv", "proposed"):
                move = MoveRequest(method=method, distance=0.3, duration=2.0)
                for arrays_only in (True, False):
                    client.plan(move, arrays_only=arrays_only)  # warm-up
                    times = []
                    for _ in range(CALLS):
                        t0 = time.perf_counter()
                        response = client.plan(move, arrays_only=arrays_only)
                        times.append(time.perf_counter() - t0)
                        assert response.success, response.message
                    trips[method, arrays_only] = (np.percentile(times, 50), np.percentile(times, 99),
                                                  len(response.positions), design_time(method))
            result = client.execute(skip_recording=True, settle_time=0.5, distance=DISTANCE,
                                    duration=SECONDS, method="zv")
            if not result.success:      # the setpoint statistics are there all the same
                print(f"  (the move did not succeed: {result.message})")
            return result.setpoint_stats, trips
    finally:
        suite.stop()


def design_time(method, repeat=size(9, 1)):
    """Median time of the design alone (what a design worker does) for the bench's move [s]."""
    from zvshape_ros.jobs.design import WARM_UP, run_job

    job = {**WARM_UP, "fields": {**WARM_UP["fields"], "method": method, "distance": 0.3,
                                 "duration": 2.0}}
    return float(np.median([run_job(job)[1]["design_time"] for _ in range(repeat)]))


def main():
    _, domain = rosenv.apply_for_run()
    print(f"bench_player: ROS_DOMAIN_ID={domain}, loopback; {SECONDS:g} s each")
    alone = plain_timer()
    base = plain_timer_beside_suite()
    for label, b in (("alone", alone), ("beside the running suite", base)):
        print(f"\nplain rclpy 1 ms timer, {label} (baseline, this run):")
        print(f"  rate {b['rate']:.2f} Hz, mean period {b['mean'] * 1e3:.4f} ms, "
              f"p99 |period error| {b['p99'] * 1e3:.3f} ms, max {b['max'] * 1e3:.2f} ms, "
              f"{b['over_1.5ms'] * 100:.1f} % of periods > 1.5 ms, "
              f"sent {b['sent']}, received {b['received']}")
    runs = [(0, *player_and_shaper(0))]
    if os.geteuid() == 0:
        runs.append((50, *player_and_shaper(50)))
    for priority, stats, trips_run in runs:
        rate = 1.0 / stats.mean_period if stats.mean_period else float("nan")
        how = f"SCHED_FIFO {priority}" if priority else "normal scheduling"
        print(f"\nplayer setpoint stream ({SECONDS:g} s move to the lockstep rig), {how}:")
        print(f"  rate {rate:.2f} Hz ({(rate / 1000.0 - 1) * 100:+.3f} %), mean period "
              f"{stats.mean_period * 1e3:.5f} ms, p99 |period error| "
              f"{stats.p99_period_error * 1e3:.3f} ms, max lateness {stats.max_lateness * 1e3:.2f} ms, "
              f"sent {stats.sent}/{stats.planned}, late {stats.late}, missed {stats.missed}")
        print(f"  p99 period error vs plain timer beside the suite: "
              f"{stats.p99_period_error / base['p99']:.2f}x (alone: "
              f"{stats.p99_period_error / alone['p99']:.2f}x)")
    trips = runs[0][2]
    print("\nshaper PlanMove round trip, 2 s trajectory at 1 kHz, client in another process "
          f"({CALLS} calls each; target arrays: p50 <= 10 ms, p99 <= 25 ms):")
    for (method, arrays_only), (p50, p99, n, design) in trips.items():
        how = "arrays only   " if arrays_only else "with 2,001 points"
        print(f"  {method:9s} {how:17s} p50 {p50 * 1e3:6.1f} ms, p99 {p99 * 1e3:6.1f} ms "
              f"({n} samples); design {design * 1e3:.1f} ms = {design / p50 * 100:.0f} % of p50")
    print(f"  proposed / zv p50 (arrays only): "
          f"{trips['proposed', True][0] / trips['zv', True][0]:.2f}x; points / arrays p50 "
          f"(proposed): {trips['proposed', False][0] / trips['proposed', True][0]:.1f}x")


if __name__ == "__main__":
    main()
