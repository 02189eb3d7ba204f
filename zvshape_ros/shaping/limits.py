"""What the carriage and the shaper accept (``Limits``), and the check of a designed
command against them (ROS-free).

The limits are the shaper node's parameters; ``request.plan_request`` holds every move to
them, and ``check_limits`` holds a command designed directly with ``design_move`` to the
same ones.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from zvshape_ros.errors import InputError

from . import design as _design

#: The MoveRequest fields a refusal of check_limits may name.
_ASKED = ("distance", "velocity_change", "duration", "unshaped_duration", "start_position")


@dataclasses.dataclass(frozen=True)
class Limits:
    """What the carriage and the shaper accept (the shaper node's parameters).

    Attributes
    ----------
    stroke_min, stroke_max : float
        Carriage stroke (m), stroke_min < stroke_max.
    max_velocity : float
        Peak |velocity| allowed (m/s), > 0.
    max_acceleration : float
        Peak |acceleration| allowed (m/s^2), > 0; a velocity jump counts as jump x rate.
    max_duration : float
        Longest move (s), given or derived, > 0.
    max_sample_rate : float
        Highest sample rate a request may ask for (Hz): 10 kHz is ten times the 1 kHz
        player and keeps a 10 s move within ``max_samples``.
    max_samples : int
        Most samples in one trajectory: 100,001 = 100 s at 1 kHz or 10 s at 10 kHz, about
        5 MB of arrays and a design well within 2 s on the slowest path.
    max_modes : int
        Most modes in one request: 4 keeps the largest kernel (robust) at 256 impulses.
    end_at_rest : bool
        The carriage starts and ends at rest: the velocity at the first and last sample,
        a step from and to rest, counts as velocity x rate against max_acceleration.

    Raises
    ------
    InputError
        If the limits are inconsistent (named by the offending attribute).
    """

    stroke_min: float = -0.05
    stroke_max: float = 0.60
    max_velocity: float = 1.5
    max_acceleration: float = 20.0
    max_duration: float = 30.0
    max_sample_rate: float = 10_000.0
    max_samples: int = 100_001
    max_modes: int = 4
    end_at_rest: bool = True

    def __post_init__(self):
        for name in ("stroke_min", "stroke_max", "max_velocity", "max_acceleration",
                     "max_duration", "max_sample_rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise InputError(name, v, "a finite number")
            object.__setattr__(self, name, float(v))
        if not self.stroke_min < self.stroke_max:
            raise InputError("stroke_min", self.stroke_min, f"< stroke_max = {self.stroke_max!r}")
        for name in ("max_velocity", "max_acceleration", "max_duration", "max_sample_rate"):
            if not getattr(self, name) > 0:
                raise InputError(name, getattr(self, name), "> 0")
        for name, low, high in (("max_samples", 2, _design.MAX_SAMPLES), ("max_modes", 1, 16)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not low <= v <= high:
                raise InputError(name, v, f"an integer in [{low}, {high}]")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "end_at_rest", bool(self.end_at_rest))


def check_limits(traj, limits=None, fields=None):
    """Refuse a designed command that leaves ``limits``, as :func:`plan_request` does.

    For a command designed without ``plan_request`` (``design_move`` with a base or a
    natural frequency the request has no field for), so it is held to the same limits.

    Parameters
    ----------
    traj : Trajectory
        The command, positions relative to the start.
    limits : Limits, optional
        Default ``Limits()``.
    fields : mapping, optional
        What was asked (``distance``, ``velocity_change``, ``duration``,
        ``unshaped_duration``, ``start_position``; absent ones are 0), for the field a
        refusal names.

    Raises
    ------
    InputError
        Beyond the stroke, ``max_velocity`` or ``max_acceleration`` (a velocity step
        counts as step x rate), or not starting and ending at rest.

    Examples
    --------
    >>> from zvshape_ros.shaping import Mode, design_move
    >>> from zvshape_ros.errors import InputError
    >>> tr = design_move("zv", unshaped="trapezium", modes=Mode.from_damped(1.42, 0.15),
    ...                  distance=0.3, duration=0.6)
    >>> try:
    ...     check_limits(tr, fields={"distance": 0.3, "duration": 0.6})
    ... except InputError as err:
    ...     print(err.field, "|", err.limit)
    duration | long enough for max_acceleration 20 m/s^2
    """
    limits = Limits() if limits is None else limits
    x = {name: 0.0 for name in _ASKED}
    x.update(fields or {})
    source = ("duration" if x["duration"] else "unshaped_duration" if x["unshaped_duration"]
              else "distance")
    check_trajectory(traj, x, traj.use, source, traj.method, limits)


def check_trajectory(traj, x, use, source, method, limits):
    """The designed arrays: finite, within the stroke, velocity and acceleration limits.

    ``x`` holds the asked amounts by MoveRequest field, ``source`` the timing field given;
    a refusal names one of them (see :func:`check_limits`).
    """
    arrays = (traj.t, traj.position, traj.velocity, traj.acceleration)
    if not all(np.all(np.isfinite(a)) for a in arrays):  # pragma: no cover - design_move checks
        raise InputError("damping_ratios", [m.zeta for m in traj.modes],
                         "ratios the design stays finite for")
    if len(traj.t) > limits.max_samples or traj.duration > limits.max_duration + 1e-9:
        raise InputError(source, x[source], "a shorter move",  # pragma: no cover
                         f"{len(traj.t)} samples, {traj.duration:.6g} s")
    timing = (source, x[source])
    absolute = x["start_position"] + traj.position
    low, high = float(np.min(absolute)), float(np.max(absolute))
    if low < limits.stroke_min - 1e-12 or high > limits.stroke_max + 1e-12:
        raise InputError("distance", x["distance"], "a move that stays inside the stroke "
                         f"[{limits.stroke_min:g}, {limits.stroke_max:g}] m",
                         f"{method} would reach [{low:.4g}, {high:.4g}] m from start_position "
                         f"{x['start_position']:g} m")
    if traj.peak_velocity > limits.max_velocity:
        raise InputError(*timing, "long enough for max_velocity "
                         f"{limits.max_velocity:g} m/s", f"peak velocity "
                         f"{traj.peak_velocity:.4g} m/s; a longer move or a shorter distance")
    jump = traj.peak_jump * traj.rate
    if jump > limits.max_acceleration:
        raise InputError("unshaped", traj.unshaped, "continuous in velocity for this move",
                         f"{method} with a {traj.unshaped} as {use} steps the velocity by "
                         f"{traj.peak_jump:.4g} m/s in one sample, {jump:.4g} m/s^2 > "
                         f"max_acceleration {limits.max_acceleration:g} m/s^2; use versine "
                         "or double_harmonic")
    if traj.peak_streamed_acceleration > limits.max_acceleration:
        raise InputError(*timing, "long enough for max_acceleration "
                         f"{limits.max_acceleration:g} m/s^2", f"peak acceleration "
                         f"{traj.peak_streamed_acceleration:.4g} m/s^2; a longer move or a shorter "
                         "distance")
    if limits.end_at_rest:
        step = max(abs(float(traj.velocity[0])), abs(float(traj.velocity[-1]))) * traj.rate
        if step > limits.max_acceleration:
            field = "velocity_change" if use == "acceleration" else "unshaped"
            raise InputError(field, x[field] if field in x else traj.unshaped,
                             "a move that starts and ends at rest", f"the velocity steps "
                             f"from or to rest by {step:.4g} m/s^2 in one sample")
