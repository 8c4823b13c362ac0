"""Locked joints (generator.lock, spacegen lock): the locked model is the original body
with those coordinates held, checked against the numeric reference of the original."""


import numpy as np
import pytest

from generator import reference
from generator.cli import main as cli
from generator.errors import ModelError
from generator.model import load_model, load_model_text
from generator.model.lock import lock_joints, parse_lock_spec
from generator.model.random_tree import random_model
from tests.conftest import ROOT, rel

TOL = 1e-10


def full_state(model, locked, small, st):
    """The original model's state for a state of the locked model: held joints at their values, at rest."""
    q, qd, qdd = (np.zeros(model.nq) for _ in range(3))
    idx = {c: k for k, c in enumerate(model.coordinates)}
    for c, v in locked.items():
        q[idx[c]] = v
    for k, c in enumerate(small.coordinates):
        q[idx[c]], qd[idx[c]], qdd[idx[c]] = st.q[k], st.qd[k], st.qdd[k]
    return reference.State(st.M01, st.W01, q, qd, qdd, None)


def assert_same_dynamics(model, locked, small, rng, n=8):
    for _ in range(n):
        st = reference.random_state(small, rng)
        st.p = None
        a = reference.evaluate(small, st)
        b = reference.evaluate(model, full_state(model, locked, small, st))
        assert rel(a.dW01, b.dW01) < TOL
        assert rel(a.J_star, b.J_star) < TOL
        assert rel(np.concatenate([a.h, a.p_lin]), np.concatenate([b.h, b.p_lin])) < TOL
        assert rel(a.com, b.com) < TOL and rel(a.com_vel, b.com_vel) < TOL


@pytest.mark.parametrize("seed", [*range(3), *(pytest.param(s, marks=pytest.mark.slow) for s in range(3, 12))])
def test_locked_random_models_keep_the_dynamics(seed):
    """Random trees (multi-axis, prismatic, general axes), random joints held at random values."""
    model = random_model(300 + seed, 6 + seed % 5)
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(6):
        pick = rng.random(model.nq) < 0.5
        if not pick.any():
            continue
        locked = {c: float(rng.uniform(-1.5, 1.5)) for c, p in zip(model.coordinates, pick) if p}
        try:
            small = lock_joints(model, locked).model
        except ModelError as e:               # the one case the format cannot express
            assert "moves the axis of the free revolute joint" in str(e)
            continue
        assert small.coordinates == tuple(c for c in model.coordinates if c not in locked)
        assert_same_dynamics(model, locked, small, rng)
        checked += 1
    assert checked >= 3


def test_locked_at_zero_keeps_every_body_frame():
    model = load_model("gymnast")
    locked = parse_lock_spec(model, "shoulder_l_abd,shoulder_r_abd", None)
    small = lock_joints(model, locked).model
    assert small.coordinates == ("shoulder_l_abd", "shoulder_r_abd")
    rng = np.random.default_rng(5)
    assert_same_dynamics(model, locked, small, rng)
    st = reference.random_state(small, rng)
    a = reference.evaluate(small, st)
    b = reference.evaluate(model, full_state(model, locked, small, st))
    for Ma, Mb in zip(a.M0i, b.M0i):
        assert np.allclose(Ma, Mb, atol=1e-12)


