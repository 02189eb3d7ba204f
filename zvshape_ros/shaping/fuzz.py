"""A seeded fuzzer of MoveRequest fields, and the check of what a shaper answered to them.

``requests(seed, n)`` yields ``(fields, expected)``: ``fields`` is a dict with exactly the
``MoveRequest`` field names and types (floats, strings, lists of floats), so the same
requests can be sent through the live ``PlanMove`` service or to ``plan_request``
in-process; ``expected`` (an :class:`Expected`) says which fields were corrupted and
whether a refusal is required.  About 30 % are valid (they must be designed), 70 %
invalid or extreme (NaN, inf, 1e308, -0.0, huge sample rates, 50 modes, equal modes, zeta
near 1, megabyte strings, mismatched mode lists, negative durations, unshaped_duration
1e10/1e30, oat_delay 1e308, ...).

``check(fields, expected, outcome, limits)`` lists what is wrong with an answer: a success
with a non-finite sample or beyond a limit, a success where a refusal was required, a
refusal naming a field the fuzzer did not touch, a message without "must be", longer than
MAX_MESSAGE characters or on several lines, an answer slower than the budget, any failure
other than a refusal.

Examples
--------
>>> from zvshape_ros.shaping import fuzz
>>> problems = [p for fields, exp in fuzz.requests(seed=1, n=20)
...             for p in fuzz.check(fields, exp, fuzz.run(fields), budget=float("inf"))]
>>> problems
[]
"""

from __future__ import annotations

import dataclasses
import math
import random
import time

import numpy as np

from zvshape_ros.errors import InputError

from .modes import MEASURED_MODE, Mode
from .request import FLOAT_FIELDS, REQUEST_FIELDS, Defaults, Limits, plan_request
from .shapers import METHODS, oat_gain

#: Longest refusal message accepted (a value echo is at most 80 characters of it).
MAX_MESSAGE = 400
VALID_SHARE = 0.3
_IMPULSE_METHODS = tuple(m for m, r in METHODS.items() if not r.base_power)
_TIMING = frozenset({"duration", "unshaped_duration"})
_MODES = frozenset({"mode_frequencies", "damping_ratios"})


@dataclasses.dataclass(frozen=True)
class Expected:
    """What the fuzzer did to a request.

    Attributes
    ----------
    category : str
        "valid", or the kind of corruption (e.g. "non_finite", "equal_modes").
    fields : frozenset of str
        The fields a refusal may name (the corrupted ones); empty for valid requests.
    must_refuse : bool
        True if no correct shaper may design it; False for valid and merely extreme ones.
    """

    category: str
    fields: frozenset = frozenset()
    must_refuse: bool = False

    @property
    def valid(self):
        return self.category == "valid"


@dataclasses.dataclass
class Outcome:
    """A shaper's answer, however it was obtained (in-process or over the service).

    Attributes
    ----------
    success : bool
    field : str or None
        The field a refusal names (``field_of(message)`` for a service answer).
    message : str
    t, position, velocity, acceleration : array_like or None
        A success's arrays; ``position`` is the absolute carriage position (m).
    rate : float or None
        Sample rate of the arrays (Hz).
    elapsed : float or None
        Seconds from request to answer.
    error : str or None
        A failure that is not a refusal (an exception, a dead process), in words.
    """

    success: bool
    field: str | None = None
    message: str = ""
    t: object = None
    position: object = None
    velocity: object = None
    acceleration: object = None
    rate: float | None = None
    elapsed: float | None = None
    error: str | None = None


def field_of(message):
    """The field a refusal message names: the text before its first " = "."""
    return message.split(" = ", 1)[0].strip() if " = " in message else None


def run(fields, defaults=None, limits=None):
    """``plan_request`` in-process, timed, as an Outcome (never raises)."""
    start = time.perf_counter()
    try:
        plan = plan_request(fields, defaults, limits)
    except InputError as err:
        return Outcome(False, err.field, str(err), elapsed=time.perf_counter() - start)
    except Exception as err:  # noqa: BLE001 - a crash is what the check reports
        return Outcome(False, message=str(err)[:MAX_MESSAGE], elapsed=time.perf_counter() - start,
                       error=f"{type(err).__name__}: {str(err)[:200]}")
    tr = plan.trajectory
    return Outcome(True, t=tr.t, position=plan.absolute_position, velocity=tr.velocity,
                   acceleration=tr.acceleration, rate=tr.rate,
                   elapsed=time.perf_counter() - start)


