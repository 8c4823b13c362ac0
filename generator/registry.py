"""The registry of generated functions: one entry per function, the only list of them.

Each :class:`Entry` names a function, its arguments in C order with their sizes as
formulas of the model's dimensions, and a one-line doc.  Every consumer derives
what it needs from here: the expansion checks its functions against the entries,
the C header gets a ``<MODEL>_<FUNCTION>_<ARG>_SIZE`` macro per array, the CasADi
module and its ``.casadi`` files cover the entries marked ``casadi``, the C gets a
``<name>_<function>_batch`` kernel (declaration and binding) for the entries marked
``batch``, the ctypes binding builds one method per entry, and the tests iterate over
the entries.

Dimensions (see :func:`dims`): ``nq`` joint coordinates, ``np`` parameters, ``nb``
bodies, ``nx = 18 + 2 nq`` the optimal-control state.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from generator.model.format import Model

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


def dims(model: Model) -> dict[str, int]:
    """The names that size formulas may use."""
    return {"nq": model.nq, "np": model.n_params, "nb": len(model.bodies), "nx": 18 + 2 * model.nq}


def size_macro(entry: Entry, arg: Arg) -> str:
    """``<FUNCTION>_<OUTPUT>`` of the header's ``<MODEL>_<FUNCTION>_<OUTPUT>_SIZE`` macro."""
    return f"{entry.name}_{arg.name}".upper()


def sized_outputs() -> list[tuple[Entry, Arg]]:
    """The outputs whose size the model fixes, each with a size macro in the header (the
    flight loop's output depends on its step count)."""
    return [(e, a) for e in ENTRIES for a in e.outputs if "nsteps" not in a.size]


def nx(model: Model) -> int:
    return dims(model)["nx"]


_ALLOWED = (ast.Expression, ast.BinOp, ast.Add, ast.Mult, ast.Constant, ast.Name, ast.Load)


@dataclass(frozen=True)
class Arg:
    """One argument.  ``kind``: ``in``/``out`` (const/non-const arrays of ``size``
    reals), ``inout`` (an array updated in place), or the scalars ``real`` and ``int``."""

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

    def __post_init__(self):
        tree = ast.parse(self.size, mode="eval")
        if not all(isinstance(n, _ALLOWED) for n in ast.walk(tree)):
            raise ValueError(f"size of {self.name}: {self.size!r} is not a sum of products")

    @property
    def is_array(self) -> bool:
        return self.kind in ("in", "out", "inout")

    def length(self, model: Model, **scalars: int) -> int:
        return evaluate(self.size, model, **scalars)

    def dims_of(self, model: Model, **scalars: int) -> tuple[int, ...]:
        if not self.shape:
            return (self.length(model, **scalars),)
        return tuple(evaluate(s, model, **scalars) for s in self.shape)


