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
from typing import Any, Callable

import numpy as np

from generator import registry
from generator.model import Model
from generator.registry import Entry

FLOOR = 0.1
"""A part's scale is at least this fraction of the largest expected value of its output."""

TOLERANCE: dict[str, dict[str, float]] = {
    "double": {e.name: 1e-12 for e in registry.ENTRIES},
    "float": {
        "trunk_acc": 5e-5, "trunk_system": 2e-5, "composite": 2e-5, "momentum": 2e-5, "com": 1e-5,
        "body_poses": 1e-5, "body_kinematics": 5e-5, "isa": 5e-5, "acc_centre": 1e-4,
        "taylor2_step": 1e-4, "rk4_step": 5e-5, "ode": 5e-5, "ode_rk4": 5e-5, "simulate": 2e-4,
    },
}
"""Largest relative error (as :func:`errors` measures it) per function and real type of the C;
docs/verification.md gives the measurements they rest on.  A case of a function that solves
the trunk system may have a larger one, :func:`tolerance`."""
EPS = {"double": 2.0 ** -52, "float": 2.0 ** -23}
COND_FACTOR = 10.0
"""Solving the 6x6 trunk system loses up to its condition number's worth of digits, in any
algorithm: a case's tolerance is at least COND_FACTOR * cond(A) * eps."""
SOLVES = ("trunk_acc", "taylor2_step", "rk4_step", "ode", "ode_rk4", "simulate")
"""The functions that solve the trunk system, directly or through trunk_acc."""


def tolerance(function: str, real: str, cond: float | None = None, cancel: float | None = None) -> float:
    """The tolerance of a case of ``function`` in the C's ``real`` type; ``cond``: the
    condition number of the case's trunk system, for the functions of :data:`SOLVES`;
    ``cancel``: how many times larger than an output's scale the terms are that it is the
    difference of (see :class:`generator.vectors.cases.Case`)."""
    return max([TOLERANCE[real][function], *(COND_FACTOR * f * EPS[real] for f in (cond, cancel) if f is not None)])


ROTATION = (0, 1, 2, 4, 5, 6, 8, 9, 10)
"""The rotation block's entries in a pose's 12 or 16 row-major values."""
_TRA = (3, 7, 11)
_POSE = (16, (ROTATION, _TRA, (12, 13, 14, 15)))
_ROWS = (12, (ROTATION, _TRA))
_TWIST = (6, ((0, 1, 2), (3, 4, 5)))
_WHOLE = None


def _triangle(n: int, group: Callable[[int, int], int], groups: int):
    iu = list(zip(*np.triu_indices(n)))
    return (len(iu), tuple(tuple(k for k, (r, c) in enumerate(iu) if group(int(r), int(c)) == g)
                           for g in range(groups)))


_SYSTEM = _triangle(6, lambda r, c: 0 if c < 3 else (1 if r < 3 else 2), 3)
"""A's upper triangle: the inertia I_O, the coupling m skew3(c), the mass block m 1."""
_JSTAR = _triangle(4, lambda r, c: 0 if c < 3 else (1 if r < 3 else 2), 3)
"""J*'s upper triangle: int x x^T dm, m c, m."""


def _state_layout(model: Model):
    """x: the pose's rotation and translation, the twist (one part, as W01'), q, qd."""
    nq = model.nq
    return (registry.nx(model), (ROTATION, _TRA, tuple(range(12, 18)), tuple(range(18, 18 + nq)),
                                 tuple(range(18 + nq, 18 + 2 * nq))))


_ROW = (registry.SIM_COLUMNS, (ROTATION, _TRA, (12, 13, 14), (15, 16, 17), (18, 19, 20), (21, 22, 23)))

LAYOUTS: dict[tuple[str, str], Any] = {
    ("trunk_acc", "dW01"): _WHOLE, ("trunk_system", "A"): _SYSTEM, ("trunk_system", "b"): _TWIST,
    ("composite", "Jstar"): _JSTAR, ("momentum", "Gamma"): _TWIST, ("com", "com"): _WHOLE,
    ("com", "vcom"): _WHOLE, ("body_poses", "M0i"): _POSE, ("body_kinematics", "M1i"): _ROWS,
    ("body_kinematics", "W1i"): _TWIST, ("body_kinematics", "H1i"): _ROWS,
    ("isa", "out"): (8, ((0, 1, 2), (3, 4, 5, 6), (7,))), ("acc_centre", "out"): (4, ((0, 1, 2), (3,))),
    ("taylor2_step", "M01_next"): _POSE, ("taylor2_step", "W01_next"): _TWIST,
    ("rk4_step", "M01_next"): _POSE, ("rk4_step", "W01_next"): _TWIST,
    ("ode", "xdot"): _state_layout, ("ode_rk4", "x_next"): _state_layout,
    ("simulate", "M01"): _POSE, ("simulate", "W01"): _TWIST, ("simulate", "out"): _ROW,
}
"""How each output splits into parts: (block size, index groups within a block), repeated
over the blocks (one per body, per row); None: one part.  W01' is one part: its angular
half comes out of the coupled 6x6 system, whose rounding follows the whole of it."""


def checked_outputs(entry: Entry) -> tuple[registry.Arg, ...]:
    """The arrays a call writes: its ``out`` and ``inout`` arguments."""
    return tuple(a for a in entry.args if a.kind in ("out", "inout"))


def part_ids(entry: Entry, arg_name: str, model: Model, **scalars: int) -> np.ndarray:
    """The part of each element of output ``arg_name`` of ``entry`` (0, 1, ...)."""
    n = entry.arg(arg_name).length(model, **scalars)
    layout = LAYOUTS[(entry.name, arg_name)]
    if callable(layout):
        layout = layout(model)
    if layout is None:
        return np.zeros(n, dtype=int)
    block, groups = layout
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
