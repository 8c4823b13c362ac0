"""Audit of the generated C API against its own header's documentation: every registry
function declared with the registry's arguments and sizes, the index macros and name lists,
the headers used from C++ (g++ and clang++, C++11 and C++17, every function called), the
body-pair functions' status codes on the numeric reference's states, and the batch kernels
on n <= 0 with NULL arrays."""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from generator import reference, registry
from tests import cbuild
from tests.conftest import DATA, generated

MODELS = ("two_link", str(DATA / "param_axes.toml"), str(DATA / "no_joints.toml"))


def _files(tmp_path, name):
    gen = generated(name)
    cbuild.write_sources(gen.files, tmp_path)
    return gen, gen.model.name


def _declaration(header: str, fname: str) -> list[str] | None:
    """The parameters of ``fname``'s prototype in ``header``, whitespace normalised."""
    m = re.search(r"\n(?:void|int) " + re.escape(fname) + r"\((.*?)\);", header, re.S)
    if m is None:
        return None
    return [" ".join(p.split()) for p in m.group(1).split(",")]


def _want_param(a: registry.Arg) -> str:
    if a.kind == "in":
        return f"const double *restrict {a.name}"
    if a.kind in ("out", "inout"):
        return f"double *restrict {a.name}"
    return f"{'double' if a.kind == 'real' else a.kind} {a.name}"


def _macros(header: str) -> dict[str, str]:
    text = header.replace("\\\n", " ")
    return {m.group(1): " ".join(m.group(2).split()) for m in re.finditer(r"^#define (\w+) (.*)$", text, re.M)}


@pytest.mark.parametrize("name", MODELS)
def test_header_declares_every_registry_function_with_its_sizes(name):
    gen = generated(name)
    model, n = gen.model, gen.model.name
    header = gen.files[f"{n}.h"] + gen.files[f"{n}_integrators.h"]
    P = n.upper()
    macros = _macros(header)
    for e in registry.ENTRIES:
        got = _declaration(header, f"{n}_{e.name}")
        assert got is not None, e.name
        want = [_want_param(a) for a in e.args]
        if e.name == "simulate":   # the scalar flight loop is declared without restrict
            want = [w.replace("*restrict ", "*") for w in want]
        assert got == want, (e.name, got, want)
        if e.batch:
            assert _declaration(header, f"{n}_{e.name}_batch") == ["int n", *[_want_param(a) for a in e.args]]
        else:
            assert _declaration(header, f"{n}_{e.name}_batch") is None
    for e, a in registry.sized_outputs():
        assert macros[f"{P}_{registry.size_macro(e, a)}_SIZE"] == str(a.length(model)), (e.name, a.name)
    # the scalar expression functions' comments give each array's size
    for e in registry.entries("expression"):
        block = re.search(r"/\*\n((?: \*[^\n]*\n)+) \*/\nvoid " + re.escape(f"{n}_{e.name}") + r"\(",
                          gen.files[f"{n}.h"]).group(1)
        for a in e.args:
            assert f" {a.name}[{a.length(model)}]" in block, (e.name, a.name)
    assert macros[f"{P}_NQ"] == str(model.nq)
    assert macros[f"{P}_NP"] == str(model.n_params)
    assert macros[f"{P}_NBODIES"] == str(len(model.bodies))
    assert macros[f"{P}_NX"] == f"(18 + 2 * {P}_NQ)"
    for k, c in enumerate(model.coordinates):
        assert macros[f"{P}_Q_{c.upper()}"] == str(k)
    for k, b in enumerate(model.bodies):
        assert macros[f"{P}_BODY_{b.name.upper()}"] == str(k)
    for k, (pn, _) in enumerate(model.parameters):
        assert macros[f"{P}_P_{pn.upper()}"] == str(k)

    def listed(macro):
        return re.findall(r'"([^"]*)"', macros[macro])
    assert listed(f"{P}_BODY_NAMES") == [b.name for b in model.bodies]
    if model.nq:
        assert listed(f"{P}_COORDINATE_NAMES") == list(model.coordinates)
    if model.n_params:
        assert listed(f"{P}_PARAMETER_NAMES") == [pn for pn, _ in model.parameters]
        values = [float(v.rstrip("f")) for v in macros[f"{P}_PARAMETER_DEFAULTS"].strip("{} ").split(",")]
        assert values == [v for _, v in model.parameters]


