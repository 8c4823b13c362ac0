"""Per-body building blocks of the chain, for any scalar type.

Given a :class:`~generator.model.Model` and a value resolver (numbers for the
reference, sympy symbols for the expansion), these return the constant 4x4
matrices of each body: the joint frame placement ``P_i = M_p,j`` (joint frame j
in parent body frame p), each joint's screw ``L`` in its own frame and its
position matrix, and the pseudo-inertia ``J_i`` in the body frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from generator import algebra as A
from generator.model.format import Body, Joint, Model

Resolve = Callable[[Any], Any]


def placement(body: Body, value: Resolve) -> np.ndarray:
    """P_i: 4x4 pose of the joint frame in the parent body frame."""
    R = A.rpy_matrix([value(v) for v in body.rpy])
    return A.pose(R, [value(v) for v in body.xyz])


def joint_axis(joint: Joint, value: Resolve) -> list:
    """Unit 3-vector of the joint axis, in the joint frame."""
    u = [value(v) for v in joint.axis]
    if any(isinstance(v, str) for v in joint.axis):
        n = A.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
        u = [x / n for x in u]
    return u


def joint_screw(joint: Joint, value: Resolve) -> np.ndarray:
    """L of the joint in its own frame (axis through the frame origin, pitch 0)."""
    u = joint_axis(joint, value)
    return A.screw_revolute(u) if joint.type == "revolute" else A.screw_prismatic(u)


def joint_pose(joint: Joint, value: Resolve, q: Any) -> np.ndarray:
    """Position matrix ``expm(L q)`` of the joint at coordinate q (rad or m)."""
    return A.joint_matrix(joint.type, joint_axis(joint, value), q)


def body_inertia(body: Body, value: Resolve) -> np.ndarray:
    """J_i: 4x4 pseudo-inertia of the body about its body frame origin (kg, kg m, kg m^2)."""
    I_G = A.inertia_tensor([value(v) for v in body.inertia])
    return A.pseudo_inertia(value(body.mass), [value(v) for v in body.com], I_G)


def gravity(model: Model, value: Resolve) -> np.ndarray:
    """g_0: gravity in the inertial frame (m/s^2)."""
    return A.array([value(v) for v in model.gravity])


def body_poses(model: Model, value: Resolve, q) -> list[np.ndarray]:
    """M_1i of every body at coordinates ``q``, in the trunk frame 1."""
    M1: list[np.ndarray] = []
    for i, body in enumerate(model.bodies):
        if i == 0:
            M1.append(A.eye(4))
            continue
        M = M1[model.parent_index[i]] @ placement(body, value)
        for joint in body.joints:
            M = M @ joint_pose(joint, value, q[joint.index])
        M1.append(M)
    return M1


def composite_inertia(model: Model, value: Resolve, q) -> np.ndarray:
    """J*: the whole body's pseudo-inertia at ``q``, in the trunk frame."""
    M1 = body_poses(model, value, q)
    return sum(A.tensor_to_frame(M, body_inertia(b, value)) for M, b in zip(M1, model.bodies))


@dataclass(frozen=True)
class MassSummary:
    """The whole body at one pose, in the trunk frame: ``mass`` (kg), centre of mass ``com``
    (3,) (m) and the inertia about it ``inertia`` (3, 3) (kg m^2, symmetric)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def mass_summary(model: Model, p=None, q=None) -> MassSummary:
    """The :class:`MassSummary` of ``model`` at ``q`` (default: the neutral pose, q = 0), with
    the parameters ``p`` (default: their defaults)."""
    J_star = composite_inertia(model, model.resolver(p), np.zeros(model.nq) if q is None else q)
    m, c, I_G = A.inertia_from_pseudo(J_star)
    return MassSummary(float(m), c, 0.5 * (I_G + I_G.T))

