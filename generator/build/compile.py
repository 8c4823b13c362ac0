"""Compiling generated C into shared libraries, cached by the hash of the sources.

The cache lives in ``$SPACEGEN_CACHE`` or ``~/.cache/spacegen``; each build is
written to a temporary folder and renamed into place, so a failed or
concurrent build never leaves a half-written library.

Libraries are built with the fastest flags the host supports (:func:`fast_flags`):
``-march=native`` where the compiler accepts it, and glibc's vector sin/cos
(``-fopenmp-simd -DSPACEGEN_LIBMVEC``, linked with ``-lmvec``; clang also needs
``-fveclib=libmvec -fno-math-errno``) where they build and run; probed once per
compiler and CPU and remembered in the cache.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from generator import __version__
from generator.emit.base import environment
from generator.emit.c import real_context
from generator.errors import SpacegenError
from generator.fileio import write_files
from generator.model import Model

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


def run_tool(cmd: Sequence[str], timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run a compiler or a built program, its output captured as text (bytes the locale
    cannot decode, e.g. gcc's quotes under a C locale, replaced rather than raised)."""
    return subprocess.run(list(cmd), capture_output=True, text=True, errors="replace", timeout=timeout)


def cache_dir() -> Path:
    """``$SPACEGEN_CACHE``, or ``~/.cache/spacegen`` when it is unset or empty."""
    return Path(os.environ.get("SPACEGEN_CACHE") or Path.home() / ".cache" / "spacegen")


def find_compiler(preferred: str | None = None) -> str:
    for cc in ([preferred] if preferred else []) + [os.environ.get("CC", ""), "cc", "gcc", "clang"]:
        if cc and shutil.which(cc):
            return cc
    raise SpacegenError("no C compiler found (install gcc or clang, or set CC)")


@dataclass(frozen=True)
class Flags:
    """What a build adds to the strict flags: compile flags and link flags (before ``-lm``)."""

    cflags: tuple[str, ...] = ()
    ldflags: tuple[str, ...] = ()


NATIVE = Flags(("-march=native",))
NATIVE_EXACT = Flags(NATIVE.cflags + ("-fno-tree-slp-vectorize",))
"""-march=native without the straight-line (SLP) vectoriser, tried first: gcc 12's forms fused
multiply-adds (``vfmaddsub``) on FMA hosts despite -ffp-contract=off, so a scalar function of
some models differs from its batch form (loop-vectorised, unaffected) in the last bit; off, the
gymnast's scalar trunk_acc is about 1% slower."""
LIBMVEC = Flags(("-fopenmp-simd", "-DSPACEGEN_LIBMVEC"), ("-lmvec",))
LIBMVEC_CLANG = Flags(LIBMVEC.cflags + ("-fveclib=libmvec", "-fno-math-errno"), LIBMVEC.ldflags)
"""clang's route to libmvec: it vectorises sin and cos only with the vector library named and
``errno`` left alone (results unchanged); gcc refuses ``-fveclib``, so its probe falls to :data:`LIBMVEC`."""
TRIG_ROUTES = (LIBMVEC_CLANG, LIBMVEC)
"""The vector-trig flags the probe tries, in this order; the first that builds and runs is kept."""


@functools.lru_cache(maxsize=None)
def host_id() -> str:
    """The CPU that ``-march=native`` compiles for: machine, model name and feature flags."""
    parts = [platform.machine()]
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            seen = set()
            for line in fh:
                key = line.split(":", 1)[0].strip()
                if key in ("model name", "flags", "Features", "CPU part") and key not in seen:
                    seen.add(key)
                    parts.append(line.strip())
    except OSError:
        parts.append(platform.processor())
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def _compiler_id(cc: str) -> str:
    try:
        res = run_tool([cc, "--version"], timeout=60)
        version = res.stdout
    except (OSError, subprocess.SubprocessError):
        version = ""
    return f"{shutil.which(cc) or cc}\n{version}"


_PROBE_MAIN = """
#include <stdio.h>
int main(void)
{
    double x[7] = {0.0, 0.5, 1.0, 2.0, -3.0, 10.0, 100.0}, s[7], c[7];
    int k;
    SPACEGEN_SINCOS(7, x, s, c);
    for (k = 0; k < 7; k++) {
        if (fabs(s[k] - sin(x[k])) > 1e-14 || fabs(c[k] - cos(x[k])) > 1e-14) {
            return 1;
        }
    }
    printf("ok\\n");
    return 0;
}
"""


def _probe(cc: str, work: Path, flags: Flags) -> bool:
    """Whether the generated C's trig block builds cleanly with ``flags`` and runs right."""
    src = work / "probe.c"
    trig = environment().get_template("c/trig.c.jinja").render(prefix="probe", **real_context("double"))
    src.write_text("#include <math.h>\n#include <stddef.h>\n" + trig + _PROBE_MAIN)
    exe = work / "probe"
    try:
        res = run_tool([cc, *STRICT_FLAGS, "-O2", *flags.cflags, str(src), "-o", str(exe), *flags.ldflags, "-lm"],
                       timeout=120)
        if res.returncode != 0 or res.stderr.strip():
            return False
        run = run_tool([str(exe)], timeout=60)
        return run.returncode == 0 and run.stdout.strip() == "ok"
    except (OSError, subprocess.SubprocessError):
        return False


