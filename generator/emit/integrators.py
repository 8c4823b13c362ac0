"""C target of the integrators: ``<name>_integrators.h`` and ``<name>_integrators.c``.

The C calls ``<name>_trunk_acc`` of ``<name>.c``; the methods and the state layout are
described in :mod:`generator.registry` and docs/simulate.md.
"""

from __future__ import annotations

from generator import __version__, registry
from generator.emit.base import environment
from generator.emit.c import CConfig, real_context
from generator.model import Model

POLAR_TOL = {"double": "1e-15", "float": "1e-6"}
"""The polar iteration of taylor2 stops when no entry moves by this much (a few units of
the type's rounding)."""


def render_c(model: Model, config: CConfig = CConfig()) -> dict[str, str]:
    """``{filename: text}`` of ``<name>_integrators.h`` and ``<name>_integrators.c``."""
    env = environment()
    reals = real_context(config)
    ctx = {"model": model, "prefix": model.name, "PREFIX": model.name.upper(), "version": __version__,
           "methods": registry.METHODS, **reals, "polar_tol": POLAR_TOL[config.real] + reals["lsuf"],
           "integrators": registry.entries("integrator"), "batch": registry.entries("integrator", batch=True),
           "entry": registry.get,
           "sim_columns": registry.SIM_COLUMNS}
    return {
        f"{model.name}_integrators.h": env.get_template("c/integrators.h.jinja").render(ctx),
        f"{model.name}_integrators.c": env.get_template("c/integrators.c.jinja").render(ctx),
    }
