"""The bridges of ``spacegen verify --with pinocchio,biorbd`` against independent math.

- biorbd's Euler-angle root (generator.interop.biorbd): scipy's rotations and finite
  differences of smooth trajectories, for every Tait-Bryan sequence, also next to the
  sequence's singularity;
- Pinocchio's free-flyer configuration (generator.interop.pinocchio): scipy's quaternions and
  ``pin.difference`` (Pinocchio's own derivative of the configuration);
- ``verify --with`` on random trees: the libraries agree with the reference, and a changed
  inertia in the model they are given is reported;
- bad input: a library that is not installed, or whose import fails.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from generator import reference
from generator.errors import SpacegenError
from generator.interop import biorbd as B
from generator.model.random_tree import random_model
from generator.rotations import TAIT_BRYAN
from tests.conftest import ROOT, rel

PY = sys.executable


def _vee(S):
    return np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2


def _d(f, t, h):
    """Fourth-order central difference of f at t."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def _scipy_R(seq, th):
    return Rotation.from_euler(seq.upper(), th).as_matrix()   # intrinsic, as biorbd reads RT


def _pose(R, p):
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, p
    return M


# ----------------------------------------------------------------------------- biorbd's root


@pytest.mark.parametrize("seq", TAIT_BRYAN)
def test_root_conversions_against_scipy_and_finite_differences(seq):
    rng = np.random.default_rng(20240611)
    for _ in range(6):
        th0 = rng.uniform(-np.pi, np.pi, 3)
        th0[1] = rng.uniform(-1.3, 1.3)
        _check_root_trajectory(seq, th0, rng.normal(size=(3, 3)), rng.normal(size=3), rng.normal(size=(3, 3)))


def _check_root_trajectory(seq, th0, Cth, p0, Cp, h=1e-3):
    """The conversions at t = 0 of th(t), p(t) (cubics), R(t) = scipy's R_seq(th(t))."""
    def th(t):
        return th0 + Cth[0] * t + Cth[1] * t ** 2 + Cth[2] * t ** 3

    def p(t):
        return p0 + Cp[0] * t + Cp[1] * t ** 2 + Cp[2] * t ** 3

    def R(t):
        return _scipy_R(seq, th(t))

    def W(t):
        return np.concatenate([_vee(R(t).T @ _d(R, t, h)), R(t).T @ _d(p, t, h)])

    W0, dW = W(0.0), _d(W, 0.0, h)
    dth, ddth = _d(th, 0.0, h), _d(lambda s: _d(th, s, h), 0.0, h)
    dp, ddp = _d(p, 0.0, h), _d(lambda s: _d(p, s, h), 0.0, h)
    # E maps the angle rates to w_b, and E' is its time derivative
    assert rel(B.euler_rate_matrix(th(0.0), seq) @ dth, W0[:3]) < 1e-9
    Edot = _d(lambda s: B.euler_rate_matrix(th(s), seq), 0.0, h)
    assert np.abs(B.euler_rate_matrix_dot(th(0.0), dth, seq) - Edot).max() < 1e-9
    q, qd = B.root_state(_pose(R(0.0), p(0.0)), W0, seq)
    assert np.allclose(q[:3], p(0.0), atol=1e-14)
    assert np.abs((q[3:] - th(0.0) + np.pi) % (2 * np.pi) - np.pi).max() < 1e-12
    assert rel(qd, np.concatenate([dp, dth])) < 1e-9
    root_acc = np.concatenate([ddp, ddth])
    assert rel(B.trunk_acc_from_root(np.concatenate([p(0.0), th(0.0)]), qd, root_acc, seq), dW) < 1e-8
    assert rel(B.root_acc_from_trunk(_pose(R(0.0), p(0.0)), W0, dW, seq), root_acc) < 1e-8


