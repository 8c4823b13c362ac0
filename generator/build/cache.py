"""The generation cache: a model's generated C, made on first use and kept by hash.

The key is the model's content and a digest of the whole installed generator (every
module of the package and every template), so any change to the generator that can
change the output gives a new key.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from importlib import resources
from pathlib import Path
from typing import Callable

from generator import __version__
from generator.build.binding import CIntegrators, CModel, load_with_integrators
from generator.build.compile import cache_dir, publish_folder
from generator.emit.base import template_root
from generator.model import Model
from generator.pipeline import generate


@functools.lru_cache(maxsize=1)
def generator_digest() -> str:
    """A hash of every file of the installed ``generator`` package and of its templates."""
    return tree_digest([resources.files("generator"), template_root()])


def tree_digest(roots) -> str:
    """A hash of the version and of every module, template and model file under ``roots``
    (names and contents)."""
    h = hashlib.sha256(__version__.encode())
    for k, root in enumerate(roots):
        for name, path in sorted(_files(root), key=lambda p: p[0]):
            h.update(f"{k}:{name}".encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _files(root, prefix: str = ""):
    for item in root.iterdir():
        name = f"{prefix}{item.name}"
        if item.is_dir():
            if item.name != "__pycache__":
                yield from _files(item, name + "/")
        elif item.name.endswith((".py", ".jinja", ".toml")):
            yield name, item


CHECKSUMS = "sha256sums.json"
"""The file of a sources cache entry that holds the sha256 of each of its files."""


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _cached(folder: Path, names: list[str]) -> dict[str, str] | None:
    """The files ``names`` of the cache entry ``folder``; None unless they are all there,
    readable and as written (their sha256 those of :data:`CHECKSUMS`)."""
    try:
        sums = json.loads((folder / CHECKSUMS).read_text(encoding="utf-8"))
        files = {n: (folder / n).read_text(encoding="utf-8") for n in names}
    except (OSError, ValueError):
        return None
    if not isinstance(sums, dict) or any(sums.get(n) != _digest(t) for n, t in files.items()):
        return None
    return files


def c_sources(model: Model, progress: Callable[[str], None] | None = None) -> dict[str, str]:
    """The generated C of ``model`` with its integrators, cached by the model's content
    and :func:`generator_digest`: generated on first use only, and again in place of a
    damaged cache entry."""
    key = hashlib.sha256(f"{model.name}\0{model.sha256}\0{generator_digest()}".encode()).hexdigest()[:24]
    folder = cache_dir() / "sources" / f"{model.name}-{key}"
    names = [f"{model.name}.h", f"{model.name}.c", f"{model.name}_integrators.h", f"{model.name}_integrators.c"]
    damaged = os.path.lexists(folder)
    files = _cached(folder, names)
    if files is not None:
        return files
    if progress:
        progress(f"generating the C of {model.name} ("
                 + (f"the cache entry {folder} is damaged: replacing it" if damaged
                    else f"first use; cached in {folder.parent}") + ")")
    gen = generate(model, casadi=False, selftest=False)
    files = {n: gen.files[n] for n in names}
    publish_folder({**files, CHECKSUMS: json.dumps({n: _digest(t) for n, t in files.items()}, indent=1)},
                   folder, replace=damaged, last=(CHECKSUMS,))
    return files


def compiled(model: Model, files: dict | None = None, progress=None) -> tuple[CModel, CIntegrators]:
    """(CModel, CIntegrators) of ``model``: from ``files`` when given (as
    ``pipeline.generate`` returns them), else from :func:`c_sources`."""
    files = c_sources(model, progress) if files is None else files
    return load_with_integrators(model, files)
