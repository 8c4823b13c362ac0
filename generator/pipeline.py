"""The whole pipeline: model -> expand -> simplify -> emit, with timings."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from generator import registry, vectors
from generator.emit import c as emit_c
from generator.emit import casadi as emit_casadi
from generator.emit import integrators as emit_integrators
from generator.emit import selftest as emit_selftest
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

    @property
    def ops(self) -> dict[str, OpCount]:
        return {k: v[-1][1] for k, v in self.stages.items()}


def generate(model: Model, progress: Callable[[str], None] | None = None, *,
             casadi: bool = True, real: str = "double", selftest: bool = True) -> Generated:
    """Expand, simplify and emit every function of ``model``: the C in ``real`` (double or
    float), its self-test and test vectors unless ``selftest=False``, and CasADi unless
    ``casadi=False`` (always double)."""
    config = emit_c.CConfig(real=real)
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
    files: dict[str, str | bytes] = dict(emit_c.render(model, functions, config))
    files.update(emit_integrators.render_c(model, config))
    timings["emit"] = time.perf_counter() - t2
    if selftest:
        t4 = time.perf_counter()
        say("computing the test vectors")
        vec = vectors.make(model)
        files.update(emit_selftest.render(model, vec, config))
        files[f"{model.name}_vectors.json"] = vectors.to_json(vec)
        timings["vectors"] = time.perf_counter() - t4
    if casadi:
        t3 = time.perf_counter()
        say("emitting CasADi")
        files.update(emit_casadi.render(model, functions))
        timings["emit_casadi"] = time.perf_counter() - t3
    timings["total"] = time.perf_counter() - t0
    return Generated(model, exp, functions, stages, files, timings)
