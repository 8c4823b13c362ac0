"""Emission: printers produce the math text, jinja2 templates lay out the files."""

from __future__ import annotations

import functools
from pathlib import Path

import jinja2

TEMPLATE_DIR = Path(__file__).resolve().parents[2] / "templates"


@functools.lru_cache(maxsize=None)
def environment() -> jinja2.Environment:
    """The jinja environment of every target: StrictUndefined, no autoescape (one, so
    that each template is compiled once)."""
    if not TEMPLATE_DIR.is_dir():
        raise RuntimeError(f"templates not found at {TEMPLATE_DIR}; install spacegen with 'pip install -e .'")
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
