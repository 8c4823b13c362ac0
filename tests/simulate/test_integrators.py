"""The integrators: C against numpy (scipy expm, SVD) and CasADi, physics of free
flight, convergence orders, orthonormality, and clean compilation."""

import shutil

import numpy as np
import pytest

from generator import algebra as A
from generator import build, reference, registry
from generator.emit import casadi as emit_casadi
from generator.simulate import integrators as I
from tests import cbuild
from tests.conftest import DATA, generated, model_params

MODELS = model_params("two_link", "gymnast", "random:3:8:pg")


@pytest.fixture(scope="module", params=MODELS)
def gen(request):
    return generated(request.param)


@pytest.fixture(scope="module")
def lib(gen):
    return build.load_with_integrators(gen.model, gen.files)


@pytest.fixture(scope="module")
def cas(gen):
    return emit_casadi.load_module(gen.files[f"{gen.model.name}_casadi.py"]).functions()


def sinusoids(model, seed, amp=(0.2, 0.6), freq=(2.0, 8.0)):
    """Smooth analytic limb motion: every coordinate a sinusoid; exact q, qd, qdd at any t."""
    rng = np.random.default_rng(seed)
    nq = model.nq
    A, w, ph = rng.uniform(*amp, nq), rng.uniform(*freq, nq), rng.uniform(0, 2 * np.pi, nq)

    def limb(t):
        t = np.asarray(t, float)[:, None]
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        return np.stack([A * s, A * w * c, -A * w * w * s], axis=1)
    return limb


def samples(limb, n, dt, t0=0.0):
    """(n, 3, 3, nq): per step the samples at t, t + dt/2, t + dt (the C loop's layout)."""
    return I.step_samples(lambda t, side: limb(t), n, dt, t0)


def acc_of(model, p):
    return lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd, p)


def test_steps_agree_with_numpy(gen, lib):
    """C steps against the numpy versions (scipy's expm, numpy's SVD), at random states."""
    model = gen.model
    _, ci = lib
    rng = np.random.default_rng(21)
    for _ in range(5):
        st = reference.random_state(model, rng, p_spread=0.2)
        p = st.p if model.n_params else None
        acc = acc_of(model, st.p)
        dt = 0.02
        l0 = (st.q, st.qd, st.qdd)
        Mc, Wc = ci.step("taylor2", st.M01, st.W01, np.concatenate(l0), dt, p)
        Mn, Wn = I.taylor2_step_numpy(acc, st.M01, st.W01, l0, dt)
        assert np.abs(Mc - Mn).max() < 1e-12 and np.abs(Wc - Wn).max() < 1e-12 * max(1, np.abs(Wn).max())
        ls = [(st.q + s * st.qd + 0.5 * s * s * st.qdd, st.qd + s * st.qdd, st.qdd) for s in (0, dt / 2, dt)]
        Mc, Wc = ci.step("rk4", st.M01, st.W01, np.concatenate([np.concatenate(l) for l in ls]), dt, p)
        Mn, Wn = I.rk4_step_numpy(acc, st.M01, st.W01, ls, dt)
        assert np.abs(Mc - Mn).max() < 1e-12 and np.abs(Wc - Wn).max() < 1e-12 * max(1, np.abs(Wn).max())
        # F is the rk4 step over the constant-acceleration limb motion
        x = np.concatenate([st.M01[:3].ravel(), st.W01, st.q, st.qd])
        xn = ci.ode_rk4(x, st.qdd, dt, p)
        assert np.abs(xn[:12] - Mc[:3].ravel()).max() < 1e-15 and np.abs(xn[12:18] - Wc).max() < 1e-13
        assert np.allclose(xn[18:], np.concatenate(ls[2][:2]), rtol=0, atol=1e-14)
        # f: xdot = (M W, W', qd, u)
        xd = ci.ode(x, st.qdd, p)
        Md = st.M01 @ A.twist_matrix(st.W01)
        assert np.abs(xd[:12] - Md[:3].ravel()).max() < 1e-12
        assert np.abs(xd[12:18] - acc(st.M01, st.W01, st.q, st.qd, st.qdd)).max() < 1e-10 * max(1, np.abs(xd[12:18]).max())
        assert np.array_equal(xd[18:], np.concatenate([st.qd, st.qdd]))


