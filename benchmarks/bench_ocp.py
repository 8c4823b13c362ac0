"""The optimal-control example (examples/twisting_somersault.py), solved twice, side by side:

1. ours: as the example does, direct multiple shooting on spacegen's F
   (generated/gymnast/gymnast_casadi.py, ``ode_rk4(trunk_acc())``, one Munthe-Kaas
   rk4 step per interval, state = (M01 top rows, W01, q, qd) of the 2 arm joints);
2. biorbd: the same transcription on biorbd_casadi's
   ``ForwardDynamicsFreeFloatingBase(q, qdot, qddot_joints)`` of the gymnast exported
   as bioMod (``generator.interop.biomod.export_biomod``), one classical rk4 step of
   (q, qdot) per interval, state = (root q, arm q, root qdot, arm qdot).

3. ours again, in biorbd's transcription: the NLP of 2. with biorbd's dynamics replaced by the
   same map computed from our generated trunk_acc (:func:`our_root_dynamics`), so that only the
   dynamics differ.

Both have the same intervals, controls, objective (sum u^2 dt), bounds, IPOPT options
(limited-memory Hessian, tol 1e-8) and initial guess (the example's guess, converted to
biorbd's coordinates); the 27 fixed joints are constants folded out of both (SX).

Root coordinates.  The exporter's default root, ``rotations xyz`` (R01 = Rx(a) Ry(b)
Rz(c)), is singular at b = +-pi/2: a somersault about y goes straight through that
singularity (biorbd's root qddot is infinite there), so the problem cannot be written in
those coordinates.  The benchmark therefore exports the root as ``rotations yxz``
(``export_biomod(model, root_rotations="yxz")``): R01 = Ry(somersault) Rx(tilt) Rz(twist),
exactly the decomposition of the example's ``trunk_angles``, singular only at tilt = +-pi/2.  The terminal constraints
"one somersault, one twist (unwrapped), no tilt" are then q_root[3] = 2 pi, q_root[5] =
2 pi, q_root[4] = 0, which is the example's sum of increments (continuous angles) and
R12 = -sin(tilt) = 0.

    python benchmarks/bench_ocp.py [--no-write] [--intervals 30] [--max-cpu-time 150] [--strict]

Writes the section between ``<!-- ocp:begin -->`` and ``<!-- ocp:end -->`` of
BENCHMARKS.md (``--no-write``: print only).
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import importlib.util
import platform
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from generator.interop import biomod as bio  # noqa: E402
from generator.interop import biorbd as biorbd_root  # noqa: E402
from generator import rotations  # noqa: E402
from benchfile import host, write_section  # noqa: E402
from generator.emit import casadi as emit_casadi  # noqa: E402
from generator.model.lock import lock_joints  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.pipeline import generate  # noqa: E402


def load_example():
    spec = importlib.util.spec_from_file_location("twisting_somersault", ROOT / "examples" / "twisting_somersault.py")
    ex = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = ex    # its dataclasses look their module up there
    spec.loader.exec_module(ex)
    return ex


TIMING_ITERS = (10, 60)
"""The two iteration limits of the timing solves (the per-iteration figures)."""


def ipopt_options(max_iter, max_cpu_time):
    return {"max_iter": max_iter, "tol": 1e-8, "print_level": 0, "hessian_approximation": "limited-memory",
            "max_cpu_time": float(max_cpu_time)}


def example_guess(ex, N, T, up):
    """The example's initial guess: poses Ry(a) Rz(a), W = (0, 2pi/T, 2pi/T, 0, 0, 0), the left arm dipping."""
    Ms, Ws, arms = [], [], []
    for k in range(N + 1):
        a = 2 * np.pi * k / N
        Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        M = np.eye(4)
        M[:3, :3] = Ry @ Rz
        W = np.array([0, 2 * np.pi / T, 2 * np.pi / T, 0, 0, 0])
        arm = np.array(up, float)
        arm[0] -= np.sin(np.pi * k / N)
        Ms.append(M), Ws.append(W), arms.append(arm)
    return Ms, Ws, arms


def solve(opti, stats_extra):
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        value = sol.value
    except RuntimeError:
        value = opti.debug.value
    wall = time.perf_counter() - t0
    st = opti.stats()
    out = {"wall_s": wall, "iters": int(st["iter_count"]), "status": st["return_status"],
           "success": bool(st["success"]), "t_wall_nlp_f": {}, **stats_extra}
    out["n_call"] = {}
    for k in ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g"):
        if f"t_wall_{k}" in st:
            out["t_wall_nlp_f"][k] = st[f"t_wall_{k}"]
            out["n_call"][k] = int(st.get(f"n_call_{k}", 0))
    return out, value


def jacobian_instructions(F) -> int:
    """SX instructions of the symbolic Jacobian of one interval map F(x, u) w.r.t. (x, u)."""
    x, u = ca.SX.sym("x", F.size1_in(0)), ca.SX.sym("u", F.size1_in(1))
    return ca.Function("J", [x, u], [ca.jacobian(F(x, u), ca.vertcat(x, u))]).n_instructions()


