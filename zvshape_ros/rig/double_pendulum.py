"""A two-mode crane: carriage, hook and payload on two cables, one tick at a time.

Model
-----
The carriage (position ``y``, acceleration ``a``) carries a massless cable of length
``l1`` to a point-mass hook ``m1``; a massless rigging of length ``l2`` hangs the
point-mass payload ``m2`` from the hook. The cable angle ``theta1`` and the rigging angle
``theta2`` are measured from the vertical. Lagrange's equations with the carriage motion
prescribed (the pendulum's reaction on the carriage is neglected, as in the single rig) are

    (m1+m2) l1^2 th1'' + m2 l1 l2 cos(th1-th2) th2'' + m2 l1 l2 sin(th1-th2) th2'^2
        + (m1+m2) g l1 sin th1 = -(m1+m2) l1 cos th1 a - Q1
    m2 l2^2 th2'' + m2 l1 l2 cos(th1-th2) th1'' - m2 l1 l2 sin(th1-th2) th1'^2
        + m2 g l2 sin th2 = -m2 l2 cos th2 a - Q2

Damping is viscous at the two pivots (Rayleigh function
``D = c1 th1'^2 / 2 + c2 (th2' - th1')^2 / 2``: the cable's bending/air loss at the
carriage, the rigging's at the hook), so ``Q1 = c1 th1' - c2 (th2' - th1')`` and
``Q2 = c2 (th2' - th1')``. This damping is not proportional to the mass or stiffness, so
the modes are the complex eigenpairs of the linearised first-order system
``x' = A x``, ``x = (th1, th2, th1', th2')``, ``A = [[0, I], [-M^-1 K, -M^-1 C]]``: each
eigenvalue ``lambda = -zeta w0 + j w_d`` gives ``f_d = w_d / 2 pi``,
``f0 = |lambda| / 2 pi`` and ``zeta = -Re(lambda) / |lambda|`` (:meth:`DoublePendulumConfig.modes`).

Sensors: one rate gyro on the hook (``th1'``), one on the payload (``th2'``), both the
ADXRS300 + ADC chain of the single rig with independent noise and bias. The carriage loop
(PI on the encoder, optional feed-forward, or ``model: ideal``) is the single rig's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zvshape_ros.errors import InputError
from zvshape_ros.rig.config import (DEG, SECTION_LOADERS, CarriageConfig, EncoderConfig, GyroConfig,
                                    _bool, _keys, _nonneg, _positive, _section, check_substeps,
                                    rig_sections)
from zvshape_ros.rig.simulator import RigSample, checked_setpoint

DP_SAMPLE_FIELDS = ("t", "carriage_position", "carriage_position_true", "carriage_velocity",
                    "carriage_acceleration", "theta", "theta_dot", "gyro_rate", "theta2",
                    "theta2_dot", "gyro_rate2")


@dataclass(frozen=True)
class PendulumMode:
    """One mode of the linearised double pendulum.

    ``shape`` is the complex angle part of the eigenvector (th1, th2), scaled so that its
    largest component is 1 (real); ``pole`` the eigenvalue [1/s].
    """

    fd: float
    f0: float
    zeta: float
    pole: complex
    shape: tuple


@dataclass(frozen=True)
class DoublePendulumConfig:
    """Hook + payload: masses [kg], lengths [m], pivot damping [N m s/rad], gravity [m/s^2]."""

    hook_mass: float
    cable_length: float
    payload_mass: float
    rigging_length: float
    cable_damping: float = 0.0
    rigging_damping: float = 0.0
    gravity: float = 9.81
    nonlinear: bool = True

    def matrices(self):
        """Linearised ``M th'' + C th' + K th = -B a`` at rest: (M, C, K, B) numpy arrays."""
        m1, m2, l1, l2 = self.hook_mass, self.payload_mass, self.cable_length, self.rigging_length
        c1, c2, g = self.cable_damping, self.rigging_damping, self.gravity
        M = np.array([[(m1 + m2) * l1 ** 2, m2 * l1 * l2], [m2 * l1 * l2, m2 * l2 ** 2]])
        C = np.array([[c1 + c2, -c2], [-c2, c2]])
        K = np.diag([(m1 + m2) * g * l1, m2 * g * l2])
        B = np.array([(m1 + m2) * l1, m2 * l2])
        return M, C, K, B

    def state_matrix(self):
        """``A`` of ``x' = A x + b a`` for ``x = (th1, th2, th1', th2')``, and ``b``."""
        M, C, K, B = self.matrices()
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])
        return A, np.concatenate([[0.0, 0.0], -Minv @ B])

    def modes(self):
        """The two modes, lowest f_d first (tuple of :class:`PendulumMode`)."""
        lam, vec = np.linalg.eig(self.state_matrix()[0])
        out = []
        for k in np.argsort(np.abs(lam)):
            if lam[k].imag <= 0:
                continue
            v = vec[:2, k]
            v = v / v[np.argmax(np.abs(v))]
            w0 = abs(lam[k])
            out.append(PendulumMode(lam[k].imag / (2 * math.pi), w0 / (2 * math.pi),
                                    -lam[k].real / w0, complex(lam[k]), (complex(v[0]), complex(v[1]))))
        if len(out) != 2:
            raise InputError("rig.double_pendulum", "damping", "light enough for two oscillating modes")
        return tuple(out)

    def energy(self, th1, th2, w1, w2):
        """Kinetic + potential energy [J] with the carriage at rest (zero at the bottom)."""
        m1, m2, l1, l2, g = (self.hook_mass, self.payload_mass, self.cable_length,
                             self.rigging_length, self.gravity)
        T = (0.5 * (m1 + m2) * l1 ** 2 * w1 ** 2 + 0.5 * m2 * l2 ** 2 * w2 ** 2
             + m2 * l1 * l2 * np.cos(th1 - th2) * w1 * w2)
        V = (m1 + m2) * g * l1 * (1 - np.cos(th1)) + m2 * g * l2 * (1 - np.cos(th2))
        return T + V


