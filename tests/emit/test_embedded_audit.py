"""Audit of the generated C as an embedded user builds it (docs/verification.md, "Stack usage"):
the objects hold no writable data and call nothing but libm (the float build only float math),
x86-64 and Cortex-M4; the sources and headers under a user's stricter warnings; NaN inputs come
out as NaN in every output that depends on them, in every registry function and batch form
(n = 2, the other state untouched), under ASan and UBSan; the batch block size
``<NAME>_BATCH_BLOCK`` = 1, which cuts the scalar integrators' stack, builds and passes the
self-test, and its stack, from gcc's call graph, is below the default's.

The expected behaviour comes from the header and the docs (NaN in, NaN out; no global state;
only libm); which outputs depend on an input is measured by calling with two values of it.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from generator import registry
from tests import cbuild
from tests.conftest import DATA, generated

PARAM_AXES = str(DATA / "param_axes.toml")
CORTEX_M4 = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")
USER_WARNINGS = ("-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes", "-Wcast-qual", "-Wundef",
                 "-Wconversion", "-Wdouble-promotion")
LIBM = {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "exp", "expm1", "log",
        "log1p", "pow", "sqrt", "cbrt", "hypot", "fabs", "floor", "ceil", "fmod", "fmin", "fmax", "copysign",
        "sincos"}
WRITABLE = set("DdBbCGgSsVv")    # nm: initialised, zeroed, common, small and weak data


def _sources(tmp_path: Path, name: str, real: str = "double") -> tuple[object, str]:
    gen = generated(name, real)
    cbuild.write_sources(gen.files, tmp_path)
    return gen, gen.model.name


def _nm(tool: str, obj: Path) -> list[tuple[str, str]]:
    res = subprocess.run([tool, "-P", str(obj)], capture_output=True, text=True, check=True)
    return [(f[1], f[0]) for f in (ln.split() for ln in res.stdout.splitlines()) if len(f) >= 2]


TOOLCHAINS = {"x86-64": ("gcc", "nm", ()), "cortex-m4": ("arm-none-eabi-gcc", "arm-none-eabi-nm", CORTEX_M4)}


def _toolchain(which: str):
    cc, nm, flags = TOOLCHAINS[which]
    if which == "x86-64":
        cbuild.require(cc)
    elif not (shutil.which(cc) and shutil.which(nm)):
        pytest.skip(f"{cc} is not installed (apt-get install gcc-arm-none-eabi)")
    return cc, nm, flags


@pytest.mark.parametrize("which", ["x86-64", "cortex-m4"])
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("name", ["two_link", pytest.param(PARAM_AXES, marks=pytest.mark.slow)])
def test_objects_hold_no_writable_data_and_call_only_libm(name, real, which, tmp_path):
    """The header: "No allocation, no global state" (so reentrant and thread-safe): the
    objects at -O2 define no writable data, only read-only tables; every undefined symbol is
    libm's (float: only its float functions), the model's own, or, on the Cortex-M4, the
    memcpy/memset gcc may emit for a loop and libgcc's soft double (none in float)."""
    cc, nm, flags = _toolchain(which)
    _, n = _sources(tmp_path, name, real)
    libm = {f + "f" for f in LIBM} if real == "float" else LIBM
    for src in (f"{n}.c", f"{n}_integrators.c"):
        obj = cbuild.compile_clean(cc, [tmp_path / src], *flags, "-O2", out=tmp_path / f"{src}.{which}.o")
        syms = _nm(nm, obj)
        writable = [(t, s) for t, s in syms if t in WRITABLE]
        assert writable == [], (src, writable)
        undefined = {s for t, s in syms if t == "U"}
        other = {s for s in undefined if s not in libm and not s.startswith(f"{n}_")}
        if which == "cortex-m4":
            other -= {"memcpy", "memset"}
            if real == "double":
                other = {s for s in other if not s.startswith("__aeabi_")}
        assert other == set(), (src, sorted(other))
        assert undefined & {"sin", "cos", "sinf", "cosf", "sincos", "sincosf"}, (src, sorted(undefined))


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("cc", cbuild.COMPILERS)
def test_sources_and_headers_build_under_a_users_stricter_warnings(cc, real, tmp_path):
    """Every generated C file, and a user's file that includes both headers, compile with no
    output under -Wconversion -Wcast-qual -Wundef and the rest of USER_WARNINGS."""
    cbuild.require(cc)
    _, n = _sources(tmp_path, PARAM_AXES, real)
    (tmp_path / "use.c").write_text(f'#include "{n}_integrators.h"\n#include "{n}.h"\n'
                                    f"int use(void);\nint use(void) {{ return {n.upper()}_NX; }}\n")
    for src in (f"{n}.c", f"{n}_integrators.c", f"{n}_selftest.c", "use.c"):
        cbuild.compile_clean(cc, [tmp_path / src], *USER_WARNINGS, "-O2", out=tmp_path / f"{src}.o")


