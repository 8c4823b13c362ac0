"""An audit of the CasADi target and the optimal-control examples against independent
references: the numeric reference (generator.reference, generator.reference_integrators),
central finite differences, the physics of free flight, and the C integrators.

Nothing here compares the CasADi output with itself except where the claim is that two
forms are the same (the .casadi files and the module; SX, MX and map calls)."""

import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from generator import algebra as A
from generator import reference
from generator import reference_integrators as RI
from generator.emit import casadi as emit_casadi
from tests.conftest import DATA, ROOT, generated, model_params, rel

EXAMPLES = ROOT / "examples"
# small models, with and without parameters (param_axes and random:3:8:pg have them; the
# random one has gravity); the gymnast is in the slow tier
MODELS = model_params("two_link", str(DATA / "param_axes.toml"), "random:3:8:pg", "gymnast")


@pytest.fixture(scope="module", params=MODELS)
def gen(request):
    return generated(request.param)


@pytest.fixture(scope="module")
def fns(gen):
    return emit_casadi.load_module(gen.files[f"{gen.model.name}_casadi.py"], f"{gen.model.name}_audit").functions()


def _np(x):
    return np.array(ca.DM(x), dtype=float).ravel()


def _p(model, st):
    return st.p if model.n_params else np.zeros(0)


def _acc(model, p):
    return lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd, p)


def _state_vector(st):
    return np.concatenate([st.M01[:3].ravel(), st.W01, st.q, st.qd])


# ------------------------------------------------------------------ values against the reference

def test_body_kinematics_matches_the_reference(gen, fns):
    """body_kinematics is the one expression function tests/emit/test_casadi.py leaves out:
    per body the top rows of M_1i and H_1i and the twist of W_1i, against the recursion."""
    model = gen.model
    rng = np.random.default_rng(101)
    for _ in range(6):
        st = reference.random_state(model, rng, p_spread=0.2 if model.n_params else 0.0)
        r = reference.evaluate(model, st)
        M1i, W1i, H1i = (_np(v) for v in fns["body_kinematics"](st.q, st.qd, st.qdd, _p(model, st)))
        assert rel(M1i, np.concatenate([M[:3].ravel() for M in r.M1i])) < 1e-12
        assert rel(W1i, np.concatenate([A.twist_vector(W) for W in r.W1i])) < 1e-12
        assert rel(H1i, np.concatenate([H[:3].ravel() for H in r.H1i])) < 1e-12


def test_integrators_match_the_numpy_reference(gen, fns):
    """taylor2_step, rk4_step, ode and ode_rk4 against generator.reference_integrators
    (scipy's expm, numpy's SVD) around the numeric reference's trunk_acc, parameters perturbed."""
    model = gen.model
    rng = np.random.default_rng(102)
    dt = 0.01
    for _ in range(4):
        st = reference.random_state(model, rng, p_spread=0.2 if model.n_params else 0.0)
        p, acc = _p(model, st), _acc(model, st.p)
        l0 = (st.q, st.qd, st.qdd)
        Mk, Wk = fns["taylor2_step"](st.M01.ravel(), st.W01, np.concatenate(l0), p, dt)
        Mn, Wn = RI.taylor2_step_numpy(acc, st.M01, st.W01, l0, dt)
        assert rel(_np(Mk), Mn.ravel()) < 1e-12 and rel(_np(Wk), Wn) < 1e-12
        ls = [RI.constant_acceleration(st.q, st.qd, st.qdd, s) for s in (0.0, dt / 2, dt)]
        Mk, Wk = fns["rk4_step"](st.M01.ravel(), st.W01, np.concatenate([np.concatenate(x) for x in ls]), p, dt)
        Mn, Wn = RI.rk4_step_numpy(acc, st.M01, st.W01, ls, dt)
        assert rel(_np(Mk), Mn.ravel()) < 1e-12 and rel(_np(Wk), Wn) < 1e-12
        x = _state_vector(st)
        assert rel(_np(fns["ode"](x, st.qdd, p)), RI.ode_numpy(acc, x, st.qdd)) < 1e-12
        assert rel(_np(fns["ode_rk4"](x, st.qdd, p, dt)), RI.ode_rk4_numpy(acc, x, st.qdd, dt)) < 1e-12


