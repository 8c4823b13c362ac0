"""An audit of the CasADi output as an optimal-control study uses it: the checked-in module and
.casadi files in a Python where spacegen is not importable, their signatures against the C
headers, second derivatives of F against second differences of the numeric reference, small
multiple-shooting OCPs of our own (map, SX and MX, IPOPT) checked against the C and against the
conservation of angular momentum, and the examples' handling of their output files.

The references are independent of the CasADi code: generator.reference and
generator.reference_integrators (numpy, scipy's expm), the compiled C, the header text, and
the physics of free flight."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from generator import build, reference, registry
from generator import reference_integrators as RI
from generator.emit import casadi as emit_casadi
from generator.model import load_model
from tests.conftest import DATA, ROOT, generated, rel
from tests.emit.test_casadi import _isolated_python

GOLDEN = ROOT / "generated"
EXAMPLES = ROOT / "examples"


def _np(x):
    return np.array(ca.DM(x), dtype=float).ravel()


def _checked_in_c(name):
    model = load_model(name)
    files = {p.name: p.read_text() for p in (GOLDEN / name).iterdir() if p.suffix in (".c", ".h")}
    return model, build.load_with_integrators(model, files)


def _loaded(name, folder=None):
    """The checked-in .casadi files of ``name``, loaded: {function: casadi.Function}."""
    folder = GOLDEN / name if folder is None else folder
    return {p.name[len(name) + 1:-len(".casadi")]: ca.Function.load(str(p)) for p in sorted(folder.glob("*.casadi"))}


# ------------------------------------------------------------------ standalone, as a researcher copies them

STANDALONE = """
import json, sys
sys.path.insert(0, '.')
import numpy as np, casadi as ca
import gymnast_casadi as m
fns = m.functions()
rng = np.random.default_rng(2024)
out = {"module": sorted(fns), "functions": {}}
x0 = np.r_[np.eye(4)[:3].ravel(), 0.3, -0.2, 0.5, 0.1, 0.0, 4.9, 0.1 * np.ones(2 * m.NQ)]
for name, f in sorted(fns.items()):
    g = ca.Function.load('gymnast_%s.casadi' % name)
    args = []
    for i, n in enumerate(f.name_in()):
        k = f.numel_in(i)
        args.append(np.eye(4).ravel() if n == 'M01' else x0 if n == 'x' else 0.02 if n == 'dt'
                    else 0.3 * rng.normal(size=k))
    a, b = f.call(args), g.call(args)
    out["functions"][name] = {
        "name": [f.name(), g.name()], "in": [f.name_in(), g.name_in()], "out": [f.name_out(), g.name_out()],
        "size_in": [[f.numel_in(i) for i in range(f.n_in())], [g.numel_in(i) for i in range(g.n_in())]],
        "size_out": [[f.numel_out(i) for i in range(f.n_out())], [g.numel_out(i) for i in range(g.n_out())]],
        "equal": all(np.array_equal(np.array(u), np.array(v)) for u, v in zip(a, b)),
        "args": [np.ravel(v).tolist() for v in args], "value": [np.array(v).ravel().tolist() for v in b]}
