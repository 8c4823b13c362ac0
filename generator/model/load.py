"""Reading model files: TOML text or a dict to a validated :class:`~generator.model.format.Model`.

:func:`load_model` returns a Model or raises :class:`~generator.errors.ModelError`
whose lines each name the file, the item and the field.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from generator import algebra as A
from generator.errors import ModelError
from generator.model import chain
from generator.model.format import (
    AXES,
    BODY_KEYS,
    BUNDLED_MODELS,
    DEFAULT_GRAVITY,
    DEFAULT_MODEL,
    JOINT_KEYS,
    JOINT_TYPES,
    MAX_NAME,
    TOP_KEYS,
    Body,
    Joint,
    Model,
    _Checker,
    _close,
    _escaped,
    _fmt,
    _model_name,
    _num,
    _number,
    _shown,
    check_inertia,
    header_macros,
)


def model_from_dict(data: Any, source: str = "<memory>", sha256: str | None = None) -> Model:
    """Validate a parsed model file and build the :class:`Model`.

    Raises ModelError listing every problem found, in the order of the file: the top
    level, the parameters, the gravity, then each body (name, parent, placement,
    joints, inertial data), then the lengths of the header's macro names.
    """
    ck = _Checker(source)
    if not isinstance(data, dict):
        raise ModelError(f"{source}: the model must be a TOML table")
    ck.keys("model", data, TOP_KEYS)
    name = _model_name_field(ck, data)
    params = _parameters(ck, data.get("parameters", {}))
    gravity = ck.vector("model", "gravity", data.get("gravity", list(DEFAULT_GRAVITY)), 3, params)
    taken = _Taken()
    bodies, parent_index = _bodies(ck, _body_tables(ck, data), params, taken)
    _macro_problems(ck, name, [(f"parameter '{n}'", n) for n in params],
                    [(label, n) for n, label in taken.joints.items()],
                    [(label, n) for n, label in taken.body_folded.values()])
    if gravity is None or ck.problems:
        raise ModelError(ck.problems or [f"{source}: invalid model"])
    if sha256 is None:
        sha256 = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()
    model = Model(name, gravity, tuple(params.items()), tuple(bodies), source, sha256,
                  tuple(parent_index))
    why = _numeric_problem(model)
    if why:
        raise ModelError(f"{source}: model: {why}")
    return model


@dataclass
class _Taken:
    """The body and joint names read so far (label of each), and their upper-case forms."""

    bodies: dict[str, str] = field(default_factory=dict)
    body_folded: dict[str, tuple[str, str]] = field(default_factory=dict)
    joints: dict[str, str] = field(default_factory=dict)
    joint_folded: dict[str, tuple[str, str]] = field(default_factory=dict)


def _model_name_field(ck: _Checker, data: dict) -> str | None:
    if "name" not in data:
        ck.add("model", "name", "missing")
        return None
    name = ck.name("model", "name", data["name"])
    return _model_name(ck, name) if name is not None else None


def _parameters(ck: _Checker, raw: Any) -> dict[str, float]:
    """The ``[parameters]`` table: name = number, no two names equal but for case."""
    params: dict[str, float] = {}
    folded_names: dict[str, str] = {}
    if not isinstance(raw, dict):
        ck.add("model", "parameters", "must be a table of name = number")
        return params
    for pname, pval in raw.items():
        item = f"parameter '{_shown(pname)}'"
        if ck.name(item, "name", pname) is None:
            continue
        if isinstance(pval, bool) or not isinstance(pval, (int, float)):
            ck.add(item, "value", f"must be a number, got {_fmt(pval)}")
            ck.bad_parameters.add(pname)
            continue
        x, why = _number(pval)
        if why:
            ck.add(item, "value", why)
            ck.bad_parameters.add(pname)
            continue
        folded = pname.upper()
        if folded in folded_names:
            ck.add(item, "name", f"'{pname}' differs from parameter '{folded_names[folded]}' only in case"
                   " (the generated C macros are upper case)")
            continue
        folded_names[folded] = pname
        params[pname] = x
    return params


def _body_tables(ck: _Checker, data: dict) -> list[dict]:
    """The ``[[body]]`` array of tables, or [] after reporting what is wrong with it."""
    raw_bodies = data.get("body")
    if raw_bodies is None:
        ck.add("model", "body", "no [[body]] entries: a model needs at least the trunk")
        return []
    if not isinstance(raw_bodies, list) or not all(isinstance(b, dict) for b in raw_bodies):
        ck.add("model", "body", "must be an array of tables ([[body]])")
        return []
    if not raw_bodies:
        ck.add("model", "body", "is empty: a model needs at least the trunk [[body]]")
    return raw_bodies


def _bodies(ck: _Checker, raw_bodies: list[dict], params: dict[str, float],
            taken: _Taken) -> tuple[list[Body], list[int]]:
    """The valid bodies, and the index of each one's parent (-1 for the trunk)."""
    body_names = [b.get("name") if isinstance(b.get("name"), str) else None for b in raw_bodies]
    bodies: list[Body] = []
    parent_index: list[int] = []
    coord = 0
    for k, b in enumerate(raw_bodies):
        label = f"body #{k + 1}" + (f" '{_shown(body_names[k])}'" if body_names[k] else "")
        ck.keys(label, b, BODY_KEYS)
        bname = _body_name(ck, label, b, taken)
        parent, pidx = _parent(ck, label, b, k, bname, body_names, raw_bodies)
        xyz = ck.vector(label, "xyz", b.get("xyz", [0.0, 0.0, 0.0]), 3, params)
        rpy = ck.vector(label, "rpy", b.get("rpy", [0.0, 0.0, 0.0]), 3, params)
        joints, coord = _joints(ck, label, b.get("joints", []) if k > 0 else [], params, taken, coord)
        mass, com, inertia = _inertial(ck, label, b, params)
        if None not in (bname, xyz, rpy, mass, com, inertia):
            bodies.append(Body(bname, parent, xyz, rpy, tuple(joints), mass, com, inertia))
            parent_index.append(pidx)
    return bodies, parent_index