# ------------------------------------------------------------------ derivatives

def test_trunk_acc_jacobian_matches_central_differences(gen, fns):
    """CasADi's Jacobian of trunk_acc in every input (p included) against central differences
    of the numeric reference; SX and MX inputs give the same Jacobian."""
    model = gen.model
    rng = np.random.default_rng(103)
    st = reference.random_state(model, rng, p_spread=0.2 if model.n_params else 0.0)
    f = fns["trunk_acc"]
    args = [st.M01.ravel(), st.W01, st.q, st.qd, st.qdd, _p(model, st)]
    z = np.concatenate(args)
    cuts = np.cumsum([len(a) for a in args])[:-1]

    def ref(zz):
        M, W, q, qd, qdd, p = np.split(zz, cuts)
        return reference.trunk_acc(model, M.reshape(4, 4), W, q, qd, qdd, p if model.n_params else None)

    e = 1e-6
    fd = np.column_stack([(ref(z + e * d) - ref(z - e * d)) / (2 * e) for d in np.eye(z.size)])
    jac = {}
    for kind in (ca.SX, ca.MX):
        ins = [kind.sym(n, f.numel_in(i)) for i, n in enumerate(f.name_in())]
        J = ca.Function("J", ins, [ca.jacobian(f(*ins), ca.vertcat(*ins))])
        jac[kind.__name__] = np.array(J(*args))
    assert np.abs(jac["SX"] - fd).max() < 1e-7 * max(1.0, np.abs(fd).max())
    assert np.abs(jac["MX"] - jac["SX"]).max() < 1e-12 * max(1.0, np.abs(fd).max())


def test_ode_rk4_jacobian_matches_central_differences(gen, fns):
    """d x_next / d(x, u) of F against central differences of the numpy F, along the
    directions tangent to the state space (the pose moved as M (1 + e xi)): F ends with a
    Newton-Schulz step that the numpy F does not take, which is first order only off the
    rotations; u's derivative in every direction."""
    model = gen.model
    rng = np.random.default_rng(104)
    st = reference.random_state(model, rng, p_spread=0.2 if model.n_params else 0.0)
    p, dt = _p(model, st), 0.02
    F = fns["ode_rk4"]
    x0, u0 = _state_vector(st), st.qdd
    xs, us = ca.MX.sym("x", x0.size), ca.MX.sym("u", model.nq)
    y = F(xs, us, p, dt)
    Jx, Ju = (np.array(v) for v in ca.Function("J", [xs, us], [ca.jacobian(y, xs), ca.jacobian(y, us)])(x0, u0))
    Fn = lambda x, u: RI.ode_rk4_numpy(_acc(model, st.p), x, u, dt)
    dirs = [np.concatenate([(st.M01 @ A.twist_matrix(xi))[:3].ravel(), np.zeros(x0.size - 12)]) for xi in np.eye(6)]
    dirs += list(np.eye(x0.size)[12:])
    e = 1e-6
    for d in dirs:
        fd = (Fn(x0 + e * d, u0) - Fn(x0 - e * d, u0)) / (2 * e)
        assert np.abs(Jx @ d - fd).max() < 1e-7 * max(1.0, np.abs(fd).max())
    for k in range(model.nq):
        d = np.eye(model.nq)[k]
        fd = (Fn(x0, u0 + e * d) - Fn(x0, u0 - e * d)) / (2 * e)
        assert np.abs(Ju[:, k] - fd).max() < 1e-9


# ------------------------------------------------------------------ the saved files, symbolic calls, map

@pytest.fixture(scope="module")
def loaded(gen, tmp_path_factory):
    d = tmp_path_factory.mktemp("casadi_audit")
    out = {}
    for name, data in gen.files.items():
        if name.endswith(".casadi"):
            (d / name).write_bytes(data if isinstance(data, bytes) else data.encode("ascii"))
            out[name[len(gen.model.name) + 1:-len(".casadi")]] = ca.Function.load(str(d / name))
    return out


