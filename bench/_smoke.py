"""The benchmarks' smoke mode: ``ZVSHAPE_BENCH_SMOKE=1`` (``run_all.py --smoke``).

Each benchmark then runs its whole code path with tiny sizes (a few samples, one repeat,
moves of a fraction of a second), so that a change that breaks it is seen in seconds
(``test/test_bench_smoke.py``). Its figures mean nothing then.
"""

import os

VARIABLE = "ZVSHAPE_BENCH_SMOKE"
SMOKE = os.environ.get(VARIABLE, "") not in ("", "0")


def size(full, smoke):
    """``smoke`` in smoke mode, else ``full``."""
    return smoke if SMOKE else full
