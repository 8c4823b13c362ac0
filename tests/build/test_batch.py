"""The batch kernels (<name>_<function>_batch) and the trig block of the generated C:
batch equals scalar state by state, on awkward numbers of states, with NULL arrays; strict
builds with and without the macros; sanitizers; the SPACEGEN_SINCOS hook; simulate_many."""

import ctypes
import dataclasses
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from generator import build, reference, registry
from generator.build import binding
from generator import simulate as S
from generator.emit import c as emit_c
from generator.errors import SpacegenError
from tests import cbuild
from tests.conftest import DATA, generated, model_params

MODELS = model_params("two_link", "gymnast", "random:3:8:pg", str(DATA / "same_axis.toml"))
COUNTS = (0, 1, 3, 7, 33)
DT = 0.01
NSTEPS = 3
BATCH = [e.name for e in registry.ENTRIES if e.batch]
MACROS = {
    "plain": [],
    "libmvec": ["-fopenmp-simd", "-DSPACEGEN_LIBMVEC"],
    "libmvec-native": ["-march=native", "-fopenmp-simd", "-DSPACEGEN_LIBMVEC"],
    "omp-simd": ["-fopenmp-simd", "-DSPACEGEN_OMP_SIMD"],
    "hook": ['-DSPACEGEN_CONFIG="hook_sincos.h"'],
    "small-blocks": ["-D{PREFIX}_BATCH_BLOCK=4", "-D{PREFIX}_BATCH_ALIGN_FROM=0"],
}


def test_the_batch_set_is_the_brief_s():
    """Derived from the registry; the set the issue asks for (a change is deliberate)."""
    assert set(BATCH) == {"trunk_acc", "trunk_system", "momentum", "com", "body_poses", "taylor2_step",
                          "rk4_step", "ode", "ode_rk4", "simulate"}


@pytest.fixture(scope="module", params=MODELS)
def gen(request):
    return generated(request.param)


@pytest.fixture(scope="module", params=["plain", "fast", "fast clang"])
def libs(gen, request):
    """The libraries of the default compiler without and with the host's fast flags, and of
    clang with its fast flags (-fveclib=libmvec): clang inlines and unrolls loops that gcc
    leaves alone, so the trig must go through the same routine in its build too."""
    cc = "clang" if request.param == "fast clang" else None
    if cc:
        cbuild.require(cc)
    cm, ci = build.load_with_integrators(gen.model, gen.files, fast=request.param != "plain", cc=cc)
    return request.param, cm, ci


def state_inputs(model, st, rng) -> dict:
    """Every batch entry's inputs for one random state (limb samples near q, qd, qdd)."""
    nq = model.nq

    def sample():
        return np.concatenate([st.q + 0.01 * rng.normal(size=nq), st.qd + 0.01 * rng.normal(size=nq),
                               st.qdd + 0.01 * rng.normal(size=nq)])

    x = np.concatenate([st.M01[:3].ravel(), st.W01, st.q, st.qd])
    base = {"M01": st.M01, "W01": st.W01, "q": st.q, "qd": st.qd, "qdd": st.qdd, "x": x, "u": st.qdd,
            "dt": DT, "nsteps": NSTEPS}
    if model.n_params:
        base["p"] = st.p
    return {
        "limb3": np.concatenate([st.q, st.qd, st.qdd]),
        "limb9": np.concatenate([sample() for _ in range(3)]),
        "limbsim": np.concatenate([sample() for _ in range(3 * NSTEPS)]),
        **base,
    }


def args_for(entry, inputs: dict, method: int = 1) -> tuple[list, dict]:
    """(positional, keyword) arguments of ``entry`` in the binding's order."""
    pos, kw = [], {}
    limb = {"taylor2_step": "limb3", "rk4_step": "limb9", "simulate": "limbsim"}.get(entry.name)
    for a in entry.inputs:
        if a.name == "method":
            value = method
        elif a.name == "limb":
            value = inputs[limb]
        elif a.name == "p":
            if "p" in inputs:
                kw["p"] = inputs["p"]
            continue
        else:
            value = inputs[a.name]
        pos.append(value)
    return pos, kw


def as_list(res):
    return list(res) if isinstance(res, tuple) else [res]


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b), initial=0.0) / max(np.max(np.abs(b), initial=0.0), 1e-300))


