"""The identities of docs/math.md, checked numerically, and the algebra run on sympy."""

import numpy as np
import symengine as se
import sympy as sp
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from generator import algebra as A
from generator import reference
from generator.model import chain, load_model
from generator.model.random_tree import random_model


def rand_pose(rng):
    return A.pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))


def rand_J(rng):
    m = rng.uniform(1, 5)
    a, b = rng.uniform(0.2, 1.0, 2)
    c = rng.uniform(abs(a - b) + 0.01, a + b - 0.01)
    R = Rotation.random(random_state=rng).as_matrix()
    return A.pseudo_inertia(m, rng.normal(size=3), R @ np.diag([a, b, c]) @ R.T)


def test_inverse_without_division():
    rng = np.random.default_rng(1)
    for _ in range(20):
        M = rand_pose(rng)
        assert np.allclose(A.inv_pose(M) @ M, np.eye(4), atol=1e-14)


def test_joint_matrix_is_exponential_of_screw():
    rng = np.random.default_rng(2)
    for kind in ("revolute", "prismatic"):
        for _ in range(5):
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            q = rng.uniform(-3, 3)
            L = A.screw_revolute(u) if kind == "revolute" else A.screw_prismatic(u)
            assert np.allclose(A.joint_matrix(kind, u, q), expm(L * q), atol=1e-13)


def test_screw_of_axis_through_point_gives_velocity_of_points():
    rng = np.random.default_rng(3)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    P = rng.normal(size=3)
    L = A.screw_revolute(u, P, pitch=0.3)
    x = rng.normal(size=3)
    v = (L @ np.append(x, 1.0))[:3]
    assert np.allclose(v, np.cross(u, x - P) + 0.3 * u)


def _moving_chain(model, t, q0, qd0, qdd0):
    q = q0 + qd0 * t + 0.5 * qdd0 * t ** 2
    return reference.kinematics(model, q, qd0 + qdd0 * t, qdd0)


def test_W_and_H_against_finite_differences_of_a_moving_chain():
    model = random_model(7, 8)
    rng = np.random.default_rng(4)
    q0, qd0, qdd0 = rng.normal(size=(3, model.nq))
    t, h = 0.3, 1e-4
    M1, W1, H1, _ = _moving_chain(model, t, q0, qd0, qdd0)
    Mp = _moving_chain(model, t + h, q0, qd0, qdd0)[0]
    Mm = _moving_chain(model, t - h, q0, qd0, qdd0)[0]
    Wp = _moving_chain(model, t + h, q0, qd0, qdd0)[1]
    Wm = _moving_chain(model, t - h, q0, qd0, qdd0)[1]
    for i in range(len(model.bodies)):
        dM = (Mp[i] - Mm[i]) / (2 * h)
        ddM = (Mp[i] - 2 * M1[i] + Mm[i]) / h ** 2
        Minv = A.inv_pose(M1[i])
        assert np.allclose(dM @ Minv, W1[i], atol=1e-7)
        assert np.allclose(ddM @ Minv, H1[i], atol=1e-5)
        dW = (Wp[i] - Wm[i]) / (2 * h)
        assert np.allclose(dW + A.twist_square(W1[i]), H1[i], atol=1e-7)
        assert np.allclose(A.twist_square(W1[i]), W1[i] @ W1[i], atol=1e-13)


def test_frame_change_covariance_of_skew_HJ():
    rng = np.random.default_rng(5)
    for _ in range(10):
        M = rand_pose(rng)
        H = A.twist_matrix(rng.normal(size=6)) + A.twist_square(A.twist_matrix(rng.normal(size=6)))
        J = rand_J(rng)
        lhs = A.tensor_to_frame(M, A.skew(H @ J))
        rhs = A.skew(A.velocity_to_frame(M, H) @ A.tensor_to_frame(M, J))
        assert np.allclose(lhs, rhs, atol=1e-12)


def test_momentum_matrix_against_usual_form():
    rng = np.random.default_rng(6)
    for _ in range(10):
        m = rng.uniform(1, 5)
        c = rng.normal(size=3)
        I_G = np.diag(rng.uniform(0.5, 1.0, 3))
        J = A.pseudo_inertia(m, c, I_G)
        w = rng.normal(size=6)
        hp = A.momentum_vector(A.skew(A.twist_matrix(w) @ J))
        omega, v = w[:3], w[3:]
        I_O = I_G + m * (c @ c * np.eye(3) - np.outer(c, c))
        assert np.allclose(hp[:3], I_O @ omega + m * np.cross(c, v))
        assert np.allclose(hp[3:], m * (v + np.cross(omega, c)))


