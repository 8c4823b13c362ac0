"""Derivatives of the CasADi functions, as an optimal-control solver (IPOPT) uses them.

Every function of the saved ``.casadi`` files (the expression functions and the integrators)
and the module's body-pair functions ``isa`` and ``acc_centre`` are differentiated by casadi
(SX Jacobians and Hessians) and checked against the compiled C, which casadi does not see:

- Jacobians against central differences of the C, at seeded random states and at the states
  a solver steps through: at rest (zero twist, zero joint rates), at q = 0 with M01 = 1, at
  joint angles of exactly +-pi/2 and pi, and spinning without translation;
- Hessians of a random weighted sum of the outputs: finite at those states, and their
  curvature along random directions equal to second differences of the C;
- ``isa`` and ``acc_centre`` where their outputs are undefined (no motion, a singular G):
  the outputs are NaN or inf as documented, their derivatives must still be finite; where
  defined (a rotation, a pure translation, a found centre) they match the C.

Integrator poses are moved along the rotations (M exp(t xi)): the C refuses, or projects, a
pose that is not one.  The other inputs, the state x of ``ode`` and ``ode_rk4`` included, move
along straight lines (the C reads them as given).
"""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from generator import algebra as A
from generator import build, reference, registry
from generator import reference_integrators as RI
from generator.emit import casadi as emit_casadi
from generator.model import load_model
from tests.conftest import ROOT, generated

GOLDEN = ROOT / "generated"
MODELS = ["two_link", "random:3:8:pg", pytest.param("gymnast", marks=pytest.mark.slow)]
FUNCTIONS = [*emit_casadi.EXPRESSION_FUNCTIONS, *emit_casadi.INTEGRATOR_FUNCTIONS]
STEPS = ("taylor2_step", "rk4_step")
"""The functions whose M01 the C checks as a pose."""
DT = 0.02
FD_STEP = 1e-6
JAC_TOL = 1e-7
"""Relative to max(1, the largest central difference); measured up to 9e-10."""


class Case:
    """One model: its C (expression and integrator functions), the saved .casadi functions
    and the module (for isa and acc_centre)."""

    def __init__(self, name, tmp: Path):
        self.key = name
        if name == "gymnast":     # the checked-in files, as researchers get them
            self.model = load_model("gymnast")
            files = {p.name: p.read_text() for p in sorted((GOLDEN / "gymnast").iterdir())
                     if p.suffix in (".c", ".h", ".py", ".casadi")}
        else:
            gen = generated(name)
            self.model, files = gen.model, gen.files
        m = self.model
        self.cm, self.ci = build.load_with_integrators(m, {k: v for k, v in files.items() if k.endswith((".c", ".h"))})
        self.saved = {}
        for k, text in files.items():
            if k.endswith(".casadi"):
                path = tmp / k
                path.write_text(text)
                self.saved[k[len(m.name) + 1:-len(".casadi")]] = ca.Function.load(str(path))
        self.module = emit_casadi.load_module(files[f"{m.name}_casadi.py"], f"{m.name}_derivatives")
        self.p = m.default_parameters() if m.n_params else np.zeros(0)

    def c(self, name):
        """The C of ``name`` as a function of the casadi inputs (flat arrays), returning its
        outputs concatenated."""
        entry = registry.get(name)
        lib = self.ci if entry.family == "integrator" else self.cm

        def f(*args):
            kw = {}
            for a, x in zip(entry.inputs, args):
                x = np.asarray(x, float).ravel()
                kw[a.name] = float(x[0]) if a.kind == "real" else (None if x.size == 0 else x)
            out = lib.call(name, **kw)
            return np.concatenate([np.ravel(o) for o in (out if isinstance(out, tuple) else (out,))])
        return f


@pytest.fixture(scope="module", params=MODELS)
def case(request, tmp_path_factory):
    return Case(request.param, tmp_path_factory.mktemp("casadi_derivatives"))


def _states(case):
    """{name: (M01 (4, 4), W01, q, qd, qdd, p)}: a seeded random state and the special ones."""
    m, nq, p = case.model, case.model.nq, case.p
    rng = np.random.default_rng(2718)
    st = reference.random_state(m, rng, p_spread=0.2 if m.n_params else 0.0)
    R = reference.random_state(m, rng).M01
    z = np.zeros(nq)
    alt = np.where(np.arange(nq) % 2 == 0, np.pi / 2, -np.pi / 2)
    return {
        "random": (st.M01, st.W01, st.q, st.qd, st.qdd, st.p if m.n_params else np.zeros(0)),
        "zero": (np.eye(4), np.zeros(6), z, z, z, p),
        "rest": (R, np.zeros(6), rng.uniform(-np.pi, np.pi, nq), z, z, p),
        "halfpi-rest": (R, np.zeros(6), alt, z, z, p),
        "halfpi-moving": (R, rng.normal(size=6), alt, rng.normal(size=nq), rng.normal(size=nq), p),
        "pi-rest": (R, np.zeros(6), np.full(nq, np.pi), z, z, p),
        "spin": (R, np.r_[rng.normal(size=3), 0.0, 0.0, 0.0], alt, z, z, p),
    }


