"""The ``spacegen import`` and ``spacegen export`` subcommands.

``register(subparsers)`` adds both to the argparse subparsers of the command
line; each sets ``func`` to a function of the parsed arguments that returns the
exit status and raises :class:`~generator.errors.SpacegenError` for bad input.

    spacegen import FILE -o model.toml [--format urdf|biomod|yeadon] [--name NAME]
                    [--free-root] [--density-set SET] [--asymmetric]
    spacegen export MODEL --format urdf|biomod -o FILE
"""

from __future__ import annotations

from pathlib import Path

from generator.cli.parser import path_arg, warn
from generator.errors import ModelError, SpacegenError
from generator.fileio import write_text
from generator.interop.formats import EXPORT_FORMATS, IMPORT_FORMATS, export_model, import_file
from generator.interop.yeadon_import import DENSITY_SETS
from generator.model import load_model, mass_summary, model_file

SUFFIXES = {".urdf": "urdf", ".xml": "urdf", ".biomod": "biomod", ".txt": "yeadon", ".yaml": "yeadon",
            ".yml": "yeadon"}


def register(subparsers) -> None:
    """Add the ``import`` and ``export`` subcommands to an argparse subparsers object."""
    p = subparsers.add_parser(
        "import", help="make a model file from a URDF, a bioMod or a yeadon measurement file",
        description="Read a URDF (robotics), a bioMod (biorbd/bioptim) or a yeadon measurement file"
                    " and write a spacegen model file. What the model does not keep is listed as"
                    " warnings on stderr.")
    p.add_argument("file", type=path_arg, help="the file to import")
    p.add_argument("-o", "--output", type=path_arg, required=True, help="the model file to write (TOML)")
    p.add_argument("--format", choices=IMPORT_FORMATS,
                   help="the input format (default: from the suffix: .urdf/.xml, .bioMod, .txt/.yaml)")
    p.add_argument("--name", help="the model name (default: the robot's name, or the file name)")
    p.add_argument("--free-root", action="store_true",
                   help="bioMod: make the root segment free-floating even when it has fewer than six"
                        " degrees of freedom")
    p.add_argument("--density-set", default=None, choices=DENSITY_SETS,
                   help="yeadon: the segment densities (default Dempster)")
    p.add_argument("--asymmetric", action="store_true",
                   help="yeadon: keep the left and right limbs apart (yeadon averages them by default)")
    p.set_defaults(func=cmd_import)

    e = subparsers.add_parser(
        "export", help="write a model as URDF (Pinocchio...) or bioMod (biorbd)",
        description="Write a model as a URDF or a bioMod file, so that the same body loads in"
                    " Pinocchio and in biorbd. Parameters are written at their default values.")
    e.add_argument("model", type=path_arg, help="a model file, or a bundled model (gymnast, two_link)")
    e.add_argument("--format", choices=EXPORT_FORMATS,
                   help="the output format (default: from the suffix of -o: .urdf or .bioMod)")
    e.add_argument("-o", "--output", type=path_arg, required=True, help="the file to write")
    e.add_argument("--root-rotations", metavar="SEQ",
                   help="bioMod: the root segment's Euler sequence, R = R_SEQ[0] R_SEQ[1] R_SEQ[2]"
                        " (default xyz; singular where the middle angle is +-90 deg, so for a"
                        " somersault about y use yxz)")
    e.set_defaults(func=cmd_export)


def _format(path: str, given: str | None, choices: tuple[str, ...], what: str) -> str:
    if given:
        return given
    fmt = SUFFIXES.get(Path(path).suffix.lower())
    if fmt not in choices:
        raise SpacegenError(f"{path}: cannot tell the {what} format from the suffix"
                            f" '{Path(path).suffix}': give --format ({'|'.join(choices)})")
    return fmt


def cmd_import(args) -> int:
    if Path(args.file).is_dir():
        raise ModelError(f"{args.file}: is a folder; give the URDF, bioMod or yeadon file to import")
    if not Path(args.file).exists():
        raise ModelError(f"{args.file}: no such file")
    fmt = _format(args.file, args.format, IMPORT_FORMATS, "input")
    for option, given, applies in (("--free-root", args.free_root, "biomod"),
                                   ("--density-set", args.density_set is not None, "yeadon"),
                                   ("--asymmetric", args.asymmetric, "yeadon")):
        if given and fmt != applies:
            raise SpacegenError(f"{args.file}: {option} applies to {applies} files only, this is {fmt}")
    res = import_file(args.file, fmt, name=args.name, free_root=args.free_root,
                      density_set=args.density_set or "Dempster", symmetric=not args.asymmetric)
    write_text(Path(args.output), res.toml(), inputs=[args.file])
    for line in res.warnings:
        warn(line)
    m = res.model
    print(f"imported {args.file} ({fmt}) as model '{m.name}': {len(m.bodies)} bodies, {m.nq} joint"
          f" coordinates, {mass_summary(m).mass:.6g} kg -> {args.output}")
    return 0


def cmd_export(args) -> int:
    fmt = _format(args.output, args.format, EXPORT_FORMATS, "output")
    model = load_model(args.model)
    text, warnings = export_model(model, fmt, args.root_rotations)
    write_text(Path(args.output), text, inputs=[model_file(args.model)])
    for line in warnings:
        warn(line)
    print(f"exported model '{model.name}' ({len(model.bodies)} bodies, {model.nq} joint coordinates)"
          f" as {fmt} -> {args.output}")
    return 0
