"""One ctypes binding for every generated function, derived from :mod:`generator.registry`.

:class:`CModel` has one method per ``expression`` and ``pair`` entry, :class:`CIntegrators`
one per ``integrator`` entry.  A method takes the entry's inputs in C order, except that
optional arguments (``p``, scalars with defaults) come last as keywords; it checks every
array against the model's sizes before the C reads it, and returns the outputs (one array,
or a tuple; an ``int`` status first where the C returns one).

A library generated with ``--real float`` (its header's ``<NAME>_REAL`` is ``float``) is called
with float32 arrays: the inputs are converted to float32 and the outputs are float32.
"""

from __future__ import annotations

import ctypes
import numbers
import operator
import re
from pathlib import Path

import numpy as np

from generator import registry
from generator.build.compile import compile_shared
from generator.errors import SpacegenError
from generator.model import Model
from generator.rotations import check_pose

REALS = {"double": (ctypes.c_double, np.float64), "float": (ctypes.c_float, np.float32)}
"""The C real types a library may have, with their ctypes and numpy types."""


def values(x, n: int, what: str, dtype=np.float64) -> np.ndarray | None:
    """``x`` as a contiguous vector of ``dtype`` of exactly ``n`` real numbers, for a C pointer
    argument; None (a NULL pointer) for ``n == 0`` when x is None or empty.  Anything
    else (another length, complex, text, None where values are needed) is a SpacegenError
    naming ``what``: the C reads exactly n values and cannot tell."""
    if x is None:
        if n == 0:
            return None
        raise SpacegenError(f"{what}: expected {n} values, got None")
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as err:
        raise SpacegenError(f"{what}: expected {n} real numbers ({err})") from None
    if raw.dtype.kind == "O" and all(isinstance(e, numbers.Real) and not isinstance(e, bool)
                                     for e in raw.ravel()):
        raw = raw.astype(np.float64)            # Fraction, Decimal...
    if raw.dtype.kind not in "iuf":
        raise SpacegenError(f"{what}: expected {n} real numbers, got an array of {raw.dtype}")
    a = np.ascontiguousarray(raw, dtype=dtype).ravel()
    if a.size != n:
        raise SpacegenError(f"{what}: expected {n} values, got {a.size}")
    return a if n else None


def c_index(i, what: str) -> int:
    """A body index for a C ``int`` argument (the C itself answers -1 for one out of range)."""
    try:
        k = operator.index(i)
    except TypeError:
        raise SpacegenError(f"{what}: a body index must be an integer, got {i!r}") from None
    if not -2**31 <= k < 2**31:
        raise SpacegenError(f"{what}: body index {k} is out of range")
    return k


def check_files_are_for(model: Model, files: dict) -> None:
    """A SpacegenError unless ``files`` hold the C generated for a model of ``model``'s
    layout: its name, and the header's coordinates, parameters and bodies.  (The model hash
    in the file comment depends on how the model was read, text or memory, so it is not
    compared; a model with another layout would make the C read or write out of bounds.)"""
    up = model.name.upper()
    header = files.get(f"{model.name}.h")
    if not isinstance(files.get(f"{model.name}.c"), str) or not isinstance(header, str):
        raise SpacegenError(f"the files have no {model.name}.c and {model.name}.h: they were not generated"
                            f" for model '{model.name}'")

    def names(what: str):
        m = re.search(rf"#define {up}_{what}_NAMES \{{([^}}]*)\}}", header)
        return () if m is None else tuple(re.findall(r'"([^"]*)"', m.group(1)))   # no macro: none

    expected = {"COORDINATE": model.coordinates, "PARAMETER": model.parameter_names,
                "BODY": tuple(b.name for b in model.bodies)}
    for what, want in expected.items():
        got = names(what)
        if got != tuple(want):
            raise SpacegenError(f"the files of {model.name} were generated for another layout of the model:"
                                f" {what.lower()} names {list(got)}, the model"
                                f" has {list(want)}; generate them again for it")


def real_type(model: Model, files: dict) -> str:
    """The real type of the generated C in ``files``: its header's ``<NAME>_REAL``
    (``double`` when the header predates the macro)."""
    m = re.search(rf"#define {model.name.upper()}_REAL (\w+)", files.get(f"{model.name}.h", ""))
    real = m.group(1) if m else "double"
    if real not in REALS:
        raise SpacegenError(f"{model.name}.h: unknown real type {real!r} (expected {' or '.join(REALS)})")
    return real


_CTYPES = {"int": ctypes.c_int, "long": ctypes.c_long}
_RESTYPES = {"void": None, "int": ctypes.c_int}


def _signature(entry: registry.Entry) -> list[registry.Arg]:
    """The Python order of the entry's inputs: required first (C order), then the optional ones."""
    ins = entry.inputs
    required = [a for a in ins if not (a.optional or a.default is not None)]
    return required + [a for a in ins if a.optional or a.default is not None]


