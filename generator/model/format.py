"""Model files: loading, validation and the typed, immutable model.

A model is a TOML file (see docs/model-format.md).  :func:`load_model` returns
a :class:`Model` or raises :class:`~generator.errors.ModelError` whose lines
each name the file, the item and the field.  Numbers are SI: m, kg, kg m^2,
rad, m/s^2.
"""

from __future__ import annotations

import json
import math
import re
import unicodedata
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence, Union

import numpy as np

from generator import registry
from generator.errors import ModelError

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
MAX_ABS = 1e12
"""Largest magnitude of any number in a model file: far beyond any SI quantity of a
body chain, and small enough that products of a few of them stay finite."""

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

    def unused_parameters(self) -> tuple[str, ...]:
        """The parameters that no field of the model refers to (they change nothing)."""
        used: set[str] = set()
        fields = [self.gravity]
        for b in self.bodies:
            fields += [b.xyz, b.rpy, (b.mass,), b.com, b.inertia] + [j.axis for j in b.joints]
        for f in fields:
            used.update(v for v in f if isinstance(v, str))
        return tuple(n for n in self.parameter_names if n not in used)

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


def _fmt(v: Any, limit: int = 80) -> str:
    """A value as it would be written in TOML (not Python's repr), shortened."""
    s = _toml(v)
    return s if len(s) <= limit else s[:limit - 3] + "..."


SHOWN_NAME = 80
"""The longest name shown in full in a problem's item (``body #2 'NAME'``); a longer one is cut."""


def _escaped(text: str) -> str:
    """``text`` with its control characters (but tab) and line separators escaped as Python
    writes them, so that a problem stays one line and nothing reaches the terminal raw."""
    return "".join(ch.encode("unicode_escape").decode("ascii")
                   if ch != "\t" and unicodedata.category(ch) in ("Cc", "Zl", "Zp") else ch for ch in text)


def _shown(name: Any) -> str:
    """A name from the file as shown in a problem: escaped (:func:`_escaped`), and cut to its
    first 40 characters (and its length) when longer than :data:`SHOWN_NAME`."""
    text = name if isinstance(name, str) else str(name)
    if len(text) > SHOWN_NAME:
        return _escaped(text[:40]) + f"... ({len(text)} characters)"
    return _escaped(text)


def _toml(v: Any, depth: int = 0) -> str:
    if depth > 8:
        return "..."
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return _escaped(json.dumps(v, ensure_ascii=False))   # json leaves U+0085, U+2028... raw
    if isinstance(v, int):
        if v.bit_length() < 200:
            return str(v)
        return f"{'-' if v < 0 else ''}an integer of about {round(v.bit_length() * math.log10(2))} digits"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x, depth + 1) for x in v[:10]) + (", ...]" if len(v) > 10 else "]")
    if isinstance(v, dict):
        items = list(v.items())
        body = ", ".join(f"{k} = {_toml(x, depth + 1)}" for k, x in items[:10])
        return "{ " + body + (", ... }" if len(items) > 10 else " }") if v else "{}"
    if hasattr(v, "isoformat"):
        return v.isoformat()
    return repr(v)


def _number(v: Any) -> tuple[float | None, str | None]:
    """(the float, None) for a usable number, else (None, the reason)."""
    try:
        x = float(v)
    except OverflowError:
        return None, f"is too large: {_fmt(v)}"
    if not math.isfinite(x):
        return None, f"must be finite, got {_fmt(x)}"
    if abs(x) > MAX_ABS:
        return None, (f"is too large: {_fmt(x)} (at most {MAX_ABS:g} in magnitude; "
                      "numbers are SI: m, kg, kg m^2, rad, m/s^2)")
    return x, None


MAX_MODEL_NAME = 40
"""The model name prefixes every generated identifier (``<name>_body_kinematics``...),
which must stay within C99's 63 significant characters."""
HEADER_NAME_LISTS = {"BODY_NAMES": "the list of body names", "COORDINATE_NAMES": "the list of joint coordinates",
                     "PARAMETER_NAMES": "the list of parameter names",
                     "PARAMETER_DEFAULTS": "the list of parameter defaults"}
"""The header's lists of names and values, ``<MODEL>_<LIST>``."""


