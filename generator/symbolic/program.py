"""Straight-line programs of symengine expressions: the typed result of expansion.

A :class:`Program` is a list of assignments ``symbol = expression`` in
dependency order, built node by node so that the size grows linearly with the
chain.  A :class:`Function` names some input arrays and output arrays of a
program; :meth:`Program.slice` keeps only the assignments a function needs.

Expressions are symengine's (its arithmetic is C++: expansion, simplification
and common subexpressions run on them end to end); symbols carry no
assumptions.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
import symengine as se


@dataclass(frozen=True)
class Array:
    """A named flat array of a generated function: C ``double name[n]``."""

    name: str
    symbols: tuple[se.Basic, ...]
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
    assignments: list[tuple[se.Symbol, se.Basic]]
    doc: str = ""
    memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """What has been derived from the function, kept for the next caller (its
    operation count, statement order...); a changed function is a new one."""

    def used_symbols(self) -> frozenset:
        """Every symbol the assignments and the outputs read."""
        if "used" not in self.memo:
            used: set[se.Symbol] = set()
            for _, rhs in self.assignments:
                used |= rhs.free_symbols
            for a in self.outputs:
                for e in a.symbols:
                    used |= se.sympify(e).free_symbols
            self.memo["used"] = frozenset(used)
        return self.memo["used"]

    def free_symbols(self) -> set[se.Symbol]:
        """Symbols used but neither assigned nor an input: must be empty to emit."""
        known = {s for a in self.inputs for s in a.symbols if isinstance(s, se.Symbol)}
        known.update(lhs for lhs, _ in self.assignments)
        return set(self.used_symbols() - known)


@dataclass
class Program:
    """Assignments built while expanding the chain; ``let`` names one node."""

    assignments: list[tuple[se.Symbol, se.Basic]] = field(default_factory=list)
    _count: dict[str, int] = field(default_factory=dict)
    _canonical: dict = field(default_factory=dict, repr=False)

    def let(self, expr, hint: str = "x"):
        """A symbol bound to ``expr``; atoms and negated atoms are returned as they are."""
        expr = canonical(se.sympify(expr), self._canonical)
        if is_copy(expr):
            return expr
        n = self._count.get(hint, 0)
        self._count[hint] = n + 1
        s = se.Symbol(f"{hint}_{n}")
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
    needed: set[se.Symbol] = set()
    for a in outputs:
        for e in a.symbols:
            needed |= se.sympify(e).free_symbols
    keep = []
    for lhs, rhs in reversed(assignments):
        if lhs in needed:
            keep.append((lhs, rhs))
            needed |= rhs.free_symbols
    keep.reverse()
    return keep


def operands(assignments) -> dict:
    """``{symbol: its operands that are assigned too, in program order}`` of a program."""
    pos = {lhs: k for k, (lhs, _) in enumerate(assignments)}
    return {lhs: tuple(assignments[k][0] for k in sorted(pos[s] for s in rhs.free_symbols if s in pos))
            for lhs, rhs in assignments}


def needed_many(assignments, groups: Sequence[Sequence[Array]], masks: bool = False, ops: dict | None = None) -> list:
    """:func:`needed_assignments` for several groups of outputs of one program, each
    assignment's operands found once (``masks``: a bytearray per group, 1 where an
    assignment is needed, instead of the lists; ``ops``: :func:`operands`, if known)."""
    pos = {lhs: k for k, (lhs, _) in enumerate(assignments)}
    if ops is None:
        deps = [[pos[s] for s in rhs.free_symbols if s in pos] for _, rhs in assignments]
    else:
        deps = [[pos[s] for s in ops[lhs]] for lhs, _ in assignments]
    out = []
    for outputs in groups:
        keep = bytearray(len(assignments))
        stack = [pos[s] for a in outputs for e in a.symbols for s in se.sympify(e).free_symbols if s in pos]
        while stack:
            k = stack.pop()
            if not keep[k]:
                keep[k] = 1
                stack.extend(d for d in deps[k] if not keep[d])
        out.append(keep if masks else [a for a, k in zip(assignments, keep) if k])
    return out


def depth_first(assignments, outputs: Sequence[Array], ops: dict | None = None) -> list:
    """The assignments ``outputs`` need, each placed just before its first use:
    a post-order walk from the outputs, operands in program order (``ops``:
    :func:`operands` of these assignments or of a program they are a slice of).

    Same values, shorter live ranges: a compiler given straight-line code keeps
    fewer temporaries alive at once (fewer register spills) than in expansion
    order, where each node's values wait for the whole pass.
    """
    pos = {lhs: k for k, (lhs, _) in enumerate(assignments)}
    if ops is None:
        deps = [sorted(pos[s] for s in rhs.free_symbols if s in pos) for _, rhs in assignments]
    else:
        deps = [[pos[s] for s in ops[lhs]] for lhs, _ in assignments]
    done = bytearray(len(assignments))
    out = []
    for a in outputs:
        for e in a.symbols:
            for r in sorted(pos[s] for s in se.sympify(e).free_symbols if s in pos):
                stack = [(r, 0)]
                while stack:
                    k, i = stack.pop()
                    if done[k]:
                        continue
                    dk = deps[k]
                    if i < len(dk):
                        stack.append((k, i + 1))
                        if not done[dk[i]]:
                            stack.append((dk[i], 0))
                    else:
                        done[k] = 1
                        out.append(assignments[k])
    return out


def fewest_live(assignments, outputs: Sequence[Array], ops: dict | None = None,
                early_stores: bool = True) -> list:
    """The assignments ``outputs`` need, in an order that keeps few values alive at once:
    a list schedule over :func:`depth_first`'s order, which writes next, of the
    assignments whose operands are all written, the one that ends the most live ranges
    (operands read for the last time), then the one whose operands have the fewest reads
    left, then the first in depth-first order.  Assignments without assigned operands
    (a sin, an input's product) wait until nothing ends a range.  ``early_stores``: each
    output value is stored as soon as what it reads is written (:func:`store_points`),
    which ends its operands' ranges there; otherwise the outputs are stored at the end.

    Depth-first order keeps each value close to its first use but not to its last: the
    gymnast's trunk_acc has 302 values alive at its peak in it, 192 in this one, and gcc
    spills accordingly less (its register allocator follows the order written, x86-64
    has 16 vector registers).  Same values, read in the same expressions.  A greedy
    order is not always better: where depth-first order has fewer values alive at the
    peak, or as many and fewer on average (:func:`live_values`), that one is returned.
    """
    base = depth_first(assignments, outputs, ops)
    n = len(base)
    pos = {lhs: k for k, (lhs, _) in enumerate(base)}
    if ops is None:
        deps = [sorted({pos[s] for s in rhs.free_symbols if s in pos}) for _, rhs in base]
    else:
        deps = [[pos[s] for s in ops[lhs]] for lhs, _ in base]
    users: list[list[int]] = [[] for _ in range(n)]
    for k, dk in enumerate(deps):
        for d in dk:
            users[d].append(k)
    left = [len(u) for u in users]
    stores = [st for st in (sorted({pos[s] for s in se.sympify(e).free_symbols if s in pos})
                            for a in outputs for e in a.symbols) if st]
    for st in stores:
        for d in st:
            left[d] += 1
    if not early_stores:   # read after the last assignment: a store never ends a range here
        stores = []
    stores_of: list[list[int]] = [[] for _ in range(n)]
    for m, st in enumerate(stores):
        for d in st:
            stores_of[d].append(m)
    store_pending = [len(st) for st in stores]
    pending = [len(dk) for dk in deps]

    def key(k):
        ends = sum(1 for d in deps[k] if left[d] == 1)
        return (1 - ends, min((left[d] for d in deps[k]), default=n + 1), k)

    current = {}
    heap = []
    for k in range(n):
        if not pending[k]:
            current[k] = key(k)
            heap.append(current[k])
    heapq.heapify(heap)
    out = []
    while heap:
        entry = heapq.heappop(heap)
        k = entry[2]
        if current.get(k) != entry:
            continue
        del current[k]
        out.append(base[k])
        read = list(deps[k])
        for m in stores_of[k]:
            store_pending[m] -= 1
            if not store_pending[m]:
                read.extend(stores[m])
        touched = set()
        for d in read:
            left[d] -= 1
            touched.update(u for u in users[d] if u in current)
        for u in touched:
            current[u] = key(u)
            heapq.heappush(heap, current[u])
        for u in users[k]:
            pending[u] -= 1
            if not pending[u]:
                current[u] = key(u)
                heapq.heappush(heap, current[u])
    better = live_values(out, outputs, early_stores) <= live_values(base, outputs, early_stores)
    return out if better else base


def store_points(assignments, outputs: Sequence[Array]) -> list[list[int]]:
    """Where each output value can be stored in straight-line code written in this order:
    ``[array][component]`` the index of the last assignment it reads (-1: none, it can
    be stored before them all)."""
    pos = {lhs: k for k, (lhs, _) in enumerate(assignments)}
    return [[max((pos[s] for s in se.sympify(e).free_symbols if s in pos), default=-1) for e in a.symbols]
            for a in outputs]


def live_values(assignments, outputs: Sequence[Array], early_stores: bool = True) -> tuple[int, int]:
    """The most values alive at once when ``assignments`` are written in this order, and
    the sum over the assignments of the values alive after each: a value is alive from
    its assignment to its last read, an output's value being read where it is stored
    (``early_stores``: :func:`store_points`; otherwise after the last assignment)."""
    pos = {lhs: k for k, (lhs, _) in enumerate(assignments)}
    last = [-1] * len(assignments)
    for k, (_, rhs) in enumerate(assignments):
        for s in rhs.free_symbols:
            if s in pos:
                last[pos[s]] = max(last[pos[s]], k)
    for a, points in zip(outputs, store_points(assignments, outputs)):
        for e, at in zip(a.symbols, points):
            at = at if early_stores else len(assignments) - 1
            for s in se.sympify(e).free_symbols:
                if s in pos:
                    last[pos[s]] = max(last[pos[s]], at)
    ends = [0] * (len(assignments) + 1)
    for k, at in enumerate(last):
        if at >= k:
            ends[at] += 1
    alive = peak = area = 0
    for k in range(len(assignments)):
        alive += 1 if last[k] >= k else 0
        peak = max(peak, alive)
        alive -= ends[k]
        area += alive
    return peak, area


def emission_order(fn: Function, schedule: str = "depth-first", prefix: str = "t", early_stores: bool = True):
    """The assignments of ``fn`` in the order they are written (``depth-first``: see
    :func:`depth_first`; ``fewest-live``: see :func:`fewest_live`, with ``early_stores``;
    ``program``: as they are), and the names they are written with: ``{symbol name:
    prefix + k}``, numbered in that order."""
    key = ("order", schedule, prefix, early_stores if schedule == "fewest-live" else None)
    if key not in fn.memo:
        if schedule == "depth-first":
            assigns = depth_first(fn.assignments, fn.outputs, fn.memo.get("operands"))
        elif schedule == "fewest-live":
            assigns = fewest_live(fn.assignments, fn.outputs, fn.memo.get("operands"), early_stores)
        else:
            assigns = list(fn.assignments)
        fn.memo[key] = assigns, {lhs.name: f"{prefix}{k}" for k, (lhs, _) in enumerate(assigns)}
    return fn.memo[key]


def union(functions: Sequence[Function]) -> Function:
    """One function with the outputs of all: the assignments of the first, then those of
    each next one that are new (each is after its operands, as in its function)."""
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
    return Function("all", tuple(inputs), outputs, order, "")


def program_order(assigns):
    """Stable topological order: each assignment after those it reads, otherwise in
    the order given."""
    pos = {lhs: k for k, (lhs, _) in enumerate(assigns)}
    deps = [sorted({pos[s] for s in rhs.free_symbols if s in pos}, reverse=True) for _, rhs in assigns]
    done = bytearray(len(assigns))
    out = []
    for k in range(len(assigns)):
        stack = [k]
        while stack:
            j = stack[-1]
            if done[j]:
                stack.pop()
                continue
            pending = [d for d in deps[j] if not done[d]]
            if pending:
                stack.extend(pending)
            else:
                done[j] = 1
                out.append(assigns[j])
                stack.pop()
    return out


def canonical(e: se.Basic, memo: dict | None = None) -> se.Basic:
    """Numbers multiplied into the sums they scale, ``c*(x + y) -> c*x + c*y``, so that
    the terms of a sum meet their like terms (symengine keeps ``c*(x + y)`` whole),
    and integral floats as integers (no ``1.0*x``).  ``memo`` keeps the
    subexpressions done, for the next call."""
    memo = {} if memo is None else memo
    return _canonical(e, memo)[0]


def _canonical(e: se.Basic, memo: dict) -> tuple[se.Basic, bool]:
    """(the result, whether it differs from ``e``)."""
    if e.is_Atom:
        if isinstance(e, se.RealDouble) and float(e).is_integer():
            return se.Integer(int(float(e))), True
        return e, False
    r = memo.get(e)
    if r is not None:
        return r
    if e.is_Add:
        terms, changed = [], False
        for t in e.args:
            t, c = _canonical(t, memo)
            changed |= c
            if c and t.is_Add:
                terms.extend(t.args)
            else:
                terms.append(t)
        r = (se.Add(*terms), True) if changed else (e, False)
    elif e.is_Mul:
        args, changed = [], False
        for a in e.args:
            a, c = _canonical(a, memo)
            changed |= c
            args.append(a)
        if len(args) == 2 and args[0].is_Number and args[1].is_Add:
            c = args[0]
            r = se.Add(*(c * t for t in args[1].args)), True
        else:
            r = (se.Mul(*args), True) if changed else (e, False)
    else:
        args, changed = [], False
        for a in e.args:
            a, c = _canonical(a, memo)
            changed |= c
            args.append(a)
        r = (e.func(*args), True) if changed else (e, False)
    memo[e] = r
    return r


def is_copy(e: se.Basic) -> bool:
    """A symbol, a number or a negated symbol: nothing to compute."""
    if e.is_Atom:
        return True
    if e.is_Mul:
        a = e.args
        return len(a) == 2 and a[0].is_Number and float(a[0]) == -1.0 and a[1].is_Atom
    return False


def input_array(name: str, n: int, doc: str = "") -> Array:
    return Array(name, tuple(se.Symbol(f"{name}[{k}]") for k in range(n)), doc)
