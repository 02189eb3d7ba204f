#!/usr/bin/env python3
"""Benchmark of ``zvshape analyze``: a 60 s bag with three 1 kHz topics, in messages/s.

Reuses the bag builder of bench/bench_bags.py (sensor_msgs/Imu gyro, JointState carriage,
zvshape Setpoint; 180 000 messages) and times, on the same bag,
(a) the baseline: a plain rosbags AnyReader loop that deserialises every message, and
(b) the full analysis of ``zvshape analyze`` without plots: load_run, theta integration
    and the free-oscillation identification (the bag has no move events), summary and JSON.
Aim: (b) within 1.5x of (a), and under 10 s.
"""

import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_bags import best, build, parse_args, plain  # noqa: E402

from zvshape_ros.analysis import analyze as A  # noqa: E402
from zvshape_ros.analysis import render  # noqa: E402


def analysis(path):
    a = A.analyze_bag(path)
    json.dumps(render.to_json([a]))
    render.format_text([a])
    return a


def main(argv=None):
    args = parse_args(__doc__, argv)
    with tempfile.TemporaryDirectory() as tmp:
        path, _, _ = build(tmp, args.seconds)
        t_plain, n = best(lambda: plain(path), args.repeat)
        t_an, a = best(lambda: analysis(path), args.repeat)
        assert a.run.gyro_t.size + a.run.carriage_t.size + a.run.setpoints["t"].size == n
        assert a.moves and a.moves[0].identification is not None, a.moves[0].error
    print(f"bag: {args.seconds:g} s, {n} messages (3 topics at 1 kHz)")
    print(f"(a) rosbags read+deserialize: {t_plain:8.3f} s  {n / t_plain:10.0f} msg/s")
    print(f"(b) zvshape analyze (no plots): {t_an:6.3f} s  {n / t_an:10.0f} msg/s")
    print(f"ratio analyze / plain:        {t_an / t_plain:8.2f}  (aim <= 1.5, and < 10 s)")


if __name__ == "__main__":
    main()