def _args(name, state):
    """The casadi inputs of ``name`` at ``state``, flat arrays in casadi order."""
    M, W, q, qd, qdd, p = state
    x = np.concatenate([M[:3].ravel(), W, q, qd])
    limbs = [np.concatenate(RI.constant_acceleration(q, qd, qdd, s)) for s in (0.0, DT / 2, DT)]
    return [np.asarray(a, float).ravel() for a in {
        "trunk_acc": [M, W, q, qd, qdd, p], "trunk_system": [M, W, q, qd, qdd, p], "composite": [q, p],
        "momentum": [M, W, q, qd, p], "com": [M, W, q, qd, p], "body_poses": [M, q, p],
        "body_kinematics": [q, qd, qdd, p], "taylor2_step": [M, W, np.concatenate([q, qd, qdd]), p, [DT]],
        "rk4_step": [M, W, np.concatenate(limbs), p, [DT]], "ode": [x, qdd, p], "ode_rk4": [x, qdd, p, [DT]],
    }[name]]


def _symbolic(f):
    """(inputs, all outputs stacked, the stacked inputs) of f called on SX symbols."""
    ins = [ca.SX.sym(f.name_in(i), f.numel_in(i)) for i in range(f.n_in())]
    return ins, ca.vertcat(*f.call(ins)), ca.vertcat(*ins)


class Curve:
    """z(t) through the inputs ``args`` of ``name``: M01 of an integrator step as M exp(t xi),
    everything else along a straight line.  ``d`` = z'(0) and ``a`` = z''(0), flat."""

    def __init__(self, name, args, rng=None, unit=None):
        self.args, self.name = args, name
        self.off = np.r_[0, np.cumsum([a.size for a in args])]
        n = self.off[-1]
        self.pose = 0 if name in STEPS else None
        self.xi = None
        if unit is not None:
            i, k = unit
            if i == self.pose:
                self.xi = np.eye(6)[k]
                self.line = np.zeros(n)
            else:
                self.line = np.zeros(n)
                self.line[self.off[i] + k] = 1.0
        else:
            self.line = rng.normal(size=n)
            if self.pose is not None:
                self.xi = rng.normal(size=6)
                self.line[self.off[0]:self.off[1]] = 0.0
            norm = np.sqrt(self.line @ self.line + (0.0 if self.xi is None else self.xi @ self.xi))
            self.line /= norm
            if self.xi is not None:
                self.xi /= norm
        self.d, self.a = self.line.copy(), np.zeros(n)
        if self.xi is not None:
            M, X = args[0].reshape(4, 4), A.twist_matrix(self.xi)
            self.d[self.off[0]:self.off[1]] = (M @ X).ravel()
            self.a[self.off[0]:self.off[1]] = (M @ X @ X).ravel()

    def at(self, t):
        out = [a + t * self.line[self.off[i]:self.off[i + 1]] for i, a in enumerate(self.args)]
        if self.xi is not None:
            out[0] = (self.args[0].reshape(4, 4) @ expm(t * A.twist_matrix(self.xi))).ravel()
        return out


def _units(name, args):
    """One curve per coordinate (per tangent direction for an integrator's pose)."""
    return [(i, k) for i, a in enumerate(args) for k in range(6 if i == 0 and name in STEPS else a.size)]


# ------------------------------------------------------------------ Jacobians against the C

@pytest.mark.parametrize("name", FUNCTIONS)
def test_jacobian_matches_central_differences_of_the_c(case, name):
    """casadi's Jacobian of every output in every input (p and dt included) against central
    differences of the C with step 1e-6, at a random state and at rest, q = 0, +-pi/2, pi."""
    f = case.saved[name]
    ins, out, z = _symbolic(f)
    J = ca.Function("J", ins, [ca.jacobian(out, z)])
    c = case.c(name)
    worst = {}
    for sname, state in _states(case).items():
        args = _args(name, state)
        Jv = np.array(J(*args))
        assert np.isfinite(Jv).all(), sname
        err, scale = 0.0, 1.0
        for unit in _units(name, args):
            cv = Curve(name, args, unit=unit)
            fd = (c(*cv.at(FD_STEP)) - c(*cv.at(-FD_STEP))) / (2 * FD_STEP)
            err, scale = max(err, np.abs(Jv @ cv.d - fd).max()), max(scale, np.abs(fd).max())
        worst[sname] = err / scale
    assert max(worst.values()) < JAC_TOL, worst


