"""An audit of the mathematical core against independent computations.

Expected values come from closed forms worked by hand, point-mass sums, scipy integrations
of physical invariants, and Pinocchio on the URDF export read by Pinocchio's own parser
(not :mod:`generator.interop.pinocchio`, which builds Pinocchio's model from our chain
blocks).  The symbolic expansion is checked before and after simplification against the
reference for every expression function.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from generator import algebra as A
from generator import reference
from generator import reference_integrators as RI
from generator import registry
from generator.model import load_model, model_from_dict
from generator.model.random_tree import random_model
from tests.conftest import DATA


def _inertia_list(I):
    return [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[1, 2], I[0, 2]]


def _cross2(x, y):
    return x[0] * y[1] - x[1] * y[0]


def _perp(x):
    return np.array([-x[1], x[0]])


# --- closed forms ------------------------------------------------------------------------------

def test_free_body_with_offset_com_and_full_inertia():
    """No joints: Euler's equations about the centre of mass, and the origin's acceleration
    from the centre of mass's free fall (a = R^T g - w x v - w' x c - w x (w x c))."""
    rng = np.random.default_rng(10)
    R0 = Rotation.random(random_state=rng).as_matrix()
    IG = R0 @ np.diag([1.0, 2.0, 2.5]) @ R0.T
    c, m, g = np.array([0.3, -0.2, 0.5]), 3.0, np.array([0.3, -1.0, -9.81])
    model = model_from_dict({"name": "rigid", "gravity": list(g), "body": [
        {"name": "b", "mass": m, "com": list(c), "inertia": _inertia_list(IG)}]})
    for _ in range(5):
        st = reference.random_state(model, rng)
        dw = reference.evaluate(model, st).dW01
        w, v, R = st.W01[:3], st.W01[3:], st.M01[:3, :3]
        wd = -np.linalg.solve(IG, np.cross(w, IG @ w))
        a = R.T @ g - np.cross(w, v) - np.cross(wd, c) - np.cross(w, np.cross(w, c))
        assert np.allclose(dw, np.concatenate([wd, a]), rtol=0, atol=1e-12)


PEND = dict(m1=2.0, m2=1.5, l=0.7, I1=np.array([0.3, 0.4, 0.5]), I2=0.02)


def _pendulum(g):
    p = PEND
    return model_from_dict({"name": "pend", "gravity": list(g), "body": [
        {"name": "t", "mass": p["m1"], "com": [0, 0, 0], "inertia": [*p["I1"], 0, 0, 0]},
        {"name": "p", "parent": "t", "mass": p["m2"], "com": [p["l"], 0, 0],
         "inertia": [p["I2"]] * 3 + [0, 0, 0], "xyz": [0, 0, 0], "rpy": [0, 0, 0],
         "joints": [{"name": "q", "type": "revolute", "axis": "z"}]}]})


def test_planar_pendulum_on_a_floating_trunk():
    """Trunk at rest at the inertial origin: the planar Newton and Euler equations about the
    origin, solved by hand for (w'z, ax, ay); then the momentum of a moving trunk."""
    p = PEND
    m1, m2, l, I1, I2 = p["m1"], p["m2"], p["l"], p["I1"], p["I2"]
    g = np.array([0.0, -9.81, 0.0])
    model = _pendulum(g)
    q, qd, qdd = 0.6, 1.3, -0.8
    st = reference.State(np.eye(4), np.zeros(6), np.array([q]), np.array([qd]), np.array([qdd]))
    r = l * np.array([np.cos(q), np.sin(q)])
    e = np.array([-np.sin(q), np.cos(q)])
    rel_acc = l * qdd * e - qd ** 2 * r   # the link's centre relative to the trunk
    K = np.zeros((3, 3))
    b = np.zeros(3)
    K[:2, 0], K[:2, 1:] = m2 * _perp(r), (m1 + m2) * np.eye(2)
    b[:2] = (m1 + m2) * g[:2] - m2 * rel_acc
    K[2, 0], K[2, 1:] = I1[2] + I2 + m2 * _cross2(r, _perp(r)), m2 * np.array([-r[1], r[0]])
    b[2] = m2 * _cross2(r, g[:2]) - I2 * qdd - m2 * _cross2(r, rel_acc)
    x = np.linalg.solve(K, b)
    dw = reference.evaluate(model, st).dW01
    assert np.allclose(dw, [0, 0, x[0], x[1], x[2], 0], rtol=0, atol=1e-12)

    wz, vx, vy = 0.4, 0.2, -0.3
    st = reference.State(np.eye(4), np.array([0, 0, wz, vx, vy, 0]), np.array([q]), np.array([qd]),
                         np.array([qdd]))
    res = reference.evaluate(model, st)
    vp = np.array([vx, vy]) + (wz + qd) * _perp(r)
    plin = m1 * np.array([vx, vy]) + m2 * vp
    hz = I1[2] * wz + I2 * (wz + qd) + m2 * _cross2(r, vp)
    assert np.allclose(res.p_lin, [*plin, 0], atol=1e-13)
    assert np.allclose(res.h, [0, 0, hz], atol=1e-13)
    assert np.allclose(res.com, [*(m2 * r / (m1 + m2)), 0], atol=1e-14)


def test_prismatic_slider_on_a_floating_trunk():
    m1, m2, I2 = 2.0, 1.5, 0.02
    I1 = np.array([0.3, 0.4, 0.5])
    g = np.array([0.0, 0.0, -9.81])
    model = model_from_dict({"name": "slide", "gravity": list(g), "body": [
        {"name": "t", "mass": m1, "com": [0, 0, 0], "inertia": [*I1, 0, 0, 0]},
        {"name": "p", "parent": "t", "mass": m2, "com": [0, 0, 0], "inertia": [I2] * 3 + [0, 0, 0],
         "xyz": [0, 0.2, 0], "rpy": [0, 0, 0], "joints": [{"name": "s", "type": "prismatic", "axis": "x"}]}]})
    s, sd, sdd = 0.5, 0.8, 2.0
    r, ex = np.array([s, 0.2, 0.0]), np.array([1.0, 0, 0])
    st = reference.State(np.eye(4), np.zeros(6), np.array([s]), np.array([sd]), np.array([sdd]))
    # about the origin, trunk at rest: (I1 + I2) w' + m2 r x (a + w' x r + sdd ex) = m2 r x g,
    # (m1 + m2) a + m2 (w' x r + sdd ex) = (m1 + m2) g
    S = A.skew3(r)
    K = np.block([[np.diag(I1) + I2 * np.eye(3) - m2 * S @ S, m2 * S], [-m2 * S, (m1 + m2) * np.eye(3)]])
    b = np.concatenate([m2 * np.cross(r, g - sdd * ex), (m1 + m2) * g - m2 * sdd * ex])
    assert np.allclose(reference.evaluate(model, st).dW01, np.linalg.solve(K, b), rtol=0, atol=1e-12)

    W = np.array([0.1, -0.2, 0.3, 0.4, 0.5, -0.6])
    res = reference.evaluate(model, reference.State(np.eye(4), W, np.array([s]), np.array([sd]), np.array([sdd])))
    vs = W[3:] + np.cross(W[:3], r) + sd * ex
    assert np.allclose(res.p_lin, m1 * W[3:] + m2 * vs, atol=1e-13)
    assert np.allclose(res.h, np.diag(I1) @ W[:3] + I2 * W[:3] + m2 * np.cross(r, vs), atol=1e-13)
    # the slider's velocity and acceleration relative to the trunk
    assert np.allclose(res.W1i[1], A.twist_matrix([0, 0, 0, sd, 0, 0]))
    assert np.allclose(res.H1i[1], A.twist_matrix([0, 0, 0, sdd, 0, 0]))


def test_pseudo_inertia_is_the_mass_distribution():
    """J of a cloud of point masses: [[sum m x x^T, sum m x], [., sum m]], from its mass, centre
    and tensor about the centre; E = tr(I_O)/2 - I_O; a rigid move of the cloud is M J M^T."""
    rng = np.random.default_rng(11)
    pts, ms = rng.normal(size=(7, 3)), rng.uniform(0.5, 2, 7)
    m = ms.sum()
    c = ms @ pts / m
    E = sum(mi * np.outer(x, x) for mi, x in zip(ms, pts))
    I_O = sum(mi * (x @ x * np.eye(3) - np.outer(x, x)) for mi, x in zip(ms, pts))
    I_G = sum(mi * ((x - c) @ (x - c) * np.eye(3) - np.outer(x - c, x - c)) for mi, x in zip(ms, pts))
    J_cloud = np.block([[E, m * c[:, None]], [m * c[None, :], np.array([[m]])]])
    J = A.pseudo_inertia(m, c, I_G)
    assert np.allclose(J, J_cloud, atol=1e-13)
    assert np.allclose(0.5 * np.trace(I_O) * np.eye(3) - I_O, E, atol=1e-13)
    m2, c2, IG2 = A.inertia_from_pseudo(J)
    assert np.isclose(m2, m) and np.allclose(c2, c) and np.allclose(IG2, I_G, atol=1e-13)
    M = A.pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
    moved = pts @ M[:3, :3].T + M[:3, 3]
    E2 = sum(mi * np.outer(x, x) for mi, x in zip(ms, moved))
    c_moved = ms @ moved / m
    moved = np.block([[E2, m * c_moved[:, None]], [m * c_moved[None, :], np.array([[m]])]])
    assert np.allclose(A.tensor_to_frame(M, J), moved,
                       atol=1e-12)


def _box(m, a, b, c):
    return [m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12, 0, 0, 0]


def test_composite_inertia_of_two_boxes():
    model = model_from_dict({"name": "boxes", "gravity": [0, 0, -9.81], "body": [
        {"name": "t", "mass": 4.0, "com": [0.1, 0, 0], "inertia": _box(4.0, 0.4, 0.3, 0.6)},
        {"name": "l", "parent": "t", "mass": 1.0, "com": [0, 0, -0.25], "inertia": _box(1.0, 0.1, 0.1, 0.5),
         "xyz": [0.1, 0.2, -0.3], "rpy": [0, 0, 0], "joints": [{"name": "q", "type": "revolute", "axis": "y"}]}]})
    q = 0.7
    res = reference.evaluate(model, reference.State(np.eye(4), np.zeros(6), np.array([q]), np.zeros(1), np.zeros(1)))
    Ry = np.array([[np.cos(q), 0, np.sin(q)], [0, 1, 0], [-np.sin(q), 0, np.cos(q)]])
    ct, cl = np.array([0.1, 0, 0]), np.array([0.1, 0.2, -0.3]) + Ry @ np.array([0, 0, -0.25])
    com = (4 * ct + cl) / 5

    def steiner(m, r):
        return m * (r @ r * np.eye(3) - np.outer(r, r))

    I_G = (np.diag(_box(4.0, 0.4, 0.3, 0.6)[:3]) + steiner(4, ct - com)
           + Ry @ np.diag(_box(1.0, 0.1, 0.1, 0.5)[:3]) @ Ry.T + steiner(1, cl - com))
    m, c, I = A.inertia_from_pseudo(res.J_star)
    assert np.isclose(m, 5.0) and np.allclose(c, com, atol=1e-15) and np.allclose(I, I_G, atol=1e-14)
    assert np.allclose(res.com, com, atol=1e-15)


def test_flight_conserves_momentum_about_the_centre_of_mass():
    """solve_ivp at tight tolerance on M' = M W(1), W' = trunk_acc for sinusoidal limb motion
    of a random tree with gravity: h about the com is constant and the com is a parabola."""
    model = random_model(7, 6, gravity=True)
    nq = model.nq
    rng = np.random.default_rng(12)
    amp, om, ph = rng.uniform(0.3, 1, nq), rng.uniform(1, 4, nq), rng.uniform(0, 6, nq)

    def limb(t):
        return amp * np.sin(om * t + ph), amp * om * np.cos(om * t + ph), -amp * om * om * np.sin(om * t + ph)

    def pose(x):
        M = np.eye(4)
        M[:3] = x[:12].reshape(3, 4)
        return M

    def f(t, x):
        M, W = pose(x), x[12:18]
        return np.concatenate([(M @ A.twist_matrix(W))[:3].ravel(), reference.trunk_acc(model, M, W, *limb(t))])

    st0 = reference.random_state(model, rng)
    sol = solve_ivp(f, (0, 1.5), np.concatenate([st0.M01[:3].ravel(), st0.W01]), method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    g = np.array(model.gravity)

    def at(t):
        x = sol.sol(t)
        return reference.evaluate(model, reference.State(pose(x), x[12:18], *limb(t)))

    r0 = at(0.0)
    assert np.abs(r0.h_com).max() > 1.0
    for t in np.linspace(0.1, 1.5, 8):
        r = at(t)
        assert np.allclose(r.h_com, r0.h_com, rtol=0, atol=1e-9), t
        assert np.allclose(r.com, r0.com + r0.com_vel * t + 0.5 * g * t * t, rtol=0, atol=1e-10), t
        assert np.allclose(r.com_vel, r0.com_vel + g * t, rtol=0, atol=1e-10), t


# --- Pinocchio on the URDF export --------------------------------------------------------------

@pytest.mark.parametrize("seed", range(12))
def test_reference_against_pinocchio_on_the_urdf_export(seed):
    import pinocchio as pin
    from generator.interop.pin_urdf import PinURDF
    from generator.interop.urdf import export_urdf

    rng = np.random.default_rng(seed)
    model = random_model(seed, int(rng.integers(3, 14)), gravity=True, max_axes=3)
    pm = pin.buildModelFromXML(export_urdf(model)[0], pin.JointModelFreeFlyer())
    pm.gravity = pin.Motion(np.array(model.gravity, float), np.zeros(3))
    bridge = PinURDF(None, model, pin_model=pm)
    d = pm.createData()
    for _ in range(3):
        st = reference.random_state(model, rng)
        res = reference.evaluate(model, st)
        q, v, a = bridge.configuration(st)
        Mq = pin.crba(pm, d, q)
        Mq = np.triu(Mq) + np.triu(Mq, 1).T
        a_root = np.linalg.solve(Mq[:6, :6], -pin.rnea(pm, d, q, v, a)[:6])
        dW = np.concatenate([a_root[3:], a_root[:3]])
        assert np.allclose(res.dW01, dW, rtol=1e-11, atol=1e-11)
        com = pin.centerOfMass(pm, d, q, v)
        assert np.allclose(res.com, com, atol=1e-12) and np.allclose(res.com_vel, d.vcom[0], atol=1e-11)
        hg = pin.computeCentroidalMomentum(pm, d, q, v)
        assert np.allclose(res.p_lin, hg.linear, atol=1e-11)
        assert np.allclose(res.h_com, hg.angular, atol=1e-11)
        assert np.allclose(res.h, hg.angular + np.cross(com, hg.linear), atol=1e-11)
        a[:6] = a_root
        pin.forwardKinematics(pm, d, q, v, a)
        pin.updateFramePlacements(pm, d)
        W01 = A.twist_matrix(st.W01)
        dW01 = A.twist_matrix(res.dW01)
        Minv = A.inv_pose(st.M01)
        for i, body in enumerate(model.bodies):
            fid = pm.getFrameId(body.name)
            assert np.allclose(res.M0i[i], d.oMf[fid].homogeneous, atol=1e-13)
            W0 = st.M01 @ (W01 + res.W1i[i]) @ Minv
            H0 = st.M01 @ (dW01 + W01 @ W01 + res.H1i[i] + 2 * W01 @ res.W1i[i]) @ Minv
            vw = pin.getFrameVelocity(pm, d, fid, pin.WORLD)
            aw = pin.getFrameAcceleration(pm, d, fid, pin.WORLD)
            assert np.allclose(A.twist_vector(W0), np.concatenate([vw.angular, vw.linear]), atol=1e-11)
            assert np.allclose(A.twist_vector(H0 - W0 @ W0), np.concatenate([aw.angular, aw.linear]),
                               rtol=1e-11, atol=1e-10)


# --- the algebra's identities (docs/math.md) ---------------------------------------------------

def _random_pose(rng):
    return A.pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))


