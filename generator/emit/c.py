"""C99 target: ``<name>.h`` and ``<name>.c`` from simplified functions."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import symengine as se

from generator import __version__, registry
from generator.emit import printer
from generator.emit.base import environment, require_inputs_only
from generator.emit.printer import float_literal
from generator.errors import SpacegenError
from generator.model import Model
from generator.symbolic.program import Function, emission_order, store_points
from generator.symbolic.simplify import OpCount, count_ops
from generator.symbolic.trig import TRIG_ARGS, TRIG_COS, TRIG_SIN, hoist_trig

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


def real_context(real) -> dict[str, str | int]:
    """What the C needs of its real type (a name, or a :class:`CConfig`): the name, the
    literal and math-function suffixes, the largest finite value, and how many of it a
    vector holds per double (the padding of the vector trig, ``SG_TRIG_WIDTH``)."""
    real = getattr(real, "real", real)
    if real not in REAL_TYPES:
        raise SpacegenError(f"unknown C real type {real!r} (expected {' or '.join(REAL_TYPES)})")
    single = real == "float"
    return {"real": real, "lsuf": "f" if single else "", "fsuf": "f" if single else "",
            "real_max": "FLT_MAX" if single else "DBL_MAX", "lanes_per_double": 2 if single else 1}


def math_names(real: str) -> dict[str, str]:
    """The C math functions of ``real`` (``sinf`` for float) as :func:`printer.renamer` fields."""
    return printer.function_names("", **{n: n + real_context(real)["fsuf"] for n in printer.function_names("")})


BATCH_BLOCK = 16
"""States per block of the batch functions (``<NAME>_BATCH_BLOCK``, which a build may set):
their stack holds the block's trig arrays, 3 x (number of sin/cos arguments) x block doubles."""


BATCH_ALIGN_FROM = 256
"""From this many states on, a batch function cuts its first block short so that the others
start on a cache line (``<NAME>_BATCH_ALIGN_FROM``, which a build may set; 0: never).  Below
it, the short block would cost more than the alignment gives."""


SCHEDULES = ("fewest-live", "depth-first", "program")
"""The statement orders of :class:`CConfig`."""


@dataclass(frozen=True)
class CConfig:
    """Options of the C target."""

    restrict: bool = True
    real: str = "double"
    """The C type of every real (:data:`REAL_TYPES`)."""
    schedule: str = "fewest-live"
    """Statement order: ``fewest-live`` (few values alive at once: the fewest register
    spills), ``depth-first`` (each value just before its first use) or ``program`` (the
    order of expansion)."""


class Statement(NamedTuple):
    """One line of a function body, ``const double lhs = rhs;`` or, with ``output`` (array
    name, component), the store ``lhs = rhs;`` of an output value or a trig argument: the printer's template
    text in a :class:`CFunction`, the C once :func:`laid_out` (the templates break the lines)."""

    lhs: str
    rhs: str
    output: tuple[str, int] | None = None


@dataclass
class CFunction:
    name: str
    doc: str
    params: list[dict]
    body: list[Statement]
    unused: list[str]
    ops: OpCount
    outputs: list[dict]
    pre: list[Statement] = field(default_factory=list)
    """Assignments the trig arguments read, computed before the trig block."""
    trig: list[Statement] = field(default_factory=list)
    """The stores of the trig block's arguments, ``sg_x[k]``: ``sg_s[k]``, ``sg_c[k]`` are their sin, cos."""
    pre_in_body: list[Statement] = field(default_factory=list)
    """The ``pre`` assignments that the body reads too (the batch form computes them in both loops)."""
    names: dict[str, str] = field(default_factory=dict)
    """The fields of the templates other than the arrays: the temporaries and the math functions."""


STATEMENT_PARTS = ("pre", "trig", "pre_in_body", "body")


def _c_function(model: Model, fn: Function, pr: printer.Printer,
                config: CConfig = CConfig(), trig_memo: dict | None = None, early_stores: bool = True) -> CFunction:
    """The function's statements as template text; ``early_stores``: each output value
    stored right after the last statement it reads (otherwise all at the end), the
    statement order chosen for it."""
    require_inputs_only(fn, model.source)
    if config.schedule not in SCHEDULES:
        raise SpacegenError(f"unknown C statement schedule {config.schedule!r}")
    assignments, _ = emission_order(fn, config.schedule, early_stores=early_stores)
    used = fn.used_symbols()
    params, unused = [], []
    for a in fn.inputs:
        params.append({"name": a.name, "const": True, "size": a.size, "doc": a.doc})
        if not any(s in used for s in a.symbols):
            unused.append(a.name)
    outputs = []
    for a in fn.outputs:
        params.append({"name": a.name, "const": False, "size": a.size, "doc": a.doc})
        outputs.append({"name": a.name, "size": a.size})
    trig = hoist_trig(assignments, fn.outputs, key=pr.sort_key, memo=trig_memo)
    # numbered as written: the assignments the trig arguments read come first
    names = {lhs.name: f"t{k}" for k, (lhs, _) in enumerate([*trig.pre, *trig.assignments])}

    def printed(pairs):
        return [Statement(names[lhs.name], pr(rhs)) for lhs, rhs in pairs]

    stores: dict[int, list[Statement]] = {}
    for a, points in zip(trig.outputs, store_points(trig.assignments, trig.outputs)):
        for k, (e, at) in enumerate(zip(a.symbols, points)):
            at = at if early_stores else len(trig.assignments) - 1
            stores.setdefault(at, []).append(Statement(printer.element(a.name, k), pr(e), (a.name, k)))
    body = list(stores.get(-1, []))
    for k, st in enumerate(printed(trig.assignments)):
        body.append(st)
        body.extend(stores.get(k, []))
    pre = printed(trig.pre)
    in_body = {names[n] for n in trig.pre_read_by_body()}
    args = [Statement(printer.element(TRIG_ARGS, k), pr(x), (TRIG_ARGS, k)) for k, x in enumerate(trig.args)]
    return CFunction(fn.name, fn.doc, params, body, unused, count_ops(fn), outputs, pre, args,
                     [a for a in pre if a.lhs in in_body], {**math_names(config.real), **names})


