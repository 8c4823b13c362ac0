"""Python callables from a :class:`~generator.symbolic.program.Function` (Python floats and the
``math`` module), for the three-way agreement tests.
"""

from __future__ import annotations

import math

import numpy as np

from generator.emit import printer
from generator.emit.base import require_inputs_only
from generator.symbolic.program import Function

#: The printer's text as Python arithmetic on floats with the ``math`` module.
NAMES = printer.function_names("math.", fabs="abs")


def lambdify_function(fn: Function):
    """``f(*inputs) -> tuple of output arrays``, inputs as 1-D float sequences."""
    require_inputs_only(fn)
    pr = printer.Printer()
    names = {lhs.name: f"v{k}" for k, (lhs, _) in enumerate(fn.assignments)}
    rename = printer.renamer({**NAMES, **names})
    lines = [f"def {fn.name}({', '.join(a.name for a in fn.inputs)}):"]
    for lhs, rhs in fn.assignments:
        lines.append(f"    {names[lhs.name]} = {rename(pr(rhs))}")
    outs = ["[" + ", ".join(rename(pr(e)) for e in a.symbols) + "]" for a in fn.outputs]
    lines.append(f"    return ({', '.join(outs)},)")
    ns = {"math": math}
    exec("\n".join(lines), ns)
    raw = ns[fn.name]

    def call(*args):
        return tuple(np.array(o, dtype=float) for o in raw(*[list(map(float, np.ravel(a))) for a in args]))

    return call
