"""The pipeline's other processes for the test vectors and the CasADi files: the same
files as without them, their progress passed on, their errors raised here."""

import pytest

from generator import pipeline
from generator.errors import SpacegenError
from generator.model import load_model

pytestmark = pytest.mark.skipif(not pipeline.sys.platform.startswith("linux"), reason="fork on Linux only")


def test_same_files_with_and_without_the_second_process():
    model = load_model("two_link")
    told = []
    alongside = pipeline.generate(model, told.append, parallel=True)
    after = pipeline.generate(model, parallel=False)
    assert alongside.alongside and not after.alongside
    assert alongside.files == after.files
    assert "CasADi: saving two_link_ode_rk4.casadi" in told          # told from the second process
    assert told.index("C: trunk_acc") < told.index("CasADi: saving two_link_ode_rk4.casadi")


def test_an_error_in_the_second_process_is_raised(monkeypatch):
    def broken(model, functions, **kw):
        raise SpacegenError(f"{model.source}: no CasADi today")

    monkeypatch.setattr(pipeline.emit_casadi, "render", broken)
    with pytest.raises(SpacegenError, match="no CasADi today"):
        pipeline.generate(load_model("two_link"), parallel=True)


def test_an_error_in_the_vectors_process_is_raised(monkeypatch):
    def broken(model, *a, **kw):
        raise SpacegenError(f"{model.source}: no vectors today")

    monkeypatch.setattr(pipeline.vectors, "make", broken)
    with pytest.raises(SpacegenError, match="no vectors today"):
        pipeline.generate(load_model("two_link"), parallel=True)
