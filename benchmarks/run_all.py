"""Every benchmark, one after the other, each writing its section of BENCHMARKS.md.

Run: .venv/bin/python benchmarks/run_all.py [--quick]
(about 23 minutes on 2 cores; --quick: a shorter smoke run that prints only)

1. bench_codegen.py: generation time, op counts per stage, ns per call, scaling;
2. bench_vs_libraries.py: against Pinocchio C++ and biorbd's CasADi C (baseline x86-64);
3. bench_vs_libraries.py --native: the same, every code with -march=native;
4. bench_ocp.py: the twisting-somersault optimal control, our F against biorbd_casadi;
5. diagnose_trunk_acc.py: where the generated C's time goes;
6. bench_studies.py: flights/s of spacegen sweep in one process and on a LocalCluster of 2.
7. bench_batch.py: scalar and batch kernels per state, vector trig, against the libraries;
8. bench_rows.py: the batch layout's row stride (rows n states long against the binding's).

A benchmark that fails does not stop the others; the exit status is 1 if any failed.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def steps(quick: bool) -> list[tuple[str, list[str]]]:
    """``--quick`` runs shorter versions that print only (BENCHMARKS.md keeps the full run)."""
    q = ["--quick", "--no-write"] if quick else []
    nw = ["--no-write"] if quick else []
    return [
        ("code generation", ["bench_codegen.py", *q]),
        ("against the libraries", ["bench_vs_libraries.py", *q]),
        ("against the libraries, -march=native", ["bench_vs_libraries.py", "--native", *q]),
        ("optimal control", ["bench_ocp.py", *nw] + (["--max-cpu-time", "40", "--mx-cpu-time", "0", "--timing-rounds", "2"] if quick else [])),
        ("diagnosis of trunk_acc", ["diagnose_trunk_acc.py", *nw] + (["--rounds", "5"] if quick else [])),
        ("studies on Dask", ["bench_studies.py", *nw] + (["--repeats", "1"] if quick else [])),
        ("batch kernels", ["bench_batch.py", *q]),
        ("row stride of the batch layout", ["bench_rows.py", *q]),
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer rounds and shorter solves (a smoke run)")
    args = ap.parse_args(argv)
    results = []
    for title, cmd in steps(args.quick):
        print(f"== {title}: {' '.join(cmd)}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run([sys.executable, str(HERE / cmd[0]), *cmd[1:]]).returncode
        results.append((title, rc, time.perf_counter() - t0))
    print()
    for title, rc, s in results:
        print(f"{'ok    ' if rc == 0 else 'FAILED'} {title} ({s:.0f} s)")
    return 0 if all(rc == 0 for _, rc, _ in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