def fast_flags(cc: str | None = None) -> Flags:
    """The fastest flags that ``cc`` builds the generated C with on this host: -march=native
    where accepted (without the SLP vectoriser, :data:`NATIVE_EXACT`, where that is accepted
    too), and libmvec (vector sin/cos) where it builds and runs; none else.
    Probed once per compiler and CPU; the answer is kept in ``cache_dir()/probe``."""
    cc = find_compiler(cc)
    tried = (NATIVE_EXACT, NATIVE, *TRIG_ROUTES)
    key = hashlib.sha256(f"{_compiler_id(cc)}\n{host_id()}\n{__version__}\n{tried}".encode()).hexdigest()[:20]
    record = cache_dir() / "probe" / f"{key}.json"
    try:
        got = json.loads(record.read_text())
        return Flags(tuple(got["cflags"]), tuple(got["ldflags"]))
    except (OSError, ValueError, KeyError, TypeError):
        pass
    record.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".probe-", dir=record.parent) as tmp:
        work = Path(tmp)
        base = next((f for f in (NATIVE_EXACT, NATIVE) if _probe(cc, work, f)), Flags())
        best = base
        for trig in TRIG_ROUTES:
            both = Flags(base.cflags + trig.cflags, base.ldflags + trig.ldflags)
            if _probe(cc, work, both):
                best = both
                break
    fd, tmp_name = tempfile.mkstemp(prefix=".probe-", suffix=".json", dir=record.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump({"cflags": list(best.cflags), "ldflags": list(best.ldflags)}, fh)
    os.replace(tmp_name, record)
    return best


@dataclass(frozen=True)
class Library:
    """A compiled shared library and how it was built."""

    path: Path
    cc: str
    flags: tuple[str, ...]
    """The whole command line's flags, compile and link."""


def compile_shared(files: dict[str, str], *, cc: str | None = None, opt: str = "-O2",
                   extra: Sequence[str] = (), fast: bool = True, rebuild: bool = False) -> Library:
    """Build ``files`` ({name: text}) into a shared library; with ``fast``, with the host's
    :func:`fast_flags` (and without them if that build fails).  The cache key holds the
    sources, the compiler and every flag (and the CPU when they include -march=native).
    With ``rebuild``, the library is built even when cached, and replaces the cache entry
    (one that cannot be loaded)."""
    cc = find_compiler(cc)
    if fast:
        host = fast_flags(cc)
        if host != Flags():
            try:
                return _shared(files, cc, [*STRICT_FLAGS, opt, *host.cflags, "-fPIC", "-shared", *extra],
                               [*host.ldflags, "-lm"], rebuild)
            except SpacegenError:
                pass
    return _shared(files, cc, [*STRICT_FLAGS, opt, "-fPIC", "-shared", *extra], ["-lm"], rebuild)


def _shared(files: dict[str, str], cc: str, flags: list[str], libs: list[str], rebuild: bool = False) -> Library:
    key = hashlib.sha256()
    for name in sorted(files):
        key.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    key.update(" ".join([_compiler_id(cc), *flags, *libs]).encode())
    if NATIVE.cflags[0] in flags:
        key.update(host_id().encode())
    target_dir = cache_dir() / key.hexdigest()[:24]
    lib = target_dir / "lib.so"
    if rebuild or not lib.exists():
        def build(tmp: Path) -> None:
            sources = [str(tmp / n) for n in sorted(files) if n.endswith(".c")]
            res = run_tool([cc, *flags, *sources, "-o", str(tmp / "lib.so"), *libs])
            if res.returncode != 0:
                raise SpacegenError(f"C compilation failed ({cc}):\n{res.stderr.strip()}")

        publish_folder(files, target_dir, build, replace=rebuild)
    return Library(lib, cc, (*flags, *libs))


def publish_folder(files: dict[str, str], folder: Path, finish=None, replace: bool = False) -> None:
    """Write ``files`` into a temporary sibling of ``folder``, run ``finish(tmp)`` on it,
    then rename it to ``folder``: readers see all of it or nothing.  A concurrent
    writer that got there first wins; its folder is kept.  With ``replace``, a folder
    already there (a damaged cache entry) is moved aside and removed, and the new one takes
    its place.  The files are written by :func:`generator.fileio.write_files`, as every
    output is."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".stage-", dir=folder.parent))
    aside = None
    try:
        write_files(files, tmp)
        if finish is not None:
            finish(tmp)
        if replace and folder.is_dir():
            aside = Path(tempfile.mkdtemp(prefix=".old-", dir=folder.parent))
            try:
                folder.rename(aside / folder.name)
            except FileNotFoundError:
                pass
        try:
            tmp.rename(folder)
        except OSError:
            if not folder.is_dir():
                raise
    finally:
        for path in (tmp, aside):
            if path is not None and path.exists():
                shutil.rmtree(path, ignore_errors=True)


def compile_driver(model: Model, files: dict[str, str], outdir: Path, *, cc: str | None = None,
                   extra: Sequence[str] = ()) -> Path:
    """Build the stdin/stdout test driver of the generated C (for sanitizer runs)."""
    cc = find_compiler(cc)
    driver = environment().get_template("c/driver.c.jinja").render(
        prefix=model.name, PREFIX=model.name.upper(), version=__version__)
    write_files({**files, "driver.c": driver}, outdir)
    exe = outdir / "driver"
    res = run_tool([cc, *STRICT_FLAGS, "-O1", "-g", *extra, str(outdir / f"{model.name}.c"),
                    str(outdir / "driver.c"), "-o", str(exe), "-lm"])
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
    res = run_tool([cc, *STRICT_FLAGS, opt, *extra, *(str(outdir / s) for s in sources), "-o", str(exe), "-lm"])
    if res.returncode != 0:
        raise SpacegenError(f"{name}_selftest.c did not compile ({cc}):\n{res.stderr.strip()}")
    return exe
