"""What every target shares: the jinja2 environment and where the templates are.

The templates live at the repository's top level (``templates/``); a wheel carries
them inside the package as ``generator/templates`` (pyproject's force-include), so
they are found there first, then beside the package in a source checkout.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

import jinja2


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
    that each template is compiled once)."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(template_root())),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
