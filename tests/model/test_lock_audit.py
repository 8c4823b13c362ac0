"""Audit of ``spacegen lock``: the locked model against independent computations.

The expected values come from the ORIGINAL model with the held coordinates at their
values and their rates zero: its numeric reference (trunk_acc, momentum, centre of mass,
composite inertia, body poses) and, for the mass properties, a forward kinematics written
here with scipy's rotations (not generator.algebra).  Never from the locked model itself.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from generator import reference
from generator.cli import main as cli
from generator.errors import ModelError
from generator.model import load_model, load_model_text
from generator.model.load import bundled_model_path, model_from_dict
from generator.model.lock import lock_joints, parse_lock_spec
from generator.model.random_tree import random_model_dict

TOL = 1e-12


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


# ----------------------------------------------------------------------------- independent kinematics

def _num(model, v) -> float:
    return float(model.resolver(None)(v))


def _axis(model, joint) -> np.ndarray:
    u = np.array([_num(model, x) for x in joint.axis])
    return u / np.linalg.norm(u)


def _joint_T(model, joint, q) -> np.ndarray:
    T = np.eye(4)
    u = _axis(model, joint)
    if joint.type == "revolute":
        T[:3, :3] = Rotation.from_rotvec(u * q).as_matrix()
    else:
        T[:3, 3] = u * q
    return T


def world_poses(model, q: dict) -> list:
    """Body frames in the trunk frame, from the model's fields (URDF rpy: extrinsic xyz)."""
    poses = []
    for i, b in enumerate(model.bodies):
        if i == 0:
            poses.append(np.eye(4))
            continue
        P = np.eye(4)
        P[:3, :3] = Rotation.from_euler("xyz", [_num(model, v) for v in b.rpy]).as_matrix()
        P[:3, 3] = [_num(model, v) for v in b.xyz]
        M = poses[model.parent_index[i]] @ P
        for j in b.joints:
            M = M @ _joint_T(model, j, q.get(j.name, 0.0))
        poses.append(M)
    return poses


def mass_properties(model, q: dict):
    """(mass, centre of mass, inertia about it) in the trunk frame."""
    poses = world_poses(model, q)
    m_tot, first = 0.0, np.zeros(3)
    parts = []
    for b, M in zip(model.bodies, poses):
        m = _num(model, b.mass)
        c = M[:3, :3] @ np.array([_num(model, v) for v in b.com]) + M[:3, 3]
        ixx, iyy, izz, ixy, iyz, ixz = (_num(model, v) for v in b.inertia)
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        parts.append((m, c, M[:3, :3] @ I @ M[:3, :3].T))
        m_tot += m
        first += m * c
    com = first / m_tot
    I_tot = np.zeros((3, 3))
    for m, c, I in parts:
        d = c - com
        I_tot += I + m * (d @ d * np.eye(3) - np.outer(d, d))
    return m_tot, com, I_tot


# ----------------------------------------------------------------------------- comparison

def full_state(model, locked, small, st):
    q, qd, qdd = (np.zeros(model.nq) for _ in range(3))
    idx = {c: k for k, c in enumerate(model.coordinates)}
    for c, v in locked.items():
        q[idx[c]] = v
    for k, c in enumerate(small.coordinates):
        q[idx[c]], qd[idx[c]], qdd[idx[c]] = st.q[k], st.qd[k], st.qdd[k]
    return reference.State(st.M01, st.W01, q, qd, qdd, None)


def frame_change(model, body, locked) -> np.ndarray:
    """L (docs/model-format.md): the held joints after the body's first free one, in order
    (identity when no joint of the body stays free)."""
    L, free = np.eye(4), False
    for j in body.joints:
        if j.name not in locked:
            free = True
        elif free:
            L = L @ _joint_T(model, j, locked[j.name])
    return L if free else np.eye(4)


def assert_locked_equals_held(model, locked, small, rng, n=3, frames=True):
    assert small.coordinates == tuple(c for c in model.coordinates if c not in locked)
    assert small.parameters == ()
    for _ in range(n):
        st = reference.random_state(small, rng)
        st.p = None
        a = reference.evaluate(small, st)
        fs = full_state(model, locked, small, st)
        b = reference.evaluate(model, fs)
        for x, y, what in ((a.dW01, b.dW01, "trunk_acc"), (a.J_star, b.J_star, "J*"), (a.h, b.h, "h"),
                           (a.p_lin, b.p_lin, "p"), (a.com, b.com, "com"), (a.com_vel, b.com_vel, "com_vel"),
                           ([a.mass], [b.mass], "mass")):
            assert rel(x, y) < TOL, (what, rel(x, y), locked)
        if frames:
            for i, body in enumerate(model.bodies):
                assert rel(a.M0i[i] @ frame_change(model, body, locked), b.M0i[i]) < TOL, (body.name, locked)
        # mass, centre of mass and composite inertia from the kinematics written here
        qs = {c: v for c, v in zip(small.coordinates, st.q)}
        qf = {**qs, **locked}
        ms, cs, Is = mass_properties(small, qs)
        mf, cf, If = mass_properties(model, qf)
        assert abs(ms - mf) < TOL * mf
        assert rel(cs, cf) < TOL and rel(Is, If) < TOL


