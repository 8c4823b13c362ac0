"""One ctypes binding for every generated function, derived from :mod:`generator.registry`.

:class:`CModel` has one method per ``expression`` and ``pair`` entry, :class:`CIntegrators`
one per ``integrator`` entry.  A method takes the entry's inputs in C order, except that
optional arguments (``p``, scalars with defaults) come last as keywords; it checks every
array against the model's sizes before the C reads it, and returns the outputs (one array,
or a tuple; an ``int`` status first where the C returns one).

A library generated with ``--real float`` (its header's ``<NAME>_REAL`` is ``float``) is called
with float32 arrays: the inputs are converted to float32 and the outputs are float32; a
finite input beyond float32's range is refused, not cast to inf.  Arrays must hold real
numbers: complex, text, booleans and nested sequences of different lengths are refused
with a SpacegenError naming the argument, whatever their layout (any order or strides).
"""

from __future__ import annotations

import ctypes
import math
import numbers
import operator
import re
from pathlib import Path

import numpy as np

from generator import registry
from generator.build.compile import compile_shared
from generator.errors import SpacegenError
from generator.model import Model
from generator.rotations import check_pose, check_poses

REALS = {"double": (ctypes.c_double, np.float64), "float": (ctypes.c_float, np.float32)}
"""The C real types a library may have, with their ctypes and numpy types."""


ROW_PADDING_FROM = 256
"""From this many states on, :meth:`_Library.call_batch` may lay the component rows out a few
states longer than n (:func:`row_states`)."""


