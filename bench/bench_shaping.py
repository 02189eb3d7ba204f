#!/usr/bin/env python3
"""Benchmark (not a test): design time of a 2 s, 1 kHz trajectory per method, the request
fuzz throughput, the slowest requests the limits allow, and a compare run.

Each design is repeated (timeit-style) and the median is reported with its ratio to the
positive ZV shaper measured in the same run.  The fuzz pushes ``--fuzz`` seeded requests
(``shaping.fuzz``: 30 % valid, 70 % invalid or extreme) through ``plan_request`` and
reports requests per second and the slowest request; the budget is 2 s per request.  Then
one full ``zvshape compare`` (tables, scans, plots) is timed.
"""

import argparse
import os
import statistics
import sys
import tempfile
import time
import timeit

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from _smoke import SMOKE, size  # noqa: E402
from zvshape_ros.shaping import METHODS, Mode, design_move  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=size(7, 1))
    ap.add_argument("--no-compare", action="store_true")
    ap.add_argument("--fuzz", type=int, default=size(2000, 20), metavar="N",
                    help="fuzz requests through plan_request (0: skip)")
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
    if a.fuzz:
        fuzz_figures(a.fuzz)
        slowest_requests()
    if not a.no_compare:
        from zvshape_ros.cli import compare

        p = argparse.ArgumentParser()
        compare.add_arguments(p)
        with tempfile.TemporaryDirectory() as d:
            args = p.parse_args(["--out", d] + (["--no-scan"] if SMOKE else []))
            t0 = time.perf_counter()
            with open(os.devnull, "w") as null:
                old, sys.stdout = sys.stdout, null
                try:
                    compare.run(args)
                finally:
                    sys.stdout = old
            print(f"full compare run: {time.perf_counter() - t0:.1f} s wall")


def fuzz_figures(n, seed=0):
    """Fuzz throughput: requests per second and the slowest request (wall and CPU)."""
    from zvshape_ros.shaping import fuzz

    reqs = list(fuzz.requests(seed, n))
    slowest = (0.0, "", 0.0)
    problems = designed = 0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for fields, expected in reqs:
        c = time.process_time()
        outcome = fuzz.run(fields)
        slowest = max(slowest, (outcome.elapsed, expected.category, time.process_time() - c))
        problems += len(fuzz.check(fields, expected, outcome))
        designed += outcome.success
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    print(f"fuzz: {n} requests (seed {seed}; {designed} designed, {n - designed} refused) in "
          f"{wall:.1f} s wall, {cpu:.1f} s CPU: {n / wall:.0f} requests/s; problems {problems}")
    print(f"  slowest request: {1e3 * slowest[0]:.1f} ms wall ({1e3 * slowest[2]:.1f} ms CPU), "
          f"{slowest[1]}; budget 2000 ms")


def slowest_requests():
    """The heaviest requests the default limits allow, and the formerly slow robust ones."""
    from zvshape_ros.shaping.request import plan_request

    four = dict(mode_frequencies=[1.42, 3.1, 5.3, 7.3], damping_ratios=[0.15, 0.05, 0.02, 0.3])
    cases = [
        ("proposed_robust, 2 modes, 1 kHz, 4 s (was 3.3 s)",
         dict(method="proposed_robust", mode_frequencies=[1.42, 3.1], damping_ratios=[0.15, 0.05],
              distance=0.1, duration=4.0)),
        ("proposed_robust, 3 modes, 1 kHz, 8 s (was ~22-31 s)",
         dict(method="proposed_robust", mode_frequencies=[1.42, 3.1, 5.3],
              damping_ratios=[0.15, 0.05, 0.02], distance=0.1, duration=8.0)),
        ("proposed_robust, 4 modes, 10 kHz, 10 s, displacement (100,001 samples)",
         dict(method="proposed_robust", use="displacement", unshaped="double_harmonic",
              distance=0.1, duration=10.0, sample_rate=10000.0, **four)),
        ("zv_negative, 4 modes, 10 kHz, 10 s, trapezium velocity (81 impulses)",
         dict(method="zv_negative", unshaped="trapezium", distance=0.1, duration=10.0,
              sample_rate=10000.0, **four)),
    ]
    for label, fields in cases:
        runs = []
        for _ in range(size(3, 1)):
            w, c = time.perf_counter(), time.process_time()
            plan_request(fields)
            runs.append((time.perf_counter() - w, time.process_time() - c))
        w, c = min(runs)
        print(f"  {label}: {1e3 * w:.0f} ms wall, {1e3 * c:.0f} ms CPU (best of {len(runs)})")


if __name__ == "__main__":
    main()
