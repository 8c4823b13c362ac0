"""Flights of a sweep: what ``--vary`` may name, the motion transforms, and the chunk
runner that flies a chunk of take-offs through ``generator.simulate.simulate``.

A study varies, per flight:

- a take-off twist component ``wx wy wz vx vy vz`` (trunk frame, as ``simulate --twist``);
- a model parameter by its name in ``[parameters]`` (its value in ``p``);
- a transform of the prescribed motion: ``motion_scale`` (amplitude factor about the first
  sample), ``motion_delay`` (s) and ``motion_speed`` (time factor).

Every flight covers the motion file's time span with ``simulate``'s steps, so a flight with
no transform (or the identity) is exactly the flight ``spacegen simulate`` computes.  A
transformed motion is the file's motion at source time ``t0 + speed (t - t0 - delay)``;
before the file's first sample and after its last it goes on at the rate it has there
(q linear, qdd = 0), so q and qd stay continuous: a motion that starts and ends at rest is
held.  ``motion_scale`` s makes ``q0 + s (q - q0)`` of q, q0 being q at the first sample.

The chunk runner :func:`run_flights` is the one function a Dask task calls; it ships as
its ``shared`` argument a :class:`FlightStudy` holding the model, the motion and the
generated C sources (not a loaded library): a worker compiles them on first use through
the build cache (``$SPACEGEN_CACHE``), so the workers of one machine share one build and
a remote worker makes its own.
"""

from __future__ import annotations

import difflib
import hashlib
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from generator import simulate as S
from generator.build import compiled
from generator.errors import SpacegenError
from generator.model import Model
from generator.registry import DEFAULT_METHOD
from generator.rotations import trunk_angles
from generator.simulate.flight import MAX_RATE, check_steps
from generator.studies.grid import Vary

TWIST_NAMES = ("wx", "wy", "wz", "vx", "vy", "vz")
MOTION_NAMES = ("motion_scale", "motion_delay", "motion_speed")
IDENTITY = {"motion_scale": 1.0, "motion_delay": 0.0, "motion_speed": 1.0}
MAX_SPEED = 1e3
"""The largest motion_speed (and 1 / the smallest) accepted."""
MAX_SCALE = 1e3
MAX_DELAY = 1e3
"""The largest motion_delay in magnitude (s); flights last the motion file's span."""
NOT_WRITTEN = " (nothing was written)"
"""The end of simulate's refusals, which is about its own --out and not a sweep's row."""

STATE_COLUMNS = tuple(c for c in S.COLUMNS if c != "t")
RESULT_COLUMNS = (("final_t",) + tuple(f"final_{c}" for c in STATE_COLUMNS)
                  + ("final_somersault", "final_tilt", "final_twist", "momentum_drift"))
"""The numeric results of a flight: the last row of ``simulate``'s output (``final_`` +
its column name), the final trunk angles in degrees and the final relative momentum drift."""


def columns(names) -> tuple[str, ...]:
    """The columns of a sweep's table over the varied ``names``: flight, the names, the results, error."""
    return ("flight", *names, *RESULT_COLUMNS, "error")


def check_varies(model: Model, varies: tuple[Vary, ...]) -> None:
    """A SpacegenError for a --vary name that is neither a twist component, a parameter of
    ``model`` nor a motion transform, or whose range is not allowed for it."""
    known = set(TWIST_NAMES) | set(MOTION_NAMES) | set(model.parameter_names)
    for v in varies:
        where = f"--vary {v.text()}"
        if v.name not in known:
            close = difflib.get_close_matches(v.name, sorted(known), n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]}?)" if close else ""
            params = (f"the parameters of model '{model.name}' ({', '.join(model.parameter_names)})"
                      if model.n_params else f"a model parameter (model '{model.name}' has none)")
            raise SpacegenError(f"{where}: unknown name {v.name!r}{hint}; expected a take-off twist component"
                                f" ({' '.join(TWIST_NAMES)}), {params}, or {', '.join(MOTION_NAMES)}")
        if v.name in model.parameter_names and v.name in TWIST_NAMES + MOTION_NAMES:
            raise SpacegenError(f"{where}: ambiguous: model '{model.name}' has a parameter named {v.name!r};"
                                " rename the parameter")
        if v.name in ("flight", *RESULT_COLUMNS, "error"):
            raise SpacegenError(f"{where}: model '{model.name}' has a parameter named {v.name!r}, the name of a"
                                " result column of a sweep; rename the parameter")
        if v.name in TWIST_NAMES and max(abs(v.lo), abs(v.hi)) > MAX_RATE:
            raise SpacegenError(f"{where}: a take-off speed must be within +-{MAX_RATE:g} (rad/s, m/s)")
        if v.name == "motion_speed" and not (1 / MAX_SPEED <= v.lo and v.hi <= MAX_SPEED):
            raise SpacegenError(f"{where}: motion_speed is a time factor from {1 / MAX_SPEED:g} to {MAX_SPEED:g}")
        if v.name == "motion_scale" and max(abs(v.lo), abs(v.hi)) > MAX_SCALE:
            raise SpacegenError(f"{where}: motion_scale must be within +-{MAX_SCALE:g}")
        if v.name == "motion_delay" and max(abs(v.lo), abs(v.hi)) > MAX_DELAY:
            raise SpacegenError(f"{where}: motion_delay must be within +-{MAX_DELAY:g} s")