CPP = r"""
#include "@n@_integrators.h"
#include "@n@.h"
#ifdef restrict
#error the headers left restrict defined
#endif
#include <cstdio>
#include <vector>
int main()
{
    typedef std::vector<double> V;
    double M01[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    double W01[6] = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6};
    V q(@N@_NQ + 1, 0.1), qd(@N@_NQ + 1, 0.2), qdd(@N@_NQ + 1, 0.3), p(@N@_NP + 1, 0.5);
    double dW01[@N@_TRUNK_ACC_DW01_SIZE], A[@N@_TRUNK_SYSTEM_A_SIZE], b[@N@_TRUNK_SYSTEM_B_SIZE];
    double J[@N@_COMPOSITE_JSTAR_SIZE], G[@N@_MOMENTUM_GAMMA_SIZE], c[@N@_COM_COM_SIZE], vc[@N@_COM_VCOM_SIZE];
    double M0i[@N@_BODY_POSES_M0I_SIZE], M1i[@N@_BODY_KINEMATICS_M1I_SIZE], W1i[@N@_BODY_KINEMATICS_W1I_SIZE];
    double H1i[@N@_BODY_KINEMATICS_H1I_SIZE], isa[@N@_ISA_OUT_SIZE], ac[@N@_ACC_CENTRE_OUT_SIZE];
    double Mn[@N@_TAYLOR2_STEP_M01_NEXT_SIZE], Wn[@N@_RK4_STEP_W01_NEXT_SIZE];
    V limb(2 * 9 * @N@_NQ + 1, 0.1), x(@N@_NX, 0.0), xd(@N@_ODE_XDOT_SIZE), xn(@N@_ODE_RK4_X_NEXT_SIZE);
    V u(@N@_NU + 1, 0.1), out(3 * @N@_SIM_COLUMNS);
    const char *names[] = @N@_BODY_NAMES;
    int r = 0;
    x[0] = x[5] = x[10] = 1.0;
    @n@_trunk_acc(M01, W01, &q[0], &qd[0], &qdd[0], &p[0], dW01);
    @n@_trunk_system(M01, W01, &q[0], &qd[0], &qdd[0], &p[0], A, b);
    @n@_composite(&q[0], &p[0], J);
    @n@_momentum(M01, W01, &q[0], &qd[0], &p[0], G);
    @n@_com(M01, W01, &q[0], &qd[0], &p[0], c, vc);
    @n@_body_poses(M01, &q[0], &p[0], M0i);
    @n@_body_kinematics(&q[0], &qd[0], &qdd[0], &p[0], M1i, W1i, H1i);
    r += @n@_isa(0, @N@_NBODIES - 1, &q[0], &qd[0], &p[0], 0.1, 0.01, isa);
    r += @n@_acc_centre(0, @N@_NBODIES - 1, &q[0], &qd[0], &qdd[0], &p[0], 100.0, ac);
    @n@_trunk_acc_batch(1, M01, W01, &q[0], &qd[0], &qdd[0], &p[0], dW01);
    @n@_trunk_system_batch(1, M01, W01, &q[0], &qd[0], &qdd[0], &p[0], A, b);
    @n@_momentum_batch(1, M01, W01, &q[0], &qd[0], &p[0], G);
    @n@_com_batch(1, M01, W01, &q[0], &qd[0], &p[0], c, vc);
    @n@_body_poses_batch(1, M01, &q[0], &p[0], M0i);
    @n@_taylor2_step(M01, W01, &limb[0], &p[0], 0.01, Mn, Wn);
    @n@_rk4_step(M01, W01, &limb[0], &p[0], 0.01, Mn, Wn);
    @n@_ode(&x[0], &u[0], &p[0], &xd[0]);
    @n@_ode_rk4(&x[0], &u[0], &p[0], 0.01, &xn[0]);
    @n@_taylor2_step_batch(1, M01, W01, &limb[0], &p[0], 0.01, Mn, Wn);
    @n@_rk4_step_batch(1, M01, W01, &limb[0], &p[0], 0.01, Mn, Wn);
    @n@_ode_batch(1, &x[0], &u[0], &p[0], &xd[0]);
    @n@_ode_rk4_batch(1, &x[0], &u[0], &p[0], 0.01, &xn[0]);
    r += @n@_simulate(@N@_METHOD_RK4, 2, 0.01, &limb[0], &p[0], M01, W01, &out[0]);
    r += @n@_simulate_batch(1, @N@_METHOD_TAYLOR2, 2, 0.01, &limb[0], &p[0], M01, W01, &out[0]);
    std::printf("%d %s %d\n", r, names[0], (int)sizeof(@N@_REAL));
    return 0;
}
"""


