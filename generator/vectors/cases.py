"""The cases of the test vectors: seeded inputs of every registry function at each of
:data:`SCALES`, and a few edge cases, with the outputs :mod:`generator.vectors.expected`
computes for them."""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from generator import algebra as A
from generator import registry
from generator.model import Model
from generator.reference import State
from generator.reference_integrators import constant_acceleration
from generator.registry import ROTATION, Entry
from generator.rotations import random_rotation
from generator.vectors.expected import TRIES, expected, momentum_cancellation, reference_of, system_condition
from generator.vectors.measure import tolerance

SEED = 15
FORMAT = "spacegen-vectors-1"
NSTEPS = 2
"""Steps of every ``simulate`` case."""
STATES_PER_SCALE = 2
"""Random states per scale and function (the neutral scale has one state; a function whose
arrays grow with its step count, ``simulate``, whose inputs are largest, one per scale)."""
DIGITS = 10
"""Significant digits of the random inputs (they are exact in the files), but for rotation
matrices, which keep every digit so that they stay orthonormal to rounding."""

@dataclass(frozen=True)
class Scale:
    """The size of the random inputs of one group of cases."""

    name: str
    q: float
    """q uniform in [-q, q] (rad or m)."""
    qd: float
    """Standard deviations of qd, qdd, the trunk twist entries and the trunk position."""
    qdd: float
    twist: float
    position: float
    p_spread: float
    """Parameters: default * (1 + p_spread * uniform(-1, 1))."""
    dt: float
    """Step of the integrators (s)."""


SCALES = (
    Scale("neutral", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01),
    Scale("small", 0.1, 0.2, 0.5, 0.1, 0.1, 0.05, 0.001),
    Scale("unit", math.pi, 2.0, 5.0, 1.0, 1.0, 0.2, 0.1),
    Scale("large", 3 * math.pi, 10.0, 30.0, 10.0, 3.0, 0.5, 0.02),
)
EDGE = "edge"
"""The scale name of the edge cases (bad index, refused centre, bad method)."""
SCALE_NAMES = tuple(s.name for s in SCALES) + (EDGE,)


@dataclass(frozen=True)
class Case:
    """One call: ``inputs`` by argument name in C order (flat float arrays, floats and
    ints), ``outputs`` by name (the ``out`` and ``inout`` arrays after the call),
    ``returns`` the status (None for a void function)."""

    scale: str
    inputs: dict[str, Any]
    outputs: dict[str, np.ndarray]
    returns: int | None = None
    cond: float | None = None
    """The 2-norm condition number of the trunk system A at the case's (initial) q and p,
    for the functions that solve it (:attr:`generator.registry.Entry.solves_trunk`)."""
    cancel: float | None = None
    """simulate: the angular momentum about the centre of mass in its rows is the
    difference h_O - c x p of terms that can be far larger than it (a heavy body far from
    the inertial origin, moving); the largest ratio over the rows of |h_O| + |c| |p| to
    the scale h's error is measured against.  Its rounding is relative to those terms."""

    def tolerance(self, function: str, real: str) -> float:
        return tolerance(function, real, self.cond, self.cancel)


@dataclass(frozen=True)
class Vectors:
    model: Model
    seed: int
    cases: dict[str, tuple[Case, ...]]
    """By registry entry name, in registry order."""


# ------------------------------------------------------------------ inputs

def _state(model: Model, scale: Scale, rng: np.random.Generator) -> State:
    if scale.name == "neutral":
        return State.neutral(model)
    R = random_rotation(rng)
    M01 = A.pose(R, rng.normal(size=3) * scale.position)
    nq = model.nq
    p = model.default_parameters()
    if len(p):
        p = p * (1.0 + scale.p_spread * rng.uniform(-1, 1, size=p.shape))
    return State(M01, rng.normal(size=6) * scale.twist, rng.uniform(-scale.q, scale.q, nq),
                 rng.normal(size=nq) * scale.qd, rng.normal(size=nq) * scale.qdd, p)


def _limb(arg, model: Model, st: State, dt: float, nsteps: int) -> np.ndarray:
    """(q, qd, qdd) samples of the constant-acceleration motion from ``st``, as ``arg`` holds
    them: per step, its start (one sample) or its start, middle and end (three)."""
    per_step = registry.evaluate(arg.size, model, nq=1, nsteps=1) // 3
    times = []
    for k in range(nsteps):
        times += [k * dt] if per_step == 1 else [k * dt, (k + 0.5) * dt, (k + 1) * dt]
    return np.concatenate([np.concatenate(constant_acceleration(st.q, st.qd, st.qdd, t)) for t in times]
                          + [np.zeros(0)])


