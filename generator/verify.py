"""``spacegen verify``: every implementation of the generated functions against the numeric
reference, on seeded states.

Implementations (columns): the generated C (compiled, called through
:mod:`generator.build.binding`), the CasADi functions of ``<name>_casadi.py``, and, where
installed and asked for, Pinocchio (the functions of :data:`PINOCCHIO`) and biorbd (those of
:data:`BIORBD`: ``trunk_acc`` through ForwardDynamicsFreeFloatingBase on the exported bioMod).  The
states are :func:`generator.vectors.seeded_cases`; each cell is the worst relative error
(:func:`generator.vectors.errors`) of one function in one implementation, and fails above
the function's tolerance (:data:`generator.vectors.TOLERANCE`; :data:`EXTERNAL_TOL` for the
libraries, whose algorithms differ).  The self-test program ``<name>_selftest.c``, where
present, is compiled and run as well.
"""

from __future__ import annotations

import importlib.util
import math
import re
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from threadpoolctl import threadpool_limits

from generator import registry, vectors
from generator.build import compile_selftest, load_with_integrators, run_tool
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
_MODULES = {"pinocchio": "pinocchio", "biorbd": "biorbd_casadi"}

Outputs = dict[str, np.ndarray]
Call = Callable[[registry.Entry, dict], "tuple[dict, int | None, Outputs] | None"]
"""An implementation: (entry, inputs) -> (the inputs it used, status, outputs), or None
where it has no such function (or cannot take this state)."""


@dataclass
class Cell:
    """The worst case of one function in one implementation: the one of the largest
    error relative to its tolerance."""

    tol: float = 0.0
    rel: float = 0.0
    n: int = 0
    state: int = -1
    scale: str = ""
    output: str = ""
    index: int = 0
    status: str = ""
    """A returned status that differs from the reference's, as text."""

    @property
    def failed(self) -> bool:
        return bool(self.status) or not self.rel <= self.tol

    def add(self, rel: float, tol: float, state: int, scale: str, output: str, index: int) -> None:
        ratio = rel / tol
        if self.state < 0 or not ratio <= self.rel / self.tol:
            self.rel, self.tol, self.state, self.scale, self.output, self.index = rel, tol, state, scale, output, index


@dataclass
class Report:
    model: Model
    real: str
    states: int
    seed: int
    columns: list[str]
    cells: dict[tuple[str, str], Cell] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    selftest: tuple[int, str] | None = None
    """(exit status, output) of the self-test program, when there was one."""

    def failures(self) -> list[str]:
        lines = []
        for (fn, col), c in self.cells.items():
            if c.status:
                lines.append(f"{fn} ({col}): state {c.state} ({c.scale}) {c.status}")
            elif c.failed:
                lines.append(f"{fn} ({col}): relative error {c.rel:.3g} > {c.tol:g} at state {c.state}"
                             f" ({c.scale}, seed {self.seed}), {c.output}[{c.index}]")
        if self.selftest is not None and self.selftest[0] != 0:
            bad = [ln.split()[0] for ln in self.selftest[1].splitlines() if ln.rstrip().endswith("FAIL")]
            why = [f"{', '.join(bad)} failed"] if bad else []
            if self.selftest[0] == TIMED_OUT and self.selftest[1].rstrip().endswith("; killed"):
                why.append(f"did not finish within {SELFTEST_TIMEOUT:g} s")
            lines.append(f"self-test program: exit status {self.selftest[0]}"
                         + (f" ({'; '.join(why)})" if why else ""))
        return lines

    @property
    def ok(self) -> bool:
        return not self.failures()


def _c(model: Model, files: dict) -> tuple[Call, str]:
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


def _casadi(model: Model, text: str, folder: Path | None = None) -> Call:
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


def _pinocchio(model: Model) -> Call:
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


def _biorbd(model: Model, folder: Path) -> tuple[Call | None, str]:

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
        if abs(math.cos(q6[4])) < 0.2:      # Euler angles near gimbal lock: ill-conditioned rates
            return None
        return dict(ins, p=defaults), None, BIORBD[entry.name](fd, q6, qd6, ins)
    return call, ""


def _biorbd_trunk_acc(fd, q6, qd6, ins) -> Outputs:
    qdd6 = np.array(fd(np.concatenate([q6, ins["q"]]), np.concatenate([qd6, ins["qd"]]), ins["qdd"])).ravel()
    return {"dW01": biorbd.trunk_acc_from_root(q6, qd6, qdd6)}


BIORBD: dict[str, Callable[..., Outputs]] = {"trunk_acc": _biorbd_trunk_acc}
"""biorbd's implementation of the registry functions it has, by name: (forward dynamics,
root coordinates and rates, inputs) -> outputs, at the model's default parameters."""


SELFTEST_TIMEOUT = 600.0
"""Seconds the self-test program may run; one that runs longer is killed, and fails."""
TIMED_OUT = -9
"""The self-test's exit status when it was killed for running past :data:`SELFTEST_TIMEOUT`
(that of a process killed by SIGKILL)."""


