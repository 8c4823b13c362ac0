"""``spacegen lock``: write the model with some joints held fixed."""

from __future__ import annotations

from pathlib import Path

from generator.cli.parser import path_arg, warn
from generator.errors import SpacegenError
from generator.fileio import write_text
from generator.model import BUNDLED_MODELS, load_model, model_file
from generator.model.lock import lock_joints, parse_lock_spec


def register(sub) -> None:
    k = sub.add_parser("lock", help="write the model with some joints held fixed (smaller generated code)",
                       description="Write a model file in which the given joints are held at fixed values:"
                                   " the bodies they moved become rigid parts of their parents, and the"
                                   " generated functions only carry the joints that move.")
    k.add_argument("model", type=path_arg, help="a model file, or a bundled model (" + ", ".join(BUNDLED_MODELS) + ")")
    k.add_argument("--lock", metavar="NAME[=VALUE],...",
                   help="joints to hold, at VALUE (rad or m; default 0)")
    k.add_argument("--keep", metavar="NAME,...", help="the joints that stay free; every other is held at 0"
                   " (or at its --lock value)")
    k.add_argument("--name", help="the new model's name (default: the model's name)")
    k.add_argument("-o", "--output", type=path_arg, required=True, help="the model file to write (TOML)")
    k.set_defaults(func=run)


def run(args) -> int:
    for option, given, what in (("--keep", args.keep, "the joints that stay free (every other is held)"),
                                ("--lock", args.lock, "the joints to hold, NAME[=VALUE]")):
        if given is not None and not given.replace(",", "").strip():
            raise SpacegenError(f"{option} {given!r}: names no joint; give {what}")
    model = load_model(args.model)
    locked = parse_lock_spec(model, args.keep, args.lock)
    res = lock_joints(model, locked, name=args.name)
    write_text(Path(args.output), res.toml(), inputs=[model_file(args.model)])
    for line in res.warnings:
        warn(line)
    m = res.model
    print(f"locked {len(locked)} of the {model.nq} joints of '{model.name}': model '{m.name}' with"
          f" {m.nq} joint coordinates ({', '.join(m.coordinates) or 'none'}) -> {args.output}")
    return 0
