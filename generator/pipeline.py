"""The whole pipeline: model -> expand -> simplify -> emit, with timings.

The test vectors, the C and the CasADi files are independent: when a second processor
is free (on Linux), the vectors (computed by the numeric reference from the model alone)
are made in a forked process from the start, and the CasADi files in another once the
expressions are simplified, while this process expands, simplifies and writes the C.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from generator import registry, vectors
from generator.emit import c as emit_c
from generator.emit import casadi as emit_casadi
from generator.emit import integrators as emit_integrators
from generator.emit import selftest as emit_selftest
from generator.emit import vectors as emit_vectors
from generator.emit.printer import Printer
from generator.model import Model
from generator.symbolic.expand import Expansion, expand
from generator.symbolic.program import Function
from generator.symbolic.simplify import OpCount, simplify_all


@dataclass
class Generated:
    """What ``spacegen generate`` produces for one model."""

    model: Model
    expansion: Expansion
    functions: dict[str, Function]
    """The simplified functions, by name (as emitted)."""
    stages: dict[str, list[tuple[str, OpCount]]]
    """Operation count after each simplification stage, per function."""
    files: dict[str, str | bytes] = field(default_factory=dict)
    """``{filename: content}``: the C (<name>.h/.c), its integrators
    (<name>_integrators.h/.c), the self-test <name>_selftest.c and its vectors
    <name>_vectors.json, the CasADi module <name>_casadi.py and one
    <name>_<function>.casadi file per CasADi function."""
    timings: dict[str, float] = field(default_factory=dict)
    """Seconds per stage (``expand``, ``simplify``, ``emit`` for the C, ``emit_casadi``) and ``total``."""
    alongside: bool = False
    """The vectors and the CasADi files were made in other processes while the C was
    written (then ``vectors`` and ``emit_casadi`` are the waits after the C)."""

    @property
    def ops(self) -> dict[str, OpCount]:
        return {k: v[-1][1] for k, v in self.stages.items()}


def generate(model: Model, progress: Callable[[str], None] | None = None, *,
             casadi: bool = True, parallel: bool | None = None, real: str = "double",
             selftest: bool = True) -> Generated:
    """Expand, simplify and emit every function of ``model``: the C in ``real`` (double or
    float), its self-test and test vectors unless ``selftest=False``, and CasADi unless
    ``casadi=False`` (always double).  ``progress`` is told each step as ``"<stage>: <step>"``.
    ``parallel``: the test vectors and the CasADi files in forked processes (default: when
    a second processor is free, on Linux; see :func:`second_processor`)."""
    config = emit_c.CConfig(real=real)
    say = progress or (lambda msg: None)
    alongside = (casadi or selftest) and (second_processor() if parallel is None else parallel)
    jobs: list[Forked] = []
    try:
        return _generate(model, say, casadi, selftest, alongside, config, jobs)
    except BaseException:
        for job in jobs:   # stop the other processes of a generation that failed
            job.cancel()
        raise


def _generate(model: Model, say, casadi: bool, selftest: bool, alongside: bool, config: emit_c.CConfig,
              jobs: list) -> Generated:
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    selftest_files = None
    if selftest and alongside:
        selftest_files = Forked(lambda tell: _selftest_files(model, config), "the test vectors")
        jobs.append(selftest_files)
    exp = expand(model, progress=lambda step: say(f"expanding: {step}"))
    timings["expand"] = time.perf_counter() - t0
    functions, stages = {}, {}
    t1 = time.perf_counter()
    for entry in registry.entries("expression"):
        fn = exp.functions[entry.name]
        registry.check_function(entry, fn.inputs, fn.outputs, model)
    simplified = simplify_all({n: exp.functions[n] for n in registry.expression_names()},
                              progress=lambda step: say(f"simplifying: {step}"))
    for name, s in simplified.items():
        functions[name] = s.function
        stages[name] = s.stages
    timings["simplify"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    pr = Printer()
    casadi_files = None
    if casadi and alongside:
        say("printing: the expressions")
        pr.print_all(functions.values())   # once, here: the second process inherits the text
        casadi_files = Forked(lambda tell: emit_casadi.render(model, functions, pr=pr, progress=tell), "CasADi")
        jobs.append(casadi_files)
    files: dict[str, str | bytes] = dict(emit_c.render(model, functions, config, pr=pr,
                                                       progress=lambda step: say(f"C: {step}")))
    files.update(emit_integrators.render_c(model, config))
    timings["emit"] = time.perf_counter() - t2
    if selftest:
        t4 = time.perf_counter()
        say("computing the test vectors")
        files.update(_selftest_files(model, config) if selftest_files is None else selftest_files.wait(say))
        timings["vectors"] = time.perf_counter() - t4
    if casadi:
        t3 = time.perf_counter()
        if casadi_files is None:
            files.update(emit_casadi.render(model, functions, pr=pr, progress=lambda step: say(f"CasADi: {step}")))
        else:
            files.update(casadi_files.wait(lambda step: say(f"CasADi: {step}")))
        timings["emit_casadi"] = time.perf_counter() - t3
    timings["total"] = time.perf_counter() - t0
    return Generated(model, exp, functions, stages, files, timings, alongside)


def _selftest_files(model: Model, config: emit_c.CConfig) -> dict[str, str]:
    """The self-test program and the vectors' JSON, from the reference (the model alone)."""
    vec = vectors.make(model)
    return {**emit_selftest.render(model, vec, config), **emit_vectors.render(model, vec)}


