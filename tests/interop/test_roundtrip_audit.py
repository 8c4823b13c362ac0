"""Audit of spacegen export / import: round trips and the exported files in Pinocchio and biorbd.

Expected values come from the ORIGINAL model's numeric reference, or from Pinocchio
(crba, rnea, centerOfMass on the exported URDF, read by Pinocchio's own parser) and biorbd
(CoM, mass, ForwardDynamicsFreeFloatingBase on the exported bioMod), with the states mapped
here with scipy's rotations.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from generator import reference
from generator.cli import main as cli
from generator.interop.biorbd import biorbd_forward_dynamics
from generator.interop.formats import export_model, import_file
from generator.model import load_model, load_model_text
from generator.model.load import model_from_dict
from generator.model.random_tree import random_model_dict

TOL = 1e-12

HAND = """
name = "hand"
gravity = [0.0, 0.0, -9.81]
[parameters]
L = 0.4
m2 = 2.5
ax = 0.3
r0 = 0.2
[[body]]
name = "trunk"
mass = 10.0
com = [0.1, 0.0, "r0"]
inertia = [1.0, 1.2, 0.9, 0.05, -0.02, 0.03]
[[body]]
name = "arm"
parent = "trunk"
xyz = [0.0, "L", 0.3]
rpy = ["r0", -0.4, 1.0]
joints = [ { name = "a1", type = "revolute", axis = "-x" },
           { name = "a2", type = "prismatic", axis = "y" },
           { name = "a3", type = "revolute", axis = "x" },
           { name = "a4", type = "revolute", axis = "x" },
           { name = "a5", type = "prismatic", axis = ["ax", 1.0, 0.0] },
           { name = "a6", type = "revolute", axis = "-z" } ]
