"""The 4x4 matrix algebra of Legnani and Casolo, written once for any scalar.

Every function takes and returns numpy arrays.  Float arrays give the numeric
reference; arrays of ``dtype=object`` holding symengine (or sympy) expressions give the
symbolic expansion.  Structural zeros are the integer literal 0, so the
products they meet vanish and the zero pattern of W, H, L, J, Phi and Gamma
propagates without any simplification pass.

Conventions (see docs/math.md):

* twists and actions are 6-vectors, angular part first: (wx, wy, wz, vx, vy, vz)
  and (tx, ty, tz, fx, fy, fz);
* ``skew3(v)`` is the 3x3 cross-product matrix, ``skew(X) = X - X^T`` (4x4);
* a frame pair is written in the name as Pinocchio writes ``aMb``: ``M01`` is
  the pose of frame 1 in frame 0.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Sequence

import numpy as np

__all__ = [
    "is_symbolic", "array", "eye", "zeros", "sin", "cos", "sqrt",
    "skew3", "unskew3", "skew", "pose", "rotation", "translation", "inv_pose",
    "rot_x", "rot_y", "rot_z", "rot_axis", "rpy_matrix",
    "twist_matrix", "twist_vector", "action_matrix", "action_vector",
    "momentum_matrix", "momentum_vector", "twist_square", "accel_matrix",
    "screw_revolute", "screw_prismatic", "joint_matrix",
    "twist_bracket", "lie_bracket",
    "velocity_to_frame", "tensor_to_frame", "twist_vector_to_frame", "twist_vector_from_frame",
    "action_vector_to_frame", "inertia_tensor", "inertia_entries",
    "pseudo_inertia", "inertia_from_pseudo", "gravity_matrix", "power", "trunk_system_matrix",
]


def is_symbolic(*xs: Any) -> bool:
    """True when any argument (scalar or array) holds a symbolic (symengine or sympy) expression."""
    for x in xs:
        a = np.asarray(x, dtype=object) if not isinstance(x, np.ndarray) else x
        if a.dtype == object:
            for e in a.flat:
                if hasattr(e, "free_symbols"):
                    return True
    return False


def array(rows: Any) -> np.ndarray:
    """An array of the right dtype: float, or object when any entry is symbolic."""
    if isinstance(rows, np.ndarray) and rows.dtype != object:
        return rows.astype(float)
    a = np.array(rows, dtype=object)
    if is_symbolic(a):
        return a
    return a.astype(float)


def eye(n: int, symbolic: bool = False) -> np.ndarray:
    if symbolic:
        out = np.zeros((n, n), dtype=object)
        for i in range(n):
            out[i, i] = 1
        return out
    return np.eye(n)


def zeros(shape: Any, symbolic: bool = False) -> np.ndarray:
    return np.zeros(shape, dtype=object) if symbolic else np.zeros(shape)


def _fn(name: str):
    def f(x):
        if hasattr(x, "free_symbols"):   # sympy or symengine: that library's function
            return getattr(sys.modules[type(x).__module__.partition(".")[0]], name)(x)
        return getattr(math, name)(x)
    f.__name__ = name
    return f


sin = _fn("sin")
cos = _fn("cos")
sqrt = _fn("sqrt")


def skew3(v: Sequence[Any]) -> np.ndarray:
    """3x3 cross-product matrix of the 3-vector v: ``skew3(v) @ x == v x x``."""
    x, y, z = v[0], v[1], v[2]
    return array([[0, -z, y], [z, 0, -x], [-y, x, 0]])


def unskew3(S: np.ndarray) -> np.ndarray:
    """The 3-vector of a 3x3 skew matrix (reads the lower triangle); of a stack (..., 3, 3), the
    stack (..., 3)."""
    return array(np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], axis=-1))


def skew(X: np.ndarray) -> np.ndarray:
    """``X - X^T`` for a square matrix."""
    return X - X.T


def pose(R: np.ndarray, t: Sequence[Any]) -> np.ndarray:
    """4x4 position matrix ``[[R, t], [0 0 0 1]]``; of stacks R (..., 3, 3), t (..., 3), the
    stack (..., 4, 4)."""
    M = zeros(np.shape(R)[:-2] + (4, 4), symbolic=is_symbolic(R, t))
    M[..., :3, :3] = R
    M[..., :3, 3] = t
    M[..., 3, 3] = 1
    return M


def rotation(M: np.ndarray) -> np.ndarray:
    return M[:3, :3]


def translation(M: np.ndarray) -> np.ndarray:
    return M[:3, 3]


def inv_pose(M: np.ndarray) -> np.ndarray:
    """Inverse of a position matrix without division: ``[[R^T, -R^T t], [0, 1]]``; of a stack
    (..., 4, 4), the stack of inverses."""
    Rt = np.swapaxes(M[..., :3, :3], -1, -2)
    return pose(Rt, -(Rt @ M[..., :3, 3:])[..., 0])


def rot_x(a: Any) -> np.ndarray:
    c, s = cos(a), sin(a)
    return array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: Any) -> np.ndarray:
    c, s = cos(a), sin(a)
    return array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: Any) -> np.ndarray:
    c, s = cos(a), sin(a)
    return array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_axis(u: Sequence[Any], a: Any) -> np.ndarray:
    """Rotation by angle a (rad) about the unit vector u (Rodrigues).

    Principal axes give the sparse elementary rotations exactly.
    """
    key = tuple(u)
    for axis, f in (((1, 0, 0), rot_x), ((0, 1, 0), rot_y), ((0, 0, 1), rot_z)):
        if key == axis:
            return f(a)
    K = skew3(u)
    return eye(3, is_symbolic(K, a)) + K * sin(a) + (K @ K) * (1 - cos(a))   # array first: numpy's product


def rpy_matrix(rpy: Sequence[Any]) -> np.ndarray:
    """URDF roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    out = eye(3, is_symbolic(rpy))
    for f, a in ((rot_z, y), (rot_y, p), (rot_x, r)):
        if not (not is_symbolic(a) and float(a) == 0.0):
            out = out @ f(a)
    return out


