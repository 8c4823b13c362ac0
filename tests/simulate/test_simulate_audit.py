"""The Python simulation API and the integrator binding under bad and awkward input:
parameter vectors against the model's rules, the take-off arguments' types and shapes,
simulate_many against one flight at a time and against the numeric reference, and the
angular momentum that flight conserves.

Every expected value comes from an independent source: the numeric reference
(generator.reference, generator.reference_integrators), separate calls, or an invariant."""

import numpy as np
import pytest

from generator import build, reference
from generator import simulate as S
from generator.errors import SpacegenError
from generator.model import load_model_text
from generator.reference_integrators import simulate_numpy
from generator.simulate import flight as F
from generator.simulate.integrators import step_samples
from tests.conftest import DATA, generated

DT = 0.02


@pytest.fixture(scope="module")
def param():
    """random:3:8:pg: three parameters, the masses of bodies b1, b4 and b7; gravity."""
    gen = generated("random:3:8:pg")
    return gen, build.load_with_integrators(gen.model, gen.files)[1]


@pytest.fixture(scope="module")
def two_link():
    gen = generated("two_link")
    return gen, build.load_with_integrators(gen.model, gen.files)[1]


def sinusoid_motion(model, seed: int, duration: float = 0.2, t0: float = 0.0):
    rng = np.random.default_rng(seed)
    t = t0 + np.linspace(0.0, duration, 21)
    amp, w = rng.uniform(0.1, 0.5, model.nq), rng.uniform(2.0, 6.0, model.nq)
    return S.motion_from_arrays(model, t, amp * np.sin(np.outer(t - t0, w)))


W0 = np.array([0.3, 1.0, 0.2, 0.0, 0.0, 1.0])


def with_value(model, name: str, x: float) -> np.ndarray:
    p = model.default_parameters().copy()
    p[model.parameter_names.index(name)] = x
    return p


# ---------------------------------------------------------------- parameter rules

def test_a_negative_mass_is_refused_by_simulate(param):
    gen, ci = param
    model = gen.model
    bad = with_value(model, "m_b1", -1.0)
    with pytest.raises(SpacegenError, match=r"p: body 'b1', field 'mass': must be positive"):
        S.simulate(model, sinusoid_motion(model, 1), dt=DT, W01=W0, p=bad, integrators=ci)


def test_a_negative_mass_is_refused_by_simulate_many_naming_the_flight(param):
    gen, ci = param
    model = gen.model
    good = model.default_parameters()
    P = np.stack([good, 1.1 * good, with_value(model, "m_b4", 0.0), good])
    with pytest.raises(SpacegenError, match=r"flight 2: p: body 'b4', field 'mass': must be positive") as err:
        S.simulate_many(model, sinusoid_motion(model, 1), dt=DT, W01=W0, p=P, integrators=ci)
    assert not any("flight 0" in line or "flight 1" in line for line in err.value.problems)
    # one vector for every flight
    with pytest.raises(SpacegenError, match=r"p \(every flight\): body 'b7', field 'mass': must be positive"):
        S.simulate_many(model, [sinusoid_motion(model, 1)] * 3, dt=DT, W01=W0,
                        p=with_value(model, "m_b7", -2.0), integrators=ci)


def test_every_bad_flight_is_counted(param):
    gen, ci = param
    model = gen.model
    good, bad = model.default_parameters(), with_value(model, "m_b1", -1.0)
    P = np.stack([good, bad, good, bad, bad])
    with pytest.raises(SpacegenError) as err:
        S.simulate_many(model, sinusoid_motion(model, 1), dt=DT, p=P, integrators=ci)
    text = str(err.value)
    assert text.startswith("flight 1: p: body 'b1'")
    assert "flights 1, 3, 4" in text


@pytest.mark.parametrize("x, rule", [(np.nan, r"parameter 'm_b1'"), (np.inf, r"parameter 'm_b1'"),
                                     (1e300, r"parameter 'm_b1'")])