def second_processor() -> bool:
    """Whether a second process would run beside this one: two processors or more for
    this process, and one free now (no more other runnable tasks than processors less
    two, in /proc/loadavg) and not busy for the last minute (its load at most the
    processors less a half), on Linux (where ``fork`` shares the functions and the
    printed text with it).  On a machine with no processor to spare the second process
    only adds its own work."""
    if not sys.platform.startswith("linux"):
        return False
    cpus = len(os.sched_getaffinity(0))
    if cpus < 2:
        return False
    try:
        others = int(Path("/proc/loadavg").read_text().split()[3].split("/")[0]) - 1
    except (OSError, ValueError, IndexError):
        return os.getloadavg()[0] <= cpus - 1
    return others <= cpus - 2 and os.getloadavg()[0] <= cpus - 0.5


class Forked:
    """``job(tell)`` run in a forked process: :meth:`wait` passes on what it tells and
    returns its result (or raises its exception); :meth:`cancel` stops it.  ``what``
    names the job in the error of a process that dies."""

    def __init__(self, job: Callable[[Callable[[str], None]], object], what: str):
        ctx = multiprocessing.get_context("fork")
        self.what = what
        self._recv, send = ctx.Pipe(duplex=False)

        def run():
            self._recv.close()
            try:
                result = ("done", job(lambda msg: send.send(("progress", msg))))
            except BaseException as e:   # noqa: BLE001 -- raised again in the parent
                result = ("error", e)
            try:
                try:
                    send.send(result)
                except (BrokenPipeError, ConnectionResetError):
                    return   # the parent stopped listening: it failed or was interrupted
                except Exception as e:   # an exception that does not pickle
                    send.send(("error", RuntimeError(f"{type(result[1]).__name__}: {result[1]} ({e})")))
            except OSError:
                return
            finally:
                send.close()

        self._proc = ctx.Process(target=run, daemon=True)
        self._proc.start()
        send.close()

    def wait(self, progress: Callable[[str], None]):
        try:
            while True:
                try:
                    kind, value = self._recv.recv()
                except EOFError:
                    raise RuntimeError(f"the process of {self.what} ended without a result "
                                       f"(exit code {self._proc.exitcode})") from None
                if kind == "progress":
                    progress(value)
                elif kind == "error":
                    raise value
                else:
                    return value
        finally:
            self._recv.close()
            self._proc.join(timeout=10)
            if self._proc.is_alive():
                self._proc.kill()

    def cancel(self) -> None:
        if self._proc.is_alive():
            self._proc.kill()
        self._proc.join()
        self._recv.close()
