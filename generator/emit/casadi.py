"""CasADi target: ``<name>_casadi.py`` and one ``.casadi`` file per function.

The Python module is printed from the same simplified functions as the C
(:mod:`generator.emit.c`): every assignment becomes one line of ``casadi.SX``
arithmetic, the printer's text with casadi's function names (:data:`NAMES`).
The module needs only casadi; it
builds ``casadi.Function`` objects with named inputs and outputs, among them
the integrators of :mod:`generator.integrators` (``taylor2_step``,
``rk4_step``, and the optimal-control forms ``ode`` = f and ``ode_rk4`` = F).

The ``.casadi`` files hold the same functions serialized with ``Function.save``;
they load with ``casadi.Function.load`` where spacegen is not installed.  They
are not built by running the module: :class:`SXBuilder` makes the SX of every
assignment of all functions once, straight from the program form, operation for
operation as the printed module computes it (the printer and the builder share
one layout of each sum and product), and the integrators come from the module's
own code around that ``trunk_acc``.  CasADi's serializer is deterministic for
these SX functions (byte-identical files in fresh processes with different hash
seeds; tests/test_casadi.py checks it), so the files are checked in.
"""

from __future__ import annotations

import os
import tempfile
import types
from pathlib import Path

import casadi as ca
import symengine as se

from generator import __version__, registry
from generator.emit import printer
from generator.emit.base import environment, require_inputs_only
from generator.emit.printer import float_literal
from generator.errors import SpacegenError
from generator.model import Model
from generator.symbolic.program import Function, emission_order
from generator.symbolic.simplify import count_ops

#: The expression functions every model gets (any others the pipeline makes follow them).
EXPRESSION_FUNCTIONS = tuple(e.name for e in registry.entries("expression", casadi=True))
#: The integrator functions built in the module from ``trunk_acc``.
INTEGRATOR_FUNCTIONS = tuple(e.name for e in registry.entries("integrator", casadi=True))


#: The printer's text as Python source of casadi SX arithmetic.
NAMES = printer.function_names("ca.", pow="ca.power")


def _casadi_function(model: Model, fn: Function, pr: printer.Printer) -> dict:
    require_inputs_only(fn, model.source)
    assignments, names = emission_order(fn)
    rename = printer.renamer({**NAMES, **names})
    body = [{"lhs": names[lhs.name], "rhs": rename(pr(rhs))} for lhs, rhs in assignments]
    outputs = []
    for a in fn.outputs:
        outputs.append({"name": a.name, "size": a.size, "doc": a.doc,
                        "entries": [rename(pr(e)) for e in a.symbols]})
    return {"name": fn.name, "doc": fn.doc, "ops": count_ops(fn),
            "inputs": [{"name": a.name, "size": a.size, "doc": a.doc} for a in fn.inputs],
            "body": body, "outputs": outputs}


def _order(functions: dict[str, Function]) -> list[str]:
    missing = [n for n in EXPRESSION_FUNCTIONS if n not in functions]
    if missing:
        raise SpacegenError(f"CasADi target: missing functions {', '.join(missing)}")
    return [*EXPRESSION_FUNCTIONS, *(k for k in functions if k not in EXPRESSION_FUNCTIONS)]


def render_module(model: Model, functions: dict[str, Function], pr: printer.Printer | None = None) -> str:
    """The text of ``<name>_casadi.py``."""
    pr = pr or printer.Printer()
    return _module_text(model, [_casadi_function(model, functions[n], pr) for n in _order(functions)])


def _module_text(model: Model, functions: list[dict]) -> str:
    ctx = {
        "model": model,
        "prefix": model.name,
        "version": __version__,
        "symengine_version": se.__version__,
        "functions": functions,
        "integrators": list(INTEGRATOR_FUNCTIONS),
        "coordinates": list(model.coordinates),
        "parameters": [{"name": n, "default": float_literal(v)} for n, v in model.parameters],
        "bodies": [b.name for b in model.bodies],
    }
    return environment().get_template("casadi/module.py.jinja").render(ctx)


