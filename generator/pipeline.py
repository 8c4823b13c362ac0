"""The whole pipeline: model -> expand -> simplify -> emit, with timings."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from . import integrators
from .emit import casadi as emit_casadi
from .emit import c as emit_c
from .emit.printer import Printer
from .expand import Expansion, expand
from .model import Model
from .program import Function
from .simplify import OpCount, simplify_all

FUNCTIONS = ("trunk_acc", "trunk_system", "composite", "momentum", "com", "body_poses", "body_kinematics")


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
    (<name>_integrators.h/.c), the CasADi module <name>_casadi.py and one
    <name>_<function>.casadi file per CasADi function."""
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def ops(self) -> dict[str, OpCount]:
        return {k: v[-1][1] for k, v in self.stages.items()}


def generate(model: Model, progress: Callable[[str], None] | None = None, *,
             casadi: bool = True) -> Generated:
    """Expand, simplify and emit every function of ``model`` (C, and CasADi unless
    ``casadi=False``).  ``progress`` is told each step as ``"<stage>: <step>"``."""
    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    exp = expand(model, progress=lambda step: say(f"expanding: {step}"))
    timings["expand"] = time.perf_counter() - t0
    functions, stages = {}, {}
    t1 = time.perf_counter()
    simplified = simplify_all({n: exp.functions[n] for n in FUNCTIONS},
                              progress=lambda step: say(f"simplifying: {step}"))
    for name, s in simplified.items():
        functions[name] = s.function
        stages[name] = s.stages
    timings["simplify"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    pr = Printer()
    files: dict[str, str | bytes] = dict(emit_c.render(model, functions, pr=pr,
                                                       progress=lambda step: say(f"C: {step}")))
    files.update(integrators.render_c(model))
    timings["emit"] = time.perf_counter() - t2
    if casadi:
        t3 = time.perf_counter()
        files.update(emit_casadi.render(model, functions, pr=pr, progress=lambda step: say(f"CasADi: {step}")))
        timings["emit_casadi"] = time.perf_counter() - t3
    timings["total"] = time.perf_counter() - t0
    return Generated(model, exp, functions, stages, files, timings)
