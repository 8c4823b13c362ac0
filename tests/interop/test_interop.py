"""Import and export: URDF, bioMod, yeadon measurements, the CLI subcommands.

The importers are checked against the libraries that read the same files
(Pinocchio's own URDF parser, biorbd's bioMod reader, yeadon's inertias), and
every exporter by a round trip model -> file -> model that keeps every quantity.
"""

import argparse
import math
import tomllib

import numpy as np
import pytest

from generator import algebra as A
from generator import reference, rotations
from generator.cli.interop import register
from generator.errors import ModelError, SpacegenError
from generator.interop import biomod as bio
from generator.interop import biorbd as biorbd_root
from generator.interop.pin_urdf import PinURDF
from generator.interop.urdf import export_urdf, import_urdf
from generator.interop.yeadon_import import R_OURS_YEADON, import_yeadon
from generator.model import chain, load_model, load_model_text
from generator.model.random_tree import random_model
from generator.model.tree import dump_toml
from tests.conftest import DATA, rel
from tests.conftest import states as random_states

YEADON_FILE = DATA / "yeadon_measurements.txt"


def states(model, seed, n=20):
    """Random states at the parameters' default values (what an exported file holds)."""
    out = random_states(model, seed, n)
    for st in out:
        st.p = None
    return out


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def assert_same_model(a, b, tol=1e-12):
    """Every quantity of two models: bodies, parents, placements, axes, masses, com, inertia."""
    va, vb = a.resolver(None), b.resolver(None)
    assert [x.name for x in a.bodies] == [x.name for x in b.bodies]
    assert [x.parent for x in a.bodies] == [x.parent for x in b.bodies]
    assert a.coordinates == b.coordinates
    assert np.allclose([va(g) for g in a.gravity], [vb(g) for g in b.gravity], rtol=0, atol=tol)
    for x, y in zip(a.bodies, b.bodies):
        assert np.allclose(chain.placement(x, va).astype(float), chain.placement(y, vb).astype(float),
                           rtol=0, atol=tol), x.name
        assert [j.type for j in x.joints] == [j.type for j in y.joints], x.name
        for jx, jy in zip(x.joints, y.joints):
            assert np.allclose(chain.joint_axis(jx, va), chain.joint_axis(jy, vb), rtol=0, atol=tol), jx.name
        assert math.isclose(va(x.mass), vb(y.mass), rel_tol=tol)
        assert np.allclose([va(v) for v in x.com], [vb(v) for v in y.com], rtol=0, atol=tol), x.name
        assert np.allclose([va(v) for v in x.inertia], [vb(v) for v in y.inertia], rtol=tol, atol=tol), x.name
    for st in states(a, 7, 10):
        assert rel(reference.evaluate(b, st).dW01, reference.evaluate(a, st).dW01) < 1e-12


# ----------------------------------------------------------------------------- URDF import

ARM_URDF = """<?xml version="1.0"?>
<robot name="test-arm">
  <link name="base">
    <inertial>
      <origin xyz="0.01 -0.02 0.05" rpy="0.1 -0.2 0.3"/>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.06" iyz="0.003" izz="0.04"/>
    </inertial>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </link>
  <link name="imu"/>
  <link name="upper-arm">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0.4 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <link name="2nd_link">
    <inertial>
      <origin xyz="0.02 0 -0.1"/>
      <mass value="0.8"/>
      <inertia ixx="0.004" ixy="0.0001" ixz="0" iyy="0.005" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <link name="slider">
    <inertial>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="tool">
    <inertial>
      <origin xyz="0 0.01 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
  <joint name="imu_fixed" type="fixed">
    <parent link="base"/><child link="imu"/>
    <origin xyz="0 0 0.1"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper-arm"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.5 -0.3 1.2"/>
    <axis xyz="0 1 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="5"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper-arm"/><child link="2nd_link"/>
    <origin xyz="0 0 -0.3"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="2nd_link"/><child link="slider"/>
    <origin xyz="0 0 -0.2" rpy="0 0 0.7"/>
    <axis xyz="0.6 0 0.8"/>
    <limit lower="-0.1" upper="0.1" effort="10" velocity="5"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="slider"/><child link="tool"/>
    <origin xyz="0.05 0 0" rpy="0 1.0 0"/>
  </joint>
  <transmission name="t1"><type>x</type></transmission>
</robot>
"""


