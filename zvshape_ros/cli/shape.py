"""Shape a trajectory file: its path convolved with a method's kernel (zvshape_ros.shaping.filter).

Example: zvshape shape path.yaml --method proposed --mode 1.42 0.15 --rate 1000

IN.yaml or IN.json holds a trajectory_msgs/JointTrajectory as `ros2 topic echo` prints
it (joint_names; points, each with time_from_start -- seconds, or {sec, nanosec} --,
positions and optionally velocities), and optionally method, base, sample_rate and
modes ([[f_d, zeta], ...]); options given here win.  The path is the linear
interpolation of the positions.  Writes the shaped trajectory in the same form (with
the added duration, the modes and the method) to --out (default IN_shaped.json; .yaml
for YAML) and a plot of the input and the shaped path of each joint to --plot (default
IN_shaped.png).  The limits are the shaper's defaults unless given.  A refused
trajectory exits with status 2 and one line naming the field and the limit.
"""

import json
import math
import sys
from pathlib import Path


def add_arguments(parser):
    from zvshape_ros.shaping.modes import MEASURED_MODE

    parser.add_argument("input", metavar="IN", help="trajectory file (.yaml, .yml or .json)")
    parser.add_argument("--method", default=None, help="default: the file's, else proposed")
    parser.add_argument("--base", default=None, help="base u_b of the proposed methods (pulse)")
    parser.add_argument("--mode", nargs=2, action="append", metavar=("FD", "ZETA"), type=float,
                        default=None, help="a mode: damped frequency (Hz) and damping ratio; "
                                           "repeatable (default: the file's, else "
                                           f"{MEASURED_MODE.fd:g} {MEASURED_MODE.zeta:g})")
    parser.add_argument("--rate", type=float, default=None, help="sample rate (Hz), default 1000")
    parser.add_argument("--oat-delay", type=float, default=None, help="OAT delay T (s)")
    parser.add_argument("--joints", nargs="+", default=None,
                        help="the joint names accepted (default: any)")
    parser.add_argument("--stroke", nargs=2, type=float, metavar=("MIN", "MAX"), default=None,
                        help="stroke (m), default the shaper's -0.05 0.60")
    parser.add_argument("--max-velocity", type=float, default=None, help="m/s, default 1.5")
    parser.add_argument("--max-acceleration", type=float, default=None,
                        help="m/s^2, default 20 (a velocity step counts as step x rate)")
    parser.add_argument("--out", default=None, help="shaped trajectory (.json or .yaml)")
    parser.add_argument("--plot", default=None, help="plot of input vs shaped path (.png)")


def _seconds(value, where):
    from zvshape_ros.errors import InputError

    if isinstance(value, dict):
        try:
            return float(value.get("sec", 0)) + float(value.get("nanosec", 0)) * 1e-9
        except (TypeError, ValueError):
            raise InputError(where, value, "seconds or {sec, nanosec}") from None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InputError(where, value, "seconds or {sec, nanosec}") from None


def read(path):
    """(joint_names, points, options) of a trajectory file; InputError if malformed."""
    from zvshape_ros.errors import InputError

    text = Path(path).read_text()
    if path.endswith(".json"):
        try:
            doc = json.loads(text)
        except ValueError as err:
            raise InputError("file", path, "valid JSON", str(err)) from None
    else:
        import yaml

        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise InputError("file", path, "valid YAML", str(err).splitlines()[0]) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("points"), list):
        raise InputError("trajectory.points", type(doc).__name__, "a list of points in a mapping")
    names = doc.get("joint_names")
    if not isinstance(names, list):
        raise InputError("trajectory.joint_names", names, "a list of names")
    points = []
    for k, p in enumerate(doc["points"]):
        where = f"trajectory.points[{k}]"
        if not isinstance(p, dict):
            raise InputError(where, p, "a mapping with time_from_start and positions")
        rows = []
        for field in ("positions", "velocities"):
            row = p.get(field) or []
            if not isinstance(row, list):
                raise InputError(f"{where}.{field}", row, "a list of numbers")
            try:
                rows.append([float(x) for x in row])
            except (TypeError, ValueError):
                raise InputError(f"{where}.{field}", row, "a list of numbers") from None
        points.append((_seconds(p.get("time_from_start"), f"{where}.time_from_start"), *rows))
    return [str(n) for n in names], points, doc


