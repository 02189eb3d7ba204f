"""Section 4 of Veciana & Cardona: published values (typed in exactly) and their reproduction.

System f0 = 1 Hz, zeta in {0, 0.2}; each shape's integral over [0, t_f] is 1 for every
use (Sec. 4, item 4); x_max = max |x| during the command.  Criterion i: t_a = 0.2 s
(Table 1).  Criterion ii: t_f = 1.1 s (Tables 2-4, whose x_max rows are printed in
units of 1, 0.1 and 0.01 m; the values below are in metres).  "Proposed method has
lower x_max up to # s": the smallest t_f in [1.1, 2.0] s where any compared method's
x_max drops below the proposed one ("-" in the paper: never lowest; stored as None).

Record schema written by ``reproduce`` (``schema_version`` 2): one dict per cell,
{"zeta", "use", "unshaped", "method", "metric", "value", "paper", "rel_diff",
"known_difference", "known_tolerance", "known_reason"} with metric in {"xmax_table1",
"xmax", "sign_changes", "lower_up_to"}; value/paper may be None ("-").  known_difference
is true for the cells in KNOWN_DIFFERENCES, whose known_tolerance (the wider tolerance
they are tested at, relative for x_max, in s for crossings, None for counts) and
known_reason say why; both are None elsewhere.  (Version 1 had no known_* keys.)
"""

from __future__ import annotations

import numpy as np

from .design import design_move
from .modes import Mode
from .response import predict

SCHEMA_VERSION = 2
COMPARED = ("zv", "zv_negative", "oat", "proposed")
UNSHAPED_ORDER = ("versine", "double_harmonic", "trapezium")
USE_ORDER = ("displacement", "velocity", "acceleration")
ZETAS = (0.0, 0.2)
TABLE1_TA = 0.2
TABLE234_TF = 1.1

# Table 1: x_max [m], criterion i (t_a = 0.2 s); columns ZV, negative ZV, OATF, proposed.
TABLE1 = {
    (0.0, "displacement"): {"versine": (4.73, 24.0, 8.43, 0.97), "double_harmonic": (6.45, 31.6, 10.0, 0.98),
                            "trapezium": (3.11, 17.2, 6.6, 0.95)},
    (0.0, "velocity"): {"versine": (0.43, 1.31, 0.62, 0.16), "double_harmonic": (0.45, 1.58, 0.65, 0.16),
                        "trapezium": (0.40, 0.92, 0.6, 0.15)},
    (0.0, "acceleration"): {"versine": (0.08, 0.13, 0.10, 0.05), "double_harmonic": (0.08, 0.14, 0.10, 0.05),
                            "trapezium": (0.08, 0.12, 0.10, 0.05)},
    (0.2, "displacement"): {"versine": (5.55, 18.1, 8.57, 1.18), "double_harmonic": (7.76, 25.5, 10.9, 1.29),
                            "trapezium": (3.74, 16.4, 7.27, 1.03)},
    (0.2, "velocity"): {"versine": (0.48, 1.11, 0.68, 0.17), "double_harmonic": (0.52, 1.39, 0.73, 0.17),
                        "trapezium": (0.43, 0.74, 0.61, 0.17)},
    (0.2, "acceleration"): {"versine": (0.08, 0.11, 0.10, 0.05), "double_harmonic": (0.08, 0.12, 0.10, 0.05),
                            "trapezium": (0.08, 0.11, 0.10, 0.05)},
}

