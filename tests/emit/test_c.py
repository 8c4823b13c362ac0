"""Generated C against the numeric reference, Pinocchio and the lambdified expansion."""

import difflib
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
import symengine as se

from generator import build, reference
from generator.emit import c as emit_c
from generator.emit.numpy import lambdify_function
from generator.errors import SpacegenError
from generator.interop import pinocchio as pin_bridge
from generator.model.load import load_model_text
from generator.pipeline import generate
from generator.symbolic.expand import SYM_MASK
from generator.symbolic.program import Array, Function, input_array
from tests import cbuild
from tests.conftest import DATA, ROOT, generated, model_params, rel
from tests.conftest import states as random_states

SLOW = pytest.mark.slow
MODELS = model_params("two_link", "gymnast", "random:3:8:pg", "random:21:12:g", str(DATA / "same_axis.toml"),
                      str(DATA / "param_axes.toml"))
# the strict builds are in the slow tier, but two_link's (the other models use the same templates)
COMPILED = [m if m == "two_link" or not isinstance(m, str) else pytest.param(m, marks=SLOW) for m in MODELS]
N_STATES = 200


def states(model, seed, n=N_STATES):
    return random_states(model, seed, n, p_spread=0.2)


@pytest.fixture(scope="module", params=MODELS)
def gen(request):
    return generated(request.param)


@pytest.fixture(scope="module")
def cmodel(gen):
    return build.load(gen.model, gen.files)


def test_generated_functions_have_no_free_symbols(gen):
    for fn in gen.functions.values():
        assert fn.free_symbols() == set()


def test_c_agrees_with_reference(gen, cmodel):
    model = gen.model
    iu = np.triu_indices(6)
    worst = {}
    for st in states(model, 1):
        r = reference.evaluate(model, st)
        p = st.p if model.n_params else None
        checks = {
            "trunk_acc": (cmodel.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, p), r.dW01),
            "system_A": (cmodel.trunk_system(st.M01, st.W01, st.q, st.qd, st.qdd, p)[0], r.system[iu]),
            "system_b": (cmodel.trunk_system(st.M01, st.W01, st.q, st.qd, st.qdd, p)[1], r.rhs),
            "composite": (cmodel.composite(st.q, p), np.array([r.J_star[rc] for rc in SYM_MASK])),
            "momentum": (cmodel.momentum(st.M01, st.W01, st.q, st.qd, p), np.concatenate([r.h, r.p_lin])),
            "com": (np.concatenate(cmodel.com(st.M01, st.W01, st.q, st.qd, p)), np.concatenate([r.com, r.com_vel])),
            "body_poses": (cmodel.body_poses(st.M01, st.q, p), np.array(r.M0i)),
        }
        for k, (a, b) in checks.items():
            worst[k] = max(worst.get(k, 0.0), rel(a, b))
    assert all(v < 1e-12 for v in worst.values()), worst


def test_c_agrees_with_pinocchio(gen, cmodel):
    import pinocchio  # noqa: F401
    model = gen.model
    for st in states(model, 2):
        built = pin_bridge.build(model, st.p)
        theirs = pin_bridge.trunk_acc(model, st, built)
        ours = cmodel.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, st.p if model.n_params else None)
        assert rel(ours, theirs) < 1e-10


def test_three_paths_agree(gen, cmodel):
    """The expanded program (before simplification), the C and the reference."""
    model = gen.model
    f = lambdify_function(gen.expansion.functions["trunk_acc"])
    for st in states(model, 3, 25):
        expanded = f(st.M01, st.W01, st.q, st.qd, st.qdd, st.p)[0]
        c = cmodel.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, st.p if model.n_params else None)
        ref = reference.evaluate(model, st).dW01
        assert rel(expanded, ref) < 1e-12
        assert rel(c, expanded) < 1e-12