def model_of(seed, n, **kw):
    return model_from_dict(random_model_dict(seed, n, **kw), source=f"<random {seed}>")


# ----------------------------------------------------------------------------- tests

@pytest.mark.parametrize("seed", range(6))
def test_random_subsets_at_nonzero_values(seed):
    """Random trees with prismatic joints, multi-axis bodies, general axes and parameters."""
    model = model_of(7100 + seed, 4 + seed, parametric=seed % 2 == 1)
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(6):
        pick = rng.random(model.nq) < 0.5
        if not pick.any():
            continue
        locked = {c: float(rng.uniform(-2.0, 2.0)) for c, p in zip(model.coordinates, pick) if p}
        try:
            small = lock_joints(model, locked).model
        except ModelError as e:          # the documented case the format cannot express
            assert "moves the axis of the free revolute joint" in str(e)
            continue
        assert_locked_equals_held(model, locked, small, rng)
        checked += 1
    assert checked >= 2


@pytest.mark.parametrize("seed", range(4))
def test_locking_every_joint_leaves_one_rigid_body(seed):
    model = model_of(7200 + seed, 5 + seed, parametric=True)
    rng = np.random.default_rng(seed)
    locked = {c: float(rng.uniform(-2.0, 2.0)) for c in model.coordinates}
    res = lock_joints(model, locked)
    assert res.model.nq == 0
    assert any("fixed at their default values" in w for w in res.warnings)
    assert_locked_equals_held(model, locked, res.model, rng)


def test_a_body_with_children_and_several_joints_locked_at_nonzero_values():
    """Locked joints of a body with a child: before, between and after its free ones."""
    text = """
name = "chain3"
gravity = [0.3, -0.2, -9.81]
[parameters]
len = 0.45
[[body]]
name = "base"
mass = 5.0
com = [0.05, -0.02, 0.1]
inertia = [0.3, 0.25, 0.2, 0.01, -0.02, 0.015]
[[body]]
name = "mid"
parent = "base"
xyz = [0.1, 0.2, "len"]
rpy = [0.3, -0.5, 1.2]
joints = [ { name = "a", type = "revolute", axis = "z" },
           { name = "b", type = "prismatic", axis = [0.2, 0.9, -0.3] },
           { name = "c", type = "revolute", axis = [1.0, 0.5, 0.25] },
           { name = "d", type = "revolute", axis = "-y" },
           { name = "e", type = "prismatic", axis = "x" } ]
mass = 2.0
com = [0.0, 0.1, -0.2]
inertia = [0.05, 0.04, 0.03, 0.004, -0.002, 0.003]
[[body]]
name = "tip"
parent = "mid"
xyz = [0.0, 0.05, -0.4]
rpy = [-0.7, 0.2, 0.1]
joints = [ { name = "f", type = "revolute", axis = "x" },
           { name = "g", type = "revolute", axis = "y" } ]
mass = 1.0
com = [0.02, 0.0, -0.1]
inertia = [0.01, 0.012, 0.008, 0.001, 0.0, -0.0005]
[[body]]
name = "tool"
parent = "tip"
xyz = [0.0, 0.0, -0.2]
mass = 0.3
com = [0.01, 0.02, -0.03]
inertia = [0.002, 0.002, 0.001, 0.0, 0.0, 0.0001]
"""
    model = load_model_text(text, "chain3.toml")
    rng = np.random.default_rng(3)
    cases = [{"a": 0.7}, {"c": -1.1}, {"e": 0.35}, {"d": 0.4, "e": -0.2}, {"b": 0.3, "c": 0.9, "d": -0.6},
             {"a": 0.5, "e": 0.25, "g": 1.3}, {"f": -0.8}, {"b": 0.0, "f": 0.4, "g": -0.5},
             {"a": 1.0, "b": 0.2, "c": -0.3, "d": 0.8, "e": 0.1}]
    for locked in cases:
        assert_locked_equals_held(model, locked, lock_joints(model, locked).model, rng)
    # b held at a non-zero value between free a and free c: c's axis would leave the origin
    with pytest.raises(ModelError, match="locking prismatic joint 'b' at a non-zero value"):
        lock_joints(model, {"b": 0.2})


