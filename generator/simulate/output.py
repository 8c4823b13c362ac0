"""The trajectory's files: CSV (one row per step) and the plot of angles and momentum drift.

Both are written through :mod:`generator.fileio`: ``spacegen simulate`` stages the
CSV and the rendered plot in one transaction, so that either both files are
replaced or neither is.
"""


from __future__ import annotations

from pathlib import Path
from typing import IO

import numpy as np

from generator.fileio import write_text
from generator.plotting import figure_bytes, require_matplotlib
from generator.rotations import trunk_angles
from generator.simulate.flight import COLUMNS, Trajectory, momentum_drift


def write_rows(traj: Trajectory, fh: IO[str]) -> None:
    """The trajectory as CSV text, one row per step, %.17g (see :data:`COLUMNS`)."""
    fh.write(",".join(COLUMNS) + "\n")
    for row in traj.rows:
        fh.write(",".join("%.17g" % v for v in row) + "\n")


def write_csv(traj: Trajectory, path: str | Path) -> None:
    """Write the trajectory CSV (:func:`write_rows`) to ``path``, making its folder if needed."""
    write_text(path, lambda fh: write_rows(traj, fh), "the trajectory", make_folders=True)


# ---------------------------------------------------------------- angles and plot

def render_plot(traj: Trajectory, path: str | Path, title: str | None = None) -> bytes:
    """Somersault, tilt and twist (degrees), and the momentum drift, against time, as the
    bytes of a file in the format of ``path``'s suffix (nothing is written)."""
    require_matplotlib()
    from matplotlib.figure import Figure

    ang = np.degrees(trunk_angles(traj.M01))
    fig = Figure(figsize=(7, 6), layout="constrained")
    a1, a2 = fig.subplots(2, 1, sharex=True)
    for k, name in enumerate(("somersault", "tilt", "twist")):
        a1.plot(traj.t, ang[:, k], label=name)
    a1.set_ylabel("angle (deg)")
    a1.legend()
    a1.grid(True, alpha=0.3)
    a1.set_title(title or f"{traj.model.name}: {traj.method}, dt = {traj.dt:g} s")
    drift = momentum_drift(traj)
    if (drift[1:] > 0).any():
        a2.semilogy(traj.t[1:], np.maximum(drift[1:], 1e-17))
    else:
        a2.plot(traj.t, drift)
    a2.set_ylabel("|h - h(0)| / |h(0)|")
    a2.set_xlabel("t (s)")
    a2.grid(True, alpha=0.3)
    return figure_bytes(fig, path, dpi=120)


def plot(traj: Trajectory, path: str | Path, title: str | None = None) -> None:
    """Write the figure of :func:`render_plot` to ``path``, making its folder if needed."""
    write_text(path, render_plot(traj, path, title), "the plot", make_folders=True)