def test_parameters_that_are_not_finite_numbers_name_the_parameter(param, x, rule):
    gen, ci = param
    model = gen.model
    with pytest.raises(SpacegenError, match=rule):
        S.simulate(model, sinusoid_motion(model, 1), dt=DT, p=with_value(model, "m_b1", x), integrators=ci)
    with pytest.raises(SpacegenError, match="flight 0: p: " + rule):
        S.simulate_many(model, sinusoid_motion(model, 1), dt=DT, p=with_value(model, "m_b1", x)[None],
                        integrators=ci)


def test_a_zero_joint_axis_is_refused():
    gen = generated(str(DATA / "param_axes.toml"))
    model = gen.model
    _, ci = build.load_with_integrators(model, gen.files)
    p = model.default_parameters().copy()
    p[model.parameter_names.index("ax")] = 0.0
    p[model.parameter_names.index("uz")] = 0.0
    with pytest.raises(SpacegenError, match=r"joint 'j2', field 'axis': is zero"):
        S.simulate(model, sinusoid_motion(model, 1), dt=DT, p=p, integrators=ci)


INERTIA_MODEL = """
name = "param_inertia"
[parameters]
Ia = 0.08
[[body]]
name = "trunk"
mass = 10.0
com = [0.0, 0.0, 0.0]
inertia = [1.0, 1.2, 0.9, 0.0, 0.0, 0.0]
[[body]]
name = "arm"
parent = "trunk"
xyz = [0.1, 0.0, 0.3]
joints = [{ name = "j1", type = "revolute", axis = "x" }]
mass = 1.0
com = [0.0, 0.0, -0.25]
inertia = ["Ia", 0.07, 0.01, 0.0, 0.0, 0.0]
"""


def test_an_unphysical_inertia_is_refused():
    """Ixx = 1 > Iyy + Izz = 0.08 breaks the triangle inequality of a rigid body."""
    from generator.pipeline import generate
    model = load_model_text(INERTIA_MODEL)
    gen = generate(model, casadi=False)
    _, ci = build.load_with_integrators(model, gen.files)
    motion = sinusoid_motion(model, 1)
    with pytest.raises(SpacegenError, match=r"body 'arm', field 'inertia'"):
        S.simulate(model, motion, dt=DT, p=[1.0], integrators=ci)
    with pytest.raises(SpacegenError, match=r"flight 1: p: body 'arm', field 'inertia'"):
        S.simulate_many(model, motion, dt=DT, p=[[0.08], [1.0]], integrators=ci)
    ok = S.simulate(model, motion, dt=DT, p=[0.075], integrators=ci)      # 0.07 - 0.01 < 0.075 < 0.07 + 0.01
    assert np.isfinite(ok.rows).all()


def test_parameters_are_checked_before_anything_is_compiled(param, monkeypatch):
    gen, _ = param
    model = gen.model

    def no_compiler(*a, **k):
        raise AssertionError("compiled before the parameters were checked")
    monkeypatch.setattr(F, "compiled", no_compiler)
    with pytest.raises(SpacegenError, match="field 'mass'"):
        S.simulate(model, sinusoid_motion(model, 1), dt=DT, p=with_value(model, "m_b1", -1.0), files=gen.files)
    with pytest.raises(SpacegenError, match="field 'mass'"):
        S.simulate_many(model, sinusoid_motion(model, 1), dt=DT, p=with_value(model, "m_b1", -1.0)[None],
                        files=gen.files)


def test_each_distinct_parameter_row_is_checked_once(param, monkeypatch):
    gen, ci = param
    model = gen.model
    seen = []
    real = F.parameter_problems

    def counting(m, p):
        seen.append(tuple(np.asarray(p, float)))
        return real(m, p)
    monkeypatch.setattr(F, "parameter_problems", counting)
    F._verdict.cache_clear()
    a, b = 1.01 * model.default_parameters(), 0.97 * model.default_parameters()
    P = np.stack([a, b, a, a, b, b, a])
    many = S.simulate_many(model, sinusoid_motion(model, 1), dt=DT, W01=W0, p=P, integrators=ci)
    assert len(many) == 7
    assert sorted(seen) == sorted([tuple(a), tuple(b)])


