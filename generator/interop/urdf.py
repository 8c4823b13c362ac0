"""URDF import and export (through xml.etree).

Import: the root link becomes the free-floating trunk; revolute, continuous,
prismatic and fixed joints map to our joints; a joint's origin is the child
body's placement; a link's ``<inertial>`` origin (xyz and rpy) gives the centre
of mass, and its inertia is rotated into the link frame.  Mimic, planar and
floating joints below the root are reported as errors.  Links without mass are
merged as described in :func:`generator.model.tree.fold_massless`.  What a
model does not keep (limits, damping, geometry, transmissions...) is listed in
the warnings.

Export: one link per body, and for a body with several joint axes a chain of
massless links (named ``<body>__<joint>``) at the same origin, one joint each.
Revolute joints are written as ``continuous`` (no limits), prismatic ones with
wide limits.  Parameters are written at their default values.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from generator import algebra as A
from generator.errors import ModelError
from generator.model import DEFAULT_GRAVITY, Model, chain
from generator.model.names import comment_text, fresh_names
from generator.model.tree import ImportResult, JointSpec, Node, build, fold_massless, number_text

MOVING = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
PRISMATIC_LIMIT = 1e6
"""Limits written on exported prismatic joints (m): URDF requires some."""


@dataclass
class _Inertial:
    mass: float | None
    origin: np.ndarray           # 4x4
    inertia: np.ndarray | None   # 3x3


@dataclass
class _Link:
    name: str
    inertial: _Inertial | None
    visuals: list
    collisions: list


@dataclass
class _Mimic:
    joint: str
    multiplier: float
    offset: float


@dataclass
class _Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray | None
    axis: np.ndarray | None
    mimic: _Mimic | None
    limit: ET.Element | None
    dynamics: ET.Element | None
    safety_controller: ET.Element | None
    calibration: ET.Element | None


@dataclass
class _Robot:
    name: str
    links: list[_Link]
    joints: list[_Joint]
    root: ET.Element


def _load(path: Path) -> _Robot:
    """The URDF's links and joints: what a model keeps, read with ElementTree after
    :func:`_check_structure` (every other element is only counted, in the warnings)."""
    source = str(path)
    if not path.is_file():
        raise ModelError(f"{source}: no such file")
    try:
        root = ET.parse(source).getroot()
    except ET.ParseError as e:
        raise ModelError(f"{source}: not a valid XML file: {e}") from None
    _check_structure(source, root)
    links = []
    for el in root.findall("link"):
        inertial = None
        ie = el.find("inertial")
        if ie is not None:
            mass = ie.find("mass")
            inertia = ie.find("inertia")
            inertial = _Inertial(
                None if mass is None else _numbers(mass, "value")[0], _origin(ie.find("origin")),
                None if inertia is None else A.inertia_tensor(
                    [_numbers(inertia, k, "0")[0] for k in ("ixx", "iyy", "izz", "ixy", "iyz", "ixz")]).astype(float))
        links.append(_Link(el.get("name"), inertial, el.findall("visual"), el.findall("collision")))
    joints = []
    for el in root.findall("joint"):
        axis, mimic = el.find("axis"), el.find("mimic")
        joints.append(_Joint(
            el.get("name"), el.get("type"), el.find("parent").get("link"), el.find("child").get("link"),
            None if el.find("origin") is None else _origin(el.find("origin")),
            None if axis is None else _numbers(axis, "xyz", "1 0 0"),
            None if mimic is None else _Mimic(mimic.get("joint"), _numbers(mimic, "multiplier", "1")[0],
                                              _numbers(mimic, "offset", "0")[0]),
            *(el.find(tag) for tag in ("limit", "dynamics", "safety_controller", "calibration"))))
    return _Robot(root.get("name"), links, joints, root)


def _numbers(el: ET.Element, attr: str, default: str | None = None) -> np.ndarray:
    return np.array([float(v) for v in el.get(attr, default).split()])


def _origin(el: ET.Element | None) -> np.ndarray:
    """An ``<origin xyz rpy>`` (each default 0) as a 4x4 pose (URDF: R = Rz(y) Ry(p) Rx(r))."""
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = np.asarray(A.rpy_matrix(_numbers(el, "rpy", "0 0 0")), float)
        T[:3, 3] = _numbers(el, "xyz", "0 0 0")
    return T


def _check_structure(source: str, root: ET.Element) -> None:
    """What :func:`_load` reads, checked first so that a malformed file gets a message
    naming the element."""
    problems = []
    if root.tag != "robot":
        raise ModelError(f"{source}: not a URDF file: the root element is <{root.tag}>, not <robot>")
    if not root.get("name"):
        problems.append(f"{source}: <robot> has no name attribute")
    links = root.findall("link")
    if not links:
        problems.append(f"{source}: <robot> has no <link>")
    for k, link in enumerate(links):
        if not link.get("name"):
            problems.append(f"{source}: <link> number {k + 1} has no name attribute")
        label = f"<link> '{link.get('name')}'" if link.get("name") else f"<link> number {k + 1}"
        problems += _repeated(source, label, link, "inertial")
        for inertial in link.findall("inertial"):
            problems += _repeated(source, f"{label}: its <inertial>", inertial, "origin", "mass", "inertia")
    for k, joint in enumerate(root.findall("joint")):
        label = f"<joint> '{joint.get('name')}'" if joint.get("name") else f"<joint> number {k + 1}"
        if not joint.get("name"):
            problems.append(f"{source}: {label} has no name attribute")
        if not joint.get("type"):
            problems.append(f"{source}: {label} has no type attribute")
        for role in ("parent", "child"):
            el = joint.find(role)
            if el is None or not el.get("link"):
                problems.append(f"{source}: {label} has no <{role} link=...>")
            elif len(joint.findall(role)) > 1:
                shown = ", ".join(repr(e.get("link")) for e in joint.findall(role))
                problems.append(f"{source}: {label} has {len(joint.findall(role))} <{role}> elements (links"
                                f" {shown}): a joint has one {role} link")
        problems += _repeated(source, label, joint, "origin", "axis", "mimic")
    for top, path, attrs in _REQUIRED:
        for owner in root.findall(top):
            for el in owner.findall(path):
                missing = [a for a in attrs if el.get(a) is None]
                if missing:
                    problems.append(f"{source}: {top} '{owner.get('name')}': <{el.tag}> has no "
                                    + ", ".join(missing) + f" attribute{'s' if len(missing) > 1 else ''}")
    for el in root.iter():
        for attr, n in _NUMERIC.get(el.tag, ()):
            text = el.get(attr)
            if text is None:
                continue
            try:
                values = [float(v) for v in text.split()]
            except ValueError:
                values = None
            if values is None or len(values) != n:
                owner = _owner(root, el)
                problems.append(f"{source}: {owner}<{el.tag} {attr}=\"{text}\">: expected {n} number(s)")
    if problems:
        raise ModelError(problems)


def _repeated(source: str, label: str, el: ET.Element, *tags: str) -> list[str]:
    """An element that URDF allows once in ``el``, given more often (urdfdom reads the first)."""
    counts = Counter(child.tag for child in el)
    return [f"{source}: {label} has {counts[tag]} <{tag}> elements: URDF allows one" for tag in tags
            if counts[tag] > 1]


_REQUIRED = (("link", "inertial/mass", ("value",)),
             ("link", "inertial/inertia", ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")),
             ("joint", "mimic", ("joint",)))
"""Attributes URDF requires (urdfdom refuses a file without them), by element."""
_NUMERIC = {"origin": (("xyz", 3), ("rpy", 3)), "axis": (("xyz", 3),), "mass": (("value", 1),),
            "inertia": tuple((a, 1) for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")),
            "mimic": (("multiplier", 1), ("offset", 1)),
            "limit": tuple((a, 1) for a in ("lower", "upper", "effort", "velocity"))}
"""Numeric attributes of the elements that are read, with their number of values."""


def _owner(root: ET.Element, el: ET.Element) -> str:
    """``link 'a': `` or ``joint 'j': `` for an element inside that link or joint."""
    for kind in ("link", "joint"):
        for top in root.findall(kind):
            if any(e is el for e in top.iter()):
                return f"{kind} '{top.get('name')}': "
    return ""


def import_urdf(path: str | Path, name: str | None = None, gravity=None) -> ImportResult:
    """Read a URDF file into a model; raises ModelError listing every problem.

    ``name``: the model name (default: the robot's name); ``gravity``: the
    model's gravity (URDF has none; default ``[0, 0, -9.81]``).
    """
    path = Path(path)
    source = str(path)
    robot = _load(path)
    warnings: list[str] = []
    problems: list[str] = []
    links = {}
    for link in robot.links:
        if link.name in links:
            problems.append(f"{source}: link '{link.name}' is defined twice")
        links[link.name] = link
    parent_joint = {}
    children: dict[str, list] = {n: [] for n in links}
    seen_joints = set()
    for j in robot.joints:
        if j.name in seen_joints:
            problems.append(f"{source}: joint '{j.name}' is defined twice")
        seen_joints.add(j.name)
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                problems.append(f"{source}: joint '{j.name}': its {role} link '{link}' is not defined")
        if j.child in parent_joint:
            problems.append(f"{source}: link '{j.child}' is the child of two joints ('{parent_joint[j.child].name}'"
                            f" and '{j.name}'): a URDF must be a tree")
        parent_joint[j.child] = j
        if j.parent in children:
            children[j.parent].append(j)
    if problems:
        raise ModelError(problems)
    roots = [n for n in links if n not in parent_joint]
    if len(roots) != 1:
        raise ModelError(f"{source}: " + ("no root link (the joints form a loop)" if not roots else
                                          f"{len(roots)} root links ({', '.join(roots)}): the links must"
                                          " form one tree"))
    root = roots[0]

    # A massless root whose only joint is floating (a "world" link): the child is the trunk.
    if _mass(links[root]) == 0.0 and len(children[root]) == 1 and children[root][0].type == "floating":
        j = children[root][0]
        warnings.append(f"{source}: root link '{root}' has no mass and its floating joint '{j.name}' is the"
                        f" free flight of link '{j.child}': link '{j.child}' is the trunk, '{root}' is dropped")
        root = j.child

    # parents first, otherwise in the order of the <link> elements
    order: list = []
    placed: set = set()

    def place(link):
        if link in placed:
            return
        if link != root:
            place(parent_joint[link].parent)
        placed.add(link)
        order.append(link)

    for link in links:
        if link == root or _below(link, root, parent_joint):
            place(link)
    apart = [n for n in links if n not in placed and not (root != roots[0] and n == roots[0])]
    if apart:
        raise ModelError(f"{source}: link(s) {', '.join(apart)} are not connected to the root link"
                         f" '{roots[0]}' (their joints form a loop): the links must form one tree")

    nodes: list[Node] = []
    fixed_mimic: list[str] = []
    for link in order:
        node = _node(links[link], source)
        if link == root:
            if _mass(links[link]) == 0.0 and link.lower() == "world":
                warnings.append(f"{source}: root link '{link}' has no mass: the robot is fixed to the world in"
                                " this URDF, but spacegen's trunk always flies freely")
            nodes.append(node)
            continue
        j = parent_joint[link]
        jl = f"joint '{j.name}' (type {j.type}, child link '{link}')"
        if j.type == "planar" and j.parent == root and _mass(links[root]) == 0.0 and len(children[root]) == 1:
            problems.append(f"{source}: {jl}: the massless root link '{root}' holds the robot by a planar"
                            " joint: spacegen's trunk flies freely in space (give the joint type floating"
                            " for a free flight)")
            continue
        if j.type in ("floating", "planar"):
            problems.append(f"{source}: {jl}: {j.type} joints are not supported below the root (spacegen"
                            " supports revolute, continuous, prismatic and fixed joints); only the root"
                            " link flies freely")
            continue
        if j.type not in MOVING and j.type != "fixed":
            problems.append(f"{source}: {jl}: unknown joint type {j.type!r}")
            continue
        if j.mimic is not None:
            if j.type == "fixed":
                fixed_mimic.append(j.name)
            else:
                problems.append(f"{source}: {jl} mimics joint '{j.mimic.joint}' (multiplier"
                                f" {j.mimic.multiplier}, offset {j.mimic.offset}): mimic joints are not"
                                " supported (spacegen has no coupled coordinates); make it fixed, or an"
                                " independent joint by removing the <mimic>")
                continue
        node.parent = j.parent
        node.placement = np.eye(4) if j.origin is None else np.asarray(j.origin, float)
        if not np.all(np.isfinite(node.placement)):
            problems.append(f"{source}: {jl}: its <origin> has non-finite entries")
            continue
        if j.type in MOVING:
            axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, float).ravel()
            if axis.shape != (3,):
                problems.append(f"{source}: {jl}: its <axis xyz> has {axis.size} number(s), not 3")
                continue
            if not np.all(np.isfinite(axis)) or np.max(np.abs(axis)) > 1e12:
                problems.append(f"{source}: {jl}: its <axis xyz> has non-finite or huge entries"
                                f" ({' '.join(repr(float(v)) for v in axis)})")
                continue
            if not np.linalg.norm(axis) > 1e-9:
                problems.append(f"{source}: {jl}: the axis is zero")
                continue
            node.joints = [JointSpec(j.name, MOVING[j.type], axis / np.linalg.norm(axis))]
        nodes.append(node)
    if fixed_mimic:
        warnings.append(f"{source}: the <mimic> of {len(fixed_mimic)} fixed joint(s) is ignored, since"
                        f" they do not move: {', '.join(fixed_mimic)}")
    if problems:
        raise ModelError(problems)
    # a link dropped for an error above cannot be a parent: only reached without problems
    nodes = fold_massless(nodes, source, warnings)
    warnings += _ignored(path, robot)
    model_name = name or robot.name or path.stem
    header = [f"Imported by spacegen from the URDF {path.name} (robot '{robot.name}').",
              f"Root link '{nodes[0].name}' is the free-floating trunk." + ("" if gravity is not None else
                                                                           " Gravity is the default (URDF has none).")]
    return build(nodes, model_name, source, warnings, header=header,
                 gravity=DEFAULT_GRAVITY if gravity is None else gravity)


def _below(link: str, root: str, parent_joint: dict) -> bool:
    """Whether ``link`` hangs (indirectly) from ``root`` (False for a loop apart from it)."""
    seen = {link}
    while link in parent_joint:
        link = parent_joint[link].parent
        if link == root:
            return True
        if link in seen:
            return False
        seen.add(link)
    return False


def _mass(link) -> float:
    inertial = link.inertial
    if inertial is None or inertial.mass is None:
        return 0.0
    return float(inertial.mass)


def _node(link, source: str) -> Node:
    """The link's inertial as a node.  A link with mass 0 keeps its rotational inertia
    (as Pinocchio does), about no particular point."""
    label = f"link '{link.name}'"
    mass = _mass(link)
    if not math.isfinite(mass):
        raise ModelError(f"{source}: {label}: its mass is not a finite number ({mass!r})")
    if mass < 0.0:
        raise ModelError(f"{source}: {label}: negative mass {mass!r}")
    com = np.zeros(3)
    I = np.zeros((3, 3))
    inertial = link.inertial
    if inertial is not None:
        T = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, float)
        I_in = np.zeros((3, 3)) if inertial.inertia is None else np.asarray(inertial.inertia, float)
        if not np.all(np.isfinite(T)):
            raise ModelError(f"{source}: {label}: its <inertial><origin> has non-finite entries")
        if not np.all(np.isfinite(I_in)):
            raise ModelError(f"{source}: {label}: its <inertia> has non-finite entries")
        R = T[:3, :3]
        if mass != 0.0:
            com = T[:3, 3].copy()
        I = R @ I_in @ R.T
        I = 0.5 * (I + I.T)
    return Node(link.name, None, np.eye(4), [], mass, com, I, label)


def _our_limit(joint) -> bool:
    """True for the wide limits that :func:`export_urdf` writes on a prismatic joint."""
    lim = joint.limit
    return joint.type == "prismatic" and all(
        lim.get(k) is not None and abs(float(lim.get(k))) == PRISMATIC_LIMIT
        for k in ("lower", "upper", "effort", "velocity")) and float(lim.get("lower")) < 0 < float(lim.get("upper"))


def _ignored(path: Path, robot) -> list[str]:
    """One warning naming what the model does not keep."""
    source = str(path)
    parts = []
    for attr, what in (("limit", "limits"), ("dynamics", "damping/friction"),
                       ("safety_controller", "safety controllers"), ("calibration", "calibrations")):
        n = sum(1 for j in robot.joints if getattr(j, attr, None) is not None
                and not (attr == "limit" and _our_limit(j)))
        if n:
            parts.append(f"{what} of {n} joint(s)")
    nv = sum(1 for link in robot.links if link.visuals)
    nc = sum(1 for link in robot.links if link.collisions)
    if nv or nc:
        parts.append(f"visual geometry of {nv} and collision geometry of {nc} link(s)")
    top = Counter(el.tag for el in robot.root if isinstance(el.tag, str) and el.tag not in ("link", "joint"))
    parts += [f"{n} <{tag}> element(s)" for tag, n in sorted(top.items())]
    if not parts:
        return []
    return [f"{source}: ignored (not part of a spacegen model): " + "; ".join(parts)]


# ----------------------------------------------------------------------------- export

def _vec(v) -> str:
    return " ".join(number_text(x) for x in v)


def export_urdf(model: Model) -> tuple[str, list[str]]:
    """URDF text of the model (parameters at their defaults) and the warnings."""
    value = model.resolver(None)
    warnings: list[str] = []
    g = [float(value(v)) for v in model.gravity]
    if np.max(np.abs(np.array(g) - DEFAULT_GRAVITY)) > 0.0:
        warnings.append(f"{model.source}: gravity {g} is not written: URDF has no gravity (simulators"
                        f" assume {list(DEFAULT_GRAVITY)})")
    robot = ET.Element("robot", {"name": model.name})
    robot.append(ET.Comment(
        f" Exported by spacegen from model '{model.name}' ({comment_text(Path(model.source).name, xml=True)})."
        " The first link is the"
        " free-floating trunk: load it with a free-flyer root joint."
        + (f" Parameters at their default values: {', '.join(f'{n} = {v!r}' for n, v in model.parameters)}."
           if model.parameters else "") + " "))
    fresh = fresh_names([*(b.name for b in model.bodies), *(j.name for j in model.joints), PINOCCHIO_ROOT_JOINT])

    links, joints = [], []
    for i, body in enumerate(model.bodies):
        link = ET.Element("link", {"name": body.name})
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", {"xyz": _vec(value(v) for v in body.com), "rpy": "0 0 0"})
        ET.SubElement(inertial, "mass", {"value": number_text(value(body.mass))})
        ixx, iyy, izz, ixy, iyz, ixz = (value(v) for v in body.inertia)
        ET.SubElement(inertial, "inertia", {"ixx": number_text(ixx), "ixy": number_text(ixy), "ixz": number_text(ixz),
                                            "iyy": number_text(iyy), "iyz": number_text(iyz), "izz": number_text(izz)})
        if i == 0:
            links.append(link)
            continue
        xyz = tuple(float(value(v)) for v in body.xyz)
        rpy = tuple(float(value(v)) for v in body.rpy)
        parent = body.parent
        if not body.joints:
            joints.append(_joint(fresh(f"{body.name}_fixed"), "fixed", parent, body.name, xyz, rpy, None))
        for k, joint in enumerate(body.joints):
            last = k == len(body.joints) - 1
            child = body.name if last else fresh(f"{body.name}__{joint.name}")
            if not last:
                links.append(ET.Element("link", {"name": child}))
            u = np.asarray(chain.joint_axis(joint, value), float)
            kind = "continuous" if joint.type == "revolute" else "prismatic"
            jname = joint.name
            if jname == PINOCCHIO_ROOT_JOINT:
                jname = fresh(jname)
                warnings.append(f"{model.source}: joint '{joint.name}' is written as '{jname}': Pinocchio"
                                f" gives that name to the free-flyer it adds, and would attach {child} to it")
            joints.append(_joint(jname, kind, parent, child, xyz if k == 0 else (0, 0, 0),
                                 rpy if k == 0 else (0, 0, 0), u))
            parent = child
        links.append(link)
    for el in links + joints:
        robot.append(el)
    ET.indent(robot, space="  ")
    text = '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
    return text, warnings


PINOCCHIO_ROOT_JOINT = "root_joint"
"""The name of the free-flyer joint that ``buildModelFromUrdf(path, JointModelFreeFlyer())`` adds."""


def _joint(name, kind, parent, child, xyz, rpy, axis) -> ET.Element:
    j = ET.Element("joint", {"name": name, "type": kind})
    ET.SubElement(j, "parent", {"link": parent})
    ET.SubElement(j, "child", {"link": child})
    ET.SubElement(j, "origin", {"xyz": _vec(xyz), "rpy": _vec(rpy)})
    if axis is not None:
        ET.SubElement(j, "axis", {"xyz": _vec(axis)})
    if kind == "prismatic":
        ET.SubElement(j, "limit", {"lower": number_text(-PRISMATIC_LIMIT), "upper": number_text(PRISMATIC_LIMIT),
                                   "effort": number_text(PRISMATIC_LIMIT), "velocity": number_text(PRISMATIC_LIMIT)})
    return j
