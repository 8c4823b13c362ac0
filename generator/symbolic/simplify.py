"""Simplification of expanded functions, and operation counts.

Stages, each measured by its effect on :func:`count_ops`:

1. ``clean``: integral floats become integers (no ``1.0*x`` products);
2. ``trig``: sin(q)^2 + cos(q)^2 = 1 wherever both squares meet with one
   coefficient in a sum;
3. ``factor``: greedy factoring of sums (shared coefficients and symbols);
4. ``cse``: common-subexpression elimination over the whole function (symengine's),
   then the factoring once more on its output.

The structural identities (zero patterns, skew from X - X^T, block W^2,
subtree folding, merging of fixed bodies, the solve through the centre of
mass, division-free inverses) are applied while expanding, in
:mod:`generator.expand`.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace

import sympy as sp

from generator.symbolic.program import Function


@dataclass(frozen=True)
class OpCount:
    """Floating-point operations of a function, as the C printer writes them."""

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


def _ops(e: sp.Basic, acc: list[int]) -> None:
    if e.is_Atom:
        return
    if e.is_Add:
        acc[0] += len(e.args) - 1
    elif e.is_Mul:
        num, den = [], []
        for a in e.args:
            if a.is_Pow and a.exp.is_Number and a.exp < 0:
                den.append(a)
            elif a == -1:
                continue
            else:
                num.append(a)
        acc[1] += max(len(num) - 1, 0)
        if den:
            acc[2] += 1
            acc[1] += len(den) - 1
            for d in den:
                if d.exp != -1:
                    _ops(sp.Pow(d.base, -d.exp, evaluate=False), acc)
                else:
                    _ops(d.base, acc)
            for a in num:
                _ops(a, acc)
            return
    elif e.is_Pow:
        x = e.exp
        if x == sp.Rational(1, 2):
            acc[3] += 1
        elif x == -1:
            acc[2] += 1
        elif x.is_Integer and x > 0:
            acc[1] += int(x) - 1
        elif x.is_Integer and x < 0:
            acc[2] += 1
            acc[1] += int(-x) - 1
        elif x == sp.Rational(-1, 2):
            acc[2] += 1
            acc[3] += 1
        else:
            acc[4] += 1
    elif isinstance(e, (sp.sin, sp.cos, sp.tan, sp.atan2, sp.asin, sp.acos, sp.atan)):
        acc[4] += 1
    for a in e.args:
        _ops(a, acc)


def count_expr(e) -> OpCount:
    acc = [0, 0, 0, 0, 0]
    _ops(sp.sympify(e), acc)
    return OpCount(*acc)


def count_ops(fn: Function) -> OpCount:
    """Operations of all assignments and outputs of ``fn``."""
    total = OpCount()
    for _, rhs in fn.assignments:
        total = total + count_expr(rhs)
    for a in fn.outputs:
        for e in a.symbols:
            total = total + count_expr(e)
    return total


def _clean_floats(e: sp.Basic) -> sp.Basic:
    reps = {f: sp.Integer(int(f)) for f in e.atoms(sp.Float) if float(f).is_integer()}
    return e.xreplace(reps) if reps else e


def _map(fn: Function, f) -> Function:
    assigns = [(lhs, f(rhs)) for lhs, rhs in fn.assignments]
    outs = tuple(replace(a, symbols=tuple(f(sp.sympify(e)) for e in a.symbols)) for a in fn.outputs)
    return replace(fn, assignments=assigns, outputs=outs)


def clean(fn: Function) -> Function:
    return _map(fn, _clean_floats)


def pythagoras(e: sp.Basic, pairs: dict[sp.Symbol, sp.Symbol]) -> sp.Basic:
    """Replace ``k s^2 + k c^2`` by ``k`` in every sum, for the (s, c) pairs given."""
    if e.is_Atom:
        return e
    args = [pythagoras(a, pairs) for a in e.args]
    e = e.func(*args) if any(a is not b for a, b in zip(args, e.args)) else e
    if not e.is_Add:
        return e
    squares = {a.base for a in e.atoms(sp.Pow) if a.exp == 2}
    if not any(s in squares and c in squares for s, c in pairs.items()):
        return e
    terms = list(e.args)
    changed = True
    while changed:
        changed = False
        for s, c in pairs.items():
            s2, c2 = s ** 2, c ** 2
            by_rest = {}
            for t in terms:
                coeff = t.as_coefficient(s2)
                if coeff is not None and not coeff.has(s):
                    by_rest.setdefault(("s", coeff), t)
            for t in terms:
                coeff = t.as_coefficient(c2)
                if coeff is not None and not coeff.has(c) and ("s", coeff) in by_rest:
                    other = by_rest[("s", coeff)]
                    terms = [u for u in terms if u is not t and u is not other] + [coeff]
                    changed = True
                    break
            if changed:
                break
    return sp.Add(*terms)


def trig_identities(fn: Function) -> Function:
    """Apply sin^2 + cos^2 = 1 to the sin/cos symbols bound in ``fn``."""
    sin_of, cos_of = {}, {}
    for lhs, rhs in fn.assignments:
        if isinstance(rhs, sp.sin):
            sin_of[rhs.args[0]] = lhs
        elif isinstance(rhs, sp.cos):
            cos_of[rhs.args[0]] = lhs
    pairs = {sin_of[a]: cos_of[a] for a in sin_of if a in cos_of}
    if not pairs:
        return fn
    return _map(fn, lambda e: pythagoras(e, pairs))


def _cse_backend(exprs, backend: str):
    if backend == "symengine":
        import symengine as se
        reps, reduced = se.cse([se.sympify(e) for e in exprs])
        names = sp.numbered_symbols("_cse")
        ren = {}
        out_reps = []
        for lhs, rhs in reps:
            new = next(names)
            ren[sp.Symbol(str(lhs))] = new
            out_reps.append((new, sp.sympify(rhs).xreplace(ren)))
        return out_reps, [sp.sympify(e).xreplace(ren) for e in reduced]
    return sp.cse(exprs, symbols=sp.numbered_symbols("_cse"),
                  optimizations="basic", order="none")


def cse(fn: Function, prefix: str = "t", backend: str = "symengine") -> Function:
    """Common-subexpression elimination over the whole function; temporaries renamed
    ``t0, t1, ...`` in order of first use (deterministic)."""
    exprs = [rhs for _, rhs in fn.assignments]
    outs = [sp.sympify(e) for a in fn.outputs for e in a.symbols]
    reps, reduced = _cse_backend(exprs + outs, backend)
    assigns = list(reps)
    for (lhs, _), rhs in zip(fn.assignments, reduced[:len(exprs)]):
        assigns.append((lhs, rhs))
    # reps come before every original assignment in cse's output; restore dependency order
    assigns = _toposort(assigns)
    out_exprs = reduced[len(exprs):]
    rename = {}
    for k, (lhs, _) in enumerate(assigns):
        rename[lhs] = sp.Symbol(f"{prefix}{k}")
    assigns = [(rename[lhs], rhs.xreplace(rename)) for lhs, rhs in assigns]
    it = iter(out_exprs)
    outputs = tuple(replace(a, symbols=tuple(next(it).xreplace(rename) for _ in a.symbols))
                    for a in fn.outputs)
    return replace(fn, assignments=assigns, outputs=outputs)


def _toposort(assigns):
    """Order assignments so each comes after the symbols it uses (stable)."""
    defined_by = {lhs: k for k, (lhs, _) in enumerate(assigns)}
    deps = [[defined_by[s] for s in rhs.free_symbols if s in defined_by] for _, rhs in assigns]
    order, state = [], [0] * len(assigns)
    for root in range(len(assigns)):
        if state[root]:
            continue
        stack = [(root, 0)]
        while stack:
            node, k = stack.pop()
            if k == 0:
                if state[node]:
                    continue
                state[node] = 1
            d = sorted(deps[node])
            if k < len(d):
                stack.append((node, k + 1))
                if not state[d[k]]:
                    stack.append((d[k], 0))
            else:
                state[node] = 2
                order.append(node)
    return [assigns[k] for k in order]



def _factor_add(e: sp.Basic) -> sp.Basic:
    terms = list(e.args)
    # 1. a numeric coefficient shared by several terms
    groups = {}
    for t in terms:
        c, rest = t.as_coeff_Mul()
        groups.setdefault(abs(c), []).append((1 if c > 0 else -1, rest))
    out = []
    for c, items in groups.items():
        inner = [s * r for s, r in items]
        if len(items) > 1 and c != 1:
            out.append(sp.Mul(c, _factor_syms(inner), evaluate=False))
        else:
            out.extend(sp.Mul(c, x) if c != 1 else x for x in inner)
    return _factor_syms(out) if len(out) > 1 else out[0]

def _factor_syms(terms):
    """Greedy: factor out the symbol shared by most product terms (>= 2)."""
    if len(terms) < 2:
        return terms[0] if terms else sp.Integer(0)
    cnt = Counter()
    for t in terms:
        for f in set(sp.Mul.make_args(t)):
            if f.is_Symbol:
                cnt[f] += 1
    if not cnt:
        return sp.Add(*terms, evaluate=False)
    s, k = max(sorted(cnt.items(), key=lambda kv: kv[0].name), key=lambda kv: kv[1])
    if k < 2:
        return sp.Add(*terms, evaluate=False)
    with_s, without = [], []
    for t in terms:
        args = list(sp.Mul.make_args(t))
        if s in args:
            args.remove(s)
            with_s.append(sp.Mul(*args))
        else:
            without.append(t)
    inner = _factor_syms(with_s)
    head = sp.Mul(s, inner, evaluate=False)
    if not without:
        return head
    rest = _factor_syms(without)
    return sp.Add(head, rest, evaluate=False)

def factor(e: sp.Basic) -> sp.Basic:
    """Greedy factoring of every sum: shared numeric coefficients, then the symbol
    shared by most terms, recursively (``a*x + a*y -> a*(x + y)``).  Unevaluated,
    so that the saved multiplications reach the printers."""
    if e.is_Atom:
        return e
    args = [factor(a) for a in e.args]
    if e.is_Add:
        return _factor_add(sp.Add(*args, evaluate=False))
    return e.func(*args, evaluate=False) if e.is_Mul or e.is_Pow else e.func(*args)


def factor_sums(fn: Function) -> Function:
    return _map(fn, factor)


@dataclass
class Simplified:
    """A function after all stages, with the operation count after each stage."""

    function: Function
    stages: list[tuple[str, OpCount]] = field(default_factory=list)


def simplify(fn: Function, *, trig: bool = True, do_cse: bool = True) -> Simplified:
    stages = [("expanded node by node", count_ops(fn))]
    fn = clean(fn)
    stages.append(("integral constants", count_ops(fn)))
    if trig:
        fn = trig_identities(fn)
        stages.append(("sin^2 + cos^2 = 1", count_ops(fn)))
    if do_cse:
        fn = factor_sums(fn)
        stages.append(("factored sums", count_ops(fn)))
        fn = factor_sums(cse(fn))
        stages.append(("common subexpressions, factored again", count_ops(fn)))
    return Simplified(fn, stages)


def simplify_all(functions: dict[str, Function], *, trig: bool = True, do_cse: bool = True) -> dict[str, Simplified]:
    """Simplify several functions of one expansion together.

    The stages run once on the union of their assignments, so common
    subexpressions are found once; each function then keeps only the
    assignments its outputs need, and its counts are taken on that slice.
    """
    from generator.symbolic.program import needed_assignments, union

    names = list(functions)
    u = union([functions[n] for n in names])

    def split(fn_u: Function) -> dict[str, Function]:
        out, k = {}, 0
        for n in names:
            f = functions[n]
            outs = fn_u.outputs[k:k + len(f.outputs)]
            k += len(f.outputs)
            out[n] = replace(f, outputs=outs, assignments=needed_assignments(fn_u.assignments, outs))
        return out

    result = {n: Simplified(f, [("expanded node by node", count_ops(f))]) for n, f in functions.items()}

    def record(label: str, fn_u: Function) -> dict[str, Function]:
        parts = split(fn_u)
        for n, f in parts.items():
            result[n].function = f
            result[n].stages.append((label, count_ops(f)))
        return parts

    u = clean(u)
    record("integral constants", u)
    if trig:
        u = trig_identities(u)
        record("sin^2 + cos^2 = 1", u)
    if do_cse:
        u = factor_sums(u)
        record("factored sums", u)
        u = factor_sums(cse(u))
        record("common subexpressions, factored again", u)
    return result
