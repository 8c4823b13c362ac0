"""``spacegen verify``: the generated C and CasADi, and Pinocchio and biorbd where asked,
against the numeric reference (docs/verification.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from generator.cli.parser import MODEL_HELP, console, int_arg, path_arg, text_table
from generator.model import load_model
from generator.pipeline import generate
from generator.verify import (
    EXTERNAL_TOL,
    LIBRARIES,
    MAX_STATES,
    WHY_LEFT_OUT,
    Report,
    check_options,
    read_generated,
    verify,
)

EXIT_FAILED = 1


def _count(text: str) -> int:
    n = int_arg(text)
    if not 1 <= n <= MAX_STATES:
        raise argparse.ArgumentTypeError(f"{n} is not between 1 and {MAX_STATES}")
    return n


def _libraries(text: str) -> tuple[str, ...]:
    names = tuple(s.strip().lower() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in LIBRARIES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list of {', '.join(LIBRARIES)}")
    return names


def register(sub) -> None:
    v = sub.add_parser("verify", help="check the generated C and CasADi (and Pinocchio, biorbd) against the"
                                      " numeric reference",
                       description="Compile the generated C, run it, the CasADi functions and the numeric"
                                   " reference (and Pinocchio and biorbd, with --with) on seeded states of"
                                   " every generated function, and print the worst relative error of each"
                                   " function in each implementation.  Exit status 1 when one is above its"
                                   " tolerance (or the self-test program fails).")
    v.add_argument("model", type=path_arg, nargs="?", default=None, help=MODEL_HELP)
    v.add_argument("--generated", type=path_arg, metavar="DIR",
                   help="the folder of the generated files to check (default: generate them afresh, in memory)")
    v.add_argument("--states", type=_count, default=10, metavar="N", help="seeded states per function (default 10)")
    v.add_argument("--seed", type=int_arg, default=1, help="seed of the states (default 1)")
    v.add_argument("--with", dest="libraries", type=_libraries, default=(), metavar="LIBS",
                   help="also run these libraries where installed: pinocchio, biorbd (comma-separated)")
    v.set_defaults(func=run)


def print_report(report: Report, source: str, out) -> None:
    m = report.model
    out.print(f"verify {m.name}: {report.states} states (seed {report.seed}) of each generated function against"
              f" the numeric reference; C ({report.real}) {source}")
    names = [e for e in dict.fromkeys(fn for fn, _ in report.cells)]
    rows = [["function", *report.columns, "tolerance"]]
    for fn in names:
        cells = []
        for col in report.columns:
            c = report.cells.get((fn, col))
            cells.append("-" if c is None or not c.n else ("FAIL " if c.failed else "") + f"{c.rel:.1e}")
        tol = report.cells[(fn, "C")].tol if (fn, "C") in report.cells else float("nan")
        rows.append([fn, *cells, f"{tol:.0e}"])
    for line in text_table(rows):
        out.print(line)
    if any(c in report.columns for c in ("Pinocchio", "biorbd")):
        out.print(f"(Pinocchio and biorbd within {EXTERNAL_TOL:g}; CasADi as the C in double)")
    for (fn, col), c in report.cells.items():
        if c.n < c.offered:
            why = WHY_LEFT_OUT.get(col, "states it cannot take")
            out.print(f"{col}: {fn} on {c.n} of {c.offered} states (left out: {why})")
    for col, why in report.skipped.items():
        out.print(f"skipped {col}: {why}")
    if report.selftest is not None:
        rc, text = report.selftest
        last = text.strip().splitlines()[-1] if text.strip() else ""
        out.print(f"self-test program: exit status {rc}: {last}")


def run(args) -> int:
    check_options(args.states, args.seed, args.libraries)
    model = load_model(args.model)
    out = console()
    err = lambda msg: print(f"spacegen: {msg}", file=sys.stderr)  # noqa: E731
    if args.generated:
        files = read_generated(model, Path(args.generated))
        source = f"from {args.generated}"
    else:
        err(f"generating {model.name} (give --generated DIR to check files already generated)")
        files = generate(model).files
        source = "generated afresh"
    report = verify(model, files, states=args.states, seed=args.seed, libraries=args.libraries, progress=err,
                    folder=Path(args.generated) if args.generated else None)
    print_report(report, source, out)
    failures = report.failures()
    if failures:
        for line in failures:
            out.print(f"verify: FAILED: {line}")
        return EXIT_FAILED
    out.print("verify: OK")
    return 0
