"""Unusual but valid input, and malformed input, for the importers and exporters.

Valid files are checked against the library that defines the format on the same
file (Pinocchio's URDF parser, biorbd's bioMod reader); malformed ones must give a
ModelError naming the file and the item.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from generator import algebra as A
from generator import reference
from generator.errors import ModelError, SpacegenError
from generator.interop import biomod as bio
from generator.interop import biorbd as biorbd_root
from generator.interop.pin_urdf import PinURDF
from generator.interop.urdf import import_urdf
from generator.interop.yeadon_import import import_yeadon
from generator.model import load_model, load_model_text
from generator.rotations import check_sequence, rpy_from_matrix
from tests.conftest import DATA, ROOT, rel
from tests.interop.test_interop import YEADON_FILE, states, write


def _pin_agrees(path, m, rename=None):
    pu = PinURDF(path, m, rename)
    for st in states(m, 7, n=6):
        assert rel(reference.evaluate(m, st).dW01, pu.trunk_acc(st)) < 1e-12


def _biorbd_agrees(path, m, seq="xyz", tol=1e-9):
    f, bm = biorbd_root.biorbd_forward_dynamics(path)
    assert bm.nbQ() == 6 + m.nq
    checked = 0
    for st in states(m, 8, n=10):
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01, seq)
        if abs(math.cos(q6[4])) < 0.2:
            continue
        out = np.array(f(np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd)).ravel()
        assert rel(reference.evaluate(m, st).dW01, biorbd_root.trunk_acc_from_root(q6, qd6, out, seq)) < tol
        checked += 1
    assert checked >= 3


# ----------------------------------------------------------------------------- URDF

BOX = '<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'


def test_urdf_import_needs_no_mesh_library(tmp_path, monkeypatch):
    """Issue 13: the importer reads URDF with the standard library (yourdfpy pulled in
    trimesh's mesh stack), and still agrees with Pinocchio, rpy origins, mimic-free
    multi-joint chains and geometry included."""
    import sys

    for heavy in ("yourdfpy", "trimesh", "lxml", "urdf_parser_py"):
        monkeypatch.setitem(sys.modules, heavy, None)
    text = f"""<robot name="arm">
  <link name="base">{BOX}<visual><geometry><mesh filename="base.stl"/></geometry></visual></link>
  <link name="upper"><inertial><origin xyz="0.1 0.02 -0.3" rpy="0.3 -0.2 0.7"/><mass value="2.5"/>
    <inertia ixx="0.2" ixy="0.01" ixz="-0.02" iyy="0.15" iyz="0.005" izz="0.1"/></inertial></link>
  <link name="fore">{BOX}</link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0.2 0.4" rpy="0.1 0.2 -0.3"/><axis xyz="0 1 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="3"/></joint>
  <joint name="elbow" type="prismatic"><parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 -0.5"/><axis xyz="1 0 0"/><limit lower="0" upper="0.1" effort="1" velocity="1"/></joint>
  <transmission name="t"/>
</robot>"""
    path = write(tmp_path, "arm.urdf", text)
    res = import_urdf(path)
    assert [b.name for b in res.model.bodies] == ["base", "upper", "fore"] and res.model.nq == 2
    assert any("limits of 2 joint(s)" in w and "visual geometry of 1" in w and "1 <transmission>" in w
               for w in res.warnings), res.warnings
    _pin_agrees(path, res.model)


def test_urdf_massless_link_with_inertia_keeps_it_as_pinocchio(tmp_path):
    text = f"""<robot name="r">
  <link name="base">{BOX}</link>
  <link name="a"><inertial><origin xyz="0 0 -0.1"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="foot"><inertial><origin xyz="0.05 0 0" rpy="0.3 0.2 0.1"/><mass value="0"/>
    <inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0.001" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0.1 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="jf" type="fixed"><parent link="a"/><child link="foot"/><origin xyz="0 0 -0.2" rpy="0.1 0 0"/></joint>
</robot>"""
    path = write(tmp_path, "m0.urdf", text)
    m = import_urdf(path).model
    assert [b.name for b in m.bodies] == ["base", "a"]
    _pin_agrees(path, m)


@pytest.mark.parametrize("body, expected", [
    ('<link name="a">B</link><link name="b">B</link><joint name="j" type="revolute"><parent link="a"/>'
     '<child link="b"/><axis xyz="0 1"/></joint>', "joint 'j': <axis xyz=\"0 1\">: expected 3 number(s)"),
    ('<link name="a">B</link><link name="b">B</link><joint name="j" type="revolute"><parent link="a"/>'
     '<child link="b"/><axis xyz="1 0 0 0"/></joint>', "joint 'j': <axis xyz=\"1 0 0 0\">: expected 3 number(s)"),
    ('<link name="a">B</link><link name="b">B</link><joint name="j" type="revolute"><parent link="a"/>'
     '<child link="b"/><axis xyz="nan 0 0"/></joint>', "its <axis xyz> has non-finite or huge entries"),
    ('<link name="a">B</link><link name="b">B</link><joint name="j" type="revolute"><parent link="a"/>'
     '<child link="b"/><origin xyz="nan 0 0"/><axis xyz="1 0 0"/></joint>', "its <origin> has non-finite"),
    ('<link name="a"><inertial><mass value="nan"/></inertial></link>', "link 'a': its mass is not a finite number"),
    ('<link name="a"><inertial><mass value="1"/><inertia ixx="nan" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>'
     '</inertial></link>', "link 'a': its <inertia> has non-finite entries"),
    ('<link name="a">B</link><link name="b">B</link><joint name="j" type="fixed"><child link="b"/></joint>',
     "<joint> 'j' has no <parent link=...>"),
    ('', "<robot> has no <link>"),
    ('<link name="a">B</link><link name="b">B</link><joint name="j" type="revolute"><parent link="a"/>'
     '<child link="b"/><origin rpy="0 0"/><axis xyz="1 0 0"/></joint>',
     "joint 'j': <origin rpy=\"0 0\">: expected 3 number(s)"),
    ('<link name="a"><inertial><mass value="heavy"/></inertial></link>', "link 'a': <mass value=\"heavy\">"),
    ('<link name="base">B</link><link name="a">B</link><link name="b">B</link>'
     '<joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>'
     '<joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint>',
     "link(s) a, b are not connected to the root link 'base'"),
])
def test_urdf_malformed_elements_are_named(tmp_path, body, expected):
    path = write(tmp_path, "bad.urdf", f'<robot name="r">{body.replace("B", BOX)}</robot>')
    with pytest.raises(ModelError) as err:
        import_urdf(path)
    assert expected in str(err.value) and str(path) in str(err.value)


def test_urdf_root_element_and_robot_name(tmp_path):
    with pytest.raises(ModelError, match="the root element is <model>, not <robot>"):
        import_urdf(write(tmp_path, "a.urdf", '<model name="r"/>'))
    with pytest.raises(ModelError, match="<robot> has no name attribute"):
        import_urdf(write(tmp_path, "b.urdf", f'<robot><link name="a">{BOX}</link></robot>'))


def test_rpy_from_matrix_near_pitch_90_degrees():
    rng = np.random.default_rng(11)
    for _ in range(3000):
        pitch = math.pi / 2 - rng.choice([-1, 1]) * 10 ** rng.uniform(-12, -3)
        r = (rng.uniform(-3, 3), rng.choice([-1, 1]) * pitch, rng.uniform(-3, 3))
        R = np.asarray(A.rpy_matrix(r), float)
        out = rpy_from_matrix(R)
        assert np.max(np.abs(np.asarray(A.rpy_matrix(out), float) - R)) < 1e-9


def test_rpy_from_matrix_reproduces_r_to_rounding_near_pitch_90_degrees():
    """Within 1e-12 to 1e-3 rad of gimbal lock, R itself and R rounded through a product (as
    lock and the importers make placements): the angles give R back to rounding.  Roll from
    R's last row was off by up to 1e-9 there, and over it (a refused model) for 1 in 10."""
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(1500):
        d = rng.choice([-1, 1]) * 10 ** rng.uniform(-12, -3)
        R = np.asarray(A.rpy_matrix((rng.uniform(-3, 3), rng.choice([-1, 1]) * (math.pi / 2 - d),
                                     rng.uniform(-3, 3))), float)
        u = rng.normal(size=3)
        Rv = np.asarray(A.joint_matrix("revolute", u / np.linalg.norm(u), rng.uniform(-3, 3)), float)[:3, :3]
        for X in (R, R @ Rv.T @ Rv):
            worst = max(worst, float(np.max(np.abs(np.asarray(A.rpy_matrix(rpy_from_matrix(X)), float) - X))))
    assert worst < 1e-14, worst


# ----------------------------------------------------------------------------- bioMod

TWO = """version 4
segment base
    translations xyz
    rotations xyz
    mass 2
    inertia
        0.1 0 0
        0 0.2 0
        0 0 0.15
endsegment
segment a
    parent base
    RT 0.1 -0.2 0.3 xyz 0.05 0.1 0.3
    rotations yx
    mass 1.5
    com 0 0.01 -0.2
    inertia
        0.02 0 0
        0 0.03 0
        0 0 0.01
endsegment
"""


def test_biomod_block_comment_opener_inside_a_line_comment(tmp_path):
    text = "// meshes are in geometry/*.vtp\n" + TWO + "/* end */\n"
    path = write(tmp_path, "c.bioMod", text)
    m = bio.import_biomod(path).model
    assert [b.name for b in m.bodies] == ["base", "a"]
    _biorbd_agrees(path, m)
    with pytest.raises(ModelError, match="line 1: a '/\\*' comment is never closed"):
        bio.parse_biomod("/* open\n" + TWO, "open.bioMod")


def test_biomod_version_3_reads_rt_as_euler_angles_as_biorbd(tmp_path):
    path = write(tmp_path, "v3.bioMod", TWO.replace("version 4", "version 3"))
    m = bio.import_biomod(path).model
    _biorbd_agrees(path, m)


def test_biomod_rt_matrix_with_few_digits_is_made_a_rotation(tmp_path):
    R = np.asarray(A.rot_x(0.3) @ A.rot_y(-0.45) @ A.rot_z(1.1), float)
    rows = [" ".join(f"{x:.6f}" for x in R[r]) + f" {t}" for r, t in zip(range(3), (0.05, 0.1, 0.3))]
    rt = "    RTinMatrix 1\n    RT\n        " + "\n        ".join(rows) + "\n        0 0 0 1\n"
    path = write(tmp_path, "rt6.bioMod", TWO.replace("    RT 0.1 -0.2 0.3 xyz 0.05 0.1 0.3\n", rt))
    res = bio.import_biomod(path)
    assert any("replaced by the nearest rotation matrix" in w for w in res.warnings)
    Rm = np.asarray(A.rpy_matrix(res.model.bodies[1].rpy), float)
    assert np.max(np.abs(Rm.T @ Rm - np.eye(3))) < 1e-14 and np.max(np.abs(Rm - R)) < 1e-6
    # biorbd uses the rounded matrix as written: the two agree to its rounding
    _biorbd_agrees(path, res.model, tol=1e-5)


def test_biomod_massless_fixed_segment_keeps_its_inertia_as_biorbd(tmp_path):
    extra = """segment tip
    parent a
    RT 0 0 0 xyz 0 0 -0.3
    mass 0
    inertia
        0.01 0.001 0
        0.001 0.02 0
        0 0 0.03
endsegment
"""
    path = write(tmp_path, "tip.bioMod", TWO.replace("mass 1.5", "mass 1.5\n    jointDampings 0.1 0.2") + extra)
    res = bio.import_biomod(path)
    assert [b.name for b in res.model.bodies] == ["base", "a"]
    assert any("joint dampings" in w for w in res.warnings)
    _biorbd_agrees(path, res.model)


@pytest.mark.parametrize("text, expected", [
    (TWO.replace("segment a", "marker M1\n    parent base\n    position 0 0 0\nsegment a"),
     "line 11: marker 'M1': no 'endmarker' before the 'segment' on line 14"),
    (TWO.replace("version 4", "version 5"), "line 1: version 5: biorbd reads bioMod versions 1 to 4"),
    (TWO.replace("    rotations yx\n", "    rotations yx\n    RTinMatrix 0\n"),
     "segment 'a': RTinMatrix after the RT of line"),
    ("version 4\nvariables\n $a 1\n $a 2\nendvariables\n" + TWO[10:], "line 4: variable $a is defined twice"),
    (TWO.replace("mass 1.5", "mass 1.5\n    inertia_xxyyzz 1 1 1"), "segment 'a': a second inertia"),
    (TWO.replace("mass 1.5", "mass 2^3"), "powers are not bioMod arithmetic"),
    (TWO.replace("mass 1.5", "mass 1_5"), "segment 'a': mass: '1_5' is not a number"),
])
def test_biomod_malformed_input_is_named(text, expected):
    with pytest.raises(ModelError) as err:
        bio.parse_biomod(text, "bad.bioMod")
    assert expected in str(err.value) and "bad.bioMod" in str(err.value)


def test_biomod_second_com_or_mass_is_a_warning():
    bm = bio.parse_biomod(TWO.replace("mass 1.5", "mass 1.5\n    com 0 0 -0.1\n    mass 2"), "w.bioMod")
    a = bm.segments[1]
    assert a.mass == 2.0 and np.allclose(a.com, [0.0, 0.01, -0.2])     # the last ones, as biorbd
    assert sum("the last one is used" in w for w in bm.warnings) == 2


def test_biomod_inertiamatrix_is_inertia(tmp_path):
    a = bio.parse_biomod(TWO, "a.bioMod").segments[1].inertia
    b = bio.parse_biomod(TWO.replace("inertia\n        0.02", "inertiamatrix\n        0.02"), "b.bioMod").segments[1]
    assert np.array_equal(a, b.inertia)


def test_biomod_segment_that_is_its_own_parent(tmp_path):
    path = write(tmp_path, "self.bioMod", TWO.replace("parent base", "parent a"))
    with pytest.raises(ModelError, match="segment 'a' \\(line 11\\) is its own parent"):
        bio.import_biomod(path)


def test_biomod_export_of_a_body_named_root(tmp_path):

    import generator

    src = (Path(generator.__file__).parent / "models" / "two_link.toml").read_text()
    for name in ("root", "Root"):
        m = load_model_text(src.replace('"link1"', f'"{name}"'), f"{name}.toml")
        assert m.bodies[0].name == name
        out, warnings = bio.export_biomod(m)
        assert any(f"biorbd reads 'parent {name}' as the ground" in w for w in warnings)
        _biorbd_agrees(write(tmp_path, f"{name}.bioMod", out), m)


# ----------------------------------------------------------------------------- yeadon

@pytest.mark.parametrize("change, expected", [
    (("Ls1L: 0.055", "Ls1L: abc"), "Ls1L: 'abc' is not a number"),
    (("totalmass: 74.0", "totalmass: -5"), "totalmass: must be positive, got -5"),
    (("totalmass: 74.0", "totalmass: .nan"), "totalmass: nan is not finite"),
    (("Ls2L: 0.190", "Ls2L: 0.190\nLs2L: 0.2"), "Ls2L is given twice"),
])
def test_yeadon_bad_values_are_named(tmp_path, change, expected):
    path = write(tmp_path, "bad.txt", YEADON_FILE.read_text().replace(*change))
    with pytest.raises(ModelError) as err:
        import_yeadon(path)
    assert expected in str(err.value) and str(path) in str(err.value)


@pytest.mark.parametrize("text, expected", [
    ("Ls0p: 0.9\nLs1p: [1, 2\nLs2p: 0.8\n", "line 3, column 5: not a yeadon measurement file (YAML `key: value`"
                                           " lines): expected ',' or ']', but got ':'"),
    ("Ls0p: 0.9\n  Ls1p: 0.8\n", "line 2, column 7: not a yeadon measurement file (YAML `key: value` lines):"
                                 " mapping values are not allowed here"),
    ("Ls0p: !!python/object:os.system {}\n", "line 1, column 7: not a yeadon measurement file (YAML `key: value`"
                                            " lines): the tag !!python/object:os.system is not allowed (a"
                                            " measurement is a plain number)"),
])
def test_yeadon_yaml_errors_are_one_line(tmp_path, capsys, text, expected):
    from generator.cli import main

    path = write(tmp_path, "bad.yaml", text)
    assert main(["import", str(path), "-o", str(tmp_path / "m.toml")]) == 2
    assert capsys.readouterr().err == f"spacegen: error: {path}: {expected}\n"
    assert not (tmp_path / "m.toml").exists()


def test_yeadon_empty_file_and_implausible_units(tmp_path):
    with pytest.raises(ModelError, match="not a yeadon measurement file"):
        import_yeadon(write(tmp_path, "empty.txt", ""))
    mm = write(tmp_path, "mm.txt", YEADON_FILE.read_text().replace("measurementconversionfactor: 1",
                                                                    "measurementconversionfactor: 1000"))
    res = import_yeadon(mm)
    assert any("implausible for a person" in w for w in res.warnings)
    assert not any("implausible" in w for w in import_yeadon(YEADON_FILE).warnings)


def test_biomod_unnamed_loopconstraint_is_listed_by_its_line():
    loop = ("loopconstraint\n    predecessor base\n    successor a\n    RTpredecessor 0 0 0 xyz 0 0 0\n"
            "    RTsuccessor 0 0 0 xyz 0 0 0\n    axis 1 0 0 0 0 0\n    stabilizationParameter 0.1\n"
            "endloopconstraint\n")
    bm = bio.parse_biomod(TWO + loop + "marker M\n    parent a\nendmarker\n", "loop.bioMod")
    assert [s.name for s in bm.segments] == ["base", "a"]
    line = TWO.count("\n") + 1
    assert any(f"ignored 1 loopconstraint block(s) (line {line})" in w for w in bm.warnings)
    assert any("ignored 1 marker block(s) (M)" in w for w in bm.warnings)


def test_urdf_export_renames_a_joint_called_root_joint(tmp_path):
    """Pinocchio's free-flyer is called root_joint: a model joint of that name would
    take its place and move the wrong body."""
    from generator.interop.urdf import export_urdf

    text = tmp_path / "m.toml"
    src = (ROOT / "generator" / "models" / "two_link.toml").read_text().replace('name = "q1"', 'name = "root_joint"')
    assert 'name = "root_joint"' in src
    text.write_text(src)
    m = load_model(str(text))
    urdf, warnings = export_urdf(m)
    assert any("joint 'root_joint' is written as 'root_joint_2'" in w and "m.toml" in w for w in warnings)
    path = write(tmp_path, "m.urdf", urdf)
    _pin_agrees(path, m, {"root_joint_2": "root_joint"})


@pytest.mark.parametrize("folder", ["a--b", "line\nbreak", "end-"])
def test_exported_comments_survive_odd_source_paths(tmp_path, folder):
    """The model's path is quoted in the files' comments: no '--' in XML comments, no
    line break in '//' or '#' comments, so each file reads back."""
    from generator.interop.urdf import export_urdf
    from generator.model.lock import lock_joints

    d = tmp_path / folder
    d.mkdir()
    path = d / "m.toml"
    path.write_text((ROOT / "generator" / "models" / "two_link.toml").read_text())
    m = load_model(str(path))
    urdf = write(tmp_path, "m.urdf", export_urdf(m)[0])
    assert len(import_urdf(urdf).model.bodies) == len(m.bodies)
    bmod = write(tmp_path, "m.bioMod", bio.export_biomod(m)[0])
    assert len(bio.import_biomod(bmod).model.bodies) == len(m.bodies)
    locked = lock_joints(m, {m.coordinates[-1]: 0.0})
    again = load_model_text(locked.toml(), "locked.toml")
    assert again.nq == m.nq - 1


@pytest.mark.parametrize("given, expected", [
    ("Subject 01 (left)", "Subject_01_left"), ("my-robot-", "my_robot"), ("r--2", "r_2"),
    ("_r", "r"), ("2arm", "model_2arm"), ("for", "for_model"), ("-", "model")])
def test_imported_model_names_become_valid_model_names(tmp_path, given, expected):
    from generator.interop.urdf import export_urdf
    from generator.model import model_from_dict
    from generator.model.names import model_identifier

    assert model_identifier(given) == expected
    base = load_model("two_link")
    urdf = write(tmp_path, "r.urdf", export_urdf(base)[0].replace('<robot name="two_link"', f'<robot name="{given}"'))
    res = import_urdf(urdf)
    assert res.model.name == expected
    model_from_dict(res.data)


def test_an_imported_name_that_stays_invalid_suggests_name(tmp_path):
    from generator.interop.urdf import export_urdf

    urdf = write(tmp_path, "r.urdf", export_urdf(load_model("two_link"))[0]
                 .replace('<robot name="two_link"', '<robot name="math"'))
    with pytest.raises(ModelError, match="would hide the standard C header.*--name"):
        import_urdf(urdf)


def test_biomod_repeated_rotation_axis_as_biorbd(tmp_path):
    path = write(tmp_path, "zxz.bioMod", TWO.replace("    rotations yx\n", "    rotations zxz\n"))
    res = bio.import_biomod(path)
    assert [j.name for j in res.model.joints] == ["a_RotZ", "a_RotX", "a_RotZ2"]
    _biorbd_agrees(path, res.model)


def test_biomod_root_rt_is_replaced_with_a_warning(tmp_path):
    text = TWO.replace("segment base\n", "segment base\n    RT 0.1 0.2 0.3 xyz 0.4 0.5 0.6\n", 1)
    res = bio.import_biomod(write(tmp_path, "rt.bioMod", text))
    assert any("the root, has an RT" in w and "rt.bioMod" in w for w in res.warnings)
    plain = bio.import_biomod(write(tmp_path, "plain.bioMod", TWO))
    assert not any("has an RT" in w for w in plain.warnings)
    assert res.model.bodies == plain.model.bodies


def test_cli_import_export_option_misuse(tmp_path, capsys):
    from generator.cli import main

    def err(args):
        assert main(args) == 2
        e = capsys.readouterr().err
        assert len(e.strip().splitlines()) == 1 and "Traceback" not in e
        return e

    urdf = tmp_path / "t.urdf"
    assert main(["export", "two_link", "-o", str(urdf)]) == 0
    capsys.readouterr()
    out = str(tmp_path / "o.toml")
    assert "--free-root applies to biomod files only, this is urdf" in err(["import", str(urdf), "--free-root", "-o", out])
    assert "--density-set applies to yeadon" in err(["import", str(urdf), "--density-set", "Dempster", "-o", out])
    assert "--asymmetric applies to yeadon" in err(["import", str(urdf), "--asymmetric", "-o", out])
    for name in ("d.urdf", "plain"):       # a folder is a folder, whatever its suffix
        (tmp_path / name).mkdir()
        assert err(["import", str(tmp_path / name), "-o", out]) == (
            f"spacegen: error: {tmp_path / name}: is a folder; give the URDF, bioMod or yeadon file to import\n")
    assert err(["import", str(tmp_path / "nope.dat"), "-o", out]) == (
        f"spacegen: error: {tmp_path / 'nope.dat'}: no such file\n")
    assert "root rotation sequence ''" in err(["export", "two_link", "--root-rotations", "", "-o",
                                               str(tmp_path / "r.bioMod")])


def test_export_warns_about_parameters_and_reimport_keeps_quiet_about_its_own_limits(tmp_path, capsys):
    from generator.cli import main

    src = DATA / "param_axes.toml"
    urdf = tmp_path / "p.urdf"
    assert main(["export", str(src), "-o", str(urdf)]) == 0
    assert "the parameters are written at their default values" in capsys.readouterr().err
    slide = (ROOT / "generator" / "models" / "two_link.toml").read_text().replace(
        'type = "revolute", axis = "z"', 'type = "prismatic", axis = "x"')
    (tmp_path / "s.toml").write_text(slide)
    assert main(["export", str(tmp_path / "s.toml"), "-o", str(tmp_path / "s.urdf")]) == 0
    capsys.readouterr()
    assert main(["import", str(tmp_path / "s.urdf"), "-o", str(tmp_path / "back.toml")]) == 0
    assert "limits" not in capsys.readouterr().err
    text = (tmp_path / "s.urdf").read_text().replace('lower="-1000000.0"', 'lower="-0.5"')
    (tmp_path / "lim.urdf").write_text(text)
    assert main(["import", str(tmp_path / "lim.urdf"), "-o", str(tmp_path / "lim.toml")]) == 0
    assert "limits of 1 joint(s)" in capsys.readouterr().err


def test_written_files_do_not_depend_on_how_the_model_path_is_spelled(tmp_path, monkeypatch):
    """lock, export: the same model file gives the same bytes, whatever the path given (their
    comments name the file, not the path), so C generated from a locked model is the same too."""
    from generator.interop.urdf import export_urdf
    from generator.model.lock import lock_joints

    (tmp_path / "d").mkdir()
    path = tmp_path / "d" / "m.toml"
    path.write_text((ROOT / "generator" / "models" / "two_link.toml").read_text())
    monkeypatch.chdir(tmp_path)
    texts = []
    for spelling in ("d/m.toml", str(path), "./d/../d/m.toml"):
        m = load_model(spelling)
        texts.append((export_urdf(m)[0], bio.export_biomod(m)[0], lock_joints(m, {m.coordinates[-1]: 0.0}).toml()))
    assert texts[0] == texts[1] == texts[2]
    assert "(m.toml)" in texts[0][2]


@pytest.mark.parametrize("inertial, joint_extra, message", [
    ('<mass/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>', "",
     "link 'l1': <mass> has no value attribute"),
    ('<mass value="1"/><inertia ixx="0.1" iyy="0.1"/>', "",
     "link 'l1': <inertia> has no ixy, ixz, iyz, izz attributes"),
    ('<mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>', '<mimic/>',
     "joint 'j1': <mimic> has no joint attribute"),
])
def test_urdf_attributes_urdfdom_requires(tmp_path, inertial, joint_extra, message):
    """Missing, they are errors, as urdfdom (Pinocchio's parser) makes them: not a traceback,
    not zeros."""
    urdf = ('<robot name="r"><link name="base"><inertial><mass value="2"/>'
            '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
            f'<link name="l1"><inertial>{inertial}</inertial></link>'
            f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>'
            f'<limit lower="-1" upper="1" effort="1" velocity="1"/>{joint_extra}</joint></robot>')
    with pytest.raises(ModelError, match=message):
        import_urdf(write(tmp_path, "r.urdf", urdf))


def test_biomod_short_vector_names_its_own_line(tmp_path):
    text = ("version 4\nsegment R\n    translations xyz\n    rotations xyz\n    mass 1\n"
            "    inertia_xxyyzz 0.1 0.1 0.1\nendsegment\nsegment A\n    parent R\n    rotations x\n    mass 1\n"
            "    com 0 0\n    inertia_xxyyzz 0.1 0.1 0.1\nendsegment\n")
    with pytest.raises(ModelError, match=r"m.bioMod: line 12: segment 'A': com: expected 3 numbers, got 2 and then"
                                         r" 'inertia_xxyyzz' \(line 13\)"):
        bio.import_biomod(write(tmp_path, "m.bioMod", text))


def test_root_rotations_in_upper_case_are_told_to_be_lower_case():
    with pytest.raises(SpacegenError, match="write the axes in lower case, 'xyz'"):
        check_sequence("XYZ")