# ------------------------------------------------------------------ Hessians at rest

HESSIAN_STATES = ("zero", "rest", "halfpi-rest", "pi-rest", "spin", "halfpi-moving")


@pytest.mark.parametrize("name", FUNCTIONS)
def test_hessian_is_finite_and_matches_second_differences_of_the_c(case, name):
    """The Hessian (and gradient) of a random weighted sum of all outputs in all inputs:
    finite at the special states, and its curvature along random curves z(t) (for a step's
    pose, M exp(t xi)) equal to second differences of the C: d^T H d + g . z''."""
    f = case.saved[name]
    ins, out, z = _symbolic(f)
    rng = np.random.default_rng(1618)
    lam = rng.normal(size=out.numel())
    H, g = ca.hessian(ca.dot(ca.DM(lam), out), z)
    HG = ca.Function("H", ins, [H, g])
    c = case.c(name)

    def L(args):
        return lam @ c(*args)

    e = 1e-3
    for sname in HESSIAN_STATES:
        args = _args(name, _states(case)[sname])
        Hv, gv = (np.array(v) for v in HG(*args))
        assert np.isfinite(Hv).all() and np.isfinite(gv).all(), sname
        for _ in range(3):
            cv = Curve(name, args, rng=rng)
            want = (L(cv.at(e)) - 2 * L(args) + L(cv.at(-e))) / (e * e)
            got = cv.d @ Hv @ cv.d + gv.ravel() @ cv.a
            assert abs(got - want) < 1e-5 * max(1.0, abs(want), np.abs(Hv).max()), (sname, got, want)


# ------------------------------------------------------------------ isa and acc_centre

def _pair(case, kind, a, b):
    f = getattr(case.module, kind)(a, b)
    ins, _, z = _symbolic(f)
    outs = f.call(ins)
    rest = ca.vertcat(*outs[1:])                    # the status is a constant of each branch
    lam = np.random.default_rng(5).normal(size=rest.numel())
    J = ca.Function("J", ins, [ca.vertcat(*outs), ca.jacobian(rest, z), ca.hessian(ca.dot(ca.DM(lam), rest), z)[0]])

    def c(*args):
        p = args[-1] if case.model.n_params else None
        return getattr(case.cm, kind)(a, b, *args[:-1], p=p)[1]
    return f, J, c


def _pair_args(kind, q, qd, qdd, p):
    return [np.asarray(v, float) for v in ([q, qd, p] if kind == "isa" else [q, qd, qdd, p])]


def _pair_fd(c, args):
    off = np.r_[0, np.cumsum([a.size for a in args])]
    cols = []
    for k in range(off[-1]):
        d = np.zeros(off[-1])
        d[k] = FD_STEP
        plus = [a + d[off[i]:off[i + 1]] for i, a in enumerate(args)]
        minus = [a - d[off[i]:off[i + 1]] for i, a in enumerate(args)]
        cols.append((c(*plus) - c(*minus)) / (2 * FD_STEP))
    return np.column_stack(cols)


PAIRS = {"two_link": (0, 1), "random:3:8:pg": (0, 5), "gymnast": (0, 10)}
"""A pair of bodies per model with several joints between them (two_link: the one joint)."""


@pytest.mark.parametrize("kind", ["isa", "acc_centre"])
def test_pair_jacobian_matches_the_c_where_defined(case, kind):
    """isa where the axis is a rotation, acc_centre where the centre is found: the Jacobian of
    every output but the status against central differences of the C; the status as the C's."""
    a, b = PAIRS[case.key]
    rng = np.random.default_rng(31)
    _, J, c = _pair(case, kind, a, b)
    nq, checked = case.model.nq, 0
    for _ in range(6):
        args = _pair_args(kind, rng.uniform(-np.pi, np.pi, nq), 2 * rng.normal(size=nq), 5 * rng.normal(size=nq),
                          case.p)
        val, Jv, _ = (np.array(v) for v in J(*args))
        status = getattr(case.cm, kind)(a, b, *args[:-1], p=args[-1] if case.model.n_params else None)[0]
        assert int(val[0, 0]) == status
        if status != 1:
            continue
        checked += 1
        fd = _pair_fd(c, args)
        assert np.isfinite(Jv).all()
        assert np.abs(Jv - fd).max() < JAC_TOL * max(1.0, np.abs(fd).max())
    if kind == "isa" or case.model.nq > 1:    # two_link's G (one joint) is always singular
        assert checked >= 2, checked