def test_a_locked_joint_between_free_ones_rotates_the_axes_after_it():
    text = """
name = "arm"
[[body]]
name = "base"
mass = 5.0
com = [0.0, 0.0, 0.0]
inertia = [0.1, 0.2, 0.3, 0.0, 0.0, 0.0]
[[body]]
name = "link"
parent = "base"
xyz = [0.1, 0.2, 0.3]
rpy = [0.1, -0.2, 0.3]
joints = [ { name = "a", type = "revolute", axis = "x" },
           { name = "b", type = "revolute", axis = "y" },
           { name = "s", type = "prismatic", axis = "z" },
           { name = "c", type = "revolute", axis = "z" } ]
mass = 2.0
com = [0.0, 0.1, 0.5]
inertia = [0.05, 0.04, 0.03, 0.001, 0.0, 0.002]
[[body]]
name = "tip"
parent = "link"
xyz = [0.0, 0.0, 0.6]
joints = [ { name = "d", type = "prismatic", axis = [0.0, 0.6, 0.8] } ]
mass = 1.0
com = [0.05, 0.0, 0.1]
inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]
"""
    model = load_model_text(text, "arm.toml")
    rng = np.random.default_rng(8)
    for locked in ({"b": 0.7}, {"a": -0.4, "c": 1.1}, {"b": 0.3, "c": -0.8}, {"a": 0.3, "b": -0.2, "s": 0.25},
                   {"s": 0.2, "c": 0.4}, {"a": 0.5, "d": 0.1}):
        small = lock_joints(model, locked).model
        assert_same_dynamics(model, locked, small, rng)
    with pytest.raises(ModelError, match="locking prismatic joint 's' at a non-zero value moves the axis of"
                                         " the free revolute joint 'c'"):
        lock_joints(model, {"s": 0.2})   # a, b free before it, c free after it


def test_lock_errors():
    model = load_model("two_link")
    with pytest.raises(ModelError, match="no joint 'nope' to lock"):
        lock_joints(model, {"nope": 1.0})
    with pytest.raises(ModelError, match="must be a finite number"):
        lock_joints(model, {model.coordinates[0]: float("nan")})
    with pytest.raises(ModelError, match="nothing to lock"):
        parse_lock_spec(model, None, None)
    with pytest.raises(ModelError, match="has no joint 'x'"):
        parse_lock_spec(model, "x", None)
    for bad in ("abc", "1_0", "０.５"):
        with pytest.raises(ModelError, match="is not a number"):
            parse_lock_spec(model, None, f"{model.coordinates[0]}={bad}")
    q = model.coordinates[0]
    with pytest.raises(ModelError, match=f"joint '{q}' is given twice"):
        parse_lock_spec(model, None, f"{q}=1,{q}=2")
    with pytest.raises(ModelError, match=f"--keep {q}: joint '{q}' is given twice"):
        parse_lock_spec(model, f"{q},{q}", None)
    with pytest.raises(ModelError, match="must be finite and at most 1e\\+12"):
        parse_lock_spec(model, None, f"{q}=1e300")
    with pytest.raises(ModelError, match=f"--lock {q}=: no value after '='"):
        parse_lock_spec(model, None, f"{q}=")
    assert parse_lock_spec(model, None, q) == {q: 0.0}
    with pytest.raises(ModelError, match="must be a finite number, got '0.3'"):
        lock_joints(model, {q: "0.3"})
    for bad in ("for", "", "a b", "m_"):
        with pytest.raises(ModelError, match="^--name: model, field 'name'"):
            lock_joints(model, {q: 0.3}, name=bad)


def test_a_lock_that_makes_an_invalid_model_says_so():
    """A prismatic joint held 1e12 m out puts a centre of mass beyond the model's bounds:
    the error is about the locked model, not about the user's file."""
    text = (ROOT / "generator" / "models" / "two_link.toml").read_text()
    model = load_model_text(text.replace('type = "revolute", axis = "z"', 'type = "prismatic", axis = "x"'),
                            "slide.toml")
    with pytest.raises(ModelError) as err:
        lock_joints(model, {"q1": 1e12})
    assert str(err.value).startswith("slide.toml: the model with these joints locked is not valid: ")


def test_cli_lock(tmp_path, capsys):
    out = tmp_path / "arms.toml"
    assert cli(["lock", "gymnast", "--keep", "shoulder_l_abd,shoulder_r_abd", "--lock", "hip_l_flex=0.5",
                "--name", "gymnast_arms", "-o", str(out)]) == 0
    m = load_model(out)
    assert m.name == "gymnast_arms" and m.coordinates == ("shoulder_l_abd", "shoulder_r_abd")
    assert "locked 27 of the 29 joints" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    assert cli(["lock", "gymnast", "--lock", "nope=1", "-o", str(bad)]) == 2
    assert "has no joint 'nope'" in capsys.readouterr().err
    assert not bad.exists()


