"""Design one shaped command (Veciana & Cardona) and print its metrics.

Example: zvshape plan --method proposed --use velocity --distance 0.16 --duration 0.76
         --mode 1.42 0.15 --freq-kind damped --json move.json

A request the library refuses (a zero or huge amount, a duration below the method's
minimum, ...) exits with status 2 and one line naming the field and its limit.  --json
writes strict JSON (RFC 8259: no NaN or Infinity); a metric that is not finite is null.
"""

import argparse
import json
import math
import sys


def _positive(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


def strict(value):
    """``value`` with every non-finite float replaced by None (JSON null), recursively.

    Examples
    --------
    >>> strict({"a": [1.0, float("nan")], "b": float("-inf")})
    {'a': [1.0, None], 'b': None}
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    return value


def add_arguments(parser):
    from zvshape_ros.shaping import BASES, METHODS, UNSHAPED, USES

    parser.add_argument("--method", default="proposed", choices=tuple(METHODS))
    parser.add_argument("--unshaped", default="versine", choices=UNSHAPED)
    parser.add_argument("--base", default="pulse", choices=BASES)
    parser.add_argument("--use", default="velocity", choices=USES)
    parser.add_argument("--distance", "--amount", dest="distance", type=float, default=None,
                        help="velocity use: travel (m); displacement use: integral of the bump (m s); "
                             "acceleration use: with --velocity-change, the Fig. 6 design")
    parser.add_argument("--velocity-change", type=float, default=None, help="acceleration use (m/s)")
    parser.add_argument("--duration", type=_positive, default=None, help="total duration t_f (s)")
    parser.add_argument("--unshaped-duration", type=_positive, default=None, help="t_a (s)")
    parser.add_argument("--mode", nargs=2, action="append", metavar=("F", "ZETA"), type=float, required=True,
                        help="a mode: frequency (Hz) and damping ratio; repeatable")
    parser.add_argument("--freq-kind", choices=("natural", "damped"), default="natural",
                        help="whether --mode F is f0 (natural) or f_d (damped)")
    parser.add_argument("--rate", type=_positive, default=1000.0, help="sample rate (Hz)")
    parser.add_argument("--oat-delay", type=_positive, default=None, help="OAT delay T (s), default 0.2/f0")
    parser.add_argument("--json", default=None, metavar="FILE", help="write t, position, velocity, acceleration, metrics")


def run(args):
    from zvshape_ros.errors import InputError
    from zvshape_ros.shaping import Mode, design_move, predict

    try:
        modes = [Mode.from_damped(f, z) if args.freq_kind == "damped" else Mode(f, z) for f, z in args.mode]
        tr = design_move(args.method, unshaped=args.unshaped, use=args.use, modes=modes,
                         distance=args.distance, velocity_change=args.velocity_change,
                         duration=args.duration, unshaped_duration=args.unshaped_duration,
                         rate=args.rate, oat_delay=args.oat_delay, base=args.base)
    except InputError as err:
        print(f"zvshape plan: error: {err}", file=sys.stderr)
        return 2
    metrics = tr.metrics()
    pr = predict(tr)
    metrics.update(peak_transient=pr["peak_transient"], residual=pr["residual"],
                   residual_modes=pr["residual_modes"], amplitude=tr.amplitude, samples=len(tr.t))
    for k, v in metrics.items():
        print(f"{k:>26}: {v}")
    if args.json:
        doc = strict({"method": tr.method, "unshaped": tr.unshaped, "use": tr.use, "rate": tr.rate,
                      "modes": [{"f0": m.f0, "zeta": m.zeta} for m in tr.modes],
                      "t": tr.t.tolist(), "position": tr.position.tolist(),
                      "velocity": tr.velocity.tolist(), "acceleration": tr.acceleration.tolist(),
                      "acceleration_impulses": [list(p) for p in tr.acceleration_impulses],
                      "metrics": {k: (float(v) if isinstance(v, float) else v)
                                  for k, v in metrics.items()}})
        with open(args.json, "w") as fh:
            json.dump(doc, fh, allow_nan=False)
    return 0
