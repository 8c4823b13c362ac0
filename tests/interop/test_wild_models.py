"""Importers on models from the wild, trimmed to what showed a defect.

- bioptim's models start with ``root_actuated 0`` and ``external_forces 0`` (biorbd reads
  them): spacegen refused them as unknown blocks.
- OpenSim models converted to bioMod (bioptim's wholebody_model.bioMod) hang their root from
  ``base``, and write the free joint over two massless segments, translations then rotations:
  spacegen refused both (unknown parent; a root with translations only).

The files are in tests/data/wild/, each with its source in a comment. Where biorbd_casadi is
installed, the imported model is checked against biorbd's dynamics on the same file.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from generator import reference
from generator.errors import ModelError
from generator.interop import biomod as bio
from generator.interop import biorbd as biorbd_root
from tests.conftest import DATA, rel

WILD = DATA / "wild"
TOL = 1e-9


def _states(model, n=5, seed=3):
    rng = np.random.default_rng(seed)
    while n:
        st = reference.random_state(model, rng)
        if abs(math.cos(biorbd_root.root_state(st.M01, st.W01)[0][4])) < 0.2:
            continue     # Euler angles near gimbal lock
        n -= 1
        yield st


# ----------------------------------------------------------------------------- root_actuated, external_forces

def test_header_flags_of_bioptim_models_are_skipped_with_a_warning():
    res = bio.import_biomod(WILD / "barani_header.bioMod")
    assert res.model.nq == 5 and len(res.model.bodies) == 4
    text = "\n".join(res.warnings)
    assert "line 6: ignored 'root_actuated 0'" in text
    assert "line 7: ignored 'external_forces 0'" in text


def test_header_flags_import_gives_biorbds_dynamics():
    pytest.importorskip("biorbd_casadi")
    path = WILD / "barani_header.bioMod"
    model = bio.import_biomod(path).model
    fd, bm = biorbd_root.biorbd_forward_dynamics(path)
    assert bm.nbQ() == 6 + model.nq
    worst = 0.0
    for st in _states(model):
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01)
        qdd6 = np.array(fd(np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd)).ravel()
        theirs = biorbd_root.trunk_acc_from_root(q6, qd6, qdd6)
        worst = max(worst, rel(reference.trunk_acc(model, st.M01, st.W01, st.q, st.qd, st.qdd), theirs))
    assert worst < TOL, worst


@pytest.mark.parametrize("line, message", [
    ("root_actuated 2", "root_actuated must be 0 or 1, got 2"),
    ("external_forces", "external_forces"),
])
def test_header_flags_need_a_zero_or_one(line, message):
    text = (WILD / "barani_header.bioMod").read_text().replace("root_actuated 0", line)
    with pytest.raises(ModelError, match=message):
        bio.model_from_biomod(bio.parse_biomod(text, "h.bioMod"), "h.bioMod", "h")


# ----------------------------------------------------------------------------- parent base, split free joint

def test_osim_converted_root_is_read_as_the_free_trunk():
    res = bio.import_biomod(WILD / "osim_split_root.bioMod")
    m = res.model
    assert m.bodies[0].name == "pelvis_rotation_transform"
    assert m.coordinates == ("femur_r_rotation_transform_RotX", "femur_r_rotation_transform_RotY",
                             "femur_r_rotation_transform_RotZ", "tibia_r_rotation_transform_RotX")
    assert math.isclose(sum(float(b.mass) for b in m.bodies), 9.204490493727011 + 8.686014994691215
                        + 3.0380586098200664)
    text = "\n".join(res.warnings)
    assert "'pelvis_translation', 'pelvis_rotation_transform' (translations xyz, rotations xyz)" in text
    assert "dropped: root, ground" in text


def _biorbd_root_qdd(bm):
    """(Q, Qdot, QddotJoints) -> the root's six qddot from biorbd's mass matrix and nonlinear
    effects. (biorbd's ForwardDynamicsFreeFloatingBase takes only the first segment's three
    translations for the root of this file.)"""
    import casadi as ca

    n = bm.nbQ()
    Q, Qd, Qj = ca.MX.sym("Q", n), ca.MX.sym("Qd", n), ca.MX.sym("Qj", n - 6)
    M = bm.massMatrix(Q).to_mx()
    N = bm.NonLinearEffect(Q, Qd).to_mx()
    return ca.Function("root_qdd", [Q, Qd, Qj], [ca.solve(M[:6, :6], -(ca.mtimes(M[:6, 6:], Qj) + N[:6]))])


def _jcs(bm, q, segment):
    import casadi as ca

    names = [s.name().to_string() for s in bm.segments()]
    f = ca.Function("jcs", [], [bm.globalJCS(ca.MX(ca.DM(q)), names.index(segment)).to_mx()])
    return np.array(f()["o0"])


def test_osim_converted_root_gives_biorbds_dynamics(tmp_path):
    biorbd = pytest.importorskip("biorbd_casadi")
    model = bio.import_biomod(WILD / "osim_split_root.bioMod").model
    # biorbd reads the same file without its mesh file, and with 1e-15 kg on the segments that have no
    # mass (biorbd would give them 1e-8 kg, which moves the dynamics by about 1e-9)
    blocks = (WILD / "osim_split_root.bioMod").read_text().split("endsegment")
    text = "endsegment".join([b if "\tmass" in b else b + "\tmass\t1e-15\n" for b in blocks[:-1]] + blocks[-1:])
    text = "\n".join(ln for ln in text.splitlines() if not ln.strip().startswith(("meshfile", "meshscale")))
    path = tmp_path / "osim.bioMod"
    path.write_text(text)
    bm = biorbd.Model(str(path))
    assert bm.nbQ() == 6 + model.nq
    fd = _biorbd_root_qdd(bm)
    A = _jcs(bm, np.zeros(bm.nbQ()), "pelvis_translation")              # ground -> translations' frame
    B = np.linalg.solve(A, _jcs(bm, np.zeros(bm.nbQ()), "pelvis_rotation_transform"))
    worst = 0.0
    for st in _states(model):
        R = st.M01[:3, :3]
        th = biorbd_root.root_angles(B[:3, :3].T @ A[:3, :3].T @ R)
        p = A[:3, :3].T @ (st.M01[:3, 3] - A[:3, 3]) - B[:3, 3]
        pd = A[:3, :3].T @ R @ st.W01[3:]
        thd = np.linalg.solve(biorbd_root.euler_rate_matrix(th), st.W01[:3])
        q = np.concatenate([p, th, st.q])
        assert np.abs(_jcs(bm, q, "pelvis_rotation_transform") - st.M01).max() < 1e-12
        qdd6 = np.array(fd(q, np.concatenate([pd, thd, st.qd]), st.qdd)).ravel()
        Bt = B[:3, :3].T     # trunk_acc_from_root takes the trunk origin's velocity in the frame R01 R^T
        theirs = biorbd_root.trunk_acc_from_root(np.concatenate([p, th]), np.concatenate([Bt @ pd, thd]),
                                                 np.concatenate([Bt @ qdd6[:3], qdd6[3:]]))
        worst = max(worst, rel(reference.trunk_acc(model, st.M01, st.W01, st.q, st.qd, st.qdd), theirs))
    assert worst < TOL, worst


def test_unknown_parents_other_than_root_and_base_stay_errors():
    text = (WILD / "osim_split_root.bioMod").read_text().replace("parent\tbase", "parent\tbsae")
    with pytest.raises(ModelError, match="segment 'root' \\(line 10\\): unknown parent 'bsae'.*'root' and 'base'"):
        bio.model_from_biomod(bio.parse_biomod(text, "o.bioMod"), "o.bioMod", "o")


def test_a_segment_named_base_is_a_parent_like_any_other():
    text = (WILD / "osim_split_root.bioMod").read_text().replace("segment\troot\n\tparent\tbase",
                                                                 "segment\tbase\nendsegment\n\nsegment\troot\n\tparent\tbase")
    res = bio.model_from_biomod(bio.parse_biomod(text, "o.bioMod"), "o.bioMod", "o")
    assert "dropped: base, root, ground" in "\n".join(res.warnings)


def test_a_split_free_joint_with_mass_above_the_trunk_is_still_an_error():
    # a mass on the translations' segment would translate without turning: not a spacegen body
    text = (WILD / "osim_split_root.bioMod").read_text().replace(
        "\ttranslations\txyz\n", "\ttranslations\txyz\n\tmass\t1.0\n\tinertia_xxyyzz\t0.1\t0.1\t0.1\n")
    with pytest.raises(ModelError, match="segment 'pelvis_translation'.*the root, has translations xyz and"
                                         " rotations \\(none\\)"):
        bio.model_from_biomod(bio.parse_biomod(text, "o.bioMod"), "o.bioMod", "o")


def test_a_split_free_joint_with_a_branch_above_the_trunk_is_still_an_error():
    # a segment hung from the translations' frame would translate without turning with the trunk
    text = (WILD / "osim_split_root.bioMod").read_text() + (
        "segment\tside\n\tparent\tpelvis_translation\n\tmass\t1.0\n\tinertia_xxyyzz\t0.1\t0.1\t0.1\nendsegment\n")
    with pytest.raises(ModelError, match="segment 'pelvis_translation'.*the root"):
        bio.model_from_biomod(bio.parse_biomod(text, "o.bioMod"), "o.bioMod", "o")


def test_split_free_joint_rotations_first():
    # the other order: rotations, then translations; the trunk is the translations' segment
    text = (WILD / "osim_split_root.bioMod").read_text()
    text = (text.replace("\ttranslations\txyz\n", "\tT\n", 1).replace("\trotations\txyz\n", "\ttranslations\txyz\n", 1)
            .replace("\tT\n", "\trotations\txyz\n"))
    res = bio.model_from_biomod(bio.parse_biomod(text, "o.bioMod"), "o.bioMod", "o")
    assert res.model.bodies[0].name == "pelvis_rotation_transform" and res.model.nq == 4
    assert "'pelvis_translation', 'pelvis_rotation_transform' (translations xyz, rotations xyz)" in "\n".join(
        res.warnings)


# ----------------------------------------------------------------------------- yeadon's own sample files

def test_yeadon_sample_with_totalmass_minus_one_imports(capsys):
    pytest.importorskip("yeadon")
    from generator.interop.yeadon_import import import_yeadon

    res = import_yeadon(WILD / "yeadon_female1.txt")
    assert len(res.model.bodies) == 14 and 50 < sum(float(b.mass) for b in res.model.bodies) < 70
    text = "\n".join(res.warnings)
    assert "totalmass -1: no measured mass" in text
    # what yeadon prints is a warning of ours, not lines on stdout
    assert "yeadon: Fix: stadium set as circle with perimeter as given. (8 times)" in text
    assert "Fix:" not in capsys.readouterr().out


def test_yeadon_totalmass_other_than_minus_one_must_be_positive(tmp_path):
    pytest.importorskip("yeadon")
    from generator.interop.yeadon_import import import_yeadon

    path = tmp_path / "m.txt"
    path.write_text((WILD / "yeadon_female1.txt").read_text().replace("totalmass: -1", "totalmass: 0"))
    with pytest.raises(ModelError, match="totalmass: must be positive, got 0 \\(or -1"):
        import_yeadon(path)


def test_yeadon_total_mass_at_a_rounding_boundary_scales(tmp_path):
    # yeadon's male4.txt sample has totalmass 78.745; yeadon checks its scaled mass rounded to 0.01 and
    # failed here with --asymmetric ("Attempted to scale mass by a measured mass, but did not succeed")
    pytest.importorskip("yeadon")
    from generator.interop.yeadon_import import import_yeadon

    text = (WILD / "yeadon_female1.txt").read_text()
    path, near = tmp_path / "m.txt", tmp_path / "n.txt"
    path.write_text(text.replace("totalmass: -1", "totalmass: 78.745"))
    near.write_text(text.replace("totalmass: -1", "totalmass: 78.7451"))   # scaled by yeadon itself
    a = import_yeadon(path, symmetric=False).model
    b = import_yeadon(near, symmetric=False).model
    assert math.isclose(sum(float(x.mass) for x in a.bodies), 78.745, rel_tol=1e-12)
    r = 78.745 / 78.7451
    for x, y in zip(a.bodies, b.bodies):
        assert math.isclose(float(x.mass), r * float(y.mass), rel_tol=1e-12)
        assert np.allclose([float(v) for v in x.inertia], [r * float(v) for v in y.inertia], rtol=1e-12, atol=0)
        assert np.allclose([float(v) for v in x.com], [float(v) for v in y.com], rtol=0, atol=1e-14)
