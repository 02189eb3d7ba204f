"""Large swings: zero vibration for the nonlinear pendulum of eq. (36), not its linearisation.

The paper designs for eq. (37), the pendulum linearised about the vertical. At the swings
of Experiment 2 (about 20 deg) the real pendulum of eq. (36),

    theta'' + 2 zeta w0 theta' + w0^2 sin(theta) = -(y'' / L_eq) cos(theta),

with ``L_eq = (m l^2 + I) / (m l)``, swings slower than its linearisation (the period
grows with the amplitude) and is driven a little less (``cos theta``), so a command that
cancels the linear mode leaves a residual swing.

Correction chosen here: a **shooting correction of the design mode**. The command keeps
its method, unshaped function, distance and duration; only the mode it is designed for,
``(f_d', zeta')``, is moved from the pendulum's linear values until the nonlinear
pendulum driven by the sampled command (acceleration held per sample, as the rig's ideal
carriage applies it) is at rest at ``t_f``: ``theta(t_f) = 0`` and ``theta'(t_f) = 0``. Two
unknowns, two equations, solved by Newton's method with a finite-difference Jacobian,
started from the linear design (which is within a few per cent). Because the carriage is
at rest after ``t_f``, a pendulum at rest at ``t_f`` stays at rest: the residual of the
nonlinear model is zero, not just small. Why the design mode and not the command's
samples: the method's structure (the base pulse rescaled to f_d, the impulse train of
the ZV shaper) stays what it is, the kinematic limits change by a few per cent only, and
the correction works for every method of the registry with two numbers. It assumes the
carriage tracks the command (the ideal carriage, or a drive with feed-forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zvshape_ros.errors import InputError

from .design import design_move
from .modes import Mode, finite_positive

#: Newton stops when the end state, as an amplitude ``sqrt(theta^2 + (theta'/w_d)^2)``, is below this [rad]
TOLERANCE = 1e-7
MAX_ITERATIONS = 12
SUBSTEPS = 4


@dataclass(frozen=True)
class LargeSwingDesign:
    """A command corrected for the nonlinear pendulum.

    Attributes
    ----------
    trajectory : Trajectory
        The corrected command (same method, distance and duration as asked).
    design_mode : Mode
        The mode the command is designed for (f_d', zeta').
    linear_residual, residual : float
        Free-swing amplitude at t_f [rad] of the nonlinear model under the linear design
        and under the corrected one.
    iterations : int
        Newton steps taken.
    simulations : int
        Nonlinear simulations run (the cost of the correction).
    """

    trajectory: object
    design_mode: Mode
    linear_residual: float
    residual: float
    iterations: int
    simulations: int


def end_state(acceleration, rate, mode, length, substeps=SUBSTEPS):
    """``(theta, theta')`` of eq. (36) at the end of a command, from rest.

    Parameters
    ----------
    acceleration : array_like
        Carriage acceleration samples [m/s^2] at ``k / rate``, each held for one sample
        (the last one is not applied: the move ends there).
    rate : float
        Sample rate [Hz].
    mode : Mode
        The pendulum's linear mode (w0, zeta of eq. 37).
    length : float
        ``L_eq`` [m]: the eq. (2) coordinate is ``x = L_eq theta``.
    """
    a_samples = np.asarray(acceleration, dtype=float)[:-1].tolist()
    h = 1.0 / (rate * substeps)
    w2, cz, inv_l = mode.w0 ** 2, 2.0 * mode.zeta * mode.w0, 1.0 / length
    sin, cos = math.sin, math.cos
    th = om = 0.0
    for a in a_samples:
        al = a * inv_l
        for _ in range(substeps):
            b1 = -cz * om - w2 * sin(th) - al * cos(th)
            t2, o2 = th + 0.5 * h * om, om + 0.5 * h * b1
            b2 = -cz * o2 - w2 * sin(t2) - al * cos(t2)
            t3, o3 = th + 0.5 * h * o2, om + 0.5 * h * b2
            b3 = -cz * o3 - w2 * sin(t3) - al * cos(t3)
            t4, o4 = th + h * o3, om + h * b3
            b4 = -cz * o4 - w2 * sin(t4) - al * cos(t4)
            th += h / 6.0 * (om + 2.0 * o2 + 2.0 * o3 + o4)
            om += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return th, om


def design_large_swing(method="proposed", *, mode, length, tolerance=TOLERANCE,
                       max_iterations=MAX_ITERATIONS, **design):
    """Design ``method`` so the nonlinear pendulum of eq. (36) is at rest at t_f.

    Parameters
    ----------
    method : str
        Any single-mode zero-vibration method of ``design_move`` ("proposed", "zv", ...).
    mode : Mode
        The pendulum's linear mode (eq. 37): the start of the correction.
    length : float
        ``L_eq = (m l^2 + I) / (m l)`` [m] (0.1205 m for the measured rig).
    tolerance : float
        End-state amplitude [rad] at which Newton stops.
    max_iterations : int
        Newton steps allowed.
    **design
        The rest of ``design_move``'s arguments (``distance``, ``duration``, ``unshaped``,
        ``use``, ``rate``, ...); the duration must be given (it is kept).

    Returns
    -------
    LargeSwingDesign

    Notes
    -----
    ``residual`` (and ``tolerance``) hold for the pendulum driven by a zero-order hold of
    the ``acceleration`` samples, as ``end_state`` simulates it (the rig's ideal carriage).
    A replay that interpolates the velocity instead (the player's stream) drives it a
    little differently: there the Experiment 2 move keeps ~9.3e-6 deg (proposed) and
    3.2e-5 deg (ZV), far below the linear design's 0.1-0.2 deg.  The acceleration samples
    are cell means where the command steps (``foh.trapezoid_consistent``), so a step moves
    the end state continuously with the design mode and Newton converges for a trapezium
    through an impulse shaper too.

    Raises
    ------
    InputError
        Bad arguments (as ``design_move``), or no convergence (the swing is too large for
        a correction of the design mode; the message gives the residual reached).

    Examples
    --------
    >>> m = Mode.from_damped(1.42, 0.15)
    >>> d = design_large_swing("proposed", mode=m, length=0.123, distance=0.16, duration=0.76)
    >>> d.residual < 1e-6 < d.linear_residual, round(d.trajectory.duration, 3)
    (True, 0.76)
    """
    if not isinstance(mode, Mode):
        raise InputError("mode", mode, "a Mode")
    length = finite_positive("length", length, " (m)")
    if design.get("duration") is None:
        raise InputError("duration", None, "given: the large-swing correction keeps it")
    rate = design.get("rate", 1000.0)
    sims = [0]

    def run(x):
        dm = Mode.from_damped(mode.fd * x[0], min(max(mode.zeta + x[1], 0.0), 0.95))
        tr = design_move(method, modes=dm, **design)
        sims[0] += 1
        th, om = end_state(tr.acceleration, rate, mode, length)
        return tr, dm, np.array([th, om / mode.wd])

    x = np.array([1.0, 0.0])
    tr, dm, r = run(x)
    linear = float(np.hypot(*r))
    it = 0
    steps = np.array([1e-4, 1e-4])
    while float(np.hypot(*r)) > tolerance:
        if it >= max_iterations:
            raise InputError("mode", mode.fd, "a swing the design-mode correction converges for",
                             f"residual {math.degrees(np.hypot(*r)):.3g} deg after {it} steps")
        J = np.empty((2, 2))
        for j in range(2):
            dx = np.zeros(2)
            dx[j] = steps[j]
            J[:, j] = (run(x + dx)[2] - r) / steps[j]
        delta = np.linalg.solve(J, -r)
        scale = min(1.0, 0.1 / max(abs(delta[0]), abs(delta[1]), 1e-300))  # trust region
        x = x + scale * delta
        tr, dm, r = run(x)
        it += 1
    return LargeSwingDesign(tr, dm, linear, float(np.hypot(*r)), it, sims[0])
