"""C99 target: ``<name>.h`` and ``<name>.c`` from simplified functions."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import symengine as se

from generator import __version__, registry
from generator.emit import printer
from generator.emit.base import environment
from generator.emit.printer import float_literal
from generator.errors import SpacegenError
from generator.model import Model
from generator.symbolic.program import Function, emission_order
from generator.symbolic.simplify import OpCount, count_ops

__all__ = ["SpacegenCPrinter", "CConfig", "CFunction", "Statement", "float_literal", "render"]


REAL_TYPES = ("double", "float")
"""The C real types of the target: ``float`` gives single-precision code (``f`` literals,
``sinf``...) for FPUs without double."""


class SpacegenCPrinter(printer.Printer):
    """C99 (``<math.h>``): squares as products, shortest round-trip float literals; the
    printer's own text.  ``real``: the C type of the literals (``1.0f`` for float)."""

    def __init__(self, real: str = "double"):
        super().__init__()
        self.suffix = real_context(real)["lsuf"]


def real_context(real) -> dict[str, str]:
    """What the C needs of its real type (a name, or a :class:`CConfig`): the name, the
    literal and math-function suffixes, and the largest finite value."""
    real = getattr(real, "real", real)
    if real not in REAL_TYPES:
        raise SpacegenError(f"unknown C real type {real!r} (expected {' or '.join(REAL_TYPES)})")
    single = real == "float"
    return {"real": real, "lsuf": "f" if single else "", "fsuf": "f" if single else "",
            "real_max": "FLT_MAX" if single else "DBL_MAX"}


def math_names(real: str) -> dict[str, str]:
    """The C math functions of ``real`` (``sinf`` for float) as :func:`printer.renamer` fields."""
    return printer.function_names("", **{n: n + real_context(real)["fsuf"] for n in printer.function_names("")})


@dataclass(frozen=True)
class CConfig:
    """Options of the C target."""

    restrict: bool = True
    real: str = "double"
    """The C type of every real (:data:`REAL_TYPES`)."""
    schedule: str = "depth-first"
    """Statement order: ``depth-first`` (each value just before its first use, fewer
    register spills) or ``program`` (the order of expansion)."""


class Statement(NamedTuple):
    """One line of a function body: ``const double lhs = rhs;`` (``rhs`` may hold line breaks)."""

    lhs: str
    rhs: str


@dataclass
class CFunction:
    name: str
    doc: str
    params: list[dict]
    body: list[Statement]
    unused: list[str]
    ops: OpCount
    outputs: list[dict]


def _c_function(model: Model, fn: Function, pr: printer.Printer,
                config: CConfig = CConfig()) -> CFunction:
    free = fn.free_symbols()
    if free:
        names = ", ".join(sorted(s.name for s in free))
        raise SpacegenError(f"{model.source}: function {fn.name} uses symbols that are not inputs: {names}")
    if config.schedule not in ("depth-first", "program"):
        raise SpacegenError(f"unknown C statement schedule {config.schedule!r}")
    assignments, names = emission_order(fn, config.schedule)
    used = fn.used_symbols()
    params, unused = [], []
    for a in fn.inputs:
        fixed = a.name in ("M01", "W01")
        params.append({"name": a.name, "const": True, "size": a.size, "fixed": fixed, "doc": a.doc})
        if not any(s in used for s in a.symbols):
            unused.append(a.name)
    outputs = []
    for a in fn.outputs:
        params.append({"name": a.name, "const": False, "size": a.size, "fixed": True, "doc": a.doc})
        outputs.append({"name": a.name, "size": a.size})
    rename, wrap = printer.renamer({**math_names(config.real), **names}), printer.wrap
    body = []
    for lhs, rhs in assignments:
        name = names[lhs.name]
        body.append(Statement(name, wrap(f"    const {config.real} " + name + " = ", rename(pr(rhs)))))
    for o, a in zip(outputs, fn.outputs):
        o["values"] = [printer.wrap(f"    {a.name}[{k}] = ", rename(pr(e))) for k, e in enumerate(a.symbols)]
    return CFunction(fn.name, fn.doc, params, body, unused, count_ops(fn), outputs)


def array_sizes(model: Model) -> list[dict]:
    """``{macro, value}`` of every output of every registry entry whose size the model
    fixes (the flight loop's depends on its step count)."""
    return [{"macro": f"{e.name}_{a.name}".upper(), "value": a.length(model)}
            for e in registry.ENTRIES for a in e.outputs if "nsteps" not in a.size]


def render(model: Model, functions: dict[str, Function], config: CConfig = CConfig(),
           extra_docs: dict | None = None, *, pr: printer.Printer | None = None,
           progress=None) -> dict[str, str]:
    """``{filename: text}`` for the header and the source of ``model`` (``pr``: a printer
    to share with other targets; ``progress`` is told each function's name)."""
    if pr is None or pr.suffix != real_context(config.real)["lsuf"]:
        pr = SpacegenCPrinter(config.real)
    say = progress or (lambda step: None)
    cfuncs = []
    for fn in functions.values():
        say(fn.name)
        cfuncs.append(_c_function(model, fn, pr, config))
    say("files")
    env = environment()
    ctx = {
        "model": model,
        "prefix": model.name,
        "PREFIX": model.name.upper(),
        "version": __version__,
        "symengine_version": se.__version__,
        "functions": cfuncs,
        "coordinates": list(model.coordinates),
        "parameters": [{"name": n, "default": float_literal(v) + pr.suffix} for n, v in model.parameters],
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