print(json.dumps(out))
"""


def test_checked_in_gymnast_module_and_files_work_without_spacegen(tmp_path):
    """generated/gymnast/gymnast_casadi.py and every gymnast_*.casadi, copied out of the
    repository into a Python that cannot import spacegen: the module builds every function,
    each file loads with the module's name, inputs, outputs and sizes and gives exactly its
    numbers, and trunk_acc and ode_rk4 are those of the numeric reference."""
    for p in [GOLDEN / "gymnast" / "gymnast_casadi.py", *(GOLDEN / "gymnast").glob("*.casadi")]:
        shutil.copy(p, tmp_path)
    res = _isolated_python(STANDALONE, tmp_path)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    want = sorted(e.name for e in registry.entries(casadi=True))
    assert out["module"] == want and sorted(out["functions"]) == want
    for name, r in out["functions"].items():
        assert r["name"] == [f"gymnast_{name}"] * 2, name
        for key in ("in", "out", "size_in", "size_out"):
            assert r[key][0] == r[key][1], (name, key)
        assert r["equal"], name
    model = load_model("gymnast")
    M, W, q, qd, qdd, _ = (np.array(a) for a in out["functions"]["trunk_acc"]["args"])
    dW = reference.trunk_acc(model, M.reshape(4, 4), W, q, qd, qdd)
    assert rel(out["functions"]["trunk_acc"]["value"][0], dW) < 1e-10
    x, u, _, dt = (np.array(a) for a in out["functions"]["ode_rk4"]["args"])
    acc = lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd)
    assert rel(out["functions"]["ode_rk4"]["value"][0], RI.ode_rk4_numpy(acc, x, u, float(dt[0]))) < 1e-10


# ------------------------------------------------------------------ signatures against the C headers

def _prototypes(name):
    """{function: [(argument, is_output, declared size or None)]} from the checked-in headers."""
    text = "".join((GOLDEN / name / f).read_text() for f in (f"{name}.h", f"{name}_integrators.h"))
    protos = {}
    for m in re.finditer(rf"\n(?:void|int) ({name}_\w+)\((.*?)\);", text, re.DOTALL):
        doc = text[text.rfind("/*", 0, m.start()):m.start()]
        args = []
        for decl in m.group(2).split(","):
            decl = " ".join(decl.split())
            arg = decl.split()[-1].lstrip("*")
            size = re.search(rf"\b{re.escape(arg)}\[(\d+)\]", doc)
            args.append((arg, "*" in decl and "const" not in decl, int(size.group(1)) if size else None))
        protos[m.group(1)] = args
    return text, protos


@pytest.mark.parametrize("name", ["two_link", "gymnast"])
def test_casadi_signatures_are_the_c_headers(name):
    """Each checked-in .casadi function has the C function's name, its inputs in the C order
    (dt included), its outputs, the sizes the header's comments and _SIZE macros give, and the
    registry's input sizes (test_casadi.py checks the outputs' only); NX and the coordinate and
    body names of the module are the header's."""
    text, protos = _prototypes(name)
    model = load_model(name)
    fns = _loaded(name)
    assert sorted(fns) == sorted(e.name for e in registry.entries(casadi=True))
    for fn, f in fns.items():
        args = protos[f"{name}_{fn}"]
        assert f.name_in() == [a for a, out, _ in args if not out], fn
        assert f.name_out() == [a for a, out, _ in args if out], fn
        sizes = [f.numel_in(i) for i in range(f.n_in())] + [f.numel_out(i) for i in range(f.n_out())]
        for (arg, out, declared), size in zip(args, sizes):
            if declared is not None:
                assert declared == size, (fn, arg)
            macro = re.search(rf"#define {name.upper()}_{fn.upper()}_{arg.upper()}_SIZE (\d+)\n", text)
            assert (macro is not None) == out, (fn, arg)
            if macro:
                assert int(macro.group(1)) == size, (fn, arg)
        entry = registry.get(fn)
        assert [f.numel_in(i) for i in range(f.n_in())] == [a.length(model) for a in entry.inputs], fn
    mod = emit_casadi.load_module((GOLDEN / name / f"{name}_casadi.py").read_text(), f"{name}_hdr_audit")
    nq = int(re.search(rf"#define {name.upper()}_NQ (\d+)", text).group(1))
    assert re.search(rf"#define {name.upper()}_NX \(18 \+ 2 \* {name.upper()}_NQ\)", text)
    assert (mod.NQ, mod.NX, mod.NU) == (nq, 18 + 2 * nq, nq)
    for macro, names in (("COORDINATE_NAMES", mod.COORDINATE_NAMES), ("BODY_NAMES", mod.BODY_NAMES)):
        listed = re.search(rf"#define {name.upper()}_{macro} \{{(.*?)\}}", text, re.DOTALL).group(1)
        assert tuple(re.findall(r'"(\w+)"', listed)) == tuple(names), macro


