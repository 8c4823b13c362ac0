"""Integrators of the free-flying trunk: the C target, its ctypes binding, and a
plain numpy version of both methods.

Two methods (docs/simulate.md, shared/MATH.md "Integration"):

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
(``<name>_ode_rk4``) with the state layout :data:`STATE_LAYOUT`.

The C lives in ``<name>_integrators.{h,c}`` (templates/c/integrators.*.jinja),
beside ``<name>.c`` whose ``<name>_trunk_acc`` it calls; the CasADi versions
are in ``<name>_casadi.py`` (templates/casadi/integrators.py.jinja).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from . import __version__
from .errors import SpacegenError
from .model import Model

METHODS = ("taylor2", "rk4")
METHOD_CODE = {"taylor2": 0, "rk4": 1}
DEFAULT_METHOD = "rk4"
SIM_COLUMNS = 24
"""Values per row of ``<name>_simulate``: M01 top rows (12), W01 (6), com (3), h about com (3)."""

STATE_LAYOUT = """\
x[0:12]          the top three rows of M01, row-major: R00 R01 R02 t0 R10 R11 R12 t1 R20 R21 R22 t2
x[12:18]         W01 = (wx wy wz vx vy vz), trunk frame
x[18:18+nq]      q
x[18+nq:18+2nq]  qd
u[0:nq]          qdd, held constant over a step"""


def nx(model: Model) -> int:
    return 18 + 2 * model.nq


def render_c(model: Model) -> dict[str, str]:
    """``{filename: text}`` of ``<name>_integrators.h`` and ``<name>_integrators.c``."""
    from .emit import environment

    env = environment()
    ctx = {"model": model, "prefix": model.name, "PREFIX": model.name.upper(), "version": __version__}
    return {
        f"{model.name}_integrators.h": env.get_template("c/integrators.h.jinja").render(ctx),
        f"{model.name}_integrators.c": env.get_template("c/integrators.c.jinja").render(ctx),
    }


# ---------------------------------------------------------------- ctypes binding

_DP = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray | None):
    return None if a is None or a.size == 0 else a.ctypes.data_as(_DP)


def _pose(M01) -> np.ndarray:
    """M01 as 16 row-major values (a copy), checked to be a rigid pose as
    :func:`generator.simulate.check_pose` checks it (the values are passed unchanged)."""
    from .simulate import check_pose
    M = _arr(M01, 16, "M01").copy()
    check_pose(M, "M01")
    return M


def _arr(x, n: int, what: str) -> np.ndarray:
    """:func:`generator.build.values`, with an empty array (not None) for n = 0."""
    from .build import values
    a = values(x, n, what)
    return np.zeros(0) if a is None else a


@dataclass
class CIntegrators:
    """The integrator functions of a loaded library (see :func:`generator.build.load`)."""

    model: Model
    lib: ctypes.CDLL

    def __post_init__(self):
        n = self.model.name
        for fname in ("taylor2_step", "rk4_step", "ode", "ode_rk4", "simulate"):
            if not hasattr(self.lib, f"{n}_{fname}"):
                raise SpacegenError(f"the library of {n} has no {n}_{fname} (generated without integrators?)")
        f = getattr(self.lib, f"{n}_simulate")
        f.restype = ctypes.c_int
        f.argtypes = [ctypes.c_int, ctypes.c_long, ctypes.c_double, _DP, _DP, _DP, _DP, _DP]
        for fname in ("taylor2_step", "rk4_step"):
            g = getattr(self.lib, f"{n}_{fname}")
            g.restype = None
            g.argtypes = [_DP, _DP, _DP, _DP, ctypes.c_double, _DP, _DP]
        g = getattr(self.lib, f"{n}_ode")
        g.restype = None
        g.argtypes = [_DP, _DP, _DP, _DP]
        g = getattr(self.lib, f"{n}_ode_rk4")
        g.restype = None
        g.argtypes = [_DP, _DP, _DP, ctypes.c_double, _DP]

    def _p(self, p):
        if self.model.n_params == 0:
            if p is not None and np.size(p):
                raise SpacegenError(f"p: model '{self.model.name}' has no parameters, got {np.size(p)} values")
            return None
        return _arr(self.model.default_parameters() if p is None else p, self.model.n_params, "p")

    def step(self, method: str, M01, W01, limb, dt: float, p=None):
        """One step; ``limb``: (q, qd, qdd) at t (taylor2) or at t, t + dt/2, t + dt (rk4)."""
        if method not in METHOD_CODE:
            raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(METHODS)})")
        nq = self.model.nq
        nlimb = {"taylor2": 3, "rk4": 9}[method] * nq
        M, W, L = _pose(M01), _arr(W01, 6, "W01"), _arr(limb, nlimb, "limb")
        pp = self._p(p)
        Mn, Wn = np.zeros(16), np.zeros(6)
        getattr(self.lib, f"{self.model.name}_{method}_step")(_ptr(M), _ptr(W), _ptr(L), _ptr(pp), float(dt),
                                                     _ptr(Mn), _ptr(Wn))
        return Mn.reshape(4, 4), Wn

    def ode(self, x, u, p=None) -> np.ndarray:
        """f(x, u, p) -> xdot."""
        xa, ua, pp = _arr(x, nx(self.model), "x"), _arr(u, self.model.nq, "u"), self._p(p)
        out = np.zeros(nx(self.model))
        getattr(self.lib, f"{self.model.name}_ode")(_ptr(xa), _ptr(ua), _ptr(pp), _ptr(out))
        return out

    def ode_rk4(self, x, u, dt: float, p=None) -> np.ndarray:
        """F(x, u, p, dt) -> x_next."""
        xa, ua, pp = _arr(x, nx(self.model), "x"), _arr(u, self.model.nq, "u"), self._p(p)
        out = np.zeros(nx(self.model))
        getattr(self.lib, f"{self.model.name}_ode_rk4")(_ptr(xa), _ptr(ua), _ptr(pp), float(dt), _ptr(out))
        return out

    def simulate(self, method: str, M01, W01, limb, dt: float, p=None):
        """Integrate over ``limb``, shape (n, 3, 3, nq): for step k, (q, qd, qdd) at
        t0 + k dt, t0 + (k + 1/2) dt and t0 + (k + 1) dt (see :func:`step_samples`).

        Returns (rows, M01, W01): rows (n + 1, 24) as :data:`SIM_COLUMNS`, the final pose and twist.
        """
        if method not in METHOD_CODE:
            raise SpacegenError(f"unknown method {method!r} (expected {' or '.join(METHODS)})")
        nq = self.model.nq
        L = np.ascontiguousarray(np.asarray(limb, dtype=np.float64))
        if L.ndim != 4 or L.shape[1:] != (3, 3, nq) or L.shape[0] < 1:
            raise SpacegenError(f"limb samples: expected shape (n >= 1, 3, 3, {nq}), got {L.shape}")
        n = L.shape[0]
        M = _pose(M01)
        W = _arr(W01, 6, "W01").copy()
        pp = self._p(p)
        out = np.zeros((n + 1, SIM_COLUMNS))
        Lp = _ptr(L)   # NULL when NQ = 0: the C does no arithmetic on it then
        rc = getattr(self.lib, f"{self.model.name}_simulate")(METHOD_CODE[method], n, float(dt), Lp, _ptr(pp),
                                                              _ptr(M), _ptr(W), _ptr(out))
        if rc != 0:
            raise SpacegenError(f"{self.model.name}_simulate refused the call ({rc}): dt must be positive"
                                f" and finite, got {dt!r}")
        return out, M.reshape(4, 4), W


def step_samples(limb: Callable, n: int, dt: float, t0: float = 0.0) -> np.ndarray:
    """(n, 3, 3, nq) samples for :meth:`CIntegrators.simulate` from ``limb(times, side)``
    -> (len(times), 3, nq): per step the start (from the right), middle and end (from the
    left).  ``limb`` may ignore ``side`` when the motion is smooth."""
    k = np.arange(n)
    start = limb(t0 + dt * k, "right")
    mid = limb(t0 + dt * (k + 0.5), "right")
    end = limb(t0 + dt * (k + 1), "left")
    return np.stack([start, mid, end], axis=1)


def load(model: Model, files: dict[str, str | bytes], **kw):
    """Compile (cached) the C of ``model`` with its integrators; (CModel, CIntegrators)."""
    from . import build

    cm = build.load(model, {k: v for k, v in files.items() if isinstance(v, str)}, **kw)
    return cm, CIntegrators(model, cm.lib)


# ---------------------------------------------------------------- numpy version
# The same two methods written plainly with scipy's expm and numpy's SVD, for
# checking the C and CasADi versions step by step.

Acc = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def _hat(xi) -> np.ndarray:
    X = np.zeros((4, 4))
    w, v = xi[:3], xi[3:6]
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = v
    return X


def _vee(X) -> np.ndarray:
    return np.array([X[2, 1], X[0, 2], X[1, 0], X[0, 3], X[1, 3], X[2, 3]])


def taylor2_step_numpy(acc: Acc, M: np.ndarray, W: np.ndarray, limb: Sequence, dt: float):
    """SPACELIB's step with W and H in frame 0 and the SVD projection (U V^T)."""
    q, qd, qdd = limb
    a = acc(M, W, q, qd, qdd)
    Minv = np.linalg.inv(M)
    W0 = M @ _hat(W) @ Minv
    dW0 = M @ _hat(a) @ Minv
    H0 = dW0 + W0 @ W0
    dm = np.eye(4) + W0 * dt + 0.5 * H0 * dt * dt
    U, _, Vt = np.linalg.svd(dm[:3, :3])
    dm[:3, :3] = U @ Vt
    M1 = dm @ M
    W0n = W0 + dW0 * dt
    return M1, _vee(np.linalg.inv(M1) @ W0n @ M1)