@dataclass(frozen=True)
class DoublePendulumRigConfig:
    """A carriage with a double pendulum; ``f0``/``fd``/``zeta`` are mode 1's."""

    name: str
    pendulum: DoublePendulumConfig
    carriage: CarriageConfig
    encoder: EncoderConfig
    gyro: GyroConfig
    rate_hz: float = 1000.0
    substeps: int = 10
    two_modes = True

    @property
    def modes(self):
        return self.pendulum.modes()

    @property
    def f0(self):
        return self.modes[0].f0

    @property
    def fd(self):
        return self.modes[0].fd

    @property
    def zeta(self):
        return self.modes[0].zeta

    @property
    def dt(self):
        return 1.0 / self.rate_hz


def double_pendulum_config_from_dict(raw, name="custom"):
    """Validate a parsed rig mapping with a ``double_pendulum`` section.

    Raises
    ------
    InputError
        Naming the first offending field.
    """
    _section({"rig": raw}, "rig", ["rate_hz", "substeps", "double_pendulum", "carriage",
                                   "encoder", "gyro"])
    f = "rig.double_pendulum."
    sec = _section(raw, "double_pendulum", _keys(DoublePendulumConfig))
    p = DoublePendulumConfig(
        hook_mass=_positive(f + "hook_mass", sec.get("hook_mass")),
        cable_length=_positive(f + "cable_length", sec.get("cable_length")),
        payload_mass=_positive(f + "payload_mass", sec.get("payload_mass")),
        rigging_length=_positive(f + "rigging_length", sec.get("rigging_length")),
        cable_damping=_nonneg(f + "cable_damping", sec.get("cable_damping", 0.0)),
        rigging_damping=_nonneg(f + "rigging_damping", sec.get("rigging_damping", 0.0)),
        gravity=_positive(f + "gravity", sec.get("gravity", 9.81)),
        nonlinear=_bool(f + "nonlinear", sec.get("nonlinear", True)))
    modes = p.modes()
    if not all(m.zeta < 1.0 for m in modes):
        raise InputError(f + "cable_damping", p.cable_damping, "light enough for two oscillating modes")
    carriage, encoder, gyro, rate, sub = rig_sections(raw)
    check_substeps(rate, sub, 2 * math.pi * modes[1].f0, carriage)
    return DoublePendulumRigConfig(name, p, carriage, encoder, gyro, rate, sub)


SECTION_LOADERS["double_pendulum"] = double_pendulum_config_from_dict


@dataclass(frozen=True)
class DoubleRigSample(RigSample):
    """A :class:`RigSample` (``theta``, ``gyro_rate``: the hook) plus the payload's angle
    ``theta2`` [rad], rate ``theta2_dot`` [rad/s] and gyro ``gyro_rate2`` [rad/s]."""

    theta2: float = 0.0
    theta2_dot: float = 0.0
    gyro_rate2: float = 0.0


