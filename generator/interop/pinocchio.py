"""Build the same body in Pinocchio, the independent library the tests compare with.

Pinocchio (``pin`` on PyPI) is a test dependency; it is imported lazily.
The trunk becomes a free-flyer joint; each joint axis of a body becomes one
Pinocchio joint (a multi-axis joint is a chain of massless intermediate
joints at the same origin); a body without joints is appended to its parent's
Pinocchio joint at its placement.
"""

from __future__ import annotations

import numpy as np

from generator.model import Model, chain
from generator.reference import State


def build(model: Model, p=None):
    """(pin.Model, frame_of) with ``frame_of[i] = (joint id, body-in-joint SE3)``."""
    import pinocchio as pin

    value = model.resolver(p)
    pm = pin.Model()
    pm.name = model.name
    pm.gravity = pin.Motion(np.array(chain.gravity(model, value), float), np.zeros(3))
    frame_of: list[tuple[int, object]] = []
    for i, body in enumerate(model.bodies):
        if i == 0:
            jid = pm.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), body.name + "_root")
            placement = pin.SE3.Identity()
        else:
            parent_jid, parent_pl = frame_of[model.parent_index[i]]
            P = np.asarray(chain.placement(body, value), float)
            placement = parent_pl * pin.SE3(P[:3, :3], P[:3, 3])
            jid = parent_jid
            for joint in body.joints:
                u = np.asarray(chain.joint_axis(joint, value), float)
                jm = (pin.JointModelRevoluteUnaligned(*u) if joint.type == "revolute"
                      else pin.JointModelPrismaticUnaligned(*u))
                jid = pm.addJoint(jid, jm, placement, joint.name)
                placement = pin.SE3.Identity()
        I_G = np.array([[value(v) for v in row] for row in _tensor(body)], float)
        inertia = pin.Inertia(float(value(body.mass)), np.array([value(v) for v in body.com], float), I_G)
        pm.appendBodyToJoint(jid, inertia, placement)
        frame_of.append((jid, placement))
    return pm, frame_of


def _tensor(body):
    ixx, iyy, izz, ixy, iyz, ixz = body.inertia
    return [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]


def configuration(pm, model: Model, state: State):
    """Pinocchio (q, v, a_joints) for a :class:`State`; v is LOCAL, (v, w) order."""
    import pinocchio as pin

    R = np.asarray(state.M01, float)[:3, :3]
    quat = pin.Quaternion(R).coeffs()  # x, y, z, w
    q = np.concatenate([state.M01[:3, 3], quat, state.q])
    v = np.concatenate([state.W01[3:], state.W01[:3], state.qd])
    return q, v, np.asarray(state.qdd, float)


def trunk_acc(model: Model, state: State, built=None) -> np.ndarray:
    """W01' (w', a), trunk frame, from Pinocchio: rows 0..5 of M(q) a + b = tau with tau_root = 0."""
    import pinocchio as pin

    pm, _ = built if built is not None else build(model, state.p)
    data = pm.createData()
    q, v, qdd = configuration(pm, model, state)
    Mq = pin.crba(pm, data, q)
    Mq = np.triu(Mq) + np.triu(Mq, 1).T
    tau0 = pin.rnea(pm, data, q, v, np.concatenate([np.zeros(6), qdd]))
    a_root = np.linalg.solve(Mq[:6, :6], -tau0[:6])
    return np.concatenate([a_root[3:], a_root[:3]])
