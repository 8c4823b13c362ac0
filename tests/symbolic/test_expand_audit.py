"""Audit of the symbolic stage on unusual but valid models, through the generated C.

The model below gathers what the bundled and random models rarely combine: parameters in
the placement (xyz and rpy, so sin and cos of parameters), in non-unit and oblique axes,
in masses, centres of mass, inertias and gravity; runs of joints about and along one axis
(merged by the expansion) next to single ones; negative principal axes; a body fixed
between two moving ones; a prismatic joint that zero-length segments put at the same
origin as a revolute one; a body whose inertia has every off-diagonal entry, away from
its centre of mass.  The generated functions are checked against Pinocchio (independent
of the expansion and of the reference), against the expansion evaluated in 200-bit
arithmetic, and against the invariants of free flight; the simplifier against the
program it was given; the generation against itself under other hash seeds.
"""

import copy
import os
import random
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
import symengine as se

from generator import build, reference
from generator.interop import pinocchio as gp
from generator.model.load import model_from_dict
from generator.pipeline import generate
from generator.symbolic.expand import expand
from generator.symbolic.program import Array, Function, input_array
from generator.symbolic.simplify import STAGES, _stages
from tests.conftest import ROOT, rel

OFF = [0.02, 0.03, 0.04, 0.001, 0.002, 0.003]


def _body(name, parent=None, joints=(), **kw):
    b = {"name": name, "mass": kw.pop("mass", 1.5), "com": kw.pop("com", ["cz", 0.1, 0.05]),
         "inertia": kw.pop("inertia", OFF)}
    if parent:
        b["parent"] = parent
    if joints:
        b["joints"] = [{"name": n, "type": t, "axis": a} for n, t, a in joints]
    b.update(kw)
    return b


MODEL = {
    "name": "audit",
    "gravity": ["gx", 0.5, "gz"],
    "parameters": {"gx": 0.3, "gz": -9.81, "r1": 0.4, "y1": -1.2, "ax": 0.7, "m2": 2.0, "cz": -0.2,
                   "ixx": 0.05, "ixy": 0.004, "L": 0.35, "mp": 0.5},
    "body": [
        _body("trunk", mass=8.0, com=[0.01, "cz", 0.0], inertia=[0.2, 0.3, 0.25, "ixy", 0.0, 0.01]),
        _body("a", "trunk", [("j1", "revolute", ["ax", 0.0, 0.0]), ("j2", "revolute", ["ax", 0.0, 0.0]),
                             ("j3", "prismatic", [0.0, "ax", 1.0]), ("j4", "revolute", "y")],
              xyz=["L", 0.1, 0.0], rpy=["r1", 0.3, "y1"], mass="m2", com=[0.0, 0.0, "cz"],
              inertia=["ixx", 0.06, 0.02, "ixy", 0.0, 0.0]),
        _body("fixed", "a", xyz=[0.0, 0.0, "L"], rpy=[0.0, "r1", 0.0], mass=0.5, com=[0.1, 0.0, 0.0],
              inertia=[0.01, 0.01, 0.01, 0.0, 0.0, 0.0]),
        _body("b", "fixed", [("k1", "prismatic", "-z"), ("k2", "prismatic", "-z"), ("k3", "revolute", "-x"),
                             ("k4", "revolute", [1.0, 1.0, 1.0]), ("k5", "revolute", [2.0, 2.0, 2.0])],
              xyz=[0.0, "L", 0.0], rpy=["y1", 0.0, "r1"]),
        _body("c", "trunk", [("s1", "prismatic", [3.0, 0.0, 4.0]), ("s2", "revolute", [3.0, 0.0, 4.0])],
              mass="mp", com=[0.0, 0.0, 0.0], inertia=[0.01, 0.02, 0.015, 0.0, 0.0, 0.001]),
        _body("d", "c", [("t1", "revolute", "z")], xyz=[0.0, 0.0, 0.0], com=[0.3, -0.1, 0.2]),
    ],
}