def test_urdf_import_matches_pinocchio_on_the_same_file(tmp_path):
    path = write(tmp_path, "arm.urdf", ARM_URDF)
    res = import_urdf(path)
    m = res.model
    assert m.name == "test_arm"
    assert [b.name for b in m.bodies] == ["base", "upper_arm", "body_2nd_link", "slider", "tool"]
    assert m.coordinates == ("shoulder", "elbow", "slide")
    assert [j.type for j in m.joints] == ["revolute", "revolute", "prismatic"]
    text = "\n".join(res.warnings)
    assert "'upper-arm' -> 'upper_arm'" in text and "2nd_link" in text      # renamed, and said so
    assert "link 'imu' has no mass: merged into its parent link 'base'" in text
    assert "limits of 2 joint(s)" in text and "<transmission>" in text and "damping" in text
    pu = PinURDF(path, m)
    for st in states(m, 1):
        assert rel(reference.evaluate(m, st).dW01, pu.trunk_acc(st)) < 1e-12
    # the TOML text is a valid model file with the same numbers
    again = load_model_text(res.toml(), "arm.toml")
    assert_same_model(m, again, tol=0.0)


def test_urdf_names_are_sanitised_into_identifiers(tmp_path):
    res = import_urdf(write(tmp_path, "arm.urdf", ARM_URDF))
    names = [b.name for b in res.model.bodies]
    assert "upper_arm" in names and all(n.isidentifier() for n in names)
    assert "body_2nd_link" in names


def _urdf(body: str, name="r") -> str:
    box = '<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
    return f'<robot name="{name}">' + body.replace("INERTIAL", box) + "</robot>"


@pytest.mark.parametrize("body, expected", [
    ('<link name="a">INERTIAL</link><link name="b">INERTIAL</link><joint name="j" type="revolute">'
     '<parent link="a"/><child link="b"/><axis xyz="1 0 0"/><mimic joint="k"/></joint>',
     "joint 'j' (type revolute, child link 'b') mimics joint 'k'"),
    ('<link name="a">INERTIAL</link><link name="b">INERTIAL</link><joint name="j" type="planar">'
     '<parent link="a"/><child link="b"/></joint>', "joint 'j' (type planar, child link 'b'): planar joints are not supported"),
    ('<link name="a">INERTIAL</link><link name="b">INERTIAL</link><joint name="j" type="floating">'
     '<parent link="a"/><child link="b"/></joint>', "floating joints are not supported below the root"),
    ('<link name="world"/><link name="b">INERTIAL</link><joint name="j" type="planar">'
     '<parent link="world"/><child link="b"/></joint>',
     "joint 'j' (type planar, child link 'b'): the massless root link 'world' holds the robot by a planar joint:"
     " spacegen's trunk flies freely in space (give the joint type floating for a free flight)"),
    ('<link name="a">INERTIAL</link><link name="b"/><joint name="j" type="revolute">'
     '<parent link="a"/><child link="b"/><axis xyz="1 0 0"/></joint>',
     "link 'b' has no mass but is moved by joint(s) 'j'"),
    ('<link name="a"/><link name="b">INERTIAL</link><joint name="j" type="revolute">'
     '<parent link="a"/><child link="b"/><axis xyz="1 0 0"/></joint>',
     "link 'a' (the free-floating trunk) has no mass and no body is fixed to it"),
    ('<link name="a">INERTIAL</link><link name="b-c">INERTIAL</link><link name="b_c">INERTIAL</link>'
     '<joint name="j" type="fixed"><parent link="a"/><child link="b-c"/></joint>'
     '<joint name="k" type="fixed"><parent link="a"/><child link="b_c"/></joint>',
     "body 'b_c': its C name 'b_c' clashes with that of 'b-c'"),
    ('<link name="a">INERTIAL</link><link name="' + "x" * 70 + '">INERTIAL</link>'
     '<joint name="j" type="fixed"><parent link="a"/><child link="' + "x" * 70 + '"/></joint>',
     "the name is longer than 63 characters"),
    ('<link name="a">INERTIAL</link><link name="b">INERTIAL</link>', "2 root links (a, b)"),
    ('<link name="a">INERTIAL</link><joint name="j" type="fixed"><parent link="a"/><child link="zz"/></joint>',
     "joint 'j': its child link 'zz' is not defined"),
    ('<link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>'
     '</inertial></link>', "breaks the triangle inequality"),
])
def test_urdf_unsupported_input_is_reported(tmp_path, body, expected):
    path = write(tmp_path, "bad.urdf", _urdf(body))
    with pytest.raises(ModelError) as err:
        import_urdf(path)
    assert expected in str(err.value)
    assert str(path) in str(err.value)


