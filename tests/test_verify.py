"""The verification kit: the self-test program and its vectors, ``spacegen verify``, and the
float variant of the C.

The vectors come from the numeric reference; the generated code, an independent route
(symbolic expansion, simplification, printing), must agree with them, and must stop
agreeing when one of its constants is changed.
"""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from generator import build, cli, registry
from generator import vectors as V
from generator import verify as VF
from generator.cli.verify import print_report
from generator.errors import SpacegenError
from generator.model import bundled_model_path, load_model
from generator.pipeline import generate
from generator.verify import Cell, Report, read_generated
from tests import cbuild
from tests.conftest import generated

ROOT = Path(__file__).resolve().parents[1]
MODELS = ["two_link", pytest.param("random:3:8:pg", marks=pytest.mark.slow)]
FLOAT_FLAGS = ["-Wdouble-promotion", "-Wfloat-conversion", "-Wshadow", "-Wstrict-prototypes",
               "-Wmissing-prototypes"]
CHECKED = [e.name for e in registry.ENTRIES] + [f"{e.name}_batch" for e in registry.entries(batch=True)]
"""What the self-test checks: every function, then every batch kernel."""
LITERAL = re.compile(r"(?<![\w.])(\d+\.\d+(?:e-?\d+)?)(f?)(?![\w.])")


