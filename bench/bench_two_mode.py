#!/usr/bin/env python3
"""Benchmark (not a test), issue 13: the cost of the large-swing design and of the two-mode rig.

1. Experiment 2's move (0.16 m, 0.76 s, versine, measured rig's eq. 36) designed for the
   linear pendulum and with the large-swing correction (shaping.large_swing), per method:
   median design time and its ratio to the linear design measured in the same run.
2. One simulated tick of the two-mode crane (rig/double_pendulum.py) against one of the
   paper's single pendulum rig (rig/simulator.py), both with the PI carriage.
"""

import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _smoke import size  # noqa: E402
from zvshape_ros.rig import load_rig_config, make_simulator  # noqa: E402
from zvshape_ros.shaping import Mode, design_move  # noqa: E402
from zvshape_ros.shaping.large_swing import design_large_swing  # noqa: E402


def median_time(fn, repeat=5):
    repeat = size(repeat, 1)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main():
    cfg = load_rig_config("measured")
    mode = Mode.from_damped(cfg.fd, cfg.zeta)
    kw = dict(distance=0.16, duration=0.76, unshaped="versine")
    print("large-swing design (Experiment 2, eq. 36 of the measured rig):")
    print(f"  {'method':12s} {'linear [ms]':>12s} {'large-swing [ms]':>17s} {'ratio':>7s} "
          f"{'simulations':>12s} {'residual lin -> corr [deg]':>28s}")
    for method in ("proposed", "zv", "zv_negative", "oat"):
        t_lin, _ = median_time(lambda: design_move(method, modes=mode, **kw))
        t_ls, d = median_time(lambda: design_large_swing(method, mode=mode,
                                                         length=cfg.length_equivalent, **kw), 3)
        print(f"  {method:12s} {t_lin * 1e3:12.2f} {t_ls * 1e3:17.1f} {t_ls / t_lin:7.0f} "
              f"{d.simulations:12d} {d.linear_residual * 57.29578:14.4f} -> {d.residual * 57.29578:.1e}")
    print("rig tick (PI carriage, 1 kHz, 1 s of a swing):")
    base = None
    for name in ("measured", "double_pendulum"):
        sim = make_simulator(load_rig_config(name))

        def run(sim=sim):
            for k in range(1000):
                sim.step((0.0, 0.0, 1.0 if k < 100 else 0.0))

        t, _ = median_time(run)
        base = base or t
        print(f"  {name:16s} {t * 1e3:8.3f} us/tick  ratio {t / base:.2f}")


if __name__ == "__main__":
    main()
