"""The registry of generated functions: one entry per function, the only list of them.

Each :class:`Entry` names a function, its arguments in C order with their sizes as
formulas of the model's dimensions, and a one-line doc.  Every consumer derives
what it needs from here: the expansion checks its functions against the entries,
the C header gets a ``<MODEL>_<FUNCTION>_<ARG>_SIZE`` macro per array, the CasADi
module and its ``.casadi`` files cover the entries marked ``casadi``, the C gets a
``<name>_<function>_batch`` kernel (declaration and binding) for the entries marked
``batch``, the ctypes binding builds one method per entry, the test vectors and
``spacegen verify`` take each output's parts (:class:`Parts`), the float tolerance, the
edge cases and whether it solves the trunk system from its entry, and the tests iterate
over the entries.

Dimensions (see :func:`dims`): ``nq`` joint coordinates, ``np`` parameters, ``nb``
bodies, ``nx = 18 + 2 nq`` the optimal-control state.
"""

from __future__ import annotations

import ast
from collections.abc import Sized
from dataclasses import dataclass
from typing import Protocol


class ModelDims(Protocol):
    """What the size formulas read of a model (:class:`generator.model.Model` has it)."""

    @property
    def nq(self) -> int: ...

    @property
    def n_params(self) -> int: ...

    @property
    def bodies(self) -> Sized: ...

METHODS = ("taylor2", "rk4")
"""The integrators' methods, in the order of their codes in ``<name>_simulate``."""
METHOD_CODE = {m: k for k, m in enumerate(METHODS)}
DEFAULT_METHOD = "rk4"
SIM_COLUMNS = 24
"""Values per row of ``<name>_simulate``: M01 top rows (12), W01 (6), com (3), h about com (3)."""

STATE_LAYOUT = """\
x[0:12]          the top three rows of M01, row-major: R00 R01 R02 t0 R10 R11 R12 t1 R20 R21 R22 t2
x[12:18]         W01 = (wx wy wz vx vy vz), trunk frame
x[18:18+nq]      q
x[18+nq:18+2nq]  qd
u[0:nq]          qdd, held constant over a step"""

BATCH_LAYOUT = """\
<name>_<function>_batch(int n, ...) takes the scalar function's arguments for n states at once,
component-major ("structure of arrays"): component i of state s of every array argument, input
or output, is at X[i*n + s] (an argument of size m holds m*n values; p too, which stays NULL when
the model has no parameters).  Scalar arguments (dt, method, nsteps) are shared by all states.
n <= 0 does nothing."""

LIMB_SAMPLES = {"taylor2": 1, "rk4": 3}
"""(q, qd, qdd) samples per step: at t (taylor2); at t, t + dt/2, t + dt (rk4)."""


def dims(model: ModelDims) -> dict[str, int]:
    """The names that size formulas may use."""
    return {"nq": model.nq, "np": model.n_params, "nb": len(model.bodies), "nx": 18 + 2 * model.nq}


def size_macro(entry: Entry, arg: Arg) -> str:
    """``<FUNCTION>_<OUTPUT>`` of the header's ``<MODEL>_<FUNCTION>_<OUTPUT>_SIZE`` macro."""
    return f"{entry.name}_{arg.name}".upper()


def sized_outputs() -> list[tuple[Entry, Arg]]:
    """The outputs whose size the model fixes, each with a size macro in the header (the
    flight loop's output depends on its step count)."""
    return [(e, a) for e in ENTRIES for a in e.outputs if "nsteps" not in a.size]


def nx(model: ModelDims) -> int:
    return dims(model)["nx"]


_ALLOWED = (ast.Expression, ast.BinOp, ast.Add, ast.Mult, ast.Constant, ast.Name, ast.Load)


def _check_formula(formula: str, what: str) -> None:
    tree = ast.parse(formula, mode="eval")
    if not all(isinstance(n, _ALLOWED) for n in ast.walk(tree)):
        raise ValueError(f"{what}: {formula!r} is not a sum of products")


