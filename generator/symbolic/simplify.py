"""Simplification of expanded functions, and operation counts.

Stages, each measured by its effect on :func:`count_ops`:

1. ``trig``: sin(q)^2 + cos(q)^2 = 1 wherever both squares meet with one
   coefficient in a sum;
2. ``factor``: greedy factoring of sums (shared coefficients and symbols);
3. ``cse``: common-subexpression elimination over the whole function (symengine's);
4. ``propagate``: temporaries that are a copy or a negation of a symbol or a number,
   or that repeat an earlier one's expression, are substituted away; symengine
   rebuilds each expression they occur in, which merges like terms and cancels
   ``a - a``; then the factoring once more, like terms that it left apart merged
   (``merge_like_terms``), and integral floats made integers (``clean``; the
   expansion binds every node so already).

Everything runs on symengine expressions (C++ arithmetic, no assumptions).
The structural identities (zero patterns, skew from X - X^T, block W^2,
subtree folding, merging of fixed bodies, the solve through the centre of
mass, division-free inverses) are applied while expanding, in
:mod:`generator.symbolic.expand`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import symengine as se

from generator.symbolic.program import Function, canonical, is_copy, needed_many, operands, program_order, union

_TRIG = (se.sin, se.cos, se.tan, se.asin, se.acos, se.atan, se.atan2)
_ONE, _MONE, _HALF, _MHALF = se.Integer(1), se.Integer(-1), se.Rational(1, 2), se.Rational(-1, 2)


@dataclass(frozen=True)
class OpCount:
    """Floating-point operations of a function, as the printers write them."""

    add: int = 0
    mul: int = 0
    div: int = 0
    sqrt: int = 0
    trig: int = 0

    @property
    def flops(self) -> int:
        """Additions, multiplications, divisions and square roots (trig calls apart)."""
        return self.add + self.mul + self.div + self.sqrt

    def __add__(self, o: "OpCount") -> "OpCount":
        return OpCount(self.add + o.add, self.mul + o.mul, self.div + o.div,
                       self.sqrt + o.sqrt, self.trig + o.trig)

    def as_dict(self) -> dict[str, int]:
        return {"add": self.add, "mul": self.mul, "div": self.div, "sqrt": self.sqrt,
                "trig": self.trig, "flops": self.flops}

    def __str__(self) -> str:
        return (f"{self.flops} flops (+ {self.add}, * {self.mul}, / {self.div}, "
                f"sqrt {self.sqrt}), trig {self.trig}")


def _ops(e: se.Basic, acc: list[int]) -> None:
    """Count as :mod:`generator.emit.printer` prints: a Mul is ``c*n1*n2/(d1*d2)``
    (a coefficient of 1 is not written, one of -1 is a sign), an integer power is
    repeated products."""
    if e.is_Atom:
        return
    if e.is_Add:
        args = e.args
        acc[0] += len(args) - 1
        for a in args:
            if not a.is_Atom:
                _ops(a, acc)
    elif e.is_Mul:
        num = den = 0
        for a in e.args:
            if a.is_Atom:
                if not (a.is_Number and abs(float(a)) == 1.0):
                    num += 1
            elif a.is_Pow and a.args[1].is_Number and a.args[1].is_negative:
                den += 1
                b, x = a.args
                _power(b, -x, acc)
            else:
                num += 1
                _ops(a, acc)
        acc[1] += max(num - 1, 0)
        if den:
            acc[2] += 1
            acc[1] += den - 1
    elif e.is_Pow:
        b, x = e.args
        _power(b, x, acc)
    else:
        if isinstance(e, _TRIG):
            acc[4] += 1
        for a in e.args:
            _ops(a, acc)


def _power(b: se.Basic, x: se.Basic, acc: list[int]) -> None:
    """``b^x``: an integer power is written as the product of ``|x|`` copies of ``b``."""
    if x.is_Integer:
        k = int(x)
        if k < 0:
            acc[2] += 1
            k = -k
        acc[1] += k - 1
        for _ in range(k - 1):
            _ops(b, acc)
    elif x == _HALF:
        acc[3] += 1
    elif x == _MHALF:
        acc[2] += 1
        acc[3] += 1
    else:
        acc[4] += 1
    _ops(b, acc)


def count_expr(e) -> OpCount:
    acc = [0, 0, 0, 0, 0]
    _ops(se.sympify(e), acc)
    return OpCount(*acc)


def count_ops(fn: Function) -> OpCount:
    """Operations of all assignments and outputs of ``fn`` (kept in ``fn.memo``)."""
    if "ops" not in fn.memo:
        acc = [0, 0, 0, 0, 0]
        for _, rhs in fn.assignments:
            _ops(rhs, acc)
        for a in fn.outputs:
            for e in a.symbols:
                _ops(se.sympify(e), acc)
        fn.memo["ops"] = OpCount(*acc)
    return fn.memo["ops"]


class _Counts:
    """The operation counts of the assignments of one program as it goes through the
    stages: an assignment is counted again only when its expression changed."""

    def __init__(self):
        self.by_lhs: dict = {}

    def of(self, assignments) -> np.ndarray:
        """One row of counts per assignment."""
        rows = np.zeros((len(assignments), 5), dtype=np.int64)
        by_lhs = self.by_lhs
        for k, (lhs, rhs) in enumerate(assignments):
            old = by_lhs.get(lhs)
            if old is None or old[0] is not rhs:
                acc = [0, 0, 0, 0, 0]
                _ops(rhs, acc)
                old = by_lhs[lhs] = (rhs, acc)
            rows[k] = old[1]
        return rows

    @staticmethod
    def total(rows: np.ndarray, keep, outputs) -> OpCount:
        acc = [int(x) for x in rows[np.frombuffer(keep, dtype=bool)].sum(axis=0)] if len(rows) else [0] * 5
        for a in outputs:
            for e in a.symbols:
                _ops(se.sympify(e), acc)
        return OpCount(*acc)


def _map(fn: Function, f) -> Function:
    """``f`` applied to every right-hand side and output, each distinct one once."""
    memo: dict = {}

    def g(e):
        e = se.sympify(e)
        r = memo.get(e)
        if r is None:
            r = memo[e] = f(e)
        return r

    assigns = [(lhs, g(rhs)) for lhs, rhs in fn.assignments]
    outs = tuple(replace(a, symbols=tuple(g(e) for e in a.symbols)) for a in fn.outputs)
    return replace(fn, assignments=assigns, outputs=outs)


def clean(fn: Function) -> Function:
    """Integral floats (``2.0`` from products of constants) as integers."""
    def f(e):
        if e.is_Atom:
            return se.Integer(int(float(e))) if isinstance(e, se.RealDouble) and float(e).is_integer() else e
        reps = {x: se.Integer(int(float(x))) for x in e.atoms(se.RealDouble) if float(x).is_integer()}
        return e.xreplace(reps) if reps else e
    return _map(fn, f)


def pythagoras(e: se.Basic, pairs: dict[se.Symbol, se.Symbol]) -> se.Basic:
    """Replace ``k s^2 + k c^2`` by ``k`` in every sum, for the (s, c) pairs given."""
    squares = {x ** 2 for sc in pairs.items() for x in sc}
    return _pythagoras(e, pairs, squares)


def _pythagoras(e, pairs, squares):
    if e.is_Atom or not (e.atoms(se.Pow) & squares):
        return e
    e = e.func(*(_pythagoras(a, pairs, squares) for a in e.args))
    if not e.is_Add:
        return e
    terms = list(e.args)
    by_base: dict = {}
    for k, t in enumerate(terms):
        for f in t.args if t.is_Mul else (t,):
            if f in squares:
                by_base.setdefault(f.args[0], {}).setdefault(t / f, k)
    drop, keep = set(), []
    for s, c in pairs.items():
        if s in by_base and c in by_base:
            with_c = by_base[c]
            for coeff, k in by_base[s].items():
                j = with_c.get(coeff)
                if j is not None and not coeff.has(s) and not coeff.has(c) and not drop & {k, j}:
                    drop |= {k, j}
                    keep.append(coeff)
    if not drop:
        return e
    return se.Add(*[t for k, t in enumerate(terms) if k not in drop], *keep)


def trig_identities(fn: Function) -> Function:
    """Apply sin^2 + cos^2 = 1 to the sin/cos symbols bound in ``fn``."""
    sin_of, cos_of = {}, {}
    for lhs, rhs in fn.assignments:
        if isinstance(rhs, se.sin):
            sin_of[rhs.args[0]] = lhs
        elif isinstance(rhs, se.cos):
            cos_of[rhs.args[0]] = lhs
    pairs = {sin_of[a]: cos_of[a] for a in sin_of if a in cos_of}
    if not pairs:
        return fn
    squares = {x ** 2 for sc in pairs.items() for x in sc}
    return _map(fn, lambda e: _pythagoras(e, pairs, squares))


def cse(fn: Function) -> Function:
    """Common-subexpression elimination over the whole function (symengine's: its
    temporaries are ``x0, x1, ...``), in dependency order."""
    exprs = [rhs for _, rhs in fn.assignments]
    outs = [se.sympify(e) for a in fn.outputs for e in a.symbols]
    reps, reduced = se.cse(exprs + outs)
    assigns = program_order(list(reps) + list(zip((lhs for lhs, _ in fn.assignments), reduced[:len(exprs)])))
    it = iter(reduced[len(exprs):])
    outputs = tuple(replace(a, symbols=tuple(next(it) for _ in a.symbols)) for a in fn.outputs)
    return replace(fn, assignments=assigns, outputs=outputs)


def substitute(e: se.Basic, reps: dict) -> se.Basic:
    """``e.xreplace(reps)`` for symbols, passing symengine only the entries ``e`` uses
    (it copies the whole dictionary on every call)."""
    if e.is_Atom:
        return reps.get(e, e)
    own = {s: reps[s] for s in e.free_symbols if s in reps}
    return e.xreplace(own) if own else e


def propagate_copies(fn: Function) -> Function:
    """Substitute away every temporary that is a copy or a negation of a symbol or a
    number, or that repeats an earlier one's expression.  The expressions that used
    one are rebuilt by symengine, which merges their like terms and cancels ``a - a``
    (which may make more copies: one pass in dependency order finds them all)."""
    subst: dict = {}
    seen: dict = {}
    assigns = []
    for lhs, rhs in fn.assignments:
        rhs = substitute(rhs, subst)
        if is_copy(rhs):
            subst[lhs] = rhs
        elif rhs in seen:
            subst[lhs] = seen[rhs]
        else:
            seen[rhs] = lhs
            assigns.append((lhs, rhs))
    outs = tuple(replace(a, symbols=tuple(substitute(se.sympify(e), subst) for e in a.symbols))
                 for a in fn.outputs)
    return replace(fn, assignments=assigns, outputs=outs)


def merge_like_terms(fn: Function) -> Function:
    """Like terms that factoring left apart, across a factored coefficient
    (``-a - (a + b)``), merged: such a sum is written out and factored again, when
    that costs no more operations."""
    memo: dict = {}
    return _map(fn, lambda e: _merge(e, memo)[0])


def _merge(e: se.Basic, memo: dict) -> tuple[se.Basic, bool]:
    """(the result, whether it differs from ``e``)."""
    return _bottom_up(e, memo, _merge_node)


def _merge_node(e: se.Basic, args: list, changed: bool) -> tuple[se.Basic, bool]:
    e2 = e.func(*args) if changed else e
    if e2.is_Add and _has_like_terms(e2):
        m = factor(canonical(e2))
        if count_expr(m).flops <= count_expr(e2).flops:
            return m, True
    return e2, changed


def _bottom_up(e: se.Basic, memo: dict, node) -> tuple[se.Basic, bool]:
    """``e`` rewritten from the leaves up, once per distinct subexpression (``memo``):
    ``node(e, args, changed)`` gives (the new node, whether it differs from ``e``) from the
    rewritten ``args`` of ``e`` and whether any of them changed."""
    if e.is_Atom:
        return e, False
    r = memo.get(e)
    if r is None:
        args, changed = [], False
        for a in e.args:
            a, c = _bottom_up(a, memo, node)
            changed |= c
            args.append(a)
        r = node(e, args, changed)
        memo[e] = r
    return r


def _has_like_terms(s: se.Basic) -> bool:
    seen = set()
    for t in _linear_terms(s):
        c, fs = _split(t)
        if fs in seen:
            return True
        seen.add(fs)
    return False


def _linear_terms(s: se.Basic):
    """The terms of a sum, those of a scaled sum in it (``c*(a + b)``) taken apart."""
    for t in s.args:
        if t.is_Mul and len(t.args) == 2 and t.args[0].is_Number and t.args[1].is_Add:
            yield from _linear_terms(t.args[1])
        else:
            yield t


def _split(t: se.Basic) -> tuple[se.Basic, tuple]:
    """(numeric coefficient, the other factors) of a term."""
    if t.is_Mul:
        a = t.args
        return (a[0], a[1:]) if a[0].is_Number else (_ONE, a)
    if t.is_Number:
        return t, ()
    return _ONE, (t,)


def _term(c: se.Basic, factors: tuple) -> se.Basic:
    return se.Mul(c, *factors) if factors else c


def _factor_add(terms: list) -> se.Basic | None:
    """The factored sum of ``terms``, or None when nothing is shared."""
    items = [_split(t) for t in terms]
    groups: dict = {}
    for c, fs in items:
        groups.setdefault(abs(c), []).append((c, fs))
    if len(groups) == len(items) and not _shared_symbol(items):
        return None
    out = []
    for c, group in groups.items():
        if len(group) > 1 and float(c) != 1.0:   # 1. a numeric coefficient shared by several terms
            out.append((c, (_cheaper([(_ONE if ci.is_positive else _MONE, fs) for ci, fs in group]),)))
        else:
            out.extend(group)
    return _factor_syms(out)


def _cheaper(items: list) -> se.Basic:
    """The factored sum of ``items``, with its scaled sums written out (:func:`_spread`)
    or as they are, whichever costs fewer operations."""
    spread = _spread(items)
    if spread is items:
        return _factor_syms(items)
    a, b = _factor_syms(items), _factor_syms(spread)
    return b if count_expr(b).flops <= count_expr(a).flops else a


def _spread(items: list) -> list:
    """Terms (coefficient, factors) with a scaled sum, ``c*(a + b)``, written out and like
    terms merged: what taking a factor out of several terms leaves may meet again."""
    if not any(len(fs) == 1 and fs[0].is_Add for _, fs in items):
        return items
    out: dict = {}
    for c, fs in items:
        parts = [_split(t) for t in fs[0].args] if len(fs) == 1 and fs[0].is_Add else [(_ONE, fs)]
        for c2, fs2 in parts:
            out[fs2] = out.get(fs2, 0) + c * c2
    return [(c, fs) for fs, c in out.items() if not c.is_zero]


def _shared_symbol(items) -> bool:
    seen = set()
    for _, fs in items:
        for f in fs:
            if f.is_Symbol:
                if f in seen:
                    return True
                seen.add(f)
    return False


def _factor_syms(items: list) -> se.Basic:
    """Greedy: factor out the symbol shared by most product terms (>= 2); terms as
    (coefficient, factors)."""
    if len(items) < 2:
        return _term(*items[0]) if items else se.Integer(0)
    cnt: dict = {}
    for _, fs in items:
        for f in fs:
            if f.is_Symbol:
                cnt[f] = cnt.get(f, 0) + 1
    best = max(cnt.values(), default=0)
    if best < 2:
        return se.Add(*[_term(c, fs) for c, fs in items])
    s = min((f for f, k in cnt.items() if k == best), key=lambda f: f.name)
    with_s, without = [], []
    for c, fs in items:
        if s in fs:
            i = fs.index(s)
            with_s.append((c, fs[:i] + fs[i + 1:]))
        else:
            without.append((c, fs))
    head = se.Mul(s, _cheaper(with_s))
    if not without:
        return head
    return se.Add(head, _factor_syms(without))


def factor(e: se.Basic, memo: dict | None = None) -> se.Basic:
    """Greedy factoring of every sum: shared numeric coefficients, then the symbol
    shared by most terms, recursively (``a*x + a*y -> a*(x + y)``).  symengine keeps
    a product with a sum as it is, so the saved multiplications reach the printers.
    ``memo`` keeps the subexpressions done, for the next call."""
    return _factor(e, {} if memo is None else memo)[0]


def _factor(e: se.Basic, memo: dict) -> tuple[se.Basic, bool]:
    """(the result, whether it differs from ``e``)."""
    return _bottom_up(e, memo, _factor_node)


def _factor_node(e: se.Basic, args: list, changed: bool) -> tuple[se.Basic, bool]:
    if e.is_Add:
        f = _factor_add(args)
        return (f, True) if f is not None else (se.Add(*args), True) if changed else (e, False)
    return (e.func(*args), True) if changed else (e, False)


def factor_sums(fn: Function) -> Function:
    memo: dict = {}
    return _map(fn, lambda e: factor(e, memo))


class StageCounts(Sequence):
    """``(label, OpCount)`` of one function after each stage, in order; the count of a
    stage is taken when it is first read (the program of every stage is kept)."""

    def __init__(self, table: "_StageTable", name: str):
        self._table, self._name = table, name

    def __len__(self) -> int:
        return len(self._table.labels)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[j] for j in range(len(self))[k]]
        k = range(len(self))[k]
        return self._table.labels[k], self._table.counts(k)[self._name]

    def __repr__(self) -> str:
        return repr(list(self))


class _StageTable:
    """The union program after each stage, sliced into the functions on demand."""

    def __init__(self, functions: dict[str, Function]):
        self.functions = functions
        self.labels: list[str] = []
        self.programs: list[Function] = []
        self._counts: dict[int, dict[str, OpCount]] = {}
        self._ops = _Counts()

    def add(self, label: str, u: Function) -> None:
        self.labels.append(label)
        self.programs.append(u)

    def parts(self, k: int) -> dict[str, Function]:
        """Each function as the slice of stage ``k``'s program its outputs need."""
        u = self.programs[k]
        groups, j = [], 0
        for f in self.functions.values():
            groups.append(u.outputs[j:j + len(f.outputs)])
            j += len(f.outputs)
        rows = self._ops.of(u.assignments)
        ops = operands(u.assignments)
        out = {}
        for (n, f), outs, keep in zip(self.functions.items(), groups,
                                      needed_many(u.assignments, groups, masks=True, ops=ops)):
            part = replace(f, outputs=outs, assignments=[a for a, x in zip(u.assignments, keep) if x])
            part.memo["ops"] = self._ops.total(rows, keep, outs)
            part.memo["operands"] = ops
            out[n] = part
        self._counts[k] = {n: part.memo["ops"] for n, part in out.items()}
        return out

    def counts(self, k: int) -> dict[str, OpCount]:
        if k not in self._counts:
            self.parts(k)
        return self._counts[k]


