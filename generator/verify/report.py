"""What verify finds: a :class:`Cell` per function and implementation, gathered with the
self-test program's result in a :class:`Report`, and its failures as text."""

from __future__ import annotations

from dataclasses import dataclass, field

from generator.model import Model
from generator.verify import selftest as program  # its SELFTEST_TIMEOUT as run_selftest reads it: at the call


@dataclass
class Cell:
    """The worst case of one function in one implementation: the one of the largest
    error relative to its tolerance."""

    tol: float = 0.0
    rel: float = 0.0
    n: int = 0
    """The states compared."""
    offered: int = 0
    """The states the implementation was given (it may leave some out)."""
    state: int = -1
    scale: str = ""
    output: str = ""
    index: int = 0
    status: str = ""
    """A returned status that differs from the reference's, as text."""

    @property
    def failed(self) -> bool:
        return bool(self.status) or not self.rel <= self.tol

    def add(self, rel: float, tol: float, state: int, scale: str, output: str, index: int) -> None:
        ratio = rel / tol
        if self.state < 0 or not ratio <= self.rel / self.tol:
            self.rel, self.tol, self.state, self.scale, self.output, self.index = rel, tol, state, scale, output, index


@dataclass
class Report:
    model: Model
    real: str
    states: int
    seed: int
    columns: list[str]
    cells: dict[tuple[str, str], Cell] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    selftest: tuple[int, str] | None = None
    """(exit status, output) of the self-test program, when there was one."""

    def failures(self) -> list[str]:
        lines = []
        for (fn, col), c in self.cells.items():
            if c.status:
                lines.append(f"{fn} ({col}): state {c.state} ({c.scale}) {c.status}")
            elif c.failed:
                lines.append(f"{fn} ({col}): relative error {c.rel:.3g} > {c.tol:g} at state {c.state}"
                             f" ({c.scale}, seed {self.seed}), {c.output}[{c.index}]")
        if self.selftest is not None and self.selftest[0] != 0:
            bad = [ln.split()[0] for ln in self.selftest[1].splitlines() if ln.rstrip().endswith("FAIL")]
            why = [f"{', '.join(bad)} failed"] if bad else []
            if self.selftest[0] == program.TIMED_OUT and self.selftest[1].rstrip().endswith("; killed"):
                why.append(f"did not finish within {program.SELFTEST_TIMEOUT:g} s")
            lines.append(f"self-test program: exit status {self.selftest[0]}"
                         + (f" ({'; '.join(why)})" if why else ""))
        return lines

    @property
    def ok(self) -> bool:
        return not self.failures()