def _random_J(rng):
    R = Rotation.random(random_state=rng).as_matrix()
    return A.pseudo_inertia(rng.uniform(0.5, 3), rng.normal(size=3), R @ np.diag(rng.uniform(0.2, 1, 3)) @ R.T)


def test_identities_of_the_4x4_algebra():
    rng = np.random.default_rng(13)
    for _ in range(10):
        w, v, wd, a, tau, f = rng.normal(size=(6, 3))
        W, dW = A.twist_matrix([*w, *v]), A.twist_matrix([*wd, *a])
        H = A.accel_matrix(dW, W)
        J = _random_J(rng)
        M = _random_pose(rng)
        m, c, I_G = A.inertia_from_pseudo(J)
        E = J[:3, :3]
        I_O = np.trace(E) * np.eye(3) - E
        assert np.allclose(I_O, I_G + m * (c @ c * np.eye(3) - np.outer(c, c)))
        # the skew identity behind skew(W J): S(w) E + E S(w) = S((tr E - E) w)
        assert np.allclose(A.skew3(w) @ E + E @ A.skew3(w), A.skew3(I_O @ w))
        assert np.allclose(A.unskew3(A.skew3(w)), w) and np.allclose(A.skew3(w) @ v, np.cross(w, v))
        # H's blocks, W^2
        assert np.allclose(H[:3, :3], A.skew3(wd) + A.skew3(w) @ A.skew3(w))
        assert np.allclose(H[:3, 3], a + np.cross(w, v))
        assert np.allclose(A.twist_square(W), W @ W)
        # momentum and action of one body
        G = A.skew(W @ J)
        assert np.allclose(A.action_vector(G), np.concatenate([I_O @ w + m * np.cross(c, v), m * (v + np.cross(w, c))]))
        assert np.allclose(G, A.momentum_matrix(A.momentum_vector(G)))
        Phi = A.skew(H @ J)
        f_ne = m * (a + np.cross(w, v) + np.cross(wd, c) + np.cross(w, np.cross(w, c)))
        a_G = a + np.cross(w, v) + np.cross(wd, c) + np.cross(w, np.cross(w, c))
        tau_ne = I_G @ wd + np.cross(w, I_G @ w) + m * np.cross(c, a_G)   # Euler about c, moved to the origin
        assert np.allclose(A.action_vector(Phi), np.concatenate([tau_ne, f_ne]))
        # frame changes: velocity-like and tensor-like, and their vector forms
        Mi = A.inv_pose(M)
        assert np.allclose(Mi, np.linalg.inv(M))
        assert np.allclose(A.twist_vector(A.velocity_to_frame(M, W)), A.twist_vector_to_frame(M, [*w, *v]))
        assert np.allclose(A.twist_vector_from_frame(M, A.twist_vector_to_frame(M, [*w, *v])), [*w, *v])
        P = A.action_matrix([*tau, *f])
        assert np.allclose(A.action_vector(A.tensor_to_frame(M, P)), A.action_vector_to_frame(M, [*tau, *f]))
        assert np.allclose(A.tensor_to_frame(M, P), A.action_matrix(A.action_vector_to_frame(M, [*tau, *f])))
        assert np.allclose(A.skew(A.velocity_to_frame(M, H) @ A.tensor_to_frame(M, J)),
                           A.tensor_to_frame(M, A.skew(H @ J)))
        # the power is frame-invariant and reads w.tau + v.f
        assert np.isclose(A.power(W, P), w @ tau + v @ f)
        assert np.isclose(A.power(A.velocity_to_frame(M, W), A.tensor_to_frame(M, P)), A.power(W, P))
        # the trunk system: action_vector(skew(W' J)) = A (w', a), symmetric positive definite
        S6 = A.trunk_system_matrix(J)
        assert np.allclose(S6 @ np.concatenate([wd, a]), A.action_vector(A.skew(dW @ J)))
        assert np.allclose(S6, S6.T) and np.linalg.eigvalsh(S6).min() > 0
        # the solve through the centre of mass (docs/math.md)
        rhs = rng.normal(size=6)
        w_sol = np.linalg.solve(I_G, rhs[:3] - np.cross(c, rhs[3:]))
        assert np.allclose(np.linalg.solve(S6, rhs), np.concatenate([w_sol, rhs[3:] / m - np.cross(w_sol, c)]))


