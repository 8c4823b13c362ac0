"""C target of the self-test: ``<name>_selftest.c``, one C99 program with the test vectors
of :mod:`generator.vectors` embedded, which calls every function of the registry on them
and reports its errors (templates/c/selftest.c.jinja; docs/verification.md).
"""

from __future__ import annotations

import math

import numpy as np

from generator import __version__, registry
from generator.emit.base import environment
from generator.emit.c import CConfig, float_literal, real_context
from generator.model import Model
from generator.vectors import COND_FACTOR, FLOOR, NSTEPS, SCALE_NAMES, Vectors, checked_outputs, part_ids

_SCALAR_TYPES = {"int": "int", "long": "long"}


FLT_MIN = float(np.finfo(np.float32).tiny)


def real_literal(x: float, real: str, suffix: str) -> str:
    """A C literal of type ``real`` for ``x``, NaN and infinities included.  In float, values
    below the smallest normal float (rounding noise of a zero, 1e-50 say) are 0: the
    compiler would refuse them, or make them subnormals that some FPUs flush to zero."""
    if math.isnan(x):
        return f"({real})NAN"
    if math.isinf(x):
        return f"({real})INFINITY" if x > 0 else f"-({real})INFINITY"
    if real == "float" and abs(x) < FLT_MIN:
        x = 0.0
    return float_literal(float(x), suffix)


def _rows(cases, key: str, name: str, lit) -> list[list[str]]:
    return [[lit(x) for x in np.ravel(getattr(c, key)[name])] for c in cases]


def _function(entry: registry.Entry, model: Model, vec: Vectors, reals: dict) -> dict:
    """The template's view of one entry: its data tables (``sg_<function>_<arg>``, the
    expected ones ``..._exp``), how each argument is passed to the scalar function
    (``row``: case c's, ``buffer``: the output buffer, ``null``) and to the batch one
    (``first``: the first case's scalar, ``soa``: the component-major copy, ``null``),
    and its checked outputs."""
    cases = vec.cases[entry.name]
    lit = lambda x: real_literal(x, reals["real"], reals["lsuf"])  # noqa: E731
    data, args = [], []
    for a in entry.args:
        n = a.length(model, nsteps=NSTEPS) if a.is_array else 1
        if not a.is_array:
            rows = [str(int(c.inputs[a.name])) if a.kind in _SCALAR_TYPES else lit(c.inputs[a.name]) for c in cases]
            data.append({"name": a.name, "scalar": True, "ctype": _SCALAR_TYPES.get(a.kind, reals["real"]),
                         "rows": rows})
            args.append({"name": a.name, "pass": "row"})
        elif a.kind == "in":
            if n:
                data.append({"name": a.name, "scalar": False, "ctype": reals["real"], "size": n,
                             "rows": _rows(cases, "inputs", a.name, lit)})
            args.append({"name": a.name, "pass": "row" if n else "null"})
        else:
            if a.kind == "inout":
                data.append({"name": a.name, "scalar": False, "ctype": reals["real"], "size": n,
                             "rows": _rows(cases, "inputs", a.name, lit)})
            data.append({"name": a.name + "_exp", "scalar": False, "ctype": reals["real"], "size": n,
                         "rows": _rows(cases, "outputs", a.name, lit)})
            args.append({"name": a.name, "pass": "buffer"})
    soa, offset, batch_args = [], 0, []
    for a in entry.args:
        n = a.length(model, nsteps=NSTEPS) if a.is_array else 0
        if n:
            soa.append({"name": a.name, "kind": a.kind, "size": n, "offset": offset})
            offset += n * len(cases)
        batch_args.append({"name": a.name, "pass": "soa" if n else "null" if a.is_array else "first"})
    outs = []
    for a in checked_outputs(entry):
        parts = part_ids(entry, a.name, model, nsteps=NSTEPS)
        outs.append({"name": a.name, "inout": a.kind == "inout", "size": len(parts),
                     "parts": [str(int(p)) for p in parts], "nparts": int(parts.max()) + 1})
    return {
        "name": entry.name, "ncases": len(cases), "returns": entry.returns != "void",
        "statuses": [str(c.returns) for c in cases], "scales": [str(SCALE_NAMES.index(c.scale)) for c in cases],
        "tols": [float_literal(c.tolerance(entry.name, reals["real"]), reals["lsuf"]) for c in cases],
        "data": data, "args": args, "outs": outs,
        "batch": entry.batch, "scalars": [a.name for a in entry.args if not a.is_array], "soa": soa,
        "batch_args": batch_args, "pool": offset if entry.batch else 0,
    }


def render(model: Model, vec: Vectors, config: CConfig = CConfig()) -> dict[str, str]:
    """``{<name>_selftest.c: text}`` for the C of ``config``'s real type."""
    reals = real_context(config)
    functions = [_function(e, model, vec, reals) for e in registry.ENTRIES]
    ctx = {
        "nchecks": len(functions) + sum(f["batch"] for f in functions),
        "pool": max(f["pool"] for f in functions),
        "model": model, "prefix": model.name, "version": __version__, "seed": vec.seed,
        "ncases": sum(f["ncases"] for f in functions), "scale_names": SCALE_NAMES,
        "floor": float_literal(FLOOR, reals["lsuf"]), "cond_factor": f"{COND_FACTOR:g}", "functions": functions,
        "max_parts": max(o["nparts"] for f in functions for o in f["outs"]), **reals,
    }
    return {f"{model.name}_selftest.c": environment().get_template("c/selftest.c.jinja").render(ctx)}