@pytest.mark.parametrize("cc", cbuild.COMPILERS)
@pytest.mark.parametrize("name", COMPILED)
def test_compiles_cleanly(name, cc, tmp_path):
    cbuild.require(cc)
    gen = generated(name)
    cbuild.write_sources(gen.files, tmp_path)
    src = tmp_path / f"{gen.model.name}.c"
    for opt in ("-O0", "-O2"):
        cbuild.compile_clean(cc, [src], opt, out=tmp_path / "x.o")
    cbuild.compile_clean(cc, [src], *cbuild.EXTRA_WARNINGS, "-O2", out=tmp_path / "x.o")
    # the header is valid C++ too
    if shutil.which("g++") and cc == "gcc":
        cbuild.compile_cpp(tmp_path, f'#include "{gen.model.name}.h"\nint main() {{ return 0; }}\n')


@pytest.mark.slow
def test_sanitizers(gen, tmp_path):
    model = gen.model
    exe = build.compile_driver(model, gen.files, tmp_path, cc="gcc", extra=list(cbuild.ASAN_UBSAN))
    sts = states(model, 4, 30)
    lines = []
    for st in sts:
        vals = np.concatenate([st.M01.ravel(), st.W01, st.q, st.qd, st.qdd, st.p if model.n_params else []])
        lines.append(" ".join(repr(float(v)) for v in vals))
    out = cbuild.run_sanitized(exe, "\n".join(lines) + "\n")
    rows = [np.array(l.split(), float) for l in out.strip().splitlines()]
    assert len(rows) == len(sts)
    for st, row in zip(sts, rows):
        assert rel(row[:6], reference.evaluate(model, st).dW01) < 1e-12


def test_same_axis_joints_share_one_angle():
    """j1 and j2 (about z at one origin) and r1, r2 are expanded as one rotation by the
    sum of their angles: three sin/cos pairs for five revolute coordinates."""
    gen = generated(str(DATA / "same_axis.toml"))
    assert gen.model.nq == 7
    trig = {rhs for fn in gen.functions.values() for _, rhs in fn.assignments if isinstance(rhs, (se.sin, se.cos))}
    assert len(trig) == 6
    expanded = {rhs for _, rhs in gen.expansion.program.assignments if isinstance(rhs, se.sin)}
    assert se.sin(se.Symbol("q[0]") + se.Symbol("q[1]")) in expanded


def test_refuses_free_symbols():
    from generator.model import load_model
    x = se.Symbol("x")
    q = input_array("q", 1)
    fn = Function("bad", (q,), (Array("out", (q.symbols[0] * x,)),), [])
    with pytest.raises(SpacegenError, match="not inputs: x"):
        emit_c.render(load_model("two_link"), {"bad": fn})


@pytest.mark.slow
def test_deterministic_across_hash_seeds(tmp_path):
    """Two fresh processes with different hash seeds write byte-identical files."""
    outs = []
    for seed in ("1", "12345"):
        d = tmp_path / seed
        env = dict(os.environ, PYTHONHASHSEED=seed)
        res = subprocess.run([sys.executable, "-m", "generator.cli", "generate", "two_link", "-o", str(d)],
                             capture_output=True, text=True, env=env, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        outs.append({p.name: p.read_bytes() for p in sorted(d.iterdir())})
    assert outs[0] == outs[1]


NUMBER = re.compile(r"-?(?:\d+\.\d*(?:e[-+]?\d+)?|\d+e[-+]?\d+)")
NUMERIC_GOLDEN = ("_selftest.c", "_vectors.json")
"""Files whose numbers are the numeric reference's: numpy's BLAS kernels differ between CPUs in
their last bits, so these are compared to 1e-13 relative (same text otherwise)."""


def same_up_to_rounding(old: str, new: str, rtol: float = 1e-13) -> bool:
    if NUMBER.split(old) != NUMBER.split(new):
        return False
    a = np.array([float(x) for x in NUMBER.findall(old)])
    b = np.array([float(x) for x in NUMBER.findall(new)])
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= rtol * np.maximum(np.abs(a), np.abs(b))))


def test_same_up_to_rounding():
    assert same_up_to_rounding('{"a": [1.0, -2.5e-3]}', '{"a": [1.0000000000000002, -2.5e-3]}')
    assert not same_up_to_rounding('{"a": [1.0, -2.5e-3]}', '{"a": [1.0000001, -2.5e-3]}')
    assert not same_up_to_rounding("x = 1.0;", "y = 1.0;")


