"""The one way the tests compile C: the generated files written to a folder, the project's
strict flags (:data:`generator.build.STRICT_FLAGS`), no output from the compiler at all,
and the sanitizer builds and runs.

Every test that compiles C goes through these helpers, so the flags, the environment of
the sanitizer runs and what counts as a clean build are the same everywhere.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Iterable

from generator.build import STRICT_FLAGS

COMPILERS = ("gcc", "clang")
ASAN_UBSAN = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all")
UBSAN = ("-fsanitize=undefined", "-fno-sanitize-recover=all")
SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=1", "UBSAN_OPTIONS": "halt_on_error=1"}
EXTRA_WARNINGS = ("-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes")
"""Stricter still, for embedded users who build with these (float NAN/INFINITY would promote)."""


def require(cc: str) -> None:
    assert shutil.which(cc), f"{cc} is not installed (the README's test set-up installs it)"


def write_sources(files: dict[str, str], folder: Path, suffixes: tuple[str, ...] = (".c", ".h")) -> None:
    """The generated files whose names end with one of ``suffixes``, written into ``folder``."""
    for name, text in files.items():
        if name.endswith(suffixes):
            (folder / name).write_text(text)


def compile_clean(cc: str, sources: Iterable[str | Path], *flags: str, out: Path | None = None,
                  link: bool = False, cwd: Path | None = None) -> Path | None:
    """``cc STRICT_FLAGS flags [-c] sources [-o out] [-lm]`` (``-c`` unless ``link``); fails the
    test unless the compiler exits 0 and prints nothing."""
    cmd = [cc, *STRICT_FLAGS, *flags, *([] if link else ["-c"]), *map(str, sources),
           *(["-o", str(out)] if out is not None else []), *(["-lm"] if link else [])]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    assert res.returncode == 0 and res.stderr == "", f"{' '.join(cmd)}\n{res.stderr}"
    return out


def try_build(cc: str, source: Path, out: Path, *flags: str) -> subprocess.CompletedProcess:
    """``cc -std=c99 flags source -o out``, whatever it gives: whether the compiler can build
    with ``flags`` at all (a sanitizer runtime may be missing)."""
    return subprocess.run([cc, "-std=c99", *flags, str(source), "-o", str(out)], capture_output=True, text=True)


def compile_cpp(folder: Path, text: str, *flags: str) -> None:
    """``text`` as ``folder/use.cpp`` builds with ``g++ -Wall -Wextra -Werror flags``, the
    generated headers of ``folder`` on the include path."""
    (folder / "use.cpp").write_text(text)
    res = subprocess.run(["g++", "-Wall", "-Wextra", "-Werror", *flags, "-c", str(folder / "use.cpp"),
                          "-I", str(folder), "-o", str(folder / "use.o")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def run(exe: Path, stdin: str | None = None, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run a sanitizer build with :data:`SANITIZER_ENV` (or ``env``) added to the environment."""
    return subprocess.run([str(exe)], input=stdin, capture_output=True, text=True,
                          env=dict(os.environ, **(SANITIZER_ENV if env is None else env)))


def run_sanitized(exe: Path, stdin: str | None = None, env: dict[str, str] | None = None) -> str:
    """:func:`run`, failing the test on a non-zero exit or a sanitizer report; its stdout."""
    res = run(exe, stdin, env)
    assert res.returncode == 0 and "runtime error" not in res.stderr and "Sanitizer" not in res.stderr, \
        (res.returncode, res.stderr)
    return res.stdout


def run_selftest(files: dict[str, str], name: str, folder: Path, cc: str = "gcc",
                 extra: Iterable[str] = ()) -> subprocess.CompletedProcess:
    """The self-test program of a model, built as docs/verification.md says (strict flags,
    ``extra`` added, -O1) from the generated ``files`` written to ``folder``, and run."""
    require(cc)
    write_sources(files, folder)
    exe = compile_clean(cc, [folder / f"{name}{s}.c" for s in ("", "_integrators", "_selftest")], *extra, "-O1",
                        out=folder / f"selftest-{cc}", link=True)
    return subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)


def selftest_lines(output: str) -> dict[str, str]:
    """The self-test's line of each function (and batch kernel) it checked, by name."""
    return {ln.split()[0]: ln for ln in output.splitlines() if re.match(r"^\w+\s+\d+ cases", ln)}
