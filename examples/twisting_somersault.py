"""A straight somersault with a full twist, produced by asymmetric arm motion.

Direct multiple shooting on F = gymnast_ode_rk4 (one rk4 step of the free-flying
gymnast, x = (M01 top rows, W01, q, qd), u = qdd), solved with IPOPT through
casadi's Opti (limited-memory Hessian).  Only the two shoulder abductions are controlled; the other 27
joints stay at 0, so they are substituted as constants and casadi folds them
out of the expressions.

The gymnast takes off upright with both arms overhead, rotating about the
lateral axis only (no twist).  The optimizer chooses the take-off somersault
rate and the arm accelerations so that after the flight time the trunk has
made exactly one somersault and one full twist, lands with no tilt and with the
arms overhead and at rest, using the least arm acceleration (sum of u^2 dt).

Needs only casadi and numpy, and the generated module
generated/gymnast/gymnast_casadi.py (``spacegen generate gymnast``).  The same
problem on the gymnast with the 27 other joints locked in the model (a smaller F,
the same optimum):

    spacegen lock gymnast --keep shoulder_l_abd,shoulder_r_abd --name gymnast_arms -o arms.toml
    spacegen generate arms.toml
    python examples/twisting_somersault.py --module-dir generated/gymnast_arms --module gymnast_arms_casadi

    python examples/twisting_somersault.py [--intervals 30] [--duration 1.0]
        [--motion twist.csv] [--exact-hessian] [--directional-ad]

``--motion`` also writes the optimal joint motion as a motion file for
``spacegen simulate`` (see docs/simulate.md), which re-runs the flight through the
generated C.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONTROLLED = ("shoulder_l_abd", "shoulder_r_abd")
OVERHEAD = {"shoulder_l_abd": np.pi, "shoulder_r_abd": -np.pi}  # +x abduction: the left arm up via +y
BOUNDS = {"shoulder_l_abd": (0.0, np.pi), "shoulder_r_abd": (-np.pi, 0.0)}
TAKEOFF_VZ = 4.9  # m/s, trunk-frame vertical velocity of the trunk origin (irrelevant to the rotation)

# Options of the interval map F(x, u).  jac_penalty 0: when the NLP's Jacobian asks F for
# derivatives in several directions, casadi evaluates F's symbolic Jacobian (one SX function,
# built once) and multiplies it by the seeds, instead of one forward sweep per direction.
# Same derivatives; on this problem each IPOPT iteration takes about half the time
# (benchmarks/bench_ocp.py times both settings).  {} restores casadi's default.
MAP_OPTIONS = {"jac_penalty": 0}
MIN_INTERVALS = 3
"""With fewer shooting intervals the NLP has fewer free variables than constraints."""


def trunk_angles(R: np.ndarray) -> np.ndarray:
    """Somersault, tilt and twist (rad) with R = Ry(somersault) Rx(tilt) Rz(twist)
    (as spacegen.simulate.trunk_angles); somersault and twist unwrapped."""
    R = R.reshape(-1, 3, 3)
    tilt = np.arcsin(np.clip(-R[:, 1, 2], -1, 1))
    som = np.unwrap(np.arctan2(R[:, 0, 2], R[:, 2, 2]))
    twist = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 1, 1]))
    return np.column_stack([som, tilt, twist])


def increment(a, b, i, j):
    """The change of the angle atan2(x[i], x[j]) from node a to node b (smooth for |change| < pi)."""
    return ca.atan2(b[i] * a[j] - b[j] * a[i], b[j] * a[j] + b[i] * a[i])


def interval_map(m, N: int, T: float, directional_ad: bool = False):
    """(F_arms, idx, build_s): F with trunk_acc inlined on the controlled joints only, the
    fixed joints substituted by 0 (casadi folds them away); idx are the controlled joints'
    indices in the module's coordinates."""
    names = list(m.COORDINATE_NAMES)
    idx = [names.index(c) for c in CONTROLLED]
    nc = len(idx)
    nx = 18 + 2 * nc
    dt = T / N
    t0 = time.perf_counter()
    F = m.ode_rk4(m.trunk_acc())
    xr, ur = ca.SX.sym("x", nx), ca.SX.sym("u", nc)
    q, qd, qdd = ca.SX.zeros(m.NQ), ca.SX.zeros(m.NQ), ca.SX.zeros(m.NQ)
    for k, j in enumerate(idx):
        q[j], qd[j], qdd[j] = xr[18 + k], xr[18 + nc + k], ur[k]
    x_next = F(ca.vertcat(xr[:18], q, qd), qdd, ca.DM.zeros(m.NP), dt)
    keep = list(range(18)) + [18 + j for j in idx] + [18 + m.NQ + j for j in idx]
    Fr = ca.Function("F_arms", [xr, ur], [x_next[keep]], ["x", "u"], ["x_next"],
                     {} if directional_ad else dict(MAP_OPTIONS))
    return Fr, idx, time.perf_counter() - t0


