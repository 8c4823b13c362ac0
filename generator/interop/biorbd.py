"""biorbd's root coordinates and biorbd's free-floating dynamics.

biorbd's root q is the trunk origin position ``p`` in frame 0 and the Euler
angles ``(a, b, c)`` of ``R01 = Rx(a) Ry(b) Rz(c)`` (or the file's sequence,
:data:`generator.rotations.TAIT_BRYAN`); its qdot and qddot are their time
derivatives.  :func:`root_state`, :func:`trunk_acc_from_root` and
:func:`root_acc_from_trunk` convert between them and our trunk state
``(M01, W01, W01')``; see docs/interop.md for the derivation.
:func:`biorbd_forward_dynamics` wraps biorbd_casadi's
``ForwardDynamicsFreeFloatingBase`` for the cross-checks and the benchmarks.
"""

from __future__ import annotations

import locale
import math
from pathlib import Path

import numpy as np

from generator import algebra as A
from generator.errors import SpacegenError
from generator.rotations import check_pose, check_sequence, euler_angles, euler_matrix

_AXES = {"x": 0, "y": 1, "z": 2}


def euler_rate_matrix(angles, seq: str = "xyz") -> np.ndarray:
    """E with ``w_b = E (a', b', c')``: the angular velocity, in the rotated (trunk)
    frame, of ``R = R_i(a) R_j(b) R_k(c)``: its columns are ``R_k^T R_j^T e_i``,
    ``R_k^T e_j`` and ``e_k``."""
    i, j, k = (_AXES[c] for c in check_sequence(seq))
    Rj, Rk = euler_matrix(seq[1], angles[1:2]), euler_matrix(seq[2], angles[2:3])
    e = np.eye(3)
    return np.column_stack([Rk.T @ Rj.T @ e[i], Rk.T @ e[j], e[k]])


def euler_rate_matrix_dot(angles, rates, seq: str = "xyz") -> np.ndarray:
    """dE/dt, from ``d(R_m^T)/dt = -theta_m' [e_m]x R_m^T``."""
    i, j, k = (_AXES[c] for c in check_sequence(seq))
    Rj, Rk = euler_matrix(seq[1], angles[1:2]), euler_matrix(seq[2], angles[2:3])
    _, db, dc = rates
    e = np.eye(3)
    Sj, Sk = (np.asarray(A.skew3(e[m]), float) for m in (j, k))
    col0 = -dc * Sk @ Rk.T @ Rj.T @ e[i] - db * Rk.T @ Sj @ Rj.T @ e[i]
    col1 = -dc * Sk @ Rk.T @ e[j]
    return np.column_stack([col0, col1, np.zeros(3)])


def _solve_rates(E: np.ndarray, rhs: np.ndarray, th: np.ndarray, seq: str) -> np.ndarray:
    """``E^-1 rhs``; a SpacegenError at the sequence's singularity (middle angle +-pi/2),
    where the Euler-angle rates of a rotation are undefined."""
    if abs(np.linalg.det(E)) < 1e-12:
        raise SpacegenError(f"root rotations {seq}: the middle angle is {math.degrees(th[1]):.6g} deg, at the "
                            "singularity of this sequence, where its angle rates are undefined; export the "
                            "root with another sequence (--root-rotations)")
    return np.linalg.solve(E, rhs)


def root_angles(R, seq: str = "xyz") -> np.ndarray:
    """The angles (a, b, c) of ``R = R_seq(a, b, c)`` (:func:`euler_angles`, scipy's), that give
    R back to rounding also next to the singularity.

    Within about 1e-7 of b = +-pi/2, scipy's ``as_euler`` takes its gimbal-lock branch: it
    sets c = 0, and its angles miss R by about the distance to the singularity.  There, c is
    taken from the row of R that does not depend on a (``R[i, i] = cos b cos c``,
    ``R[i, j] = -s cos b sin c``, with s the sign of the permutation (i, j, k)), and a and b
    from ``R R_k(c)^T = R_i(a) R_j(b)``, whose entries they are read from are of order 1: a
    rounding error in c is then taken up by a, and the angles keep R.
    """
    R = np.asarray(R, float)
    th = euler_angles(R, seq)
    miss = np.abs(euler_matrix(seq, th) - R).max()
    if not miss > 8 * np.finfo(float).eps:
        return th
    i, j, k = (_AXES[ch] for ch in seq)
    s = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    c = math.atan2(-s * R[i, j], R[i, i])
    Rp = R @ euler_matrix(seq[2], [c]).T                    # R_i(a) R_j(b)
    a = math.atan2(s * Rp[k, j], Rp[j, j])
    X = euler_matrix(seq[0], [a]).T @ Rp                    # R_j(b)
    b = math.atan2(s * X[i, k], X[k, k])
    other = np.array([a, b, c])
    return other if np.abs(euler_matrix(seq, other) - R).max() < miss else th


