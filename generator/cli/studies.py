"""The ``spacegen sweep`` and ``spacegen animate`` subcommands (docs/studies.md).

``register(subparsers)`` adds both to the argparse subparsers of the command line; each
sets ``func`` to a function of the parsed arguments that returns the exit status and
raises :class:`~generator.errors.SpacegenError` for bad input.

    spacegen sweep MODEL --motion FILE --vary NAME=LO:HI:N [--vary ...] [--sample N --seed S]
                   [--dt S] [--method taylor2|rk4] [--pose P] [--twist T] [--smooth SIGMA]
                   --out results.csv|results.parquet [--workers N | --scheduler ADDRESS] [--chunk K]
                   [--plot FILE --plot-value NAME]
    spacegen animate TRAJECTORY.csv --model MODEL [--motion FILE [--smooth SIGMA]] -o flight.gif|flight.mp4
                   [--fps 30] [--style lines|ellipsoids]
"""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeRemainingColumn,
)

from generator import animate as A
from generator import registry
from generator import simulate as S
from generator.build import c_sources
from generator.cli.parser import float_arg, int_arg, path_arg, warn
from generator.errors import SpacegenError
from generator.fileio import check_outputs
from generator.model import BUNDLED_MODELS, DEFAULT_MODEL, load_model, model_file
from generator.plotting import PLOT_FORMATS
from generator.studies import cluster as C
from generator.studies import flights as F
from generator.studies import grid as G
from generator.studies import plot as P
from generator.studies import runner as R
from generator.studies import table as T
from generator.studies.parts import saved_chunks


def register(subparsers) -> None:
    """Add ``sweep`` and ``animate`` to an argparse subparsers object."""

    models = f"a model file, or a bundled model ({', '.join(BUNDLED_MODELS)}); default {DEFAULT_MODEL}"
    s = subparsers.add_parser(
        "sweep", help="many flights on Dask: a grid or a sample of take-offs, parameters, motion changes",
        description="Fly every point of a grid (or a random sample) of take-off twists, model parameters"
                    " and motion transforms, on a Dask cluster, and write one row per flight. Finished"
                    " chunks are kept: the same command run again after an interruption computes only"
                    " the missing ones (docs/studies.md).")
    s.add_argument("model", type=path_arg, nargs="?", default=None, help=models)
    s.add_argument("--motion", type=path_arg, required=True, metavar="FILE",
                   help="the prescribed motion, as for simulate")
    s.add_argument("--vary", action="append", metavar="NAME=LO:HI:N",
                   help="a varied name and its range: wx wy wz vx vy vz (take-off twist, trunk frame),"
                        " a model parameter, motion_scale, motion_delay (s) or motion_speed; repeatable")
    s.add_argument("--sample", type=int_arg, metavar="N",
                   help="N random points within the ranges instead of the grid (NAME=LO:HI)")
    s.add_argument("--seed", type=int_arg, metavar="S", help="the seed of --sample (default 0)")
    s.add_argument("--dt", type=float_arg, default=None, metavar="S",
                   help="step in s (default: the motion file's median sample step)")
    s.add_argument("--method", choices=registry.METHODS, default=registry.DEFAULT_METHOD,
                   help=f"integrator (default {registry.DEFAULT_METHOD})")
    s.add_argument("--pose", metavar="P", help="initial M01: 16 comma-separated numbers (default identity)")
    s.add_argument("--twist", metavar="T", help="take-off W01 wx,wy,wz,vx,vy,vz; --vary replaces components")
    s.add_argument("--smooth", type=float_arg, default=0.0, metavar="SIGMA",
                   help="noise standard deviation of q for the smoothing spline (default 0)")
    s.add_argument("--out", type=path_arg, required=True, metavar="FILE", help="the results: .csv or .parquet")
    s.add_argument("--workers", type=int_arg, metavar="N",
                   help="processes of a local Dask cluster (default: the number of cores)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:PORT")
    s.add_argument("--chunk", type=int_arg, metavar="K",
                   help="flights per task (default: about 100 tasks, at most 1000 flights each)")
    s.add_argument("--plot", type=path_arg, metavar="FILE", help="also plot --plot-value against the varied names")
    s.add_argument("--plot-value", metavar="NAME", help="the result column to plot (final_twist, ...)")
    s.set_defaults(func=cmd_sweep)

    a = subparsers.add_parser(
        "animate", help="a 3D animation of a flight (the CSV of simulate --out) as GIF or MP4",
        description="Draw a flight written by 'spacegen simulate --out': the segments (lines, or the"
                    " ellipsoids of their inertia), the trunk frame and the angular momentum, as a GIF"
                    " (Pillow) or an MP4 (ffmpeg). Needs matplotlib (pip install 'spacegen[plot]').")
    a.add_argument("trajectory", type=path_arg, help="the trajectory CSV written by spacegen simulate --out")
    a.add_argument("--model", type=path_arg, required=True, help="the model of the flight: " + models.split(";")[0])
    a.add_argument("--motion", type=path_arg, metavar="FILE",
                   help="the motion file of the flight, for the limbs (without it they are drawn at q = 0)")
    a.add_argument("--smooth", type=float_arg, default=None, metavar="SIGMA",
                   help="as for simulate: the noise standard deviation of q in --motion (default 0)")
    a.add_argument("-o", "--output", type=path_arg, required=True, help="the animation: .gif or .mp4")
    a.add_argument("--fps", type=float_arg, default=30.0, help="frames per second of flight time (default 30)")
    a.add_argument("--style", choices=("lines", "ellipsoids"), default="lines",
                   help="segments as lines (default) or as the ellipsoids of their inertia")
    a.set_defaults(func=cmd_animate)


