"""The self-test program beyond the scalar functions: the batch kernels on the same
vectors, the build that prints nothing, and a model whose momentum in flight is the
difference of large terms."""

import re

import pytest

from generator import registry
from generator.model.load import load_model_text
from generator.pipeline import generate
from tests import cbuild
from tests.conftest import generated

LITERAL = re.compile(r"(?<![\w.])(\d+\.\d+(?:e-?\d+)?)(?![\w.])")


def test_every_batch_kernel_is_checked_on_the_vectors(tmp_path):
    gen = generated("two_link")
    res = cbuild.run_selftest(gen.files, "two_link", tmp_path)
    assert res.returncode == 0, res.stdout
    expect = [e.name for e in registry.ENTRIES] + [f"{e.name}_batch" for e in registry.entries(batch=True)]
    assert sorted(cbuild.selftest_lines(res.stdout)) == sorted(expect)
    assert f"all {len(expect)} functions within tolerance" in res.stdout


@pytest.mark.parametrize("function", ["trunk_system", "body_poses"])
def test_a_changed_batch_kernel_fails_its_check(function, tmp_path):
    """Kernels that no other checked function calls: only their own check can catch them
    (sin q1 read as cos q1)."""
    gen = generated("two_link")
    files = dict(gen.files)
    text = files["two_link.c"]
    start = text.index(f"void two_link_{function}_batch(")
    k = text.index("= sg_s[j];", start, text.index("\n}\n", start))
    files["two_link.c"] = text[:k] + "= sg_c[j];" + text[k + len("= sg_s[j];"):]
    res = cbuild.run_selftest(files, "two_link", tmp_path)
    assert res.returncode == 1, res.stdout
    got = cbuild.selftest_lines(res.stdout)
    assert got[f"{function}_batch"].endswith("FAIL") and got[function].endswith(" ok"), res.stdout


@pytest.mark.parametrize("cc", ["gcc", pytest.param("clang", marks=pytest.mark.slow)])
def test_the_silent_build_compiles_and_still_fails_by_status(cc, tmp_path):
    """docs/verification.md: SPACEGEN_SELFTEST_PRINT defined to nothing, for a target
    without output; the exit status still tells."""
    gen = generated("two_link")
    silent = ["-DSPACEGEN_SELFTEST_PRINT(...)=((void)0)"]
    res = cbuild.run_selftest(gen.files, "two_link", tmp_path, cc, silent)
    assert res.returncode == 0 and res.stdout == ""
    files = dict(gen.files)
    text = files["two_link.c"]
    m = next(m for m in LITERAL.finditer(text, text.index("void two_link_trunk_acc(")) if float(m.group(1)) != 1.0)
    files["two_link.c"] = text[:m.start()] + repr(float(m.group(1)) * 1.001) + text[m.end():]
    res = cbuild.run_selftest(files, "two_link", tmp_path, cc, silent)
    assert res.returncode == 1 and res.stdout == ""


SATELLITE = '''name = "sat"
[[body]]
name = "trunk"
mass = 400000.0
com = [0.0, 0.0, 0.0]
inertia = [1e8, 1e8, 1e8, 0.0, 0.0, 0.0]
[[body]]
name = "panel"
parent = "trunk"
xyz = [0.0, 50.0, 0.0]
joints = [{ name = "rot", type = "revolute", axis = "y" }]
mass = 2000.0
com = [0.0, 20.0, 0.0]
inertia = [1e6, 1e5, 1e6, 0.0, 0.0, 0.0]
'''


def test_selftest_of_a_heavy_satellite_with_a_long_boom(tmp_path):
    """In free fall from rest its angular momentum about the centre of mass is zero, the
    difference of terms near 3e4 kg m^2/s: the simulate case's tolerance follows those terms
    (the rows' h is rounding noise in the reference too), and the self-test passes."""
    gen = generate(load_model_text(SATELLITE, "sat.toml"), casadi=False)
    res = cbuild.run_selftest(gen.files, "sat", tmp_path)
    assert res.returncode == 0, res.stdout
    line = cbuild.selftest_lines(res.stdout)["simulate"]
    assert re.search(r"tol 1\.00e-12\.\.\d\.\d\de-(09|10|11)  ok", line), res.stdout