def test_casadi_integrators_agree_with_c(gen, lib, cas):
    model = gen.model
    _, ci = lib
    rng = np.random.default_rng(22)
    for _ in range(5):
        st = reference.random_state(model, rng, p_spread=0.2)
        p = st.p if model.n_params else None
        pa = st.p if model.n_params else np.zeros(0)
        dt = 0.02
        l1 = np.concatenate([st.q, st.qd, st.qdd])
        l3 = np.concatenate([l1 + rng.normal(scale=1e-2, size=l1.size) for _ in range(3)])
        for method, limb in (("taylor2", l1), ("rk4", l3)):
            Mc, Wc = ci.step(method, st.M01, st.W01, limb, dt, p)
            Mk, Wk = cas[f"{method}_step"](st.M01.ravel(), st.W01, limb, pa, dt)
            assert np.abs(np.array(Mk).ravel() - Mc.ravel()).max() < 1e-12
            assert np.abs(np.array(Wk).ravel() - Wc).max() < 1e-12 * max(1, np.abs(Wc).max())
        x = np.concatenate([st.M01[:3].ravel(), st.W01, st.q, st.qd])
        xd = ci.ode(x, st.qdd, p)
        assert np.abs(np.array(cas["ode"](x, st.qdd, pa)).ravel() - xd).max() < 1e-12 * max(1, np.abs(xd).max())
        xn = ci.ode_rk4(x, st.qdd, dt, p)
        assert np.abs(np.array(cas["ode_rk4"](x, st.qdd, pa, dt)).ravel() - xn).max() < 1e-12 * max(1, np.abs(xn).max())
    assert cas["ode"].name_in() == ["x", "u", "p"] and cas["ode"].name_out() == ["xdot"]
    assert cas["ode_rk4"].name_in() == ["x", "u", "p", "dt"] and cas["ode_rk4"].name_out() == ["x_next"]
    assert cas["ode_rk4"].size1_in(0) == 18 + 2 * model.nq == registry.nx(model)


@pytest.mark.slow
def test_taylor2_c_and_casadi_same_trajectory():
    """The same limb motion, taylor2 through C (the loop in C) and through CasADi step by step."""
    gen = generated("gymnast")
    model = gen.model
    _, ci = build.load_with_integrators(model, gen.files)
    step = emit_casadi.load_module(gen.files["gymnast_casadi.py"]).taylor2_step()
    n, dt = 200, 1e-3
    L = samples(sinusoids(model, 7), n, dt)
    W0 = np.array([0.3, 5.0, 0.8, 0.2, 0.1, 3.5])
    M0 = np.eye(4)
    M0[:3, 3] = [0.1, -0.2, 1.0]
    rows, _, _ = ci.simulate("taylor2", M0, W0, L, dt)
    M, W = M0.ravel(), W0
    worst = 0.0
    for k in range(n):
        M, W = step(M, W, L[k, 0].ravel(), np.zeros(0), dt)
        worst = max(worst, np.abs(np.array(M).ravel()[:12] - rows[k + 1, :12]).max(),
                    np.abs(np.array(W).ravel() - rows[k + 1, 12:18]).max() / np.abs(W0).max())
    assert worst < 1e-12, worst


def free_flight(model, method, T, dt, seed=1):
    gen = generated(model) if isinstance(model, str) else model
    m = gen.model
    _, ci = build.load_with_integrators(m, gen.files)
    n = int(round(T / dt))
    L = samples(sinusoids(m, seed), n, dt)
    W0 = np.array([0.5, 6.0, 1.0, 0.3, 0.2, 4.0])
    M0 = reference.random_state(m, np.random.default_rng(seed)).M01
    rows, _, _ = ci.simulate(method, M0, W0, L, dt)
    return m, M0, W0, L, rows