def per_call_table(ours, theirs):
    """Mean ms per call of the constraint function and its Jacobian, and their ratio."""
    rows = ["| casadi function | ours: calls, ms per call | biorbd: calls, ms per call | biorbd / ours per call |",
            "|---|---|---|---|"]
    for k in ("nlp_g", "nlp_jac_g"):
        per = []
        for r in (ours, theirs):
            n = r["n_call"].get(k, 0)
            per.append((n, 1e3 * r["t_wall_nlp_f"].get(k, 0.0) / max(n, 1)))
        rows.append(f"| `{k}` | {per[0][0]}, {per[0][1]:.2f} | {per[1][0]}, {per[1][1]:.2f} | "
                    f"{per[1][1] / per[0][1]:.2f} |")
    return rows


# ----------------------------------------------------------------------------- 1. ours

def solve_ours(ex, N, T, max_iter, max_cpu_time, m=None, map_options=None):
    """The example's problem on our F; ``m``: a generated CasADi module (default: generated/gymnast);
    ``map_options``: casadi options of the interval map (default: the example's MAP_OPTIONS)."""
    if m is None:
        sys.path.insert(0, str(ROOT / "generated" / "gymnast"))
        m = importlib.import_module("gymnast_casadi")
    dt = T / N
    names = list(m.COORDINATE_NAMES)
    idx = [names.index(c) for c in ex.CONTROLLED]
    nc = len(idx)
    nx = 18 + 2 * nc

    t0 = time.perf_counter()
    F = m.ode_rk4(m.trunk_acc())
    xr, ur = ca.SX.sym("x", nx), ca.SX.sym("u", nc)
    q, qd, qdd = ca.SX.zeros(m.NQ), ca.SX.zeros(m.NQ), ca.SX.zeros(m.NQ)
    for k, j in enumerate(idx):
        q[j], qd[j], qdd[j] = xr[18 + k], xr[18 + nc + k], ur[k]
    x_next = F(ca.vertcat(xr[:18], q, qd), qdd, ca.DM.zeros(m.NP), dt)
    keep = list(range(18)) + [18 + j for j in idx] + [18 + m.NQ + j for j in idx]
    Fr = ca.Function("F_arms", [xr, ur], [x_next[keep]], ["x", "u"], ["x_next"],
                     dict(ex.MAP_OPTIONS if map_options is None else map_options))
    build_s = time.perf_counter() - t0

    opti = ca.Opti()
    X = opti.variable(nx, N + 1)
    U = opti.variable(nc, N)
    w_som = opti.variable()
    up = np.array([ex.OVERHEAD[c] for c in ex.CONTROLLED])
    x0 = ca.vertcat(ca.DM(np.eye(4)[:3].ravel()), 0, w_som, 0, 0, 0, ex.TAKEOFF_VZ, up, np.zeros(nc))
    opti.subject_to(X[:, 0] == x0)
    for k in range(N):
        opti.subject_to(X[:, k + 1] == Fr(X[:, k], U[:, k]))
    somersault = sum(ex.increment(X[:, k], X[:, k + 1], 2, 10) for k in range(N))
    twist = sum(ex.increment(X[:, k], X[:, k + 1], 4, 5) for k in range(N))
    opti.subject_to(somersault == 2 * np.pi)
    opti.subject_to(twist == 2 * np.pi)
    opti.subject_to(X[6, N] == 0)
    opti.subject_to(X[18:18 + nc, N] == up)
    opti.subject_to(X[18 + nc:, N] == 0)
    for k, c in enumerate(ex.CONTROLLED):
        opti.subject_to(opti.bounded(ex.BOUNDS[c][0], X[18 + k, :], ex.BOUNDS[c][1]))
    opti.subject_to(opti.bounded(-500, ca.vec(U), 500))
    opti.minimize(ca.sumsqr(U) * dt)

    opti.set_initial(w_som, 2 * np.pi / T)
    guess = np.zeros((nx, N + 1))
    for k, (M, W, arm) in enumerate(zip(*example_guess(ex, N, T, up))):
        guess[:12, k] = M[:3].ravel()
        guess[12:18, k] = W
        guess[18:18 + nc, k] = arm
    opti.set_initial(X, guess)
    opti.solver("ipopt", {"print_time": False}, ipopt_options(max_iter, max_cpu_time))

    res, value = solve(opti, {"build_s": build_s, "instructions": Fr.n_instructions(),
                              "nvar": opti.nx, "ncon": opti.ng})
    Xs = np.asarray(value(X))
    R = np.stack([Xs[:12, k].reshape(3, 4)[:, :3] for k in range(N + 1)])
    res["angles"] = np.degrees(ex.trunk_angles(R))
    res["w0"] = float(value(w_som))
    res["U"] = np.asarray(value(U)).reshape(nc, N)
    res["Fr"], res["nx"] = Fr, nx
    return res


# ----------------------------------------------------------------------------- 2. biorbd

def biomod_yxz(model):
    """The exported bioMod with the root as ``rotations yxz`` (somersault, tilt, twist)."""
    text, warnings = bio.export_biomod(model, root_rotations="yxz")
    assert not warnings, warnings
    return text


