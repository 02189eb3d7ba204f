"""Controller path vs streamed path (issue 11 §2), offline: what interpolation changes.

The same 0.16 m / 0.76 s moves on the ideal rig (linear pendulum, carriage acceleration =
commanded acceleration held for each 1 ms tick): streamed (the designed samples, one per
tick) against handed to a JointTrajectoryController (points at ``point rate`` with
position, velocity, acceleration; the controller's quintic spline sampled at a 1 kHz tick
that lies ``phase`` after the points' grid, :class:`zvshape_ros.rig.TrajectoryAxis`).
Prints the residual amplitude of each and the largest interpolation error of the
commanded acceleration. Figures, no assertions. Run: python bench/bench_controller.py
"""

import numpy as np
from _smoke import size

from zvshape_ros import shaping
from zvshape_ros.analysis.residual import evaluate_move
from zvshape_ros.rig import simulate
from zvshape_ros.rig.trajectory_axis import JointPath, TrajectoryAxis

RATE, PRE, POST = 1000.0, 0.6, 2.0
DISTANCE, DURATION = 0.16, 0.76


def move(method):
    mode = shaping.Mode.from_damped(1.42, 0.15)
    d = shaping.design_move(method, unshaped="versine", modes=[mode], distance=DISTANCE,
                            duration=DURATION, rate=RATE)
    return d.position, d.velocity, d.acceleration


def residual(rows, start):
    out = simulate("ideal", rows)
    ev = evaluate_move(out["t"], out["theta"], start, DURATION, window=(0.0, POST - 0.1))
    return ev.residual_amplitude


def streamed(pva):
    pre, post = int(PRE * RATE), int(POST * RATE)
    rows = np.column_stack([np.r_[np.zeros(pre), x, np.full(post, x[-1] if k == 0 else 0.0)]
                            for k, x in enumerate(pva)])
    return residual(rows, PRE + 1 / RATE)


def controlled(pva, point_rate, phase):
    """Ticks at k / RATE; the trajectory starts at PRE - phase: each tick samples it
    ``phase`` after a multiple of the tick."""
    every = int(round(RATE / point_rate))
    n = len(pva[0])
    keep = np.unique(np.r_[np.arange(0, n, every), n - 1])
    start_ns = int(round((PRE - phase) * 1e9))
    axis = TrajectoryAxis(0.0)
    axis.command(JointPath(start_ns, keep / RATE, *(x[keep] for x in pva)))
    ticks = np.arange(int((PRE + DURATION + POST) * RATE)) * int(1e9 / RATE)
    rows = np.array([axis.sample(int(k)) for k in ticks])
    exact = np.interp((ticks - start_ns) * 1e-9, np.arange(n) / RATE, pva[2], left=0.0, right=0.0)
    return residual(rows, PRE - phase + 1 / RATE), np.max(np.abs(rows[:, 2] - exact))


def main():
    print("ideal rig, 0.16 m in 0.76 s, residual amplitude [rad] (evaluate_move over 1.9 s after t_f)")
    for method in size(("proposed", "zv", "unshaped"), ("proposed",)):
        pva = move(method)
        ref = streamed(pva)
        print(f"{method:9s} streamed 1 kHz: {ref:.4e}")
        for point_rate in size((1000.0, 100.0, 20.0), (20.0,)):
            for phase in (0.0, 0.5e-3):
                res, err = controlled(pva, point_rate, phase)
                print(f"{method:9s} controller, points {point_rate:6.0f} Hz, tick {phase * 1e3:.1f} ms "
                      f"after the grid: {res:.4e} (streamed {res - ref:+.2e}); "
                      f"max |accel - sampled accel| {err:.3g} m/s^2")


if __name__ == "__main__":
    main()
