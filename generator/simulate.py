"""Simulated flight from prescribed limb motion: ``spacegen simulate``.

The joint coordinates come from a CSV motion file (:func:`read_motion`); the
trunk's pose and twist are integrated by the generated C
(``<name>_simulate`` of ``<name>_integrators.c``: the whole time loop runs in
C), compiled on first use and cached by the hash of the sources.  The output
has one row per step (:data:`COLUMNS`).  See docs/simulate.md.

Limb motion between samples, and any derivatives the file does not give, come
from an interpolating (``smooth=0``, the default) or smoothing quintic spline
of q per coordinate (scipy's ``UnivariateSpline(k=5, s=n*smooth**2)``:
``smooth`` is the standard deviation of the noise on q).  A coordinate with
``<name>_d`` and ``<name>_dd`` columns uses the piecewise quintic that matches
q, qd and qdd at every sample exactly (``BPoly.from_derivatives``); with
``<name>_d`` only, the cubic Hermite spline of q and qd.
"""

from __future__ import annotations

import csv
import difflib
import hashlib
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import __version__
from .errors import SpacegenError
from .integrators import DEFAULT_METHOD, METHODS, SIM_COLUMNS, CIntegrators, step_samples
from .model import Model
from .fileio import atomic_open
from .tables import read_table

MIN_ROWS = 6
"""Samples a motion file needs at least (a quintic spline has 6 coefficients)."""

COLUMNS = (["t"] + [f"M{r}{c}" for r in range(3) for c in range(4)]
           + ["wx", "wy", "wz", "vx", "vy", "vz", "comx", "comy", "comz", "hx", "hy", "hz"])
"""Output columns: t; the top three rows of M01; W01 (trunk frame); the whole-body
centre of mass and the angular momentum about it (both inertial frame)."""

ROT_TOL = 1e-6
"""How far from orthonormal an initial rotation may be (it is then projected)."""


# ---------------------------------------------------------------- motion files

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
    if not (math.isfinite(smooth) and smooth >= 0):
        raise SpacegenError(f"--smooth must be a finite number >= 0, got {smooth!r}")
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
    _check_header(header, model, src, table.header_line)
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

    return motion_from_arrays(model, t, q, optional("_d"), optional("_dd"), source=src, smooth=smooth)


