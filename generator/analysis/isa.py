"""The instantaneous screw axis (ISA) of twist matrices W: ``L = W/|w|`` (or ``W/|v|``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.analysis.poses import one_4x4, stack_4x4
from generator.analysis.thresholds import Thresholds
from generator.errors import SpacegenError
from generator.reference import screw_axis


@dataclass(frozen=True)
class ISA:
    """Instantaneous screw axis of one twist matrix W, in W's frame.

    kind: ``"rotation"`` (``|w| >= omega_min``), ``"translation"`` (else
    ``|v| >= v_min``) or ``"undefined"``.
    direction: (3,) unit U, ``w/|w|`` or ``v/|v|``; NaN when undefined.
    point: (3,) the point of the axis nearest the origin ``P = skew3(U) B`` (m);
    NaN unless rotation.  pitch: ``U^T B`` (m/rad), inf for translation, NaN
    when undefined.  angular_speed ``|w|`` (rad/s), speed ``|v|`` (m/s, the
    point at the origin).  L: (4, 4) ``W/|w|`` or ``W/|v|``, NaN when undefined.
    """

    kind: str
    direction: np.ndarray
    point: np.ndarray
    pitch: float
    angular_speed: float
    speed: float
    L: np.ndarray


def isa(W: np.ndarray, omega_min: float = Thresholds.omega_min,
        v_min: float = Thresholds.v_min) -> ISA:
    """The ISA of a twist matrix W (4, 4) (rad/s, m/s); see :class:`ISA`.  One sample of
    :func:`isa_series`."""
    s = isa_series(np.zeros(1), one_4x4(W, "W"), omega_min, v_min)
    return ISA(str(s.kind[0]), s.direction[0], s.point[0], float(s.pitch[0]), float(s.angular_speed[0]),
               float(s.speed[0]), s.L[0])


@dataclass(frozen=True)
class ISASeries:
    """ISAs of a sequence: the fields of :class:`ISA` stacked, sample index first."""

    t: np.ndarray
    kind: np.ndarray
    direction: np.ndarray
    point: np.ndarray
    pitch: np.ndarray
    angular_speed: np.ndarray
    speed: np.ndarray
    L: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        """(N,) bool: samples whose ISA is a rotation axis."""
        return self.kind == "rotation"

    def counts(self) -> dict[str, int]:
        return {k: int(np.sum(self.kind == k)) for k in ("rotation", "translation", "undefined")}


def isa_series(t: np.ndarray, W: np.ndarray, omega_min: float = Thresholds.omega_min,
               v_min: float = Thresholds.v_min) -> ISASeries:
    """ISAs of W (N, 4, 4) at times t (N,), computed on the whole arrays at once; see
    :class:`ISA` for each sample's fields."""
    W = stack_4x4(W, "W")
    n = len(W)
    if np.size(t) != n:
        raise SpacegenError(f"t: expected {n} times, one per W, got shape {np.shape(t)}")
    t = np.asarray(t, float).reshape(n)
    finite = np.all(np.isfinite(W.reshape(n, 16)), axis=1)
    Wf = np.where(finite[:, None, None], W, 0.0)
    s = screw_axis(Wf, omega_min, v_min)
    kind = np.array(["undefined", "rotation", "translation"])[s.kind]
    return ISASeries(t, kind, s.direction, s.point, s.pitch, np.where(finite, s.angular_speed, np.nan),
                     np.where(finite, s.speed, np.nan), s.L)