def twist_matrix(w: Sequence[Any]) -> np.ndarray:
    """W (or L, or W') from the 6-vector (wx wy wz vx vy vz)."""
    W = zeros((4, 4), symbolic=is_symbolic(w))
    W[:3, :3] = skew3(w[:3])
    W[:3, 3] = w[3:6]
    return W


def twist_vector(W: np.ndarray) -> np.ndarray:
    """The 6-vector (w, v) of a velocity-like matrix (W, L, W')."""
    return np.concatenate([unskew3(W[:3, :3]), W[:3, 3]])


def action_matrix(phi: Sequence[Any]) -> np.ndarray:
    """Phi from the action (tx ty tz fx fy fz): ``[[skew3(t), f], [-f^T, 0]]``."""
    P = zeros((4, 4), symbolic=is_symbolic(phi))
    P[:3, :3] = skew3(phi[:3])
    P[:3, 3] = phi[3:6]
    P[3, :3] = [-phi[3], -phi[4], -phi[5]]
    return P


def action_vector(P: np.ndarray) -> np.ndarray:
    """The 6-vector (t, f) of an action or momentum matrix."""
    return np.concatenate([unskew3(P[:3, :3]), P[:3, 3]])


momentum_matrix = action_matrix
momentum_vector = action_vector


def twist_square(W: np.ndarray) -> np.ndarray:
    """``W @ W`` from its structure: ``[[skew3(w)^2, skew3(w) v], [0, 0]]``."""
    S = W[:3, :3]
    out = zeros((4, 4), symbolic=is_symbolic(W))
    out[:3, :3] = S @ S
    out[:3, 3] = S @ W[:3, 3]
    return out