def evaluate(formula: str, model: Model, **scalars: int) -> int:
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
    returns: str = "void"
    """The C return type: ``void``, or ``int`` (a status)."""
    casadi: bool = True
    """Built as a ``casadi.Function`` in ``<name>_casadi.py`` and saved as ``<name>_<function>.casadi``."""
    batch: bool = False
    """Also generated as ``<name>_<function>_batch(int n, ...)``: the same arguments for n states at
    once, component-major (:data:`BATCH_LAYOUT`); bound as ``call_batch``."""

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
                        Arg("dW01", "6", "out", "trunk acceleration W01' (dwx dwy dwz ax ay az), trunk frame")),
          "The trunk acceleration W01' from prescribed joint motion, free flight.", "expression", batch=True),
    Entry("trunk_system", (M01, W01, Q, QD, QDD, P,
                           Arg("A", "21", "out", "upper triangle, row-major, of the symmetric 6x6 matrix"),
                           Arg("b", "6", "out", "right-hand side (tau*, f*)")),
          "The 6x6 trunk system A (dw, a) = b, trunk frame.", "expression", batch=True),
    Entry("composite", (Q, P, Arg("Jstar", "10", "out", "J* upper triangle: J00 J01 J02 J03 J11 J12 J13 J22 J23 J33")),
          "The composite pseudo-inertia J* in the trunk frame.", "expression"),
    Entry("momentum", (M01, W01, Q, QD, P,
                       Arg("Gamma", "6", "out", "(hx hy hz px py pz): angular momentum about the inertial origin,"
                                                " linear momentum")),
          "The whole-body momentum Gamma in the inertial frame.", "expression", batch=True),
    Entry("com", (M01, W01, Q, QD, P,
                  Arg("com", "3", "out", "centre of mass, inertial frame, m"),
                  Arg("vcom", "3", "out", "its velocity, inertial frame, m/s")),
          "The whole-body centre of mass and its velocity.", "expression", batch=True),
    Entry("body_poses", (M01, Q, P, Arg("M0i", "16*nb", "out", "row-major 4x4 pose M_0i of each body, model order",
                                        shape=("nb", "4", "4"))),
          "Every body's pose M_0i in the inertial frame.", "expression", batch=True),
    Entry("body_kinematics", (Q, QD, QDD, P,
                              Arg("M1i", "12*nb", "out", "per body, the top 3 rows of M_1i, row-major (12 each)"),
                              Arg("W1i", "6*nb", "out", "per body, the twist of W_1i (wx wy wz vx vy vz) (6 each)"),
                              Arg("H1i", "12*nb", "out", "per body, the top 3 rows of H_1i = [[G, a]], row-major"
                                                         " (12 each)")),
          "Every body's pose, velocity and acceleration relative to the trunk, in the trunk frame.", "expression"),
    Entry("isa", (Arg("a", kind="int", doc="body index of the reference body"),
                  Arg("b", kind="int", doc="body index of the moving body"), Q, QD, P,
                  Arg("omega_min", kind="real", default=0.1, doc="rad/s: below it, no rotation axis"),
                  Arg("v_min", kind="real", default=0.01, doc="m/s: below it (and omega_min), no axis at all"),
                  Arg("out", "8", "out", "U (3), P (3), pitch, |w|, in a's frame")),
          "The instantaneous screw axis of b relative to a: 1 rotation, 2 translation, 0 undefined,"
          " -1 bad index.", "pair", returns="int", casadi=False),
    Entry("acc_centre", (Arg("a", kind="int", doc="body index of the reference body"),
                         Arg("b", kind="int", doc="body index of the moving body"), Q, QD, QDD, P,
                         Arg("cond_max", kind="real", default=100.0, doc="largest accepted condition number of G"),
                         Arg("out", "4", "out", "P* (3) in a's frame and cond_F(G)")),
          "The acceleration centre of b relative to a: 1 found, 0 not, -1 bad index.", "pair", returns="int",
          casadi=False),
    Entry("taylor2_step", (M01, W01, Arg("limb", "3*nq", doc="(q, qd, qdd) at t"), P,
                           Arg("dt", kind="real", doc="step, s"),
                           Arg("M01_next", "16", "out", "the pose after the step", shape=("4", "4")),
                           Arg("W01_next", "6", "out", "the twist after the step")),
          "One step of SPACELIB's second-order Taylor scheme over prescribed limb motion.", "integrator",
          batch=True),
    Entry("rk4_step", (M01, W01, Arg("limb", "9*nq", doc="(q, qd, qdd) at t, t + dt/2, t + dt"), P,
                       Arg("dt", kind="real", doc="step, s"),
                       Arg("M01_next", "16", "out", "the pose after the step", shape=("4", "4")),
                       Arg("W01_next", "6", "out", "the twist after the step")),
          "One Munthe-Kaas RK4 step on SE(3) x R^6 over prescribed limb motion.", "integrator", batch=True),
    Entry("ode", (Arg("x", "nx", doc="state (STATE_LAYOUT)"), Arg("u", "nq", doc="qdd"), P,
                  Arg("xdot", "nx", "out", "its time derivative")),
          "f(x, u, p) -> xdot for optimal control.", "integrator", batch=True),
    Entry("ode_rk4", (Arg("x", "nx", doc="state (STATE_LAYOUT)"), Arg("u", "nq", doc="qdd, held over the step"), P,
                      Arg("dt", kind="real", doc="step, s"), Arg("x_next", "nx", "out", "the state after the step")),
          "F(x, u, p, dt) -> x_next: one RK4 step of f for multiple shooting.", "integrator", batch=True),
    Entry("simulate", (Arg("method", kind="int", doc="0 taylor2, 1 rk4 (METHODS)"),
                       Arg("nsteps", kind="long", doc="number of steps"), Arg("dt", kind="real", doc="step, s"),
                       Arg("limb", "nsteps*9*nq", doc="per step (q, qd, qdd) at t, t + dt/2, t + dt"), P,
                       Arg("M01", "16", "inout", "trunk pose: the initial one in, the final one out", shape=("4", "4")),
                       Arg("W01", "6", "inout", "trunk twist: the initial one in, the final one out"),
                       Arg("out", "(nsteps+1)*24", "out", "one row of SIM_COLUMNS values per step")),
          "A whole flight over prescribed limb motion: 0, or -1 for a bad method or step.", "integrator",
          returns="int", casadi=False, batch=True),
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


def check_function(entry: Entry, inputs, outputs, model: Model) -> None:
    """Raise ValueError unless the expansion's arrays (``.name``, ``.size``) are the entry's."""
    want = [(a.name, a.length(model)) for a in entry.args if a.is_array]
    got = [(a.name, a.size) for a in (*inputs, *outputs)]
    if want != got:
        raise ValueError(f"the expansion of {entry.name} has arrays {got}, the registry {want}")