def laid_out(cf: CFunction, arrays: dict[str, printer.Elements] | None = None) -> dict[str, list[Statement]]:
    """The C of the statements of ``cf``, by part (:data:`STATEMENT_PARTS`), each array's
    elements written by its ``arrays`` entry (else ``name[k]``)."""
    rename = printer.renamer({**cf.names, **(arrays or {})})
    return {part: [Statement(rename(st.lhs), rename(st.rhs), st.output) for st in getattr(cf, part)]
            for part in STATEMENT_PARTS}


def scalar_function(cf: CFunction) -> CFunction:
    """``cf`` with its statements in C, as the scalar function writes them."""
    return replace(cf, **laid_out(cf))


def batch_function(cf: CFunction, entry: registry.Entry) -> dict:
    """The batch form of a function: its statements with every array read and written
    component-major (:data:`registry.BATCH_LAYOUT`): component i of state ``s`` of an
    argument at ``X[i*N + s]``, that of lane ``j`` of a trig array at ``sg_c[i*nb + j]``,
    in two loops over a block of states: the trig arguments, then the algebra."""
    arrays = {p["name"]: printer.Elements(p["name"], "N", "s") for p in cf.params}
    arrays.update({n: printer.Elements(n, "nb", "j") for n in (TRIG_ARGS, TRIG_SIN, TRIG_COS)})
    return {
        "name": cf.name,
        "entry": entry,
        "unused": cf.unused,
        "ops": cf.ops,
        "lead": lead_array(cf),
        "load_bound": load_bound(cf),
        **laid_out(cf, arrays),
    }


def lead_array(cf: CFunction) -> str:
    """The array argument with the most components (the first of them), among the outputs
    and the inputs the function reads: the batch form aligns its blocks to its rows."""
    arrays = [p for p in cf.params if not (p["const"] and p["name"] in cf.unused)]
    return max(arrays, key=lambda p: p["size"])["name"]


def load_bound(cf: CFunction) -> bool:
    """Whether the function reads at least as many components as it writes: aligned to a
    cache line, such a batch form is faster also where its rows share cache sets, one that
    writes more is slower there (body_poses at n = 1024; BENCHMARKS.md, "The batch target:
    levers tried")."""
    read = sum(p["size"] for p in cf.params if p["const"] and p["name"] not in cf.unused)
    return read >= sum(p["size"] for p in cf.params if not p["const"])


def array_sizes(model: Model) -> list[dict]:
    """``{macro, value}`` of every output of every registry entry whose size the model
    fixes (the flight loop's depends on its step count)."""
    return [{"macro": registry.size_macro(e, a), "value": a.length(model)} for e, a in registry.sized_outputs()]


def render(model: Model, functions: dict[str, Function], config: CConfig = CConfig(),
           extra_docs: dict | None = None, *, pr: printer.Printer | None = None,
           progress=None) -> dict[str, str]:
    """``{filename: text}`` for the header and the source of ``model`` (``pr``: a printer
    to share with other targets; ``progress`` is told each function's name)."""
    if pr is None or pr.suffix != real_context(config.real)["lsuf"]:
        pr = SpacegenCPrinter(config.real)
    say = progress or (lambda step: None)
    cfuncs, trig_memo = [], {}
    for fn in functions.values():
        say(fn.name)
        cfuncs.append(scalar_function(_c_function(model, fn, pr, config, trig_memo)))
    say("files")
    # the batch forms store their outputs at the end, a store being to a row 8n bytes from
    # the next (stored early, body_poses' batch was 15% slower at n = 1024; the scalar
    # function 9% faster, with a third fewer stack accesses)
    batch = [batch_function(_c_function(model, functions[e.name], pr, config, trig_memo, early_stores=False), e)
             for e in registry.entries("expression", batch=True) if e.name in functions]
    env = environment()
    ctx = {
        "model": model,
        "prefix": model.name,
        "PREFIX": model.name.upper(),
        "version": __version__,
        "symengine_version": se.__version__,
        "functions": cfuncs,
        "coordinates": list(model.coordinates),
        "parameters": [{"name": n, "default": float_literal(v, pr.suffix)} for n, v in model.parameters],
        "bodies": [b.name for b in model.bodies],
        "restrict": "restrict " if config.restrict else "",
        "docs": extra_docs or {},
        "sizes": array_sizes(model),
        **real_context(config),
        "batch": batch,
        "batch_block": BATCH_BLOCK,
        "batch_align_from": BATCH_ALIGN_FROM,
        "dims": registry.dims(model),
        "pairs": registry.entries("pair"),
        "entry": registry.get,
    }
    return {
        f"{model.name}.h": env.get_template("c/header.h.jinja").render(ctx),
        f"{model.name}.c": env.get_template("c/source.c.jinja").render(ctx),
    }
