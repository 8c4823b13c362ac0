"""The joint-model tests on a series of ISAs: a fixed (revolute) axis, a spherical centre."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from generator.algebra import twist_vector
from generator.analysis.isa import ISASeries
from generator.analysis.thresholds import MIN_SPREAD, Thresholds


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
                             _too_few(idx.size))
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
    # |(dU, dB/length_scale)| as a hypot of the two norms: a sum of squares with
    # length_scale**2 would underflow (or lose digits) for a tiny length_scale; beyond
    # the float range it is inf, as it should be
    with np.errstate(over="ignore"):
        dev = np.hypot(np.linalg.norm(diff[:, :3], axis=1),
                       np.linalg.norm(diff[:, 3:], axis=1) / length_scale)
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
                             _too_few(idx.size))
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


def _too_few(n: int) -> str:
    return f"only {n} {'sample' if n == 1 else 'samples'} with a usable rotation ISA, 3 needed"