def test_every_saved_function_equals_the_module(gen, fns, loaded):
    """Every .casadi file loads and gives, on random inputs, exactly the module's numbers."""
    assert set(loaded) == set(fns)
    rng = np.random.default_rng(105)
    st = reference.random_state(gen.model, rng, p_spread=0.2 if gen.model.n_params else 0.0)
    for name, f in fns.items():
        g = loaded[name]
        assert g.name_in() == f.name_in() and g.name_out() == f.name_out()
        args = [rng.normal(size=f.numel_in(i)) for i in range(f.n_in())]
        for arg, value in (("M01", st.M01.ravel()), ("dt", np.array([0.01])), ("p", _p(gen.model, st))):
            if arg in f.name_in():
                args[f.name_in().index(arg)] = value
        a, b = f.call(args), g.call(args)
        for u, v in zip(a, b):
            assert np.array_equal(_np(u), _np(v), equal_nan=True), name


def test_symbolic_calls_and_map(gen, fns, loaded):
    """F called on SX and MX symbols, mapped over many states (serially, in threads, and on
    an MX matrix of states as multiple shooting does) equals F called state by state, and
    the loaded file differentiates to the module's Jacobian."""
    model = gen.model
    rng = np.random.default_rng(106)
    p, dt, n = _p(model, reference.random_state(model, rng)), 0.01, 40
    F = fns["ode_rk4"]
    X = np.column_stack([_state_vector(reference.random_state(model, rng)) for _ in range(n)])
    U = rng.normal(size=(model.nq, n))
    loop = np.column_stack([_np(F(X[:, k], U[:, k], p, dt)) for k in range(n)])
    assert np.array_equal(np.array(F.map(n)(X, U, p, dt)), loop)
    assert np.array_equal(np.array(F.map(n, "thread", 2)(X, U, p, dt)), loop)
    Xs, Us = ca.MX.sym("X", X.shape[0], n), ca.MX.sym("U", model.nq, n)
    G = ca.Function("G", [Xs, Us], [F.map(n)(Xs, Us, p, dt)])
    assert np.array_equal(np.array(G(X, U)), loop)
    # every column of the map is the reference's F (not only F's own loop)
    st_p = p if model.n_params else None
    for k in range(0, n, 13):
        want = RI.ode_rk4_numpy(_acc(model, st_p), X[:, k], U[:, k], dt)
        assert rel(loop[:, k], want) < 1e-12
    x0 = X[:, 0]
    jac = {}
    for kind, fn in (("sx", loaded["ode_rk4"]), ("mx", F)):
        xs = (ca.SX if kind == "sx" else ca.MX).sym("x", x0.size)
        jac[kind] = np.array(ca.Function("J", [xs], [ca.jacobian(fn(xs, U[:, 0], p, dt), xs)])(x0))
    assert np.abs(jac["sx"] - jac["mx"]).max() < 1e-12 * max(1.0, np.abs(jac["mx"]).max())


# ------------------------------------------------------------------ determinism