@pytest.mark.parametrize("seq", TAIT_BRYAN)
@pytest.mark.parametrize("delta", [1e-6, 1e-7, 1e-8, 1e-10])
def test_root_state_near_the_singularity_keeps_the_pose(seq, delta):
    """Bug: within about 1e-7 of the singularity, scipy's as_euler takes its gimbal-lock
    branch (third angle 0), and root_state's angles were off the pose by about delta:
    biorbd was then given another rotation than the trunk's (1e-8 of it at delta = 1e-8),
    with no error, since the rate matrix (det cos b) is still invertible there."""
    rng = np.random.default_rng(7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for sign in (1, -1):
            th = rng.uniform(-np.pi, np.pi, 3)
            th[1] = sign * (np.pi / 2 - delta)
            R = _scipy_R(seq, th)
            W = rng.normal(size=6)
            q, qd = B.root_state(_pose(R, rng.normal(size=3)), W, seq)
            # the angles give the trunk's rotation, to rounding
            assert np.abs(_scipy_R(seq, q[3:]) - R).max() < 1e-13
            assert abs(abs(q[4]) - np.pi / 2) < 2 * delta
            # and the rates give its angular velocity: R^T R' along th + t th', differentiated
            # in 40 digits (in double, the path's rotation per step is cond(E) times smaller than
            # its angle change); the rates are known to about eps cond(E) ~ eps / delta
            tol = max(1e-12, 100 * 2.2e-16 / delta)
            assert rel(_mp_angular_velocity(seq, q[3:], qd[3:]), W[:3]) < tol
            # the inverse conversion takes the trunk back; qddot holds terms of order
            # |th'|^2 ~ 1/delta^2 that cancel in W01', so eps / delta^2 is all one can ask
            if delta >= 1e-6:
                dW = rng.normal(size=6)
                qdd = B.root_acc_from_trunk(_pose(R, q[:3]), W, dW, seq)
                assert rel(B.trunk_acc_from_root(q, qd, qdd, seq), dW) < 100 * 2.2e-16 / delta ** 2


def _mp_angular_velocity(seq, th, dth):
    """w_b = vee(R^T R') of R(th + t dth) = R_seq[0] R_seq[1] R_seq[2] at t = 0, central
    difference in 40-digit mpmath."""
    import mpmath

    with mpmath.workdps(40):
        def rot(axis, a):
            c, s = mpmath.cos(a), mpmath.sin(a)
            i = "xyz".index(axis)
            M = mpmath.eye(3)
            j, k = (i + 1) % 3, (i + 2) % 3
            M[j, j], M[j, k], M[k, j], M[k, k] = c, -s, s, c
            return M

        def R(t):
            out = mpmath.eye(3)
            for axis, a, da in zip(seq, th, dth):
                out = out * rot(axis, mpmath.mpf(float(a)) + t * mpmath.mpf(float(da)))
            return out

        k = mpmath.mpf("1e-25")
        S = R(0).T * (R(k) - R(-k)) / (2 * k)
        return np.array([float(S[2, 1] - S[1, 2]), float(S[0, 2] - S[2, 0]), float(S[1, 0] - S[0, 1])]) / 2


def test_root_state_at_the_singularity_is_still_an_error():
    R = _scipy_R("xyz", [0.3, np.pi / 2, 0.2])
    with pytest.raises(SpacegenError, match="singularity"):
        B.root_state(_pose(R, np.zeros(3)), np.ones(6))


# ----------------------------------------------------------------------------- Pinocchio


def test_pinocchio_configuration_against_scipy_and_pin_difference():
    import pinocchio as pin
    from generator.interop import pinocchio as bridge

    m = random_model(5, 6, parametric=True)
    pm, _ = bridge.build(m)
    rng = np.random.default_rng(3)
    z = np.zeros(m.nq)
    for _ in range(30):
        axis = rng.normal(size=3)
        for angle in (rng.uniform(0, np.pi), np.pi - 1e-9, np.pi, 1e-12):
            R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
            st = reference.State(_pose(R, rng.normal(size=3)), rng.normal(size=6), z, z, z, None)
            q, v, _ = bridge.configuration(pm, m, st)
            ref = Rotation.from_matrix(R).as_quat()                     # x, y, z, w
            assert min(np.abs(q[3:7] - ref).max(), np.abs(q[3:7] + ref).max()) < 1e-15
            assert np.allclose(q[:3], st.M01[:3, 3], rtol=0, atol=0)

    def traj(t):
        R = Rotation.from_rotvec(np.array([0.3, -1.1, 2.0]) + t * np.array([1.5, 0.7, -2.2])
                                 + t ** 2 * np.array([0.4, 0.1, 0.9])).as_matrix()
        x = np.array([0.1, 0.2, -0.3]) + t * np.array([1.0, -2.0, 0.5]) + t ** 2 * np.array([0.3, 0.3, -1.0])
        return _pose(R, x)

    h = 1e-5
    for t in (-0.5, 0.0, 0.7):
        M = traj(t)
        Wm = np.linalg.inv(M) @ (traj(t + h) - traj(t - h)) / (2 * h)   # M^-1 M': our W01
        W01 = np.concatenate([_vee(Wm[:3, :3]), Wm[:3, 3]])
        def qq(MM, W01=W01):
            return bridge.configuration(pm, m, reference.State(MM, W01, z, z, z, None))[0]

        _, v, _ = bridge.configuration(pm, m, reference.State(M, W01, z, z, z, None))
        # Pinocchio's own velocity of the configuration path: LOCAL (v, w)
        assert rel(v, pin.difference(pm, qq(traj(t - h)), qq(traj(t + h))) / (2 * h)) < 1e-8


def test_pin_urdf_on_an_exported_random_tree(tmp_path):
    """The URDF bridge (Pinocchio's parser, joints matched by name) on a tree with prismatic,
    multi-axis, general-axis and fixed bodies: Pinocchio's trunk_acc is the reference's."""
    import pinocchio  # noqa: F401
    from generator.interop.pin_urdf import PinURDF
    from generator.interop.urdf import export_urdf

    m = random_model(7, 8, gravity=False)
    text, _ = export_urdf(m)
    path = tmp_path / "m.urdf"
    path.write_text(text)
    pu = PinURDF(path, m)
    rng = np.random.default_rng(11)
    for _ in range(6):
        st = reference.random_state(m, rng)
        assert rel(pu.trunk_acc(st), reference.evaluate(m, st).dW01) < 1e-11


# ----------------------------------------------------------------------------- verify --with


def _verify(model, **kw):
    from generator.pipeline import generate
    from generator.verify import verify

    return verify(model, generate(model).files, states=4, libraries=("pinocchio", "biorbd"), selftest=False, **kw)


def _library_cells(report):
    return {k: c for k, c in report.cells.items() if k[1] in ("Pinocchio", "biorbd")}


@pytest.fixture(scope="module")
def tree():
    # prismatic, multi-axis and general axes, fixed bodies, a parameter, gravity
    m = random_model(5, 6, parametric=True, gravity=True)
    assert m.parameters and any(len(b.joints) > 1 for b in m.bodies)
    assert any(j.type == "prismatic" for b in m.bodies for j in b.joints)
    return m


def test_verify_with_the_libraries_on_a_random_tree(tree):
    import pinocchio  # noqa: F401
    import biorbd_casadi  # noqa: F401
    report = _verify(tree)
    cells = _library_cells(report)
    assert set(cells) == {("trunk_acc", "Pinocchio"), ("com", "Pinocchio"), ("momentum", "Pinocchio"),
                          ("body_poses", "Pinocchio"), ("trunk_acc", "biorbd")}
    assert all(c.n == 4 and c.rel < 1e-12 for c in cells.values()), cells
    assert report.ok, report.failures()


def test_verify_with_the_libraries_on_a_model_without_joints():
    import pinocchio  # noqa: F401
    import biorbd_casadi  # noqa: F401
    m = random_model(1, 1)
    assert m.nq == 0
    report = _verify(m)
    assert {k for k in _library_cells(report)} >= {("trunk_acc", "Pinocchio"), ("trunk_acc", "biorbd")}
    assert report.ok, report.failures()


def test_verify_reports_a_changed_inertia_in_the_libraries(tree, monkeypatch):
    """Ixx of the last body changed by 1e-6 of itself in the bioMod that biorbd reads and in
    Pinocchio's model: both fail, on trunk_acc (and Pinocchio on momentum), while the kinematic
    outputs, which do not depend on it, still pass."""
    import pinocchio as pin
    import biorbd_casadi  # noqa: F401
    from generator.interop import pinocchio as bridge
    from generator.verify import implementations as V

    export, build = V.export_biomod, bridge.build

    def changed_export(model, *a, **k):
        text, w = export(model, *a, **k)
        i = text.rindex("    inertia\n") + len("    inertia\n")
        end = text.index("\n", i)
        row = text[i:end].split()
        row[0] = repr(float(row[0]) * (1 + 1e-6))
        return text[:i] + "        " + " ".join(row) + text[end:], w

    def changed_build(model, p=None):
        pm, frame_of = build(model, p)
        inertia = pm.inertias[pm.njoints - 1]
        I = inertia.inertia.copy()
        I[0, 0] *= 1 + 1e-6
        pm.inertias[pm.njoints - 1] = pin.Inertia(inertia.mass, inertia.lever, I)
        return pm, frame_of

    monkeypatch.setattr(V, "export_biomod", changed_export)
    monkeypatch.setattr(bridge, "build", changed_build)
    report = _verify(tree)
    failed = {k for k, c in _library_cells(report).items() if c.failed}
    assert failed == {("trunk_acc", "Pinocchio"), ("momentum", "Pinocchio"), ("trunk_acc", "biorbd")}
    assert any(line.startswith("trunk_acc (biorbd): relative error") for line in report.failures())


# ----------------------------------------------------------------------------- bad input


def _cli(args, env_path=None, cwd=None):
    env = dict(os.environ)
    if env_path:
        env["PYTHONPATH"] = os.pathsep.join([str(env_path), str(ROOT)])
    return subprocess.run([PY, "-m", "generator.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd or ROOT, timeout=300, check=False)


def test_verify_with_a_library_that_is_not_installed(monkeypatch, capsys):
    from generator import cli

    monkeypatch.setitem(sys.modules, "biorbd_casadi", None)     # find_spec: None; import fails
    rc = cli.main(["verify", "two_link", "--states", "1", "--with", "biorbd"])
    out = capsys.readouterr().out
    assert rc == 0 and "skipped biorbd: biorbd_casadi is not installed" in out, out


def test_verify_with_a_biorbd_whose_import_fails(tmp_path):
    """Bug: a biorbd_casadi that is found but cannot be imported (a missing shared library)
    gave a Python traceback; it is one error line and exit status 2."""
    (tmp_path / "biorbd_casadi.py").write_text('raise ImportError("libbiorbd.so: cannot open shared object file")\n')
    res = _cli(["verify", "two_link", "--states", "1", "--with", "biorbd"], env_path=tmp_path)
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("spacegen: error:")]
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert len(errors) == 1 and "biorbd_casadi" in errors[0] and "libbiorbd.so" in errors[0], res.stderr


def test_verify_with_a_pinocchio_whose_import_fails(tmp_path):
    """The same for a pinocchio that is found but cannot be imported."""
    (tmp_path / "pinocchio.py").write_text('raise ImportError("libpinocchio.so: cannot open shared object file")\n')
    res = _cli(["verify", "two_link", "--states", "1", "--with", "pinocchio"], env_path=tmp_path)
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("spacegen: error:")]
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert len(errors) == 1 and "pinocchio" in errors[0] and "libpinocchio.so" in errors[0], res.stderr


def test_loading_a_biomod_keeps_the_process_locale(tmp_path):
    """biorbd's reader calls setlocale(LC_ALL, "C") and leaves it: after verify --with biorbd,
    open() in the same process (a notebook, the tests) read and wrote ASCII, not UTF-8."""
    import locale

    from generator.interop.biomod import export_biomod
    from generator.model import load_model
    text, _ = export_biomod(load_model("two_link"), "xyz")
    path = tmp_path / "two_link.bioMod"
    path.write_text(text, encoding="utf-8")
    before = locale.setlocale(locale.LC_ALL), locale.getpreferredencoding(False)
    B.biorbd_forward_dynamics(path)
    assert (locale.setlocale(locale.LC_ALL), locale.getpreferredencoding(False)) == before
