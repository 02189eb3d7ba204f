"""One carriage move from the fields of a ``MoveRequest``: every bound checked first, then
the design, then the carriage limits on the designed arrays (ROS-free).

``plan_request`` is what the shaper node serves.  It answers every request within a
bounded amount of work: all checks that bound the work (sample rate, samples, modes,
durations given *or derived*, the OAT delay, finite numbers everywhere) run before any
array is allocated or any solver runs, and a design is only returned when every sample
is finite and within the carriage's limits.  A refusal is an ``InputError`` whose
``field`` is the ``MoveRequest`` field the client must change (``"mode_frequencies[1]"``,
``"damping_ratios[0]"``, ``"velocity_change"``, ``"oat_delay"``, ...) and whose message
gives the value (at most 80 characters of it), the limit and why.

Decisions
---------
- Equal and near-equal modes are designed, not refused: a repeated mode asks for a
  multiple zero (ZV convolved with itself is ZVD, eq. 23), and the design stays exact for
  any spacing (``statespace`` samples the kernel without partial fractions, and the
  sampled-zero correction counts poles closer than ``design.POLE_MERGE`` once).
- A velocity jump counts as the acceleration it causes in one sample, jump x rate
  (``Trajectory.peak_streamed_acceleration``; ``peak_acceleration``, the figure a
  PlanMove answer reports, is max |acceleration| of the array); a move refused for its jumps names ``unshaped`` (a
  pulse used as velocity or a trapezium used as displacement makes them).
- The carriage starts and ends at rest (``Limits.end_at_rest``): the velocity left at the
  end of a ``use="acceleration"`` move is a step to rest when the player holds the last
  position, so it is held to velocity_change x rate <= max_acceleration.
- Fields that do not apply must be 0: ``velocity_change`` outside ``use="acceleration"``,
  ``oat_delay`` for methods other than ``oat`` (a silently ignored field hides mistakes).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping

from zvshape_ros.errors import InputError

from .design import RATE_FACTOR, USES, Trajectory, design_move
from .limits import Limits, check_limits, check_trajectory  # noqa: F401 - check_limits: re-exported
from .modes import MEASURED_MODE, Mode
from .response import predict
from .shapers import METHODS, oat_delay
from .unshaped import UNSHAPED

#: The MoveRequest fields read here, with the value an absent field takes (the message's).
REQUEST_FIELDS = {"distance": 0.0, "velocity_change": 0.0, "duration": 0.0,
                  "unshaped_duration": 0.0, "method": "", "unshaped": "", "use": "",
                  "mode_frequencies": (), "damping_ratios": (), "oat_delay": 0.0,
                  "sample_rate": 0.0, "start_position": 0.0}
FLOAT_FIELDS = ("distance", "velocity_change", "duration", "unshaped_duration", "oat_delay",
                "sample_rate", "start_position")
#: Longest name accepted in method/unshaped/use (the longest valid one has 17 characters).
MAX_NAME_LENGTH = 32
#: Most kernel impulses a request may need (the product over its modes, eq. 23): four modes
#: of the robust design, the largest kernel max_modes = 4 allows.
MAX_REQUEST_IMPULSES = 256
#: Design-library argument -> MoveRequest field, for errors raised inside design_move.
_LIBRARY_FIELDS = {"rate": "sample_rate", "zeta": "damping_ratios", "fd": "mode_frequencies",
                   "f0": "mode_frequencies", "modes": "mode_frequencies"}


@dataclasses.dataclass(frozen=True)
class Defaults:
    """What a request's empty fields mean (the shaper node's configuration).

    Attributes
    ----------
    method, unshaped, use : str
        For empty ``method``/``unshaped``/``use``.
    sample_rate : float
        For ``sample_rate`` = 0 (Hz).
    modes : tuple of Mode
        For empty ``mode_frequencies`` and ``damping_ratios`` (``MEASURED_MODE``).

    Raises
    ------
    InputError
        Unknown names, a non-positive rate or no modes.
    """

    method: str = "proposed"
    unshaped: str = "versine"
    use: str = "velocity"
    sample_rate: float = 1000.0
    modes: tuple = (MEASURED_MODE,)

    def __post_init__(self):
        for name, valid in (("method", tuple(METHODS)), ("unshaped", UNSHAPED), ("use", USES)):
            if getattr(self, name) not in valid:
                raise InputError(name, getattr(self, name), f"one of {', '.join(valid)}")
        rate = self.sample_rate
        if isinstance(rate, bool) or not isinstance(rate, numbers.Real) or not (
                math.isfinite(rate) and rate > 0):
            raise InputError("sample_rate", rate, "a positive finite number (Hz)")
        object.__setattr__(self, "sample_rate", float(rate))
        modes = tuple(self.modes)
        if not modes or not all(isinstance(m, Mode) for m in modes):
            raise InputError("modes", self.modes, "a non-empty sequence of Mode")
        object.__setattr__(self, "modes", modes)


@dataclasses.dataclass(frozen=True)
class Plan:
    """A designed move within the limits.

    Attributes
    ----------
    trajectory : Trajectory
        Positions relative to ``start_position`` (m).
    modes : tuple of Mode
        The modes designed for (the request's or the defaults).
    predicted : dict
        ``shaping.predict`` of the trajectory on those modes.
    start_position : float
        Carriage position at the start (m).
    """

    trajectory: Trajectory
    modes: tuple
    predicted: dict
    start_position: float = 0.0

    @property
    def absolute_position(self):
        """Carriage positions (m): start_position + trajectory.position."""
        return self.start_position + self.trajectory.position


def plan_request(fields, defaults=None, limits=None):
    """Design the move a MoveRequest asks for, within ``limits``; or refuse it.

    Parameters
    ----------
    fields : mapping or object
        The MoveRequest fields by name (``REQUEST_FIELDS``): a ``MoveRequest`` message, a
        ``SimpleNamespace`` or a dict.  An absent field takes the message's default (0,
        "", []); a dict key that is not a field is refused.  Numbers must be real numbers
        (not bool or str), names strings, the mode lists sequences of numbers.
    defaults : Defaults, optional
        Meaning of empty fields (default ``Defaults()``).
    limits : Limits, optional
        Carriage and work limits (default ``Limits()``).

    Returns
    -------
    Plan

    Raises
    ------
    InputError
        The request is refused; ``field`` names the MoveRequest field to change (with an
        index for the mode lists) and the message says the value, the limit and why.

    Examples
    --------
    >>> plan = plan_request({"distance": 0.16, "duration": 1.5})
    >>> len(plan.trajectory.t), round(float(plan.trajectory.position[-1]), 12)
    (1501, 0.16)
    >>> try:
    ...     plan_request({"distance": 0.16, "duration": 1.5, "sample_rate": 1e7})
    ... except InputError as err:
    ...     print(err.field, "|", err)
    sample_rate | sample_rate = 10000000.0: must be <= 10000 Hz (max_sample_rate)
    """
    defaults = Defaults() if defaults is None else defaults
    limits = Limits() if limits is None else limits
    get = _reader(fields)
    method, unshaped, use = check_names(fields, defaults)
    rec = METHODS[method]
    x = {name: _number(name, get(name)) for name in FLOAT_FIELDS}
    span = limits.stroke_max - limits.stroke_min

    # --- each number on its own ---
    for name in ("duration", "unshaped_duration", "oat_delay", "sample_rate"):
        if x[name] < 0:
            raise InputError(name, x[name], ">= 0 (0 selects the default)")
    if x["sample_rate"] > limits.max_sample_rate:
        raise InputError("sample_rate", x["sample_rate"], f"<= {limits.max_sample_rate:g} Hz "
                         "(max_sample_rate)")
    rate = x["sample_rate"] or defaults.sample_rate
    if rate > limits.max_sample_rate:
        raise InputError("sample_rate", x["sample_rate"], f"given: the default "
                         f"{defaults.sample_rate:g} Hz is above max_sample_rate "
                         f"{limits.max_sample_rate:g} Hz")
    for name in ("duration", "unshaped_duration"):
        if x[name] > limits.max_duration:
            raise InputError(name, x[name], f"<= {limits.max_duration:g} s (max_duration)")
    if x["oat_delay"] and method != "oat":
        raise InputError("oat_delay", x["oat_delay"], f"0 for method {method!r}",
                         "it applies to method 'oat' only")
    if x["oat_delay"] > limits.max_duration / 2:
        raise InputError("oat_delay", x["oat_delay"], f"<= {limits.max_duration / 2:g} s",
                         "the OAT filter lasts 2 T per mode, and the move at most max_duration")
    if not limits.stroke_min <= x["start_position"] <= limits.stroke_max:
        raise InputError("start_position", x["start_position"], "within the stroke "
                         f"[{limits.stroke_min:g}, {limits.stroke_max:g}] m")
    _check_amounts(x, use, rate, limits, span)

    # --- modes ---
    modes, named = _modes(get, defaults, limits, rec, method, rate, x["sample_rate"] > 0)
    oat = None
    if method == "oat":
        oat = x["oat_delay"] or None
        for m in modes:
            oat_delay(m, oat)  # refuses (as oat_delay) a delay whose filter degenerates
    lengths = []
    for k, m in enumerate(modes):
        try:  # (the negative ZV and EI lengths come from their solvers, bounded above)
            lengths.append(rec.min_duration(m, base="pulse", delay=oat))
        except InputError as err:
            if err.field != "zeta":
                raise
            raise InputError(f"damping_ratios[{k}]" if named else "damping_ratios", m.zeta,
                             err.limit, err.detail) from None
    for k, (m, L_k) in enumerate(zip(modes, lengths)):
        if L_k > limits.max_duration:
            field = ("oat_delay" if oat else f"mode_frequencies[{k}]" if named
                     else "mode_frequencies")
            raise InputError(field, oat if oat else round(m.fd, 12),
                             f"such that the {method} shaper fits in max_duration "
                             f"{limits.max_duration:g} s", f"it alone lasts {L_k:.4g} s")
    L = sum(lengths)
    if L > limits.max_duration:
        raise InputError("mode_frequencies", [round(m.fd, 12) for m in modes],
                         f"modes whose {method} shapers together fit in max_duration "
                         f"{limits.max_duration:g} s", f"they last {L:.4g} s (eq. 23)")

    # --- the timing, derived before anything is sampled ---
    dur, ud = x["duration"], x["unshaped_duration"]
    fig6 = use == "acceleration" and not dur and not ud and x["distance"] != 0
    if not dur and not ud and not fig6:
        raise InputError("duration", dur, "> 0, or unshaped_duration > 0",
                         "0 derives the duration from unshaped_duration" +
                         (", or for use='acceleration' from distance (Fig. 6)"
                            if use == "acceleration" else ""))
    if dur:
        tf, source = dur, "duration"
    elif ud:
        tf, source = L + ud, "unshaped_duration"
        if tf > limits.max_duration:
            raise InputError("unshaped_duration", ud, f"<= {limits.max_duration - L:.6g} s",
                             f"the move would last {L:.6g} s of {method} shaper + {ud:g} s = "
                             f"{tf:.6g} s > max_duration {limits.max_duration:g} s")
    else:
        tf, source = None, "distance"
    if tf is not None:
        samples = int(math.ceil(tf * rate - 1e-9)) + 1
        if samples > limits.max_samples:
            field = "sample_rate" if x["sample_rate"] else source
            raise InputError(field, x[field], f"such that the move has at most "
                             f"{limits.max_samples} samples (max_samples)",
                             f"{tf:.6g} s at {rate:g} Hz is {samples} samples")

    kwargs = dict(unshaped=unshaped, use=use, modes=modes, rate=rate, oat_delay=oat,
                  duration=dur or None, unshaped_duration=ud or None,
                  max_duration=limits.max_duration, max_samples=limits.max_samples)
    if use == "acceleration":
        kwargs["velocity_change"] = x["velocity_change"]
        if x["distance"]:
            kwargs["distance"] = x["distance"]
    else:
        kwargs["distance"] = x["distance"]
    try:
        traj = design_move(method, **kwargs)
    except InputError as err:
        raise _as_request_error(err, x) from None
    check_trajectory(traj, x, use, source, method, limits)
    predicted = predict(traj, modes)
    if not all(math.isfinite(v) for v in (predicted["peak_transient"], predicted["residual"])):
        raise InputError("damping_ratios", [m.zeta for m in modes], "ratios whose predicted "
                         "response stays finite")  # pragma: no cover - guarded above
    return Plan(traj, tuple(modes), predicted, x["start_position"])


# --------------------------------------------------------------------------- fields
def _reader(fields):
    if isinstance(fields, Mapping):
        unknown = [k for k in fields if k not in REQUEST_FIELDS]
        if unknown:
            raise InputError(str(unknown[0])[:40], fields[unknown[0]], "a MoveRequest field "
                             f"(one of {', '.join(REQUEST_FIELDS)})")
        return lambda name: fields.get(name, REQUEST_FIELDS[name])
    return lambda name: getattr(fields, name, REQUEST_FIELDS[name])


def _number(field, value, unit=""):
    """A finite float from a real number (bool and str are not numbers here)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(field, value, f"a number{unit}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(field, value, f"a finite number{unit}")
    return v + 0.0  # -0.0 -> 0.0


def _name(get, field, valid, default):
    value = get(field)
    if not isinstance(value, str):
        raise InputError(field, value, "a string")
    if "\x00" in value:
        # A ROS string is a C string: sent as it is, "zv\x00garbage" would arrive as "zv"
        # and "\x00" as "" (the default), so a sender must refuse it before rclpy does.
        raise InputError(field, value, f"one of {', '.join(valid)} (or empty for "
                         f"{default!r})", "it contains a NUL character, where a ROS "
                         "string field ends")
    if len(value) > MAX_NAME_LENGTH or (value and value not in valid):
        raise InputError(field, value, f"one of {', '.join(valid)} (or empty for "
                         f"{default!r})")
    return value or default


def check_names(fields, defaults=None):
    r"""The method, unshaped and use a MoveRequest names, checked before it is sent.

    ``plan_request`` checks them too, but a server never sees a NUL: rclpy sends a
    string up to its first NUL, so ``"zv\x00garbage"`` would be served as ``"zv"`` and
    ``"\x00"`` as the default.  A client calls this on the fields it is about to send.

    Parameters
    ----------
    fields : mapping or object
        MoveRequest fields by name, as for :func:`plan_request` (absent ones are "").
    defaults : Defaults, optional
        What an empty name means (default ``Defaults()``).

    Returns
    -------
    tuple of str
        (method, unshaped, use), an empty name replaced by its default.

    Raises
    ------
    InputError
        A name that is not a string, holds a NUL character, or is not one of the
        spellings; ``field`` is ``"method"``, ``"unshaped"`` or ``"use"``.

    Examples
    --------
    >>> check_names({"method": "zv"})
    ('zv', 'versine', 'velocity')
    >>> try:
    ...     check_names({"method": "zv\x00garbage"})
    ... except InputError as err:
    ...     print(err.field, "|", err.detail)
    method | it contains a NUL character, where a ROS string field ends
    """
    defaults = Defaults() if defaults is None else defaults
    get = _reader(fields)
    return (_name(get, "method", tuple(METHODS), defaults.method),
            _name(get, "unshaped", UNSHAPED, defaults.unshaped),
            _name(get, "use", USES, defaults.use))


def _sequence(field, value, max_len):
    """A list of the values of a float64[] field, refused before it is iterated if long."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__"):
        raise InputError(field, value, "a list of numbers")
    if len(value) > max_len:
        raise InputError(field, value, f"at most {max_len} values (max_modes)",
                         f"{len(value)} given")
    return list(value)


def _check_amounts(x, use, rate, limits, span):
    """distance and velocity_change against the use (before the modes: no work needed)."""
    dy, dv = x["distance"], x["velocity_change"]
    if use != "acceleration" and dv:
        raise InputError("velocity_change", dv, f"0 for use={use!r}",
                         "it applies to use='acceleration' only")
    if use == "velocity":
        if dy == 0:
            raise InputError("distance", dy, "non-zero (m)", "a move of 0 m is no move")
        end = x["start_position"] + dy
        if not limits.stroke_min <= end <= limits.stroke_max:
            lo, hi = limits.stroke_min - x["start_position"], limits.stroke_max - x["start_position"]
            raise InputError("distance", dy, f"within [{lo:.6g}, {hi:.6g}] m from "
                             f"start_position {x['start_position']:g} m",
                             f"the move would end at {end:.6g} m, outside the stroke "
                             f"[{limits.stroke_min:g}, {limits.stroke_max:g}] m")
    elif use == "displacement":
        bound = span * limits.max_duration
        if dy == 0 or abs(dy) > bound:
            raise InputError("distance", dy, f"non-zero and within +-{bound:g} m s",
                             "use='displacement' takes the integral of the position bump; "
                             "a larger one cannot stay in the stroke for max_duration")
    else:
        if dv == 0:
            raise InputError("velocity_change", dv, "non-zero (m/s) for use='acceleration'")
        if abs(dv) > limits.max_velocity:
            raise InputError("velocity_change", dv, f"within +-{limits.max_velocity:g} m/s "
                             "(max_velocity)")
        if limits.end_at_rest and abs(dv) * rate > limits.max_acceleration:
            top = limits.max_acceleration / rate
            raise InputError("velocity_change", dv, f"within +-{top:.3g} m/s (max_acceleration "
                             "/ sample_rate) for use='acceleration'",
                             f"the carriage ends at rest, so the velocity left at the end is a "
                             f"step of {abs(dv) * rate:.4g} m/s^2; use 'velocity' for a move "
                             "that ends at rest")
        if abs(dy) > span:
            raise InputError("distance", dy, f"within +-{span:g} m (the stroke)")
        if dy and (x["duration"] or x["unshaped_duration"]):
            raise InputError("distance", dy, "0 when a duration is given for use='acceleration'",
                             "the Fig. 6 design derives the duration from distance and "
                             "velocity_change; with a duration the distance is not a constraint")


def _modes(get, defaults, limits, rec, method, rate, rate_given):
    """(modes, named): the request's modes, validated one by one before any solver runs
    (named = True), or the defaults."""
    freqs = _sequence("mode_frequencies", get("mode_frequencies"), limits.max_modes)
    zetas = _sequence("damping_ratios", get("damping_ratios"), limits.max_modes)
    if not freqs and not zetas:
        modes = list(defaults.modes)
        if len(modes) > limits.max_modes:
            raise InputError("mode_frequencies", [], f"given: the shaper's {len(modes)} default "
                             f"modes exceed max_modes {limits.max_modes}")
        named = False
    else:
        if len(freqs) != len(zetas):
            raise InputError("damping_ratios", zetas, "as many values as mode_frequencies "
                             f"({len(freqs)})", f"{len(zetas)} given")
        modes = []
        for k, (f, z) in enumerate(zip(freqs, zetas)):
            f = _number(f"mode_frequencies[{k}]", f, " (Hz)")
            z = _number(f"damping_ratios[{k}]", z)
            if not f > 0:
                raise InputError(f"mode_frequencies[{k}]", f, "> 0 Hz (a damped frequency f_d)")
            if f < 1.0 / limits.max_duration:
                raise InputError(f"mode_frequencies[{k}]", f,
                                 f">= {1.0 / limits.max_duration:.4g} Hz", "a period longer than "
                                 f"max_duration {limits.max_duration:g} s cannot be shaped in one move")
            if f > limits.max_sample_rate / RATE_FACTOR:  # (before f0 = f / sqrt(1 - z^2) overflows)
                raise InputError(f"mode_frequencies[{k}]", f,
                                 f"<= {limits.max_sample_rate / RATE_FACTOR:g} Hz",
                                 f"the sample rate must be >= {RATE_FACTOR:g} x f_d and is at "
                                 f"most max_sample_rate {limits.max_sample_rate:g} Hz")
            if not 0 <= z < 1:
                raise InputError(f"damping_ratios[{k}]", z, "in [0, 1)",
                                 "an oscillating mode needs 0 <= zeta < 1")
            try:
                modes.append(Mode.from_damped(f, z))
            except InputError as err:  # pragma: no cover - the bounds above keep f0 finite
                raise InputError(f"mode_frequencies[{k}]", f, err.limit, err.detail) from None
        named = True
    if rec.max_modes is not None and len(modes) > rec.max_modes:
        raise InputError("mode_frequencies", [m.fd for m in modes],
                         f"at most {rec.max_modes} mode for {method}",
                         "input i multiplies by one exponential; use 'proposed' for several")
    count = rec.impulses_per_mode("pulse") ** len(modes)
    if count > MAX_REQUEST_IMPULSES:
        raise InputError("mode_frequencies", [m.fd for m in modes],
                         f"at most {rec.max_modes_for(MAX_REQUEST_IMPULSES)} modes for {method}",
                         f"its kernel would have {count} impulses (eq. 23)")
    top = limits.max_sample_rate / RATE_FACTOR
    for k, m in enumerate(modes):
        idx = f"[{k}]" if named else ""
        try:
            rec.check_mode(m)
        except InputError as err:
            raise InputError(f"damping_ratios{idx}", m.zeta, err.limit, err.detail) from None
        if m.fd > top:
            raise InputError(f"mode_frequencies{idx}", m.fd, f"<= {top:g} Hz",
                             f"the sample rate must be >= {RATE_FACTOR:g} x f_d and is at "
                             f"most max_sample_rate {limits.max_sample_rate:g} Hz")
        if rate < RATE_FACTOR * m.fd:
            if rate_given:
                raise InputError("sample_rate", rate, f">= {RATE_FACTOR * m.fd:g} Hz "
                                 f"({RATE_FACTOR:g} x the highest f_d {m.fd:g} Hz)")
            raise InputError(f"mode_frequencies{idx}", m.fd, f"<= {rate / RATE_FACTOR:g} Hz "
                             f"for the default sample rate {rate:g} Hz",
                             f"or give a sample_rate >= {RATE_FACTOR * m.fd:g} Hz")
    return modes, named


# --------------------------------------------------------------------------- results
def _as_request_error(err, x):
    """A design_move error renamed to the MoveRequest field (same value, limit, why)."""
    field = _LIBRARY_FIELDS.get(err.field, err.field)
    value = err.value
    if field == "sample_rate" and not x["sample_rate"]:
        field = ("duration" if x["duration"] else
                 "unshaped_duration" if x["unshaped_duration"] else "distance")
        value = x[field]
    return InputError(field, value, err.limit, err.detail)
