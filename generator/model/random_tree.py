"""Seeded random trees of bodies, for tests and benchmarks.

Each call with the same arguments returns the same model-file dictionary
(the structure of a parsed TOML model), valid by construction.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from generator.model.format import Model
from generator.model.load import model_from_dict


def _inertia(rng: np.random.Generator) -> list[float]:
    from scipy.spatial.transform import Rotation
    a, b = rng.uniform(0.05, 1.0, 2)
    c = rng.uniform(abs(a - b) + 0.01, a + b - 0.01) if a + b - 0.01 > abs(a - b) + 0.01 else (a + b) / 2
    R = Rotation.random(random_state=rng).as_matrix()
    I = R @ np.diag([a, b, c]) @ R.T
    return [float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]), float(I[1, 2]), float(I[0, 2])]


def random_model_dict(seed: int, n_bodies: int, *, gravity: bool = True, parametric: bool = False,
                      general_axes: bool = True, prismatic: bool = True, fixed: bool = True,
                      max_axes: int = 3, name: str | None = None) -> dict[str, Any]:
    """A random tree of ``n_bodies`` bodies (trunk included).

    Joints mix revolute and prismatic axes (principal or general directions),
    bodies fixed to their parent and multi-axis joints of up to ``max_axes``.
    With ``parametric`` the masses of a few bodies are parameters.
    """
    rng = np.random.default_rng(seed)
    d: dict[str, Any] = {"name": name or f"random{seed}_{n_bodies}",
                         "gravity": [float(x) for x in rng.normal(size=3) * 4] if gravity else [0.0, 0.0, 0.0]}
    params: dict[str, float] = {}
    bodies = []
    nj = 0
    for i in range(n_bodies):
        b: dict[str, Any] = {"name": f"b{i}", "mass": float(rng.uniform(0.5, 10.0)),
                             "com": [float(x) for x in rng.normal(size=3) * 0.3],
                             "inertia": _inertia(rng)}
        if parametric and i % 3 == 1:
            params[f"m_b{i}"] = b["mass"]
            b["mass"] = f"m_b{i}"
        if i > 0:
            b["parent"] = f"b{int(rng.integers(0, i))}"
            b["xyz"] = [float(x) for x in rng.normal(size=3) * 0.4]
            b["rpy"] = [float(x) for x in rng.uniform(-np.pi, np.pi, 3)] if rng.random() < 0.5 else [0.0, 0.0, 0.0]
            n_axes = 0 if (fixed and rng.random() < 0.15) else int(rng.integers(1, max_axes + 1))
            joints = []
            for _ in range(n_axes):
                kind = "prismatic" if (prismatic and rng.random() < 0.2) else "revolute"
                if general_axes and rng.random() < 0.3:
                    axis: Any = [float(x) for x in rng.normal(size=3)]
                else:
                    axis = str(rng.choice(["x", "y", "z"]))
                joints.append({"name": f"j{nj}", "type": kind, "axis": axis})
                nj += 1
            b["joints"] = joints
        bodies.append(b)
    if params:
        d["parameters"] = params
    d["body"] = bodies
    return d


def random_model(seed: int, n_bodies: int, **kw) -> Model:
    return model_from_dict(random_model_dict(seed, n_bodies, **kw), source=f"<random seed={seed}>")
