"""``spacegen analyze``: kinematic analysis of measured poses (docs/analysis.md).

Every message of this command starts with ``spacegen analyze:`` (``spacegen analyze: error: ...``),
as README.md and docs/analysis.md say.
"""

from __future__ import annotations

import json
import sys

from generator.analysis.derivatives import AUTO_WINDOW_S
from generator.analysis.report import fit_warnings, render_plot, text_report, write_series
from generator.analysis.run import analyze_file, check_options
from generator.analysis.thresholds import MIN_SPREAD, Thresholds
from generator.cli.parser import float_arg, int_arg, path_arg
from generator.fileio import check_outputs, transaction
from generator.plotting import PLOT_FORMATS, require_matplotlib

PROG = "spacegen analyze"
OPTIONS = {"window": "--window", "polyorder": "--polyorder", "time_tol": "--time-tol", "origin": "--origin",
           "plane_normal": "--plane-normal"}


def register(sub) -> None:
    d = Thresholds()
    p = sub.add_parser(
        "analyze", own_prefix=True, help="kinematic analysis of measured poses (see 'spacegen analyze -h')",
        description="Kinematic analysis of measured motion (4x4 matrix method): ISA of the "
                    "motion of B relative to A in A's frame, revolute and spherical joint "
                    "tests, acceleration centres.  Units: s, m, rad.")
    p.add_argument("poses", type=path_arg, metavar="POSES", help="pose or marker file (.csv or .npz)")
    p.add_argument("--pair", nargs=2, metavar=("A", "B"), required=True,
                   help="analyse B relative to A ('world' or '0' for the inertial frame)")
    p.add_argument("--markers-ref", type=path_arg, metavar="CSV",
                   help="marker positions in the body frames (body,marker,x,y,z); "
                        "makes POSES a marker file")
    g = p.add_argument_group("derivatives")
    g.add_argument("--window", default="auto",
                   help="Savitzky-Golay window in samples (odd), 0 for none, or 'auto' "
                        f"(default): the odd number of samples nearest {AUTO_WINDOW_S:g} s")
    g.add_argument("--polyorder", type=int_arg, default=3, help="Savitzky-Golay order (default 3)")
    g.add_argument("--derivative", choices=("auto", "central", "savgol"), default="auto",
                   help="central differences of the (smoothed) poses, Savitzky-Golay "
                        "derivatives, or auto (default): savgol when smoothing, else central")
    g.add_argument("--ends", choices=("one-sided", "nan"), default="one-sided",
                   help="end samples: one-sided second-order differences (default) or NaN")
    g.add_argument("--time-tol", type=float_arg, default=0.01,
                   help="allowed deviation of a time step, fraction of the step (default 0.01)")
    t = p.add_argument_group("thresholds")
    t.add_argument("--omega-min", type=float_arg, default=d.omega_min,
                   help=f"rad/s; slower samples have no rotation ISA (default {d.omega_min:g})")
    t.add_argument("--v-min", type=float_arg, default=d.v_min,
                   help=f"m/s; translation below omega-min needs this speed (default {d.v_min:g})")
    t.add_argument("--eps-max", type=float_arg, default=d.eps_max,
                   help=f"revolute when epsilon <= this (default {d.eps_max:g})")
    t.add_argument("--pitch-max", type=float_arg, default=d.pitch_max,
                   help=f"m/rad; revolute when |p*| <= this (default {d.pitch_max:g})")
    t.add_argument("--sphere-tol", type=float_arg, default=d.sphere_tol,
                   help="m; spherical when the RMS ISA distance <= this "
                        f"(default {d.sphere_tol:g})")
    t.add_argument("--min-spread", type=float_arg, default=d.min_spread,
                   help=f"spread of ISA directions a centre needs, at least {MIN_SPREAD:g} "
                        f"(default {d.min_spread:g})")
    t.add_argument("--cond-max", type=float_arg, default=d.cond_max,
                   help=f"acceleration centre when cond(G) <= this (default {d.cond_max:g})")
    t.add_argument("--omega-frac", type=float_arg, default=d.omega_frac,
                   help="joint tests use samples with |w| >= this fraction of the peak "
                        f"(default {d.omega_frac:g})")
    t.add_argument("--length-scale", type=float_arg, default=d.length_scale,
                   help=f"m; unit of B in epsilon (default {d.length_scale:g}; 1: plain SI norm)")
    t.add_argument("--origin", type=float_arg, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="point (A's frame, m) about which L is taken for epsilon "
                        "(default: the fitted axis point)")
    t.add_argument("--plane-normal", type=float_arg, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="planar acceleration-centre analysis with this normal (A's frame)")
    o = p.add_argument_group("output")
    o.add_argument("--json", action="store_true", help="print one JSON object")
    o.add_argument("--plot", type=path_arg, metavar="FIG", help="save a figure (e.g. fig.png)")
    o.add_argument("--series", type=path_arg, metavar="CSV",
                   help="write the per-sample ISA and acceleration centres")
    p.set_defaults(func=run, prefix=PROG)


def run(args) -> int:
    th = Thresholds(omega_min=args.omega_min, v_min=args.v_min, omega_frac=args.omega_frac,
                    length_scale=args.length_scale, eps_max=args.eps_max, pitch_max=args.pitch_max,
                    sphere_tol=args.sphere_tol, min_spread=args.min_spread, cond_max=args.cond_max)
    window, polyorder = check_options(args.window, args.polyorder, args.time_tol, args.origin,
                                      args.plane_normal, names=OPTIONS)
    inputs = [("POSES", args.poses)]
    if args.markers_ref is not None:
        inputs.append(("--markers-ref", args.markers_ref))
    check_outputs([("--series", args.series, "the series", None),
                   ("--plot", args.plot, "the plot", PLOT_FORMATS)], inputs)
    if args.plot:
        require_matplotlib()
    an = analyze_file(args.poses, args.pair[0], args.pair[1], marker_ref=args.markers_ref,
                      thresholds=th, window=window, polyorder=polyorder,
                      derivative=args.derivative, ends=args.ends, time_tol=args.time_tol,
                      origin=args.origin, plane_normal=args.plane_normal)
    figure = render_plot(an, args.plot) if args.plot else None
    with transaction([path for _, path in inputs]) as tx:
        if args.series:
            tx.add(args.series, lambda fh: write_series(fh, an), "the series", make_folders=True)
        if figure is not None:
            tx.add(args.plot, figure, "the plot", make_folders=True)
    for line in an.warnings + fit_warnings(an):
        print(f"{PROG}: warning: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(an.to_dict(), allow_nan=False))
    else:
        print(text_report(an))
    return 0
