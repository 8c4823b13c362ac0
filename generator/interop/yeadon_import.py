"""Body models from yeadon measurement files (95 anthropometric measurements).

The ``yeadon`` package (Dembia, Moore and Hubbard's implementation of Yeadon's
1990 inertia model) turns the measurements into 40 solids (stadium solids and
a semi-ellipsoid) and their masses, centres of mass and inertias.  We group its
solids into the 14 segments of the bundled gymnast, with the same joints and
axes (29 coordinates), in the neutral pose of yeadon's zero configuration:
upright, arms hanging along the sides, legs straight, and the feet along the
legs (toes pointed: yeadon's foot solids continue the shank).

Frames (ours, as the gymnast's): x forward, y to the subject's left, z up.
yeadon's frame has x to the subject's left, y backward, z up, with its origin
at the centre of the hip-joint level (Ls0): our vector is ``Rz(90 deg)`` times
yeadon's.  The trunk frame is at yeadon's origin (the mid-point between the
hip joint centres); every other body frame is at its proximal joint.

| body | yeadon solids | joint centre (proximal) |
|---|---|---|
| trunk | s0-s4 (hip level to acromion; segments P, T and the chest of C) | origin |
| head | s5-s7 (neck and head, the rest of C) | bottom of s5 (acromion level) |
| upper_arm_l / _r | a0-a1 / b0-b1 (A1 / B1) | shoulder (A1 / B1 origin) |
| forearm_l / _r | a2-a3 / b2-b3 | elbow (A2 / B2 origin) |
| hand_l / _r | a4-a6 / b4-b6 | wrist (top of a4 / b4) |
| thigh_l / _r | j0-j2 / k0-k2 (J1 / K1) | hip (J1 / K1 origin) |
| shank_l / _r | j3-j4 / k3-k4 | knee (J2 / K2 origin) |
| foot_l / _r | j5-j8 / k5-k8 | ankle (top of j5 / k5) |
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import re
import tempfile
import warnings as pywarnings
from pathlib import Path

import numpy as np

from generator.errors import ModelError
from generator.model import load_model
from generator.model.names import short_repr
from generator.model.tree import ImportResult, JointSpec, Node, build

#: (body, parent, yeadon solids, where the joint is: a yeadon segment name or "top:<solid>")
SEGMENTS = (
    ("trunk", None, ("s0", "s1", "s2", "s3", "s4"), None),
    ("head", "trunk", ("s5", "s6", "s7"), "bottom:s5"),
    ("upper_arm_l", "trunk", ("a0", "a1"), "A1"),
    ("forearm_l", "upper_arm_l", ("a2", "a3"), "A2"),
    ("hand_l", "forearm_l", ("a4", "a5", "a6"), "top:a4"),
    ("upper_arm_r", "trunk", ("b0", "b1"), "B1"),
    ("forearm_r", "upper_arm_r", ("b2", "b3"), "B2"),
    ("hand_r", "forearm_r", ("b4", "b5", "b6"), "top:b4"),
    ("thigh_l", "trunk", ("j0", "j1", "j2"), "J1"),
    ("shank_l", "thigh_l", ("j3", "j4"), "J2"),
    ("foot_l", "shank_l", ("j5", "j6", "j7", "j8"), "top:j5"),
    ("thigh_r", "trunk", ("k0", "k1", "k2"), "K1"),
    ("shank_r", "thigh_r", ("k3", "k4"), "K2"),
    ("foot_r", "shank_r", ("k5", "k6", "k7", "k8"), "top:k5"),
)

#: our axes from yeadon's: x forward = -y_yeadon, y left = x_yeadon, z up = z_yeadon
R_OURS_YEADON = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

DENSITY_SETS = ("Dempster", "Chandler", "Clauser")


def _solids(human) -> dict:
    keys = [f"s{i}" for i in range(8)] + [f"a{i}" for i in range(7)] + [f"b{i}" for i in range(7)] \
        + [f"j{i}" for i in range(9)] + [f"k{i}" for i in range(9)]
    vals = human._s + human._a_solids + human._b_solids + human._j_solids + human._k_solids
    return dict(zip(keys, vals))


def _joint_point(human, solids: dict, where: str) -> np.ndarray:
    if where.startswith(("top:", "bottom:")):
        kind, key = where.split(":")
        s = solids[key]
        a, b = np.asarray(s.pos, float).ravel(), np.asarray(s.end_pos, float).ravel()
        return max(a, b, key=lambda p: p[2]) if kind == "top" else min(a, b, key=lambda p: p[2])
    return np.asarray(getattr(human, where).pos, float).ravel()


MASS_RANGE = (5.0, 400.0)
"""Whole-body masses (kg) outside which an import is flagged as implausible."""
MAX_EXTENT = 2.5
"""The largest plausible distance (m) of a joint from the hips."""
MAX_DEPTH = 10
"""The deepest YAML nesting read (a measurement file is flat: one mapping of numbers)."""


def _loader():
    """PyYAML's safe loader, refusing what a measurement file never needs before it is
    expanded: anchors and aliases (an alias bomb grows exponentially) and deep nesting."""
    import yaml

    class Loader(yaml.SafeLoader):
        depth = 0

        def compose_node(self, parent, index):
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent) or event.anchor is not None:
                what = f"alias *{event.anchor}" if isinstance(event, yaml.AliasEvent) else f"anchor &{event.anchor}"
                raise yaml.composer.ComposerError(None, None, f"the {what} is not allowed (a measurement is a"
                                                  " plain number)", event.start_mark)
            if self.depth >= MAX_DEPTH:
                raise yaml.composer.ComposerError(None, None, f"nested more than {MAX_DEPTH} levels deep (a"
                                                  " measurement is a plain number)", event.start_mark)
            self.depth += 1
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

    return Loader


def _yaml_problem(err) -> str:
    """One line for a YAML error: where it is, and what is wrong there."""
    mark = getattr(err, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    tag = re.search(r"tag '(?:tag:yaml\.org,2002:)?([^']*)'", problem)
    if tag and "constructor" in problem:
        problem = f"the tag !!{tag.group(1)} is not allowed (a measurement is a plain number)"
    return f"{where}not a yeadon measurement file (YAML `key: value` lines): {problem}"


def _finite(val: float) -> bool:
    try:
        return math.isfinite(val)
    except OverflowError:   # an int beyond the largest float
        return False


def _check_measurements(path: Path) -> dict:
    """The measurement file as yeadon will read it, checked first: one ``key: number`` per
    key, finite, a positive conversion factor and total mass (yeadon itself ignores a
    total mass that is not positive and keeps the last of two equal keys)."""
    import yaml

    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
        data = yaml.load(text, Loader=_loader())
    except (OSError, UnicodeDecodeError) as e:
        raise ModelError(f"{source}: cannot read: {e}") from None
    except yaml.YAMLError as e:
        raise ModelError(f"{source}: {_yaml_problem(e)}") from None
    except (RecursionError, MemoryError):
        raise ModelError(f"{source}: not a yeadon measurement file (YAML `key: value` lines): nested too"
                         " deeply or too large to read") from None
    if not isinstance(data, dict) or not data:
        raise ModelError(f"{source}: not a yeadon measurement file: expected `key: value` lines"
                         " (95 measurements and measurementconversionfactor)")
    problems = []
    seen: dict[str, int] = {}
    for lineno, line in enumerate(text.splitlines(), 1):
        m = re.match(r"\s*([A-Za-z_]\w*)\s*:", line.split("#", 1)[0])
        if m:
            if m.group(1) in seen:
                problems.append(f"{source}: line {lineno}: {m.group(1)} is given twice (first on line"
                                f" {seen[m.group(1)]})")
            seen.setdefault(m.group(1), lineno)
    for key, val in data.items():
        where = f"{source}: line {seen.get(str(key), '?')}: {key}"
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            problems.append(f"{where}: {short_repr(val)} is not a number")
        elif not _finite(val):
            problems.append(f"{where}: {short_repr(val)} is not finite")
        elif key == "totalmass" and val == -1:
            pass    # yeadon's template (misc/meastemplate.txt) writes -1 for "not measured"
        elif key in ("totalmass", "measurementconversionfactor") and not val > 0:
            problems.append(f"{where}: must be positive, got {val!r}"
                            + (" (or -1, as yeadon's template writes it, for no measured mass)"
                               if key == "totalmass" else ""))
    if problems:
        raise ModelError(problems)
    return data


def _human(yeadon, path: Path, symmetric: bool, density_set: str):
    """(yeadon's Human or the exception it raised, its warnings, what it printed)."""
    # yeadon scales its class-level density table in place when the file gives a
    # total mass: keep it intact for the next import in this process.
    saved = copy.deepcopy(yeadon.Human.segmental_densities)
    out = io.StringIO()
    try:
        with pywarnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(out):
            pywarnings.simplefilter("always")
            human = yeadon.Human(str(path), symmetric=symmetric, density_set=density_set)
    except Exception as e:  # yeadon raises bare Exceptions for bad files
        human = e
    finally:
        yeadon.Human.segmental_densities = saved
    return human, caught, out.getvalue()


def import_yeadon(path: str | Path, name: str | None = None, *, symmetric: bool = True,
                  density_set: str = "Dempster") -> ImportResult:
    """Read a yeadon measurement file into a 14-segment, 29-coordinate model.

    ``symmetric`` (yeadon's default) averages the left and right limbs;
    ``density_set`` is one of yeadon's: Dempster (default), Chandler, Clauser.
    """
    import yeadon

    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise ModelError(f"{source}: no such file")
    if density_set not in DENSITY_SETS:
        raise ModelError(f"{source}: unknown density set {density_set!r} (yeadon has {', '.join(DENSITY_SETS)})")
    data = _check_measurements(path)
    warnings: list[str] = []
    if data.get("totalmass") == -1:
        warnings.append(f"{source}: totalmass -1: no measured mass (yeadon's template value), the masses"
                        f" are those of the {density_set} densities")
    human, caught, printed = _human(yeadon, path, symmetric, density_set)
    scale = 1.0
    if isinstance(human, Exception) and "scale mass by a measured mass" in str(human):
        # yeadon checks its scaled mass to the rounded hundredth (a total mass of 78.745 kg, as in its own
        # sample misc/samplemeasurements/male4.txt, can fail by rounding): read the file without its total
        # mass, and scale every solid's density by the same ratio, as yeadon does
        text = "\n".join(ln for ln in path.read_text(encoding="utf-8").splitlines()
                          if not re.match(r"\s*totalmass\s*:", ln))
        with tempfile.TemporaryDirectory() as tmp:
            bare = Path(tmp) / path.name
            bare.write_text(text, encoding="utf-8")
            human, caught, printed = _human(yeadon, bare, symmetric, density_set)
        if not isinstance(human, Exception):
            scale = float(data["totalmass"]) / float(human.mass)
    if isinstance(human, Exception):  # yeadon raises bare Exceptions for bad files
        raise ModelError(f"{source}: not a valid yeadon measurement file: {human}")
    for w in dict.fromkeys(str(c.message).strip() for c in caught):
        warnings.append(f"{source}: yeadon: {w}")
    lines = [ln.strip() for ln in printed.splitlines() if ln.strip()]
    for ln in dict.fromkeys(lines):     # what yeadon prints ("Fix: stadium set as circle ...")
        n = lines.count(ln)
        warnings.append(f"{source}: yeadon: {ln}" + (f" ({n} times)" if n > 1 else ""))
    if not symmetric:
        warnings.append(f"{source}: yeadon {getattr(yeadon, '__version__', '')} builds the right arm's solids"
                        " from the left arm's perimeters and widths (only the right arm's lengths are used)")
    solids = _solids(human)
    gym = load_model("gymnast")
    joints_of = {b.name: b.joints for b in gym.bodies}
    R = R_OURS_YEADON
    origin: dict[str, np.ndarray] = {}
    nodes = []
    for body, parent, keys, where in SEGMENTS:
        point = np.zeros(3) if where is None else _joint_point(human, solids, where)
        origin[body] = point
        m, com, inertia = human.combine_inertia(list(keys))
        m, inertia = m * scale, np.asarray(inertia, float) * scale
        com = np.asarray(com, float).ravel()
        placement = np.eye(4)
        if parent is not None:
            placement[:3, 3] = R @ (point - origin[parent])
        joints = [JointSpec(j.name, j.type, np.array(j.axis, float)) for j in joints_of[body]]
        nodes.append(Node(body, parent, placement, joints, float(m), R @ (com - point),
                          R @ inertia @ R.T, f"segment '{body}' (yeadon solids {', '.join(keys)})"))
    total = sum(n.mass for n in nodes)
    extent = max(float(np.linalg.norm(p)) for p in origin.values())
    if not (MASS_RANGE[0] <= total <= MASS_RANGE[1]) or extent > MAX_EXTENT:
        warnings.append(f"{source}: implausible for a person: total mass {total:.4g} kg, a joint"
                        f" {extent:.4g} m from the hips; check measurementconversionfactor (1 for"
                        " metres, 0.01 for centimetres, 0.001 for millimetres) and totalmass")
    header = [f"Imported by spacegen from the yeadon measurement file {path.name}"
              f" (yeadon {getattr(yeadon, '__version__', '?')}, density set {density_set},"
              f" symmetric={symmetric}).",
              f"Total mass {total:.6g} kg; 14 segments and the joints of the bundled gymnast"
              " (see docs/interop.md for the segment mapping)."]
    default = path.stem if path.stem.lower().startswith("yeadon") else f"yeadon_{path.stem}"
    return build(nodes, name or default, source, warnings, header=header)
