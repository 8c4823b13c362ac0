"""``spacegen check``: validate a model and print its summary."""

from __future__ import annotations

from generator.cli.parser import MODEL_HELP, console, path_arg, warn_unused
from generator.model import load_model, mass_summary


def register(sub) -> None:
    c = sub.add_parser("check", help="validate a model and print its summary")
    c.add_argument("model", type=path_arg, nargs="?", default=None, help=MODEL_HELP)
    c.set_defaults(func=run)


def run(args) -> int:
    model = load_model(args.model)
    warn_unused(model)
    mass = mass_summary(model)
    out = console()
    out.print(f"model {model.name!r} ({model.source}): OK")
    out.print(f"  bodies: {len(model.bodies)} ({', '.join(b.name for b in model.bodies)})")
    out.print(f"  joint coordinates: {model.nq}" + (f" ({', '.join(model.coordinates)})" if model.nq else ""))
    params = ", ".join(f"{n} = {v:g}" for n, v in model.parameters)
    out.print(f"  parameters: {model.n_params}" + (f" ({params})" if params else ""))
    out.print(f"  total mass: {mass.mass:.6g} kg")
    out.print("  at the neutral pose (q = 0), trunk frame:")
    out.print(f"    centre of mass: [{', '.join(f'{x:.6g}' for x in mass.com)}] m")
    out.print("    composite inertia about the centre of mass (kg m^2):")
    for row in mass.inertia:
        out.print("      [" + ", ".join(f"{x:11.6g}" for x in row) + "]")
    return 0