@pytest.mark.slow
def test_free_flight_gymnast_rk4():
    """All 29 joints moving: the centre of mass on its parabola, the angular momentum about it
    constant (relative drift per second of flight below 1e-9)."""
    T, dt = 1.0, 1e-3
    m, M0, W0, L, rows = free_flight("gymnast", "rk4", T, dt)
    assert m.nq == 29
    r0 = reference.evaluate(m, reference.State(M0, W0, *L[0, 0]))
    t = dt * np.arange(len(rows))
    g = np.asarray(m.gravity, float)
    parabola = r0.com + np.outer(t, r0.com_vel) + 0.5 * np.outer(t * t, g)
    com, h = rows[:, 18:21], rows[:, 21:24]
    assert np.abs(com[0] - r0.com).max() < 1e-12
    assert np.abs(h[0] - r0.h_com).max() < 1e-12 * np.linalg.norm(r0.h_com)
    assert np.abs(com - parabola).max() < 1e-8
    drift = np.linalg.norm(h - r0.h_com, axis=1).max() / np.linalg.norm(r0.h_com)
    assert drift / T < 1e-9, drift
    # the limbs really moved the trunk: its twist is far from a rigid body's
    assert np.abs(rows[:, 12:15] - rows[0, 12:15]).max() > 0.5


@pytest.mark.slow
def test_taylor2_does_not_keep_momentum():
    """Seed's scheme: the momentum drifts at O(dt) (docs/math.md: it does not keep momentum exactly)."""
    m, M0, W0, L, rows = free_flight("gymnast", "taylor2", 0.3, 1e-3)
    h = rows[:, 21:24]
    drift = np.linalg.norm(h - h[0], axis=1).max() / np.linalg.norm(h[0])
    assert 1e-6 < drift < 1e-1


def _errors(ci, model, method, T, ns, ref_n, seed=3):
    limb = sinusoids(model, seed)
    W0 = np.array([0.4, 4.0, 1.5, 0.3, 0.2, 3.0])

    def final(n):
        _, M, W = ci.simulate(method if n != ref_n else "rk4", np.eye(4), W0, samples(limb, n, T / n), T / n)
        return np.concatenate([M[:3].ravel(), W])
    ref = final(ref_n)
    return np.array([np.abs(final(n) - ref).max() for n in ns])


@pytest.mark.parametrize("name", model_params("two_link", "gymnast"))
def test_convergence_orders(name):
    """Slope of log error against log dt, against a fine rk4 reference: rk4 four; taylor2 one
    (its W <- W + W' dt is an Euler step, so the scheme is first order globally)."""
    gen = generated(name)
    _, ci = build.load_with_integrators(gen.model, gen.files)
    T = 0.5
    ns = np.array([25, 50, 100, 200])
    e = _errors(ci, gen.model, "rk4", T, ns, 6400)
    slope = np.polyfit(np.log(T / ns), np.log(e), 1)[0]
    assert 3.7 < slope < 4.3, (slope, e)
    ns2 = np.array([200, 400, 800, 1600])
    e2 = _errors(ci, gen.model, "taylor2", T, ns2, 6400)
    slope2 = np.polyfit(np.log(T / ns2), np.log(e2), 1)[0]
    assert 0.85 < slope2 < 1.15, (slope2, e2)


