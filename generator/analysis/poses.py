"""Pose sequences: tables of ``t`` and ``<body>_M00 ... <body>_M23`` to a checked
:class:`PoseSequence`, and back to CSV; the shape checks of 4x4 matrix arguments."""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from generator.errors import SpacegenError
from generator.fileio import atomic_open
from generator.rotations import project_rotation
from generator.tables import Table

if TYPE_CHECKING:
    from generator.analysis.markers import MarkerFit

WORLD = ("world", "0")
"""Names that stand for the inertial frame 0 wherever a body name is expected."""

MIN_SAMPLES = 5
ENTRY_NAMES = tuple(f"M{r}{c}" for r in range(3) for c in range(4))
_POSE_COL = re.compile(r"^(?P<body>.+)_M(?P<r>[0-2])(?P<c>[0-3])$")

MAX_TIME = 1e9
"""Largest sample time (s) accepted, about 30 years."""
MIN_STEP = 1e-9
"""Smallest sampling step (s) accepted."""
MAX_COORD = 1e6
"""Largest position coordinate (m) of a pose or marker: beyond it, differences of
positions lose all the digits the analysis needs."""


def _distinct(a: float, b: float) -> tuple[str, str]:
    """a and b with the fewest significant digits (at least 6, %g's default) that tell them
    apart (%g's when they are equal)."""
    if a == b:
        return f"{a:g}", f"{b:g}"
    for digits in range(6, 18):
        sa, sb = f"{a:.{digits}g}", f"{b:.{digits}g}"
        if sa != sb:
            return sa, sb
    return sa, sb


def check_time_tol(time_tol: float, name: str = "time_tol") -> float:
    """``time_tol``, the allowed deviation of a time step as a fraction of the step; a
    SpacegenError (that starts with ``name``) unless it is a number in [0, 1)."""
    number = isinstance(time_tol, (int, float, np.integer, np.floating)) and not isinstance(time_tol, bool)
    if not (number and math.isfinite(time_tol) and 0 <= time_tol < 1):
        raise SpacegenError(f"{name} must be in [0, 1), got {f'{time_tol:g}' if number else repr(time_tol)}")
    return float(time_tol)


def check_time(table: Table, time_tol: float) -> tuple[np.ndarray, float]:
    src = table.source
    check_time_tol(time_tol)
    if "t" not in table.columns:
        raise SpacegenError(f"{src}: no time column 't'")
    t = table.columns["t"]
    if len(t) < MIN_SAMPLES:
        raise SpacegenError(f"{src}: {len(t)} samples, at least {MIN_SAMPLES} are needed")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise SpacegenError(f"{src}: {table.where(bad[0])}: time 't' is missing or not finite")
    big = np.flatnonzero(np.abs(t) > MAX_TIME)
    if big.size:
        raise SpacegenError(f"{src}: {table.where(big[0])}: time {t[big[0]]:g} s is beyond +-{MAX_TIME:g} s")
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0]) + 1
        before, after = _distinct(t[i - 1], t[i])
        raise SpacegenError(f"{src}: {table.where(i)}: time does not increase "
                            f"({before} then {after})")
    dt = float(np.median(d))
    if dt < MIN_STEP:
        raise SpacegenError(f"{src}: the sampling step {dt:g} s is below {MIN_STEP:g} s (check the time unit)")
    off = np.abs(d - dt) > time_tol * dt
    if np.any(off):
        i = int(np.flatnonzero(off)[0]) + 1
        step, typical = _distinct(d[i - 1], dt)
        raise SpacegenError(f"{src}: {table.where(i)}: non-uniform sampling, step {step} s "
                            f"where the typical step is {typical} s "
                            f"(tolerance {time_tol:g} of a step)")
    return t, dt


@dataclass(frozen=True)
class PoseSequence:
    """Uniformly sampled poses of named bodies.

    t: (N,) s, increasing and uniform (the loaders check the uniformity).
    poses[name]: (N, 4, 4) ``M_0i``, rotations orthonormal, metres.
    marker_fits[name]: the :class:`MarkerFit` of a body fitted to markers.
    warnings: see :func:`ignored_columns`.
    """

    t: np.ndarray
    poses: dict[str, np.ndarray]
    source: str = "<memory>"
    marker_fits: dict[str, MarkerFit] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    """What reading the file let pass, one line each (columns it ignored)."""

    def __post_init__(self):
        t = np.asarray(self.t, float)
        object.__setattr__(self, "t", t)
        if t.ndim != 1 or len(t) < MIN_SAMPLES:
            raise SpacegenError(f"{self.source}: need at least {MIN_SAMPLES} samples in a 1-D t, "
                                f"got shape {t.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
            raise SpacegenError(f"{self.source}: t must be finite and increasing")
        for name, M in self.poses.items():
            if np.shape(M) != (len(t), 4, 4) or not np.all(np.isfinite(M)):
                raise SpacegenError(f"{self.source}: body {name}: poses must be a finite "
                                    f"({len(t)}, 4, 4) array, got shape {np.shape(M)}")

    @property
    def dt(self) -> float:
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))

    @property
    def bodies(self) -> list[str]:
        return list(self.poses)

    def pose(self, name: str) -> np.ndarray:
        """(N, 4, 4) ``M_0i`` of body ``name``; ``world``/``0`` give the identity, and are an
        error when a body has that name."""
        if name in WORLD:
            if name in self.poses:
                other = next(w for w in WORLD if w != name)
                hint = ("rename the body" if other in self.poses
                        else f"use {other!r} for the inertial frame or rename the body")
                raise SpacegenError(f"{self.source}: body {name!r}: the name also stands for the "
                                    f"inertial frame, so it is ambiguous; {hint}")
            return np.broadcast_to(np.eye(4), (len(self.t), 4, 4)).copy()
        if name not in self.poses:
            raise SpacegenError(f"{self.source}: no body {name!r} "
                                f"(bodies: {', '.join(self.poses) or 'none'}; 'world' is frame 0)")
        return self.poses[name]


