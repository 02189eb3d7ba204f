"""Run the paper's two experiments (Sec. 5) on the simulated rig, and three more, and report them.

Starts the node suite as separate processes (shaper, player, rig simulator, evaluator,
recorder) on a DDS domain of its own, on loopback, and executes through the
``ExecuteMove`` action:

1. t_f = 0.9 s, 220 mm, velocity command, trapezoid = pulse 1/f_d convolved with a pulse
   0.9 - 1/f_d: designed without damping (eq. 38) and with it (eq. 39);
2. t_f = 0.76 s, 160 mm, versine unshaped: proposed (eq. 40) against the positive ZV,
   negative ZV (P = 1) and OAT shapers, plus the unshaped versine as baseline;
2-FF. Experiment 2 again on the rig's feed-forward carriage (``<rig>_ff``, if there is
   one), plus the proposed and positive ZV designs corrected for large swings;
2-NL. Experiment 2's four shaped designs on the ideal carriage with the nonlinear pendulum
   of eq. (36) (``ideal_nonlinear``), plus the large-swing proposed and positive ZV;
3. the two-mode crane (``double_pendulum``; ``double_pendulum_ideal`` with ``--rig
   ideal``), t_f = 1.8 s, 300 mm, versine: the proposed method for mode 1 only and for
   both modes (eq. 23), positive ZV x ZV, the unshaped versine; residual per mode.

Each rig gets a suite of its own; moves alternate in direction (out and back) so the
carriage stays inside its stroke. Prints the tables, and writes the bags, PNG plots
(Figs. 16-17 style), report.md and results.json (the tables' rows) into ``--out``
(default ``bags/demo/<date-time>``).
"""

import collections
import json
import math
import sys
import time
from pathlib import Path


from zvshape_ros import rosenv
from zvshape_ros.cli.analyze import add_namespace_argument

#: (experiment, label, method, unshaped, duration [s], distance [m], modes): modes None = the
#: shaper's configured (1.42 Hz, 0.15), "large" = corrected for eq. (36) (shaping.large_swing),
#: "mode1" / "modes" = the two-mode rig's first / both modes
EXP2 = (
    ("proposed (eq. 40)", "proposed", "versine", 0.76, 0.16, None),
    ("positive ZV", "zv", "versine", 0.76, 0.16, None),
    ("negative ZV (P = 1)", "zv_negative", "versine", 0.76, 0.16, None),
    ("OAT filter", "oat", "versine", 0.76, 0.16, None),
    ("unshaped versine", "unshaped", "versine", 0.76, 0.16, None),
)
LARGE = (
    ("proposed, large-swing design", "proposed", "versine", 0.76, 0.16, "large"),
    ("positive ZV, large-swing design", "zv", "versine", 0.76, 0.16, "large"),
)
EXPERIMENTS = (
    ("1", "undamped design (eq. 38)", "proposed_undamped", "pulse", 0.9, 0.22, None),
    ("1", "damped design (eq. 39)", "proposed_i", "pulse", 0.9, 0.22, None),
    *(("2",) + row for row in EXP2),
    *(("2-FF",) + row for row in EXP2 + LARGE),
    *(("2-NL",) + row for row in EXP2[:4] + LARGE),
    ("3", "unshaped versine", "unshaped", "versine", 1.8, 0.30, "mode1"),
    ("3", "proposed, mode 1 only", "proposed", "versine", 1.8, 0.30, "mode1"),
    ("3", "proposed, both modes (eq. 23)", "proposed", "versine", 1.8, 0.30, "modes"),
    ("3", "positive ZV x ZV, both modes", "zv", "versine", 1.8, 0.30, "modes"),
)
GROUPS = ("1", "2", "2-FF", "2-NL", "3")
TITLES = {"1": "Experiment 1: t_f = 0.9 s, 220 mm (Fig. 16)",
          "2": "Experiment 2: t_f = 0.76 s, 160 mm, versine (Fig. 17)",
          "2-FF": "Experiment 2 on the carriage with feed-forward",
          "2-NL": "Experiment 2, ideal carriage, nonlinear pendulum (eq. 36)",
          "3": "Experiment 3: two-mode crane, t_f = 1.8 s, 300 mm"}
#: Sec. 5: peak |theta| of the others relative to the proposed method, measured on the rig
PAPER_RATIOS = {"zv": 1.38, "zv_negative": 1.29, "oat": 1.43}
COLUMNS = ("exp", "method", "residual [deg]", "peak |theta| [deg]", "ratio to proposed",
           "paper ratio", "predicted ratio", "acc. sign changes", "late/missed/rig missing", "bag")
