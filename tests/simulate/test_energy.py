"""Energy in flight, a physical invariant independent of the angular momentum.

With the limbs held still the chain is one rigid body under gravity: its total energy
T + V stays constant, and so does the rotational part T - M |v_G|^2 / 2 (gravity does no
work about the centre of mass).  The energy is computed here the textbook way, per body
``m |v_c|^2 / 2 + w^T I_c w / 2`` and ``V = -m g . c``, from the numeric reference's poses
and inertias; the flight comes from the generated C integrators (trunk_acc inside).  A
wrong inertia or gyroscopic term in the trunk's acceleration changes the energy, while
the integrator's own error at these steps is far below the tolerances.
"""
import numpy as np
import pytest

from generator import algebra as A
from generator import build, reference, registry
from generator.model import chain
from generator.reference_integrators import simulate_numpy
from generator.simulate import integrators as I
from tests.conftest import generated, model_params

MODELS = model_params("two_link", "random:3:8:pg", "random:11:6:g", "gymnast")


@pytest.fixture(scope="module", params=MODELS)
def flight_model(request):
    gen = generated(request.param)
    return gen.model, build.load_with_integrators(gen.model, gen.files)[1]


def held_limbs(q0: np.ndarray, n: int, dt: float) -> np.ndarray:
    """Limb samples for n steps with every joint held at q0 (qd = qdd = 0)."""
    z = np.zeros_like(q0)
    return I.step_samples(lambda t, side: np.stack([np.tile(q, (len(t), 1)) for q in (q0, z, z)], axis=1),
                          n, dt)


def energies(model, rows: np.ndarray, q0: np.ndarray, p) -> tuple[np.ndarray, np.ndarray]:
    """(T + V, T - M |v_G|^2 / 2) of every row of a flight with the joints held at q0."""
    z = np.zeros(model.nq)
    _, _, _, J1 = reference.kinematics(model, q0, z, z, p)
    bodies = []
    for J in J1:
        if J[3, 3] == 0.0:
            assert np.abs(J).max() == 0.0
            continue
        bodies.append(A.inertia_from_pseudo(J))
    mass = sum(m for m, _, _ in bodies)
    g = chain.gravity(model, model.resolver(model.default_parameters() if p is None else p))
    total, rotational = [], []
    for row in rows:
        R, o = row[0:12].reshape(3, 4)[:, :3], row[0:12].reshape(3, 4)[:, 3]
        w, v = row[12:15], row[15:18]
        T = V = 0.0
        momentum = np.zeros(3)
        for m, c, I_G in bodies:
            vc = v + np.cross(w, c)
            T += 0.5 * m * vc @ vc + 0.5 * w @ I_G @ w
            V -= m * g @ (R @ c + o)
            momentum += m * vc
        vG = momentum / mass
        total.append(T + V)
        rotational.append(T - 0.5 * mass * vG @ vG)
    return np.array(total), np.array(rotational)


def test_energy_is_conserved_with_the_limbs_held(flight_model):
    """rk4 at 1 ms for 0.5 s: measured drifts 2e-13 to 1e-11 of the energy, 4e-15 of the
    rotational part (relative to the largest energy of the flight)."""
    model, ci = flight_model
    rng = np.random.default_rng(17)
    st = reference.random_state(model, rng, p_spread=0.3 if model.parameter_names else 0.0)
    q0 = st.q
    W0 = np.array([1.5, -2.5, 3.0, 0.4, -0.3, 2.0])
    dt, n = 1e-3, 500
    p = st.p if model.parameter_names else None
    rows, _, _ = ci.simulate("rk4", st.M01, W0, held_limbs(q0, n, dt), dt, p=p)
    assert rows.shape == (n + 1, registry.SIM_COLUMNS)
    E, T_rot = energies(model, rows, q0, p)
    scale = max(np.abs(E).max(), T_rot.max())
    assert T_rot[0] > 1e-3 * scale
    assert np.abs(E - E[0]).max() <= 1e-9 * scale
    assert np.abs(T_rot - T_rot[0]).max() <= 1e-12 * scale
    # the flight is not trivial: the trunk tumbles (its body-frame angular velocity changes)
    assert np.abs(rows[:, 12:15] - rows[0, 12:15]).max() > 1e-2




def test_a_wrong_inertia_in_the_dynamics_shows_in_the_energy():
    """The check can fail: flown by numpy's rk4 with the reference's trunk acceleration, the
    flight keeps the energy; flown with the masses of the acceleration's model 10% off (the
    energy still counted with the true ones), it does not."""
    gen = generated("random:3:8:pg")
    model = gen.model
    st = reference.random_state(model, np.random.default_rng(17), p_spread=0.3)
    W0 = np.array([1.5, -2.5, 3.0, 0.4, -0.3, 2.0])
    dt, n = 1e-3, 300
    limb = held_limbs(st.q, n, dt)

    def record(M, W, q, qd):
        return np.zeros(3), np.zeros(3)

    def drift(p_acc):
        rows, _, _ = simulate_numpy(lambda M, W, q, qd, qdd: reference.trunk_acc(model, M, W, q, qd, qdd, p_acc),
                                    record, "rk4", st.M01, W0, limb, dt)
        E, T_rot = energies(model, rows, st.q, st.p)
        scale = max(np.abs(E).max(), T_rot.max())
        return max(np.abs(E - E[0]).max(), np.abs(T_rot - T_rot[0]).max()) / scale
    assert drift(st.p) <= 1e-9
    assert drift(1.1 * st.p) > 1e-4
