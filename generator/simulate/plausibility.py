"""Warnings for a flight that runs but is probably not what was meant.

Two symptoms: a motion file whose samples are unevenly spaced (the spline
through them can swing between uneven samples), and an angular momentum about
the centre of mass that is not conserved (it must be, in flight).  Each
warning gives the number and the likely cause.
"""

from __future__ import annotations

import numpy as np

from generator.simulate.flight import Trajectory, momentum_drift
from generator.simulate.motion import Motion

IRREGULAR = 2.0
"""Largest over smallest sample step beyond which the sampling counts as irregular."""
DRIFT_WARN = 0.01
"""Relative momentum drift (|h - h(0)| / |h(0)|) beyond which the flight is suspect."""
TURN_PER_STEP = 0.1
"""Trunk rotation per step (rad) beyond which the step counts as coarse."""
LONG_FLIGHT = 60.0
"""A motion longer than this (s), sampled a second or more apart, may be in milliseconds."""


def _steps(motion: Motion) -> tuple[float, float, float]:
    d = np.diff(motion.t)
    return float(d.min()), float(np.median(d)), float(d.max())


def irregular(motion: Motion) -> bool:
    low, _, high = _steps(motion)
    return high > IRREGULAR * low


def sampling_warnings(motion: Motion) -> list[str]:
    """One line when the motion's samples are irregular."""
    if not irregular(motion):
        return []
    low, mid, high = _steps(motion)
    return [f"{motion.source}: the samples are irregular (steps from {low:.3g} to {high:.3g} s, median"
            f" {mid:.3g} s): the spline through them can swing where they are uneven; resample the"
            " motion at a regular step if the flight looks wrong"]


def drift_warnings(traj: Trajectory, motion: Motion, drift: np.ndarray | None = None) -> list[str]:
    """One line when the angular momentum drifts by more than :data:`DRIFT_WARN` of
    |h(0)|, naming the likely cause."""
    if not np.linalg.norm(traj.h[0]) > 1e-9:     # no momentum to keep: a relative drift means nothing
        return []
    drift = momentum_drift(traj) if drift is None else drift
    k = int(np.argmax(drift))
    if not drift[k] > DRIFT_WARN:
        return []
    _, mid, _ = _steps(motion)
    turn = float(np.max(np.linalg.norm(traj.W01[:, :3], axis=1))) * traj.dt
    if motion.duration > LONG_FLIGHT and mid >= 1.0:
        cause = (f"the motion lasts {motion.duration:g} s, in samples {mid:g} s apart: are the times in"
                 f" {motion.source} in seconds (not milliseconds)?")
    else:
        cause = (f"the steps are coarse (the trunk turns up to {turn:.2g} rad per step): use a smaller --dt"
                 if turn > TURN_PER_STEP else "use a smaller --dt")
        if traj.method != "rk4":
            cause += " or --method rk4"
        if irregular(motion):
            cause += f", or resample {motion.source} at a regular step (its samples are irregular)"
    return [f"the angular momentum about the centre of mass, which flight conserves, drifts by"
            f" {drift[k]:.3g} of |h(0)| (at t = {traj.t[k]:g} s): {cause}"]
