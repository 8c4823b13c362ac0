"""A multi-start of the twisting-somersault OCP (examples/twisting_somersault.py) on Dask.

N initial guesses are drawn at random around the single solve's guess (the guessed
somersault and twist rates scaled by ``rate`` and ``twist``, the left and right arms
dipping by ``dip_l`` and ``dip_r`` rad at mid-flight); each is solved by IPOPT on a
worker through ``generator.studies.run_study``, and the table has one row per start:
the guess, whether IPOPT converged, its objective, the take-off somersault rate and the
final angles.  Finished starts are kept: the same command run again after an interruption
solves only the missing ones.

    python examples/ocp_multistart.py [--starts 8] [--seed 1] [--workers 2 | --scheduler ADDRESS]
        [--intervals 30] [--duration 1.0] [--max-iter 1000] --out starts.csv

The workers import twisting_somersault.py and the generated CasADi module
(generated/gymnast/gymnast_casadi.py) from the paths this script has: workers of another
machine need them at the same paths (a shared file system).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

RANGES = {"rate": (0.7, 1.3), "twist": (0.5, 1.5), "dip_l": (0.0, 2.0), "dip_r": (0.0, 2.0)}
"""The box the initial guesses are drawn from (the single solve's guess: 1, 1, 1, 0)."""


@dataclass(frozen=True)
class Start:
    """One start's solve, the options fixed (pickled to the workers)."""

    module_dir: str
    module: str
    intervals: int
    duration: float
    max_iter: int

    def __call__(self, point: dict) -> dict:
        if str(HERE) not in sys.path:
            sys.path.insert(0, str(HERE))
        import numpy as np
        import twisting_somersault as ts

        m = ts.load_module(self.module_dir, self.module)
        N, T = self.intervals, self.duration
        Fr, _, _ = ts.interval_map(m, N, T)
        sol = ts.solve(Fr, N, T, guess=ts.initial_guess(N, T, **point), max_iter=self.max_iter)
        ang = sol.angles
        return {"converged": sol.success, "status": sol.status, "iterations": sol.iterations,
                "objective": sol.objective, "somersault_rate": sol.w0, "final_somersault": float(ang[-1, 0]),
                "final_tilt": float(ang[-1, 1]), "final_twist": float(ang[-1, 2]),
                "largest_tilt": float(np.abs(ang[:, 1]).max()), "solve_s": sol.solve_s}


def main(argv=None) -> int:
    import twisting_somersault as ts

    from generator import studies
    from generator.errors import SpacegenError
    from generator.fileio import check_outputs
    from generator.studies.grid import MAX_POINTS as MAX_STARTS
    from generator.studies.table import OUTPUT_FORMATS

    prog = Path(__file__).name
    ap = ts.OneLineParser(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=8, help="initial guesses (default 8)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the random guesses (default 1)")
    ap.add_argument("--workers", type=int, help="processes of a local Dask cluster (default: the cores)")
    ap.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--intervals", type=int, default=30, help="shooting intervals (default 30)")
    ap.add_argument("--duration", type=float, default=1.0, help="flight time, s (default 1.0)")
    ap.add_argument("--max-iter", type=int, default=1000, help="IPOPT iteration limit per start")
    ap.add_argument("--module-dir", default=str(ROOT / "generated" / "gymnast"),
                    help="folder of the generated CasADi module (default generated/gymnast)")
    ap.add_argument("--module", default="gymnast_casadi", help="its name (default gymnast_casadi)")
    ap.add_argument("--out", required=True, help="the table: .csv or .parquet")
    args = ap.parse_args(argv)
    why = ts.option_problem(args.intervals, args.duration, args.max_iter)
    if why is None and not 1 <= args.starts <= MAX_STARTS:
        why = f"--starts {args.starts}: " + ("at least 1" if args.starts < 1 else f"at most {MAX_STARTS:g}")
    if why is None:
        try:
            ts.load_module(args.module_dir, args.module)
        except ValueError as err:
            why = str(err)
    if why is None:
        try:
            # before any solve, as spacegen sweep: a write-protected table, an unwritable folder, an input
            check_outputs([("--out", args.out, "the table", OUTPUT_FORMATS)],
                          [("--module", str(Path(args.module_dir) / f"{args.module}.py")),
                           ("the example", str(Path(ts.__file__))), ("the example", str(Path(__file__)))])
        except SpacegenError as err:
            why = str(err)
    if why:
        return ts.fail(why, prog)
    start = Start(args.module_dir, args.module, args.intervals, args.duration, args.max_iter)
    t0 = time.perf_counter()
    try:
        design = studies.make_sample(args.starts, args.seed, **RANGES)
        outcome = studies.run_study(start, design, key=[args.module_dir, args.module, args.intervals,
                                                         args.duration, args.max_iter],
                                    out=args.out, chunk=1, workers=args.workers, scheduler=args.scheduler)
    except SpacegenError as err:
        return ts.fail(str(err), prog)
    rows = outcome.table.to_pylist()
    ok = [r for r in rows if r["converged"]]
    print(f"{len(rows)} starts (seed {args.seed}) in {time.perf_counter() - t0:.1f} s, {len(outcome.computed)}"
          f" solved now, {outcome.reused} from an earlier run: {len(ok)} converged")
    print("point   rate  twist  dip_l  dip_r  converged  iterations   objective  somersault  twist")
    for r in rows:
        print(f"{r['point']:5d}  {r['rate']:5.2f}  {r['twist']:5.2f}  {r['dip_l']:5.2f}  {r['dip_r']:5.2f}"
              f"  {str(r['converged']):>9}  {r['iterations']:10d}  {r['objective']:10.4g}"
              f"  {r['final_somersault']:10.2f}  {r['final_twist']:6.2f}")
    if ok:
        best = min(ok, key=lambda r: r["objective"])
        print(f"best: start {best['point']}, objective {best['objective']:.6g}, take-off somersault rate"
              f" {best['somersault_rate']:.4f} rad/s")
    print(f"wrote {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    raise SystemExit(main())