@pytest.mark.parametrize("name", ["two_link", str(DATA / "param_axes.toml")])
def test_headers_build_and_link_from_cpp(name, tmp_path):
    """Both headers in one C++ file that calls every function: g++ and clang++, C++11 and
    C++17, -Wall -Wextra -Werror -pedantic, no output; linked with the C of gcc or clang."""
    gen, n = _files(tmp_path, name)
    (tmp_path / "use.cpp").write_text(CPP.replace("@n@", n).replace("@N@", n.upper()))
    for cc, cxx in (("gcc", "g++"), ("clang", "clang++")):
        if not (shutil.which(cc) and shutil.which(cxx)):
            pytest.fail(f"{cc}/{cxx} not installed")
        objs = [cbuild.compile_clean(cc, [tmp_path / f], "-O1", out=tmp_path / f"{f}.{cc}.o")
                for f in (f"{n}.c", f"{n}_integrators.c")]
        for std in ("c++11", "c++17"):
            exe = tmp_path / f"use_{cxx}_{std}"
            cmd = [cxx, f"-std={std}", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(tmp_path),
                   str(tmp_path / "use.cpp"), *map(str, objs), "-o", str(exe), "-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True)
            assert res.returncode == 0 and res.stderr == "", (" ".join(cmd), res.stderr)
            assert subprocess.run([str(exe)], capture_output=True, text=True).returncode == 0


@pytest.fixture(scope="module", params=MODELS)
def lib(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("capi")
    gen, n = _files(tmp, request.param)
    so = tmp / f"lib{n}.so"
    cbuild.compile_clean("gcc", [tmp / f"{n}.c", tmp / f"{n}_integrators.c"], "-O1", "-fPIC", "-shared",
                         out=so, link=True)
    return gen.model, n, ctypes.CDLL(str(so))


def _ptr(a):
    return None if a is None else a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def test_acc_centre_of_a_singular_G_is_not_found_even_with_cond_max_infinite(lib):
    """The header: cond is INFINITY when G is singular, and the status is 1 only "when the
    centre exists" (P* = -G^-1 a).  A body against itself has H = 0, so G = 0: no centre,
    whatever cond_max, status 0 with P* NaN (the C returned 1 for cond_max = INFINITY)."""
    model, n, L = lib
    st = reference.random_state(model, np.random.default_rng(5))
    p = None if model.n_params == 0 else np.asarray(st.p, float)
    q, qd, qdd = (np.ascontiguousarray(v, float) for v in (st.q, st.qd, st.qdd))
    f = getattr(L, f"{n}_acc_centre")
    for cond_max in (100.0, 1e300, math.inf):
        for a in range(len(model.bodies)):
            out = np.zeros(4)
            rc = f(a, a, _ptr(q), _ptr(qd), _ptr(qdd), _ptr(p), ctypes.c_double(cond_max), _ptr(out))
            assert rc == 0, (a, cond_max, out)
            assert np.isnan(out[:3]).all() and out[3] == math.inf


def test_pair_functions_refuse_bad_body_indices_and_write_nothing(lib):
    model, n, L = lib
    nb = len(model.bodies)
    z = np.zeros(max(model.nq, 1))
    p = None if model.n_params == 0 else model.default_parameters()
    for a, b in ((-1, 0), (0, -1), (nb, 0), (0, nb), (-2147483647 - 1, 0)):
        out = np.full(8, 7.0)
        assert getattr(L, f"{n}_isa")(a, b, _ptr(z), _ptr(z), _ptr(p), ctypes.c_double(0.1),
                                      ctypes.c_double(0.01), _ptr(out)) == -1
        assert getattr(L, f"{n}_acc_centre")(a, b, _ptr(z), _ptr(z), _ptr(z), _ptr(p), ctypes.c_double(100.0),
                                             _ptr(out)) == -1
        assert (out == 7.0).all()


def test_batches_with_no_states_do_nothing_with_null_arrays(lib):
    """"n <= 0 does nothing": every batch kernel with n = 0, -1 and INT_MIN and every array
    NULL returns (simulate_batch: 0 for valid arguments, -1 for a bad method)."""
    model, n, L = lib
    for e in registry.entries(batch=True):
        f = getattr(L, f"{n}_{e.name}_batch")
        for count in (0, -1, -2147483647 - 1):
            args = []
            for a in e.args:
                if a.kind == "int":
                    args.append(registry.METHOD_CODE["rk4"])
                elif a.kind == "long":
                    args.append(ctypes.c_long(3))
                elif a.kind == "real":
                    args.append(ctypes.c_double(0.01))
                else:
                    args.append(None)
            rc = f(count, *args)
            if e.returns == "int":
                assert rc == 0
    assert L[f"{n}_simulate_batch"](0, 7, ctypes.c_long(3), ctypes.c_double(0.01), None, None, None, None,
                                    None) == -1