def _inputs(args) -> list[tuple[str, str]]:

    inputs = [("--motion", args.motion)] if args.motion else []
    model = model_file(getattr(args, "model", None))
    if model.is_file():
        inputs.append(("MODEL" if args.command == "sweep" else "--model", str(model)))
    return inputs


def cmd_sweep(args) -> int:
    model = load_model(args.model)
    inputs = _inputs(args)
    check_outputs([("--out", args.out, "the results", T.OUTPUT_FORMATS),
                   ("--plot", args.plot, "the plot", PLOT_FORMATS)], inputs)
    design = G.parse_design(args.vary or (), sample=args.sample, seed=args.seed)
    F.check_varies(model, design.varies)
    for line in F.vary_warnings(model, design.varies):
        warn(line)
    C.check_cluster(args.chunk, args.workers, args.scheduler)
    P.check_plot(design, args.plot, args.plot_value, F.columns(design.names))
    M01 = S.parse_pose(args.pose)
    W01 = S.parse_twist(args.twist)
    motion = S.read_motion(args.motion, model, smooth=args.smooth)
    err = lambda msg: print(f"spacegen: {msg}", file=sys.stderr)   # noqa: E731
    study = F.FlightStudy(model, motion, c_sources(model, err), design.names, M01, W01, args.dt, args.method)
    study.prepare()
    for v in design.varies:
        if not design.is_grid and v.given.count(":") == 2:
            warn(f"--vary {v.given}: N is not used with --sample")

    def plot(table):
        if not args.plot:
            return []
        return [(args.plot, P.render_study(table, design, args.plot_value, args.plot,
                                           title=f"{model.name}: {args.plot_value}"), "the plot")]

    console = Console(stderr=True, highlight=False, soft_wrap=True)
    state = {"chunks": 0, "parts": None}
    t0 = time.perf_counter()

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("flights"),
                  TextColumn("{task.fields[rate]}"), TimeRemainingColumn(), console=console,
                  disable=not console.is_terminal) as prog:
        bar = prog.add_task("sweep", total=design.size, rate="")

        def on_start(nchunks, saved, saved_rows, parts):
            state.update(chunks=nchunks, parts=parts)
            prog.update(bar, completed=saved_rows)

        def on_client(client):
            link = C.dashboard(client)
            if link:
                prog.console.print(f"spacegen: Dask dashboard at {link}")

        def on_chunk(i, rows):
            prog.advance(bar, rows)
            speed = prog.tasks[0].speed
            prog.update(bar, rate=f"{speed:.3g}/s" if speed else "")

        try:
            outcome = R.run(F.run_flights, study, design, definition=study.definition(), out=args.out,
                            chunk=args.chunk, workers=args.workers, scheduler=args.scheduler, on_start=on_start,
                            on_client=on_client, on_chunk=on_chunk, inputs=[p for _, p in inputs],
                            also=plot)
        except KeyboardInterrupt:
            prog.stop()
            if state["parts"] is None or not state["parts"].exists():
                print("spacegen: interrupted before any chunk was saved (nothing was written)", file=sys.stderr)
                return 130
            saved = saved_chunks(state["parts"])
            print(f"spacegen: interrupted: {saved} of {state['chunks']} chunks are saved in"
                  f" {state['parts']}; run the same command again to compute the others", file=sys.stderr)
            return 130
    elapsed = time.perf_counter() - t0
    failed = sum(1 for e in outcome.table.column("error").to_pylist() if e)
    what = (" x ".join(str(n) for n in design.shape) + " grid" if design.is_grid
            else f"random sample, seed {design.seed},")
    computed = sum(min(outcome.chunk, design.size - i * outcome.chunk) for i in outcome.computed)
    print(f"swept {design.size} flight{'s' if design.size != 1 else ''} of {model.name} ({what} of"
          f" {', '.join(design.names)}) with {args.method} in {elapsed:.1f} s: {len(outcome.computed)} of"
          f" {outcome.chunks} chunks computed ({computed} flights), {outcome.reused} reused")
    if failed:
        print(f"  {failed} flight{'s' if failed != 1 else ''} failed: NaN results, the reason in the error column")
    print(f"  wrote {args.out} ({outcome.table.num_rows} rows)" + (f" and {args.plot}" if args.plot else ""))
    return 0


def cmd_animate(args) -> int:

    if args.smooth is not None and not args.motion:
        raise SpacegenError("--smooth: applies to --motion only (it smooths the motion file's q)")
    A.check_output(args.output)
    A.check_fps(args.fps, args.output)
    check_outputs([("-o", args.output, "the animation", A.FORMATS)],
                  [("TRAJECTORY", args.trajectory), *_inputs(args)])
    model = load_model(args.model)
    traj = A.read_trajectory(args.trajectory, model)
    A.frame_rows(traj, args.fps, args.output)    # the frame limit, before any warning
    motion = S.read_motion(args.motion, model, smooth=args.smooth or 0.0) if args.motion else None
    for line in A.check_match(traj, model, motion):
        warn(line)
    t0 = time.perf_counter()
    frames = A.animate(traj, model, args.output, motion=motion, fps=args.fps, style=args.style)
    print(f"animated {traj.t[-1] - traj.t[0]:g} s of {model.name}'s flight: {frames} frames at {args.fps:g} fps"
          f" ({args.style}) in {time.perf_counter() - t0:.1f} s -> {args.output}")
    return 0
