"""Prescribed limb motion: motion files, arrays, and the splines between samples.



Limb motion between samples, and any derivatives the file does not give, come
from an interpolating (``smooth=0``, the default) or smoothing quintic spline
of q per coordinate (scipy's ``UnivariateSpline(k=5, s=n*smooth**2)``:
``smooth`` is the standard deviation of the noise on q).  A coordinate with
``<name>_d`` and ``<name>_dd`` columns uses the piecewise quintic that matches
q, qd and qdd at every sample exactly (``BPoly.from_derivatives``); with
``<name>_d`` only, the cubic Hermite spline of q and qd.
"""

from __future__ import annotations

import difflib
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from generator.errors import SpacegenError
from generator.model import Model
from generator.tables import read_table

MIN_ROWS = 6
"""Samples a motion file needs at least (a quintic spline has 6 coefficients)."""
MAX_SMOOTH = math.pi
"""Largest ``smooth`` accepted: a noise standard deviation of q (rad) beyond half a turn
says nothing about an angle (nor one of pi m about a slide)."""

@dataclass
class Motion:
    """Prescribed joint motion: samples and the interpolant used between them."""

    source: str
    t: np.ndarray
    """(n,) sample times, s, increasing."""
    coordinates: tuple[str, ...]
    q: np.ndarray
    """(n, nq) samples of q."""
    given: dict[str, str] = field(default_factory=dict)
    """How each coordinate is interpolated: 'q' (spline of q), 'q,qd' or 'q,qd,qdd'."""
    _splines: list = field(default_factory=list, repr=False)
    warnings: list[str] = field(default_factory=list)
    """What reading the file let pass, one line each (columns it ignored)."""

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def median_step(self) -> float:
        """The median sample step, rounded to 12 significant digits (0.01, not 0.010000000000000009)."""
        return float(f"{np.median(np.diff(self.t)):.12g}")

    def __call__(self, times, side: str = "right") -> np.ndarray:
        """(len(times), 3, nq): q, qd, qdd at each time.

        The interpolants are piecewise polynomials; at a breakpoint (within 1e-9 of the
        median sample step) ``side`` picks the piece: ``"right"`` the one that starts
        there, ``"left"`` the one that ends there.  It matters only where the given
        derivatives jump (a piecewise constant qdd, say).
        """
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', not {side!r}")
        times = np.asarray(times, dtype=float).ravel()
        out = np.zeros((times.size, 3, len(self.coordinates)))
        tol = 1e-9 * self.median_step
        for j, polys in enumerate(self._splines):
            b = polys[0].x
            if side == "right":
                piece = np.searchsorted(b, times + tol, side="right") - 1
            else:
                piece = np.searchsorted(b, times - tol, side="left") - 1
            piece = np.clip(piece, 0, len(b) - 2)
            for d, pp in enumerate(polys):
                out[:, d, j] = _eval_piece(pp, times, piece)
        return out


def _eval_piece(pp, x: np.ndarray, piece: np.ndarray) -> np.ndarray:
    """The PPoly ``pp`` at x, each x on the given piece (Horner in x - breakpoint)."""
    c = pp.c[:, piece]
    dx = x - pp.x[piece]
    y = np.zeros_like(x)
    for row in c:
        y = y * dx + row
    return y


def _splines_for(t: np.ndarray, q: np.ndarray, qd: np.ndarray | None, qdd: np.ndarray | None,
                 smooth: float):
    """(q, qd, qdd) as PPoly objects on the same breakpoints."""
    from scipy.interpolate import BPoly, CubicHermiteSpline, PPoly, UnivariateSpline

    if qd is not None and qdd is not None:
        s = PPoly.from_bernstein_basis(BPoly.from_derivatives(t, np.stack([q, qd, qdd], axis=1)))
    elif qd is not None:
        s = CubicHermiteSpline(t, q, qd)
    else:
        k = 5
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            us = UnivariateSpline(t, q, k=k, s=len(t) * smooth ** 2)
        knots = us.get_knots()
        full = np.r_[[knots[0]] * k, knots, [knots[-1]] * k]
        s = PPoly.from_spline((full, np.r_[us.get_coeffs(), np.zeros(k + 1)], k))
        keep = np.diff(s.x) > 0  # drop the empty pieces at the repeated end knots
        s = PPoly(s.c[:, keep], np.r_[s.x[:-1][keep], s.x[-1]])
    return s, s.derivative(1), s.derivative(2)