# ------------------------------------------------------------------ second derivatives of F

def _rot(axis, a, lib):
    c, s = lib.cos(a), lib.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    rows = [[1.0 if r == k else 0.0 for k in range(3)] for r in range(3)]
    rows[i][i], rows[j][j], rows[i][j], rows[j][i] = c, c, -s, s
    return rows


class Chart:
    """F(x(z), u, p, dt) in coordinates z = (Euler angles e of R0 Rz Ry Rx, t, W, q, qd, u, p, dt)
    that stay on the rotations, so that F's last Newton-Schulz step (which the numpy F does not
    take) is the identity along every curve, with its derivatives."""

    def __init__(self, model, R0):
        self.nq, self.np, self.R0 = model.nq, model.n_params, R0
        self.n = 3 + 3 + 6 + 3 * self.nq + self.np + 1

    def parts(self, z):
        nq, npar = self.nq, self.np
        cuts = np.cumsum([3, 3, 6, nq, nq, nq, npar])
        return [z[a:b] for a, b in zip(np.r_[0, cuts], cuts)] + [z[cuts[-1]]]

    def x_np(self, z):
        e, t, W, q, qd, *_ = self.parts(z)
        R = self.R0 @ np.array(_rot(2, e[0], np)) @ np.array(_rot(1, e[1], np)) @ np.array(_rot(0, e[2], np))
        return np.concatenate([np.column_stack([R, t]).ravel(), W, q, qd])

    def x_ca(self, z):
        e, t, W, q, qd, *_ = self.parts(z)
        R = ca.DM(self.R0)
        for axis, a in ((2, e[0]), (1, e[1]), (0, e[2])):
            R = ca.mtimes(R, ca.vertcat(*[ca.horzcat(*r) for r in _rot(axis, a, ca)]))
        return ca.vertcat(*[v for r in range(3) for v in (R[r, 0], R[r, 1], R[r, 2], t[r])], W, q, qd)


def _check_hessian(model, F, seed, w_scale, dt):
    """The Hessian of lambda . F(x(z)) (SX and MX calls of the loaded file) against central
    second differences of lambda . F_numpy(x(z)) in coordinate and random directions."""
    rng = np.random.default_rng(seed)
    st = reference.random_state(model, rng, p_spread=0.2 if model.n_params else 0.0)
    chart = Chart(model, st.M01[:3, :3])
    W = st.W01.copy()
    W[:3] *= w_scale / max(np.linalg.norm(W[:3]), 1e-300)
    z0 = np.concatenate([rng.normal(scale=0.3, size=3), st.M01[:3, 3], W, st.q, st.qd, st.qdd,
                         st.p if model.n_params else [], [dt]])
    lam = rng.normal(size=18 + 2 * model.nq)

    def L_ref(z):
        *_, u, p, h = chart.parts(z)
        acc = lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd,
                                                           p if model.n_params else None)
        return lam @ RI.ode_rk4_numpy(acc, chart.x_np(z), u, h)

    hess = {}
    for kind in (ca.SX, ca.MX):
        z = kind.sym("z", chart.n)
        *_, u, p, h = chart.parts(z)
        H, g = ca.hessian(ca.dot(ca.DM(lam), F(chart.x_ca(z), u, p, h)), z)
        hess[kind.__name__] = [np.array(v) for v in ca.Function("H", [z], [H, g])(z0)]
    H, g = hess["SX"]
    assert np.isfinite(H).all()
    assert np.abs(hess["MX"][0] - H).max() < 1e-12 * max(1.0, np.abs(H).max())
    e = 1e-6
    gfd = np.array([(L_ref(z0 + e * d) - L_ref(z0 - e * d)) / (2 * e) for d in np.eye(chart.n)])
    assert np.abs(g.ravel() - gfd).max() < 1e-7 * max(1.0, np.abs(gfd).max())
    n = chart.n
    dirs = [np.eye(n)[i] for i in sorted({0, 2, 4, 6, 9, 12, 12 + model.nq, 12 + 2 * model.nq, n - 1})]
    dirs += [rng.normal(size=n) / np.sqrt(n) for _ in range(3)]
    e = 3e-4
    for i, d1 in enumerate(dirs):
        for d2 in dirs[i:i + 3]:
            fd = (L_ref(z0 + e * (d1 + d2)) - L_ref(z0 + e * (d1 - d2)) - L_ref(z0 - e * (d1 - d2))
                  + L_ref(z0 - e * (d1 + d2))) / (4 * e * e)
            assert abs(d1 @ H @ d2 - fd) < 2e-5 * max(1.0, abs(fd)), (i, d1 @ H @ d2, fd)