def test_valid_parameters_give_the_unchecked_flight(param):
    """A valid, non-default p: the same rows as the C loop called straight through the
    binding (which does not check them), and as the numeric reference."""
    gen, ci = param
    model = gen.model
    rng = np.random.default_rng(11)
    p = model.default_parameters() * (1 + 0.3 * rng.uniform(-1, 1, model.n_params))
    motion = sinusoid_motion(model, 2)
    traj = S.simulate(model, motion, dt=DT, W01=W0, p=p, integrators=ci)
    nsteps = len(traj.t) - 1
    limb = step_samples(motion, nsteps, DT, motion.t[0])
    rows, _, _ = ci.simulate("rk4", np.eye(4), W0, limb, DT, p=p)
    assert np.array_equal(traj.rows[:, 1:], rows)
    many = S.simulate_many(model, motion, dt=DT, W01=W0, p=np.stack([p, p]), integrators=ci)
    assert all(np.array_equal(m.rows, traj.rows) for m in many)
    acc = lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd, p)

    def record(M, W, q, qd):
        r = reference.evaluate(model, reference.State(M, W, q, qd, np.zeros(model.nq), p))
        return r.com, r.h_com
    ref, _, _ = simulate_numpy(acc, record, "rk4", np.eye(4), W0, limb, DT)
    assert np.max(np.abs(traj.rows[:, 1:] - ref)) <= 1e-9 * max(1.0, np.max(np.abs(ref)))


def test_parameters_for_a_model_without_them(two_link):
    gen, ci = two_link
    model = gen.model
    motion = sinusoid_motion(model, 1)
    with pytest.raises(SpacegenError, match="has no parameters"):
        S.simulate(model, motion, dt=DT, p=[1.0], integrators=ci)
    with pytest.raises(SpacegenError, match="p: "):
        S.simulate_many(model, motion, dt=DT, p=[1.0], integrators=ci)
    base = S.simulate(model, motion, dt=DT, W01=W0, integrators=ci)
    assert np.array_equal(S.simulate(model, motion, dt=DT, W01=W0, p=[], integrators=ci).rows, base.rows)


# ---------------------------------------------------------------- the take-off arguments of simulate

@pytest.mark.parametrize("kw, message", [
    ({"W01": W0.astype(complex)}, r"W01: expected 6 real numbers, got an array of complex128"),
    ({"W01": [str(x) for x in W0]}, r"W01: expected 6 real numbers"),
    ({"W01": np.ones(6, bool)}, r"W01: expected 6 real numbers, got an array of bool"),
    ({"W01": np.zeros(7)}, r"W01: expected 6 values, got 7|W01: expected shape \(6,\) .* got shape \(7,\)"),
    ({"W01": [[0.0] * 6, [0.0] * 5]}, r"W01: expected (6|an array of) real numbers"),
    ({"W01": np.full(6, np.nan)}, r"W01: the values must be finite"),
    ({"M01": np.eye(4, dtype=complex)}, r"M01: expected 16 real numbers, got an array of complex128"),
    ({"M01": np.eye(3)}, r"M01: expected 16 values, got 9|M01: expected shape \(4, 4\) .* got shape \(3, 3\)"),
    ({"dt": 0.02j}, r"dt: expected a real number of seconds"),
    ({"dt": "0.02"}, r"dt: expected a real number of seconds"),
    ({"dt": True}, r"dt: expected a real number of seconds"),
    ({"dt": np.array([0.02])}, r"dt: expected a real number of seconds"),
    ({"method": ["rk4"]}, r"unknown method \['rk4'\]"),
])
def test_simulate_refuses_bad_take_off_arguments(two_link, kw, message):
    """As simulate_many does: a SpacegenError, never a ComplexWarning with the imaginary
    part dropped, a parsed string, a ValueError, or a 'diverged' for a NaN take-off."""
    gen, ci = two_link
    args = {"dt": DT, "W01": W0, **kw}
    with pytest.raises(SpacegenError, match=message):
        S.simulate(gen.model, sinusoid_motion(gen.model, 1), integrators=ci, **args)
    if "method" not in kw:
        with pytest.raises(SpacegenError, match=message.replace("16", r"\d+")):
            S.simulate_many(gen.model, sinusoid_motion(gen.model, 1), integrators=ci, **args)