def check(fields, expected, outcome, limits=None, budget=2.0):
    """Problems with ``outcome`` as the answer to ``fields`` (an empty list if none).

    Parameters
    ----------
    fields : dict
        The request.
    expected : Expected
    outcome : Outcome
    limits : Limits, optional
        The limits the shaper applied (default ``Limits()``).
    budget : float
        Longest answer time allowed (s); not checked when ``outcome.elapsed`` is None.

    Returns
    -------
    list of str
    """
    limits = Limits() if limits is None else limits
    out = []
    tag = f"[{expected.category}]"
    if outcome.elapsed is not None and outcome.elapsed > budget:
        out.append(f"{tag} answered after {outcome.elapsed:.2f} s > {budget:g} s")
    if outcome.error is not None:
        return out + [f"{tag} failed: {outcome.error}"]
    if not outcome.success:
        msg = outcome.message or ""
        field = outcome.field if outcome.field is not None else field_of(msg)
        base = (field or "").split("[", 1)[0]
        if base not in expected.fields:
            out.append(f"{tag} refusal names {field!r}; the fuzzer corrupted "
                       f"{sorted(expected.fields) or 'nothing'}: {msg[:160]}")
        if "must be" not in msg:
            out.append(f"{tag} refusal without 'must be': {msg[:160]}")
        if len(msg) > MAX_MESSAGE:
            out.append(f"{tag} refusal of {len(msg)} characters > {MAX_MESSAGE}")
        if "\n" in msg:
            out.append(f"{tag} refusal on several lines: {msg[:160]!r}")
        return out
    if expected.must_refuse:
        out.append(f"{tag} designed although {sorted(expected.fields)} are invalid")
    arrays = {k: np.asarray(getattr(outcome, k), dtype=float)
              for k in ("t", "position", "velocity", "acceleration")}
    for name, a in arrays.items():
        if a.ndim != 1 or not len(a):
            return out + [f"{tag} {name} is not a non-empty 1-D array"]
        if not np.all(np.isfinite(a)):
            out.append(f"{tag} {name} has {int(np.sum(~np.isfinite(a)))} non-finite samples")
    if out:
        return out
    t, p, v, a = (arrays[k] for k in ("t", "position", "velocity", "acceleration"))
    rate = outcome.rate or (1.0 / (t[1] - t[0]) if len(t) > 1 else None)
    if len(t) > limits.max_samples:
        out.append(f"{tag} {len(t)} samples > max_samples {limits.max_samples}")
    if rate and rate > limits.max_sample_rate * (1 + 1e-9):
        out.append(f"{tag} sample rate {rate:g} Hz > max_sample_rate")
    step = 1.0 / rate if rate else 0.0
    if t[-1] - t[0] > limits.max_duration + step + 1e-9:
        out.append(f"{tag} lasts {t[-1] - t[0]:.4g} s > max_duration {limits.max_duration:g} s")
    if np.min(p) < limits.stroke_min - 1e-9 or np.max(p) > limits.stroke_max + 1e-9:
        out.append(f"{tag} reaches [{np.min(p):.4g}, {np.max(p):.4g}] m outside the stroke")
    tol = 1 + 1e-6
    if np.max(np.abs(v)) > limits.max_velocity * tol:
        out.append(f"{tag} peak velocity {np.max(np.abs(v)):.4g} m/s > max_velocity")
    if np.max(np.abs(a)) > limits.max_acceleration * tol:
        out.append(f"{tag} peak acceleration {np.max(np.abs(a)):.4g} m/s^2 > max_acceleration")
    if rate and len(v) > 1:
        # independent of the reported acceleration: the streamed velocity's steps
        dv = float(np.max(np.abs(np.diff(v)))) * rate
        if dv > limits.max_acceleration * tol:
            out.append(f"{tag} the velocity steps by {dv:.4g} m/s^2 between samples "
                       "> max_acceleration")
        if limits.end_at_rest:
            ends = max(abs(v[0]), abs(v[-1])) * rate
            if ends > limits.max_acceleration * tol:
                out.append(f"{tag} starts or ends {ends:.4g} m/s^2 away from rest")
    return out


