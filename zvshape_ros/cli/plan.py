"""Design one shaped command (Veciana & Cardona) and print its metrics.

Example: zvshape plan --method proposed --use velocity --distance 0.16 --duration 0.76
         --mode 1.42 0.15 --freq-kind damped --json move.json

The defaults are the shaper node's (zvshape_ros/nodes/parameters.py): its method,
unshaped function, use and sample rate, its mode (f_d 1.42 Hz, zeta 0.15) when --mode is
not given, and its limits (stroke -0.05..0.60 m, 1.5 m/s, 20 m/s^2, 30 s, 30,001
samples): a move the shaper would refuse is refused here too.  --large-swing corrects
the design mode so the nonlinear pendulum of eq. (36) is at rest at t_f
(zvshape_ros.shaping.large_swing; one mode, a duration, --length L_eq).

A request the library refuses (a zero or huge amount, a duration below the method's
minimum, a move beyond the limits, ...) exits with status 2 and one line naming the field
and its limit.  --json writes strict JSON (RFC 8259: no NaN or Infinity); a metric that is
not finite is null.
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

    parser.add_argument("--method", default=None, choices=tuple(METHODS),
                        help="default: the shaper's (proposed)")
    parser.add_argument("--unshaped", default=None, choices=UNSHAPED,
                        help="default: the shaper's (versine)")
    parser.add_argument("--base", default="pulse", choices=BASES)
    parser.add_argument("--use", default=None, choices=USES, help="default: the shaper's (velocity)")
    parser.add_argument("--distance", "--amount", dest="distance", type=float, default=None,
                        help="velocity use: travel (m); displacement use: integral of the bump (m s); "
                             "acceleration use: with --velocity-change, the Fig. 6 design")
    parser.add_argument("--velocity-change", type=float, default=None, help="acceleration use (m/s)")
    parser.add_argument("--duration", type=_positive, default=None, help="total duration t_f (s)")
    parser.add_argument("--unshaped-duration", type=_positive, default=None, help="t_a (s)")
    parser.add_argument("--mode", nargs=2, action="append", metavar=("F", "ZETA"), type=float,
                        default=None, help="a mode: frequency (Hz) and damping ratio; repeatable "
                                           "(default: the shaper's, f_d 1.42 Hz, zeta 0.15)")
    parser.add_argument("--freq-kind", choices=("natural", "damped"), default="natural",
                        help="whether --mode F is f0 (natural) or f_d (damped)")
    parser.add_argument("--rate", type=_positive, default=None,
                        help="sample rate (Hz), default the shaper's (1000)")
    parser.add_argument("--oat-delay", type=_positive, default=None, help="OAT delay T (s), default 0.2/f0")
    parser.add_argument("--stroke", nargs=2, type=float, metavar=("MIN", "MAX"), default=None,
                        help="stroke (m), default the shaper's -0.05 0.60")
    parser.add_argument("--max-velocity", type=_positive, default=None, help="m/s, default 1.5")
    parser.add_argument("--max-acceleration", type=_positive, default=None,
                        help="m/s^2, default 20 (a velocity step counts as step x rate)")
    parser.add_argument("--large-swing", action="store_true",
                        help="correct the design for the nonlinear pendulum, eq. (36)")
    parser.add_argument("--length", type=_positive, default=None,
                        help="--large-swing: L_eq (m), default the measured rig's")
    parser.add_argument("--json", default=None, metavar="FILE", help="write t, position, velocity, acceleration, metrics")


def _design(args):
    """(trajectory, large-swing design or None) of the arguments, within the shaper's limits."""
    from zvshape_ros.cli.shaper_defaults import limits as shaper_limits
    from zvshape_ros.cli.shaper_defaults import request_defaults
    from zvshape_ros.errors import InputError
    from zvshape_ros.shaping import Mode, design_move
    from zvshape_ros.shaping.request import check_limits

    defaults = request_defaults()
    lo, hi = args.stroke or (None, None)
    use = args.use or defaults.use
    # a design of the acceleration (Fig. 6) changes the velocity: it need not end at rest
    limits = shaper_limits(stroke_min=lo, stroke_max=hi, max_velocity=args.max_velocity,
                           max_acceleration=args.max_acceleration,
                           end_at_rest=use != "acceleration")
    rate = args.rate or defaults.sample_rate
    if rate > limits.max_sample_rate:
        raise InputError("rate", rate, f"<= {limits.max_sample_rate:g} Hz (max_sample_rate)")
    if args.mode:
        modes = [Mode.from_damped(f, z) if args.freq_kind == "damped" else Mode(f, z)
                 for f, z in args.mode]
    else:
        modes = list(defaults.modes)  # the shaper's are damped frequencies
    design = dict(unshaped=args.unshaped or defaults.unshaped, use=use,
                  distance=args.distance, velocity_change=args.velocity_change,
                  duration=args.duration, unshaped_duration=args.unshaped_duration, rate=rate,
                  oat_delay=args.oat_delay, base=args.base, max_duration=limits.max_duration,
                  max_samples=limits.max_samples)
    method = args.method or defaults.method
    swing = None
    if args.large_swing:
        from zvshape_ros.shaping.large_swing import design_large_swing

        if len(modes) != 1:
            raise InputError("mode", len(modes), "one mode for --large-swing",
                             "the correction moves one design mode")
        length = args.length
        if length is None:
            from zvshape_ros.rig import load_rig_config

            length = load_rig_config("measured").length_equivalent
        swing = design_large_swing(method, mode=modes[0], length=length, **design)
        tr = swing.trajectory
    else:
        tr = design_move(method, modes=modes, **design)
    amount = 1.0 if use != "acceleration" else 0.0  # design_move's default amount
    check_limits(tr, limits, {"distance": amount if args.distance is None else args.distance,
                              "velocity_change": args.velocity_change or 0.0,
                              "duration": args.duration or 0.0,
                              "unshaped_duration": args.unshaped_duration or 0.0})
    return tr, swing


def run(args):
    from zvshape_ros.errors import InputError
    from zvshape_ros.shaping import predict

    try:
        tr, swing = _design(args)
    except InputError as err:
        print(f"zvshape plan: error: {err}", file=sys.stderr)
        return 2
    metrics = tr.metrics()
    pr = predict(tr)
    metrics.update(peak_transient=pr["peak_transient"], residual=pr["residual"],
                   residual_modes=pr["residual_modes"], amplitude=tr.amplitude, samples=len(tr.t))
    if swing is not None:
        metrics.update(large_swing_design_fd=swing.design_mode.fd,
                       large_swing_design_zeta=swing.design_mode.zeta,
                       eq36_linear_residual_deg=math.degrees(swing.linear_residual),
                       eq36_residual_deg=math.degrees(swing.residual),
                       large_swing_iterations=swing.iterations)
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
