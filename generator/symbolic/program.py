"""Straight-line programs of sympy expressions: the typed result of expansion.

A :class:`Program` is a list of assignments ``symbol = expression`` in
dependency order, built node by node so that the size grows linearly with the
chain.  A :class:`Function` names some input arrays and output arrays of a
program; :meth:`Program.slice` keeps only the assignments a function needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
import sympy as sp


@dataclass(frozen=True)
class Array:
    """A named flat array of a generated function: C ``double name[n]``."""

    name: str
    symbols: tuple[sp.Expr, ...]
    doc: str = ""

    @property
    def size(self) -> int:
        return len(self.symbols)


@dataclass
class Function:
    """One generated function: inputs, outputs and the assignments computing them."""

    name: str
    inputs: tuple[Array, ...]
    outputs: tuple[Array, ...]
    assignments: list[tuple[sp.Symbol, sp.Expr]]
    doc: str = ""

    def free_symbols(self) -> set[sp.Symbol]:
        """Symbols used but neither assigned nor an input: must be empty to emit."""
        known = {s for a in self.inputs for s in a.symbols if isinstance(s, sp.Symbol)}
        used: set[sp.Symbol] = set()
        for lhs, rhs in self.assignments:
            used |= rhs.free_symbols
            known.add(lhs)
        for a in self.outputs:
            for e in a.symbols:
                used |= sp.sympify(e).free_symbols
        return used - known


@dataclass
class Program:
    """Assignments built while expanding the chain; ``let`` names one node."""

    assignments: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)
    _count: dict[str, int] = field(default_factory=dict)

    def let(self, expr, hint: str = "x"):
        """A symbol bound to ``expr``; atoms and negated atoms are returned as they are."""
        expr = sp.sympify(expr)
        if _trivial(expr):
            return expr
        n = self._count.get(hint, 0)
        self._count[hint] = n + 1
        s = sp.Symbol(f"{hint}_{n}")
        self.assignments.append((s, expr))
        return s

    def let_array(self, a: np.ndarray, hint: str, mask: Iterable[tuple[int, ...]] | None = None) -> np.ndarray:
        """``let`` every entry (or the entries at ``mask``), keeping the rest as they are."""
        out = a.copy()
        idx = list(np.ndindex(a.shape)) if mask is None else list(mask)
        for ix in idx:
            out[ix] = self.let(a[ix], hint)
        return out

    def slice(self, name: str, inputs: Sequence[Array], outputs: Sequence[Array], doc: str = "") -> Function:
        """The function computing ``outputs``: only the assignments they depend on."""
        return Function(name, tuple(inputs), tuple(outputs), needed_assignments(self.assignments, outputs), doc)


def needed_assignments(assignments, outputs: Sequence[Array]) -> list:
    """The assignments that ``outputs`` depend on, in their original order."""
    needed: set[sp.Symbol] = set()
    for a in outputs:
        for e in a.symbols:
            needed |= sp.sympify(e).free_symbols
    keep = []
    for lhs, rhs in reversed(assignments):
        if lhs in needed:
            keep.append((lhs, rhs))
            needed |= rhs.free_symbols
    keep.reverse()
    return keep


def depth_first(assignments, outputs: Sequence[Array]) -> list:
    """The assignments ``outputs`` need, each placed just before its first use:
    a post-order walk from the outputs, operands in program order.

    Same values, shorter live ranges: a compiler given straight-line code keeps
    fewer temporaries alive at once (fewer register spills) than in expansion
    order, where each node's values wait for the whole pass.
    """
    pos = {lhs: k for k, (lhs, _) in enumerate(assignments)}
    deps = [sorted((pos[s] for s in rhs.free_symbols if s in pos)) for _, rhs in assignments]
    done, out = set(), []
    for a in outputs:
        for e in a.symbols:
            roots = sorted(pos[s] for s in sp.sympify(e).free_symbols if s in pos)
            for r in roots:
                stack = [(r, 0)]
                while stack:
                    k, i = stack.pop()
                    if k in done:
                        continue
                    if i < len(deps[k]):
                        stack.append((k, i + 1))
                        d = deps[k][i]
                        if d not in done:
                            stack.append((d, 0))
                    else:
                        done.add(k)
                        out.append(assignments[k])
    return out


def union(functions: Sequence[Function]) -> Function:
    """One function with the outputs of all (assignments merged in program order)."""
    seen: set = set()
    order: list = []
    for f in functions:
        for lhs, rhs in f.assignments:
            if lhs not in seen:
                seen.add(lhs)
                order.append((lhs, rhs))
    inputs, names = [], set()
    for f in functions:
        for a in f.inputs:
            if a.name not in names:
                names.add(a.name)
                inputs.append(a)
    outputs = tuple(a for f in functions for a in f.outputs)
    return Function("all", tuple(inputs), outputs, _program_order(order), "")


def _program_order(assigns):
    """Stable topological order (the merged lists are each in dependency order)."""
    pos = {lhs: k for k, (lhs, _) in enumerate(assigns)}
    done, out = set(), []

    def visit(k):
        stack = [k]
        while stack:
            j = stack[-1]
            if j in done:
                stack.pop()
                continue
            deps = [pos[s] for s in assigns[j][1].free_symbols if s in pos and pos[s] not in done]
            if deps:
                stack.extend(sorted(deps, reverse=True))
            else:
                done.add(j)
                out.append(assigns[j])
                stack.pop()

    for k in range(len(assigns)):
        visit(k)
    return out


def _trivial(e: sp.Expr) -> bool:
    if e.is_Atom:
        return True
    if e.is_Mul and len(e.args) == 2 and e.args[0] == -1 and e.args[1].is_Atom:
        return True
    return False


def input_array(name: str, n: int, doc: str = "") -> Array:
    return Array(name, tuple(sp.Symbol(f"{name}[{k}]") for k in range(n)), doc)