@pytest.mark.parametrize("name", BATCH)
def test_batch_equals_scalar_state_by_state(gen, libs, name):
    """Any n (0, 1, 3, 7, 33: around and across the vector width and the block), different
    parameters per state: the batch results are the scalar ones bit for bit, with libm's
    trig and with the host's vector trig (every value through the vector routine in both)."""
    kind, cm, ci = libs
    model = gen.model
    entry = registry.get(name)
    lib = ci if entry.family == "integrator" else cm
    rng = np.random.default_rng(7)
    methods = registry.METHOD_CODE.values() if name == "simulate" else [1]
    for n in COUNTS:
        states = [state_inputs(model, reference.random_state(model, rng, p_spread=0.2), rng) for _ in range(n)]
        for method in methods:
            per_state = [args_for(entry, s, method) for s in states]
            if n:
                pos = [np.stack(col) if np.ndim(col[0]) else col[0] for col in zip(*(a for a, _ in per_state))]
                kw = {k: np.stack([k_[k] for _, k_ in per_state]) for k in per_state[0][1]}
            else:
                dummy, kw0 = args_for(entry, state_inputs(model, reference.random_state(model, rng), rng), method)
                pos = [np.zeros((0, np.size(v))) if np.ndim(v) else v for v in dummy]
                kw = {k: np.zeros((0, np.size(v))) for k, v in kw0.items()}
            got = as_list(lib.call_batch(name, *pos, **kw))
            for k, (a, kw_s) in enumerate(per_state):
                want = as_list(lib.call(name, *a, **kw_s))
                assert len(got) == len(want)
                for g, w in zip(got, want):
                    if np.ndim(w) == 0:
                        assert g == w
                    else:
                        assert g.shape[1:] == np.shape(w) and np.array_equal(g[k], w), (kind, name, n, k)
            for g in got:
                assert np.ndim(g) == 0 or len(g) == n


def test_shared_parameters_equal_the_same_parameters_per_state():
    gen = generated("random:3:8:pg")
    cm, _ = build.load_with_integrators(gen.model, gen.files)
    rng = np.random.default_rng(3)
    sts = [reference.random_state(gen.model, rng) for _ in range(5)]
    stackof = {k: np.stack([getattr(s, k) for s in sts]) for k in ("M01", "W01", "q", "qd", "qdd")}
    p = sts[0].p * 1.1
    shared = cm.trunk_acc_batch(*stackof.values(), p=p)
    each = cm.trunk_acc_batch(*stackof.values(), p=np.tile(p, (5, 1)))
    assert np.array_equal(shared, each)
    ref = np.array([reference.trunk_acc(gen.model, s.M01, s.W01, s.q, s.qd, s.qdd, p) for s in sts])
    assert rel(shared, ref) < 1e-12


@pytest.mark.parametrize("call, message", [
    (lambda cm, nq: cm.trunk_acc_batch(np.eye(4), np.zeros(6), np.zeros(nq), np.zeros(nq), np.zeros(nq)),
     r"M01: expected a stack of n states of 16 values, shape \(n, 16\) or \(n, 4, 4\), got shape \(4, 4\)"
     r" \(one state\? pass a stack of one, shape \(1, \.\.\.\)\)"),
    (lambda cm, nq: cm.trunk_acc_batch(np.zeros((3, 2, 8)), np.zeros((3, 6)), np.zeros((3, nq)), np.zeros((3, nq)),
                                       np.zeros((3, nq))), r"M01: .* got shape \(3, 2, 8\)"),
    (lambda cm, nq: cm.trunk_acc_batch(np.zeros((3, 16)), np.zeros((3, 2, 3)), np.zeros((3, nq)), np.zeros((3, nq)),
                                       np.zeros((3, nq))), r"W01: expected a stack of 3 states of 6 values, shape"
                                                           r" \(3, 6\), got shape \(3, 2, 3\)"),
    (lambda cm, nq: cm.trunk_acc_batch(np.zeros((0, 16)), np.zeros((0, 5)), np.zeros((0, nq)), np.zeros((0, nq)),
                                       np.zeros((0, nq))), r"W01: .* got shape \(0, 5\)"),
    (lambda cm, nq: cm.trunk_acc_batch(np.zeros((3, 16)), np.zeros((2, 6)), np.zeros((3, nq)), np.zeros((3, nq)),
                                       np.zeros((3, nq))), "W01: expected a stack of 3 states of 6 values"),
    (lambda cm, nq: cm.com_batch(np.zeros((2, 16)), np.zeros((2, 6)), np.zeros((2, nq)), np.zeros((2, nq)),
                                 p=np.zeros((3, 4))), "p: expected a stack of 2 states"),
    (lambda cm, nq: cm.body_poses_batch(np.zeros((2, 16)), np.full((2, nq), "a")), "real numbers"),
    (lambda cm, nq: cm.composite_batch(np.zeros((2, nq))), "composite_batch"),
])
def test_wrong_stacks_are_refused_before_the_c_reads_them(call, message):
    gen = generated("random:3:8:pg")
    cm, _ = build.load_with_integrators(gen.model, gen.files)
    with pytest.raises((SpacegenError, AttributeError), match=message):
        call(cm, gen.model.nq)