def ignored_columns(table: Table, used, what: str) -> list[str]:
    """One warning line when ``table`` has columns besides ``t`` and ``used`` (the analysis
    ignores them: a typo, or a column of another format), none otherwise; ``what`` says
    which columns it reads."""
    extra = [c for c in table.columns if c != "t" and c not in used]
    if not extra:
        return []
    csv_file = table.lines is not None
    shown = ", ".join(extra[:6]) + (f" and {len(extra) - 6} more" if len(extra) > 6 else "")
    kind = ("column" if csv_file else "array") + ("s" if len(extra) > 1 else "")
    where = f"line {table.header_line}: " if csv_file else ""
    return [f"{table.source}: {where}ignored {len(extra)} {kind} that the analysis does not read ({what}): {shown}"]


def _check_rotations(M: np.ndarray, body: str, table: Table, rot_tol: float) -> np.ndarray:
    R = M[:, :3, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > rot_tol) | (det <= 0))
    if bad.size:
        i = int(bad[0])
        raise SpacegenError(f"{table.source}: {table.where(i)}: body {body}: the rotation block "
                            f"is not a rotation (max |R^T R - 1| = {err[i]:.3g}, "
                            f"det = {det[i]:.3g})")
    out = M.copy()
    out[:, :3, :3] = project_rotation(R)
    return out


def poses_from_table(table: Table, time_tol: float = 0.01, rot_tol: float = 0.01) -> PoseSequence:
    """Poses from columns ``t`` and ``<body>_M00 ... <body>_M23`` (top three rows, row-major).

    Rotation blocks further than ``rot_tol`` from orthonormal are an error; the
    others are projected to the nearest rotation.
    """
    src = table.source
    t, _ = check_time(table, time_tol)
    found: dict[str, dict[str, np.ndarray]] = {}
    for name, col in table.columns.items():
        m = _POSE_COL.match(name)
        if m:
            found.setdefault(m["body"], {})[f"M{m['r']}{m['c']}"] = col
    if not found:
        raise SpacegenError(f"{src}: no pose columns (expected <body>_M00 ... <body>_M23)")
    poses = {}
    for body, cols in found.items():
        missing = [f"{body}_{e}" for e in ENTRY_NAMES if e not in cols]
        if missing:
            raise SpacegenError(f"{src}: body {body}: missing columns {', '.join(missing)}")
        M = np.zeros((len(t), 4, 4))
        for e in ENTRY_NAMES:
            col = cols[e]
            bad = np.flatnonzero(~np.isfinite(col))
            if bad.size:
                raise SpacegenError(f"{src}: {table.where(bad[0])}, column {body}_{e}: "
                                    "missing or not finite")
            big = np.flatnonzero(np.abs(col) > MAX_COORD)
            if big.size:
                raise SpacegenError(f"{src}: {table.where(big[0])}, column {body}_{e}: {col[big[0]]:g} is"
                                    f" beyond +-{MAX_COORD:g} (m)")
            M[:, int(e[1]), int(e[2])] = col
        M[:, 3, 3] = 1.0
        poses[body] = _check_rotations(M, body, table, rot_tol)
    used = [f"{body}_{e}" for body in found for e in ENTRY_NAMES]
    return PoseSequence(t, poses, src,
                        warnings=ignored_columns(table, used, "the pose columns are <body>_M00 ... <body>_M23"))


def is_pose_table(table: Table) -> bool:
    """True when ``table`` has pose columns ``<body>_Mrc``."""
    return any(_POSE_COL.match(n) for n in table.columns)


def write_poses_csv(path: str | Path, t: np.ndarray, poses: dict[str, np.ndarray]) -> None:
    """Write ``t`` (N,) and ``{body: (N, 4, 4)}`` in the pose CSV format."""
    t = np.asarray(t, float)
    names = ["t"] + [f"{b}_{e}" for b in poses for e in ENTRY_NAMES]
    cols = [t] + [np.asarray(M)[:, int(e[1]), int(e[2])]
                  for M in poses.values() for e in ENTRY_NAMES]
    with atomic_open(path, "the poses") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(names)
        for row in np.stack(cols, axis=1):
            w.writerow([repr(float(x)) for x in row])


def one_4x4(X, what: str) -> np.ndarray:
    """X, a 4x4 matrix (or its 16 row-major values), as (1, 4, 4)."""
    a = np.asarray(X, float)
    if a.size != 16 or a.shape not in ((4, 4), (16,), (1, 4, 4), (1, 16)):
        raise SpacegenError(f"{what}: expected a 4x4 matrix, got shape {a.shape}")
    return a.reshape(1, 4, 4)


def stack_4x4(X, what: str) -> np.ndarray:
    """X as an (N, 4, 4) float array: (N, 4, 4) as given, or one (4, 4) matrix as N = 1."""
    a = np.asarray(X, float)
    if a.shape in ((4, 4), (16,)):
        a = a.reshape(1, 4, 4)
    elif a.ndim == 2 and a.shape[1] == 16:
        a = a.reshape(-1, 4, 4)
    if a.ndim != 3 or a.shape[1:] != (4, 4):
        raise SpacegenError(f"{what}: expected (N, 4, 4) matrices (or N rows of 16), got shape {a.shape}")
    return a
