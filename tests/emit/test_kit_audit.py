"""Audit of the verification kit (docs/verification.md): the vectors file against its
documented format and against the numeric reference, recomputed here from the documented
definitions; the self-test's power to fail (mutations of the generated C, in double and
float); ``spacegen verify`` on a folder of damaged or mismatched files.

The expected values come from docs/verification.md, the registry's argument docs and
generator.reference (its recursions, called directly), never from the generated code or
from generator.vectors.expected.
"""

import importlib
import json
import math
import re
import shutil

import numpy as np
import pytest

from generator import cli, reference, registry
from generator.reference import State
from generator.reference_integrators import (
    ode_numpy,
    ode_rk4_numpy,
    rk4_step_numpy,
    simulate_numpy,
    taylor2_step_numpy,
)
from generator.verify import selftest as VF
from tests import cbuild
from tests.conftest import DATA, generated

PARAM_AXES = str(DATA / "param_axes.toml")
FLOAT_FLAGS = ["-Wdouble-promotion", "-Wfloat-conversion"]

# docs/verification.md, "What is checked": the scales
DOC_SCALES = [
    {"name": "neutral", "q": 0.0, "qd": 0.0, "qdd": 0.0, "twist": 0.0, "position": 0.0, "p_spread": 0.0, "dt": 0.01},
    {"name": "small", "q": 0.1, "qd": 0.2, "qdd": 0.5, "twist": 0.1, "position": 0.1, "p_spread": 0.05, "dt": 0.001},
    {"name": "unit", "q": math.pi, "qd": 2.0, "qdd": 5.0, "twist": 1.0, "position": 1.0, "p_spread": 0.2, "dt": 0.1},
    {"name": "large", "q": 3 * math.pi, "qd": 10.0, "qdd": 30.0, "twist": 10.0, "position": 3.0, "p_spread": 0.5,
     "dt": 0.02},
]
DOC_FUNCTIONS = ["trunk_acc", "trunk_system", "composite", "momentum", "com", "body_poses", "body_kinematics",
                 "isa", "acc_centre", "taylor2_step", "rk4_step", "ode", "ode_rk4", "simulate"]
SOLVES = {"trunk_acc", "taylor2_step", "rk4_step", "ode", "ode_rk4", "simulate"}
ROT = [0, 1, 2, 4, 5, 6, 8, 9, 10]


def _num(v):
    return {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}.get(v, v) if isinstance(v, str) else v


def _arr(v):
    return np.array([_num(x) for x in v], float) if isinstance(v, list) else np.array([_num(v)], float)


def doc_error(got, want, parts, floor=0.1) -> float:
    """The error measure of docs/verification.md ("The error measure"), written from its text."""
    got, want, parts = np.ravel(got), np.ravel(want), np.asarray(parts)
    if len(want) == 0:
        return 0.0
    mag = np.where(np.isfinite(want), np.abs(want), 0.0)
    worst = 0.0
    for k in range(len(want)):
        if np.isfinite(want[k]):
            d = abs(got[k] - want[k])
            d = math.inf if math.isnan(d) else d
        else:
            same = (math.isnan(want[k]) and math.isnan(got[k])) or want[k] == got[k]
            d = 0.0 if same else math.inf
        s = max(mag[parts == parts[k]].max(), floor * mag.max())
        worst = max(worst, d / (s if s > 0 else 1.0))
    return worst


def _pair(model, a, b, q, qd, qdd, p):
    """docs/verification.md: W_ab = W_1b - W_1a, H_ab = H_1b - H_1a - 2 W_1a W_ab, then to a's frame."""
    M1, W1, H1, _ = reference.kinematics(model, q, qd, qdd, p)
    Wab = W1[b] - W1[a]
    Hab = H1[b] - H1[a] - 2.0 * W1[a] @ Wab
    Mi = np.linalg.inv(M1[a])
    return Mi @ Wab @ M1[a], Mi @ Hab @ M1[a]