@dataclass(frozen=True)
class Parts:
    """How an output splits into the homogeneous parts its error is measured by
    (:func:`generator.vectors.part_ids`): blocks of ``block`` values (a formula, as
    :attr:`Arg.size`) that tile it (one per body, per row), each split into ``groups``, one
    part each, of indices within the block: integers, or ranges ``"start:stop"`` whose ends
    are formulas.  No block: the whole output is one part."""

    block: str = ""
    groups: tuple[tuple[int | str, ...], ...] = ()

    def __post_init__(self):
        ends = [e for g in self.groups for i in g if isinstance(i, str) for e in i.split(":")]
        for f in ([self.block] if self.block else []) + ends:
            _check_formula(f, "parts")

    def indices(self, model: ModelDims) -> tuple[int, list[list[int]]]:
        """(block size, each group's indices) for ``model``."""
        def expand(i: int | str) -> list[int]:
            if isinstance(i, int):
                return [i]
            start, stop = (evaluate(e, model) for e in i.split(":"))
            return list(range(start, stop))
        return evaluate(self.block, model), [[k for i in g for k in expand(i)] for g in self.groups]


def _triangle(n: int) -> tuple[tuple[int, ...], ...]:
    """The parts of the row-major upper triangle of an n x n matrix cut after its third row
    and column: the top-left block, the top-right one, the bottom-right one."""
    upper = [(r, c) for r in range(n) for c in range(r, n)]
    block = [0 if c < 3 else (1 if r < 3 else 2) for r, c in upper]
    return tuple(tuple(k for k, g in enumerate(block) if g == part) for part in range(3))


ROTATION = (0, 1, 2, 4, 5, 6, 8, 9, 10)
"""The rotation block's entries in a pose's 12 or 16 row-major values."""
_TRANSLATION = (3, 7, 11)
WHOLE = Parts()
POSE = Parts("16", (ROTATION, _TRANSLATION, (12, 13, 14, 15)))
ROWS = Parts("12", (ROTATION, _TRANSLATION))
"""The top three rows of a pose (or of H = [[G, a]]): rotation (G) and translation (a)."""
TWIST = Parts("6", ((0, 1, 2), (3, 4, 5)))
SYSTEM = Parts("21", _triangle(6))
"""A's upper triangle: the inertia I_O, the coupling m skew3(c), the mass block m 1."""
JSTAR = Parts("10", _triangle(4))
"""J*'s upper triangle: int x x^T dm, m c, m."""
STATE = Parts("nx", (ROTATION, _TRANSLATION, ("12:18",), ("18:18+nq",), ("18+nq:18+2*nq",)))
"""x (:data:`STATE_LAYOUT`): the pose's rotation and translation, the twist (one part, as
W01'), q, qd."""
SIM_ROW = Parts(str(SIM_COLUMNS), (ROTATION, _TRANSLATION, (12, 13, 14), (15, 16, 17), (18, 19, 20),
                                   (21, 22, 23)))


@dataclass(frozen=True)
class Arg:
    """One argument.  ``kind``: ``in``/``out`` (const/non-const arrays of ``size``
    reals), ``inout`` (an array updated in place), or the scalars ``real``, ``int`` and
    ``long`` (a C ``long``: a step count)."""

    name: str
    size: str = "1"
    """A formula of :func:`dims`' names, sums and products of integers: ``16*nb``."""
    kind: str = "in"
    doc: str = ""
    default: float | None = None
    """The binding's default for a scalar (none: the caller must give it)."""
    shape: tuple[str, ...] = ()
    """The numpy shape of one state of it (formulas as ``size``): the binding returns an
    output in it, and takes an input flat or in it; flat only if empty."""
    optional: bool = False
    """May be NULL when its size is 0 (``p`` of a model without parameters)."""
    parts: Parts | None = None
    """An array the call writes (``out``, ``inout``): its parts (:class:`Parts`; one part:
    :data:`WHOLE`).  The angular half of W01' is not a part of its own: it comes out of the
    coupled 6x6 system, whose rounding follows the whole of it."""

    def __post_init__(self):
        _check_formula(self.size, f"size of {self.name}")
        if self.kind in ("out", "inout") and self.parts is None:
            raise ValueError(f"{self.name}: an {self.kind} argument needs its parts")

    @property
    def is_array(self) -> bool:
        return self.kind in ("in", "out", "inout")

    def length(self, model: ModelDims, **scalars: int) -> int:
        return evaluate(self.size, model, **scalars)

    def dims_of(self, model: ModelDims, **scalars: int) -> tuple[int, ...]:
        if not self.shape:
            return (self.length(model, **scalars),)
        return tuple(evaluate(s, model, **scalars) for s in self.shape)


