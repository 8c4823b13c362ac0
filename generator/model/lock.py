"""Locking joints: the same body with some coordinates held at given values.

A study that moves only a few joints (the twisting somersault moves two
shoulders) pays, in every generated function, for the trunk velocity carried
through every body on a frozen joint.  :func:`lock_joints` returns the model
in which those joints are gone: the bodies they moved become fixed to their
parents, which spacegen's expansion merges into one rigid composite, so the
generated functions shrink to the joints that move.

Each body applies its joints in order at its joint-frame origin,
``P X_1(q_1) ... X_n(q_n)``.  A locked joint is a constant ``X_k(v)``;
it is moved to the right of the free joints that follow it
(``C X_k(q) = (C X_k(q) C^-1) C``: a free axis u becomes ``R_C u``), and
what is left at the end, ``L``, re-expresses the body: its centre of mass,
inertia and children's placements are those seen from the frame before
``L`` (the body frame of the locked model, which therefore differs from the
original one by ``L``).  Constant transforms before the first free joint
join the placement ``P``.  A locked prismatic joint followed by a free
revolute joint of the same body would move that revolute axis off the
joint-frame origin, which the model format cannot say: that is an error.

Parameters are evaluated at their default values (the locked model has none);
the warnings say so.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from generator import algebra as A
from generator.errors import ModelError
from generator.model import chain
from generator.model.format import MAX_ABS, Model, check_model_name
from generator.model.tree import ImportResult, JointSpec, Node, build
from generator.tables import parse_number

TOL = 1e-12


def model_nodes(model: Model) -> list[Node]:
    """The model as the importers' tree (numbers: parameters at their defaults)."""
    value = model.resolver(None)
    nodes = []
    for i, b in enumerate(model.bodies):
        joints = [JointSpec(j.name, j.type, np.asarray(chain.joint_axis(j, value), float)) for j in b.joints]
        P = np.asarray(chain.placement(b, value), float) if i else np.eye(4)
        I = np.asarray(A.inertia_tensor([value(v) for v in b.inertia]), float)
        nodes.append(Node(b.name, b.parent, P, joints, float(value(b.mass)),
                          np.asarray([value(v) for v in b.com], float), I, f"body '{b.name}'"))
    return nodes


def lock_joints(model: Model, locked: Mapping[str, float], name: str | None = None) -> ImportResult:
    """The model with the joints in ``locked`` held at their values (rad or m).

    Returns the :class:`~generator.model.tree.ImportResult` of the new model
    (its TOML text, the validated model, the warnings).  Its coordinates are the
    remaining ones, in model order.
    """
    known = set(model.coordinates)
    unknown = [j for j in locked if j not in known]
    problems = [f"{model.source}: no joint '{j}' to lock (the joints are {', '.join(model.coordinates)})"
                for j in unknown]
    locked = {j: v.item() if isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iuf" else v
              for j, v in locked.items()}
    for j, v in locked.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v):
            problems.append(f"{model.source}: joint '{j}': the lock value must be a finite number, got {v!r}")
        elif abs(v) > MAX_ABS:
            problems.append(f"{model.source}: joint '{j}': the lock value {float(v)!r} is more than {MAX_ABS:g}"
                            " in magnitude (rad or m), the bound of every number of a model")
    if problems:
        raise ModelError(problems)
    if name is not None:
        check_model_name(name, "--name")
    warnings: list[str] = []
    if model.parameters:
        warnings.append(f"{model.source}: the parameters {', '.join(model.parameter_names)} are fixed at their"
                        " default values in the locked model")
    nodes = model_nodes(model)
    kids: dict[str, list[Node]] = {n.name: [] for n in nodes}
    for n in nodes[1:]:
        kids[n.parent].append(n)
    for n in nodes[1:]:
        P, C, free = n.placement, np.eye(4), []
        blocking = None  # a locked prismatic joint after a free one
        for j in n.joints:
            if j.name in locked:
                C = C @ np.asarray(A.joint_matrix(j.type, j.axis, float(locked[j.name])), float)
                if free and j.type == "prismatic" and abs(float(locked[j.name])) > 0.0:
                    blocking = blocking or j.name
                continue
            if not free:
                P, C = P @ C, np.eye(4)
            elif j.type == "revolute" and np.linalg.norm(C[:3, 3]) > TOL:
                problems.append(
                    f"{model.source}: body '{n.name}': locking prismatic joint '{blocking}' at a non-zero"
                    f" value moves the axis of the free revolute joint '{j.name}' after it off the joint"
                    " origin, which a body's joints cannot express; lock it at 0, or lock or free both")
                break
            free.append(JointSpec(j.name, j.type, C[:3, :3] @ j.axis))
        if not free:
            P, C = P @ C, np.eye(4)
        n.placement, n.joints = P, free
        if np.max(np.abs(C - np.eye(4))) > 0.0:
            R, t = C[:3, :3], C[:3, 3]
            n.com = R @ n.com + t
            n.inertia = R @ n.inertia @ R.T
            for c in kids[n.name]:
                c.placement = C @ c.placement
    if problems:
        raise ModelError(problems)
    try:
        return build(nodes, model.name if name is None else name, model.source, warnings,
                     gravity=[float(model.resolver(None)(g)) for g in model.gravity],
                     header=[f"Model '{model.name}' ({Path(model.source).name}) with joints locked (rad or m):",
                             *_wrap([f"{j} = {float(v)!r}" for j, v in locked.items()])])
    except ModelError as err:
        raise ModelError([f"{model.source}: the model with these joints locked is not valid: "
                          + line.removeprefix(f"{model.source}: ") for line in err.problems]) from None


