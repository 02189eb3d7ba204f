"""An axis run by a trajectory controller: a ``JointTrajectory`` sampled at the control tick.

What ros2_control's ``JointTrajectoryController`` does with its spline interpolator
(``joint_trajectory_controller/src/trajectory.cpp``, ``Trajectory::sample`` and
``interpolate_between_points``), for one joint, in numpy:

- between two points, a quintic in time when both carry positions, velocities and
  accelerations; a cubic with positions and velocities; linear with positions only;
- before the first point (``header.stamp`` in the future, or ``time_from_start`` of the
  first point > 0), the same spline from the state the axis had when the trajectory came
  (the controller's ``state_before_traj_msg_``) to the first point;
- after the last point, the last point is held (velocity and acceleration as given, or 0);
- a stamp of 0 means "start at the tick that takes the trajectory".

A new trajectory replaces the current one at the next tick, starting from the state the
axis has then (as the controller does; no splicing of the old points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zvshape_ros.errors import InputError


def spline(t, t0, t1, a, b):
    """The controller's interpolation between states ``a`` and ``b`` at times ``t0``, ``t1``.

    Parameters
    ----------
    t, t0, t1 : float
        Sample time and the two points' times [s]; ``t`` is clamped to ``[t0, t1]``, and
        at the clamp the interpolation falls back to linear (as upstream does).
    a, b : tuple (position, velocity or None, acceleration or None)
        [m], [m/s], [m/s^2].

    Returns
    -------
    tuple of float
        (position, velocity, acceleration) at ``t``.

    Examples
    --------
    >>> spline(0.5, 0.0, 1.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))   # rest to rest, quintic
    (0.5, 1.875, 0.0)
    >>> spline(0.25, 0.0, 1.0, (0.0, None, None), (1.0, None, None))  # positions only
    (0.25, 1.0, 0.0)
    """
    T = t1 - t0
    s = t - t0
    has_v = a[1] is not None and b[1] is not None
    has_a = has_v and a[2] is not None and b[2] is not None
    if s < 0.0:
        s, has_v, has_a = 0.0, False, False
    if s > T:
        s, has_v, has_a = T, False, False
    p0, p1 = a[0], b[0]
    if not has_v:
        c1 = (p1 - p0) / T if T != 0.0 else 0.0
        return p0 + c1 * s, c1, 0.0
    v0, v1 = a[1], b[1]
    if not has_a:
        c2 = c3 = 0.0
        if T != 0.0:
            c2 = (-3.0 * p0 + 3.0 * p1 - 2.0 * v0 * T - v1 * T) / T ** 2
            c3 = (2.0 * p0 - 2.0 * p1 + v0 * T + v1 * T) / T ** 3
        return (p0 + v0 * s + c2 * s ** 2 + c3 * s ** 3, v0 + 2 * c2 * s + 3 * c3 * s ** 2,
                2 * c2 + 6 * c3 * s)
    a0, a1 = a[2], b[2]
    c2, c3, c4, c5 = 0.5 * a0, 0.0, 0.0, 0.0
    if T != 0.0:
        c3 = (-20 * p0 + 20 * p1 - 3 * a0 * T ** 2 + a1 * T ** 2 - 12 * v0 * T - 8 * v1 * T) / (2 * T ** 3)
        c4 = (30 * p0 - 30 * p1 + 3 * a0 * T ** 2 - 2 * a1 * T ** 2 + 16 * v0 * T + 14 * v1 * T) / (2 * T ** 4)
        c5 = (-12 * p0 + 12 * p1 - a0 * T ** 2 + a1 * T ** 2 - 6 * v0 * T - 6 * v1 * T) / (2 * T ** 5)
    return (p0 + v0 * s + c2 * s ** 2 + c3 * s ** 3 + c4 * s ** 4 + c5 * s ** 5,
            v0 + 2 * c2 * s + 3 * c3 * s ** 2 + 4 * c4 * s ** 3 + 5 * c5 * s ** 4,
            2 * c2 + 6 * c3 * s + 12 * c4 * s ** 2 + 20 * c5 * s ** 3)


@dataclass
class JointPath:
    """One joint's points of a trajectory: absolute start [ns], times [s] from it, values.

    ``velocity`` / ``acceleration`` are None when the message did not carry them.
    ``start_ns`` 0 means "at the tick that takes it".
    """

    start_ns: int
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.position)
        if n < 1 or len(self.time) != n:
            raise InputError("points", n, "at least one point, time_from_start for each")
        for name in ("velocity", "acceleration"):
            arr = getattr(self, name)
            if arr is not None and len(arr) != n:
                raise InputError(f"points[].{name}", len(arr), f"{n} values (one per point)")
        if not (np.all(np.isfinite(self.position)) and np.all(np.isfinite(self.time))):
            raise InputError("points", "non-finite", "finite positions and times")
        if n > 1 and not np.all(np.diff(self.time) > 0):
            raise InputError("points[].time_from_start", "not increasing", "strictly increasing")

    def state(self, k):
        v = None if self.velocity is None else float(self.velocity[k])
        a = None if self.acceleration is None else float(self.acceleration[k])
        return float(self.position[k]), v, a

    @property
    def end_ns(self):
        return self.start_ns + int(round(self.time[-1] * 1e9))


class TrajectoryAxis:
    """The commanded state of one joint under a trajectory controller, tick by tick.

    :meth:`command` queues a new :class:`JointPath` (from any thread's view it is taken
    at the next :meth:`sample`); :meth:`sample` gives the command for a tick at ``t_ns``.

    Examples
    --------
    >>> axis = TrajectoryAxis(position=0.0)
    >>> axis.command(JointPath(2_000_000_000, np.array([0.0, 1.0]), np.array([0.0, 1.0]),
    ...                        np.zeros(2), np.zeros(2)))
    >>> axis.sample(1_000_000_000)     # before the start: the spline from rest to point 0
    (0.0, 0.0, 0.0)
    >>> axis.sample(2_500_000_000)[0]
    0.5
    >>> axis.sample(9_000_000_000), axis.active(9_000_000_000)
    ((1.0, 0.0, 0.0), False)
    """

    def __init__(self, position=0.0):
        self.state = (float(position), 0.0, 0.0)
        self.path = None
        self._pending = None
        self._before = None          # (time [ns], state) when the current path was taken
        self.taken = 0               # trajectories taken

    def command(self, path):
        """Replace the trajectory from the next tick on."""
        self._pending = path

    def reset(self, position):
        """Forget any trajectory; hold ``position`` [m] (a carriage that was moved)."""
        self.state, self.path, self._pending = (float(position), 0.0, 0.0), None, None

    def active(self, t_ns):
        """Whether a trajectory is running (or about to start) at ``t_ns``."""
        return self.path is not None and t_ns <= self.path.end_ns

    def sample(self, t_ns):
        """(position, velocity, acceleration) commanded at the tick at ``t_ns`` [ns]."""
        if self._pending is not None:
            path, self._pending = self._pending, None
            now = self._eval(t_ns) if self.path is not None else self.state
            if path.start_ns == 0:
                path.start_ns = int(t_ns)
            self.path, self._before = path, (int(t_ns), now)
            self.taken += 1
        if self.path is not None:
            self.state = self._eval(t_ns)
        return self.state

    def _eval(self, t_ns):
        path = self.path
        t = (t_ns - path.start_ns) * 1e-9
        times = path.time
        if t < times[0]:
            t_before, s_before = self._before
            out = spline(t, (t_before - path.start_ns) * 1e-9, times[0], s_before,
                         path.state(0))
        elif t >= times[-1]:
            p, v, a = path.state(len(times) - 1)
            out = (p, v or 0.0, a or 0.0)
        else:
            k = int(np.searchsorted(times, t, side="right")) - 1
            out = spline(t, times[k], times[k + 1], path.state(k), path.state(k + 1))
        return tuple(float(x) for x in out)