COLUMNS3 = ("exp", "method", "mode 1 residual [deg]", "mode 2 residual [deg]",
            "hook residual [deg]", "payload residual [deg]", "peak hook [deg]",
            "peak payload [deg]", "duration [s]", "bag")


def rig_of(group, rig):
    """The rig config each experiment runs on, for the demo's ``--rig``."""
    from zvshape_ros.rig import find_config
    from zvshape_ros.errors import InputError

    if group == "2-FF":
        try:
            find_config(f"{rig}_ff")
        except InputError:
            return None  # no feed-forward variant of this rig (the ideal one tracks exactly)
        return f"{rig}_ff"
    if group == "2-NL":
        return "ideal_nonlinear"
    if group == "3":
        return "double_pendulum_ideal" if rig == "ideal" else "double_pendulum"
    return rig


def add_arguments(parser):
    parser.add_argument("--rig", default="measured",
                        help="rig config of experiments 1-2: measured (default), table4, ideal or a YAML path "
                             "(2-FF runs on <rig>_ff, 2-NL on ideal_nonlinear, 3 on double_pendulum)")
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                        help="rig clock (default lockstep: physics independent of jitter)")
    parser.add_argument("--out", default=None, help="output folder (default bags/demo/<stamp>)")
    parser.add_argument("--settle", type=float, default=3.0,
                        help="observation after each move [s] (default 3)")
    parser.add_argument("--only", choices=GROUPS, default=None,
                        help="run only this experiment (2-FF: Experiment 2 on the feed-forward "
                             "carriage; 2-NL: on the ideal carriage with eq. 36; 3: two-mode crane)")
    add_namespace_argument(parser, "the suite's namespace (default /zvshape)")


def _move(method, unshaped, duration, distance, modes=()):
    from zvshape_interfaces.msg import MoveRequest

    return MoveRequest(method=method, unshaped=unshaped, use="velocity", duration=duration,
                       distance=distance, mode_frequencies=[float(m[0]) for m in modes],
                       damping_ratios=[float(m[1]) for m in modes])


def outside_stroke(result, codes):
    """True if ``result`` (an ``ExecuteMove.Result``; ``codes`` its class) is the shaper's
    refusal of the distance from where the carriage stands: the demo's distances are valid
    from the middle, so only the stroke refuses one. Decided by code and field, not text.

    >>> from types import SimpleNamespace as NS
    >>> codes = NS(PLAN_REFUSED=7)
    >>> outside_stroke(NS(success=False, code=7, field="distance"), codes)
    True
    >>> outside_stroke(NS(success=False, code=7, field="duration"), codes)
    False
    """
    return not result.success and result.code == codes.PLAN_REFUSED and \
        result.field == "distance"


def _fmt(x, digits=3):
    return "nan" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _design_modes(spec, method, config, cache):
    """(f_d, zeta) pairs of a row's modes spec on ``config``."""
    if spec is None:
        return ()
    if spec in ("mode1", "modes"):
        modes = config.modes
        return [(m.fd, m.zeta) for m in (modes[:1] if spec == "mode1" else modes)]
    from zvshape_ros.shaping import Mode
    from zvshape_ros.shaping.large_swing import design_large_swing

    if method not in cache:  # Experiment 2's move corrected for this rig's eq. (36)
        t0 = time.perf_counter()
        d = design_large_swing(method, mode=Mode.from_damped(config.fd, config.zeta),
                               length=config.length_equivalent, distance=0.16, duration=0.76,
                               unshaped="versine")
        cache[method] = d
        print(f"    large-swing design of {method}: f_d {d.design_mode.fd:.4f} Hz, zeta "
              f"{d.design_mode.zeta:.4f} ({d.simulations} simulations, "
              f"{time.perf_counter() - t0:.2f} s); eq. (36) residual "
              f"{math.degrees(d.linear_residual):.3f} -> {math.degrees(d.residual):.2g} deg",
              flush=True)
    return [(cache[method].design_mode.fd, cache[method].design_mode.zeta)]