def test_urdf_not_xml_is_reported(tmp_path):
    path = write(tmp_path, "bad.urdf", "<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="not a valid XML file"):
        import_urdf(path)
    with pytest.raises(ModelError, match="no such file"):
        import_urdf(tmp_path / "missing.urdf")


def test_urdf_world_link_with_floating_joint_is_dropped(tmp_path):
    body = ('<link name="world"/><link name="a">INERTIAL</link><link name="b">INERTIAL</link>'
            '<joint name="free" type="floating"><parent link="world"/><child link="a"/></joint>'
            '<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>')
    res = import_urdf(write(tmp_path, "w.urdf", _urdf(body)))
    assert [b.name for b in res.model.bodies] == ["a", "b"]
    assert any("'world' is dropped" in w for w in res.warnings)


def test_urdf_mimic_on_fixed_joint_is_a_warning(tmp_path):
    body = ('<link name="a">INERTIAL</link><link name="b">INERTIAL</link><joint name="j" type="fixed">'
            '<parent link="a"/><child link="b"/><mimic joint="k"/></joint>')
    res = import_urdf(write(tmp_path, "m.urdf", _urdf(body)))
    assert any("<mimic> of 1 fixed joint(s) is ignored" in w for w in res.warnings)


# ----------------------------------------------------------------------------- URDF export

ROUND_TRIP_MODELS = ["gymnast", "two_link", "random:3:8", "random:21:12", "random:5:10:p"]


def model_of(spec):
    if spec.startswith("random:"):
        parts = spec.split(":")
        return random_model(int(parts[1]), int(parts[2]), parametric=len(parts) > 3)
    return load_model(spec)


@pytest.mark.parametrize("spec", ROUND_TRIP_MODELS)
def test_urdf_round_trip_keeps_every_quantity(tmp_path, spec):
    m = model_of(spec)
    text, warnings = export_urdf(m)
    path = write(tmp_path, f"{m.name}.urdf", text)
    back = import_urdf(path, gravity=[float(m.resolver()(g)) for g in m.gravity]).model
    assert_same_model(m, back)
    assert back.name == m.name


@pytest.mark.parametrize("spec", ["gymnast", "random:21:12"])
def test_exported_urdf_loads_in_pinocchio_with_the_same_dynamics(tmp_path, spec):
    from generator.model import model_from_dict
    from generator.model.random_tree import random_model_dict

    if spec.startswith("random"):
        text, warnings = export_urdf(model_of(spec))
        assert any("URDF has no gravity" in w for w in warnings)
        m = model_from_dict({**random_model_dict(21, 12), "gravity": [0.0, 0.0, -9.81]})
    else:
        m = model_of(spec)
    text, warnings = export_urdf(m)
    assert not warnings
    path = write(tmp_path, "m.urdf", text)
    pu = PinURDF(path, m)
    for st in states(m, 3):
        assert rel(reference.evaluate(m, st).dW01, pu.trunk_acc(st)) < 1e-12


def test_urdf_export_is_xml_with_multi_axis_chains():
    import xml.etree.ElementTree as ET
    text, _ = export_urdf(load_model("gymnast"))
    root = ET.fromstring(text)
    links = [el.get("name") for el in root.iter("link")]
    joints = [el for el in root.iter("joint")]
    assert "head__neck_flex" in links and "head" in links
    assert {j.get("type") for j in joints} == {"continuous"}
    assert len(joints) == 29


def test_export_writes_parameters_at_their_defaults():
    m = random_model(5, 10, parametric=True)
    assert m.parameters
    text, _ = export_urdf(m)
    name, value = m.parameters[0]
    assert f"{name} = {value!r}" in text
    assert f'value="{value!r}"' in text
    btext, _ = bio.export_biomod(m)
    assert f"mass {value!r}" in btext


# ----------------------------------------------------------------------------- bioMod parser and import

HAND_BIOMOD = """version 4
// A hand-written bioMod with most of the format's features.
/* a block
   comment */
gravity 0 0 -9.81

variables
    $len 0.4
    $half 0.2
endvariables

segment Pelvis
    translations xyz
    rotations xyz
    rangesQ -1 1  -1 1  -1 1  -pi pi  -pi pi  -pi pi
    mass 10.5
    com 0.0 0.01 0.1
    inertia
        0.1 0.001 0
        0.001 0.12 0.002
        0 0.002 0.09
    mesh 0 0 0
    mesh 0.1 0 0
endsegment

marker PelvisMarker
    parent Pelvis
    position 0.1 0.0 0.0
endmarker

segment Thorax
    parent Pelvis
    RTinMatrix 1
    RT
        1 0 0 0
        0 0.8 -0.6 0
        0 0.6 0.8 $len
        0 0 0 1
    rotations zx
    mass 8.0
    com 0 0 0.2
    inertia_xxyyzz 0.2 0.15 0.1
    mesh 0 0 0
    mesh 0 0 0.3
    meshcolor 1 0 0
    meshscale 1 1 1
endsegment

segment Arm
    parent Thorax
    RT 0.3 -0.2 pi/4 xyz 0.1 0.2 $half
    translations y
    rotations xy
    ranges -0.1 0.1 -pi pi -pi/2 pi/2
    mass 2*1.5
    com 0 0 -0.15
    inertia
        0.02 0 0
        0 0.02 0
        0 0 0.004
endsegment

segment HandOffset
    parent Arm
    RT 0 0 0 xyz 0 0 -0.3
    rotations z
    mass 0
endsegment

segment Hand
    parent HandOffset
    RT 0 0.5 0 zyx 0 0 0
    rotations x
    mass 0.5
    com 0 0 -0.05
    inertia
        0.001 0 0
        0 0.001 0
        0 0 0.0005
endsegment

contact HandContact
    parent Hand
    position 0 0 -0.1
    axis z
endcontact
"""


def test_biomod_import_matches_biorbd_on_the_same_file(tmp_path):
    path = write(tmp_path, "hand.bioMod", HAND_BIOMOD)
    res = bio.import_biomod(path)
    m = res.model
    assert [b.name for b in m.bodies] == ["Pelvis", "Thorax", "Arm", "Hand"]
    assert m.coordinates == ("Thorax_RotZ", "Thorax_RotX", "Arm_TransY", "Arm_RotX", "Arm_RotY",
                             "HandOffset_RotZ", "Hand_RotX")
    text = "\n".join(res.warnings)
    for what in ("marker", "contact", "ranges", "meshes", "HandOffset"):
        assert what in text, what
    f, bm = biorbd_root.biorbd_forward_dynamics(path)
    assert bm.nbQ() == 6 + m.nq
    for st in states(m, 4):
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01)
        if abs(math.cos(q6[4])) < 0.2:      # near the Euler-angle singularity
            continue
        out = np.array(f(np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd)).ravel()
        theirs = biorbd_root.trunk_acc_from_root(q6, qd6, out)
        assert rel(reference.evaluate(m, st).dW01, theirs) < 1e-9


