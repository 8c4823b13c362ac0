"""The expected outputs of the test vectors: every registry function at given inputs,
computed by the numeric reference, never by the generated code.

- expression functions: :func:`generator.reference.evaluate`;
- ``isa`` and ``acc_centre``: the relative motion of the two bodies from
  :func:`generator.reference.kinematics` (docs/math.md, "Composition along a chain")
  and the formulas of docs/math.md's kinematic analysis, in numpy;
- integrators: :mod:`generator.reference_integrators` over the reference's ``trunk_acc``.
"""

from __future__ import annotations

import math
from typing import Callable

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
from generator.vectors.measure import SOLVES, part_ids, scales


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
    def run(model: Model, ins) -> dict:
        acc = _acc(model, parameters(ins))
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
    p = parameters(ins)
    rows, M1, W1 = simulate_numpy(_acc(model, p), _record(model, p), method, M, W, limb, ins["dt"])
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
        W, H = pair_motion(model, a, b, ins["q"], ins["qd"], qdd, parameters(ins))
        rc, out = _isa(W, ins["omega_min"], ins["v_min"]) if name == "isa" else _acc_centre(H, ins["cond_max"])
        return rc, {"out": out}
    if name == "simulate":
        return _simulate(model, ins)
    if name in ("taylor2_step", "rk4_step"):
        return None, _step(name.split("_")[0])(model, ins)
    acc = _acc(model, parameters(ins))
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


def momentum_cancellation(entry: Entry, model: Model, ins, out: dict) -> float | None:
    """For simulate, :attr:`generator.vectors.cases.Case.cancel`: over the rows, the largest
    (|h_O| + |c| |p|) / (the scale of h about the centre of mass), at each row's state."""
    if entry.name != "simulate" or not np.all(np.isfinite(out["out"])):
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
    if entry.name not in SOLVES:
        return None
    nq = model.nq
    q = ins["q"] if "q" in ins else (ins["x"][18:18 + nq] if "x" in ins else ins["limb"][:nq])
    z = np.zeros(nq)
    r = reference.evaluate(model, State(np.eye(4), np.zeros(6), q, z, z, parameters(ins)))
    return float(np.linalg.cond(r.system))
