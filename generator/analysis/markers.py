"""Marker trajectories to poses: the marker reference file and the rigid (Kabsch) fits."""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from generator.analysis.poses import MAX_COORD, PoseSequence, check_time, ignored_columns
from generator.errors import SpacegenError
from generator.tables import Table, parse_number
from generator.tables import blank_or_comment as _blank_or_comment

_MARKER_COL = re.compile(r"^(?P<stem>.+)_(?P<axis>[xyz])$")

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
        numbers, fields = fields[2:], [f.strip() for f in fields]
        if header is None:
            header = fields
            if header != ["body", "marker", "x", "y", "z"]:
                raise SpacegenError(f"{src}: line {lineno}: the header must be body,marker,x,y,z")
            continue
        if len(fields) != 5:
            raise SpacegenError(f"{src}: line {lineno}: {len(fields)} fields, expected 5")
        body, marker = fields[0], fields[1]
        xyz = np.zeros(3)
        for k, (axis, f) in enumerate(zip("xyz", numbers)):
            try:
                xyz[k] = parse_number(f)
            except ValueError as err:
                raise SpacegenError(f"{src}: line {lineno}, column {axis}: {err}") from None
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
    t, _ = check_time(table, time_tol)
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
            what = ("infinite (a missing marker is an empty field or nan)" if np.isinf(X[big[0]]).any()
                    else f"beyond +-{MAX_COORD:g} (m)")
            raise SpacegenError(f"{src}: {table.where(int(big[0]))}: body {body}: a marker coordinate is {what}")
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
    used = [f"{body}_{m}_{a}" for body, markers in layout.items() for m in markers for a in "xyz"]
    what = ("the marker columns are <body>_<marker>_x/_y/_z" if reference is None
            else "the marker columns are those of the markers in the reference")
    return PoseSequence(t, poses, src, fits, ignored_columns(table, used, what))
