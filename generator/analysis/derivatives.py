"""Smoothing and differentiation of poses (``M'``, ``M''``) and ``W = M' M^-1``, ``H = M'' M^-1``
of the relative motion of two bodies."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from generator.algebra import inv_pose, unskew3, velocity_to_frame
from generator.analysis.poses import MIN_SAMPLES, WORLD, PoseSequence
from generator.errors import SpacegenError
from generator.rotations import project_rotation

MAX_POLYORDER = 10
"""Largest Savitzky-Golay polynomial order accepted."""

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


def smooth_poses(M: np.ndarray, window: int, polyorder: int = 3, project: bool = True) -> np.ndarray:
    """Savitzky-Golay smoothing of the 12 pose entries of M (N, 4, 4) over ``window``
    samples, rotations re-projected to the nearest rotation (unless not ``project``:
    the entries as smoothed, which :func:`velocity_acceleration` differentiates)."""
    from scipy.signal import savgol_filter

    _check_window(len(M), window, polyorder, False)
    out = M.copy()
    out[:, :3, :] = savgol_filter(M[:, :3, :], window, polyorder, axis=0, mode="interp")
    if project:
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
    :func:`smooth_poses`; the returned M is the smoothed one (rotations projected), the
    derivatives are those of the smoothed entries (not projected: a linear filter, so that
    moving a frame's origin moves them as it moves the poses).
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
    dM, ddM = _differences(smooth_poses(M, window, polyorder, project=False) if window else M, dt, ends)
    return (smooth_poses(M, window, polyorder) if window else M), dM, ddM


def velocity_acceleration(M: np.ndarray, dM: np.ndarray, ddM: np.ndarray):
    """``W = M' M^-1`` and ``H = M'' M^-1``, each (N, 4, 4), in the frame M is written in.

    M: the poses whose derivatives dM, ddM are, as smoothed (``smooth_poses(...,
    project=False)``; their rotation block is a rotation only up to the smoothing), inverted
    as 4x4 matrices.  H is left as computed.  ``M' M^-1`` is then a velocity field
    ``x' = Omega x + v`` whose Omega has a symmetric part besides the rotation (the
    smoothing's distortion, a good part of it at fast motion, and the differences' O(dt^2));
    W is the rigid twist with the same instantaneous screw axis (:func:`rigid_twist`).
    Moving A's or B's origin then moves W exactly as it moves a rigid twist: the axis of a
    perfect hinge does not depend on where the frames' origins are.
    """
    Minv = np.linalg.inv(M)
    W = rigid_twist(dM @ Minv)
    H = ddM @ Minv
    W[:, 3, :] = np.where(np.isnan(W[:, 3, :]), np.nan, 0.0)
    H[:, 3, :] = np.where(np.isnan(H[:, 3, :]), np.nan, 0.0)
    return W, H


def rigid_twist(F: np.ndarray) -> np.ndarray:
    """The twists (N, 4, 4) of the velocity fields F = [[Omega, v], [0, 0]] (N, 4, 4), in
    geometric terms only (so that they move with F when the frame's origin moves): w is the
    skew part of Omega; the axis is the line of points x where the field ``Omega x + v`` is
    nearest to parallel to w (least squares across w), its direction n that line's (w/|w|
    when Omega is skew), and the twist turns at |w| about it, sliding at the field's speed
    along n at the line's point nearest the origin (the same at every point of the line
    unless the symmetric part stretches along it).  F itself when Omega is skew; ``[[0, v]]``
    where w is 0."""
    Om, v = F[:, :3, :3], F[:, :3, 3]
    K = 0.5 * (Om - np.swapaxes(Om, 1, 2))
    w = unskew3(K)
    out = np.zeros_like(F)
    out[:, :3, :3] = K
    out[:, :3, 3] = v
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.linalg.norm(w, axis=1)
        ok = np.isfinite(speed) & np.isfinite(v).all(axis=1) & np.isfinite(Om).all(axis=(1, 2)) & (speed > 0)
    if ok.any():
        u = w[ok] / speed[ok, None]
        across = (np.eye(3) - u[:, :, None] * u[:, None, :]) @ Om[ok]
        _, sv, Vt = np.linalg.svd(across)
        n = np.where((sv[:, 1] > 1e-12 * sv[:, 0])[:, None], Vt[:, 2, :], u)
        n *= np.sign(np.einsum("ni,ni->n", n, u))[:, None]
        P = np.einsum("nij,nj->ni", np.linalg.pinv(across), -(v[ok] - np.einsum("ni,ni->n", v[ok], u)[:, None] * u))
        P -= np.einsum("ni,ni->n", P, n)[:, None] * n
        along = np.einsum("ni,ni->n", np.einsum("nij,nj->ni", Om[ok], P) + v[ok], n)
        w_n = speed[ok, None] * n
        hat = np.zeros((len(w_n), 3, 3))
        hat[:, 2, 1], hat[:, 0, 2], hat[:, 1, 0] = w_n[:, 0], w_n[:, 1], w_n[:, 2]
        out[ok, :3, :3] = hat - np.swapaxes(hat, 1, 2)
        out[ok, :3, 3] = -np.cross(w_n, P) + along[:, None] * n
    out[~np.isfinite(F).all(axis=(1, 2))] = np.nan
    return out


def relative_poses(seq: PoseSequence, a: str, b: str) -> np.ndarray:
    """(N, 4, 4) ``M_AB = M_0A^-1 M_0B``: the pose of B in A's frame."""
    return inv_pose(seq.pose(a)) @ seq.pose(b)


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
    Mab = relative_poses(seq, a, b)
    try:
        M, dM, ddM = pose_derivatives(Mab, seq.dt, window=window, polyorder=polyorder, derivative=derivative,
                                      ends=ends)
    except SpacegenError as err:
        if err.problems[0].startswith(seq.source):
            raise
        raise SpacegenError(f"{seq.source}: {err}") from None
    W, H = velocity_acceleration(smooth_poses(Mab, window, polyorder, project=False) if window else Mab, dM, ddM)
    if frame == a or (frame in WORLD and a in WORLD):
        Mka = np.broadcast_to(np.eye(4), M.shape).copy()
    else:
        Mka = relative_poses(seq, frame, a)
        if window:
            Mka = smooth_poses(Mka, window, polyorder)
        W = velocity_to_frame(Mka, W)
        H = velocity_to_frame(Mka, H)
    centred = np.ones(len(M), bool)
    h = max(1, window // 2)
    centred[:h] = centred[-h:] = False
    return Motion(seq.t, seq.dt, a, b, frame, M, W, H, Mka, centred)
