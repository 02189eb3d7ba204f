"""Benchmark: what a loaded machine costs the suite. Prints figures; asserts nothing.

1. Lost samples: the whole suite (lockstep, ideal rig) executes and records moves beside
   two busy-loop processes, as on a busy CI machine; for every bag it counts what is
   missing -- setpoint sequence gaps, gyro samples missing between the first and last
   stamp, setpoints the rig did not apply, ticks the player skipped. Target: 0.
2. Fuzzed PlanMove through the live service (seeded, 30 % valid): requests per second and
   the answer-time distribution, idle and beside the busy loops.

DDS stays on loopback with a domain id of this run (zvshape_ros.rosenv).
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _smoke import size
from _suite import wait_ready

from zvshape_ros import rosenv

MOVES = size(6, 1)
FUZZ = size(400, 10)
#: busy-loop processes beside the suite (one in smoke mode)
BUSY = size(2, 1)


def busy(n=BUSY):
    return [subprocess.Popen([sys.executable, "-S", "-c", "while True: pass"]) for _ in range(n)]


def stop(procs):
    for p in procs:
        p.kill()
        p.wait()


def lost_samples(root):
    from zvshape_ros.bag.run import load_run
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters

    suite = Suite(run_parameters("ideal", "lockstep", root / "bags"), log_dir=root / "logs")
    loops = busy()
    totals = dict(seq_gaps=0, gyro_missing=0, rig_missing=0, player_missed=0, failed=0)
    try:
        suite.start()
        with MoveClient("bench_soak") as client:
            missing = wait_ready(client, 120.0)
            assert not missing, missing
            for k in range(MOVES):
                result = client.execute(distance=0.1 if k % 2 == 0 else -0.1, duration=0.8,
                                        settle_time=1.0)
                if not result.success:
                    totals["failed"] += 1
                    print(f"  move {k}: {result.message}")
                    continue
                run = load_run(result.bag_path, require=("gyro",))
                totals["seq_gaps"] += int(np.sum(np.diff(run.setpoints["seq"]) - 1))
                expected = (run.gyro_stamp_ns[-1] - run.gyro_stamp_ns[0]) // 1_000_000 + 1
                totals["gyro_missing"] += int(expected - run.gyro_stamp_ns.size)
                totals["rig_missing"] += int(result.setpoint_stats.missing)
                totals["player_missed"] += int(result.setpoint_stats.missed)
    finally:
        stop(loops)
        suite.stop()
    return totals


def fuzz_service(root, loaded):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from zvshape_interfaces.srv import PlanMove
    from zvshape_ros import names
    from zvshape_ros.nodes import qos
    from zvshape_ros.suite.launcher import Suite
    from zvshape_ros.shaping import fuzz

    suite = Suite(nodes=("shaper",), log_dir=root / "logs_fuzz").start()
    loops = busy() if loaded else []
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_fuzz", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    client = node.create_client(PlanMove, names.resolve(names.PLAN_SERVICE), qos_profile=qos.SERVICE_QOS)
    times, refused = [], 0
    try:
        while not client.service_is_ready():
            ex.spin_once(timeout_sec=0.1)
        t0 = time.perf_counter()
        for fields, _ in fuzz.requests(seed=7, n=FUZZ):
            request = PlanMove.Request()
            for key, value in fields.items():
                setattr(request.move, key, value)
            sent = time.perf_counter()
            future = client.call_async(request)
            while not future.done():
                ex.spin_once(timeout_sec=0.05)
            times.append(time.perf_counter() - sent)
            refused += not future.result().success
        total = time.perf_counter() - t0
    finally:
        stop(loops)
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        suite.stop()
    t = np.array(times)
    return {"rate": FUZZ / total, "refused": refused, "p50": np.percentile(t, 50),
            "p99": np.percentile(t, 99), "max": t.max()}


def main():
    rosenv.apply_for_run()
    root = Path(tempfile.mkdtemp(prefix="zvshape-bench-soak-"))
    totals = lost_samples(root)
    print(f"soak: {MOVES} recorded moves beside {BUSY} busy loops: lost samples "
          f"{totals['seq_gaps'] + totals['gyro_missing'] + totals['rig_missing']} "
          f"(setpoint seq gaps {totals['seq_gaps']}, gyro missing {totals['gyro_missing']}, "
          f"rig missing {totals['rig_missing']}); player skipped {totals['player_missed']}; "
          f"failed moves {totals['failed']}")
    for loaded in (False, True):
        f = fuzz_service(root, loaded)
        print(f"fuzzed PlanMove through the service ({f'{BUSY} busy loops' if loaded else 'idle'}): "
              f"{FUZZ} requests at {f['rate']:.1f}/s, {f['refused']} refused; answer time p50 "
              f"{f['p50'] * 1e3:.1f} ms, p99 {f['p99'] * 1e3:.1f} ms, max {f['max'] * 1e3:.0f} ms "
              "(target: every answer within 2 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
