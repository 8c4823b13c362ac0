"""Compile generated C and load it with ctypes, cached by the hash of the sources.

The cache lives in ``$SPACEGEN_CACHE`` or ``~/.cache/spacegen``; each build is
written to a temporary folder and renamed into place, so a failed or
concurrent build never leaves a half-written library.
"""

from __future__ import annotations

import ctypes
import hashlib
import numbers
import operator
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import SpacegenError
from .model import Model

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


def cache_dir() -> Path:
    return Path(os.environ.get("SPACEGEN_CACHE", Path.home() / ".cache" / "spacegen"))


def find_compiler(preferred: str | None = None) -> str:
    for cc in ([preferred] if preferred else []) + [os.environ.get("CC", ""), "cc", "gcc", "clang"]:
        if cc and shutil.which(cc):
            return cc
    raise SpacegenError("no C compiler found (install gcc or clang, or set CC)")


def compile_shared(files: dict[str, str], *, cc: str | None = None, opt: str = "-O2",
                   extra: Sequence[str] = ()) -> Path:
    """Build ``files`` ({name: text}) into a shared library and return its path."""
    cc = find_compiler(cc)
    flags = [*STRICT_FLAGS, opt, "-fPIC", "-shared", *extra]
    key = hashlib.sha256()
    for name in sorted(files):
        key.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    key.update(" ".join([cc, *flags]).encode())
    digest = key.hexdigest()[:24]
    target_dir = cache_dir() / digest
    lib = target_dir / "lib.so"
    if lib.exists():
        return lib
    def build(tmp: Path) -> None:
        sources = [str(tmp / n) for n in sorted(files) if n.endswith(".c")]
        res = subprocess.run([cc, *flags, *sources, "-o", str(tmp / "lib.so"), "-lm"],
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise SpacegenError(f"C compilation failed ({cc}):\n{res.stderr.strip()}")

    publish_folder(files, target_dir, build)
    return lib


def publish_folder(files: dict[str, str], folder: Path, finish=None) -> None:
    """Write ``files`` into a temporary sibling of ``folder``, run ``finish(tmp)`` on it,
    then rename it to ``folder``: readers see all of it or nothing.  A concurrent
    writer that got there first wins; its folder is kept."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".stage-", dir=folder.parent))
    try:
        for name, text in files.items():
            (tmp / name).write_text(text)
        if finish is not None:
            finish(tmp)
        try:
            tmp.rename(folder)
        except OSError:
            if not folder.is_dir():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


_DP = ctypes.POINTER(ctypes.c_double)


def values(x, n: int, what: str) -> np.ndarray | None:
    """``x`` as a contiguous float64 vector of exactly ``n`` real numbers, for a C pointer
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
    a = np.ascontiguousarray(raw, dtype=np.float64).ravel()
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


@dataclass
class CModel:
    """The compiled functions of one model, called with numpy arrays.  Every array is
    checked against the model's sizes before the C reads it."""

    model: Model
    lib: ctypes.CDLL
    path: Path

    def _call(self, fname: str, inputs: Sequence, out_sizes: Sequence[int]):
        f = getattr(self.lib, f"{self.model.name}_{fname}")
        sizes = {"M01": 16, "W01": 6, "q": self.model.nq, "qd": self.model.nq, "qdd": self.model.nq,
                 "p": self.model.n_params}
        keep = [values(x, sizes[name], name) for name, x in inputs]
        args = [None if a is None else a.ctypes.data_as(_DP) for a in keep]
        outs = [np.zeros(n) for n in out_sizes]
        args += [o.ctypes.data_as(_DP) for o in outs]
        f.restype = None
        f(*args)
        return outs

    def _p(self, p):
        if self.model.n_params and p is None:
            return self.model.default_parameters()
        if not self.model.n_params and p is not None and np.size(p):
            raise SpacegenError(f"p: model '{self.model.name}' has no parameters, got {np.size(p)} values")
        return p

    def trunk_acc(self, M01, W01, q, qd, qdd, p=None) -> np.ndarray:
        return self._call("trunk_acc", [("M01", M01), ("W01", W01), ("q", q), ("qd", qd), ("qdd", qdd),
                                        ("p", self._p(p))], [6])[0]

    def trunk_system(self, M01, W01, q, qd, qdd, p=None):
        return tuple(self._call("trunk_system", [("M01", M01), ("W01", W01), ("q", q), ("qd", qd),
                                                 ("qdd", qdd), ("p", self._p(p))], [21, 6]))

    def composite(self, q, p=None) -> np.ndarray:
        return self._call("composite", [("q", q), ("p", self._p(p))], [10])[0]

    def momentum(self, M01, W01, q, qd, p=None) -> np.ndarray:
        return self._call("momentum", [("M01", M01), ("W01", W01), ("q", q), ("qd", qd),
                                       ("p", self._p(p))], [6])[0]

    def com(self, M01, W01, q, qd, p=None):
        return tuple(self._call("com", [("M01", M01), ("W01", W01), ("q", q), ("qd", qd),
                                        ("p", self._p(p))], [3, 3]))

    def body_poses(self, M01, q, p=None) -> np.ndarray:
        n = len(self.model.bodies)
        return self._call("body_poses", [("M01", M01), ("q", q), ("p", self._p(p))], [16 * n])[0].reshape(n, 4, 4)

    def _pair(self, fname, a, b, arrays, extra, n_out):
        f = getattr(self.lib, f"{self.model.name}_{fname}")
        f.restype = ctypes.c_int
        sizes = {"q": self.model.nq, "qd": self.model.nq, "qdd": self.model.nq, "p": self.model.n_params}
        keep = [values(x, sizes[name], name) for name, x in arrays]
        out = np.zeros(n_out)
        args = [ctypes.c_int(c_index(a, "a")), ctypes.c_int(c_index(b, "b"))]
        args += [None if k is None else k.ctypes.data_as(_DP) for k in keep]
        args += [ctypes.c_double(x) for x in extra] + [out.ctypes.data_as(_DP)]
        return int(f(*args)), out

    def isa(self, a: int, b: int, q, qd, p=None, omega_min=0.1, v_min=0.01):
        """(kind, out[8]): kind 1 rotation, 2 translation, 0 undefined, -1 bad index;
        out = U (3), P (3), pitch, |w|, in a's frame."""
        return self._pair("isa", a, b, [("q", q), ("qd", qd), ("p", self._p(p))], [omega_min, v_min], 8)

    def acc_centre(self, a: int, b: int, q, qd, qdd, p=None, cond_max=100.0):
        """(found, out[4]): P* (3) in a's frame and cond_F(G)."""
        return self._pair("acc_centre", a, b, [("q", q), ("qd", qd), ("qdd", qdd), ("p", self._p(p))],
                          [cond_max], 4)


def load(model: Model, files: dict[str, str], **kw) -> CModel:
    """Compile (or reuse from the cache) and load the generated C of ``model``; the files
    must have been generated from ``model`` (:func:`check_files_are_for`)."""
    check_files_are_for(model, files)
    path = compile_shared({k: v for k, v in files.items() if k.endswith((".c", ".h"))}, **kw)
    return CModel(model, ctypes.CDLL(str(path)), path)


def compile_driver(model: Model, files: dict[str, str], outdir: Path, *, cc: str | None = None,
                   extra: Sequence[str] = ()) -> Path:
    """Build the stdin/stdout test driver of the generated C (for sanitizer runs)."""
    from . import __version__
    from .emit import environment

    cc = find_compiler(cc)
    outdir.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (outdir / name).write_text(text)
    driver = environment().get_template("c/driver.c.jinja").render(
        prefix=model.name, PREFIX=model.name.upper(), version=__version__)
    (outdir / "driver.c").write_text(driver)
    exe = outdir / "driver"
    res = subprocess.run([cc, *STRICT_FLAGS, "-O1", "-g", *extra, str(outdir / f"{model.name}.c"),
                          str(outdir / "driver.c"), "-o", str(exe), "-lm"], capture_output=True, text=True)
    if res.returncode != 0:
        raise SpacegenError(f"driver compilation failed ({cc}):\n{res.stderr.strip()}")
    return exe
