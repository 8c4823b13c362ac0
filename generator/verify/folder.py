"""A folder of generated files, read for verify: the files of one model, checked to be
generated from that model's file and to be of one C real type."""

from __future__ import annotations

import re
from pathlib import Path

from generator.errors import SpacegenError
from generator.model import Model

_MODEL_HASH = re.compile(r"sha256 of the model file ([0-9a-f]{64})\b")
"""The model hash of a generated file's opening comment (``Model: NAME, sha256 of the model file ...``)."""


def check_model_hash(model: Model, path: Path, text: str) -> None:
    """A SpacegenError if the generated file ``path`` (its ``text``) records in its opening
    lines the sha256 of another model file than ``model``'s (:attr:`Model.sha256`, as
    :func:`generator.model.load_model` computes it); nothing when it records none."""
    m = _MODEL_HASH.search("\n".join(text.splitlines()[:10]))
    if m is None or m.group(1) == model.sha256:
        return
    raise SpacegenError(f"{path.parent}: the generated files are for a different model file: {path.name}"
                        f" records sha256 {m.group(1)[:12]}..., {model.source} has {model.sha256[:12]}...;"
                        f" regenerate them with spacegen generate MODEL -o {path.parent}")


def read_generated(model: Model, folder: Path) -> dict[str, str]:
    """The generated files of ``model`` in ``folder``: its C and integrators (needed), its
    CasADi module and self-test (when there), each generated from ``model``'s file
    (:func:`check_model_hash`)."""
    name = model.name
    if not folder.is_dir():
        raise SpacegenError(f"{folder}: --generated must be a folder of generated files")
    files = {}
    for fname, needed in ((f"{name}.h", True), (f"{name}.c", True), (f"{name}_integrators.h", True),
                          (f"{name}_integrators.c", True), (f"{name}_casadi.py", False), (f"{name}_selftest.c", False)):
        path = folder / fname
        if not path.is_file():
            if needed:
                raise SpacegenError(f"{folder}: no {fname}; generate the model into it first"
                                    f" (spacegen generate MODEL -o {folder})")
            continue
        try:
            files[fname] = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise SpacegenError(f"{path}: cannot read it ({err})") from None
        check_model_hash(model, path, files[fname])
    check_real_types(folder, files)
    return files


_REAL_DEFINE = re.compile(r"^#define \w+_REAL (float|double)\b", re.MULTILINE)


def _real_of(fname: str, text: str) -> str | None:
    """The C real type of a generated C file: the header's ``<NAME>_REAL``, else double for a
    file that says ``double`` and float for one that says only ``float`` (nothing in the
    float files says double, docs/verification.md); None for a CasADi module."""
    if not fname.endswith((".c", ".h")):
        return None
    m = _REAL_DEFINE.search(text)
    if m:
        return m.group(1)
    return "double" if re.search(r"\bdouble\b", text) else ("float" if re.search(r"\bfloat\b", text) else None)


def check_real_types(folder: Path, files: dict[str, str]) -> None:
    """A SpacegenError naming the files if the C files of ``folder`` are not all of one real
    type (``--real float`` files among double ones), rather than the compiler's errors."""
    reals = {f: r for f, text in files.items() if (r := _real_of(f, text)) is not None}
    if len(set(reals.values())) > 1:
        groups = {r: [f for f in reals if reals[f] == r] for r in ("double", "float")}
        raise SpacegenError(f"{folder}: the generated C files mix double and float: "
                            + "; ".join(f"{', '.join(fs)} {r}" for r, fs in groups.items() if fs)
                            + f"; regenerate them with spacegen generate MODEL [--real float] -o {folder}")