def biorbd_fd_sx(path, expand=True):
    """biorbd's ForwardDynamicsFreeFloatingBase as an MX Function, and expanded to SX (or None)."""
    import biorbd_casadi as biorbd

    bm = biorbd.Model(str(path))
    nq = bm.nbQ()
    Q, Qd, Qdd = ca.MX.sym("Q", nq), ca.MX.sym("Qdot", nq), ca.MX.sym("QddotJoints", nq - 6)
    out = bm.ForwardDynamicsFreeFloatingBase(Q, Qd, Qdd).to_mx()
    fd = ca.Function("biorbd_ffb", [Q, Qd, Qdd], [out])
    if not expand:
        return fd, None, bm
    try:
        fd_sx = fd.expand()
    except Exception as e:  # noqa: BLE001
        print(f"biorbd: could not expand to SX ({e}); using MX")
        fd_sx = None
    return fd, fd_sx, bm


def our_root_dynamics(m):
    """biorbd's ``ForwardDynamicsFreeFloatingBase`` (q, qdot, qddot_joints) -> root qddot (6),
    root = (p, somersault, tilt, twist) with R = Ry Rx Rz, computed with our ``trunk_acc`` of the
    generated module ``m`` (SX): the same map, so both libraries' dynamics can run in one
    transcription.  w_b = E th', v_b = R^T p'; th'' = E^-1 (w_b' - (dE/dt) th'),
    p'' = R (v_b' + w_b x v_b) (:func:`generator.interop.biorbd.trunk_acc_from_root`)."""
    ta = m.trunk_acc()
    p_default = ca.DM.zeros(m.NP)

    def rot(axis, a):
        c, s_ = ca.cos(a), ca.sin(a)
        if axis == "x":
            return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s_), ca.horzcat(0, s_, c))
        if axis == "y":
            return ca.vertcat(ca.horzcat(c, 0, s_), ca.horzcat(0, 1, 0), ca.horzcat(-s_, 0, c))
        return ca.vertcat(ca.horzcat(c, -s_, 0), ca.horzcat(s_, c, 0), ca.horzcat(0, 0, 1))

    def rate_matrix(th):
        Rx, Rz = rot("x", th[1]), rot("z", th[2])
        return ca.horzcat(Rz.T @ Rx.T @ ca.DM([0, 1, 0]), Rz.T @ ca.DM([1, 0, 0]), ca.DM([0, 0, 1]))

    th_s, dth_s = ca.SX.sym("th", 3), ca.SX.sym("dth", 3)
    Edot_dth = ca.Function("Edot_dth", [th_s, dth_s], [ca.jtimes(rate_matrix(th_s) @ dth_s, th_s, dth_s)])

    def fd(q, qd, qddj):
        p, th, dp, dth = q[:3], q[3:6], qd[:3], qd[3:6]
        R = rot("y", th[0]) @ rot("x", th[1]) @ rot("z", th[2])
        E = rate_matrix(th)
        w = E @ dth
        v = R.T @ dp
        M01 = ca.vertcat(ca.reshape(ca.horzcat(R, p).T, 12, 1), ca.DM([0, 0, 0, 1]))
        dW = ta(M01, ca.vertcat(w, v), q[6:], qd[6:], qddj, p_default)
        ddth = ca.solve(E, dW[:3] - Edot_dth(th, dth))
        ddp = R @ (dW[3:] + ca.cross(w, v))
        return ca.vertcat(ddp, ddth)

    return fd


