"""The whole analysis of one body pair: load the poses, differentiate, ISAs, joint tests,
acceleration centres (:func:`analyze_file`, :func:`analyze_motion`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from generator.analysis.centres import AccelerationCentre, acceleration_centres, acceleration_floor, plane_normal_vector
from generator.analysis.derivatives import MAX_POLYORDER, Motion, auto_window, relative_motion
from generator.analysis.isa import ISASeries, isa_series
from generator.analysis.joints import FixedAxisTest, SphericalTest, fixed_axis_test, spherical_test
from generator.analysis.markers import MarkerFit, load_marker_reference, markers_from_table
from generator.analysis.poses import (
    MAX_COORD,
    WORLD,
    PoseSequence,
    check_time_tol,
    is_pose_table,
    poses_from_table,
)
from generator.analysis.thresholds import Thresholds
from generator.errors import SpacegenError
from generator.tables import parse_integer, read_table

OPTION_NAMES = {"window": "window", "polyorder": "polyorder", "time_tol": "time_tol", "origin": "origin",
                "plane_normal": "plane normal"}
"""How the errors of :func:`check_options` name each option (``spacegen analyze`` names its flags)."""


def _whole(x) -> int | None:
    if isinstance(x, (float, np.floating)) and float(x).is_integer():
        return int(x)
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return int(x)
    return None


def check_options(window: int | str = 0, polyorder: int = 3, time_tol: float = 0.01,
                  origin: Sequence[float] | None = None, plane_normal: Sequence[float] | None = None,
                  names: Mapping[str, str] = OPTION_NAMES) -> tuple[int | str, int]:
    """(window, polyorder) as :func:`analyze_file` uses them, or a SpacegenError for the first
    bad option (named as in ``names``): ``time_tol`` outside [0, 1), a ``window`` that is
    neither ``"auto"`` nor a whole number of samples >= 0 (also as text), a ``polyorder``
    outside 0 to :data:`~generator.analysis.derivatives.MAX_POLYORDER`, an ``origin`` that is
    not 3 finite numbers within +-:data:`~generator.analysis.poses.MAX_COORD` m, a
    ``plane_normal`` that :func:`~generator.analysis.centres.plane_normal_vector` refuses."""
    check_time_tol(time_tol, names["time_tol"])
    if window != "auto":
        given = window
        if isinstance(window, str):
            try:
                window = parse_integer(window)
            except ValueError:
                window = None
        else:
            window = _whole(window)
        if window is None:
            raise SpacegenError(f"{names['window']} must be 'auto' or a number of samples, got {given!r}")
        if window < 0:
            raise SpacegenError(f"{names['window']} must be >= 0, got {window}")
    if origin is not None:
        try:
            o = np.asarray(origin, float)
        except (TypeError, ValueError):
            o = None
        if o is None or o.shape != (3,):
            raise SpacegenError(f"{names['origin']} must be 3 numbers (m, in A's frame), got {origin!r}")
        if not (np.isfinite(o).all() and np.abs(o).max() <= MAX_COORD):
            raise SpacegenError(f"{names['origin']} must be finite and within +-{MAX_COORD:g} m")
    order = _whole(polyorder)
    if order is None or not 0 <= order <= MAX_POLYORDER:
        raise SpacegenError(f"{names['polyorder']} must be from 0 to {MAX_POLYORDER} (higher Savitzky-Golay"
                            f" orders are ill-conditioned), got {polyorder}")
    if plane_normal is not None:
        plane_normal_vector(plane_normal, names["plane_normal"])
    return window, order


def load_poses(path: str | Path, marker_ref: str | Path | None = None,
               time_tol: float = 0.01) -> PoseSequence:
    """Load a pose file (CSV or NPZ); a file with marker columns instead is fitted.

    ``time_tol``: allowed deviation of each time step from the median step, as a
    fraction of it.
    """
    table = read_table(path)
    if marker_ref is None and is_pose_table(table):
        return poses_from_table(table, time_tol)
    reference = load_marker_reference(marker_ref) if marker_ref is not None else None
    return markers_from_table(table, reference, time_tol)


@dataclass(frozen=True)
class Analysis:
    """All results for one motion; every geometric quantity in ``motion.frame``.
    marker_fits: the :class:`MarkerFit` of the pair's bodies that were fitted to markers."""

    motion: Motion
    isa: ISASeries
    fixed_axis: FixedAxisTest
    spherical: SphericalTest
    acceleration: list[AccelerationCentre]
    thresholds: Thresholds
    source: str = "<memory>"
    options: dict = field(default_factory=dict)
    marker_fits: dict[str, MarkerFit] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    """What reading the file let pass (:attr:`PoseSequence.warnings`)."""

    def to_dict(self) -> dict:
        """A JSON-ready summary (NaN and inf become null)."""
        fa, sp, th = self.fixed_axis, self.spherical, self.thresholds
        kinds = [c.kind for c in self.acceleration]
        return _jsonable({
            "file": self.source,
            "pair": [self.motion.a, self.motion.b],
            "frame": self.motion.frame,
            "samples": len(self.motion.t),
            "dt": self.motion.dt,
            "isa_counts": self.isa.counts(),
            "epsilon": fa.epsilon,
            "mean_pitch": fa.mean_pitch,
            "axis": {"direction": fa.direction, "point": fa.point},
            "mean_axis": {"direction": fa.mean_direction, "point": fa.mean_point},
            "axis_rms_angle_deg": math.degrees(fa.rms_angle),
            "axis_rms_distance": fa.rms_distance,
            "epsilon_origin": fa.origin,
            "revolute": bool(fa.revolute),
            "revolute_reason": fa.reason,
            "spherical": {"centre": sp.centre, "rms_distance": sp.rms_distance,
                          "rms_pitch": sp.rms_pitch, "spread": sp.spread,
                          "spherical": bool(sp.spherical), "reason": sp.reason},
            "acceleration_centre": {k: kinds.count(k) for k in ("point", "line", "none")},
            "marker_fit": {b: {"markers": f.markers, "rms_residual": f.rms,
                               "max_residual": float(f.residual[f.worst]),
                               "max_residual_t": float(self.motion.t[f.worst]),
                               "radius": f.radius, "limit": f.limit, "large": f.large}
                           for b, f in self.marker_fits.items()} or None,
            "thresholds": {k: getattr(th, k) for k in th.__dataclass_fields__},
            "options": self.options,
        })


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def analyze_motion(motion: Motion, thresholds: Thresholds = Thresholds(),
                   origin: Sequence[float] | None = None, source: str = "<memory>",
                   options: dict | None = None,
                   plane_normal: Sequence[float] | None = None) -> Analysis:
    """ISAs, joint tests and acceleration centres of a :class:`Motion`.

    origin: see :func:`fixed_axis_test`; plane_normal: see :func:`acceleration_centre`.
    """
    th = thresholds
    floor = acceleration_floor(motion.M, motion.dt)
    s = isa_series(motion.t, motion.W, th.omega_min, th.v_min)
    return Analysis(motion, s, fixed_axis_test(s, th.eps_max, th.pitch_max, origin,
                                               th.length_scale, th.omega_frac, motion.centred),
                    spherical_test(s, th.sphere_tol, th.min_spread, th.pitch_max, th.omega_frac,
                                   motion.centred),
                    acceleration_centres(motion.H, th.cond_max, plane_normal, floor=floor,
                                         length_scale=th.length_scale),
                    th, source, dict(options or {}))