def load_module(text: str, name: str = "spacegen_casadi_module") -> types.ModuleType:
    """Execute the text of a generated module into a fresh module object."""
    mod = types.ModuleType(name)
    mod.__file__ = f"<{name}>"
    exec(compile(text, mod.__file__, "exec"), mod.__dict__)
    return mod


def serialize(fn) -> str | bytes:
    """What ``fn.save`` writes (casadi saves to a file name only).

    CasADi writes its serialization as letters ``a``-``p`` (one per 4 bits), so
    the result is returned as ``str``, and written and compared as text like
    the C; anything else is returned as bytes.
    """
    fd, path = tempfile.mkstemp(suffix=".casadi")
    os.close(fd)
    try:
        fn.save(path)
        data = Path(path).read_bytes()
    finally:
        os.unlink(path)
    if data and not data.strip(b"abcdefghijklmnop"):
        return data.decode("ascii")
    return data


def casadi_file_name(model: Model, name: str) -> str:
    return f"{model.name}_{name}.casadi"


class SXBuilder:
    """casadi SX scalars of program-form expressions, each operation the one that
    Python performs on the text the module holds (``a*b*c`` is
    ``(a*b)*c``, ``-x*y`` is ``(-x)*y``), through ``SX.binary``/``SX.unary``."""

    _UNARY = {se.sin: ca.OP_SIN, se.cos: ca.OP_COS, se.tan: ca.OP_TAN, se.asin: ca.OP_ASIN,
              se.acos: ca.OP_ACOS, se.atan: ca.OP_ATAN, se.exp: ca.OP_EXP, se.log: ca.OP_LOG,
              se.Abs: ca.OP_FABS}

    def __init__(self, pr: printer.Printer, values: dict[str, ca.SX]):
        """``values``: the SX of every symbol by name (inputs, then each assignment)."""
        self.pr = pr
        self.values = values
        self._constants: dict[float, ca.SX] = {}

    def constant(self, x: float) -> ca.SX:
        """One SX constant per value."""
        c = self._constants.get(x)
        if c is None:
            c = self._constants[x] = ca.SX(x)
        return c

    def __call__(self, e) -> ca.SX:
        """The SX of ``e``; a subexpression written twice is computed twice, as in Python."""
        return self._build(se.sympify(e), False)

    def assign(self, name: str, e) -> None:
        self.values[name] = self(e)

    def _build(self, e: se.Basic, neg: bool) -> ca.SX:
        """``e``, or ``-e`` written as ``"-" + text(e)`` when ``neg``."""
        B, U = ca.SX.binary, ca.SX.unary
        if e.is_Number:
            return self.constant(-float(e) if neg else float(e))
        if e.is_Add:
            terms = self.pr.layout(e)
            first_neg, m = terms[0]
            acc = self._build(m, True) if first_neg else self(m)
            for n, m in terms[1:]:
                acc = B(ca.OP_SUB if n else ca.OP_ADD, acc, self(m))
            return U(ca.OP_NEG, acc) if neg else acc
        if e.is_Mul:
            own, c, num, den = self.pr.layout(e)
            neg = neg != own
            chain = [] if c is None else [self.constant(-float(c) if neg else float(c))]
            for f in num:
                chain.extend(self._factors(f))
            if not chain:
                chain = [self.constant(-1.0 if neg else 1.0)]
            elif neg and c is None:
                chain[0] = U(ca.OP_NEG, chain[0])
            acc = _product(chain)
            if den:
                acc = B(ca.OP_DIV, acc, _product([self(f) for f in den]))
            return acc
        if e.is_Pow:
            b, x = e.args
            if x.is_Integer and x.is_positive:
                chain = self._factors(e)
                if neg:
                    chain[0] = U(ca.OP_NEG, chain[0])
                return _product(chain)
            if x.is_Integer or x == _MHALF:
                d = _product([self(b) for _ in range(-int(x))]) if x.is_Integer else U(ca.OP_SQRT, self(b))
                return B(ca.OP_DIV, self.constant(-1.0 if neg else 1.0), d)
            v = U(ca.OP_SQRT, self(b)) if x == _HALF else ca.power(self(b), self(x))
        elif e.is_Symbol:
            v = self.values[e.name]
        elif isinstance(e, se.atan2):
            v = B(ca.OP_ATAN2, self(e.args[0]), self(e.args[1]))
        else:
            v = U(self._UNARY[type(e)], self(e.args[0]))
        return U(ca.OP_NEG, v) if neg else v

    def _factors(self, f: se.Basic) -> list:
        """A positive integer power as the factors it is written with (the base
        computed each time, as Python does)."""
        if f.is_Pow and f.args[1].is_Integer and f.args[1].is_positive:
            return [self(f.args[0]) for _ in range(int(f.args[1]))]
        return [self(f)]