def test_simulate_takes_what_it_should(two_link):
    """Lists, ints, Fortran order, read-only and strided arrays, numpy scalars: the same flight."""
    gen, ci = two_link
    model = gen.model
    motion = sinusoid_motion(model, 1)
    M = np.eye(4)
    M[:3, 3] = [1.0, 2.0, 3.0]
    base = S.simulate(model, motion, dt=DT, M01=M, W01=W0, integrators=ci)
    ro = W0.copy()
    ro.setflags(write=False)
    strided = np.repeat(W0, 2)[::2]
    for kw in ({"M01": M.tolist(), "W01": W0.tolist()}, {"M01": np.asfortranarray(M), "W01": ro},
               {"M01": M.T.copy().T, "W01": strided}, {"M01": M, "W01": W0, "dt": np.float64(DT)},
               {"M01": M.astype(int), "W01": W0}):
        got = S.simulate(model, motion, **{"dt": DT, **kw}, integrators=ci)
        assert np.array_equal(got.rows, base.rows), kw
    assert np.array_equal(W0, [0.3, 1.0, 0.2, 0.0, 0.0, 1.0])


# ---------------------------------------------------------------- the integrator binding

@pytest.mark.parametrize("limb, message", [
    (lambda L: L.astype(complex), r"limb samples: expected .* real numbers, got an array of complex128"),
    (lambda L: L.astype(str), r"limb samples: expected .* real numbers"),
    (lambda L: L > 0, r"limb samples: expected .* real numbers, got an array of bool"),
    (lambda L: [[1.0, 2.0], [3.0]], r"limb samples: expected an array of real numbers"),
    (lambda L: L[:0], r"limb samples: expected shape \(n >= 1, 3, 3, 1\), got \(0, 3, 3, 1\)"),
])
def test_the_binding_s_simulate_refuses_bad_limb_samples(two_link, limb, message):
    gen, ci = two_link
    L = np.random.default_rng(3).normal(size=(4, 3, 3, gen.model.nq))
    with pytest.raises(SpacegenError, match=message):
        ci.simulate("rk4", np.eye(4), W0, limb(L), 0.01)


def test_the_binding_s_simulate_takes_any_real_layout(two_link):
    gen, ci = two_link
    L = np.random.default_rng(3).normal(size=(4, 3, 3, gen.model.nq))
    base = ci.simulate("rk4", np.eye(4), W0, L, 0.01)[0]
    for other in (np.asfortranarray(L), L.tolist(), L.astype(object)):
        assert np.array_equal(ci.simulate("rk4", np.eye(4), W0, other, 0.01)[0], base)
    with pytest.raises(SpacegenError, match=r"unknown method \['rk4'\]"):
        ci.simulate(["rk4"], np.eye(4), W0, L, 0.01)


def test_integer_arguments_are_not_called_body_indices(two_link):
    _, ci = two_link
    with pytest.raises(SpacegenError, match=r"^nsteps: .*out of range") as err:
        ci.call("simulate", 1, 2**40, 0.01, None, np.eye(4), W0)
    assert "body index" not in str(err.value)


# ---------------------------------------------------------------- simulate_many against one flight at a time

