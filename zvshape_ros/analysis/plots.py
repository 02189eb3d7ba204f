"""Plots and Markdown tables of recorded moves (matplotlib, Agg backend, imported lazily)."""

from __future__ import annotations

import math
from pathlib import Path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(plt, fig, ax, path, title, xlabel, ylabel):
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_commands(series, path, title):
    """Velocity commands with their displacement dashed, as in the paper's Figs. 16-17.

    Parameters
    ----------
    series : list of (label, t [s], velocity [m/s], position [m])
    path : path of the PNG written
    title : str
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax2 = ax.twinx()
    for i, (label, t, vel, pos) in enumerate(series):
        color = f"C{i}"
        ax.plot(t, vel, color=color, label=label)
        ax2.plot(t, [p - pos[0] for p in pos], color=color, linestyle="--", linewidth=0.8)
    ax2.set_ylabel("displacement [m] (dashed)")
    return _finish(plt, fig, ax, path, title, "t [s]", "velocity command [m/s] (solid)")


def plot_angles(series, path, title, window=None):
    """Pendulum angle theta(t) per move, in degrees, with the move end marked.

    Parameters
    ----------
    series : list of (label, t [s] from move start, theta [rad], t_f [s])
    window : (start, end) [s] of the residual window to shade, optional
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, (label, t, theta, tf) in enumerate(series):
        ax.plot(t, [math.degrees(x) for x in theta], color=f"C{i}", label=label, linewidth=1)
        ax.axvline(tf, color=f"C{i}", linestyle=":", linewidth=0.8)
    if window is not None:
        ax.axvspan(*window, color="0.9", zorder=0, label="residual window")
    return _finish(plt, fig, ax, path, title, "t from move start [s]", "theta [deg]")


def markdown_table(columns, rows):
    """A GitHub Markdown table of ``rows`` (sequences of cells) under ``columns``."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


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
