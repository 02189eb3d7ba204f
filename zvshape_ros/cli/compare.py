"""Reproduce Section 4 of Veciana & Cardona: Tables 1-4 next to the published values.

Prints every cell with the paper's value and the relative difference, writes PNG plots
in the manner of Figs. 10 and 12 (velocity use, versine, zeta = 0.2, four methods) into
--out, and with --json FILE every cell as records {"zeta", "use", "unshaped", "method",
"metric", "value", "paper", "rel_diff", "known_difference", "known_tolerance",
"known_reason"} under {"schema_version": 2, "records": [...]} (strict JSON; see
``shaping.paper``): a cell the project lists as a known difference
(``paper.KNOWN_DIFFERENCES``) has known_difference true and says why.
"""

import json
import os
import time


def add_arguments(parser):
    parser.add_argument("--out", default="zvshape_compare", metavar="DIR",
                        help="folder for the PNG plots (default ./zvshape_compare)")
    parser.add_argument("--json", default=None, metavar="FILE", help="write every reproduced cell as JSON")
    parser.add_argument("--no-scan", action="store_true",
                        help="skip the 1.1-2.0 s 'lower up to' scans and the Fig. 12 plot")


def _fmt(v):
    if v is None:
        return "-"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _plots(out, scan):
    import numpy as np

    from zvshape_ros.analysis.plots import plot_curves
    from zvshape_ros.shaping import paper

    os.makedirs(out, exist_ok=True)
    styles = {"zv": "--", "zv_negative": ":", "oat": "-.", "proposed": "-"}
    names = {"zv": "positive ZV", "zv_negative": "negative ZV", "oat": "OAT filter", "proposed": "proposed"}
    ta = np.round(np.arange(0.2, 1.0001, 0.04), 10)
    curves = [(names[m], ta, [paper.xmax(m, 0.2, "velocity", "versine", 250.0, unshaped_duration=v)
                              for v in ta], styles[m]) for m in paper.COMPARED]
    files = [plot_curves(curves, os.path.join(out, "fig10_xmax_vs_ta.png"),
                         "Fig. 10: velocity, versine, zeta = 0.2", "unshaped command duration t_a [s]",
                         "|x_max| [m]")]
    if scan:
        _, _, grid, xmax = paper.lower_up_to(0.2, "velocity", "versine")
        curves = [(names[m], grid, xmax[m], styles[m]) for m in paper.COMPARED]
        files.append(plot_curves(curves, os.path.join(out, "fig12_xmax_vs_duration.png"),
                                 "Fig. 12: velocity, versine, zeta = 0.2", "total input duration t_f [s]",
                                 "|x_max| [m]"))
    return [str(f) for f in files]


def run(args):
    from zvshape_ros.shaping import paper

    t0 = time.perf_counter()
    records, extras = paper.reproduce(scan=not args.no_scan)
    title = {"xmax_table1": "Table 1 x_max [m] (t_a = 0.2 s)", "sign_changes": "Tables 2-4 acceleration sign changes (t_f = 1.1 s)",
             "xmax": "Tables 2-4 x_max [m] (t_f = 1.1 s)", "lower_up_to": "Tables 2-4 proposed lower x_max up to [s]"}
    for metric in ("xmax_table1", "xmax", "sign_changes", "lower_up_to"):
        rows = [r for r in records if r["metric"] == metric]
        if not rows:
            continue
        print(f"\n{title[metric]}")
        print(f"{'zeta':>4} {'use':<12} {'unshaped':<16} {'method':<12} {'ours':>9} {'paper':>9} {'rel diff':>9}")
        for r in rows:
            rel = "" if r["rel_diff"] is None else f"{100 * r['rel_diff']:+.1f}%"
            note = "  (known, see paper.KNOWN_DIFFERENCES)" if r["known_difference"] else ""
            print(f"{r['zeta']:>4} {r['use']:<12} {r['unshaped']:<16} {r['method']:<12} "
                  f"{_fmt(r['value']):>9} {_fmt(r['paper']):>9} {rel:>9}{note}")
    if extras:
        print("\nPer-method crossing (first t_f where the method's x_max is below the proposed) [s]")
        for (z, use, ua), per in extras.items():
            print(f"{z:>4} {use:<12} {ua:<16} " + "  ".join(f"{m}={_fmt(v)}" for m, v in per.items()))
    files = _plots(args.out, not args.no_scan)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"schema_version": paper.SCHEMA_VERSION, "records": records}, fh, indent=1,
                      allow_nan=False)
        files.append(args.json)
    print(f"\nwrote {', '.join(files)} in {time.perf_counter() - t0:.1f} s")
    return 0