def recompute(model, name: str, ins: dict):
    """(status or None, outputs) of registry function ``name`` at the JSON inputs ``ins``,
    from the reference and docs/math.md's formulas."""
    nq = model.nq
    z = np.zeros(nq)
    p = ins["p"]
    acc = lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd, p)  # noqa: E731
    if name in ("isa", "acc_centre"):
        a, b, nb = int(ins["a"][0]), int(ins["b"][0]), len(model.bodies)
        size = 8 if name == "isa" else 4
        if not (0 <= a < nb and 0 <= b < nb):
            return -1, {"out": np.full(size, np.nan)}
        W, H = _pair(model, a, b, ins["q"], ins["qd"], ins["qdd"] if name == "acc_centre" else z, p)
        out = np.full(size, np.nan)
        if name == "isa":
            w, v = np.array([W[2, 1], W[0, 2], W[1, 0]]), W[:3, 3]
            wn, vn = np.linalg.norm(w), np.linalg.norm(v)
            out[7] = wn
            if wn >= ins["omega_min"][0] and wn > 0:
                U, B = w / wn, v / wn
                out[:3], out[3:6], out[6] = U, np.cross(U, B), U @ B
                return 1, {"out": out}
            if vn >= ins["v_min"][0] and vn > 0:
                out[:3], out[6] = v / vn, math.inf
                return 2, {"out": out}
            return 0, {"out": out}
        G, acc_a = H[:3, :3], H[:3, 3]
        cond = math.inf if np.linalg.det(G) == 0 else np.linalg.norm(G) * np.linalg.norm(np.linalg.inv(G))
        out[3] = cond
        if not cond <= ins["cond_max"][0]:
            return 0, {"out": out}
        out[:3] = -np.linalg.solve(G, acc_a)
        return 1, {"out": out}
    if name in ("taylor2_step", "rk4_step"):
        M, W, dt = ins["M01"].reshape(4, 4), ins["W01"], ins["dt"][0]
        L = ins["limb"].reshape(-1, 3, nq)          # (q, qd, qdd) at t (and t + dt/2, t + dt)
        if name == "rk4_step":
            M1, W1 = rk4_step_numpy(acc, M, W, [tuple(s) for s in L], dt)
        else:
            M1, W1 = taylor2_step_numpy(acc, M, W, tuple(L[0]), dt)
        return None, {"M01_next": M1.ravel(), "W01_next": W1}
    if name == "ode":
        return None, {"xdot": ode_numpy(acc, ins["x"], ins["u"])}
    if name == "ode_rk4":
        return None, {"x_next": ode_rk4_numpy(acc, ins["x"], ins["u"], ins["dt"][0])}
    if name == "simulate":
        n, M, W = int(ins["nsteps"][0]), ins["M01"].reshape(4, 4), ins["W01"]
        out = np.full((n + 1) * 24, np.nan)
        if int(ins["method"][0]) not in (0, 1):
            return -1, {"M01": M.ravel(), "W01": W, "out": out}

        def record(M, W, q, qd):
            r = reference.evaluate(model, State(M, W, q, qd, z, p))
            return r.com, r.h_com
        rows, M1, W1 = simulate_numpy(acc, record, registry.METHODS[int(ins["method"][0])], M, W,
                                      ins["limb"].reshape(n, 3, 3, nq), ins["dt"][0])
        return 0, {"M01": M1.ravel(), "W01": W1, "out": np.ravel(rows)}
    M01 = ins["M01"].reshape(4, 4) if "M01" in ins else np.eye(4)
    r = reference.evaluate(model, State(M01, ins.get("W01", np.zeros(6)), ins["q"], ins.get("qd", z),
                                        ins.get("qdd", z), p))
    J = r.J_star
    table = {
        "trunk_acc": {"dW01": r.dW01},
        "trunk_system": {"A": np.array([r.system[i, j] for i in range(6) for j in range(i, 6)]), "b": r.rhs},
        # registry: "J* upper triangle: J00 J01 J02 J03 J11 J12 J13 J22 J23 J33"
        "composite": {"Jstar": np.array([J[0, 0], J[0, 1], J[0, 2], J[0, 3], J[1, 1], J[1, 2], J[1, 3], J[2, 2],
                                         J[2, 3], J[3, 3]])},
        "momentum": {"Gamma": np.concatenate([r.h, r.p_lin])},
        "com": {"com": r.com, "vcom": r.com_vel},
        "body_poses": {"M0i": np.concatenate([M.ravel() for M in r.M0i])},
        "body_kinematics": {"M1i": np.concatenate([M[:3].ravel() for M in r.M1i]),
                            "W1i": np.concatenate([[W[2, 1], W[0, 2], W[1, 0], *W[:3, 3]] for W in r.W1i]),
                            "H1i": np.concatenate([H[:3].ravel() for H in r.H1i])},
    }
    return None, table[name]