def _undefined_states(case):
    nq = case.model.nq
    rng = np.random.default_rng(41)
    z = np.zeros(nq)
    return {"rest": (rng.uniform(-np.pi, np.pi, nq), z, z), "zero": (z, z, z),
            "halfpi-rest": (np.full(nq, np.pi / 2), z, z), "pi-rest": (np.full(nq, np.pi), z, z)}


@pytest.mark.parametrize("kind", ["isa", "acc_centre"])
def test_pair_derivatives_are_finite_where_the_output_is_undefined(case, kind):
    """At rest isa is kind 0 (U, P, pitch NaN) and acc_centre finds nothing (G = 0: P NaN,
    cond inf), as documented, also for a body against itself: the derivatives of those outputs
    (and of acc_centre's cond) must be finite (if_else must not leak the NaN of the branch not
    taken), isa's speed |w| included."""
    a, b = PAIRS[case.key]
    for pair in ((a, b), (b, b)):
        f, _, _ = _pair(case, kind, *pair)
        ins, _, z = _symbolic(f)
        outs = f.call(ins)
        keep = outs[1:]     # isa: U, P, pitch, speed; acc_centre: P, cond
        o = ca.vertcat(*keep)
        lam = np.random.default_rng(6).normal(size=o.numel())
        F = ca.Function("F", ins, [ca.vertcat(*outs), ca.jacobian(o, z), ca.hessian(ca.dot(ca.DM(lam), o), z)[0]])
        for sname, (q, qd, qdd) in _undefined_states(case).items():
            val, Jv, Hv = (np.array(v) for v in F(*_pair_args(kind, q, qd, qdd, case.p)))
            val = val.ravel()
            assert val[0] == 0, (pair, sname)
            assert np.isnan(val[1:7]).all() if kind == "isa" else (np.isnan(val[1:4]).all() and val[4] == np.inf)
            assert np.isfinite(Jv).all() and np.isfinite(Hv).all(), (pair, sname)


@pytest.fixture(scope="module")
def random_case(tmp_path_factory):
    return Case("random:3:8:pg", tmp_path_factory.mktemp("casadi_derivatives_random"))


def test_isa_of_a_pure_translation_has_the_c_derivative(random_case):
    """In the random tree, body b2 slides on b1 (the prismatic joint j2): with only j2 moving,
    the motion of b2 relative to the trunk is a translation (kind 2, w = 0 exactly): U = v/|v|
    is smooth there, and its Jacobian must be finite and the C's (P NaN, pitch inf)."""
    case = random_case
    m = case.model
    j2 = [j.index for body in m.bodies for j in body.joints if j.type == "prismatic"]
    assert 2 in j2
    rng = np.random.default_rng(43)
    q, qd = rng.uniform(-np.pi, np.pi, m.nq), 1.5 * np.eye(m.nq)[2]
    f = case.module.isa(0, 2)
    ins, _, z = _symbolic(f)
    outs = f.call(ins)
    J = ca.Function("J", ins, [ca.vertcat(*outs), ca.jacobian(outs[1], z)])
    args = _pair_args("isa", q, qd, None, case.p)
    val, JU = (np.array(v) for v in J(*args))
    status, out = case.cm.isa(0, 2, q, qd, p=case.p)
    assert status == 2 and val[0, 0] == 2 and val.ravel()[-1] == 0.0
    fd = _pair_fd(lambda *a: case.cm.isa(0, 2, *a[:-1], p=a[-1])[1][:3], args)
    assert np.isfinite(JU).all()
    assert np.abs(JU - fd).max() < JAC_TOL * max(1.0, np.abs(fd).max())


def test_isa_speed_derivative_is_finite_where_the_relative_rotation_stops(random_case):
    """|w| is not differentiable at w = 0: norm_2's derivative there is inf * 0 = NaN, which
    stops IPOPT at a zero-rate initial guess; the module's safe norm gives 0 (as _se3_exp's
    safe angle does)."""
    case = random_case
    nq = case.model.nq
    f = case.module.isa(0, 5)
    q, qd, p = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("p", case.model.n_params)
    speed = f(q, qd, p)[4]
    z = ca.vertcat(q, qd, p)
    F = ca.Function("F", [q, qd, p], [ca.jacobian(speed, z), ca.hessian(speed, z)[0]])
    Jv, Hv = (np.array(v) for v in F(np.random.default_rng(44).uniform(-np.pi, np.pi, nq), np.zeros(nq), case.p))
    assert np.isfinite(Jv).all() and np.isfinite(Hv).all()
