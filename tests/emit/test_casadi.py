"""The CasADi target: the saved Functions against the C and the numeric reference,
loading without spacegen, and the determinism of the serialized files."""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from generator import build, reference, registry
from generator.emit import casadi as emit_casadi
from generator.symbolic.expand import SYM_MASK
from tests.conftest import DATA, ROOT, generated, model_params, rel

MODELS = model_params("two_link", "gymnast", "random:3:8:pg", str(DATA / "param_axes.toml"))
N_STATES = 25
# the registry's CasADi functions; the reference values below are written out per function,
# so a registry entry without a check here fails test_casadi_matches_c_and_reference
CASADI = registry.entries(casadi=True)
NAMES = [e.name for e in registry.entries("expression", casadi=True) if e.name != "body_kinematics"]
INTEGRATORS = [e.name for e in registry.entries("integrator", casadi=True)]


@pytest.fixture(scope="module", params=MODELS)
def gen(request):
    return generated(request.param)


@pytest.fixture(scope="module")
def loaded(gen, tmp_path_factory):
    """The .casadi files of the generated output, written out and loaded back."""
    d = tmp_path_factory.mktemp("casadi")
    fns = {}
    for name, data in gen.files.items():
        if name.endswith(".casadi"):
            p = d / name
            p.write_bytes(data if isinstance(data, bytes) else data.encode("ascii"))
            fns[name[len(gen.model.name) + 1:-len(".casadi")]] = ca.Function.load(str(p))
    return fns


def test_files_and_names(gen, loaded):
    name = gen.model.name
    assert f"{name}_casadi.py" in gen.files
    for entry in CASADI:
        fn = entry.name
        assert f"{name}_{fn}.casadi" in gen.files
        f = loaded[fn]
        assert f.name() == f"{name}_{fn}"
        assert f.name_in() == [a.name for a in entry.inputs]
        assert f.name_out() == [a.name for a in entry.outputs]
        assert [f.numel_out(k) for k in range(f.n_out())] == [a.length(gen.model) for a in entry.outputs]
        assert f.is_a("SXFunction")
    assert loaded["trunk_acc"].name_in() == ["M01", "W01", "q", "qd", "qdd", "p"]
    assert loaded["trunk_acc"].name_out() == ["dW01"]


def _np(x):
    return np.array(x, dtype=float).ravel()


def test_casadi_agrees_with_c_and_reference(gen, loaded):
    model = gen.model
    cm = build.load(model, {k: v for k, v in gen.files.items() if k.endswith((".c", ".h"))})
    rng = np.random.default_rng(11)
    iu = np.triu_indices(6)
    worst_c, worst_ref = {}, {}
    for _ in range(N_STATES):
        st = reference.random_state(model, rng, p_spread=0.2)
        p = st.p if model.n_params else np.zeros(0)
        pc = st.p if model.n_params else None
        r = reference.evaluate(model, st)
        M = st.M01.ravel()
        got = {
            "trunk_acc": [_np(loaded["trunk_acc"](M, st.W01, st.q, st.qd, st.qdd, p))],
            "trunk_system": [_np(v) for v in loaded["trunk_system"](M, st.W01, st.q, st.qd, st.qdd, p)],
            "composite": [_np(loaded["composite"](st.q, p))],
            "momentum": [_np(loaded["momentum"](M, st.W01, st.q, st.qd, p))],
            "com": [_np(v) for v in loaded["com"](M, st.W01, st.q, st.qd, p)],
            "body_poses": [_np(loaded["body_poses"](M, st.q, p))],
        }
        c = {
            "trunk_acc": [cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, pc)],
            "trunk_system": list(cm.trunk_system(st.M01, st.W01, st.q, st.qd, st.qdd, pc)),
            "composite": [cm.composite(st.q, pc)],
            "momentum": [cm.momentum(st.M01, st.W01, st.q, st.qd, pc)],
            "com": list(cm.com(st.M01, st.W01, st.q, st.qd, pc)),
            "body_poses": [cm.body_poses(st.M01, st.q, pc)],
        }
        ref = {
            "trunk_acc": [r.dW01],
            "trunk_system": [r.system[iu], r.rhs],
            "composite": [np.array([r.J_star[rc] for rc in SYM_MASK])],
            "momentum": [np.concatenate([r.h, r.p_lin])],
            "com": [r.com, r.com_vel],
            "body_poses": [np.array(r.M0i)],
        }
        for k in NAMES:
            for a, b, e in zip(got[k], c[k], ref[k]):
                worst_c[k] = max(worst_c.get(k, 0.0), rel(a, b))
                worst_ref[k] = max(worst_ref.get(k, 0.0), rel(a, e))
    assert all(v < 1e-12 for v in worst_c.values()), worst_c
    assert all(v < 1e-10 for v in worst_ref.values()), worst_ref


def test_module_builds_the_saved_functions(gen, loaded):
    """The module and the .casadi files give the same numbers (the files are its functions)."""
    mod = emit_casadi.load_module(gen.files[f"{gen.model.name}_casadi.py"])
    fns = mod.functions()
    assert set(fns) >= set(loaded)
    rng = np.random.default_rng(5)
    st = reference.random_state(gen.model, rng)
    p = st.p if gen.model.n_params else np.zeros(0)
    args = (st.M01.ravel(), st.W01, st.q, st.qd, st.qdd, p)
    assert np.array_equal(_np(fns["trunk_acc"](*args)), _np(loaded["trunk_acc"](*args)))