@pytest.mark.parametrize("name", ["two_link", str(DATA / "param_axes.toml")])
@pytest.mark.parametrize("w_scale, dt", [(1.0, 0.02), (6.0, 0.1), (0.0, 0.05)],
                         ids=["series-exp", "closed-exp", "no-rotation"])
def test_hessian_of_the_saved_F_matches_second_differences_of_the_reference(tmp_path, name, w_scale, dt):
    """What IPOPT's exact Hessian uses: second derivatives of the saved ode_rk4 (trunk_acc a
    call node) in pose, twist, q, qd, u, the parameters and dt, with the SE(3) exponential on
    its Taylor series, on its closed form, and at zero angular velocity (the 'safe angle' of
    the closed form must not leak a NaN or a wrong derivative)."""
    gen = generated(name)
    path = tmp_path / "F.casadi"      # Function.deserialize of a saved file's text gives a NULL Function
    path.write_text(gen.files[f"{gen.model.name}_ode_rk4.casadi"])
    F = ca.Function.load(str(path))
    _check_hessian(gen.model, F, 31, w_scale, dt)


@pytest.mark.slow
@pytest.mark.parametrize("w_scale, dt", [(1.0, 0.02), (6.0, 0.1)])
def test_hessian_of_the_checked_in_gymnast_F(w_scale, dt):
    _check_hessian(load_model("gymnast"), _loaded("gymnast")["ode_rk4"], 32, w_scale, dt)


# ------------------------------------------------------------------ our own multiple-shooting OCPs

def _shooting_ocp(F, nx, nq, controlled, N, T, x0, final, kind, lbu=-300.0, ubu=300.0, q_bounds=None):
    """Direct multiple shooting with F.map(N) on a matrix of states: variables X (nx, N + 1) and
    the controls of the ``controlled`` joints (one row each, the others 0); x0 fixed; ``final``
    (X) -> list of (expression, value) equalities; minimise sum u^2 dt.  IPOPT, limited memory."""
    dt = T / N
    X, Uc = kind.sym("X", nx, N + 1), kind.sym("U", len(controlled), N)
    rows = {j: k for k, j in enumerate(controlled)}
    U = ca.vertcat(*[Uc[rows[j], :] if j in rows else ca.DM.zeros(1, N) for j in range(nq)])
    defects = F.map(N)(X[:, :N], U, ca.DM.zeros(F.numel_in(2), 1), dt) - X[:, 1:]
    ends = final(X)
    g = ca.vertcat(ca.vec(defects), X[:, 0] - x0, *[e - v for e, v in ends])
    w = ca.vertcat(ca.vec(X), ca.vec(Uc))
    lbw, ubw = np.full(w.shape[0], -np.inf), np.full(w.shape[0], np.inf)
    lbw[nx * (N + 1):], ubw[nx * (N + 1):] = lbu, ubu
    if q_bounds is not None:
        for j in controlled:
            lbw[18 + j:nx * (N + 1):nx], ubw[18 + j:nx * (N + 1):nx] = q_bounds
    S = ca.nlpsol("S", "ipopt", {"x": w, "f": ca.sumsqr(Uc) * dt, "g": g},
                  {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 300,
                                                  "hessian_approximation": "limited-memory"}})
    return S, lbw, ubw, g.shape[0]