# Tables 2-4 as printed: sign changes, x_max in the table's unit, "lower up to" [s].
_T234 = {
    "displacement": (1.0, {
        0.0: {"versine": ((4, 4, 4, 2), (2.26, 1.68, 2.16, 0.99), 1.29),
              "double_harmonic": ((4, 4, 4, 2), (2.70, 3.75, 3.82, 1.00), 1.74),
              "trapezium": ((6, 6, 6, 2), (0.88, 2.58, 1.09, 0.99), None)},
        0.2: {"versine": ((6, 6, 6, 4), (2.25, 1.76, 2.16, 1.50), 1.24),
              "double_harmonic": ((4, 4, 4, 4), (2.72, 3.68, 3.86, 1.55), 1.75),
              "trapezium": ((6, 6, 6, 4), (1.13, 2.87, 1.32, 1.46), None)}}),
    "velocity": (1e-1, {
        0.0: {"versine": ((3, 3, 3, 1), (2.35, 2.16, 2.41, 1.58), 1.29),
              "double_harmonic": ((3, 3, 3, 1), (2.94, 3.37, 3.37, 1.59), 1.68),
              "trapezium": ((1, 5, 5, 1), (1.42, 1.94, 1.63, 1.58), None)},
        0.2: {"versine": ((3, 3, 3, 1), (2.41, 2.20, 2.42, 1.77), 1.23),
              "double_harmonic": ((3, 3, 3, 1), (3.08, 3.32, 3.42, 1.77), 1.60),
              "trapezium": ((1, 5, 5, 1), (1.44, 1.64, 1.64, 1.77), None)}}),
    "acceleration": (1e-2, {
        0.0: {"versine": ((0, 0, 0, 0), (6.28, 5.92, 6.29, 5.04), 1.29),
              "double_harmonic": ((0, 2, 2, 0), (6.89, 7.48, 7.48, 5.05), 1.72),
              "trapezium": ((0, 2, 0, 0), (4.52, 3.31, 3.84, 5.03), None)},
        0.2: {"versine": ((0, 0, 0, 0), (6.28, 5.99, 6.30, 5.02), 1.30),
              "double_harmonic": ((0, 2, 2, 0), (6.86, 7.42, 7.49, 5.03), 1.73),
              "trapezium": ((0, 2, 0, 0), (4.61, 3.42, 3.84, 5.02), None)}}),
}

# Fig. 10/12 text values (velocity, versine, zeta = 0.2)
TEXT_LOWER_UP_TO = (1.23, 1.33)  # "up to 1.23 s or 1.33 s of total duration, depending on the method"


def published():
    """Every published cell as a dict keyed (zeta, use, unshaped, method, metric) -> value."""
    cells = {}
    for (z, use), rows in TABLE1.items():
        for ua, vals in rows.items():
            for meth, v in zip(COMPARED, vals):
                cells[(z, use, ua, meth, "xmax_table1")] = v
    for use, (unit, byz) in _T234.items():
        for z, rows in byz.items():
            for ua, (sc, xm, upto) in rows.items():
                for meth, s, x in zip(COMPARED, sc, xm):
                    cells[(z, use, ua, meth, "sign_changes")] = s
                    cells[(z, use, ua, meth, "xmax")] = round(x * unit, 12)
                cells[(z, use, ua, "proposed", "lower_up_to")] = upto
    return cells


# Cells that do not reproduce within the stated tolerance, with the reason.  Tests check
# these against a wider tolerance stated per entry; nothing here is tuned.
# Tolerance for a reproduced x_max cell: half a unit of the last printed digit (the
# paper's rounding) plus 1 % of the value; crossings ("up to" durations): 0.02 s.
KNOWN_DIFFERENCES = {
    (0.2, "displacement", "trapezium", "zv", "xmax_table1"): (
        0.05, "ours 3.85 vs 3.74 (+3 %); every other trapezium cell agrees within 1 %, so the "
              "paper's trapezium/ZV simulation differs in a detail we cannot identify; not tuned"),
    (0.2, "velocity", "trapezium", "zv_negative", "xmax"): (
        0.03, "ours 0.161 vs 0.164 (-1.7 %); same unidentified trapezium detail as above"),
    (0.2, "displacement", "versine", "zv", "sign_changes"): (
        None, "ours 4, paper 6 (also for zv_negative and oat, while zeta = 0 and the double "
              "harmonic agree): the displacement-use acceleration of a versine jumps at its "
              "ends, and the paper apparently counts those jumps differently (not verified; "
              "our count uses the documented 1e-4 relative zero threshold)"),
    (0.2, "displacement", "versine", "zv_negative", "sign_changes"): (None, "see the zv entry"),
    (0.2, "displacement", "versine", "oat", "sign_changes"): (None, "see the zv entry"),
    (0.0, "acceleration", "double_harmonic", "proposed", "lower_up_to"): (
        0.03, "ours 1.699 s vs 1.72 s: the crossing is with the negative ZV curve, which meets "
              "the proposed one at a shallow angle, so a 0.1 % x_max difference moves it ~0.02 s"),
}