def vary_warnings(model: Model, varies: tuple[Vary, ...]) -> list[str]:
    """Warnings for --vary names that cannot change a flight: parameters of ``model`` that no
    field refers to (every flight of the sweep then has the same result)."""
    unused = set(model.unused_parameters())
    return [f"--vary {v.text()}: parameter {v.name!r} is used by no field of model '{model.name}':"
            " the flights do not depend on it" for v in varies if v.name in unused]


@dataclass
class TransformedMotion:
    """``motion`` scaled, delayed and sped up (see the module's docstring); it keeps the
    file's span (``t``, ``duration``, ``median_step``), so the flight's steps stay those
    of the file.  The identity returns the motion's own values unchanged."""

    motion: S.Motion
    scale: float = 1.0
    delay: float = 0.0
    speed: float = 1.0

    @property
    def source(self) -> str:
        return self.motion.source

    @property
    def t(self) -> np.ndarray:
        return self.motion.t

    @property
    def coordinates(self) -> tuple[str, ...]:
        return self.motion.coordinates

    @property
    def duration(self) -> float:
        return self.motion.duration

    @property
    def median_step(self) -> float:
        return self.motion.median_step

    def __call__(self, times, side: str = "right") -> np.ndarray:
        m = self.motion
        if self.delay == 0.0 and self.speed == 1.0:
            out = m(times, side)
        else:
            times = np.asarray(times, dtype=float).ravel()
            t0, t1 = float(m.t[0]), float(m.t[-1])
            tau = t0 + self.speed * (times - t0 - self.delay)
            inside = np.clip(tau, t0, t1)
            out = m(inside, side)
            beyond = tau != inside
            out[beyond, 0] += out[beyond, 1] * (tau - inside)[beyond, None]
            out[beyond, 2] = 0.0
            out[:, 1] *= self.speed
            out[:, 2] *= self.speed ** 2
        if self.scale != 1.0:
            q0 = m([m.t[0]])[0, 0]
            out[:, 0] = q0 + self.scale * (out[:, 0] - q0)
            out[:, 1:] *= self.scale
        return out


@dataclass
class _Remembered:
    """A motion whose samples at the last times asked for are kept: the flights of a chunk
    that vary only the take-off or the parameters sample the same motion at the same times
    (``simulate``'s step_samples), so it is evaluated once per chunk.  The values are the
    motion's own (copies), so the flights are unchanged."""

    motion: object
    key: tuple
    memo: dict

    source = property(lambda self: self.motion.source)
    t = property(lambda self: self.motion.t)
    coordinates = property(lambda self: self.motion.coordinates)
    duration = property(lambda self: self.motion.duration)
    median_step = property(lambda self: self.motion.median_step)

    def __call__(self, times, side: str = "right") -> np.ndarray:
        times = np.ascontiguousarray(times, dtype=float).ravel()
        if self.memo.get("key") != self.key:
            self.memo.clear()
            self.memo["key"] = self.key
        k = (side, times.tobytes())
        if k not in self.memo:
            self.memo[k] = self.motion(times, side)
        return self.memo[k].copy()


