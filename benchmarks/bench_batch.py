"""Many states at once: the gymnast's trunk_acc per state, scalar and batch, against
today's scalar code, Pinocchio and biorbd's CasADi C, side by side in one run.

Run: .venv/bin/python benchmarks/bench_batch.py [--quick] [--no-write] [--work DIR]

For each set of compiler flags (the same for every code: -O2 and -O2 -march=native,
each without and with the vector trig, -fopenmp-simd -DSPACEGEN_LIBMVEC and -lmvec):

- spacegen's generated `gymnast_trunk_acc` called state by state (scalar) and
  `gymnast_trunk_acc_batch` on n states at once, n = 1, 8, 64, 256, 1000, 1024
  (benchmarks/bench_batch.c; 1000 beside 1024 shows what a power-of-two row stride costs);
- the scalar `gymnast_trunk_acc` of commit fed1b97 (before the trig was hoisted; read with git);
- Pinocchio's fastest route for the root acceleration (benchmarks/bench_lib_pinocchio.cpp, the
  same flags plus -DNDEBUG) and biorbd_casadi's ForwardDynamicsFreeFloatingBase as CasADi C
  (benchmarks/bench_lib_casadi.c), per call, i.e. per state;

on the same 1024 seeded states, interleaved round by round.  Each run of ours times scalar,
batch and old back to back, 5 times, and keeps each one's best; figures are medians over rounds
of those bests (ns per state), and speed-ups medians over rounds of the ratios within a run.
Every code's results are checked against the numeric reference.
Writes the section between the batch markers of BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_vs_libraries import (  # noqa: E402
    CHECK_TOL, PIN_FLAGS, Code, casadi_c, machine, pin_dump, pinocchio_binary, rel, run, say,
)
from benchfile import write_section  # noqa: E402
from generator import reference  # noqa: E402
from generator.interop import biomod as bio  # noqa: E402
from generator.interop import biorbd as biorbd_root  # noqa: E402
from generator.interop.pin_urdf import PinURDF  # noqa: E402
from generator.interop.urdf import export_urdf  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.pipeline import generate  # noqa: E402

BEGIN, END = "<!-- batch:begin -->", "<!-- batch:end -->"
HERE = Path(__file__).resolve().parent
OLD_COMMIT = "fed1b97"
N_STATES = 1024
COUNTS = (1, 8, 64, 256, 1000, 1024)
REPEATS = 5
"""Back-to-back repeats per run of ours: scalar, batch and old each keep their best, and the
speed-ups are taken within the run (the codes compared run seconds apart at most)."""
VECTOR_TRIG = (["-fopenmp-simd", "-DSPACEGEN_LIBMVEC"], ["-lmvec"])
CONFIGS = {
    "-O2": (["-O2"], []),
    "-O2, vector trig": (["-O2", *VECTOR_TRIG[0]], VECTOR_TRIG[1]),
    "-O2 -march=native": (["-O2", "-march=native"], []),
    "-O2 -march=native, vector trig": (["-O2", "-march=native", *VECTOR_TRIG[0]], VECTOR_TRIG[1]),
}
"""name: (compile flags, link flags) for every code; ``-std=c99`` (C) or ``-std=c++17`` (Pinocchio) first."""


def old_sources(folder: Path) -> bool:
    """gymnast_old.{c,h}: the generated gymnast C of OLD_COMMIT, its names prefixed gymnast_old."""
    try:
        texts = {ext: subprocess.run(["git", "-C", str(ROOT), "show", f"{OLD_COMMIT}:generated/gymnast/gymnast.{ext}"],
                                     capture_output=True, text=True, check=True).stdout for ext in ("c", "h")}
    except (OSError, subprocess.CalledProcessError):
        return False
    for ext, text in texts.items():
        text = text.replace("gymnast_", "gymnast_old_").replace("GYMNAST_", "GYMNAST_OLD_")
        (folder / f"gymnast_old.{ext}").write_text(text.replace('"gymnast.h"', '"gymnast_old.h"'))
    return True


def build_codes(folder: Path, model, gen, cflags: list[str], ldflags: list[str], tag: str, old: bool):
    """The three executables for one flag set: ours (scalar, batch, old), Pinocchio, biorbd."""
    ours = folder / f"bench_batch_{tag}"
    extra = ["-DOLD_HEADER=\"gymnast_old.h\"", "-DOLD=gymnast_old_trunk_acc", folder / "gymnast_old.c"] if old else []
    say(f"[{tag}] compiling the generated C ({' '.join(cflags)}) ...")
    run(["gcc", "-std=c99", *cflags, '-DMODEL_HEADER="gymnast.h"', "-DPREFIX=gymnast", "-DNQ=GYMNAST_NQ",
         "-I", folder, HERE / "bench_batch.c", folder / "gymnast.c", *extra, "-o", ours, *ldflags, "-lm"])
    pin_exe = pinocchio_binary([PIN_FLAGS[0], *cflags, *PIN_FLAGS[2:]])
    bio_exe = folder / f"bench_biorbd_{tag}"
    run(["gcc", "-std=c99", *cflags, "-DFUNC=biorbd_fd", HERE / "bench_lib_casadi.c", folder / "biorbd_fd.c",
         "-o", bio_exe, *ldflags, "-lm"])
    return ours, pin_exe, bio_exe


def bench(work: Path, rounds: int, seconds: float) -> dict:
    model = load_model("gymnast")
    folder = work / "gymnast"
    folder.mkdir(parents=True, exist_ok=True)
    say(f"[gymnast] generating C ({model.nq} coordinates) ...")
    gen = generate(model, casadi=False)
    for name, text in gen.files.items():
        if name.endswith((".c", ".h")):
            (folder / name).write_text(text)
    old = old_sources(folder)
    if not old:
        say(f"git show {OLD_COMMIT} failed: the old scalar code is left out")

    rng = np.random.default_rng(2024)
    states = []
    while len(states) < N_STATES:
        st = reference.random_state(model, rng)
        st.p = None
        if abs(math.cos(biorbd_root.root_state(st.M01, st.W01)[0][4])) > 0.2:
            states.append(st)
    ref = np.array([reference.trunk_acc(model, st.M01, st.W01, st.q, st.qd, st.qdd) for st in states])
    np.concatenate([np.concatenate([st.M01.ravel(), st.W01, st.q, st.qd, st.qdd]) for st in states]).tofile(
        folder / "ours.bin")

    urdf = folder / "gymnast.urdf"
    urdf.write_text(export_urdf(model)[0])
    dump, pm2 = pin_dump(PinURDF(urdf, model).pm)
    (folder / "pin_model.txt").write_text(dump)
    pu = PinURDF(None, model, pin_model=pm2)
    np.concatenate([np.concatenate(pu.configuration(st)) for st in states]).tofile(folder / "pin.bin")
    biomod = folder / "gymnast.bioMod"
    biomod.write_text(bio.export_biomod(model)[0])
    bio_mx, _ = biorbd_root.biorbd_forward_dynamics(biomod)
    bio_args = []
    for st in states:
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01)
        bio_args.append((np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd))
    np.concatenate([np.concatenate(a) for a in bio_args]).tofile(folder / "biorbd.bin")
    casadi_c(bio_mx.expand(), folder, "biorbd_fd")

    ns = str(N_STATES)
    codes: dict[str, dict] = {}
    for tag, (name, (cflags, ldflags)) in enumerate(CONFIGS.items()):
        ours, pin_exe, bio_exe = build_codes(folder, model, gen, cflags, ldflags, str(tag), old)
        entry = {"ours": {}, "errors": {}}
        for n in COUNTS:
            per_run = max(n, int(seconds * 1e9 / 1000.0 / REPEATS))
            entry["ours"][n] = {"exe": ours, "args": [folder / "ours.bin", ns, n, per_run, REPEATS,
                                                      folder / f"out_{tag}_{n}.bin"],
                                "times": {"scalar": [], "batch": [], "old": []},
                                "ratios": {"batch": [], "old": []}}
        entry["pin"] = Code("Pinocchio", pin_exe, [folder / "pin_model.txt", folder / "pin.bin", ns],
                            [folder / f"out_pin_{tag}.bin"], routes=["crba_rnea", "rnea_composite"])
        entry["bio"] = Code("biorbd", bio_exe, [folder / "biorbd.bin", ns], [folder / f"out_bio_{tag}.bin"])
        for c in (entry["pin"], entry["bio"]):
            first = c.once(200, 1)
            c.calls = max(N_STATES, int(seconds * 1e9 / max(max(min(v) for v in first.values()), 1.0)))
        codes[name] = entry

    say(f"timing, {rounds} interleaved rounds ...")
    for _ in range(rounds):
        for entry in codes.values():
            for n, o in entry["ours"].items():
                best: dict[str, float] = {}
                for line in run([o["exe"], *o["args"]]).split("\n"):
                    if line.strip():
                        kind, value = line.split()
                        best[kind] = min(best.get(kind, math.inf), float(value))
                for kind, value in best.items():
                    o["times"][kind].append(value)
                o["ratios"]["batch"].append(best["scalar"] / best["batch"])
                if "old" in best:
                    o["ratios"]["old"].append(best["old"] / best["scalar"])
            for c in (entry["pin"], entry["bio"]):
                for route, values in c.once(c.calls, 1).items():
                    c.times[route] += values

    results = {}
    for name, entry in codes.items():
        errors, times = {}, {}
        for n, o in entry["ours"].items():
            out = np.fromfile(o["args"][-1]).reshape(3, n, 6)
            for k, kind in enumerate(("scalar", "batch", "old")):
                if o["times"][kind]:
                    errors[f"{kind} n={n}"] = rel(out[k], ref[:n])
                    times[(kind, n)] = statistics.median(o["times"][kind])
            for kind, values in o["ratios"].items():
                if values:
                    times[(kind + " speed-up", n)] = statistics.median(values)
        pin_out = np.fromfile(entry["pin"].after[0]).reshape(-1, 12)
        for k, route in enumerate(("crba_rnea", "rnea_composite")):
            a = pin_out[:, 6 * k:6 * k + 6]
            errors[route] = rel(np.concatenate([a[:, 3:], a[:, :3]], axis=1), ref)
            times[route] = statistics.median(entry["pin"].times[route])
        bio_out = np.fromfile(entry["bio"].after[0]).reshape(-1, 6)
        errors["biorbd"] = rel(np.array([biorbd_root.trunk_acc_from_root(a[0][:6], a[1][:6], o)
                                         for a, o in zip(bio_args, bio_out)]), ref)
        times["biorbd"] = statistics.median(entry["bio"].times["biorbd"])
        bad = {k: v for k, v in errors.items() if not v < CHECK_TOL}
        if bad:
            raise SystemExit(f"[{name}] results differ from the reference: {bad}")
        results[name] = {"times": times, "errors": errors}
    return {"model": model, "results": results, "old": old, "flops": gen.ops["trunk_acc"].flops,
            "trig": gen.ops["trunk_acc"].trig}


def report(r: dict, info: dict, rounds: int) -> str:
    model = r["model"]
    lines = [f"Run on {time.strftime('%Y-%m-%d')}: {info['cpu']}, {info['cores']} cores, {info['os']}; "
             f"{info['gcc']}; {info['g++']}; pin (Pinocchio) {info['pin']}, biorbd-casadi {info['biorbd-casadi']}, "
             f"casadi {info['casadi']}, cmeel-eigen {info['cmeel-eigen']}, numpy {info['numpy']}, "
             f"sympy {info['sympy']}.", "",
             f"The gymnast ({len(model.bodies)} bodies, {model.nq} coordinates; `trunk_acc` {r['flops']} flops, "
             f"{r['trig']} sin/cos), {N_STATES} seeded states, one run: the codes run interleaved, {rounds} rounds. "
             f"Each run of ours times scalar, batch and {OLD_COMMIT} back to back, {REPEATS} times, and keeps each "
             "one's best: a figure is the median over rounds of those bests, in ns per state, and a speed-up the "
             "median over rounds of the ratio within a run (the machine is shared and noisy; "
             "its bursts hit the codes of one run alike). "
             "Every code is compiled with the same flags: the C with `gcc -std=c99` and the set named, "
             f"Pinocchio with `g++ -std=c++17 -DNDEBUG` and the same set. `scalar`: `gymnast_trunk_acc` called "
             "state by state over the n states; `batch`: one `gymnast_trunk_acc_batch(n, ...)` call on them "
             f"(component-major); `{OLD_COMMIT}`: the scalar `gymnast_trunk_acc` of commit {OLD_COMMIT} (before "
             "the trig block), called like `scalar`. Pinocchio (its fastest route: `rnea` + the root's composite "
             "inertia + a 6x6 Cholesky, or `crba` + `rnea`, whichever is faster) and biorbd's "
             "`ForwardDynamicsFreeFloatingBase` (SX-expanded, CasADi C) compute one state per call, cycling over "
             "the 1024 states. Every result was checked against spacegen's numeric reference (all < "
             f"{CHECK_TOL:g}). \"vector trig\" is `-fopenmp-simd -DSPACEGEN_LIBMVEC`, linked with `-lmvec` "
             "(glibc's vector sin/cos); spacegen's own builds use `-O2 -march=native "
             "-fno-tree-slp-vectorize` (compile.NATIVE_EXACT) and the vector trig where "
             "the host has them.", ""]
    for name, res in r["results"].items():
        t, e = res["times"], res["errors"]
        pin = min(t["crba_rnea"], t["rnea_composite"])
        lines += [f"### {name}", "",
                  f"| n | scalar | batch | batch speed-up | {OLD_COMMIT} scalar | scalar speed-up |",
                  "|---|---|---|---|---|---|"]
        for n in COUNTS:
            old = t.get(("old", n))
            lines.append(f"| {n} | {t[('scalar', n)]:.0f} | {t[('batch', n)]:.0f} | "
                         f"{t[('batch speed-up', n)]:.2f}x | "
                         + (f"{old:.0f} | {t[('old speed-up', n)]:.2f}x |" if old else "- | - |"))
        best = min(t[("batch", n)] for n in COUNTS)
        lines += ["", f"Pinocchio, fastest route: {pin:.0f} ns per state ({pin / best:.1f}x the best batch); "
                  f"biorbd CasADi C: {t['biorbd']:.0f} ns per state ({t['biorbd'] / best:.1f}x the best batch). "
                  f"Largest relative error: {max(e.values()):.1e}.", ""]
    nat = r["results"]["-O2 -march=native, vector trig"]["times"]
    plain = r["results"]["-O2, vector trig"]["times"]
    bare = r["results"]["-O2"]["times"]
    best_n = min(COUNTS, key=lambda n: nat[("batch", n)])
    batch = nat[("batch", best_n)]
    pin = min(nat["crba_rnea"], nat["rnea_composite"])

    def mark(x, target):
        return f"**{x:.2f}x** ({'met' if x >= target else 'not met'})"

    many = [n for n in COUNTS if n > 1]
    lines += ["### Targets (gymnast, n = 1024 unless said)", "",
              f"- batch >= 3x faster per state than the scalar call, -O2 -march=native (vector trig): "
              f"{mark(nat[('batch speed-up', 1024)], 3)}; at n = "
              + ", ".join(f"{n}: {mark(nat[('batch speed-up', n)], 3)}" for n in many) + ";"]
    if r["old"]:
        lines += [f"- scalar >= 1.25x faster than {OLD_COMMIT}'s at -O2 -march=native (vector trig): "
                  f"{mark(nat[('old speed-up', 1024)], 1.25)}; no slower at -O2 (vector trig): "
                  f"{mark(plain[('old speed-up', 1024)], 1.0)}; at bare -O2 (no macros): "
                  f"{mark(bare[('old speed-up', 1024)], 1.0)};"]
    lines += [f"- batch per state >= 25x faster than Pinocchio's fastest route, -O2 -march=native: "
              f"{mark(pin / batch, 25)} (best n);",
              f"- batch per state >= 5x faster than biorbd's CasADi C (-O2 -march=native): "
              f"{mark(nat['biorbd'] / batch, 5)} (best n).", ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 rounds of 0.05 s runs instead of 7 of 0.2 s")
    ap.add_argument("--no-write", action="store_true", help="print only; leave BENCHMARKS.md alone")
    ap.add_argument("--work", help="keep the generated sources, binaries and state files in this folder")
    args = ap.parse_args()
    rounds, seconds = (3, 0.05) if args.quick else (7, 0.2)
    info = machine()
    with tempfile.TemporaryDirectory(prefix="spacegen-bench-batch-") as d:
        work = Path(args.work) if args.work else Path(d)
        work.mkdir(parents=True, exist_ok=True)
        result = bench(work, rounds, seconds)
    text = report(result, info, rounds)
    print(text)
    if not args.no_write:
        write_section(BEGIN, END, "## Many states at once: batch kernels and vector trig\n\n"
                      f"Command: `.venv/bin/python benchmarks/bench_batch.py`\n\n{text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
