"""The ctypes bindings of the generated C (generator/build/binding.py):
every array is checked against the model before the C reads it, and files or
integrators of another model are refused."""

import ctypes

import numpy as np
import pytest

from generator import build, reference, registry
from generator import simulate as S
from generator.errors import SpacegenError
from generator.model import bundled_model_path, load_model_text
from generator.model.lock import lock_joints
from tests.conftest import generated


def generated_files(model):
    from generator.pipeline import generate
    return generate(model, casadi=False).files


@pytest.fixture(scope="module")
def two_link():
    gen = generated("two_link")
    return gen, build.load_with_integrators(gen.model, gen.files)


@pytest.fixture(scope="module")
def param():
    gen = generated("random:3:8:pg")
    return gen, build.load_with_integrators(gen.model, gen.files)


def test_right_sizes_give_the_reference(param):
    gen, (cm, _) = param
    st = reference.random_state(gen.model, np.random.default_rng(5))
    ref = reference.evaluate(gen.model, st)
    got = cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd, st.p)
    assert np.max(np.abs(got - ref.dW01)) <= 1e-12 * np.max(np.abs(ref.dW01))


@pytest.mark.parametrize("call, message", [
    (lambda cm, nq: cm.trunk_acc(np.eye(4), np.zeros(6), [], np.zeros(nq), np.zeros(nq)), "q: expected"),
    (lambda cm, nq: cm.trunk_acc(np.eye(4), np.zeros(5), np.zeros(nq), np.zeros(nq), np.zeros(nq)),
     "W01: expected 6 values, got 5"),
    (lambda cm, nq: cm.body_poses(np.eye(3), np.zeros(nq)), "M01: expected 16 values, got 9"),
    (lambda cm, nq: cm.composite(None), "q: expected"),
    (lambda cm, nq: cm.composite(np.zeros(nq + 1)), "q: expected"),
    (lambda cm, nq: cm.composite(np.zeros(nq), p=[]), "p: expected"),
    (lambda cm, nq: cm.composite(np.zeros(nq, complex)), "real numbers"),
    (lambda cm, nq: cm.composite(["a"] * nq), "real numbers"),
    (lambda cm, nq: cm.isa(0, 1, [], np.zeros(nq)), "q: expected"),
    (lambda cm, nq: cm.isa(2**32, 1, np.zeros(nq), np.zeros(nq)), "out of range"),
    (lambda cm, nq: cm.isa(0.5, 1, np.zeros(nq), np.zeros(nq)), "must be an integer"),
])
def test_wrong_arrays_are_refused_before_the_c_reads_them(param, call, message):
    gen, (cm, _) = param
    with pytest.raises(SpacegenError, match=message):
        call(cm, gen.model.nq)


def test_parameters_for_a_model_without_them_are_refused(two_link):
    gen, (cm, ci) = two_link
    with pytest.raises(SpacegenError, match="has no parameters"):
        cm.composite([0.0], p=[1.0])
    with pytest.raises(SpacegenError, match="has no parameters"):
        ci.ode(np.zeros(registry.nx(gen.model)), [0.0], p=[1.0])


def test_integrator_arguments_are_checked(two_link):
    gen, (_, ci) = two_link
    with pytest.raises(SpacegenError, match="unknown method 'euler'"):
        ci.step("euler", np.eye(4), np.zeros(6), np.zeros(3), 0.01)
    with pytest.raises(SpacegenError, match="M01: the rotation block is not a rotation"):
        ci.simulate("rk4", np.diag([2.0, 1.0, 1.0, 1.0]), np.zeros(6), np.zeros((2, 3, 3, 1)), 0.01)


def test_files_of_another_model_are_refused(two_link):
    gen, _ = two_link
    locked = lock_joints(gen.model, {"q1": 0.0}).model     # same name, no joints
    with pytest.raises(SpacegenError, match="generated for another layout of the model: coordinate names"):
        build.load_with_integrators(locked, gen.files)