def _text(out) -> str:
    return out.decode(errors="replace") if isinstance(out, bytes) else (out or "")


def run_selftest(model: Model, files: dict, folder: Path) -> tuple[int, str]:
    """Compile ``<name>_selftest.c`` with the C in ``files`` (strict flags) and run it.  A
    program still running after SELFTEST_TIMEOUT seconds is killed: (TIMED_OUT, its output
    so far and a last line saying so)."""
    exe = compile_selftest(model, files, folder)
    try:
        res = run_tool([str(exe)], timeout=SELFTEST_TIMEOUT)
    except subprocess.TimeoutExpired as e:
        return TIMED_OUT, (_text(e.stdout) + _text(e.stderr)
                           + f"{exe.name}: did not finish within {SELFTEST_TIMEOUT:g} s; killed\n")
    return res.returncode, res.stdout + res.stderr


MAX_STATES = 100000
"""The most seeded states per function that verify takes."""


def check_options(states: int, seed: int, libraries: tuple[str, ...] = ()) -> None:
    """A SpacegenError naming the option unless ``states``, ``seed`` and ``libraries`` can
    be verified with."""
    if states < 1:
        raise SpacegenError(f"--states: at least 1 state, got {states}")
    if states > MAX_STATES:
        raise SpacegenError(f"--states: at most {MAX_STATES} states, got {states}")
    if seed < 0:
        raise SpacegenError(f"--seed {seed}: the seed of the states must be a whole number >= 0")
    unknown = [lib for lib in libraries if lib not in LIBRARIES]
    if unknown:
        raise SpacegenError(f"--with: unknown library {', '.join(unknown)} (expected {', '.join(LIBRARIES)})")


def verify(model: Model, files: dict, *, states: int = 10, seed: int = 1, libraries: tuple[str, ...] = (),
           selftest: bool = True, progress: Callable[[str], None] | None = None,
           folder: Path | None = None) -> Report:
    """Run every implementation on ``states`` seeded states of every registry function.
    ``folder``: where ``files`` were read (:func:`read_generated`), for the messages about
    a file there that cannot be used."""
    say = progress or (lambda msg: None)
    check_options(states, seed, libraries)
    say("compiling the C")
    c_call, real = _c(model, files)
    impls: dict[str, tuple[Call, float | None]] = {"C": (c_call, None)}
    report = Report(model, real, states, seed, [])
    casadi_text = files.get(f"{model.name}_casadi.py")
    if isinstance(casadi_text, str):
        say("building the CasADi functions")
        impls["CasADi"] = (_casadi(model, casadi_text, folder), None)
    else:
        report.skipped["CasADi"] = f"no {model.name}_casadi.py"
    with tempfile.TemporaryDirectory(prefix="spacegen-verify-") as tmp:
        for lib in libraries:
            name = "Pinocchio" if lib == "pinocchio" else "biorbd"
            if importlib.util.find_spec(_MODULES[lib]) is None:
                report.skipped[name] = f"{_MODULES[lib]} is not installed"
                continue
            if lib == "pinocchio":
                impls[name] = (_pinocchio(model), EXTERNAL_TOL)
            else:
                call, why = _biorbd(model, Path(tmp))
                if call is None:
                    report.skipped[name] = why
                else:
                    impls[name] = (call, EXTERNAL_TOL)
        report.columns = list(impls)
        say(f"running {', '.join(impls)} and the reference on {states} states of {len(registry.ENTRIES)} functions")
        with threadpool_limits(1):
            for entry in registry.ENTRIES:
                _check_entry(report, entry, model, impls, states, seed)
        if selftest and isinstance(files.get(f"{model.name}_selftest.c"), str):
            say("compiling and running the self-test program")
            report.selftest = run_selftest(model, files, Path(tmp))
    return report


def _check_entry(report: Report, entry, model: Model, impls, states: int, seed: int) -> None:
    cases = vectors.seeded_cases(entry, model, states, seed)
    for col, (call, tol) in impls.items():
        cell = Cell()
        for k, case in enumerate(cases):
            case_tol = case.tolerance(entry.name, report.real if col == "C" else "double") if tol is None else tol
            got = call(entry, case.inputs)
            if got is None:
                continue
            used, status, outs = got
            want_status, want = (case.returns, case.outputs) if used is case.inputs else \
                vectors.expected(entry, model, used)
            cell.n += 1
            if status != want_status and not cell.status:
                cell.state, cell.scale, cell.status = k, case.scale, f"returned {status}, expected {want_status}"
            if cell.status:
                continue
            for name, value in outs.items():
                parts = vectors.part_ids(entry, name, model, **({"nsteps": used["nsteps"]} if "nsteps" in used else {}))
                rel, _, i = vectors.errors(value, want[name], parts)
                cell.add(rel, case_tol, k, case.scale, name, i)
        if cell.n:
            report.cells[(entry.name, col)] = cell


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