def _doc(name: str) -> tuple:
    gen = generated(name)
    return gen.model, json.loads(gen.files[f"{gen.model.name}_vectors.json"])


@pytest.mark.parametrize("name", ["two_link", PARAM_AXES])
def test_vectors_file_has_the_documented_format_and_coverage(name):
    model, doc = _doc(name)
    assert doc["format"] == "spacegen-vectors-1" and doc["model"] == model.name and doc["seed"] == 15
    assert doc["model_sha256"] == model.sha256
    nq, npar = model.nq, model.n_params
    assert doc["dims"] == {"nq": nq, "np": npar, "nb": len(model.bodies), "nx": 18 + 2 * nq}
    assert doc["scales"] == DOC_SCALES
    assert doc["floor"] == 0.1 and doc["cond_factor"] == 10
    assert doc["eps"] == {"double": 2.0 ** -52, "float": 2.0 ** -23}
    assert [f["name"] for f in doc["functions"]] == DOC_FUNCTIONS == [e.name for e in registry.ENTRIES]
    defaults = model.default_parameters()
    for f in doc["functions"]:
        e = registry.get(f["name"])
        assert f["c_name"] == f"{model.name}_{e.name}" and f["returns"] == e.returns
        assert [a["name"] for a in f["args"]] == [a.name for a in e.args]
        assert {a["kind"] for a in f["args"]} <= {"in", "out", "inout", "real", "int", "long"}
        sizes = {a["name"]: a["size"] for a in f["args"]}
        outs = [a["name"] for a in f["args"] if a["kind"] in ("out", "inout")]
        assert list(f["parts"]) == outs
        for o in outs:
            parts = f["parts"][o]
            assert len(parts) == sizes[o] and set(parts) == set(range(max(parts) + 1)), (f["name"], o)
        assert f["tolerance"]["double"] == 1e-12 and 0 < f["tolerance"]["float"] <= 2e-4
        assert 5 <= len(f["cases"]) and {c["scale"] for c in f["cases"]} >= {s["name"] for s in DOC_SCALES}
        for c in f["cases"]:
            assert set(c["inputs"]) == {a["name"] for a in f["args"] if a["kind"] != "out"}
            assert list(c["outputs"]) == outs and ("returns" in c) == (e.returns != "void")
            for a in f["args"]:
                if a["kind"] in ("in", "inout"):
                    v = c["inputs"][a["name"]]
                    assert isinstance(v, list) and len(v) == a["size"], (f["name"], a["name"])
                    # all inputs but the rotation blocks are rounded to 10 significant digits
                    keep = ROT if a["name"] in ("M01", "x") else []
                    assert all(float(f"{x:.10g}") == x for k, x in enumerate(v) if k not in keep), (f["name"], a)
                if a["kind"] in ("out", "inout"):
                    assert len(c["outputs"][a["name"]]) == a["size"]
            assert c["tolerance"]["double"] >= 1e-12 and c["tolerance"]["float"] >= f["tolerance"]["float"]
        # more than the neutral pose: nonzero rates and trunk twist, parameters off their defaults
        random = [c["inputs"] for c in f["cases"] if c["scale"] in ("small", "unit", "large")]
        for arg in ("q", "qd", "qdd", "W01", "x", "limb", "u"):
            if arg in random[0] and len(random[0][arg]):
                assert all(np.any(np.array(i[arg], float) != 0) for i in random), (f["name"], arg)
        if npar:
            assert all(np.all(np.array(i["p"]) != defaults) for i in random), f["name"]
        if "dt" in random[0]:
            assert {i["dt"] for i in random} == {0.001, 0.1, 0.02}


@pytest.mark.parametrize("name", ["two_link", PARAM_AXES])
def test_vectors_agree_with_the_reference_recomputed(name):
    model, doc = _doc(name)
    eps = 2.0 ** -52
    for f in doc["functions"]:
        for k, c in enumerate(f["cases"]):
            ins = {n: _arr(v) for n, v in c["inputs"].items()}
            status, want = recompute(model, f["name"], ins)
            assert c.get("returns") == status, (f["name"], k)
            tol = c["tolerance"]["double"]
            for o, v in c["outputs"].items():
                err = doc_error(_arr(v), want[o], f["parts"][o])
                assert err <= tol, (f["name"], k, o, err)
            if f["name"] in SOLVES - {"simulate"}:     # tolerance: max(1e-12, 10 cond(A) eps)
                q = ins["q"] if "q" in ins else (ins["x"][18:18 + model.nq] if "x" in ins else ins["limb"][:model.nq])
                zq = np.zeros(model.nq)
                cond = np.linalg.cond(reference.evaluate(model, State(np.eye(4), np.zeros(6), q, zq, zq,
                                                                      ins["p"])).system)
                assert tol == pytest.approx(max(1e-12, 10 * cond * eps), rel=1e-9), (f["name"], k)
            elif f["name"] != "simulate":
                assert tol == 1e-12