@dataclass
class FlightStudy:
    """Everything a worker needs to fly the points of a sweep (picklable: no library)."""

    model: Model
    motion: S.Motion
    files: dict[str, str]
    """The generated C of the model with its integrators (``simulate.c_sources``)."""
    names: tuple[str, ...]
    M01: np.ndarray
    W01: np.ndarray
    dt: float | None = None
    method: str = DEFAULT_METHOD
    digest: str = field(default="", init=False)

    def __post_init__(self):
        h = hashlib.sha256()
        for name in sorted(self.files):
            h.update(name.encode() + b"\0" + self.files[name].encode() + b"\0")
        self.digest = h.hexdigest()[:24]

    def definition(self) -> dict:
        """What the flights depend on besides the design (for the study's hash)."""
        h = hashlib.sha256()
        for a in (self.motion.t, self.motion.q):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        for polys in self.motion._splines:
            for pp in polys:
                h.update(np.ascontiguousarray(pp.c).tobytes() + np.ascontiguousarray(pp.x).tobytes())
        return {"model": [self.model.name, self.model.sha256], "c": self.digest, "motion": h.hexdigest(),
                "names": list(self.names), "M01": [float(x).hex() for x in np.ravel(self.M01)],
                "W01": [float(x).hex() for x in self.W01], "dt": None if self.dt is None else float(self.dt).hex(),
                "method": self.method}

    def columns(self) -> tuple[str, ...]:
        return columns(self.names)

    def flight(self, values, integrators=None, memo: dict | None = None) -> S.Trajectory:
        """The flight of one point (``values`` in the order of ``names``); ``memo``, a dict
        kept between the flights of a chunk, holds the last motion samples."""
        W01 = np.array(self.W01, dtype=float)
        p = self.model.default_parameters() if self.model.n_params else None
        transform = dict(IDENTITY)
        for name, x in zip(self.names, values):
            x = float(x)
            if name in TWIST_NAMES:
                W01[TWIST_NAMES.index(name)] = x
            elif name in IDENTITY:
                transform[name] = x
            else:
                p[self.model.parameter_names.index(name)] = x
        if any(name in self.model.parameter_names for name in self.names):
            self._check_parameters(p)
        motion = self.motion
        if transform != IDENTITY:
            motion = TransformedMotion(self.motion, transform["motion_scale"], transform["motion_delay"],
                                       transform["motion_speed"])
        if memo is not None:
            motion = _Remembered(motion, tuple(transform.values()), memo)
        return S.simulate(self.model, motion, dt=self.dt, method=self.method, M01=self.M01, W01=W01, p=p,
                          integrators=integrators or self.integrators())

    def _check_parameters(self, p: np.ndarray) -> None:
        """A SpacegenError when the swept parameter values ``p`` break the model's rules
        (:func:`generator.model.parameter_problems`, through :func:`simulate`'s kept verdicts,
        so that its own check of the same vector costs nothing)."""
        problems = S.parameter_verdict(self.model, p)
        if problems:
            raise SpacegenError(list(problems))

    def prepare(self) -> None:
        """The checks of ``simulate``'s options that hold for every flight (the steps of ``dt``
        over the motion), and the library built once here.  The take-off as given is not
        flown: the components that --vary replaces may be values no flight has."""
        check_steps(self.model, self.motion, self.dt, self.method)
        self.integrators()

    def base_flight(self) -> S.Trajectory:
        """The flight of the take-off and motion as given, with no --vary: the one
        ``spacegen simulate`` computes with the same options."""
        return S.simulate(self.model, self.motion, dt=self.dt, method=self.method, M01=self.M01, W01=self.W01,
                          integrators=self.integrators())

    def integrators(self):
        """The compiled integrators of the model (built through the cache on first use),
        loaded once per process."""
        if self.digest not in _LOADED:
            _LOADED[self.digest] = compiled(self.model, self.files)[1]
        return _LOADED[self.digest]


_LOADED: dict[str, object] = {}


def final_values(traj: S.Trajectory) -> list[float]:
    """The :data:`RESULT_COLUMNS` of one flight."""
    angles = np.degrees(trunk_angles(traj.M01)[-1])
    return [*(float(x) for x in traj.rows[-1]), *(float(x) for x in angles), float(S.momentum_drift(traj)[-1])]


def run_flights(study: FlightStudy, start: int, values: np.ndarray) -> pa.Table:
    """The chunk runner: the flights of the points ``values`` (rows; the first is flight
    ``start``), one after the other through :func:`generator.simulate.simulate`.  A flight
    that simulate refuses (it diverged, say) gets NaN results and the reason in ``error``."""
    integrators = study.integrators()
    values = np.asarray(values, dtype=float).reshape(-1, len(study.names))
    results = np.full((len(values), len(RESULT_COLUMNS)), np.nan)
    errors = [""] * len(values)
    memo: dict = {}
    for k, v in enumerate(values):
        try:
            results[k] = final_values(study.flight(v, integrators, memo))
        except SpacegenError as err:
            errors[k] = "; ".join(problem.removesuffix(NOT_WRITTEN) for problem in err.problems)
    cols = {"flight": pa.array(np.arange(start, start + len(values), dtype=np.int64))}
    cols.update({name: pa.array(values[:, j]) for j, name in enumerate(study.names)})
    cols.update({name: pa.array(results[:, j]) for j, name in enumerate(RESULT_COLUMNS)})
    cols["error"] = pa.array(errors, type=pa.string())
    return pa.table(cols)
