"""The implementations that verify runs, each as a :data:`Call`: the generated C (compiled, called
through :mod:`generator.build.binding`), the CasADi functions of ``<name>_casadi.py``, Pinocchio
(the functions of :data:`PINOCCHIO`) and biorbd (those of :data:`BIORBD`: ``trunk_acc`` through
ForwardDynamicsFreeFloatingBase on the exported bioMod)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from generator import registry, vectors
from generator.build import load_with_integrators
from generator.emit.casadi import load_module
from generator.errors import SpacegenError
from generator.interop import biorbd
from generator.interop import pinocchio as bridge
from generator.interop.biomod import export_biomod
from generator.model import Model
from generator.reference import State

EXTERNAL_TOL = 1e-9
"""Tolerance of Pinocchio and biorbd against the reference (other algorithms, and for biorbd
Euler-angle root coordinates)."""
LIBRARIES = ("pinocchio", "biorbd")
MODULES = {"pinocchio": "pinocchio", "biorbd": "biorbd_casadi"}
"""The Python module of each of :data:`LIBRARIES`."""

Outputs = dict[str, np.ndarray]
LEFT_OUT = "left out"
"""What a :data:`Call` returns for a state it cannot take (its function exists)."""
Call = Callable[[registry.Entry, dict], "tuple[dict, int | None, Outputs] | str | None"]
"""An implementation: (entry, inputs) -> (the inputs it used, status, outputs); None where
it has no such function; :data:`LEFT_OUT` for a state it cannot take."""
GIMBAL_MIN = 0.2
"""biorbd takes the states whose root's second Euler angle b has |cos b| at least this
(nearer gimbal lock its Euler-angle rates are ill-conditioned)."""
WHY_LEFT_OUT = {"biorbd": f"its root's Euler angles near gimbal lock, |cos b| < {GIMBAL_MIN:g}"}
"""Why an implementation leaves states out, by column."""


def load_c(model: Model, files: dict) -> tuple[Call, str]:
    """The compiled C of ``files``, and its real type."""
    cm, ci = load_with_integrators(model, files)

    def call(entry, ins):
        lib = ci if entry.family == "integrator" else cm
        kw = {a.name: ins[a.name] for a in entry.inputs}
        if model.n_params == 0:
            kw["p"] = None
        res = lib.call(entry.name, **kw)
        res = res if isinstance(res, tuple) else (res,)
        status = None
        if entry.returns != "void":
            status, res = res[0], res[1:]
        return ins, status, {a.name: np.asarray(r, float) for a, r in zip(vectors.checked_outputs(entry), res)}
    return call, cm.real


def load_casadi(model: Model, text: str, folder: Path | None = None) -> Call:
    """The CasADi module ``text``; ``folder``: where it was read, for the message when it cannot be loaded."""
    try:
        mod = load_module(text, f"{model.name}_casadi_verify")
        fns = mod.functions()
    except Exception as e:  # noqa: BLE001 -- whatever a truncated or edited module raises
        if folder is None:
            raise
        # its recorded model hash can still be right (check_model_hash): bad input, not a traceback
        path = folder / f"{model.name}_casadi.py"
        where = f" at line {e.lineno}" if isinstance(e, SyntaxError) and e.lineno else ""
        raise SpacegenError(f"{path}: cannot be loaded{where} ({type(e).__name__}: {e}); regenerate it"
                            f" with spacegen generate MODEL -o {folder}") from None

    def call(entry, ins):
        arr = lambda name: np.asarray(ins[name], float)  # noqa: E731
        if entry.name in fns:
            res = fns[entry.name](**{a.name: arr(a.name) for a in entry.inputs})
            return ins, None, {a.name: np.ravel(np.array(res[a.name], float)) for a in entry.outputs}
        if entry.family != "pair":
            return None
        # the module builds a pair function from its scalar arguments; the status is its first output
        fn = getattr(mod, entry.name)(*(ins[a.name] for a in entry.inputs if not a.is_array))
        r = fn(*(arr(a.name) for a in entry.inputs if a.is_array))
        (out,) = entry.outputs
        return ins, int(float(r[0])), {out.name: np.concatenate([np.ravel(np.array(x, float)) for x in r[1:]])}
    return call


def _pinocchio_trunk_acc(pin, built, model: Model, st: State) -> Outputs:
    return {"dW01": bridge.trunk_acc(model, st, built)}


def _pinocchio_body_poses(pin, built, model: Model, st: State) -> Outputs:
    pm, frame_of = built
    data = pm.createData()
    q, _, _ = bridge.configuration(pm, model, st)
    pin.forwardKinematics(pm, data, q)
    return {"M0i": np.concatenate([(data.oMi[j] * pl).homogeneous.ravel() for j, pl in frame_of])}


def _pinocchio_centre(pin, built, model: Model, st: State):
    """Pinocchio's data after centerOfMass, the configuration and velocity, com and its velocity."""
    pm, _ = built
    data = pm.createData()
    q, v, _ = bridge.configuration(pm, model, st)
    pin.centerOfMass(pm, data, q, v)
    return data, q, v, np.array(data.com[0]), np.array(data.vcom[0])