def test_action_of_acceleration_is_newton_euler():
    rng = np.random.default_rng(7)
    m, c = 3.0, rng.normal(size=3)
    I_G = np.diag([0.5, 0.7, 0.9])
    J = A.pseudo_inertia(m, c, I_G)
    w, dw = rng.normal(size=6), rng.normal(size=6)
    H = A.twist_matrix(dw) + A.twist_square(A.twist_matrix(w))
    tf = A.action_vector(A.skew(H @ J))
    omega, v, alpha, a = w[:3], w[3:], dw[:3], dw[3:]
    acc_G = a + np.cross(alpha, c) + np.cross(omega, v + np.cross(omega, c))
    f = m * acc_G
    tau_G = I_G @ alpha + np.cross(omega, I_G @ omega)
    assert np.allclose(tf[3:], f)
    assert np.allclose(tf[:3], tau_G + np.cross(c, f))


def test_power():
    rng = np.random.default_rng(8)
    w, phi = rng.normal(size=(2, 6))
    assert np.isclose(A.power(A.twist_matrix(w), A.action_matrix(phi)), w @ phi)


def test_pseudo_inertia_round_trip():
    rng = np.random.default_rng(9)
    for _ in range(10):
        J = rand_J(rng)
        m, c, I_G = A.inertia_from_pseudo(J)
        assert np.allclose(A.pseudo_inertia(m, c, I_G), J)
    # closed form: a uniform rod of length l along x about its centre
    m, l = 2.0, 1.5
    J = A.pseudo_inertia(m, [0, 0, 0], np.diag([0.0, m * l ** 2 / 12, m * l ** 2 / 12]))
    assert np.isclose(J[0, 0], m * l ** 2 / 12)  # ∫x² dm
    assert np.isclose(J[1, 1], 0.0) and np.isclose(J[2, 2], 0.0)


def test_vector_frame_changes_equal_4x4_products():
    rng = np.random.default_rng(10)
    M = rand_pose(rng)
    w, phi = rng.normal(size=(2, 6))
    assert np.allclose(A.twist_vector_to_frame(M, w), A.twist_vector(A.velocity_to_frame(M, A.twist_matrix(w))))
    assert np.allclose(A.twist_vector_from_frame(M, w),
                       A.twist_vector(A.velocity_to_frame(A.inv_pose(M), A.twist_matrix(w))))
    assert np.allclose(A.action_vector_to_frame(M, phi), A.action_vector(A.tensor_to_frame(M, A.action_matrix(phi))))


def test_same_functions_on_sympy_and_numpy():
    q, x = sp.symbols("q x")
    rng = np.random.default_rng(11)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    Ms = A.pose(A.rot_axis(list(u), q), [x, 1, 2])
    Ws = A.twist_matrix([q, x, 0, 1, 0, x])
    expr = A.velocity_to_frame(Ms, Ws)
    f = sp.lambdify((q, x), sp.Matrix(expr))
    qv, xv = 0.7, -0.4
    Mn = A.pose(A.rot_axis(u, qv), [xv, 1, 2])
    Wn = A.twist_matrix([qv, xv, 0, 1, 0, xv])
    assert np.allclose(np.array(f(qv, xv), float), A.velocity_to_frame(Mn, Wn))
    # structural zeros stay exact zeros on symbols
    assert all(e == 0 for e in expr[3, :])


def test_rpy_is_urdf_convention():
    r, p, y = 0.3, -0.5, 1.1
    R = A.rpy_matrix([r, p, y])
    assert np.allclose(R, Rotation.from_euler("ZYX", [y, p, r]).as_matrix())


def test_two_link_placement_and_inertia():
    model = load_model("two_link")
    value = model.resolver()
    J = chain.body_inertia(model.bodies[1], value)
    m, c, I_G = A.inertia_from_pseudo(J)
    assert m == 10.0 and np.allclose(c, [1, 0, 0]) and np.allclose(I_G, np.eye(3))


def _sym_J(prefix):
    """A symmetric 4x4 of symengine symbols, and their names in row-major upper order."""
    names = [f"{prefix}{r}{c}" for r in range(4) for c in range(r, 4)]
    syms = dict(zip(names, se.symbols(names)))
    J = np.empty((4, 4), dtype=object)
    for r in range(4):
        for c in range(r, 4):
            J[r, c] = J[c, r] = syms[f"{prefix}{r}{c}"]
    return J, syms


