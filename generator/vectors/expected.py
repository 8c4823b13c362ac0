"""The expected outputs of the test vectors: every registry function at given inputs,
computed by the numeric reference, never by the generated code.

- expression functions: :func:`generator.reference.evaluate`;
- ``isa`` and ``acc_centre``: the relative motion of the two bodies from
  :func:`generator.reference.kinematics` (docs/math.md, "Composition along a chain")
  and the formulas of docs/math.md's kinematic analysis, in numpy;
- integrators: :mod:`generator.reference_integrators` over the reference's ``trunk_acc``.

:data:`REFERENCES` holds, per registry function, its reference and what else its test
vectors need to know of it (:class:`Reference`): the only table of the functions by name.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from generator import algebra as A
from generator import reference, registry
from generator.model import Model
from generator.reference import State
from generator.reference_integrators import (
    ode_numpy,
    ode_rk4_numpy,
    rk4_step_numpy,
    simulate_numpy,
    taylor2_step_numpy,
)
from generator.registry import Entry
from generator.vectors.measure import part_ids, scales

Inputs = dict[str, Any]
Outputs = dict[str, np.ndarray]

MARGIN = 1e-3
"""Random cases whose result would change with a relative change of this size of a
threshold-compared value (isa's speeds, acc_centre's condition) are drawn again."""
COND_LIMIT = 50.0
"""The largest condition number of G in a random acc_centre case: above it the centre
and the condition number themselves are only known to cond * eps."""
TRIES = 30
"""Draws of a random case's inputs until one is robust (:attr:`Reference.robust`), and of isa's translation case."""


def parameters(inputs) -> np.ndarray:
    """The parameter values of a case's inputs (empty for a model without parameters)."""
    return inputs["p"]


def _evaluate(model: Model, ins) -> reference.Result:
    """The reference at the inputs of an expression function (those it does not take: the
    identity pose, zero rates)."""
    z = np.zeros(model.nq)
    return reference.evaluate(model, State(np.reshape(ins.get("M01", np.eye(4)), (4, 4)), ins.get("W01", np.zeros(6)),
                                           ins["q"], ins.get("qd", z), ins.get("qdd", z), parameters(ins)))


def _rows(Ms) -> np.ndarray:
    return np.concatenate([np.asarray(M)[:3].ravel() for M in Ms] + [np.zeros(0)])


def pair_motion(model: Model, a: int, b: int, q, qd, qdd, p):
    """W_ab(a) and H_ab(a): W_ab(1) = W_1b - W_1a, H_ab(1) = H_1b - H_1a - 2 W_1a W_ab(1),
    then X(a) = M_1a^-1 X(1) M_1a."""
    M1, W1, H1, _ = reference.kinematics(model, q, qd, qdd, p)
    Wab = W1[b] - W1[a]
    Hab = H1[b] - H1[a] - 2.0 * W1[a] @ Wab
    Minv = A.inv_pose(M1[a])
    return Minv @ Wab @ M1[a], Minv @ Hab @ M1[a]


def _isa(W: np.ndarray, omega_min: float, v_min: float) -> tuple[int, np.ndarray]:
    """docs/math.md's ISA of W (:func:`generator.reference.screw_axis`): the status and the 8 outputs."""
    return reference.screw_axis(W, omega_min, v_min).isa_output()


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
    if not cond <= cond_max or math.isinf(cond):     # a singular G has no centre, whatever cond_max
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
    def run(entry: Entry, model: Model, ins) -> tuple[None, Outputs]:
        acc = _acc(model, parameters(ins))
        M, W = np.reshape(ins["M01"], (4, 4)), ins["W01"]
        if method == "rk4":
            M1, W1 = rk4_step_numpy(acc, M, W, _samples(ins["limb"], model.nq, 3), ins["dt"])
        else:
            M1, W1 = taylor2_step_numpy(acc, M, W, _samples(ins["limb"], model.nq, 1)[0], ins["dt"])
        return None, {"M01_next": M1.ravel(), "W01_next": W1}
    return run


def _record(model: Model, p):
    def record(M, W, q, qd):
        r = reference.evaluate(model, State(M, W, q, qd, np.zeros(model.nq), p))
        return r.com, r.h_com
    return record


def _simulate(entry: Entry, model: Model, ins) -> tuple[int, Outputs]:
    n, M, W = ins["nsteps"], np.reshape(ins["M01"], (4, 4)), ins["W01"]
    out = np.full((n + 1) * registry.SIM_COLUMNS, np.nan)
    if ins["method"] not in registry.METHOD_CODE.values():
        return -1, {"M01": M.ravel(), "W01": W, "out": out}
    method = registry.METHODS[ins["method"]]
    limb = np.reshape(ins["limb"], (n, 3, 3, model.nq))
    p = parameters(ins)
    rows, M1, W1 = simulate_numpy(_acc(model, p), _record(model, p), method, M, W, limb, ins["dt"])
    return 0, {"M01": M1.ravel(), "W01": W1, "out": rows.ravel()}