def initial_guess(N: int, T: float, rate: float = 1.0, twist: float = 1.0, dip_l: float = 1.0,
                  dip_r: float = 0.0):
    """(somersault rate, X) of the initial guess: somersault and twist at constant rates (the
    factors ``rate`` and ``twist`` of one turn each over T), the left arm dipping by
    ``dip_l`` rad and the right by ``dip_r`` rad at mid-flight.  The defaults are the guess
    the single solve uses; examples/ocp_multistart.py perturbs them."""
    nc = len(CONTROLLED)
    up = np.array([OVERHEAD[c] for c in CONTROLLED])
    guess = np.zeros((18 + 2 * nc, N + 1))
    for k in range(N + 1):
        a = 2 * np.pi * k / N
        Ry = np.array([[np.cos(rate * a), 0, np.sin(rate * a)], [0, 1, 0], [-np.sin(rate * a), 0, np.cos(rate * a)]])
        Rz = np.array([[np.cos(twist * a), -np.sin(twist * a), 0], [np.sin(twist * a), np.cos(twist * a), 0],
                       [0, 0, 1]])
        M = np.eye(4)
        M[:3, :3] = Ry @ Rz
        guess[:12, k] = M[:3].ravel()
        guess[13, k] = rate * 2 * np.pi / T
        guess[14, k] = twist * 2 * np.pi / T
        guess[18:18 + nc, k] = up
        guess[18, k] -= dip_l * np.sin(np.pi * k / N)
        guess[19, k] += dip_r * np.sin(np.pi * k / N)
    return rate * 2 * np.pi / T, guess


@dataclass
class Solution:
    status: str
    success: bool
    iterations: int
    solve_s: float
    objective: float
    w0: float
    """The take-off somersault rate, rad/s."""
    X: np.ndarray
    U: np.ndarray
    n_variables: int
    n_constraints: int

    @property
    def angles(self) -> np.ndarray:
        """(N + 1, 3) somersault, tilt and twist (deg) at the nodes."""
        R = np.stack([self.X[:12, k].reshape(3, 4)[:, :3] for k in range(self.X.shape[1])])
        return np.degrees(trunk_angles(R))


