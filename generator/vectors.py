"""Test vectors of every generated function, computed by the numeric reference.

For each entry of :mod:`generator.registry`, seeded :class:`Case` s at each of
:data:`SCALES` (the neutral pose, then small, unit and large joint motion, trunk
twist and position, parameter spread and step), plus a few edge cases: a bad body
index, a refused acceleration centre, a bad method.  Every case holds the entry's
inputs in C order and the outputs the reference computes for them, never the
generated code's:

- expression functions: :func:`generator.reference.evaluate`;
- ``isa`` and ``acc_centre``: the relative motion of the two bodies from
  :func:`generator.reference.kinematics` (docs/math.md, "Composition along a chain")
  and the formulas of docs/math.md's kinematic analysis, in numpy;
- integrators: :mod:`generator.reference_integrators` over the reference's ``trunk_acc``.

They feed ``<name>_selftest.c`` (:mod:`generator.emit.selftest`), ``<name>_vectors.json``
(:func:`to_json`) and ``spacegen verify``, which all measure errors as :func:`errors` does:
per output element, ``|got - expected| / s``, where ``s`` is the largest ``|expected|``
of the element's part (:func:`part_ids`: a homogeneous group of entries such as the
rotation block of a pose or the angular half of a twist), at least :data:`FLOOR` times
the largest ``|expected|`` of the whole output, or 1 when both are 0.
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from threadpoolctl import threadpool_limits

from generator import __version__, reference, registry
from generator import algebra as A
from generator.model import Model
from generator.reference import State
from generator.reference_integrators import (
    constant_acceleration,
    ode_numpy,
    ode_rk4_numpy,
    rk4_step_numpy,
    simulate_numpy,
    taylor2_step_numpy,
)
from generator.registry import Entry

SEED = 15
FORMAT = "spacegen-vectors-1"
NSTEPS = 2
"""Steps of every ``simulate`` case."""
STATES_PER_SCALE = 2
"""Random states per scale and function (the neutral scale has one state; ``simulate``, whose
inputs are largest, one per scale)."""
DIGITS = 10
"""Significant digits of the random inputs (they are exact in the files), but for rotation
matrices, which keep every digit so that they stay orthonormal to rounding."""
FLOOR = 0.1
"""A part's scale is at least this fraction of the largest expected value of its output."""
MARGIN = 1e-3
"""Random cases whose result would change with a relative change of this size of a
threshold-compared value (isa's speeds, acc_centre's condition) are drawn again."""
COND_LIMIT = 50.0
"""The largest condition number of G in a random acc_centre case: above it the centre
and the condition number themselves are only known to cond * eps."""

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
the trunk system may have a larger one, :meth:`Case.tolerance`."""
EPS = {"double": 2.0 ** -52, "float": 2.0 ** -23}
COND_FACTOR = 10.0
"""Solving the 6x6 trunk system loses up to its condition number's worth of digits, in any
algorithm: a case's tolerance is at least COND_FACTOR * cond(A) * eps."""
SOLVES = ("trunk_acc", "taylor2_step", "rk4_step", "ode", "ode_rk4", "simulate")
"""The functions that solve the trunk system, directly or through trunk_acc."""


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
    for the functions of :data:`SOLVES`."""

    def tolerance(self, function: str, real: str) -> float:
        base = TOLERANCE[real][function]
        return base if self.cond is None else max(base, COND_FACTOR * self.cond * EPS[real])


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
    from scipy.spatial.transform import Rotation
    R = Rotation.random(random_state=rng).as_matrix()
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
        r[list(_ROT)] = np.ravel(v)[list(_ROT)]
    return r


# ------------------------------------------------------------------ expected outputs

def _p(inputs) -> np.ndarray:
    return inputs["p"]


def _evaluate(model: Model, ins) -> reference.Result:
    """The reference at the inputs of an expression function (those it does not take: the
    identity pose, zero rates)."""
    z = np.zeros(model.nq)
    return reference.evaluate(model, State(np.reshape(ins.get("M01", np.eye(4)), (4, 4)), ins.get("W01", np.zeros(6)),
                                           ins["q"], ins.get("qd", z), ins.get("qdd", z), _p(ins)))


def _rows(Ms) -> np.ndarray:
    return np.concatenate([np.asarray(M)[:3].ravel() for M in Ms] + [np.zeros(0)])


def _pair_motion(model: Model, a: int, b: int, q, qd, qdd, p):
    """W_ab(a) and H_ab(a): W_ab(1) = W_1b - W_1a, H_ab(1) = H_1b - H_1a - 2 W_1a W_ab(1),
    then X(a) = M_1a^-1 X(1) M_1a."""
    M1, W1, H1, _ = reference.kinematics(model, q, qd, qdd, p)
    Wab = W1[b] - W1[a]
    Hab = H1[b] - H1[a] - 2.0 * W1[a] @ Wab
    Minv = A.inv_pose(M1[a])
    return Minv @ Wab @ M1[a], Minv @ Hab @ M1[a]


def _isa(W: np.ndarray, omega_min: float, v_min: float) -> tuple[int, np.ndarray]:
    """docs/math.md's ISA of W: U = w/|w|, B = v/|w|, P = U x B, pitch U.B (or the direction of v)."""
    w, v = A.unskew3(W[:3, :3]), W[:3, 3]
    wn, vn = float(np.linalg.norm(w)), float(np.linalg.norm(v))
    out = np.full(8, np.nan)
    out[7] = wn
    if wn >= omega_min and wn > 0:
        U, B = w / wn, v / wn
        out[:3], out[3:6], out[6] = U, np.cross(U, B), U @ B
        return 1, out
    if vn >= v_min and vn > 0:
        out[:3], out[6] = v / vn, np.inf
        return 2, out
    return 0, out


