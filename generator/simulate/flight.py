"""A flight of the free-flying trunk over prescribed limb motion, through the generated C.

The trunk's pose and twist are integrated by ``<name>_simulate`` of
``<name>_integrators.c`` (the whole time loop runs in C), compiled on first use
and cached (:mod:`generator.build.cache`).  The result has one row per step
(:data:`COLUMNS`).  See docs/simulate.md.
"""


from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import numpy as np

from generator.build import CIntegrators, compiled
from generator.build.binding import refuse_parameters_of_none, values
from generator.errors import SpacegenError
from generator.model import Model, parameter_problems
from generator.registry import DEFAULT_METHOD, METHOD_CODE, METHODS, SIM_COLUMNS
from generator.rotations import ROT_TOL, check_pose, check_poses
from generator.simulate.integrators import step_samples
from generator.simulate.motion import Motion
from generator.tables import parse_number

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
    parts = [s for s in text.replace(";", ",").split(",") if s.strip()]
    if len(parts) != n:
        raise SpacegenError(f"{what}: expected {n} comma-separated numbers, got {len(parts)}")
    vals = np.zeros(n)
    for k, s in enumerate(parts):
        try:
            vals[k] = parse_number(s)
        except ValueError as err:
            raise SpacegenError(f"{what}: {text!r} is not a list of numbers (number {k + 1}: {err})") from None
    if not np.isfinite(vals).all():
        raise SpacegenError(f"{what}: the values must be finite")
    return vals


def check_steps(model: Model, motion: Motion, dt: float | None = None,
                method: str = DEFAULT_METHOD) -> tuple[float, int]:
    """``(dt, nsteps)`` of a flight over ``motion``, checked as :func:`simulate` does
    before it needs the compiled C."""
    return _steps(model, [motion], dt, method, 1)


def simulate(model: Model, motion: Motion, *, dt: float | None = None, method: str = DEFAULT_METHOD,
             M01=None, W01=None, p=None, files: dict | None = None, integrators: CIntegrators | None = None,
             progress=None) -> Trajectory:
    """Integrate the trunk over ``motion`` from t[0] to t[-1] (whole steps of ``dt``;
    default: the motion's median sample step).  ``M01`` (16 real numbers, a pose),
    ``W01`` (6, finite) and ``p`` (the model's parameters, the defaults when None) are
    checked before the C is compiled or called; ``p`` against the model file's rules
    (:func:`generator.model.parameter_problems`: masses positive, inertias physical, axes
    nonzero, the trunk system well conditioned), each distinct vector once a process."""
    dt, nsteps = _steps(model, [motion], dt, method, 1)
    M01 = np.eye(4) if M01 is None else check_pose(values(M01, 16, "M01").reshape(4, 4), "M01")
    W01 = np.zeros(6) if W01 is None else values(W01, 6, "W01")
    if not np.isfinite(W01).all():
        raise SpacegenError("W01: the values must be finite")
    refuse_parameters_of_none(model, p)
    if model.n_params and p is not None:
        p = values(p, model.n_params, "p")
        _check_parameters(model, p, None)
    integrators = _integrators(model, files, integrators, progress)
    limb = step_samples(motion, nsteps, dt, motion.t[0])
    out, _, _ = integrators.simulate(method, M01, W01, limb, dt, p)
    return _trajectory(model, method, dt, motion.t[0] + dt * np.arange(nsteps + 1), out)