# --------------------------------------------------------------------------- requests
def requests(seed, n, limits=None):
    """``n`` seeded (fields, Expected) pairs, about 30 % valid.

    Parameters
    ----------
    seed : int
    n : int
    limits : Limits, optional
        The limits the valid requests must respect (default ``Limits()``: valid requests
        are drawn well inside the defaults, so tighter limits may refuse some).

    Yields
    ------
    (dict, Expected)
    """
    limits = Limits() if limits is None else limits
    rng = random.Random(seed)
    kinds, weights = zip(*((k, w) for k, (w, _) in _CORRUPTIONS.items()))
    for _ in range(n):
        if rng.random() < VALID_SHARE:
            yield _valid(rng, limits), Expected("valid")
            continue
        kind = rng.choices(kinds, weights)[0]
        fields, corrupted, must = _CORRUPTIONS[kind][1](rng, limits)
        yield fields, Expected(kind, frozenset(corrupted), must)


#: Methods whose impulses alternate in sign and grow as 5^n or 3^n with n modes (eq. 23):
#: their valid requests keep to two modes and smooth unshaped functions.
_NEGATIVE = ("zv_negative", "zv_negative_unity")


def _modes_for(rng, method, count=None):
    count = rng.choice((0, 1, 1, 1, 2, 2, 3)) if count is None else count
    if METHODS[method].max_modes is not None:
        count = min(count, METHODS[method].max_modes)
    if method in _NEGATIVE:
        count = min(count, 2)
    zmax = min(0.3, METHODS[method].max_damping_ratio)
    freqs = []
    while len(freqs) < count:
        f = math.exp(rng.uniform(math.log(0.5), math.log(3.0)))
        if all(abs(f - g) > 0.15 * g for g in freqs):
            freqs.append(f)
    return freqs, [rng.uniform(0.0, zmax) for _ in freqs]


def _kernel_length(method, freqs, zetas, oat):
    modes = [Mode.from_damped(f, z) for f, z in zip(freqs, zetas)] or list(Defaults().modes)
    rec = METHODS[method]
    return sum(rec.min_duration(m, base="pulse", delay=oat) for m in modes), modes


def _valid(rng, limits, method=None, freqs=None, zetas=None):
    """A request inside the default limits with margins (every one must be designed)."""
    method = rng.choice(tuple(METHODS)) if method is None else method
    if freqs is None:
        freqs, zetas = _modes_for(rng, method)
    use = "displacement" if rng.random() < 0.2 and method not in _NEGATIVE else "velocity"
    choices = ["versine", "double_harmonic"] + (
        ["trapezium"] if use == "velocity" and method not in _NEGATIVE else [])
    if use == "velocity" and METHODS[method].base_power:
        choices.append("pulse")  # continuous velocity with a regular kernel
    unshaped = rng.choice(choices)
    oat = 0.0
    if method == "oat" and rng.random() < 0.5:
        modes = [Mode.from_damped(f, z) for f, z in zip(freqs, zetas)] or list(Defaults().modes)
        for _ in range(20):  # a delay whose filter is well conditioned on every mode
            oat = rng.uniform(0.12, 0.3) / rng.choice(modes).f0
            if all(oat_gain(m, oat) > 0.3 for m in modes):
                break
        else:
            oat = 0.0
    L, _ = _kernel_length(method, freqs, zetas, oat or None)
    ta = rng.uniform(1.0, 4.0)
    start = rng.uniform(0.15, 0.35)
    sign = rng.choice((-1.0, 1.0))
    distance = sign * (rng.uniform(0.02, 0.12) if use == "velocity" else rng.uniform(0.02, 0.08))
    fields = dict(REQUEST_FIELDS)
    fields.update(distance=distance, method=rng.choice((method, method, "")) if method ==
                  Defaults().method else method, unshaped=unshaped, use=use,
                  mode_frequencies=[float(f) for f in freqs],
                  damping_ratios=[float(z) for z in zetas], oat_delay=float(oat),
                  start_position=start)
    if rng.random() < 0.5:
        fields["duration"] = L + ta
    else:
        fields["unshaped_duration"] = ta
    if rng.random() < 0.4:
        fields["sample_rate"] = float(rng.choice((200.0, 500.0, 1000.0, 2000.0)))
    for k in ("mode_frequencies", "damping_ratios"):
        fields[k] = list(fields[k])
    return fields