def rk4_step_numpy(acc: Acc, M: np.ndarray, W: np.ndarray, limbs: Sequence, dt: float):
    """RKMK4 with scipy's matrix exponential and the commutators as 4x4 products."""
    from scipy.linalg import expm

    def dexpinv(th, w):
        T, X = _hat(th), _hat(w)
        c1 = T @ X - X @ T
        c2 = T @ c1 - c1 @ T
        return w + 0.5 * _vee(c1) + _vee(c2) / 12

    A1 = acc(M, W, *limbs[0])
    K1 = W
    th2 = 0.5 * dt * K1
    W2 = W + 0.5 * dt * A1
    A2 = acc(M @ expm(_hat(th2)), W2, *limbs[1])
    K2 = dexpinv(th2, W2)
    th3 = 0.5 * dt * K2
    W3 = W + 0.5 * dt * A2
    A3 = acc(M @ expm(_hat(th3)), W3, *limbs[1])
    K3 = dexpinv(th3, W3)
    th4 = dt * K3
    W4 = W + dt * A3
    A4 = acc(M @ expm(_hat(th4)), W4, *limbs[2])
    K4 = dexpinv(th4, W4)
    M1 = M @ expm(_hat(dt / 6 * (K1 + 2 * K2 + 2 * K3 + K4)))
    return M1, W + dt / 6 * (A1 + 2 * A2 + 2 * A3 + A4)
