"""Rotations and poses as numbers: validation of a 4x4 pose, Euler and trunk angles.

The symbolic 4x4 algebra is :mod:`generator.algebra`; this module holds the numeric
conversions that several layers use (the importers, the integrators' binding,
simulate and the studies).
"""

from __future__ import annotations

import numpy as np

from generator.errors import SpacegenError

ROT_TOL = 1e-6
"""How far from orthonormal a given rotation may be (it is then projected)."""
MAX_POSITION = 1e6
"""Largest position coordinate (m) accepted in a pose."""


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
