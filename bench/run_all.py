"""`make bench`: run every benchmark in its own process and print their figures.

Benchmarks report figures and ratios against baselines measured in the same run; they
assert nothing (tests never assert timings). DDS stays on loopback (zvshape_ros.rosenv).
``--smoke`` runs each in its smoke mode (tiny sizes, see _smoke.py): does every one still run?
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ("bench_cli.py", "bench_filter.py", "bench_shaping.py", "bench_rig.py", "bench_bags.py", "bench_decode.py", "bench_analyze.py",
           "bench_player.py", "bench_ticks.py", "bench_memory.py", "bench_soak.py",
           "bench_two_mode.py", "bench_controller.py", "bench_view.py", "bench_two_hosts.py",
           "bench_sim_clock.py", "bench_reader_death.py", "bench_many_clients.py")


def main(argv=None):
    from _smoke import VARIABLE
    from zvshape_ros import rosenv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true",
                        help="each benchmark with tiny sizes (its figures mean nothing)")
    args = parser.parse_args(argv)
    rosenv.apply()
    env = rosenv.child_env()
    if args.smoke:
        env[VARIABLE] = "1"
    failed = []
    for name in BENCHES:
        print(f"\n===== {name} =====", flush=True)
        t0 = time.monotonic()
        code = subprocess.call([sys.executable, str(HERE / name)], env=env, cwd=HERE.parent)
        print(f"===== {name}: {time.monotonic() - t0:.1f} s, exit {code} =====", flush=True)
        if code:
            failed.append(name)
    if failed:
        print(f"\nbenchmarks that failed to run: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
