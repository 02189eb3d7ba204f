"""Every figure of the project (matplotlib, Agg backend, imported on first use).

The demo's commands and angles (the paper's Figs. 16-17), the paper's x_max curves
(Figs. 10 and 12) of ``zvshape compare``, and the moves of ``zvshape analyze`` (one
move, or all overlaid). Each function takes the data and the PNG path and returns the
path; nothing here computes a result.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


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


def plot_curves(curves, path, title, xlabel, ylabel):
    """Black curves on one axis, told apart by line style (the paper's Figs. 10 and 12).

    Parameters
    ----------
    curves : list of (label, x, y, style)
        ``style`` is a matplotlib format string ("--", ":", "-.", "-").
    path : path of the PNG written
    title, xlabel, ylabel : str
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, x, y, style in curves:
        ax.plot(x, y, style, color="k", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def _series(a, m):
    """Command, carriage and angle of a move, times relative to its start [s]."""
    run, t0 = a.run, m.start_ns
    sp = run.setpoints
    sel = sp["move_id"] == m.move_id if m.move_id is not None else np.ones(sp["t"].size, bool)
    lo = t0 - int(1e9)
    tf = m.duration if math.isfinite(m.duration) else 0.0
    hi = t0 + int((tf + max(m.window, 0.5) + 0.5) * 1e9)
    sel &= (sp["stamp_ns"] >= lo) & (sp["stamp_ns"] <= hi)
    csel = (run.carriage_stamp_ns >= lo) & (run.carriage_stamp_ns <= hi)
    return {"sp_t": (sp["stamp_ns"][sel] - t0) * 1e-9, "sp_pos": sp["position"][sel],
            "sp_vel": sp["velocity"][sel],
            "car_t": (run.carriage_stamp_ns[csel] - t0) * 1e-9,
            "car_pos": run.carriage_position[csel]}


def plot_move(a, m, path):
    """PNG of one move: command, carriage motion and theta(t) with the residual window.

    Parameters
    ----------
    a : zvshape_ros.analysis.analyze.BagAnalysis
    m : zvshape_ros.analysis.analyze.MoveSummary
    path : str or os.PathLike
        PNG file written.

    Returns
    -------
    pathlib.Path
    """
    plt = _pyplot()
    s = _series(a, m)
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    try:
        ax[0].plot(s["sp_t"], s["sp_vel"], label="setpoint velocity")
        ax[0].set_ylabel("command v [m/s]")
        ax[1].plot(s["sp_t"], s["sp_pos"], "--", label="setpoint")
        ax[1].plot(s["car_t"], s["car_pos"], label="carriage (encoder)")
        ax[1].set_ylabel("position [m]")
        ax[1].legend(loc="lower right")
        if m.report is not None:
            ax[2].plot(m.report.t, np.degrees(m.report.theta), lw=0.8, label="theta (from gyro)")
        elif m.angle is not None:  # a free oscillation: the angle its identification used
            ax[2].plot(m.angle[0], np.degrees(m.angle[1]), lw=0.8, label="theta (from gyro)")
        if m.fields and m.outcome != "free":
            ws, we = m.fields.get("window_start"), m.fields.get("window_end")
            if ws is not None and we is not None and math.isfinite(ws) and math.isfinite(we) and we > ws:
                ax[2].axvspan(ws, we, color="orange", alpha=0.2, label="residual window")
        for g0, g1 in m.gaps:
            ax[2].axvspan(g0, g1, color="red", alpha=0.4)
        for x in ax:
            x.axvline(0.0, color="grey", lw=0.5)
            if m.duration and math.isfinite(m.duration):
                x.axvline(m.duration, color="grey", lw=0.5, ls=":")
            if m.stop_time is not None:
                x.axvline(m.stop_time, color="red", lw=0.5, ls="--")
            x.grid(alpha=0.3)
        ax[2].set_ylabel("theta [deg]")
        ax[2].set_xlabel("time from move start [s]")
        ax[2].legend(loc="upper right")
        ax[0].set_title(f"{m.label}: {m.method or m.outcome}")
        fig.tight_layout()
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)
    return Path(path)


def plot_overlay(analyses, path):
    """PNG overlaying command and theta(t) of all evaluated moves (relative to their start)."""
    plt = _pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    try:
        for a in analyses:
            for m in a.moves:
                if m.report is None:
                    continue
                s = _series(a, m)
                ax[0].plot(s["sp_t"], s["sp_vel"], label=m.label)
                ax[1].plot(m.report.t, np.degrees(m.report.theta), lw=0.8, label=m.label)
        ax[0].set_ylabel("command v [m/s]")
        ax[1].set_ylabel("theta [deg]")
        ax[1].set_xlabel("time from move start [s]")
        for x in ax:
            x.grid(alpha=0.3)
        ax[1].legend(fontsize="small")
        fig.tight_layout()
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)
    return Path(path)