def _ode(entry: Entry, model: Model, ins) -> tuple[None, Outputs]:
    return None, {"xdot": ode_numpy(_acc(model, parameters(ins)), ins["x"], ins["u"])}


def _ode_rk4(entry: Entry, model: Model, ins) -> tuple[None, Outputs]:
    return None, {"x_next": ode_rk4_numpy(_acc(model, parameters(ins)), ins["x"], ins["u"], ins["dt"])}


def _expression(outputs: Callable[[reference.Result], Outputs]):
    """The reference of an expression function: ``outputs`` of :func:`generator.reference.evaluate`."""
    return lambda entry, model, ins: (None, outputs(_evaluate(model, ins)))


def _pair(analysis: Callable[[np.ndarray, np.ndarray, Inputs], tuple[int, np.ndarray]]):
    """The reference of a pair function: ``analysis(W_ab, H_ab, inputs)`` of the relative
    motion of body b to body a; -1 and NaN for a bad body index."""
    def run(entry: Entry, model: Model, ins) -> tuple[int, Outputs]:
        a, b, nb = ins["a"], ins["b"], len(model.bodies)
        if not (0 <= a < nb and 0 <= b < nb):
            return -1, {"out": np.full(entry.arg("out").length(model), np.nan)}
        W, H = pair_motion(model, a, b, ins["q"], ins["qd"], ins.get("qdd", np.zeros(model.nq)), parameters(ins))
        rc, out = analysis(W, H, ins)
        return rc, {"out": out}
    return run


def _near(x: float, limit: float) -> bool:
    return math.isfinite(x) and abs(x - limit) <= MARGIN * limit


def _speeds(model: Model, ins) -> tuple[float, float]:
    """|w| and |v| of the twist of body b relative to body a."""
    W, _ = pair_motion(model, ins["a"], ins["b"], ins["q"], ins["qd"], np.zeros(model.nq), parameters(ins))
    return np.linalg.norm(A.unskew3(W[:3, :3])), np.linalg.norm(W[:3, 3])


def _isa_robust(model: Model, ins, out: Outputs) -> bool:
    wn, vn = _speeds(model, ins)
    return not (_near(wn, ins["omega_min"]) or (wn < ins["omega_min"] and _near(vn, ins["v_min"])))


def _centre_robust(model: Model, ins, out: Outputs) -> bool:
    cond = out["out"][3]
    return cond <= COND_LIMIT and not _near(cond, ins["cond_max"])


def _same_body(ins) -> Inputs:
    """No well-conditioned pair: the body against itself, exactly zero motion."""
    return dict(ins, b=ins["a"])


def _translation(model: Model, draw: Callable[[], Inputs], case: Callable, cases: list) -> list:
    """isa on a pair whose relative twist has |v| >= v_min, with omega_min raised above twice
    its |w| (by the default omega_min, far above rounding when |w| is 0): the ISA is refused
    and the direction of v is returned (status 2).  Drawn again while |v| is within MARGIN
    of v_min; none for a model without such a pair (two_link: its only joint is at the
    origin of both bodies, so v = 0 in either's frame)."""
    for _ in range(TRIES):
        ins = draw()
        if ins["a"] == ins["b"]:
            continue
        wn, vn = _speeds(model, ins)
        if not vn > (1 + MARGIN) * ins["v_min"]:
            continue
        found = case(dict(ins, omega_min=2.0 * wn + ins["omega_min"]))
        if found.returns == 2:
            return [found]
    return []


def _refused_centre(model: Model, draw: Callable[[], Inputs], case: Callable, cases: list) -> list:
    """acc_centre on its first found centre again with cond_max = 1 (below any Frobenius
    condition number, which is at least 3): the centre is refused, the condition kept."""
    found = next((c for c in cases if c.returns == 1), None)
    return [] if found is None else [case(dict(found.inputs, cond_max=1.0))]


def _momentum_cancellation(entry: Entry, model: Model, ins, out: Outputs) -> float | None:
    """Over simulate's rows, the largest (|h_O| + |c| |p|) / (the scale of h about the
    centre of mass), at each row's state."""
    if not np.all(np.isfinite(out["out"])):
        return None
    n, p = ins["nsteps"], parameters(ins)
    rows = out["out"].reshape(n + 1, registry.SIM_COLUMNS)
    limb = np.reshape(ins["limb"], (n, 3, 3, model.nq))
    samples = [step[0] for step in limb] + [limb[-1][2]]
    scale = scales(out["out"], part_ids(entry, "out", model, nsteps=n)).reshape(rows.shape)
    worst = 0.0
    for row, (q, qd, _), s in zip(rows, samples, scale):
        M = np.vstack([row[:12].reshape(3, 4), [0.0, 0.0, 0.0, 1.0]])
        r = reference.evaluate(model, State(M, row[12:18], q, qd, np.zeros(model.nq), p))
        terms = np.linalg.norm(r.h) + np.linalg.norm(r.com) * np.linalg.norm(r.p_lin)
        worst = max(worst, float(terms / s[21:24].min()))
    return worst