def _run_suite(rig, rows, args, out, results):
    """Start a suite on ``rig``, execute ``rows``; append (row, plan, result, config)."""
    from zvshape_ros.cli.progress import MoveProgress
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters
    from zvshape_ros.rig import load_rig_config

    config = load_rig_config(rig)
    suite = Suite(run_parameters(rig, args.clock, (out / "bags").resolve()),
                  log_dir=out / "logs" / rig, namespace=args.namespace)
    demo, cache = None, {}
    try:
        suite.start()
        demo = MoveClient("zvshape_demo", handle_sigint=True, namespace=args.namespace)
        missing = demo.wait_ready(60.0)
        if missing:
            print(f"zvshape demo: the node suite did not come up: {missing}; logs in "
                  f"{out / 'logs' / rig}", file=sys.stderr)
            return 1
        sign = 1.0
        for row in rows:
            exp, label, method, unshaped, duration, distance, spec = row
            modes = _design_modes(spec, method, config, cache)
            plan = demo.plan(_move(method, unshaped, duration, distance, modes))
            if not plan.success:
                print(f"  {label}: shaper refused: {plan.message}", file=sys.stderr)
                return 1
            print(f"  exp {exp} ({rig}): {label} ({method}, {unshaped}, t_f {duration} s, "
                  f"{sign * distance * 1e3:+.0f} mm) ...", flush=True)
            for _ in range(2):
                move = _move(method, unshaped, duration, sign * distance, modes)
                bar = MoveProgress(f"exp {exp} {method}")
                try:
                    result = demo.execute(demo.ExecuteMove.Goal(move=move, bag_name=method,
                                                                 settle_time=args.settle),
                                          progress=bar)
                finally:
                    bar.close()
                if not outside_stroke(result, demo.ExecuteMove.Result):
                    break
                sign = -sign  # a move before failed where the carriage was: go the other way
            if not result.success:
                print(f"    failed: {result.message}", file=sys.stderr)
            results.append((row, plan, result, config))
            sign = -sign
    finally:
        if demo is not None:
            demo.close()
        codes = suite.stop()
        bad = {n: c for n, c in codes.items() if c not in (0, None)}
        if bad:
            print(f"zvshape demo: nodes exited with {bad}; logs in {out / 'logs' / rig}",
                  file=sys.stderr)
    return 0


