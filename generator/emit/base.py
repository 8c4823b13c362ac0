"""What every target shares: the jinja2 environment, where the templates are, and the
refusal of a function that reads symbols which are not its inputs.

The templates live at the repository's top level (``templates/``); a wheel carries
them inside the package as ``generator/templates`` (pyproject's force-include), so
they are found there first, then beside the package in a source checkout.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import jinja2

from generator.emit import printer
from generator.errors import SpacegenError

if TYPE_CHECKING:
    from generator.symbolic.program import Function


def require_inputs_only(fn: Function, source: str | None = None) -> None:
    """Refuse ``fn`` if its expressions read a symbol that is neither an input nor
    assigned (PyDy's rule: the emitted code would not compile, or would read garbage);
    ``source``: where the function comes from (the model file), for the message."""
    free = fn.free_symbols()
    if free:
        names = ", ".join(sorted(s.name for s in free))
        where = f"{source}: " if source else ""
        raise SpacegenError(f"{where}function {fn.name} uses symbols that are not inputs: {names}")


def template_root():
    """The folder of the templates: the installed package's, else the checkout's."""
    inside = resources.files("generator") / "templates"
    if inside.is_dir():
        return inside
    beside = Path(str(resources.files("generator"))).parent / "templates"
    if beside.is_dir():
        return beside
    raise RuntimeError(f"spacegen's templates are missing (looked in {inside} and {beside}); reinstall spacegen")


@functools.lru_cache(maxsize=None)
def environment() -> jinja2.Environment:
    """The jinja environment of every target: StrictUndefined, no autoescape (one, so
    that each template is compiled once); ``text | wrap(head, indent)`` is
    :func:`printer.wrap`, the line breaks of a statement."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(template_root())),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
    env.filters["wrap"] = lambda text, head, indent: printer.wrap(head, text, indent=indent)
    return env
