"""Benchmark: the setpoint stream as the rig sees it, on one host and across a link.

The suite runs in network namespaces made by the two-host test fixture (``test/netns.py``:
two "hosts" joined by a veth pair, each with its own /dev/shm; needs root), once with every
node on one host and once split as ``stream-across`` (player on the station, realtime rig
on the rig host). A probe subscriber on the rig host records, for 10 s of the player's
1 kHz stream (its hold between moves: the same loop, the same messages), when each
setpoint arrived: the period p99 (|interval - 1 ms|) and the one-way latency (arrival
minus stamp; both hosts share this machine's clock) p50 / p99 / max. Prints figures;
asserts nothing.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "test"))

sys.path.insert(0, str(REPO / "bench"))
from _smoke import size  # noqa: E402

SECONDS = size(10.0, 0.5)
PROBE = r"""
import json, sys, time
import numpy as np
import rclpy
from zvshape_interfaces.msg import Setpoint
from zvshape_ros import names
from zvshape_ros.nodes.qos import STREAM_IN_QOS
rclpy.init()
node = rclpy.create_node("bench_probe")
arrival, stamp = [], []
def on(msg):
    arrival.append(time.time_ns())
    stamp.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
node.create_subscription(Setpoint, names.resolve(names.SETPOINT_TOPIC), on, STREAM_IN_QOS)  # the suite's namespace
deadline = time.monotonic() + 60.0
while len(arrival) < 500 and time.monotonic() < deadline:   # warm up: the stream flows
    rclpy.spin_once(node, timeout_sec=0.05)
arrival.clear(); stamp.clear()
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
a, s = np.array(arrival, dtype=np.int64), np.array(stamp, dtype=np.int64)
lat = (a - s) * 1e-9
per = np.abs(np.diff(a) * 1e-9 - 1e-3)
print(json.dumps({"n": int(a.size), "p99_period": float(np.percentile(per, 99)),
                  "lat_p50": float(np.percentile(lat, 50)), "lat_p99": float(np.percentile(lat, 99)),
                  "lat_max": float(lat.max())}), flush=True)
"""


def measure(hosts, split, domain, tmp):
    from twohost import Deployment

    dep = Deployment(hosts, split, domain, tmp, rig="ideal", clock="realtime")
    (tmp).mkdir(parents=True, exist_ok=True)
    try:
        dep.start()
        probe = subprocess.run(hosts.rig.command([sys.executable, "-c", PROBE, str(SECONDS)]),
                               env=dep.env("rig"), capture_output=True, text=True, timeout=120)
        lines = [ln for ln in probe.stdout.splitlines() if ln.startswith("{")]
        if not lines:
            raise RuntimeError(f"probe failed: {probe.stderr[-2000:]}")
        return json.loads(lines[-1])
    finally:
        dep.stop()


def main():
    from netns import NetnsError, TwoHosts
    from zvshape_ros import rosenv

    domain = rosenv.claim_domain({})
    tmp = Path(tempfile.mkdtemp(prefix="zvshape-bench-two-hosts-"))
    figures = {}
    try:
        with TwoHosts() as hosts:
            for split in ("single-host", "stream-across"):
                t0 = time.monotonic()
                figures[split] = measure(hosts, split, domain, tmp / split)
                print(f"{split}: measured in {time.monotonic() - t0:.0f} s", flush=True)
    except NetnsError as err:
        print(f"two-host benchmark not run: {err}")
        return 1
    finally:
        subprocess.run(["rm", "-rf", str(tmp)])
    print(f"\nsetpoints at the rig, {SECONDS:g} s of the 1 kHz stream (realtime rig, ideal config):")
    print(f"{'':16s} {'samples':>8s} {'period p99':>11s} {'latency p50':>12s} {'p99':>9s} {'max':>9s}")
    for split, f in figures.items():
        print(f"{split:16s} {f['n']:8d} {f['p99_period'] * 1e3:8.3f} ms {f['lat_p50'] * 1e3:9.3f} ms "
              f"{f['lat_p99'] * 1e3:6.3f} ms {f['lat_max'] * 1e3:6.2f} ms")
    one, two = figures["single-host"], figures["stream-across"]
    print(f"across the link / one host: period p99 x{two['p99_period'] / one['p99_period']:.2f}, "
          f"latency p50 x{two['lat_p50'] / one['lat_p50']:.2f}, p99 x{two['lat_p99'] / one['lat_p99']:.2f}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("ROS_HOME", tempfile.mkdtemp(prefix="zvshape-bench-roshome-"))
    sys.exit(main())
