"""The whole analysis of one body pair: load the poses, differentiate, ISAs, joint tests,
acceleration centres (:func:`analyze_file`, :func:`analyze_motion`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from generator.analysis.centres import AccelerationCentre, acceleration_centres, acceleration_floor, plane_normal_vector
from generator.analysis.derivatives import Motion, auto_window, relative_motion
from generator.analysis.isa import ISASeries, isa_series
from generator.analysis.joints import FixedAxisTest, SphericalTest, fixed_axis_test, spherical_test
from generator.analysis.markers import MarkerFit, load_marker_reference, markers_from_table
from generator.analysis.poses import WORLD, PoseSequence, is_pose_table, poses_from_table
from generator.analysis.thresholds import Thresholds
from generator.errors import SpacegenError
from generator.tables import read_table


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

    window: samples, 0 for none, or ``"auto"`` (:func:`auto_window`).
    """
    if isinstance(window, (float, np.floating)) and float(window).is_integer():
        window = int(window)
    if not (window == "auto" or (isinstance(window, (int, np.integer)) and not isinstance(window, bool)
                                 and window >= 0)):
        raise SpacegenError(f"window: a number of samples >= 0 or 'auto', got {window!r}")
    if origin is not None:
        o = np.asarray(origin, float)
        if o.shape != (3,) or not np.isfinite(o).all():
            raise SpacegenError(f"origin: expected 3 finite numbers (m, in A's frame), got {origin!r}")
    if plane_normal is not None:
        plane_normal_vector(plane_normal)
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
