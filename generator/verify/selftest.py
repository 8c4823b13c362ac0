"""The self-test program ``<name>_selftest.c``: compiled with the generated C and run, within
:data:`SELFTEST_TIMEOUT` seconds."""

from __future__ import annotations

import subprocess
from pathlib import Path

from generator.build import compile_selftest, run_tool
from generator.model import Model

SELFTEST_TIMEOUT = 600.0
"""Seconds the self-test program may run; one that runs longer is killed, and fails."""
TIMED_OUT = -9
"""The self-test's exit status when it was killed for running past :data:`SELFTEST_TIMEOUT`
(that of a process killed by SIGKILL)."""


def _text(out) -> str:
    return out.decode(errors="replace") if isinstance(out, bytes) else (out or "")


def run_selftest(model: Model, files: dict, folder: Path) -> tuple[int, str]:
    """Compile ``<name>_selftest.c`` with the C in ``files`` (strict flags) and run it.  A
    program still running after SELFTEST_TIMEOUT seconds is killed: (TIMED_OUT, its output
    so far and a last line saying so)."""
    exe = compile_selftest(model, files, folder)
    try:
        res = run_tool([str(exe)], timeout=SELFTEST_TIMEOUT)
    except subprocess.TimeoutExpired as e:
        return TIMED_OUT, (_text(e.stdout) + _text(e.stderr)
                           + f"{exe.name}: did not finish within {SELFTEST_TIMEOUT:g} s; killed\n")
    return res.returncode, res.stdout + res.stderr