def solve(Fr, N: int, T: float, *, guess=None, max_iter: int = 1000, exact_hessian: bool = False,
          quiet: bool = True, before_solve=None) -> Solution:
    """Direct multiple shooting on the interval map ``Fr`` (:func:`interval_map`) from the
    initial guess ``(somersault rate, X)`` (default :func:`initial_guess`); IPOPT's last
    iterate when it does not converge.  ``before_solve(opti)`` is called once the NLP is set."""
    nc = len(CONTROLLED)
    nx = 18 + 2 * nc
    dt = T / N
    opti = ca.Opti()
    X = opti.variable(nx, N + 1)
    U = opti.variable(nc, N)
    w_som = opti.variable()  # take-off somersault rate, rad/s
    up = np.array([OVERHEAD[c] for c in CONTROLLED])
    x0 = ca.vertcat(ca.DM(np.eye(4)[:3].ravel()), 0, w_som, 0, 0, 0, TAKEOFF_VZ, up, np.zeros(nc))
    opti.subject_to(X[:, 0] == x0)
    for k in range(N):
        opti.subject_to(X[:, k + 1] == Fr(X[:, k], U[:, k]))
    # x[4 r + c] = R[r, c]: somersault from (R02, R22), twist from (R10, R11), tilt from R12
    somersault = sum(increment(X[:, k], X[:, k + 1], 2, 10) for k in range(N))
    twist = sum(increment(X[:, k], X[:, k + 1], 4, 5) for k in range(N))
    opti.subject_to(somersault == 2 * np.pi)
    opti.subject_to(twist == 2 * np.pi)
    opti.subject_to(X[6, N] == 0)
    opti.subject_to(X[18:18 + nc, N] == up)
    opti.subject_to(X[18 + nc:, N] == 0)
    for k, c in enumerate(CONTROLLED):
        opti.subject_to(opti.bounded(BOUNDS[c][0], X[18 + k, :], BOUNDS[c][1]))
    opti.subject_to(opti.bounded(-500, ca.vec(U), 500))
    cost = ca.sumsqr(U) * dt
    opti.minimize(cost)

    w_guess, X_guess = initial_guess(N, T) if guess is None else guess
    opti.set_initial(w_som, w_guess)
    opti.set_initial(X, X_guess)
    ipopt = {"max_iter": max_iter, "tol": 1e-8, "print_level": 0 if quiet else 5,
             "hessian_approximation": "exact" if exact_hessian else "limited-memory"}
    if quiet:
        ipopt["sb"] = "yes"      # "suppress banner": IPOPT's greeting, which print_level 0 keeps
    opti.solver("ipopt", {"print_time": False}, ipopt)
    if before_solve is not None:
        before_solve(opti)
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        value = sol.value
    except RuntimeError:
        value = opti.debug.value
    solve_s = time.perf_counter() - t0
    stats = opti.stats()
    return Solution(stats["return_status"], bool(stats["success"]), int(stats.get("iter_count", -1)), solve_s,
                    float(value(cost)), float(value(w_som)), np.asarray(value(X)),
                    np.asarray(value(U)).reshape(nc, N), opti.nx, opti.ng)


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one ``<script>: error: ...`` line and exit status 2 (as
    :func:`fail`), instead of the usage block; ``prog`` names the script."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} -h)\n")


