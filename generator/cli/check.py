"""``spacegen check``: validate a model and print its summary."""

from __future__ import annotations

from generator import algebra as A
from generator import reference
from generator.cli.parser import MODEL_HELP, console, path_arg, warn_unused
from generator.model import load_model


def register(sub) -> None:
    c = sub.add_parser("check", help="validate a model and print its summary")
    c.add_argument("model", type=path_arg, nargs="?", default=None, help=MODEL_HELP)
    c.set_defaults(func=run)


def run(args) -> int:
    model = load_model(args.model)
    warn_unused(model)
    res = reference.evaluate(model, reference.State.neutral(model))
    m, c1, I_G = A.inertia_from_pseudo(res.J_star)
    I_G = 0.5 * (I_G + I_G.T)      # symmetric by definition; printed so, not with rounding noise
    out = console()
    out.print(f"model {model.name!r} ({model.source}): OK")
    out.print(f"  bodies: {len(model.bodies)} ({', '.join(b.name for b in model.bodies)})")
    out.print(f"  joint coordinates: {model.nq}" + (f" ({', '.join(model.coordinates)})" if model.nq else ""))
    params = ", ".join(f"{n} = {v:g}" for n, v in model.parameters)
    out.print(f"  parameters: {model.n_params}" + (f" ({params})" if params else ""))
    out.print(f"  total mass: {m:.6g} kg")
    out.print("  at the neutral pose (q = 0), trunk frame:")
    out.print(f"    centre of mass: [{', '.join(f'{x:.6g}' for x in c1)}] m")
    out.print("    composite inertia about the centre of mass (kg m^2):")
    for row in I_G:
        out.print("      [" + ", ".join(f"{x:11.6g}" for x in row) + "]")
    return 0