def test_scalar_arguments_of_batch_calls_are_checked():
    gen = generated("two_link")
    _, ci = build.load_with_integrators(gen.model, gen.files)
    x, u = np.zeros((2, ci.model.nq * 2 + 18)), np.zeros((2, ci.model.nq))
    x[:, 0] = x[:, 5] = x[:, 10] = 1.0
    with pytest.raises(SpacegenError, match=r"dt: expected a real number, got 'x'"):
        ci.ode_rk4_batch(x, u, "x")
    with pytest.raises(SpacegenError, match=r"nsteps = -1: limb of simulate would have -\d+ values"):
        ci.simulate_batch(1, -1, 0.01, np.zeros((1, 9)), np.eye(4)[None], np.zeros((1, 6)))


def test_batch_calls_leave_the_caller_s_arrays_alone():
    """One state (its transpose is then the caller's own memory), read-only arrays: the C
    writes the in/out arguments of simulate_batch into copies; simulate_many likewise."""
    gen = generated("two_link")
    model = gen.model
    _, ci = build.load_with_integrators(model, gen.files)
    motion = sinusoid_motion(model, 2)
    W = np.array([0.3, 1.0, 0.2, 0.0, 0.0, 1.0])
    M = np.eye(4)
    for M01, W01 in ((M, W), (M[None], W[None])):
        M01, W01 = M01.copy(), W01.copy()
        W01.setflags(write=False)
        many = S.simulate_many(model, motion, dt=0.02, M01=M01, W01=W01, integrators=ci)
        assert np.array_equal(M01.reshape(4, 4), M) and np.array_equal(W01.reshape(6), W)
        one = S.simulate(model, motion, dt=0.02, M01=M, W01=W, integrators=ci)
        assert np.array_equal(many[0].rows, one.rows)


@pytest.mark.parametrize("kw, message", [
    ({"W01": np.zeros((6, 1))}, r"W01: expected shape \(6,\) for every flight or \(N, 6\) for N flights, got"
                                r" shape \(6, 1\)"),
    ({"W01": np.zeros((5, 3))}, r"W01: .* got shape \(5, 3\)"),
    ({"W01": np.zeros(6, dtype=complex)}, r"W01: expected 6 real numbers, got an array of complex128"),
    ({"M01": np.eye(4).ravel()}, r"M01: expected shape \(4, 4\) for every flight or \(N, 4, 4\) for N flights"),
    ({"M01": np.zeros((5, 3, 4))}, r"M01: .* got shape \(5, 3, 4\)"),
    ({"W01": [[0.0] * 6, [0.0] * 5]}, r"W01: expected an array of real numbers, got nested sequences"),
])
def test_simulate_many_refuses_misshapen_arguments(kw, message):
    gen = generated("two_link")
    _, ci = build.load_with_integrators(gen.model, gen.files)
    with pytest.raises(SpacegenError, match=message):
        S.simulate_many(gen.model, sinusoid_motion(gen.model, 1), dt=0.02, integrators=ci, **kw)


def test_batch_poses_are_checked():
    gen = generated("two_link")
    _, ci = build.load_with_integrators(gen.model, gen.files)
    M = np.stack([np.eye(4), np.diag([2.0, 1.0, 1.0, 1.0])])
    with pytest.raises(SpacegenError, match=r"M01\[1\]: the rotation block is not a rotation"):
        ci.rk4_step_batch(M, np.zeros((2, 6)), np.zeros((2, 9)), 0.01)


@pytest.mark.parametrize("name", ["two_link", "random:3:8:pg"])
def test_zero_states_with_null_arrays(name):
    """n = 0 with every array NULL, straight through ctypes: nothing read, nothing written."""
    gen = generated(name)
    cm, _ = build.load_with_integrators(gen.model, gen.files)
    types = {"int": ctypes.c_int, "long": ctypes.c_long, "real": ctypes.c_double}
    for e in registry.entries(batch=True):
        f = getattr(cm.lib, f"{gen.model.name}_{e.name}_batch")
        f.restype = ctypes.c_int if e.returns == "int" else None
        f.argtypes = [ctypes.c_int] + [ctypes.c_void_p if a.is_array else types[a.kind] for a in e.args]
        rc = f(0, *[None if a.is_array else (1 if a.kind in ("int", "long") else 0.01) for a in e.args])
        assert rc in (None, 0), e.name


