"""The whole pipeline: model -> expand -> simplify -> emit, with timings."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from .emit import c as emit_c
from .expand import Expansion, expand
from .model import Model
from .program import Function
from .simplify import OpCount, simplify_all

FUNCTIONS = ("trunk_acc", "trunk_system", "composite", "momentum", "com", "body_poses")


@dataclass
class Generated:
    """What ``spacegen generate`` produces for one model."""

    model: Model
    expansion: Expansion
    functions: dict[str, Function]
    """The simplified functions, by name (as emitted)."""
    stages: dict[str, list[tuple[str, OpCount]]]
    """Operation count after each simplification stage, per function."""
    files: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def ops(self) -> dict[str, OpCount]:
        return {k: v[-1][1] for k, v in self.stages.items()}


def generate(model: Model, progress: Callable[[str], None] | None = None) -> Generated:
    """Expand, simplify and emit every function of ``model`` (C target)."""
    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    say("expanding the chain")
    exp = expand(model)
    timings["expand"] = time.perf_counter() - t0
    functions, stages = {}, {}
    t1 = time.perf_counter()
    say("simplifying (identities, common subexpressions)")
    for name, s in simplify_all({n: exp.functions[n] for n in FUNCTIONS}).items():
        functions[name] = s.function
        stages[name] = s.stages
    timings["simplify"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    say("emitting C")
    files = emit_c.render(model, functions)
    timings["emit"] = time.perf_counter() - t2
    timings["total"] = time.perf_counter() - t0
    return Generated(model, exp, functions, stages, files, timings)