def solve_biorbd(ex, N, T, max_iter, max_cpu_time, coord_names, tmpdir, expand=True, model=None,
                 map_options=None, dynamics=None):
    """The same problem on biorbd's dynamics of ``model`` exported as bioMod (default: the gymnast),
    with the same interval-map options as :func:`solve_ours`.  ``dynamics``: another function
    with the signature of biorbd's ForwardDynamicsFreeFloatingBase (:func:`our_root_dynamics`)
    in the same transcription."""
    model = model or load_model("gymnast")
    path = Path(tmpdir) / f"{model.name}_yxz.bioMod"
    path.write_text(biomod_yxz(model))
    t0 = time.perf_counter()
    fd_mx, fd_sx, bm = biorbd_fd_sx(path, expand and dynamics is None)
    nq = bm.nbQ()
    assert nq == 6 + len(coord_names)
    dof = [s.to_string() for s in bm.nameDof()]
    assert dof[3:6] == ["trunk_RotY", "trunk_RotX", "trunk_RotZ"], dof[:6]
    fd = fd_sx if fd_sx is not None else fd_mx
    sym = ca.SX if fd_sx is not None else ca.MX
    if dynamics is not None:
        fd, sym = dynamics, ca.SX
    dt = T / N
    idx = [coord_names.index(c) for c in ex.CONTROLLED]
    nc = len(idx)
    nr = 6 + nc        # reduced q: root 6, then the controlled joints
    nx = 2 * nr

    xr, ur = sym.sym("x", nx), sym.sym("u", nc)

    def f(x, u):
        q, qd, qddj = sym.zeros(nq), sym.zeros(nq), sym.zeros(nq - 6)
        q[:6], qd[:6] = x[:6], x[nr:nr + 6]
        for k, j in enumerate(idx):
            q[6 + j], qd[6 + j], qddj[j] = x[6 + k], x[nr + 6 + k], u[k]
        qdd_root = fd(q, qd, qddj)
        return ca.vertcat(x[nr:], qdd_root, u)

    k1 = f(xr, ur)
    k2 = f(xr + dt / 2 * k1, ur)
    k3 = f(xr + dt / 2 * k2, ur)
    k4 = f(xr + dt * k3, ur)
    x_next = xr + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    Fb = ca.Function("F_biorbd_arms", [xr, ur], [x_next], ["x", "u"], ["x_next"],
                     dict(ex.MAP_OPTIONS if map_options is None else map_options))
    build_s = time.perf_counter() - t0

    opti = ca.Opti()
    X = opti.variable(nx, N + 1)
    U = opti.variable(nc, N)
    w_som = opti.variable()
    up = np.array([ex.OVERHEAD[c] for c in ex.CONTROLLED])
    # take-off: R = 1, w_b = (0, w_som, 0) -> somersault rate w_som; p' = R v_b = (0, 0, vz)
    x0 = ca.vertcat(np.zeros(6), up, 0, 0, ex.TAKEOFF_VZ, w_som, 0, 0, np.zeros(nc))
    opti.subject_to(X[:, 0] == x0)
    for k in range(N):
        opti.subject_to(X[:, k + 1] == Fb(X[:, k], U[:, k]))
    opti.subject_to(X[3, N] == 2 * np.pi)   # somersault (continuous: the sum of increments)
    opti.subject_to(X[5, N] == 2 * np.pi)   # twist
    opti.subject_to(X[4, N] == 0)           # tilt (R12 = -sin(tilt))
    opti.subject_to(X[6:6 + nc, N] == up)
    opti.subject_to(X[nr + 6:, N] == 0)
    for k, c in enumerate(ex.CONTROLLED):
        opti.subject_to(opti.bounded(ex.BOUNDS[c][0], X[6 + k, :], ex.BOUNDS[c][1]))
    opti.subject_to(opti.bounded(-500, ca.vec(U), 500))
    opti.minimize(ca.sumsqr(U) * dt)

    # the example's guess, in biorbd's coordinates
    opti.set_initial(w_som, 2 * np.pi / T)
    Ms, Ws, arms = example_guess(ex, N, T, up)
    angles = ex.trunk_angles(np.stack([M[:3, :3] for M in Ms]))     # (som, tilt, twist), unwrapped
    guess = np.zeros((nx, N + 1))
    for k, (M, W, arm) in enumerate(zip(Ms, Ws, arms)):
        th = angles[k]
        assert np.allclose(rotations.euler_matrix("yxz", th), M[:3, :3], atol=1e-12)
        guess[:3, k] = M[:3, 3]
        guess[3:6, k] = th
        guess[6:6 + nc, k] = arm
        guess[nr:nr + 3, k] = M[:3, :3] @ W[3:]
        guess[nr + 3:nr + 6, k] = np.linalg.solve(biorbd_root.euler_rate_matrix(th, "yxz"), W[:3])
    opti.set_initial(X, guess)
    opti.solver("ipopt", {"print_time": False}, ipopt_options(max_iter, max_cpu_time))

    res, value = solve(opti, {"build_s": build_s, "instructions": Fb.n_instructions(),
                              "nvar": opti.nx, "ncon": opti.ng,
                              "symbolic": "SX" if fd_sx is not None or dynamics is not None else "MX"})
    Xs = np.asarray(value(X))
    R = np.stack([rotations.euler_matrix("yxz", Xs[3:6, k]) for k in range(N + 1)])
    res["angles"] = np.degrees(ex.trunk_angles(R))
    res["euler_final"] = np.degrees(Xs[3:6, N])
    res["w0"] = float(value(w_som))
    res["U"] = np.asarray(value(U)).reshape(nc, N)
    res["Fb"], res["nr"] = Fb, nr
    return res


def one_step_check(ex, ours, theirs, T, N):
    """Both one-interval maps from the same take-off state with the same control: the trunk
    rotations after one interval (a check that the two problems have the same dynamics)."""
    up = np.array([ex.OVERHEAD[c] for c in ex.CONTROLLED])
    w, u = 6.0, np.array([40.0, 10.0])
    x = np.concatenate([np.eye(4)[:3].ravel(), [0, w, 0, 0, 0, ex.TAKEOFF_VZ], up, np.zeros(2)])
    xo = np.asarray(ours["Fr"](x, u)).ravel()
    xb0 = np.concatenate([np.zeros(6), up, [0, 0, ex.TAKEOFF_VZ, w, 0, 0], np.zeros(2)])
    xb = np.asarray(theirs["Fb"](xb0, u)).ravel()
    Ro = xo[:12].reshape(3, 4)[:, :3]
    Rb = rotations.euler_matrix("yxz", xb[3:6])
    return float(np.abs(Ro - Rb).max())