def test_screws_joints_and_chain_composition():
    rng = np.random.default_rng(14)
    for _ in range(5):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        P, pitch, q = rng.normal(size=3), rng.normal(), rng.normal()
        L = A.screw_revolute(u, P, pitch)
        assert np.allclose(L[:3, 3], np.cross(P, u) + pitch * u)
        assert np.allclose(L @ np.append(P, 1.0), np.append(pitch * u, 0))   # points of the axis slide along it
        assert np.allclose(expm(A.screw_revolute(u) * q), A.joint_matrix("revolute", u, q))
        assert np.allclose(expm(A.screw_prismatic(u) * q), A.joint_matrix("prismatic", u, q))
        # the instantaneous screw axis read back (docs/math.md): pitch U^T B, nearest point U x B
        Pn = P - u * (u @ P)
        B = A.screw_revolute(u, P, pitch)[:3, 3]
        assert np.isclose(u @ B, pitch) and np.allclose(np.cross(u, B), Pn)

    # H_02 = H_01 + H_12(0) + 2 W_01 W_12(0), with W and H by finite differences of a moving pair
    L1, L2 = A.twist_matrix(rng.normal(size=6)), A.twist_matrix(rng.normal(size=6))
    X = _random_pose(rng)

    def poses(t):
        M01 = expm(L1 * (0.3 * t + 0.2 * t * t))
        M12 = X @ expm(L2 * (np.sin(t)))
        return M01, M12, M01 @ M12

    t, h = 0.4, 1e-4
    mats = [poses(t + k * h) for k in (-1, 0, 1)]
    W, Hm = [], []
    for j in range(3):
        Mm, M0, Mp = (mats[k][j] for k in range(3))
        Minv = np.linalg.inv(M0)
        W.append((Mp - Mm) / (2 * h) @ Minv)
        Hm.append((Mp - 2 * M0 + Mm) / h ** 2 @ Minv)
    M01 = mats[1][0]
    W12_0, H12_0 = A.velocity_to_frame(M01, W[1]), A.velocity_to_frame(M01, Hm[1])
    assert np.allclose(W[2], W[0] + W12_0, atol=1e-7)
    assert np.allclose(Hm[2], Hm[0] + H12_0 + 2 * W[0] @ W12_0, atol=1e-5)
    # acceleration centre: H [P*; 1] = 0 with P* = -G^-1 a
    H = Hm[2]
    Pstar = -np.linalg.solve(H[:3, :3], H[:3, 3])
    assert np.allclose(H @ np.append(Pstar, 1.0), 0, atol=1e-10)