def _body_name(ck: _Checker, label: str, b: dict, taken: _Taken) -> str | None:
    bname = ck.name(label, "name", b["name"]) if "name" in b else None
    if "name" not in b:
        ck.add(label, "name", "missing")
    if bname is not None:
        _claim(ck, label, "body", bname, taken.bodies, taken.body_folded)
    return bname


def _claim(ck: _Checker, label: str, kind: str, name: str, names: dict[str, str],
           folded: dict[str, tuple[str, str]]) -> bool:
    """Take ``name`` (of a ``kind``, body or joint) for ``label``, unless ``names`` has it or
    ``folded`` its upper-case form: then report the clash and return False."""
    if name in names:
        ck.add(label, "name", f"duplicate {kind} name '{name}' (also {names[name]})")
        return False
    if name.upper() in folded:
        other, where = folded[name.upper()]
        ck.add(label, "name", f"{kind} name '{name}' differs from '{other}' ({where}) only in"
               " case (the generated C macros are upper case)")
        return False
    names[name] = label
    folded[name.upper()] = (name, label)
    return True


def _parent(ck: _Checker, label: str, b: dict, k: int, bname: str | None, body_names: list,
            raw_bodies: list[dict]) -> tuple[str | None, int]:
    """Body k's parent and its index: a body defined before it; the trunk (k = 0) has none."""
    if k == 0:
        for f in ("parent", "joints", "xyz", "rpy"):
            if f in b:
                ck.add(label, f, "the first body is the free-floating trunk: it has no parent,"
                       " no joint frame and no joints")
        return None, -1
    if "parent" not in b:
        ck.add(label, "parent", "missing (only the first body, the trunk, has no parent)")
        return None, -1
    parent = b["parent"]
    if not isinstance(parent, str):
        ck.add(label, "parent", f"must be a body name, got {_fmt(parent)}")
        return None, -1
    if parent == bname:
        ck.add(label, "parent", f"cycle: body '{bname}' is its own parent")
    elif parent in body_names[:k]:
        return parent, body_names.index(parent)
    elif parent in body_names[k + 1:]:
        loop = _cycle(body_names, raw_bodies, k)
        if loop:
            ck.add(label, "parent", "cycle: " + " -> ".join(map(_shown, loop)))
        else:
            ck.add(label, "parent", f"parent '{_shown(parent)}' is defined after its child;"
                   " define every body after its parent")
    else:
        hint = _close(parent, [n for n in body_names if n])
        ck.add(label, "parent", f"unknown parent '{_shown(parent)}'"
               + (f" (did you mean '{_shown(hint)}'?)" if hint else ""))
    return parent, -1


