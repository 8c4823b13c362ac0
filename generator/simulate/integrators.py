"""Integrators of the free-flying trunk: the limb samples a step needs, and a plain
numpy version of both methods to check the generated C and CasADi against.

Two methods (docs/simulate.md, docs/math.md "Integration of the flight"):

``taylor2``
    SPACELIB's scheme exactly as its sample program TEST runs it, in frame 0:
    ``dm = 1 + W dt + H dt^2/2``, the rotation block of dm replaced by its
    orthogonal polar factor, ``M <- dm M``, ``W <- W + W' dt``.  W is advanced
    by an Euler step, so the scheme is first order globally (the pose update
    alone is second order); it is kept because it is the seed's.
``rk4`` (the default)
    Munthe-Kaas RK4 on SE(3) x R^6 with the classical tableau, the closed-form
    SE(3) exponential and ``dexp^-1`` to its third term; fourth order.  One
    Newton-Schulz step per step keeps R^T R = 1 to rounding.

Two forms of each: a step over prescribed limb motion (the limb samples it
needs: t for taylor2; t, t + dt/2, t + dt for rk4), and, for optimal control,
``f(x, u, p) -> xdot`` (``<name>_ode``) and ``F(x, u, p, dt) -> x_next``
(``<name>_ode_rk4``) with the state layout :data:`generator.registry.STATE_LAYOUT`.

The C lives in ``<name>_integrators.{h,c}`` (:mod:`generator.emit.integrators`),
beside ``<name>.c`` whose ``<name>_trunk_acc`` it calls, bound by
:class:`generator.build.CIntegrators`; the CasADi versions are in ``<name>_casadi.py``
(templates/casadi/integrators.py.jinja).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.linalg import expm

from generator import algebra as A
from generator.rotations import project_rotation


def step_samples(limb: Callable, n: int, dt: float, t0: float = 0.0) -> np.ndarray:
    """(n, 3, 3, nq) samples for :meth:`CIntegrators.simulate` from ``limb(times, side)``
    -> (len(times), 3, nq): per step the start (from the right), middle and end (from the
    left).  ``limb`` may ignore ``side`` when the motion is smooth."""
    k = np.arange(n)
    start = limb(t0 + dt * k, "right")
    mid = limb(t0 + dt * (k + 0.5), "right")
    end = limb(t0 + dt * (k + 1), "left")
    return np.stack([start, mid, end], axis=1)


# ---------------------------------------------------------------- numpy version
# The same two methods written plainly with scipy's expm and numpy's SVD, for
# checking the C and CasADi versions step by step.

Acc = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def taylor2_step_numpy(acc: Acc, M: np.ndarray, W: np.ndarray, limb: Sequence, dt: float):
    """SPACELIB's step with W and H in frame 0 and the SVD projection (U V^T)."""
    q, qd, qdd = limb
    a = acc(M, W, q, qd, qdd)
    Minv = np.linalg.inv(M)
    W0 = M @ A.twist_matrix(W) @ Minv
    dW0 = M @ A.twist_matrix(a) @ Minv
    H0 = dW0 + W0 @ W0
    dm = np.eye(4) + W0 * dt + 0.5 * H0 * dt * dt
    dm[:3, :3] = project_rotation(dm[:3, :3])
    M1 = dm @ M
    W0n = W0 + dW0 * dt
    return M1, A.twist_vector(np.linalg.inv(M1) @ W0n @ M1)


def rk4_step_numpy(acc: Acc, M: np.ndarray, W: np.ndarray, limbs: Sequence, dt: float):
    """RKMK4 with scipy's matrix exponential and the commutators as 4x4 products."""
    def dexpinv(th, w):
        T, X = A.twist_matrix(th), A.twist_matrix(w)
        c1 = T @ X - X @ T
        c2 = T @ c1 - c1 @ T
        return w + 0.5 * A.twist_vector(c1) + A.twist_vector(c2) / 12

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