@pytest.mark.parametrize("name", model_params("two_link", "gymnast"))
def test_checked_in_files_are_up_to_date(name, update_golden):
    """Regenerate into memory and diff against generated/<name>/, which holds those files and no
    others (pytest --update-golden rewrites them and removes the ones no longer generated)."""
    gen = generated(name)
    golden = ROOT / "generated" / name
    if update_golden:
        from generator.fileio import write_files as write_atomically
        write_atomically(gen.files, golden)
        for path in golden.iterdir():
            if path.is_file() and path.name not in gen.files:
                path.unlink()
    problems = [f"{golden / f} is not generated any more" for f in sorted(p.name for p in golden.iterdir())
                if f not in gen.files]
    for fname, text in gen.files.items():
        path = golden / fname
        if not path.exists():
            problems.append(f"{path} is missing")
            continue
        old = path.read_text()
        if old != text and not (fname.endswith(NUMERIC_GOLDEN) and same_up_to_rounding(old, text)):
            diff = "".join(difflib.unified_diff(old.splitlines(True), text.splitlines(True),
                                                str(path), "regenerated", n=1))
            problems.append(diff[:4000])
    assert not problems, ("generated/ is stale; run `pytest tests/emit/test_c.py -k checked_in --update-golden`:\n"
                          + "\n".join(problems))


def test_depth_first_order_is_a_valid_schedule():
    """Every needed assignment exactly once, after all that it reads; unneeded ones dropped;
    each placed after the previous output's values (the point of the order)."""
    from generator.symbolic.program import depth_first

    x = se.symbols("x0:4")
    a = se.symbols("a0:7")
    assigns = [(a[0], x[0] * x[1]), (a[1], x[2] + x[3]), (a[2], a[0] * a[1]),
               (a[3], x[0] - 1), (a[4], a[3] * a[3]), (a[5], a[2] + a[4]), (a[6], x[1] ** 2)]
    outs = [Array("y", (a[4], a[5]))]
    order = depth_first(assigns, outs)
    lhs = [s for s, _ in order]
    assert sorted(lhs, key=str) == sorted([a[0], a[1], a[2], a[3], a[4], a[5]], key=str)
    for k, (s, e) in enumerate(order):
        assert all(d not in lhs[k:] for d in e.free_symbols), s
    assert lhs[:2] == [a[3], a[4]]   # y[0] first: its two statements, then the rest of y[1]


def _peak_live(order, outputs, stores_at_end: bool = False) -> int:
    """Most values alive at once in straight-line code written in ``order``: a value is
    alive from its assignment to its last read; an output value is stored (reads its
    operands) once all of them are written, or at the end."""
    lhs_set = {lhs for lhs, _ in order}
    pending = [set(se.sympify(e).free_symbols) & lhs_set for a in outputs for e in a.symbols]
    reads_left = {}
    for _, rhs in order:
        for s in rhs.free_symbols & lhs_set:
            reads_left[s] = reads_left.get(s, 0) + 1
    for p in pending:
        for s in p:
            reads_left[s] = reads_left.get(s, 0) + 1
    alive, peak, written = set(), 0, set()
    for lhs, rhs in order:
        if reads_left.get(lhs):
            alive.add(lhs)
        written.add(lhs)
        peak = max(peak, len(alive))
        read = list(rhs.free_symbols & lhs_set)
        if not stores_at_end:
            for p in pending:
                if p and p <= written:
                    read.extend(p)
                    p.clear()
        for s in read:
            reads_left[s] -= 1
            if not reads_left[s]:
                alive.discard(s)
    return peak