class _Gyro:
    """The ADXRS300 + ADC chain of :class:`~zvshape_ros.rig.simulator.RigSimulator`."""

    def __init__(self, g, rate_hz, dt):
        self.sigma = g.noise_density_dps_rthz * math.sqrt(rate_hz / 2.0)
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * g.bandwidth_hz * dt) if g.bandwidth_hz else 1.0
        self.g = g
        self.filt = 0.0
        self.bias = g.bias_dps

    def reset(self, rng, omega):
        g = self.g
        self.bias = g.bias_dps + (g.bias_random_dps * float(rng.standard_normal()) if g.bias_random_dps else 0.0)
        self.filt = omega / DEG

    def measured(self):
        return min(max(self.filt + self.bias, -self.g.range_dps), self.g.range_dps) * DEG

    def __call__(self, omega, rng):
        g = self.g
        x = omega / DEG
        if self.sigma:
            x += self.sigma * float(rng.standard_normal())
        self.filt += self.alpha * (x - self.filt)
        rate = min(max(self.filt + self.bias, -g.range_dps), g.range_dps)
        volts = g.null_v + g.scale_v_per_dps * rate
        step = g.adc_step_v
        if step:
            volts = min(max(math.floor(volts / step + 0.5) * step, -g.adc_range_v), g.adc_range_v - step)
        return (volts - g.null_v) / g.scale_v_per_dps * DEG


