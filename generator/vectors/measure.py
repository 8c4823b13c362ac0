"""The error measure of the verification kit: the parts of every output, the error of an
output against its expected values, and the tolerances.

An output element's error is ``|got - expected| / s``, where ``s`` is the largest
``|expected|`` of the element's part (:func:`part_ids`: a homogeneous group of entries such
as the rotation block of a pose or the angular half of a twist), at least :data:`FLOOR`
times the largest ``|expected|`` of the whole output, or 1 when both are 0.  The self-test
program (templates/c/selftest.c.jinja, ``sg_compare``) computes the same.
"""

from __future__ import annotations

import math

import numpy as np

from generator import registry
from generator.model import Model
from generator.registry import Entry

FLOOR = 0.1
"""A part's scale is at least this fraction of the largest expected value of its output."""

DOUBLE_TOL = 1e-12
"""The largest relative error of every function in double."""
TOLERANCE: dict[str, dict[str, float]] = {
    "double": {e.name: DOUBLE_TOL for e in registry.ENTRIES},
    "float": {e.name: e.float_tol for e in registry.ENTRIES},
}
"""Largest relative error (as :func:`errors` measures it) per function and real type of the C
(:attr:`generator.registry.Entry.float_tol`).  A case of a function that solves the trunk
system may have a larger one, :func:`tolerance`."""
EPS = {"double": 2.0 ** -52, "float": 2.0 ** -23}
COND_FACTOR = 10.0
"""Solving the 6x6 trunk system loses up to its condition number's worth of digits, in any
algorithm: a case's tolerance is at least COND_FACTOR * cond(A) * eps."""


def tolerance(function: str, real: str, cond: float | None = None, cancel: float | None = None) -> float:
    """The tolerance of a case of ``function`` in the C's ``real`` type; ``cond``: the
    condition number of the case's trunk system, for the functions that solve it
    (:attr:`generator.registry.Entry.solves_trunk`); ``cancel``: how many times larger than
    an output's scale the terms are that it is the difference of (see
    :class:`generator.vectors.cases.Case`)."""
    return max([TOLERANCE[real][function], *(COND_FACTOR * f * EPS[real] for f in (cond, cancel) if f is not None)])


def checked_outputs(entry: Entry) -> tuple[registry.Arg, ...]:
    """The arrays a call writes: its ``out`` and ``inout`` arguments."""
    return tuple(a for a in entry.args if a.kind in ("out", "inout"))


def part_ids(entry: Entry, arg_name: str, model: Model, **scalars: int) -> np.ndarray:
    """The part of each element of output ``arg_name`` of ``entry`` (0, 1, ...), from its
    :attr:`~generator.registry.Arg.parts`."""
    arg = entry.arg(arg_name)
    if arg.parts is None:
        raise ValueError(f"vectors: {entry.name}.{arg_name} is not an output")
    n = arg.length(model, **scalars)
    if not arg.parts.block:
        return np.zeros(n, dtype=int)
    block, groups = arg.parts.indices(model)
    groups = [g for g in groups if g]           # q and qd of a model without joints
    ids = np.full(block, -1)
    for g, idx in enumerate(groups):
        ids[list(idx)] = g
    if (ids < 0).any() or n % block:
        raise ValueError(f"vectors: the parts of {entry.name}.{arg_name} do not tile its {n} values")
    return np.concatenate([ids + k * len(groups) for k in range(n // block)] + [np.zeros(0, int)]).astype(int)


def scales(expected: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """The scale of each element (see the module doc): its part's largest finite
    ``|expected|``, at least FLOOR times the output's, 1 where both are 0."""
    mag = np.where(np.isfinite(expected), np.abs(expected), 0.0)
    floor = FLOOR * mag.max() if len(mag) else 0.0
    scale = np.empty_like(mag)
    for p in np.unique(parts):
        s = max(mag[parts == p].max(), floor)
        scale[parts == p] = s if s > 0 else 1.0
    return scale


def errors(got, expected, parts: np.ndarray) -> tuple[float, float, int]:
    """(largest relative error, largest absolute error, index of the largest relative) of
    ``got`` against ``expected`` with the element parts ``parts`` (see the module doc).
    An expected NaN must be NaN and an expected infinity the same infinity (else the
    error is infinite); NaN where a number is expected is an infinite error."""
    got, exp = np.asarray(got, float).ravel(), np.asarray(expected, float).ravel()
    if got.shape != exp.shape:
        return math.inf, math.inf, 0
    finite = np.isfinite(exp)
    with np.errstate(invalid="ignore"):
        d = np.where(finite, np.abs(got - exp), np.where((np.isnan(exp) & np.isnan(got)) | (exp == got), 0.0, np.inf))
    d = np.where(np.isnan(d), np.inf, d)
    if not len(d):
        return 0.0, 0.0, 0
    rel = d / scales(exp, parts)
    k = int(np.argmax(rel))
    return float(rel[k]), float(d.max()), k