@pytest.fixture(scope="module")
def audit(tmp_path_factory):
    """(model, generated, compiled C), the C built in a temporary cache."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SPACEGEN_CACHE", str(tmp_path_factory.mktemp("cache")))
        model = model_from_dict(copy.deepcopy(MODEL))
        gen = generate(model, casadi=False, selftest=False, parallel=False)
        cm, ci = build.load_with_integrators(model, gen.files)
        yield model, gen, cm, ci


def _states(model, seed, n, spread=0.3):
    rng = np.random.default_rng(seed)
    return [reference.random_state(model, rng, p_spread=spread) for _ in range(n)]


def _pin_com_momentum(model, st):
    """Centre of mass, its velocity and the momentum about the inertial origin from Pinocchio."""
    pm, _ = gp.build(model, st.p)
    data = pm.createData()
    q, v, _ = gp.configuration(pm, model, st)
    pin.centerOfMass(pm, data, q, v)
    pin.ccrba(pm, data, q, v)
    com = np.asarray(data.com[0])             # Pinocchio's world is frame 0 (the free flyer is at M01)
    h_g = np.asarray(data.hg.angular)         # the centroidal momentum: about com, world axes
    p_lin = np.asarray(data.hg.linear)
    return com, np.asarray(data.vcom[0]), np.cross(com, p_lin) + h_g, p_lin


def test_c_functions_equal_pinocchio_at_other_parameter_values(audit):
    model, _, cm, _ = audit
    built = {}
    for st in _states(model, 31, 12):
        key = st.p.tobytes()
        built[key] = built.get(key) or gp.build(model, st.p)
        theirs = gp.trunk_acc(model, st, built[key])
        ours = cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, p=st.p)
        assert rel(ours, theirs) < 1e-11
        com, vcom, h, p_lin = _pin_com_momentum(model, st)
        c, vc = cm.com(st.M01, st.W01, st.q, st.qd, p=st.p)
        assert rel(c, com) < 1e-12 and rel(vc, vcom) < 1e-12
        assert rel(cm.momentum(st.M01, st.W01, st.q, st.qd, p=st.p), np.r_[h, p_lin]) < 1e-12


def test_c_body_poses_equal_pinocchio_frames(audit):
    model, _, cm, _ = audit
    for st in _states(model, 32, 6):
        pm, frame_of = gp.build(model, st.p)
        data = pm.createData()
        q, _, _ = gp.configuration(pm, model, st)
        pin.forwardKinematics(pm, data, q)
        poses = cm.body_poses(st.M01, st.q, p=st.p)
        for i, (jid, placement) in enumerate(frame_of):
            assert np.allclose(poses[i], (data.oMi[jid] * placement).homogeneous, rtol=0, atol=1e-12), i


def _mp_eval(fn, inputs, prec=200):
    """The outputs of an (unsimplified) function, every assignment evaluated in ``prec`` bits."""
    env = {}
    for a in fn.inputs:
        for s, v in zip(a.symbols, np.ravel(inputs[a.name])):
            env[s] = se.RealMPFR(repr(float(v)), prec)

    def value(e):
        e = se.sympify(e)
        return e.xreplace({k: env[k] for k in e.free_symbols}).n(prec, real=True)

    for lhs, rhs in fn.assignments:
        env[lhs] = value(rhs)
    return np.array([float(value(e)) for a in fn.outputs for e in a.symbols])


@pytest.mark.parametrize("angle", [np.pi - 1e-9, -np.pi + 1e-12, 1e3, -1e3 + 0.25])
def test_c_equals_the_expansion_in_high_precision_at_extreme_angles(audit, angle):
    """Near ±pi and at 1e3 rad (prismatic coordinates small): the simplified C against the
    expansion as built, evaluated in 200 bits, so that no shared rounding hides a change."""
    model, gen, cm, _ = audit
    prismatic = [j.index for j in model.joints if j.type == "prismatic"]
    for st in _states(model, 33, 3):
        st.q = np.full(model.nq, angle) + np.arange(model.nq) * 1e-3
        st.q[prismatic] = 0.1
        vals = {"M01": st.M01, "W01": st.W01, "q": st.q, "qd": st.qd, "qdd": st.qdd, "p": st.p}
        for name, ours in (("trunk_acc", cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, p=st.p)),
                           ("body_poses", cm.body_poses(st.M01, st.q, p=st.p)),
                           ("momentum", cm.momentum(st.M01, st.W01, st.q, st.qd, p=st.p))):
            truth = _mp_eval(gen.expansion.functions[name], vals)
            assert rel(ours, truth) < 1e-12, name


def test_flight_keeps_the_momentum_about_the_centre_of_mass(audit):
    """rk4 flight over sinusoidal limb motion: h about the centre of mass is constant and the
    centre of mass follows the parabola of its initial velocity and gravity."""
    model, _, _, ci = audit
    rng = np.random.default_rng(34)
    nq = model.nq
    amp, om, ph = rng.uniform(0.2, 0.6, nq), rng.uniform(1, 3, nq), rng.uniform(0, 6, nq)

    def limb(t):
        return np.array([amp * np.sin(om * t + ph), amp * om * np.cos(om * t + ph),
                         -amp * om * om * np.sin(om * t + ph)])

    n, dt = 300, 1e-3
    L = np.array([[limb(k * dt), limb((k + 0.5) * dt), limb((k + 1) * dt)] for k in range(n)])
    st = reference.random_state(model, rng)
    rows, _, _ = ci.simulate("rk4", st.M01, st.W01, L, dt)
    com, h_com = rows[:, 18:21], rows[:, 21:24]
    assert np.abs(h_com - h_com[0]).max() < 1e-10 * np.abs(h_com[0]).max()
    pin_st = reference.State(st.M01, st.W01, *limb(0.0), model.default_parameters())
    c0, v0, _, _ = _pin_com_momentum(model, pin_st)
    g = np.array([float(model.resolver(None)(v)) for v in model.gravity])
    t = np.arange(n + 1)[:, None] * dt
    assert np.abs(com - (c0 + v0 * t + 0.5 * g * t * t)).max() < 1e-10


def test_free_fall_at_rest(audit):
    """At rest with the limbs still, the trunk falls with gravity, whatever the pose and q."""
    model, _, cm, _ = audit
    z = np.zeros(model.nq)
    for st in _states(model, 35, 6):
        g0 = np.array([float(model.resolver(st.p)(v)) for v in model.gravity])
        acc = cm.trunk_acc(st.M01, np.zeros(6), st.q, z, z, p=st.p)
        assert rel(acc, np.r_[0.0, 0.0, 0.0, st.M01[:3, :3].T @ g0]) < 1e-13


def test_massless_and_point_mass_parameters_at_call_time(audit):
    """Parameters may make a body a point mass or massless at call time (only the defaults
    are checked): the C still equals Pinocchio."""
    model, _, cm, _ = audit
    names = model.parameter_names
    for st in _states(model, 36, 4, spread=0.0):
        p = st.p.copy()
        p[names.index("mp")] = 0.0       # body c: massless
        p[names.index("ixx")] = 0.0       # body a's inertia: a point mass on its axis plane (Ixy kept small)
        p[names.index("ixy")] = 0.0
        st.p = p
        ours = cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, p=p)
        assert rel(ours, gp.trunk_acc(model, st)) < 1e-11


# --- the simplifier keeps every value ---------------------------------------------------------

def _random_program(seed):
    """A program over four inputs with sin/cos pairs, sums of scaled sums, products, squares
    and k sin^2 + k cos^2 terms; its last four assignments are the outputs."""
    R = random.Random(seed)
    x = input_array("x", 4)
    syms, assigns = list(x.symbols), []
    nums = [se.Integer(2), se.Integer(-1), se.Integer(-3), se.Rational(1, 2), se.Rational(-2, 3),
            se.RealDouble(0.25), se.RealDouble(-1.5), se.RealDouble(2.0)]
    pairs = []
    for i in range(2):
        s, c = se.Symbol(f"s_{i}"), se.Symbol(f"c_{i}")
        assigns += [(s, se.sin(x.symbols[i])), (c, se.cos(x.symbols[i]))]
        syms += [s, c]
        pairs.append((s, c))

    def expr(d):
        if d == 0 or R.random() < 0.2:
            return R.choice(syms) if R.random() < 0.7 else R.choice(nums)
        k = R.random()
        if k < 0.4:
            return sum(R.choice(nums + [1, 1, 1]) * expr(d - 1) for _ in range(R.randint(2, 4)))
        if k < 0.8:
            return expr(d - 1) * expr(d - 1)
        return expr(d - 1) ** 2

    for k in range(12):
        e = expr(3)
        if R.random() < 0.5:
            s, c = R.choice(pairs)
            a = expr(1)
            e = e + a * s ** 2 + a * c ** 2
        t = se.Symbol(f"t_{k}")
        assigns.append((t, e))
        syms.append(t)
    outs = (Array("y", tuple(lhs for lhs, _ in assigns[-4:])),)
    return Function("f", (x,), outs, assigns), [R.uniform(-2, 2) for _ in range(4)]


def _evaluate(fn, xs):
    env = {s: se.RealDouble(v) for s, v in zip(fn.inputs[0].symbols, xs)}

    def value(e):
        e = se.sympify(e)
        return se.RealDouble(float(e.xreplace({k: env[k] for k in e.free_symbols})))

    for lhs, rhs in fn.assignments:
        env[lhs] = value(rhs)
    return np.array([float(value(e)) for a in fn.outputs for e in a.symbols])


@pytest.mark.parametrize("block", range(4))
def test_every_stage_keeps_the_values_of_random_programs(block):
    for seed in range(block * 25, block * 25 + 25):
        fn, xs = _random_program(seed)
        want = _evaluate(fn, xs)
        labels = []
        for label, out in _stages(fn, True, True):
            labels.append(label)
            got = _evaluate(out, xs)
            assert np.allclose(got, want, rtol=1e-9, atol=1e-9), (seed, label, got, want)
        assert labels == list(STAGES)


# --- determinism ------------------------------------------------------------------------------

_GENERATE = """
import hashlib, json, sys
from generator.model.load import model_from_dict
from generator.pipeline import generate
gen = generate(model_from_dict(json.loads(sys.stdin.read())), casadi=False, selftest=False, parallel=False)
h = hashlib.sha256()
for k in sorted(gen.files):
    v = gen.files[k]
    h.update(k.encode() + b"\\0" + (v.encode() if isinstance(v, str) else v) + b"\\0")