class _Library:
    """The functions of one registry family in a loaded library."""

    family: tuple[str, ...] = ()

    def __init__(self, model: Model, lib: ctypes.CDLL, path: Path | None = None, real: str = "double"):
        self.model, self.lib, self.path, self.real = model, lib, path, real
        c_real, self.dtype = REALS[real]
        self._pointer = pointer = ctypes.POINTER(c_real)
        self._fns = {}
        for entry in registry.ENTRIES:
            if entry.family not in self.family:
                continue
            cname = f"{model.name}_{entry.name}"
            if not hasattr(lib, cname):
                raise SpacegenError(f"the library of {model.name} has no {cname} (generated without it?)")
            f = getattr(lib, cname)
            f.restype = _RESTYPES[entry.returns]
            f.argtypes = [pointer if a.is_array else _CTYPES.get(a.kind, c_real) for a in entry.args]
            self._fns[entry.name] = f

    def _p(self, p):
        if self.model.n_params == 0:
            if p is not None and np.size(p):
                raise SpacegenError(f"p: model '{self.model.name}' has no parameters, got {np.size(p)} values")
            return None
        return self.model.default_parameters() if p is None else p

    def call(self, name: str, *args, **kwargs):
        """Call the entry ``name`` with its inputs (see the module doc) and return its outputs."""
        entry = registry.get(name)
        order = _signature(entry)
        if len(args) > len(order):
            raise TypeError(f"{name}() takes {len(order)} arguments, got {len(args)}")
        given = dict(zip((a.name for a in order), args))
        for k, v in kwargs.items():
            if k in given or k not in {a.name for a in order}:
                raise TypeError(f"{name}() got an unexpected or repeated argument {k!r}")
            given[k] = v
        scalars = {}
        for a in entry.args:
            if a.kind in ("int", "long"):
                if a.name not in given:
                    raise TypeError(f"{name}() needs {a.name}")
                scalars[a.name] = c_index(given[a.name], a.name)
        c_args, keep, outs = [], [], []
        for a in entry.args:
            if a.kind in ("int", "long"):
                c_args.append(scalars[a.name])
            elif a.kind == "real":
                v = given.get(a.name, a.default)
                if v is None:
                    raise TypeError(f"{name}() needs {a.name}")
                c_args.append(float(v))
            elif a.kind == "out":
                o = np.zeros(a.length(self.model, **scalars), dtype=self.dtype)
                outs.append((a, o))
                c_args.append(o.ctypes.data_as(self._pointer))
            else:
                if a.name not in given and not a.optional:
                    raise TypeError(f"{name}() needs {a.name}")
                x = self._p(given.get("p")) if a.name == "p" else given[a.name]
                v = values(x, a.length(self.model, **scalars), a.name, self.dtype)
                if v is not None and a.name == "M01" and entry.family == "integrator":
                    check_pose(v, "M01")
                if v is not None and a.kind == "inout":
                    v = v.copy()
                    outs.append((a, v))
                keep.append(v)
                c_args.append(None if v is None or v.size == 0 else v.ctypes.data_as(self._pointer))
        rc = self._fns[name](*c_args)
        res = [o.reshape(a.dims_of(self.model, **scalars)) for a, o in outs]
        if entry.returns != "void":
            res.insert(0, int(rc))
        return res[0] if len(res) == 1 else tuple(res)

    def __getattr__(self, name: str):
        entry = registry.BY_NAME.get(name)
        if entry is None or entry.family not in self.family or name.startswith("_"):
            raise AttributeError(name)
        return lambda *args, **kwargs: self.call(name, *args, **kwargs)


class CModel(_Library):
    """The compiled expression and body-pair functions of one model, called with numpy arrays."""

    family = ("expression", "pair")


class CIntegrators(_Library):
    """The integrator functions of a loaded library (see :func:`load`)."""

    family = ("integrator",)

    def step(self, method: str, M01, W01, limb, dt: float, p=None):
        """One step; ``limb``: (q, qd, qdd) at t (taylor2) or at t, t + dt/2, t + dt (rk4)."""
        if method not in registry.METHODS:
            raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(registry.METHODS)})")
        return self.call(f"{method}_step", M01, W01, limb, dt, p=p)

    def simulate(self, method: str, M01, W01, limb, dt: float, p=None):
        """Integrate over ``limb``, shape (n, 3, 3, nq): for step k, (q, qd, qdd) at
        t0 + k dt, t0 + (k + 1/2) dt and t0 + (k + 1) dt (see
        :func:`generator.simulate.integrators.step_samples`).

        Returns (rows, M01, W01): rows (n + 1, 24) as :data:`registry.SIM_COLUMNS`, the final pose and twist.
        """
        if method not in registry.METHOD_CODE:
            raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(registry.METHODS)})")
        nq = self.model.nq
        L = np.ascontiguousarray(np.asarray(limb, dtype=np.float64))
        if L.ndim != 4 or L.shape[1:] != (3, 3, nq) or L.shape[0] < 1:
            raise SpacegenError(f"limb samples: expected shape (n >= 1, 3, 3, {nq}), got {L.shape}")
        n = L.shape[0]
        rc, M, W, out = self.call("simulate", registry.METHOD_CODE[method], n, dt, L if nq else None,
                                  M01, W01, p=p)
        if rc != 0:
            raise SpacegenError(f"{self.model.name}_simulate refused the call ({rc}): dt must be positive"
                                f" and finite, got {dt!r}")
        return out.reshape(n + 1, registry.SIM_COLUMNS), M.reshape(4, 4), W


def load(model: Model, files: dict, **kw) -> CModel:
    """Compile (or reuse from the cache) and load the generated C of ``model``; the files
    must have been generated from ``model`` (:func:`check_files_are_for`)."""
    check_files_are_for(model, files)
    sources = {k: v for k, v in files.items() if isinstance(v, str) and k.endswith((".c", ".h"))
               and not k.endswith("_selftest.c")}
    path = compile_shared(sources, **kw)
    return CModel(model, ctypes.CDLL(str(path)), path, real_type(model, files))


def load_with_integrators(model: Model, files: dict, **kw) -> tuple[CModel, CIntegrators]:
    """Compile (cached) the C of ``model`` with its integrators; (CModel, CIntegrators)."""
    cm = load(model, files, **kw)
    return cm, CIntegrators(model, cm.lib, cm.path, cm.real)
