"""The thresholds of the ISA classification and of the joint-model verdicts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from generator.errors import SpacegenError

MIN_SPREAD = 1e-9
"""Least spread of ISA directions that locates a spherical centre, whatever min_spread
says: a fixed axis leaves a spread of about 1e-16 from rounding."""


@dataclass(frozen=True)
class Thresholds:
    """Thresholds of the ISA classification and of the joint-model verdicts.

    omega_min (rad/s): the ISA is a rotation axis when ``|w| >= omega_min``.
    v_min (m/s): otherwise pure translation when ``|v| >= v_min``, else undefined.
    omega_frac (-): the joint tests use the rotation samples with
        ``|w| >= omega_frac * max|w|`` (the ISA's noise grows as 1/|w|).
    length_scale (m): the unit of B in epsilon, ``|(dU, dB/length_scale)|``;
        1 gives the plain 6-vector norm in SI units.  Also the length of the
        acceleration centre's line test (:func:`~generator.analysis.centres.acceleration_centres`).
    eps_max (-): revolute when ``eps <= eps_max`` ...
    pitch_max (m/rad): ... and ``|p*| <= pitch_max``; also the RMS pitch bound
        of the spherical test.
    sphere_tol (m): spherical when the RMS distance of the ISAs from the fitted
        centre is at most this ...
    min_spread (-): ... and the ISA directions vary enough to fix a point: the
        smallest eigenvalue of the weighted mean of ``1 - U U^T`` is at least this
        (and at least :data:`MIN_SPREAD`).
    cond_max (-): the acceleration centre is a point when ``cond(G) <= cond_max``.
    """

    omega_min: float = 0.1
    v_min: float = 0.01
    omega_frac: float = 0.5
    length_scale: float = 0.1
    eps_max: float = 0.25
    pitch_max: float = 0.005
    sphere_tol: float = 0.01
    min_spread: float = 0.01
    cond_max: float = 100.0

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float, np.integer, np.floating))
                                               and math.isfinite(value) and value >= 0):
                raise SpacegenError(f"threshold {name} must be a finite number >= 0, got {value!r}")
        if self.length_scale <= 0:
            raise SpacegenError(f"length_scale must be > 0, got {self.length_scale!r}")
        if self.min_spread < MIN_SPREAD:
            raise SpacegenError(f"min_spread must be at least {MIN_SPREAD:g} (a fixed axis has a spread"
                                f" of about 1e-16 from rounding alone), got {self.min_spread!r}")
        if self.omega_frac > 1:
            raise SpacegenError(f"omega_frac must be at most 1, got {self.omega_frac!r}")
