"""A reader's process dies: how long does the 1 kHz writer stall?

Fast DDS's shared-memory transport keeps a dead reader's port until its health check finds
it gone; meanwhile a reliable writer can block in ``publish()`` (eProsima/Fast-DDS#6535).
A writer process publishes ``Setpoint`` at 1 kHz with the stream's QoS to a reader
process, which is killed with SIGKILL 2 s in; the writer goes on for 4 s. Figures per
transport (Fast DDS's default SHM + UDPv4, and UDPv4 only through
``FASTDDS_BUILTIN_TRANSPORTS``), idle and beside two busy loops: the longest publish()
call and the longest gap between two ticks after the kill, against the same before it
(the baseline of the same run). Several rounds each; DDS on loopback, a domain of its own.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from _smoke import size

ROUNDS = size(3, 1)
BEFORE, AFTER = size(2.0, 0.3), size(4.0, 0.3)
TOPIC = "/bench/reader_death"


def writer():
    import rclpy

    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.nodes import qos

    rclpy.init()
    node = rclpy.create_node("bench_writer")
    pub = node.create_publisher(Setpoint, TOPIC, qos.STREAM_QOS)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    print("matched", flush=True)
    msg = Setpoint()
    period = 1_000_000
    t0 = time.perf_counter_ns()
    cut_at = None
    calls, gaps = {"before": 0, "after": 0}, {"before": 0, "after": 0}
    last, k = t0, 0
    end = None
    while True:
        now = time.perf_counter_ns()
        if cut_at is None and os.path.exists(sys.argv[2]):
            cut_at = now
            end = now + int(AFTER * 1e9)
        if end is not None and now > end:
            break
        phase = "before" if cut_at is None else "after"
        gaps[phase] = max(gaps[phase], now - last)
        last = now
        msg.seq = k
        a = time.perf_counter_ns()
        pub.publish(msg)
        calls[phase] = max(calls[phase], time.perf_counter_ns() - a)
        k += 1
        target = t0 + k * period
        delay = target - time.perf_counter_ns()
        if delay > 0:
            time.sleep(delay * 1e-9)
    print(json.dumps({"publish_ms": {p: v / 1e6 for p, v in calls.items()},
                      "gap_ms": {p: v / 1e6 for p, v in gaps.items()}}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def reader():
    import rclpy

    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.nodes import qos

    rclpy.init()
    node = rclpy.create_node("bench_reader")
    node.create_subscription(Setpoint, TOPIC, lambda m: None, qos.STREAM_IN_QOS)
    rclpy.spin(node)


def busy():
    while True:
        pass


def one_round(env, flag):
    flag.unlink(missing_ok=True)
    me = [sys.executable, __file__]
    rd = subprocess.Popen(me + ["reader"], env=env)
    wr = subprocess.Popen(me + ["writer", str(flag)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert wr.stdout.readline().strip() == "matched"
        time.sleep(BEFORE)
        rd.send_signal(signal.SIGKILL)
        flag.touch()
        out = wr.stdout.readline()
        wr.wait(30)
        return json.loads(out)
    finally:
        for p in (rd, wr):
            if p.poll() is None:
                p.kill()
                p.wait()


def main():
    from zvshape_ros import rosenv

    rosenv.apply_for_run()
    base = rosenv.child_env()
    flag = Path(f"/tmp/bench_reader_death_{os.getpid()}")
    transports = {"SHM + UDPv4 (default)": {}, "UDPv4 only": {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}}
    print(f"{'transport':24s} {'load':12s} {'publish max before/after reader killed [ms]':>44s} "
          f"{'tick gap max before/after [ms]':>32s}")
    for load in size(("idle", "2 busy loops"), ("idle",)):
        loops = []
        if load != "idle":
            loops = [subprocess.Popen([sys.executable, __file__, "busy"]) for _ in range(2)]
        try:
            for label, extra in transports.items():
                env = {**base, **extra}
                for r in range(ROUNDS):
                    res = one_round(env, flag)
                    pb, pa = res["publish_ms"]["before"], res["publish_ms"]["after"]
                    gb, ga = res["gap_ms"]["before"], res["gap_ms"]["after"]
                    print(f"{label:24s} {load:12s} {pb:15.2f} / {pa:8.2f} ({pa / max(pb, 1e-3):5.1f}x)"
                          f" {gb:15.2f} / {ga:8.2f} ({ga / max(gb, 1e-3):5.1f}x)", flush=True)
        finally:
            for p in loops:
                p.kill()
                p.wait()
    flag.unlink(missing_ok=True)


if __name__ == "__main__":
    role = sys.argv[1] if len(sys.argv) > 1 else "main"
    {"writer": writer, "reader": reader, "busy": busy, "main": main}[role]()
