"""``spacegen analyze``: kinematic analysis of measured poses (docs/analysis.md).

It has its own argument parser (prefix ``spacegen analyze: error:``), so the main
parser hands it the rest of the command line.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from generator.analysis.centres import plane_normal_vector
from generator.analysis.derivatives import AUTO_WINDOW_S, MAX_POLYORDER
from generator.analysis.poses import MAX_COORD
from generator.analysis.report import fit_warnings, render_plot, text_report, write_series
from generator.analysis.run import analyze_file
from generator.analysis.thresholds import MIN_SPREAD, Thresholds
from generator.cli.parser import OneLineParser, float_arg, int_arg, path_arg
from generator.errors import SpacegenError
from generator.fileio import PLOT_FORMATS, check_outputs, require_matplotlib, transaction
from generator.tables import parse_integer


def parser() -> argparse.ArgumentParser:
    d = Thresholds()
    p = OneLineParser(
        prog="spacegen analyze", own_prefix=True,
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
    return p


def main_analyze(argv: list[str] | None = None) -> int:
    """``spacegen analyze``: 0 on success, 2 on bad input (one line on stderr)."""
    ap = parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    try:
        th = Thresholds(omega_min=args.omega_min, v_min=args.v_min, omega_frac=args.omega_frac,
                        length_scale=args.length_scale, eps_max=args.eps_max,
                        pitch_max=args.pitch_max, sphere_tol=args.sphere_tol,
                        min_spread=args.min_spread, cond_max=args.cond_max)
        if not (math.isfinite(args.time_tol) and 0 <= args.time_tol < 1):
            raise SpacegenError(f"--time-tol must be in [0, 1), got {args.time_tol:g}")
        if args.window != "auto":
            try:
                window: int | str = parse_integer(args.window)
            except ValueError:
                raise SpacegenError(f"--window must be 'auto' or a number of samples, "
                                    f"got {args.window!r}") from None
            if window < 0:
                raise SpacegenError(f"--window must be >= 0, got {window}")
        else:
            window = "auto"
        if args.origin is not None and not all(math.isfinite(x) and abs(x) <= MAX_COORD for x in args.origin):
            raise SpacegenError(f"--origin must be finite and within +-{MAX_COORD:g} m")
        if not 0 <= args.polyorder <= MAX_POLYORDER:
            raise SpacegenError(f"--polyorder must be from 0 to {MAX_POLYORDER} (higher Savitzky-Golay"
                                f" orders are ill-conditioned), got {args.polyorder}")
        inputs = [("POSES", args.poses)]
        if args.markers_ref is not None:
            inputs.append(("--markers-ref", args.markers_ref))
        check_outputs([("--series", args.series, "the series", None),
                       ("--plot", args.plot, "the plot", PLOT_FORMATS)], inputs)
        if args.plot:
            require_matplotlib()
        if args.plane_normal is not None:
            plane_normal_vector(args.plane_normal, "--plane-normal")
        an = analyze_file(args.poses, args.pair[0], args.pair[1], marker_ref=args.markers_ref,
                          thresholds=th, window=window, polyorder=args.polyorder,
                          derivative=args.derivative, ends=args.ends, time_tol=args.time_tol,
                          origin=args.origin, plane_normal=args.plane_normal)
        figure = render_plot(an, args.plot) if args.plot else None
        with transaction([path for _, path in inputs]) as tx:
            if args.series:
                tx.add(args.series, lambda fh: write_series(fh, an), "the series", make_folders=True)
            if figure is not None:
                tx.add(args.plot, figure, "the plot", make_folders=True)
    except SpacegenError as err:
        print(f"spacegen analyze: error: {'; '.join(err.problems)}", file=sys.stderr)
        return 2
    for line in an.warnings + fit_warnings(an):
        print(f"spacegen analyze: warning: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(an.to_dict(), allow_nan=False))
    else:
        print(text_report(an))
    return 0