def test_biomod_numbers_variables_and_rt_forms():
    bm = bio.parse_biomod(HAND_BIOMOD, "hand.bioMod")
    segs = {s.name: s for s in bm.segments}
    assert segs["Thorax"].rt[2, 3] == 0.4
    assert segs["Arm"].rt[2, 3] == 0.2 and segs["Arm"].mass == 3.0
    assert np.allclose(segs["Arm"].rt[:3, :3], A.rot_x(0.3) @ A.rot_y(-0.2) @ A.rot_z(math.pi / 4))
    assert np.allclose(segs["Hand"].rt[:3, :3], A.rot_z(0.0) @ A.rot_y(0.5))
    assert np.allclose(segs["Thorax"].inertia, np.diag([0.2, 0.15, 0.1]))
    # beyond what biorbd reads: a variable defined from another one, a mesh file
    more = HAND_BIOMOD.replace("$half 0.2", "$half $len/2").replace("mesh 0 0 0.3", "meshfile a/b.vtp")
    segs = {s.name: s for s in bio.parse_biomod(more, "more.bioMod").segments}
    assert segs["Arm"].rt[2, 3] == 0.2 and "meshes" in segs["Thorax"].skipped


@pytest.mark.parametrize("text, expected", [
    ("version 4\nsegment a\n mass 1\n frobnicate 3\nendsegment\n", "line 4: segment 'a': unknown keyword 'frobnicate'"),
    ("version 4\nsegment a\n mass one\nendsegment\n", "line 3: segment 'a': mass: 'one' is not a number"),
    ("version 4\nsegment a\n mass 1\n", "the file ends where 'endsegment' of segment 'a' was expected"),
    ("version 4\nwhatever 3\n", "line 2: unknown keyword 'whatever'"),
    ("version 4\nsegment a\n rotations q\nendsegment\n", "quaternion rotations are not supported"),
    ("version 4\nsegment a\n mass $m\nendsegment\n", "undefined variable $m"),
])
def test_biomod_parse_errors_name_the_line(text, expected):
    with pytest.raises(ModelError) as err:
        bio.parse_biomod(text, "bad.bioMod")
    assert expected in str(err.value) and "bad.bioMod" in str(err.value)