@pytest.mark.parametrize("seed", range(4))
def test_locking_twice_equals_locking_both_sets_once(seed):
    """The dynamics of lock(lock(M, A), B) are those of lock(M, A + B) and of M held at A + B.
    (The body frames may differ: each lock takes its own L out of the body frame.)"""
    model = model_of(7300 + seed, 6 + seed)
    rng = np.random.default_rng(40 + seed)
    done = 0
    for _ in range(8):
        coords = list(model.coordinates)
        rng.shuffle(coords)
        a_set = {c: float(rng.uniform(-1.5, 1.5)) for c in coords[: len(coords) // 3 + 1]}
        b_set = {c: float(rng.uniform(-1.5, 1.5)) for c in coords[len(coords) // 3 + 1: 2 * len(coords) // 3 + 1]}
        try:
            once = lock_joints(model, {**a_set, **b_set}).model
            first = lock_joints(model, a_set).model
            twice = lock_joints(first, b_set).model
        except ModelError as e:
            assert "moves the axis of the free revolute joint" in str(e)
            continue
        assert twice.coordinates == once.coordinates
        assert_locked_equals_held(model, {**a_set, **b_set}, once, rng, n=2)
        assert_locked_equals_held(model, {**a_set, **b_set}, twice, rng, n=2, frames=False)
        assert_locked_equals_held(first, b_set, twice, rng, n=2)
        done += 1
    assert done >= 3


def test_the_written_file_is_the_locked_model(tmp_path):
    """spacegen lock's file, read back, has the dynamics of the original held (at non-zero values)."""
    out = tmp_path / "held.toml"
    assert cli(["lock", "gymnast", "--keep", "shoulder_l_abd,shoulder_r_abd,hip_l_flex",
                "--lock", "elbow_l_flex=0.8,knee_r_flex=-1.2,hip_r_flex=0.4", "-o", str(out)]) == 0
    model = load_model("gymnast")
    small = load_model(out)
    locked = {c: 0.0 for c in model.coordinates if c not in ("shoulder_l_abd", "shoulder_r_abd", "hip_l_flex")}
    locked.update({"elbow_l_flex": 0.8, "knee_r_flex": -1.2, "hip_r_flex": 0.4})
    assert_locked_equals_held(model, locked, small, np.random.default_rng(9))


# ----------------------------------------------------------------------------- bad input

def test_the_api_refuses_values_the_command_line_refuses():
    """lock_joints takes at most 1e12 in magnitude (the model format's bound), as --lock does."""
    model = load_model("two_link")
    with pytest.raises(ModelError, match=r"joint 'q1': the lock value 1e\+300 is more than 1e\+12 in magnitude"):
        lock_joints(model, {"q1": 1e300})
    with pytest.raises(ModelError, match="must be finite and at most 1e\\+12"):
        parse_lock_spec(model, None, "q1=1e300")


def test_keep_and_lock_of_one_joint_names_the_option(tmp_path, capsys):
    model = load_model("gymnast")
    with pytest.raises(ModelError) as err:
        parse_lock_spec(model, "hip_l_flex,knee_l_flex", "knee_l_flex=0.3")
    assert err.value.problems == [("--keep knee_l_flex: joint 'knee_l_flex' is also given to --lock;"
                                   " a joint is either kept or held")]


def test_keeping_every_joint_says_so():
    model = load_model("two_link")
    with pytest.raises(ModelError) as err:
        parse_lock_spec(model, "q1", None)
    assert err.value.problems == ["--keep q1: keeps every joint of two_link (bundled): nothing to lock"]


@pytest.mark.parametrize("argv, message", [
    (["--lock", "nope=1,q1=x"], ["--lock nope=1: {m} has no joint 'nope' (the joints are q1)",
                                 "--lock q1=x: the value 'x' is not a number"]),
    (["--lock", "q1=1,q1=2"], ["--lock q1=2: joint 'q1' is given twice"]),
    (["--lock", "q1=nan"], ["--lock q1=nan: the value must be finite and at most 1e+12 in magnitude"]),
    (["--keep", "q1", "--lock", "q1=0.5"], [("--keep q1: joint 'q1' is also given to --lock;"
                                             " a joint is either kept or held")]),
])
def test_bad_lock_input_leaves_an_existing_output_alone(tmp_path, capsys, argv, message):
    model = tmp_path / "tl.toml"
    model.write_bytes(bundled_model_path("two_link").read_bytes())
    out = tmp_path / "out.toml"
    out.write_bytes(b"existing\n")
    assert cli(["lock", str(model), *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == "".join(f"spacegen: error: {line.format(m=model)}\n" for line in message)
    assert "Traceback" not in err
    assert out.read_bytes() == b"existing\n"


@pytest.mark.parametrize("command", [["lock", "two_link", "--lock", "q1=0.3"], ["export", "two_link", "--format", "urdf"]])
def test_a_bundled_model_is_not_overwritten_by_its_own_output(tmp_path, monkeypatch, capsys, command):
    """A bundled model named by its name is an input like a file: -o that file is refused."""
    from generator.model import load as load_mod

    bundled = tmp_path / "models" / "two_link.toml"
    bundled.parent.mkdir()
    bundled.write_bytes(load_mod.bundled_model_path("two_link").read_bytes())
    before = bundled.read_bytes()
    monkeypatch.setattr(load_mod, "bundled_model_path", lambda name: tmp_path / "models" / f"{name}.toml")
    monkeypatch.chdir(tmp_path)
    assert cli([*command, "-o", str(bundled)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"spacegen: error: {bundled}: is the input ") and err.count("\n") == 1
    assert bundled.read_bytes() == before