@pytest.mark.slow
def test_taylor2_local_orders():
    """One step from exact data: the pose update (1 + W dt + H dt^2/2) is second order (local
    error dt^3), the twist update first order (local error dt^2); rk4's local error is dt^5."""
    gen = generated("gymnast")
    model = gen.model
    _, ci = build.load_with_integrators(model, gen.files)
    limb = sinusoids(model, 4)
    M0, W0 = np.eye(4), np.array([0.4, 4.0, 1.5, 0.3, 0.2, 3.0])
    hs = np.array([0.04, 0.02, 0.01, 0.005])
    eM, eW, e4 = [], [], []
    for h in hs:
        _, Mr, Wr = ci.simulate("rk4", M0, W0, samples(limb, 64, h / 64), h / 64)
        M, W = ci.step("taylor2", M0, W0, limb([0.0]).ravel(), h)
        eM.append(np.abs(M - Mr).max())
        eW.append(np.abs(W - Wr).max())
        M4, W4 = ci.step("rk4", M0, W0, limb([0.0, h / 2, h]).ravel(), h)
        e4.append(max(np.abs(M4 - Mr).max(), np.abs(W4 - Wr).max()))
    sM = np.polyfit(np.log(hs), np.log(eM), 1)[0]
    sW = np.polyfit(np.log(hs), np.log(eW), 1)[0]
    s4 = np.polyfit(np.log(hs), np.log(e4), 1)[0]
    assert 2.7 < sM < 3.3 and 1.8 < sW < 2.2 and 4.6 < s4 < 5.4, (sM, sW, s4)