def header_macros() -> dict[str, str]:
    """The header's own macros after ``<MODEL>_`` that an index macro of a name
    (``P_<NAME>``, ``Q_<NAME>``, ``BODY_<NAME>``) could repeat, with what each one is."""
    sizes = {f"{registry.size_macro(e, a)}_SIZE": f"the size of the output {a.name} of {e.name}"
             for e, a in registry.sized_outputs()}
    return {**HEADER_NAME_LISTS, **sizes}
C_HEADERS = frozenset("""
assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal stdalign
stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath threads time uchar
wchar wctype
""".split())
"""Standard C headers: a model of that name would write ``<name>.h`` over them."""


RESERVED_PREFIX = "sg"
"""The prefix of the generated C's own identifiers (``sg_sincos``, ``SG_SIMD``, the self-test's
``sg_<function>``): no model name may be it or start with it and '_'."""


def _model_name(ck: "_Checker", name: str) -> str | None:
    """The model name's extra rules: it becomes the file names and the prefix of every C and
    CasADi function (casadi accepts only names with a leading letter, no '__' and no
    trailing '_')."""
    if not name[0].isalpha() or "__" in name or name.endswith("_"):
        ck.add("model", "name", f"{_fmt(name)}: a model name must start with a letter and have no"
               " '__' and no trailing '_' (it prefixes the generated C and CasADi functions)")
        return None
    if name.lower() == RESERVED_PREFIX or name.lower().startswith(RESERVED_PREFIX + "_"):
        ck.add("model", "name", f"{_fmt(name)}: '{RESERVED_PREFIX}' and names that start '{RESERVED_PREFIX}_' (in any"
               f" case) are reserved: the generated C names its own helpers {RESERVED_PREFIX}_... and"
               f" {RESERVED_PREFIX.upper()}_... (the self-test's {RESERVED_PREFIX}_trunk_acc would be"
               " the model's own function)")
        return None
    if len(name) > MAX_MODEL_NAME:
        ck.add("model", "name", f"{_fmt(name)} is longer than {MAX_MODEL_NAME} characters (it prefixes"
               " the generated identifiers, which C99 keeps distinct to 63 characters)")
        return None
    if name.lower() in C_HEADERS or name.lower().removesuffix("_integrators") in C_HEADERS:
        ck.add("model", "name", f"{_fmt(name)}: the generated {name}.h would hide the standard C header"
               f" <{name.lower()}.h>")
        return None
    return name


def check_model_name(name: Any, source: str) -> str:
    """``name`` if it is a valid model name (given by the user, ``--name``), else a
    ModelError naming ``source`` and the rule it breaks."""
    ck = _Checker(source)
    v = ck.name("model", "name", name)
    if v is not None:
        _model_name(ck, v)
    if ck.problems:
        raise ModelError(ck.problems)
    return name


class _Checker:
    """Collects problems; each names the file, the item and the field."""

    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []
        self.bad_parameters: set[str] = set()
        """Parameters defined with a bad value (reported once, where they are defined)."""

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
                if v not in self.bad_parameters:
                    self.add(item, fieldname, f"undefined parameter {_fmt(v)}")
                return None
            return v
        x, why = _number(v)
        if why:
            self.add(item, fieldname, why)
        return x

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
                self.add(item, _shown(k), "unknown key" + (f" (did you mean '{hint}'?)" if hint else "")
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
    scale = float(np.max(np.abs(eig)))
    if not eig[0] > tol * scale:   # relative: a 1 g, 1 mm rod (1e-16 kg m^2) is a body too
        return (f"is not positive definite (eigenvalues {', '.join(f'{e:.6g}' for e in eig)}; the smallest"
                f" must exceed {tol:g} times the largest)")
    a, b, c = eig
    if a + b < c * (1 - 1e-9):
        p = _digits_apart(a + b, c)
        return (f"breaks the triangle inequality: principal moments {a:.{p}g} + {b:.{p}g} = {a + b:.{p}g}"
                f" < {c:.{p}g}")
    return None


def _digits_apart(x: float, y: float) -> int:
    """The fewest significant digits, from 6 to 17, that print x and y differently."""
    return next((p for p in range(6, 18) if f"{x:.{p}g}" != f"{y:.{p}g}"), 17)
