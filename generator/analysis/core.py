"""Kinematic analysis of measured motion with the 4x4 matrices (Legnani and Casolo).

From a uniformly sampled sequence of poses ``M_0i(t)`` (or of marker positions,
fitted to poses) this module computes the velocity and acceleration matrices
``W = M' M^-1`` and ``H = M'' M^-1`` by central differences, the instantaneous
screw axis (ISA) of the relative motion of two bodies from ``L = W/|w|``, the
joint-model tests of the seed paper (revolute: ``eps = max |L - L*|`` and the
mean pitch ``p*``; spherical: the point nearest all ISAs) and the acceleration
centre ``P* = -G^-1 a``.  See ../shared/MATH.md and ../docs/analysis.md.

Units: seconds, metres, radians.  Arrays of poses and matrices have shape
(N, 4, 4), sample index first.  ``W_AB(k)`` is the motion of body B relative to
body A expressed in frame k; ``M_AB = M_0A^-1 M_0B``.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from generator.algebra import twist_vector, velocity_to_frame
from generator.errors import SpacegenError
from generator.fileio import atomic_open
from generator.tables import Table, read_table
from generator.tables import blank_or_comment as _blank_or_comment

__all__ = [
    "WORLD", "MIN_SAMPLES", "MIN_SPREAD", "ENTRY_NAMES", "Thresholds", "Table", "PoseSequence",
    "MarkerFit", "Motion", "ISA", "ISASeries", "FixedAxisTest", "SphericalTest",
    "AccelerationCentre", "Analysis",
    "read_table", "load_poses", "poses_from_table", "markers_from_table",
    "load_marker_reference", "fit_pose", "fit_marker_poses", "write_poses_csv",
    "project_rotation", "auto_window", "smooth_poses", "pose_derivatives", "velocity_acceleration",
    "relative_poses", "relative_motion", "isa", "isa_series", "used_samples", "fixed_axis_test",
    "spherical_test", "acceleration_centre", "acceleration_centres", "analyze_motion", "analyze_file",
    "write_series_csv", "plot_analysis",
]

WORLD = ("world", "0")
"""Names that stand for the inertial frame 0 wherever a body name is expected."""

MIN_SAMPLES = 5
MIN_SPREAD = 1e-9
"""Least spread of ISA directions that locates a spherical centre, whatever min_spread
says: a fixed axis leaves a spread of about 1e-16 from rounding."""
ENTRY_NAMES = tuple(f"M{r}{c}" for r in range(3) for c in range(4))
_POSE_COL = re.compile(r"^(?P<body>.+)_M(?P<r>[0-2])(?P<c>[0-3])$")
_MARKER_COL = re.compile(r"^(?P<stem>.+)_(?P<axis>[xyz])$")


@dataclass(frozen=True)
class Thresholds:
    """Thresholds of the ISA classification and of the joint-model verdicts.

    omega_min (rad/s): the ISA is a rotation axis when ``|w| >= omega_min``.
    v_min (m/s): otherwise pure translation when ``|v| >= v_min``, else undefined.
    omega_frac (-): the joint tests use the rotation samples with
        ``|w| >= omega_frac * max|w|`` (the ISA's noise grows as 1/|w|).
    length_scale (m): the unit of B in epsilon, ``|(dU, dB/length_scale)|``;
        1 gives the plain 6-vector norm in SI units.
    eps_max (-): revolute when ``eps <= eps_max`` ...
    pitch_max (m/rad): ... and ``|p*| <= pitch_max``; also the RMS pitch bound
        of the spherical test.
    sphere_tol (m): spherical when the RMS distance of the ISAs from the fitted
        centre is at most this ...
    min_spread (-): ... and the ISA directions vary enough to fix a point: the
        smallest eigenvalue of the weighted mean of ``1 - U U^T`` is at least this
        (and at least :data:`MIN_SPREAD`).
    cond_max (-): the acceleration centre is a point when ``cond(G) <= cond_max``.
    """

    omega_min: float = 0.1
    v_min: float = 0.01
    omega_frac: float = 0.5
    length_scale: float = 0.1
    eps_max: float = 0.25
    pitch_max: float = 0.005
    sphere_tol: float = 0.01
    min_spread: float = 0.01
    cond_max: float = 100.0

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float, np.integer, np.floating))
                                               and math.isfinite(value) and value >= 0):
                raise SpacegenError(f"threshold {name} must be a finite number >= 0, got {value!r}")
        if self.length_scale <= 0:
            raise SpacegenError(f"length_scale must be > 0, got {self.length_scale!r}")
        if self.min_spread < MIN_SPREAD:
            raise SpacegenError(f"min_spread must be at least {MIN_SPREAD:g} (a fixed axis has a spread"
                                f" of about 1e-16 from rounding alone), got {self.min_spread!r}")
        if self.omega_frac > 1:
            raise SpacegenError(f"omega_frac must be at most 1, got {self.omega_frac!r}")


# ---------------------------------------------------------------------------
# Input


MAX_TIME = 1e9
"""Largest sample time (s) accepted, about 30 years."""
MIN_STEP = 1e-9
"""Smallest sampling step (s) accepted."""
MAX_POLYORDER = 10
"""Largest Savitzky-Golay polynomial order accepted."""
MAX_COORD = 1e6
"""Largest position coordinate (m) of a pose or marker: beyond it, differences of
positions lose all the digits the analysis needs."""


def _distinct(a: float, b: float) -> tuple[str, str]:
    """a and b with the fewest significant digits (at least 6, %g's default) that tell them apart."""
    for digits in range(6, 18):
        sa, sb = f"{a:.{digits}g}", f"{b:.{digits}g}"
        if sa != sb:
            return sa, sb
    return sa, sb


def _check_time(table: Table, time_tol: float) -> tuple[np.ndarray, float]:
    src = table.source
    if isinstance(time_tol, bool) or not (isinstance(time_tol, (int, float, np.integer, np.floating))
                                          and math.isfinite(time_tol) and time_tol >= 0):
        raise SpacegenError(f"time_tol: a finite number >= 0, got {time_tol!r}")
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


FIT_WARN_M = 0.005
"""A body's marker fit is large when its largest residual exceeds this (m) ..."""
FIT_WARN_FRAC = 0.05
"""... and this fraction of the marker set's radius (above 3 mm of marker noise would give)."""


@dataclass(frozen=True)
class MarkerFit:
    """How well one body's markers fit a rigid body (:func:`fit_marker_poses`).

    residual: (N,) m, the RMS distance of the measured markers from the fitted
    ones at each sample.  radius: m, the RMS distance of the body-frame markers
    from their centroid.  markers: their number.  The fit is ``large`` when the
    largest residual exceeds ``limit = max(FIT_WARN_M, FIT_WARN_FRAC * radius)``.
    """

    residual: np.ndarray
    radius: float
    markers: int

    @property
    def rms(self) -> float:
        """RMS residual (m) over all samples."""
        return float(np.sqrt(np.mean(self.residual ** 2)))

    @property
    def worst(self) -> int:
        """Index of the sample with the largest residual."""
        return int(np.argmax(self.residual))

    @property
    def limit(self) -> float:
        return max(FIT_WARN_M, FIT_WARN_FRAC * self.radius)

    @property
    def large(self) -> bool:
        return bool(self.residual[self.worst] > self.limit)


@dataclass(frozen=True)
class PoseSequence:
    """Uniformly sampled poses of named bodies.

    t: (N,) s, increasing and uniform (the loaders check the uniformity).
    poses[name]: (N, 4, 4) ``M_0i``, rotations orthonormal, metres.
    marker_fits[name]: the :class:`MarkerFit` of a body fitted to markers.
    """

    t: np.ndarray
    poses: dict[str, np.ndarray]
    source: str = "<memory>"
    marker_fits: dict[str, MarkerFit] = field(default_factory=dict)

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
    t, _ = _check_time(table, time_tol)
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
    return PoseSequence(t, poses, src)


def load_marker_reference(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Marker positions in the body frames: CSV with header ``body,marker,x,y,z`` (m).

    Returns ``{body: {marker: (3,) position}}``, markers in file order.
    """
    src = str(path)
    p = Path(path)
    if not p.exists():
        raise SpacegenError(f"{src}: no such file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise SpacegenError(f"{src}: cannot read ({err})") from None
    ref: dict[str, dict[str, np.ndarray]] = {}
    header = None
    for lineno, fields in enumerate(csv.reader(text.splitlines()), start=1):
        if _blank_or_comment(fields):
            continue
        fields = [f.strip() for f in fields]
        if header is None:
            header = fields
            if header != ["body", "marker", "x", "y", "z"]:
                raise SpacegenError(f"{src}: line {lineno}: the header must be body,marker,x,y,z")
            continue
        if len(fields) != 5:
            raise SpacegenError(f"{src}: line {lineno}: {len(fields)} fields, expected 5")
        body, marker = fields[0], fields[1]
        try:
            xyz = np.array([float(f) for f in fields[2:]])
        except ValueError:
            raise SpacegenError(f"{src}: line {lineno}: marker coordinates must be "
                                "numbers") from None
        if not np.all(np.isfinite(xyz)):
            raise SpacegenError(f"{src}: line {lineno}: marker coordinates must be finite")
        if marker in ref.setdefault(body, {}):
            raise SpacegenError(f"{src}: line {lineno}: marker {body}/{marker} given twice")
        ref[body][marker] = xyz
    if not ref:
        raise SpacegenError(f"{src}: no markers")
    for body, markers in ref.items():
        pts = np.stack(list(markers.values()))
        if len(pts) < 3 or _collinear((pts - pts.mean(axis=0))[None], np.ones((1, len(pts))), COLLINEAR_TOL)[0]:
            raise SpacegenError(f"{src}: body {body}: markers {', '.join(markers)} are "
                                + ("collinear" if len(pts) >= 3 else "fewer than 3")
                                + "; at least 3 non-collinear markers are needed")
    return ref


COLLINEAR_TOL = 0.02
"""Second over first singular value of a centred marker set below which it counts as a line."""


def _collinear(centred: np.ndarray, weights: np.ndarray, tol: float) -> np.ndarray:
    """(N,) True where the weighted centred points (N, K, 3) lie (nearly) on a line."""
    C = np.einsum("nk,nki,nkj->nij", weights, centred, centred)
    ev = np.linalg.eigvalsh(C)
    s1, s2 = np.sqrt(np.maximum(ev[:, 2], 0)), np.sqrt(np.maximum(ev[:, 1], 0))
    return ~(s2 > tol * s1)


def fit_marker_poses(ref: np.ndarray, measured: np.ndarray,
                     collinear_tol: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid fit (Kabsch, SVD) of body-frame markers to measured ones.

    ref: (K, 3) marker positions in the body frame; measured: (N, K, 3) in frame 0,
    NaN where a marker is missing.  Returns poses (N, 4, 4) with
    ``measured ~ R ref + t`` and the RMS residual (N,) in metres; NaN rows where
    fewer than 3 markers are present or the present ones are collinear
    (second singular value of the centred set below ``collinear_tol`` times the first).
    """
    ref = np.asarray(ref, float)
    X = np.asarray(measured, float)
    valid = np.all(np.isfinite(X), axis=2)
    w = valid.astype(float)
    n = w.sum(axis=1)
    ok = n >= 3
    nz = np.where(ok, n, 1.0)
    Xz = np.where(valid[..., None], X, 0.0)
    cr = np.einsum("nk,ki->ni", w, ref) / nz[:, None]
    cx = np.einsum("nk,nki->ni", w, Xz) / nz[:, None]
    rc = ref[None] - cr[:, None]
    xc = np.where(valid[..., None], Xz - cx[:, None], 0.0)
    ok &= ~_collinear(rc, w, collinear_tol)
    C = np.einsum("nk,nki,nkj->nij", w, rc, xc)
    U, _, Vt = np.linalg.svd(C)
    d = np.sign(np.linalg.det(np.einsum("nji,nkj->nik", Vt, U)))
    D = np.zeros((len(X), 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = np.where(d == 0, 1.0, d)
    R = np.einsum("nji,njk,nlk->nil", Vt, D, U)
    t = cx - np.einsum("nij,nj->ni", R, cr)
    M = np.zeros((len(X), 4, 4))
    M[:, :3, :3] = R
    M[:, :3, 3] = t
    M[:, 3, 3] = 1.0
    resid = np.einsum("nij,kj->nki", R, ref) + t[:, None] - Xz
    rms = np.sqrt(np.einsum("nk,nki,nki->n", w, resid, resid) / nz)
    M[~ok] = np.nan
    rms[~ok] = np.nan
    return M, rms


def fit_pose(ref: np.ndarray, measured: np.ndarray, collinear_tol: float = 0.02) -> np.ndarray:
    """(4, 4) pose of one sample from (K, 3) body-frame and (K, 3) measured markers.

    Raises SpacegenError for fewer than 3 markers or collinear ones.
    """
    ref = np.asarray(ref, float)
    measured = np.asarray(measured, float)
    if ref.ndim != 2 or ref.shape[1] != 3 or measured.shape != ref.shape:
        raise SpacegenError(f"markers: need two (K, 3) arrays of the same shape, got "
                            f"{ref.shape} and {measured.shape}")
    M, _ = fit_marker_poses(ref, measured[None], collinear_tol)
    if not np.all(np.isfinite(M)):
        raise SpacegenError("markers: need at least 3 non-collinear markers")
    return M[0]


def markers_from_table(table: Table, reference: dict[str, dict[str, np.ndarray]] | None = None,
                       time_tol: float = 0.01, collinear_tol: float = 0.02) -> PoseSequence:
    """Poses fitted to marker trajectories ``<body>_<marker>_x/_y/_z`` (frame 0, m).

    With ``reference`` (see :func:`load_marker_reference`) the bodies and markers
    are those it lists.  Without it, the body name is the text before the first
    underscore, and each body frame is defined at the first sample where all its
    markers are present: origin at their centroid, axes parallel to frame 0.
    Missing (empty/NaN) marker values are allowed while 3 non-collinear markers
    of the body remain.  The fit residuals are in ``marker_fits``.
    """
    src = table.source
    t, _ = _check_time(table, time_tol)
    cols = table.columns
    if reference is None:
        found: dict[str, list[str]] = {}
        for name in cols:
            m = _MARKER_COL.match(name)
            if m and "_" in m["stem"]:
                body, marker = m["stem"].split("_", 1)
                if marker not in found.setdefault(body, []):
                    found[body].append(marker)
        if not found:
            raise SpacegenError(f"{src}: no pose columns (<body>_M00 ...) and no marker "
                                "columns (<body>_<marker>_x/_y/_z)")
        layout = {b: ms for b, ms in found.items()}
    else:
        layout = {b: list(ms) for b, ms in reference.items()}
    poses, fits = {}, {}
    for body, markers in layout.items():
        missing = [f"{body}_{m}_{a}" for m in markers for a in "xyz"
                   if f"{body}_{m}_{a}" not in cols]
        if missing:
            raise SpacegenError(f"{src}: body {body}: missing marker columns {', '.join(missing)}")
        X = np.stack([np.stack([cols[f"{body}_{m}_{a}"] for a in "xyz"], axis=1)
                      for m in markers], axis=1)
        if len(markers) < 3:
            raise SpacegenError(f"{src}: body {body}: {len(markers)} markers, "
                                "at least 3 non-collinear are needed")
        with np.errstate(invalid="ignore"):
            big = np.flatnonzero(np.any(np.abs(X) > MAX_COORD, axis=(1, 2)))
        if big.size:
            raise SpacegenError(f"{src}: {table.where(int(big[0]))}: body {body}: a marker coordinate is"
                                f" beyond +-{MAX_COORD:g} (m)")
        if reference is None:
            full = np.flatnonzero(np.all(np.isfinite(X), axis=(1, 2)))
            if not full.size:
                raise SpacegenError(f"{src}: body {body}: no sample has all its markers, "
                                    "so its body frame cannot be defined (give a marker reference)")
            ref = X[full[0]] - X[full[0]].mean(axis=0)
        else:
            ref = np.stack([reference[body][m] for m in markers])
        ones = np.ones((1, len(markers)))
        if _collinear((ref - ref.mean(axis=0))[None], ones, collinear_tol)[0]:
            raise SpacegenError(f"{src}: body {body}: markers {', '.join(markers)} are collinear; "
                                "at least 3 non-collinear markers are needed")
        M, rms = fit_marker_poses(ref, X, collinear_tol)
        bad = np.flatnonzero(~np.all(np.isfinite(M), axis=(1, 2)))
        if bad.size:
            i = int(bad[0])
            present = int(np.all(np.isfinite(X[i]), axis=1).sum())
            raise SpacegenError(f"{src}: {table.where(i)}: body {body}: {present} markers present, "
                                "not 3 non-collinear ones")
        poses[body] = M
        radius = float(np.sqrt(np.mean(np.sum((ref - ref.mean(axis=0)) ** 2, axis=1))))
        fits[body] = MarkerFit(rms, radius, len(markers))
    return PoseSequence(t, poses, src, fits)


def load_poses(path: str | Path, marker_ref: str | Path | None = None,
               time_tol: float = 0.01) -> PoseSequence:
    """Load a pose file (CSV or NPZ); a file with marker columns instead is fitted.

    ``time_tol``: allowed deviation of each time step from the median step, as a
    fraction of it.
    """
    table = read_table(path)
    if marker_ref is None and any(_POSE_COL.match(n) for n in table.columns):
        return poses_from_table(table, time_tol)
    reference = load_marker_reference(marker_ref) if marker_ref is not None else None
    return markers_from_table(table, reference, time_tol)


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


# ---------------------------------------------------------------------------
# W and H


def project_rotation(R: np.ndarray) -> np.ndarray:
    """Nearest rotation (SVD ``U diag(1,1,det) V^T``) of each 3x3 in R (..., 3, 3)."""
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= np.where(d == 0, 1.0, d)[..., None]
    return U @ Vt


AUTO_WINDOW_S = 0.25


def auto_window(dt: float, n: int, polyorder: int = 3, seconds: float = AUTO_WINDOW_S) -> int:
    """The odd number of samples nearest ``seconds / dt`` (a tie, ``seconds / dt`` even to
    within 1e-6, goes to the longer window), at least ``polyorder + 2`` samples (odd) and
    at most n (odd); a SpacegenError when even that least window is longer than the n samples."""
    x = round(seconds / dt, 6)
    w = 2 * math.floor(x / 2) + 1
    low = polyorder + 2
    low += low % 2 == 0
    w = max(w, low)
    if w > n:
        if low > n:
            raise SpacegenError(f"--window auto: {n} samples, fewer than the shortest window for"
                                f" polynomial order {polyorder} ({low} samples)")
        w = n if n % 2 else n - 1
    return w


def _check_window(n: int, window: int, polyorder: int, derivative: bool) -> None:
    if window < 1 or window % 2 == 0:
        raise SpacegenError(f"smoothing window must be an odd number of samples, got {window}")
    if polyorder < (2 if derivative else 0) or polyorder >= window:
        raise SpacegenError(f"smoothing polynomial order {polyorder} must be "
                            f"{'at least 2 and ' if derivative else ''}below the window {window}")
    if window > n:
        raise SpacegenError(f"smoothing window {window} is longer than the {n} samples")


def smooth_poses(M: np.ndarray, window: int, polyorder: int = 3) -> np.ndarray:
    """Savitzky-Golay smoothing of the 12 pose entries of M (N, 4, 4) over ``window``
    samples, rotations re-projected to the nearest rotation."""
    from scipy.signal import savgol_filter

    _check_window(len(M), window, polyorder, False)
    out = M.copy()
    out[:, :3, :] = savgol_filter(M[:, :3, :], window, polyorder, axis=0, mode="interp")
    out[:, :3, :3] = project_rotation(out[:, :3, :3])
    return out


def _differences(X: np.ndarray, dt: float, ends: str) -> tuple[np.ndarray, np.ndarray]:
    d1 = np.empty_like(X)
    d2 = np.empty_like(X)
    d1[1:-1] = (X[2:] - X[:-2]) / (2 * dt)
    d2[1:-1] = (X[2:] - 2 * X[1:-1] + X[:-2]) / dt**2
    if ends == "one-sided":
        d1[0] = (-3 * X[0] + 4 * X[1] - X[2]) / (2 * dt)
        d1[-1] = (3 * X[-1] - 4 * X[-2] + X[-3]) / (2 * dt)
        d2[0] = (2 * X[0] - 5 * X[1] + 4 * X[2] - X[3]) / dt**2
        d2[-1] = (2 * X[-1] - 5 * X[-2] + 4 * X[-3] - X[-4]) / dt**2
    else:
        d1[[0, -1]] = np.nan
        d2[[0, -1]] = np.nan
    return d1, d2


def pose_derivatives(M: np.ndarray, dt: float, *, window: int = 0, polyorder: int = 3,
                     derivative: str = "auto", ends: str = "one-sided"):
    """``(M, M', M'')``, each (N, 4, 4), of poses M (N, 4, 4) sampled every dt seconds.

    window: 0 for no smoothing, else the odd Savitzky-Golay window (samples) of
    :func:`smooth_poses`; the returned M is the smoothed one.
    derivative: ``"central"``: the paper's differences of the (smoothed) poses,
    ``(M+ - M-)/2dt`` and ``(M+ - 2M + M-)/dt^2``; ``"savgol"``: the derivatives
    of the Savitzky-Golay polynomials (needs a window); ``"auto"``: savgol with
    a window, else central.  (A Savitzky-Golay smoother passes much of the
    high-frequency noise, which the second difference then multiplies by up
    to ``4/dt^2``: central differences of smoothed poses give a far noisier H.)
    ends: ``"one-sided"``: second-order one-sided differences at the first and
    last sample (central) or the polynomial of the end window (savgol);
    ``"nan"``: NaN at the samples without a centred stencil (1 at each end for
    central, window//2 for savgol).
    """
    if ends not in ("one-sided", "nan"):
        raise SpacegenError(f"ends must be 'one-sided' or 'nan', got {ends!r}")
    if derivative not in ("auto", "central", "savgol"):
        raise SpacegenError(f"derivative must be 'auto', 'central' or 'savgol', got {derivative!r}")
    if derivative == "auto":
        derivative = "savgol" if window else "central"
    if not dt > 0:
        raise SpacegenError(f"the time step must be positive, got {dt!r}")
    M = np.asarray(M, float)
    if len(M) < MIN_SAMPLES:
        raise SpacegenError(f"{len(M)} samples, at least {MIN_SAMPLES} are needed")
    if derivative == "savgol":
        from scipy.signal import savgol_filter

        if not window:
            raise SpacegenError("savgol derivatives need a smoothing window")
        _check_window(len(M), window, polyorder, True)
        Ms = smooth_poses(M, window, polyorder)
        dM = np.zeros_like(M)
        ddM = np.zeros_like(M)
        for k, out in ((1, dM), (2, ddM)):
            out[:, :3, :] = savgol_filter(M[:, :3, :], window, polyorder, deriv=k, delta=dt,
                                          axis=0, mode="interp")
        if ends == "nan":
            h = window // 2
            dM[:h] = dM[-h:] = np.nan
            ddM[:h] = ddM[-h:] = np.nan
        return Ms, dM, ddM
    Ms = smooth_poses(M, window, polyorder) if window else M
    dM, ddM = _differences(Ms, dt, ends)
    return Ms, dM, ddM


def _inv_poses(M: np.ndarray) -> np.ndarray:
    """(N, 4, 4) inverses of the poses M (N, 4, 4): ``[[R^T, -R^T p], [0, 1]]``."""
    M = np.asarray(M, float)
    out = np.zeros_like(M)
    Rt = np.swapaxes(M[:, :3, :3], 1, 2)
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, M[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out


def velocity_acceleration(M: np.ndarray, dM: np.ndarray, ddM: np.ndarray):
    """``W = M' M^-1`` and ``H = M'' M^-1``, each (N, 4, 4), in the frame M is written in.

    The rotation block of W is replaced by its skew-symmetric part (the
    differences leave an O(dt^2) symmetric part); H is left as computed.
    """
    Minv = _inv_poses(M)
    W = dM @ Minv
    H = ddM @ Minv
    S = W[:, :3, :3]
    W[:, :3, :3] = 0.5 * (S - np.swapaxes(S, 1, 2))
    W[:, 3, :] = np.where(np.isnan(W[:, 3, :]), np.nan, 0.0)
    H[:, 3, :] = np.where(np.isnan(H[:, 3, :]), np.nan, 0.0)
    return W, H


def relative_poses(seq: PoseSequence, a: str, b: str) -> np.ndarray:
    """(N, 4, 4) ``M_AB = M_0A^-1 M_0B``: the pose of B in A's frame."""
    return _inv_poses(seq.pose(a)) @ seq.pose(b)


@dataclass(frozen=True)
class Motion:
    """Relative motion of body b with respect to body a.

    t: (N,) s.  M: (N, 4, 4) ``M_ab`` (smoothed when asked).  W, H: (N, 4, 4)
    ``W_ab(frame)``, ``H_ab(frame)``.  M_frame_a: (N, 4, 4) the pose of a in the
    frame of expression (identity when frame is a).  centred: (N,) bool, False
    at the end samples whose estimates come from one-sided stencils (the first
    and last sample, or half a smoothing window); the joint tests leave them out.
    """

    t: np.ndarray
    dt: float
    a: str
    b: str
    frame: str
    M: np.ndarray
    W: np.ndarray
    H: np.ndarray
    M_frame_a: np.ndarray
    centred: np.ndarray


def relative_motion(seq: PoseSequence, a: str, b: str, frame: str | None = None, *,
                    window: int = 0, polyorder: int = 3, derivative: str = "auto",
                    ends: str = "one-sided") -> Motion:
    """W and H of body b relative to body a, expressed in ``frame`` (default a).

    ``frame`` is a body name or ``world``; ``X(k) = M_ka X(a) M_ka^-1``.  Use a = ``world``
    for the absolute motion of b.  Smoothing and ends as in :func:`pose_derivatives`;
    the smoothing is applied to ``M_ab`` (and to ``M_ka``).
    """
    frame = a if frame is None else frame
    try:
        M, dM, ddM = pose_derivatives(relative_poses(seq, a, b), seq.dt, window=window,
                                      polyorder=polyorder, derivative=derivative, ends=ends)
    except SpacegenError as err:
        if err.problems[0].startswith(seq.source):
            raise
        raise SpacegenError(f"{seq.source}: {err}") from None
    W, H = velocity_acceleration(M, dM, ddM)
    if frame == a or (frame in WORLD and a in WORLD):
        Mka = np.broadcast_to(np.eye(4), M.shape).copy()
    else:
        Mka = relative_poses(seq, frame, a)
        if window:
            Mka = smooth_poses(Mka, window, polyorder)
        W = np.stack([velocity_to_frame(m, x) for m, x in zip(Mka, W)])
        H = np.stack([velocity_to_frame(m, x) for m, x in zip(Mka, H)])
    centred = np.ones(len(M), bool)
    h = max(1, window // 2)
    centred[:h] = centred[-h:] = False
    return Motion(seq.t, seq.dt, a, b, frame, M, W, H, Mka, centred)


# ---------------------------------------------------------------------------
# ISA


@dataclass(frozen=True)
class ISA:
    """Instantaneous screw axis of one twist matrix W, in W's frame.

    kind: ``"rotation"`` (``|w| >= omega_min``), ``"translation"`` (else
    ``|v| >= v_min``) or ``"undefined"``.
    direction: (3,) unit U, ``w/|w|`` or ``v/|v|``; NaN when undefined.
    point: (3,) the point of the axis nearest the origin ``P = skew3(U) B`` (m);
    NaN unless rotation.  pitch: ``U^T B`` (m/rad), inf for translation, NaN
    when undefined.  angular_speed ``|w|`` (rad/s), speed ``|v|`` (m/s, the
    point at the origin).  L: (4, 4) ``W/|w|`` or ``W/|v|``, NaN when undefined.
    """

    kind: str
    direction: np.ndarray
    point: np.ndarray
    pitch: float
    angular_speed: float
    speed: float
    L: np.ndarray


def isa(W: np.ndarray, omega_min: float = Thresholds.omega_min,
        v_min: float = Thresholds.v_min) -> ISA:
    """The ISA of a twist matrix W (4, 4) (rad/s, m/s); see :class:`ISA`.  One sample of
    :func:`isa_series`."""
    s = isa_series(np.zeros(1), _one_4x4(W, "W"), omega_min, v_min)
    return ISA(str(s.kind[0]), s.direction[0], s.point[0], float(s.pitch[0]), float(s.angular_speed[0]),
               float(s.speed[0]), s.L[0])


@dataclass(frozen=True)
class ISASeries:
    """ISAs of a sequence: the fields of :class:`ISA` stacked, sample index first."""

    t: np.ndarray
    kind: np.ndarray
    direction: np.ndarray
    point: np.ndarray
    pitch: np.ndarray
    angular_speed: np.ndarray
    speed: np.ndarray
    L: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        """(N,) bool: samples whose ISA is a rotation axis."""
        return self.kind == "rotation"

    def counts(self) -> dict[str, int]:
        return {k: int(np.sum(self.kind == k)) for k in ("rotation", "translation", "undefined")}


def _one_4x4(X, what: str) -> np.ndarray:
    """X, a 4x4 matrix (or its 16 row-major values), as (1, 4, 4)."""
    a = np.asarray(X, float)
    if a.size != 16 or a.shape not in ((4, 4), (16,), (1, 4, 4), (1, 16)):
        raise SpacegenError(f"{what}: expected a 4x4 matrix, got shape {a.shape}")
    return a.reshape(1, 4, 4)


def _stack_4x4(X, what: str) -> np.ndarray:
    """X as an (N, 4, 4) float array: (N, 4, 4) as given, or one (4, 4) matrix as N = 1."""
    a = np.asarray(X, float)
    if a.shape in ((4, 4), (16,)):
        a = a.reshape(1, 4, 4)
    elif a.ndim == 2 and a.shape[1] == 16:
        a = a.reshape(-1, 4, 4)
    if a.ndim != 3 or a.shape[1:] != (4, 4):
        raise SpacegenError(f"{what}: expected (N, 4, 4) matrices (or N rows of 16), got shape {a.shape}")
    return a


def plane_normal_vector(normal) -> np.ndarray:
    """``normal`` as a unit 3-vector; a SpacegenError unless it is 3 finite numbers, not all 0."""
    nv = np.asarray(normal, float)
    if nv.shape != (3,) or not np.isfinite(nv).all() or not np.any(nv):
        raise SpacegenError(f"plane normal: expected a finite non-zero 3-vector, got {normal!r}")
    return nv / np.linalg.norm(nv)


def isa_series(t: np.ndarray, W: np.ndarray, omega_min: float = Thresholds.omega_min,
               v_min: float = Thresholds.v_min) -> ISASeries:
    """ISAs of W (N, 4, 4) at times t (N,), computed on the whole arrays at once; see
    :class:`ISA` for each sample's fields."""
    W = _stack_4x4(W, "W")
    n = len(W)
    if np.size(t) != n:
        raise SpacegenError(f"t: expected {n} times, one per W, got shape {np.shape(t)}")
    t = np.asarray(t, float).reshape(n)
    finite = np.all(np.isfinite(W.reshape(n, 16)), axis=1)
    Wf = np.where(finite[:, None, None], W, 0.0)
    w = np.stack([Wf[:, 2, 1], Wf[:, 0, 2], Wf[:, 1, 0]], axis=1)
    v = Wf[:, :3, 3]
    wn, vn = np.linalg.norm(w, axis=1), np.linalg.norm(v, axis=1)
    rot = finite & (wn >= omega_min) & (wn > 0)
    tra = finite & ~rot & (vn >= v_min) & (vn > 0)
    direction = np.full((n, 3), np.nan)
    point = np.full((n, 3), np.nan)
    pitch = np.full(n, np.nan)
    L = np.full((n, 4, 4), np.nan)
    U = w[rot] / wn[rot, None]
    B = v[rot] / wn[rot, None]
    direction[rot], point[rot], pitch[rot] = U, np.cross(U, B), np.sum(U * B, axis=1)
    L[rot] = Wf[rot] / wn[rot, None, None]
    direction[tra], pitch[tra] = v[tra] / vn[tra, None], math.inf
    L[tra] = Wf[tra] / vn[tra, None, None]
    kind = np.where(rot, "rotation", np.where(tra, "translation", "undefined"))
    return ISASeries(np.asarray(t, float), kind, direction, point, pitch,
                     np.where(finite, wn, np.nan), np.where(finite, vn, np.nan), L)


# ---------------------------------------------------------------------------
# Joint-model tests


def used_samples(s: ISASeries, omega_frac: float = Thresholds.omega_frac,
                 allowed: np.ndarray | None = None) -> np.ndarray:
    """Indices of the samples the joint tests use: rotation ISAs, within the
    (N,) bool mask ``allowed`` when given, with ``|w| >= omega_frac * max|w|``
    (max over those samples)."""
    rot = np.flatnonzero(s.rotation if allowed is None else s.rotation & allowed)
    if not rot.size:
        return rot
    om = s.angular_speed[rot]
    return rot[om >= omega_frac * om.max()]


def _line_distances(x: np.ndarray, U: np.ndarray, P: np.ndarray) -> np.ndarray:
    r = x - P
    return np.linalg.norm(r - U * np.sum(r * U, axis=1, keepdims=True), axis=1)


def _projectors(U: np.ndarray) -> np.ndarray:
    return np.eye(3) - np.einsum("ni,nj->nij", U, U)


@dataclass(frozen=True)
class FixedAxisTest:
    """The revolute-pair test over the used samples (see :func:`used_samples`).

    Each L is taken as the 6-vector ``(U, B)`` with B about ``origin`` (the
    velocity of the point at ``origin`` over ``|w|``: ``B + U x origin``),
    sign-aligned with the fitted direction (L and -L are the same line; without
    this a joint swinging back and forth would average to zero).
    epsilon: ``max_t |(U - U*, (B - B*)/length_scale)|``.  deviation: (N,) that
    norm per sample, NaN at unused samples.  mean_screw: (6,) L* = ``(u*, b*)``
    about ``origin``.  mean_pitch: ``p* = u*.b*/|u*|^2`` (m/rad; independent of
    ``origin``).  mean_direction, mean_point: the axis of L* (point nearest the
    frame origin).  direction, point: the least-squares fixed axis with weights
    ``|w|^2``: direction = principal eigenvector of ``sum w U U^T``, point = on
    the plane through the frame origin normal to it, minimising the weighted
    squared distances to the ISAs.  rms_angle (rad) of the ISA directions from
    it; rms_distance (m) of the ISAs from that point.
    revolute: ``n_used >= 3``, ``epsilon <= eps_max`` and ``|p*| <= pitch_max``.
    """

    epsilon: float
    mean_pitch: float
    mean_screw: np.ndarray
    deviation: np.ndarray
    mean_direction: np.ndarray
    mean_point: np.ndarray
    direction: np.ndarray
    point: np.ndarray
    rms_angle: float
    rms_distance: float
    n_used: int
    origin: np.ndarray
    length_scale: float
    eps_max: float
    pitch_max: float
    revolute: bool
    reason: str


def fixed_axis_test(s: ISASeries, eps_max: float = Thresholds.eps_max,
                    pitch_max: float = Thresholds.pitch_max, origin: Sequence[float] | None = None,
                    length_scale: float = Thresholds.length_scale,
                    omega_frac: float = Thresholds.omega_frac,
                    allowed: np.ndarray | None = None) -> FixedAxisTest:
    """Revolute test of :class:`FixedAxisTest` for the ISAs s (all in one frame).

    origin: (3,) m, the point about which L is taken for epsilon; None: the
    fitted axis point, so that epsilon does not depend on where the frame's
    origin lies off the axis.
    """
    idx = used_samples(s, omega_frac, allowed)
    N = len(s.t)
    nan3 = np.full(3, np.nan)
    if idx.size < 3:
        o = nan3 if origin is None else np.asarray(origin, float)
        return FixedAxisTest(math.nan, math.nan, np.full(6, np.nan), np.full(N, np.nan), nan3, nan3,
                             nan3, nan3, math.nan, math.nan, int(idx.size), o, length_scale,
                             eps_max, pitch_max, False,
                             f"only {idx.size} samples with a usable rotation ISA, 3 needed")
    w = s.angular_speed[idx] ** 2
    U, P = s.direction[idx], s.point[idx]
    B = np.stack([twist_vector(L)[3:] for L in s.L[idx]])
    d = np.linalg.eigh(np.einsum("n,ni,nj->ij", w, U, U))[1][:, -1]
    if np.sum(w * (U @ d)) < 0:
        d = -d
    Pr = _projectors(U)
    Q = np.linalg.svd(d[None])[2][1:].T
    A = np.einsum("n,nij->ij", w, Pr)
    c = np.einsum("n,nij,nj->i", w, Pr, P)
    point = Q @ np.linalg.lstsq(Q.T @ A @ Q, Q.T @ c, rcond=None)[0]
    o = point if origin is None else np.asarray(origin, float)
    sign = np.where(U @ d < 0, -1.0, 1.0)[:, None]
    Lv = np.hstack([sign * U, sign * (B + np.cross(U, o))])
    Lstar = Lv.mean(axis=0)
    diff = Lv - Lstar
    dev = np.sqrt(np.sum(diff[:, :3] ** 2, axis=1)
                  + np.sum(diff[:, 3:] ** 2, axis=1) / length_scale**2)
    deviation = np.full(N, np.nan)
    deviation[idx] = dev
    us, bs = Lstar[:3], Lstar[3:] - np.cross(Lstar[:3], o)
    nu2 = float(us @ us)
    p_star = float(us @ bs / nu2)
    rms_angle = float(np.sqrt(np.sum(w * np.arccos(np.clip(np.abs(U @ d), 0, 1)) ** 2) / w.sum()))
    rms_distance = float(np.sqrt(np.sum(w * _line_distances(point, U, P) ** 2) / w.sum()))
    eps = float(dev.max())
    fails = []
    if not eps <= eps_max:
        fails.append(f"epsilon {eps:.4g} > {eps_max:g}")
    if not abs(p_star) <= pitch_max:
        fails.append(f"|p*| {abs(p_star):.4g} m/rad > {pitch_max:g}")
    return FixedAxisTest(eps, p_star, Lstar, deviation, us / math.sqrt(nu2), np.cross(us, bs) / nu2,
                         d, point, rms_angle, rms_distance, int(idx.size), o, length_scale,
                         eps_max, pitch_max, not fails, "; ".join(fails))


@dataclass(frozen=True)
class SphericalTest:
    """The spherical-pair test over the used samples (see :func:`used_samples`).

    centre: (3,) m, the point minimising ``sum w d_i^2``, d_i its distance to
    ISA i, weights ``|w|^2``; None when the ISA directions vary too little.
    rms_distance (m): ``sqrt(sum w d_i^2 / sum w)``.  rms_pitch (m/rad): the
    weighted RMS of the ISA pitches.  spread: the smallest eigenvalue of the
    weighted mean of ``1 - U U^T`` (0 for a fixed direction, about
    ``beta^2/3`` for directions fanned over +-beta rad).  spherical:
    ``spread >= max(min_spread, MIN_SPREAD)``, ``rms_distance <= tol`` and
    ``rms_pitch <= pitch_max``.
    """

    centre: np.ndarray | None
    rms_distance: float
    rms_pitch: float
    spread: float
    n_used: int
    tol: float
    min_spread: float
    pitch_max: float
    spherical: bool
    reason: str


def spherical_test(s: ISASeries, tol: float = Thresholds.sphere_tol,
                   min_spread: float = Thresholds.min_spread,
                   pitch_max: float = Thresholds.pitch_max,
                   omega_frac: float = Thresholds.omega_frac,
                   allowed: np.ndarray | None = None) -> SphericalTest:
    """Spherical test of :class:`SphericalTest` for the ISAs s (all in one frame)."""
    idx = used_samples(s, omega_frac, allowed)
    if idx.size < 3:
        return SphericalTest(None, math.nan, math.nan, math.nan, int(idx.size), tol, min_spread,
                             pitch_max, False,
                             f"only {idx.size} samples with a usable rotation ISA, 3 needed")
    w = s.angular_speed[idx] ** 2
    U, P = s.direction[idx], s.point[idx]
    Pr = _projectors(U)
    A = np.einsum("n,nij->ij", w, Pr) / w.sum()
    c = np.einsum("n,nij,nj->i", w, Pr, P) / w.sum()
    spread = max(float(np.linalg.eigvalsh(A)[0]), 0.0)   # A is PSD: a negative value is rounding
    rms_pitch = float(np.sqrt(np.sum(w * s.pitch[idx] ** 2) / w.sum()))
    need = max(min_spread, MIN_SPREAD)
    if not spread >= need:
        return SphericalTest(None, math.nan, rms_pitch, spread, int(idx.size), tol, min_spread,
                             pitch_max, False, "the ISA directions vary too little to locate a "
                             f"centre (spread {spread:.3g} < {need:g})")
    centre = np.linalg.solve(A, c)
    rms = float(np.sqrt(np.sum(w * _line_distances(centre, U, P) ** 2) / w.sum()))
    fails = []
    if not rms <= tol:
        fails.append(f"RMS distance {rms:.4g} m > {tol:g}")
    if not rms_pitch <= pitch_max:
        fails.append(f"RMS pitch {rms_pitch:.4g} m/rad > {pitch_max:g}")
    return SphericalTest(centre, rms, rms_pitch, spread, int(idx.size), tol, min_spread, pitch_max,
                         not fails, "; ".join(fails))


# ---------------------------------------------------------------------------
# Acceleration centre


@dataclass(frozen=True)
class AccelerationCentre:
    """The points of zero acceleration ``H [P; 1] = 0`` of one acceleration matrix H.

    kind ``"point"``: ``cond(G) <= cond_max``, point = ``-G^-1 a``.
    kind ``"line"``: G has rank 2 (``s1/s2 <= cond_max``) and the system is
    consistent (as in planar motion, where G is always singular): the points
    form the line through ``point`` (its point nearest the origin) along
    ``direction``; also the result of a planar analysis with a given normal.
    kind ``"none"``: no such point (point and direction None).
    condition: ``cond(G)`` (2-norm; of the in-plane 2x2 block for a planar
    analysis), inf when singular.  Metres.
    """

    kind: str
    point: np.ndarray | None
    direction: np.ndarray | None
    condition: float


def acceleration_floor(M: np.ndarray, dt: float) -> float:
    """The size of H (1/s^2, m/s^2) that differentiating poses ``M`` (N, 4, 4) sampled every
    ``dt`` s leaves from rounding alone: 1e3 eps |M| / dt^2.  Below it, H is no motion."""
    scale = max(1.0, float(np.max(np.abs(np.asarray(M, float)[:, :3, :])))) if len(M) else 1.0
    return 1e3 * np.finfo(float).eps * scale / (dt * dt)


def acceleration_centre(H: np.ndarray, cond_max: float = Thresholds.cond_max,
                        normal: Sequence[float] | None = None,
                        line_rtol: float = 1e-3, floor: float = 0.0) -> AccelerationCentre:
    """Acceleration centre of H (4, 4) ``[[G, a], [0, 0]]`` (1/s^2, m/s^2).

    normal: (3,) for a planar analysis: only the acceleration components in
    the plane normal to it are set to zero (``Q^T (G P + a) = 0``, Q a basis of
    the plane), which gives a line along ``normal``.  Use it for noisy nearly
    planar motion, whose 3D G is nearly singular.
    line_rtol: a singular 3D system is taken as consistent when its residual
    is at most this fraction of ``|a|``.
    floor: H entries at most this large are rounding (:func:`acceleration_floor`): no centre.
    One sample of :func:`acceleration_centres`.
    """
    return acceleration_centres(_one_4x4(H, "H"), cond_max, normal, line_rtol, floor)[0]


def acceleration_centres(H: np.ndarray, cond_max: float = Thresholds.cond_max,
                         normal: Sequence[float] | None = None, line_rtol: float = 1e-3,
                         floor: float = 0.0) -> list[AccelerationCentre]:
    """The acceleration centre (see :func:`acceleration_centre` for the arguments) of every
    H (N, 4, 4), the decompositions done on the whole array at once."""
    H = _stack_4x4(H, "H")
    n = len(H)
    if normal is not None:
        normal = plane_normal_vector(normal)
    out: list[AccelerationCentre | None] = [None] * n
    finite = np.all(np.isfinite(H.reshape(n, 16)), axis=1)
    none = AccelerationCentre("none", None, None, math.nan)
    for k in np.flatnonzero(~finite):
        out[k] = none
    idx = np.flatnonzero(finite)
    G, a = H[idx, :3, :3], H[idx, :3, 3]
    if normal is not None:
        Q = np.linalg.svd(normal[None])[2][1:].T
        G2 = np.einsum("ji,njk,kl->nil", Q, G, Q)
        S2 = np.linalg.svd(G2, compute_uv=False)
        with np.errstate(divide="ignore", invalid="ignore"):
            cond2 = np.where(S2[:, 1] > 0, S2[:, 0] / S2[:, 1], math.inf)
        ok = (S2[:, 0] > max(floor, 0.0)) & (cond2 <= cond_max)
        P = np.zeros((len(idx), 3))
        if ok.any():
            rhs = np.einsum("ji,nj->ni", Q, a[ok])
            P[ok] = -np.einsum("ij,nj->ni", Q, np.linalg.solve(G2[ok], rhs[..., None])[..., 0])
        for j, k in enumerate(idx):
            out[k] = (AccelerationCentre("line", P[j], normal, float(cond2[j])) if ok[j]
                      else AccelerationCentre("none", None, None, float(cond2[j])))
        return out
    U, S, Vt = np.linalg.svd(G)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(S[:, 2] > 0, S[:, 0] / S[:, 2], math.inf)
    tiny = np.maximum(1e-12 * np.maximum(1.0, np.abs(H[idx]).reshape(len(idx), 16).max(axis=1)), floor)
    live = S[:, 0] > tiny
    point = live & (cond <= cond_max)
    P = np.zeros((len(idx), 3))
    if point.any():
        P[point] = -np.linalg.solve(G[point], a[point][..., None])[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        maybe_line = live & ~point & (S[:, 1] > tiny) & (S[:, 0] / S[:, 1] <= cond_max)
    X = np.zeros((len(idx), 3))
    line = np.zeros(len(idx), bool)
    if maybe_line.any():
        m = maybe_line
        c = np.einsum("nij,ni->nj", U[m][:, :, :2], a[m]) / S[m][:, :2]
        X[m] = -np.einsum("nji,nj->ni", Vt[m][:, :2, :], c)
        resid = np.abs(np.einsum("ni,ni->n", U[m][:, :, 2], a[m]))
        line[m] = resid <= line_rtol * np.linalg.norm(a[m], axis=1) + tiny[m]
    for j, k in enumerate(idx):
        if point[j]:
            out[k] = AccelerationCentre("point", P[j], None, float(cond[j]))
        elif line[j]:
            out[k] = AccelerationCentre("line", X[j], Vt[j, 2].copy(), float(cond[j]))
        else:
            out[k] = AccelerationCentre("none", None, None, float(cond[j]))
    return out


# ---------------------------------------------------------------------------
# Whole analysis


@dataclass(frozen=True)
class Analysis:
    """All results for one motion; every geometric quantity in ``motion.frame``.
    marker_fits: the :class:`MarkerFit` of the pair's bodies that were fitted to markers."""

    motion: Motion
    isa: ISASeries
    fixed_axis: FixedAxisTest
    spherical: SphericalTest
    acceleration: list[AccelerationCentre]
    thresholds: Thresholds
    source: str = "<memory>"
    options: dict = field(default_factory=dict)
    marker_fits: dict[str, MarkerFit] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """A JSON-ready summary (NaN and inf become null)."""
        fa, sp, th = self.fixed_axis, self.spherical, self.thresholds
        kinds = [c.kind for c in self.acceleration]
        return _jsonable({
            "file": self.source,
            "pair": [self.motion.a, self.motion.b],
            "frame": self.motion.frame,
            "samples": len(self.motion.t),
            "dt": self.motion.dt,
            "isa_counts": self.isa.counts(),
            "epsilon": fa.epsilon,
            "mean_pitch": fa.mean_pitch,
            "axis": {"direction": fa.direction, "point": fa.point},
            "mean_axis": {"direction": fa.mean_direction, "point": fa.mean_point},
            "axis_rms_angle_deg": math.degrees(fa.rms_angle),
            "axis_rms_distance": fa.rms_distance,
            "epsilon_origin": fa.origin,
            "revolute": bool(fa.revolute),
            "revolute_reason": fa.reason,
            "spherical": {"centre": sp.centre, "rms_distance": sp.rms_distance,
                          "rms_pitch": sp.rms_pitch, "spread": sp.spread,
                          "spherical": bool(sp.spherical), "reason": sp.reason},
            "acceleration_centre": {k: kinds.count(k) for k in ("point", "line", "none")},
            "marker_fit": {b: {"markers": f.markers, "rms_residual": f.rms,
                               "max_residual": float(f.residual[f.worst]),
                               "max_residual_t": float(self.motion.t[f.worst]),
                               "radius": f.radius, "limit": f.limit, "large": f.large}
                           for b, f in self.marker_fits.items()} or None,
            "thresholds": {k: getattr(th, k) for k in th.__dataclass_fields__},
            "options": self.options,
        })


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def analyze_motion(motion: Motion, thresholds: Thresholds = Thresholds(),
                   origin: Sequence[float] | None = None, source: str = "<memory>",
                   options: dict | None = None,
                   plane_normal: Sequence[float] | None = None) -> Analysis:
    """ISAs, joint tests and acceleration centres of a :class:`Motion`.

    origin: see :func:`fixed_axis_test`; plane_normal: see :func:`acceleration_centre`.
    """
    th = thresholds
    floor = acceleration_floor(motion.M, motion.dt)
    s = isa_series(motion.t, motion.W, th.omega_min, th.v_min)
    return Analysis(motion, s, fixed_axis_test(s, th.eps_max, th.pitch_max, origin,
                                               th.length_scale, th.omega_frac, motion.centred),
                    spherical_test(s, th.sphere_tol, th.min_spread, th.pitch_max, th.omega_frac,
                                   motion.centred),
                    acceleration_centres(motion.H, th.cond_max, plane_normal, floor=floor),
                    th, source, dict(options or {}))


def analyze_file(path: str | Path, a: str, b: str, *, marker_ref: str | Path | None = None,
                 thresholds: Thresholds = Thresholds(), window: int | str = 0, polyorder: int = 3,
                 derivative: str = "auto", ends: str = "one-sided", time_tol: float = 0.01,
                 origin: Sequence[float] | None = None,
                 plane_normal: Sequence[float] | None = None) -> Analysis:
    """Load ``path`` and analyse the motion of b relative to a, in a's frame.

    window: samples, 0 for none, or ``"auto"`` (:func:`auto_window`).
    """
    if isinstance(window, (float, np.floating)) and float(window).is_integer():
        window = int(window)
    if not (window == "auto" or (isinstance(window, (int, np.integer)) and not isinstance(window, bool)
                                 and window >= 0)):
        raise SpacegenError(f"window: a number of samples >= 0 or 'auto', got {window!r}")
    if origin is not None:
        o = np.asarray(origin, float)
        if o.shape != (3,) or not np.isfinite(o).all():
            raise SpacegenError(f"origin: expected 3 finite numbers (m, in A's frame), got {origin!r}")
    if plane_normal is not None:
        plane_normal_vector(plane_normal)
    seq = load_poses(path, marker_ref, time_tol)
    for name in (a, b):
        seq.pose(name)
    if a == b or (a in WORLD and b in WORLD):
        raise SpacegenError(f"{seq.source}: --pair needs two different bodies, got {a} and {b}"
                            + (" (both the inertial frame)" if a != b else ""))
    if window == "auto":
        window = auto_window(seq.dt, len(seq.t), polyorder)
    motion = relative_motion(seq, a, b, window=window, polyorder=polyorder,
                             derivative=derivative, ends=ends)
    if derivative == "auto":
        derivative = "savgol" if window else "central"
    options = {"window": window, "polyorder": polyorder, "derivative": derivative, "ends": ends,
               "plane_normal": None if plane_normal is None else list(plane_normal)}
    an = analyze_motion(motion, thresholds, origin, seq.source, options, plane_normal)
    fits = {n: seq.marker_fits[n] for n in dict.fromkeys((a, b)) if n in seq.marker_fits}
    return replace(an, marker_fits=fits)


# ---------------------------------------------------------------------------
# Output


def _fmt(v) -> str:
    if v is None:
        return "none"
    return "(" + ", ".join(f"{x:+.4f}" for x in v) + ")"


def _report(an: Analysis) -> str:
    m, fa, sp, th = an.motion, an.fixed_axis, an.spherical, an.thresholds
    c = an.isa.counts()
    kinds = [x.kind for x in an.acceleration]
    lines = [
        f"{an.source}: motion of {m.b} relative to {m.a}, in the frame of {m.a}",
        f"  {len(m.t)} samples, dt = {m.dt:.6g} s; ISA: {c['rotation']} rotation, "
        f"{c['translation']} translation, {c['undefined']} undefined "
        f"(omega_min {th.omega_min:g} rad/s, v_min {th.v_min:g} m/s)",
        f"  epsilon = max|L - L*| = {fa.epsilon:.4g}   (eps_max {th.eps_max:g}; B in units of "
        f"{th.length_scale:g} m, about {_fmt(fa.origin)})",
        f"  mean pitch p* = {fa.mean_pitch:.4g} m/rad   (pitch_max {th.pitch_max:g})",
        f"  fitted axis: direction {_fmt(fa.direction)}, point {_fmt(fa.point)} m",
        f"    ISA spread about it: {math.degrees(fa.rms_angle):.3g} deg RMS, "
        f"{fa.rms_distance * 1000:.3g} mm RMS",
        f"  revolute joint: {'yes' if fa.revolute else 'no'}"
        + ("" if fa.revolute else f": {fa.reason}"),
        f"  spherical joint: {'yes' if sp.spherical else 'no'}"
        + ("" if sp.spherical else f": {sp.reason}")
        + (f"; centre {_fmt(sp.centre)} m, RMS distance {sp.rms_distance * 1000:.3g} mm"
           if sp.centre is not None else ""),
        f"  acceleration centre: point at {kinds.count('point')} samples, line at "
        f"{kinds.count('line')}, none at {kinds.count('none')} (cond_max {th.cond_max:g})",
    ]
    for body, fit in an.marker_fits.items():
        lines.append(f"  marker fit of {body}: {fit.markers} markers, RMS residual "
                     f"{fit.rms * 1000:.3g} mm, largest {fit.residual[fit.worst] * 1000:.3g} mm "
                     f"at t = {m.t[fit.worst]:g} s (limit {fit.limit * 1000:.3g} mm)")
    return "\n".join(lines)


def _fit_warnings(an: Analysis) -> list[str]:
    """One line per body of the pair whose markers do not fit a rigid body (:attr:`MarkerFit.large`)."""
    out = []
    for body, fit in an.marker_fits.items():
        if fit.large:
            out.append(f"{an.source}: body {body!r}: the markers do not move as one rigid body: "
                       f"marker-fit RMS residual {fit.residual[fit.worst] * 1000:.3g} mm at "
                       f"t = {an.motion.t[fit.worst]:g} s ({fit.rms * 1000:.3g} mm over all samples),"
                       f" above {fit.limit * 1000:.3g} mm (markers of two bodies under one name, "
                       "a swapped label, a wrong unit?)")
    return out


def _write_series(f, an: Analysis) -> None:
    s = an.isa
    names = ["t", "isa", "omega", "speed", "ux", "uy", "uz", "px", "py", "pz", "pitch",
             "deviation", "acc", "acc_x", "acc_y", "acc_z", "acc_dx", "acc_dy", "acc_dz", "cond_G"]
    w = csv.writer(f, lineterminator="\n")
    w.writerow(names)
    for i, ac in enumerate(an.acceleration):
        pt = ac.point if ac.point is not None else [math.nan] * 3
        dr = ac.direction if ac.direction is not None else [math.nan] * 3
        nums = [s.angular_speed[i], s.speed[i], *s.direction[i], *s.point[i], s.pitch[i],
                an.fixed_axis.deviation[i]]
        w.writerow([repr(float(s.t[i])), s.kind[i], *(f"{x:.9g}" for x in nums), ac.kind,
                    *(f"{x:.9g}" for x in [*pt, *dr, ac.condition])])


def write_series_csv(path: str | Path, an: Analysis) -> None:
    """Per-sample ISA and acceleration-centre table (see docs/analysis.md), written
    through a temporary file (:func:`generator.fileio.atomic_open`)."""
    with atomic_open(path, "the series") as f:
        _write_series(f, an)


def _write_bytes(path: str | Path, data: bytes, what: str) -> None:
    """``data`` to ``path`` through :func:`generator.fileio.atomic_open` (its binary buffer)."""
    with atomic_open(path, what) as fh:
        fh.flush()
        fh.buffer.write(data)


def plot_analysis(an: Analysis, path: str | Path) -> None:
    """Save a figure: the ISA locus in 3D with the fitted axis, and ``|L - L*|``
    and the pitch over time.  The format follows the suffix; the file is replaced
    only once the figure is complete."""
    _write_bytes(path, _render_plot(an, path), "the plot")


def _render_plot(an: Analysis, path: str | Path) -> bytes:
    """The figure of :func:`plot_analysis` in the format of ``path``'s suffix."""
    try:
        import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)
        from matplotlib.figure import Figure
    except ImportError:
        raise SpacegenError("--plot needs matplotlib (pip install 'spacegen[plot]')") from None
    s, fa, th = an.isa, an.fixed_axis, an.thresholds
    fig = Figure(figsize=(11, 5), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    idx = np.flatnonzero(np.isfinite(fa.deviation))
    centre = fa.point if np.all(np.isfinite(fa.point)) else np.zeros(3)
    if idx.size:
        U, P = s.direction[idx], s.point[idx]
        Q = P + U * np.sum((centre - P) * U, axis=1, keepdims=True)
        half = max(0.02, 2.0 * float(np.percentile(np.linalg.norm(Q - centre, axis=1), 90)))
        colours = (s.t[idx] - s.t[0]) / max(s.t[-1] - s.t[0], 1e-12)
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        for q, u, col in zip(Q, U, colours):
            seg = np.stack([q - half * u, q + half * u])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=cmap(col), lw=0.6, alpha=0.6)
        if np.all(np.isfinite(fa.direction)):
            seg = np.stack([centre - 1.2 * half * fa.direction, centre + 1.2 * half * fa.direction])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="k", lw=2.5, label="fitted axis")
            ax.legend(loc="upper left")
    if an.spherical.centre is not None:
        ax.scatter(*an.spherical.centre, color="r", s=30)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"ISA of {an.motion.b} in {an.motion.a}, used samples (colour: time)")
    a1 = fig.add_subplot(2, 2, 2)
    a1.plot(s.t, fa.deviation, lw=1)
    a1.axhline(th.eps_max, color="r", ls="--", lw=1, label=f"eps_max {th.eps_max:g}")
    a1.set_ylabel("|L - L*|")
    a1.set_title(f"epsilon = {fa.epsilon:.4g}, revolute: {'yes' if fa.revolute else 'no'}")
    a1.legend(loc="upper right")
    a2 = fig.add_subplot(2, 2, 4, sharex=a1)
    a2.plot(s.t, np.where(np.isfinite(fa.deviation), s.pitch, np.nan), lw=1)
    for sgn in (1, -1):
        a2.axhline(sgn * th.pitch_max, color="r", ls="--", lw=1)
    a2.set_ylabel("pitch (m/rad)")
    a2.set_xlabel("t (s)")
    a2.set_title(f"p* = {fa.mean_pitch:.4g} m/rad")
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=Path(path).suffix.lower().lstrip(".") or None, dpi=110)
    except (OSError, ValueError) as err:
        raise SpacegenError(f"{path}: cannot write the plot ({err})") from None
    return buf.getvalue()
