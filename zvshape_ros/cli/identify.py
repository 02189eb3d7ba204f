"""Identify the pendulum's f_d and zeta (and a second mode if present) from a free oscillation.

From a bag: the gyro is integrated into theta as the evaluator does and the swing after
the (last) move is fitted -- log decrement and a damped-sinusoid least-squares fit, with
their standard uncertainties. With --excite: a short unshaped move is commanded on the
rig (by default a simulated suite started here, on a domain of its own; --live uses the
running graph), recorded, and identified. --write FILE writes the modes as a ROS 2
parameters file that the shaper node loads (not when the record shows no clear
oscillation, unless --force; the exit code is then 1):

  /**/zvshape_shaper:
    ros__parameters: {mode_frequencies: [...], damping_ratios: [...]}

Examples:
  zvshape identify bags/examples/measured_unshaped --write config/modes.yaml
  zvshape identify --excite --rig table4 --json -
  zvshape launch ... then: zvshape identify --excite --live
"""

import json
import sys
import tempfile
import time
from pathlib import Path

from zvshape_ros.cli.analyze import add_topic_arguments, nonneg_float, positive_float


def add_arguments(parser):
    parser.add_argument("bag", nargs="?", metavar="BAG", help="rosbag2 folder or .mcap file")
    add_topic_arguments(parser)
    parser.add_argument("--start", type=nonneg_float, default=None,
                        help="analysed span start [s after the first gyro sample]; default: "
                             "--after seconds after the last move's t_f, or the whole record")
    parser.add_argument("--end", type=positive_float, default=None,
                        help="analysed span end [s after the first gyro sample] (default: end)")
    parser.add_argument("--after", type=nonneg_float, default=0.3,
                        help="skip this long after t_f, while the carriage comes to rest [s] (default 0.3)")
    parser.add_argument("--modes", type=int, choices=(1, 2), default=2,
                        help="at most this many modes (default 2: a second one is kept only if clear)")
    parser.add_argument("--write", metavar="FILE", default=None,
                        help="write the modes as a shaper parameters file (YAML)")
    parser.add_argument("--json", metavar="FILE", default=None, help="results as JSON; - for stdout")
    parser.add_argument("--force", action="store_true",
                        help="--write even when the record shows no clear oscillation")
    ex = parser.add_argument_group("excitation (--excite)")
    ex.add_argument("--excite", action="store_true",
                    help="command a short move on the rig, record it and identify")
    ex.add_argument("--live", action="store_true",
                    help="with --excite: use the running graph (its player, rig and recorder) "
                         "instead of starting a simulated suite")
    ex.add_argument("--rig", default="measured",
                    help="with --excite: rig config of the simulated suite: measured, table4, "
                         "ideal or a path (default measured)")
    ex.add_argument("--distance", type=float, default=0.05, help="move distance [m] (default 0.05)")
    ex.add_argument("--duration", type=positive_float, default=0.3, help="move t_f [s] (default 0.3)")
    ex.add_argument("--method", default="unshaped", help="shaping method of the move (default unshaped)")
    ex.add_argument("--settle", type=positive_float, default=5.0,
                    help="recorded free swing after t_f [s] (default 5)")
    ex.add_argument("--bag-root", default=None,
                    help="where the started suite records (default: a temporary folder)")
    ex.add_argument("--timeout", type=positive_float, default=90.0,
                    help="give up on the rig after this long [s] (default 90)")


def execute_move(*, method, distance, duration, settle, timeout=90.0, namespace=None):
    """Send one ``ExecuteMove`` goal to the running graph; return the action result.

    Waits for the player's action server and the shaper/recorder services first (a just
    started suite offers the action before the services are discovered).

    Raises
    ------
    RuntimeError
        No action server, no answer, or the move failed (the message says why).
    """
    from zvshape_ros.cli.progress import MoveProgress
    from zvshape_ros.suite.client import MoveClient

    with MoveClient(f"zvshape_identify_{int(time.time() * 1e3) % 10**8}",
                    namespace=namespace) as client:
        missing = client.wait_ready(timeout)
        if missing:
            raise RuntimeError(missing)
        bar = MoveProgress(f"excitation ({method})")
        try:
            result = client.execute(method=method, duration=duration, settle_time=settle,
                                    distance=distance, timeout=timeout + settle + duration,
                                    progress=bar)
        finally:
            bar.close()
        if not result.success:
            raise RuntimeError(f"the move failed: {result.message}")
        return result


