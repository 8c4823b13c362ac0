"""The test vectors as JSON, ``<name>_vectors.json``, for tests in other languages (its
layout: docs/verification.md)."""

from __future__ import annotations

import json
import math

import numpy as np

from generator import __version__, registry
from generator.vectors import (
    COND_FACTOR,
    EPS,
    FLOOR,
    FORMAT,
    NSTEPS,
    SCALES,
    TOLERANCE,
    Vectors,
    checked_outputs,
    part_ids,
)


def _number(x):
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _value(v):
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return int(v)
    if np.ndim(v) == 0:
        return _number(v)
    return [_number(x) for x in np.ravel(v)]


def _document(vec: Vectors) -> dict:
    model = vec.model
    functions = []
    for entry in registry.ENTRIES:
        cases = vec.cases[entry.name]
        functions.append({
            "name": entry.name,
            "c_name": f"{model.name}_{entry.name}",
            "doc": entry.doc,
            "returns": entry.returns,
            "args": [{"name": a.name, "kind": a.kind, "size": a.length(model, nsteps=NSTEPS) if a.is_array else 1,
                      "doc": a.doc} for a in entry.args],
            "parts": {a.name: [int(i) for i in part_ids(entry, a.name, model, nsteps=NSTEPS)]
                      for a in checked_outputs(entry)},
            "tolerance": {real: TOLERANCE[real][entry.name] for real in TOLERANCE},
            "cases": [{"scale": c.scale,
                       "inputs": {k: _value(v) for k, v in c.inputs.items()},
                       "outputs": {k: _value(v) for k, v in c.outputs.items()},
                       **({"returns": c.returns} if c.returns is not None else {}),
                       "tolerance": {real: c.tolerance(entry.name, real) for real in TOLERANCE}} for c in cases],
        })
    return {
        "format": FORMAT,
        "generator": f"spacegen {__version__}",
        "model": model.name,
        "model_sha256": model.sha256,
        "seed": vec.seed,
        "dims": registry.dims(model),
        "coordinates": list(model.coordinates),
        "parameters": list(model.parameter_names),
        "bodies": [b.name for b in model.bodies],
        "scales": [dict(vars(s)) for s in SCALES],
        "floor": FLOOR,
        "cond_factor": COND_FACTOR,
        "eps": EPS,
        "functions": functions,
    }


def to_json(vec: Vectors) -> str:
    """``<name>_vectors.json``: one function per block, one case per line (docs/verification.md)."""
    doc = _document(vec)
    functions = doc.pop("functions")
    head = json.dumps(doc, indent=1)[:-2]
    blocks = []
    for f in functions:
        cases = f.pop("cases")
        fields = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in f.items())
        lines = ",\n".join("   " + json.dumps(c) for c in cases)
        blocks.append(" {\n" + fields + ',\n  "cases": [\n' + lines + "\n  ]\n }")
    return head + ',\n "functions": [\n' + ",\n".join(blocks) + "\n ]\n}\n"


def render(model, vec: Vectors) -> dict[str, str]:
    """``{<name>_vectors.json: text}``."""
    return {f"{model.name}_vectors.json": to_json(vec)}