def write(files: dict, folder: Path, names=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        if (names is None or name in names) and isinstance(text, str):
            (folder / name).write_text(text)
    return folder


def selftest(files: dict, name: str, folder: Path, cc: str = "gcc", extra=()) -> subprocess.CompletedProcess:
    """Build as docs/verification.md says (strict flags) and run."""
    folder.mkdir(parents=True, exist_ok=True)
    return cbuild.run_selftest(files, name, folder, cc, extra)


def tamper(text: str, factor: float, skip: int = 0) -> tuple[str, str, str]:
    """``text`` with the first float literal of a function body (after ``skip`` others) times
    ``factor``; (new text, old literal, new literal)."""
    body = text.index("{\n", text.index("#include"))
    found = [m for m in LITERAL.finditer(text, body) if float(m.group(1)) not in (0.0, 1.0)]
    m = found[skip]
    new = f"{float(m.group(1)) * factor!r}{m.group(2)}"
    return text[:m.start()] + new + text[m.end():], m.group(0), new


function_lines = cbuild.selftest_lines


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("name", MODELS)
def test_selftest_passes_as_generated(name, real, tmp_path):
    gen = generated(name, real)
    res = selftest(gen.files, gen.model.name, tmp_path, extra=FLOAT_FLAGS if real == "float" else ())
    assert res.returncode == 0, res.stdout
    lines = function_lines(res.stdout)
    assert sorted(lines) == sorted(CHECKED)
    assert all(ln.endswith(" ok") for ln in lines.values()), res.stdout
    assert f"tol {V.TOLERANCE[real]['trunk_acc']:.2e}" in lines["trunk_acc"]


@pytest.mark.parametrize("real", ["double", pytest.param("float", marks=pytest.mark.slow)])
def test_selftest_builds_with_clang_and_a_user_print_hook(real, tmp_path):
    gen = generated("two_link", real)
    hook = tmp_path / "hook.h"
    hook.write_text("#include <stdio.h>\n#define SPACEGEN_SELFTEST_PRINT(...) fprintf(stderr, __VA_ARGS__)\n")
    res = selftest(gen.files, "two_link", tmp_path, cc="clang",
                   extra=[*FLOAT_FLAGS, "-include", str(hook)] if real == "float" else ["-include", str(hook)])
    assert res.returncode == 0 and res.stdout == "" and f"all {len(CHECKED)} functions within tolerance" in res.stderr


@pytest.mark.parametrize("real, factor", [("double", 1 + 1e-9), ("float", 1.02)])
@pytest.mark.parametrize("name", MODELS)
def test_selftest_fails_on_a_tampered_constant(name, real, factor, tmp_path):
    gen = generated(name, real)
    files = dict(gen.files)
    cname = f"{gen.model.name}.c"
    files[cname], old, new = tamper(files[cname], factor)
    res = selftest(files, gen.model.name, tmp_path, extra=FLOAT_FLAGS if real == "float" else ())
    assert res.returncode == 1, (old, new, res.stdout)
    failed = [n for n, ln in function_lines(res.stdout).items() if ln.endswith("FAIL")]
    assert failed and "trunk_acc" in failed, (old, new, res.stdout)
    assert re.search(r"case \d+ \(\w+\): \w+\[\d+\] relative error \S+ > tolerance", res.stdout)
    assert "FAILED" in res.stdout


@pytest.mark.parametrize("real", ["double", "float"])
def test_selftest_fails_on_a_tampered_integrator_constant(real, tmp_path):
    gen = generated("two_link", real)
    files = dict(gen.files)
    suffix = "f" if real == "float" else ""
    old = "theta[i] = dt / 6 * (W[i] + 2 * kk[1][i] + 2 * kk[2][i] + kk[3][i]);"    # rk4's final combination
    assert files["two_link_integrators.c"].count(old) == 1
    wrong = "6.0000006" if real == "double" else f"6.12{suffix}"
    files["two_link_integrators.c"] = files["two_link_integrators.c"].replace(
        old, old.replace("dt / 6 ", f"dt / {wrong} "))
    res = selftest(files, "two_link", tmp_path)
    failed = {n for n, ln in function_lines(res.stdout).items() if ln.endswith("FAIL")}
    assert res.returncode == 1 and {"rk4_step", "ode_rk4"} <= failed, res.stdout
    assert "simulate" in failed or real == "float"          # two steps: the float tolerance hides 2% of theta
    assert "taylor2_step" not in failed


def test_selftest_catches_a_wrong_status(tmp_path):
    gen = generated("two_link")
    files = dict(gen.files)
    old = "    if (a < 0 || b < 0 || a >= TWO_LINK_NBODIES || b >= TWO_LINK_NBODIES) {\n        return -1;"
    assert files["two_link.c"].count(old) == 2
    files["two_link.c"] = files["two_link.c"].replace(old, old.replace("return -1", "return -2"), 1)
    res = selftest(files, "two_link", tmp_path)
    assert res.returncode == 1 and "returned -2, expected -1" in res.stdout, res.stdout


def test_float_literals_of_the_vectors():
    from generator.emit.selftest import real_literal
    assert real_literal(1e-50, "float", "f") == "0.0f" and real_literal(-2e-39, "float", "f") == "0.0f"
    assert real_literal(1e-50, "double", "") == "1e-50" and real_literal(0.1, "float", "f") == "0.1f"
    assert real_literal(float("nan"), "float", "f") == "(float)NAN"
    assert real_literal(float("-inf"), "double", "") == "-(double)INFINITY"


@pytest.mark.slow
def test_float_c_has_no_double_and_is_clean(tmp_path):
    gen = generated("random:3:8:pg", "float")
    name = gen.model.name
    c_files = {n: t for n, t in gen.files.items() if n.endswith((".c", ".h"))}
    assert len(c_files) == 5
    for fname, text in c_files.items():
        assert not re.search(r"\bdouble\b", text), fname
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        assert not re.search(r"\b(sin|cos|sqrt|fabs|pow|floor|log10)\(", code), fname
    assert re.search(r"\b\d+\.\d+(e-?\d+)?f\b", c_files[f"{name}.c"]) and "sinf(" in c_files[f"{name}.c"]
    assert f"#define {name.upper()}_REAL float" in c_files[f"{name}.h"]
    for cc in ("gcc", "clang"):
        for src in (f"{name}.c", f"{name}_integrators.c", f"{name}_selftest.c"):
            write(c_files, tmp_path)
            res = subprocess.run([cc, *build.STRICT_FLAGS, *FLOAT_FLAGS, "-O2", "-c", str(tmp_path / src), "-o",
                                  str(tmp_path / "x.o")], capture_output=True, text=True)
            assert res.returncode == 0 and res.stderr == "", (cc, src, res.stderr)
    # the CasADi side stays double: only the C changes
    assert generated("random:3:8:pg").files[f"{name}.c"] != c_files[f"{name}.c"]


@pytest.mark.slow
def test_float_library_through_the_binding():
    gen = generated("random:3:8:pg", "float")
    model = gen.model
    cm, ci = build.load_with_integrators(model, gen.files)
    assert cm.real == "float" and ci.real == "float"
    for e in registry.ENTRIES:
        lib = ci if e.family == "integrator" else cm
        for case in V.make(model).cases[e.name]:
            if case.scale == V.EDGE:
                continue
            res = lib.call(e.name, **{a.name: case.inputs[a.name] for a in e.inputs})
            res = res if isinstance(res, tuple) else (res,)
            if e.returns != "void":
                assert res[0] == case.returns, (e.name, case.scale)
                res = res[1:]
            for a, got in zip(V.checked_outputs(e), res):
                assert got.dtype == np.float32
                rel, _, _ = V.errors(got, case.outputs[a.name], V.part_ids(e, a.name, model, nsteps=V.NSTEPS))
                assert rel <= V.TOLERANCE["float"][e.name], (e.name, a.name, case.scale, rel)


def test_every_registry_entry_has_vectors_at_every_scale():
    model = load_model("two_link")
    vec = V.make(model)
    assert list(vec.cases) == [e.name for e in registry.ENTRIES]
    for e in registry.ENTRIES:
        cases = vec.cases[e.name]
        assert {c.scale for c in cases} >= {s.name for s in V.SCALES}, e.name
        for c in cases:
            assert list(c.inputs) == [a.name for a in e.inputs]
            assert list(c.outputs) == [a.name for a in V.checked_outputs(e)]
            assert (c.returns is None) == (e.returns == "void")
        edge = [c for c in cases if c.scale == V.EDGE][:len(e.edge)]
        assert [c.returns for c in edge] == [-1] * len(e.edge), e.name
        for a in V.checked_outputs(e):
            ids = V.part_ids(e, a.name, model, nsteps=V.NSTEPS)
            assert len(ids) == a.length(model, nsteps=V.NSTEPS) and set(ids) == set(range(ids.max() + 1))
    neutral = vec.cases["trunk_acc"][0]
    assert neutral.scale == "neutral" and not np.any(neutral.inputs["q"]) and not np.any(neutral.inputs["W01"])
    # the neutral trunk falls freely: W01' = (0, g_1)
    assert np.allclose(neutral.outputs["dW01"], [0, 0, 0, 0, 0, -9.81], atol=1e-12)
    # the pair functions' edge cases: a bad index, a refused centre
    assert [c.returns for c in vec.cases["isa"] if c.scale == V.EDGE] == [-1]
    assert sorted(c.returns for c in vec.cases["simulate"]) [0] == -1


def test_the_references_are_the_registry_functions():
    """One reference per registry entry, by its name: a new entry without one fails here."""
    assert list(V.REFERENCES) == [e.name for e in registry.ENTRIES]


def test_the_libraries_implement_registry_functions():
    assert set(VF.PINOCCHIO) <= set(registry.BY_NAME) and set(VF.BIORBD) <= set(registry.BY_NAME)


def test_only_the_functions_that_solve_the_trunk_system_have_its_condition():
    model = load_model("two_link")
    for e in registry.ENTRIES:
        (case,) = V.seeded_cases(e, model, 1, 1)
        assert (case.cond is not None) == e.solves_trunk, e.name


def test_error_measure():
    parts = np.array([0, 0, 0, 1, 1, 1])
    exp = np.array([1e-3, 0.0, 0.0, 10.0, 0.0, 0.0])
    # the small part is measured against the floor (FLOOR times the output's largest value)
    rel, ab, k = V.errors(exp + [2 ** -50, 0, 0, 0, 0, 0], exp, parts)
    assert np.isclose(rel, 2 ** -50 / (V.FLOOR * 10)) and k == 0
    rel, _, k = V.errors(exp + [0, 0, 0, 0, 1e-9, 0], exp, parts)
    assert np.isclose(rel, 1e-10) and k == 4
    assert V.errors(np.zeros(6), np.zeros(6), parts)[0] == 0.0
    assert V.errors([1e-13, 0, 0, 0, 0, 0], np.zeros(6), parts)[0] == 1e-13     # all zero: absolute
    nan, inf = np.nan, np.inf
    assert V.errors([nan, inf, 1.0], [nan, inf, 1.0], np.array([0, 1, 2]))[0] == 0.0
    assert V.errors([0.0, inf, 1.0], [nan, inf, 1.0], np.array([0, 1, 2]))[0] == inf
    assert V.errors([nan, -inf, 1.0], [nan, inf, 1.0], np.array([0, 1, 2]))[0] == inf
    assert V.errors([nan, inf, nan], [nan, inf, 1.0], np.array([0, 1, 2]))[0] == inf


def test_vectors_json_holds_the_vectors():
    gen = generated("two_link")
    doc = json.loads(gen.files["two_link_vectors.json"])
    assert doc["format"] == V.FORMAT and doc["model"] == "two_link" and doc["dims"]["nq"] == 1
    vec = V.make(gen.model)
    assert [f["name"] for f in doc["functions"]] == [e.name for e in registry.ENTRIES]
    for f in doc["functions"]:
        cases = vec.cases[f["name"]]
        assert len(f["cases"]) == len(cases)
        for jc, c in zip(f["cases"], cases):
            for k, v in c.outputs.items():
                got = np.array([float(x) for x in jc["outputs"][k]])
                assert np.array_equal(got, v, equal_nan=True), (f["name"], k)
            assert jc.get("returns") == c.returns
        assert f["tolerance"] == {"double": V.TOLERANCE["double"][f["name"]], "float": V.TOLERANCE["float"][f["name"]]}


@pytest.mark.slow
def test_vectors_are_deterministic_across_processes(tmp_path):
    """Same bytes in fresh processes with different hash seeds."""
    code = ("import hashlib; from generator.model import load_model; from generator.pipeline import generate;"
            "g = generate(load_model('two_link'), casadi=False);"
            "print(hashlib.sha256((g.files['two_link_vectors.json'] + g.files['two_link_selftest.c']).encode())"
            ".hexdigest())")
    digests = set()
    for seed in ("0", "4242"):
        env = dict(os.environ, PYTHONHASHSEED=seed, PYTHONPATH=str(ROOT))
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        digests.add(res.stdout.strip())
    gen = generated("two_link")
    import hashlib
    digests.add(hashlib.sha256((gen.files["two_link_vectors.json"] + gen.files["two_link_selftest.c"]).encode())
                .hexdigest())
    assert len(digests) == 1


def _verify(argv, capsys):
    rc = cli.main(["verify", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_verify_passes_on_generated_files_with_the_libraries(tmp_path, capsys):
    import pinocchio  # noqa: F401
    import biorbd_casadi  # noqa: F401
    gen = generated("two_link")
    write(gen.files, tmp_path)
    rc, out, err = _verify(["two_link", "--generated", str(tmp_path), "--states", "6", "--with", "pinocchio,biorbd"],
                           capsys)
    assert rc == 0, out
    head = next(ln for ln in out.splitlines() if ln.startswith("function"))
    assert head.split() == ["function", "C", "CasADi", "Pinocchio", "biorbd", "tolerance"]
    rows = {ln.split()[0]: ln.split()[1:] for ln in out.splitlines()
            if ln.split() and ln.split()[0] in registry.BY_NAME}
    assert list(rows) == [e.name for e in registry.ENTRIES]
    assert all(x == "-" or float(x) <= 1e-12 for x in rows["trunk_acc"][:2])
    assert rows["trunk_acc"][2] != "-" and rows["trunk_acc"][3] != "-"       # Pinocchio and biorbd ran
    assert rows["simulate"][1] == "-"                                        # no CasADi simulate
    assert "self-test program: exit status 0" in out and out.rstrip().endswith("verify: OK")


def test_verify_fails_on_a_tampered_constant_naming_function_and_state(tmp_path, capsys):
    gen = generated("two_link")
    files = dict(gen.files)
    files["two_link.c"], old, new = tamper(files["two_link.c"], 1 + 1e-10, skip=1)
    write(files, tmp_path)
    rc, out, _ = _verify(["two_link", "--generated", str(tmp_path), "--states", "4"], capsys)
    assert rc == 1, (old, new, out)
    failed = [ln for ln in out.splitlines() if ln.startswith("verify: FAILED: ")]
    assert any(re.match(r"verify: FAILED: trunk_acc \(C\): relative error \S+ > 1e-12 at state \d+ \(\w+, seed 1\),"
                        r" dW01\[\d\]", ln) for ln in failed), out
    assert any(ln.startswith("verify: FAILED: self-test program: exit status 1") for ln in failed), out
    # CasADi was generated with the right constant: it still agrees
    rows = {ln.split()[0]: ln.split() for ln in out.splitlines() if ln.split() and ln.split()[0] == "trunk_acc"}
    assert rows["trunk_acc"][1] == "FAIL" and float(rows["trunk_acc"][3]) <= 1e-12


def test_verify_bad_input_is_one_line(tmp_path, capsys):
    rc, _, err = _verify(["two_link", "--generated", str(tmp_path / "none")], capsys)
    assert rc == 2 and err.count("spacegen: error:") == 1 and "--generated must be a folder" in err
    rc, _, err = _verify(["two_link", "--generated", str(tmp_path)], capsys)
    assert rc == 2 and "no two_link.h" in err and "Traceback" not in err
    with pytest.raises(SystemExit) as e:
        cli.main(["verify", "two_link", "--states", "0"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        cli.main(["verify", "two_link", "--with", "drake"])
    assert e.value.code == 2
    assert "expected a comma-separated list of pinocchio, biorbd" in capsys.readouterr().err


def test_verify_numeric_options_are_checked_before_any_work(tmp_path, capsys):
    write(generated("two_link").files, tmp_path)
    for seed in ("-1", "-100"):
        rc, out, err = _verify(["two_link", "--generated", str(tmp_path), "--seed", seed], capsys)
        assert rc == 2 and out == "" and "Traceback" not in err, err
        assert err == f"spacegen: error: --seed {seed}: the seed of the states must be a whole number >= 0\n"
    rc, out, err = _verify(["two_link", "--seed", "-1"], capsys)
    assert rc == 2 and out == "" and "generating" not in err and err.count("\n") == 1, err
    for states in ("-5", "0", "100001", "10" * 30, "2.5", "1_0", "١٠"):
        with pytest.raises(SystemExit) as e:
            cli.main(["verify", "two_link", "--generated", str(tmp_path), "--states", states])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "argument --states" in err and "Traceback" not in err, err
    with pytest.raises(SystemExit) as e:
        cli.main(["verify", "two_link", "--generated", str(tmp_path), "--seed", "1_0"])
    assert e.value.code == 2 and "argument --seed: '1_0' is not a whole number" in capsys.readouterr().err
    from generator.verify import check_options
    check_options(1, 10 ** 30)
    with pytest.raises(SpacegenError, match="--states"):
        check_options(0, 1)
    check_options(100000, 1)
    with pytest.raises(SpacegenError, match="--states: at most 100000 states"):
        check_options(100001, 1)     # the command line's bound, in the library too


def test_verify_refuses_files_generated_from_another_model_file(tmp_path, capsys):
    text = bundled_model_path("two_link").read_text(encoding="utf-8")
    folder = write(generated("two_link").files, tmp_path / "gen")
    heavier = tmp_path / "heavier.toml"
    heavier.write_text(text.replace("mass = 10.0", "mass = 12.0", 1), encoding="utf-8")
    rc, out, err = _verify([str(heavier), "--generated", str(folder)], capsys)
    assert rc == 2 and out == "" and "Traceback" not in err, (out, err)
    (line,) = err.splitlines()
    assert line.startswith(f"spacegen: error: {folder}: the generated files are for a different model file:"
                           f" two_link.h records sha256 {load_model('two_link').sha256[:12]}..., {heavier}"
                           f" has {load_model(str(heavier)).sha256[:12]}...;"), line
    assert line.endswith(f"regenerate them with spacegen generate MODEL -o {folder}")
    # the same model text, saved with a byte-order mark: the hash is that of the text, as generate's
    same = tmp_path / "same.toml"
    same.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    files = read_generated(load_model(str(same)), folder)
    assert files["two_link.c"] == generated("two_link").files["two_link.c"]
    # only the CasADi module is stale: it is named
    (folder / "two_link_casadi.py").write_text(generate(load_model(str(heavier))).files["two_link_casadi.py"])
    with pytest.raises(SpacegenError, match="two_link_casadi.py records sha256"):
        read_generated(load_model("two_link"), folder)


def test_verify_table_keeps_its_columns_apart_when_cells_fail():
    model = load_model("two_link")
    report = Report(model, "double", 3, 1, ["C", "CasADi"])
    report.cells[("trunk_acc", "C")] = Cell(tol=1e-12, rel=0.36, n=3, state=1)
    report.cells[("trunk_acc", "CasADi")] = Cell(tol=1e-12, rel=0.36, n=3, state=1)
    report.cells[("composite", "C")] = Cell(tol=1e-12, rel=1.5e300, n=3, state=1)
    report.cells[("composite", "CasADi")] = Cell(tol=1e-12, rel=2e-16, n=3, state=1)
    report.cells[("simulate", "C")] = Cell(tol=1e-12, rel=4e-15, n=3, state=1)

    lines = []
    print_report(report, "from here", SimpleNamespace(print=lines.append))
    head = lines[1]
    rows = {ln.split()[0]: ln for ln in lines[2:5]}
    assert head.split() == ["function", "C", "CasADi", "tolerance"]
    assert rows["trunk_acc"].split() == ["trunk_acc", "FAIL", "3.6e-01", "FAIL", "3.6e-01", "1e-12"]
    assert rows["composite"].split() == ["composite", "FAIL", "1.5e+300", "2.0e-16", "1e-12"]
    assert rows["simulate"].split() == ["simulate", "4.0e-15", "-", "1e-12"]
    ends = {m.end() for m in re.finditer(r"\S+", head)} - {len("function")}
    for line in rows.values():
        assert len(line) == len(head) and ends <= {m.end() for m in re.finditer(r"\S+", line)}, (head, line)


def test_generate_real_float_writes_float_c(tmp_path, capsys):
    out = tmp_path / "f"
    assert cli.main(["generate", "two_link", "--real", "float", "-o", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"two_link.c", "two_link_selftest.c", "two_link_vectors.json", "two_link_casadi.py"} <= names
    assert "#define TWO_LINK_REAL float" in (out / "two_link.h").read_text()
    assert "float *" in (out / "two_link_integrators.h").read_text()
    # the vectors are the double ones whatever the C's type
    assert (out / "two_link_vectors.json").read_text() == generated("two_link").files["two_link_vectors.json"]


@pytest.mark.slow
def test_float_selftest_runs_on_a_cortex_m4_in_qemu(tmp_path):
    """The cross-compile example of docs/verification.md, where its tools are installed."""
    for tool in ("arm-none-eabi-gcc", "qemu-system-arm"):
        if not shutil.which(tool):
            pytest.skip(f"{tool} is not installed (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"
                        " qemu-system-arm)")
    gen = generated("two_link", "float")
    write(gen.files, tmp_path)
    script = ROOT / "examples" / "cortex_m4" / "run_selftest.sh"
    res = subprocess.run([str(script), str(tmp_path), "two_link"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "two_link self-test (float)" in res.stdout and f"all {len(CHECKED)} functions within tolerance" in res.stdout
    files = dict(gen.files)
    files["two_link.c"], old, new = tamper(files["two_link.c"], 1.02)
    write(files, tmp_path)
    res = subprocess.run([str(script), str(tmp_path), "two_link"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 1 and "FAILED" in res.stdout, (old, new, res.stdout)


@pytest.mark.parametrize("gimbal_min, compared", [(0.0, 6), (1.01, 0)])
def test_states_biorbd_leaves_out_are_counted_and_said(tmp_path, capsys, monkeypatch, gimbal_min, compared):
    """biorbd cannot take a state near its root's gimbal lock: the report says on how many of
    the states it compared, and a cell with none compared shows '-' (not an error of 0)."""
    import biorbd_casadi  # noqa: F401
    from generator.verify import implementations

    monkeypatch.setattr(implementations, "GIMBAL_MIN", gimbal_min)
    gen = generated("two_link")
    write(gen.files, tmp_path)
    rc, out, _ = _verify(["two_link", "--generated", str(tmp_path), "--states", "6", "--with", "biorbd"], capsys)
    assert rc == 0, out
    row = next(ln.split() for ln in out.splitlines() if ln.startswith("trunk_acc"))
    line = "biorbd: trunk_acc on 0 of 6 states (left out: its root's Euler angles near gimbal lock, |cos b| < 0.2)"
    if compared:
        assert row[3] != "-" and float(row[3]) <= 1e-9
        assert "left out" not in out
    else:
        assert row[3] == "-"
        assert line in out.splitlines()