# --- the symbolic expansion and its simplification ---------------------------------------------

def _reference_outputs(model, st):
    from generator.symbolic.expand import SYM_MASK

    r = reference.evaluate(model, st)
    return {
        "trunk_acc": [r.dW01],
        "trunk_system": [np.array([r.system[i, j] for i in range(6) for j in range(i, 6)]), r.rhs],
        "composite": [np.array([r.J_star[a, b] for a, b in SYM_MASK])],
        "momentum": [np.concatenate([r.h, r.p_lin])],
        "com": [r.com, r.com_vel],
        "body_poses": [np.concatenate([M.ravel() for M in r.M0i])],
        "body_kinematics": [np.concatenate([M[:3].ravel() for M in r.M1i]),
                            np.concatenate([A.twist_vector(W) for W in r.W1i]),
                            np.concatenate([H[:3].ravel() for H in r.H1i])],
    }


@pytest.mark.parametrize("name", ["two_link", "same_axis.toml", "param_axes.toml", "random:3:8:pg", "random:12:9:g"])
def test_expanded_and_simplified_functions_equal_the_reference(name):
    from generator.emit.numpy import lambdify_function
    from generator.symbolic.expand import expand
    from generator.symbolic.simplify import simplify_all

    if name.startswith("random:"):
        _, s, n, fl = name.split(":")
        model = random_model(int(s), int(n), parametric="p" in fl, gravity="g" in fl)
    else:
        model = load_model(str(DATA / name) if name.endswith(".toml") else name)
    ex = expand(model)
    names = registry.expression_names()
    simplified = simplify_all({n: ex.functions[n] for n in names})
    fns = {n: (ex.functions[n], lambdify_function(ex.functions[n]), lambdify_function(simplified[n].function))
           for n in names}
    assert set(fns) == set(_reference_outputs(model, reference.State.neutral(model)))
    rng = np.random.default_rng(15)
    for _ in range(6):
        st = reference.random_state(model, rng, p_spread=0.2 if model.n_params else 0.0)
        vals = {"M01": st.M01, "W01": st.W01, "q": st.q, "qd": st.qd, "qdd": st.qdd,
                "p": st.p if model.n_params else []}
        for n, expected in _reference_outputs(model, st).items():
            fn, f_expanded, f_simplified = fns[n]
            args = [vals[a.name] for a in fn.inputs]
            for e, s, r in zip(f_expanded(*args), f_simplified(*args), expected):
                scale = max(1.0, np.abs(r).max())
                assert np.abs(e - r).max() < 1e-12 * scale, (n, "expanded")
                assert np.abs(s - r).max() < 1e-12 * scale, (n, "simplified")


