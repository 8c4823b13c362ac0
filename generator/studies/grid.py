"""What a study varies: ``NAME=LO:HI:N`` ranges, and the grid or the random sample of points
they span.

A :class:`Design` is the ordered list of points (one row of values per point, one column
per varied name).  A grid is the product of the ranges, the last name varying fastest
(as nested loops); a sample draws each value uniformly within its range from numpy's
PCG64 generator seeded with ``seed``, so the same design comes back on every machine.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from generator.errors import SpacegenError
from generator.tables import parse_integer, parse_number

MAX_POINTS = 10 ** 8
"""The largest number of points a design may have."""

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class Vary:
    """One varied name: ``n`` values from ``lo`` to ``hi`` (``n`` is None in a sample)."""

    name: str
    lo: float
    hi: float
    n: int | None = None
    given: str = field(default="", compare=False)
    """The text it was read from, for messages."""

    def values(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.n)

    def text(self) -> str:
        return self.given or f"{self.name}={self.lo:g}:{self.hi:g}" + ("" if self.n is None else f":{self.n}")


def parse_vary(text: str, sample: bool = False) -> Vary:
    """``NAME=LO:HI:N`` (in a sample: ``NAME=LO:HI``, an N is ignored) as a :class:`Vary`;
    a SpacegenError naming the option for anything else."""
    where = f"--vary {text}"
    name, eq, rng = text.partition("=")
    name = name.strip()
    if not eq or not _NAME.match(name):
        raise SpacegenError(f"{where}: expected NAME=LO:HI:N (a name, then the range and the number of values)")
    parts = [s.strip() for s in rng.split(":")]
    if len(parts) not in ((2, 3) if sample else (3,)):
        raise SpacegenError(f"{where}: expected NAME=LO:HI{'[:N]' if sample else ':N'}, got {len(parts)}"
                            f" field{'s' if len(parts) != 1 else ''} after '='")
    try:
        lo, hi = parse_number(parts[0]), parse_number(parts[1])
    except ValueError:
        raise SpacegenError(f"{where}: LO and HI must be numbers") from None
    _check_range(lo, hi, where)
    if sample:
        return Vary(name, lo, hi, given=text)
    try:
        n = parse_integer(parts[2])
    except ValueError:
        raise SpacegenError(f"{where}: N must be a whole number, got {parts[2]!r}") from None
    return check_vary(Vary(name, lo, hi, n, given=text), where)


def _check_range(lo: float, hi: float, where: str, ordered: bool = True) -> None:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SpacegenError(f"{where}: LO and HI must be finite")
    if ordered and lo > hi:
        raise SpacegenError(f"{where}: LO ({lo:g}) is larger than HI ({hi:g})")
    if not math.isfinite(hi - lo):
        raise SpacegenError(f"{where}: HI - LO is beyond the largest double ({hi:g} - {lo:g})")


def check_vary(v: Vary, where: str | None = None) -> Vary:
    where = where or f"--vary {v.text()}"
    _check_range(v.lo, v.hi, where, ordered=False)     # make_grid may run a range downwards
    if v.n is not None:
        if v.n < 1:
            raise SpacegenError(f"{where}: N must be at least 1, got {v.n}")
        if v.n == 1 and v.lo != v.hi:
            raise SpacegenError(f"{where}: one value (N = 1) needs LO = HI")
        if v.n > 1 and v.lo == v.hi:
            raise SpacegenError(f"{where}: LO = HI gives the same value {v.n} times; use N = 1")
    return v


@dataclass(frozen=True)
class Design:
    """The points of a study: a grid of ``varies``, or ``sample`` random points within
    their ranges drawn with ``seed``."""

    varies: tuple[Vary, ...]
    sample: int | None = None
    seed: int | None = None

    def __post_init__(self):
        names = [v.name for v in self.varies]
        if not names:
            raise SpacegenError("a study needs at least one --vary")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SpacegenError(f"--vary {dup[0]}: given twice")
        if self.sample is None:
            missing = [v.name for v in self.varies if v.n is None]
            if missing:
                raise SpacegenError(f"--vary {missing[0]}: a grid needs the number of values N (NAME=LO:HI:N)")
            for v in self.varies:
                check_vary(v)
            if math.prod(v.n for v in self.varies) > MAX_POINTS:
                raise SpacegenError(f"the grid has {math.prod(v.n for v in self.varies):.3g} points; the limit is"
                                    f" {MAX_POINTS:g}")
        else:
            if not 1 <= self.sample <= MAX_POINTS:
                raise SpacegenError(f"--sample {self.sample}: must be from 1 to {MAX_POINTS:g}")
            if self.seed is None or self.seed < 0:
                raise SpacegenError(f"--seed {self.seed}: a sample needs a seed, a whole number >= 0")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.varies)

    @property
    def size(self) -> int:
        return self.sample if self.sample is not None else math.prod(v.n for v in self.varies)

    @property
    def is_grid(self) -> bool:
        return self.sample is None

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's shape (one axis per name); a sample is one axis of points."""
        return tuple(v.n for v in self.varies) if self.is_grid else (self.sample,)

    def points(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """(stop - start, len(names)) values of the points start..stop-1."""
        stop = self.size if stop is None else min(stop, self.size)
        index = np.arange(start, stop)
        if self.is_grid:
            axes = self._axes
            sub = np.unravel_index(index, self.shape)
            return np.column_stack([a[i] for a, i in zip(axes, sub)]) if len(index) else \
                np.zeros((0, len(axes)))
        return self._sampled[start:stop]

    @functools.cached_property
    def _axes(self) -> tuple[np.ndarray, ...]:
        """The values of each name, made once: a chunk's points index them."""
        return tuple(v.values() for v in self.varies)

    @functools.cached_property
    def _sampled(self) -> np.ndarray:
        u = np.random.default_rng(self.seed).random((self.sample, len(self.varies)))
        lo = np.array([v.lo for v in self.varies])
        hi = np.array([v.hi for v in self.varies])
        return lo + (hi - lo) * u

    def definition(self) -> dict:
        """What fixes the points (for a study's hash)."""
        return {"varies": [[v.name, v.lo.hex(), v.hi.hex(), v.n] for v in self.varies],
                "sample": self.sample, "seed": self.seed}


def parse_design(texts: Sequence[str], sample: int | None = None, seed: int | None = None) -> Design:
    """The :class:`Design` of the ``--vary`` ``texts`` (:func:`parse_vary`): a grid, or
    ``sample`` random points drawn with ``seed`` (default 0); a seed without a sample is an error."""
    if seed is not None and sample is None:
        raise SpacegenError("--seed: applies to --sample only (a grid has no randomness)")
    sampled = sample is not None
    varies = tuple(parse_vary(text, sampled) for text in texts)
    return Design(varies, sample=sample, seed=(0 if seed is None else seed) if sampled else None)


def make_grid(**ranges) -> Design:
    """A grid design from ``name=(lo, hi, n)`` keywords, in keyword order."""
    return Design(tuple(check_vary(Vary(k, float(lo), float(hi), int(n))) for k, (lo, hi, n) in ranges.items()))


def make_sample(n: int, seed: int, **ranges) -> Design:
    """``n`` random points, each ``name`` uniform in ``(lo, hi)``, drawn with ``seed``."""
    varies = []
    for k, (lo, hi) in ranges.items():
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise SpacegenError(f"{k}: the range ({lo}, {hi}) must be finite with lo <= hi")
        _check_range(float(lo), float(hi), k)
        varies.append(Vary(k, float(lo), float(hi)))
    return Design(tuple(varies), sample=int(n), seed=int(seed))