def main(argv=None) -> int:
    ap = OneLineParser(prog=Path(__file__).name, description=__doc__.splitlines()[0])
    ap.add_argument("--intervals", type=int, default=30, help="shooting intervals (default 30)")
    ap.add_argument("--duration", type=float, default=1.0, help="flight time, s (default 1.0)")
    ap.add_argument("--max-iter", type=int, default=1000, help="IPOPT iteration limit")
    ap.add_argument("--module-dir", default=str(ROOT / "generated" / "gymnast"),
                    help="folder of the generated CasADi module (default generated/gymnast)")
    ap.add_argument("--module", default="gymnast_casadi",
                    help="its name (default gymnast_casadi); e.g. gymnast_arms_casadi for the model of"
                         " 'spacegen lock gymnast --keep shoulder_l_abd,shoulder_r_abd --name gymnast_arms'")
    ap.add_argument("--motion", help="write the optimal joint motion here (CSV for spacegen simulate)")
    ap.add_argument("--exact-hessian", action="store_true",
                    help="IPOPT with casadi's exact Hessian (default: limited-memory BFGS, faster here)")
    ap.add_argument("--directional-ad", action="store_true",
                    help="casadi's default derivatives of F (forward sweeps per direction) instead of its "
                         "full Jacobian (MAP_OPTIONS)")
    ap.add_argument("--quiet", action="store_true", help="no IPOPT iteration log")
    args = ap.parse_args(argv)
    why = option_problem(args.intervals, args.duration, args.max_iter)
    if why:
        return fail(why)
    try:
        m = load_module(args.module_dir, args.module)
    except ValueError as err:
        return fail(str(err))
    names = list(m.COORDINATE_NAMES)
    if args.motion is not None:     # an empty --motion is refused, not taken as "no motion file"
        why = motion_path_problem(Path(args.motion), [Path(m.__file__), Path(__file__)]) if args.motion.strip() \
            else "an empty file name"
        if why:
            return fail(f"--motion {args.motion}: {why}")
    N, T = args.intervals, args.duration
    dt = T / N
    Fr, idx, build_s = interval_map(m, N, T, args.directional_ad)

    def announce(opti):
        print(f"{m.NAME}: {N} intervals of {dt:.4g} s, controls {', '.join(CONTROLLED)}; "
              f"{opti.nx} variables, {opti.ng} constraints; F built in {build_s:.2f} s "
              f"({Fr.n_instructions()} SX instructions)")

    sol = solve(Fr, N, T, max_iter=args.max_iter, exact_hessian=args.exact_hessian, quiet=args.quiet,
                before_solve=announce)
    iters = sol.iterations
    done = f"after {iters} iterations" if 0 <= iters <= args.max_iter else "before any iteration"
    print(f"IPOPT: {sol.status} {done} in {sol.solve_s:.1f} s")

    Us, w0 = sol.U, sol.w0
    up = np.array([OVERHEAD[c] for c in CONTROLLED])
    ang = sol.angles
    print(f"take-off: somersault rate {w0:.4f} rad/s")
    print(f"final: somersault {ang[-1, 0]:.2f} deg, tilt {ang[-1, 1]:.2f} deg, twist {ang[-1, 2]:.2f} deg "
          f"(largest tilt {np.abs(ang[:, 1]).max():.1f} deg)")

    # the same controls re-integrated with the full F (all 29 joints), 10 rk4 steps per interval
    F = m.ode_rk4(m.trunk_acc())
    sub = 10
    x = np.concatenate([np.eye(4)[:3].ravel(), [0, w0, 0, 0, 0, TAKEOFF_VZ], np.zeros(2 * m.NQ)])
    for k, j in enumerate(idx):
        x[18 + j] = up[k]
    Rs = [x[:12].reshape(3, 4)[:, :3]]
    for k in range(N):
        u = np.zeros(m.NQ)
        u[idx] = Us[:, k]
        for _ in range(sub):
            x = np.asarray(F(x, u, np.zeros(m.NP), dt / sub)).ravel()
            Rs.append(x[:12].reshape(3, 4)[:, :3])
    check = np.degrees(trunk_angles(np.stack(Rs)))[-1]
    print(f"check with {sub} rk4 steps per interval: somersault {check[0]:.2f} deg, tilt {check[1]:.2f} deg, "
          f"twist {check[2]:.2f} deg")

    if args.motion is not None:
        write_motion(args.motion, names, idx, up, Us, dt, sub)
        model = "gymnast" if m.NAME == "gymnast" else f"<the model file of {m.NAME}>"
        unsolved = "" if sol.success else " (IPOPT's last iterate: the problem is not solved)"
        print(f"wrote {args.motion}{unsolved}; run it through the generated C with\n"
              f"  spacegen simulate {model} --motion {args.motion} --twist 0,{w0!r},0,0,0,{TAKEOFF_VZ} "
              f"--out flight.csv --plot flight.png")
    return 0 if sol.success else 1