_HALF, _MHALF = se.Rational(1, 2), se.Rational(-1, 2)


def _product(chain: list) -> ca.SX:
    acc = chain[0]
    for x in chain[1:]:
        acc = ca.SX.binary(ca.OP_MUL, acc, x)
    return acc


def build_sx(functions: dict[str, Function], pr: printer.Printer | None = None) -> dict[str, tuple[list, list]]:
    """``{name: (input SX, output SX)}`` of the functions, from the program form; the
    functions share their input symbols, and each assignment is built once."""
    values: dict[str, ca.SX] = {}
    symbols: dict[str, ca.SX] = {}
    for fn in functions.values():
        for a in fn.inputs:
            if a.name not in symbols:
                symbols[a.name] = v = ca.SX.sym(a.name, a.size)
                values.update(zip((s.name for s in a.symbols), ca.vertsplit(v) if a.size else ()))
    sx = SXBuilder(pr or printer.Printer(), values)
    out = {}
    for name, fn in functions.items():
        for lhs, rhs in fn.assignments:
            if lhs.name not in values:
                sx.assign(lhs.name, rhs)
        outs = [ca.vertcat(*[sx(e) for e in a.symbols]) if a.size else ca.SX(0, 1) for a in fn.outputs]
        out[name] = ([symbols[a.name] for a in fn.inputs], outs)
    return out


def _function(model: Model, fn: Function, sx: tuple[list, list], opts=None) -> ca.Function:
    """As the module's ``<name>(opts)`` makes it."""
    return ca.Function(f"{model.name}_{fn.name}", sx[0], [ca.SX(o) for o in sx[1]], [a.name for a in fn.inputs],
                       [a.name for a in fn.outputs], opts or {})


def render(model: Model, functions: dict[str, Function], *,
           pr: printer.Printer | None = None, progress=None) -> dict[str, str | bytes]:
    """``{filename: text or bytes}``: the module and one ``.casadi`` file per function
    (``pr``: a printer to share with other targets; ``progress`` is told each step)."""
    pr = pr or printer.Printer()
    say = progress or (lambda step: None)
    names = _order(functions)
    say("module")
    text = render_module(model, functions, pr)
    say("SX of " + ", ".join(names))
    sx = build_sx({n: functions[n] for n in names}, pr)
    built = {n: _function(model, functions[n], sx[n]) for n in names}
    integrators = load_module(_module_text(model, []), f"{model.name}_casadi")
    acc = _function(model, functions["trunk_acc"], sx["trunk_acc"], {"never_inline": True})
    for name in INTEGRATOR_FUNCTIONS:
        say(name)
        built[name] = getattr(integrators, name)(acc)
    files: dict[str, str | bytes] = {f"{model.name}_casadi.py": text}
    for name, f in built.items():
        say(f"saving {casadi_file_name(model, name)}")
        files[casadi_file_name(model, name)] = serialize(f)
    return files
