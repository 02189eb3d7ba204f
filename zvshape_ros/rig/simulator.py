"""Fixed-step simulator of the carriage-pendulum test bed (Sec. 5), one 1 kHz tick at a time.

Physics per tick (``dt = 1 / rate_hz``), with the setpoint ``(position, velocity,
acceleration)`` held for the whole tick:

1. The controller reads the encoder (position rounded to a multiple of 25.4 mm / 600) and
   updates a discrete PI: ``e = p_sp - y_enc``, ``S += e dt``, ``u = kp e + ki S`` (+ ``v_sp``
   with ``feedforward: velocity``, + ``v_sp + tau a_sp`` with ``full``); ``u`` is held.
2. RK4 with ``substeps`` sub-steps integrates the coupled state ``(y, v, theta, omega)``:
   ``v' = (u - v) / tau`` (``model: ideal``: exact tracking, the tick starts from the
   setpoint's position and velocity and ``v' = a_sp``) and eq. (36),
   ``(m l^2 + I) theta'' + c theta' + m g l sin(theta) = -m l y'' cos(theta)``
   (eq. (37) when ``nonlinear: false``).
3. The gyro (ADXRS300) sees ``omega`` in deg/s; white noise of density
   ``noise_density_dps_rthz`` (std ``density sqrt(rate/2)`` per sample) passes with the rate
   through the sensor's first-order output filter (``bandwidth_hz``), the bias is added, the
   output saturates at ``+-range_dps``, becomes ``null_v + scale * rate`` volts, is quantised
   by the ADC and converted back to rad/s as a driver would (``(V - null_v) / scale``).

All arithmetic uses Python floats (a 4-state RK4 on numpy arrays would be ~10x slower) so
that a tick costs tens of microseconds. The random stream is a seeded
``numpy.random.Generator``; :attr:`RigSimulator.state` captures everything (including the
generator state), so a run can be saved and resumed bit for bit.

``carriage_velocity`` and ``carriage_acceleration`` in a :class:`RigSample` are the true
model values (the real rig has no velocity sensor; differentiate the encoder position if
you need a measured one); ``carriage_position`` is the encoder reading.
"""

from __future__ import annotations

import collections
import math
import zlib
from dataclasses import dataclass

import numpy as np

from zvshape_ros.rig.config import DEG, RigConfig, load_rig_config
from zvshape_ros.errors import InputError

SAMPLE_FIELDS = ("t", "carriage_position", "carriage_position_true", "carriage_velocity",
                 "carriage_acceleration", "theta", "theta_dot", "gyro_rate")


@dataclass(frozen=True)
class RigSample:
    """What the rig reports at the end of one tick.

    Attributes
    ----------
    t : float
        Time [s] (tick count / rate, no accumulated rounding).
    carriage_position : float
        Encoder reading [m] (quantised unless ``encoder.quantise`` is false).
    carriage_position_true, carriage_velocity, carriage_acceleration : float
        True carriage position [m], velocity [m/s] and acceleration [m/s^2].
    theta, theta_dot : float
        True pendulum angle [rad] and rate [rad/s].
    gyro_rate : float
        Gyro rate as measured [rad/s] (noise, bias, filter, saturation, ADC).
    """

    t: float
    carriage_position: float
    carriage_position_true: float
    carriage_velocity: float
    carriage_acceleration: float
    theta: float
    theta_dot: float
    gyro_rate: float


@dataclass(frozen=True)
class RigState:
    """Complete simulator state (``zi``/``zf`` style): restore it with ``sim.state = s``."""

    tick: int
    y: float
    v: float
    theta: float
    omega: float
    integral: float
    command: float
    setpoint: tuple
    gyro_filter: float
    bias_dps: float
    rng_state: dict


