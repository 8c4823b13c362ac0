"""The row stride of the batch layout: what rows n states long cost where n * 8 bytes is a
multiple of 4 KB, and what the binding's longer rows (generator.build.binding.row_states) give.

Run: .venv/bin/python benchmarks/bench_rows.py [--quick] [--no-write] [--work DIR]

1. C (benchmarks/bench_rows.c): the gymnast's trunk_acc and body_poses per state, scalar, batch
   with rows n states long, and batch with rows ``row_states(n)`` long (the extra states
   copies of the last one, counted in the time per state), for n = 512, 1000, 1024, 2048,
   4096; every code with the same flags, -O2 and -O2 -march=native, both with the vector trig
   (-fopenmp-simd -DSPACEGEN_LIBMVEC, -lmvec).  Each run times the codes back to back,
   5 times, keeping each one's best; figures are medians over the rounds, the speed-ups
   medians of the ratios within a run.  The C checks that both batch layouts give the
   scalar results to 1e-12.
2. Python: ``CModel.call_batch`` of both functions on n = 1024 and 4096 stacks, the rows
   lengthened (``pad_rows``, the default) and not, with the fast flags of ``build.load``;
   the transposes in and out included.  Medians over rounds of the best of 5 calls;
   trunk_acc checked against the numeric reference.

Writes the section between the rows markers of BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_vs_libraries import CHECK_TOL, rel, run, say  # noqa: E402
from benchfile import host, write_section  # noqa: E402
from generator import build, reference  # noqa: E402
from generator.build.binding import row_states  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.pipeline import generate  # noqa: E402

BEGIN, END = "<!-- rows:begin -->", "<!-- rows:end -->"
HERE = Path(__file__).resolve().parent
N_STATES = 4096
COUNTS = (512, 1000, 1024, 2048, 4096)
PY_COUNTS = (1024, 4096)
REPEATS = 5
FUNCTIONS = ("trunk_acc", "body_poses")
KINDS = ("scalar", "batch", "rows")
VECTOR_TRIG = (["-fopenmp-simd", "-DSPACEGEN_LIBMVEC"], ["-lmvec"])
CONFIGS = {
    "-O2, vector trig": (["-O2", *VECTOR_TRIG[0]], VECTOR_TRIG[1]),
    "-O2 -march=native, vector trig": (["-O2", "-march=native", *VECTOR_TRIG[0]], VECTOR_TRIG[1]),
}


def c_part(folder: Path, states: list, rounds: int, seconds: float) -> dict:
    np.concatenate([np.concatenate([st.M01.ravel(), st.W01, st.q, st.qd, st.qdd]) for st in states]).tofile(
        folder / "states.bin")
    exes = {}
    for tag, (name, (cflags, ldflags)) in enumerate(CONFIGS.items()):
        exe = folder / f"bench_rows_{tag}"
        say(f"[{name}] compiling ...")
        run(["gcc", "-std=c99", *cflags, '-DMODEL_HEADER="gymnast.h"', "-DPREFIX=gymnast", "-DNQ=GYMNAST_NQ",
             "-DPOSES=GYMNAST_BODY_POSES_M0I_SIZE", "-I", folder, HERE / "bench_rows.c", folder / "gymnast.c",
             "-o", exe, *ldflags, "-lm"])
        exes[name] = exe
    per_run = int(seconds * 1e9 / 1000.0 / REPEATS)
    times = {(c, f, k, n): [] for c in CONFIGS for f in FUNCTIONS for k in KINDS for n in COUNTS}
    ratios = {(c, f, k, n): [] for c in CONFIGS for f in FUNCTIONS for k in ("batch", "rows") for n in COUNTS}
    say(f"C: {rounds} interleaved rounds ...")
    for _ in range(rounds):
        for c, exe in exes.items():
            for n in COUNTS:
                best: dict[tuple[str, str], float] = {}
                out = run([exe, folder / "states.bin", N_STATES, n, row_states(n, 8), max(n, per_run), REPEATS])
                for line in out.splitlines():
                    f, kind, value = line.split()
                    if f != "checksum":
                        best[(f, kind)] = min(best.get((f, kind), math.inf), float(value))
                for (f, kind), v in best.items():
                    times[(c, f, kind, n)].append(v)
                for f in FUNCTIONS:
                    for kind in ("batch", "rows"):
                        ratios[(c, f, kind, n)].append(best[(f, "scalar")] / best[(f, kind)])
    return {"times": {k: statistics.median(v) for k, v in times.items()},
            "ratios": {k: statistics.median(v) for k, v in ratios.items()}}


def python_part(model, gen, states: list, rounds: int) -> dict:
    cm = build.load(model, gen.files)
    stacks = {n: [np.stack([getattr(states[s % len(states)], a) for s in range(n)])
                  for a in ("M01", "W01", "q", "qd", "qdd")] for n in PY_COUNTS}
    ref = np.array([reference.trunk_acc(model, st.M01, st.W01, st.q, st.qd, st.qdd) for st in states[:64]])
    times = {(f, pad, n): [] for f in FUNCTIONS for pad in (False, True) for n in PY_COUNTS}
    say(f"Python: {rounds} rounds ...")
    for _ in range(rounds):
        for n in PY_COUNTS:
            M, W, q, qd, qdd = stacks[n]
            for pad in (False, True):
                cm.pad_rows = pad
                for f, call in (("trunk_acc", lambda: cm.trunk_acc_batch(M, W, q, qd, qdd)),
                                ("body_poses", lambda: cm.body_poses_batch(M, q))):
                    best = math.inf
                    for _ in range(REPEATS):
                        t0 = time.perf_counter()
                        res = call()
                        best = min(best, time.perf_counter() - t0)
                    times[(f, pad, n)].append(best * 1e9 / n)
                    if f == "trunk_acc" and not rel(res[:64], ref) < CHECK_TOL:
                        raise SystemExit(f"Python trunk_acc_batch (n = {n}, rows padded: {pad}) differs"
                                         f" from the reference by {rel(res[:64], ref):.1e}")
    cm.pad_rows = True
    return {"times": {k: statistics.median(v) for k, v in times.items()}, "flags": " ".join(cm.flags)}


def report(c: dict, py: dict, info: dict, rounds: int) -> str:
    lines = ["## The row stride of the batch layout", "",
             f"Measured on {time.strftime('%Y-%m-%d')} by `benchmarks/bench_rows.py` ({rounds} rounds):",
             ", ".join(f"{k} {v}" for k, v in info.items()) + ".", "",
             "The batch kernels read component i of state s at `X[i*n + s]`: the rows of one argument lie",
             "8n bytes apart.  Where 8n is a multiple of 256 bytes (n a multiple of 32), the rows read",
             "side by side fall into a quarter or less of the L1's 64 sets, at a multiple of 4 KB into one",
             "(n = 512, 1024, 2048, 4096), and evict each other, in L2 too.  \"rows\": the same n states in",
             "rows `row_states(n)` states long (n + 8 there, the extra states copies of the last and counted",
             "in the time per state), which is how the Python binding lays them out; a C caller who",
             "chooses the layout can do the same.  ns per state, medians; speed-up: scalar over the batch",
             "code, within each run.", ""]
    for cfg in CONFIGS:
        lines += [f"C, gcc `{cfg}` (the same for every code):", "",
                  "| function | n | rows | scalar | batch | rows | batch speed-up | rows speed-up |",
                  "|---|---|---|---|---|---|---|---|"]
        for f in FUNCTIONS:
            for n in COUNTS:
                t = [c["times"][(cfg, f, k, n)] for k in KINDS]
                lines.append(f"| {f} | {n} | {row_states(n, 8)} | {t[0]:.0f} | {t[1]:.0f} | {t[2]:.0f} |"
                             f" {c['ratios'][(cfg, f, 'batch', n)]:.2f}x | {c['ratios'][(cfg, f, 'rows', n)]:.2f}x |")
        lines.append("")
    lines += [f"Python, `CModel.<function>_batch` on stacks of shape (n, size), library flags `{py['flags']}`,",
              "transposes included, ns per state:", "",
              "| function | n | rows n long | rows `row_states(n)` long | gain |", "|---|---|---|---|---|"]
    for f in FUNCTIONS:
        for n in PY_COUNTS:
            a, b = py["times"][(f, False, n)], py["times"][(f, True, n)]
            lines.append(f"| {f} | {n} | {a:.0f} | {b:.0f} | {a / b:.2f}x |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 rounds, shorter runs")
    ap.add_argument("--no-write", action="store_true", help="print the section instead of writing it")
    ap.add_argument("--work", type=Path, help="folder for the builds (default: a temporary one)")
    ap.add_argument("--rounds", type=int, default=None)
    args = ap.parse_args()
    rounds = args.rounds or (2 if args.quick else 7)
    seconds = 0.05 if args.quick else 0.2
    model = load_model("gymnast")
    gen = generate(model, casadi=False)
    rng = np.random.default_rng(2025)
    states = [reference.random_state(model, rng) for _ in range(N_STATES)]
    for st in states:
        st.p = None
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.work or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for name, text in gen.files.items():
            if name.endswith((".c", ".h")):
                (folder / name).write_text(text)
        c = c_part(folder, states, rounds, seconds)
    py = python_part(model, gen, states, rounds)
    info = host(("numpy",), ("gcc",))
    text = report(c, py, info, rounds)
    if args.no_write:
        print(text)
    else:
        write_section(BEGIN, END, text)
        say("BENCHMARKS.md: rows section written")
    return 0


if __name__ == "__main__":
    sys.exit(main())