def simulate_many(model: Model, motions, *, dt: float | None = None, method: str = DEFAULT_METHOD,
                  M01=None, W01=None, p=None, files: dict | None = None, integrators: CIntegrators | None = None,
                  progress=None) -> list[Trajectory]:
    """N flights at once, in lockstep through ``<name>_simulate_batch`` (the batch step):
    Monte Carlo take-offs, parameter sweeps, several motions.

    ``motions``: one Motion for every flight, or a sequence of N; ``M01``: one pose (4, 4)
    or N (N, 4, 4), identity by default; ``W01``: (6,) or (N, 6), zero by default; ``p``:
    (np,) or (N, np), the defaults when None.  N is the number that the per-flight
    arguments give (they must agree).  Every flight takes the same steps: ``dt`` (default:
    the first motion's median sample step) over the whole steps of the shortest motion,
    each from its own motion's t[0].  The parameter vectors are held to the model file's
    rules as in :func:`simulate` (each distinct row checked once); a bad one is refused
    with the index of its flight.  Returns one :class:`Trajectory` per flight."""
    motion_list = [motions] if isinstance(motions, Motion) else list(motions)
    if not motion_list or not all(isinstance(m, Motion) for m in motion_list):
        raise SpacegenError("motions: expected a Motion or a non-empty sequence of them")
    refuse_parameters_of_none(model, p)
    (M, nM), (W, nW), (P, nP) = (_per_flight(M01, (4, 4), "M01"), _per_flight(W01, (6,), "W01"),
                                 _per_flight(p, (model.n_params,), "p"))
    counts = {"motions": len(motion_list) if not isinstance(motions, Motion) else None,
              "M01": nM, "W01": nW, "p": nP}
    given = {k: v for k, v in counts.items() if v is not None}
    if len(set(given.values())) > 1:
        raise SpacegenError("simulate_many: the per-flight arguments give different numbers of flights: "
                            + ", ".join(f"{k} {v}" for k, v in given.items()))
    n = next(iter(given.values()), 1)
    if n < 1:
        raise SpacegenError("simulate_many: no flights (the per-flight arguments are empty)")
    dt, nsteps = _steps(model, motion_list, dt, method, n)
    M = np.broadcast_to(np.eye(4) if M is None else M, (n, 4, 4))
    M = check_poses(M, "M01")
    W = np.broadcast_to(np.zeros(6) if W is None else W, (n, 6))
    if not np.isfinite(W).all():
        raise SpacegenError("W01: the values must be finite")
    if model.n_params and P is not None:
        _check_parameters(model, P, n if nP is not None else None, every=nP is None)
    integrators = _integrators(model, files, integrators, progress)
    if len(motion_list) == 1:
        one = step_samples(motion_list[0], nsteps, dt, motion_list[0].t[0]).reshape(1, -1)
        limb = np.broadcast_to(one, (n, one.shape[1]))
    else:
        limb = np.stack([step_samples(m, nsteps, dt, m.t[0]).reshape(-1) for m in motion_list])
    rc, _, _, out = integrators.call_batch("simulate", METHOD_CODE[method], nsteps, dt, limb, M, W, p=P)
    if rc != 0:
        raise SpacegenError(f"{model.name}_simulate_batch refused the call ({rc}): dt must be positive"
                            f" and finite, got {dt!r}")
    out = out.reshape(n, nsteps + 1, SIM_COLUMNS)
    starts = [motion_list[0 if len(motion_list) == 1 else k].t[0] for k in range(n)]
    return [_trajectory(model, method, dt, t0 + dt * np.arange(nsteps + 1), out[k], f"flight {k}: ")
            for k, t0 in enumerate(starts)]


def _per_flight(x, one: tuple[int, ...], what: str) -> tuple[np.ndarray | None, int | None]:
    """``x`` as real numbers of shape ``one`` (the same for every flight; count None) or
    (N, *one) (one per flight; count N); None stays None.  Anything else is a SpacegenError."""
    if x is None:
        return None, None
    try:
        shape = np.shape(x)
    except ValueError:
        raise SpacegenError(f"{what}: expected an array of real numbers, got nested sequences of"
                            " different lengths") from None
    flat = values(x, math.prod(shape), what)
    a = np.zeros(shape) if flat is None else flat.reshape(shape)
    if shape == one:
        return a, None
    if len(shape) == len(one) + 1 and shape[1:] == one:
        return a, shape[0]
    raise SpacegenError(f"{what}: expected shape {one} for every flight or (N, {', '.join(map(str, one))})"
                        f" for N flights, got shape {shape}")


@functools.lru_cache(maxsize=4096)
def _verdict(model: Model, key: bytes) -> tuple[str, ...]:
    return tuple(parameter_problems(model, np.frombuffer(key, dtype=np.float64)))


def parameter_verdict(model: Model, p) -> tuple[str, ...]:
    """:func:`generator.model.parameter_problems` of the parameter vector ``p``, kept for the
    process (4096 vectors; one costs about 1 ms, the trunk system's conditioning), so that
    a sweep, which flies :func:`simulate` point after point, checks each vector once."""
    row = np.ascontiguousarray(p, dtype=np.float64).ravel()
    try:
        return _verdict(model, row.tobytes())
    except TypeError:       # a Model built with a list somewhere: not hashable, not kept
        return tuple(parameter_problems(model, row))