# ---------------------------------------------------------------------------------------------
# NaN in, NaN out: a driver that calls any registry function (or batch form) from stdin

NSTEPS = 2
SENTINEL = 7.25


DRIVER_IO = r"""
static real pool[1 << 20];
static size_t used;
static double rd(void) { double v; if (scanf("%lf", &v) != 1) exit(3); return v; }
static real *rdv(long *count) {
    long k, c = (long)rd();
    real *x = pool + used;
    *count = c;
    if (c == 0) return NULL;
    used += (size_t)c;
    for (k = 0; k < c; k++) x[k] = (real)rd();
    return x;
}
static void put(const real *x, long c) {
    long k;
    for (k = 0; k < c; k++) printf(" %a", (double)x[k]);
    printf("\n");
}
int main(void) {
    double e;
    while (scanf("%lf", &e) == 1) {
        int bn = (int)rd(), rc = 0;
        used = 0;
        switch ((int)e) {"""


def _driver(n: str, real: str) -> str:
    """C that reads calls from stdin: ``entry batch_n`` then, per argument in C order, an
    array as ``count values...`` (count 0: NULL), or one number; prints ``rc`` and every
    written array (out and inout) as %a."""
    lines = [f'#include <stdio.h>\n#include <stdlib.h>\n#include "{n}.h"\n#include "{n}_integrators.h"',
             f"typedef {real} real;", DRIVER_IO]
    for k, e in enumerate(registry.ENTRIES):
        for batch in (False, True):
            if batch and not e.batch:
                continue
            body, call, outs = [], ["bn"] if batch else [], []
            for i, a in enumerate(e.args):
                if a.is_array:
                    body.append(f"long c{i}; real *a{i} = rdv(&c{i});")
                    call.append(f"a{i}")
                    if a.kind in ("out", "inout"):
                        outs.append(f"put(a{i}, c{i});")
                else:
                    body.append(f"{'real' if a.kind == 'real' else a.kind} a{i} = "
                                f"({'real' if a.kind == 'real' else a.kind})rd();")
                    call.append(f"a{i}")
            fname = f"{n}_{e.name}{'_batch' if batch else ''}"
            ret = "rc = " if e.returns == "int" else ""
            lines.append(f"        case {2 * k + batch}: {{ {' '.join(body)}\n"
                         f"            {ret}{fname}({', '.join(call)});\n"
                         f"            printf(\"%d\\n\", rc); {' '.join(outs)} break; }}")
    lines.append("        default: return 2;\n        }\n        fflush(stdout);\n    }\n    return 0;\n}\n")
    return "\n".join(lines)


def _inputs(model, e, rng) -> dict:
    """Random inputs of every argument of ``e`` (scalars: their usual values)."""
    from scipy.spatial.transform import Rotation
    nb, out = len(model.bodies), {}
    for a in e.args:
        size = a.length(model, nsteps=NSTEPS)
        if a.kind == "int":
            out[a.name] = {"a": 0, "b": nb - 1, "method": registry.METHOD_CODE["rk4"]}[a.name]
        elif a.kind == "long":
            out[a.name] = NSTEPS
        elif a.kind == "real":
            out[a.name] = {"dt": 0.01, "omega_min": 0.1, "v_min": 0.01, "cond_max": 1e6}[a.name]
        elif a.kind == "out":
            out[a.name] = np.full(size, SENTINEL)
        else:
            v = rng.normal(size=size)
            if a.name in ("M01", "x"):
                M = np.eye(4)
                M[:3, :3], M[:3, 3] = Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)
                v[:12] = M[:3].ravel()
                if a.name == "M01":
                    v[12:] = (0, 0, 0, 1)
            if a.name == "p":
                v = model.default_parameters() * (1 + 0.1 * rng.uniform(-1, 1, size))
            out[a.name] = v
    return out


