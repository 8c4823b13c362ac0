"""Generated C against the libraries users would otherwise use.

- trunk_acc of robots of example-robot-data, imported from their URDF by our
  importer, against Pinocchio loaded from the ORIGINAL URDF by Pinocchio's own
  parser with a free-flyer root (not through generator.interop.pinocchio), joints
  matched by name, every joint moving;
- trunk_acc of the gymnast against biorbd_casadi's
  ForwardDynamicsFreeFloatingBase on the exported bioMod, through the
  conversion between our trunk twist and biorbd's Euler-angle root coordinates.

Both within 1e-9 relative.
"""

import functools
import math

import numpy as np
import pytest

from generator import build, reference
from generator.interop import biomod as bio
from generator.interop import biorbd as biorbd_root
from generator.interop.pin_urdf import PinURDF, example_robot
from generator.interop.urdf import import_urdf
from generator.pipeline import generate
from tests.conftest import generated, rel

TOL = 1e-9
N_STATES = 50
ROBOTS = ["solo12", "anymal", "anymal_c", "talos"]


@functools.lru_cache(maxsize=None)
def robot(name):
    """(URDF path, imported model, compiled C), once per session (talos: about 20 s to generate)."""
    path = example_robot(name)
    model = import_urdf(path).model
    gen = generate(model)
    return path, model, build.load(model, gen.files)


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_c_trunk_acc_equals_pinocchio_on_the_original_urdf(name):
    path, model, cmodel = robot(name)
    pu = PinURDF(path, model)
    assert pu.pm.nv == 6 + model.nq          # every Pinocchio joint is one of our coordinates
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(N_STATES):
        st = reference.random_state(model, rng)
        assert np.all(st.qd != 0.0) and np.all(st.qdd != 0.0)
        ours = cmodel.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd)
        worst = max(worst, rel(ours, pu.trunk_acc(st)))
    assert worst < TOL, worst


@pytest.mark.slow
def test_c_trunk_acc_equals_biorbd_free_floating_base_on_the_gymnast(tmp_path):
    gen = generated("gymnast")
    model = gen.model
    cmodel = build.load(model, gen.files)
    text, warnings = bio.export_biomod(model)
    assert not warnings
    path = tmp_path / "gymnast.bioMod"
    path.write_text(text)
    fd, bm = biorbd_root.biorbd_forward_dynamics(path)
    assert bm.nbQ() == 6 + model.nq
    assert [s.to_string() for s in bm.nameDof()][6:9] == ["head_RotY", "head_RotX", "head_RotZ"]
    rng = np.random.default_rng(12)
    worst, n = 0.0, 0
    while n < N_STATES:
        st = reference.random_state(model, rng)
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01)
        if abs(math.cos(q6[4])) < 0.2:      # Euler angles near gimbal lock: ill-conditioned rates
            continue
        n += 1
        qdd6 = np.array(fd(np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd)).ravel()
        theirs = biorbd_root.trunk_acc_from_root(q6, qd6, qdd6)
        ours = cmodel.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd)
        worst = max(worst, rel(ours, theirs))
        # and the other way: our result in biorbd's root coordinates
        assert rel(biorbd_root.root_acc_from_trunk(st.M01, st.W01, ours), qdd6) < TOL
    assert worst < TOL, worst
