"""``spacegen simulate``: a flight from prescribed limb motion (docs/simulate.md)."""

from __future__ import annotations

import sys
import time

import numpy as np

from generator import registry
from generator.build import cache_dir, compiled
from generator.cli.parser import MODEL_HELP, console, float_arg, path_arg, warn
from generator.fileio import check_outputs, transaction
from generator.model import load_model, model_file
from generator.plotting import PLOT_FORMATS, require_matplotlib
from generator.rotations import trunk_angles
from generator.simulate.flight import check_steps, momentum_drift, parse_pose, parse_twist, simulate
from generator.simulate.motion import read_motion
from generator.simulate.output import render_plot, write_rows
from generator.simulate.plausibility import drift_warnings, sampling_warnings


def register(sub) -> None:
    s = sub.add_parser("simulate", help="simulate a flight from prescribed limb motion (docs/simulate.md)")
    s.add_argument("model", type=path_arg, nargs="?", default=None, help=MODEL_HELP)
    s.add_argument("--motion", type=path_arg, required=True, metavar="FILE",
                   help="CSV: t, one column per joint coordinate, optionally <name>_d and <name>_dd")
    s.add_argument("--dt", type=float_arg, default=None, metavar="S",
                   help="step in s (default: the motion file's median sample step)")
    s.add_argument("--method", choices=registry.METHODS, default=registry.DEFAULT_METHOD,
                   help=f"integrator (default {registry.DEFAULT_METHOD})")
    s.add_argument("--pose", metavar="P", help="initial M01: 16 comma-separated numbers, row-major (default identity)")
    s.add_argument("--twist", metavar="T",
                   help="initial W01: wx,wy,wz,vx,vy,vz in the trunk frame, rad/s and m/s (default zero)")
    s.add_argument("--smooth", type=float_arg, default=0.0, metavar="SIGMA",
                   help="noise standard deviation of q for the smoothing spline (default 0: interpolate)")
    s.add_argument("--out", type=path_arg, required=True, metavar="CSV", help="output trajectory, one row per step")
    s.add_argument("--plot", type=path_arg, metavar="PNG", help="also plot somersault, tilt, twist and the momentum drift")
    s.set_defaults(func=run)


def run(args) -> int:
    model = load_model(args.model)
    inputs = [("--motion", args.motion)]
    if model_file(args.model).is_file():
        inputs.append(("MODEL", str(model_file(args.model))))
    check_outputs([("--out", args.out, "the trajectory", None), ("--plot", args.plot, "the plot", PLOT_FORMATS)],
                  inputs)
    if args.plot:
        require_matplotlib()
    M01 = parse_pose(args.pose)
    W01 = parse_twist(args.twist)
    motion = read_motion(args.motion, model, smooth=args.smooth)
    check_steps(model, motion, args.dt, args.method)
    for line in motion.warnings + sampling_warnings(motion):
        warn(line)
    out = console()
    made = []

    def progress(msg: str) -> None:
        made.append(msg)
        print(f"spacegen: {msg}", file=sys.stderr)

    t0 = time.perf_counter()
    _, integrators = compiled(model, progress=progress)
    t1 = time.perf_counter()
    traj = simulate(model, motion, dt=args.dt, method=args.method, M01=M01, W01=W01, integrators=integrators)
    t2 = time.perf_counter()
    figure = render_plot(traj, args.plot) if args.plot else None
    with transaction([path for _, path in inputs]) as tx:
        tx.add(args.out, lambda fh: write_rows(traj, fh), "the trajectory", make_folders=True)
        if figure is not None:
            tx.add(args.plot, figure, "the plot", make_folders=True)
    som, tilt, twist = np.degrees(trunk_angles(traj.M01)[-1])
    drift = momentum_drift(traj)
    duration = traj.t[-1] - traj.t[0]
    nsteps = len(traj.t) - 1
    out.print(f"simulated {model.name} with {traj.method}: {nsteps} step{'s' if nsteps != 1 else ''} of {traj.dt:g} s, "
              f"{duration:g} s of flight, in {t2 - t1:.3g} s")
    if made:
        out.print(f"  before that, generating and compiling the C of {model.name} took {t1 - t0:.3g} s"
                  f" (cached in {cache_dir()}: later runs skip it)")
    else:
        out.print(f"  the C of {model.name} came from the cache ({cache_dir()}) in {t1 - t0:.3g} s")
    som, tilt, twist = (round(float(x), 2) + 0.0 for x in (som, tilt, twist))   # no "-0.00"
    out.print(f"  final trunk angles (deg): somersault {som:.2f}, tilt {tilt:.2f}, twist {twist:.2f}")
    out.print(f"  angular momentum about the centre of mass: |h(0)| = {np.linalg.norm(traj.h[0]):.6g} kg m^2/s")
    out.print(f"  its relative drift at the end: {drift[-1]:.3g}")
    out.print(f"  wrote {args.out} ({len(traj.t)} rows)" + (f" and {args.plot}" if args.plot else ""))
    for line in drift_warnings(traj, motion, drift):
        warn(line)
    return 0
