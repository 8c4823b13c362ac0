"""One entry for every model format: :func:`import_file` and :func:`export_model`."""

from __future__ import annotations

from pathlib import Path

from generator.errors import SpacegenError
from generator.interop.biomod import export_biomod, import_biomod
from generator.interop.urdf import export_urdf, import_urdf
from generator.interop.yeadon_import import import_yeadon
from generator.model import check_model_name

IMPORT_FORMATS = ("urdf", "biomod", "yeadon")
EXPORT_FORMATS = ("urdf", "biomod")


def import_file(path: str, fmt: str, *, name=None, free_root=False, density_set="Dempster",
                symmetric=True):
    """The :class:`~generator.model.tree.ImportResult` of one file; ``name``, when
    given, must already be a valid model name (it is not changed into one)."""
    if name is not None:
        check_model_name(name, "--name")
    if Path(path).is_dir():
        raise SpacegenError(f"{path}: is a folder, not a {fmt} file")
    if fmt == "urdf":
        return import_urdf(path, name=name)
    if fmt == "biomod":
        return import_biomod(path, name=name, free_root=free_root)
    if fmt == "yeadon":
        return import_yeadon(path, name=name, symmetric=symmetric, density_set=density_set)
    raise SpacegenError(f"unknown import format {fmt!r}")


def export_model(model, fmt: str, root_rotations: str | None = None) -> tuple[str, list[str]]:
    """The text of ``model`` in ``fmt`` and the warnings (the parameters written at their
    default values first)."""
    if fmt == "urdf":
        if root_rotations is not None:
            raise SpacegenError("--root-rotations: a URDF has no root coordinates (its floating"
                                " root is the free-flyer of the loader); it applies to bioMod only")
        text, warnings = export_urdf(model)
    elif fmt == "biomod":
        text, warnings = export_biomod(model, "xyz" if root_rotations is None else root_rotations)
    else:
        raise SpacegenError(f"unknown export format {fmt!r}")
    if model.parameters:
        shown = ", ".join(f"{n} = {v!r}" for n, v in model.parameters)
        warnings = [f"{model.source}: the parameters are written at their default values ({shown}):"
                    f" {fmt} has no parameters", *warnings]
    return text, warnings
