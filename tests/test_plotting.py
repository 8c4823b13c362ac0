"""generator.plotting: the one way a figure becomes the bytes of an image file."""

from __future__ import annotations

import sys

import pyarrow as pa
import pytest

pytest.importorskip("matplotlib")

from matplotlib.figure import Figure

from generator.errors import SpacegenError
from generator.plotting import figure_bytes, require_matplotlib
from generator.studies import grid as G
from generator.studies import plot as P


def test_the_suffix_picks_the_format_and_none_is_png():
    fig = Figure(figsize=(2, 2))
    fig.add_subplot().plot([0, 1], [1, 0])
    assert b"<svg" in figure_bytes(fig, "a/fig.SVG", dpi=72)
    assert figure_bytes(fig, "fig", dpi=72).startswith(b"\x89PNG")
    with pytest.raises(SpacegenError, match=r"^fig\.xyz: cannot draw the plot \(Format 'xyz' is not supported"):
        figure_bytes(fig, "fig.xyz", dpi=72)


def test_a_study_plot_that_matplotlib_cannot_write_is_bad_input(monkeypatch):
    """render_study caught ValueError only: an OSError of savefig (Pillow, a full temporary
    disk) was not reported as the plot's."""
    def broken(self, *args, **kwargs):
        raise OSError("No space left on device")

    design = G.make_grid(wx=(0.0, 1.0, 3))
    table = pa.table({"wx": [0.0, 0.5, 1.0], "final_twist": [1.0, 2.0, 3.0]})
    assert P.render_study(table, design, "final_twist", "p.png").startswith(b"\x89PNG")
    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(SpacegenError, match=r"^p\.png: cannot draw the plot \(No space left on device\)$"):
        P.render_study(table, design, "final_twist", "p.png")


def test_one_message_when_matplotlib_is_missing(monkeypatch):
    """The studies had their own check, with a shorter message."""
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    message = (r"^--plot needs matplotlib, which is not installed: pip install 'spacegen\[plot\]'"
               r" \(or leave out --plot\)$")
    with pytest.raises(SpacegenError, match=message):
        require_matplotlib()
    design = G.make_grid(wx=(0.0, 1.0, 3))
    with pytest.raises(SpacegenError, match=message):
        P.check_plot(design, "p.png", "final_twist", ("flight", "wx", "final_twist", "error"))
