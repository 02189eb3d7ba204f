"""2,500 seeded fuzz requests through plan_request in-process: every answer checked.

About 30 % are valid (each must be designed within the limits), 70 % invalid or extreme
(``shaping.fuzz``); a refusal must name a field the fuzzer corrupted, say "must be" and
stay short.  The counts below keep the test from passing vacuously: every main kind of
corruption occurs and is refused by the field it corrupted.
"""

import collections
import warnings

import pytest

from zvshape_ros.shaping import fuzz

SEED, N = 8, 2500


@pytest.fixture(scope="module")
def answers():
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow or fsolve warning is a defect too
        for fields, expected in fuzz.requests(SEED, N):
            out.append((fields, expected, fuzz.run(fields)))
    return out


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_no_problem_in_2500_requests(answers):
    problems = [p for fields, expected, outcome in answers
                for p in fuzz.check(fields, expected, outcome, budget=2.0)]
    assert problems == [], "\n".join(problems[:20])


@pytest.mark.slow
def test_the_fuzz_is_not_vacuous(answers):
    kinds = collections.Counter(e.category for _, e, _ in answers)
    assert 0.25 < kinds["valid"] / N < 0.35
    designed = sum(o.success for _, e, o in answers if e.valid)
    assert designed == kinds["valid"]  # every valid request is designed
    refused = collections.Counter(o.field.split("[")[0] for _, e, o in answers
                                  if not o.success and o.field)
    for field in ("distance", "velocity_change", "duration", "unshaped_duration", "method",
                  "unshaped", "use", "mode_frequencies", "damping_ratios", "oat_delay",
                  "sample_rate", "start_position"):
        assert refused[field] > 0, field
    # every corruption that must be refused occurs and is refused
    for kind in ("non_finite", "huge", "negative", "sample_rate_huge", "many_modes",
                 "mismatched", "bad_frequency", "bad_damping", "huge_string",
                 "unshaped_duration_huge", "oat_delay_bad"):
        answered = [o for _, e, o in answers if e.category == kind]
        assert answered and not any(o.success for o in answered), kind
    # and the extreme ones that a correct shaper designs are designed
    for kind in ("equal_modes", "near_equal_modes"):
        answered = [o for _, e, o in answers if e.category == kind]
        assert answered and sum(o.success for o in answered) > 0.9 * len(answered), kind


def test_requests_are_seeded_and_message_typed():
    a = list(fuzz.requests(3, 50))
    b = list(fuzz.requests(3, 50))
    assert [repr(f) for f, _ in a] == [repr(f) for f, _ in b]
    for fields, _ in a:
        assert set(fields) == set(fuzz.REQUEST_FIELDS)
        for name in fuzz.FLOAT_FIELDS:
            assert type(fields[name]) is float, name
        for name in ("method", "unshaped", "use"):
            assert isinstance(fields[name], str)
        for name in ("mode_frequencies", "damping_ratios"):
            assert isinstance(fields[name], list) and all(type(v) is float for v in fields[name])


def test_check_catches_what_it_should():
    fields, expected = next((f, e) for f, e in fuzz.requests(1, 200) if e.category == "non_finite")
    # a success where a refusal was required, with a NaN sample
    bad = fuzz.Outcome(True, t=[0.0, 0.001], position=[0.0, float("nan")], velocity=[0.0, 0.0],
                       acceleration=[0.0, 0.0], rate=1000.0)
    problems = fuzz.check(fields, expected, bad)
    assert any("designed although" in p for p in problems)
    assert any("non-finite" in p for p in problems)
    wrong = fuzz.Outcome(False, message="color = 1: is wrong\n" + "x" * 500)
    problems = fuzz.check(fields, expected, wrong)
    assert any("refusal names 'color'" in p for p in problems)
    assert any("without 'must be'" in p for p in problems)
    assert any("characters" in p for p in problems) and any("several lines" in p for p in problems)
    assert fuzz.check(fields, expected, fuzz.Outcome(False, error="MemoryError"))
    assert fuzz.field_of("sample_rate = 1e7: must be <= 10000 Hz") == "sample_rate"