def _check_header(header: list[str], model: Model, src: str, lineno: int) -> None:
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
    for h in header:
        if h not in known:
            close = difflib.get_close_matches(h, sorted(known - set(header)), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            problems.append(f"{src}: line {lineno}: unknown column {h!r}{hint}: model {model.name!r} "
                            f"has no joint coordinate of that name")
    missing = [c for c in model.coordinates if c not in header]
    if missing:
        problems.append(f"{src}: line {lineno}: missing columns for the joint coordinates "
                        f"{', '.join(missing)} of model {model.name!r}")
    if problems:
        raise SpacegenError(problems)


# ---------------------------------------------------------------- the compiled C

#: The generator's files the generated C depends on (the cache key of :func:`c_sources`).
GENERATOR_FILES = ("__init__.py", "algebra.py", "chain.py", "model.py", "program.py", "expand.py",
                   "simplify.py", "pipeline.py", "integrators.py", "emit/__init__.py", "emit/c.py", "emit/printer.py")


def _generator_digest() -> str:
    """A hash of the generator's sources and C templates that the generated C depends on."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256(__version__.encode())
    paths = [root / f for f in GENERATOR_FILES] + sorted((root.parent / "templates" / "c").glob("*.jinja"))
    for path in paths:
        if path.is_file():
            h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def c_sources(model: Model, progress: Callable[[str], None] | None = None) -> dict[str, str]:
    """The generated C of ``model`` with its integrators, cached by the model's hash
    (and the generator's): generated on first use only."""
    from .build import cache_dir, publish_folder

    key = hashlib.sha256(f"{model.name}\0{model.sha256}\0{_generator_digest()}".encode()).hexdigest()[:24]
    folder = cache_dir() / "sources" / f"{model.name}-{key}"
    names = [f"{model.name}.h", f"{model.name}.c", f"{model.name}_integrators.h", f"{model.name}_integrators.c"]
    if all((folder / n).is_file() for n in names):
        return {n: (folder / n).read_text() for n in names}
    if progress:
        progress(f"generating the C of {model.name} (first use; cached in {folder.parent})")
    from .pipeline import generate

    gen = generate(model, casadi=False)
    files = {n: gen.files[n] for n in names}
    publish_folder(files, folder)
    return files


def compiled(model: Model, files: dict | None = None, progress=None):
    """(CModel, CIntegrators) of ``model``: from ``files`` when given (as
    ``pipeline.generate`` returns them), else from :func:`c_sources`."""
    from . import integrators

    files = c_sources(model, progress) if files is None else files
    return integrators.load(model, files)


# ---------------------------------------------------------------- simulation

@dataclass
class Trajectory:
    """The result of :func:`simulate`: ``rows`` (n + 1, 25) in the order of :data:`COLUMNS`."""

    model: Model
    method: str
    dt: float
    rows: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return self.rows[:, 0]

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, COLUMNS.index(name)]

    @property
    def M01(self) -> np.ndarray:
        """(n + 1, 4, 4) trunk poses."""
        n = len(self.rows)
        M = np.zeros((n, 4, 4))
        M[:, :3, :] = self.rows[:, 1:13].reshape(n, 3, 4)
        M[:, 3, 3] = 1.0
        return M

    @property
    def W01(self) -> np.ndarray:
        return self.rows[:, 13:19]

    @property
    def com(self) -> np.ndarray:
        return self.rows[:, 19:22]

    @property
    def h(self) -> np.ndarray:
        return self.rows[:, 22:25]


def parse_pose(text: str | None) -> np.ndarray:
    """``--pose``: 16 comma-separated numbers, row-major; identity when None."""
    if text is None:
        return np.eye(4)
    M = _numbers(text, 16, "--pose").reshape(4, 4)
    return check_pose(M, "--pose")


MAX_RATE = 1e4
"""Largest take-off angular (rad/s) or linear (m/s) speed accepted."""
MAX_POSITION = 1e6
"""Largest take-off position coordinate (m) accepted."""


def same_model(a: Model, b: Model) -> bool:
    """True when a and b describe the same bodies, joints, parameters and gravity (wherever
    each was read from)."""
    return (a.name, a.gravity, a.parameters, a.bodies) == (b.name, b.gravity, b.parameters, b.bodies)


def check_pose(M, what: str = "pose") -> np.ndarray:
    M = np.array(M, dtype=float).reshape(4, 4)
    if not np.isfinite(M).all():
        raise SpacegenError(f"{what}: the values must be finite")
    if np.abs(M[3] - [0, 0, 0, 1]).max() > 1e-9:
        raise SpacegenError(f"{what}: the bottom row must be 0 0 0 1, got {' '.join(f'{x:g}' for x in M[3])}")
    if np.abs(M[:3, 3]).max() > MAX_POSITION:
        raise SpacegenError(f"{what}: the position must be within +-{MAX_POSITION:g} m")
    R = M[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > ROT_TOL or np.linalg.det(R) <= 0:
        raise SpacegenError(f"{what}: the rotation block is not a rotation (|R^T R - 1| = {err:.2g}, "
                            f"det = {np.linalg.det(R):.6g}); tolerance {ROT_TOL:g}")
    U, _, Vt = np.linalg.svd(R)
    M[:3, :3] = U @ Vt
    M[3] = [0, 0, 0, 1]
    return M


def parse_twist(text: str | None) -> np.ndarray:
    """``--twist``: 6 comma-separated numbers (wx wy wz vx vy vz, trunk frame); zero when None."""
    if text is None:
        return np.zeros(6)
    W = _numbers(text, 6, "--twist")
    if np.max(np.abs(W)) > MAX_RATE:
        raise SpacegenError(f"--twist: the values must be within +-{MAX_RATE:g} (rad/s, m/s)")
    return W


def _numbers(text: str, n: int, what: str) -> np.ndarray:
    parts = [s.strip() for s in text.replace(";", ",").split(",") if s.strip()]
    if len(parts) != n:
        raise SpacegenError(f"{what}: expected {n} comma-separated numbers, got {len(parts)}")
    try:
        vals = np.array([float(s) for s in parts])
    except ValueError:
        raise SpacegenError(f"{what}: {text!r} is not a list of numbers") from None
    if not np.isfinite(vals).all():
        raise SpacegenError(f"{what}: the values must be finite")
    return vals


def simulate(model: Model, motion: Motion, *, dt: float | None = None, method: str = DEFAULT_METHOD,
             M01=None, W01=None, p=None, files: dict | None = None, integrators: CIntegrators | None = None,
             progress=None) -> Trajectory:
    """Integrate the trunk over ``motion`` from t[0] to t[-1] (whole steps of ``dt``;
    default: the motion's median sample step)."""
    if method not in METHODS:
        raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(METHODS)})")
    if tuple(motion.coordinates) != tuple(model.coordinates):
        raise SpacegenError(f"{motion.source}: the motion is not for model {model.name!r}")
    dt = motion.median_step if dt is None else float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise SpacegenError(f"--dt must be a positive number of seconds, got {dt!r}")
    nsteps = int(math.floor(motion.duration / dt + 1e-9))
    if nsteps < 1:
        raise SpacegenError(f"--dt {dt:g} s is longer than the motion ({motion.duration:g} s in "
                            f"{motion.source})")
    need = 8.0 * (nsteps + 1) * (9 * max(model.nq, 1) + 2 * (1 + SIM_COLUMNS))
    if need > MAX_BYTES:
        raise SpacegenError(f"--dt {dt:g} s gives {nsteps} steps over {motion.duration:g} s, about"
                            f" {need / 1e9:.3g} GB of samples and results (the limit is"
                            f" {MAX_BYTES / 1e9:g} GB): use a larger --dt")
    M01 = np.eye(4) if M01 is None else check_pose(M01)
    W01 = np.zeros(6) if W01 is None else np.asarray(W01, dtype=float).reshape(6)
    if integrators is None:
        _, integrators = compiled(model, files, progress)
    elif not same_model(integrators.model, model):
        raise SpacegenError(f"the integrators given are those of model '{integrators.model.name}'"
                            f" ({integrators.model.source}), not of '{model.name}' ({model.source})")
    limb = step_samples(motion, nsteps, dt, motion.t[0])
    out, _, _ = integrators.simulate(method, M01, W01, limb, dt, p)
    t = motion.t[0] + dt * np.arange(nsteps + 1)
    bad = ~np.all(np.isfinite(out), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise SpacegenError(f"the simulation diverged: the state is not finite from step {k} (t = {t[k]:g} s)"
                            " on; check the take-off twist, the motion and --dt (nothing was written)")
    R = out[:, :12].reshape(-1, 3, 4)[:, :, :3]
    off = np.max(np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)), axis=(1, 2))
    if np.max(off) > ROT_TOL:
        k = int(np.argmax(off > ROT_TOL))
        turn = float(np.linalg.norm(out[max(k - 1, 0), 12:15])) * dt
        raise SpacegenError(f"{method}: the trunk pose is no longer a rotation from step {k} (t = {t[k]:g} s)"
                            f" on (|R^T R - 1| = {off[k]:.2g}; the trunk turns {turn:.3g} rad per step):"
                            " use a smaller --dt (nothing was written)")
    rows = np.column_stack([t, out])
    assert rows.shape[1] == 1 + SIM_COLUMNS
    return Trajectory(model, method, dt, rows)


