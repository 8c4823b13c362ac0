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


UNUSED_PARAMETER_MODEL = """
name = "idle_param"

[parameters]
m_arm = 1.0
spare = 2.0

[[body]]
name = "trunk"
mass = 10.0
com = [0.0, 0.0, 0.0]
inertia = [1.0, 1.2, 0.9, 0.0, 0.0, 0.0]

[[body]]
name = "arm"
parent = "trunk"
xyz = [0.1, 0.0, 0.0]
joints = [{ name = "j1", type = "revolute", axis = "y" }]
mass = "m_arm"
com = [0.0, 0.0, -0.25]
inertia = [0.08, 0.07, 0.01, 0.0, 0.0, 0.0]
"""


def test_varying_a_parameter_that_no_field_uses_is_warned_about(tmp_path, capsys):
    from generator import cli
    from generator.model import load_model_text

    model = load_model_text(UNUSED_PARAMETER_MODEL, "idle_param.toml")
    design = G.parse_design(["spare=1:3:3", "m_arm=0.5:2:3", "wx=0:1:2"])
    assert F.vary_warnings(model, design.varies) == [
        "--vary spare=1:3:3: parameter 'spare' is used by no field of model 'idle_param': the flights do not"
        " depend on it"]
    # the command prints it before its other checks refuse to start
    (tmp_path / "idle_param.toml").write_text(UNUSED_PARAMETER_MODEL)
    (tmp_path / "motion.csv").write_text("t,j1\n0,0\n0.1,0.1\n")
    rc = cli.main(["sweep", str(tmp_path / "idle_param.toml"), "--motion", str(tmp_path / "motion.csv"),
                   "--vary", "spare=1:3:3", "--out", str(tmp_path / "out.csv"), "--workers", "0"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "spacegen: warning: --vary spare=1:3:3: parameter 'spare' is used by no field" in err
    assert "--workers 0: at least 1" in err
    assert not (tmp_path / "out.csv").exists()
