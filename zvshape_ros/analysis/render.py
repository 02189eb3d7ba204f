"""What ``zvshape analyze`` writes: the text summary, Markdown tables and report, the JSON.

Rendering only: the numbers come from :mod:`zvshape_ros.analysis.analyze`, the figures
from :mod:`zvshape_ros.analysis.plots`. :func:`markdown_table` and :func:`text_table` are
the project's tables (``zvshape demo`` writes its results with them too).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from zvshape_ros.analysis import plots as _plots

SCHEMA = "zvshape.analyze/1"


# ---------------------------------------------------------------------------- text

def _deg(x):
    return "-" if x is None or not math.isfinite(x) else f"{math.degrees(x):.4f}"


def _f(x, fmt):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


ROWS = (  # (label, getter) for the per-run block and the side-by-side table
    ("method", lambda m: m.method or "-"),
    ("outcome", lambda m: m.outcome),
    ("t_f [s]", lambda m: _f(m.duration, ".3f")),
    ("stop ramp from [s]", lambda m: _f(m.stop_time, ".3f")),
    ("gyro data until [s]", lambda m: _f(m.data_end, ".3f")),
    ("residual amplitude [deg]", lambda m: _deg((m.fields or {}).get("residual_amplitude"))),
    ("residual peak [deg]", lambda m: _deg((m.fields or {}).get("residual_peak"))),
    ("peak transient |theta| [deg]", lambda m: _deg((m.fields or {}).get("peak_transient"))),
    ("settling time [s]", lambda m: _f((m.fields or {}).get("settling_time"), ".3f")),
    ("identified f_d [Hz]", lambda m: _f((m.fields or {}).get("identified_fd"), ".4f")),
    ("identified zeta", lambda m: _f((m.fields or {}).get("identified_zeta"), ".4f")),
    ("gyro samples", lambda m: _f((m.fields or {}).get("gyro_samples"), "d")),
    ("gyro gaps", lambda m: str(len(m.gaps))),
    ("setpoints (missing)", lambda m: f"{m.setpoints['count']} ({_f(m.setpoints['missing'], 'd')})"),
    ("setpoint mean/max period [ms]", lambda m: (
        f"{_f(m.setpoints['mean_period'] and m.setpoints['mean_period'] * 1e3, '.3f')}/"
        f"{_f(m.setpoints['max_period'] and m.setpoints['max_period'] * 1e3, '.2f')}")),
    ("setpoint distance [m]", lambda m: _f(m.setpoints["distance"], ".4f")),
    ("max |v|, |a| setpoint", lambda m: (f"{_f(m.setpoints['max_velocity'], '.3f')} m/s, "
                                         f"{_f(m.setpoints['max_acceleration'], '.2f')} m/s^2")),
    ("player late/missed", lambda m: (f"{m.setpoints.get('player_late', '-')}/"
                                      f"{m.setpoints.get('player_missed', '-')}")),
    ("|analysis - live| max [rad]", lambda m: (_f(m.live_max_angle_diff, ".2e")
                                               if m.live_diff is not None else
                                               ("not compared" if m.live else "no live report"))),
)


def _notes(m):
    """``(label, text)`` of what is said of a move besides its numbers: why it ended so,
    why it was not evaluated, what was cut short."""
    return [(label, text) for label, text in (("reason", m.reason), ("not evaluated", m.error),
                                              ("note", m.note)) if text]


def format_text(analyses):
    """Human-readable summary: a block per move, then a side-by-side table if several.

    Parameters
    ----------
    analyses : list of BagAnalysis

    Returns
    -------
    str
    """
    lines = []
    moves = [m for a in analyses for m in a.moves]
    for a in analyses:
        lines.append(f"== {a.path}")
        lines += [f"   {line}" for line in recording_lines(a)]
        for w in a.warnings:
            if w not in a.lost:
                lines.append(f"   warning: {w}")
        for m in a.moves:
            lines.append(f"-- move {m.move_id if m.move_id is not None else '-'} ({m.outcome})")
            lines += [f"   {label}: {text}" for label, text in _notes(m)]
            if m.outcome == "free" and m.identification is not None:
                lines += ["   " + s for s in format_identification(m.identification).splitlines()]
                continue
            width = max(len(r[0]) for r in ROWS)
            lines += [f"   {label:<{width}}  {get(m)}" for label, get in ROWS]
    if len(moves) > 1:
        lines.append("")
        lines.append(moves_table(moves))
    return "\n".join(lines)


def recording_lines(a):
    """What the recorder stored about a bag and what the bag lost (list of str)."""
    cd = a.custom_data
    out = []
    if "outcome" in cd:
        out.append(f"recorded outcome: {cd['outcome']}")
    if cd.get("error"):
        out.append(f"recorder error: {cd['error']}")
    out += [f"lost: {x}" for x in a.lost]
    return out


def markdown_table(columns, rows):
    """A GitHub Markdown table of ``rows`` (sequences of cells) under ``columns``.

    Cells are written with ``str``; a ``|`` in a cell is escaped, an empty cell is a
    single space.

    Examples
    --------
    >>> print(markdown_table(["", "a"], [["x", 1]]))
    | | a |
    |---|---|
    | x | 1 |
    """
    def line(cells):
        cells = [str(c).replace("|", "\\|") for c in cells]
        return "|" + "|".join(f" {c} " if c else " " for c in cells) + "|"
    return "\n".join([line(columns), "|" + "---|" * len(columns), *(line(row) for row in rows)])


def moves_table(moves):
    """Side-by-side Markdown table of :data:`ROWS`, one column per move."""
    return markdown_table(["", *(m.label for m in moves)],
                          [[label, *(get(m) for m in moves)] for label, get in ROWS])


def text_table(columns, rows):
    """A fixed-width text table for terminals."""
    cells = [list(map(str, columns))] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    out = []
    for k, row in enumerate(cells):
        out.append("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)


def format_identification(ident):
    """Text lines of an :class:`~zvshape_ros.analysis.identify.Identification`."""
    lines = [f"span {ident.t_start:.3f}..{ident.t_end:.3f} s, {ident.n_samples} samples, "
             f"fit rms {math.degrees(ident.rms_residual):.3g} deg"]
    for i, m in enumerate(sorted(ident.modes, key=lambda m: m.fd), 1):
        lines.append(f"mode {i} (fit):  f_d = {m.fd:.5f} +- {m.fd_std:.2g} Hz, "
                     f"zeta = {m.zeta:.5f} +- {m.zeta_std:.2g}, amplitude {math.degrees(m.amplitude):.3f} deg")
    d = ident.log_decrement
    if d is not None:
        lines.append(f"log decrement ({ident.n_extrema} extrema): f_d = {d.fd:.5f} +- {d.fd_std:.2g} Hz, "
                     f"zeta = {d.zeta:.5f} +- {d.zeta_std:.2g}")
    else:
        lines.append(f"log decrement: not available ({ident.n_extrema} clear extrema)")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- JSON

def _clean(x):
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items() if not str(k).startswith("__")}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def identification_to_dict(ident):
    """JSON-ready dict of an Identification."""
    mode = lambda m: None if m is None else {  # noqa: E731
        "fd": m.fd, "fd_std": m.fd_std, "zeta": m.zeta, "zeta_std": m.zeta_std,
        "amplitude": m.amplitude, "amplitude_std": m.amplitude_std}
    return _clean({"fd": ident.fd, "fd_std": ident.fd_std, "zeta": ident.zeta,
                   "zeta_std": ident.zeta_std, "modes": [mode(m) for m in ident.modes],
                   "log_decrement": mode(ident.log_decrement), "n_extrema": ident.n_extrema,
                   "t_start": ident.t_start, "t_end": ident.t_end, "n_samples": ident.n_samples,
                   "rms_residual": ident.rms_residual, "clear": ident.clear,
                   "warnings": list(ident.warnings)})


def to_json(analyses):
    """The ``--json`` document (schema :data:`SCHEMA`); NaN and inf become null.

    Angles are in rad, times in s, frequencies in Hz, stamps in ns since the epoch.
    """
    out = {"schema": SCHEMA, "bags": []}
    for a in analyses:
        moves = []
        for m in a.moves:
            d = {"move_id": m.move_id, "method": m.method, "outcome": m.outcome,
                 "reason": m.reason, "start_ns": m.start_ns, "duration": m.duration,
                 "window": m.window, "stop_time": m.stop_time, "data_end": m.data_end,
                 "report": m.fields, "note": m.note, "setpoints": m.setpoints, "gaps": m.gaps,
                 "live": m.live, "live_diff": m.live_diff, "error": m.error}
            if m.identification is not None:
                d["identification"] = identification_to_dict(m.identification)
            moves.append(d)
        out["bags"].append({"path": a.path, "gyro_topic": a.gyro_topic,
                            "carriage_topic": a.carriage_topic,
                            "topics": {t: {"type": v[0], "count": v[1]} for t, v in a.topics.items()},
                            "custom_data": a.custom_data,
                            "recorded_outcome": a.custom_data.get("outcome"),
                            "recorder_error": a.custom_data.get("error"),
                            "recovered": bool(getattr(a.run, "recovered", False)),
                            "has_metadata": getattr(a.run, "has_metadata", None),
                            "lost": a.lost, "warnings": a.warnings, "moves": moves})
    return _clean(out)


def write_json(path, analyses):
    """Write :func:`to_json` to ``path`` ("-" for stdout is handled by the CLI)."""
    Path(path).write_text(json.dumps(to_json(analyses), indent=2) + "\n")


# ---------------------------------------------------------------------------- report.md

def _slug(m):
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in m.label)


def write_report(analyses, out_dir, plots=True):
    """Write ``report.md`` (and PNGs unless ``plots`` is False) into ``out_dir``.

    Returns
    -------
    list of pathlib.Path
        Files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, lines = [], ["# zvshape analyze report", ""]
    moves = [m for a in analyses for m in a.moves]
    if len(moves) > 1:
        lines += ["## Side by side", "", moves_table(moves), ""]
        if plots and any(m.report is not None for m in moves):
            written.append(_plots.plot_overlay(analyses, out / "overlay.png"))
            lines += ["![overlay](overlay.png)", ""]
    for a in analyses:
        lines += [f"## {a.path}", "", f"gyro `{a.gyro_topic}`, carriage `{a.carriage_topic}`; "
                  f"{sum(n for _, n in a.topics.values())} messages on {len(a.topics)} topics", ""]
        lines += [f"- {x}" for x in recording_lines(a)]
        lines += [f"- warning: {w}" for w in a.warnings if w not in a.lost]
        for m in a.moves:
            lines += ["", f"### {m.label} ({m.outcome})", ""]
            lines += [f"{label.capitalize()}: {text}" for label, text in _notes(m)]
            if m.identification is not None:
                lines += ["```", format_identification(m.identification), "```"]
            else:
                lines.append(markdown_table(["", ""], [[label, get(m)] for label, get in ROWS]))
            if plots and (m.report is not None or m.identification is not None):
                png = _plots.plot_move(a, m, out / f"{_slug(m)}.png")
                written.append(png)
                lines += ["", f"![{m.label}]({png.name})"]
    md = out / "report.md"
    md.write_text("\n".join(lines) + "\n")
    return [md, *written]
