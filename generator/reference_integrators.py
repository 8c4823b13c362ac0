"""The numeric reference of the integrators: both methods written plainly in numpy, with
scipy's matrix exponential and numpy's SVD, to check the generated C and CasADi against.

The methods are described in :mod:`generator.simulate.integrators` and docs/simulate.md.
``acc(M, W, q, qd, qdd)`` is the trunk acceleration W01' (the numeric reference's, in
practice); ``limb`` holds (q, qd, qdd) samples as the registry's entries read them.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from generator import algebra as A

Acc = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
Record = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``record(M, W, q, qd) -> (com, h about com)``, both in the inertial frame."""


def taylor2_step_numpy(acc: Acc, M: np.ndarray, W: np.ndarray, limb: Sequence, dt: float):
    """SPACELIB's step with W and H in frame 0 and the SVD projection (U V^T)."""
    q, qd, qdd = limb
    a = acc(M, W, q, qd, qdd)
    Minv = A.inv_pose(M)
    W0 = M @ A.twist_matrix(W) @ Minv
    dW0 = M @ A.twist_matrix(a) @ Minv
    H0 = dW0 + W0 @ W0
    dm = np.eye(4) + W0 * dt + 0.5 * H0 * dt * dt
    U, _, Vt = np.linalg.svd(dm[:3, :3])
    dm[:3, :3] = U @ Vt
    M1 = dm @ M
    W0n = W0 + dW0 * dt
    return M1, A.twist_vector(A.inv_pose(M1) @ W0n @ M1)


def rk4_step_numpy(acc: Acc, M: np.ndarray, W: np.ndarray, limbs: Sequence, dt: float):
    """RKMK4 with scipy's matrix exponential and the commutators of :func:`generator.algebra.twist_bracket`."""
    from scipy.linalg import expm   # here: scipy.linalg's import is a third of generate's start-up
    def dexpinv(th, w):
        c1 = A.twist_bracket(th, w)
        return w + 0.5 * c1 + A.twist_bracket(th, c1) / 12

    A1 = acc(M, W, *limbs[0])
    K1 = W
    th2 = 0.5 * dt * K1
    W2 = W + 0.5 * dt * A1
    A2 = acc(M @ expm(A.twist_matrix(th2)), W2, *limbs[1])
    K2 = dexpinv(th2, W2)
    th3 = 0.5 * dt * K2
    W3 = W + 0.5 * dt * A2
    A3 = acc(M @ expm(A.twist_matrix(th3)), W3, *limbs[1])
    K3 = dexpinv(th3, W3)
    th4 = dt * K3
    W4 = W + dt * A3
    A4 = acc(M @ expm(A.twist_matrix(th4)), W4, *limbs[2])
    K4 = dexpinv(th4, W4)
    M1 = M @ expm(A.twist_matrix(dt / 6 * (K1 + 2 * K2 + 2 * K3 + K4)))
    return M1, W + dt / 6 * (A1 + 2 * A2 + 2 * A3 + A4)


def _pose_of_state(x: np.ndarray) -> np.ndarray:
    M = np.eye(4)
    M[:3, :] = np.asarray(x[:12], float).reshape(3, 4)
    return M


def constant_acceleration(q, qd, u, s: float):
    """(q, qd, qdd) at time s of the motion with qdd = u held constant."""
    return q + s * qd + 0.5 * s * s * u, qd + s * u, u


def ode_numpy(acc: Acc, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """f(x, u) -> xdot, state layout :data:`generator.registry.STATE_LAYOUT`."""
    nq = len(u)
    M, W = _pose_of_state(x), x[12:18]
    q, qd = x[18:18 + nq], x[18 + nq:]
    Md = M @ A.twist_matrix(W)
    return np.concatenate([Md[:3].ravel(), acc(M, W, q, qd, u), qd, u])


def ode_rk4_numpy(acc: Acc, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """F(x, u, dt) -> x_next: the rk4 step over the motion with qdd = u held constant."""
    nq = len(u)
    q, qd = x[18:18 + nq], x[18 + nq:]
    limbs = [constant_acceleration(q, qd, u, s) for s in (0.0, 0.5 * dt, dt)]
    M1, W1 = rk4_step_numpy(acc, _pose_of_state(x), x[12:18], limbs, dt)
    return np.concatenate([M1[:3].ravel(), W1, limbs[2][0], limbs[2][1]])


def simulate_numpy(acc: Acc, record: Record, method: str, M: np.ndarray, W: np.ndarray,
                   limb: np.ndarray, dt: float):
    """A whole flight as ``<name>_simulate`` runs it: ``limb`` (n, 3, 3, nq), per step the
    samples at its start, middle and end.  Returns (rows (n + 1, 24), final M, final W);
    a row is M's top rows, W, the centre of mass and the angular momentum about it."""
    def row(M, W, sample):
        com, h = record(M, W, sample[0], sample[1])
        return np.concatenate([M[:3].ravel(), W, com, h])

    rows = []
    for step in limb:
        rows.append(row(M, W, step[0]))
        if method == "rk4":
            M, W = rk4_step_numpy(acc, M, W, step, dt)
        else:
            M, W = taylor2_step_numpy(acc, M, W, step[0], dt)
    rows.append(row(M, W, limb[-1][2]))
    return np.array(rows), M, W
