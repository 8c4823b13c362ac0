"""BENCHMARKS.md: each benchmark owns one section between its two marker comments."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "BENCHMARKS.md"


def write_section(begin: str, end: str, body: str, path: Path = BENCHMARKS) -> None:
    """Replace the text between ``begin`` and ``end`` by ``body`` (appended when the markers
    are missing); the file is replaced atomically, so the other sections stay as they were."""
    text = path.read_text(encoding="utf-8") if path.exists() else "# Benchmarks\n"
    block = f"{begin}\n{body.rstrip(chr(10))}\n{end}"
    if begin in text and end in text and text.index(begin) < text.index(end):
        new = text[:text.index(begin)] + block + text[text.index(end) + len(end):]
    else:
        new = text.rstrip("\n") + "\n\n" + block + "\n"
    fd, tmp = tempfile.mkstemp(dir=str(path.parent), prefix=".BENCHMARKS.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(new)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def host(packages: tuple[str, ...] = (), compilers: tuple[str, ...] = ()) -> dict[str, str]:
    """The machine a benchmark ran on, for its report: the CPU model, the processors this
    process may use, the OS and Python, the first ``--version`` line of each compiler, and
    the installed version of each distribution in ``packages`` ("?" when absent)."""
    import platform
    import subprocess
    from importlib.metadata import PackageNotFoundError, version

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    out = {"cpu": cpu, "cores": str(cores), "os": platform.platform(), "python": platform.python_version()}
    for cc in compilers:
        try:
            res = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60)
            out[cc] = (res.stdout.splitlines() or ["?"])[0]
        except (OSError, subprocess.SubprocessError):
            out[cc] = "?"
    for p in packages:
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = "?"
    return out