def checked_setpoint(setpoint):
    """``(position, velocity, acceleration)`` as floats, or an InputError if one is not finite."""
    p_sp, v_sp, a_sp = float(setpoint[0]), float(setpoint[1]), float(setpoint[2])
    if not (math.isfinite(p_sp) and math.isfinite(v_sp) and math.isfinite(a_sp)):
        raise InputError("setpoint", tuple(setpoint), "finite (position, velocity, acceleration)")
    return p_sp, v_sp, a_sp


def _as_config(config):
    loaded = config if isinstance(config, RigConfig) else load_rig_config(config)
    if not isinstance(loaded, RigConfig):
        raise InputError("config", getattr(loaded, "name", config), "a rig with one pendulum",
                         "a two-mode crane: use rig.make_simulator or rig.simulate_double")
    return loaded


class RigSimulator:
    """The test bed, stepped one tick at a time.

    Parameters
    ----------
    config : RigConfig or str
        A loaded config, or a name/path for :func:`load_rig_config` (default ``"measured"``).
    seed : int or None
        Seed of the noise and random-bias generator (``numpy.random.default_rng``).

    Examples
    --------
    >>> sim = RigSimulator("ideal", seed=0)
    >>> s = sim.step((0.0, 0.0, 1.0))          # 1 m/s^2 for one tick
    >>> s.t, s.theta < 0
    (0.001, True)
    """

    def __init__(self, config="measured", seed=0):
        self.config = _as_config(config)
        c = self.config
        p = c.pendulum
        self._dt = c.dt
        self._h = c.dt / c.substeps
        self._n = c.substeps
        self._J = p.moment
        self._c = p.damping
        self._mgl = p.mass * p.gravity * p.length
        self._ml = p.mass * p.length
        self._nonlinear = p.nonlinear
        cr = c.carriage
        self._pi = cr.model == "pi"
        self._tau, self._kp, self._ki, self._ff = cr.motor_time_constant, cr.kp, cr.ki, cr.feedforward
        self._q = c.encoder.resolution if c.encoder.quantise else 0.0
        g = c.gyro
        self._sigma = g.noise_density_dps_rthz * math.sqrt(c.rate_hz / 2.0)
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * g.bandwidth_hz * c.dt) if g.bandwidth_hz else 1.0
        self._range = g.range_dps
        self._null, self._scale = g.null_v, g.scale_v_per_dps
        self._vstep = g.adc_step_v
        self._vmax = g.adc_range_v
        self._rng = np.random.default_rng(seed)
        self.reset()

    # -------------------------------------------------------------- state in / out
    def reset(self, position=0.0, theta=0.0, theta_dot=0.0, seed=None):
        """Put the rig at rest at ``position`` [m] (pendulum at ``theta`` [rad]), t = 0.

        A new random bias part is drawn; pass ``seed`` to restart the generator as well.
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        for name, val in (("position", position), ("theta", theta), ("theta_dot", theta_dot)):
            if not math.isfinite(val):
                raise InputError(name, val, "a finite number")
        g = self.config.gyro
        bias = g.bias_dps + (g.bias_random_dps * float(self._rng.standard_normal()) if g.bias_random_dps else 0.0)
        self._tick = 0
        self._y, self._v, self._th, self._om = float(position), 0.0, float(theta), float(theta_dot)
        self._int = 0.0
        self._u = 0.0
        self._sp = (float(position), 0.0, 0.0)
        self._gf = self._om / DEG
        self._bias = bias

    def reseed_noise(self, seed):
        """Restart the noise generator from ``seed`` and the gyro's output filter from the
        true rate, so what follows depends only on the setpoints from here on.

        A rig that does this at the start of every move (the player's pre-roll) gives the
        same gyro record for the same move, however long it idled before.
        """
        self._rng = np.random.default_rng(seed)
        self._gf = self._om / DEG

    def current(self):
        """The :class:`RigSample` of the present state, without stepping (the gyro as last
        measured)."""
        q = self._q
        y_enc = math.floor(self._y / q + 0.5) * q if q else self._y
        acc = (self._u - self._v) / self._tau if self._pi else self._sp[2]
        rate = min(max(self._gf + self._bias, -self._range), self._range) * DEG
        return RigSample(self._tick * self._dt, y_enc, self._y, self._v, acc, self._th,
                         self._om, rate)

    @property
    def position(self):
        """True carriage position [m]."""
        return self._y

    @property
    def t(self):
        """Current time [s]."""
        return self._tick * self._dt

    @property
    def state(self):
        """A :class:`RigState` snapshot (copy); assign one back to restore it exactly."""
        return RigState(self._tick, self._y, self._v, self._th, self._om, self._int, self._u, self._sp,
                        self._gf, self._bias, self._rng.bit_generator.state)

    @state.setter
    def state(self, s):
        self._tick, self._y, self._v, self._th, self._om = s.tick, s.y, s.v, s.theta, s.omega
        self._int, self._u, self._sp, self._gf, self._bias = s.integral, s.command, s.setpoint, s.gyro_filter, s.bias_dps
        self._rng.bit_generator.state = s.rng_state

    # ------------------------------------------------------------------- one tick
    def step(self, setpoint=None):
        """Advance exactly one tick with ``setpoint`` held.

        Parameters
        ----------
        setpoint : tuple of 3 floats or None
            ``(position [m], velocity [m/s], acceleration [m/s^2])``; ``None`` holds the
            previous setpoint (a missing message).

        Returns
        -------
        RigSample
            The rig at the end of the tick.

        Raises
        ------
        InputError
            If a setpoint value is not finite.
        """
        if setpoint is not None:
            self._sp = p_sp, v_sp, a_sp = checked_setpoint(setpoint)
            if not self._pi:
                # exact tracking: the carriage is where the setpoint says, moving as it
                # says (else a carriage left moving by a killed player would coast on)
                self._y, self._v = p_sp, v_sp
        p_sp, v_sp, a_sp = self._sp
        dt, h = self._dt, self._h
        J, cd, mgl, ml, nl = self._J, self._c, self._mgl, self._ml, self._nonlinear
        y, v, th, om = self._y, self._v, self._th, self._om
        if self._pi:
            q = self._q
            y_enc = math.floor(y / q + 0.5) * q if q else y
            e = p_sp - y_enc
            self._int += e * dt
            u = self._kp * e + self._ki * self._int
            if self._ff != "none":
                u += v_sp + (self._tau * a_sp if self._ff == "full" else 0.0)
            self._u = u
        pi = self._pi
        u, inv_tau = self._u, 1.0 / self._tau
        sin, cos = math.sin, math.cos

        def f(v, th, om):
            a = (u - v) * inv_tau if pi else a_sp
            if nl:
                return a, (-cd * om - mgl * sin(th) - ml * a * cos(th)) / J
            return a, (-cd * om - mgl * th - ml * a) / J

        for _ in range(self._n):
            a1, b1 = f(v, th, om)
            a2, b2 = f(v + 0.5 * h * a1, th + 0.5 * h * om, om + 0.5 * h * b1)
            o2 = om + 0.5 * h * b1
            a3, b3 = f(v + 0.5 * h * a2, th + 0.5 * h * o2, om + 0.5 * h * b2)
            o3 = om + 0.5 * h * b2
            a4, b4 = f(v + h * a3, th + h * o3, om + h * b3)
            o4 = om + h * b3
            y += h / 6.0 * (v + 2.0 * (v + 0.5 * h * a1) + 2.0 * (v + 0.5 * h * a2) + (v + h * a3))
            v += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            th += h / 6.0 * (om + 2.0 * o2 + 2.0 * o3 + o4)
            om += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        self._y, self._v, self._th, self._om = y, v, th, om
        self._tick += 1
        acc = (self._u - v) / self._tau if self._pi else a_sp
        q = self._q
        y_enc = math.floor(y / q + 0.5) * q if q else y
        return RigSample(self._tick * dt, y_enc, y, v, acc, th, om, self._gyro(om))

    def _gyro(self, omega):
        x = omega / DEG
        if self._sigma:
            x += self._sigma * float(self._rng.standard_normal())
        self._gf += self._alpha * (x - self._gf)
        rate = min(max(self._gf + self._bias, -self._range), self._range)
        volts = self._null + self._scale * rate
        if self._vstep:
            vmax = self._vmax
            volts = min(max(math.floor(volts / self._vstep + 0.5) * self._vstep, -vmax), vmax - self._vstep)
        return (volts - self._null) / self._scale * DEG


class StampHold:
    """Sample-and-hold by stamp, for a rig that ticks on its own clock.

    A tick at time ``T`` applies the newest setpoint stamped at or before ``T - delay``;
    ``delay`` is the latency budget of the transport. A setpoint that arrives within
    ``delay`` of its stamp is applied by exactly one tick, whatever the arrival jitter, so
    the physics is that of the lockstep clock, only ``delay`` later. A tick with no new
    setpoint holds the previous one (counted in :attr:`held`); setpoints superseded before
    any tick applied them, because they came too late or in a burst, are counted in
    :attr:`dropped`.

    Parameters
    ----------
    delay_ns : int
        Latency budget [ns], >= 0.

    Examples
    --------
    >>> hold = StampHold(delay_ns=2_000_000)
    >>> hold.push(10_000_000, (0.0, 0.0, 0.0))
    >>> hold.take(11_000_000) is None          # stamped 10 ms, due at 12 ms
    True
    >>> hold.take(12_000_000)
    (0.0, 0.0, 0.0)
    """

    def __init__(self, delay_ns):
        if not delay_ns >= 0:
            raise InputError("realtime_delay", delay_ns, ">= 0")
        self.delay_ns = int(delay_ns)
        self.held = 0
        self.dropped = 0
        self.applied = 0
        self._queue = collections.deque()

    def __len__(self):
        """The number of setpoints queued and not yet due."""
        return len(self._queue)

    def push(self, stamp_ns, setpoint):
        """Queue a setpoint that arrived, stamped ``stamp_ns`` (its intended time) [ns].

        Setpoints must arrive in stamp order, as the samples of one DDS writer do."""
        self._queue.append((int(stamp_ns), setpoint))

    def take(self, tick_ns):
        """The setpoint for the tick at ``tick_ns``, or None to hold the previous one."""
        due = tick_ns - self.delay_ns
        queue, setpoint, n = self._queue, None, 0
        while queue and queue[0][0] <= due:
            setpoint = queue.popleft()[1]
            n += 1
        if n:
            self.applied += 1
            self.dropped += n - 1
        elif self.applied:
            self.held += 1
        return setpoint


def move_seed(seed, move_id, fresh=False):
    """The noise seed of one move: ``seed`` itself (the same move gives the same noise), or
    with ``fresh`` the seed and the move's id together (new noise every move).

    >>> move_seed(3, 1797000000000001), move_seed(3, 1797000000000001, fresh=True)[0]
    (3, 3)
    """
    return [int(seed), zlib.crc32(int(move_id).to_bytes(8, "little"))] if fresh else int(seed)


class SetpointGuard:
    """Refuses setpoints that jump, as a drive's following-error limit would.

    A setpoint is accepted when it lies within ``max_step`` per tick of the last accepted
    one; ticks without a setpoint (lost in a gap) widen the allowance, refused ones do not.
    The first one (and the first after :meth:`reset`) must lie within ``max_step`` of the
    carriage's position, however long the rig has held: a carriage at rest never steps. A refused setpoint is not applied -- the
    rig holds the last accepted one -- so a restarted player or rig can never command a
    step of the carriage, however long it insists; :attr:`refused` counts them.

    Parameters
    ----------
    max_step : float
        Largest change of the position setpoint per tick [m] (5 mm at 1 kHz = 5 m/s).

    Examples
    --------
    >>> guard = SetpointGuard(0.005)
    >>> [guard.accept(0.1616, position=0.0) for _ in range(100)].count(True)
    0
    >>> guard.accept(0.002, position=0.0)
    True
    """

    def __init__(self, max_step):
        if not max_step > 0:
            raise InputError("max_setpoint_step", max_step, "> 0 m")
        self.max_step = float(max_step)
        self.refused = 0
        self._last = None     # last accepted position setpoint
        self._ticks = 1       # ticks since then

    def tick(self):
        """One tick passed without a new setpoint (held)."""
        self._ticks += 1

    def accept(self, setpoint_position, position):
        """Whether to apply a setpoint at ``setpoint_position`` [m]; ``position`` is the
        carriage's (used before any setpoint was accepted)."""
        if self._last is None:
            ref, allowance = position, self.max_step
        else:
            ref, allowance = self._last, self.max_step * self._ticks
        if abs(setpoint_position - ref) <= allowance:
            self._last, self._ticks = float(setpoint_position), 1
            return True
        self.refused += 1
        return False

    def reset(self):
        """Forget the last setpoint (a new stream): the next is checked against the carriage."""
        self._last, self._ticks = None, 1


class MoveTally:
    """Per-move counts of the setpoints a rig received and stepped with.

    Call :meth:`received` as each setpoint arrives and :meth:`applied` for each one the
    rig steps with, in order. A move is finished when its last sample is applied or, if
    that one was lost, when a setpoint of another move is; :meth:`applied` then returns
    ``(move_id, received, applied)``. Move id 0 (hold setpoints between moves) is not
    counted.

    Examples
    --------
    >>> tally = MoveTally()
    >>> for k in range(3):
    ...     tally.received(7)
    >>> [tally.applied(7, last=False), tally.applied(7, last=True)]
    [None, (7, 3, 2)]
    """

    def __init__(self, keep=64):
        self._received = collections.OrderedDict()
        self._applied = {}
        self._current = 0
        self._keep = keep

    def received(self, move_id):
        """Count one arrived setpoint of ``move_id``."""
        if move_id:
            self._received[move_id] = self._received.get(move_id, 0) + 1
            while len(self._received) > self._keep:  # moves never applied (a stopped rig)
                self._received.popitem(last=False)

    def applied(self, move_id, last):
        """Count one setpoint stepped with; return a finished move's counts or None."""
        done = None
        if self._current and move_id != self._current:
            done = self._finish(self._current)
        if move_id:
            self._current = move_id
            self._applied[move_id] = self._applied.get(move_id, 0) + 1
            if last:
                done = self._finish(move_id)
        return done

    def _finish(self, move_id):
        self._current = 0
        return (move_id, self._received.pop(move_id, 0), self._applied.pop(move_id, 0))


def simulate(config, setpoints, seed=0, position=None):
    """Run :class:`RigSimulator` over a whole setpoint table (loops :meth:`RigSimulator.step`).

    Parameters
    ----------
    config : RigConfig or str
        Config or name/path.
    setpoints : array_like, shape (N, 3)
        One ``(position [m], velocity [m/s], acceleration [m/s^2])`` row per tick.
    seed : int or None
        Generator seed.
    position : float, optional
        Start position [m]; default the first setpoint position.

    Returns
    -------
    dict of numpy.ndarray
        One array of length N per :data:`SAMPLE_FIELDS` name, bit-identical to stepping.

    Raises
    ------
    InputError
        If ``setpoints`` is not an (N, 3) finite array with N >= 1.
    """
    sp = np.asarray(setpoints, dtype=float)
    if sp.ndim != 2 or sp.shape[1] != 3 or sp.shape[0] < 1:
        raise InputError("setpoints", f"array of shape {sp.shape}", "shape (N, 3) with N >= 1")
    if not np.all(np.isfinite(sp)):
        raise InputError("setpoints", "non-finite values", "finite")
    sim = RigSimulator(config, seed)
    sim.reset(position=float(sp[0, 0]) if position is None else position)
    rows = [sim.step(row) for row in sp.tolist()]
    return {name: np.array([getattr(r, name) for r in rows]) for name in SAMPLE_FIELDS}
