"""The numeric reference against Pinocchio and closed-form cases."""

import numpy as np
import pytest

from generator import algebra as A
from generator import reference
from generator.interop import pinocchio as pin_bridge
from generator.model import load_model, model_from_dict
from generator.model.random_tree import random_model
from tests.conftest import DATA, rel

RTOL = 1e-10


def check_against_pinocchio(model, seed, n_states):
    rng = np.random.default_rng(seed)
    built = pin_bridge.build(model)
    for _ in range(n_states):
        st = reference.random_state(model, rng)
        ours = reference.evaluate(model, st).dW01
        theirs = pin_bridge.trunk_acc(model, st, built)
        assert rel(ours, theirs) < RTOL, (model.name, ours, theirs)


@pytest.mark.parametrize("name", ["gymnast", "two_link"])
def test_bundled_models_against_pinocchio(name):
    check_against_pinocchio(load_model(name), 0, 20)


@pytest.mark.parametrize("seed", [*range(10), *(pytest.param(s, marks=pytest.mark.slow) for s in range(10, 50))])
def test_random_trees_against_pinocchio(seed):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(2, 31))
    model = random_model(seed, n, gravity=bool(seed % 2), parametric=seed % 5 == 0)
    kinds = {j.type for j in model.joints}
    assert model.nq > 0 and kinds
    check_against_pinocchio(model, seed, 4)


def test_random_trees_cover_every_joint_kind():
    models = [random_model(s, int(np.random.default_rng(1000 + s).integers(2, 31))) for s in range(50)]
    kinds = {j.type for m in models for j in m.joints}
    assert kinds == {"revolute", "prismatic"}
    assert any(not b.joints for m in models for b in m.bodies[1:]), "no fixed body"
    assert any(len(b.joints) > 1 for m in models for b in m.bodies), "no multi-axis joint"
    assert any(tuple(j.axis) not in {(1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)} for m in models for j in m.joints)


def test_single_body_is_euler_equations():
    I = np.array([1.0, 2.0, 2.5])
    g = np.array([0.3, -1.0, -9.81])
    model = model_from_dict({"name": "rigid", "gravity": list(g), "body": [
        {"name": "b", "mass": 2.0, "com": [0, 0, 0], "inertia": [*I, 0, 0, 0]}]})
    rng = np.random.default_rng(3)
    st = reference.random_state(model, rng)
    dw = reference.evaluate(model, st).dW01
    w, v = st.W01[:3], st.W01[3:]
    R = st.M01[:3, :3]
    assert np.allclose(dw[:3], -np.cross(w, I * w) / I, rtol=1e-12)
    assert np.allclose(dw[3:], R.T @ g - np.cross(w, v), rtol=1e-12)


def test_momentum_rate_is_gravity_in_free_flight():
    """dΓ/dt (inertial frame, about its origin) equals the action of gravity."""
    model = load_model("gymnast")
    rng = np.random.default_rng(4)
    st = reference.random_state(model, rng)
    res = reference.evaluate(model, st)
    h = 1e-5

    def gamma_at(dt):
        W = A.twist_matrix(st.W01)
        dW = A.twist_matrix(res.dW01)
        M = st.M01 @ (np.eye(4) + W * dt + 0.5 * (dW + W @ W) * dt ** 2)
        U, _, Vt = np.linalg.svd(M[:3, :3])
        M[:3, :3] = U @ Vt
        s = reference.State(M, st.W01 + res.dW01 * dt, st.q + st.qd * dt + 0.5 * st.qdd * dt ** 2,
                            st.qd + st.qdd * dt, st.qdd, st.p)
        r = reference.evaluate(model, s)
        return np.concatenate([r.h, r.p_lin])

    rate = (gamma_at(h) - gamma_at(-h)) / (2 * h)
    g = np.array(model.gravity)
    m = res.mass
    expected = np.concatenate([np.cross(res.com, m * g), m * g])
    assert np.allclose(rate, expected, atol=1e-4 * np.max(np.abs(expected)))


def test_centre_of_mass_velocity_matches_its_derivative():
    model = random_model(11, 9)
    rng = np.random.default_rng(5)
    st = reference.random_state(model, rng)
    res = reference.evaluate(model, st)
    h = 1e-6

    def com_at(dt):
        W = A.twist_matrix(st.W01)
        M = st.M01 @ (np.eye(4) + W * dt)
        s = reference.State(M, st.W01, st.q + st.qd * dt, st.qd, st.qdd, st.p)
        return reference.evaluate(model, s).com

    assert np.allclose((com_at(h) - com_at(-h)) / (2 * h), res.com_vel, atol=1e-6)


def test_state_arrays_must_have_the_model_sizes():
    from generator.errors import SpacegenError

    m = load_model("two_link")
    good = reference.State.neutral(m)
    for field, bad in [("W01", np.zeros(7)), ("q", np.zeros(3)), ("qd", np.zeros(2)), ("M01", np.eye(3)),
                       ("qdd", np.zeros(1, complex))]:
        st = reference.State(**{**good.__dict__, field: bad})
        with pytest.raises(SpacegenError, match=f"State.{field}: expected real numbers of shape"):
            reference.evaluate(m, st)


def test_state_arrays_may_come_in_any_layout_of_the_right_size():
    m = load_model("two_link")
    st = reference.random_state(m, np.random.default_rng(3))
    ref = reference.evaluate(m, st).dW01
    other = reference.State(st.M01.ravel(), st.W01[:, None], st.q[:, None], list(st.qd), tuple(st.qdd))
    assert np.array_equal(reference.evaluate(m, other).dW01, ref)


def test_gravity_alone_gives_no_angular_acceleration_on_a_badly_scaled_model():
    """A hand of a few cm (inertias 1e-4 kg m^2 against 1 kg) at rest, in any orientation:
    gravity acts at the centre of mass, so w' = 0 and a = g in the trunk frame.  The trunk
    system mixes kg m^2 and kg; solved unscaled it left up to 4e-13 rad/s^2 of noise in w'
    at these states (9e-13 at the neutral one: half of the integrators' double tolerance,
    through its 0.1 floor), equilibrated at most 2e-14."""
    m = load_model(str(DATA / "allegro_hand.toml"))
    rng = np.random.default_rng(8)
    g0 = np.asarray(m.gravity, float)
    for _ in range(10):
        st = reference.State.neutral(m)
        st.M01 = A.pose(A.rot_axis(_unit(rng.normal(size=3)), rng.uniform(-np.pi, np.pi)), rng.normal(size=3))
        st.q = rng.uniform(-1.0, 1.0, m.nq)
        dW = reference.evaluate(m, st).dW01
        assert np.abs(dW[:3]).max() <= 6e-14
        assert np.abs(dW[3:] - st.M01[:3, :3].T @ g0).max() <= 1e-14 * np.linalg.norm(g0)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)
