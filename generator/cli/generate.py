"""``spacegen generate``: expand, simplify and emit the C and CasADi of a model."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from generator.cli.parser import MODEL_HELP, console, path_arg, warn_unused
from generator.emit.c import REAL_TYPES
from generator.errors import SpacegenError
from generator.fileio import write_files
from generator.model import load_model, model_file
from generator.pipeline import generate


def register(sub) -> None:
    g = sub.add_parser("generate", help="generate C and CasADi for a model")
    g.add_argument("model", type=path_arg, nargs="?", default=None, help=MODEL_HELP)
    g.add_argument("-o", "--output", type=path_arg, help="output folder (default generated/<name>/, generated/<name>_float/"
                                          " with --real float)")
    g.add_argument("--real", choices=REAL_TYPES, default="double",
                   help="the C's real type: double (default), or float for single-precision FPUs (the"
                        " CasADi files stay double; see docs/verification.md)")
    g.set_defaults(func=run)


def run(args) -> int:
    model = load_model(args.model)
    warn_unused(model)
    default = model.name if args.real == "double" else f"{model.name}_{args.real}"
    outdir = Path(args.output) if args.output else Path("generated") / default
    t0 = time.perf_counter()
    out = console()
    # on a terminal: the model, the stage, its current step (the function...) and the time so far
    with Progress(SpinnerColumn(), TextColumn(f"{model.name}"), TextColumn("[bold]{task.fields[stage]}"),
                  TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=out, transient=True, disable=not sys.stdout.isatty()) as prog:
        task = prog.add_task("", total=None, stage="starting")

        def show(msg: str) -> None:
            stage, _, step = msg.partition(": ")
            prog.update(task, stage=stage, description=step)

        try:
            gen = generate(model, progress=show, real=args.real)
        except SpacegenError as e:   # the model cannot be generated (a constant beyond float's range)
            raise SpacegenError([p if p.startswith(f"{model.source}: ") else f"{model.source}: model: {p}"
                                 for p in e.problems]) from None
    written = write_files(gen.files, outdir, inputs=[model_file(args.model)])
    elapsed = time.perf_counter() - t0
    out.print(f"generated {model.name} in {elapsed:.1f} s into {outdir}/")
    stages = {"expand": "expansion", "simplify": "simplification", "emit": "C", "vectors": "test vectors",
              "emit_casadi": "CasADi"}
    out.print("  " + ", ".join(f"{label} {gen.timings[k]:.1f} s" for k, label in stages.items() if k in gen.timings)
              + (" (vectors and CasADi alongside the C: their times are the waits after the C)" if gen.alongside else ""))
    for p in written:
        out.print(f"  {p.name} ({p.stat().st_size} bytes)")
    out.print("operation counts:")
    for name, ops in gen.ops.items():
        out.print(f"  {model.name}_{name}: {ops}")
    return 0