def test_fewest_live_order_is_a_valid_schedule_with_fewer_live_values():
    """Random programs: the same assignments as depth-first order, each after all it reads,
    never more values alive at the peak; on the gymnast's trunk_acc, clearly fewer; with
    each output stored as soon as it can be, body_poses (224 output values) keeps under a sixth
    of the values alive that it would with the stores at the end."""
    from generator.symbolic.program import depth_first, fewest_live, operands

    rng = np.random.default_rng(11)
    x = se.symbols("x0:5")
    for trial in range(30):
        syms, assigns = list(x), []
        for k in range(int(rng.integers(5, 80))):
            picks = rng.choice(len(syms), size=min(len(syms), int(rng.integers(1, 4))), replace=False)
            rhs = se.Add(*[syms[i] for i in picks]) * (k + 2) if k % 3 else se.Mul(*[syms[i] for i in picks])
            lhs = se.Symbol(f"a{k}")
            assigns.append((lhs, rhs))
            syms.append(lhs)
        outs = [Array("y", tuple(lhs for lhs, _ in assigns[-int(rng.integers(1, 5)):])),
                Array("z", tuple(assigns[int(i)][0] * 2 for i in rng.choice(len(assigns), 3)))]
        order = fewest_live(assigns, outs)
        ref = depth_first(assigns, outs)
        assert sorted(str(s) for s, _ in order) == sorted(str(s) for s, _ in ref)
        done = set()
        for s, e in order:
            assert not (e.free_symbols - done - set(x)), (trial, s)
            done.add(s)
        assert _peak_live(order, outs) <= _peak_live(ref, outs), trial

    functions = generated("gymnast").functions
    fn = functions["trunk_acc"]
    ops = operands(fn.assignments)
    live = _peak_live(fewest_live(fn.assignments, fn.outputs, ops), fn.outputs)
    deep = _peak_live(depth_first(fn.assignments, fn.outputs, ops), fn.outputs)
    assert live < 0.8 * deep, (live, deep)
    fn = functions["body_poses"]
    order = fewest_live(fn.assignments, fn.outputs, operands(fn.assignments))
    assert 6 * _peak_live(order, fn.outputs) < _peak_live(order, fn.outputs, stores_at_end=True)


def test_outputs_are_stored_as_soon_as_written():
    """In the scalar C, each output value is stored right after the last statement it
    reads; the batch form stores them all at the end (faster there, BENCHMARKS.md)."""
    text = generated("gymnast").files["gymnast.c"]
    batch = text[text.index("void gymnast_body_poses_batch("):]
    lines = batch[:batch.index("\n}\n")].splitlines()
    stores = [k for k, ln in enumerate(lines) if re.match(r"\s+M0i\[", ln)]
    assert stores == list(range(stores[0], stores[0] + 224)), "the batch's stores are not together"
    for fname in ("gymnast_body_poses(",):
        body = text[text.index("void " + fname):]
        body = body[:body.index("\n}\n")]
        lines = body.splitlines()
        stores = [k for k, ln in enumerate(lines) if re.match(r"\s+M0i\[", ln)]
        assert len(stores) == 224, fname
        for k in stores:
            read = set(re.findall(r"\bt\d+\b", lines[k]))
            if not read:
                continue
            prev = k - 1
            while re.match(r"\s+M0i\[", lines[prev]) or not lines[prev].lstrip().startswith("const"):
                prev -= 1
            assert re.search(r"const double (t\d+)", lines[prev]).group(1) in read, (fname, lines[k])


def test_large_integers_are_printed_as_real_literals():
    """An exact integer beyond C's int (the model's numbers reach 1e12, their products far
    more) would be an integer constant too large for any C type: it is a real literal."""
    pr = emit_c.SpacegenCPrinter("double")
    assert pr.number(se.Integer(2**31 - 1)) == "2147483647"
    assert pr.number(se.Integer(2**31)) == "2147483648.0"
    assert pr.number(se.Integer(10**27)) == "1e+27"
    assert emit_c.SpacegenCPrinter("float").number(se.Integer(10**27)) == "1e+27f"


