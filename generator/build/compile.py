"""Compiling generated C into shared libraries, cached by the hash of the sources.

The cache lives in ``$SPACEGEN_CACHE`` or ``~/.cache/spacegen``; each build is
written to a temporary folder and renamed into place, so a failed or
concurrent build never leaves a half-written library.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Sequence

from generator import __version__
from generator.emit.base import environment
from generator.errors import SpacegenError
from generator.fileio import write_files
from generator.model import Model

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


def cache_dir() -> Path:
    """``$SPACEGEN_CACHE``, or ``~/.cache/spacegen`` when it is unset or empty."""
    return Path(os.environ.get("SPACEGEN_CACHE") or Path.home() / ".cache" / "spacegen")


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
    writer that got there first wins; its folder is kept.  The files are written by
    :func:`generator.fileio.write_files`, as every output is."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".stage-", dir=folder.parent))
    try:
        write_files(files, tmp)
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


def compile_driver(model: Model, files: dict[str, str], outdir: Path, *, cc: str | None = None,
                   extra: Sequence[str] = ()) -> Path:
    """Build the stdin/stdout test driver of the generated C (for sanitizer runs)."""
    cc = find_compiler(cc)
    driver = environment().get_template("c/driver.c.jinja").render(
        prefix=model.name, PREFIX=model.name.upper(), version=__version__)
    write_files({**files, "driver.c": driver}, outdir)
    exe = outdir / "driver"
    res = subprocess.run([cc, *STRICT_FLAGS, "-O1", "-g", *extra, str(outdir / f"{model.name}.c"),
                          str(outdir / "driver.c"), "-o", str(exe), "-lm"], capture_output=True, text=True)
    if res.returncode != 0:
        raise SpacegenError(f"driver compilation failed ({cc}):\n{res.stderr.strip()}")
    return exe


def compile_selftest(model: Model, files: dict, outdir: Path, *, cc: str | None = None, opt: str = "-O1",
                     extra: Sequence[str] = ()) -> Path:
    """Build ``<name>_selftest.c`` with the C of ``files`` in ``outdir``, under the strict
    flags, as docs/verification.md tells users to; the program's path."""
    cc = find_compiler(cc)
    name = model.name
    sources = [f"{name}.c", f"{name}_integrators.c", f"{name}_selftest.c"]
    outdir.mkdir(parents=True, exist_ok=True)
    for fname in [*sources, f"{name}.h", f"{name}_integrators.h"]:
        if not isinstance(files.get(fname), str):
            raise SpacegenError(f"no {fname}: the self-test needs the C of {name} and its integrators")
        (outdir / fname).write_text(files[fname])
    exe = outdir / f"{name}_selftest"
    res = subprocess.run([cc, *STRICT_FLAGS, opt, *extra, *(str(outdir / s) for s in sources), "-o", str(exe), "-lm"],
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SpacegenError(f"{name}_selftest.c did not compile ({cc}):\n{res.stderr.strip()}")
    return exe