@dataclass
class Simplified:
    """A function after all stages, with the operation count after each stage."""

    function: Function
    stages: Sequence[tuple[str, OpCount]] = field(default_factory=list)


STAGES = ("sin^2 + cos^2 = 1", "factored sums", "common subexpressions",
          "copies propagated, like terms merged, factored again")


def _stages(fn: Function, trig: bool, do_cse: bool, progress=None):
    """(label, function) after each stage."""
    say = progress or (lambda label: None)
    steps = [(STAGES[0], trig_identities)] if trig else []
    if do_cse:
        steps += [(STAGES[1], factor_sums), (STAGES[2], cse),
                  (STAGES[3], lambda f: propagate_copies(clean(merge_like_terms(factor_sums(propagate_copies(f))))))]
    else:
        steps.append(("integral constants", clean))
    for label, step in steps:
        say(label)
        fn = step(fn)
        yield label, fn


def simplify(fn: Function, *, trig: bool = True, do_cse: bool = True) -> Simplified:
    stages = [("expanded node by node", count_ops(fn))]
    for label, fn in _stages(fn, trig, do_cse):
        stages.append((label, count_ops(fn)))
    return Simplified(fn, stages)


def simplify_all(functions: dict[str, Function], *, trig: bool = True, do_cse: bool = True,
                 progress=None) -> dict[str, Simplified]:
    """Simplify several functions of one expansion together.

    The stages run once on the union of their assignments, so common
    subexpressions are found once; each function then keeps only the
    assignments its outputs need, and its counts are taken on that slice
    (those of the intermediate stages when they are read: :class:`StageCounts`).
    ``progress`` is told the name of each stage as it starts.
    """
    table = _StageTable(dict(functions))
    u = union(list(functions.values()))
    table.add("expanded node by node", u)
    for label, u in _stages(u, trig, do_cse, progress):
        table.add(label, u)
    final = table.parts(len(table.labels) - 1)
    return {n: Simplified(final[n], StageCounts(table, n)) for n in functions}