def _condition(G: np.ndarray) -> float:
    """|G|_F |G^-1|_F, infinite for a singular G."""
    if np.linalg.det(G) == 0.0:
        return math.inf
    return float(np.linalg.norm(G) * np.linalg.norm(np.linalg.inv(G)))


def _acc_centre(H: np.ndarray, cond_max: float) -> tuple[int, np.ndarray]:
    """docs/math.md's acceleration centre P* = -G^-1 a of H = [[G, a], [0, 0]]."""
    G, a = H[:3, :3], H[:3, 3]
    cond = _condition(G)
    out = np.full(4, np.nan)
    out[3] = cond
    if not cond <= cond_max:
        return 0, out
    out[:3] = -np.linalg.solve(G, a)
    return 1, out


def _acc(model: Model, p) -> Callable:
    return lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd, p)


def _samples(limb: np.ndarray, nq: int, n: int) -> list:
    """(q, qd, qdd) triples of ``n`` samples of NQ values each."""
    L = np.reshape(limb, (n, 3, nq))
    return [tuple(s) for s in L]


def _step(method: str):
    def run(model: Model, ins) -> dict:
        acc = _acc(model, _p(ins))
        M, W = np.reshape(ins["M01"], (4, 4)), ins["W01"]
        if method == "rk4":
            M1, W1 = rk4_step_numpy(acc, M, W, _samples(ins["limb"], model.nq, 3), ins["dt"])
        else:
            M1, W1 = taylor2_step_numpy(acc, M, W, _samples(ins["limb"], model.nq, 1)[0], ins["dt"])
        return {"M01_next": M1.ravel(), "W01_next": W1}
    return run


def _record(model: Model, p):
    def record(M, W, q, qd):
        r = reference.evaluate(model, State(M, W, q, qd, np.zeros(model.nq), p))
        return r.com, r.h_com
    return record