# --- the integrators against a tight solve_ivp -------------------------------------------------

def test_integrator_orders_against_solve_ivp():
    model = random_model(4, 4, gravity=True)
    nq = model.nq
    rng = np.random.default_rng(16)
    amp, om, ph = rng.uniform(0.3, 1, nq), rng.uniform(1, 3, nq), rng.uniform(0, 6, nq)

    def limb(t):
        return amp * np.sin(om * t + ph), amp * om * np.cos(om * t + ph), -amp * om * om * np.sin(om * t + ph)

    def acc(M, W, q, qd, qdd):
        return reference.trunk_acc(model, M, W, q, qd, qdd)

    def f(t, x):
        M = np.eye(4)
        M[:3] = x[:12].reshape(3, 4)
        return np.concatenate([(M @ A.twist_matrix(x[12:18]))[:3].ravel(), acc(M, x[12:18], *limb(t))])

    st0 = reference.random_state(model, rng)
    T = 0.5
    sol = solve_ivp(f, (0, T), np.concatenate([st0.M01[:3].ravel(), st0.W01 * 0.5]), method="DOP853",
                    rtol=1e-13, atol=1e-13)
    M_end = np.eye(4)
    M_end[:3] = sol.y[:12, -1].reshape(3, 4)
    W_end = sol.y[12:, -1]
    for method, order in (("rk4", 4), ("taylor2", 1)):
        errs = []
        for n in (20, 40, 80):
            dt = T / n
            M, W = st0.M01.copy(), st0.W01 * 0.5
            for k in range(n):
                t = k * dt
                if method == "rk4":
                    M, W = RI.rk4_step_numpy(acc, M, W, [limb(t), limb(t + dt / 2), limb(t + dt)], dt)
                else:
                    M, W = RI.taylor2_step_numpy(acc, M, W, limb(t), dt)
            errs.append(max(np.abs(M - M_end).max(), np.abs(W - W_end).max()))
        rates = np.log2(np.array(errs[:-1]) / errs[1:])
        assert np.all(np.abs(rates - order) < 0.2), (method, errs, rates)