def evaluate(formula: str, model: ModelDims, **scalars: int) -> int:
    """The formula's value for ``model``; ``scalars``: integer arguments it names (``nsteps``)."""
    names = {**dims(model), **scalars}
    return int(eval(compile(ast.parse(formula, mode="eval"), "<size>", "eval"), {"__builtins__": {}}, names))


@dataclass(frozen=True)
class Entry:
    name: str
    args: tuple[Arg, ...]
    doc: str
    family: str
    """``expression`` (straight-line code from the expansion), ``pair`` (hand-written C over
    ``body_kinematics`` for a pair of bodies) or ``integrator`` (hand-written C over ``trunk_acc``)."""
    float_tol: float
    """Largest relative error (as :func:`generator.vectors.errors` measures it) of the C in
    float; docs/verification.md gives the measurements it rests on."""
    returns: str = "void"
    """The C return type: ``void``, or ``int`` (a status)."""
    casadi: bool = True
    """Built as a ``casadi.Function`` in ``<name>_casadi.py`` and saved as ``<name>_<function>.casadi``."""
    batch: bool = False
    """Also generated as ``<name>_<function>_batch(int n, ...)``: the same arguments for n states at
    once, component-major (:data:`BATCH_LAYOUT`); bound as ``call_batch``."""
    solves_trunk: bool = False
    """Solves the 6x6 trunk system, directly or through trunk_acc: its error may grow with
    the system's condition number (:func:`generator.vectors.tolerance`)."""
    edge: tuple[tuple[str, int | str], ...] = ()
    """The edge cases of its test vectors: each sets one argument of a unit-scale case to a
    value it refuses with status -1 (an integer, or a formula of :func:`dims`' names)."""

    @property
    def inputs(self) -> tuple[Arg, ...]:
        return tuple(a for a in self.args if a.kind != "out")

    @property
    def outputs(self) -> tuple[Arg, ...]:
        return tuple(a for a in self.args if a.kind == "out")

    def arg(self, name: str) -> Arg:
        return next(a for a in self.args if a.name == name)


M01 = Arg("M01", "16", doc="trunk pose in the inertial frame, row-major 4x4", shape=("4", "4"))
W01 = Arg("W01", "6", doc="trunk twist (wx wy wz vx vy vz), trunk frame, rad/s and m/s")
Q = Arg("q", "nq", doc="joint coordinates, model order (rad, m)")
QD = Arg("qd", "nq", doc="joint rates, model order (rad/s, m/s)")
QDD = Arg("qdd", "nq", doc="joint accelerations, model order (rad/s^2, m/s^2)")
P = Arg("p", "np", doc="model parameters ([parameters] order); NULL when the model has none", optional=True)

