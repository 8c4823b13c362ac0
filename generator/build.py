"""Compile generated C and load it with ctypes, cached by the hash of the sources.

The cache lives in ``$SPACEGEN_CACHE`` or ``~/.cache/spacegen``; each build is
written to a temporary folder and renamed into place, so a failed or
concurrent build never leaves a half-written library.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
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


@dataclass
class CModel:
    """The compiled functions of one model, called with numpy arrays."""

    model: Model
    lib: ctypes.CDLL
    path: Path

    def _call(self, fname: str, inputs: Sequence, out_sizes: Sequence[int]):
        f = getattr(self.lib, f"{self.model.name}_{fname}")
        args = []
        keep = []
        for x in inputs:
            if x is None:
                args.append(None)
                continue
            a = np.ascontiguousarray(np.asarray(x, dtype=np.float64).ravel())
            keep.append(a)
            args.append(a.ctypes.data_as(_DP) if a.size else None)
        outs = [np.zeros(n) for n in out_sizes]
        args += [o.ctypes.data_as(_DP) for o in outs]
        f.restype = None
        f(*args)
        return outs

    def _p(self, p):
        return None if self.model.n_params == 0 else (self.model.default_parameters() if p is None else p)

    def trunk_acc(self, M01, W01, q, qd, qdd, p=None) -> np.ndarray:
        return self._call("trunk_acc", [M01, W01, q, qd, qdd, self._p(p)], [6])[0]

    def trunk_system(self, M01, W01, q, qd, qdd, p=None):
        return tuple(self._call("trunk_system", [M01, W01, q, qd, qdd, self._p(p)], [21, 6]))

    def composite(self, q, p=None) -> np.ndarray:
        return self._call("composite", [q, self._p(p)], [10])[0]

    def momentum(self, M01, W01, q, qd, p=None) -> np.ndarray:
        return self._call("momentum", [M01, W01, q, qd, self._p(p)], [6])[0]

    def com(self, M01, W01, q, qd, p=None):
        return tuple(self._call("com", [M01, W01, q, qd, self._p(p)], [3, 3]))

    def body_poses(self, M01, q, p=None) -> np.ndarray:
        n = len(self.model.bodies)
        return self._call("body_poses", [M01, q, self._p(p)], [16 * n])[0].reshape(n, 4, 4)


    def _pair(self, fname, a, b, arrays, extra, n_out):
        f = getattr(self.lib, f"{self.model.name}_{fname}")
        f.restype = ctypes.c_int
        keep = [np.ascontiguousarray(np.asarray(x, dtype=np.float64).ravel()) if x is not None else None
                for x in arrays]
        out = np.zeros(n_out)
        args = [ctypes.c_int(a), ctypes.c_int(b)]
        args += [k.ctypes.data_as(_DP) if k is not None and k.size else None for k in keep]
        args += [ctypes.c_double(x) for x in extra] + [out.ctypes.data_as(_DP)]
        return int(f(*args)), out

    def isa(self, a: int, b: int, q, qd, p=None, omega_min=0.1, v_min=0.01):
        """(kind, out[8]): kind 1 rotation, 2 translation, 0 undefined, -1 bad index;
        out = U (3), P (3), pitch, |w|, in a's frame."""
        return self._pair("isa", a, b, [q, qd, self._p(p)], [omega_min, v_min], 8)

    def acc_centre(self, a: int, b: int, q, qd, qdd, p=None, cond_max=100.0):
        """(found, out[4]): P* (3) in a's frame and cond_F(G)."""
        return self._pair("acc_centre", a, b, [q, qd, qdd, self._p(p)], [cond_max], 4)


def load(model: Model, files: dict[str, str], **kw) -> CModel:
    """Compile (or reuse from the cache) and load the generated C of ``model``."""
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