def _check_parameters(model: Model, p: np.ndarray, flights: int | None, every: bool = False) -> None:
    """A SpacegenError when parameter values break the model's rules (mass positive, inertia
    physical, axis nonzero, trunk system well conditioned: :func:`parameter_problems`):
    ``p`` one vector (``flights`` None: of :func:`simulate`, or with ``every`` the one
    :func:`simulate_many` gives every flight) or one row for each of ``flights`` flights.
    Each distinct row is checked once; the error gives the problems of the first bad flight,
    then which others are bad."""
    rows = np.ascontiguousarray(np.reshape(p, (-1, model.n_params)), dtype=np.float64)
    verdicts: dict[bytes, tuple[str, ...]] = {}
    bad = []
    for k, row in enumerate(rows):
        key = row.tobytes()
        if key not in verdicts:
            verdicts[key] = parameter_verdict(model, row)
        if verdicts[key]:
            bad.append(k)
    if not bad:
        return
    first = verdicts[rows[bad[0]].tobytes()]
    if flights is None:
        who = "p (every flight): " if every else "p: "
        raise SpacegenError([who + line for line in first])
    lines = [f"flight {bad[0]}: p: {line}" for line in first]
    if len(bad) > 1:
        listed = ", ".join(map(str, bad[:10])) + (", ..." if len(bad) > 10 else "")
        lines.append(f"the parameters of {len(bad)} of the {flights} flights break the model's rules:"
                     f" flights {listed}")
    raise SpacegenError(lines)


def _steps(model: Model, motions: list[Motion], dt, method: str, flights: int) -> tuple[float, int]:
    """(dt, number of steps) for flights over ``motions``, after the checks of the command line."""
    if not isinstance(method, str) or method not in METHODS:
        raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(METHODS)})")
    for motion in motions:
        if tuple(motion.coordinates) != tuple(model.coordinates):
            raise SpacegenError(f"{motion.source}: the motion is not for model {model.name!r}")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, numbers.Real)):
        raise SpacegenError(f"dt: expected a real number of seconds, got {dt!r}")
    given = dt is not None
    dt = float(dt) if given else motions[0].median_step
    what = f"--dt {dt:g} s" if given else f"the median sample step of {motions[0].source} ({dt:g} s)"
    if not (math.isfinite(dt) and dt > 0):
        raise SpacegenError(f"--dt must be a positive number of seconds, got {dt!r}" if given else
                            f"the median sample step of {motions[0].source} is {dt!r}: give a positive --dt")
    shortest = min(motions, key=lambda m: m.duration)
    ratio = shortest.duration / dt
    nsteps = math.floor(ratio + 1e-9) if math.isfinite(ratio) else math.inf
    if nsteps < 1:
        raise SpacegenError(f"{what} is longer than the motion ({shortest.duration:g} s in "
                            f"{shortest.source})")
    need = 8.0 * flights * (float(nsteps) + 1) * (9 * max(model.nq, 1) + 2 * (1 + SIM_COLUMNS))
    if need > MAX_BYTES:
        count = (f"{nsteps}" if nsteps < 1e9 else f"{float(nsteps):.3g}" if math.isfinite(nsteps)
                 else "more than 1e+308")
        size = (f"about {need / 1e9:.3g} GB of samples and results (the limit is {MAX_BYTES / 1e9:g} GB)"
                if math.isfinite(need) else f"far beyond the {MAX_BYTES / 1e9:g} GB allowed for samples and results")
        raise SpacegenError(f"{what} gives {count} steps over {shortest.duration:g} s"
                            f"{f' for {flights} flights' if flights > 1 else ''}, {size}:"
                            f" {'use' if given else 'give'} a larger --dt")
    return dt, nsteps


def _integrators(model: Model, files, integrators: CIntegrators | None, progress) -> CIntegrators:
    if integrators is None:
        _, integrators = compiled(model, files, progress)
    elif not same_model(integrators.model, model):
        raise SpacegenError(f"the integrators given are those of model '{integrators.model.name}'"
                            f" ({integrators.model.source}), not of '{model.name}' ({model.source})")
    return integrators


def _trajectory(model: Model, method: str, dt: float, t: np.ndarray, out: np.ndarray, who: str = "") -> Trajectory:
    """The flight's rows, refused when they diverge or the pose stops being a rotation."""
    bad = ~np.all(np.isfinite(out), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise SpacegenError(f"{who}the simulation diverged: the state is not finite from step {k} (t = {t[k]:g} s)"
                            " on; check the take-off twist, the motion and --dt (nothing was written)")
    R = out[:, :12].reshape(-1, 3, 4)[:, :, :3]
    off = np.max(np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)), axis=(1, 2))
    if np.max(off) > ROT_TOL:
        k = int(np.argmax(off > ROT_TOL))
        turn = float(np.linalg.norm(out[max(k - 1, 0), 12:15])) * dt
        raise SpacegenError(f"{who}{method}: the trunk pose is no longer a rotation from step {k} (t = {t[k]:g} s)"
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


