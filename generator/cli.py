"""The ``spacegen`` command line: check, generate, analyze.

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
    return Console(stderr=False, highlight=False)


def cmd_check(args) -> int:
    from . import algebra as A
    from . import reference

    model = load_model(args.model)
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


def write_atomically(files: dict[str, str | bytes], outdir: Path) -> list[Path]:
    """Write every file to a temporary name first, then rename them into place.

    Nothing in ``outdir`` changes unless all files were written.
    """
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
    outdir = Path(args.output) if args.output else Path("generated") / model.name
    t0 = time.perf_counter()
    out = _console()
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=out, transient=True, disable=not sys.stdout.isatty()) as prog:
        task = prog.add_task(f"{model.name}: starting", total=None)
        gen = generate(model, progress=lambda msg: prog.update(task, description=f"{model.name}: {msg}"))
    written = write_atomically(gen.files, outdir)
    elapsed = time.perf_counter() - t0
    out.print(f"generated {model.name} in {elapsed:.1f} s into {outdir}/")
    for p in written:
        out.print(f"  {p.name} ({p.stat().st_size} bytes)")
    out.print("operation counts:")
    for name, ops in gen.ops.items():
        out.print(f"  {model.name}_{name}: {ops}")
    return 0


def cmd_analyze(argv: list[str]) -> int:
    from .analysis import main_analyze
    return main_analyze(argv)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="spacegen", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"spacegen {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    models = f"a model file, or a bundled model ({', '.join(BUNDLED_MODELS)}); default {DEFAULT_MODEL}"
    c = sub.add_parser("check", help="validate a model and print its summary")
    c.add_argument("model", nargs="?", default=None, help=models)
    c.set_defaults(func=cmd_check)
    g = sub.add_parser("generate", help="generate C for a model")
    g.add_argument("model", nargs="?", default=None, help=models)
    g.add_argument("-o", "--output", help="output folder (default generated/<name>/)")
    g.set_defaults(func=cmd_generate)
    sub.add_parser("analyze", help="kinematic analysis of measured poses (see 'spacegen analyze -h')",
                   add_help=False)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "analyze":
        return cmd_analyze(argv[1:])
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except SpacegenError as e:
        for line in e.problems:
            print(f"spacegen: error: {line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("spacegen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
