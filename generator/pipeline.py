"""The whole pipeline: model -> expand -> simplify -> emit, with timings."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from generator import registry
from generator.emit import c as emit_c
from generator.emit import casadi as emit_casadi
from generator.emit import integrators as emit_integrators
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
    (<name>_integrators.h/.c), the CasADi module <name>_casadi.py and one
    <name>_<function>.casadi file per CasADi function."""
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def ops(self) -> dict[str, OpCount]:
        return {k: v[-1][1] for k, v in self.stages.items()}


def generate(model: Model, progress: Callable[[str], None] | None = None, *,
             casadi: bool = True) -> Generated:
    """Expand, simplify and emit every function of ``model`` (C, and CasADi unless
    ``casadi=False``)."""
    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    say("expanding the chain")
    exp = expand(model)
    timings["expand"] = time.perf_counter() - t0
    functions, stages = {}, {}
    t1 = time.perf_counter()
    say("simplifying (identities, common subexpressions)")
    for entry in registry.entries("expression"):
        fn = exp.functions[entry.name]
        registry.check_function(entry, fn.inputs, fn.outputs, model)
    for name, s in simplify_all({n: exp.functions[n] for n in registry.expression_names()}).items():
        functions[name] = s.function
        stages[name] = s.stages
    timings["simplify"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    say("emitting C")
    files: dict[str, str | bytes] = dict(emit_c.render(model, functions))
    files.update(emit_integrators.render_c(model))
    timings["emit"] = time.perf_counter() - t2
    if casadi:
        t3 = time.perf_counter()
        say("emitting CasADi")
        files.update(emit_casadi.render(model, functions))
        timings["emit_casadi"] = time.perf_counter() - t3
    timings["total"] = time.perf_counter() - t0
    return Generated(model, exp, functions, stages, files, timings)
