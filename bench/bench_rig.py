"""Rig and analysis-core speed: simulator ticks per second vs the 1 kHz real-time need.

Run: python bench/bench_rig.py  (prints one line per measurement).
"""

import time

import numpy as np
from _smoke import size

from zvshape_ros.analysis.identify import identify_free_oscillation
from zvshape_ros.analysis.residual import evaluate_move
from zvshape_ros.analysis.theta import GyroIntegrator, integrate_gyro
from zvshape_ros.rig import RIG_NAMES, load_rig_config, make_simulator, simulate

#: timing repeats, the best taken
REPEAT = size(3, 1)


def per_call(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main():
    n = size(10000, 100)  # 10 s of rig time
    for name in RIG_NAMES:
        sim = make_simulator(load_rig_config(name), seed=0)
        sp = (0.1, 0.0, 0.0)
        dt = min(per_call(lambda: sim.step(sp), n) for _ in range(REPEAT))
        print(f"rig {name:21s}: {dt * 1e6:6.1f} us/step, {1 / dt:8.0f} steps/s = {1 / dt / 1000:5.1f}x real time")
    g = GyroIntegrator()
    g.begin_move(0.0)
    k = iter(range(10 ** 9))
    dt = per_call(lambda: g.update(next(k) * 1e-3, 0.01), n)
    print(f"GyroIntegrator.update: {dt * 1e6:.2f} us/sample")
    t = np.arange(6000) / 1000
    a = np.where((t >= 1) & (t < 1.35), 1.5, 0.0)
    v = np.cumsum(a) / 1000
    out = simulate("measured", np.column_stack([np.cumsum(v) / 1000, v, a]))
    for label, fn in [
        ("integrate_gyro (6000 samples)", lambda: integrate_gyro(out["t"], out["gyro_rate"], 1.0)),
        ("evaluate_move (3 s window)", lambda: evaluate_move(out["t"], out["theta"], 1.0, 0.35)),
        ("identify_free_oscillation (4.5 s)", lambda: identify_free_oscillation(out["t"], out["theta"], t_start=1.4)),
    ]:
        print(f"{label}: {min(per_call(fn, REPEAT) for _ in range(REPEAT)) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