def run(args):
    from zvshape_ros.analysis import plots, render
    from zvshape_ros.analysis.report import moves_from_run
    from zvshape_ros.bag.run import load_run
    from zvshape_ros.nodes.common import trajectory_from_msg

    _, domain = rosenv.apply_for_run()
    out = Path(args.out or Path("bags") / "demo" / time.strftime("%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    print(f"zvshape demo: rig '{args.rig}', clock {args.clock}, ROS_DOMAIN_ID={domain} "
          f"(loopback), output {out}", flush=True)
    # consecutive experiments on the same rig share one suite, but each row of Experiment 3
    # gets a rig of its own: its mode 1 (zeta 0.014) still swings from the move before for
    # a minute, and the table compares the designs from rest
    plan_rigs = []
    for e in EXPERIMENTS:
        rig = rig_of(e[0], args.rig)
        if args.only not in (None, e[0]) or rig is None:
            continue
        if not plan_rigs or plan_rigs[-1][0] != rig or e[0] == "3":
            plan_rigs.append((rig, []))
        plan_rigs[-1][1].append(e)
    results = []
    try:
        for rig, rows in plan_rigs:
            if _run_suite(rig, rows, args, out, results):
                return 1
    except KeyboardInterrupt:
        print("\nzvshape demo: interrupted; stopping the nodes (bags are closed)", file=sys.stderr)
        return 130

    proposed = {}
    for (exp, _, method, *_, spec), plan, result, _ in results:
        if method in ("proposed_i", "proposed") and spec is None and result.success:
            proposed[exp] = (result.peak_transient, plan.predicted_peak)
    rows, rows3 = [], []
    commands, angles = collections.defaultdict(list), collections.defaultdict(list)
    for (exp, label, method, *_, spec), plan, result, config in results:
        stats = result.setpoint_stats
        t, pos, vel, _ = trajectory_from_msg(plan.trajectory)
        if result.success:
            commands[exp].append((label, t, vel, pos))
        if exp == "3":
            rows3.append(_row3(exp, label, plan, result, config, angles))
            continue
        ref = proposed.get(exp)
        ratio = result.peak_transient / ref[0] if ref and result.success else math.nan
        predicted = plan.predicted_peak / ref[1] if ref else math.nan
        if not result.success:
            rows.append((exp, label, "failed", "", "", "", _fmt(predicted, 2),
                         plan.acceleration_sign_changes, f"{stats.late}/{stats.missed}/{stats.missing}",
                         result.message))
            continue
        rows.append((exp, label, _fmt(math.degrees(result.residual_amplitude), 4),
                     _fmt(math.degrees(result.peak_transient), 3), _fmt(ratio, 2),
                     _fmt(PAPER_RATIOS.get(method), 2) if method in PAPER_RATIOS and exp == "2" else "",
                     _fmt(predicted, 2), plan.acceleration_sign_changes,
                     f"{stats.late}/{stats.missed}/{stats.missing}", result.bag_path or result.message))
        if result.bag_path:
            for move in moves_from_run(load_run(result.bag_path, require=("gyro",))):
                if move.report is not None:
                    angles[exp].append((label, move.report.t, move.report.theta, move.duration))

    (out / "results.json").write_text(json.dumps(
        [dict(zip(COLUMNS, row)) for row in rows] + [dict(zip(COLUMNS3, row)) for row in rows3],
        indent=1))
    tables = []
    if rows:
        tables.append(render.text_table(COLUMNS, rows))
    if rows3:
        tables.append(render.text_table(COLUMNS3, rows3))
    print("\n" + "\n\n".join(tables) + "\n")
    figures = []
    for exp in GROUPS:
        stem = f"exp{exp.lower().replace('-', '')}"
        if commands[exp]:
            figures.append(plots.plot_commands(commands[exp], out / f"{stem}_commands.png", TITLES[exp]))
        if angles[exp]:
            figures.append(plots.plot_angles(angles[exp], out / f"{stem}_theta.png", TITLES[exp]))
        for part in ("hook", "payload"):
            if angles[(exp, part)]:
                figures.append(plots.plot_angles(angles[(exp, part)], out / f"{stem}_{part}.png",
                                                 f"{TITLES[exp]}: {part} angle"))
    elapsed = time.monotonic() - t_start
    report = out / "report.md"
    report.write_text("\n".join([
        "# zvshape demo: the paper's Sec. 5 experiments on the simulated rig", "",
        f"Rig config `{args.rig}`, clock `{args.clock}`, settle {args.settle} s, "
        f"{time.strftime('%Y-%m-%d %H:%M:%S')}, {elapsed:.0f} s.", "",
        "Residual: amplitude at t_f of the damped sinusoid fitted to theta after the move. "
        "Ratio: peak |theta| during the move relative to the proposed design of the same "
        "experiment; paper ratio: measured on the real rig (Sec. 5); predicted ratio: from the "
        "shaper's linear model. Experiments 2-FF and 2-NL repeat Experiment 2 on the "
        f"feed-forward carriage (`{args.rig}_ff`) and on the ideal carriage with the nonlinear "
        "pendulum of eq. (36) (`ideal_nonlinear`); the large-swing rows are designed for eq. (36) "
        "(`zvshape_ros.shaping.large_swing`).", "",
        *([render.markdown_table(COLUMNS, rows), ""] if rows else []),
        *(["Experiment 3, two-mode crane (hook + payload, `" + rig_of("3", args.rig) + "`): "
           "residual per mode from the modal decomposition of the two angles, per angle the "
           "largest swing right after t_f (`zvshape_ros.analysis.modal`).", "",
           render.markdown_table(COLUMNS3, rows3), ""] if rows3 else []),
        *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    print(f"report: {report}\nplots: {', '.join(str(f) for f in figures)}\n"
          f"zvshape demo: {len(results)} moves in {elapsed:.0f} s")
    return 0 if all(r[2].success for r in results) and results else 1


def _row3(exp, label, plan, result, config, angles):
    """A row of the two-mode table, from the move's bag (both gyros)."""
    from zvshape_ros import names
    from zvshape_ros.analysis.modal import modal_residual_from_gyros
    from zvshape_ros.analysis.report import moves_from_run
    from zvshape_ros.bag.run import load_run

    nan = math.nan
    values = [nan] * 6
    if result.success and result.bag_path:
        hook = load_run(result.bag_path, require=("gyro",))
        payload = load_run(result.bag_path, gyro_topic=names.PAYLOAD_GYRO_TOPIC, require=("gyro",))
        for part, run_ in (("hook", hook), ("payload", payload)):
            for move in moves_from_run(run_):
                if move.report is not None:
                    angles[(exp, part)].append((label, move.report.t, move.report.theta,
                                                move.duration))
        move = moves_from_run(hook)[-1]
        res = modal_residual_from_gyros(
            [hook.gyro_stamp_ns, payload.gyro_stamp_ns], [hook.gyro_rate, payload.gyro_rate],
            move.start_ns, move.duration, config.modes, move.window)
        values = [*res.mode_residual, *res.angle_residual, *res.angle_peak]
    return (exp, label, *[_fmt(math.degrees(v), 4) for v in values], _fmt(plan.duration, 3),
            result.bag_path or result.message)
