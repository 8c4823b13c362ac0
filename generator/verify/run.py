"""The verify driver: every implementation (:mod:`~generator.verify.implementations`) on the
seeded states of every registry function, against the reference, into a
:class:`~generator.verify.report.Report`; and the check of its options."""

from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path
from typing import Callable

from threadpoolctl import threadpool_limits

from generator import registry, vectors
from generator.errors import SpacegenError
from generator.model import Model
from generator.verify.implementations import (
    EXTERNAL_TOL,
    LEFT_OUT,
    LIBRARIES,
    MODULES,
    Call,
    load_biorbd,
    load_c,
    load_casadi,
    load_pinocchio,
)
from generator.verify.report import Cell, Report
from generator.verify.selftest import run_selftest

MAX_STATES = 100000
"""The most seeded states per function that verify takes."""


def check_options(states: int, seed: int, libraries: tuple[str, ...] = ()) -> None:
    """A SpacegenError naming the option unless ``states``, ``seed`` and ``libraries`` can
    be verified with."""
    if states < 1:
        raise SpacegenError(f"--states: at least 1 state, got {states}")
    if states > MAX_STATES:
        raise SpacegenError(f"--states: at most {MAX_STATES} states, got {states}")
    if seed < 0:
        raise SpacegenError(f"--seed {seed}: the seed of the states must be a whole number >= 0")
    unknown = [lib for lib in libraries if lib not in LIBRARIES]
    if unknown:
        raise SpacegenError(f"--with: unknown library {', '.join(unknown)} (expected {', '.join(LIBRARIES)})")


def verify(model: Model, files: dict, *, states: int = 10, seed: int = 1, libraries: tuple[str, ...] = (),
           selftest: bool = True, progress: Callable[[str], None] | None = None,
           folder: Path | None = None) -> Report:
    """Run every implementation on ``states`` seeded states of every registry function.
    ``folder``: where ``files`` were read (:func:`~generator.verify.folder.read_generated`), for
    the messages about a file there that cannot be used."""
    say = progress or (lambda msg: None)
    check_options(states, seed, libraries)
    say("compiling the C")
    c_call, real = load_c(model, files)
    impls: dict[str, tuple[Call, float | None]] = {"C": (c_call, None)}
    report = Report(model, real, states, seed, [])
    casadi_text = files.get(f"{model.name}_casadi.py")
    if isinstance(casadi_text, str):
        say("building the CasADi functions")
        impls["CasADi"] = (load_casadi(model, casadi_text, folder), None)
    else:
        report.skipped["CasADi"] = f"no {model.name}_casadi.py"
    with tempfile.TemporaryDirectory(prefix="spacegen-verify-") as tmp:
        for lib in libraries:
            name = "Pinocchio" if lib == "pinocchio" else "biorbd"
            if importlib.util.find_spec(MODULES[lib]) is None:
                report.skipped[name] = f"{MODULES[lib]} is not installed"
                continue
            if lib == "pinocchio":
                impls[name] = (load_pinocchio(model), EXTERNAL_TOL)
            else:
                call, why = load_biorbd(model, Path(tmp))
                if call is None:
                    report.skipped[name] = why
                else:
                    impls[name] = (call, EXTERNAL_TOL)
        report.columns = list(impls)
        say(f"running {', '.join(impls)} and the reference on {states} states of {len(registry.ENTRIES)} functions")
        with threadpool_limits(1):
            for entry in registry.ENTRIES:
                _check_entry(report, entry, model, impls, states, seed)
        if selftest and isinstance(files.get(f"{model.name}_selftest.c"), str):
            say("compiling and running the self-test program")
            report.selftest = run_selftest(model, files, Path(tmp))
    return report


def _check_entry(report: Report, entry, model: Model, impls, states: int, seed: int) -> None:
    cases = vectors.seeded_cases(entry, model, states, seed)
    for col, (call, tol) in impls.items():
        cell = Cell()
        for k, case in enumerate(cases):
            case_tol = case.tolerance(entry.name, report.real if col == "C" else "double") if tol is None else tol
            got = call(entry, case.inputs)
            if got is None:
                continue
            cell.offered += 1
            if got is LEFT_OUT:
                continue
            used, status, outs = got
            want_status, want = (case.returns, case.outputs) if used is case.inputs else \
                vectors.expected(entry, model, used)
            cell.n += 1
            if status != want_status and not cell.status:
                cell.state, cell.scale, cell.status = k, case.scale, f"returned {status}, expected {want_status}"
            if cell.status:
                continue
            for name, value in outs.items():
                parts = vectors.part_ids(entry, name, model, **({"nsteps": used["nsteps"]} if "nsteps" in used else {}))
                rel, _, i = vectors.errors(value, want[name], parts)
                cell.add(rel, case_tol, k, case.scale, name, i)
        if cell.offered:
            report.cells[(entry.name, col)] = cell