def _joints(ck: _Checker, label: str, raw_joints: Any, params: dict[str, float], taken: _Taken,
            coord: int) -> tuple[list[Joint], int]:
    """The valid joints of one body, and the next free coordinate index (every joint
    table takes one, valid or not)."""
    joints: list[Joint] = []
    if not isinstance(raw_joints, list):
        ck.add(label, "joints", "must be an array of tables {name, type, axis}")
        return joints, coord
    for jk, j in enumerate(raw_joints):
        jl = f"{label}, joint #{jk + 1}"
        if not isinstance(j, dict):
            ck.add(jl, None, f"must be a table {{ name, type, axis }}, got {_fmt(j)}")
            continue
        if isinstance(j.get("name"), str):
            jl += f" '{_shown(j['name'])}'"
        ck.keys(jl, j, JOINT_KEYS)
        jname = ck.name(jl, "name", j["name"]) if "name" in j else None
        if "name" not in j:
            ck.add(jl, "name", "missing")
        claimed = jname is not None and _claim(ck, jl, "joint", jname, taken.joints, taken.joint_folded)
        if claimed and jname in params:
            ck.add(jl, "name", f"joint name '{jname}' is also a parameter name")
        jtype = j.get("type")
        if "type" not in j:
            ck.add(jl, "type", f"missing (one of {', '.join(JOINT_TYPES)})")
        elif jtype not in JOINT_TYPES:
            ck.add(jl, "type", f"must be one of {', '.join(JOINT_TYPES)}, got {_fmt(jtype)}")
        axis = _axis(ck, jl, j.get("axis"), params)
        if jname is not None and jtype in JOINT_TYPES and axis is not None:
            joints.append(Joint(jname, jtype, axis, coord))
        coord += 1
    return joints, coord


