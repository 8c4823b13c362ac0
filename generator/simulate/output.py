"""The trajectory's files: CSV (one row per step) and the plot of angles and momentum drift."""


from __future__ import annotations

from pathlib import Path

import numpy as np

from generator.errors import SpacegenError
from generator.fileio import atomic_open
from generator.rotations import trunk_angles
from generator.simulate.flight import COLUMNS, Trajectory, momentum_drift


def write_csv(traj: Trajectory, path: str | Path) -> None:
    """The trajectory as CSV, one row per step, %.17g (see :data:`COLUMNS`)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise SpacegenError(f"{path}: cannot write ({err.strerror or err})") from None
    with atomic_open(path, "the trajectory") as f:
        f.write(",".join(COLUMNS) + "\n")
        for row in traj.rows:
            f.write(",".join("%.17g" % v for v in row) + "\n")


# ---------------------------------------------------------------- angles and plot

def plot(traj: Trajectory, path: str | Path, title: str | None = None) -> None:
    """Somersault, tilt and twist (degrees), and the momentum drift, against time."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SpacegenError("--plot needs matplotlib (pip install 'spacegen[plot]')") from None
    ang = np.degrees(trunk_angles(traj.M01))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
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
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)
    except (OSError, ValueError) as err:
        raise SpacegenError(f"{path}: cannot write the plot ({err})") from None
    finally:
        plt.close(fig)