def test_trunk_system_matrix_solves_skew_of_acceleration():
    rng = np.random.default_rng(12)
    J = rand_J(rng) + rand_J(rng)
    dW = rng.normal(size=6)
    assert np.allclose(A.trunk_system_matrix(J) @ dW, A.action_vector(A.skew(A.twist_matrix(dW) @ J)), atol=1e-12)


def test_trunk_system_matrix_on_symbols_is_the_numeric_one_without_float_factors():
    J, syms = _sym_J("j")
    S = A.trunk_system_matrix(J)
    assert S.dtype == object
    assert not any(se.sympify(e).atoms(se.RealDouble) for e in S.flat)
    assert all(isinstance(S[ix], int) and S[ix] == 0 for ix in ((0, 3), (3, 0), (3, 4), (4, 3), (5, 3)))
    assert S[0, 1] == -syms["j01"] and S[0, 4] == -syms["j23"]
    assert S[0, 0] == syms["j11"] + syms["j22"] and S[3, 3] == syms["j33"]
    rng = np.random.default_rng(13)
    Jn = rand_J(rng)
    at = {syms[f"j{r}{c}"]: Jn[r, c] for r in range(4) for c in range(r, 4)}
    Sn = np.array([[float(se.sympify(e).subs(at)) for e in row] for row in S])
    assert np.allclose(Sn, A.trunk_system_matrix(Jn), rtol=1e-14, atol=1e-14)


def test_twist_bracket_is_the_commutator_of_twist_matrices():
    rng = np.random.default_rng(14)
    a, b = rng.normal(size=(2, 6))
    X, Y = A.twist_matrix(a), A.twist_matrix(b)
    assert np.allclose(A.twist_matrix(A.twist_bracket(a, b)), X @ Y - Y @ X, atol=1e-14)
    assert np.allclose(A.lie_bracket(X, Y), X @ Y - Y @ X, atol=1e-14)
    s = se.symbols("a0:6")
    br = A.twist_bracket(list(s), [0] * 3 + [1, 0, 0])
    assert br.dtype == object and list(br[:3]) == [0, 0, 0]
    assert [se.expand(e) for e in br[3:]] == [0, s[2], -s[1]]


def test_inv_pose_pose_and_unskew3_on_stacks_equal_the_loop():
    rng = np.random.default_rng(15)
    M = np.stack([np.stack([rand_pose(rng) for _ in range(3)]) for _ in range(4)])
    Minv = A.inv_pose(M)
    assert Minv.shape == (4, 3, 4, 4)
    for i in range(4):
        for k in range(3):
            assert np.allclose(Minv[i, k], A.inv_pose(M[i, k]), rtol=0, atol=1e-15)
            assert np.allclose(Minv[i, k], np.linalg.inv(M[i, k]), atol=1e-13)
    assert np.array_equal(A.pose(M[..., :3, :3], M[..., :3, 3]), M)
    w = rng.normal(size=(5, 3))
    S = np.stack([A.skew3(x) for x in w])
    assert np.array_equal(A.unskew3(S), w)
    assert np.array_equal(np.stack([A.unskew3(x) for x in S]), w)


def test_screw_axis_of_stacks_equals_each_sample_and_its_axis():
    rng = np.random.default_rng(16)
    w = rng.normal(size=(6, 6))
    w[1, :3] = 0.0
    w[2] = 0.0
    W = np.stack([A.twist_matrix(x) for x in w])
    s = reference.screw_axis(W, 0.1, 0.01)
    assert list(s.kind) == [1, 2, 0, 1, 1, 1]
    for k in range(6):
        one = reference.screw_axis(W[k], 0.1, 0.01)
        rc, out = one.isa_output()
        assert rc == s.kind[k] and out.shape == (8,)
        assert np.array_equal(np.isnan(out[:7]), np.isnan(np.concatenate([s.direction[k], s.point[k], [s.pitch[k]]])))
    for k in np.flatnonzero(s.kind == 1):
        U, P = s.direction[k], s.point[k]
        v_at_P = w[k, 3:] + np.cross(w[k, :3], P)
        assert np.allclose(v_at_P, s.pitch[k] * w[k, :3], atol=1e-12) and abs(U @ P) < 1e-12
