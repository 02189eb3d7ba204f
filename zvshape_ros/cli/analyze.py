"""Analyse recorded bags: residual vibration, transient, settling, identified f_d and zeta.

Reads rosbag2 folders or single .mcap files, without a ROS graph. Theta is re-integrated
from the gyro rate with the live evaluator's own functions, so the numbers equal the live
ResidualReport recorded in the bag when the same gyro samples are used. Bags from other
recorders work too: name the sensor_msgs/Imu and sensor_msgs/JointState topics, and, if
the bag has no zvshape move events, the move (--move-start, --duration); without either,
the free oscillation is identified.

Each move is listed with its outcome: finished, cancelled, aborted, stopped (the player
was shut down mid-move) or incomplete (the bag ends before the move did: recorder or
player killed). Moves that did not end normally get their numbers up to the end of their
data; a residual window too short for a fit (under one period of the planned f_d) gives
NaN and says why. Per bag, the recorder's outcome and error (metadata.yaml custom_data)
and what the bag lost (no metadata.yaml, an MCAP recovered without summary, streams
ending early) are listed.

Examples:
  zvshape analyze bags/examples/ideal_proposed
  zvshape analyze bags/examples/* --out report/ --json report/analysis.json
  zvshape analyze other.mcap --gyro-topic /imu/data --gyro-axis y \\
      --carriage-topic /joint_states --move-start 2.0 --duration 0.76
  zvshape analyze plant.mcap --namespace crane_b    # a bag holding several suites

The suite's topics are found in a bag whatever its namespace (/zvshape/gyro,
/crane_a/gyro, ...: by their names' ends); a bag holding several suites needs --namespace.

Exit status: 0 if every bag was analysed, 1 if some bag gave nothing, 2 if none did.
"""

import argparse
import math
import sys

from zvshape_ros import names


def nonneg_float(text):
    """argparse type: a float >= 0 (ros2cli style validator)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return v


def positive_float(text):
    """argparse type: a finite float > 0."""
    v = nonneg_float(text)
    if v == 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return v


def add_namespace_argument(parser, what):
    """``--namespace NS`` (shared by the verbs that read bags or talk to a suite)."""
    parser.add_argument("--namespace", metavar="NS", default=None, type=namespace_arg, help=what)


def namespace_arg(text):
    """argparse type: a ROS namespace (``crane_a``, ``/plant/crane_a``)."""
    try:
        return names.namespace(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_topic_arguments(parser):
    """The topic options shared by ``analyze`` and ``identify``. Relative names (the
    defaults) are resolved within the suite's namespace in the bag."""
    add_namespace_argument(parser, "the suite to read when a bag holds several (their "
                                   "namespaces, e.g. crane_a; default: the only one in it)")
    parser.add_argument("--gyro-topic", default=names.GYRO_TOPIC,
                        help="sensor_msgs/msg/Imu topic of the pendulum gyro (default %(default)s, "
                             "within the suite's namespace; /absolute names as they are)")
    parser.add_argument("--gyro-axis", choices=("x", "y", "z"), default="z",
                        help="angular_velocity component that is the pendulum rate (default z)")
    parser.add_argument("--carriage-topic", default=names.CARRIAGE_TOPIC,
                        help="sensor_msgs/msg/JointState topic of the carriage (default %(default)s)")
    parser.add_argument("--setpoint-topic", default=names.SETPOINT_TOPIC,
                        help="zvshape_interfaces/msg/Setpoint topic, optional (default %(default)s)")
    parser.add_argument("--rest-window", type=positive_float, default=0.5,
                        help="gyro bias window before the move start [s] (default 0.5, as the evaluator)")


def add_arguments(parser):
    parser.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 folder or .mcap file")
    add_topic_arguments(parser)
    parser.add_argument("--move-start", type=nonneg_float, default=None,
                        help="for bags without move events: move start [s after the first gyro sample]")
    parser.add_argument("--duration", type=positive_float, default=None,
                        help="with --move-start: the move's t_f [s]")
    parser.add_argument("--window", type=positive_float, default=3.0,
                        help="residual window after t_f [s] (default 3, capped by the move's settle time)")
    parser.add_argument("--settling-threshold-deg", type=nonneg_float, default=0.5,
                        help="settled below this |theta| [deg] (default 0.5)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="write report.md and PNG plots (command, carriage, theta) into DIR")
    parser.add_argument("--no-plots", action="store_true", help="with --out: Markdown only")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help="write the results as JSON (schema zvshape.analyze/1); - for stdout")
    parser.add_argument("--quiet", "-q", action="store_true", help="no text summary on stdout")


def run(args):
    import json

    from zvshape_ros.analysis import analyze as A
    from zvshape_ros.cli.progress import counter
    from zvshape_ros.analysis import render
    from zvshape_ros.bag.errors import BagError

    if (args.move_start is None) != (args.duration is None):
        print("zvshape analyze: error: --move-start and --duration go together", file=sys.stderr)
        return 2
    analyses, failed = [], []
    for k, path in enumerate(args.bags, 1):
        if len(args.bags) > 1:
            counter(k, len(args.bags), f"analysing {path}")
        try:
            a = A.analyze_bag(path, gyro_topic=args.gyro_topic, carriage_topic=args.carriage_topic,
                              setpoint_topic=args.setpoint_topic, gyro_axis=args.gyro_axis,
                              move_start=args.move_start, duration=args.duration,
                              window=args.window, rest_window=args.rest_window,
                              settling_threshold=math.radians(args.settling_threshold_deg),
                              namespace=args.namespace)
        except (BagError, ValueError) as err:
            print(f"zvshape analyze: error: {err}", file=sys.stderr)
            failed.append(path)
            continue
        for w in a.warnings:
            print(f"zvshape analyze: warning: {w}", file=sys.stderr)
        if not any(m.fields for m in a.moves):
            why = "; ".join(m.error for m in a.moves if m.error) or "no move in it"
            print(f"zvshape analyze: error: {path}: nothing could be analysed: {why}", file=sys.stderr)
            failed.append(path)
        analyses.append(a)
    if analyses and not args.quiet and args.json != "-":
        print(render.format_text(analyses))
    if args.json == "-":
        print(json.dumps(render.to_json(analyses), indent=2))
    elif args.json:
        render.write_json(args.json, analyses)
    if args.out and analyses:
        files = render.write_report(analyses, args.out, plots=not args.no_plots)
        if not args.quiet:
            print(f"wrote {len(files)} file(s) to {args.out}: " + ", ".join(f.name for f in files))
    if not failed:
        return 0
    return 2 if len(failed) == len(args.bags) else 1
