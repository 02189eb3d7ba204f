"""The shaper survives anything a client sends: seeded fuzzed PlanMove requests through the
live service (2,000 in ``make test``, 10,000 in ``make soak``).

Before: 10,000 requests (30 % valid, 70 % invalid or extreme) killed the shaper process 51
times and it answered success to 13 invalid ones. Every answer is checked by
:func:`zvshape_ros.shaping.fuzz.check` (finite samples, within every limit, a refusal
names the field the fuzzer corrupted and says "must be"); the process must live.
"""

import math
import time
from collections import Counter

import numpy as np
import pytest

from helpers import SOAK, spin_until
from zvshape_ros import names
from zvshape_ros.nodes.parameters import defaults

pytestmark = [pytest.mark.ros, pytest.mark.fuzz]


def _outcome(response, elapsed):
    from zvshape_ros.shaping import fuzz

    if not response.success:
        return fuzz.Outcome(False, fuzz.field_of(response.message), response.message,
                            elapsed=elapsed)
    pts = response.trajectory.points
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in pts])
    return fuzz.Outcome(True, t=t, position=np.array([p.positions[0] for p in pts]),
                        velocity=np.array([p.velocities[0] for p in pts]),
                        acceleration=np.array([p.accelerations[0] for p in pts]),
                        rate=response.sample_rate, elapsed=elapsed)


@pytest.mark.timeout(3600 if SOAK else 900)
def test_fuzzed_requests_through_the_service_are_all_answered_correctly(suite):
    from zvshape_interfaces.srv import PlanMove
    from zvshape_ros.nodes.shaper.node import LIMIT_PARAMS
    from zvshape_ros.shaping import fuzz
    from zvshape_ros.shaping.request import Limits

    n = 10_000 if SOAK else 2_000
    suite.start(nodes=("shaper",))
    shaper_defaults = defaults(names.SHAPER_NODE)
    limits = Limits(**{k: shaper_defaults[k] for k in LIMIT_PARAMS})
    problems, categories, slowest = [], Counter(), 0.0
    in_flight = []   # (future, fields, expected, sent)
    requests = fuzz.requests(seed=2026, n=n, limits=limits)

    def collect(entry):
        nonlocal slowest
        future, fields, expected, sent = entry
        elapsed = time.monotonic() - sent
        slowest = max(slowest, elapsed)
        outcome = _outcome(future.result(), elapsed)
        categories[(expected.category, outcome.success)] += 1
        problems.extend(fuzz.check(fields, expected, outcome, limits, budget=math.inf))

    for fields, expected in requests:
        request = PlanMove.Request()
        for key, value in fields.items():
            setattr(request.move, key, value)
        in_flight.append((suite.plan_client.call_async(request), fields, expected,
                          time.monotonic()))
        while len(in_flight) >= 2:         # two designs at once: the shaper's two workers
            assert spin_until(suite.node, lambda: in_flight[0][0].done(), 60.0), \
                f"no answer within 60 s to {in_flight[0][1]}"
            collect(in_flight.pop(0))
        assert suite.procs["shaper"].alive(), suite.procs["shaper"].output()[-3000:]
    for entry in in_flight:
        assert spin_until(suite.node, entry[0].done, 60.0)
        collect(entry)
    assert suite.procs["shaper"].alive()
    print(f"\n{n} fuzzed requests, slowest answer {slowest:.2f} s; (category, designed): "
          f"{dict(sorted(categories.items()))}")
    assert not problems, "\n".join(problems[:20])
    assert sum(c for (cat, ok), c in categories.items() if cat == "valid" and ok) > 0.2 * n
    assert sum(c for (cat, ok), c in categories.items() if not ok) > 0.5 * n