class _Calls:
    """Batches the driver's calls: one run of the program for many of them."""

    def __init__(self, exe: Path, model):
        self.exe, self.model, self.queue = exe, model, []

    def add(self, e, ins: dict, n: int = 0) -> int:
        k = registry.ENTRIES.index(e)
        words = [str(2 * k + (n > 0)), str(n)]
        for a in e.args:
            v = ins[a.name]
            if a.is_array:
                v = np.ravel(v)
                words += [str(len(v)), *(repr(float(x)) for x in v)]
            else:
                words.append(repr(float(v)))
        self.queue.append((e, " ".join(words)))
        return len(self.queue) - 1

    def run(self) -> list[tuple[int, dict]]:
        stdin = "\n".join(w for _, w in self.queue) + "\n"
        res = subprocess.run([str(self.exe)], input=stdin, capture_output=True, text=True, timeout=120,
                             check=False, env=dict(os.environ, **cbuild.SANITIZER_ENV))
        assert res.returncode == 0 and res.stderr == "", (res.returncode, res.stderr[-3000:])
        lines, got = res.stdout.splitlines(), []
        pos = 0
        for e, _ in self.queue:
            rc = int(lines[pos])
            pos += 1
            outs = {}
            for a in e.args:
                if a.kind in ("out", "inout"):
                    outs[a.name] = np.array([float.fromhex(x) for x in lines[pos].split()])
                    pos += 1
            got.append((rc, outs))
        assert pos == len(lines)
        return got


def _soa(states: list[np.ndarray]) -> np.ndarray:
    """Component-major: component i of state s at [i*n + s]."""
    return np.stack([np.ravel(s) for s in states], axis=1).ravel()


def _probe(name: str, real: str, tmp_path: Path, cc: str = "clang") -> None:
    gen, n = _sources(tmp_path, name, real)
    model = gen.model
    (tmp_path / "driver.c").write_text(_driver(n, real))
    exe = cbuild.compile_clean(cc, [tmp_path / f for f in (f"{n}.c", f"{n}_integrators.c", "driver.c")],
                               *cbuild.ASAN_UBSAN, "-O1", out=tmp_path / "driver", link=True)
    rng = np.random.default_rng(11)
    calls, plan = _Calls(exe, model), []
    for e in registry.ENTRIES:
        base, other = _inputs(model, e, rng), _inputs(model, e, rng)
        probed = [a for a in e.args if (a.kind in ("in", "inout") and a.length(model, nsteps=NSTEPS) > 0)
                  or a.name == "dt"]
        for a in probed:
            nan = dict(base, **{a.name: np.full_like(base[a.name], np.nan) if a.is_array else math.nan})
            changed = dict(base, **{a.name: other[a.name]})
            ids = [calls.add(e, base), calls.add(e, changed), calls.add(e, nan)]
            if e.batch:      # two states, NaN in the first one's a only
                pair = {x.name: (_soa([nan[x.name], other[x.name]]) if x.is_array else nan[x.name])
                        for x in e.args}
                if not a.is_array:
                    pair = {x.name: (_soa([base[x.name], other[x.name]]) if x.is_array else base[x.name])
                            for x in e.args}
                    pair[a.name] = math.nan
                ids += [calls.add(e, pair, 2), calls.add(e, other)]
            plan.append((e, a, ids, base))
    got = calls.run()
    for e, a, ids, ins in plan:
        (rc0, base), (_, changed), (rc, nan) = (got[i] for i in ids[:3])
        where = (n, real, e.name, a.name)
        if rc == -1:       # refused: nothing written (simulate: a dt that is not positive and finite)
            assert e.name == "simulate" and a.name == "dt", where
            for o, v in nan.items():     # an inout array keeps its input (as the C's real)
                kept = np.asarray(ins[o], np.float32 if real == "float" else float).astype(float)
                assert np.array_equal(v, np.full_like(v, SENTINEL) if o == "out" else kept), (where, o)
            continue
        any_depends = False
        for o, v in base.items():
            depends = ~((v == changed[o]) | (np.isnan(v) & np.isnan(changed[o])))
            any_depends |= bool(depends.any())
            assert np.isnan(nan[o][depends]).all(), (where, o, np.flatnonzero(depends & ~np.isnan(nan[o])))
        assert rc == (0 if e.family == "pair" and any_depends else rc0), (where, rc, rc0)
        if e.batch and a.is_array:
            (_, pair), (_, second) = got[ids[3]], got[ids[4]]
            for o, v in pair.items():
                v = v.reshape(-1, 2)
                assert np.array_equal(v[:, 1], second[o], equal_nan=True), (where, o, "state 1 changed")
                depends = ~((base[o] == changed[o]) | (np.isnan(base[o]) & np.isnan(changed[o])))
                assert np.isnan(v[:, 0][depends]).all(), (where, o, "batch")
        elif e.batch:      # dt NaN for both states
            (rcb, pair) = got[ids[3]]
            assert rcb == rc, where


