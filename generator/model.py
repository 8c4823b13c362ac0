"""Model files: loading, validation and the typed, immutable model.

A model is a TOML file (see docs/model-format.md).  :func:`load_model` returns
a :class:`Model` or raises :class:`~generator.errors.ModelError` whose lines
each name the file, the item and the field.  Numbers are SI: m, kg, kg m^2,
rad, m/s^2.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence, Union

import numpy as np

from .errors import ModelError

Value = Union[float, str]
"""A number, or the name of a parameter that stands for one."""

DEFAULT_MODEL = "gymnast"
BUNDLED_MODELS = ("gymnast", "two_link")
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)

C_KEYWORDS = frozenset("""
auto break case char const continue default do double else enum extern float for goto if
inline int long register restrict return short signed sizeof static struct switch typedef
union unsigned void volatile while _Alignas _Alignof _Atomic _Bool _Complex _Generic
_Imaginary _Noreturn _Static_assert _Thread_local bool true false NULL main
""".split())
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
MAX_NAME = 63

TOP_KEYS = {"name", "gravity", "parameters", "body"}
BODY_KEYS = {"name", "parent", "xyz", "rpy", "joints", "mass", "com", "inertia"}
JOINT_KEYS = {"name", "type", "axis"}
JOINT_TYPES = ("revolute", "prismatic")
AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0),
        "-x": (-1.0, 0.0, 0.0), "-y": (0.0, -1.0, 0.0), "-z": (0.0, 0.0, -1.0)}


@dataclass(frozen=True)
class Joint:
    """One joint axis.  ``axis`` is a unit vector in the joint frame (numbers),
    or a vector with parameter entries (normalised where it is evaluated)."""

    name: str
    type: str
    axis: tuple[Value, Value, Value]
    index: int
    """Position of this coordinate in q, qd and qdd."""


@dataclass(frozen=True)
class Body:
    """A rigid body: its joint frame placement in the parent body frame, the
    joint axes applied in order, and its inertia about its centre of mass."""

    name: str
    parent: str | None
    xyz: tuple[Value, Value, Value]
    rpy: tuple[Value, Value, Value]
    joints: tuple[Joint, ...]
    mass: Value
    com: tuple[Value, Value, Value]
    inertia: tuple[Value, Value, Value, Value, Value, Value]
    """(Ixx, Iyy, Izz, Ixy, Iyz, Ixz), kg m^2, URDF sign convention."""


@dataclass(frozen=True)
class Model:
    """A validated tree of rigid bodies; ``bodies[0]`` is the free-floating trunk."""

    name: str
    gravity: tuple[Value, Value, Value]
    parameters: tuple[tuple[str, float], ...]
    bodies: tuple[Body, ...]
    source: str = "<memory>"
    sha256: str = ""
    parent_index: tuple[int, ...] = field(default=(), compare=False)

    @property
    def joints(self) -> tuple[Joint, ...]:
        return tuple(j for b in self.bodies for j in b.joints)

    @property
    def coordinates(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def nq(self) -> int:
        return len(self.joints)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.parameters)

    @property
    def n_params(self) -> int:
        return len(self.parameters)

    def default_parameters(self) -> np.ndarray:
        return np.array([v for _, v in self.parameters], dtype=float)

    def body_index(self, name: str) -> int:
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise KeyError(name)

    def resolver(self, p: Sequence[Any] | None = None):
        """A function mapping a :data:`Value` to a number or expression.

        ``p`` gives the parameters in model order (numbers or sympy symbols);
        the defaults are used when it is None.
        """
        values = dict(zip(self.parameter_names, self.default_parameters() if p is None else p))

        def value(v: Value):
            return values[v] if isinstance(v, str) else v

        return value


def _fmt(v: Any) -> str:
    return repr(v) if not isinstance(v, str) else json.dumps(v)


class _Checker:
    """Collects problems; each names the file, the item and the field."""

    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def add(self, item: str, fieldname: str | None, msg: str) -> None:
        where = f"{item}, field '{fieldname}'" if fieldname else item
        self.problems.append(f"{self.source}: {where}: {msg}")

    def name(self, item: str, fieldname: str, v: Any) -> str | None:
        if not isinstance(v, str):
            self.add(item, fieldname, f"must be a string, got {_fmt(v)}")
            return None
        if not _IDENT.match(v):
            self.add(item, fieldname, f"{_fmt(v)} is not a valid C identifier "
                     "(letters, digits and '_', not starting with a digit)")
            return None
        if v in C_KEYWORDS:
            self.add(item, fieldname, f"{_fmt(v)} is a C keyword or reserved name")
            return None
        if v.startswith("__") or (v.startswith("_") and len(v) > 1 and v[1].isupper()):
            self.add(item, fieldname, f"{_fmt(v)} is reserved in C (leading '__' or '_' and a capital)")
            return None
        if len(v) > MAX_NAME:
            self.add(item, fieldname, f"{_fmt(v)} is longer than {MAX_NAME} characters")
            return None
        return v

    def value(self, item: str, fieldname: str, v: Any, params: Mapping[str, float]) -> Value | None:
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            self.add(item, fieldname, f"must be a number or a parameter name, got {_fmt(v)}")
            return None
        if isinstance(v, str):
            if v not in params:
                self.add(item, fieldname, f"undefined parameter {_fmt(v)}")
                return None
            return v
        if not math.isfinite(v):
            self.add(item, fieldname, f"must be finite, got {v}")
            return None
        return float(v)

    def vector(self, item: str, fieldname: str, v: Any, n: int, params) -> tuple | None:
        if not isinstance(v, list):
            self.add(item, fieldname, f"must be a list of {n} numbers, got {_fmt(v)}")
            return None
        if len(v) != n:
            self.add(item, fieldname, f"must have {n} entries, got {len(v)}")
            return None
        out = [self.value(item, f"{fieldname}[{k}]", x, params) for k, x in enumerate(v)]
        return None if any(x is None for x in out) else tuple(out)

    def keys(self, item: str, d: Mapping, allowed: Iterable[str]) -> None:
        allowed = set(allowed)
        for k in d:
            if k not in allowed:
                hint = _close(k, allowed)
                self.add(item, k, "unknown key" + (f" (did you mean '{hint}'?)" if hint else "")
                         + f"; allowed: {', '.join(sorted(allowed))}")


def _close(k: str, allowed: Iterable[str]) -> str | None:
    import difflib
    m = difflib.get_close_matches(k, sorted(allowed), n=1, cutoff=0.6)
    return m[0] if m else None


def _num(v: Value, params: Mapping[str, float]) -> float:
    return params[v] if isinstance(v, str) else v


def check_inertia(I: np.ndarray, tol: float = 1e-12) -> str | None:
    """None when the 3x3 tensor is a physical inertia, else the reason."""
    if not np.all(np.isfinite(I)):
        return "has non-finite entries"
    eig = np.linalg.eigvalsh(I)
    scale = max(1.0, float(np.max(np.abs(eig))))
    if eig[0] <= tol * scale:
        return f"is not positive definite (eigenvalues {', '.join(f'{e:.6g}' for e in eig)})"
    a, b, c = eig
    if a + b < c * (1 - 1e-9):
        return (f"breaks the triangle inequality: principal moments {a:.6g} + {b:.6g} < {c:.6g}")
    return None


def model_from_dict(data: Any, source: str = "<memory>", sha256: str | None = None) -> Model:
    """Validate a parsed model file and build the :class:`Model`.

    Raises ModelError listing every problem found.
    """
    ck = _Checker(source)
    if not isinstance(data, dict):
        raise ModelError(f"{source}: the model must be a TOML table")
    ck.keys("model", data, TOP_KEYS)

    name = None
    if "name" not in data:
        ck.add("model", "name", "missing")
    else:
        name = ck.name("model", "name", data["name"])

    params: dict[str, float] = {}
    raw_params = data.get("parameters", {})
    if not isinstance(raw_params, dict):
        ck.add("model", "parameters", "must be a table of name = number")
        raw_params = {}
    for pname, pval in raw_params.items():
        item = f"parameter '{pname}'"
        if ck.name(item, "name", pname) is None:
            continue
        if isinstance(pval, bool) or not isinstance(pval, (int, float)):
            ck.add(item, "value", f"must be a number, got {_fmt(pval)}")
            continue
        if not math.isfinite(pval):
            ck.add(item, "value", f"must be finite, got {pval}")
            continue
        params[pname] = float(pval)

    gravity = ck.vector("model", "gravity", data.get("gravity", list(DEFAULT_GRAVITY)), 3, params)

    raw_bodies = data.get("body")
    if raw_bodies is None:
        ck.add("model", "body", "no [[body]] entries: a model needs at least the trunk")
        raw_bodies = []
    elif not isinstance(raw_bodies, list) or not all(isinstance(b, dict) for b in raw_bodies):
        ck.add("model", "body", "must be an array of tables ([[body]])")
        raw_bodies = []

    names_seen: dict[str, str] = {}
    joint_names: dict[str, str] = {}
    body_names = [b.get("name") if isinstance(b.get("name"), str) else None for b in raw_bodies]
    bodies: list[Body] = []
    parent_index: list[int] = []
    coord = 0
    for k, b in enumerate(raw_bodies):
        label = f"body #{k + 1}" + (f" '{body_names[k]}'" if body_names[k] else "")
        ck.keys(label, b, BODY_KEYS)
        bname = ck.name(label, "name", b["name"]) if "name" in b else None
        if "name" not in b:
            ck.add(label, "name", "missing")
        if bname is not None:
            if bname in names_seen:
                ck.add(label, "name", f"duplicate body name '{bname}' (also {names_seen[bname]})")
            else:
                names_seen[bname] = label

        parent = None
        pidx = -1
        if k == 0:
            for f in ("parent", "joints", "xyz", "rpy"):
                if f in b:
                    ck.add(label, f, "the first body is the free-floating trunk: it has no parent,"
                           " no joint frame and no joints")
        else:
            if "parent" not in b:
                ck.add(label, "parent", "missing (only the first body, the trunk, has no parent)")
            else:
                parent = b["parent"]
                if not isinstance(parent, str):
                    ck.add(label, "parent", f"must be a body name, got {_fmt(parent)}")
                    parent = None
                elif parent == bname:
                    ck.add(label, "parent", f"cycle: body '{bname}' is its own parent")
                elif parent in body_names[:k]:
                    pidx = body_names.index(parent)
                elif parent in body_names[k + 1:]:
                    chain = _cycle(body_names, raw_bodies, k)
                    if chain:
                        ck.add(label, "parent", "cycle: " + " -> ".join(chain))
                    else:
                        ck.add(label, "parent", f"parent '{parent}' is defined after its child;"
                               " define every body after its parent")
                else:
                    hint = _close(parent, [n for n in body_names if n])
                    ck.add(label, "parent", f"unknown parent '{parent}'"
                           + (f" (did you mean '{hint}'?)" if hint else ""))

        xyz = ck.vector(label, "xyz", b.get("xyz", [0.0, 0.0, 0.0]), 3, params)
        rpy = ck.vector(label, "rpy", b.get("rpy", [0.0, 0.0, 0.0]), 3, params)

        joints: list[Joint] = []
        raw_joints = b.get("joints", []) if k > 0 else []
        if not isinstance(raw_joints, list):
            ck.add(label, "joints", "must be an array of tables {name, type, axis}")
            raw_joints = []
        for jk, j in enumerate(raw_joints):
            jl = f"{label}, joint #{jk + 1}"
            if not isinstance(j, dict):
                ck.add(jl, None, f"must be a table {{ name, type, axis }}, got {_fmt(j)}")
                continue
            if isinstance(j.get("name"), str):
                jl += f" '{j['name']}'"
            ck.keys(jl, j, JOINT_KEYS)
            jname = ck.name(jl, "name", j["name"]) if "name" in j else None
            if "name" not in j:
                ck.add(jl, "name", "missing")
            if jname is not None:
                if jname in joint_names:
                    ck.add(jl, "name", f"duplicate joint name '{jname}' (also {joint_names[jname]})")
                elif jname in params:
                    ck.add(jl, "name", f"joint name '{jname}' is also a parameter name")
                else:
                    joint_names[jname] = jl
            jtype = j.get("type")
            if jtype not in JOINT_TYPES:
                ck.add(jl, "type", f"must be one of {', '.join(JOINT_TYPES)}, got {_fmt(jtype)}")
            axis = _axis(ck, jl, j.get("axis"), params)
            if jname is not None and jtype in JOINT_TYPES and axis is not None:
                joints.append(Joint(jname, jtype, axis, coord))
            coord += 1

        mass = None
        if "mass" not in b:
            ck.add(label, "mass", "missing")
        else:
            mass = ck.value(label, "mass", b["mass"], params)
            if mass is not None and not _num(mass, params) > 0.0:
                ck.add(label, "mass", f"must be positive, got {_num(mass, params)!r}"
                       + (f" (parameter '{mass}')" if isinstance(mass, str) else ""))
                mass = None
        com = ck.vector(label, "com", b["com"], 3, params) if "com" in b else None
        if "com" not in b:
            ck.add(label, "com", "missing")
        inertia = ck.vector(label, "inertia", b["inertia"], 6, params) if "inertia" in b else None
        if "inertia" not in b:
            ck.add(label, "inertia", "missing (Ixx Iyy Izz Ixy Iyz Ixz about the centre of mass)")
        if inertia is not None:
            ixx, iyy, izz, ixy, iyz, ixz = (_num(v, params) for v in inertia)
            why = check_inertia(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
            if why:
                ck.add(label, "inertia", why)
                inertia = None

        if None not in (bname, xyz, rpy, mass, com, inertia):
            bodies.append(Body(bname, parent, xyz, rpy, tuple(joints), mass, com, inertia))
            parent_index.append(pidx)

    if gravity is None or ck.problems:
        raise ModelError(ck.problems or [f"{source}: invalid model"])
    if sha256 is None:
        sha256 = hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()
    return Model(name, gravity, tuple(params.items()), tuple(bodies), source, sha256,
                 tuple(parent_index))


def _cycle(names: list, raw: list, k: int) -> list[str] | None:
    """The parent chain from body k when it loops back to itself, else None."""
    chain = [names[k]]
    seen = {k}
    cur = k
    while True:
        parent = raw[cur].get("parent")
        if not isinstance(parent, str) or parent not in names:
            return None
        cur = names.index(parent)
        chain.append(parent)
        if cur == k:
            return chain
        if cur in seen:
            return None
        seen.add(cur)


def _axis(ck: _Checker, item: str, v: Any, params) -> tuple | None:
    if v is None:
        ck.add(item, "axis", "missing: \"x\", \"y\", \"z\" or a vector [ux, uy, uz]")
        return None
    if isinstance(v, str):
        if v not in AXES:
            ck.add(item, "axis", f"must be \"x\", \"y\", \"z\" (optionally with '-') or a vector, got {_fmt(v)}")
            return None
        return AXES[v]
    vec = ck.vector(item, "axis", v, 3, params)
    if vec is None:
        return None
    num = np.array([_num(x, params) for x in vec])
    n = float(np.linalg.norm(num))
    if not n > 1e-9:
        ck.add(item, "axis", f"is zero: {list(num)}")
        return None
    if any(isinstance(x, str) for x in vec):
        return vec
    u = tuple(float(x) for x in num / n)
    for key, ax in AXES.items():
        if np.allclose(u, ax, atol=1e-15):
            return ax
    return u


def load_model_text(text: str, source: str = "<string>") -> Model:
    """Parse and validate model TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ModelError(f"{source}: not valid TOML: {e}") from None
    return model_from_dict(data, source, hashlib.sha256(text.encode()).hexdigest())


def bundled_model_path(name: str):
    return resources.files("generator").joinpath("models", f"{name}.toml")


def load_model(spec: str | Path | None = None) -> Model:
    """Load a model from a file path, or a bundled model by name (default: gymnast)."""
    if spec is None:
        spec = DEFAULT_MODEL
    path = Path(spec)
    if not path.exists() and str(spec) in BUNDLED_MODELS:
        res = bundled_model_path(str(spec))
        return load_model_text(res.read_text(encoding="utf-8"), f"{spec} (bundled)")
    if not path.exists():
        raise ModelError(f"{spec}: no such file (bundled models: {', '.join(BUNDLED_MODELS)})")
    if path.is_dir():
        raise ModelError(f"{spec}: is a folder, not a model file")
    try:
        raw = path.read_bytes()
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelError(f"{spec}: not a UTF-8 text file") from None
    except OSError as e:
        raise ModelError(f"{spec}: cannot read: {e.strerror}") from None
    return load_model_text(text, str(spec))