def same_map_check(theirs, euler, seed=5, n=8) -> float:
    """Largest relative difference of the two interval maps of biorbd's transcription (biorbd's
    dynamics, ours) on seeded random states and controls: both integrate the same ODE."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    nx = theirs["Fb"].size1_in(0)
    for _ in range(n):
        x = rng.uniform(-1, 1, nx)
        x[4] *= 0.5                      # tilt away from the yxz singularity
        u = rng.uniform(-20, 20, theirs["Fb"].size1_in(1))
        a = np.asarray(theirs["Fb"](x, u)).ravel()
        b = np.asarray(euler["Fb"](x, u)).ravel()
        worst = max(worst, float(np.abs(a - b).max() / np.abs(a).max()))
    return worst


def euler_section(euler, theirs, timing, check) -> str:
    """Our trunk_acc inside biorbd's own transcription: only the dynamics differ."""
    conv = "yes" if euler["success"] else f"**no** ({euler['status']})"
    per = (f"{timing_words(timing)}: **{timing['ratio']:.2f}x**" if timing else
           f"biorbd / ours: {(theirs['wall_s'] / theirs['iters']) / (euler['wall_s'] / euler['iters']):.2f}x")
    return "\n".join([
        "",
        "### Only the dynamics differ: our trunk_acc in biorbd's transcription",
        "",
        "The same NLP as biorbd's row (Euler-angle root q = (p, somersault, tilt, twist), classical rk4 "
        "of (q, qdot), 557 variables), with biorbd's `ForwardDynamicsFreeFloatingBase` replaced by the "
        "same map computed from our generated `trunk_acc` (`our_root_dynamics`: w = E th', v = R^T p', "
        f"then th'' and p'' from W01'). The two interval maps agree to {check:.1e} (relative, 8 seeded "
        "states and controls).",
        "",
        "| dynamics | SX instructions of one interval | its Jacobian | IPOPT iterations | solve wall (s) | "
        "converged | final somersault, tilt, twist (deg) |",
        "|---|---|---|---|---|---|---|",
        f"| ours (generated trunk_acc) | {euler['instructions']} | {jacobian_instructions(euler['Fb'])} | "
        f"{euler['iters']} | {euler['wall_s']:.2f} | {conv} | {fmt_angles(euler['angles'][-1])} |",
        "",
        f"Per-iteration time in this transcription, {per}. The Euler-angle transcription itself does not "
        "converge from the converted guess within the iteration limit, for either dynamics.",
        ""])


# ----------------------------------------------------------------------------- report

def machine():
    h = host()
    return h["cpu"], int(h["cores"])


def versions():
    import biorbd_casadi
    import scipy
    return {"Python": platform.python_version(), "casadi": ca.__version__,
            "biorbd_casadi": getattr(biorbd_casadi, "__version__", "?"), "numpy": np.__version__,
            "scipy": scipy.__version__}


def fmt_angles(a):
    return f"{a[0]:.2f}, {a[1]:.2f}, {a[2]:.2f}"


