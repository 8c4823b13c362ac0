"""Compiling generated C into shared libraries, cached by the hash of the sources.

The cache lives in ``$SPACEGEN_CACHE`` or ``~/.cache/spacegen``; each build is
written to a temporary folder and renamed into place, so a failed or
concurrent build never leaves a half-written library.  Each library is kept with
its sha256 (``lib.so.sha256``) and checked before it is handed out: one cut short
or changed is built again (a damaged entry gets its files renamed over, so a
concurrent reader always finds a whole library).  A cache that cannot be written
is a SpacegenError naming it.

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
import shlex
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
from generator.fileio import atomic_open, write_files
from generator.model import Model

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


def run_tool(cmd: Sequence[str], timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run a compiler or a built program, its output captured as text (bytes the locale
    cannot decode, e.g. gcc's quotes under a C locale, replaced rather than raised)."""
    return subprocess.run(list(cmd), capture_output=True, text=True, errors="replace", timeout=timeout)


def cache_dir() -> Path:
    """``$SPACEGEN_CACHE``, or ``~/.cache/spacegen`` when it is unset or empty; ``~`` is the
    home folder, and a relative path is made absolute (from the current folder)."""
    return Path(os.path.abspath(os.path.expanduser(os.environ.get("SPACEGEN_CACHE")
                                                   or Path.home() / ".cache" / "spacegen")))


def cache_error(path: Path, err: OSError | SpacegenError) -> SpacegenError:
    """The SpacegenError for a cache folder that cannot be made or written: ``err``, the
    OSError, or the SpacegenError of :mod:`generator.fileio` (whose OSError, where it had
    one, gives the reason)."""
    if isinstance(err, SpacegenError) and isinstance(err.__context__, OSError):
        err = err.__context__
    reason = (err.strerror or err) if isinstance(err, OSError) else err
    return SpacegenError(f"{path}: cannot write the spacegen cache there ({reason}); set"
                         " SPACEGEN_CACHE to a writable folder")


def compiler_command(cc: str) -> list[str]:
    """The words that run the compiler ``cc``: the one program when ``cc`` names one (also a
    path with spaces), else ``cc`` split as a shell would (``CC="ccache gcc"``, ``"gcc -m64"``)."""
    return [cc] if shutil.which(cc) else shlex.split(cc)


def find_compiler(preferred: str | None = None) -> str:
    """``preferred``, else ``$CC``, else the first of cc, gcc and clang found.  A compiler asked
    for (``preferred`` or CC) is a program, a name on PATH or a path, and may be followed by
    words of its own (:func:`compiler_command`); one whose program is not found is a
    SpacegenError, never silently replaced by another."""
    for asked, what in ((preferred, repr(preferred)), (os.environ.get("CC"), f"CC={os.environ.get('CC')!r}")):
        if asked:
            try:
                words = compiler_command(asked)
            except ValueError as err:       # an unclosed quote
                raise SpacegenError(f"{what}: not a command ({err})") from None
            if words and shutil.which(words[0]):
                return asked
            raise SpacegenError(f"{what}: no such program (give the C compiler: a name on PATH or a path,"
                                " then any words of its own)")
    for cc in ("cc", "gcc", "clang"):
        if shutil.which(cc):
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
        res = run_tool([*compiler_command(cc), "--version"], timeout=60)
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
        res = run_tool([*compiler_command(cc), *STRICT_FLAGS, "-O2", *flags.cflags, str(src), "-o", str(exe),
                        *flags.ldflags, "-lm"], timeout=120)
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
        cflags, ldflags = got["cflags"], got["ldflags"]
        if isinstance(cflags, list) and isinstance(ldflags, list) \
                and all(isinstance(f, str) for f in cflags + ldflags):
            return Flags(tuple(cflags), tuple(ldflags))
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        pass
    try:
        record.parent.mkdir(parents=True, exist_ok=True)
        work_dir = tempfile.TemporaryDirectory(prefix=".probe-", dir=record.parent)
    except OSError as err:
        raise cache_error(record.parent, err) from None
    with work_dir as tmp:
        work = Path(tmp)
        base = next((f for f in (NATIVE_EXACT, NATIVE) if _probe(cc, work, f)), Flags())
        best = base
        for trig in TRIG_ROUTES:
            both = Flags(base.cflags + trig.cflags, base.ldflags + trig.ldflags)
            if _probe(cc, work, both):
                best = both
                break
    try:
        with atomic_open(record, "the probe record") as fh:
            json.dump({"cflags": list(best.cflags), "ldflags": list(best.ldflags)}, fh)
    except SpacegenError as err:
        raise cache_error(record.parent, err) from None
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


LIB = "lib.so"
"""The library's file in its cache entry."""
LIB_SUM = "lib.so.sha256"
"""The file of a library cache entry that holds the sha256 of :data:`LIB`, written with it."""


def _library_ok(folder: Path) -> bool:
    """Whether the cache entry ``folder`` holds its library as it was built (the sha256 of
    :data:`LIB` that of :data:`LIB_SUM`): a library cut short, changed or missing is never
    handed out (dlopen of a truncated one dies of SIGBUS)."""
    try:
        want = (folder / LIB_SUM).read_text(encoding="ascii").strip()
        got = hashlib.sha256((folder / LIB).read_bytes()).hexdigest()
    except (OSError, ValueError):
        return False
    return got == want