def _inputs(entry: Entry, model: Model, scale: Scale, rng: np.random.Generator, k: int) -> dict[str, Any]:
    st = _state(model, scale, rng)
    nb = len(model.bodies)
    pair = tuple(int(i) for i in rng.choice(nb, 2, replace=False)) if nb > 1 else (0, 0)
    nsteps = NSTEPS
    values: dict[str, Any] = {
        "M01": st.M01.ravel(), "W01": np.asarray(st.W01, float), "q": st.q, "qd": st.qd, "qdd": st.qdd,
        "p": np.asarray(st.p, float), "dt": scale.dt, "u": st.qdd,
        "x": np.concatenate([st.M01[:3].ravel(), st.W01, st.q, st.qd]),
        "a": pair[0], "b": pair[1], "method": k % len(registry.METHODS), "nsteps": nsteps,
    }
    out: dict[str, Any] = {}
    for arg in entry.inputs:
        if arg.name == "limb":
            out[arg.name] = _limb(arg, model, st, scale.dt, nsteps if "nsteps" in arg.size else 1)
        elif arg.name in values:
            out[arg.name] = values[arg.name]
        elif arg.default is not None:
            out[arg.name] = arg.default
        else:
            raise ValueError(f"vectors: no test input for argument {arg.name} of {entry.name}")
    return {k: _short(k, v) for k, v in out.items()}


def _round(x: np.ndarray) -> np.ndarray:
    return np.array([float(f"{v:.{DIGITS}g}") for v in np.ravel(x)])


def _short(name: str, v):
    """``v`` to :data:`DIGITS` digits, but for the rotation blocks of M01 and x."""
    if isinstance(v, (int, np.integer)):
        return int(v)
    if np.ndim(v) == 0:
        return float(_round(np.array([v]))[0])
    r = _round(v)
    if name in ("M01", "x"):
        r[list(ROTATION)] = np.ravel(v)[list(ROTATION)]
    return r


def _case(entry: Entry, model: Model, scale: str, ins) -> Case:
    rc, out = expected(entry, model, ins)
    return Case(scale, ins, out, rc, system_condition(entry, model, ins), momentum_cancellation(entry, model, ins, out))


def _edge_case(entry: Entry, model: Model, ins) -> Case:
    """The edge case at ``ins``, to DIGITS digits as the random inputs (which it leaves as they are)."""
    return _case(entry, model, EDGE, {k: _short(k, v) for k, v in ins.items()})


def _random_case(entry: Entry, model: Model, scale: Scale, rng, k: int) -> Case:
    ref = reference_of(entry)
    for _ in range(TRIES):
        ins = _inputs(entry, model, scale, rng, k)
        case = _case(entry, model, scale.name, ins)
        if scale.name == "neutral" or ref.robust is None or ref.robust(model, ins, case.outputs):
            return case
    if ref.fallback is None:
        raise ValueError(f"vectors: no robust case of {entry.name} in {TRIES} draws")
    return _case(entry, model, scale.name, ref.fallback(ins))


def _edge_cases(entry: Entry, model: Model, rng, cases: list[Case]) -> list[Case]:
    """The edge cases of ``entry`` after ``cases``: each of its
    :attr:`~generator.registry.Entry.edge` values on unit-scale inputs (a body index out of
    range, a method that does not exist), then its reference's extra ones
    (:attr:`~generator.vectors.expected.Reference.extra`: isa's translation, a centre refused
    by cond_max)."""
    def draw():
        return _inputs(entry, model, SCALES[2], rng, 0)

    edge = []
    for name, value in entry.edge:
        ins = draw()
        ins[name] = value if isinstance(value, int) else registry.evaluate(value, model)
        edge.append(_edge_case(entry, model, ins))
    extra = reference_of(entry).extra
    if extra is not None:
        edge += extra(model, draw, lambda ins: _edge_case(entry, model, ins), cases + edge)
    return edge


def entry_cases(entry: Entry, model: Model, seed: int = SEED) -> tuple[Case, ...]:
    """The cases of one registry entry: one neutral, STATES_PER_SCALE per other scale, the edge ones."""
    rng = np.random.default_rng([seed, zlib.crc32(entry.name.encode())])
    stepped = any("nsteps" in a.size for a in entry.args)
    cases, k = [], 0
    for scale in SCALES:
        for _ in range(1 if scale.name == "neutral" or stepped else STATES_PER_SCALE):
            cases.append(_random_case(entry, model, scale, rng, k))
            k += 1
    return tuple(cases + _edge_cases(entry, model, rng, cases))


def seeded_cases(entry: Entry, model: Model, n: int, seed: int) -> tuple[Case, ...]:
    """``n`` random cases of ``entry``: the neutral pose, then the small, unit and large
    scales in turn (``spacegen verify``'s states)."""
    rng = np.random.default_rng([seed, zlib.crc32(entry.name.encode())])
    return tuple(_random_case(entry, model, SCALES[0] if k == 0 else SCALES[1 + (k - 1) % 3], rng, k)
                 for k in range(n))


def make(model: Model, seed: int = SEED) -> Vectors:
    """The vectors of every registry entry for ``model``.  (On one BLAS thread: the
    products are 4x4, which more threads only slow down.)"""
    with threadpool_limits(1):
        return Vectors(model, seed, {e.name: entry_cases(e, model, seed) for e in registry.ENTRIES})