MAX_BYTES = 2e9
"""The most memory (bytes) a simulation may take for its samples and results."""

PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")
"""File types that --plot writes (matplotlib's, chosen by the suffix)."""


def check_output(path: str | Path, what: str, formats: tuple[str, ...] | None = None,
                 make_folders: bool = True) -> Path:
    """``path`` if a file can be written there (its folder exists, or can be made when
    ``make_folders``; it is not a folder; its suffix is one of ``formats``), else a
    SpacegenError; writes nothing."""
    path = Path(path)
    if path.is_dir():
        raise SpacegenError(f"{path}: is a folder; give a file name for {what}")
    if formats is not None and path.suffix.lower().lstrip(".") not in formats:
        raise SpacegenError(f"{path}: {what} must end with one of .{', .'.join(formats)}")
    if not make_folders and not path.resolve().parent.is_dir():
        raise SpacegenError(f"{path}: {what}: the folder {path.resolve().parent} does not exist"
                            " (this command does not create folders)")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise SpacegenError(f"{path}: cannot write {what} in {folder}")
    return path


def check_outputs(outputs, inputs, make_folders: bool = True) -> None:
    """Every output ``(option, path or None, what, formats)`` passes :func:`check_output`,
    names no input ``(option, path)`` and no other output; writes nothing."""
    taken = {Path(path).resolve(): f"the input {opt}" for opt, path in inputs}
    for opt, path, what, formats in outputs:
        if path is None:
            continue
        if not str(path).strip():
            raise SpacegenError(f"{opt}: an empty file name")
        check_output(path, f"{what} ({opt})", formats, make_folders)
        key = Path(path).resolve()
        if key in taken:
            raise SpacegenError(f"{path}: {opt} names the same file as {taken[key]}")
        taken[key] = f"the output {opt}"


