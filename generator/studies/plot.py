"""One result column of a study against its varied values: a line (one varied name) or a
heatmap (two, on a grid; a scatter coloured by the value for a random sample).  Needs
matplotlib (``pip install 'spacegen[plot]'``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from generator.errors import SpacegenError
from generator.fileio import write_text
from generator.plotting import figure_bytes, require_matplotlib
from generator.studies.grid import Design

UNITS = {"final_somersault": "deg", "final_tilt": "deg", "final_twist": "deg", "final_t": "s"}


def label(column: str) -> str:
    """A column name with its unit, where the flight results have one."""
    return f"{column} ({UNITS[column]})" if column in UNITS else column


def check_plot(design: Design, plot: str | Path | None, value: str | None, columns, option: str = "--plot") -> None:
    """A SpacegenError, before the study runs, for a plot that cannot be drawn, or for a
    ``value`` to draw without a ``plot`` to draw it in."""
    if not plot:
        if value:
            raise SpacegenError("--plot-value: give the plot's file with --plot")
        return
    if value is None:
        raise SpacegenError(f"{option}: name the result column to draw with --plot-value")
    numeric = [c for c in columns if c not in ("error", "flight", "point") and c not in design.names]
    if value not in numeric:
        raise SpacegenError(f"--plot-value {value}: not a result column; expected one of {', '.join(numeric)}")
    if len(design.names) not in (1, 2):
        raise SpacegenError(f"{option}: a plot shows one or two varied names, this study varies"
                            f" {len(design.names)} ({', '.join(design.names)})")
    require_matplotlib(option)


def plot_study(table: pa.Table, design: Design, value: str, path: str | Path, title: str | None = None) -> None:
    """Draw ``value`` against the varied values of ``design`` into ``path`` (the suffix
    picks the format); the file is replaced in one rename."""
    write_text(path, render_study(table, design, value, path, title), "the plot")


def render_study(table: pa.Table, design: Design, value: str, path: str | Path, title: str | None = None) -> bytes:
    """The file content of :func:`plot_study`'s plot for ``path`` (its suffix picks the
    format); writes nothing."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    z = np.asarray(table.column(value).to_numpy(zero_copy_only=False), dtype=float)
    x = np.asarray(table.column(design.names[0]).to_numpy(), dtype=float)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    try:
        if len(design.names) == 1:
            order = np.argsort(x, kind="stable")
            ax.plot(x[order], z[order], "o-" if design.size <= 50 else "-", ms=4)
            ax.set_xlabel(design.names[0])
            ax.set_ylabel(label(value))
            ax.grid(True, alpha=0.3)
        else:
            y = np.asarray(table.column(design.names[1]).to_numpy(), dtype=float)
            if design.is_grid:
                shape = design.shape
                art = ax.pcolormesh(x.reshape(shape), y.reshape(shape), z.reshape(shape),
                                    shading="nearest" if min(shape) > 1 else "auto")
            else:
                art = ax.scatter(x, y, c=z, s=12)
            fig.colorbar(art, ax=ax, label=label(value))
            ax.set_xlabel(design.names[0])
            ax.set_ylabel(design.names[1])
        ax.set_title(title or value)
        return figure_bytes(fig, path, dpi=120)
    finally:
        plt.close(fig)