def _angle_sum(X, i, j):
    """The sum of the node-to-node increments of atan2(x[i], x[j])."""
    N = X.shape[1] - 1
    return sum(ca.atan2(X[i, k + 1] * X[j, k] - X[j, k + 1] * X[i, k], X[j, k + 1] * X[j, k] + X[i, k + 1] * X[i, k])
               for k in range(N))


def _solution_checks(model, cm, ci, X, U, controlled, dt):
    """Defects of the solution recomputed with the C's ode_rk4 and with the numpy F; the angular
    momentum about the centre of mass (the C's momentum and com) at every node; orthonormal R."""
    nq, N = model.nq, U.shape[1]
    full = np.zeros((nq, N))
    full[controlled] = U
    acc = lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd)
    d_c = max(np.abs(ci.ode_rk4(X[:, k], full[:, k], dt) - X[:, k + 1]).max() for k in range(N))
    d_ref = max(np.abs(RI.ode_rk4_numpy(acc, X[:, k], full[:, k], dt) - X[:, k + 1]).max() for k in range(N))
    h, p_lin = [], []
    for k in range(N + 1):
        M = np.eye(4)
        M[:3] = X[:12, k].reshape(3, 4)
        q, qd = X[18:18 + nq, k], X[18 + nq:, k]
        G = cm.momentum(M, X[12:18, k], q, qd)
        c, _ = cm.com(M, X[12:18, k], q, qd)
        h.append(G[:3] - np.cross(c, G[3:]))
        p_lin.append(G[3:])
    orth = max(np.abs(X[:12, k].reshape(3, 4)[:, :3].T @ X[:12, k].reshape(3, 4)[:, :3] - np.eye(3)).max()
               for k in range(N + 1))
    return d_c, d_ref, np.array(h), np.array(p_lin), orth


def test_own_two_link_ocp_with_map_sx_and_mx():
    """The SPACELIB two-link system, at rest at take-off (zero angular momentum), turns its
    first link by -0.4 rad about z in 1 s by moving the joint, ending at rest; 20 intervals of
    the saved ode_rk4 mapped with F.map. SX and MX transcriptions give the same optimum; its
    defects hold through the C and the numpy F; the angular momentum about the centre of mass
    stays zero and the linear momentum changes by m g T."""
    model, (cm, ci) = _checked_in_c("two_link")
    F = _loaded("two_link")["ode_rk4"]
    nq, nx, N, T = model.nq, 18 + 2 * model.nq, 20, 1.0
    x0 = np.r_[np.eye(4)[:3].ravel(), np.zeros(6 + 2 * nq)]
    final = lambda X: [(_angle_sum(X, 4, 0), -0.4), (X[18 + nq, N], 0.0)]
    sols = {}
    for kind in (ca.SX, ca.MX):
        S, lbw, ubw, _ = _shooting_ocp(F, nx, nq, [0], N, T, x0, final, kind)
        guess = np.zeros((nx, N + 1))
        guess[:12] = x0[:12, None]
        r = S(x0=np.r_[guess.T.ravel(), np.zeros(N)], lbx=lbw, ubx=ubw, lbg=0, ubg=0)
        assert S.stats()["success"], S.stats()["return_status"]
        w = _np(r["x"])
        sols[kind.__name__] = (w[:nx * (N + 1)].reshape(N + 1, nx).T, w[nx * (N + 1):].reshape(N, 1).T)
    (X, U), (Xm, Um) = sols["SX"], sols["MX"]
    assert np.abs(X - Xm).max() < 1e-6 and np.abs(U - Um).max() < 1e-5 * max(1.0, np.abs(U).max())
    yaw = np.unwrap(np.arctan2(X[4], X[0]))
    assert abs(yaw[-1] - yaw[0] + 0.4) < 1e-8 and np.abs(X[18 + nq:, -1]).max() < 1e-8
    assert np.abs(U).max() > 0.1    # it did have to move the joint
    d_c, d_ref, h, p_lin, orth = _solution_checks(model, cm, ci, X, U, [0], T / N)
    assert d_c < 1e-9 and d_ref < 1e-9 and orth < 1e-12
    assert np.abs(h).max() < 1e-9
    mass = sum(b.mass for b in model.bodies)
    dp = mass * np.asarray(model.gravity) * T     # the rk4 error over 0.05 s steps: ~1e-9 of it
    assert np.abs(p_lin[-1] - p_lin[0] - dp).max() < 1e-8 * np.linalg.norm(dp)


