"""The options of a study, checked in generator.studies: a library caller gets the errors of
``spacegen sweep`` before any work starts."""

from __future__ import annotations

import pytest

from generator.errors import SpacegenError
from generator.studies import cluster as C
from generator.studies import flights as F
from generator.studies import grid as G
from generator.studies import plot as P
from generator.studies import runner as R


def test_parse_design():
    grid = G.parse_design(["wx=0:1:3", "wy=0:2:2"])
    assert grid.is_grid and grid.names == ("wx", "wy") and grid.size == 6 and grid.seed is None
    sample = G.parse_design(["wx=0:1"], sample=4)
    assert not sample.is_grid and sample.seed == 0 and sample.size == 4
    assert G.parse_design(["wx=0:1"], sample=4, seed=3).seed == 3
    with pytest.raises(SpacegenError, match=r"^--seed: applies to --sample only"):
        G.parse_design(["wx=0:1:3"], seed=3)
    with pytest.raises(SpacegenError, match="a study needs at least one --vary"):
        G.parse_design([])


@pytest.mark.parametrize("kw, message", [
    ({"chunk": 0}, "--chunk 0: at least 1 point per chunk"),
    ({"workers": 0}, "--workers 0: at least 1"),
    ({"workers": 2, "scheduler": "tcp://localhost:1"}, "--workers and --scheduler: give one"),
])
def test_check_cluster(kw, message):
    with pytest.raises(SpacegenError, match=f"^{message}"):
        C.check_cluster(**kw)
    if "chunk" in kw:
        with pytest.raises(SpacegenError, match=f"^{message}"):
            R.run(lambda *a: None, None, G.make_grid(wx=(0, 1, 2)), definition={}, **kw)
    else:
        with pytest.raises(SpacegenError, match=f"^{message}"), C.open_client(**kw):
            pass
    C.check_cluster(chunk=1, workers=1)


def test_check_plot_without_a_plot():
    design = G.make_grid(wx=(0, 1, 2))
    columns = F.columns(design.names)
    assert columns == ("flight", "wx", *F.RESULT_COLUMNS, "error")
    P.check_plot(design, None, None, columns)
    with pytest.raises(SpacegenError, match=r"^--plot-value: give the plot's file with --plot$"):
        P.check_plot(design, None, "final_twist", columns)