def _l1_sets(states: int, itemsize: int, rows: int = 64) -> int:
    """How many of the 64 sets of a 4 KB-per-way L1 the first line of ``rows`` component rows
    of ``states`` states falls into (the rows based at a line boundary)."""
    return len({(r * states * itemsize // 64) % 64 for r in range(rows)})


@pytest.mark.parametrize("itemsize", [8, 4])
def test_rows_are_lengthened_only_where_they_would_share_cache_sets(itemsize):
    for n in range(0, 5000, 1 if itemsize == 8 else 3):
        m = binding.row_states(n, itemsize)
        assert n <= m < n + 128 // itemsize
        if m != n:
            assert n >= binding.ROW_PADDING_FROM and _l1_sets(n, itemsize) <= 16 and _l1_sets(m, itemsize) == 64
            assert all((k * itemsize) % 128 != 64 for k in range(n, m)), n    # the nearest count of odd lines
        elif n >= binding.ROW_PADDING_FROM and (n * itemsize) % 64 == 0:
            assert _l1_sets(n, itemsize) > 16, n
    assert binding.row_states(1024, 8) == 1032 and binding.row_states(1000, 8) == 1000


@pytest.mark.parametrize("n", [256, 257])
def test_lengthened_rows_give_the_scalar_results(n):
    """n = 256 goes to the C as 264 states (the last one repeated), 257 as it is; either way
    every state's results are its scalar call's (bit for bit, libm's trig in both), and the
    same with the padding off."""
    gen = generated("gymnast")
    cm, ci = build.load_with_integrators(gen.model, gen.files, fast=False)
    rng = np.random.default_rng(11)
    states = [state_inputs(gen.model, reference.random_state(gen.model, rng), rng) for _ in range(n)]
    seen = []
    for lib, name in ((cm, "trunk_acc"), (cm, "body_poses"), (ci, "rk4_step")):
        entry = registry.get(name)
        per_state = [args_for(entry, s) for s in states]
        pos = [np.stack(col) if np.ndim(col[0]) else col[0] for col in zip(*(a for a, _ in per_state))]
        c_fn = lib._batch[name]
        lib._batch[name] = lambda count, *rest, _f=c_fn: (seen.append(count), _f(count, *rest))[1]
        try:
            got = as_list(lib.call_batch(name, *pos))
            lib.pad_rows = False
            plain = as_list(lib.call_batch(name, *pos))
        finally:
            lib._batch[name], lib.pad_rows = c_fn, True
        for k in range(0, n, 17):
            for g, p_, w in zip(got, plain, as_list(lib.call(name, *per_state[k][0]))):
                assert g.shape[0] == n and rel(g[k], w) == 0.0 and np.array_equal(g, p_), (name, k)
    assert seen == [binding.row_states(n, 8), n] * 3 and seen[0] == (264 if n == 256 else 257)


def _write(gen, folder: Path) -> None:
    for name, text in gen.files.items():
        if name.endswith((".c", ".h")):
            (folder / name).write_text(text)
    for name in ("hook_sincos.h", "hook_sincos.c"):
        shutil.copy(DATA / name, folder / name)


CLANG_PRAGMA = '#pragma clang diagnostic ignored "-Wpass-failed"'
"""The one #pragma line the generated files may have, read by clang only under the macros."""


@pytest.mark.parametrize("cc", ["gcc", pytest.param("clang", marks=pytest.mark.slow)])
@pytest.mark.parametrize("macros", [m if m in ("plain", "libmvec-native") else pytest.param(m, marks=pytest.mark.slow)
                                    for m in MACROS])
@pytest.mark.parametrize("name", ["two_link", pytest.param(str(DATA / "param_axes.toml"), marks=pytest.mark.slow)])
def test_strict_builds_with_and_without_the_macros(cc, macros, name, tmp_path):
    """-std=c99 -Wall -Wextra -Werror -pedantic -Wunknown-pragmas: clean whatever the macros
    (param_axes: sqrt in the batch loops, which clang leaves scalar without -fno-math-errno);
    no bare #pragma (the vector loops' pragma is a _Pragma behind the macros, and gcc's
    -Wunknown-pragmas shows that the clang one is seen by clang only)."""
    assert shutil.which(cc), f"{cc} is not installed (the README's test set-up installs it)"
    gen = generated(name)
    _write(gen, tmp_path)
    for file in gen.files:
        if file.endswith((".c", ".h")):
            pragmas = re.findall(r"^\s*#\s*pragma.*$", gen.files[file], re.MULTILINE)
            assert {p.strip() for p in pragmas} <= {CLANG_PRAGMA}, file
    if macros.startswith("libmvec") and platform.machine() != "x86_64":
        pytest.skip("glibc's libmvec is an x86-64 route")
    flags = [f.format(PREFIX=gen.model.name.upper()) for f in MACROS[macros]]
    for src in (f"{gen.model.name}.c", f"{gen.model.name}_integrators.c"):
        res = subprocess.run([cc, *build.STRICT_FLAGS, "-Wunknown-pragmas", "-O2", *flags, "-c",
                              str(tmp_path / src), "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
        assert res.returncode == 0 and res.stderr == "", res.stderr


@pytest.mark.slow
def test_clang_sanitizer_build_of_the_simd_loops_is_clean(tmp_path):
    """clang does not vectorise omp simd loops under -fsanitize; that must not fail -Werror."""
    assert shutil.which("clang"), "clang is not installed (the README's test set-up installs it)"
    gen = generated("two_link")
    _write(gen, tmp_path)
    for src in ("two_link.c", "two_link_integrators.c"):
        res = build.run_tool(["clang", *build.STRICT_FLAGS, "-O1", "-fsanitize=address,undefined", *MACROS["omp-simd"],
                              "-c", str(tmp_path / src), "-o", str(tmp_path / "x.o")])
        assert res.returncode == 0 and res.stderr == "", res.stderr


def _assembly(cc: str, cflags: list[str], src: Path) -> str:
    """The assembly of ``src`` at -O2 with the strict flags and ``cflags``, which must build
    without a diagnostic."""
    res = build.run_tool([cc, *build.STRICT_FLAGS, "-Wunknown-pragmas", "-O2", *cflags, "-S", str(src), "-o", "-"])
    assert res.returncode == 0 and res.stderr == "", res.stderr
    return res.stdout


def test_libmvec_is_used_when_asked_for(tmp_path):
    """gcc on x86-64 with -DSPACEGEN_LIBMVEC -fopenmp-simd -march=native calls glibc's 4-wide
    vector sin and cos from the scalar functions' trig block and the batch kernels; without
    the macro, only libm's scalar sin and cos."""
    if platform.machine() != "x86_64" or not shutil.which("gcc"):
        pytest.skip("glibc's libmvec is an x86-64 route of gcc")
    gen = generated("two_link")
    _write(gen, tmp_path)

    vector = _assembly("gcc", ["-march=native", "-fopenmp-simd", "-DSPACEGEN_LIBMVEC"], tmp_path / "two_link.c")
    plain = _assembly("gcc", [], tmp_path / "two_link.c")
    if "avx2" not in Path("/proc/cpuinfo").read_text():
        pytest.skip("no AVX2 here")
    assert "_ZGVdN4v_sin" in vector and "_ZGVdN4v_cos" in vector
    assert "_ZGV" not in plain and "sin" in plain


def test_clang_gets_libmvec_through_its_probe(tmp_path, monkeypatch):
    """clang vectorises the trig block only with -fveclib=libmvec -fno-math-errno: the probe
    finds those flags, and with them the 4-wide vector sin and cos are called (with the
    gcc flags alone, only libm's scalar ones)."""
    if platform.machine() != "x86_64" or not shutil.which("clang"):
        pytest.skip("clang's libmvec route is x86-64's")
    if "avx2" not in Path("/proc/cpuinfo").read_text():
        pytest.skip("no AVX2 here")
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "cache"))
    flags = build.fast_flags("clang")
    assert flags.cflags == (*build.NATIVE_EXACT.cflags, *build.LIBMVEC_CLANG.cflags)
    assert flags.ldflags == build.LIBMVEC_CLANG.ldflags
    gen = generated("two_link")
    _write(gen, tmp_path)

    _assembly("clang", flags.cflags, tmp_path / "two_link_integrators.c")
    vector = _assembly("clang", flags.cflags, tmp_path / "two_link.c")
    assert "_ZGVdN4v_sin" in vector and "_ZGVdN4v_cos" in vector
    assert "_ZGV" not in _assembly("clang", ["-march=native", *build.LIBMVEC.cflags], tmp_path / "two_link.c")


def test_the_sincos_hook_is_used(tmp_path):
    """A home-made sincos (tests/data/hook_sincos.h, sin = 0 and cos = 1, counting its values)
    plugged in through SPACEGEN_CONFIG: each gymnast call asks for its 29 joint angles, the
    batch for 29 per state, and the trunk acceleration is that of the gymnast at zero angles
    (the reference's), whatever q is."""
    gen = generated("gymnast")
    model = gen.model
    files = {k: v for k, v in gen.files.items() if k in (f"{model.name}.c", f"{model.name}.h")}
    files.update({n: (DATA / n).read_text() for n in ("hook_sincos.h", "hook_sincos.c")})
    lib = build.compile_shared(files, extra=['-DSPACEGEN_CONFIG="hook_sincos.h"'], fast=False)
    cm = build.CModel(model, ctypes.CDLL(str(lib.path)), lib.path, lib.flags)
    count = ctypes.c_long.in_dll(cm.lib, "hook_sincos_count")
    rng = np.random.default_rng(11)
    sts = [reference.random_state(model, rng) for _ in range(7)]
    zero = [reference.State(s.M01, s.W01, np.zeros(model.nq), s.qd, s.qdd, s.p) for s in sts]
    want = np.array([reference.evaluate(model, z).dW01 for z in zero])
    before = count.value
    one = cm.trunk_acc(sts[0].M01, sts[0].W01, sts[0].q, sts[0].qd, sts[0].qdd)
    assert count.value - before == 29
    assert rel(one, want[0]) < 1e-12
    before = count.value
    many = cm.trunk_acc_batch(*(np.stack([getattr(s, k) for s in sts]) for k in ("M01", "W01", "q", "qd", "qdd")))
    assert count.value - before == 29 * len(sts)
    assert rel(many, want) < 1e-12


def _first_block(n: int, off: int, entry, model) -> int:
    """The length of the first block that the header documents: from n = 256 on, where the
    rows n * 8 bytes apart all start ``off`` doubles into a 64-byte line, the states up to
    the next line, except where the rows share cache sets (8n a multiple of 256) and the
    function writes more components than it reads."""
    block = emit_c.BATCH_BLOCK
    reads = sum(a.length(model) for a in entry.inputs)
    writes = sum(a.length(model) for a in entry.outputs)
    head = (8 - off) % 8
    if n < emit_c.BATCH_ALIGN_FROM or (8 * n) % 64 or ((8 * n) % 256 == 0 and writes > reads) or head == 0:
        return min(block, n)
    return head


@pytest.mark.parametrize("name", ["two_link", "random:3:8:pg"])
def test_batch_blocks_start_on_cache_lines(name):
    """Arrays placed 0 to 7 doubles into a 64-byte line, n below and above the threshold,
    with rows that share cache sets (512) and rows that do not (264): the first block (seen
    through a SPACEGEN_SINCOS hook that records each call's count) is as long as the header
    says, the others BATCH_BLOCK, and every state's results are the scalar call's, bit for bit."""
    gen = generated(name)
    model = gen.model
    files = {k: v for k, v in gen.files.items() if k in (f"{model.name}.c", f"{model.name}.h")}
    files.update({n: (DATA / n).read_text() for n in ("hook_blocks.h", "hook_blocks.c")})
    lib = build.compile_shared(files, extra=['-DSPACEGEN_CONFIG="hook_blocks.h"'], fast=False)
    dll = ctypes.CDLL(str(lib.path))
    calls = (ctypes.c_int * 4096).in_dll(dll, "hook_blocks_calls")
    ncalls = ctypes.c_int.in_dll(dll, "hook_blocks_n")
    rng = np.random.default_rng(5)
    states = [reference.random_state(model, rng, p_spread=0.2) for _ in range(512)]
    keep = []

    def placed(values: np.ndarray, off: int) -> np.ndarray:
        buf = np.zeros(values.size + 16)
        start = (-(buf.ctypes.data // 8)) % 8 + off
        view = buf[start:start + values.size]
        view[:] = values.ravel()
        keep.append(buf)
        return view

    def ptr(a):
        return None if a.size == 0 else a.ctypes.data_as(ctypes.c_void_p)

    def per_state(a, st) -> np.ndarray:
        v = st.p if a.name == "p" else getattr(st, a.name)
        return np.zeros(0) if v is None else np.ravel(v)

    for entry in registry.entries("expression", batch=True):
        scalar = getattr(dll, f"{model.name}_{entry.name}")
        batch = getattr(dll, f"{model.name}_{entry.name}_batch")
        scalar.restype = batch.restype = None
        arrays = [a for a in entry.args if a.is_array]
        sizes = {a.name: a.length(model) for a in arrays}
        ncalls.value = 0
        scalar(*[ptr(per_state(a, states[0]) if a.kind == "in" else np.zeros(sizes[a.name])) for a in arrays])
        if ncalls.value == 0:
            continue                                    # no trig in this function
        trig = calls[0]
        for n in (100, 264, 512):
            for off in range(8):
                ins = {a.name: placed(np.stack([per_state(a, st) for st in states[:n]]).T, off)
                       for a in arrays if a.kind == "in" and sizes[a.name]}
                outs = {a.name: placed(np.zeros(sizes[a.name] * n), off) for a in arrays if a.kind == "out"}
                ncalls.value = 0
                batch(n, *[ptr(ins.get(a.name, outs.get(a.name, np.zeros(0)))) for a in arrays])
                got = [calls[k] // trig for k in range(ncalls.value)]
                first = _first_block(n, off, entry, model)
                assert got[0] == first and sum(got) == n and set(got[1:-1]) <= {emit_c.BATCH_BLOCK}, \
                    (entry.name, n, off, got[:3])
                for s in range(0, n, 37):
                    one = {a.name: np.zeros(sizes[a.name]) for a in arrays if a.kind == "out"}
                    scalar(*[ptr(per_state(a, states[s]) if a.kind == "in" else one[a.name]) for a in arrays])
                    for k, o in one.items():
                        assert np.array_equal(outs[k].reshape(sizes[k], n)[:, s], o), (entry.name, n, off, s)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two_link", "random:3:8:pg", str(DATA / "same_axis.toml")])
@pytest.mark.parametrize("macros", ["plain", "libmvec"])
def test_sanitizers(name, macros, tmp_path):
    """Every batch function on n = 0 (NULL arrays), 1, 3, 7, 33, 264, 512 states against the
    scalar ones, under ASan and UBSan (tests/data/batch_check.c)."""
    if macros == "libmvec" and platform.machine() != "x86_64":
        pytest.skip("glibc's libmvec is an x86-64 route")
    gen = generated(name)
    model = gen.model
    _write(gen, tmp_path)
    exe = tmp_path / "batch_check"
    res = subprocess.run(["gcc", *build.STRICT_FLAGS, "-O1", "-fsanitize=address,undefined",
                          "-fno-sanitize-recover=all", *MACROS[macros], f"-DMODEL={model.name}",
                          f"-DMODEL_UP={model.name.upper()}", f'-DHEADER="{model.name}_integrators.h"',
                          "-I", str(tmp_path), str(DATA / "batch_check.c"), str(tmp_path / f"{model.name}.c"),
                          str(tmp_path / f"{model.name}_integrators.c"), "-o", str(exe),
                          *(["-lmvec"] if macros != "plain" else []), "-lm"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    run = subprocess.run([str(exe), "0"], capture_output=True, text=True,
                         env={"ASAN_OPTIONS": "detect_leaks=1", "UBSAN_OPTIONS": "halt_on_error=1"})
    assert run.returncode == 0, run.stdout + run.stderr
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    assert run.stdout.strip() == "0 failures"


def sinusoid_motion(model, seed, duration=0.4, dt=0.01):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + dt / 2, dt)
    amp, w = rng.uniform(0.1, 0.5, model.nq), rng.uniform(2.0, 6.0, model.nq)
    return S.motion_from_arrays(model, t, amp * np.sin(np.outer(t, w)))


@pytest.mark.parametrize("fast", [False, True])
def test_simulate_many_equals_one_flight_at_a_time(fast):
    """Different take-off twists, poses, parameters and motions: each flight of simulate_many
    is the flight simulate gives alone, bit for bit with libm's trig and with the vector trig."""
    gen = generated("random:3:8:pg")
    model = gen.model
    _, ci = build.load_with_integrators(model, gen.files, fast=fast)
    rng = np.random.default_rng(5)
    n = 5
    sts = [reference.random_state(model, rng, p_spread=0.2) for _ in range(n)]
    motions = [sinusoid_motion(model, k) for k in range(n)]
    M = np.stack([s.M01 for s in sts])
    W = np.stack([0.2 * s.W01 for s in sts])
    p = np.stack([s.p for s in sts])
    for method in registry.METHODS:
        many = S.simulate_many(model, motions, dt=0.02, method=method, M01=M, W01=W, p=p, integrators=ci)
        assert len(many) == n
        for k in range(n):
            one = S.simulate(model, motions[k], dt=0.02, method=method, M01=M[k], W01=W[k], p=p[k],
                             integrators=ci)
            assert one.rows.shape == many[k].rows.shape
            assert np.array_equal(many[k].rows, one.rows), (fast, method, k)


def test_simulate_many_shares_what_is_given_once():
    gen = generated("two_link")
    _, ci = build.load_with_integrators(gen.model, gen.files)
    motion = sinusoid_motion(gen.model, 1)
    W = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 1.0], [0.5, 2.0, 0.0, 0.1, 0.0, 3.0]])
    many = S.simulate_many(gen.model, motion, dt=0.02, W01=W, integrators=ci)
    for k in range(2):
        assert np.array_equal(many[k].rows, S.simulate(gen.model, motion, dt=0.02, W01=W[k], integrators=ci).rows)
    with pytest.raises(SpacegenError, match="different numbers of flights: motions 3, W01 2"):
        S.simulate_many(gen.model, [motion] * 3, dt=0.02, W01=W, integrators=ci)
    with pytest.raises(SpacegenError, match=r"M01\[1\]: the bottom row"):
        S.simulate_many(gen.model, motion, dt=0.02, M01=np.stack([np.eye(4), np.ones((4, 4))]), integrators=ci)


def fake_compiler(folder: Path, refuse: str) -> Path:
    """gcc, except that it fails on any command line containing ``refuse``; logs each call."""
    script = folder / f"cc-no{refuse.strip('-')}"
    script.write_text(f'#!/bin/sh\necho "$@" >> "{folder}/calls.log"\n'
                      f'case " $* " in *" {refuse} "*) echo "unsupported {refuse}" >&2; exit 1;; esac\n'
                      'exec gcc "$@"\n')
    script.chmod(0o755)
    return script


EXACT = build.NATIVE_EXACT.cflags


@pytest.mark.parametrize("refuse, want", [("-march=native", ("-fopenmp-simd", "-DSPACEGEN_LIBMVEC")),
                                          ("-lmvec", EXACT), ("-fopenmp-simd", EXACT),
                                          ("-fno-tree-slp-vectorize", ("-march=native", "-fopenmp-simd",
                                                                       "-DSPACEGEN_LIBMVEC"))])
def test_fast_flags_probe_falls_back_and_is_remembered(tmp_path, monkeypatch, refuse, want):
    """A compiler that refuses -march=native, or a host without libmvec: the probe keeps what
    builds and runs; the answer is kept on disk, so the next call asks the compiler nothing."""
    if platform.machine() != "x86_64":
        pytest.skip("the libmvec route is x86-64's")
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "cache"))
    cc = fake_compiler(tmp_path, refuse)
    flags = build.fast_flags(str(cc))
    assert flags.cflags == want
    assert ("-lmvec" in flags.ldflags) == ("-DSPACEGEN_LIBMVEC" in want)
    calls = (tmp_path / "calls.log").read_text().count("\n")
    assert build.fast_flags(str(cc)) == flags
    assert (tmp_path / "calls.log").read_text().count("\n") == calls


def test_fast_flags_probe_reads_a_compiler_s_non_ascii_errors_in_any_locale(tmp_path, monkeypatch):
    """gcc quotes the option it refuses with U+2018/U+2019; in a C (ASCII) locale, which a
    library loaded earlier may have set, the probe still reads that and falls back."""
    import locale
    if platform.machine() != "x86_64":
        pytest.skip("the libmvec route is x86-64's")
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "cache"))
    script = tmp_path / "cc-quotes"
    script.write_text('#!/bin/sh\ncase " $* " in *" -fveclib=libmvec "*) '
                      "printf 'cc: error: unrecognized option \\342\\200\\230-fveclib\\342\\200\\231\\n' >&2; "
                      "exit 1;; esac\n"
                      'exec gcc "$@"\n')
    script.chmod(0o755)
    saved = locale.setlocale(locale.LC_CTYPE)
    try:
        locale.setlocale(locale.LC_CTYPE, "C")
        if not sys.flags.utf8_mode and locale.getpreferredencoding(False).lower() not in ("ascii", "ansi_x3.4-1968"):
            pytest.skip("the C locale here is not ASCII")
        flags = build.fast_flags(str(script))
    finally:
        locale.setlocale(locale.LC_CTYPE, saved)
    assert flags.cflags == (*build.NATIVE_EXACT.cflags, *build.LIBMVEC.cflags)


