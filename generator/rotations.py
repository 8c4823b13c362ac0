"""Rotations and poses as numbers: validation of a 4x4 pose, the nearest rotation, and the
angle conventions (URDF roll-pitch-yaw, Euler/Tait-Bryan sequences, the trunk's angles).

The 4x4 algebra, symbolic or numeric, is :mod:`generator.algebra` (its
``rot_x``, ``rot_y``, ``rot_z`` and ``rpy_matrix`` build the matrices from angles);
this module holds the numeric conversions that several layers use (the model
importers, the biorbd root coordinates, the integrators' binding, simulate, the
analysis and the studies).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from generator import algebra as A
from generator.errors import SpacegenError

ROT_TOL = 1e-6
"""How far from orthonormal a given rotation may be (it is then projected)."""
MAX_POSITION = 1e6
"""Largest position coordinate (m) accepted in a pose."""

TAIT_BRYAN = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
"""The Euler sequences of three different axes (rotating axes: ``R = R_i R_j R_k``)."""


def project_rotation(R: np.ndarray) -> np.ndarray:
    """Nearest rotation (SVD ``U diag(1,1,det) V^T``) of each 3x3 in R (..., 3, 3)."""
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= np.where(d == 0, 1.0, d)[..., None]
    return U @ Vt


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
    M[:3, :3] = project_rotation(R)
    M[3] = [0, 0, 0, 1]
    return M


def clean_zero(x: float, tol: float = 1e-14) -> float:
    """0.0 for noise below tol (and for -0.0); else x, or the number of at most 15
    significant digits within 2 ulps of it (0.1 for 0.09999999999999999: the noise of a
    round trip through a rotation matrix, which would otherwise be written to files)."""
    x = float(x)
    if abs(x) < tol:
        return 0.0
    short = float(f"{x:.15g}")
    return short if abs(short - x) <= 2 * math.ulp(x) else x


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (:func:`generator.algebra.rpy_matrix`).

    Yaw and pitch come from R's first column, and roll from what is left,
    ``Ry(pitch)^T Rz(yaw)^T R = Rx(roll)``: the angles reproduce R to rounding at any pitch,
    also within 1e-6 rad of +-pi/2, where roll and yaw turn about one axis and the textbook
    formula for roll (from R's last row) loses up to half the digits.  Near there, yaw = 0
    with roll taking the whole turn is kept where it reproduces R as well."""
    R = np.asarray(R, float)
    cp = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cp)
    candidates = []
    for yaw in ((math.atan2(R[1, 0], R[0, 0]), 0.0) if cp > 0.0 else (0.0,)):
        rest = np.asarray(A.rpy_matrix((0.0, pitch, yaw)), float).T @ R
        candidates.append((math.atan2(rest[2, 1], rest[1, 1]), pitch, yaw))
    best = None
    for c in candidates:
        c = tuple(clean_zero(x) for x in c)
        e = float(np.max(np.abs(A.rpy_matrix(c) - R)))
        if best is None or e < best[0]:
            best = (e, c)
    err, out = best
    if not err < 1e-9:
        raise ValueError(f"not a rotation matrix (error {err:.3g})")
    return out


def check_sequence(seq: str) -> str:
    """``seq`` if it is a Tait-Bryan sequence (three different axes), else a SpacegenError."""
    if seq not in TAIT_BRYAN and seq.lower() in TAIT_BRYAN:
        raise SpacegenError(f"root rotation sequence {seq!r}: write the axes in lower case, {seq.lower()!r}")
    if seq not in TAIT_BRYAN:
        raise SpacegenError(f"root rotation sequence {seq!r}: give three different axes, one of"
                            f" {', '.join(TAIT_BRYAN)}")
    return seq


def euler_matrix(seq: str, angles) -> np.ndarray:
    """biorbd's Euler rotation: ``R = R_seq[0](a0) R_seq[1](a1) R_seq[2](a2)`` (rotating axes)."""
    R = np.eye(3)
    for c, a in zip(seq, angles):
        R = R @ {"x": A.rot_x, "y": A.rot_y, "z": A.rot_z}[c](a)
    return np.asarray(R, float)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation matrix drawn uniformly from SO(3): the unit quaternion of four
    independent normal deviates (uniform on the 3-sphere), as a matrix."""
    w, x, y, z = (v := rng.normal(size=4)) / np.linalg.norm(v)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def euler_angles(R: np.ndarray, seq: str = "xyz") -> np.ndarray:
    """(a, b, c) with ``R = R_seq[0](a) R_seq[1](b) R_seq[2](c)`` (rotating axes), b in
    [-pi/2, pi/2]; singular where b = +-pi/2."""
    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():   # gimbal lock: scipy sets c = 0, which still gives R
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        return Rotation.from_matrix(np.asarray(R, float)).as_euler(check_sequence(seq).upper())


def check_poses(M, what: str = "pose") -> np.ndarray:
    """:func:`check_pose` for a stack (n, 4, 4); the first bad pose is named by its index."""
    M = np.array(M, dtype=float).reshape(-1, 4, 4)
    if not M.size:
        return M
    R = M[:, :3, :3]
    err = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
    bad = (~np.isfinite(M).all(axis=(1, 2))) | (np.abs(M[:, 3] - [0, 0, 0, 1]).max(axis=1) > 1e-9) \
        | (np.abs(M[:, :3, 3]).max(axis=1) > MAX_POSITION) | ~(err <= ROT_TOL) | ~(np.linalg.det(R) > 0)
    if bad.any():
        k = int(np.argmax(bad))
        check_pose(M[k], f"{what}[{k}]")
    U, _, Vt = np.linalg.svd(R)
    M[:, :3, :3] = U @ Vt
    M[:, 3] = [0, 0, 0, 1]
    return M


def trunk_angles(M01) -> np.ndarray:
    """(n, 3) somersault, tilt and twist (rad) of the trunk: ``R = Ry(somersault)
    Rx(tilt) Rz(twist)`` (the model's axes: x forward, y left, z up), somersault
    and twist unwrapped."""
    R = np.asarray(M01)[..., :3, :3].reshape(-1, 3, 3)
    tilt = np.arcsin(np.clip(-R[:, 1, 2], -1.0, 1.0))
    som = np.unwrap(np.arctan2(R[:, 0, 2], R[:, 2, 2]))
    twist = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 1, 1]))
    return np.column_stack([som, tilt, twist])