@pytest.mark.parametrize("n", [1, 2, 3, 9, 17])
def test_simulate_many_equals_separate_flights(param, n):
    """Different poses, twists, parameters, motions and start times per flight, n not a
    multiple of the vector width: each flight is the one simulate gives alone."""
    gen, ci = param
    model = gen.model
    rng = np.random.default_rng(100 + n)
    sts = [reference.random_state(model, rng, p_spread=0.3) for _ in range(n)]
    motions = [sinusoid_motion(model, 10 * n + k, duration=0.2 + 0.02 * k, t0=0.1 * k) for k in range(n)]
    M = np.stack([s.M01 for s in sts])
    W = np.stack([0.3 * s.W01 for s in sts])
    P = np.stack([s.p for s in sts])
    for method in ("rk4", "taylor2"):
        many = S.simulate_many(model, motions, dt=DT, method=method, M01=M, W01=W, p=P, integrators=ci)
        assert len(many) == n
        for k in range(n):
            one = S.simulate(model, motions[k], dt=DT, method=method, M01=M[k], W01=W[k], p=P[k], integrators=ci)
            # every flight takes the steps of the shortest motion (the first)
            assert len(many[k].t) == 11 and len(one.t) == 11 + k
            # the last row: the end sample of step 10 (from the left) against, alone, the start
            # sample of step 11 (from the right); a spline evaluated on both sides of a knot
            assert np.array_equal(many[k].rows[:10], one.rows[:10]), (method, k)
            assert np.max(np.abs(many[k].rows[10] - one.rows[10])) <= 1e-12 * np.max(np.abs(one.rows[10]))
            assert many[k].t[0] == motions[k].t[0]


def test_simulate_many_with_padded_rows_equals_separate_flights(two_link):
    """256 flights: the binding lays the rows out longer than n (row_states); every
    flight still is its own."""
    gen, ci = two_link
    model = gen.model
    n = 256
    assert build.binding.row_states(n, 8) != n
    rng = np.random.default_rng(7)
    W = W0 * (1 + 0.5 * rng.normal(size=(n, 6)))
    motion = sinusoid_motion(model, 3, duration=0.1)
    many = S.simulate_many(model, motion, dt=DT, W01=W, integrators=ci)
    for k in range(n):
        one = S.simulate(model, motion, dt=DT, W01=W[k], integrators=ci)
        assert np.array_equal(many[k].rows, one.rows), k


def test_simulate_many_against_the_numeric_reference(param):
    gen, ci = param
    model = gen.model
    rng = np.random.default_rng(21)
    sts = [reference.random_state(model, rng, p_spread=0.3) for _ in range(3)]
    motions = [sinusoid_motion(model, 30 + k, duration=0.1) for k in range(3)]
    M = np.stack([s.M01 for s in sts])
    W = np.stack([0.3 * s.W01 for s in sts])
    P = np.stack([s.p for s in sts])
    for method in ("rk4", "taylor2"):
        many = S.simulate_many(model, motions, dt=DT, method=method, M01=M, W01=W, p=P, integrators=ci)
        for k in range(3):
            p = P[k]
            acc = lambda M_, W_, q, qd, qdd, p=p: reference.trunk_acc(model, M_, W_, q, qd, qdd, p)

            def record(M_, W_, q, qd, p=p):
                r = reference.evaluate(model, reference.State(M_, W_, q, qd, np.zeros(model.nq), p))
                return r.com, r.h_com
            limb = step_samples(motions[k], 5, DT, motions[k].t[0])
            ref, _, _ = simulate_numpy(acc, record, method, M[k], W[k], limb, DT)
            assert np.max(np.abs(many[k].rows[:, 1:] - ref)) <= 1e-9 * max(1.0, np.max(np.abs(ref))), (method, k)


# ---------------------------------------------------------------- the invariant of flight