def analyze_file(path: str | Path, a: str, b: str, *, marker_ref: str | Path | None = None,
                 thresholds: Thresholds = Thresholds(), window: int | str = 0, polyorder: int = 3,
                 derivative: str = "auto", ends: str = "one-sided", time_tol: float = 0.01,
                 origin: Sequence[float] | None = None,
                 plane_normal: Sequence[float] | None = None) -> Analysis:
    """Load ``path`` and analyse the motion of b relative to a, in a's frame.

    window: samples, 0 for none, or ``"auto"`` (:func:`auto_window`); the options are
    checked by :func:`check_options`.
    """
    window, polyorder = check_options(window, polyorder, time_tol, origin, plane_normal)
    seq = load_poses(path, marker_ref, time_tol)
    for name in (a, b):
        seq.pose(name)
    if a == b or (a in WORLD and b in WORLD):
        raise SpacegenError(f"{seq.source}: --pair needs two different bodies, got {a} and {b}"
                            + (" (both the inertial frame)" if a != b else ""))
    if window == "auto":
        window = auto_window(seq.dt, len(seq.t), polyorder)
    motion = relative_motion(seq, a, b, window=window, polyorder=polyorder,
                             derivative=derivative, ends=ends)
    if derivative == "auto":
        derivative = "savgol" if window else "central"
    options = {"window": window, "polyorder": polyorder, "derivative": derivative, "ends": ends,
               "plane_normal": None if plane_normal is None else list(plane_normal)}
    an = analyze_motion(motion, thresholds, origin, seq.source, options, plane_normal)
    fits = {n: seq.marker_fits[n] for n in dict.fromkeys((a, b)) if n in seq.marker_fits}
    return replace(an, marker_fits=fits, warnings=list(seq.warnings))
