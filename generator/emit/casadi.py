"""CasADi target: ``<name>_casadi.py`` and one ``.casadi`` file per function.

The Python module is printed from the same simplified functions as the C
(:mod:`generator.emit.c`): every assignment becomes one line of ``casadi.SX``
arithmetic, through :class:`CasadiPrinter`.  The module needs only casadi; it
builds ``casadi.Function`` objects with named inputs and outputs, among them
the integrators of :mod:`generator.integrators` (``taylor2_step``,
``rk4_step``, and the optimal-control forms ``ode`` = f and ``ode_rk4`` = F).

The ``.casadi`` files are the module's functions serialized with
``Function.save``; they load with ``casadi.Function.load`` where spacegen is not
installed.  CasADi's serializer is deterministic for these SX functions (the
same module gives byte-identical files in fresh processes with different hash
seeds; tests/test_casadi.py checks it), so the files are checked in.
"""

from __future__ import annotations

import os
import tempfile
import types
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from generator import __version__, registry
from generator.emit.base import environment
from generator.emit.c import PowerDenominators, float_literal
from generator.errors import SpacegenError
from generator.model import Model
from generator.symbolic.program import Function
from generator.symbolic.simplify import count_ops

#: The expression functions of the module, in registry order.
EXPRESSION_FUNCTIONS = tuple(e.name for e in registry.entries("expression", casadi=True))
#: The integrator functions built in the module from ``trunk_acc``.
INTEGRATOR_FUNCTIONS = tuple(e.name for e in registry.entries("integrator", casadi=True))


class CasadiPrinter(PowerDenominators, PythonCodePrinter):
    """Python source of casadi SX arithmetic: ``ca.sin``, ``ca.cos``, ``ca.sqrt``;
    integer powers as products (as the C printer writes them), float literals
    that round-trip."""

    _FUNCS = {"sin": "ca.sin", "cos": "ca.cos", "tan": "ca.tan", "asin": "ca.asin",
              "acos": "ca.acos", "atan": "ca.atan", "atan2": "ca.atan2", "exp": "ca.exp",
              "log": "ca.log", "Abs": "ca.fabs"}

    def _print_Symbol(self, expr):
        return expr.name

    def _print_Float(self, expr):
        return _paren_if_negative(float_literal(float(expr)))

    def _print_Rational(self, expr):
        return _paren_if_negative(float_literal(float(expr)))

    def _print_Integer(self, expr):
        return _paren_if_negative(str(int(expr)))

    def _print_Pow(self, expr, rational=False):
        b, e = expr.base, expr.exp
        base = self.parenthesize(b, 60)
        if e.is_Integer and 1 < int(e) <= 4:
            return "*".join([base] * int(e))
        if e == -1:
            return "1.0/" + base
        if e.is_Integer and -4 <= int(e) < -1:
            return "1.0/(" + "*".join([base] * int(-e)) + ")"
        if e == sp.Rational(1, 2):
            return f"ca.sqrt({self._print(b)})"
        if e == sp.Rational(-1, 2):
            return f"1.0/ca.sqrt({self._print(b)})"
        return f"ca.power({self._print(b)}, {self._print(e)})"

    def _print_Function(self, expr):
        name = expr.func.__name__
        if name in self._FUNCS:
            return f"{self._FUNCS[name]}({', '.join(self._print(a) for a in expr.args)})"
        raise SpacegenError(f"the CasADi printer has no translation for {name}()")

    _print_sin = _print_cos = _print_tan = _print_asin = _print_acos = _print_atan = _print_Function
    _print_atan2 = _print_exp = _print_log = _print_Abs = _print_Function


def _paren_if_negative(s: str) -> str:
    return f"({s})" if s.startswith("-") else s


def _casadi_function(model: Model, fn: Function, printer: CasadiPrinter) -> dict:
    free = fn.free_symbols()
    if free:
        names = ", ".join(sorted(s.name for s in free))
        raise SpacegenError(f"{model.source}: function {fn.name} uses symbols that are not inputs: {names}")
    body = [f"{lhs.name} = {printer.doprint(rhs)}" for lhs, rhs in fn.assignments]
    outputs = []
    for a in fn.outputs:
        outputs.append({"name": a.name, "size": a.size, "doc": a.doc,
                        "entries": [printer.doprint(sp.sympify(e)) for e in a.symbols]})
    return {"name": fn.name, "doc": fn.doc, "ops": count_ops(fn),
            "inputs": [{"name": a.name, "size": a.size, "doc": a.doc} for a in fn.inputs],
            "body": body, "outputs": outputs}


def render_module(model: Model, functions: dict[str, Function]) -> str:
    """The text of ``<name>_casadi.py``."""
    printer = CasadiPrinter()
    missing = [n for n in EXPRESSION_FUNCTIONS if n not in functions]
    if missing:
        raise SpacegenError(f"CasADi target: missing functions {', '.join(missing)}")
    ctx = {
        "model": model,
        "prefix": model.name,
        "version": __version__,
        "sympy_version": sp.__version__,
        "functions": [_casadi_function(model, functions[n], printer)
                      for n in [*EXPRESSION_FUNCTIONS, *(k for k in functions if k not in EXPRESSION_FUNCTIONS)]],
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


def render(model: Model, functions: dict[str, Function]) -> dict[str, str | bytes]:
    """``{filename: text or bytes}``: the module and one ``.casadi`` file per function."""
    text = render_module(model, functions)
    mod = load_module(text, f"{model.name}_casadi")
    files: dict[str, str | bytes] = {f"{model.name}_casadi.py": text}
    for name, fn in mod.functions().items():
        files[casadi_file_name(model, name)] = serialize(fn)
    return files
