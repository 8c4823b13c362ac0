"""The tree that every importer builds, its clean-up, and the model it becomes.

An importer reads its format into a list of :class:`Node` (parents before
children; the first is the trunk), then :func:`fold_massless` removes the
bodies without mass that other formats allow and spacegen does not (see
docs/interop.md, "Bodies without mass"), and :func:`build` sanitises the names,
checks the inertias and returns an :class:`ImportResult`: the model file
dictionary, the validated :class:`~generator.model.Model`, its TOML text, and
the warnings.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from generator import algebra as A
from generator.errors import ModelError
from generator.model.format import DEFAULT_GRAVITY, Model, check_inertia
from generator.model.load import model_from_dict
from generator.model.names import NameTable, comment_text, model_identifier
from generator.rotations import clean_zero, rpy_from_matrix

ZERO_TRANSLATION = 1e-12
"""A placement whose translation is at most this (m) counts as a pure rotation."""


@dataclass
class JointSpec:
    """One joint axis: ``type`` is revolute or prismatic, ``axis`` a 3-vector in the joint frame."""

    name: str
    type: str
    axis: np.ndarray


@dataclass
class Node:
    """A body of the source file, in SI units.

    ``placement``: 4x4 pose of the joint frame in the parent body frame;
    ``joints`` applied in order at its origin; ``inertia``: 3x3 about the
    centre of mass ``com``, body axes.  ``label`` names it in messages
    ("link 'base'", "segment 'Pelvis'").
    """

    name: str
    parent: str | None
    placement: np.ndarray
    joints: list[JointSpec]
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    label: str


@dataclass
class ImportResult:
    """What an importer returns."""

    data: dict
    """The model file as a dictionary (what :func:`generator.model.model_from_dict` takes)."""
    model: Model
    warnings: list[str] = field(default_factory=list)
    """Everything of the source that the model does not keep, one line each."""
    header: list[str] = field(default_factory=list)
    """Comment lines for the top of the TOML file."""

    def toml(self) -> str:
        return dump_toml(self.data, self.header)


def pseudo(node: Node) -> np.ndarray:
    """J of the node about its body frame origin.  Without mass, only the rotational
    part: ``E = tr(I)/2 1 - I`` (zero for a massless node without inertia)."""
    if node.mass == 0.0:
        J = np.zeros((4, 4))
        I = np.asarray(node.inertia, float)
        J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
        return J
    return A.pseudo_inertia(node.mass, node.com, node.inertia)


def set_from_pseudo(node: Node, J: np.ndarray) -> None:
    m = float(J[3, 3])
    if m <= 0.0:
        E = 0.5 * (J[:3, :3] + J[:3, :3].T)
        node.mass, node.com, node.inertia = 0.0, np.zeros(3), np.trace(E) * np.eye(3) - E
        return
    m, c, I_G = A.inertia_from_pseudo(J)
    node.mass, node.com, node.inertia = float(m), np.asarray(c, float), 0.5 * (I_G + I_G.T)


def unusable(node: Node) -> str | None:
    """Why the node cannot be a body on its own (no mass, or an inertia that is
    not positive definite or not physical), else None."""
    if not node.mass > 0.0:
        return "has no mass"
    why = check_inertia(node.inertia)
    if why is None:
        return None
    if not np.any(node.inertia):
        return "is a point mass (its inertia is zero)"
    return f"has an inertia tensor about its centre of mass that {why}"


def fold_massless(nodes: list[Node], source: str, warnings: list[str]) -> list[Node]:
    """Merge away the bodies that spacegen cannot use on their own: without
    mass, point masses, or with an inertia that is not positive definite (or
    not physical); returns the new list (parents first).

    - such a body fixed to its parent is merged into the parent (its children
      then hang from the parent);
    - the bodies fixed to such a trunk, or to such a moving body, are merged
      into it (repeatedly, until it is usable);
    - a massless moving body whose only child is placed by a pure rotation is
      merged into that child, which takes its joint axes (rotated into the
      child's joint frame): this is how a multi-axis joint comes back from a
      URDF or from a bioMod chain of virtual segments;
    - any other case is an error.
    """
    nodes = list(nodes)
    problems: list[str] = []
    failed: set[str] = set()
    into_child: dict[str, list[str]] = {}
    while True:
        by_name = {n.name: n for n in nodes}
        kids: dict[str, list[Node]] = {n.name: [] for n in nodes}
        for n in nodes[1:]:
            kids[n.parent].append(n)
        target = next((n for n in nodes if n.name not in failed and unusable(n)), None)
        if target is None:
            break
        n = target
        why = unusable(n)
        is_root = n is nodes[0]
        fixed = [c for c in kids[n.name] if not c.joints]
        if not is_root and not n.joints:
            parent = by_name[n.parent]
            _merge_child_into_parent(nodes, parent, n)
            warnings.append(f"{source}: {n.label} {why}: merged into its parent {parent.label}"
                            " (it is fixed to it)")
            continue
        if not is_root and n.mass == 0.0 and len(kids[n.name]) == 1 and \
                np.linalg.norm(kids[n.name][0].placement[:3, 3]) <= ZERO_TRANSLATION:
            child = kids[n.name][0]
            if np.any(np.abs(n.inertia) > 0.0):
                warnings.append(f"{source}: {n.label} has no mass but an inertia (largest entry"
                                f" {float(np.max(np.abs(n.inertia))):.3g} kg m^2) and is moved by joint(s)"
                                f" {', '.join(repr(j.name) for j in n.joints)}: merged into {child.label}"
                                " below it, its inertia is ignored")
            _merge_into_child(nodes, n, child)
            into_child[child.name] = into_child.pop(n.name, []) + [n.label]
            continue
        if fixed:
            for c in fixed:
                _merge_child_into_parent(nodes, n, c)
            warnings.append(f"{source}: {n.label} {why}: the bodies fixed to it were merged into it"
                            f" ({', '.join(c.label for c in fixed)})")
            continue
        if is_root:
            problems.append(f"{source}: {n.label} (the free-floating trunk) {why} and no body is fixed"
                            " to it: spacegen needs a trunk with a positive mass and a positive definite"
                            " inertia")
        else:
            problems.append(f"{source}: {n.label} {why} but is moved by joint(s)"
                            f" {', '.join(repr(j.name) for j in n.joints)}: spacegen needs a positive"
                            " mass and a positive definite inertia on every moving body; fix its"
                            " inertia, or make its joint fixed")
        failed.add(n.name)
    if into_child:
        by_name = {n.name: n for n in nodes}
        merged = "; ".join(f"{', '.join(labels)} -> {by_name[c].label}" for c, labels in into_child.items())
        warnings.append(f"{source}: massless bodies that only carry joint axes were merged into the body"
                        f" below them, which takes their axes (a multi-axis joint): {merged}")
    if problems:
        raise ModelError(problems)
    return nodes


def _merge_child_into_parent(nodes: list[Node], parent: Node, child: Node) -> None:
    """Merge a child without joints into its parent."""
    T = child.placement
    set_from_pseudo(parent, pseudo(parent) + A.tensor_to_frame(T, pseudo(child)))
    for n in nodes:
        if n.parent == child.name:
            n.parent = parent.name
            n.placement = T @ n.placement
    nodes.remove(child)


def _merge_into_child(nodes: list[Node], node: Node, child: Node) -> None:
    """Merge a massless moving node into its only child, placed by a pure rotation R."""
    R = child.placement[:3, :3]
    moved = [JointSpec(j.name, j.type, R.T @ j.axis) for j in node.joints]
    child.placement = node.placement @ A.pose(R, np.zeros(3))
    child.joints = moved + child.joints
    child.parent = node.parent
    nodes.remove(node)


def axis_value(u: np.ndarray):
    """A unit axis as the model file writes it: "x", "-y" ... or a list."""
    u = np.asarray(u, float)
    u = np.where(np.abs(u) < 1e-12, 0.0, u)
    u = u / np.linalg.norm(u)
    for name, v in (("x", (1, 0, 0)), ("y", (0, 1, 0)), ("z", (0, 0, 1)),
                    ("-x", (-1, 0, 0)), ("-y", (0, -1, 0)), ("-z", (0, 0, -1))):
        if np.allclose(u, v, rtol=0.0, atol=1e-12):
            return name
    return [clean_zero(x) for x in u]


def inertia_values(I: np.ndarray) -> list[float]:
    """(Ixx, Iyy, Izz, Ixy, Iyz, Ixz), with noise below 1e-14 of the largest entry removed."""
    I = 0.5 * (np.asarray(I, float) + np.asarray(I, float).T)
    scale = max(float(np.max(np.abs(I))), 1e-300)
    return [clean_zero(x, 1e-14 * scale) for x in A.inertia_entries(I)]


def build(nodes: list[Node], name: str, source: str, warnings: list[str], *,
          gravity=DEFAULT_GRAVITY, header: list[str] | None = None) -> ImportResult:
    """Sanitise names, check every body, and validate the model."""
    problems: list[str] = []
    model_name = model_identifier(name)
    if model_name != name:
        warnings.append(f"{source}: model name '{name}' changed into the C identifier '{model_name}'")
    bodies_t = NameTable("body", "body", source)
    joints_t = NameTable("joint", "joint", source)
    new_name = {n.name: bodies_t.add(n.name) for n in nodes}
    bodies = []
    for k, n in enumerate(nodes):
        if not n.mass > 0.0:
            problems.append(f"{source}: {n.label}: the mass must be positive, got {n.mass!r}")
            continue
        why = check_inertia(n.inertia)
        if why:
            problems.append(f"{source}: {n.label}: the inertia tensor about the centre of mass {why}"
                            " (spacegen needs a physical, positive definite inertia)")
            continue
        b: dict = {"name": new_name[n.name]}
        if k > 0:
            b["parent"] = new_name[n.parent]
            b["xyz"] = [clean_zero(x) for x in n.placement[:3, 3]]
            try:
                b["rpy"] = list(rpy_from_matrix(n.placement[:3, :3]))
            except ValueError as e:
                problems.append(f"{source}: {n.label}: placement {e}")
                continue
            joints = []
            for j in n.joints:
                if not np.linalg.norm(j.axis) > 1e-9:
                    problems.append(f"{source}: {n.label}, joint '{j.name}': the axis is zero")
                    continue
                joints.append({"name": joints_t.add(j.name), "type": j.type, "axis": axis_value(j.axis)})
            if joints:
                b["joints"] = joints
        b["mass"] = float(n.mass)
        b["com"] = [clean_zero(x) for x in n.com]
        b["inertia"] = inertia_values(n.inertia)
        bodies.append(b)
    problems += bodies_t.problems + joints_t.problems
    if problems:
        raise ModelError(problems)
    warnings += bodies_t.warnings() + joints_t.warnings()
    data = {"name": model_name, "gravity": [float(g) for g in gravity], "body": bodies}
    try:
        model = model_from_dict(data, source=source)
    except ModelError as err:
        raise ModelError([line + " (choose another model name with --name)" if "model, field 'name'" in line
                          else line for line in err.problems]) from None
    return ImportResult(data, model, warnings, header or [])


# ----------------------------------------------------------------------------- TOML

def number_text(x) -> str:
    """The float ``x`` as the shortest text that reads back exactly (Python's repr), -0.0 as 0.0:
    how model files and exported files write numbers."""
    return repr(float(x) + 0.0)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"not a finite number: {v!r}")
        return number_text(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(data: dict, header: list[str] | None = None) -> str:
    """A model dictionary as model-file TOML text (floats round-trip exactly)."""
    out = [f"# {comment_text(line)}".rstrip() for line in (header or [])]
    if out:
        out.append("")
    for key in ("name", "gravity"):
        if key in data:
            out.append(f"{key} = {_value(data[key])}")
    if data.get("parameters"):
        out += ["", "[parameters]"] + [f"{k} = {_value(v)}" for k, v in data["parameters"].items()]
    for b in data.get("body", []):
        out += ["", "[[body]]"]
        for key, v in b.items():
            if key == "joints":
                out.append("joints = [")
                out += [f"  {_value(j)}," for j in v]
                out.append("]")
            else:
                out.append(f"{key} = {_value(v)}")
    return "\n".join(out) + "\n"
