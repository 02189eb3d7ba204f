#!/usr/bin/env python3
"""Does load_run need its fast column decoder? Both paths against a plain rosbags read.

The analysis' speed target: loading a run costs at most 1.5x a plain read. On the bag of
bench/bench_bags.py (three 1 kHz streams: sensor_msgs/Imu gyro, JointState carriage,
zvshape Setpoint; 60 s, 180 000 messages) this times, interleaved and best of --repeat:

(a) the baseline: a rosbags AnyReader loop that deserialises every message with
    deserialize_cdr and keeps nothing;
(b) ``load_run(fast=False)``: the plain rosbags path, every message deserialised and its
    fields copied into numpy columns;
(c) ``load_run(fast=True)``: the column decoder of zvshape_ros.bag.columns.

and prints seconds, messages/s and the ratios (b)/(a) and (c)/(a) next to the target.
No ROS install needed.
"""

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_bags import build, parse_args, plain  # noqa: E402
from zvshape_ros.bag.run import load_run  # noqa: E402

#: load_run may cost this many plain reads
TARGET = 1.5


def main(argv=None):
    args = parse_args(__doc__, argv)
    ways = {"plain": plain, "fast=False": lambda path: load_run(path, fast=False),
            "fast=True": lambda path: load_run(path)}
    best = dict.fromkeys(ways, float("inf"))
    with tempfile.TemporaryDirectory() as tmp:
        path, _, _ = build(tmp, args.seconds)
        n = plain(path)  # also warms the page cache and the typestore
        for _ in range(args.repeat):  # interleaved, so that load changes hit all three alike
            for name, fn in ways.items():
                t0 = time.perf_counter()
                fn(path)
                best[name] = min(best[name], time.perf_counter() - t0)
    print(f"bag: {args.seconds:g} s, {n} messages; best of {args.repeat}")
    for label, name in (("(a) plain read + deserialize", "plain"),
                        ("(b) load_run(fast=False)", "fast=False"),
                        ("(c) load_run(fast=True)", "fast=True")):
        ratio = "" if name == "plain" else f"  {best[name] / best['plain']:5.2f}x plain"
        print(f"{label:30s} {best[name]:8.3f} s  {n / best[name]:10.0f} msg/s{ratio}")
    slow = best["fast=False"] / best["plain"]
    print(f"target: load_run <= {TARGET:g}x plain; without the decoder "
          f"{'met' if slow <= TARGET else 'missed'} ({slow:.2f}x), with it "
          f"{best['fast=True'] / best['plain']:.2f}x")


if __name__ == "__main__":
    main()
