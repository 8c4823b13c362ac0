"""Symbolic expansion of the chain in 4x4 form, node by node.

The recursion is docs/math.md's, carried out with :mod:`generator.algebra` on symengine
expressions.  Every node's matrices are bound to fresh symbols
(:meth:`Program.let`), so the program grows linearly with the number of
bodies.  The structure of the method is exploited while expanding:

* fixed bodies are merged into the body they are fixed to (their J is folded
  at generation time);
* each body is expanded in its own frame, where J_i and the joint screw L are
  constant and sparse; the velocity ``W_0i(i)`` and the acceleration with the
  unknown trunk term removed, ``H~_i(i) = D_i + W_0i(i)^2`` (``D_i`` is the
  twist rate with ``W01' = 0``), go forward through each joint;
* ``skew(H~_i J_i)``, ``skew(W_0i J_i)`` and ``J_i`` are folded backward
  through the joints (``X(r) = M_rs X(s) M_rs^T``), so the sums over the
  bodies reach the trunk frame as subtree composites;
* twists, actions and momenta are let through their 6 independent entries,
  J through its 10; ``W^2`` uses its block structure;
* the 6x6 trunk system is solved through the centre of mass.

Frames follow docs/math.md: 0 inertial, 1 trunk, the result ``dW01`` is in frame 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import symengine as se

from generator import algebra as A
from generator import registry
from generator.model import Model, chain
from generator.symbolic.program import Array, Function, Program, input_array, needed_many

TWIST_MASK = [(2, 1), (0, 2), (1, 0), (0, 3), (1, 3), (2, 3)]
SYM_MASK = [(0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3)]
POSE_MASK = [(r, c) for r in range(3) for c in range(4)]


@dataclass
class Expansion:
    """The typed result of expansion: one program and its functions."""

    model: Model
    program: Program
    inputs: dict[str, Array]
    functions: dict[str, Function] = field(default_factory=dict)


def let_twist(prog: Program, X: np.ndarray, hint: str) -> np.ndarray:
    """Bind the 6 entries of a velocity-like 4x4 and rebuild its skew structure."""
    v = [prog.let(e, hint) for e in A.twist_vector(X)]
    return A.twist_matrix(v)


def let_action(prog: Program, X: np.ndarray, hint: str) -> np.ndarray:
    """Bind the 6 entries of an action or momentum 4x4 (tau from X - X^T's entries only)."""
    v = [prog.let(e, hint) for e in (X[2, 1], X[0, 2], X[1, 0], X[0, 3], X[1, 3], X[2, 3])]
    return A.action_matrix(v)


def let_symmetric(prog: Program, X: np.ndarray, hint: str) -> np.ndarray:
    out = A.zeros((4, 4), symbolic=True)
    for r, c in SYM_MASK:
        out[r, c] = out[c, r] = prog.let(X[r, c], hint)
    return out


@dataclass
class _Node:
    """A frame of the expanded chain: a joint frame after its motion."""

    body: int
    parent: int  # node index, -1 for the trunk
    X: np.ndarray  # pose of this frame in the parent node's frame: P @ Xj
    joint: object | None  # the model Joint moving this frame, None for the trunk
    P: np.ndarray | None = None  # constant placement before the joint (identity for inner axes)
    Xj: np.ndarray | None = None  # joint position matrix
    W: np.ndarray | None = None
    D: np.ndarray | None = None
    J: np.ndarray | None = None  # constant pseudo-inertia of the bodies rigidly on this frame
    merged: list = field(default_factory=list)  # (body index, pose in this frame)
    qd: object = 0  # the joint rate of this frame (a sum for merged same-axis joints)
    qdd: object = 0


def _same_axis_groups(joints) -> list[list]:
    """Consecutive joints of one body about (or along) the same axis, grouped: at one
    origin, ``Rot(u, q1) Rot(u, q2) = Rot(u, q1 + q2)`` (and translations add), so each
    group is one frame moved by the sum of its coordinates."""
    groups: list[list] = []
    for j in joints:
        if groups and groups[-1][-1].type == j.type and tuple(groups[-1][-1].axis) == tuple(j.axis):
            groups[-1].append(j)
        else:
            groups.append([j])
    return groups


def _trig_let(prog: Program):
    """Replace sin(q_k), cos(q_k) by named symbols bound once."""
    cache: dict = {}

    def sub(e):
        if not isinstance(e, se.Basic) or e.is_Atom:
            return e
        reps = {}
        for f in e.atoms(se.sin, se.cos):
            if f not in cache:
                cache[f] = prog.let(f, "s" if isinstance(f, se.sin) else "c")
            reps[f] = cache[f]
        return e.xreplace(reps) if reps else e

    return sub


def expand(model: Model, *, fold_constants: bool = True, progress=None) -> Expansion:
    """Expand the chain of ``model`` into one program with all output functions.

    ``fold_constants=False`` turns every numeric field into a symbol bound to
    its value; it exists to measure what constant folding saves.  ``progress``
    is told the name of each step as it starts.
    """
    say = progress or (lambda step: None)
    ex = _Expander(model, fold_constants)
    for step, run in (("frames", ex.build_nodes), ("inertias", ex.attach_inertias),
                      ("velocities and accelerations", ex.forward_motion),
                      ("subtree composites", ex.fold_subtrees), ("trunk system", ex.solve_trunk),
                      ("momentum and centre of mass", ex.momentum_and_com), ("poses", ex.poses),
                      ("motion relative to the trunk", ex.relative_motion)):
        say(step)
        run()
    return ex.expansion()


class _Expander:
    """The steps of :func:`expand`, sharing one program and the node list."""

    def __init__(self, model: Model, fold_constants: bool):
        self.model = model
        self.prog = prog = Program()
        args = {a.name: a for e in registry.entries("expression") for a in e.inputs}
        self.ins = {name: input_array(name, a.length(model), a.doc) for name, a in args.items()}
        self.value = _value_resolver(model, prog, self.ins["p"].symbols, fold_constants)
        self.trig = _trig_let(prog)
        M01 = np.array(self.ins["M01"].symbols, dtype=object).reshape(4, 4)
        M01[3, :] = [0, 0, 0, 1]
        self.M01 = M01
        self.W01 = A.twist_matrix(list(self.ins["W01"].symbols))
        self.out: dict[str, list] = {}

    def entries(self, X: np.ndarray) -> np.ndarray:
        """Integral floats as integers, sin/cos of coordinates as bound symbols."""
        out = X.copy()
        for ix in np.ndindex(X.shape):
            out[ix] = self.trig(_num(X[ix]))
        return out

    def build_nodes(self) -> None:
        """One node per joint axis (same-axis runs merged), fixed bodies merged into theirs."""
        model, value = self.model, self.value
        q, qd, qdd = self.ins["q"].symbols, self.ins["qd"].symbols, self.ins["qdd"].symbols
        self.nodes = nodes = [_Node(0, -1, A.eye(4, True), None)]
        self.body_node = body_node = [0]  # node carrying each body
        self.body_pose = body_pose = [A.eye(4, True)]  # body frame in its node frame (constant)
        for i, body in enumerate(model.bodies[1:], start=1):
            k = model.parent_index[i]
            n_parent = body_node[k]
            P = self.entries(body_pose[k] @ sym(chain.placement(body, value)))
            if not body.joints:
                body_node.append(n_parent)
                body_pose.append(P)
                continue
            for jn, group in enumerate(_same_axis_groups(body.joints)):
                joint = group[0]
                qs = sum(q[g.index] for g in group)
                Xj = self.entries(sym(chain.joint_pose(joint, value, qs)))
                X = P @ Xj if jn == 0 else Xj
                Pn = P if jn == 0 else A.eye(4, True)
                node = _Node(i, n_parent, self.entries(X), joint, Pn, Xj)
                node.qd = sum(qd[g.index] for g in group)
                node.qdd = sum(qdd[g.index] for g in group)
                nodes.append(node)
                n_parent = len(nodes) - 1
            body_node.append(n_parent)
            body_pose.append(A.eye(4, True))

    def attach_inertias(self) -> None:
        """J of each node: the pseudo-inertias of the bodies rigidly on it, in its frame."""
        for i, body in enumerate(self.model.bodies):
            n = self.nodes[self.body_node[i]]
            Ji = self.entries(A.tensor_to_frame(self.body_pose[i], sym(chain.body_inertia(body, self.value))))
            n.J = Ji if n.J is None else n.J + Ji
            n.merged.append((i, self.body_pose[i]))

    def forward_motion(self) -> None:
        """W_0i(i) and D_i = W_0i' with W01' = 0, in each node's frame."""
        prog = self.prog
        self.nodes[0].W = self.W01
        self.nodes[0].D = A.zeros((4, 4), symbolic=True)
        for n in self.nodes[1:]:
            par = self.nodes[n.parent]
            L = sym(chain.joint_screw(n.joint, self.value))
            Wp = let_twist(prog, A.twist_matrix(A.twist_vector_from_frame(n.X, A.twist_vector(par.W))), "Wp")
            n.W = let_twist(prog, Wp + L * n.qd, "W")
            Dp = A.twist_matrix(A.twist_vector_from_frame(n.X, A.twist_vector(par.D)))
            n.D = let_twist(prog, Dp + L * n.qdd + A.lie_bracket(Wp, L) * n.qd, "D")

    def fold_subtrees(self) -> None:
        """J, Phi = skew(H~ J) and Gamma = skew(W J) of each node, folded backward into
        the trunk frame as subtree composites: J*, the bias action and the momentum."""
        prog, nodes = self.prog, self.nodes
        Jsub, Phisub, Gamsub = [], [], []
        for n in nodes:
            if n.J is None:
                Jsub.append(A.zeros((4, 4), symbolic=True))
                Phisub.append(A.zeros((4, 4), symbolic=True))
                Gamsub.append(A.zeros((4, 4), symbolic=True))
                continue
            H_tilde = prog.let_array(n.D + A.twist_square(n.W), "Ht", POSE_MASK)
            Jsub.append(n.J)
            Phisub.append(A.skew(H_tilde @ n.J))
            Gamsub.append(A.skew(n.W @ n.J))
        for idx in range(len(nodes) - 1, 0, -1):
            n = nodes[idx]
            Jc = let_symmetric(prog, Jsub[idx], "J")
            Phic = let_action(prog, Phisub[idx], "Phi")
            Gamc = let_action(prog, Gamsub[idx], "Gam")
            Jsub[n.parent] = Jsub[n.parent] + A.tensor_to_frame(n.P, _rotate_tensor(prog, n, Jc))
            Phisub[n.parent] = Phisub[n.parent] + A.action_matrix(A.action_vector_to_frame(n.X, A.action_vector(Phic)))
            Gamsub[n.parent] = Gamsub[n.parent] + A.action_matrix(A.action_vector_to_frame(n.X, A.action_vector(Gamc)))
        self.J_star = let_symmetric(prog, Jsub[0], "Js")
        self.Phi_bias = let_action(prog, Phisub[0], "Phib")
        self.Gamma1 = let_action(prog, Gamsub[0], "Gam1")

    def solve_trunk(self) -> None:
        """The 6x6 trunk system, and its solution through the centre of mass."""
        prog, J_star = self.prog, self.J_star
        g0 = sym(chain.gravity(self.model, self.value))
        g1 = list(self.M01[:3, :3].T @ g0)
        Hg = A.gravity_matrix(g1)
        Phi_star = let_action(prog, A.skew(Hg @ J_star) - self.Phi_bias, "rhs")
        self.out["b"] = list(A.action_vector(Phi_star))
        system = A.trunk_system_matrix(J_star)
        self.out["A"] = [system[r, c] for r in range(6) for c in range(r, 6)]
        self.out["dW01"] = _solve_through_com(prog, J_star, A.action_vector(self.Phi_bias), g1)

    def momentum_and_com(self) -> None:
        prog, J_star, M01 = self.prog, self.J_star, self.M01
        gamma0 = A.action_vector_to_frame(M01, A.action_vector(self.Gamma1))
        inv_m = prog.let(1 / J_star[3, 3], "invm")
        c1 = [prog.let(J_star[r, 3] * inv_m, "c") for r in range(3)]
        self.out["Gamma"] = list(gamma0)
        self.out["com"] = list(M01[:3, :3] @ A.array(c1) + M01[:3, 3])
        self.out["vcom"] = [prog.let(gamma0[3 + r], "pl") * inv_m for r in range(3)]

    def poses(self) -> None:
        """M_1 of every node, and M_0i of every body."""
        prog, nodes = self.prog, self.nodes
        self.M1 = M1 = [A.eye(4, True)] + [None] * (len(nodes) - 1)
        for idx, n in enumerate(nodes[1:], start=1):
            M1[idx] = prog.let_array(M1[n.parent] @ n.X, "M1", POSE_MASK)
        poses = []
        for i in range(len(self.model.bodies)):
            M1i = M1[self.body_node[i]] @ self.body_pose[i]
            poses.extend(prog.let_array(self.M01 @ M1i, "M0", POSE_MASK).reshape(-1))
        self.out["M0i"] = poses

    def relative_motion(self) -> None:
        """Motion relative to the trunk, in the trunk frame (for the ISA of body pairs)."""
        prog, nodes = self.prog, self.nodes
        zero6 = [0] * 6
        W1, D1 = [zero6], [zero6]
        for idx, n in enumerate(nodes[1:], start=1):
            L1 = A.twist_vector_to_frame(self.M1[idx], A.twist_vector(sym(chain.joint_screw(n.joint, self.value))))
            Wp, Dp = W1[n.parent], D1[n.parent]
            W1.append([prog.let(Wp[k] + L1[k] * n.qd, "W1") for k in range(6)])
            br = A.twist_bracket(Wp, L1)
            D1.append([prog.let(Dp[k] + L1[k] * n.qdd + br[k] * n.qd, "D1") for k in range(6)])
        rel_M, rel_W, rel_H = [], [], []
        for i in range(len(self.model.bodies)):
            nd = self.body_node[i]
            M1i = self.M1[nd] @ self.body_pose[i]
            H1i = A.twist_matrix(D1[nd]) + A.twist_square(A.twist_matrix(W1[nd]))
            rel_M.extend(M1i[:3, :].reshape(-1))
            rel_W.extend(W1[nd])
            rel_H.extend(prog.let(e, "H1") for e in H1i[:3, :].reshape(-1))
        self.out.update(M1i=rel_M, W1i=rel_W, H1i=rel_H)

    def expansion(self) -> Expansion:
        """The program with one function per expression entry of the registry: its inputs, its
        outputs (with their docs) and its doc are the entry's; each keeps what it needs."""
        exp = Expansion(self.model, self.prog, self.ins)
        self.out["Jstar"] = [self.J_star[r, c] for r, c in SYM_MASK]
        entries = registry.entries("expression")
        outs = [[Array(a.name, tuple(self.out[a.name]), a.doc) for a in e.outputs] for e in entries]
        for e, arrays, assigns in zip(entries, outs, needed_many(self.prog.assignments, outs)):
            inputs = tuple(self.ins[a.name] for a in e.inputs)
            exp.functions[e.name] = Function(e.name, inputs, tuple(arrays), assigns, e.doc)
        return exp


def _value_resolver(model: Model, prog: Program, p_syms, fold_constants: bool):
    """The model's values with parameters as symbols; unfolded, every other number
    is a symbol bound to its value too."""
    base = model.resolver(p_syms)
    if fold_constants:
        return base
    consts: dict[float, se.Symbol] = {}

    def value(v):
        v = base(v)
        if isinstance(v, float) and v not in (0.0, 1.0, -1.0):
            if v not in consts:
                consts[v] = se.Symbol(f"k_{len(consts)}")
                prog.assignments.append((consts[v], se.RealDouble(v)))
            return consts[v]
        return v

    return value


_PLANES = {(1, 0, 0): (1, 2), (0, 1, 0): (2, 0), (0, 0, 1): (0, 1)}


def _rotate_tensor(prog: Program, n: _Node, J: np.ndarray) -> np.ndarray:
    """``Xj J Xj^T`` for the node's joint.  About a principal axis, only the plane
    (i, j) of the rotation changes; with ``D = E_ii - E_jj``,
    ``d = s^2 D + 2 s c E_ij``: ``E_ii' = E_ii - d``, ``E_jj' = E_jj + d`` (the trace
    is kept) and ``E_ij' = s c D + (1 - 2 s^2) E_ij``."""
    joint = n.joint
    axis = tuple(float(v) if not isinstance(v, str) else v for v in joint.axis)
    if joint.type != "revolute" or axis not in _PLANES:
        return A.tensor_to_frame(n.Xj, J)
    i, j = _PLANES[axis]
    c, s = n.Xj[i, i], n.Xj[j, i]
    ss = prog.let(s * s, "ss")
    sc = prog.let(s * c, "sc")
    out = J.copy()
    delta = prog.let(J[i, i] - J[j, j], "Jd")
    d = prog.let(ss * delta + prog.let(2 * sc, "s2") * J[i, j], "Jdd")
    out[i, i] = J[i, i] - d
    out[j, j] = J[j, j] + d
    out[i, j] = out[j, i] = sc * delta + prog.let(1 - 2 * ss, "c2") * J[i, j]
    for k in range(4):
        if k in (i, j):
            continue
        out[i, k] = out[k, i] = c * J[i, k] - s * J[j, k]
        out[j, k] = out[k, j] = s * J[i, k] + c * J[j, k]
    return out


def sym(X: np.ndarray) -> np.ndarray:
    """An object array with integral floats as Integers (no ``1.0*x`` products)."""
    out = np.empty(X.shape, dtype=object)
    for ix in np.ndindex(X.shape):
        out[ix] = _num(X[ix])
    return out


def _num(e):
    if isinstance(e, (float, np.floating)):
        f = float(e)
        if f.is_integer():
            return se.Integer(int(f))
        return se.RealDouble(f)
    return e


def _solve_through_com(prog: Program, J_star: np.ndarray, bias, g1) -> list:
    """(w', a) from ``skew(W' J*) = skew(H_g J*) - Phi_bias`` through the centre of mass c.

    With the bias action (tau_b, f_b) the right-hand side is (m c x g - tau_b,
    m g - f_b); gravity has no moment about c, so ``I_G w' = c x f_b - tau_b``,
    then ``a = g - f_b/m - w' x c``.
    """
    m = J_star[3, 3]
    inv_m = prog.let(1 / m, "invm")
    mc = J_star[:3, 3]
    c = [prog.let(mc[r] * inv_m, "c") for r in range(3)]
    E = J_star[:3, :3]
    EG = [[prog.let(E[r, s] - mc[r] * c[s], "EG") if r <= s else None for s in range(3)] for r in range(3)]
    for r in range(3):
        for s in range(r):
            EG[r][s] = EG[s][r]
    IG = [[EG[(r + 1) % 3][(r + 1) % 3] + EG[(r + 2) % 3][(r + 2) % 3] if r == s else -EG[r][s]
           for s in range(3)] for r in range(3)]
    tau_b, f_b = list(bias[:3]), list(bias[3:])
    cxf = np.cross(np.array(c, dtype=object), np.array(f_b, dtype=object))
    t = [prog.let(cxf[r] - tau_b[r], "tG") for r in range(3)]
    w = _ldlt_solve3(prog, IG, t)
    wxc = np.cross(np.array(w, dtype=object), np.array(c, dtype=object))
    a = [prog.let(g1[r] - f_b[r] * inv_m - wxc[r], "a") for r in range(3)]
    return list(w) + a


def _ldlt_solve3(prog: Program, S, b) -> list:
    """Solve the symmetric positive definite 3x3 system S x = b by LDL^T, no pivoting."""
    d1 = prog.let(S[0][0], "d")
    r1 = prog.let(1 / d1, "rd")
    l21 = prog.let(S[1][0] * r1, "l")
    l31 = prog.let(S[2][0] * r1, "l")
    d2 = prog.let(S[1][1] - l21 * S[1][0], "d")
    r2 = prog.let(1 / d2, "rd")
    l32 = prog.let((S[2][1] - l31 * S[1][0]) * r2, "l")
    d3 = prog.let(S[2][2] - l31 * S[2][0] - l32 * l32 * d2, "d")
    r3 = prog.let(1 / d3, "rd")
    y1 = b[0]
    y2 = prog.let(b[1] - l21 * y1, "y")
    y3 = prog.let(b[2] - l31 * y1 - l32 * y2, "y")
    x3 = prog.let(y3 * r3, "x")
    x2 = prog.let(y2 * r2 - l32 * x3, "x")
    x1 = prog.let(y1 * r1 - l21 * x2 - l31 * x3, "x")
    return [x1, x2, x3]
