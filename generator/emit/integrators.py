"""C target of the integrators: ``<name>_integrators.h`` and ``<name>_integrators.c``.

The C calls ``<name>_trunk_acc`` of ``<name>.c``; the methods and the state layout are
described in :mod:`generator.registry` and docs/simulate.md.
"""

from __future__ import annotations

from generator import __version__, registry
from generator.emit.base import environment
from generator.model import Model


def render_c(model: Model) -> dict[str, str]:
    """``{filename: text}`` of ``<name>_integrators.h`` and ``<name>_integrators.c``."""
    env = environment()
    ctx = {"model": model, "prefix": model.name, "PREFIX": model.name.upper(), "version": __version__,
           "methods": registry.METHODS, "batch": registry.entries("integrator", batch=True)}
    return {
        f"{model.name}_integrators.h": env.get_template("c/integrators.h.jinja").render(ctx),
        f"{model.name}_integrators.c": env.get_template("c/integrators.c.jinja").render(ctx),
    }