print(h.hexdigest())
"""


def test_generation_is_byte_identical_across_hash_seeds(audit):
    import hashlib
    import json

    _, gen, _, _ = audit
    h = hashlib.sha256()
    for k in sorted(gen.files):
        v = gen.files[k]
        h.update(k.encode() + b"\0" + (v.encode() if isinstance(v, str) else v) + b"\0")
    digests = {h.hexdigest()}
    for seed in ("0", "4242"):
        res = subprocess.run([sys.executable, "-c", _GENERATE], input=json.dumps(MODEL), text=True,
                             capture_output=True, cwd=ROOT, env=dict(os.environ, PYTHONHASHSEED=seed), check=False)
        assert res.returncode == 0, res.stderr
        digests.add(res.stdout.strip())
    assert len(digests) == 1


def test_expansion_of_the_same_model_twice_is_the_same_program():
    model = model_from_dict(copy.deepcopy(MODEL))
    a, b = expand(model), expand(model)
    assert [(str(x), str(r)) for x, r in a.program.assignments] == \
           [(str(x), str(r)) for x, r in b.program.assignments]


def test_relative_kinematics_equal_pinocchio_frames(audit):
    """body_kinematics' M_1i against Pinocchio's frames relative to the trunk's."""
    model, _, cm, _ = audit
    for st in _states(model, 37, 4):
        pm, frame_of = gp.build(model, st.p)
        data = pm.createData()
        q, _, _ = gp.configuration(pm, model, st)
        pin.forwardKinematics(pm, data, q)
        M1 = cm.body_kinematics(st.q, st.qd, st.qdd, p=st.p)[0].reshape(-1, 3, 4)
        oM1 = data.oMi[frame_of[0][0]] * frame_of[0][1]
        for i, (jid, placement) in enumerate(frame_of):
            rel_pose = (oM1.inverse() * data.oMi[jid] * placement).homogeneous
            assert np.allclose(M1[i], rel_pose[:3], rtol=0, atol=1e-12), i