def accel_matrix(dW: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``H = W' + W^2`` from the twist derivative matrix and the twist matrix."""
    return dW + twist_square(W)


def screw_revolute(u: Sequence[Any], P: Sequence[Any] = (0, 0, 0), pitch: Any = 0) -> np.ndarray:
    """L of a screw axis of unit direction u through point P: ``b = -skew3(u) P + pitch u``."""
    u = array(u)
    b = -(skew3(u) @ array(P)) + pitch * u
    return twist_matrix(np.concatenate([u, b]))


def screw_prismatic(u: Sequence[Any]) -> np.ndarray:
    """L of a translation along the unit vector u: ``[[0, u], [0, 0]]``."""
    return twist_matrix(np.concatenate([array([0, 0, 0]), array(u)]))


def joint_matrix(kind: str, u: Sequence[Any], q: Any) -> np.ndarray:
    """Position matrix of a one-axis joint about/along u at coordinate q.

    Equals ``expm(L q)`` for the joint's screw L through the frame origin.
    """
    if kind == "revolute":
        return pose(rot_axis(u, q), [0, 0, 0])
    if kind == "prismatic":
        return pose(eye(3, is_symbolic(u, q)), [u[0] * q, u[1] * q, u[2] * q])
    raise ValueError(f"unknown joint type {kind!r}")


def twist_bracket(a: Sequence[Any], b: Sequence[Any]) -> np.ndarray:
    """The twist of the Lie bracket ``[A, B] = A B - B A`` of the twists a, b (w then v):
    ``(w_a x w_b, w_a x v_b - w_b x v_a)``."""
    dtype = object if is_symbolic(a, b) else float
    wa, va = np.array(a[:3], dtype=dtype), np.array(a[3:6], dtype=dtype)
    wb, vb = np.array(b[:3], dtype=dtype), np.array(b[3:6], dtype=dtype)
    return np.concatenate([np.cross(wa, wb), np.cross(wa, vb) - np.cross(wb, va)])


def lie_bracket(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``[X, Y] = X Y - Y X`` of two velocity-like matrices, through :func:`twist_bracket`."""
    return twist_matrix(twist_bracket(twist_vector(X), twist_vector(Y)))


def velocity_to_frame(M_rs: np.ndarray, X_s: np.ndarray) -> np.ndarray:
    """W, H or L from frame s to frame r: ``M_rs X M_rs^-1``."""
    return M_rs @ X_s @ inv_pose(M_rs)


def twist_vector_to_frame(M_rs: np.ndarray, w: Sequence[Any]) -> np.ndarray:
    """The 6-vector of ``M_rs W(s) M_rs^-1`` from its blocks, without the 4x4 products:
    ``w(r) = R w``, ``v(r) = R v + t x (R w)``."""
    R, t = M_rs[:3, :3], M_rs[:3, 3]
    w_r = R @ array(w[:3])
    return np.concatenate([w_r, R @ array(w[3:6]) + np.cross(t, w_r)])


def twist_vector_from_frame(M_rs: np.ndarray, w_r: Sequence[Any]) -> np.ndarray:
    """The inverse of :func:`twist_vector_to_frame`: the 6-vector of
    ``M_rs^-1 W(r) M_rs``, ``w(s) = R^T w``, ``v(s) = R^T (v + w x t)``."""
    R, t = M_rs[:3, :3], M_rs[:3, 3]
    w = array(w_r[:3])
    return np.concatenate([R.T @ w, R.T @ (array(w_r[3:6]) + np.cross(w, t))])


def action_vector_to_frame(M_rs: np.ndarray, phi: Sequence[Any]) -> np.ndarray:
    """The 6-vector of ``M_rs Phi(s) M_rs^T`` (actions, momenta) from its blocks:
    ``f(r) = R f``, ``tau(r) = R tau + t x f(r)``."""
    R, t = M_rs[:3, :3], M_rs[:3, 3]
    f_r = R @ array(phi[3:6])
    return np.concatenate([R @ array(phi[:3]) + np.cross(t, f_r), f_r])


def tensor_to_frame(M_rs: np.ndarray, X_s: np.ndarray) -> np.ndarray:
    """J, Phi or Gamma from frame s to frame r: ``M_rs X M_rs^T``."""
    return M_rs @ X_s @ M_rs.T


def inertia_tensor(entries: Sequence[Any]) -> np.ndarray:
    """3x3 tensor from (Ixx, Iyy, Izz, Ixy, Iyz, Ixz), URDF sign convention."""
    ixx, iyy, izz, ixy, iyz, ixz = entries
    return array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def inertia_entries(I: np.ndarray) -> np.ndarray:
    """(Ixx, Iyy, Izz, Ixy, Iyz, Ixz) of a 3x3 inertia tensor."""
    return array([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[1, 2], I[0, 2]])


def pseudo_inertia(m: Any, c: Sequence[Any], I_G: np.ndarray) -> np.ndarray:
    """J about the frame origin from mass m (kg), centre of mass c (m) and the
    3x3 inertia tensor I_G (kg m^2) about the centre of mass, same axes.

    ``J = [[E, m c], [m c^T, m]]`` with ``E = ∫ x x^T dm = tr(I_O)/2 - I_O`` and
    ``I_O = I_G + m (|c|^2 1 - c c^T)``.
    """
    c = array(c)
    sym = is_symbolic(m, c, I_G)
    one = eye(3, sym)
    I_O = I_G + m * ((c @ c) * one - np.outer(c, c))
    E = (I_O[0, 0] + I_O[1, 1] + I_O[2, 2]) / 2 * one - I_O
    J = zeros((4, 4), symbolic=sym)
    J[:3, :3] = E
    J[:3, 3] = m * c
    J[3, :3] = m * c
    J[3, 3] = m
    return J


def inertia_from_pseudo(J: np.ndarray):
    """(m, c, I_G) from a pseudo-inertia matrix: the inverse of :func:`pseudo_inertia`."""
    m = J[3, 3]
    mc = J[:3, 3]
    c = mc / m
    E = J[:3, :3]
    E_G = E - np.outer(mc, mc) / m
    one = eye(3, is_symbolic(J))
    I_G = (E_G[0, 0] + E_G[1, 1] + E_G[2, 2]) * one - E_G
    return m, c, I_G


def gravity_matrix(g: Sequence[Any]) -> np.ndarray:
    """H_g = [[0, g], [0, 0]]: the acceleration matrix of a uniform gravity field g (m/s^2)."""
    return twist_matrix(np.concatenate([array([0, 0, 0]), array(g)]))


def power(W: np.ndarray, Phi: np.ndarray) -> Any:
    """``W ⊙ Phi = w·t + v·f`` (W), the power of action Phi on twist W."""
    w, v = twist_vector(W)[:3], W[:3, 3]
    t, f = action_vector(Phi)[:3], Phi[:3, 3]
    return w @ t + v @ f


def trunk_system_matrix(J_star: np.ndarray) -> np.ndarray:
    """The (6, 6) matrix A with ``action_vector(skew(W' J*)) = A (w', a)``:
    ``[[I_O, skew3(m c)], [-skew3(m c), m 1]]`` with ``I_O = tr(E) 1 - E``."""
    E = J_star[:3, :3]
    tr = E[0, 0] + E[1, 1] + E[2, 2]
    S = skew3(J_star[:3, 3])
    out = zeros((6, 6), symbolic=is_symbolic(J_star))
    out[:3, :3] = -E
    out[:3, 3:] = S
    out[3:, :3] = -S
    for r in range(3):
        out[r, r] = tr - E[r, r]
        out[3 + r, 3 + r] = J_star[3, 3]
    return out