def test_every_simplification_stage_keeps_the_values_of_trig_sums():
    """A hand-built function where sin^2 + cos^2 meets with shared and unshared coefficients
    (the chains' expansion rarely leaves such sums, so the stage needs its own check)."""
    import symengine as se

    from generator.emit.numpy import lambdify_function
    from generator.symbolic.program import Array, Function, input_array
    from generator.symbolic.simplify import simplify

    q, x = input_array("q", 2), input_array("x", 3)
    s0, c0, s1, c1, t = se.symbols("s_0 c_0 s_1 c_1 t_0")
    a, b, k = x.symbols
    assigns = [(s0, se.sin(q.symbols[0])), (c0, se.cos(q.symbols[0])), (s1, se.sin(q.symbols[1])),
               (c1, se.cos(q.symbols[1])),
               (t, a * s0 ** 2 + a * c0 ** 2 + b * s0 ** 2 + 3 * k * s1 ** 2 + 3 * k * c1 ** 2 + s0 * c0)]
    outs = (Array("y", (t, a * b * s1 ** 2 + a * b * c1 ** 2 - 2 * s0 ** 2 * c1 ** 2 - 2 * c0 ** 2 * c1 ** 2,
                        t * (a * s0 + a * c0) - b * (s0 + c0) * a)),)
    fn = Function("f", (q, x), outs, assigns)
    simplified = simplify(fn)
    assert simplified.stages[1][1].flops < simplified.stages[0][1].flops   # the identity did apply
    f0, f1 = lambdify_function(fn), lambdify_function(simplified.function)
    rng = np.random.default_rng(17)
    for _ in range(20):
        args = (rng.uniform(-np.pi, np.pi, 2), rng.normal(size=3))
        assert np.allclose(f0(*args)[0], f1(*args)[0], rtol=1e-13, atol=1e-13)
