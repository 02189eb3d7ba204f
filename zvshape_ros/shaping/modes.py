"""Vibration modes: x'' + 2 zeta w0 x' + w0^2 x = -y'' (eq. 2), one per mode of Fig. 2.

``Mode`` holds f0 and zeta, validated, and the derived f_d, w0, w_d, decay and pole (eq. 3)
that the rest of the library reads; ``as_modes`` normalises a Mode or a sequence of them;
``finite_positive`` is the check of every positive physical number the library takes;
``MEASURED_MODE`` is the one default mode of the suite.

>>> MEASURED_MODE.fd, MEASURED_MODE.zeta
(1.42, 0.15)
"""

from __future__ import annotations

import dataclasses
import math

from zvshape_ros.errors import InputError


def finite_positive(field, value, unit=""):
    """``float(value)`` if it is a positive finite number, else an InputError naming ``field``.

    ``unit`` (e.g. ``" (Hz)"``) ends the limit in the message.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(field, value, f"a positive finite number{unit}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise InputError(field, value, f"a positive finite number{unit}")
    return v


@dataclasses.dataclass(frozen=True)
class Mode:
    """One vibration mode of the Fig. 2 system, x'' + 2 zeta w0 x' + w0^2 x = -y'' (eq. 2).

    Parameters
    ----------
    f0 : float
        Natural frequency (Hz), > 0 and finite.
    zeta : float
        Damping ratio in [0, 1).

    Raises
    ------
    InputError
        If ``f0`` is not positive and finite or ``zeta`` is outside [0, 1).

    Examples
    --------
    >>> m = Mode.from_damped(1.42, 0.15)
    >>> round(m.f0, 3), round(m.fd, 3)
    (1.436, 1.42)
    """

    f0: float
    zeta: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "f0", finite_positive("f0", self.f0, " (Hz)"))
        try:
            z = float(self.zeta)
        except (TypeError, ValueError):
            raise InputError("zeta", self.zeta, "in [0, 1)") from None
        if not (0.0 <= z < 1.0):
            raise InputError("zeta", self.zeta, "in [0, 1)", "an oscillating mode needs 0 <= zeta < 1")
        object.__setattr__(self, "zeta", z)

    @classmethod
    def from_damped(cls, fd, zeta):
        """Mode from its damped (oscillation) frequency f_d = f0 sqrt(1 - zeta^2) (Hz)."""
        fd = finite_positive("fd", fd, " (Hz)")
        z = cls(1.0, zeta).zeta  # validates zeta
        return cls(fd / math.sqrt(1.0 - z * z), z)

    @property
    def fd(self):
        """Damped frequency f_d = f0 sqrt(1 - zeta^2) (Hz)."""
        return self.f0 * math.sqrt(1.0 - self.zeta ** 2)

    @property
    def w0(self):
        """Natural angular frequency (rad/s)."""
        return 2.0 * math.pi * self.f0

    @property
    def wd(self):
        """Damped angular frequency (rad/s)."""
        return 2.0 * math.pi * self.fd

    @property
    def decay(self):
        """zeta * w0 (1/s): the exponent of eq. (6)."""
        return self.zeta * self.w0

    @property
    def pole(self):
        """The pole s1 = -zeta w0 + j w_d (eq. 3)."""
        return complex(-self.decay, self.wd)


def as_modes(modes):
    """Normalise ``modes`` (a Mode, or a non-empty sequence of Modes) to a tuple."""
    if isinstance(modes, Mode):
        return (modes,)
    try:
        out = tuple(modes)
    except TypeError:
        raise InputError("modes", modes, "a Mode or a non-empty sequence of Mode") from None
    if not out or not all(isinstance(m, Mode) for m in out):
        raise InputError("modes", modes, "a Mode or a non-empty sequence of Mode")
    return out


#: The default mode wherever none is given (the shaper's parameters, ``Defaults``,
#: ``shape_path``, ``zvshape shape``): f_d = 1.42 Hz, zeta = 0.15, the pendulum of the
#: paper's rig as measured in Sec. 5 (``config/rig_measured.yaml``; Table 4's printed
#: values would give f0 = 1.50 Hz, zeta = 0.157).  Its ``fd`` reads back as exactly 1.42.
MEASURED_MODE = Mode.from_damped(1.42, 0.15)
