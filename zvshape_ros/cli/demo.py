"""Run the paper's two experiments (Sec. 5) on the simulated rig and report them.

Starts the node suite as separate processes (shaper, player, rig simulator, evaluator,
recorder) on a DDS domain of its own, on loopback, and executes through the
``ExecuteMove`` action:

1. t_f = 0.9 s, 220 mm, velocity command, trapezoid = pulse 1/f_d convolved with a pulse
   0.9 - 1/f_d: designed without damping (eq. 38) and with it (eq. 39);
2. t_f = 0.76 s, 160 mm, versine unshaped: proposed (eq. 40) against the positive ZV,
   negative ZV (P = 1) and OAT shapers, plus the unshaped versine as baseline.

Moves alternate in direction (out and back) so the carriage stays inside its stroke.
Prints the table, and writes the bags, PNG plots (Figs. 16-17 style), report.md and
results.json (the table's rows) into ``--out`` (default ``bags/demo/<date-time>``).
"""

import json
import math
import sys
import time
from pathlib import Path


from zvshape_ros import rosenv

#: (experiment, label, method, unshaped, duration [s], distance [m], paper equation)
EXPERIMENTS = (
    (1, "undamped design (eq. 38)", "proposed_undamped", "pulse", 0.9, 0.22, "38"),
    (1, "damped design (eq. 39)", "proposed_i", "pulse", 0.9, 0.22, "39"),
    (2, "proposed (eq. 40)", "proposed", "versine", 0.76, 0.16, "40"),
    (2, "positive ZV", "zv", "versine", 0.76, 0.16, ""),
    (2, "negative ZV (P = 1)", "zv_negative", "versine", 0.76, 0.16, ""),
    (2, "OAT filter", "oat", "versine", 0.76, 0.16, ""),
    (2, "unshaped versine", "unshaped", "versine", 0.76, 0.16, ""),
)
#: Sec. 5: peak |theta| of the others relative to the proposed method, measured on the rig
PAPER_RATIOS = {"zv": 1.38, "zv_negative": 1.29, "oat": 1.43}
COLUMNS = ("exp", "method", "residual [deg]", "peak |theta| [deg]", "ratio to proposed",
           "paper ratio", "predicted ratio", "acc. sign changes", "late/missed/rig missing", "bag")


def add_arguments(parser):
    parser.add_argument("--rig", default="measured",
                        help="rig config: measured (default), table4, ideal or a YAML path")
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                        help="rig clock (default lockstep: physics independent of jitter)")
    parser.add_argument("--out", default=None, help="output folder (default bags/demo/<stamp>)")
    parser.add_argument("--settle", type=float, default=3.0,
                        help="observation after each move [s] (default 3)")
    parser.add_argument("--only", type=int, choices=(1, 2), default=None,
                        help="run only experiment 1 or 2")


def _move(method, unshaped, duration, distance):
    from zvshape_interfaces.msg import MoveRequest

    return MoveRequest(method=method, unshaped=unshaped, use="velocity", duration=duration,
                       distance=distance)