def write_csv(traj: Trajectory, path: str | Path) -> None:
    """The trajectory as CSV, one row per step, %.17g (see :data:`COLUMNS`)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise SpacegenError(f"{path}: cannot write ({err.strerror or err})") from None
    with atomic_open(path, "the trajectory") as f:
        f.write(",".join(COLUMNS) + "\n")
        for row in traj.rows:
            f.write(",".join("%.17g" % v for v in row) + "\n")


# ---------------------------------------------------------------- angles and plot

def trunk_angles(M01) -> np.ndarray:
    """(n, 3) somersault, tilt and twist (rad) of the trunk: ``R = Ry(somersault)
    Rx(tilt) Rz(twist)`` (the model's axes: x forward, y left, z up), somersault
    and twist unwrapped."""
    R = np.asarray(M01)[..., :3, :3].reshape(-1, 3, 3)
    tilt = np.arcsin(np.clip(-R[:, 1, 2], -1.0, 1.0))
    som = np.unwrap(np.arctan2(R[:, 0, 2], R[:, 2, 2]))
    twist = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 1, 1]))
    return np.column_stack([som, tilt, twist])


def momentum_drift(traj: Trajectory) -> np.ndarray:
    """|h(t) - h(0)| / |h(0)| (or |h(t) - h(0)| when h(0) = 0)."""
    h = traj.h
    scale = np.linalg.norm(h[0])
    return np.linalg.norm(h - h[0], axis=1) / (scale if scale > 0 else 1.0)


def plot(traj: Trajectory, path: str | Path, title: str | None = None) -> None:
    """Somersault, tilt and twist (degrees), and the momentum drift, against time."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SpacegenError("--plot needs matplotlib (pip install 'spacegen[plot]')") from None
    ang = np.degrees(trunk_angles(traj.M01))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    for k, name in enumerate(("somersault", "tilt", "twist")):
        a1.plot(traj.t, ang[:, k], label=name)
    a1.set_ylabel("angle (deg)")
    a1.legend()
    a1.grid(True, alpha=0.3)
    a1.set_title(title or f"{traj.model.name}: {traj.method}, dt = {traj.dt:g} s")
    drift = momentum_drift(traj)
    if (drift[1:] > 0).any():
        a2.semilogy(traj.t[1:], np.maximum(drift[1:], 1e-17))
    else:
        a2.plot(traj.t, drift)
    a2.set_ylabel("|h - h(0)| / |h(0)|")
    a2.set_xlabel("t (s)")
    a2.grid(True, alpha=0.3)
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)
    except (OSError, ValueError) as err:
        raise SpacegenError(f"{path}: cannot write the plot ({err})") from None
    finally:
        plt.close(fig)