def test_rk4_keeps_rotation_orthonormal():
    """200 000 rk4 steps of a fast-spinning, tumbling two_link: R^T R = 1 within 1e-12."""
    gen = generated("two_link")
    _, ci = build.load_with_integrators(gen.model, gen.files)
    n, dt = 200_000, 1e-3
    L = samples(sinusoids(gen.model, 9, amp=(1.0, 1.5), freq=(5, 6)), n, dt)
    rows, M, _ = ci.simulate("rk4", np.eye(4), np.array([3.0, -7.0, 11.0, 0.5, 0.1, 2.0]), L, dt)
    R = rows[:, :12].reshape(-1, 3, 4)[:, :, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
    assert err < 1e-12, err


def test_simulate_rejects_bad_arguments(lib):
    _, ci = lib
    from generator.errors import SpacegenError
    nq = ci.model.nq
    with pytest.raises(SpacegenError, match="unknown method"):
        ci.simulate("euler", np.eye(4), np.zeros(6), np.zeros((3, 3, 3, nq)), 0.01)
    for shape in ((0, 3, 3, nq), (5, 3, nq), (2, 2, 3, nq)):
        with pytest.raises(SpacegenError, match="shape"):
            ci.simulate("rk4", np.eye(4), np.zeros(6), np.zeros(shape), 0.01)


@pytest.mark.parametrize("cc", cbuild.COMPILERS)
def test_integrators_compile_cleanly(gen, cc, tmp_path):
    cbuild.require(cc)
    name = gen.model.name
    cbuild.write_sources(gen.files, tmp_path)
    for opt in ("-O0", "-O2"):
        cbuild.compile_clean(cc, [tmp_path / f"{name}_integrators.c"], opt, out=tmp_path / "x.o")
    if shutil.which("g++") and cc == "gcc":
        cbuild.compile_cpp(tmp_path, f'#include "{name}_integrators.h"\nint main() {{ return 0; }}\n')


DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "{name}_integrators.h"
#define NQ1 ({P}_NQ > 0 ? {P}_NQ : 1)
#define NP1 ({P}_NP > 0 ? {P}_NP : 1)
int main(void)
{{
    const long n = 40;
    double M[16] = {{1, 0, 0, 0.1, 0, 1, 0, 0.2, 0, 0, 1, 0.3, 0, 0, 0, 1}};
    double W[6] = {{0.3, 4.0, 0.7, 0.1, 0.2, 3.0}}, Mn[16], Wn[6];
    double *limb = malloc(sizeof(double) * (size_t)n * 9 * NQ1);
    double *out = malloc(sizeof(double) * (size_t)(n + 1) * {P}_SIM_COLUMNS);
    double *x = malloc(sizeof(double) * {P}_NX), *xn = malloc(sizeof(double) * {P}_NX);
    double *u = malloc(sizeof(double) * NQ1), *p = malloc(sizeof(double) * NP1);
    long k;
    int j, method;
    if (!limb || !out || !x || !xn || !u || !p) return 1;
    p[0] = 0.0;
    u[0] = 0.0;
{defaults}
    for (k = 0; k < n * 9 * {P}_NQ; k++) limb[k] = 0.01 * (double)(k % 17);
    for (j = 0; j < {P}_NQ; j++) u[j] = 0.5;
    {name}_taylor2_step(M, W, limb, p, 0.01, Mn, Wn);
    {name}_rk4_step(M, W, limb, p, 0.01, Mn, Wn);
    for (j = 0; j < 12; j++) x[j] = M[j];
    for (j = 0; j < 6; j++) x[12 + j] = W[j];
    for (j = 0; j < 2 * {P}_NQ; j++) x[18 + j] = 0.1;
    {name}_ode(x, u, p, xn);
    {name}_ode_rk4(x, u, p, 0.01, xn);
    for (method = 0; method < 2; method++) {{
        if ({name}_simulate(method, n, 0.01, limb, p, M, W, out) != 0) return 2;
    }}
    if ({name}_simulate(7, n, 0.01, limb, p, M, W, out) != -1) return 3;
    if ({name}_simulate(1, 0, 0.01, limb, p, M, W, out) != -1) return 4;
    printf("%.17g %.17g %.17g\n", out[n * {P}_SIM_COLUMNS], xn[0], Wn[0]);
    free(limb); free(out); free(x); free(xn); free(u); free(p);
    return 0;
}}
"""


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two_link", "random:3:8:pg"])
def test_sanitizers(name, tmp_path):
    """Every integrator function under AddressSanitizer and UBSan (the C does not depend on
    the model's size; the random model has parameters)."""
    gen = generated(name)
    model = gen.model
    name, P = model.name, model.name.upper()
    cbuild.write_sources(gen.files, tmp_path)
    defaults = "".join(f"    p[{k}] = {float(v)!r};\n" for k, v in enumerate(model.default_parameters()))
    (tmp_path / "drv.c").write_text(DRIVER.format(name=name, P=P, defaults=defaults))
    exe = cbuild.compile_clean("gcc", [tmp_path / f"{name}.c", tmp_path / f"{name}_integrators.c", tmp_path / "drv.c"],
                               "-O1", "-g", *cbuild.ASAN_UBSAN, out=tmp_path / "drv", link=True)
    out = cbuild.run_sanitized(exe)
    assert np.isfinite(np.array(out.split(), float)).all()


def test_casadi_F_is_differentiable_at_rest():
    """At a zero twist the SE(3) exponential takes its series branch; the closed form is
    evaluated at a safe angle, so the derivatives IPOPT needs are finite and right."""
    import casadi as ca
    gen = generated("two_link")
    F = emit_casadi.load_module(gen.files["two_link_casadi.py"]).functions()["ode_rk4"]
    nx = registry.nx(gen.model)
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", 1)
    y = F(x, u, ca.DM.zeros(0), 0.01)
    J = ca.Function("J", [x, u], [ca.jacobian(y, x), ca.hessian(ca.sumsqr(y), x)[0]])
    x0 = np.r_[np.eye(4)[:3].ravel(), np.zeros(6), 0.3, 0.0]
    jac, hess = (np.array(v) for v in J(x0, [0.0]))
    assert np.isfinite(jac).all() and np.isfinite(hess).all()
    f = lambda xx: np.array(F(xx, [0.0], np.zeros(0), 0.01)).ravel()
    e = 1e-6
    fd = np.column_stack([(f(x0 + e * d) - f(x0 - e * d)) / (2 * e) for d in np.eye(nx)])
    assert np.abs(fd - jac).max() < 1e-8


@pytest.mark.slow
@pytest.mark.parametrize("cc", cbuild.COMPILERS)
def test_model_without_joints_compiles_cleanly(cc, tmp_path):
    """nq = 0: the strict build at every optimisation level (gcc -O2 once warned of an
    uninitialised limb array)."""
    cbuild.require(cc)
    g = generated(str(DATA / "no_joints.toml"))
    assert g.model.nq == 0
    cbuild.write_sources(g.files, tmp_path)
    for src in ("no_joints.c", "no_joints_integrators.c"):
        for opt in ("-O0", "-O1", "-O2", "-O3", "-Os"):
            cbuild.compile_clean(cc, [tmp_path / src], opt, out=tmp_path / "x.o")


def test_simulate_refuses_a_step_that_is_not_positive(lib, gen):
    """The C simulate returns -1 (and the Python wrapper raises) for dt <= 0, NaN or inf."""
    from generator.errors import SpacegenError

    nq = gen.model.nq
    limb = np.zeros((4, 3, 3, nq))
    for dt in (0.0, -0.01, float("nan"), float("inf")):
        with pytest.raises(SpacegenError, match="simulate refused the call \\(-1\\): dt must be positive"):
            lib[1].simulate("rk4", np.eye(4), np.zeros(6), limb, dt)


def test_headers_keep_a_users_restrict_macro_in_cpp(gen, tmp_path):
    if not shutil.which("g++"):
        pytest.skip("g++ is not installed")
    name = gen.model.name
    cbuild.write_sources(gen.files, tmp_path, (".h",))
    cbuild.compile_cpp(tmp_path, f'#define restrict __restrict__\n#include "{name}_integrators.h"\n#include "{name}.h"\n'
                       "int f(double *restrict a) { return a != 0; }\nint main() { return 0; }\n", "-pedantic")


NULL_LIMB_DRIVER = r"""
#include <stdio.h>
#include <string.h>
#include "{name}_integrators.h"
/* nq = 0 and np = 0: every integrator function with limb, u and p NULL (what the ctypes
 * binding passes for empty arrays), then again with valid pointers; the results must match. */
static void run(const double *limb, const double *u, double *res)
{{
    double M[16] = {{0.6, -0.8, 0, 0.1, 0.8, 0.6, 0, 0.2, 0, 0, 1, 0.3, 0, 0, 0, 1}};
    double W[6] = {{0.3, 4.0, 0.7, 0.1, 0.2, 3.0}}, x[{P}_NX], out[(3 + 1) * {P}_SIM_COLUMNS];
    int j, method;
    {name}_taylor2_step(M, W, limb, NULL, 0.01, res, res + 16);
    {name}_rk4_step(M, W, limb, NULL, 0.01, res + 22, res + 38);
    for (j = 0; j < 12; j++) x[j] = M[j];
    for (j = 0; j < 6; j++) x[12 + j] = W[j];
    {name}_ode(x, u, NULL, res + 44);
    {name}_ode_rk4(x, u, NULL, 0.01, res + 44 + {P}_NX);
    for (method = 0; method < 2; method++) {{
        double Ms[16], Ws[6];
        memcpy(Ms, M, sizeof Ms);
        memcpy(Ws, W, sizeof Ws);
        if ({name}_simulate(method, 3, 0.01, limb, NULL, Ms, Ws, out) != 0) {{
            res[0] = -1.0;
            return;
        }}
        memcpy(res + 44 + 2 * {P}_NX + method * sizeof out / sizeof out[0], out, sizeof out);
    }}
}}
#define NRES (44 + 2 * {P}_NX + 2 * 4 * {P}_SIM_COLUMNS)
int main(void)
{{
    double a[NRES], b[NRES], dummy[1] = {{0.0}};
    int k;
    run(NULL, NULL, a);
    run(dummy, dummy, b);
    if (memcmp(a, b, sizeof a) != 0) return 5;
    for (k = 0; k < 44; k++) printf("%.17g\n", a[k]);
    return 0;
}}
"""

NULL_PLUS_ZERO = r"""
#include <stddef.h>
#include <stdio.h>
static const double *at(const double *l, size_t k) { return l + k; }
int main(int argc, char **argv)
{
    const double *volatile z = NULL;
    (void)argv;
    printf("%d\n", at(z, (size_t)(argc - 1)) == NULL);
    return 0;
}
"""


@pytest.mark.slow
@pytest.mark.parametrize("cc", cbuild.COMPILERS)
def test_model_without_joints_null_limb_is_clean_under_ubsan(cc, tmp_path):
    """nq = 0: every integrator function called with limb (and u, p) NULL, as the ctypes binding
    passes empty arrays, under -fsanitize=undefined -fno-sanitize-recover=all.  No pointer
    arithmetic on NULL (clang reports even NULL + 0), the same results as with valid pointers,
    and the steps equal the numpy ones."""
    cbuild.require(cc)
    env = {"UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    # the sanitizer runtime: skip only if the compiler cannot build and run with it at all
    (tmp_path / "probe.c").write_text(NULL_PLUS_ZERO)
    res = cbuild.try_build(cc, tmp_path / "probe.c", tmp_path / "probe", "-O1", *cbuild.UBSAN)
    if res.returncode != 0:
        pytest.skip(f"{cc} cannot build with -fsanitize=undefined here: {res.stderr.strip()[:300]}")
    probe = cbuild.run(tmp_path / "probe", env=env)
    if cc == "clang":  # the check this test is about is live (gcc 12's UBSan does not do NULL + 0)
        assert probe.returncode != 0 and "applying zero offset to null pointer" in probe.stderr, probe.stderr
    g = generated(str(DATA / "no_joints.toml"))
    model = g.model
    assert model.nq == 0 and model.n_params == 0
    name, P = model.name, model.name.upper()
    cbuild.write_sources(g.files, tmp_path)
    (tmp_path / "drv.c").write_text(NULL_LIMB_DRIVER.format(name=name, P=P))
    M0 = np.array([[0.6, -0.8, 0, 0.1], [0.8, 0.6, 0, 0.2], [0, 0, 1, 0.3], [0, 0, 0, 1]])
    W0 = np.array([0.3, 4.0, 0.7, 0.1, 0.2, 3.0])
    acc = acc_of(model, None)
    e = np.zeros(0)
    Mt, Wt = I.taylor2_step_numpy(acc, M0, W0, (e, e, e), 0.01)
    Mr, Wr = I.rk4_step_numpy(acc, M0, W0, [(e, e, e)] * 3, 0.01)
    for opt in ("-O0", "-O2"):
        exe = cbuild.compile_clean(cc, [tmp_path / f"{name}.c", tmp_path / f"{name}_integrators.c", tmp_path / "drv.c"],
                                   opt, "-g", *cbuild.UBSAN, out=tmp_path / f"drv{opt}", link=True)
        v = np.array(cbuild.run_sanitized(exe, env=env).split(), float)
        assert v.size == 44
        assert np.abs(v[:16] - Mt.ravel()).max() < 1e-12 and np.abs(v[16:22] - Wt).max() < 1e-12 * np.abs(Wt).max()
        assert np.abs(v[22:38] - Mr.ravel()).max() < 1e-12 and np.abs(v[38:44] - Wr).max() < 1e-12 * np.abs(Wr).max()


def test_taylor2_c_and_casadi_agree_at_one_radian_per_step(gen, lib, cas):
    """At steps that turn the trunk by 1 rad (docs/simulate.md), the CasADi polar factor's 4
    fixed Newton iterations have converged: C and CasADi taylor2 steps agree to rounding, and
    both with the SVD's U V^T, at random tumbling states with the joints moving."""
    model = gen.model
    _, ci = lib
    rng = np.random.default_rng(23)
    dt = 0.01
    for _ in range(8):
        st = reference.random_state(model, rng, p_spread=0.2)
        p = st.p if model.n_params else None
        pa = st.p if model.n_params else np.zeros(0)
        axis = rng.normal(size=3)
        W = st.W01.copy()
        W[:3] = axis / np.linalg.norm(axis) * 1.0 / dt  # |w| dt = 1 rad
        limb = np.concatenate([st.q, st.qd, st.qdd])
        Mc, Wc = ci.step("taylor2", st.M01, W, limb, dt, p)
        Mk, Wk = cas["taylor2_step"](st.M01.ravel(), W, limb, pa, dt)
        Mn, _ = I.taylor2_step_numpy(acc_of(model, st.p), st.M01, W, (st.q, st.qd, st.qdd), dt)
        assert np.abs(np.array(Mk).ravel() - Mc.ravel()).max() < 1e-14
        assert np.abs(np.array(Wk).ravel() - Wc).max() < 1e-14 * np.abs(Wc).max()
        assert np.abs(Mc - Mn).max() < 1e-13 and np.abs(np.array(Mk).reshape(4, 4) - Mn).max() < 1e-13


def _newton_polar_error(theta, iterations):
    """Pure spin by theta rad about a unit axis (W' = 0): the rotation block of dm is
    1 + theta K + theta^2 K^2 / 2, with singular values 1 and s = sqrt(1 + theta^4 / 4) (twice),
    a scaled rotation by phi = atan2(theta, 1 - theta^2 / 2) across the axis.  Newton's
    iteration maps each singular value to (s + 1/s)/2, so after n iterations the largest
    entry of the error against U V^T is (s_n - 1) max(|cos phi|, |sin phi|)."""
    s = np.sqrt(1 + theta ** 4 / 4)
    for _ in range(iterations):
        s = 0.5 * (s + 1 / s)
    phi = np.arctan2(theta, 1 - theta * theta / 2)
    return (s - 1) * max(abs(np.cos(phi)), abs(np.sin(phi)))


def test_taylor2_polar_factor_error_at_large_steps():
    """The sizes docs/simulate.md gives: two_link spun about its z axis (a principal axis, so
    W' = 0) by theta rad per step.  CasADi (4 fixed iterations) is off the SVD by rounding at
    1.2 rad, 1.5e-11 at 1.5, 3.7e-7 at 2, 1.3e-3 at 3, 0.38 at 6 and 1.1 at 8; the C (at most
    8 iterations) is at rounding up to 5 rad, 8.5e-13 off at 6 and 2.2e-7 at 8.  Each is also
    checked against the closed form of Newton's iteration on the singular values."""
    gen = generated("two_link")
    model = gen.model
    _, ci = build.load_with_integrators(model, gen.files)
    step = emit_casadi.load_module(gen.files["two_link_casadi.py"]).taylor2_step()
    acc = acc_of(model, None)
    dt = 0.01
    L = np.zeros(3 * model.nq)
    z = np.zeros(model.nq)
    documented = {"casadi": {1.5: 1.5e-11, 2.0: 3.7e-7, 3.0: 1.3e-3, 6.0: 0.38, 8.0: 1.1},
                  "c": {6.0: 8.5e-13, 8.0: 2.2e-7}}
    for theta in (0.5, 1.0, 1.2, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0):
        W = np.array([0.0, 0.0, theta / dt, 0.0, 0.0, 0.0])
        assert np.abs(acc(np.eye(4), W, z, z, z)[:3]).max() < 1e-12 * (theta / dt) ** 2
        Mn, _ = I.taylor2_step_numpy(acc, np.eye(4), W, (z, z, z), dt)
        Mc, _ = ci.step("taylor2", np.eye(4), W, L, dt)
        Mk = np.array(step(np.eye(4).ravel(), W, L, np.zeros(0), dt)[0]).reshape(4, 4)
        for who, M, n in (("c", Mc, 8), ("casadi", Mk, 4)):
            err = np.abs(M[:3, :3] - Mn[:3, :3]).max()
            pred = _newton_polar_error(theta, n)
            if pred < 1e-15:
                assert err < 2e-15, (who, theta, err)
            else:
                assert abs(err - pred) < 0.01 * pred, (who, theta, err, pred)
            if theta in documented[who]:
                assert abs(err - documented[who][theta]) < 0.05 * documented[who][theta], (who, theta, err)