@pytest.mark.slow
def test_example_on_the_locked_model_finds_the_same_optimum(tmp_path):
    """The optimal-control example (30 intervals: it converges in about 100 iterations) on F of
    the locked gymnast (27 joints locked in the model)
    and on F of the full gymnast (the same joints held at 0 as constants): the same problem,
    so the same optimal take-off rate and final angles."""
    import re
    import subprocess
    import sys

    from generator.emit import casadi as emit_casadi
    from generator.pipeline import generate

    root = ROOT
    full = load_model("gymnast")
    small = lock_joints(full, parse_lock_spec(full, "shoulder_l_abd,shoulder_r_abd", None),
                        name="gymnast_arms").model
    gen = generate(small, casadi=False)
    (tmp_path / "gymnast_arms_casadi.py").write_text(emit_casadi.render_module(small, gen.functions))

    def solve(*extra):
        res = subprocess.run([sys.executable, str(root / "examples" / "twisting_somersault.py"), "--quiet",
                              "--max-iter", "1000", *extra],
                             cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert "Solve_Succeeded" in res.stdout, res.stdout + res.stderr
        rate = float(re.search(r"take-off: somersault rate ([-\d.]+) rad/s", res.stdout).group(1))
        final = [float(v) for v in re.search(r"final: somersault ([-\d.]+) deg, tilt ([-\d.]+) deg, "
                                             r"twist ([-\d.]+) deg", res.stdout).groups()]
        return rate, np.array(final)

    rate_full, final_full = solve()
    rate_small, final_small = solve("--module-dir", str(tmp_path), "--module", "gymnast_arms_casadi")
    assert abs(rate_full - rate_small) < 1e-4 * abs(rate_full)
    assert np.abs(final_full - final_small).max() < 0.01


@pytest.mark.parametrize("option, value, expected", [
    ("--keep", "", "--keep '': names no joint; give the joints that stay free (every other is held)"),
    ("--keep", " , ", "--keep ' , ': names no joint; give the joints that stay free (every other is held)"),
    ("--lock", "", "--lock '': names no joint; give the joints to hold, NAME[=VALUE]"),
])
def test_an_empty_joint_list_is_named_as_such(tmp_path, capsys, option, value, expected):
    from generator.cli import main

    assert main(["lock", "gymnast", option, value, "-o", str(tmp_path / "m.toml")]) == 2
    assert capsys.readouterr().err == f"spacegen: error: {expected}\n"
    assert not (tmp_path / "m.toml").exists()


def test_bodies_the_lock_leaves_alone_keep_their_numbers():
    """The numbers of a body whose placement the lock does not change are written as they
    were given (0.1, not 0.09999999999999999 from the round trip through a matrix)."""
    text = ('name = "m"\n[[body]]\nname = "trunk"\nmass = 10.0\ncom = [0.0, 0.0, 0.0]\n'
            'inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n'
            '[[body]]\nname = "a"\nparent = "trunk"\nxyz = [0.1, 0.0, -0.3]\nrpy = [0.1, 0.2, 0.3]\n'
            'joints = [{ name = "ja", type = "revolute", axis = "y" }]\n'
            'mass = 1.0\ncom = [0.0, 0.07, -0.1]\ninertia = [0.1, 0.1, 0.05, 0.01, 0.0, 0.0]\n'
            '[[body]]\nname = "b"\nparent = "trunk"\nxyz = [0.0, 0.2, 0.0]\nrpy = [0.3, 0.0, 0.7]\n'
            'joints = [{ name = "jb", type = "revolute", axis = "x" }]\n'
            'mass = 1.0\ncom = [0.0, 0.0, 0.0]\ninertia = [0.1, 0.1, 0.05, 0.0, 0.0, 0.0]\n')
    written = lock_joints(load_model_text(text, "m.toml"), {"jb": 0.0}).toml()
    for line in ("xyz = [0.1, 0.0, -0.3]", "rpy = [0.1, 0.2, 0.3]", "com = [0.0, 0.07, -0.1]",
                 "inertia = [0.1, 0.1, 0.05, 0.01, 0.0, 0.0]"):
        assert line in written, written
