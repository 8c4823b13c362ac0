"""C99 target: ``<name>.h`` and ``<name>.c`` from simplified functions."""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.codegen.ast import float32, float64, real
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE

from generator import __version__, registry
from generator.emit.base import environment
from generator.errors import SpacegenError
from generator.model import Model
from generator.symbolic.program import Function, depth_first
from generator.symbolic.simplify import OpCount, count_ops


class PowerDenominators:
    """Mixin for printers that write small integer powers as products (``x*x``).

    sympy's Mul printer writes a factor ``x**-2`` as ``/`` followed by the printed
    ``x**2``, unparenthesised since a power binds tighter than a product; once the
    power is printed as ``x*x`` that reads ``a/x*x``, which is ``(a/x)*x``.  A Mul with
    such a factor is printed here as ``numerator/(denominator)`` instead.
    """

    def _print_Mul(self, expr):
        def inverse(f):
            return f.is_Pow and f.exp.is_number and f.exp.is_negative

        if not any(inverse(f) and f.exp.is_Integer and int(f.exp) < -1 for f in expr.args):
            return super()._print_Mul(expr)
        num = [f for f in expr.args if not inverse(f)]
        den = [f.base if f.exp == -1 else sp.Pow(f.base, -f.exp, evaluate=False) for f in expr.args if inverse(f)]
        n = self.parenthesize(sp.Mul(*num, evaluate=False), PRECEDENCE["Mul"], strict=True) if num else "1.0"
        d = "*".join(self.parenthesize(f, PRECEDENCE["Mul"], strict=True) for f in den)
        return f"{n}/({d})"


class SpacegenCPrinter(PowerDenominators, C99CodePrinter):
    """C99 printer: squares as products, shortest round-trip float literals.

    The real type follows sympy's ``type_aliases`` setting (``{real: float32}`` for
    float): literals get its suffix (lower case), math functions their ``f`` names."""

    def _print_Symbol(self, expr):
        return expr.name

    def _literal(self, x: float) -> str:
        return float_literal(x, self._get_literal_suffix(real).lower())

    def _print_Float(self, expr):
        return self._literal(float(expr))

    def _print_Rational(self, expr):
        return self._literal(float(expr))

    def _print_Integer(self, expr):
        return str(int(expr))

    def _print_Pow(self, expr):
        b, e = expr.base, expr.exp
        if e.is_Integer and 1 < int(e) <= 4:
            base = self.parenthesize(b, 60)
            return "*".join([base] * int(e))
        if e == -1:
            return self._literal(1.0) + "/" + self.parenthesize(b, 60)
        if e.is_Integer and -4 <= int(e) < -1:
            base = self.parenthesize(b, 60)
            return self._literal(1.0) + "/(" + "*".join([base] * int(-e)) + ")"
        return super()._print_Pow(expr)


def float_literal(x: float, suffix: str = "") -> str:
    """The shortest literal that reads back as ``x`` (in double), with ``suffix``."""
    s = repr(x)
    if s in ("inf", "-inf", "nan"):
        raise SpacegenError(f"non-finite constant {s} in generated code")
    if "e" not in s and "." not in s:
        s += ".0"
    return s + suffix


REAL_TYPES = {"double": float64, "float": float32}
"""The C real types of the target, as sympy's codegen types."""


@dataclass(frozen=True)
class CConfig:
    """Options of the C target."""

    restrict: bool = True
    real: str = "double"
    """The C type of every real: ``double``, or ``float`` (single precision, float
    literals and math functions) for FPUs without double."""
    schedule: str = "depth-first"
    """Statement order: ``depth-first`` (each value just before its first use, fewer
    register spills) or ``program`` (the order of expansion)."""


def printer(config: CConfig) -> SpacegenCPrinter:
    """The expression printer of ``config``'s real type."""
    if config.real not in REAL_TYPES:
        raise SpacegenError(f"unknown C real type {config.real!r} (expected {' or '.join(REAL_TYPES)})")
    return SpacegenCPrinter({"type_aliases": {real: REAL_TYPES[config.real]}})