def _write(path, names, sp, stem_doc):
    rows = []
    for k, t in enumerate(sp.t.tolist()):
        row = {"time_from_start": t, "positions": sp.positions[k].tolist(),
               "velocities": sp.velocities[k].tolist()}
        if sp.accelerations is not None:
            row["accelerations"] = sp.accelerations[k].tolist()
        rows.append(row)
    doc = {"joint_names": names, "points": rows, "method": sp.method, "base": sp.base,
           "modes": [[m.fd, m.zeta] for m in sp.modes], "sample_rate": sp.rate,
           "added_duration": sp.added_duration, "input_duration": sp.input_duration,
           "duration": sp.duration, "correction": sp.correction,
           "input": stem_doc}
    with open(path, "w") as fh:
        if path.endswith((".yaml", ".yml")):
            import yaml

            yaml.safe_dump(doc, fh, sort_keys=False)
        else:
            json.dump(doc, fh, allow_nan=False)


def _plot(path, names, times, pos, sp):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.6 * len(names)), squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(times, pos[:, j], "o-", color="0.55", label="input (linear path)")
        ax.plot(sp.t, sp.positions[:, j], color="C0", label=f"shaped ({sp.method})")
        ax.axvline(times[-1] + sp.added_duration, color="C0", ls=":", lw=0.8)
        ax.set_ylabel(f"{names[j]} (m)")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time from start (s)")
    modes = ", ".join(f"f_d {m.fd:.3g} Hz, zeta {m.zeta:.3g}" for m in sp.modes)
    axes[0, 0].set_title(f"{sp.method}: {modes}; +{sp.added_duration:.3f} s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args):
    from zvshape_ros.errors import InputError
    from zvshape_ros.shaping.filter import check_trajectory, shape_path
    from zvshape_ros.shaping.modes import MEASURED_MODE, Mode
    from zvshape_ros.cli.shaper_defaults import limits as shaper_limits

    try:
        names, points, doc = read(args.input)
        lo, hi = args.stroke or (None, None)
        limits = shaper_limits(stroke_min=lo, stroke_max=hi, max_velocity=args.max_velocity,
                               max_acceleration=args.max_acceleration)
        times, pos = check_trajectory(names, points, args.joints, limits.max_samples)
        pairs = args.mode or doc.get("modes")
        modes = [Mode.from_damped(float(f), float(z)) for f, z in pairs] if pairs \
            else [MEASURED_MODE]
        rate = args.rate or float(doc.get("sample_rate") or 1000.0)
        if not math.isfinite(rate):
            raise InputError("sample_rate", rate, "finite")
        sp = shape_path(times, pos, args.method or doc.get("method") or "proposed", modes, rate,
                        limits, base=args.base or doc.get("base") or "pulse",
                        oat_delay=args.oat_delay)
    except (InputError, OSError) as err:
        print(f"zvshape shape: error: {err}", file=sys.stderr)
        return 2
    stem = str(Path(args.input).with_suffix(""))
    out = args.out or f"{stem}_shaped.json"
    plot = args.plot or f"{stem}_shaped.png"
    _write(out, names, sp, args.input)
    _plot(plot, names, times, pos, sp)
    print(f"shaped {len(points)} waypoints of {', '.join(names)} with {sp.method}: "
          f"{len(sp.t)} samples at {sp.rate:g} Hz, {sp.input_duration:.4g} s + "
          f"{sp.added_duration:.4g} s added = {sp.duration:.4g} s")
    print(f"wrote {out} and {plot}")
    return 0
