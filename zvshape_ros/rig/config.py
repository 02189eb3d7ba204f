"""Rig configuration: the paper's test bed (Sec. 5, Table 4) as a frozen, validated record.

A rig YAML has one top-level key ``rig`` with the sections ``pendulum``, ``carriage``,
``encoder`` and ``gyro`` (see ``config/rig_measured.yaml`` for every key, its unit and
where the value comes from). :func:`load_rig_config` reads it, checks every field and
returns a :class:`RigConfig` whose derived properties (``f0``, ``fd``, ``zeta``,
``length_equivalent``, the PI gains) are computed once.

Pendulum parametrisation
------------------------
Either the mechanical values ``length`` and ``damping`` are given (with ``mass`` and
``inertia``), or the measured ``fd`` and ``zeta``. In the second case the mechanical
values are derived, keeping ``mass`` and ``inertia`` of Table 4: the linearised eq. (37)
has ``w0**2 = m g l / (m l**2 + I)`` with ``w0 = 2 pi fd / sqrt(1 - zeta**2)``, a quadratic
in ``l`` whose larger root is the physical (effective) length, and then
``c = 2 zeta w0 (m l**2 + I)``. For ``fd = 1.42 Hz, zeta = 0.15`` this gives
``l = 0.1198 m`` and ``c = 1.414e-3 N m s/rad``: the rig swings as if its centre of mass
were 9 % further from the pivot than the printed 110 mm.

Carriage model
--------------
A first-order velocity plant (DC motor with belt, back-EMF damped, unit gain from the
velocity command ``u`` in m/s): ``v' = (u - v) / tau``, ``y' = v``, under a discrete PI
position loop on the quantised encoder position, ``u = kp e + ki sum(e) dt`` (plus optional
feed-forward). The gains are found at load time so that the linearised closed loop
``T(s) = (kp s + ki) / (tau s**3 + s**2 + kp s + ki)`` has its -3 dB point at
``bandwidth_hz``, with the integral corner ``ki / kp = integral_ratio * 2 pi bandwidth_hz``.
The pendulum's reaction on the carriage is neglected (the position loop is stiff).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import scipy
import yaml

from zvshape_ros.errors import InputError

RIG_NAMES = ("measured", "table4", "ideal", "measured_ff", "ideal_nonlinear", "double_pendulum",
             "double_pendulum_ideal")
INCH = 25.4e-3  # m
DEG = math.pi / 180.0
FEEDFORWARD = ("none", "velocity", "full")
CARRIAGE_MODELS = ("pi", "ideal")
#: Other rig kinds: a top-level section name -> its loader ``(raw, name) -> config``,
#: registered by their modules (``rig/double_pendulum.py``), which import this one.
SECTION_LOADERS = {}


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class PendulumConfig:
    """Pendulum of eq. (36): mass [kg], inertia [kg m^2], length [m], damping [N m s/rad]."""

    mass: float
    inertia: float
    length: float
    damping: float
    gravity: float = 9.81
    nonlinear: bool = True

    @property
    def moment(self):
        """Inertia about the pivot ``m l**2 + I`` [kg m^2]."""
        return self.mass * self.length ** 2 + self.inertia

    @property
    def w0(self):
        """Undamped natural angular frequency of eq. (37) [rad/s]."""
        return math.sqrt(self.mass * self.gravity * self.length / self.moment)

    @property
    def zeta(self):
        """Damping ratio ``c / (2 sqrt(k J))`` of eq. (37) [-]."""
        return self.damping / (2.0 * math.sqrt(self.mass * self.gravity * self.length * self.moment))


@dataclass(frozen=True)
class CarriageConfig:
    """PI position loop + first-order velocity plant; ``model='ideal'`` tracks exactly."""

    model: str = "pi"
    bandwidth_hz: float = 14.0
    motor_time_constant: float = 0.01
    integral_ratio: float = 0.1
    feedforward: str = "none"
    kp: float = 0.0  # [1/s], derived at load
    ki: float = 0.0  # [1/s^2], derived at load


@dataclass(frozen=True)
class EncoderConfig:
    """Linear incremental encoder: ``lines_per_inch`` x ``edges_per_line`` counts per inch."""

    lines_per_inch: float = 150.0
    edges_per_line: int = 4
    quantise: bool = True

    @property
    def resolution(self):
        """One count [m] (25.4 mm / 600 = 42.33 um for 150 lines/inch in quadrature)."""
        return INCH / (self.lines_per_inch * self.edges_per_line)


@dataclass(frozen=True)
class GyroConfig:
    """ADXRS300 rate gyro read by a bipolar ADC (NI PCI-6036E)."""

    scale_v_per_dps: float = 0.005
    range_dps: float = 300.0
    null_v: float = 2.5
    noise_density_dps_rthz: float = 0.1
    bandwidth_hz: float | None = 40.0
    bias_dps: float = 0.5
    bias_random_dps: float = 0.1
    adc_bits: int | None = 16
    adc_range_v: float = 5.0

    @property
    def adc_step_v(self):
        """ADC quantum [V] (``2 * adc_range_v / 2**adc_bits``), or 0 if unquantised."""
        return 0.0 if self.adc_bits is None else 2.0 * self.adc_range_v / 2 ** self.adc_bits

    @property
    def rate_step(self):
        """Rate quantum seen by the driver [rad/s]."""
        return self.adc_step_v / self.scale_v_per_dps * DEG


@dataclass(frozen=True)
class RigConfig:
    """The whole rig. Derived figures are properties; see the module docstring."""

    name: str
    pendulum: PendulumConfig
    carriage: CarriageConfig
    encoder: EncoderConfig
    gyro: GyroConfig
    rate_hz: float = 1000.0
    substeps: int = 10

    @property
    def f0(self):
        """Undamped natural frequency [Hz]."""
        return self.pendulum.w0 / (2.0 * math.pi)

    @property
    def zeta(self):
        """Damping ratio [-]."""
        return self.pendulum.zeta

    @property
    def fd(self):
        """Damped (oscillation) frequency ``f0 sqrt(1 - zeta**2)`` [Hz]."""
        return self.f0 * math.sqrt(1.0 - self.zeta ** 2)

    @property
    def length_equivalent(self):
        """``L_eq = (m l**2 + I) / (m l)`` [m per rad]: ``theta = x / L_eq`` with x of eq. (2)."""
        p = self.pendulum
        return p.moment / (p.mass * p.length)

    @property
    def dt(self):
        """Tick period [s]."""
        return 1.0 / self.rate_hz


# ------------------------------------------------------------------------- validation
def _number(field, value, limit="a finite number", lo=None, hi=None, lo_open=False, hi_open=False):
    # PyYAML reads "1e-3" (no dot) as a string, so numeric strings are accepted.
    if isinstance(value, bool):
        raise InputError(field, value, limit)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(field, value, limit) from None
    if not math.isfinite(x):
        raise InputError(field, value, limit)
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise InputError(field, value, limit)
    if hi is not None and (x > hi or (hi_open and x == hi)):
        raise InputError(field, value, limit)
    return x


def _positive(field, value):
    return _number(field, value, "> 0", lo=0.0, lo_open=True)


def _nonneg(field, value):
    return _number(field, value, ">= 0", lo=0.0)


def _bool(field, value):
    if not isinstance(value, bool):
        raise InputError(field, value, "true or false")
    return value


def _section(raw, name, allowed):
    sec = raw.get(name, {}) if isinstance(raw, dict) else None
    if sec is None:
        sec = {}
    if not isinstance(sec, dict):
        raise InputError(f"rig.{name}", sec, "a mapping")
    unknown = sorted(set(sec) - set(allowed))
    if unknown:
        raise InputError(f"rig.{name}.{unknown[0]}", sec[unknown[0]], f"one of the known keys {sorted(allowed)}")
    return sec


def _pendulum(sec):
    f = "rig.pendulum."
    m = _positive(f + "mass", sec.get("mass"))
    inertia = _nonneg(f + "inertia", sec.get("inertia", 0.0))
    g = _positive(f + "gravity", sec.get("gravity", 9.81))
    nonlinear = _bool(f + "nonlinear", sec.get("nonlinear", True))
    mech = [k for k in ("length", "damping") if sec.get(k) is not None]
    meas = [k for k in ("fd", "zeta") if sec.get(k) is not None]
    if len(mech) == 2 and not meas:
        length = _positive(f + "length", sec["length"])
        c = _nonneg(f + "damping", sec["damping"])
    elif len(meas) == 2 and not mech:
        fd = _positive(f + "fd", sec["fd"])
        zeta = _number(f + "zeta", sec["zeta"], "in [0, 1)", lo=0.0, hi=1.0, hi_open=True)
        w0 = 2.0 * math.pi * fd / math.sqrt(1.0 - zeta ** 2)
        # m w0^2 l^2 - m g l + I w0^2 = 0, larger root = physical pendulum length.
        disc = (m * g) ** 2 - 4.0 * m * w0 ** 2 * inertia * w0 ** 2
        if disc < 0:
            raise InputError(f + "fd", fd, f"<= {math.sqrt(g / (2 * math.sqrt(inertia / m))) / (2 * math.pi) * math.sqrt(1 - zeta ** 2):.4g} Hz",
                             "no pendulum length with this mass and inertia swings that fast")
        length = (m * g + math.sqrt(disc)) / (2.0 * m * w0 ** 2)
        c = 2.0 * zeta * w0 * (m * length ** 2 + inertia)
    else:
        given = mech + meas
        raise InputError(f + "(length, damping) or (fd, zeta)", given,
                         "exactly one pair: length and damping, or fd and zeta")
    p = PendulumConfig(m, inertia, length, c, g, nonlinear)
    if not p.zeta < 1.0:
        raise InputError(f + "damping", c, f"< {2 * math.sqrt(m * g * length * p.moment):.4g} N m s/rad (zeta < 1)",
                         f"zeta = {p.zeta:.4g}")
    return p


def closed_loop_response(freq_hz, tau, kp, ki):
    """Linearised carriage closed loop ``T(j w)`` = position / setpoint (no feed-forward).

    Parameters
    ----------
    freq_hz : array_like
        Frequencies [Hz].
    tau : float
        Motor/carriage velocity time constant [s].
    kp, ki : float
        PI gains [1/s], [1/s^2].

    Returns
    -------
    numpy.ndarray
        Complex response, same shape as ``freq_hz``.
    """
    s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
    return (kp * s + ki) / (tau * s ** 3 + s ** 2 + kp * s + ki)


def design_pi_gains(bandwidth_hz, tau, integral_ratio):
    """PI gains giving ``|T(j 2 pi bandwidth_hz)| = 1/sqrt(2)``.

    Parameters
    ----------
    bandwidth_hz : float
        Target closed-loop -3 dB frequency [Hz].
    tau : float
        Velocity-plant time constant [s].
    integral_ratio : float
        ``ki / (kp 2 pi bandwidth_hz)`` [-].

    Returns
    -------
    (kp, ki) : tuple of float

    Raises
    ------
    InputError
        If no proportional gain reaches the bandwidth or the loop would be unstable.
    """
    wb = 2.0 * math.pi * bandwidth_hz

    def gap(log_kp):
        kp = math.exp(log_kp)
        return abs(closed_loop_response(bandwidth_hz, tau, kp, integral_ratio * wb * kp)) - 2 ** -0.5

    try:
        kp = math.exp(scipy.optimize.brentq(gap, math.log(1e-3 * wb), math.log(1e3 * wb)))
    except ValueError:
        raise InputError("rig.carriage.bandwidth_hz", bandwidth_hz,
                         f"reachable with motor_time_constant {tau} s", "no PI gain found") from None
    ki = integral_ratio * wb * kp
    # Routh: tau s^3 + s^2 + kp s + ki is stable iff kp > tau ki.
    if not kp > tau * ki:
        raise InputError("rig.carriage.integral_ratio", integral_ratio,
                         f"< {1 / (tau * wb):.4g} for a stable loop at this bandwidth")
    return kp, ki


def _carriage(sec):
    f = "rig.carriage."
    model = sec.get("model", "pi")
    if model not in CARRIAGE_MODELS:
        raise InputError(f + "model", model, f"one of {CARRIAGE_MODELS}")
    ff = sec.get("feedforward", "none")
    if ff not in FEEDFORWARD:
        raise InputError(f + "feedforward", ff, f"one of {FEEDFORWARD}")
    bw = _positive(f + "bandwidth_hz", sec.get("bandwidth_hz", 14.0))
    tau = _positive(f + "motor_time_constant", sec.get("motor_time_constant", 0.01))
    ratio = _nonneg(f + "integral_ratio", sec.get("integral_ratio", 0.1))
    kp, ki = design_pi_gains(bw, tau, ratio) if model == "pi" else (0.0, 0.0)
    return CarriageConfig(model, bw, tau, ratio, ff, kp, ki)


def _encoder(sec):
    f = "rig.encoder."
    edges = sec.get("edges_per_line", 4)
    if edges not in (1, 2, 4) or isinstance(edges, bool):
        raise InputError(f + "edges_per_line", edges, "1, 2 or 4 (x4 = quadrature)")
    return EncoderConfig(_positive(f + "lines_per_inch", sec.get("lines_per_inch", 150.0)), edges,
                         _bool(f + "quantise", sec.get("quantise", True)))


def _gyro(sec):
    f = "rig.gyro."
    bw = sec.get("bandwidth_hz", 40.0)
    bits = sec.get("adc_bits", 16)
    if bits is not None and (isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 32):
        raise InputError(f + "adc_bits", bits, "an integer in [1, 32] or null (unquantised)")
    return GyroConfig(
        scale_v_per_dps=_positive(f + "scale_v_per_dps", sec.get("scale_v_per_dps", 0.005)),
        range_dps=_positive(f + "range_dps", sec.get("range_dps", 300.0)),
        null_v=_number(f + "null_v", sec.get("null_v", 2.5)),
        noise_density_dps_rthz=_nonneg(f + "noise_density_dps_rthz", sec.get("noise_density_dps_rthz", 0.1)),
        bandwidth_hz=None if bw is None else _positive(f + "bandwidth_hz", bw),
        bias_dps=_number(f + "bias_dps", sec.get("bias_dps", 0.5)),
        bias_random_dps=_nonneg(f + "bias_random_dps", sec.get("bias_random_dps", 0.1)),
        adc_bits=bits,
        adc_range_v=_positive(f + "adc_range_v", sec.get("adc_range_v", 5.0)),
    )


def _keys(cls):
    return [f.name for f in fields(cls)]


def rig_config_from_dict(raw, name="custom"):
    """Validate a parsed rig YAML (the mapping under ``rig``) into a :class:`RigConfig`.

    Raises
    ------
    InputError
        Naming the first offending field, e.g. ``rig.pendulum.mass = -1.0: must be > 0``.
    """
    if not isinstance(raw, dict):
        raise InputError("rig", raw, "a mapping with pendulum, carriage, encoder, gyro")
    _section({"rig": raw}, "rig", ["rate_hz", "substeps", "pendulum", "carriage", "encoder", "gyro"])
    pend = _pendulum(_section(raw, "pendulum", ["mass", "inertia", "length", "damping", "fd", "zeta",
                                                "gravity", "nonlinear"]))
    carriage, encoder, gyro, rate, sub = rig_sections(raw)
    check_substeps(rate, sub, pend.w0, carriage)
    return RigConfig(name, pend, carriage, encoder, gyro, rate, sub)


def rig_sections(raw):
    """The sections every rig kind shares: (carriage, encoder, gyro, rate_hz, substeps)."""
    carriage = _carriage(_section(raw, "carriage", _keys(CarriageConfig)[:-2]))
    encoder = _encoder(_section(raw, "encoder", _keys(EncoderConfig)))
    gyro = _gyro(_section(raw, "gyro", _keys(GyroConfig)))
    rate = _positive("rig.rate_hz", raw.get("rate_hz", 1000.0))
    sub = raw.get("substeps", 10)
    if isinstance(sub, bool) or not isinstance(sub, int) or sub < 1:
        raise InputError("rig.substeps", sub, "an integer >= 1")
    return carriage, encoder, gyro, rate, sub


def check_substeps(rate, sub, w_max, carriage):
    """Refuse an RK4 step too coarse for the fastest pole (pendulum ``w_max`` [rad/s] or motor)."""
    # RK4 is stable for h * |lambda| < 2.78; keep a wide margin on the fastest pole.
    h = 1.0 / (rate * sub)
    fastest = max(w_max, 1.0 / carriage.motor_time_constant if carriage.model == "pi" else 0.0)
    if h * fastest > 0.5:
        raise InputError("rig.substeps", sub, f">= {math.ceil(fastest / (0.5 * rate))}",
                         "integration step too coarse for the fastest pole")


# ----------------------------------------------------------------------------- files
def config_dirs():
    """Folders searched for config files: the source checkout's (when this module is one's),
    then the installed share."""
    root = Path(__file__).resolve().parents[2]
    # installed, that is site-packages: no config there, and no folder to name as searched
    if (root / "package.xml").is_file() and (root / "config").is_dir():
        yield root / "config"
    yield Path(sys.prefix) / "share" / "zvshape_ros" / "config"  # installed (data_files)


def find_config(name):
    """Path of a rig YAML: an existing file path, or a name in ``RIG_NAMES``.

    Names map to ``rig_<name>.yaml`` in the repository's ``config/`` (source checkout),
    else in ``<sys.prefix>/share/zvshape_ros/config``.

    Raises
    ------
    InputError
        If nothing is found; the message lists the places searched.
    """
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        if p.is_file():
            return p
        raise InputError("config", str(name), "an existing YAML file", "file not found")
    tried = []
    for d in config_dirs():
        cand = d / f"rig_{name}.yaml"
        if cand.is_file():
            return cand
        tried.append(str(d))
    raise InputError("config", name, "a YAML file or one of " + ", ".join(RIG_NAMES),
                     f"no rig_{name}.yaml in " + " or ".join(tried))


def load_rig_config(path_or_name="measured"):
    """Load and validate a rig YAML.

    Parameters
    ----------
    path_or_name : str or pathlib.Path
        ``"measured"`` (default: f_d = 1.42 Hz, zeta = 0.15 as measured in Sec. 5),
        ``"table4"`` (Table 4 as printed), ``"ideal"`` (linear, exact tracking, perfect gyro)
        or a path to a YAML file with a top-level ``rig`` mapping.

    Returns
    -------
    RigConfig

    Raises
    ------
    InputError
        If the file is missing or a field is invalid (the message names the field).

    Examples
    --------
    >>> cfg = load_rig_config("table4")
    >>> round(cfg.f0, 3), round(cfg.zeta, 3)
    (1.498, 0.157)
    >>> round(load_rig_config("measured").fd, 6)
    1.42
    """
    path = find_config(path_or_name)
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise InputError("config", str(path), "valid YAML", str(exc)) from None
    if not isinstance(doc, dict) or "rig" not in doc:
        raise InputError("config", str(path), "a YAML mapping with a top-level 'rig' key")
    name = path.stem[4:] if path.stem.startswith("rig_") else path.stem
    for section, loader in SECTION_LOADERS.items():  # e.g. the two-mode crane
        if isinstance(doc["rig"], dict) and section in doc["rig"]:
            return loader(doc["rig"], name)
    return rig_config_from_dict(doc["rig"], name)
