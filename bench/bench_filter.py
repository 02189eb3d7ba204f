#!/usr/bin/env python3
"""Benchmark of the trajectory filter (issue 11 §1): residual ratios and shaping time.

60 seeded random multi-waypoint, multi-joint trajectories per method (1-2 modes, f_d
0.4-3 Hz, zeta 0-0.3, 1 kHz) are shaped with ``shaping.filter.shape_path`` and replayed
through each mode's linear model with ``scipy.signal.lsim`` (first-order hold): the
residual after the shaped end over that of the unshaped path after its own end (its last
waypoint), max and median per method; the
largest sampled-zero correction over the travel, and the time to shape one trajectory
against a baseline measured in the same run, ``design_move`` of one PlanMove-like move
(proposed, versine, 0.16 m in 0.76 s).
"""

import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy.signal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _smoke import size  # noqa: E402
from zvshape_ros.shaping import design_move  # noqa: E402
from zvshape_ros.shaping.filter import shape_path  # noqa: E402
from zvshape_ros.shaping.modes import Mode  # noqa: E402
from zvshape_ros.shaping.request import Limits  # noqa: E402

WIDE = Limits(stroke_min=-100.0, stroke_max=100.0, max_velocity=100.0, max_acceleration=1e6)
METHODS = ("proposed", "proposed_robust", "zv", "zvd", "zv_negative", "oat", "ei",
           "proposed_undamped")


def residual(t, y, mode):
    h = t[1] - t[0]
    extra = int(math.ceil(3.0 / mode.fd / h))
    yy = np.concatenate([y, np.full(extra, y[-1])]) - y[0]
    w0, z = mode.w0, mode.zeta
    _, x, _ = scipy.signal.lsim(([-1.0, 0.0, 0.0], [1.0, 2 * z * w0, w0 * w0]), yy,
                                np.arange(len(yy)) * h)
    return float(np.max(np.abs(x[len(y):])))


def case(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 9))
    times = np.concatenate([[rng.uniform(0.0, 0.5)], rng.uniform(0.05, 0.8, n - 1)]).cumsum()
    pos = rng.uniform(-0.5, 0.5, (n, int(rng.integers(1, 4))))
    modes = [Mode.from_damped(rng.uniform(0.4, 3.0), rng.uniform(0.0, 0.3))
             for _ in range(int(rng.integers(1, 3)))]
    return times, pos, modes


def main():
    repeat, seeds = size(20, 1), size(60, 1)
    t0 = time.perf_counter()
    for _ in range(repeat):
        design_move("proposed", unshaped="versine", modes=[Mode.from_damped(1.42, 0.15)],
                    distance=0.16, duration=0.76)
    base = (time.perf_counter() - t0) / repeat
    print(f"baseline design_move (PlanMove-like, 761 samples): {base * 1e3:.2f} ms")
    print(f"{'method':18s} {'max ratio':>10s} {'median':>10s} {'max corr/travel':>16s} "
          f"{'ms/trajectory':>14s} {'x baseline':>10s}")
    for method in METHODS:
        ratios, corr, times_ = [], [], []
        for seed in range(seeds):
            times, pos, modes = case(seed)
            t1 = time.perf_counter()
            sp = shape_path(times, pos, method, modes, 1000.0, WIDE)
            times_.append(time.perf_counter() - t1)
            corr.append(sp.correction / float(np.ptp(pos)))
            # the unshaped path's residual from its own end (the last waypoint)
            tu = times[0] + np.arange(math.ceil((times[-1] - times[0]) * 1000.0 - 1e-9) + 1) / 1000.0
            for j in range(pos.shape[1]):
                unshaped = np.interp(tu, times, pos[:, j])
                for m in modes:
                    ratios.append(residual(sp.t, sp.positions[:, j], m) / residual(tu, unshaped, m))
        per = statistics.median(times_)
        print(f"{method:18s} {max(ratios):10.2e} {statistics.median(ratios):10.2e} "
              f"{max(corr):16.2e} {per * 1e3:14.2f} {per / base:10.2f}")
    print("zero-vibration methods (proposed, proposed_robust, zv, zvd, zv_negative, oat): aim "
          "max ratio < 1e-9; ei and proposed_undamped leave residual by design")
    return 0


if __name__ == "__main__":
    sys.exit(main())
