"""A flight of the free-flying trunk over prescribed limb motion, through the generated C.

The trunk's pose and twist are integrated by ``<name>_simulate`` of
``<name>_integrators.c`` (the whole time loop runs in C), compiled on first use
and cached (:mod:`generator.build.cache`).  The result has one row per step
(:data:`COLUMNS`).  See docs/simulate.md.
"""


from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from generator.build import CIntegrators, compiled
from generator.errors import SpacegenError
from generator.model import Model
from generator.registry import DEFAULT_METHOD, METHODS, SIM_COLUMNS
from generator.rotations import ROT_TOL, check_pose
from generator.simulate.integrators import step_samples
from generator.simulate.motion import Motion

COLUMNS = (["t"] + [f"M{r}{c}" for r in range(3) for c in range(4)]
           + ["wx", "wy", "wz", "vx", "vy", "vz", "comx", "comy", "comz", "hx", "hy", "hz"])
"""Output columns: t; the top three rows of M01; W01 (trunk frame); the whole-body
centre of mass and the angular momentum about it (both inertial frame)."""



@dataclass
class Trajectory:
    """The result of :func:`simulate`: ``rows`` (n + 1, 25) in the order of :data:`COLUMNS`."""

    model: Model
    method: str
    dt: float
    rows: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return self.rows[:, 0]

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, COLUMNS.index(name)]

    @property
    def M01(self) -> np.ndarray:
        """(n + 1, 4, 4) trunk poses."""
        n = len(self.rows)
        M = np.zeros((n, 4, 4))
        M[:, :3, :] = self.rows[:, 1:13].reshape(n, 3, 4)
        M[:, 3, 3] = 1.0
        return M

    @property
    def W01(self) -> np.ndarray:
        return self.rows[:, 13:19]

    @property
    def com(self) -> np.ndarray:
        return self.rows[:, 19:22]

    @property
    def h(self) -> np.ndarray:
        return self.rows[:, 22:25]


def parse_pose(text: str | None) -> np.ndarray:
    """``--pose``: 16 comma-separated numbers, row-major; identity when None."""
    if text is None:
        return np.eye(4)
    M = _numbers(text, 16, "--pose").reshape(4, 4)
    return check_pose(M, "--pose")


MAX_RATE = 1e4
"""Largest take-off angular (rad/s) or linear (m/s) speed accepted."""

def same_model(a: Model, b: Model) -> bool:
    """True when a and b describe the same bodies, joints, parameters and gravity (wherever
    each was read from)."""
    return (a.name, a.gravity, a.parameters, a.bodies) == (b.name, b.gravity, b.parameters, b.bodies)


def parse_twist(text: str | None) -> np.ndarray:
    """``--twist``: 6 comma-separated numbers (wx wy wz vx vy vz, trunk frame); zero when None."""
    if text is None:
        return np.zeros(6)
    W = _numbers(text, 6, "--twist")
    if np.max(np.abs(W)) > MAX_RATE:
        raise SpacegenError(f"--twist: the values must be within +-{MAX_RATE:g} (rad/s, m/s)")
    return W


def _numbers(text: str, n: int, what: str) -> np.ndarray:
    parts = [s.strip() for s in text.replace(";", ",").split(",") if s.strip()]
    if len(parts) != n:
        raise SpacegenError(f"{what}: expected {n} comma-separated numbers, got {len(parts)}")
    try:
        vals = np.array([float(s) for s in parts])
    except ValueError:
        raise SpacegenError(f"{what}: {text!r} is not a list of numbers") from None
    if not np.isfinite(vals).all():
        raise SpacegenError(f"{what}: the values must be finite")
    return vals


def check_steps(model: Model, motion: Motion, dt: float | None = None,
                method: str = DEFAULT_METHOD) -> tuple[float, int]:
    """``(dt, nsteps)`` of a flight over ``motion``, checked as :func:`simulate` does
    before it needs the compiled C."""
    if method not in METHODS:
        raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(METHODS)})")
    if tuple(motion.coordinates) != tuple(model.coordinates):
        raise SpacegenError(f"{motion.source}: the motion is not for model {model.name!r}")
    dt = motion.median_step if dt is None else float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise SpacegenError(f"--dt must be a positive number of seconds, got {dt!r}")
    nsteps = int(math.floor(motion.duration / dt + 1e-9))
    if nsteps < 1:
        raise SpacegenError(f"--dt {dt:g} s is longer than the motion ({motion.duration:g} s in "
                            f"{motion.source})")
    need = 8.0 * (nsteps + 1) * (9 * max(model.nq, 1) + 2 * (1 + SIM_COLUMNS))
    if need > MAX_BYTES:
        raise SpacegenError(f"--dt {dt:g} s gives {nsteps} steps over {motion.duration:g} s, about"
                            f" {need / 1e9:.3g} GB of samples and results (the limit is"
                            f" {MAX_BYTES / 1e9:g} GB): use a larger --dt")
    return dt, nsteps


def simulate(model: Model, motion: Motion, *, dt: float | None = None, method: str = DEFAULT_METHOD,
             M01=None, W01=None, p=None, files: dict | None = None, integrators: CIntegrators | None = None,
             progress=None) -> Trajectory:
    """Integrate the trunk over ``motion`` from t[0] to t[-1] (whole steps of ``dt``;
    default: the motion's median sample step)."""
    dt, nsteps = check_steps(model, motion, dt, method)
    M01 = np.eye(4) if M01 is None else check_pose(M01)
    W01 = np.zeros(6) if W01 is None else np.asarray(W01, dtype=float).reshape(6)
    if integrators is None:
        _, integrators = compiled(model, files, progress)
    elif not same_model(integrators.model, model):
        raise SpacegenError(f"the integrators given are those of model '{integrators.model.name}'"
                            f" ({integrators.model.source}), not of '{model.name}' ({model.source})")
    limb = step_samples(motion, nsteps, dt, motion.t[0])
    out, _, _ = integrators.simulate(method, M01, W01, limb, dt, p)
    t = motion.t[0] + dt * np.arange(nsteps + 1)
    bad = ~np.all(np.isfinite(out), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise SpacegenError(f"the simulation diverged: the state is not finite from step {k} (t = {t[k]:g} s)"
                            " on; check the take-off twist, the motion and --dt (nothing was written)")
    R = out[:, :12].reshape(-1, 3, 4)[:, :, :3]
    off = np.max(np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)), axis=(1, 2))
    if np.max(off) > ROT_TOL:
        k = int(np.argmax(off > ROT_TOL))
        turn = float(np.linalg.norm(out[max(k - 1, 0), 12:15])) * dt
        raise SpacegenError(f"{method}: the trunk pose is no longer a rotation from step {k} (t = {t[k]:g} s)"
                            f" on (|R^T R - 1| = {off[k]:.2g}; the trunk turns {turn:.3g} rad per step):"
                            " use a smaller --dt (nothing was written)")
    rows = np.column_stack([t, out])
    assert rows.shape[1] == 1 + SIM_COLUMNS
    return Trajectory(model, method, dt, rows)


MAX_BYTES = 2e9
"""The most memory (bytes) a simulation may take for its samples and results."""

def momentum_drift(traj: Trajectory) -> np.ndarray:
    """|h(t) - h(0)| / |h(0)| (or |h(t) - h(0)| when h(0) = 0)."""
    h = traj.h
    scale = np.linalg.norm(h[0])
    return np.linalg.norm(h - h[0], axis=1) / (scale if scale > 0 else 1.0)