def _isolated_python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    """``python -I -S`` with only casadi's site-packages on sys.path: no .pth files run,
    so spacegen's editable install is not importable.  (An editable install leaves the
    wheel's force-included ``generator/templates`` in site-packages, a namespace package
    without a module of spacegen: the check is on a module.)"""
    site = str(Path(ca.__file__).resolve().parents[1])
    prelude = (f"import sys; sys.path.append({site!r}); import importlib.util; "
               f"assert importlib.util.find_spec('generator.errors') is None, 'spacegen is importable'; "
               f"assert {str(ROOT)!r} not in sys.path and '' not in sys.path, sys.path; ")
    return subprocess.run([sys.executable, "-I", "-S", "-c", prelude + code], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_loads_without_spacegen(tmp_path):
    gen = generated("gymnast")
    name = "gymnast_trunk_acc.casadi"
    (tmp_path / name).write_text(gen.files[name])
    rng = np.random.default_rng(3)
    st = reference.random_state(gen.model, rng)
    args = ", ".join(repr(list(map(float, np.ravel(a)))) for a in (st.M01, st.W01, st.q, st.qd, st.qdd))
    code = (f"import casadi; f = casadi.Function.load({name!r}); "
            f"print(' '.join(repr(float(v)) for v in casadi.DM(f({args}, [])).full().ravel())); "
            f"print(f.name_in(), f.name_out())")
    res = _isolated_python(code, tmp_path)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    got = np.array(lines[0].split(), float)
    assert rel(got, reference.evaluate(gen.model, st).dW01) < 1e-10
    assert lines[1] == "['M01', 'W01', 'q', 'qd', 'qdd', 'p'] ['dW01']"
    # and as the issue writes it, python -I from a folder outside the repository
    res = subprocess.run([sys.executable, "-I", "-c", f"import casadi; f = casadi.Function.load({name!r}); "
                          "print(f.name())"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "gymnast_trunk_acc", res.stderr


def test_module_needs_only_casadi(tmp_path):
    """The generated module imports and builds its functions without spacegen."""
    gen = generated("two_link")
    (tmp_path / "two_link_casadi.py").write_text(gen.files["two_link_casadi.py"])
    code = ("sys.path.insert(0, '.'); import two_link_casadi as m; fns = m.functions(); "
            "print(sorted(fns)); print(m.NX, m.NU, m.COORDINATE_NAMES)")
    res = _isolated_python(code, tmp_path)
    assert res.returncode == 0, res.stderr
    names, dims = res.stdout.strip().splitlines()
    assert eval(names) == sorted(e.name for e in CASADI)
    assert dims == "20 1 ('q1',)"


@pytest.mark.parametrize("name", ["two_link"])
def test_serialization_is_deterministic(name, tmp_path):
    """Fresh processes, different hash seeds: the checked-in module saves byte-identical
    .casadi files, equal to the checked-in ones."""
    golden = ROOT / "generated" / name
    digests = []
    for seed in ("0", "4242"):
        out = tmp_path / seed
        out.mkdir()
        env = dict(os.environ, PYTHONHASHSEED=seed)
        res = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(golden)!r}); "
                              f"import {name}_casadi as m; m.save({str(out)!r})"],
                             env=env, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        digests.append({p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(out.iterdir())})
    assert digests[0] == digests[1]
    checked_in = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(golden.glob("*.casadi"))}
    assert digests[0] == checked_in


def test_printer():
    """The module's text of an expression computes it (printed with casadi's names), and
    the SX built from the program form is the same SX, operation for operation."""
    import symengine as se

    from generator.emit import printer

    x, y = se.symbols("x y")
    pr = printer.Printer()
    text = lambda e: printer.renamer(emit_casadi.NAMES)(pr(e))  # noqa: E731
    assert text(x ** 2) == "x*x"
    assert text(se.sqrt(x)) == "ca.sqrt(x)"
    assert text(1 / x) == "1.0/x"
    assert text(se.sin(x) * se.cos(y)) in ("ca.sin(x)*ca.cos(y)", "ca.cos(y)*ca.sin(x)")
    sx = {"x": ca.SX.sym("x"), "y": ca.SX.sym("y")}
    env = {"ca": ca, **sx}
    for e in [x / 3 - 2 * y, x ** -2 + se.Rational(1, 3) * y, -x * y / 7, se.sqrt(x * x + 1) * se.sin(y),
              -(x + y) * (x - 2 * y) ** 2 / (1 + x * x), -x - se.cos(x * y) ** 3]:
        want = float(e.xreplace({x: se.RealDouble(0.7), y: se.RealDouble(-1.3)}))
        f = ca.Function("f", [sx["x"], sx["y"]], [eval(text(e), env)])
        assert abs(float(f(0.7, -1.3)) - want) < 1e-14 * max(1.0, abs(want))
        g = ca.Function("f", [sx["x"], sx["y"]], [emit_casadi.SXBuilder(pr, dict(sx))(e)])
        assert emit_casadi.serialize(g) == emit_casadi.serialize(f)