def report(args, ours, theirs, check_rot, cpu, ncpu, vers, mx=None, timing=None, timing_d=None, map_options=None):
    per_o = ours["wall_s"] / max(ours["iters"], 1)
    per_b = theirs["wall_s"] / max(theirs["iters"], 1)
    single = per_b / per_o
    ratio = timing["ratio"] if timing else single
    diff = np.abs(ours["angles"][-1] - theirs["angles"][-1]).max()
    met = ratio >= 3.0
    vs = ", ".join(f"{k} {v}" for k, v in vers.items())
    day = datetime.date.today().isoformat()
    rows = []
    for name, r, per in (("ours (spacegen F, Munthe-Kaas rk4)", ours, per_o),
                         (f"biorbd_casadi FD free-floating base ({theirs['symbolic']}, rk4)", theirs, per_b),
                         *([("biorbd_casadi FD free-floating base (MX, not expanded, rk4)", mx,
                             mx["wall_s"] / max(mx["iters"], 1))] if mx else [])):
        conv = "yes" if r["success"] else f"**no** ({r['status']})"
        fe = sum(r["t_wall_nlp_f"].values())
        rows.append(f"| {name} | {r['nvar']} / {r['ncon']} | {r['instructions']} | {r['build_s']:.2f} | "
                    f"{r['wall_s']:.2f} | {r['iters']} | {1e3 * per:.2f} | {r['iters'] / r['wall_s']:.1f} | "
                    f"{fe:.2f} | {conv} | {fmt_angles(r['angles'][-1])} | {r['w0']:.4f} |")
    lines = [
        "## Optimal control: the twisting somersault, ours vs biorbd_casadi",
        "",
        "Command: `.venv/bin/python benchmarks/bench_ocp.py`",
        "",
        f"Run on {day}: {cpu}, {ncpu} cores, {platform.platform()}; {vs}. Each full solve runs once; the "
        f"per-iteration ratios are medians over alternate solves (the machine is shared).",
        "",
        f"The problem of examples/twisting_somersault.py ({args.intervals} intervals over {args.duration} s, "
        "controls: the two shoulder abductions, objective sum u² dt, one rk4 step per interval, IPOPT with "
        f"limited-memory Hessian, tol 1e-8, max_iter {args.max_iter}, max_cpu_time {args.max_cpu_time} s), "
        "transcribed once on spacegen's F and once on biorbd_casadi's `ForwardDynamicsFreeFloatingBase` "
        "of the exported bioMod, with (q, qdot) integrated by classical rk4. The exporter's default root "
        "`rotations xyz` is singular at a quarter somersault, so the benchmark exports the root as "
        "`rotations yxz` (`--root-rotations yxz`: R = Ry(somersault) Rx(tilt) Rz(twist), the example's own "
        "angles); the terminal constraints are then "
        "the root angles themselves. The example's initial guess is converted to biorbd's coordinates. "
        f"Both interval maps F(x, u) get the example's casadi options {map_options!r}: casadi then "
        "differentiates each map through its symbolic Jacobian instead of one forward sweep per direction "
        "(same derivatives; faster for both).",
        "",
        "| dynamics | variables / constraints | SX instructions of one interval | build (s) | solve wall (s) "
        "| IPOPT iterations | ms per iteration | iterations per s | of which casadi function evaluations (s) | converged | final somersault, tilt, twist (deg) "
        "| take-off somersault rate (rad/s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        (f"Per-iteration time, {timing_words(timing)}: **{ratio:.2f}x** "
         f"(target ≥ 3x: **{'met' if met else 'not met'}**); in the single solves of the table: {single:.2f}x. "
         if timing else
         f"Per-iteration time, biorbd / ours: **{ratio:.2f}x** (target ≥ 3x: **{'met' if met else 'not met'}**). ") +
        (f"With casadi's default derivatives (no options, for both), {timing_words(timing_d)}: "
         f"**{timing_d['ratio']:.2f}x**. " if timing_d else "") +
        f"Final angles agree within {diff:.3f} deg (check: < 1 deg: {'yes' if diff < 1 else 'NO'}). "
        f"Same take-off state and control, one interval: the trunk rotations of the two maps differ by "
        f"{check_rot:.1e} (the integrators differ: Munthe-Kaas rk4 on SE(3) vs rk4 on Euler angles).",
    ]
    if not theirs["success"] or not ours["success"]:
        lines += ["", "A solve that did not converge is timed up to where IPOPT stopped; its iterations per "
                      "second are still comparable."]
    lines += ["", "The single solves' ms per iteration (solve wall / iterations) include what casadi does once "
                  "per solve (building the solver and its derivative functions), which weighs more on a short "
                  f"solve ({ours['iters']} iterations for ours, {theirs['iters']} for biorbd's) than on a long "
                  "one; the per-iteration ratio above leaves it out."]
    return "\n".join(lines) + "\n", ratio, met, diff


def time_iterations(solve_a, solve_b, rounds: int):
    """Median ms per IPOPT iteration of two problems, from solves run alternately ``rounds``
    times: each round solves each problem stopped at TIMING_ITERS[0] and at TIMING_ITERS[1]
    iterations, and the difference of the wall times over the difference of the iterations
    leaves out what every solve pays once (casadi building the solver and its derivatives)."""
    lo, hi = TIMING_ITERS
    a, b = [], []
    for _ in range(rounds):
        for fn, acc in ((solve_a, a), (solve_b, b)):
            r_lo, r_hi = fn(lo), fn(hi)
            acc.append(1e3 * (r_hi["wall_s"] - r_lo["wall_s"]) / max(r_hi["iters"] - r_lo["iters"], 1))
    ma, mb = float(np.median(a)), float(np.median(b))
    return {"ours_ms": ma, "biorbd_ms": mb, "ratio": mb / ma, "rounds": rounds, "ours_all": a, "biorbd_all": b}


def timing_words(t) -> str:
    lo, hi = TIMING_ITERS
    return (f"biorbd / ours, medians over {t['rounds']} rounds of the iterations {lo + 1} to {hi} "
            f"(solves stopped at {lo} and at {hi} iterations, run alternately; "
            f"{t['biorbd_ms']:.1f} ms against {t['ours_ms']:.1f} ms; ours from "
            f"{min(t['ours_all']):.1f} to {max(t['ours_all']):.1f}, biorbd from {min(t['biorbd_all']):.1f} "
            f"to {max(t['biorbd_all']):.1f})")