def _wrap(items: list[str], width: int = 86) -> list[str]:
    lines, cur = [], ""
    for it in items:
        if cur and len(cur) + len(it) + 2 > width:
            lines.append(cur + ",")
            cur = it
        else:
            cur = f"{cur}, {it}" if cur else it
    return lines + [cur + "."]


def parse_lock_spec(model: Model, keep: str | None, lock: str | None) -> dict[str, float]:
    """``--keep A,B`` (every other joint locked at 0) and ``--lock A=0.3,B`` (B at 0) as a dict."""
    problems: list[str] = []
    locked: dict[str, float] = {}
    joints = f" (the joints are {', '.join(model.coordinates)})" if model.coordinates else " (it has no joints)"
    for item in filter(None, (s.strip() for s in (lock or "").split(","))):
        name, eq, val = item.partition("=")
        name = name.strip()
        if eq and not val.strip():
            problems.append(f"--lock {item}: no value after '='; give NAME=VALUE, or NAME alone for 0")
            continue
        if name not in model.coordinates:
            problems.append(f"--lock {item}: {model.source} has no joint '{name}'{joints}")
        if name in locked:
            problems.append(f"--lock {item}: joint '{name}' is given twice")
        try:
            v = parse_number(val) if val.strip() else 0.0
        except ValueError:
            problems.append(f"--lock {item}: the value '{val}' is not a number")
            continue
        if not (math.isfinite(v) and abs(v) <= MAX_ABS):
            problems.append(f"--lock {item}: the value must be finite and at most {MAX_ABS:g} in magnitude")
            continue
        locked[name] = v
    kept = [s.strip() for s in (keep or "").split(",") if s.strip()]
    for n, k in enumerate(kept):
        if k not in model.coordinates:
            problems.append(f"--keep {k}: {model.source} has no joint '{k}'{joints}")
        if k in kept[:n]:
            problems.append(f"--keep {k}: joint '{k}' is given twice")
        if k in locked:
            problems.append(f"--keep {k}: joint '{k}' is also given to --lock; a joint is either kept or held")
    if problems:
        raise ModelError(problems)
    if kept:
        for c in model.coordinates:
            if c not in kept and c not in locked:
                locked[c] = 0.0
    if not locked and kept:
        raise ModelError([f"--keep {keep.strip()}: keeps every joint of {model.source}: nothing to lock"])
    if not locked:
        raise ModelError([f"{model.source}: nothing to lock: give --lock NAME[=VALUE],... or --keep NAME,..."])
    return locked