PLANAR = """version 4
segment Pelvis
    translations yz
    rotations x
    mass 10
    com 0 0 0.1
    inertia_xxyyzz 0.1 0.1 0.1
endsegment
segment Leg
    parent Pelvis
    RT 0 0 0 xyz 0 0 -0.1
    rotations x
    mass 5
    com 0 0 -0.2
    inertia_xxyyzz 0.05 0.05 0.01
endsegment
"""


def test_biomod_root_must_be_free_unless_asked(tmp_path):
    path = write(tmp_path, "planar.bioMod", PLANAR)
    with pytest.raises(ModelError, match="the root, has translations yz and rotations x.*--free-root"):
        bio.import_biomod(path)
    res = bio.import_biomod(path, free_root=True)
    assert res.model.coordinates == ("Leg_RotX",)
    assert any("made free-floating" in w for w in res.warnings)


def test_biomod_segment_problems(tmp_path):
    two_roots = PLANAR.replace("translations yz", "translations xyz").replace("rotations x\n    mass 10",
                                                                            "rotations xyz\n    mass 10")
    two_roots = two_roots.replace("    parent Pelvis\n", "")
    with pytest.raises(ModelError, match="2 segments hang from the ground"):
        bio.import_biomod(write(tmp_path, "a.bioMod", two_roots))
    massless = two_roots.replace("segment Leg\n", "segment Leg\n    parent Pelvis\n").replace("mass 5", "mass 0")
    with pytest.raises(ModelError, match="segment 'Leg' .* has no mass but is moved by joint"):
        bio.import_biomod(write(tmp_path, "b.bioMod", massless))
    unknown = two_roots.replace("segment Leg\n", "segment Leg\n    parent Nope\n")
    with pytest.raises(ModelError, match="unknown parent 'Nope'"):
        bio.import_biomod(write(tmp_path, "c.bioMod", unknown))


@pytest.mark.parametrize("spec", ROUND_TRIP_MODELS)
def test_biomod_round_trip_keeps_every_quantity(tmp_path, spec):
    m = model_of(spec)
    text, warnings = bio.export_biomod(m)
    assert not warnings
    back = bio.import_biomod(write(tmp_path, f"{m.name}.bioMod", text)).model
    assert back.name == m.name
    assert_same_model(m, back)


