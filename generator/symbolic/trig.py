"""The trig-hoisting pass: every sin and cos of a function taken out of its assignments.

The C target computes them first, with one ``SPACEGEN_SINCOS(n, x, s, c)`` over an array
of arguments (libm, glibc's vector libmvec, or the user's own sincos), and the algebra
reads ``sg_s[k]`` and ``sg_c[k]``: branch-free straight-line code after it, which is what
the batch kernels' SIMD lanes want.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import symengine as se

from generator.errors import SpacegenError
from generator.symbolic.program import Array

TRIG_ARGS, TRIG_SIN, TRIG_COS = "sg_x", "sg_s", "sg_c"


@dataclass
class HoistedTrig:
    """A function's assignments with every sin and cos taken out into one block."""

    args: tuple[se.Basic, ...]
    """The distinct arguments of sin and cos, in order of first use."""
    pre: list[tuple[se.Symbol, se.Basic]]
    """The assignments the arguments read (``q[0] + q[1]`` of two joints about one axis)."""
    assignments: list[tuple[se.Symbol, se.Basic]]
    """The others, with ``sin(args[k])`` read from ``sg_s[k]`` and ``cos(args[k])`` from ``sg_c[k]``."""
    outputs: tuple[Array, ...]

    def pre_read_by_body(self) -> set[str]:
        """Names of the ``pre`` assignments that the other assignments or the outputs read."""
        if not self.pre:
            return set()
        used = set()
        for _, rhs in self.assignments:
            used |= rhs.free_symbols
        for a in self.outputs:
            for e in a.symbols:
                used |= se.sympify(e).free_symbols
        names = set()
        for lhs, rhs in reversed(self.pre):
            if lhs in used:
                names.add(lhs.name)
                used |= rhs.free_symbols
        return names


def hoist_trig(assignments, outputs, key: Callable[[se.Basic], str] = str, memo: dict | None = None) -> HoistedTrig:
    """The trig-hoisting pass: sin and cos of every argument computed first, in one
    ``SPACEGEN_SINCOS`` call over an array (vectorisable, or the user's own sincos),
    and the algebra reading their values from arrays.  The arguments are numbered in
    order of first use, those of one expression in the order of ``key`` (the printer's
    text, so that the order does not depend on symengine's hashing).  ``memo`` keeps each
    expression's sin and cos for the next call (functions that share assignments)."""
    memo = {} if memo is None else memo
    args: dict[se.Basic, int] = {}
    exprs = [rhs for _, rhs in assignments] + [se.sympify(e) for a in outputs for e in a.symbols]
    trig_of = {}
    for e in exprs:
        found = memo.get(e)
        if found is None:
            found = memo[e] = e.atoms(se.sin, se.cos)
        if found:
            trig_of[e] = found
        for f in sorted(found, key=key):
            args.setdefault(f.args[0], len(args))
    if not args:
        return HoistedTrig((), [], list(assignments), tuple(outputs))
    reps = {}
    for x, k in args.items():
        reps[se.sin(x)] = se.Symbol(f"{TRIG_SIN}[{k}]")
        reps[se.cos(x)] = se.Symbol(f"{TRIG_COS}[{k}]")
    need = set().union(*(x.free_symbols for x in args))
    pre_lhs = set()
    for lhs, rhs in reversed(assignments):
        if lhs in need:
            pre_lhs.add(lhs)
            need |= rhs.free_symbols
    pre = [(lhs, rhs) for lhs, rhs in assignments if lhs in pre_lhs]
    if any(rhs.atoms(se.sin, se.cos) for _, rhs in pre):
        raise SpacegenError("a sin or cos argument depends on another sin or cos: not supported by the C target")
    def replaced(e):   # with only the expression's own sin and cos: xreplace converts the whole map each call
        found = trig_of.get(e)
        return e.xreplace({f: reps[f] for f in found}) if found else e

    rest = [(lhs, replaced(rhs)) for lhs, rhs in assignments if lhs not in pre_lhs]
    outs = tuple(Array(a.name, tuple(replaced(se.sympify(e)) for e in a.symbols), a.doc) for a in outputs)
    return HoistedTrig(tuple(args), pre, rest, outs)