def option_problem(intervals: int, duration: float, max_iter: int) -> str | None:
    """Why the grid or the iteration limit cannot be used (checked before anything is built), or None."""
    if intervals < MIN_INTERVALS:
        return (f"--intervals {intervals}: at least {MIN_INTERVALS} are needed (fewer leave IPOPT"
                " fewer free variables than constraints)")
    if not (math.isfinite(duration) and duration > 0):
        return f"--duration {duration!r}: the flight time must be a positive number of seconds"
    if max_iter < 1:
        return f"--max-iter {max_iter}: at least 1"
    return None


def load_module(module_dir: str, module: str):
    """The generated CasADi module, checked to have the controlled joints; a ValueError
    with the reason otherwise."""
    if module_dir not in sys.path:
        sys.path.insert(0, module_dir)
    try:
        # not only ImportError: a relative name ('.x') is a TypeError, an empty one a
        # ValueError, and a broken file raises whatever its code raises (SyntaxError...)
        m = importlib.import_module(module)
    except Exception as err:  # noqa: BLE001 - reported in one line, as every bad option
        why = str(err) if isinstance(err, ImportError) else f"{type(err).__name__}: {err}"
        raise ValueError(f"--module {module}: cannot import it from {module_dir} ({why}); make it with"
                         " spacegen generate") from None
    names = list(getattr(m, "COORDINATE_NAMES", ()))
    missing = [c for c in CONTROLLED if c not in names]
    if missing:
        raise ValueError(f"--module {module}: model '{getattr(m, 'NAME', '?')}' has no joint"
                         f" {', '.join(missing)}; this example controls {', '.join(CONTROLLED)}")
    return m


def fail(message: str, prog: str | None = None) -> int:
    """Print ``<prog>: error: <message>`` (prog: this script's name by default); 2, the exit status."""
    print(f"{prog or Path(__file__).name}: error: {message}", file=sys.stderr)
    return 2


def motion_path_problem(path: Path, inputs: list[Path]) -> str | None:
    """Why the motion file cannot be written at ``path`` (checked before the solve), or None."""
    if path.is_dir():
        return "is a folder"
    if path.exists() and not path.is_file():      # /dev/stdout, a named pipe
        return None
    folder = Path(os.path.realpath(path)).parent
    if not folder.is_dir():
        return f"the folder {folder} does not exist"
    if not os.access(folder, os.W_OK):
        return f"cannot write in {folder}"
    for inp in inputs:
        if path.exists() and inp.exists() and os.path.samefile(path, inp):
            return f"is {inp}, an input of this example"
    return None


def write_motion(path, names, idx, q0, Us, dt, sub):
    """q and qd of every coordinate at `sub` samples per interval, integrated from q0 (at
    rest) with the controls: qdd is constant in each interval, so the cubic Hermite spline
    spacegen simulate fits to q and qd is exact."""
    N = Us.shape[1]
    h = dt / sub
    rows = []
    qk, qdk = np.array(q0, float), np.zeros(len(idx))
    for k in range(N):
        for s in range(sub + (k == N - 1)):
            tau = s * h
            q = np.zeros(len(names))
            qd = np.zeros(len(names))
            q[idx] = qk + tau * qdk + 0.5 * tau * tau * Us[:, k]
            qd[idx] = qdk + tau * Us[:, k]
            rows.append([k * dt + tau, *q, *qd])
        qk, qdk = qk + dt * qdk + 0.5 * dt * dt * Us[:, k], qdk + dt * Us[:, k]
    header = ["t", *names, *[f"{c}_d" for c in names]]
    text = ",".join(header) + "\n" + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)
    path = Path(path)
    if path.exists() and not path.is_file():      # a device or a pipe: written to, not replaced
        with open(path, "w") as f:
            f.write(text)
        return
    target = Path(os.path.realpath(path))         # through a symbolic link
    tmp = target.with_name(f".{target.name}.partial")
    try:
        tmp.write_text(text)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


if __name__ == "__main__":
    raise SystemExit(main())