mass = "m2"
com = [0.0, 0.1, -0.25]
inertia = [0.08, 0.07, 0.04, 0.01, 0.002, -0.003]
[[body]]
name = "hand"
parent = "arm"
xyz = [0.0, 0.0, "L"]
joints = [ { name = "w", type = "revolute", axis = [0.0, 0.6, 0.8] } ]
mass = 0.5
com = [0.0, 0.0, -0.05]
inertia = [0.001, 0.0012, 0.0005, 0.0001, 0.0, 0.0]
[[body]]
name = "root"
parent = "trunk"
xyz = [0.2, 0.0, 0.0]
rpy = [0.0, 1.2, -0.3]
mass = 0.5
com = [0.0, 0.03, -0.05]
inertia = [0.001, 0.001, 0.0005, 0.0, 0.0, 0.0]
"""


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def models():
    """(id, model) with default gravity, so that a URDF (which has none) keeps the dynamics."""
    out = [("hand", load_model_text(HAND, "hand.toml")), ("gymnast", load_model("gymnast"))]
    for seed in range(4):
        d = random_model_dict(8100 + seed, 4 + 2 * seed, parametric=seed % 2 == 0)
        d["gravity"] = [0.0, 0.0, -9.81]
        out.append((f"random{seed}", model_from_dict(d, source=f"<random {seed}>")))
    return out


MODELS = models()
SUFFIX = {"urdf": ".urdf", "biomod": ".bioMod"}


def exported(model, fmt, tmp_path, seq=None):
    text, warnings = export_model(model, fmt, seq)
    path = tmp_path / f"{model.name}{SUFFIX[fmt]}"
    path.write_text(text)
    if model.parameters:
        assert "written at their default values" in warnings[0]
    return path


@pytest.mark.parametrize("fmt", ["urdf", "biomod"])
@pytest.mark.parametrize("label, model", MODELS, ids=[m[0] for m in MODELS])
def test_export_then_import_keeps_the_dynamics(tmp_path, fmt, label, model):
    back = import_file(str(exported(model, fmt, tmp_path)), fmt).model
    assert back.coordinates == model.coordinates
    assert back.parameters == ()
    assert len(back.bodies) == len(model.bodies)
    rng = np.random.default_rng(5)
    for _ in range(3):
        st = reference.random_state(model, rng)
        st.p = None
        a, b = reference.evaluate(model, st), reference.evaluate(back, st)
        for x, y, what in ((a.dW01, b.dW01, "trunk_acc"), (a.J_star, b.J_star, "J*"), (a.h, b.h, "h"),
                           (a.p_lin, b.p_lin, "p"), (a.com, b.com, "com")):
            assert rel(y, x) < TOL, what
        for Ma, Mb in zip(a.M0i, b.M0i):
            assert rel(Mb, Ma) < TOL


def _pin_state(pm, model, st):
    q, v, a = np.zeros(pm.nq), np.zeros(pm.nv), np.zeros(pm.nv)
    q[:3] = st.M01[:3, 3]
    q[3:7] = Rotation.from_matrix(st.M01[:3, :3]).as_quat()   # x, y, z, w as Pinocchio
    v[:3], v[3:6] = st.W01[3:], st.W01[:3]                     # LOCAL (v, w)
    idx = {c: k for k, c in enumerate(model.coordinates)}
    for jid in range(2, pm.njoints):
        jm, k = pm.joints[jid], idx[pm.names[jid]]
        if jm.nq == 2:
            q[jm.idx_q], q[jm.idx_q + 1] = np.cos(st.q[k]), np.sin(st.q[k])
        else:
            q[jm.idx_q] = st.q[k]
        v[jm.idx_v], a[jm.idx_v] = st.qd[k], st.qdd[k]
    return q, v, a


@pytest.mark.parametrize("label, model", MODELS, ids=[m[0] for m in MODELS])
def test_exported_urdf_in_pinocchio(tmp_path, label, model):
    import pinocchio as pin
    pm = pin.buildModelFromUrdf(str(exported(model, "urdf", tmp_path)), pin.JointModelFreeFlyer())
    data = pm.createData()
    assert pm.nv == 6 + model.nq
    rng = np.random.default_rng(6)
    for _ in range(3):
        st = reference.random_state(model, rng)
        st.p = None
        r = reference.evaluate(model, st)
        q, v, a = _pin_state(pm, model, st)
        M = pin.crba(pm, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        tau = pin.rnea(pm, data, q, v, a)
        acc = np.linalg.solve(M[:6, :6], -tau[:6])
        assert rel(np.concatenate([acc[3:], acc[:3]]), r.dW01) < 1e-11
        assert rel(pin.centerOfMass(pm, data, q, v), r.com) < 1e-11
        assert rel(data.vcom[0], r.com_vel) < 1e-11
        assert abs(pin.computeTotalMass(pm) - r.mass) < 1e-12 * r.mass


def _euler_rates(seq, angles):
    """E with w_body = E (a', b', c') for R = R_i(a) R_j(b) R_k(c) (rotating axes)."""
    i, j, k = seq
    Rj = Rotation.from_euler(j, angles[1]).as_matrix()
    Rk = Rotation.from_euler(k, angles[2]).as_matrix()
    e = {c: np.eye(3)[n] for n, c in enumerate("xyz")}
    return np.column_stack([Rk.T @ Rj.T @ e[i], Rk.T @ e[j], e[k]])


@pytest.mark.parametrize("seq", ["xyz", "yxz", "zyx"])
@pytest.mark.parametrize("label, model", MODELS, ids=[m[0] for m in MODELS])
def test_exported_biomod_in_biorbd(tmp_path, seq, label, model):
    """biorbd (biorbd_casadi, the test extra's build, through generator.interop.biorbd's
    bridge) on the exported bioMod: the CoM, the mass and the free-floating base's
    acceleration at rest against the numeric reference."""
    import biorbd_casadi  # noqa: F401
    import casadi as ca
    fd, bm = biorbd_forward_dynamics(exported(model, "biomod", tmp_path, seq))
    assert bm.nbQ() == 6 + model.nq
    Qs = ca.MX.sym("Q", bm.nbQ())
    com = ca.Function("com", [Qs], [bm.CoM(Qs).to_mx()])
    mass = float(ca.evalf(bm.mass().to_mx()))
    rng = np.random.default_rng(7)
    n = 0
    while n < 3:
        st = reference.random_state(model, rng)
        st.p = None
        st.W01[:], st.qd[:], st.qdd[:] = 0.0, 0.0, 0.0       # at rest: gravity and inertia only
        angles = Rotation.from_matrix(st.M01[:3, :3]).as_euler(seq.upper())
        if abs(np.cos(angles[1])) < 0.2:
            continue
        n += 1
        r = reference.evaluate(model, st)
        Q = np.concatenate([st.M01[:3, 3], angles, st.q])
        assert rel(np.asarray(com(Q)).ravel(), r.com) < 1e-11
        assert abs(mass - r.mass) < 1e-12 * r.mass
        qdd = np.asarray(fd(Q, np.zeros(bm.nbQ()), np.zeros(model.nq))).ravel()
        ours = np.concatenate([_euler_rates(seq, angles) @ qdd[3:6], st.M01[:3, :3].T @ qdd[:3]])
        assert rel(ours, r.dW01) < 1e-10


# ----------------------------------------------------------------------------- bad input

BAD_EXPORTS = [
    (["--format", "obj", "-o", "{out}"],
     ("spacegen: error: export: argument --format: invalid choice: 'obj' (choose from 'urdf', 'biomod')"
      " (see spacegen export -h)\n")),
    (["-o", "{tmp}/model.obj"],
     ("spacegen: error: {tmp}/model.obj: cannot tell the output format from the suffix '.obj':"
      " give --format (urdf|biomod)\n")),
    (["--format", "urdf", "-o", "{tmp}/nofolder/m.urdf"],
     ("spacegen: error: {tmp}/nofolder/m.urdf: the folder {tmp}/nofolder does not exist;"
      " nothing was written\n")),
    (["--format", "urdf", "-o", "{model}"],
     "spacegen: error: {model}: is the input {model}; write the output to another file\n"),
    (["--format", "biomod", "--root-rotations", "xyx", "-o", "{out}"],
     ("spacegen: error: root rotation sequence 'xyx': give three different axes, one of xyz, xzy, yxz,"
      " yzx, zxy, zyx\n")),
]


@pytest.mark.parametrize("argv, message", BAD_EXPORTS)
def test_bad_export_input(tmp_path, capsys, argv, message):
    model = tmp_path / "hand.toml"
    model.write_text(HAND)
    out = tmp_path / "out.urdf"
    out.write_bytes(b"existing\n")
    fill = {"tmp": tmp_path, "model": model, "out": out}
    try:
        rc = cli(["export", str(model), *(a.format(**fill) for a in argv)])
    except SystemExit as e:          # argparse's own errors
        rc = e.code
    assert rc == 2
    assert capsys.readouterr().err == message.format(**fill)
    assert out.read_bytes() == b"existing\n" and model.read_text() == HAND
    assert not (tmp_path / "nofolder").exists() and not (tmp_path / "model.obj").exists()