def _pinocchio_com(pin, built, model: Model, st: State) -> Outputs:
    _, _, _, com, vcom = _pinocchio_centre(pin, built, model, st)
    return {"com": com, "vcom": vcom}


def _pinocchio_momentum(pin, built, model: Model, st: State) -> Outputs:
    data, q, v, com, _ = _pinocchio_centre(pin, built, model, st)
    pin.computeCentroidalMomentum(built[0], data, q, v)
    lin, ang = np.array(data.hg.linear), np.array(data.hg.angular)
    return {"Gamma": np.concatenate([ang + np.cross(com, lin), lin])}


PINOCCHIO: dict[str, Callable[..., Outputs]] = {
    "trunk_acc": _pinocchio_trunk_acc, "com": _pinocchio_com, "momentum": _pinocchio_momentum,
    "body_poses": _pinocchio_body_poses,
}
"""Pinocchio's implementation of the registry functions it has, by name: (the pinocchio
module, :func:`generator.interop.pinocchio.build`'s model, our model, the state) -> outputs."""


def load_pinocchio(model: Model) -> Call:
    """Pinocchio's functions of :data:`PINOCCHIO` on ``model``."""
    try:
        import pinocchio as pin
    except Exception as e:  # noqa: BLE001 -- found (find_spec) but broken: bad input, not a traceback
        raise SpacegenError(f"pinocchio is installed but cannot be imported ({type(e).__name__}: {e})") from None

    built: dict[bytes, Any] = {}

    def call(entry, ins):
        if entry.name not in PINOCCHIO:
            return None
        p = np.asarray(ins["p"], float)
        key = p.tobytes()
        if key not in built:
            built[key] = bridge.build(model, p if len(p) else None)
        z = np.zeros(model.nq)
        st = State(np.reshape(ins["M01"], (4, 4)), ins.get("W01", np.zeros(6)), ins["q"], ins.get("qd", z),
                   ins.get("qdd", z), p)
        return ins, None, PINOCCHIO[entry.name](pin, built[key], model, st)
    return call


def load_biorbd(model: Model, folder: Path) -> tuple[Call | None, str]:
    """biorbd's functions of :data:`BIORBD` on ``model``, exported as a bioMod into ``folder``;
    (None, why) when the bioMod's coordinates are not those of ``model``."""
    text, _ = export_biomod(model)
    path = folder / f"{model.name}.bioMod"
    path.write_text(text)
    fd, bm = biorbd.biorbd_forward_dynamics(path)
    if bm.nbQ() != 6 + model.nq:
        return None, f"the exported bioMod has {bm.nbQ()} coordinates, not 6 + {model.nq}"
    defaults = model.default_parameters()

    def call(entry, ins):
        if entry.name not in BIORBD:
            return None
        q6, qd6 = biorbd.root_state(np.reshape(ins["M01"], (4, 4)), ins["W01"])
        if abs(math.cos(q6[4])) < GIMBAL_MIN:
            return LEFT_OUT
        return dict(ins, p=defaults), None, BIORBD[entry.name](fd, q6, qd6, ins)
    return call, ""


def _biorbd_trunk_acc(fd, q6, qd6, ins) -> Outputs:
    qdd6 = np.array(fd(np.concatenate([q6, ins["q"]]), np.concatenate([qd6, ins["qd"]]), ins["qdd"])).ravel()
    return {"dW01": biorbd.trunk_acc_from_root(q6, qd6, qdd6)}


BIORBD: dict[str, Callable[..., Outputs]] = {"trunk_acc": _biorbd_trunk_acc}
"""biorbd's implementation of the registry functions it has, by name: (forward dynamics,
root coordinates and rates, inputs) -> outputs, at the model's default parameters."""
