"""The acceleration centre: the points of zero acceleration ``H [P; 1] = 0``, ``P* = -G^-1 a``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from generator.analysis.poses import one_4x4, stack_4x4
from generator.analysis.thresholds import Thresholds
from generator.errors import SpacegenError


def plane_normal_vector(normal, what: str = "plane normal") -> np.ndarray:
    """``normal`` as a unit 3-vector; a SpacegenError (that starts with ``what``) unless it is
    3 finite numbers, not all 0.  It is divided by its largest component first, so that its
    norm neither underflows (1e-300) nor overflows (1e300)."""
    try:
        nv = np.asarray(normal, float)
    except (TypeError, ValueError):
        nv = None
    if nv is None or nv.shape != (3,):
        raise SpacegenError(f"{what}: expected 3 numbers, got {normal!r}")
    if not np.isfinite(nv).all():
        raise SpacegenError(f"{what}: ({', '.join(f'{x:g}' for x in nv)}) is not finite")
    if not np.any(nv):
        raise SpacegenError(f"{what}: (0, 0, 0) is zero; a plane needs a non-zero normal")
    nv = nv / np.abs(nv).max()
    return nv / np.linalg.norm(nv)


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
    analysis), inf when singular, nan where H is no motion (its G at or below the
    floor: a ratio of rounding errors) or not finite.  Metres.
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
                        line_rtol: float = 1e-3, floor: float = 0.0,
                        length_scale: float = Thresholds.length_scale) -> AccelerationCentre:
    """Acceleration centre of H (4, 4) ``[[G, a], [0, 0]]`` (1/s^2, m/s^2).

    normal: (3,) for a planar analysis: only the acceleration components in
    the plane normal to it are set to zero (``Q^T (G P + a) = 0``, Q a basis of
    the plane), which gives a line along ``normal``.  Use it for noisy nearly
    planar motion, whose 3D G is nearly singular.
    line_rtol, length_scale (m): a singular 3D system is taken as consistent when its
    residual ``|u3^T a|`` (u3 the left null vector of G: the acceleration along the line,
    the same at every point and in every frame) is at most line_rtol times
    ``s1 * length_scale``, the largest acceleration G gives a point length_scale from the
    line.  (Not a fraction of ``|a|``: that is the acceleration of the frame origin, which
    grows with the origin's distance from the line, so a screw with an axial acceleration
    would have had a zero-acceleration line in a far frame and none in a near one.)
    floor: H entries at most this large are rounding (:func:`acceleration_floor`): no centre.
    One sample of :func:`acceleration_centres`.
    """
    return acceleration_centres(one_4x4(H, "H"), cond_max, normal, line_rtol, floor, length_scale)[0]


def acceleration_centres(H: np.ndarray, cond_max: float = Thresholds.cond_max,
                         normal: Sequence[float] | None = None, line_rtol: float = 1e-3,
                         floor: float = 0.0,
                         length_scale: float = Thresholds.length_scale) -> list[AccelerationCentre]:
    """The acceleration centre (see :func:`acceleration_centre` for the arguments) of every
    H (N, 4, 4), the decompositions done on the whole array at once."""
    H = stack_4x4(H, "H")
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
        live2 = S2[:, 0] > max(floor, 0.0)
        ok = live2 & (cond2 <= cond_max)
        cond2 = np.where(live2, cond2, math.nan)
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
    cond = np.where(live, cond, math.nan)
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
        line[m] = resid <= line_rtol * S[m][:, 0] * length_scale + tiny[m]
    for j, k in enumerate(idx):
        if point[j]:
            out[k] = AccelerationCentre("point", P[j], None, float(cond[j]))
        elif line[j]:
            out[k] = AccelerationCentre("line", X[j], Vt[j, 2].copy(), float(cond[j]))
        else:
            out[k] = AccelerationCentre("none", None, None, float(cond[j]))
    return out