ENTRIES: tuple[Entry, ...] = (
    Entry("trunk_acc", (M01, W01, Q, QD, QDD, P,
                        Arg("dW01", "6", "out", "trunk acceleration W01' (dwx dwy dwz ax ay az), trunk frame",
                            parts=WHOLE)),
          "The trunk acceleration W01' from prescribed joint motion, free flight.", "expression", float_tol=5e-5,
          batch=True, solves_trunk=True),
    Entry("trunk_system", (M01, W01, Q, QD, QDD, P,
                           Arg("A", "21", "out", "upper triangle, row-major, of the symmetric 6x6 matrix",
                               parts=SYSTEM),
                           Arg("b", "6", "out", "right-hand side (tau*, f*)", parts=TWIST)),
          "The 6x6 trunk system A (dw, a) = b, trunk frame.", "expression", float_tol=2e-5, batch=True),
    Entry("composite", (Q, P, Arg("Jstar", "10", "out", "J* upper triangle: J00 J01 J02 J03 J11 J12 J13 J22 J23 J33",
                                  parts=JSTAR)),
          "The composite pseudo-inertia J* in the trunk frame.", "expression", float_tol=2e-5),
    Entry("momentum", (M01, W01, Q, QD, P,
                       Arg("Gamma", "6", "out", "(hx hy hz px py pz): angular momentum about the inertial origin,"
                                                " linear momentum", parts=TWIST)),
          "The whole-body momentum Gamma in the inertial frame.", "expression", float_tol=2e-5, batch=True),
    Entry("com", (M01, W01, Q, QD, P,
                  Arg("com", "3", "out", "centre of mass, inertial frame, m", parts=WHOLE),
                  Arg("vcom", "3", "out", "its velocity, inertial frame, m/s", parts=WHOLE)),
          "The whole-body centre of mass and its velocity.", "expression", float_tol=1e-5, batch=True),
    Entry("body_poses", (M01, Q, P, Arg("M0i", "16*nb", "out", "row-major 4x4 pose M_0i of each body, model order",
                                        shape=("nb", "4", "4"), parts=POSE)),
          "Every body's pose M_0i in the inertial frame.", "expression", float_tol=1e-5, batch=True),
    Entry("body_kinematics", (Q, QD, QDD, P,
                              Arg("M1i", "12*nb", "out", "per body, the top 3 rows of M_1i, row-major (12 each)",
                                  parts=ROWS),
                              Arg("W1i", "6*nb", "out", "per body, the twist of W_1i (wx wy wz vx vy vz) (6 each)",
                                  parts=TWIST),
                              Arg("H1i", "12*nb", "out", "per body, the top 3 rows of H_1i = [[G, a]], row-major"
                                                         " (12 each)", parts=ROWS)),
          "Every body's pose, velocity and acceleration relative to the trunk, in the trunk frame.", "expression",
          float_tol=5e-5),
    Entry("isa", (Arg("a", kind="int", doc="body index of the reference body"),
                  Arg("b", kind="int", doc="body index of the moving body"), Q, QD, P,
                  Arg("omega_min", kind="real", default=0.1, doc="rad/s: below it, no rotation axis"),
                  Arg("v_min", kind="real", default=0.01, doc="m/s: below it (and omega_min), no axis at all"),
                  Arg("out", "8", "out", "U (3), P (3), pitch, |w|, in a's frame",
                      parts=Parts("8", ((0, 1, 2), (3, 4, 5, 6), (7,))))),
          "The instantaneous screw axis of b relative to a: 1 rotation, 2 translation, 0 undefined,"
          " -1 bad index.", "pair", float_tol=5e-5, returns="int", casadi=False, edge=(("b", "nb"),)),
    Entry("acc_centre", (Arg("a", kind="int", doc="body index of the reference body"),
                         Arg("b", kind="int", doc="body index of the moving body"), Q, QD, QDD, P,
                         Arg("cond_max", kind="real", default=100.0, doc="largest accepted condition number of G"),
                         Arg("out", "4", "out", "P* (3) in a's frame and cond_F(G)",
                             parts=Parts("4", ((0, 1, 2), (3,))))),
          "The acceleration centre of b relative to a: 1 found, 0 not, -1 bad index.", "pair", float_tol=1e-4,
          returns="int", casadi=False, edge=(("a", -1),)),
    Entry("taylor2_step", (M01, W01, Arg("limb", "3*nq", doc="(q, qd, qdd) at t"), P,
                           Arg("dt", kind="real", doc="step, s"),
                           Arg("M01_next", "16", "out", "the pose after the step", shape=("4", "4"), parts=POSE),
                           Arg("W01_next", "6", "out", "the twist after the step", parts=TWIST)),
          "One step of SPACELIB's second-order Taylor scheme over prescribed limb motion.", "integrator",
          float_tol=1e-4, batch=True, solves_trunk=True),
    Entry("rk4_step", (M01, W01, Arg("limb", "9*nq", doc="(q, qd, qdd) at t, t + dt/2, t + dt"), P,
                       Arg("dt", kind="real", doc="step, s"),
                       Arg("M01_next", "16", "out", "the pose after the step", shape=("4", "4"), parts=POSE),
                       Arg("W01_next", "6", "out", "the twist after the step", parts=TWIST)),
          "One Munthe-Kaas RK4 step on SE(3) x R^6 over prescribed limb motion.", "integrator", float_tol=5e-5,
          batch=True, solves_trunk=True),
    Entry("ode", (Arg("x", "nx", doc="state (STATE_LAYOUT)"), Arg("u", "nq", doc="qdd"), P,
                  Arg("xdot", "nx", "out", "its time derivative", parts=STATE)),
          "f(x, u, p) -> xdot for optimal control.", "integrator", float_tol=5e-5, batch=True, solves_trunk=True),
    Entry("ode_rk4", (Arg("x", "nx", doc="state (STATE_LAYOUT)"), Arg("u", "nq", doc="qdd, held over the step"), P,
                      Arg("dt", kind="real", doc="step, s"),
                      Arg("x_next", "nx", "out", "the state after the step", parts=STATE)),
          "F(x, u, p, dt) -> x_next: one RK4 step of f for multiple shooting.", "integrator", float_tol=5e-5,
          batch=True, solves_trunk=True),
    Entry("simulate", (Arg("method", kind="int", doc="0 taylor2, 1 rk4 (METHODS)"),
                       Arg("nsteps", kind="long", doc="number of steps"), Arg("dt", kind="real", doc="step, s"),
                       Arg("limb", "nsteps*9*nq", doc="per step (q, qd, qdd) at t, t + dt/2, t + dt"), P,
                       Arg("M01", "16", "inout", "trunk pose: the initial one in, the final one out", shape=("4", "4"),
                           parts=POSE),
                       Arg("W01", "6", "inout", "trunk twist: the initial one in, the final one out", parts=TWIST),
                       Arg("out", "(nsteps+1)*24", "out", "one row of SIM_COLUMNS values per step", parts=SIM_ROW)),
          "A whole flight over prescribed limb motion: 0, or -1 for a bad method or step.", "integrator",
          float_tol=2e-4, returns="int", casadi=False, batch=True, solves_trunk=True,
          edge=(("method", len(METHODS)),)),
)

BY_NAME = {e.name: e for e in ENTRIES}


def entries(family: str | None = None, *, casadi: bool | None = None,
            batch: bool | None = None) -> tuple[Entry, ...]:
    return tuple(e for e in ENTRIES if (family is None or e.family == family)
                 and (casadi is None or e.casadi == casadi) and (batch is None or e.batch == batch))


def get(name: str) -> Entry:
    return BY_NAME[name]


def expression_names() -> tuple[str, ...]:
    return tuple(e.name for e in entries("expression"))


def check_function(entry: Entry, inputs, outputs, model: ModelDims) -> None:
    """Raise ValueError unless the expansion's arrays (``.name``, ``.size``) are the entry's."""
    want = [(a.name, a.length(model)) for a in entry.args if a.is_array]
    got = [(a.name, a.size) for a in (*inputs, *outputs)]
    if want != got:
        raise ValueError(f"the expansion of {entry.name} has arrays {got}, the registry {want}")