class DoublePendulumSimulator:
    """The two-mode crane, stepped one tick at a time (interface of ``RigSimulator``).

    Examples
    --------
    >>> from zvshape_ros.rig import load_rig_config
    >>> sim = DoublePendulumSimulator(load_rig_config("double_pendulum_ideal"), seed=0)
    >>> s = sim.step((0.0, 0.0, 1.0))
    >>> s.t, s.theta < 0, s.theta2 < 0
    (0.001, True, True)
    """

    def __init__(self, config, seed=0):
        self.config = c = config
        p = c.pendulum
        self._dt, self._h, self._n = c.dt, c.dt / c.substeps, c.substeps
        cr = c.carriage
        self._pi = cr.model == "pi"
        self._tau, self._kp, self._ki, self._ff = cr.motor_time_constant, cr.kp, cr.ki, cr.feedforward
        self._q = c.encoder.resolution if c.encoder.quantise else 0.0
        m1, m2, l1, l2 = p.hook_mass, p.payload_mass, p.cable_length, p.rigging_length
        self._k = (m1 + m2) * l1 ** 2, m2 * l1 * l2, m2 * l2 ** 2, (m1 + m2) * p.gravity * l1, \
            m2 * p.gravity * l2, (m1 + m2) * l1, m2 * l2, p.cable_damping, p.rigging_damping
        self._nl = p.nonlinear
        self._gyros = (_Gyro(c.gyro, c.rate_hz, c.dt), _Gyro(c.gyro, c.rate_hz, c.dt))
        self._rng = np.random.default_rng(seed)
        self.reset()

    def reset(self, position=0.0, theta=0.0, theta_dot=0.0, seed=None, theta2=0.0, theta2_dot=0.0):
        """Carriage at rest at ``position`` [m], the angles as given, t = 0."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        for name, val in (("position", position), ("theta", theta), ("theta_dot", theta_dot),
                          ("theta2", theta2), ("theta2_dot", theta2_dot)):
            if not math.isfinite(val):
                raise InputError(name, val, "a finite number")
        self._tick = 0
        self._y, self._v = float(position), 0.0
        self._x = [float(theta), float(theta2), float(theta_dot), float(theta2_dot)]
        self._int, self._u = 0.0, 0.0
        self._sp = (float(position), 0.0, 0.0)
        self._gyros[0].reset(self._rng, self._x[2])
        self._gyros[1].reset(self._rng, self._x[3])

    def reseed_noise(self, seed):
        """Restart the noise generator and the gyro filters (see ``RigSimulator``)."""
        self._rng = np.random.default_rng(seed)
        self._gyros[0].filt = self._x[2] / DEG
        self._gyros[1].filt = self._x[3] / DEG

    @property
    def position(self):
        return self._y

    @property
    def t(self):
        return self._tick * self._dt

    def _sample(self, acc, r1, r2):
        q = self._q
        y_enc = math.floor(self._y / q + 0.5) * q if q else self._y
        th1, th2, w1, w2 = self._x
        return DoubleRigSample(self._tick * self._dt, y_enc, self._y, self._v, acc, th1, w1, r1,
                               th2, w2, r2)

    def current(self):
        """The present state as a sample, without stepping (the gyros as last measured)."""
        acc = (self._u - self._v) / self._tau if self._pi else self._sp[2]
        return self._sample(acc, self._gyros[0].measured(), self._gyros[1].measured())

    def angular_acceleration(self, th1, th2, w1, w2, a):
        """``(th1'', th2'')`` of the equations of motion for carriage acceleration ``a``."""
        J11, J12, J22, K1, K2, B1, B2, c1, c2 = self._k
        q1 = c1 * w1 - c2 * (w2 - w1)
        q2 = c2 * (w2 - w1)
        if self._nl:
            d = th1 - th2
            cd, sd = math.cos(d), math.sin(d)
            m12 = J12 * cd
            r1 = -J12 * sd * w2 * w2 - K1 * math.sin(th1) - B1 * math.cos(th1) * a - q1
            r2 = J12 * sd * w1 * w1 - K2 * math.sin(th2) - B2 * math.cos(th2) * a - q2
        else:
            m12 = J12
            r1 = -K1 * th1 - B1 * a - q1
            r2 = -K2 * th2 - B2 * a - q2
        det = J11 * J22 - m12 * m12
        return (J22 * r1 - m12 * r2) / det, (J11 * r2 - m12 * r1) / det

    def step(self, setpoint=None):
        """Advance one tick with ``setpoint`` ``(position, velocity, acceleration)`` held
        (None: hold the previous one); returns a :class:`DoubleRigSample`."""
        if setpoint is not None:
            self._sp = p_sp, v_sp, a_sp = checked_setpoint(setpoint)
            if not self._pi:
                self._y, self._v = p_sp, v_sp
        p_sp, v_sp, a_sp = self._sp
        if self._pi:  # the single rig's discrete PI on the encoder (+ feed-forward)
            q = self._q
            y_enc = math.floor(self._y / q + 0.5) * q if q else self._y
            e = p_sp - y_enc
            self._int += e * self._dt
            u = self._kp * e + self._ki * self._int
            if self._ff != "none":
                u += v_sp + (self._tau * a_sp if self._ff == "full" else 0.0)
            self._u = u
        u, pi, inv_tau, h = self._u, self._pi, 1.0 / self._tau, self._h
        acc_of = self.angular_acceleration
        y, v = self._y, self._v
        t1, t2, w1, w2 = self._x
        for _ in range(self._n):  # RK4 on (y, v, th1, th2, w1, w2), scalars for speed
            a1 = (u - v) * inv_tau if pi else a_sp
            p1, q1 = acc_of(t1, t2, w1, w2, a1)
            v2, t1b, t2b, w1b, w2b = v + 0.5 * h * a1, t1 + 0.5 * h * w1, t2 + 0.5 * h * w2, \
                w1 + 0.5 * h * p1, w2 + 0.5 * h * q1
            a2 = (u - v2) * inv_tau if pi else a_sp
            p2, q2 = acc_of(t1b, t2b, w1b, w2b, a2)
            v3, t1c, t2c, w1c, w2c = v + 0.5 * h * a2, t1 + 0.5 * h * w1b, t2 + 0.5 * h * w2b, \
                w1 + 0.5 * h * p2, w2 + 0.5 * h * q2
            a3 = (u - v3) * inv_tau if pi else a_sp
            p3, q3 = acc_of(t1c, t2c, w1c, w2c, a3)
            v4, t1d, t2d, w1d, w2d = v + h * a3, t1 + h * w1c, t2 + h * w2c, w1 + h * p3, w2 + h * q3
            a4 = (u - v4) * inv_tau if pi else a_sp
            p4, q4 = acc_of(t1d, t2d, w1d, w2d, a4)
            k = h / 6.0
            y += k * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v += k * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            t1 += k * (w1 + 2.0 * w1b + 2.0 * w1c + w1d)
            t2 += k * (w2 + 2.0 * w2b + 2.0 * w2c + w2d)
            w1 += k * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
            w2 += k * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
        self._y, self._v = y, v
        self._x = [t1, t2, w1, w2]
        self._tick += 1
        acc = (self._u - self._v) * inv_tau if pi else a_sp
        rng = self._rng
        return self._sample(acc, self._gyros[0](self._x[2], rng), self._gyros[1](self._x[3], rng))


def simulate_double(config, setpoints, seed=0, position=None):
    """:class:`DoublePendulumSimulator` over an (N, 3) setpoint table; dict of arrays
    (one per :data:`DP_SAMPLE_FIELDS` name)."""
    sp = np.asarray(setpoints, dtype=float)
    if sp.ndim != 2 or sp.shape[1] != 3 or sp.shape[0] < 1:
        raise InputError("setpoints", f"array of shape {sp.shape}", "shape (N, 3) with N >= 1")
    sim = DoublePendulumSimulator(config, seed)
    sim.reset(position=float(sp[0, 0]) if position is None else position)
    rows = [sim.step(row) for row in sp.tolist()]
    return {name: np.array([getattr(r, name) for r in rows]) for name in DP_SAMPLE_FIELDS}