def row_states(n: int, itemsize: int) -> int:
    """How many states the binding lays out per component row of a batch call for n states.

    Rows of n states lie ``n * itemsize`` bytes apart.  When that is a multiple of 256 bytes
    (n a multiple of 32 for double, of 64 for float: 256, 512, 1024, ...), the rows the kernel
    reads side by side fall into a quarter or less of the 64 sets of an L1 cache of 4 KB per
    way (every x86-64 core of the last decade), at a multiple of 4 KB into one, and evict each
    other; in L2 likewise.  From :data:`ROW_PADDING_FROM` states on, those counts are raised
    to the next one whose rows are an odd number of 64-byte lines apart (n + 8 for double),
    whose rows spread over all the sets.  The extra states are copies of the last one and
    their results are dropped.  BENCHMARKS.md, "The row stride of the batch layout": at
    n = 1024, -O2 -march=native, the gymnast's trunk_acc kernel 7% faster per state (3.02x
    the scalar call instead of 2.82x), body_poses 2.1x."""
    row = n * itemsize
    if n < ROW_PADDING_FROM or row % 64 or math.gcd(row // 64, 64) < 4:
        return n
    m = n
    while (m * itemsize) % 128 != 64:
        m += 1
    return m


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
        try:
            raw = raw.astype(np.float64)            # Fraction, Decimal, integers beyond int64...
        except OverflowError:
            raise SpacegenError(f"{what}: a number is too large for a double (over 1.8e308)") from None
    if raw.dtype.kind not in "iuf":
        raise SpacegenError(f"{what}: expected {n} real numbers, got an array of {raw.dtype}")
    with np.errstate(over="ignore"):
        a = np.ascontiguousarray(raw, dtype=dtype).ravel()
    if a.size != n:
        raise SpacegenError(f"{what}: expected {n} values, got {a.size}")
    if raw.dtype.kind == "f" and raw.dtype.itemsize > a.dtype.itemsize and a.size \
            and not np.array_equal(np.isfinite(a), np.isfinite(raw.ravel())):
        k = int(np.argmax(np.isfinite(raw.ravel()) & ~np.isfinite(a)))
        raise SpacegenError(f"{what}: value {k} ({float(raw.ravel()[k]):g}) is beyond the range of"
                            f" {a.dtype} (the library's real type)")
    return a if n else None


def shape_of(x, what: str) -> tuple[int, ...]:
    """``np.shape(x)``; nested sequences of different lengths are a SpacegenError naming ``what``."""
    try:
        return np.shape(x)
    except ValueError:
        raise SpacegenError(f"{what}: expected an array of real numbers, got nested sequences of"
                            " different lengths") from None


def refuse_parameters_of_none(model: Model, p) -> None:
    """A SpacegenError when ``p`` holds values (or ragged sequences) for a model without
    parameters; None and empty arrays are fine."""
    if model.n_params == 0 and p is not None and math.prod(shape_of(p, "p")):
        raise SpacegenError(f"p: model '{model.name}' has no parameters, got {math.prod(np.shape(p))} values")


def stack(x, n: int, size: int, what: str, shared: bool = False, n_from: str = "",
          dims: tuple[int, ...] = (), dtype=np.float64) -> np.ndarray | None:
    """``x`` as an (n, size) array of ``dtype`` of real numbers: a stack of n states, shape
    (n, size) or (n, *dims) (``dims``: the shape of one state, M01's (4, 4)), or with
    ``shared`` also one state's values (a vector of ``size``) for all of them; None when
    ``size == 0`` (a NULL pointer).  Anything else is a SpacegenError naming ``what``."""
    if x is None and size == 0:
        return None
    shape = shape_of(x, what)
    flat = values(x, math.prod(shape) if x is not None else n * size, what, dtype)
    if size == 0:
        return None
    got = 0 if flat is None else flat.size
    if shared and got == size and len(shape) <= 1:
        return np.broadcast_to(flat, (n, size))
    if shape not in {(n, size), (n, *dims)}:
        raise SpacegenError(f"{what}: {stack_problem(shape, n, size, dims, n_from)}")
    return np.zeros((0, size), dtype=dtype) if flat is None else flat.reshape(n, size)


def stack_problem(shape: tuple[int, ...], n: int | None, size: int, dims: tuple[int, ...] = (),
                  n_from: str = "") -> str:
    """Why an array of ``shape`` is not a stack of ``n`` states (any number if None) of
    ``size`` values (of shape ``dims`` each); ``n_from``: the argument whose first axis gave n."""
    k = "n" if n is None else str(n)
    forms = f"shape ({k}, {size})" + (f" or ({k}, {', '.join(map(str, dims))})" if len(dims) > 1 else "")
    one = " (one state? pass a stack of one, shape (1, ...))" if shape in {(size,), tuple(dims)} else ""
    where = f" (n = {n}: the first axis of {n_from})" if n_from else ""
    return f"expected a stack of {k} states of {size} values, {forms}, got shape {shape}{one}{where}"


def c_index(i, what: str) -> int:
    """An integer for a C ``int`` argument: a body index (the C itself answers -1 for one out
    of range), a method code, a number of steps."""
    try:
        k = operator.index(i)
    except TypeError:
        raise SpacegenError(f"{what}: must be an integer, got {i!r}") from None
    if not -2**31 <= k < 2**31:
        raise SpacegenError(f"{what}: {k} is out of range (a C int)")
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

    def __init__(self, model: Model, lib: ctypes.CDLL, path: Path | None = None, flags: tuple[str, ...] = (),
                 real: str = "double"):
        self.model, self.lib, self.path, self.real = model, lib, path, real
        self.flags = tuple(flags)
        """The compiler flags the library was built with (``compile_shared``)."""
        c_real, self.dtype = REALS[real]
        self.pad_rows = True
        """Whether :meth:`call_batch` lays the rows out :func:`row_states` long (False: exactly n)."""
        self._pointer = pointer = ctypes.POINTER(c_real)
        self._fns, self._batch = {}, {}
        self._sizes: dict[tuple, object] = {}
        for entry in registry.ENTRIES:
            if entry.family not in self.family:
                continue
            argtypes = [pointer if a.is_array else _CTYPES.get(a.kind, c_real) for a in entry.args]
            self._fns[entry.name] = self._bind(f"{model.name}_{entry.name}", entry, argtypes)
            if entry.batch:
                self._batch[entry.name] = self._bind(f"{model.name}_{entry.name}_batch", entry,
                                                     [ctypes.c_int, *argtypes])

    def _length(self, a: registry.Arg, scalars: dict) -> int:
        """``a.length`` for this model, memoised where no integer argument enters it."""
        if scalars:
            return a.length(self.model, **scalars)
        key = ("length", a.size)
        if key not in self._sizes:
            self._sizes[key] = a.length(self.model)
        return self._sizes[key]

    def _dims(self, a: registry.Arg, scalars: dict) -> tuple[int, ...]:
        """``a.dims_of`` for this model, memoised likewise."""
        if scalars:
            return a.dims_of(self.model, **scalars)
        key = ("dims", a.size, a.shape)
        if key not in self._sizes:
            self._sizes[key] = a.dims_of(self.model)
        return self._sizes[key]

    def _bind(self, cname: str, entry: registry.Entry, argtypes):
        if not hasattr(self.lib, cname):
            raise SpacegenError(f"the library of {self.model.name} has no {cname} (generated without it?)")
        f = getattr(self.lib, cname)
        f.restype = _RESTYPES[entry.returns]
        f.argtypes = argtypes
        return f

    def _p(self, p):
        if self.model.n_params == 0:
            refuse_parameters_of_none(self.model, p)
            return None
        return self.model.default_parameters() if p is None else p

    def _given(self, entry: registry.Entry, args, kwargs) -> tuple[dict, dict]:
        """The arguments by name (see the module doc), and the integer ones checked."""
        name, order = entry.name, _signature(entry)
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
        for a in entry.args:
            if a.is_array and self._length(a, scalars) < 0:
                raise SpacegenError(", ".join(f"{k} = {v}" for k, v in scalars.items())
                                    + f": {a.name} of {name} would have {self._length(a, scalars)} values")
        return given, scalars

    @staticmethod
    def _real(entry: registry.Entry, a: registry.Arg, given: dict) -> float:
        v = given.get(a.name, a.default)
        if v is None:
            raise TypeError(f"{entry.name}() needs {a.name}")
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise SpacegenError(f"{a.name}: expected a real number, got {v!r}")
        return float(v)

    def call(self, name: str, *args, **kwargs):
        """Call the entry ``name`` with its inputs (see the module doc) and return its outputs."""
        entry = registry.get(name)
        given, scalars = self._given(entry, args, kwargs)

        def array(a: registry.Arg, x) -> np.ndarray | None:
            if a.kind == "out":
                return np.zeros(self._length(a, scalars), dtype=self.dtype)
            v = values(x, self._length(a, scalars), a.name, self.dtype)
            if v is not None and a.name == "M01" and entry.family == "integrator":
                check_pose(v, "M01")
            return v.copy() if v is not None and a.kind == "inout" else v

        c_args, _keep, outs = self._marshal(entry, given, scalars, array)
        rc = self._fns[name](*c_args)
        res = [o.reshape(self._dims(a, scalars)) for a, o in outs]
        if entry.returns != "void":
            res.insert(0, int(rc))
        return res[0] if len(res) == 1 else tuple(res)

    def call_batch(self, name: str, *args, **kwargs):
        """Call ``<model>_<name>_batch`` for n states at once.  The arguments are those of
        :meth:`call`, each array a stack of n states: shape (n, size), or (n, *shape) of the
        output it matches (M01 as (n, 4, 4)); ``p`` may also be one vector for all states,
        and scalars (dt, method, nsteps) are shared.  Returns the outputs as stacks
        (n, *shape), an ``int`` status first where the C returns one.  The arrays are
        transposed to the C's component-major layout (:data:`registry.BATCH_LAYOUT`) and back,
        with rows :func:`row_states` long where n would make them share cache sets."""
        entry = registry.get(name)
        if name not in self._batch:
            raise SpacegenError(f"{name} has no batch form (see registry.entries(batch=True))")
        given, scalars = self._given(entry, args, kwargs)
        n, n_from = self._count(entry, given, scalars)
        rows = row_states(n, np.dtype(self.dtype).itemsize) if self.pad_rows else n

        def array(a: registry.Arg, x) -> np.ndarray | None:
            if a.kind == "out":
                return np.zeros((self._length(a, scalars), rows), dtype=self.dtype)
            v = stack(x, n, self._length(a, scalars), a.name, shared=a.name == "p", n_from=n_from,
                      dims=self._dims(a, scalars), dtype=self.dtype)
            if a.name == "M01" and entry.family == "integrator" and v is not None:
                check_poses(v, "M01")
            # always a copy: for n = 1 the transpose can be the caller's own array, which an inout would change
            return None if v is None else self._rows(v, rows)

        c_args, _keep, outs = self._marshal(entry, given, scalars, array)
        rc = self._batch[name](rows, *c_args)
        res = [np.ascontiguousarray(o[:, :n].T).reshape((n, *self._dims(a, scalars))) for a, o in outs]
        if entry.returns != "void":
            res.insert(0, int(rc))
        return res[0] if len(res) == 1 else tuple(res)

    def _marshal(self, entry: registry.Entry, given: dict, scalars: dict, array) -> tuple[list, list, list]:
        """The C arguments of ``entry``, the arrays they point into (to keep alive over the
        call), and the (arg, array) of each output and in/out.  ``array(a, x)``: the array
        passed for the array argument ``a`` given ``x`` (None for an output), None for NULL;
        an empty one is passed as NULL too."""
        c_args, keep, outs = [], [], []
        for a in entry.args:
            if a.kind in ("int", "long"):
                c_args.append(scalars[a.name])
                continue
            if a.kind == "real":
                c_args.append(self._real(entry, a, given))
                continue
            x = None
            if a.kind != "out":
                if a.name not in given and not a.optional:
                    raise TypeError(f"{entry.name}() needs {a.name}")
                x = self._p(given.get("p")) if a.name == "p" else given[a.name]
            v = array(a, x)
            if v is not None and a.kind in ("out", "inout"):
                outs.append((a, v))
            keep.append(v)
            c_args.append(None if v is None or v.size == 0 else v.ctypes.data_as(self._pointer))
        return c_args, keep, outs

    def _rows(self, v: np.ndarray, rows: int) -> np.ndarray:
        """The stack ``v`` (n, size) component-major in a new (size, rows) array, the states
        past n copies of the last one."""
        n = v.shape[0]
        soa = np.empty((v.shape[1], rows), dtype=self.dtype)
        soa[:, :n] = v.T
        if rows > n:
            soa[:, n:] = soa[:, n - 1:n]
        return soa

    def _count(self, entry: registry.Entry, given: dict, scalars: dict) -> tuple[int, str]:
        """n, the length of the first array input with values per state (p aside), and its name."""
        for a in entry.inputs:
            if a.is_array and a.name != "p" and self._length(a, scalars) > 0:
                if a.name not in given:
                    raise TypeError(f"{entry.name}() needs {a.name}")
                shape = shape_of(given[a.name], a.name)
                size, dims = self._length(a, scalars), self._dims(a, scalars)
                if not shape or shape[1:] not in {(size,), dims}:
                    raise SpacegenError(f"{a.name}: {stack_problem(shape, None, size, dims)}")
                if not 0 <= shape[0] < 2**31:
                    raise SpacegenError(f"{a.name}: {shape[0]} states are too many for one call")
                return int(shape[0]), a.name
        raise SpacegenError(f"{entry.name}: no array input tells the number of states")

    def __getattr__(self, name: str):
        base = name[:-len("_batch")] if name.endswith("_batch") else name
        entry = registry.BY_NAME.get(base)
        if entry is None or entry.family not in self.family or name.startswith("_") \
                or (base != name and not entry.batch):
            raise AttributeError(name)
        if base != name:
            return lambda *args, **kwargs: self.call_batch(base, *args, **kwargs)
        return lambda *args, **kwargs: self.call(name, *args, **kwargs)


class CModel(_Library):
    """The compiled expression and body-pair functions of one model, called with numpy arrays."""

    family = ("expression", "pair")


class CIntegrators(_Library):
    """The integrator functions of a loaded library (see :func:`load`)."""

    family = ("integrator",)

    def step(self, method: str, M01, W01, limb, dt: float, p=None):
        """One step; ``limb``: (q, qd, qdd) at t (taylor2) or at t, t + dt/2, t + dt (rk4)."""
        if not isinstance(method, str) or method not in registry.METHODS:
            raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(registry.METHODS)})")
        return self.call(f"{method}_step", M01, W01, limb, dt, p=p)

    def simulate(self, method: str, M01, W01, limb, dt: float, p=None):
        """Integrate over ``limb``, shape (n, 3, 3, nq): for step k, (q, qd, qdd) at
        t0 + k dt, t0 + (k + 1/2) dt and t0 + (k + 1) dt (see
        :func:`generator.simulate.integrators.step_samples`).

        Returns (rows, M01, W01): rows (n + 1, 24) as :data:`registry.SIM_COLUMNS`, the final pose and twist.
        """
        if not isinstance(method, str) or method not in registry.METHOD_CODE:
            raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(registry.METHODS)})")
        nq = self.model.nq
        try:
            shape = np.shape(limb)
        except ValueError:
            raise SpacegenError("limb samples: expected an array of real numbers, got nested sequences of"
                                " different lengths") from None
        # real numbers only (no complex part dropped, no text parsed), then the shape
        flat = values(limb, math.prod(shape), "limb samples")
        if len(shape) != 4 or shape[1:] != (3, 3, nq) or shape[0] < 1:
            raise SpacegenError(f"limb samples: expected shape (n >= 1, 3, 3, {nq}), got {shape}")
        L = np.zeros(shape) if flat is None else flat.reshape(shape)
        n = L.shape[0]
        rc, M, W, out = self.call("simulate", registry.METHOD_CODE[method], n, dt, L if nq else None,
                                  M01, W01, p=p)
        if rc != 0:
            raise SpacegenError(f"{self.model.name}_simulate refused the call ({rc}): dt must be positive"
                                f" and finite, got {dt!r}")
        return out.reshape(n + 1, registry.SIM_COLUMNS), M.reshape(4, 4), W