SLOW = pytest.mark.slow


@pytest.mark.parametrize("name, real", [("two_link", "double"), ("two_link", "float"), (PARAM_AXES, "double"),
                                        pytest.param(PARAM_AXES, "float", marks=SLOW),
                                        pytest.param("gymnast", "double", marks=SLOW),
                                        pytest.param("gymnast", "float", marks=SLOW)])
def test_nan_inputs_come_out_as_nan_without_hanging(name, real, tmp_path):
    """The integrators' header: "NaN in, NaN out".  For every function and batch form, and
    each input array (and dt) set to NaN: the call returns (within the timeout, no sanitizer
    report), every output element that changes with that input is NaN, the pair functions
    say 0 (undefined), simulate refuses a NaN dt writing nothing; a batch of two with NaN in
    one state leaves the other state's results as its own scalar call's."""
    cbuild.require("clang")
    _probe(name, real, tmp_path)


# ---------------------------------------------------------------------------------------------
# Stack: the block size of the batch forms, which the scalar integrators call with n = 1

def _worst_stack(ci_files: list[Path]) -> dict[str, int]:
    """Each function's worst-case stack, its frame plus its deepest callee's, from gcc's
    -fcallgraph-info=su (external functions, libm's, counted as 0)."""
    size, edges = {}, defaultdict(set)
    for p in ci_files:
        text = p.read_text()
        for m in re.finditer(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
            b = re.search(r"(\d+) bytes \(([\w,]+)\)", m.group(2))
            if b:
                assert "dynamic" not in b.group(2) or "bounded" in b.group(2), m.group(0)
                size[m.group(1).split(":")[-1]] = int(b.group(1))
        for m in re.finditer(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            edges[m.group(1).split(":")[-1]].add(m.group(2).split(":")[-1])

    def worst(f, seen=()):
        assert f not in seen, ("recursion", seen)
        return size.get(f, 0) + max((worst(g, seen + (f,)) for g in edges[f] if g in size), default=0)
    return {f: worst(f) for f in size}


def _stack(tmp_path: Path, n: str, *flags: str) -> dict[str, int]:
    out = tmp_path / ("ci" + "".join(flags).replace("-", "_").replace("=", "_"))
    out.mkdir()
    for src in (f"{n}.c", f"{n}_integrators.c"):
        cbuild.compile_clean("gcc", [tmp_path / src], "-O2", "-fcallgraph-info=su", *flags, "-I", str(tmp_path),
                             out=out / f"{src}.o", cwd=out)
    return _worst_stack(sorted(out.glob("*.ci")))


@pytest.mark.parametrize("real", ["double", pytest.param("float", marks=pytest.mark.slow)])
def test_batch_block_of_one_builds_passes_and_cuts_the_integrators_stack(real, tmp_path):
    """``-D<NAME>_BATCH_BLOCK=1`` (the header: "A build may set it"): the self-test passes,
    no function needs more stack than with the default block, and the scalar integrators,
    which run their batch form with n = 1, need less than half of it (two_link, gcc
    -O2, worst case over gcc's call graph)."""
    gen, n = _sources(tmp_path, "two_link", real)
    block = f"-D{n.upper()}_BATCH_BLOCK=1"
    res = cbuild.run_selftest(gen.files, n, tmp_path, extra=(block,))
    assert res.returncode == 0 and "all 24 functions within tolerance" in res.stdout, res.stdout
    default, one = _stack(tmp_path, n), _stack(tmp_path, n, block)
    assert set(default) == set(one)
    public = {f for f in default if f.startswith(f"{n}_")}
    assert {f"{n}_{e.name}" for e in registry.ENTRIES} <= public
    for f in public:
        assert one[f] <= default[f], (f, one[f], default[f])
    for e in registry.entries("integrator"):
        f = f"{n}_{e.name}"
        assert 2 * one[f] < default[f], (f, one[f], default[f])