@pytest.mark.slow
def test_generate_twice_gives_byte_identical_casadi_output(tmp_path):
    """spacegen generate, twice, in fresh processes with different hash seeds, of a model
    with parameters: the module and every .casadi file are byte-identical."""
    spacegen = Path(sys.executable).parent / "spacegen"
    outs = []
    for seed in ("1", "777"):
        out = tmp_path / seed
        res = subprocess.run([str(spacegen), "generate", str(DATA / "param_axes.toml"), "-o", str(out)],
                             env=dict(os.environ, PYTHONHASHSEED=seed), capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        outs.append({p.name: p.read_bytes() for p in sorted(out.iterdir()) if "casadi" in p.name})
    assert len(outs[0]) == 12 and outs[0] == outs[1]


# ------------------------------------------------------------------ the examples

def _example(script, *args, cwd):
    return subprocess.run([sys.executable, "-B", str(EXAMPLES / script), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ, PYTHONPATH=str(ROOT)))


@pytest.mark.parametrize("script", ["twisting_somersault.py", "ocp_multistart.py"])
@pytest.mark.parametrize("args, message", [
    (["--module", ".x"], "--module .x: cannot import it"),
    (["--module", ""], "--module : cannot import it"),
    (["--module", "badmod", "--module-dir", "broken"], "--module badmod: cannot import it"),
    (["--intervals", "abc"], "argument --intervals: invalid int value: 'abc'"),
    (["--no-such-option"], "unrecognized arguments: --no-such-option"),
])
def test_examples_refuse_bad_options_in_one_line(tmp_path, script, args, message):
    """A bad option is one ``<script>: error: ...`` line on stderr and exit status 2: no
    traceback (a relative or empty module name, a module that fails to import) and no usage
    block; the multi-start names itself, not the script it imports."""
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "badmod.py").write_text("def (\n")
    extra = ["--out", "s.csv"] if script == "ocp_multistart.py" else ["--quiet"]
    res = _example(script, *extra, *args, cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.startswith(f"{script}: error: ") and message in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and res.stdout == "", res.stderr
    assert not (tmp_path / "s.csv").exists()


def test_multistart_names_itself_in_its_errors(tmp_path):
    res = _example("ocp_multistart.py", "--out", "s.csv", "--starts", "0", cwd=tmp_path)
    assert res.returncode == 2 and res.stderr == "ocp_multistart.py: error: --starts 0: at least 1\n", res.stderr


def _ts():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import twisting_somersault as ts
    finally:
        sys.path.remove(str(EXAMPLES))
    return ts


@pytest.mark.slow
def test_the_somersault_solution_is_physical(tmp_path):
    """The default solve (30 intervals, 1 s), checked without the example's own arithmetic:
    the shooting defects and every constraint hold; the final trunk rotation is the identity
    and scipy's Y-X-Z angles, unwrapped, make one somersault and one twist; the angular
    momentum about the centre of mass (numeric reference, full 29-joint state) is conserved to
    the discretization error, and the linear momentum changes by m g T; the controls re-run
    through the C integrators (generator.simulate, 10 rk4 steps per interval) conserve it to
    1e-6 and land within 0.5 deg of the nodes' angles."""
    from scipy.spatial.transform import Rotation

    from generator import simulate as S

    ts = _ts()
    m = ts.load_module(str(ROOT / "generated" / "gymnast"), "gymnast_casadi")
    N, T = 30, 1.0
    Fr, idx, _ = ts.interval_map(m, N, T)
    sol = ts.solve(Fr, N, T)
    assert sol.success, sol.status
    X, U, dt = sol.X, sol.U, T / N
    up = np.array([ts.OVERHEAD[c] for c in ts.CONTROLLED])
    # constraints, recomputed
    assert max(np.abs(_np(Fr(X[:, k], U[:, k])) - X[:, k + 1]).max() for k in range(N)) < 1e-8
    x0 = np.r_[np.eye(4)[:3].ravel(), 0, sol.w0, 0, 0, 0, ts.TAKEOFF_VZ, up, 0, 0]
    assert np.abs(X[:, 0] - x0).max() < 1e-12
    assert np.abs(X[18:20, -1] - up).max() < 1e-8 and np.abs(X[20:22, -1]).max() < 1e-8
    for k, c in enumerate(ts.CONTROLLED):
        lo, hi = ts.BOUNDS[c]
        assert lo - 1e-6 <= X[18 + k].min() and X[18 + k].max() <= hi + 1e-6
    assert np.abs(U).max() <= 500 + 1e-6
    assert sol.objective == pytest.approx(np.sum(U * U) * dt, rel=1e-9)
    # the rotation: one somersault (about y) and one twist (about z), no final tilt
    R = np.stack([X[:12, k].reshape(3, 4)[:, :3] for k in range(N + 1)])
    assert np.abs(R[-1] - np.eye(3)).max() < 1e-7
    assert max(np.abs(r.T @ r - np.eye(3)).max() for r in R) < 1e-10
    som, tilt, twist = np.degrees(np.unwrap(Rotation.from_matrix(R).as_euler("YXZ"), axis=0)).T
    assert abs(som[-1] - 360) < 1e-5 and abs(twist[-1] - 360) < 1e-5 and abs(tilt[-1]) < 1e-5
    assert np.abs(np.diff(som)).max() < 180 and np.abs(np.diff(twist)).max() < 180  # unwrap is meaningful
    assert np.allclose(sol.angles, np.column_stack([som, tilt, twist]), atol=1e-6)
    # momenta at the nodes, from the reference with every joint
    gen = generated("gymnast")
    model = gen.model
    h, p_lin = [], []
    for k in range(N + 1):
        q, qd = np.zeros(model.nq), np.zeros(model.nq)
        q[idx], qd[idx] = X[18:20, k], X[20:22, k]
        M = np.eye(4)
        M[:3] = X[:12, k].reshape(3, 4)
        r = reference.evaluate(model, reference.State(M, X[12:18, k], q, qd, np.zeros(model.nq)))
        h.append(r.h_com)
        p_lin.append(r.p_lin)
    h, p_lin = np.array(h), np.array(p_lin)
    # take-off about the lateral axis only, arms symmetric: h(0) along y
    assert np.linalg.norm(h[0]) > 50 and np.abs(h[0, [0, 2]]).max() < 1e-9 * np.linalg.norm(h[0])
    assert np.abs(h - h[0]).max() < 5e-3 * np.linalg.norm(h[0])   # rk4 over 1/30 s: ~2e-3
    g = np.array([0.0, 0.0, -9.81])
    assert np.abs((p_lin[-1] - p_lin[0]) / r.mass - g * T).max() < 2e-3
    # the C re-run of the optimal controls
    ts.write_motion(tmp_path / "m.csv", list(m.COORDINATE_NAMES), idx, up, U, dt, 10)
    motion = S.read_motion(tmp_path / "m.csv", model)
    traj = S.simulate(model, motion, W01=[0, sol.w0, 0, 0, 0, ts.TAKEOFF_VZ], files=gen.files)
    assert len(traj.t) == 10 * N + 1
    assert S.momentum_drift(traj).max() < 1e-6
    assert np.abs(traj.h[0] - h[0]).max() < 1e-9 * np.linalg.norm(h[0])
    c = np.degrees(np.unwrap(Rotation.from_matrix(traj.M01[:, :3, :3]).as_euler("YXZ"), axis=0))
    assert np.abs(c[::10] - np.column_stack([som, tilt, twist])).max() < 0.5


@pytest.mark.parametrize("a, b", [(0.5, 1), (0, "1"), (None, 0)])
def test_a_body_index_that_is_not_an_integer_is_a_clear_error(a, b):
    """isa and acc_centre take body indices: 0.5 passed the range check and failed inside
    casadi (NotImplementedError, SX_get)."""
    gen = generated("two_link")
    mod = emit_casadi.load_module(gen.files["two_link_casadi.py"], "two_link_index_audit")
    for make in (mod.isa, mod.acc_centre):
        with pytest.raises(ValueError, match="body indices must be integers"):
            make(a, b)
    assert mod.isa(np.int64(0), np.int64(1)).n_in() == 3


def test_acc_centre_of_a_singular_g_is_not_found_even_with_cond_max_infinite():
    """A body against itself: G = 0, cond = inf, and inf <= inf made it 'found' (as in the C)."""
    gen = generated("two_link")
    mod = emit_casadi.load_module(gen.files["two_link_casadi.py"], "two_link_singular_audit")
    f = mod.acc_centre(0, 0, float("inf"))
    st = reference.random_state(gen.model, np.random.default_rng(3))
    found, P, cond = f(st.q, st.qd, st.qdd, np.zeros(0))
    assert int(found) == 0 and np.isnan(np.asarray(P)).all() and np.isinf(float(cond))
