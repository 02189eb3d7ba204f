#!/usr/bin/env python3
"""Benchmark (not a test): design time of a 2 s, 1 kHz trajectory per method, and a compare run.

Each design is repeated (timeit-style) and the median is reported with its ratio to the
positive ZV shaper measured in the same run.  Then one full ``zvshape compare`` (tables,
scans, plots) is timed.
"""

import argparse
import os
import statistics
import sys
import tempfile
import time
import timeit

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from zvshape_ros.shaping import METHODS, Mode, design_move  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--no-compare", action="store_true")
    a = ap.parse_args()
    cases = [("versine", 0.2, METHODS),
             # a crane's light damping with the fast trapezium: the closed form needs its
             # local-piece variant here (the one-sided one cancels)
             ("trapezium", 0.01, ("zv", "proposed", "proposed_robust"))]
    for unshaped, zeta, names in cases:
        mode = Mode(1.0, zeta)
        times = {}
        for name in names:
            # 2 s total; proposed_robust needs 2/f_d >= 2 s, so it gets t_a = 0.5 s instead
            kw = {"unshaped_duration": 0.5} if name == "proposed_robust" else {"duration": 2.0}
            fn = lambda: design_move(name, unshaped=unshaped, use="velocity", modes=mode,
                                     rate=1000.0, **kw)
            fn()  # warm caches (EI / negative-ZV solutions)
            times[name] = statistics.median(timeit.repeat(fn, number=1, repeat=a.repeat))
        ref = times["zv"]
        print(f"design of a 2 s, 1 kHz velocity command, {unshaped}, f0 = 1 Hz, zeta = {zeta:g} "
              f"(median of {a.repeat})")
        for name, t in times.items():
            print(f"  {name:<18} {1e3 * t:8.2f} ms   {t / ref:6.2f} x zv")
    if not a.no_compare:
        from zvshape_ros.cli import compare

        p = argparse.ArgumentParser()
        compare.add_arguments(p)
        with tempfile.TemporaryDirectory() as d:
            args = p.parse_args(["--out", d])
            t0 = time.perf_counter()
            with open(os.devnull, "w") as null:
                old, sys.stdout = sys.stdout, null
                try:
                    compare.run(args)
                finally:
                    sys.stdout = old
            print(f"full compare run: {time.perf_counter() - t0:.1f} s wall")


if __name__ == "__main__":
    main()