def system_condition(entry: Entry, model: Model, ins) -> float | None:
    """:attr:`generator.vectors.cases.Case.cond`, for a function that solves the trunk system."""
    if not entry.solves_trunk:
        return None
    nq = model.nq
    q = ins["q"] if "q" in ins else (ins["x"][18:18 + nq] if "x" in ins else ins["limb"][:nq])
    z = np.zeros(nq)
    r = reference.evaluate(model, State(np.eye(4), np.zeros(6), q, z, z, parameters(ins)))
    return float(np.linalg.cond(r.system))


@dataclass(frozen=True)
class Reference:
    """The numeric reference of one registry function, and what its test vectors need of it."""

    outputs: Callable[[Entry, Model, Inputs], tuple[int | None, Outputs]]
    """(status or None, outputs by name) at the inputs (by argument name)."""
    robust: Callable[[Model, Inputs, Outputs], bool] | None = None
    """False for random inputs (with their outputs) whose status a rounding error could flip,
    or whose outputs are only known to a poor relative accuracy: they are drawn again, up to
    TRIES times, and then ``fallback`` of the last is taken.  None: any inputs are."""
    fallback: Callable[[Inputs], Inputs] | None = None
    extra: Callable[[Model, Callable[[], Inputs], Callable, list], list] | None = None
    """More edge cases, ``extra(model, draw, case, cases)``: ``draw()`` gives unit-scale
    inputs, ``case(inputs)`` the edge case at them, ``cases`` are those made so far."""
    cancel: Callable[[Entry, Model, Inputs, Outputs], float | None] | None = None
    """:attr:`generator.vectors.cases.Case.cancel` of a case (its inputs, outputs)."""


_IU6, _IU4 = np.triu_indices(6), np.triu_indices(4)

REFERENCES: dict[str, Reference] = {
    "trunk_acc": Reference(_expression(lambda r: {"dW01": r.dW01})),
    "trunk_system": Reference(_expression(lambda r: {"A": r.system[_IU6], "b": r.rhs})),
    "composite": Reference(_expression(lambda r: {"Jstar": r.J_star[_IU4]})),
    "momentum": Reference(_expression(lambda r: {"Gamma": np.concatenate([r.h, r.p_lin])})),
    "com": Reference(_expression(lambda r: {"com": r.com, "vcom": r.com_vel})),
    "body_poses": Reference(_expression(lambda r: {"M0i": np.concatenate([M.ravel() for M in r.M0i])})),
    "body_kinematics": Reference(_expression(lambda r: {
        "M1i": _rows(r.M1i), "W1i": np.concatenate([A.twist_vector(W) for W in r.W1i]), "H1i": _rows(r.H1i)})),
    "isa": Reference(_pair(lambda W, H, ins: _isa(W, ins["omega_min"], ins["v_min"])), _isa_robust, _same_body,
                     _translation),
    "acc_centre": Reference(_pair(lambda W, H, ins: _acc_centre(H, ins["cond_max"])), _centre_robust, _same_body,
                            _refused_centre),
    "taylor2_step": Reference(_step("taylor2")),
    "rk4_step": Reference(_step("rk4")),
    "ode": Reference(_ode),
    "ode_rk4": Reference(_ode_rk4),
    "simulate": Reference(_simulate, cancel=_momentum_cancellation),
}
"""Every registry entry's, by name (tests/test_verify.py checks the names are the registry's)."""


def reference_of(entry: Entry) -> Reference:
    if entry.name not in REFERENCES:
        raise ValueError(f"vectors: no reference for registry entry {entry.name}")
    return REFERENCES[entry.name]


def expected(entry: Entry, model: Model, ins) -> tuple[int | None, Outputs]:
    """(status or None, outputs by name) of ``entry`` at the inputs ``ins`` (by argument
    name), from the reference."""
    return reference_of(entry).outputs(entry, model, ins)


def momentum_cancellation(entry: Entry, model: Model, ins, out: Outputs) -> float | None:
    """:attr:`generator.vectors.cases.Case.cancel`, for the functions that have one."""
    cancel = reference_of(entry).cancel
    return None if cancel is None else cancel(entry, model, ins, out)