def load(model: Model, files: dict, **kw) -> CModel:
    """Compile (or reuse from the cache) and load the generated C of ``model``; the files
    must have been generated from ``model`` (:func:`check_files_are_for`).  A cached
    library that cannot be loaded (a damaged cache entry) is built again, once, in its place."""
    check_files_are_for(model, files)
    sources = {k: v for k, v in files.items() if isinstance(v, str) and k.endswith((".c", ".h"))
               and not k.endswith("_selftest.c")}
    built = compile_shared(sources, **kw)
    try:
        lib = ctypes.CDLL(str(built.path))
    except OSError:
        built = compile_shared(sources, rebuild=True, **kw)
        try:
            lib = ctypes.CDLL(str(built.path))
        except OSError as err:
            raise SpacegenError(f"{built.path}: the compiled library of {model.name} cannot be loaded, even"
                                f" rebuilt ({err}); delete its cache entry {built.path.parent} (or the whole"
                                " cache, $SPACEGEN_CACHE) and try again, or set SPACEGEN_CACHE to a folder"
                                " where programs may run") from None
    return CModel(model, lib, built.path, built.flags, real_type(model, files))


def load_with_integrators(model: Model, files: dict, **kw) -> tuple[CModel, CIntegrators]:
    """Compile (cached) the C of ``model`` with its integrators; (CModel, CIntegrators)."""
    cm = load(model, files, **kw)
    return cm, CIntegrators(model, cm.lib, cm.path, cm.flags, cm.real)