def _compile_failed(what: str, cc: str, res: subprocess.CompletedProcess, tmp: Path | None = None) -> SpacegenError:
    """The SpacegenError for a compiler that failed: its exit status and everything it said
    (on stderr or stdout), the files named without the temporary folder ``tmp`` (gone when
    the message is read)."""
    said = "\n".join(t.strip() for t in (res.stderr, res.stdout) if t and t.strip())
    if tmp is not None:
        said = said.replace(f"{tmp}{os.sep}", "")
    return SpacegenError(f"{what} failed ({cc}, exit status {res.returncode})"
                         + (f":\n{said}" if said else ", and the compiler printed nothing"))


def _shared(files: dict[str, str], cc: str, flags: list[str], libs: list[str], rebuild: bool = False) -> Library:
    key = hashlib.sha256()
    for name in sorted(files):
        key.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    key.update(json.dumps([_compiler_id(cc), flags, libs]).encode())
    if NATIVE.cflags[0] in flags:
        key.update(host_id().encode())
    target_dir = cache_dir() / key.hexdigest()[:24]
    lib = target_dir / LIB
    if rebuild or not _library_ok(target_dir):
        def build(tmp: Path) -> None:
            sources = [str(tmp / n) for n in sorted(files) if n.endswith(".c")]
            try:
                res = run_tool([*compiler_command(cc), *flags, *sources, "-o", str(tmp / LIB), *libs])
            except OSError as err:
                raise SpacegenError(f"{cc}: the C compiler cannot be run ({err.strerror or err})") from None
            if res.returncode != 0:
                raise _compile_failed("C compilation", cc, res, tmp)
            try:
                data = (tmp / LIB).read_bytes()
            except OSError:
                data = b""
            if not data:
                raise SpacegenError(f"C compilation failed ({cc}): it exited 0 but wrote no library;"
                                    f" is {cc} a C compiler?")
            (tmp / LIB_SUM).write_text(hashlib.sha256(data).hexdigest() + "\n", encoding="ascii")

        publish_folder(files, target_dir, build, replace=rebuild or os.path.lexists(target_dir), last=(LIB_SUM,))
    return Library(lib, cc, (*flags, *libs))


def publish_folder(files: dict[str, str], folder: Path, finish=None, replace: bool = False,
                   last: Sequence[str] = ()) -> None:
    """Write ``files`` into a temporary sibling of ``folder``, run ``finish(tmp)`` on it,
    then rename it to ``folder``: readers see all of it or nothing.  A concurrent
    writer that got there first wins; its folder is kept.  With ``replace``, a folder
    already there (a damaged cache entry) gets each new file renamed over its own (those
    named in ``last`` last), so that a reader finds every file whole at any moment, the old
    or the new; something other than a folder there is removed.  The files are written by
    :func:`generator.fileio.write_files`, as every output is.  A cache folder that cannot
    be made or written is a SpacegenError naming it."""
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".stage-", dir=folder.parent))
    except OSError as err:
        raise cache_error(folder.parent, err) from None
    try:
        write_files(files, tmp)
        if finish is not None:
            finish(tmp)
        try:
            if replace and os.path.lexists(folder) and not folder.is_dir():
                folder.unlink()
            try:
                tmp.rename(folder)
                return
            except OSError:
                if not folder.is_dir():
                    raise
            if replace:
                names = sorted((p.name for p in tmp.iterdir()), key=lambda n: (n in last, n))
                for name in names:
                    os.replace(tmp / name, folder / name)
        except OSError as err:
            raise cache_error(folder, err) from None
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
    res = run_tool([*compiler_command(cc), *STRICT_FLAGS, "-O1", "-g", *extra, str(outdir / f"{model.name}.c"),
                    str(outdir / "driver.c"), "-o", str(exe), "-lm"])
    if res.returncode != 0:
        raise _compile_failed("driver compilation", cc, res)
    return exe


def compile_selftest(model: Model, files: dict, outdir: Path, *, cc: str | None = None, opt: str = "-O1",
                     extra: Sequence[str] = ()) -> Path:
    """Build ``<name>_selftest.c`` with the C of ``files`` in ``outdir``, under the strict
    flags, as docs/verification.md tells users to; the program's path."""
    cc = find_compiler(cc)
    name = model.name
    sources = [f"{name}.c", f"{name}_integrators.c", f"{name}_selftest.c"]
    needed = [*sources, f"{name}.h", f"{name}_integrators.h"]
    for fname in needed:
        if not isinstance(files.get(fname), str):
            raise SpacegenError(f"no {fname}: the self-test needs the C of {name} and its integrators")
    write_files({fname: files[fname] for fname in needed}, outdir)
    exe = outdir / f"{name}_selftest"
    res = run_tool([*compiler_command(cc), *STRICT_FLAGS, opt, *extra, *(str(outdir / s) for s in sources),
                    "-o", str(exe), "-lm"])
    if res.returncode != 0:
        raise _compile_failed(f"compiling {name}_selftest.c", cc, res)
    return exe