def test_the_registry_marks_the_documented_functions_that_solve_the_trunk_system():
    assert {e.name for e in registry.ENTRIES if e.solves_trunk} == SOLVES


@pytest.mark.parametrize("name", [PARAM_AXES, "random:3:8:pg"])
def test_isa_vectors_take_its_translation_branch(name):
    """Each of isa's statuses has a case: 1 (an axis), 0 (no motion), -1 (bad index) and 2,
    |w| below omega_min with |v| above v_min: the direction of v, pitch infinite."""
    model, doc = _doc(name)
    (f,) = [f for f in doc["functions"] if f["name"] == "isa"]
    assert {c["returns"] for c in f["cases"]} == {-1, 0, 1, 2}
    for c in (c for c in f["cases"] if c["returns"] == 2):
        ins = {n: _arr(v) for n, v in c["inputs"].items()}
        W, _ = _pair(model, int(ins["a"][0]), int(ins["b"][0]), ins["q"], ins["qd"], np.zeros(model.nq), ins["p"])
        w, v = np.array([W[2, 1], W[0, 2], W[1, 0]]), W[:3, 3]
        # far from the thresholds, so that rounding cannot flip the status
        assert np.linalg.norm(w) <= 0.9 * ins["omega_min"][0] and np.linalg.norm(v) >= 1.01 * ins["v_min"][0]
        out = _arr(c["outputs"]["out"])
        assert np.allclose(out[:3], v / np.linalg.norm(v), rtol=0, atol=1e-15)
        assert np.all(np.isnan(out[3:6])) and out[6] == math.inf and out[7] == pytest.approx(np.linalg.norm(w))


def _selftest(files, name, folder, real="double"):
    folder.mkdir(parents=True, exist_ok=True)
    return cbuild.run_selftest(files, name, folder, extra=FLOAT_FLAGS if real == "float" else ())


def _failed(stdout: str) -> set:
    return {n for n, ln in cbuild.selftest_lines(stdout).items() if ln.endswith("FAIL")}


@pytest.mark.parametrize("wrong", ["status", "direction", "pitch"])
def test_selftest_fails_on_a_wrong_isa_translation_branch(wrong, tmp_path):
    gen = generated(PARAM_AXES)
    files = dict(gen.files)
    c = files["param_axes.c"]
    old = {"status": "        return 2;",
           "direction": "out[0] = w[3] / vn;",
           "pitch": "out[6] = (double)INFINITY;"}[wrong]
    new = {"status": "        return 1;", "direction": "out[0] = -w[3] / vn;", "pitch": "out[6] = 0.0;"}[wrong]
    assert c.count(old) == 1
    files["param_axes.c"] = c.replace(old, new)
    res = _selftest(files, "param_axes", tmp_path)
    assert res.returncode == 1 and _failed(res.stdout) == {"isa"}, res.stdout
    assert "case 8 (edge)" in res.stdout


def _function_body(text: str, fname: str) -> tuple[int, int]:
    start = re.search(rf"^void {fname}\(", text, re.MULTILINE).start()
    return start, text.index("\n}\n", start)