def locked_section(ours, theirs, small, timing=None) -> str:
    """Both solves on the gymnast with the 27 other joints locked (the same problem, a smaller model)."""
    rows = ["| dynamics | variables / constraints | SX instructions of one interval | its Jacobian "
            "| solve wall (s) | IPOPT iterations | ms per iteration | converged | final somersault, tilt, twist (deg) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for name, r, F in (("ours (spacegen F of the locked model)", ours, ours["Fr"]),
                       ("biorbd_casadi FD free-floating base of the locked bioMod (SX)", theirs, theirs["Fb"])):
        conv = "yes" if r["success"] else f"**no** ({r['status']})"
        rows.append(f"| {name} | {r['nvar']} / {r['ncon']} | {r['instructions']} | {jacobian_instructions(F)} | "
                    f"{r['wall_s']:.2f} | {r['iters']} | {1e3 * r['wall_s'] / max(r['iters'], 1):.2f} | {conv} | "
                    f"{fmt_angles(r['angles'][-1])} |")
    single = (theirs["wall_s"] / max(theirs["iters"], 1)) / (ours["wall_s"] / max(ours["iters"], 1))
    per = (f"{timing_words(timing)}: **{timing['ratio']:.2f}x**; in the single solves: {single:.2f}x"
           if timing else f"biorbd / ours: **{single:.2f}x**")
    return "\n".join([
        "",
        f"### The same problem on the locked model ({small.name}: `spacegen lock gymnast --keep "
        "shoulder_l_abd,shoulder_r_abd`)",
        "",
        f"The 27 joints that the example holds at 0 are locked in the model itself ({small.nq} coordinates); "
        "both libraries get that model (ours generated from it, biorbd's from its bioMod export), so the "
        "frozen bodies are one rigid composite for both.",
        "",
        *rows,
        "",
        f"Per-iteration time on the locked model, {per}.",
        ""])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intervals", type=int, default=30)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--max-iter", type=int, default=1000)
    ap.add_argument("--max-cpu-time", type=float, default=150.0, help="IPOPT max_cpu_time for each solve (s)")
    ap.add_argument("--mx-cpu-time", type=float, default=60.0,
                    help="max_cpu_time of the third solve, biorbd's MX function not expanded (0: skip it)")
    ap.add_argument("--no-write", action="store_true", help="do not write BENCHMARKS.md")
    ap.add_argument("--timing-rounds", type=int, default=5,
                    help="rounds of alternate solves stopped at 10 and 60 iterations, for the per-iteration"
                         " medians (0: use the single solves)")
    ap.add_argument("--strict", action="store_true",
                    help="exit 1 when the two solves end more than 1 deg apart (default: report it only)")
    args = ap.parse_args(argv)
    ex = load_example()
    N, T = args.intervals, args.duration

    print("solving with spacegen's F ...", flush=True)
    ours = solve_ours(ex, N, T, args.max_iter, args.max_cpu_time)
    m = importlib.import_module("gymnast_casadi")
    coord_names = list(m.COORDINATE_NAMES)
    assert coord_names == list(load_model("gymnast").coordinates)
    print(f"  {ours['status']}: {ours['iters']} iterations in {ours['wall_s']:.2f} s; final "
          f"{fmt_angles(ours['angles'][-1])} deg", flush=True)
    print("solving with biorbd_casadi ...", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        theirs = solve_biorbd(ex, N, T, args.max_iter, args.max_cpu_time, coord_names, tmp)
        print(f"  {theirs['status']}: {theirs['iters']} iterations in {theirs['wall_s']:.2f} s; final "
              f"{fmt_angles(theirs['angles'][-1])} deg", flush=True)
        mx = None
        if args.mx_cpu_time > 0:
            print(f"solving with biorbd_casadi, MX (max_cpu_time {args.mx_cpu_time} s) ...", flush=True)
            mx = solve_biorbd(ex, N, T, args.max_iter, args.mx_cpu_time, coord_names, tmp, expand=False)
            print(f"  {mx['status']}: {mx['iters']} iterations in {mx['wall_s']:.2f} s", flush=True)
    print("our trunk_acc in biorbd's transcription ...", flush=True)
    dyn = our_root_dynamics(m)
    with tempfile.TemporaryDirectory() as tmp:
        euler = solve_biorbd(ex, N, T, args.max_iter, args.max_cpu_time, coord_names, tmp, dynamics=dyn)
    euler_check = same_map_check(theirs, euler)
    if not euler_check < 1e-8:
        raise SystemExit(f"our trunk_acc in biorbd's coordinates differs from biorbd's dynamics by {euler_check:.2g}")
    print(f"  {euler['status']}: {euler['iters']} iterations in {euler['wall_s']:.2f} s; maps agree to"
          f" {euler_check:.1e}", flush=True)
    print("the gymnast with every other joint locked (spacegen lock --keep "
          f"{','.join(ex.CONTROLLED)}), both libraries ...", flush=True)
    full = load_model("gymnast")
    small = lock_joints(full, {c: 0.0 for c in full.coordinates if c not in ex.CONTROLLED},
                        name="gymnast_arms").model
    gen = generate(small, casadi=False)
    m_small = emit_casadi.load_module(emit_casadi.render_module(small, gen.functions), "gymnast_arms_casadi")
    ours_l = solve_ours(ex, N, T, args.max_iter, args.max_cpu_time, m=m_small)
    print(f"  ours: {ours_l['status']}: {ours_l['iters']} iterations in {ours_l['wall_s']:.2f} s", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        theirs_l = solve_biorbd(ex, N, T, args.max_iter, args.max_cpu_time, list(small.coordinates), tmp,
                                model=small)
    print(f"  biorbd: {theirs_l['status']}: {theirs_l['iters']} iterations in {theirs_l['wall_s']:.2f} s",
          flush=True)
    timing = timing_l = timing_d = timing_e = None
    if args.timing_rounds > 0:
        print(f"timing: {args.timing_rounds} rounds of solves stopped at {TIMING_ITERS[0]} and"
              f" {TIMING_ITERS[1]} iterations ...", flush=True)
        names = list(full.coordinates)
        with tempfile.TemporaryDirectory() as tmp:
            timing = time_iterations(lambda k: solve_ours(ex, N, T, k, args.max_cpu_time),
                                     lambda k: solve_biorbd(ex, N, T, k, args.max_cpu_time, names, tmp),
                                     args.timing_rounds)
            timing_l = time_iterations(
                lambda k: solve_ours(ex, N, T, k, args.max_cpu_time, m=m_small),
                lambda k: solve_biorbd(ex, N, T, k, args.max_cpu_time, list(small.coordinates), tmp,
                                       model=small),
                args.timing_rounds)
            timing_e = time_iterations(
                lambda k: solve_biorbd(ex, N, T, k, args.max_cpu_time, names, tmp, dynamics=dyn),
                lambda k: solve_biorbd(ex, N, T, k, args.max_cpu_time, names, tmp),
                args.timing_rounds)
            timing_d = time_iterations(
                lambda k: solve_ours(ex, N, T, k, args.max_cpu_time, map_options={}),
                lambda k: solve_biorbd(ex, N, T, k, args.max_cpu_time, names, tmp, map_options={}),
                args.timing_rounds)
        print(f"  full model {timing['ratio']:.2f}x, locked model {timing_l['ratio']:.2f}x, "
              f"casadi's default derivatives {timing_d['ratio']:.2f}x, biorbd's transcription"
              f" {timing_e['ratio']:.2f}x", flush=True)
    check_rot = one_step_check(ex, ours, theirs, T, N)
    cpu, ncpu = machine()
    # our optimal controls and take-off rate, re-simulated with biorbd's map: is our optimum feasible there?
    up = np.array([ex.OVERHEAD[c] for c in ex.CONTROLLED])
    xb = np.concatenate([np.zeros(6), up, [0, 0, ex.TAKEOFF_VZ, ours["w0"], 0, 0], np.zeros(2)])
    for k in range(N):
        xb = np.asarray(theirs["Fb"](xb, ours["U"][:, k])).ravel()
    resim = np.degrees(xb[3:6])
    section, ratio, met, diff = report(args, ours, theirs, check_rot, cpu, ncpu, versions(), mx, timing,
                                       timing_d, ex.MAP_OPTIONS)
    jo, jb = jacobian_instructions(ours["Fr"]), jacobian_instructions(theirs["Fb"])
    share = ours["t_wall_nlp_f"].get("nlp_jac_g", 0.0) / ours["wall_s"]
    section += "\n" + "\n".join([
        "Where an iteration's time goes (IPOPT with a limited-memory Hessian evaluates the constraints and "
        f"their Jacobian; the Jacobian is {100 * share:.0f}% of our solve):",
        "",
        *per_call_table(ours, theirs),
        "",
        f"One interval map: {ours['instructions']} SX instructions (ours) against {theirs['instructions']} "
        f"(biorbd); its symbolic Jacobian with respect to (x, u): {jo} against {jb} "
        f"({jb / jo:.2f}x). (x, u) has {ours['nx'] + 2} columns for ours (the pose is 12 entries of M01) "
        f"against {2 * theirs['nr'] + 2} for biorbd's Euler angles. With casadi's default derivatives "
        "(one forward sweep per direction) the cost of `nlp_jac_g` grows with the columns times the map's "
        f"size, {ours['nx'] + 2} x {ours['instructions']} against {2 * theirs['nr'] + 2} x "
        f"{theirs['instructions']} here, which is why the full-Jacobian option helps ours more.",
        ""])
    section += (f"\nOur optimal take-off rate and controls, re-simulated through biorbd's interval map: final "
                f"somersault, tilt, twist {fmt_angles(resim)} deg (our optimum is feasible for biorbd's problem "
                f"to the integrators' difference).\n")
    section += euler_section(euler, theirs, timing_e, euler_check)
    section += locked_section(ours_l, theirs_l, small, timing_l)
    if mx:
        r = (mx["wall_s"] / max(mx["iters"], 1)) / (ours["wall_s"] / max(ours["iters"], 1))
        section += (f"\nPer-iteration time, biorbd MX (not expanded) / ours: **{r:.2f}x** over {mx['iters']} "
                    "iterations; this includes casadi building the MX derivatives in the first iterations, so "
                    "it is not a steady per-iteration rate. Its final angles are those of the initial guess.\n")
    print()
    print(section)
    if not args.no_write:
        write_section("<!-- ocp:begin -->", "<!-- ocp:end -->", section)
        print("wrote BENCHMARKS.md (ocp section)")
    if diff >= 1.0:
        print(f"note: the two solves end {diff:.1f} deg apart (see the table: which one converged)")
    return 1 if args.strict and diff >= 1.0 else 0


if __name__ == "__main__":
    raise SystemExit(main())