def _timing_field(fields):
    return "duration" if fields["duration"] else "unshaped_duration"


def _c_non_finite(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(FLOAT_FIELDS)
    f[name] = rng.choice((math.nan, math.inf, -math.inf))
    return f, {name}, True


def _c_huge(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(FLOAT_FIELDS)
    f[name] = rng.choice((1e308, -1e308, 1e30, -1e30, 1e10))
    return f, {name}, True


def _c_negative(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(("duration", "unshaped_duration", "oat_delay", "sample_rate"))
    f[name] = -rng.choice((1.0, 1e-9, 5e-324, 1e3))
    return f, {name}, True


def _c_negative_zero(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(FLOAT_FIELDS)
    f[name] = -0.0
    # 0 selects a default, which may move the refusal to a field that depends on it
    related = {"duration": _TIMING, "unshaped_duration": _TIMING, "oat_delay": _TIMING,
               "start_position": {"distance"}}
    return f, {name} | set(related.get(name, ())), False


def _c_sample_rate_huge(rng, limits):
    f = _valid(rng, limits)
    f["sample_rate"] = rng.choice((limits.max_sample_rate * 1.0001, 1e6, 1e7, 1e9))
    return f, {"sample_rate"}, True


def _c_sample_rate_low(rng, limits):
    f = _valid(rng, limits)
    fmax = max(f["mode_frequencies"] or [m.fd for m in Defaults().modes])
    f["sample_rate"] = rng.choice((20 * fmax * rng.uniform(0.05, 0.95), 1e-300, 1.0))
    return f, {"sample_rate"}, True


def _c_many_modes(rng, limits):
    f = _valid(rng, limits)
    count = rng.choice((limits.max_modes + 1, 8, 50, 1000))
    f["mode_frequencies"] = [1.0 + 0.1 * k for k in range(count)]
    f["damping_ratios"] = [0.1] * count
    return f, _MODES, True


def _c_mismatched(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(tuple(_MODES))
    if f[name] and rng.random() < 0.5:
        f[name] = f[name][:-1]
    else:
        f[name] = f[name] + [0.1 if name == "damping_ratios" else 2.5]
    if len(f["mode_frequencies"]) == len(f["damping_ratios"]):  # both emptied: force it
        f["damping_ratios"] = f["damping_ratios"] + [0.1]
    return f, _MODES, True


def _with_modes(rng, limits):
    f = _valid(rng, limits)
    if not f["mode_frequencies"]:
        f["mode_frequencies"], f["damping_ratios"] = [MEASURED_MODE.fd], [MEASURED_MODE.zeta]
    return f


def _c_bad_frequency(rng, limits):
    f = _with_modes(rng, limits)
    k = rng.randrange(len(f["mode_frequencies"]))
    f["mode_frequencies"][k] = rng.choice((math.nan, math.inf, -math.inf, 0.0, -0.0, -1.42,
                                            1e308, 1e6, 5e-324))
    return f, {"mode_frequencies"}, True


def _c_bad_damping(rng, limits):
    f = _with_modes(rng, limits)
    k = rng.randrange(len(f["damping_ratios"]))
    f["damping_ratios"][k] = rng.choice((math.nan, math.inf, 1.0, 1.5, -0.1, -1e-300, 0.999999,
                                          0.9999, 1e308))
    return f, {"damping_ratios"}, True


def _c_high_damping(rng, limits):
    method = rng.choice(tuple(METHODS))
    top = METHODS[method].max_damping_ratio
    freqs, zetas = _modes_for(rng, method, count=1)
    zetas = [rng.uniform(top - 0.05, top)]
    f = _valid(rng, limits, method, freqs, zetas)
    return f, _MODES | _TIMING | {"distance", "unshaped"}, False


def _c_equal_modes(rng, limits):
    method = rng.choice(tuple(m for m, r in METHODS.items() if r.max_modes is None))
    f0, z0 = _modes_for(rng, method, count=1)
    count = rng.choice((2, 2, 3, 4))
    f = _valid(rng, limits, method, f0 * count, z0 * count)
    # a repeated mode lengthens the kernel and may raise the peaks beyond the limits
    return f, _MODES | _TIMING | {"distance", "unshaped"}, False


def _c_near_equal_modes(rng, limits):
    method = rng.choice(tuple(m for m, r in METHODS.items() if r.max_modes is None))
    f0, z0 = _modes_for(rng, method, count=1)
    eps = rng.choice((1e-14, 1e-12, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2))
    freqs = [f0[0], f0[0] * (1 + eps)]
    zetas = [z0[0], min(z0[0] * (1 + eps), METHODS[method].max_damping_ratio)]
    f = _valid(rng, limits, method, freqs, zetas)
    return f, _MODES | _TIMING | {"distance", "unshaped"}, False


def _c_huge_string(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(("method", "unshaped", "use"))
    size = rng.choice((33, 100, 10_000, 1_000_000))
    # (no NUL: a ROS string field is a C string and would arrive cut at the first one)
    f[name] = rng.choice(("x", "proposed", "é", "\t")) * size
    return f, {name}, True


def _c_unknown_name(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(("method", "unshaped", "use"))
    f[name] = rng.choice(("jerk", "ZV", " proposed", "proposed\n", "velocity\t", "\U0001F600",
                          "None", "0", "versine ", "oat;rm -rf"))
    return f, {name}, True


def _c_unshaped_duration_huge(rng, limits):
    f = _valid(rng, limits)
    f["duration"] = 0.0
    L, _ = _kernel_length(_method(f), f["mode_frequencies"], f["damping_ratios"],
                          f["oat_delay"] or None)
    f["unshaped_duration"] = rng.choice((1e10, 1e30, 1e308, limits.max_duration + 1.0,
                                         limits.max_duration - L + 0.5))
    return f, {"unshaped_duration"}, True


def _method(f):
    return f["method"] or Defaults().method


def _c_duration_bad(rng, limits):
    f = _valid(rng, limits)
    f["unshaped_duration"] = 0.0
    L, _ = _kernel_length(_method(f), f["mode_frequencies"], f["damping_ratios"],
                          f["oat_delay"] or None)
    f["duration"] = rng.choice((limits.max_duration + 0.5, 40.7, 1e6, L * rng.uniform(0.0, 0.99)))
    if f["duration"] == 0.0:
        f["duration"] = L * 0.5
    return f, {"duration"}, True


def _c_both_durations(rng, limits):
    f = _valid(rng, limits)
    L, _ = _kernel_length(_method(f), f["mode_frequencies"], f["damping_ratios"],
                          f["oat_delay"] or None)
    ta = rng.uniform(1.0, 3.0)
    f["duration"], f["unshaped_duration"] = L + ta, ta + rng.choice((0.5, -0.5, 1e-6))
    return f, _TIMING, True


def _c_oat_delay_bad(rng, limits):
    f = _valid(rng, limits, method="oat") if rng.random() < 0.8 else _valid(rng, limits)
    modes = [Mode.from_damped(a, b) for a, b in zip(f["mode_frequencies"], f["damping_ratios"])] \
        or list(Defaults().modes)
    f["oat_delay"] = rng.choice((1e308, 1e10, limits.max_duration / 2 + 1, 1e-9, 1e-4,
                                 1.0 / modes[0].fd, 2.0 / modes[0].fd))
    return f, {"oat_delay"}, True


def _c_distance_bad(rng, limits):
    f = _valid(rng, limits)
    if f["use"] == "velocity" and rng.random() < 0.6:
        room = (limits.stroke_max - f["start_position"], limits.stroke_min - f["start_position"])
        f["distance"] = rng.choice(room) * rng.uniform(1.01, 3.0)
    else:
        f["distance"] = rng.choice((0.0, -0.0))
    return f, {"distance"}, True


def _c_start_bad(rng, limits):
    f = _valid(rng, limits)
    f["start_position"] = rng.choice((limits.stroke_min - 0.01, limits.stroke_max + 1e-6, 1e3,
                                      -1e3))
    return f, {"start_position"}, True


def _c_acceleration_use(rng, limits):
    f = _valid(rng, limits)
    f["use"] = "acceleration"
    f["velocity_change"] = rng.choice((0.0, 0.05, 0.115, -0.3, 1e-3))
    if f["unshaped"] == "pulse":
        f["unshaped"] = "versine"
    return f, {"use", "velocity_change", "distance"} | _TIMING, False


def _c_pulse_velocity(rng, limits):
    f = _valid(rng, limits, method=rng.choice(_IMPULSE_METHODS))
    f["use"], f["unshaped"] = "velocity", "pulse"
    return f, {"unshaped"}, False


def _c_unused_field(rng, limits):
    f = _valid(rng, limits)
    if f["method"] != "oat" and rng.random() < 0.5:
        f["oat_delay"] = rng.uniform(0.01, 1.0)
        return f, {"oat_delay"}, True
    f["use"] = rng.choice(("velocity", "displacement"))
    if f["use"] == "displacement" and f["unshaped"] in ("pulse", "trapezium"):
        f["unshaped"] = "versine"
    f["velocity_change"] = rng.choice((0.1, -0.5, 5e-324))
    return f, {"velocity_change"}, True


def _c_tiny(rng, limits):
    f = _valid(rng, limits)
    name = rng.choice(("distance", "duration", "unshaped_duration", "sample_rate", "oat_delay"))
    f[name] = rng.choice((5e-324, 1e-300, 1e-12))
    return f, {name}, False


def _c_empty(rng, limits):
    f = dict(REQUEST_FIELDS)
    f["mode_frequencies"], f["damping_ratios"] = [], []
    return f, {"distance", "duration"}, True


def _c_fast(rng, limits):
    f = _valid(rng, limits)
    L, _ = _kernel_length(_method(f), f["mode_frequencies"], f["damping_ratios"],
                          f["oat_delay"] or None)
    ta = rng.choice((0.005, 0.02, 0.05))
    if f["duration"]:
        f["duration"] = L + ta
    else:
        f["unshaped_duration"] = ta
    if f["use"] == "velocity":
        f["distance"] = math.copysign(
            min(abs(f["distance"]) * 3, 0.9 * (limits.stroke_max - f["start_position"])
                if f["distance"] > 0 else 0.9 * (f["start_position"] - limits.stroke_min)),
            f["distance"])
    return f, _TIMING | {"distance", "unshaped"}, False


#: kind -> (weight, generator(rng, limits) -> (fields, corrupted fields, must_refuse))
_CORRUPTIONS = {
    "non_finite": (10, _c_non_finite), "huge": (8, _c_huge), "negative": (5, _c_negative),
    "negative_zero": (4, _c_negative_zero), "sample_rate_huge": (4, _c_sample_rate_huge),
    "sample_rate_low": (3, _c_sample_rate_low), "many_modes": (4, _c_many_modes),
    "mismatched": (4, _c_mismatched), "bad_frequency": (5, _c_bad_frequency),
    "bad_damping": (5, _c_bad_damping), "high_damping": (3, _c_high_damping),
    "equal_modes": (4, _c_equal_modes), "near_equal_modes": (4, _c_near_equal_modes),
    "huge_string": (4, _c_huge_string), "unknown_name": (3, _c_unknown_name),
    "unshaped_duration_huge": (4, _c_unshaped_duration_huge), "duration_bad": (3, _c_duration_bad),
    "both_durations": (2, _c_both_durations), "oat_delay_bad": (4, _c_oat_delay_bad),
    "distance_bad": (3, _c_distance_bad), "start_bad": (2, _c_start_bad),
    "acceleration_use": (3, _c_acceleration_use), "pulse_velocity": (3, _c_pulse_velocity),
    "unused_field": (3, _c_unused_field), "tiny": (2, _c_tiny), "empty": (1, _c_empty),
    "fast": (3, _c_fast),
}