def _fmt(x, digits=3):
    return "nan" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def run(args):
    from zvshape_ros.analysis import plots, render
    from zvshape_ros.analysis.report import moves_from_run
    from zvshape_ros.bag.run import load_run
    from zvshape_ros.cli.progress import MoveProgress
    from zvshape_ros.nodes.client import MoveClient
    from zvshape_ros.nodes.common import trajectory_from_msg
    from zvshape_ros.nodes.launcher import Suite, run_parameters

    _, domain = rosenv.apply_for_run()
    out = Path(args.out or Path("bags") / "demo" / time.strftime("%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    experiments = [e for e in EXPERIMENTS if args.only in (None, e[0])]
    print(f"zvshape demo: rig '{args.rig}', clock {args.clock}, ROS_DOMAIN_ID={domain} "
          f"(loopback), output {out}", flush=True)
    suite = Suite(run_parameters(args.rig, args.clock, (out / "bags").resolve()),
                  log_dir=out / "logs")
    rows, results = [], []
    demo = None
    try:
        suite.start()
        demo = MoveClient("zvshape_demo", handle_sigint=True)
        missing = demo.wait_ready(60.0)
        if missing:
            print(f"zvshape demo: the node suite did not come up: {missing}; logs in "
                  f"{out / 'logs'}", file=sys.stderr)
            return 1
        sign = 1.0
        for exp, label, method, unshaped, duration, distance, _ in experiments:
            move = _move(method, unshaped, duration, sign * distance)
            plan = demo.plan(_move(method, unshaped, duration, distance))
            if not plan.success:
                print(f"  {label}: shaper refused: {plan.message}", file=sys.stderr)
                return 1
            print(f"  exp {exp}: {label} ({method}, {unshaped}, t_f {duration} s, "
                  f"{sign * distance * 1e3:+.0f} mm) ...", flush=True)
            bar = MoveProgress(f"exp {exp} {method}")
            try:
                result = demo.execute(demo.ExecuteMove.Goal(move=move, bag_name=method,
                                                             settle_time=args.settle), progress=bar)
            finally:
                bar.close()
            if not result.success:
                print(f"    failed: {result.message}", file=sys.stderr)
            results.append((exp, label, method, plan, result))
            sign = -sign
    except KeyboardInterrupt:
        print("\nzvshape demo: interrupted; stopping the nodes (bags are closed)", file=sys.stderr)
        return 130
    finally:
        if demo is not None:
            demo.close()
        codes = suite.stop()
        bad = {n: c for n, c in codes.items() if c not in (0, None)}
        if bad:
            print(f"zvshape demo: nodes exited with {bad}; logs in {out / 'logs'}", file=sys.stderr)

    proposed = {1: None, 2: None}
    for exp, _, method, plan, result in results:
        if method in ("proposed_i", "proposed") and result.success:
            proposed[exp] = (result.peak_transient, plan.predicted_peak)
    commands, angles = {1: [], 2: []}, {1: [], 2: []}
    for exp, label, method, plan, result in results:
        ref = proposed[exp]
        ratio = result.peak_transient / ref[0] if ref and result.success else math.nan
        predicted = plan.predicted_peak / ref[1] if ref else math.nan
        stats = result.setpoint_stats
        if not result.success:
            rows.append((exp, label, "failed", "", "", "", _fmt(predicted, 2),
                         plan.acceleration_sign_changes, f"{stats.late}/{stats.missed}/{stats.missing}",
                         result.message))
            continue
        rows.append((exp, label, _fmt(math.degrees(result.residual_amplitude), 4),
                     _fmt(math.degrees(result.peak_transient), 3), _fmt(ratio, 2),
                     _fmt(PAPER_RATIOS.get(method), 2) if method in PAPER_RATIOS else "",
                     _fmt(predicted, 2), plan.acceleration_sign_changes,
                     f"{stats.late}/{stats.missed}/{stats.missing}", result.bag_path or result.message))
        t, pos, vel, _ = trajectory_from_msg(plan.trajectory)
        commands[exp].append((label, t, vel, pos))
        if result.bag_path:
            for move in moves_from_run(load_run(result.bag_path, require=("gyro",))):
                if move.report is not None:
                    angles[exp].append((label, move.report.t, move.report.theta, move.duration))

    (out / "results.json").write_text(json.dumps(
        [dict(zip(COLUMNS, row)) for row in rows], indent=1))
    table = render.text_table(COLUMNS, rows)
    print("\n" + table + "\n")
    figures = []
    for exp, title in ((1, "Experiment 1: t_f = 0.9 s, 220 mm (Fig. 16)"),
                       (2, "Experiment 2: t_f = 0.76 s, 160 mm, versine (Fig. 17)")):
        if commands[exp]:
            figures.append(plots.plot_commands(commands[exp], out / f"exp{exp}_commands.png", title))
        if angles[exp]:
            figures.append(plots.plot_angles(angles[exp], out / f"exp{exp}_theta.png", title))
    report = out / "report.md"
    report.write_text("\n".join([
        "# zvshape demo: the paper's Sec. 5 experiments on the simulated rig", "",
        f"Rig config `{args.rig}`, clock `{args.clock}`, settle {args.settle} s, "
        f"{time.strftime('%Y-%m-%d %H:%M:%S')}.", "",
        "Residual: amplitude at t_f of the damped sinusoid fitted to theta after the move. "
        "Ratio: peak |theta| during the move relative to the proposed design of the same "
        "experiment; paper ratio: measured on the real rig (Sec. 5); predicted ratio: from the "
        "shaper's linear model.", "",
        render.markdown_table(COLUMNS, rows), "",
        *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    print(f"report: {report}\nplots: {', '.join(str(f) for f in figures)}")
    return 0 if all(r[4].success for r in results) and results else 1