def motion_from_arrays(model: Model, t, q, qd=None, qdd=None, *, source: str = "<motion>",
                       smooth: float = 0.0) -> Motion:
    """A :class:`Motion` from arrays: t (n,), q (n, nq), optional qd and qdd (n, nq)
    (NaN columns in qd or qdd count as not given)."""
    t = _real(t, "t", source)
    if t.ndim == 2 and 1 in t.shape:
        t = t.ravel()
    if t.ndim != 1 or len(t) < MIN_ROWS:
        raise SpacegenError(f"{source}: t must be one column of at least {MIN_ROWS} samples, got shape {t.shape}")
    if not np.isfinite(t).all() or (np.diff(t) <= 0).any():
        raise SpacegenError(f"{source}: t must be finite and increasing")
    shape = (len(t), model.nq)
    q = _real(np.zeros(shape) if model.nq == 0 and np.size(q) == 0 else q, "q", source, shape)
    if not np.isfinite(q).all():
        raise SpacegenError(f"{source}: q must be finite")
    qd = None if qd is None else _real(qd, "qd", source, shape)
    qdd = None if qdd is None else _real(qdd, "qdd", source, shape)
    if not 0 <= smooth <= MAX_SMOOTH:
        raise SpacegenError(f"--smooth must be from 0 to pi ({MAX_SMOOTH:.6g}), the noise standard deviation"
                            f" of q in rad (m for a prismatic joint), got {smooth!r}")
    splines, given = [], {}
    for j, name in enumerate(model.coordinates):
        dj = None if qd is None or np.isnan(qd[:, j]).all() else qd[:, j]
        ddj = None if qdd is None or np.isnan(qdd[:, j]).all() else qdd[:, j]
        for what, col in (("qd", dj), ("qdd", ddj)):
            if col is not None and not np.isfinite(col).all():
                raise SpacegenError(f"{source}: {what} of {name} must be finite (or all NaN: not given)")
        if ddj is not None and dj is None:
            raise SpacegenError(f"{source}: column {name}_dd needs {name}_d as well")
        splines.append(_splines_for(t, q[:, j], dj, ddj, smooth))
        given[name] = "q,qd,qdd" if ddj is not None else "q,qd" if dj is not None else "q"
    return Motion(source, t, tuple(model.coordinates), q, given, splines)


def _real(x, what: str, source: str, shape: tuple | None = None) -> np.ndarray:
    """``x`` as a float array (of ``shape``); a SpacegenError for complex, text or another shape."""
    a = np.asarray(x)
    if a.dtype.kind not in "iuf":
        raise SpacegenError(f"{source}: {what} must be real numbers, got an array of {a.dtype}")
    a = a.astype(float)
    if shape is not None:
        if a.shape != shape and not (a.ndim == 1 and shape[1] == 1 and a.shape == shape[:1]):
            raise SpacegenError(f"{source}: {what} must have shape {shape} (samples, joint coordinates),"
                                f" got {a.shape}")
        a = a.reshape(shape)
    return a