@pytest.mark.parametrize("spec", ["two_link", "random:3:8", "random:21:12"])
def test_exported_biomod_loads_in_biorbd_with_the_same_dynamics(tmp_path, spec):
    """General axes, prismatic joints and virtual segments (the gymnast: test_crosscheck.py)."""
    m = model_of(spec)
    text, _ = bio.export_biomod(m)
    path = write(tmp_path, "m.bioMod", text)
    f, bm = biorbd_root.biorbd_forward_dynamics(path)
    assert bm.nbQ() == 6 + m.nq
    for st in states(m, 5, 10):
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01)
        if abs(math.cos(q6[4])) < 0.2:
            continue
        out = np.array(f(np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd)).ravel()
        assert rel(reference.evaluate(m, st).dW01, biorbd_root.trunk_acc_from_root(q6, qd6, out)) < 1e-9


def test_biomod_export_names_and_layout():
    text, _ = bio.export_biomod(load_model("gymnast"))
    assert "segment trunk\n    translations xyz\n    rotations xyz" in text
    assert "    rotations yxz\n    // spacegen: joints neck_flex neck_abd neck_rot" in text
    assert "virtual" not in text   # every gymnast joint fits one segment


# ----------------------------------------------------------------------------- root coordinates

def _trajectory(t):
    """A smooth trunk motion: p(t) and Euler angles th(t) (R = Rx Ry Rz)."""
    p = np.array([0.3 * t ** 2 - 0.1 * t, np.sin(1.3 * t), 0.2 * t ** 3])
    th = np.array([0.7 * np.sin(2.1 * t) + 0.2, 0.5 * np.cos(1.7 * t) - 0.1, 1.1 * t ** 2 - 0.4 * t + 0.3])
    return p, th


def _pose(t, seq="xyz"):
    p, th = _trajectory(t)
    return A.pose(rotations.euler_matrix(seq, th), p)


@pytest.mark.parametrize("seq", rotations.TAIT_BRYAN)
def test_root_conversion_against_finite_differences(seq):
    h = 1e-4
    for t in (-0.8, 0.1, 0.9):
        M, Mp, Mm = _pose(t, seq), _pose(t + h, seq), _pose(t - h, seq)
        dM = (Mp - Mm) / (2 * h)
        W = A.inv_pose(M) @ dM                                     # W01 in the trunk frame
        w_b, v_b = A.unskew3(W[:3, :3]), W[:3, 3]

        def twist(s):
            Ms = _pose(s, seq)
            Ws = A.inv_pose(Ms) @ ((_pose(s + h, seq) - _pose(s - h, seq)) / (2 * h))
            return np.concatenate([A.unskew3(Ws[:3, :3]), Ws[:3, 3]])

        dW = (twist(t + h) - twist(t - h)) / (2 * h)
        q, qd = biorbd_root.root_state(M, np.concatenate([w_b, v_b]), seq)
        p, th = _trajectory(t)
        dp = (_trajectory(t + h)[0] - _trajectory(t - h)[0]) / (2 * h)
        dth = (_trajectory(t + h)[1] - _trajectory(t - h)[1]) / (2 * h)
        ddp = (_trajectory(t + h)[0] - 2 * p + _trajectory(t - h)[0]) / h ** 2
        ddth = (_trajectory(t + h)[1] - 2 * th + _trajectory(t - h)[1]) / h ** 2
        assert np.allclose(q, np.concatenate([p, th]), atol=1e-12)
        assert np.allclose(qd, np.concatenate([dp, dth]), atol=1e-6)
        ours = biorbd_root.trunk_acc_from_root(q, qd, np.concatenate([ddp, ddth]), seq)
        assert np.allclose(ours, dW, atol=2e-5), (ours, dW)
        back = biorbd_root.root_acc_from_trunk(M, np.concatenate([w_b, v_b]), ours, seq)
        assert np.allclose(back, np.concatenate([ddp, ddth]), atol=1e-10)