@pytest.mark.slow
def test_own_gymnast_pike_ocp_on_the_full_saved_F():
    """The gymnast takes off in layout rotating at 4 rad/s about the lateral axis and must make
    330 deg of somersault in 1 s (a layout makes about 230), piking at both hips (one control)
    and ending straight and at rest; 20 intervals of the full 29-joint saved ode_rk4 in an MX
    map. Defects hold through the C and the numpy F; the angular momentum about the centre of
    mass changes only by the rk4 error over 0.05 s steps, and the C re-run with 10 steps per
    interval conserves it to 1e-8 and lands within 0.05 deg of the somersault."""
    model, (cm, ci) = _checked_in_c("gymnast")
    F = _loaded("gymnast")["ode_rk4"]
    names = list(model.coordinates)
    hips = [names.index("hip_l_flex"), names.index("hip_r_flex")]
    nq, nx, N, T, target = model.nq, 18 + 2 * model.nq, 20, 1.0, np.radians(330)
    x0 = np.r_[np.eye(4)[:3].ravel(), 0, 4.0, 0, 0, 0, 4.9, np.zeros(2 * nq)]
    final = lambda X: [(_angle_sum(X, 2, 10), target), (X[18 + hips[0], N], 0.0),
                       (X[18 + nq + hips[0], N], 0.0)]
    # one control drives both hips
    xs, us, ps, hs = ca.MX.sym("x", nx), ca.MX.sym("u", nq), ca.MX.sym("p", 0), ca.MX.sym("dt")
    Fh = ca.Function("F_hips", [xs, us, ps, hs],
                     [F(xs, ca.vertcat(*[us[hips[0]] if j in hips else 0 for j in range(nq)]), ps, hs)])
    S, lbw, ubw, _ = _shooting_ocp(Fh, nx, nq, [hips[0]], N, T, x0, final, ca.MX, q_bounds=(-2.6, 2.6))
    guess = np.zeros((nx, N + 1))
    for k in range(N + 1):
        a = target * k / N
        guess[:12, k] = np.column_stack([[[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]],
                                         np.zeros(3)]).ravel()
        guess[13, k], guess[17, k] = target / T, 4.9
    r = S(x0=np.r_[guess.T.ravel(), np.zeros(N)], lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    assert S.stats()["success"], S.stats()["return_status"]
    w = _np(r["x"])
    X, Uc = w[:nx * (N + 1)].reshape(N + 1, nx).T, w[nx * (N + 1):].reshape(1, N)
    U = np.vstack([Uc, Uc])
    assert np.abs(X[18 + hips[0]] - X[18 + hips[1]]).max() < 1e-9 and np.abs(X[18 + hips[0]]).max() > 1.0
    d_c, d_ref, h, _, orth = _solution_checks(model, cm, ci, X, U, hips, T / N)
    assert d_c < 1e-9 and d_ref < 1e-9 and orth < 1e-12
    assert np.abs(h[0, [0, 2]]).max() < 1e-9 and np.abs(h - h[0]).max() < 1e-4 * np.linalg.norm(h[0])
    som = np.unwrap(np.arctan2(X[2], X[10]))
    assert abs(som[-1] - target) < 1e-8
    sub = 10
    hh = T / N / sub
    limb = np.array([[RI.constant_acceleration(X[18:18 + nq, k], X[18 + nq:, k], np.where(
        np.isin(np.arange(nq), hips), Uc[0, k], 0.0), s * hh + a) for a in (0, hh / 2, hh)]
        for k in range(N) for s in range(sub)])
    out, _, _ = ci.simulate("rk4", np.eye(4), X[12:18, 0], limb, hh)
    assert np.abs(out[:, 21:24] - out[0, 21:24]).max() < 1e-8 * np.linalg.norm(out[0, 21:24])
    som_c = np.unwrap(np.arctan2(out[:, 2], out[:, 10]))
    assert abs(np.degrees(som_c[-1] - target)) < 0.05


# ------------------------------------------------------------------ the examples' output files

def _example(script, *args, cwd):
    return subprocess.run([sys.executable, "-B", str(EXAMPLES / script), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, check=False, env=dict(os.environ, PYTHONPATH=str(ROOT)))


@pytest.mark.parametrize("motion", ["", " "])
def test_an_empty_motion_path_is_refused_not_ignored(tmp_path, motion):
    """--motion '' was taken as no --motion: the solve ran and no motion file was written,
    with exit status 0."""
    res = _example("twisting_somersault.py", "--quiet", "--motion", motion, cwd=tmp_path)
    assert res.returncode == 2 and res.stdout == "", res.stdout
    assert res.stderr == f"twisting_somersault.py: error: --motion {motion}: an empty file name\n", res.stderr
    assert list(tmp_path.iterdir()) == []


def test_multistart_refuses_a_write_protected_table_before_any_solve(tmp_path):
    """A write-protected --out was found only when the table was written, after every start
    was solved; a part folder was left beside it."""
    old = tmp_path / "s.csv"
    old.write_text("an older table\n")
    old.chmod(0o444)
    res = _example("ocp_multistart.py", "--starts", "1", "--workers", "1", "--intervals", "3", "--max-iter", "1",
                   "--out", "s.csv", cwd=tmp_path)
    assert res.returncode == 2 and res.stdout == "", res.stdout
    assert res.stderr == ("ocp_multistart.py: error: s.csv: is write-protected (mode 0444); nothing was written"
                          " (make it writable to replace it)\n"), res.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["s.csv"] and old.read_text() == "an older table\n"


@pytest.mark.parametrize("args, message", [
    (["--out", ""], "--out: an empty file name"),
    (["--out", "s.txt"], "s.txt: the table (--out) must end with one of .csv, .parquet"),
    (["--out", "s.csv", "--starts", str(10 ** 20)], f"--starts {10 ** 20}: at most 1e+08"),
])
def test_multistart_bad_output_or_starts_name_its_own_option(tmp_path, args, message):
    """--starts beyond the sampler's limit was reported as '--sample ...', an option this script
    does not have."""
    res = _example("ocp_multistart.py", *args, cwd=tmp_path)
    assert res.returncode == 2 and res.stderr == f"ocp_multistart.py: error: {message}\n", res.stderr
    assert list(tmp_path.iterdir()) == []


def test_module_save_writes_the_set_or_nothing(tmp_path):
    """m.save(folder) where one of the files cannot be written leaves the old files as they
    were and no temporary file (it wrote the files one by one: a partial set)."""
    mod = emit_casadi.load_module((GOLDEN / "two_link" / "two_link_casadi.py").read_text(), "two_link_save_audit")
    (tmp_path / "two_link_composite.casadi").mkdir()      # the third file of the set cannot be written
    (tmp_path / "two_link_trunk_acc.casadi").write_text("old")
    with pytest.raises(OSError, match="two_link_composite.casadi: is a folder"):
        mod.save(str(tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two_link_composite.casadi", "two_link_trunk_acc.casadi"]
    assert (tmp_path / "two_link_trunk_acc.casadi").read_text() == "old"
    (tmp_path / "two_link_composite.casadi").rmdir()
    paths = mod.save(str(tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(Path(p).name for p in paths)
    assert ca.Function.load(str(tmp_path / "two_link_trunk_acc.casadi")).name() == "two_link_trunk_acc"
