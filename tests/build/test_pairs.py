"""Emitted ISA and acceleration centre of body pairs against the numeric analysis
of the model's motion (poses differentiated numerically, generator.analysis)."""

import numpy as np
import pytest

from generator import algebra as A
from generator import analysis, build, reference
from tests.conftest import generated, model_params

H_STEP = 1e-4


def motion(model, rng):
    q0, qd, qdd = rng.uniform(-1, 1, (3, model.nq))
    return lambda t: (q0 + qd * t + 0.5 * qdd * t * t, qd + qdd * t, qdd)


def relative_pose(model, qfun, t, a, b):
    M1 = reference.kinematics(model, *qfun(t))[0]
    return A.inv_pose(M1[a]) @ M1[b]


def numeric_WH(model, qfun, a, b):
    """W_ab(a) = M' M^-1 and H_ab(a) = M'' M^-1 from central differences of M_ab(t)."""
    Mm, M0, Mp = (relative_pose(model, qfun, t, a, b) for t in (-H_STEP, 0.0, H_STEP))
    Minv = A.inv_pose(M0)
    return (Mp - Mm) / (2 * H_STEP) @ Minv, (Mp - 2 * M0 + Mm) / H_STEP ** 2 @ Minv


@pytest.fixture(scope="module", params=model_params("gymnast", "random:21:12:g"))
def cm(request):
    gen = generated(request.param)
    return gen.model, build.load(gen.model, gen.files)


def test_isa_matches_numeric_analysis(cm):
    model, c = cm
    rng = np.random.default_rng(7)
    nb = len(model.bodies)
    checked = 0
    for _ in range(12):
        a, b = (int(x) for x in rng.choice(nb, 2, replace=False))
        qfun = motion(model, rng)
        q, qd, _ = qfun(0.0)
        W, _ = numeric_WH(model, qfun, a, b)
        ref = analysis.isa(W)
        kind, out = c.isa(a, b, q, qd)
        if ref.kind != "rotation":
            continue
        assert kind == 1
        assert np.allclose(out[:3], ref.direction, atol=1e-6)
        assert np.allclose(out[3:6], ref.point, atol=1e-5 * max(1, np.abs(ref.point).max()))
        assert np.isclose(out[6], ref.pitch, atol=1e-6)
        assert np.isclose(out[7], ref.angular_speed, rtol=1e-7)
        checked += 1
    assert checked >= 8


def test_acceleration_centre_matches_numeric_analysis(cm):
    model, c = cm
    rng = np.random.default_rng(8)
    nb = len(model.bodies)
    found = 0
    for _ in range(20):
        a, b = (int(x) for x in rng.choice(nb, 2, replace=False))
        qfun = motion(model, rng)
        q, qd, qdd = qfun(0.0)
        _, H = numeric_WH(model, qfun, a, b)
        G = H[:3, :3]
        ok, out = c.acc_centre(a, b, q, qd, qdd, cond_max=1e6)
        cond = np.linalg.cond(G, "fro")
        if cond > 1e5:  # singular, as for one revolute joint between a and b (det G = -|w x w'|^2)
            assert out[3] > 1e3
            continue
        assert np.isclose(out[3], cond, rtol=1e-4)
        if ok == 1:
            assert np.allclose(out[:3], -np.linalg.solve(G, H[:3, 3]), rtol=1e-4, atol=1e-5)
            found += 1
    assert found >= 4


def test_pure_translation_and_bad_index():
    from generator.model import model_from_dict
    from generator.pipeline import generate
    model = model_from_dict({"name": "slider", "body": [
        {"name": "base", "mass": 1.0, "com": [0, 0, 0], "inertia": [1, 1, 1, 0, 0, 0]},
        {"name": "car", "parent": "base", "xyz": [0.1, 0.2, 0.3],
         "joints": [{"name": "s", "type": "prismatic", "axis": [1, 2, 2]}],
         "mass": 1.0, "com": [0, 0, 0], "inertia": [1, 1, 1, 0, 0, 0]}]})
    gen = generate(model)
    c = build.load(model, gen.files)
    kind, out = c.isa(0, 1, [0.3], [2.0])
    assert kind == 2 and np.allclose(out[:3], np.array([1, 2, 2]) / 3) and np.isinf(out[6])
    kind, out = c.isa(0, 1, [0.3], [0.0])
    assert kind == 0 and np.all(np.isnan(out[:7]))
    assert c.isa(0, 5, [0.0], [0.0])[0] == -1
    ok, out = c.acc_centre(0, 1, [0.0], [1.0], [0.0])
    assert ok == 0 and np.isinf(out[3])


@pytest.mark.parametrize("name", model_params("gymnast", "random:3:8:pg"))
def test_casadi_pair_functions_equal_the_c(name):
    from generator.emit.casadi import load_module
    gen = generated(name)
    model = gen.model
    c = build.load(model, gen.files)
    mod = load_module(gen.files[f"{model.name}_casadi.py"], f"{model.name}_casadi_pairs")
    rng = np.random.default_rng(9)
    nb = len(model.bodies)
    for _ in range(6):
        a, b = (int(x) for x in rng.choice(nb, 2, replace=False))
        st = reference.random_state(model, rng, p_spread=0.1)
        p = st.p if model.n_params else None
        pc = st.p if model.n_params else np.zeros(0)
        kind, out = c.isa(a, b, st.q, st.qd, p)
        res = mod.isa(a, b)(st.q, st.qd, pc)
        assert int(res[0]) == kind
        got = np.concatenate([np.ravel(np.array(res[1])), np.ravel(np.array(res[2])), [float(res[3]), float(res[4])]])
        assert np.allclose(got, out, rtol=1e-10, atol=1e-12, equal_nan=True)
        ok, out = c.acc_centre(a, b, st.q, st.qd, st.qdd, p, cond_max=1e6)
        res = mod.acc_centre(a, b, 1e6)(st.q, st.qd, st.qdd, pc)
        assert int(res[0]) == ok
        got = np.ravel(np.array(res[1]))
        assert np.allclose(got, out[:3], rtol=1e-8, atol=1e-12, equal_nan=True)
        if out[3] < 1e8:
            assert np.isclose(float(res[2]), out[3], rtol=1e-8)
        else:  # numerically singular G: both huge, their roundoff differs
            assert float(res[2]) > 1e8