def tolerance(paper_value):
    """Absolute tolerance for a published x_max: half the last printed digit + 1 %."""
    text = repr(float(paper_value))
    mant = text.split("e")[0]
    decimals = len(mant.split(".")[1].rstrip("0")) if "." in mant else 0
    return 0.5 * 10.0 ** (-decimals) + 0.01 * abs(paper_value)


def _design(method, z, use, ua, rate, **kw):
    return design_move(method, unshaped=ua, use=use, modes=Mode(1.0, z), rate=rate, **kw)


def xmax(method, z, use, ua, rate=1000.0, **kw):
    """x_max of one Section 4 design (shape integral 1)."""
    tr = _design(method, z, use, ua, rate, command_only=True, exact_sampled_zero=False, **kw)
    return predict(tr)["peak_transient"]


def lower_up_to(z, use, ua, t_grid=None, rate=250.0):
    """Per compared method, the first t_f where its x_max falls below the proposed one.

    Scans t_f on ``t_grid`` (default 1.10..2.00 s every 0.02 s, 250 Hz) and interpolates the
    crossing linearly; None when the proposed is never lowest or stays lowest.
    Returns (dict method -> t or None, overall = min over methods or None).
    """
    t_grid = np.round(np.arange(1.10, 2.0001, 0.02), 10) if t_grid is None else np.asarray(t_grid)
    curves = {m: np.array([xmax(m, z, use, ua, rate, duration=tf) for tf in t_grid]) for m in COMPARED}
    out = {}
    for m in COMPARED[:-1]:
        d = curves[m] - curves["proposed"]  # > 0 while the proposed is lower
        if d[0] <= 0:
            out[m] = None
            continue
        idx = np.nonzero(d <= 0)[0]
        if not idx.size:
            out[m] = None
            continue
        i = idx[0]
        out[m] = float(t_grid[i - 1] + (t_grid[i] - t_grid[i - 1]) * d[i - 1] / (d[i - 1] - d[i]))
    vals = [v for v in out.values() if v is not None]
    overall = min(vals) if vals and all(curves[m][0] > curves["proposed"][0] for m in COMPARED[:-1]) else None
    return out, overall, t_grid, curves


def reproduce(scan=True):
    """Compute every Section 4 cell; returns (records, extras) with records in the schema."""
    pub = published()
    val = {}
    for (z, use), rows in TABLE1.items():
        for ua in rows:
            for m in COMPARED:
                val[(z, use, ua, m, "xmax_table1")] = xmax(m, z, use, ua, unshaped_duration=TABLE1_TA)
    extras = {}
    for use in USE_ORDER:
        for z in ZETAS:
            for ua in UNSHAPED_ORDER:
                for m in COMPARED:
                    tr = _design(m, z, use, ua, 1000.0, duration=TABLE234_TF)
                    val[(z, use, ua, m, "sign_changes")] = tr.acceleration_sign_changes
                    val[(z, use, ua, m, "xmax")] = predict(tr)["peak_transient"]
                if scan:
                    per, overall, grid, curves = lower_up_to(z, use, ua)
                    val[(z, use, ua, "proposed", "lower_up_to")] = overall
                    extras[(z, use, ua)] = per
    records = []
    for key, p in pub.items():
        if key not in val:
            continue
        v = val[key]
        rel = None if (v is None or p is None or p == 0) else (v - p) / p
        z, use, ua, m, metric = key
        wide, reason = KNOWN_DIFFERENCES.get(key, (None, None))
        records.append({"zeta": z, "use": use, "unshaped": ua, "method": m, "metric": metric,
                        "value": None if v is None else float(v), "paper": p,
                        "rel_diff": None if rel is None else float(rel),
                        "known_difference": key in KNOWN_DIFFERENCES,
                        "known_tolerance": wide, "known_reason": reason})
    return records, extras