def _simulate(model: Model, ins) -> tuple[int, dict]:
    n, M, W = ins["nsteps"], np.reshape(ins["M01"], (4, 4)), ins["W01"]
    out = np.full((n + 1) * registry.SIM_COLUMNS, np.nan)
    if ins["method"] not in registry.METHOD_CODE.values():
        return -1, {"M01": M.ravel(), "W01": W, "out": out}
    method = registry.METHODS[ins["method"]]
    limb = np.reshape(ins["limb"], (n, 3, 3, model.nq))
    rows, M1, W1 = simulate_numpy(_acc(model, _p(ins)), _record(model, _p(ins)), method, M, W, limb, ins["dt"])
    return 0, {"M01": M1.ravel(), "W01": W1, "out": rows.ravel()}


def expected(entry: Entry, model: Model, ins) -> tuple[int | None, dict]:
    """(status or None, outputs by name) of ``entry`` at the inputs ``ins`` (by argument
    name), from the reference."""
    name = entry.name
    if name in ("isa", "acc_centre"):
        a, b, nb = ins["a"], ins["b"], len(model.bodies)
        size = entry.arg("out").length(model)
        if not (0 <= a < nb and 0 <= b < nb):
            return -1, {"out": np.full(size, np.nan)}
        qdd = ins["qdd"] if name == "acc_centre" else np.zeros(model.nq)
        W, H = _pair_motion(model, a, b, ins["q"], ins["qd"], qdd, _p(ins))
        rc, out = _isa(W, ins["omega_min"], ins["v_min"]) if name == "isa" else _acc_centre(H, ins["cond_max"])
        return rc, {"out": out}
    if name == "simulate":
        return _simulate(model, ins)
    if name in ("taylor2_step", "rk4_step"):
        return None, _step(name.split("_")[0])(model, ins)
    acc = _acc(model, _p(ins))
    if name == "ode":
        return None, {"xdot": ode_numpy(acc, ins["x"], ins["u"])}
    if name == "ode_rk4":
        return None, {"x_next": ode_rk4_numpy(acc, ins["x"], ins["u"], ins["dt"])}
    r = _evaluate(model, ins)
    iu6, iu4 = np.triu_indices(6), np.triu_indices(4)
    table = {
        "trunk_acc": {"dW01": r.dW01},
        "trunk_system": {"A": r.system[iu6], "b": r.rhs},
        "composite": {"Jstar": r.J_star[iu4]},
        "momentum": {"Gamma": np.concatenate([r.h, r.p_lin])},
        "com": {"com": r.com, "vcom": r.com_vel},
        "body_poses": {"M0i": np.concatenate([M.ravel() for M in r.M0i])},
        "body_kinematics": {"M1i": _rows(r.M1i), "W1i": np.concatenate([A.twist_vector(W) for W in r.W1i]),
                            "H1i": _rows(r.H1i)},
    }
    if name not in table:
        raise ValueError(f"vectors: no reference for registry entry {name}")
    return None, table[name]


def _near(x: float, limit: float) -> bool:
    return math.isfinite(x) and abs(x - limit) <= MARGIN * limit


def _robust(entry: Entry, model: Model, ins, out: dict) -> bool:
    """False for a random case whose status a rounding error could flip, or whose outputs
    are only known to a poor relative accuracy (an ill-conditioned centre)."""
    if entry.name == "isa":
        W, _ = _pair_motion(model, ins["a"], ins["b"], ins["q"], ins["qd"], np.zeros(model.nq), _p(ins))
        wn, vn = np.linalg.norm(A.unskew3(W[:3, :3])), np.linalg.norm(W[:3, 3])
        return not (_near(wn, ins["omega_min"]) or (wn < ins["omega_min"] and _near(vn, ins["v_min"])))
    if entry.name == "acc_centre":
        cond = out["out"][3]
        return cond <= COND_LIMIT and not _near(cond, ins["cond_max"])
    return True


TRIES = 30