def test_the_same_model_read_another_way_is_accepted(two_link):
    """A model in memory and the same model read back from its TOML have different hashes
    (text or memory) but the same layout and content: both fit the same files."""
    gen, _ = two_link
    locked = lock_joints(gen.model, {"q1": 0.3}, name="rigid")
    again = load_model_text(locked.toml(), "rigid.toml")
    assert again.sha256 != locked.model.sha256
    files = generated_files(again)
    cm, ci = build.load_with_integrators(locked.model, files)
    st = reference.State.neutral(locked.model)
    assert np.allclose(cm.trunk_acc(st.M01, st.W01, [], [], []), reference.evaluate(locked.model, st).dW01,
                       rtol=1e-12, atol=1e-12)
    t = np.linspace(0.0, 0.5, 11)
    motion = S.motion_from_arrays(again, t, np.zeros((len(t), 0)))
    S.simulate(again, motion, dt=0.05, integrators=ci)


def test_simulate_refuses_integrators_of_another_model(two_link):
    gen, (_, ci) = two_link
    text = bundled_model_path("two_link").read_text()
    heavy = load_model_text(text.replace("mass = 10.0", "mass = 50.0", 1), "heavy.toml")
    t = np.linspace(0.0, 0.5, 11)
    motion = S.motion_from_arrays(heavy, t, np.zeros((len(t), 1)))
    with pytest.raises(SpacegenError, match="the integrators given are those of model 'two_link'"):
        S.simulate(heavy, motion, dt=0.05, integrators=ci)


@pytest.mark.parametrize("t, q, message", [
    (np.linspace(0, 1, 5), np.zeros((5, 1)), "at least 6 samples"),
    (np.linspace(1, 0, 11), np.zeros((11, 1)), "finite and increasing"),
    (np.linspace(0, 1, 11), np.full((11, 1), np.inf), "q must be finite"),
    (np.linspace(0, 1, 11), np.zeros((11, 1), complex), "q must be real numbers"),
    (np.linspace(0, 1, 11), np.zeros((11, 2)), "q must have shape \\(11, 1\\)"),
])
def test_motion_from_arrays_checks_what_read_motion_checks(two_link, t, q, message):
    gen, _ = two_link
    with pytest.raises(SpacegenError, match=message):
        S.motion_from_arrays(gen.model, t, q)


def c_files(files):
    """The sources that ``build.load`` compiles (the self-test aside)."""
    return {k: v for k, v in files.items() if k.endswith((".c", ".h")) and not k.endswith("_selftest.c")}


def test_a_damaged_cached_library_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "cache"))
    gen = generated("two_link")
    lib = build.compile_shared(c_files(gen.files)).path
    lib.write_bytes(b"not a library\n")
    cm, _ = build.load_with_integrators(gen.model, gen.files)
    assert cm.path == lib and lib.read_bytes()[:4] == b"\x7fELF"
    st = reference.State.neutral(gen.model)
    assert np.allclose(cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd), [0, 0, 0, 0, 0, -9.81], atol=1e-12)
    # a cache entry without its library
    extra = ("-DSPACEGEN_TEST_ENTRY",)
    lib = build.compile_shared(c_files(gen.files), extra=extra).path
    lib.unlink()
    assert build.load(gen.model, gen.files, extra=extra).path == lib and lib.is_file()
    assert not [p.name for p in lib.parent.parent.iterdir() if p.name.startswith(".")]


def test_a_library_that_cannot_be_loaded_even_rebuilt_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "cache"))
    gen = generated("two_link")

    def refuse(path, *args, **kwargs):
        raise OSError(f"{path}: failed to map segment from shared object")

    monkeypatch.setattr(ctypes, "CDLL", refuse)
    with pytest.raises(SpacegenError, match=r"lib\.so: the compiled library of two_link cannot be loaded, even"
                                            r" rebuilt \(.*failed to map segment.*\); delete its cache entry"):
        build.load(gen.model, gen.files)


def test_a_damaged_sources_cache_entry_is_generated_again(tmp_path, monkeypatch):
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "cache"))
    model = generated("two_link").model
    files = build.c_sources(model)
    (entry,) = (tmp_path / "cache" / "sources").iterdir()
    (entry / "two_link.c").write_text("junk\n")
    said = []
    assert build.c_sources(model, said.append) == files
    assert (entry / "two_link.c").read_text() == files["two_link.c"]
    assert said == [f"generating the C of two_link (the cache entry {entry} is damaged: replacing it)"]
    (entry / "two_link.h").write_bytes(b"\xff\xfe")
    assert build.c_sources(model) == files
    assert build.c_sources(model, said.append) == files and len(said) == 1
