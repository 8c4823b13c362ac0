"""The numeric reference: the chain recursion of docs/math.md, literally, in numpy.

Everything is written in the trunk frame 1 as in docs/math.md ("The
free-flying trunk") and evaluated with float
arrays through the same :mod:`generator.algebra` as the symbolic expansion.
It is deliberately plain: it is what the generated code is checked against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from generator import algebra as A
from generator.errors import SpacegenError
from generator.model import Model, chain


@dataclass
class State:
    """One state of the free-flying chain.

    M01: (4, 4) trunk pose in the inertial frame.  W01: (6,) trunk twist
    (wx wy wz vx vy vz) in the trunk frame, rad/s and m/s.  q, qd, qdd: (nq,)
    joint coordinates and their rates, model order.  p: (np,) parameter values,
    model order (None: the defaults).
    """

    M01: np.ndarray
    W01: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    p: np.ndarray | None = None

    @classmethod
    def neutral(cls, model: Model) -> "State":
        z = np.zeros(model.nq)
        return cls(np.eye(4), np.zeros(6), z, z.copy(), z.copy(), model.default_parameters())


@dataclass
class Result:
    """Everything the generated functions compute, from one :class:`State`.

    Per body i (model order), all (4, 4) and in the trunk frame 1:
    ``M1i`` pose, ``W1i`` velocity and ``H1i`` acceleration relative to the
    trunk, ``J1i`` pseudo-inertia.  ``M0i``: poses in the inertial frame.
    """

    M1i: list[np.ndarray]
    W1i: list[np.ndarray]
    H1i: list[np.ndarray]
    J1i: list[np.ndarray]
    M0i: list[np.ndarray]
    J_star: np.ndarray
    """(4, 4) composite pseudo-inertia J* = Σ J_i(1), trunk frame."""
    Gamma: np.ndarray
    """(4, 4) whole-body momentum matrix in the inertial frame, about its origin."""
    h: np.ndarray
    """(3,) angular momentum about the inertial origin, kg m^2/s."""
    p_lin: np.ndarray
    """(3,) linear momentum, kg m/s."""
    h_com: np.ndarray
    """(3,) angular momentum about the whole-body centre of mass, inertial axes."""
    com: np.ndarray
    """(3,) whole-body centre of mass, inertial frame, m."""
    com_vel: np.ndarray
    """(3,) its velocity, inertial frame, m/s."""
    system: np.ndarray
    """(6, 6) symmetric matrix of the trunk system, unknowns (w', a)."""
    rhs: np.ndarray
    """(6,) right-hand side (t*, f*) of the trunk system."""
    dW01: np.ndarray
    """(6,) trunk acceleration W01' (w' then a) in the trunk frame."""
    mass: float = field(default=0.0)


def gravity_in_trunk(M01: np.ndarray, g0: np.ndarray) -> np.ndarray:
    """g_1 = R_01^T g_0."""
    return M01[:3, :3].T @ g0


_CONSTANTS: dict = {}
"""(id(model), p) -> (model, the chain's constant matrices): models are frozen, and the
model is kept with its entry so that its id is not reused."""


def _constants(model: Model, p) -> tuple[list, list, list, list]:
    """Placements P_i, joint screws L (joint frame), joint axes and pseudo-inertias J_i of
    every body at parameters ``p``: what the recursion reads that the state does not change."""
    key = (id(model), None if p is None else np.asarray(p, dtype=float).tobytes())
    hit = _CONSTANTS.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    value = model.resolver(p)
    consts = ([chain.placement(b, value) if i else None for i, b in enumerate(model.bodies)],
              [[chain.joint_screw(j, value) for j in b.joints] for b in model.bodies],
              [[chain.joint_axis(j, value) for j in b.joints] for b in model.bodies],
              [chain.body_inertia(b, value) for b in model.bodies])
    if len(_CONSTANTS) >= 16:
        _CONSTANTS.clear()
    _CONSTANTS[key] = (model, consts)
    return consts


def kinematics(model: Model, q, qd, qdd, p=None):
    """M_1i, W_1i, H_1i and J_i(1) of every body, in the trunk frame 1."""
    placements, screws, axes, inertias = _constants(model, p)
    n = len(model.bodies)
    M1 = [None] * n
    W1 = [None] * n
    H1 = [None] * n
    J1 = [None] * n
    for i, body in enumerate(model.bodies):
        if i == 0:
            M, W, H = np.eye(4), np.zeros((4, 4)), np.zeros((4, 4))
        else:
            k = model.parent_index[i]
            M = M1[k] @ placements[i]
            W, H = W1[k].copy(), H1[k].copy()
            for joint, L_j, u in zip(body.joints, screws[i], axes[i]):
                L = A.velocity_to_frame(M, L_j)
                j = joint.index
                H = H + L * qdd[j] + (L @ L) * qd[j] ** 2 + 2.0 * (W @ L) * qd[j]
                W = W + L * qd[j]
                M = M @ A.joint_matrix(joint.type, u, q[j])
        M1[i], W1[i], H1[i] = M, W, H
        J1[i] = A.tensor_to_frame(M, inertias[i])
    return M1, W1, H1, J1


def _checked(x, shape: tuple, what: str) -> np.ndarray:
    """x as floats of ``shape``: as given, or any layout of that many values (a column
    vector, 16 row-major values for a 4x4); None for no values."""
    a = np.zeros(shape) if x is None and 0 in shape else np.asarray(x)
    if a.dtype.kind not in "iuf" or a.size != int(np.prod(shape)) or (a.ndim > 1 and a.shape != shape
                                                                     and sorted(a.shape)[:-1] != [1] * (a.ndim - 1)):
        raise SpacegenError(f"State.{what}: expected real numbers of shape {shape}, got"
                            f" {a.dtype} of shape {a.shape}")
    return a.astype(float).reshape(shape)


def evaluate(model: Model, state: State) -> Result:
    """All reference quantities at one state (see :class:`Result`); the state's arrays must
    have the model's sizes (a SpacegenError otherwise)."""
    nq = (model.nq,)
    p = model.default_parameters() if state.p is None else _checked(state.p, (model.n_params,), "p")
    value = model.resolver(p)
    q, qd, qdd = (_checked(x, nq, n) for x, n in ((state.q, "q"), (state.qd, "qd"), (state.qdd, "qdd")))
    M01 = _checked(state.M01, (4, 4), "M01")
    W01v = _checked(state.W01, (6,), "W01")
    M1, W1, H1, J1 = kinematics(model, q, qd, qdd, p)

    W01 = A.twist_matrix(W01v)
    J_star = sum(J1)
    g1 = gravity_in_trunk(M01, chain.gravity(model, value))
    Hg = A.gravity_matrix(g1)
    bias = np.zeros((4, 4))
    for Hi, Wi, Ji in zip(H1, W1, J1):
        H_tilde = W01 @ W01 + Hi + 2.0 * W01 @ Wi
        bias += A.skew(H_tilde @ Ji)
    Phi_star = A.skew(Hg @ J_star) - bias
    system = A.trunk_system_matrix(J_star)
    rhs = A.action_vector(Phi_star)
    dW01 = solve_trunk_system(system, rhs)

    Gamma1 = sum(A.skew((W01 + Wi) @ Ji) for Wi, Ji in zip(W1, J1))
    Gamma = A.tensor_to_frame(M01, Gamma1)
    h, p_lin = A.action_vector(Gamma)[:3], A.action_vector(Gamma)[3:]
    m = J_star[3, 3]
    com = (M01 @ np.append(J_star[:3, 3] / m, 1.0))[:3]
    com_vel = p_lin / m
    h_com = h - np.cross(com, p_lin)
    M0 = [M01 @ Mi for Mi in M1]
    return Result(M1, W1, H1, J1, M0, J_star, Gamma, h, p_lin, h_com, com, com_vel,
                  system, rhs, dW01, float(m))


def solve_trunk_system(system: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """(w', a) from the 6x6 trunk system, equilibrated first: its blocks are in kg m^2 and
    kg, so the unknown a and the force rows are scaled by a length s (s^2 = tr(I_O) / 3m),
    which keeps LAPACK's pivoting from mixing units (on a hand of a few cm the unscaled
    solve left 1e-12 of noise in w' where gravity alone acts, and the answer is 0)."""
    s = math.sqrt(np.trace(system[:3, :3]) / np.trace(system[3:, 3:]))
    d = np.array([1.0, 1.0, 1.0, s, s, s])
    return d * np.linalg.solve(system * np.outer(d, d), d * rhs)


def trunk_acc(model: Model, M01, W01, q, qd, qdd, p=None) -> np.ndarray:
    """W01' (6,), trunk frame: shorthand for ``evaluate(...).dW01``."""
    return evaluate(model, State(np.asarray(M01), np.asarray(W01), q, qd, qdd, p)).dW01


@dataclass(frozen=True)
class ScrewAxis:
    """The instantaneous screw axes of twist matrices W (..., 4, 4), docs/math.md's kinematic
    analysis, in W's frame; every field has W's leading dimensions.

    kind: 1 rotation (``|w| >= omega_min``), 2 translation (else ``|v| >= v_min``), 0
    undefined: the statuses of the generated ``isa``.  direction: (..., 3) U, ``w/|w|`` or
    ``v/|v|``.  point: (..., 3) ``P = U x B`` with ``B = v/|w|``, the point of the axis nearest
    the origin (m).  pitch: ``U.B`` (m/rad), inf for a translation.  L: (..., 4, 4) ``W/|w|``
    or ``W/|v|``.  Each is NaN where the kind leaves it undefined.  angular_speed ``|w|``
    (rad/s), speed ``|v|`` (m/s, the point at the origin).
    """

    kind: np.ndarray
    direction: np.ndarray
    point: np.ndarray
    pitch: np.ndarray
    angular_speed: np.ndarray
    speed: np.ndarray
    L: np.ndarray

    def isa_output(self) -> tuple[int, np.ndarray]:
        """The status and the 8 outputs (U, P, pitch, |w|) of the generated ``isa``, for one W."""
        return int(self.kind), np.concatenate([self.direction, self.point, [self.pitch, self.angular_speed]])


def screw_axis(W: np.ndarray, omega_min: float, v_min: float) -> ScrewAxis:
    """The :class:`ScrewAxis` of the twist matrices W (..., 4, 4) (rad/s, m/s)."""
    W = np.asarray(W, float)
    w, v = A.unskew3(W[..., :3, :3]), W[..., :3, 3]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        wn, vn = np.linalg.norm(w, axis=-1), np.linalg.norm(v, axis=-1)
        rot = (wn >= omega_min) & (wn > 0)
        tra = ~rot & (vn >= v_min) & (vn > 0)
        direction = np.full(w.shape, np.nan)
        point = np.full(w.shape, np.nan)
        pitch = np.full(wn.shape, np.nan)
        L = np.full(W.shape, np.nan)
        U, B = w[rot] / wn[rot, None], v[rot] / wn[rot, None]
        direction[rot], point[rot], pitch[rot] = U, np.cross(U, B), np.sum(U * B, axis=-1)
        L[rot] = W[rot] / wn[rot, None, None]
        direction[tra], pitch[tra] = v[tra] / vn[tra, None], math.inf
        L[tra] = W[tra] / vn[tra, None, None]
    return ScrewAxis(np.where(rot, 1, np.where(tra, 2, 0)), direction, point, pitch, wn, vn, L)


def random_state(model: Model, rng: np.random.Generator, p_spread: float = 0.0) -> State:
    """A seeded random state: random rotation and position, twist, q, qd, qdd.

    ``p_spread`` > 0 perturbs every parameter by a relative factor in
    [1 - p_spread, 1 + p_spread].
    """
    from scipy.spatial.transform import Rotation
    R = Rotation.random(random_state=rng).as_matrix()
    M01 = A.pose(R, rng.normal(size=3))
    nq = model.nq
    p = model.default_parameters()
    if p_spread:
        p = p * (1.0 + p_spread * rng.uniform(-1, 1, size=p.shape))
    return State(M01, rng.normal(size=6), rng.uniform(-np.pi, np.pi, nq),
                 rng.normal(size=nq) * 2.0, rng.normal(size=nq) * 5.0, p)