def test_identifiers_of_the_longest_model_name_differ_within_63_characters():
    """C99 keeps 63 significant characters of macro names and internal identifiers: with a
    40-character model name, no two of the header's macros or functions agree in those."""
    name = "m" * 40
    text = (f'name = "{name}"\n[parameters]\nk = 1.0\n[[body]]\nname = "trunk"\nmass = 1.0\n'
            'com = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n'
            '[[body]]\nname = "arm"\nparent = "trunk"\njoints = [{ name = "j", type = "revolute", axis = "y" }]\n'
            'mass = "k"\ncom = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')
    gen = generate(load_model_text(text, "long.toml"), casadi=False, selftest=False)
    headers = gen.files[f"{name}.h"] + gen.files[f"{name}_integrators.h"]
    macros = set(re.findall(r"^#define (\w+)", headers, re.MULTILINE))
    functions = set(re.findall(r"^\w[\w ]*?\b(" + name + r"_\w+)\(", headers, re.MULTILINE))
    assert len(functions) > 20 and max(map(len, functions)) <= 63
    for names in (macros, functions):
        assert len({n[:63] for n in names}) == len(names)


FILE_SCOPE = re.compile(r"^(?:#define\s+(\w+)|(?:static\s+)?(?:inline\s+)?(?:const\s+)?[A-Za-z_]\w*[\s*]+(\w+)\s*\()",
                        re.MULTILINE)


@pytest.mark.parametrize("name", ["gymnast", "random:4:3:p"])
def test_file_scope_names_are_the_models_or_reserved(name):
    """Every function and macro the generated C defines at file scope is the model's own
    (``<model>_...``, ``<MODEL>_...``), has the prefix no model name may take
    (``sg_``/``SG_``, format.RESERVED_PREFIX; or ``SPACEGEN_``, the build's hooks), or has no
    '_' at all: so no valid model name can make a public name of the model equal to one of them
    (the self-test's ``sg_trunk_acc`` was a model named "sg"'s own function)."""
    from generator.model.format import RESERVED_PREFIX, check_model_name

    gen = generated(name)
    prefix = gen.model.name
    own = (f"{prefix}_", f"{prefix.upper()}_", f"{RESERVED_PREFIX}_", f"{RESERVED_PREFIX.upper()}_", "SPACEGEN_")
    seen, stray = set(), set()
    for fname, text in gen.files.items():
        if not fname.endswith((".c", ".h")):
            continue
        for m in FILE_SCOPE.finditer(text):
            ident = m.group(1) or m.group(2)
            seen.add(ident)
            if not ident.startswith(own) and "_" in ident:
                stray.add(f"{fname}: {ident}")
    assert f"{prefix}_trunk_acc" in seen and f"{RESERVED_PREFIX}_sincos" in seen and "main" in seen
    assert not stray, sorted(stray)
    with pytest.raises(SpacegenError, match="reserved"):
        check_model_name(RESERVED_PREFIX, "test")


@pytest.mark.parametrize("cc", cbuild.COMPILERS)
def test_single_precision_literals_at_the_edges_of_float_compile_and_read_back(cc, tmp_path):
    """A double constant too small for float is written as 0.0f, which is what C's conversion
    gives (gcc and clang refuse the literal itself under -Werror); one too large is refused."""
    cbuild.require(cc)
    values = [1e-300, -1e-300, 2.0 ** -150, 2.0 ** -149, 1e-40, 1.17549435e-38, 3.4e38, 0.1, -2.5]
    lines = [f"static const float v{k} = {'-' if x < 0 else ''}{emit_c.float_literal(abs(x), 'f')};"
             for k, x in enumerate(values)]
    body = "\n".join(lines) + '\n#include <stdio.h>\nint main(void)\n{\n' + "".join(
        f'    printf("%a\\n", (double)v{k});\n' for k in range(len(values))) + "    return 0;\n}\n"
    (tmp_path / "lit.c").write_text(body)
    exe = cbuild.compile_clean(cc, [tmp_path / "lit.c"], "-O0", out=tmp_path / "lit", link=True)
    got = [float.fromhex(s) for s in subprocess.run([str(exe)], capture_output=True, text=True).stdout.split()]
    assert got == [float(np.float32(x)) for x in values]
    with pytest.raises(SpacegenError, match="beyond the range of float"):
        emit_c.float_literal(3.5e38, "f")
    assert emit_c.float_literal(1e-300) == "1e-300"