def root_state(M01, W01, seq: str = "xyz") -> tuple[np.ndarray, np.ndarray]:
    """biorbd's root (q, qdot) (6 each) for our trunk pose M01 and twist W01 = (w_b, v_b).

    q = (p, a, b, c) with p the trunk origin in frame 0 and R01 = R_seq(a, b, c)
    (:func:`euler_matrix`, angles from :func:`root_angles`); qdot = (p', a', b', c') with p' = R01 v_b and
    (a', b', c') = E^-1 w_b.
    """
    M01 = check_pose(M01, "M01")
    W01 = np.asarray(W01, float)
    if W01.shape != (6,):
        raise SpacegenError(f"W01: expected 6 values, got shape {W01.shape}")
    R = M01[:3, :3]
    th = root_angles(R, check_sequence(seq))
    q = np.concatenate([M01[:3, 3], th])
    qd = np.concatenate([R @ W01[3:], _solve_rates(euler_rate_matrix(th, seq), W01[:3], th, seq)])
    return q, qd


def trunk_acc_from_root(q, qd, qdd, seq: str = "xyz") -> np.ndarray:
    """Our W01' = (w_b', v_b') from biorbd's root (q, qdot, qddot).

    w_b = E th' gives w_b' = E th'' + E' th'; v_b = R^T p' gives
    v_b' = R^T p'' - w_b x v_b.
    """
    q, qd, qdd = (np.asarray(x, float) for x in (q, qd, qdd))
    for what, x in (("q", q), ("qdot", qd), ("qddot", qdd)):
        if x.shape != (6,):
            raise SpacegenError(f"root {what}: expected the 6 root values, got shape {x.shape}")
    th, dth, ddth = q[3:], qd[3:], qdd[3:]
    R = euler_matrix(seq, th)
    E = euler_rate_matrix(th, seq)
    w = E @ dth
    v = R.T @ qd[:3]
    dw = E @ ddth + euler_rate_matrix_dot(th, dth, seq) @ dth
    dv = R.T @ qdd[:3] - np.cross(w, v)
    return np.concatenate([dw, dv])


def root_acc_from_trunk(M01, W01, dW01, seq: str = "xyz") -> np.ndarray:
    """biorbd's root qddot (6) for our trunk state and W01': the inverse of
    :func:`trunk_acc_from_root`."""
    q, qd = root_state(M01, W01, seq)
    dW01 = np.asarray(dW01, float)
    th, dth = q[3:], qd[3:]
    R = euler_matrix(seq, th)
    E = euler_rate_matrix(th, seq)
    w, v = np.asarray(W01, float)[:3], np.asarray(W01, float)[3:]
    ddth = _solve_rates(E, dW01[:3] - euler_rate_matrix_dot(th, dth, seq) @ dth, th, seq)
    ddp = R @ (dW01[3:] + np.cross(w, v))
    return np.concatenate([ddp, ddth])


def biorbd_forward_dynamics(path: str | Path):
    """A casadi Function ``(Q, Qdot, QddotJoints) -> Qddot_root`` of biorbd_casadi's
    ``ForwardDynamicsFreeFloatingBase`` for a bioMod file, and the biorbd model."""
    try:
        import biorbd_casadi as biorbd
        import casadi as ca
    except ImportError as e:   # found but broken (a missing shared library): bad input, not a traceback
        raise SpacegenError(f"biorbd_casadi is installed but cannot be imported ({type(e).__name__}: {e})") from None

    kept = locale.setlocale(locale.LC_ALL)
    try:
        m = biorbd.Model(str(path))
    finally:    # biorbd's reader sets the C locale for its numbers and leaves it: open()'s encoding becomes ASCII
        locale.setlocale(locale.LC_ALL, kept)
    nq = m.nbQ()
    Q = ca.MX.sym("Q", nq)
    Qd = ca.MX.sym("Qdot", nq)
    Qdd = ca.MX.sym("QddotJoints", nq - 6)
    out = m.ForwardDynamicsFreeFloatingBase(Q, Qd, Qdd).to_mx()
    return ca.Function("biorbd_free_floating_base", [Q, Qd, Qdd], [out],
                       ["Q", "Qdot", "QddotJoints"], ["Qddot_root"]), m