def excite(args):
    """Record one excitation move (own simulated suite unless ``--live``); return the bag path."""
    from zvshape_ros import rosenv

    suite, domain, tmp = None, None, None
    root = Path(args.bag_root) if args.bag_root else Path(tempfile.mkdtemp(prefix="zvshape-identify-"))
    if not args.live:
        from zvshape_ros.suite.launcher import Suite, run_parameters
        domain = rosenv.claim_domain()  # our own suite must not meet the user's graph
        tmp = root / "logs"
        suite = Suite(run_parameters(args.rig, "lockstep", root.resolve()), log_dir=tmp,
                      namespace=args.namespace).start()
        print(f"zvshape identify: started a simulated suite (rig {args.rig}, ROS_DOMAIN_ID "
              f"{domain}, logs in {tmp})", file=sys.stderr)
    try:
        result = execute_move(method=args.method, distance=args.distance, duration=args.duration,
                              settle=args.settle, timeout=args.timeout, namespace=args.namespace)
    finally:
        if suite is not None:
            suite.stop()
        if domain is not None:
            rosenv.release_domain(domain)
    if not result.bag_path:
        raise RuntimeError("the move was not recorded (no recorder in the graph?)")
    return result.bag_path


def run(args):
    from zvshape_ros.analysis import analyze as A
    from zvshape_ros.analysis import render
    from zvshape_ros.analysis.identify import write_modes_yaml
    from zvshape_ros.bag.errors import BagError
    from zvshape_ros.errors import InputError

    if args.excite == bool(args.bag):
        print("zvshape identify: error: give a BAG or --excite (not both)", file=sys.stderr)
        return 2
    if args.live and not args.excite:
        print("zvshape identify: error: --live goes with --excite", file=sys.stderr)
        return 2
    path = args.bag
    if args.excite:
        try:
            path = excite(args)
        except RuntimeError as err:
            print(f"zvshape identify: error: {err}", file=sys.stderr)
            return 1
        print(f"zvshape identify: recorded {path}", file=sys.stderr)
    try:
        res = A.identify_bag(path, gyro_topic=args.gyro_topic, gyro_axis=args.gyro_axis,
                             carriage_topic=args.carriage_topic, rest_window=args.rest_window,
                             t_start=args.start, t_end=args.end, after=args.after,
                             namespace=args.namespace,
                             max_modes=args.modes)
    except (BagError, InputError, ValueError) as err:
        print(f"zvshape identify: error: {err}", file=sys.stderr)
        return 1
    for w in res["warnings"]:
        print(f"zvshape identify: warning: {w}", file=sys.stderr)
    ident = res["identification"]
    if args.json != "-":
        print(f"{path}: {res['span']}")
        print(render.format_identification(ident))
    written = None
    if args.write and (ident.clear or args.force):
        written = write_modes_yaml(args.write, ident, source=str(path))
        if args.json != "-":
            print(f"wrote {written} (zvshape_shaper mode_frequencies / damping_ratios)")
    elif args.write:
        print(f"zvshape identify: error: not writing {args.write}: no clear oscillation to "
              f"identify (excite the pendulum, choose the span with --start/--end, or --force)",
              file=sys.stderr)
    doc = {"schema": "zvshape.identify/1", "bag": str(path), "span": res["span"],
           "warnings": res["warnings"], "identification": render.identification_to_dict(ident),
           "written": None if written is None else str(written)}
    if args.json == "-":
        print(json.dumps(doc, indent=2))
    elif args.json:
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0 if ident.clear else 1