def real_context(config: CConfig) -> dict[str, str]:
    """What the C templates need of the real type: its name, the literal and math function
    suffixes, and its largest finite value."""
    p = printer(config)
    return {"real": config.real, "lsuf": p._get_literal_suffix(real).lower(), "fsuf": p._get_func_suffix(real),
            "real_max": "FLT_MAX" if config.real == "float" else "DBL_MAX"}


@dataclass
class CFunction:
    name: str
    doc: str
    params: list[dict]
    body: list[dict]
    unused: list[str]
    ops: OpCount
    outputs: list[dict]


def _print_cached(printer: SpacegenCPrinter, expr) -> str:
    """Functions of one model share most assignments: print each expression once."""
    cache = printer.__dict__.setdefault("_spacegen_cache", {})
    text = cache.get(expr)
    if text is None:
        text = cache[expr] = printer.doprint(expr)
    return text


def _c_function(model: Model, fn: Function, printer: SpacegenCPrinter,
                config: CConfig = CConfig()) -> CFunction:
    free = fn.free_symbols()
    if free:
        names = ", ".join(sorted(s.name for s in free))
        raise SpacegenError(f"{model.source}: function {fn.name} uses symbols that are not inputs: {names}")
    used = set()
    for _, rhs in fn.assignments:
        used |= {s.name for s in rhs.free_symbols}
    for a in fn.outputs:
        for e in a.symbols:
            used |= {s.name for s in sp.sympify(e).free_symbols}
    params, unused = [], []
    for a in fn.inputs:
        fixed = a.name in ("M01", "W01")
        params.append({"name": a.name, "const": True, "size": a.size, "fixed": fixed, "doc": a.doc})
        if not any(s.name in used for s in a.symbols):
            unused.append(a.name)
    outputs = []
    for a in fn.outputs:
        params.append({"name": a.name, "const": False, "size": a.size, "fixed": True, "doc": a.doc})
        outputs.append({"name": a.name, "size": a.size})
    if config.schedule == "depth-first":
        assignments = depth_first(fn.assignments, fn.outputs)
    elif config.schedule == "program":
        assignments = fn.assignments
    else:
        raise SpacegenError(f"unknown C statement schedule {config.schedule!r}")
    body = [{"lhs": lhs.name, "rhs": _print_cached(printer, rhs)} for lhs, rhs in assignments]
    for o in outputs:
        o["values"] = [printer.doprint(sp.sympify(e)) for e in next(a for a in fn.outputs if a.name == o["name"]).symbols]
    return CFunction(fn.name, fn.doc, params, body, unused, count_ops(fn), outputs)


def array_sizes(model: Model) -> list[dict]:
    """``{macro, value}`` of every output of every registry entry whose size the model
    fixes (the flight loop's depends on its step count)."""
    return [{"macro": f"{e.name}_{a.name}".upper(), "value": a.length(model)}
            for e in registry.ENTRIES for a in e.outputs if "nsteps" not in a.size]


def render(model: Model, functions: dict[str, Function], config: CConfig = CConfig(),
           extra_docs: dict | None = None) -> dict[str, str]:
    """``{filename: text}`` for the header and the source of ``model``."""
    pr = printer(config)
    cfuncs = [_c_function(model, fn, pr, config) for fn in functions.values()]
    env = environment()
    ctx = {
        "model": model,
        "prefix": model.name,
        "PREFIX": model.name.upper(),
        "version": __version__,
        "sympy_version": sp.__version__,
        "functions": cfuncs,
        "coordinates": list(model.coordinates),
        "parameters": [{"name": n, "default": pr._literal(v)} for n, v in model.parameters],
        "bodies": [b.name for b in model.bodies],
        "restrict": "restrict " if config.restrict else "",
        "docs": extra_docs or {},
        "sizes": array_sizes(model),
        **real_context(config),
    }
    return {
        f"{model.name}.h": env.get_template("c/header.h.jinja").render(ctx),
        f"{model.name}.c": env.get_template("c/source.c.jinja").render(ctx),
    }
