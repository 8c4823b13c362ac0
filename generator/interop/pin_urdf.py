"""Pinocchio on an original URDF file, for the cross-checks and the benchmarks.

Independent of :mod:`generator.interop.pinocchio` (which builds Pinocchio's model from
ours): the URDF is read by Pinocchio's own parser with a free-flyer root joint,
and our states are mapped onto its coordinates by joint name.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from generator.errors import SpacegenError
from generator.model import Model
from generator.reference import State


class PinURDF:
    """Pinocchio's free-flyer model of a URDF file, matched to an imported model.

    URDF has no gravity: a model read from ``path`` gets the gravity of ``model`` (at its
    default parameters), not Pinocchio's default (0, 0, -9.81).  A ``pin_model`` given
    is used as it is, gravity included."""

    def __init__(self, path: str | Path | None, model: Model, rename: dict[str, str] | None = None,
                 pin_model=None):
        import pinocchio as pin

        self.pin = pin
        if pin_model is None:
            self.pm = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
            value = model.resolver(None)
            self.pm.gravity = pin.Motion(np.array([float(value(g)) for g in model.gravity]), np.zeros(3))
        else:
            self.pm = pin_model
        self.data = self.pm.createData()
        self.model = model
        rename = rename or {}
        ours = {name: k for k, name in enumerate(model.coordinates)}
        self.slots = []  # (our index or None, idx_q, idx_v, nq) per Pinocchio joint after the root
        for jid in range(2, self.pm.njoints):
            jname = self.pm.names[jid]
            jm = self.pm.joints[jid]
            k = ours.get(rename.get(jname, jname))
            if k is None or jm.nv != 1:
                raise SpacegenError(f"{path}: Pinocchio joint '{jname}' ({jm.shortname()}) has no"
                                    f" coordinate in model '{model.name}'")
            self.slots.append((k, jm.idx_q, jm.idx_v, jm.nq))
        if len(self.slots) != model.nq:
            raise SpacegenError(f"{path}: Pinocchio has {len(self.slots)} joints, model '{model.name}'"
                                f" has {model.nq} coordinates")

    def configuration(self, st: State):
        """(q, v, a) of Pinocchio for our state; the root velocity is LOCAL, (v, w) order."""
        pin = self.pin
        R = np.asarray(st.M01, float)[:3, :3]
        q = np.zeros(self.pm.nq)
        v = np.zeros(self.pm.nv)
        a = np.zeros(self.pm.nv)
        q[:3] = st.M01[:3, 3]
        q[3:7] = pin.Quaternion(R).coeffs()
        v[:3], v[3:6] = st.W01[3:], st.W01[:3]
        for k, iq, iv, nq in self.slots:
            if nq == 2:  # continuous joint: (cos, sin)
                q[iq], q[iq + 1] = np.cos(st.q[k]), np.sin(st.q[k])
            else:
                q[iq] = st.q[k]
            v[iv] = st.qd[k]
            a[iv] = st.qdd[k]
        return q, v, a

    def trunk_acc(self, st: State) -> np.ndarray:
        """W01' (w', a) in the trunk frame: rows 0..5 of M(q) a + b = tau with tau_root = 0
        (crba for M, rnea with the root acceleration set to zero for the rest)."""
        pin = self.pin
        q, v, a = self.configuration(st)
        M = pin.crba(self.pm, self.data, q)
        tau0 = pin.rnea(self.pm, self.data, q, v, a)
        Mrr = np.triu(M[:6, :6]) + np.triu(M[:6, :6], 1).T
        a_root = np.linalg.solve(Mrr, -tau0[:6])
        return np.concatenate([a_root[3:], a_root[:3]])


#: Robots of the example-robot-data package used by the cross-checks and benchmarks.
EXAMPLE_ROBOTS = {
    "solo12": "solo_description/robots/solo12.urdf",
    "anymal": "anymal_b_simple_description/robots/anymal.urdf",
    "anymal_c": "anymal_c_simple_description/urdf/anymal.urdf",
    "talos": "talos_data/robots/talos_reduced.urdf",
}


def example_robot(name: str) -> Path:
    """The URDF file of a robot of the example-robot-data package (pip example-robot-data)."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        dist = distribution("example-robot-data")
    except PackageNotFoundError:
        raise SpacegenError("the example-robot-data package is not installed"
                            " (pip install example-robot-data)") from None
    path = Path(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{EXAMPLE_ROBOTS.get(name, name)}"))
    if not path.is_file():
        raise SpacegenError(f"example-robot-data has no {path}")
    return path
