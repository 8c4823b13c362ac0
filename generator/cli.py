"""The ``spacegen`` command line: check, generate, lock, analyze, simulate, import, export.

Bad input is reported as ``spacegen: error: ...`` lines on stderr with exit
status 2; no Python traceback reaches the user for it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import __version__
from .errors import SpacegenError
from .model import BUNDLED_MODELS, DEFAULT_MODEL, Model, load_model

EXIT_BAD_INPUT = 2


def _console():
    from rich.console import Console
    return Console(stderr=False, highlight=False, soft_wrap=True)


def cmd_check(args) -> int:
    from . import algebra as A
    from . import reference

    model = load_model(args.model)
    _warn_unused(model)
    res = reference.evaluate(model, reference.State.neutral(model))
    m, c1, I_G = A.inertia_from_pseudo(res.J_star)
    out = _console()
    out.print(f"model {model.name!r} ({model.source}): OK")
    out.print(f"  bodies: {len(model.bodies)} ({', '.join(b.name for b in model.bodies)})")
    out.print(f"  joint coordinates: {model.nq}" + (f" ({', '.join(model.coordinates)})" if model.nq else ""))
    params = ", ".join(f"{n} = {v:g}" for n, v in model.parameters)
    out.print(f"  parameters: {model.n_params}" + (f" ({params})" if params else ""))
    out.print(f"  total mass: {m:.6g} kg")
    out.print("  at the neutral pose (q = 0), trunk frame:")
    out.print(f"    centre of mass: [{', '.join(f'{x:.6g}' for x in c1)}] m")
    out.print("    composite inertia about the centre of mass (kg m^2):")
    for row in I_G:
        out.print("      [" + ", ".join(f"{x:11.6g}" for x in row) + "]")
    return 0


def _warn_unused(model) -> None:
    unused = model.unused_parameters()
    if unused:
        print(f"spacegen: warning: {model.source}: parameter(s) {', '.join(unused)} are not used by any"
              " field (they are still inputs of the generated functions)", file=sys.stderr)


def write_atomically(files: dict[str, str | bytes], outdir: Path, inputs=()) -> list[Path]:
    """Write every file to a temporary name first, then rename them into place.

    Nothing in ``outdir`` changes unless all files were written; no file may be one of
    ``inputs`` (the model file).
    """
    from .fileio import refuse_inputs

    if outdir.exists() and not outdir.is_dir():
        raise SpacegenError(f"{outdir}: exists and is not a folder")
    for name in files:
        if (outdir / name).is_dir():
            raise SpacegenError(f"{outdir / name}: is a folder; nothing was written")
        refuse_inputs(outdir / name, inputs)
    outdir.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=".spacegen-", dir=outdir))
    written = []
    try:
        staged = []
        for name, data in files.items():
            tmp = tmpdir / name
            if isinstance(data, bytes):
                tmp.write_bytes(data)
            else:
                with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                    fh.write(data)
            staged.append((tmp, outdir / name))
        for tmp, final in staged:
            os.replace(tmp, final)
            written.append(final)
    finally:
        for leftover in tmpdir.iterdir() if tmpdir.exists() else ():
            leftover.unlink()
        if tmpdir.exists():
            tmpdir.rmdir()
    return written


def cmd_generate(args) -> int:
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from .pipeline import generate

    model = load_model(args.model)
    _warn_unused(model)
    outdir = Path(args.output) if args.output else Path("generated") / model.name
    t0 = time.perf_counter()
    out = _console()
    # on a terminal: the model, the stage, its current step (the function...) and the time so far
    with Progress(SpinnerColumn(), TextColumn(f"{model.name}"), TextColumn("[bold]{task.fields[stage]}"),
                  TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=out, transient=True, disable=not sys.stdout.isatty()) as prog:
        task = prog.add_task("", total=None, stage="starting")

        def show(msg: str) -> None:
            stage, _, step = msg.partition(": ")
            prog.update(task, stage=stage, description=step)

        gen = generate(model, progress=show)
    written = write_atomically(gen.files, outdir, inputs=[args.model or DEFAULT_MODEL])
    elapsed = time.perf_counter() - t0
    out.print(f"generated {model.name} in {elapsed:.1f} s into {outdir}/")
    stages = {"expand": "expansion", "simplify": "simplification", "emit": "C", "emit_casadi": "CasADi"}
    out.print("  " + ", ".join(f"{label} {gen.timings[k]:.1f} s" for k, label in stages.items() if k in gen.timings)
              + (" (CasADi alongside the C: its time is the wait after the C)" if gen.casadi_alongside else ""))
    for p in written:
        out.print(f"  {p.name} ({p.stat().st_size} bytes)")
    out.print("operation counts:")
    for name, ops in gen.ops.items():
        out.print(f"  {model.name}_{name}: {ops}")
    return 0


def cmd_lock(args) -> int:
    from .fileio import write_text
    from .lock import lock_joints, parse_lock_spec

    model = load_model(args.model)
    locked = parse_lock_spec(model, args.keep, args.lock)
    res = lock_joints(model, locked, name=args.name)
    write_text(Path(args.output), res.toml(), inputs=[args.model or DEFAULT_MODEL])
    for line in res.warnings:
        print(f"spacegen: warning: {line}", file=sys.stderr)
    m = res.model
    print(f"locked {len(locked)} of the {model.nq} joints of '{model.name}': model '{m.name}' with"
          f" {m.nq} joint coordinates ({', '.join(m.coordinates) or 'none'}) -> {args.output}")
    return 0


def cmd_simulate(args) -> int:
    from . import simulate as S

    model = load_model(args.model)
    inputs = [("--motion", args.motion)]
    if Path(args.model or DEFAULT_MODEL).is_file():
        inputs.append(("MODEL", args.model or DEFAULT_MODEL))
    S.check_outputs([("--out", args.out, "the trajectory", None), ("--plot", args.plot, "the plot", S.PLOT_FORMATS)],
                    inputs)
    M01 = S.parse_pose(args.pose)
    W01 = S.parse_twist(args.twist)
    motion = S.read_motion(args.motion, model, smooth=args.smooth)
    out = _console()
    err = lambda msg: print(f"spacegen: {msg}", file=sys.stderr)
    t0 = time.perf_counter()
    traj = S.simulate(model, motion, dt=args.dt, method=args.method, M01=M01, W01=W01, progress=err)
    elapsed = time.perf_counter() - t0
    S.write_csv(traj, args.out)
    if args.plot:
        try:
            S.plot(traj, args.plot)
        except SpacegenError:
            Path(args.out).unlink(missing_ok=True)
            raise
    som, tilt, twist = np.degrees(S.trunk_angles(traj.M01)[-1])
    drift = S.momentum_drift(traj)[-1]
    duration = traj.t[-1] - traj.t[0]
    nsteps = len(traj.t) - 1
    out.print(f"simulated {model.name} with {traj.method}: {nsteps} step{'s' if nsteps != 1 else ''} of {traj.dt:g} s, "
              f"{duration:g} s of flight, in {elapsed:.2f} s")
    som, tilt, twist = (round(float(x), 2) + 0.0 for x in (som, tilt, twist))   # no "-0.00"
    out.print(f"  final trunk angles (deg): somersault {som:.2f}, tilt {tilt:.2f}, twist {twist:.2f}")
    out.print(f"  angular momentum about the centre of mass: |h(0)| = {np.linalg.norm(traj.h[0]):.6g} kg m^2/s")
    out.print(f"  its relative drift at the end: {drift:.3g}")
    out.print(f"  wrote {args.out} ({len(traj.t)} rows)" + (f" and {args.plot}" if args.plot else ""))
    return 0


def _float_arg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not np.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return v


def cmd_analyze(argv: list[str]) -> int:
    from .analysis import main_analyze
    return main_analyze(argv)


class OneLineParser(argparse.ArgumentParser):
    """argparse with the project's error format: one ``spacegen: error:`` line (with the
    command and a pointer to its help), exit status 2, instead of the usage block."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"spacegen: error: {self.prog.removeprefix('spacegen').strip() or 'spacegen'}:"
                  f" {message} (see {self.prog} -h)\n")


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="spacegen", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"spacegen {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    models = f"a model file, or a bundled model ({', '.join(BUNDLED_MODELS)}); default {DEFAULT_MODEL}"
    c = sub.add_parser("check", help="validate a model and print its summary")
    c.add_argument("model", nargs="?", default=None, help=models)
    c.set_defaults(func=cmd_check)
    g = sub.add_parser("generate", help="generate C and CasADi for a model")
    g.add_argument("model", nargs="?", default=None, help=models)
    g.add_argument("-o", "--output", help="output folder (default generated/<name>/)")
    g.set_defaults(func=cmd_generate)
    k = sub.add_parser("lock", help="write the model with some joints held fixed (smaller generated code)",
                       description="Write a model file in which the given joints are held at fixed values:"
                                   " the bodies they moved become rigid parts of their parents, and the"
                                   " generated functions only carry the joints that move.")
    k.add_argument("model", help="a model file, or a bundled model (" + ", ".join(BUNDLED_MODELS) + ")")
    k.add_argument("--lock", metavar="NAME[=VALUE],...",
                   help="joints to hold, at VALUE (rad or m; default 0)")
    k.add_argument("--keep", metavar="NAME,...", help="the joints that stay free; every other is held at 0"
                   " (or at its --lock value)")
    k.add_argument("--name", help="the new model's name (default: the model's name)")
    k.add_argument("-o", "--output", required=True, help="the model file to write (TOML)")
    k.set_defaults(func=cmd_lock)
    s = sub.add_parser("simulate", help="simulate a flight from prescribed limb motion (docs/simulate.md)")
    s.add_argument("model", nargs="?", default=None, help=models)
    s.add_argument("--motion", required=True, metavar="FILE",
                   help="CSV: t, one column per joint coordinate, optionally <name>_d and <name>_dd")
    s.add_argument("--dt", type=_float_arg, default=None, metavar="S",
                   help="step in s (default: the motion file's median sample step)")
    s.add_argument("--method", choices=("taylor2", "rk4"), default="rk4", help="integrator (default rk4)")
    s.add_argument("--pose", metavar="P", help="initial M01: 16 comma-separated numbers, row-major (default identity)")
    s.add_argument("--twist", metavar="T",
                   help="initial W01: wx,wy,wz,vx,vy,vz in the trunk frame, rad/s and m/s (default zero)")
    s.add_argument("--smooth", type=_float_arg, default=0.0, metavar="SIGMA",
                   help="noise standard deviation of q for the smoothing spline (default 0: interpolate)")
    s.add_argument("--out", required=True, metavar="CSV", help="output trajectory, one row per step")
    s.add_argument("--plot", metavar="PNG", help="also plot somersault, tilt, twist and the momentum drift")
    s.set_defaults(func=cmd_simulate)
    sub.add_parser("analyze", help="kinematic analysis of measured poses (see 'spacegen analyze -h')",
                   add_help=False)
    from .interop.commands import register
    register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "analyze":
        run = lambda: cmd_analyze(argv[1:])  # noqa: E731
    else:
        args = build_parser().parse_args(argv)
        run = lambda: args.func(args)  # noqa: E731
    try:
        return run()
    except SpacegenError as e:
        for line in e.problems:
            print(f"spacegen: error: {line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:   # stdout closed early (spacegen ... | head): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1   # as rich does for its own output
    except OSError as e:   # an output path that cannot be created or written
        where = e.filename if e.filename is not None else "output"
        print(f"spacegen: error: {where}: {e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("spacegen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