def read_motion(path: str | Path, model: Model, *, smooth: float = 0.0) -> Motion:
    """Read and check a motion CSV against ``model`` (see docs/simulate.md).

    Columns: ``t`` (s); one per joint coordinate, named as in the model; optionally
    ``<name>_d`` and ``<name>_dd``.  Lines starting with ``#`` and blank lines are
    skipped.  Every problem names the file, and the line and column where it applies.
    """
    src = str(path)
    if Path(path).suffix.lower() == ".npz":
        raise SpacegenError(f"{src}: a motion file is CSV")
    table = read_table(path, "motion file")
    header = list(table.columns)
    ignored = _check_header(header, model, src, table.header_line)
    for name, col in table.columns.items():
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size:
            raise SpacegenError(f"{src}: {table.where(int(bad[0]))}, column {name}: not a finite number "
                                f"(empty, NaN or infinite values are not allowed)")
    rows = np.column_stack([table.columns[h] for h in header]) if header else np.zeros((0, 0))
    linenos = list(table.lines)
    if len(rows) < MIN_ROWS:
        raise SpacegenError(f"{src}: {len(rows)} samples, at least {MIN_ROWS} are needed")
    data = np.array(rows)
    col = {name: k for k, name in enumerate(header)}
    t = data[:, col["t"]]
    d = np.diff(t)
    if (d <= 0).any():
        i = int(np.argmax(d <= 0)) + 1
        raise SpacegenError(f"{src}: line {linenos[i]}, column t: time does not increase "
                            f"({t[i - 1]:g} s, then {t[i]:g} s)")
    nq = model.nq
    q = np.column_stack([data[:, col[c]] for c in model.coordinates]) if nq else np.zeros((len(t), 0))

    def optional(suffix):
        out = np.full((len(t), nq), np.nan)
        for j, c in enumerate(model.coordinates):
            if c + suffix in col:
                out[:, j] = data[:, col[c + suffix]]
        return out

    motion = motion_from_arrays(model, t, q, optional("_d"), optional("_dd"), source=src, smooth=smooth)
    if ignored:
        shown = ", ".join(ignored[:6]) + (f" and {len(ignored) - 6} more" if len(ignored) > 6 else "")
        motion.warnings.append(
            f"{src}: line {table.header_line}: ignored {len(ignored)} column{'s' if len(ignored) > 1 else ''}"
            f" for joints that model {model.name!r} does not have (held by `spacegen lock`, or of another"
            f" model): {shown}")
    return motion


def _check_header(header: list[str], model: Model, src: str, lineno: int) -> list[str]:
    empty = [k + 1 for k, h in enumerate(header) if not h]
    if empty:
        raise SpacegenError(f"{src}: line {lineno}: column {empty[0]} of the header has no name")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise SpacegenError(f"{src}: line {lineno}: duplicate columns {', '.join(dup)}")
    known = {"t"} | set(model.coordinates)
    known |= {c + "_d" for c in model.coordinates} | {c + "_dd" for c in model.coordinates}
    problems = []
    if "t" not in header:
        problems.append(f"{src}: line {lineno}: no time column 't'")
    unknown = [h for h in header if h not in known]
    # <name>, <name>_d, <name>_dd with <name> a column too: a joint the model does not have
    # (held, say); a derivative column without its own q column is a typo
    ignored = [h for h in unknown if _base(h) in header]
    for h in unknown:
        if h not in ignored:
            close = difflib.get_close_matches(h, sorted(known - set(header)), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            problems.append(f"{src}: line {lineno}: unknown column {h!r}{hint}: model {model.name!r} "
                            f"has no joint coordinate of that name")
    missing = [c for c in model.coordinates if c not in header]
    if missing:
        extra = f" (the file has {', '.join(ignored[:6])}{' ...' if len(ignored) > 6 else ''} instead)" \
            if ignored else ""
        problems.append(f"{src}: line {lineno}: missing columns for the joint coordinates "
                        f"{', '.join(missing)} of model {model.name!r}{extra}")
    if problems:
        raise SpacegenError(problems)
    return ignored


def _base(column: str) -> str:
    """The coordinate a column is for: ``q1`` for ``q1``, ``q1_d`` and ``q1_dd``."""
    for suffix in ("_dd", "_d"):
        if column.endswith(suffix):
            return column[: -len(suffix)]
    return column


