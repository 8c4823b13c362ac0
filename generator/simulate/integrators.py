"""Integrators of the free-flying trunk: the limb samples a step needs; the plain numpy
version of both methods, to check the generated C and CasADi against, is
:mod:`generator.reference_integrators` (re-exported here).

Two methods (docs/simulate.md, docs/math.md "Integration of the flight"):

``taylor2``
    SPACELIB's scheme exactly as its sample program TEST runs it, in frame 0:
    ``dm = 1 + W dt + H dt^2/2``, the rotation block of dm replaced by its
    orthogonal polar factor, ``M <- dm M``, ``W <- W + W' dt``.  W is advanced
    by an Euler step, so the scheme is first order globally (the pose update
    alone is second order); it is kept because it is the seed's.
``rk4`` (the default)
    Munthe-Kaas RK4 on SE(3) x R^6 with the classical tableau, the closed-form
    SE(3) exponential and ``dexp^-1`` to its third term; fourth order.  One
    Newton-Schulz step per step keeps R^T R = 1 to rounding.

Two forms of each: a step over prescribed limb motion (the limb samples it
needs: t for taylor2; t, t + dt/2, t + dt for rk4), and, for optimal control,
``f(x, u, p) -> xdot`` (``<name>_ode``) and ``F(x, u, p, dt) -> x_next``
(``<name>_ode_rk4``) with the state layout :data:`generator.registry.STATE_LAYOUT`.

The C lives in ``<name>_integrators.{h,c}`` (:mod:`generator.emit.integrators`),
beside ``<name>.c`` whose ``<name>_trunk_acc`` it calls, bound by
:class:`generator.build.CIntegrators`; the CasADi versions are in ``<name>_casadi.py``
(templates/casadi/integrators.py.jinja).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from generator.reference_integrators import Acc, rk4_step_numpy, taylor2_step_numpy

__all__ = ["Acc", "rk4_step_numpy", "step_samples", "taylor2_step_numpy"]


def step_samples(limb: Callable, n: int, dt: float, t0: float = 0.0) -> np.ndarray:
    """(n, 3, 3, nq) samples for :meth:`CIntegrators.simulate` from ``limb(times, side)``
    -> (len(times), 3, nq): per step the start (from the right), middle and end (from the
    left).  ``limb`` may ignore ``side`` when the motion is smooth."""
    k = np.arange(n)
    start = limb(t0 + dt * k, "right")
    mid = limb(t0 + dt * (k + 0.5), "right")
    end = limb(t0 + dt * (k + 1), "left")
    return np.stack([start, mid, end], axis=1)