@pytest.mark.parametrize("method, tol", [("rk4", 1e-8), ("taylor2", 2e-2)])
def test_angular_momentum_is_conserved_in_flight(param, method, tol):
    """Gravity exerts no torque about the centre of mass: h about it stays h(0), whatever the
    limbs do; and the centre of mass follows the parabola of its take-off velocity."""
    gen, ci = param
    model = gen.model
    rng = np.random.default_rng(4)
    sts = [reference.random_state(model, rng, p_spread=0.3) for _ in range(3)]
    motion = sinusoid_motion(model, 5, duration=0.3)
    M = np.stack([s.M01 for s in sts])
    W = np.stack([s.W01 for s in sts])
    P = np.stack([s.p for s in sts])
    g = np.asarray(model.gravity, float)
    for k, traj in enumerate(S.simulate_many(model, motion, dt=0.002, method=method, M01=M, W01=W, p=P,
                                             integrators=ci)):
        h0 = np.linalg.norm(traj.h[0])
        assert h0 > 0.1
        assert np.max(np.linalg.norm(traj.h - traj.h[0], axis=1)) <= tol * h0, (method, k)
        # the reference's centre of mass velocity at take-off
        q, qd = motion(np.array([motion.t[0]]), "right")[0, :2]
        r0 = reference.evaluate(model, reference.State(M[k], W[k], q, qd, np.zeros(model.nq), P[k]))
        t = traj.t - traj.t[0]
        parabola = r0.com + np.outer(t, r0.com_vel) + 0.5 * np.outer(t ** 2, g)
        scale = 1.0 + np.max(np.abs(parabola))
        assert np.max(np.abs(traj.com - parabola)) <= (1e-8 if method == "rk4" else 3e-2) * scale, (method, k)


# ---------------------------------------------------------------- numbers beyond the C's real type

@pytest.mark.parametrize("x", [[10**400, 1.0], np.array([10**400, 1], dtype=object)])
def test_integers_too_large_for_a_double_are_refused(x):
    with pytest.raises(SpacegenError, match=r"^q: .*too large"):
        build.binding.values(x, 2, "q")


def test_integers_too_large_for_a_double_in_the_take_off(two_link):
    gen, ci = two_link
    motion = sinusoid_motion(gen.model, 1)
    with pytest.raises(SpacegenError, match=r"^W01: .*too large"):
        S.simulate(gen.model, motion, dt=DT, W01=[10**400, 0, 0, 0, 0, 0], integrators=ci)
    with pytest.raises(SpacegenError, match=r"^W01: .*too large"):
        S.simulate_many(gen.model, motion, dt=DT, W01=[[10**400, 0, 0, 0, 0, 0]], integrators=ci)


def test_a_float_library_refuses_values_beyond_float32():
    """A library of --real float: 1e300 would be cast to inf and flown as such."""
    gen = generated("two_link", "float")
    cm, _ = build.load_with_integrators(gen.model, gen.files)
    assert cm.dtype == np.float32
    with pytest.raises(SpacegenError, match=r"^q: .*beyond the range of float32"):
        cm.composite([1e300])
    with pytest.raises(SpacegenError, match=r"^q: .*beyond the range of float32"):
        cm.body_poses_batch(np.eye(4)[None].repeat(2, 0), [[0.0], [1e300]])
    # in range: what the double library gives, to float32's precision; the largest float32
    # and an infinity given as such are passed on (the C gets what it was given)
    exact = build.load(generated("two_link").model, generated("two_link").files)
    assert np.max(np.abs(cm.composite([0.5]) - exact.composite([0.5]))) <= 1e-5 * np.max(np.abs(exact.composite([0.5])))
    cm.composite([float(np.finfo(np.float32).max)])
    assert not np.isfinite(cm.composite([np.inf])).all()


# ---------------------------------------------------------------- nested sequences of different lengths

@pytest.mark.parametrize("call", [
    lambda cm, ci, M: cm.body_poses_batch(M, [[0.0], [1.0, 2.0]]),                      # q, once n is known
    lambda cm, ci, M: cm.body_poses_batch([np.eye(4), np.eye(3)], [[0.0], [1.0]]),      # M01, which gives n
    lambda cm, ci, M: ci.rk4_step_batch(M, [[0.0] * 6, [0.0] * 5], np.zeros((2, 9)), 0.01),
    lambda cm, ci, M: cm.body_poses_batch(M, [[0.0], [1.0]], p=[[1.0], [2.0, 3.0]]),
])
def test_ragged_stacks_are_a_spacegen_error(two_link, call):
    gen, ci = two_link
    cm = build.load(gen.model, gen.files)
    with pytest.raises(SpacegenError, match=r"^(M01|W01|q|p): expected an array of real numbers, got nested"
                                            r" sequences of different lengths"):
        call(cm, ci, np.eye(4)[None].repeat(2, 0))