def _system_condition(entry: Entry, model: Model, ins) -> float | None:
    if entry.name not in SOLVES:
        return None
    nq = model.nq
    q = ins["q"] if "q" in ins else (ins["x"][18:18 + nq] if "x" in ins else ins["limb"][:nq])
    z = np.zeros(nq)
    r = reference.evaluate(model, State(np.eye(4), np.zeros(6), q, z, z, _p(ins)))
    return float(np.linalg.cond(r.system))


def _case(entry: Entry, model: Model, scale: str, ins) -> Case:
    rc, out = expected(entry, model, ins)
    return Case(scale, ins, out, rc, _system_condition(entry, model, ins))


def _random_case(entry: Entry, model: Model, scale: Scale, rng, k: int) -> Case:
    for _ in range(TRIES):
        ins = _inputs(entry, model, scale, rng, k)
        case = _case(entry, model, scale.name, ins)
        if scale.name == "neutral" or _robust(entry, model, ins, case.outputs):
            return case
    ins["b"] = ins["a"]         # no well-conditioned pair: the body against itself, exactly zero motion
    return _case(entry, model, scale.name, ins)


def _edge_inputs(entry: Entry, model: Model, rng) -> list[dict]:
    """Inputs of the edge cases of ``entry``: a body index out of range, a centre refused
    by cond_max, a method that does not exist."""
    unit = SCALES[2]
    if entry.name in ("isa", "acc_centre"):
        bad = _inputs(entry, model, unit, rng, 0)
        bad["b" if entry.name == "isa" else "a"] = len(model.bodies) if entry.name == "isa" else -1
        return [bad]
    if entry.name == "simulate":
        ins = _inputs(entry, model, unit, rng, 0)
        ins["method"] = len(registry.METHODS)
        return [ins]
    return []


def _refused_centre(entry: Entry, model: Model, cases: list[Case]) -> list[Case]:
    """acc_centre on its first found centre again with cond_max = 1 (below any Frobenius
    condition number, which is at least 3): the centre is refused, the condition kept."""
    for c in cases:
        if c.returns == 1:
            return [_case(entry, model, EDGE, dict(c.inputs, cond_max=1.0))]
    return []


def entry_cases(entry: Entry, model: Model, seed: int = SEED) -> tuple[Case, ...]:
    """The cases of one registry entry: one neutral, STATES_PER_SCALE per other scale, the edge ones."""
    rng = np.random.default_rng([seed, zlib.crc32(entry.name.encode())])
    cases, k = [], 0
    for scale in SCALES:
        for _ in range(1 if scale.name == "neutral" or entry.name == "simulate" else STATES_PER_SCALE):
            cases.append(_random_case(entry, model, scale, rng, k))
            k += 1
    for ins in _edge_inputs(entry, model, rng):
        cases.append(_case(entry, model, EDGE, ins))
    if entry.name == "acc_centre":
        cases += _refused_centre(entry, model, cases)
    return tuple(cases)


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


# ------------------------------------------------------------------ parts and errors

_ROT = (0, 1, 2, 4, 5, 6, 8, 9, 10)
_TRA = (3, 7, 11)
_POSE = (16, (_ROT, _TRA, (12, 13, 14, 15)))
_ROWS = (12, (_ROT, _TRA))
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
    return (registry.nx(model), (_ROT, _TRA, tuple(range(12, 18)), tuple(range(18, 18 + nq)),
                                 tuple(range(18 + nq, 18 + 2 * nq))))


_ROW = (registry.SIM_COLUMNS, (_ROT, _TRA, (12, 13, 14), (15, 16, 17), (18, 19, 20), (21, 22, 23)))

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
    mag = np.where(finite, np.abs(exp), 0.0)
    floor = FLOOR * mag.max()
    scale = np.empty_like(d)
    for p in np.unique(parts):
        s = max(mag[parts == p].max(), floor)
        scale[parts == p] = s if s > 0 else 1.0
    rel = d / scale
    k = int(np.argmax(rel))
    return float(rel[k]), float(d.max()), k


# ------------------------------------------------------------------ JSON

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