def _inertial(ck: _Checker, label: str, b: dict, params: dict[str, float]) -> tuple:
    """(mass, com, inertia) of one body, each None when missing or invalid."""
    mass = None
    if "mass" not in b:
        ck.add(label, "mass", "missing")
    else:
        mass = ck.value(label, "mass", b["mass"], params)
        if mass is not None and not _num(mass, params) > 0.0:
            ck.add(label, "mass", f"must be positive, got {_fmt(_num(mass, params))}"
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
    return mass, com, inertia


def _macro_problems(ck: "_Checker", name: str | None, params, joints, bodies) -> None:
    """The header's index macros ``<MODEL>_P_<NAME>``, ``<MODEL>_Q_<NAME>`` and
    ``<MODEL>_BODY_<NAME>`` must not be one of its other macros (:func:`header_macros`),
    and must fit C99's 63 significant characters of a macro name."""
    own = header_macros()
    for infix, items in (("P", params), ("Q", joints), ("BODY", bodies)):
        for label, n in items:
            if f"{infix}_{n.upper()}" in own:
                ck.add(label, "name", f"'{n}' is reserved: the header defines <MODEL>_{infix}_{n.upper()}"
                       f" for {own[f'{infix}_{n.upper()}']}")
                continue
            if name is None:
                continue
            macro = f"{name.upper()}_{infix}_{n.upper()}"
            if len(macro) > MAX_NAME:
                ck.add(label, "name", f"'{n}' makes the header macro {macro} {len(macro)} characters long;"
                       f" C99 keeps macro names distinct to {MAX_NAME} (shorten this name or the model name)")
                continue
            # the header's own macros can be longer than 63 (a 40-character model name): an index
            # macro equal to the first 63 characters of one is the same macro to C99
            twin = next((m for m in own if len(f"{name}_{m}") > MAX_NAME
                         and f"{name.upper()}_{m}"[:MAX_NAME] == macro), None)
            if twin is not None:
                ck.add(label, "name", f"'{n}' makes the header macro {macro}, the first {MAX_NAME} characters of"
                       f" the header's {name.upper()}_{twin} ({own[twin]}): C99 keeps macro names distinct only"
                       f" to {MAX_NAME} (shorten this name or the model name)")


MAX_COND = 1e13
"""The largest condition number of the trunk system at the neutral pose a model may have."""


def parameter_problems(model: Model, p) -> list[str]:
    """What the model's rules say of the parameter values ``p`` (in model order) in place
    of the defaults (empty when they are fine): each value finite and within
    :data:`~generator.model.format.MAX_ABS`; the masses, inertias and joint axes that use
    parameters positive, physical and nonzero; the trunk system at the neutral pose
    numerically positive definite and well conditioned.  Each problem names the body and
    field, or the parameter."""
    values = np.asarray(p, dtype=float).reshape(-1)
    if values.size != model.n_params:
        return [f"model '{model.name}' has {model.n_params} parameters, {values.size} values were given"]
    problems = []
    for name, x in zip(model.parameter_names, values):
        why = _number(float(x))[1]
        if why:
            problems.append(f"parameter '{name}' {why}")
    if problems:
        return problems
    value = model.resolver(values)

    def given(fields) -> str:
        return ", ".join(f"{f} = {_fmt(float(value(f)))}" for f in dict.fromkeys(
            f for f in fields if isinstance(f, str)))

    for b in model.bodies:
        label = f"body '{b.name}'"
        if isinstance(b.mass, str) and not value(b.mass) > 0.0:
            problems.append(f"{label}, field 'mass': must be positive, got {_fmt(float(value(b.mass)))}"
                            f" (parameter {given([b.mass])})")
        if any(isinstance(f, str) for f in b.inertia):
            ixx, iyy, izz, ixy, iyz, ixz = (float(value(f)) for f in b.inertia)
            why = check_inertia(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
            if why:
                problems.append(f"{label}, field 'inertia': {why} (parameters {given(b.inertia)})")
        for j in b.joints:
            if any(isinstance(f, str) for f in j.axis) and \
                    not np.linalg.norm([float(value(f)) for f in j.axis]) > 1e-9:
                problems.append(f"joint '{j.name}', field 'axis': is zero (parameters {given(j.axis)})")
    if not problems:
        why = _numeric_problem(model, values)
        if why:
            problems.append(f"model, with the parameters {given(model.parameter_names)}: {why}")
    return problems


def _numeric_problem(model: Model, p=None) -> str | None:
    """None when the whole-body inertia at the neutral pose (what ``spacegen check``
    prints; the parameters ``p``, default their defaults) is finite and its 6x6 trunk
    system numerically positive definite, else the reason.

    Every field is valid by then; this catches numbers of wildly different
    scales (a centre of mass 1e9 m from the frame of a body of inertia 1, say),
    whose whole-body inertia is positive definite in exact arithmetic only.
    """
    with np.errstate(all="ignore"):
        try:
            J_star = chain.composite_inertia(model, model.resolver(p), np.zeros(model.nq))
            system = A.trunk_system_matrix(J_star)
            ok = bool(np.all(np.isfinite(J_star)) and np.all(np.isfinite(system)))
            if ok:
                np.linalg.cholesky(system)
                cond = float(np.linalg.cond(system))
        except (np.linalg.LinAlgError, ArithmeticError, ValueError):
            ok = False
    if ok and not cond <= MAX_COND:
        return (f"its 6x6 trunk system at the neutral pose has the condition number {cond:.3g} (more than"
                f" {MAX_COND:g}): solving it in double precision would keep fewer than 3 digits (numbers of very"
                " different scales? all numbers are SI: m, kg, kg m^2, rad, m/s^2)")
    if ok:
        return None
    return ("cannot be evaluated at the neutral pose: its whole-body inertia is not"
            " numerically positive definite (numbers of very different scales? all numbers"
            " are SI: m, kg, kg m^2, rad, m/s^2)")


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
    num = np.array([_num(x, params) for x in vec], dtype=float)
    n = float(np.linalg.norm(num))
    if not n > 1e-9:
        shown = "[" + ", ".join(_fmt(float(x)) for x in num) + "]"
        via = " (with the parameters' default values)" if any(isinstance(x, str) for x in vec) else ""
        ck.add(item, "axis", f"is zero{via}: {shown}; a joint axis needs a direction")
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
    except ValueError as e:  # TOMLDecodeError, or an integer literal of over 4300 digits
        other = _other_format(text, source)
        if other:
            raise ModelError(f"{source}: not a model file (TOML) but, it seems, a {other} file: make a"
                             f" model of it with `spacegen import {source} -o model.toml`") from None
        raise ModelError(f"{source}: not valid TOML: {e}{_toml_hint(text, str(e))}") from None
    except RecursionError:
        raise ModelError(f"{source}: not readable as TOML: arrays or tables are nested too deeply") from None
    if not data:
        raise ModelError(f"{source}: the file is empty (or only comments): a model needs a name"
                         " and at least the trunk [[body]]")
    return model_from_dict(data, source, hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest())


IMPORTED_SUFFIXES = {".urdf": "URDF", ".xml": "URDF", ".biomod": "bioMod", ".yaml": "yeadon measurement",
                     ".yml": "yeadon measurement"}
"""Suffixes of the files that ``spacegen import`` reads, and what they are."""


def _other_format(text: str, source: str) -> str | None:
    """The kind of file ``spacegen import`` reads that this text (not TOML) seems to be."""
    head = text.lstrip()[:200].lower()
    if head.startswith("<") and "<robot" in text:
        return "URDF"
    if re.match(r"(//[^\n]*\n\s*)*version\s+\d", head):
        return "bioMod"
    first = next((ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")), "")
    if re.match(r"[A-Za-z_]\w*\s*:\s*[-+.\d]", first):
        return "yeadon measurement"
    return IMPORTED_SUFFIXES.get(Path(source).suffix.lower())


def _toml_hint(text: str, msg: str) -> str:
    """The offending line, and what a duplicate key most likely is."""
    m = re.search(r"at line (\d+)", msg)
    if not m:
        return ""
    lines = text.splitlines()
    n = int(m.group(1))
    if not 1 <= n <= len(lines):
        return ""
    line = lines[n - 1].strip()
    hint = f"; line {n}: {_escaped(line if len(line) <= 80 else line[:77] + '...')}"
    if "overwrite" in msg or "twice" in msg:
        k = re.match(r"""^\[*\s*("[^"]*"|'[^']*'|[A-Za-z0-9_.-]+)""", line)
        key = k.group(1).strip("\"'") if k else ""
        hint += (f" (key '{_shown(key)}' is given twice" if key else " (a key is given twice") + \
            ": names of parameters and fields must be unique)"
    return hint


def bundled_model_path(name: str):
    return resources.files("generator").joinpath("models", f"{name}.toml")


def _is_bundled(spec: str | Path) -> bool:
    """Whether ``spec`` names a bundled model: one of their names, and no such file here (a
    folder of that name, such as generated output, does not hide the model)."""
    try:
        a_file = Path(spec).exists() and not Path(spec).is_dir()
    except (OSError, ValueError):
        a_file = False
    return not a_file and str(spec) in BUNDLED_MODELS


def model_file(spec: str | Path | None = None) -> Path:
    """The file that :func:`load_model` reads for ``spec``: the path given, or for the name of
    a bundled model its file in the package (which no command may write over)."""
    spec = DEFAULT_MODEL if spec is None else spec
    return Path(str(bundled_model_path(str(spec)))) if _is_bundled(spec) else Path(spec)


def load_model(spec: str | Path | None = None) -> Model:
    """Load a model from a file path, or a bundled model by name (default: gymnast)."""
    if spec is None:
        spec = DEFAULT_MODEL
    if _is_bundled(spec):
        res = bundled_model_path(str(spec))
        return load_model_text(res.read_text(encoding="utf-8"), f"{spec} (bundled)")
    path = Path(spec)
    try:
        exists = path.exists()
    except (OSError, ValueError):
        exists = False
    if not exists:
        raise ModelError(f"{spec}: no such file (bundled models: {', '.join(BUNDLED_MODELS)})")
    if path.is_dir():
        raise ModelError(f"{spec}: is a folder, not a model file")
    try:
        raw = path.read_bytes()
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ModelError(f"{spec}: not a UTF-8 text file (byte {raw[e.start]:#04x} at offset"
                         f" {e.start} is not UTF-8)") from None
    except OSError as e:
        raise ModelError(f"{spec}: cannot read: {e.strerror}") from None
    return load_model_text(text, str(spec))
