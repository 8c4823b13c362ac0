"""Python callables from a :class:`~generator.program.Function`, through sympy's
Python printer (what ``sympy.lambdify`` uses), for the three-way agreement tests.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from generator.symbolic.program import Function


class _Printer(PythonCodePrinter):
    def _print_Symbol(self, expr):
        return expr.name


def lambdify_function(fn: Function):
    """``f(*inputs) -> tuple of output arrays``, inputs as 1-D float sequences."""
    pr = _Printer({"fully_qualified_modules": True, "standard": "python3"})
    lines = [f"def {fn.name}({', '.join(a.name for a in fn.inputs)}):"]
    for lhs, rhs in fn.assignments:
        lines.append(f"    {lhs.name} = {pr.doprint(rhs)}")
    outs = []
    for a in fn.outputs:
        outs.append("[" + ", ".join(pr.doprint(sp.sympify(e)) for e in a.symbols) + "]")
    lines.append(f"    return ({', '.join(outs)},)")
    ns = {"math": math}
    exec("\n".join(lines), ns)
    raw = ns[fn.name]

    def call(*args):
        return tuple(np.array(o, dtype=float) for o in raw(*[list(map(float, np.ravel(a))) for a in args]))

    return call