@pytest.mark.parametrize("seq", ["yxz", "zyx"])
def test_biomod_root_sequence_in_biorbd(tmp_path, seq):
    """Another root sequence: the file says it, biorbd reads it, the dynamics agree,
    and our importer reads the model back unchanged."""
    m = model_of("random:21:12")
    text, _ = bio.export_biomod(m, root_rotations=seq)
    assert f"segment {m.bodies[0].name}\n    translations xyz\n    rotations {seq}\n" in text
    path = write(tmp_path, "m.bioMod", text)
    assert_same_model(m, bio.import_biomod(path).model)
    f, _ = biorbd_root.biorbd_forward_dynamics(path)
    checked = 0
    for st in states(m, 5, 11):
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01, seq)
        if abs(math.cos(q6[4])) < 0.2:
            continue
        out = np.array(f(np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd)).ravel()
        assert rel(reference.evaluate(m, st).dW01, biorbd_root.trunk_acc_from_root(q6, qd6, out, seq)) < 1e-9
        checked += 1
    assert checked >= 3


def test_biomod_root_sequence_is_validated():
    with pytest.raises(SpacegenError, match="root rotation sequence 'xxy'"):
        bio.export_biomod(load_model("two_link"), root_rotations="xxy")


def test_euler_angles_round_trip():
    rng = np.random.default_rng(3)
    for seq in rotations.TAIT_BRYAN:
        for _ in range(20):
            th = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
            assert np.allclose(rotations.euler_angles(rotations.euler_matrix(seq, th), seq), th, atol=1e-12)



@pytest.mark.parametrize("seq", ["xyz", "yxz"])
def test_root_state_at_the_sequence_singularity_is_a_clear_error(seq):
    import warnings

    th = np.array([0.3, np.pi / 2, 0.2])
    M01 = np.eye(4)
    M01[:3, :3] = rotations.euler_matrix(seq, th)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ang = rotations.euler_angles(M01[:3, :3], seq)          # defined (a + c or a - c), no warning
    assert np.allclose(rotations.euler_matrix(seq, ang), M01[:3, :3], atol=1e-12)
    with pytest.raises(SpacegenError, match=f"root rotations {seq}: the middle angle is 90 deg"):
        biorbd_root.root_state(M01, np.ones(6), seq)
    with pytest.raises(SpacegenError, match="singularity"):
        biorbd_root.root_acc_from_trunk(M01, np.ones(6), np.ones(6), seq)

# ----------------------------------------------------------------------------- yeadon

def test_yeadon_import_keeps_yeadons_inertia():
    import yeadon

    before = {k: dict(v) for k, v in yeadon.Human.segmental_densities.items()}
    res = import_yeadon(YEADON_FILE)
    assert yeadon.Human.segmental_densities == before   # yeadon's class table is left alone
    m = res.model
    gym = load_model("gymnast")
    assert [b.name for b in m.bodies] == [b.name for b in gym.bodies]
    assert m.coordinates == gym.coordinates
    human = yeadon.Human(str(YEADON_FILE))
    yeadon.Human.segmental_densities = before
    r = reference.evaluate(m, reference.State.neutral(m))
    mass, c, I_G = A.inertia_from_pseudo(r.J_star)
    R = R_OURS_YEADON
    assert math.isclose(mass, 74.0, rel_tol=1e-12) and math.isclose(mass, human.mass, rel_tol=1e-12)
    assert np.allclose(c, R @ np.asarray(human.center_of_mass).ravel(), atol=1e-12)
    assert np.allclose(I_G, R @ human.inertia @ R.T, atol=1e-12)
    # the segments hang where yeadon puts the joints: the left shoulder is at +y, up
    arm = m.bodies[m.body_index("upper_arm_l")]
    assert arm.xyz[1] > 0.1 and arm.xyz[2] > 0.3
    assert all(b.rpy == (0.0, 0.0, 0.0) for b in m.bodies[1:])