def test_libraries_record_their_flags_and_are_cached_apart():
    gen = generated("two_link")
    fast = build.load(gen.model, gen.files)
    plain = build.load(gen.model, gen.files, fast=False)
    host = build.fast_flags()
    assert set(host.cflags + host.ldflags) <= set(fast.flags)
    assert "-march=native" not in plain.flags and "-DSPACEGEN_LIBMVEC" not in plain.flags
    if host.cflags:
        assert fast.path != plain.path
    st = reference.random_state(gen.model, np.random.default_rng(1))
    a = fast.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd)
    b = plain.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd)
    assert rel(a, b) < 1e-12


def test_the_batch_kernels_follow_the_registry(monkeypatch):
    """Marking another expression entry ``batch`` is all it takes: its kernel, declaration
    and binding appear, and it equals the scalar function."""
    gen = generated("two_link")
    entries = tuple(dataclasses.replace(e, batch=True) if e.name == "composite" else e for e in registry.ENTRIES)
    monkeypatch.setattr(registry, "ENTRIES", entries)
    monkeypatch.setattr(registry, "BY_NAME", {e.name: e for e in entries})
    files = emit_c.render(gen.model, gen.functions)
    assert "void two_link_composite_batch(int n, const double *restrict q, const double *restrict p," \
           " double *restrict Jstar);" in files["two_link.h"]
    assert "two_link_composite_batch" not in gen.files["two_link.h"]
    cm = build.load(gen.model, files, fast=False)
    q = np.linspace(-2.0, 2.0, 9).reshape(9, 1)
    got = cm.composite_batch(q)
    assert np.array_equal(got, np.stack([cm.composite(x) for x in q]))


def test_the_fast_build_keeps_the_batch_equal_where_slp_would_fuse_multiply_adds():
    """gcc 12 -march=native, SLP-vectorising this model's scalar trunk_system, forms vfmaddsub
    despite -std=c99 (16 of these 64 states then differed from the batch in the last bit): the
    fast flags turn the SLP vectoriser off (compile.NATIVE_EXACT)."""
    gen = generated(str(DATA / "slp_fma.toml"))
    model = gen.model
    cm = build.load(model, gen.files, fast=True)
    rng = np.random.default_rng(3)
    n = 64
    args = [np.tile(np.eye(4), (n, 1, 1)), *(rng.normal(size=(n, k)) for k in (6, model.nq, model.nq, model.nq))]
    p = model.default_parameters() * (1 + 0.1 * rng.normal(size=(n, model.n_params)))
    A, b = cm.call_batch("trunk_system", *args, p=p)
    for s in range(n):
        A1, b1 = cm.call("trunk_system", *(a[s] for a in args), p=p[s])
        assert np.array_equal(A1, A[s]) and np.array_equal(b1, b[s]), (cm.flags, s)