def _mutate(text: str, fname: str, kind: str) -> str:
    """One small change in generated function ``fname``: swap the sin and cos of one
    coordinate, swap two output elements, or flip one sign."""
    a, b = _function_body(text, fname)
    body = text[a:b]
    if kind == "sincos":
        m = re.search(r"= sg_s\[0\];", body)
        body = body[:m.start()] + "= sg_c[0];" + body[m.end():]
    elif kind == "index":
        outs = list(re.finditer(r"^    (\w+)\[(\d+)\] = (t\d+);", body, re.MULTILINE))
        o1 = outs[0]
        o2 = next(o for o in outs[1:] if o.group(1) == o1.group(1))
        body = (body[:o1.start(2)] + o2.group(2) + body[o1.end(2):o2.start(2)] + o1.group(2) + body[o2.end(2):])
    elif kind == "sign":
        m = re.search(r"const (?:double|float) t\d+ = [^;\n]*? \+ ", body)
        body = body[:m.end() - 3] + " - " + body[m.end():]
    assert body != text[a:b]
    return text[:a] + body + text[b:]


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("function, kind", [("trunk_acc", "sincos"), ("momentum", "index"), ("com", "sign")])
def test_selftest_fails_on_small_changes_of_the_generated_c(function, kind, real, tmp_path):
    gen = generated("two_link", real)
    files = dict(gen.files)
    files["two_link.c"] = _mutate(files["two_link.c"], f"two_link_{function}", kind)
    res = _selftest(files, "two_link", tmp_path, real)
    assert res.returncode == 1 and function in _failed(res.stdout), res.stdout


def test_float_selftest_is_tight_enough_for_a_change_of_one_in_a_thousand(tmp_path):
    """The float tolerances (docs: measured errors rounded up) leave the float C's real
    errors well below them, yet catch a constant of trunk_acc changed by 1e-3."""
    gen = generated("two_link", "float")
    res = _selftest(gen.files, "two_link", tmp_path / "as_generated", "float")
    assert res.returncode == 0, res.stdout
    for ln in cbuild.selftest_lines(res.stdout).values():
        rel, tol = re.search(r"rel (\S+) .* tol (\S+?)(?:\.\.\S+)?  ok$", ln).groups()
        assert float(rel) <= 0.2 * float(tol), ln           # docs: at most 0.17 of the tolerance
    text = gen.files["two_link.c"]
    a, b = _function_body(text, "two_link_trunk_acc")
    m = re.search(r"(?<![\w.])(0\.05)f", text[a:b])
    files = dict(gen.files, **{"two_link.c": text[:a + m.start(1)] + repr(0.05 * 1.001) + text[a + m.end(1):]})
    res = _selftest(files, "two_link", tmp_path / "changed", "float")
    assert res.returncode == 1 and "trunk_acc" in _failed(res.stdout), res.stdout


def _folder(tmp_path, real="double"):
    folder = tmp_path / real
    folder.mkdir()
    for n, text in generated("two_link", real).files.items():
        if isinstance(text, str) and not n.endswith("_casadi.py"):
            (folder / n).write_text(text)
    return folder


def _verify(args, capsys):
    rc = cli.main(["verify", *args])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("odd", ["two_link.c", "two_link_selftest.c"])
def test_verify_refuses_double_and_float_files_mixed(odd, tmp_path, capsys):
    folder = _folder(tmp_path)
    shutil.copy(_folder(tmp_path, "float") / odd, folder / odd)
    rc, out, err = _verify(["two_link", "--generated", str(folder), "--states", "1"], capsys)
    assert rc == 2 and out == "" and "Traceback" not in err, err
    (line,) = err.splitlines()
    assert line.startswith(f"spacegen: error: {folder}: the generated C files mix double and float: ")
    assert f"; {odd} float;" in line and "two_link.h" in line.split(" double;")[0], line


def test_verify_stops_a_selftest_that_does_not_finish(tmp_path, capsys, monkeypatch):
    folder = _folder(tmp_path)
    st = folder / "two_link_selftest.c"
    old = "    return two_link_selftest() ? 1 : 0;"
    text = st.read_text()
    assert text.count(old) == 1
    st.write_text(text.replace(old, "    volatile int spin = 1;\n    while (spin) {\n    }\n" + old))
    run_tool = VF.run_tool
    monkeypatch.setattr(VF, "run_tool", lambda cmd, timeout=None: run_tool(cmd, timeout=min(timeout or 2, 2)))
    monkeypatch.setattr(VF, "SELFTEST_TIMEOUT", 2.0, raising=False)
    rc, out, err = _verify(["two_link", "--generated", str(folder), "--states", "1"], capsys)
    assert rc == 1 and "Traceback" not in err and "error" not in err, err
    assert "verify: FAILED: self-test program: exit status -9 (did not finish within 2 s)" in out, out


def test_the_expected_acc_centre_of_a_singular_g_is_not_found_with_cond_max_infinite():
    expected = importlib.import_module("generator.vectors.expected")   # the package's expected() hides it
    rc, out = expected._acc_centre(np.zeros((4, 4)), float("inf"))
    assert rc == 0 and np.isnan(out[:3]).all() and np.isinf(out[3])