def test_yeadon_options_and_errors(tmp_path):
    res = import_yeadon(YEADON_FILE, name="athlete", symmetric=False, density_set="Chandler")
    assert res.model.name == "athlete"
    assert any("right arm" in w for w in res.warnings)
    bad = write(tmp_path, "bad.txt", YEADON_FILE.read_text().replace("Ls1L: 0.055", "Ls1L: -1"))
    with pytest.raises(ModelError, match="bad.txt: not a valid yeadon measurement file.*Ls1L"):
        import_yeadon(bad)
    with pytest.raises(ModelError, match="unknown density set"):
        import_yeadon(YEADON_FILE, density_set="Nobody")


# ----------------------------------------------------------------------------- TOML and CLI

def test_toml_dump_round_trips_floats():
    data = {"name": "t", "gravity": [0.0, -1e-05, 9.81], "body": [
        {"name": "b", "mass": 0.1 + 0.2, "com": [1 / 3, 2e-300, -7.0], "inertia": [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]},
        {"name": "c", "parent": "b", "xyz": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0],
         "joints": [{"name": "j", "type": "revolute", "axis": [0.6, 0.0, 0.8]}], "mass": 1.0,
         "com": [0.0, 0.0, 0.0], "inertia": [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]}]}
    assert tomllib.loads(dump_toml(data, ["a comment"])) == data


def _cli(argv):
    ap = argparse.ArgumentParser(prog="spacegen")
    register(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(argv)
    return args.func(args)


def test_cli_import_and_export(tmp_path, capsys):
    urdf = write(tmp_path, "arm.urdf", ARM_URDF)
    out = tmp_path / "arm.toml"
    assert _cli(["import", str(urdf), "-o", str(out)]) == 0
    m = load_model(out)
    assert m.coordinates == ("shoulder", "elbow", "slide")
    captured = capsys.readouterr()
    assert "spacegen: warning:" in captured.err and "arm.toml" in captured.out

    assert _cli(["import", str(YEADON_FILE), "-o", str(tmp_path / "y.toml"), "--name", "me"]) == 0
    assert load_model(tmp_path / "y.toml").name == "me"

    for fmt, suffix in (("urdf", ".urdf"), ("biomod", ".bioMod")):
        target = tmp_path / f"gym{suffix}"
        assert _cli(["export", "gymnast", "-o", str(target)]
                    + (["--root-rotations", "yxz"] if fmt == "biomod" else [])) == 0
        assert _cli(["export", str(out), "--format", fmt, "-o", str(tmp_path / f"arm_out.{fmt}")]) == 0
        back = tmp_path / f"gym_{fmt}.toml"
        assert _cli(["import", str(target), "-o", str(back)]) == 0
        assert_same_model(load_model("gymnast"), load_model(back))


def test_cli_bad_input(tmp_path):
    with pytest.raises(SpacegenError, match="cannot tell the input format from the suffix '.dat'"):
        _cli(["import", str(write(tmp_path, "x.dat", "")), "-o", str(tmp_path / "x.toml")])
    with pytest.raises(SpacegenError, match="cannot tell the output format"):
        _cli(["export", "gymnast", "-o", str(tmp_path / "x.out")])
    with pytest.raises(ModelError, match="no such file"):
        _cli(["import", str(tmp_path / "nope.urdf"), "-o", str(tmp_path / "x.toml")])
    with pytest.raises(SpacegenError, match="does not exist"):
        _cli(["export", "gymnast", "-o", str(tmp_path / "no" / "dir" / "x.urdf")])
    with pytest.raises(SystemExit):
        _cli(["export", "gymnast", "--format", "sdf", "-o", str(tmp_path / "x.sdf")])
    with pytest.raises(SpacegenError, match="root rotation sequence 'xy'"):
        _cli(["export", "gymnast", "--root-rotations", "xy", "-o", str(tmp_path / "x.bioMod")])
    with pytest.raises(SpacegenError, match="applies to bioMod only"):
        _cli(["export", "gymnast", "--root-rotations", "yxz", "-o", str(tmp_path / "x.urdf")])
    assert not (tmp_path / "x.toml").exists()
    assert not (tmp_path / "x.bioMod").exists() and not (tmp_path / "x.urdf").exists()
