"""Benchmarks of the generator and of the generated C (issue: symbolic expansion and C).

Run: .venv/bin/python benchmarks/bench_codegen.py [--quick]
Writes the results into BENCHMARKS.md (the section between the codegen markers)
and prints them.  Figures are medians; the machine and versions are recorded.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchfile import host, write_section  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.pipeline import generate  # noqa: E402
from generator.model.random_tree import random_model  # noqa: E402

BEGIN, END = "<!-- codegen:begin -->", "<!-- codegen:end -->"


def machine() -> dict[str, str]:
    return host(("sympy", "symengine", "numpy", "casadi"), ("gcc",))

def time_generation(model, repeats: int):
    times, gen = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        gen = generate(model, casadi=False)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), gen


def ns_per_call(gen, calls: int, repeats: int) -> float:
    model = gen.model
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for name, text in gen.files.items():
            (d / name).write_text(text)
        exe = d / "bench"
        up = model.name.upper()
        cmd = ["gcc", "-std=c99", "-O2", f"-DMODEL_HEADER=\"{model.name}.h\"", f"-DTRUNK_ACC={model.name}_trunk_acc",
               f"-DNQ={up}_NQ", f"-DNP={up}_NP", "-I", str(d), str(ROOT / "benchmarks" / "bench_trunk_acc.c"),
               str(d / f"{model.name}.c"), "-o", str(exe), "-lm"]
        subprocess.run(cmd, check=True)
        out = subprocess.run([str(exe), str(calls), str(repeats)], check=True, capture_output=True, text=True).stdout
    return statistics.median(float(x) for x in out.split())


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repeats and trees up to 40 bodies")
    ap.add_argument("--no-write", action="store_true", help="print only; leave BENCHMARKS.md alone")
    args = ap.parse_args()
    reps = 1 if args.quick else 3
    sizes = [10, 20, 40] if args.quick else [10, 20, 40, 80]
    lines = []
    info = machine()
    lines.append(f"Run on {time.strftime('%Y-%m-%d')}: {info['cpu']}, {info['cores']} cores, {info['os']}; "
                 f"Python {info['python']}, {info['gcc']}, symengine {info['symengine']}, "
                 f"numpy {info['numpy']}. Medians of {reps} generation runs; the machine is shared.")
    lines.append("")

    gym = load_model("gymnast")
    t_gym, g = time_generation(gym, reps)
    lines.append("### Gymnast (14 bodies, 29 coordinates)")
    lines.append("")
    lines.append(f"Generation of all C functions (`generate(model, casadi=False)`): **{t_gym:.1f} s** (target < 10 s); "
                 + ", ".join(f"{k} {v:.1f} s" for k, v in g.timings.items() if k != "total") + " in the last run.")
    lines.append("")
    lines.append("Operation count of `gymnast_trunk_acc` after each simplification stage "
                 "(structural identities are applied during expansion):")
    lines.append("")
    lines.append("| stage | flops | add | mul | div | sqrt | sin/cos |")
    lines.append("|---|---|---|---|---|---|---|")
    from generator.symbolic.expand import expand
    from generator.symbolic.simplify import simplify
    unfolded = simplify(expand(gym, fold_constants=False).functions["trunk_acc"]).stages
    for label, ops in unfolded:
        lines.append(f"| numbers kept as symbols: {label} | {ops.flops} | {ops.add} | {ops.mul} | {ops.div} | "
                     f"{ops.sqrt} | {ops.trig} |")
    for label, ops in g.stages["trunk_acc"]:
        lines.append(f"| numbers folded: {label} | {ops.flops} | {ops.add} | {ops.mul} | {ops.div} | {ops.sqrt} | {ops.trig} |")
    lines.append("")
    lines.append("| function | flops | sin/cos |")
    lines.append("|---|---|---|")
    for name, ops in g.ops.items():
        lines.append(f"| `gymnast_{name}` | {ops.flops} | {ops.trig} |")
    lines.append("")
    ns_gym = ns_per_call(g, 20000 if args.quick else 200000, 11)
    two = generate(load_model("two_link"), casadi=False)
    ns_two = ns_per_call(two, 200000 if args.quick else 2000000, 11)
    lines.append(f"Compiled `trunk_acc` (gcc -O2), median of 11 repeats: gymnast **{ns_gym:.0f} ns** per call "
                 f"({g.ops['trunk_acc'].flops / ns_gym:.2f} flop/ns); two_link {ns_two:.0f} ns.")
    lines.append("")

    lines.append("### Scaling: seeded random trees")
    lines.append("")
    lines.append("Mixed revolute/prismatic, principal and general axes, fixed bodies and multi-axis joints "
                 "(`generator.model.random_tree`, seed = 100 + bodies).")
    lines.append("")
    lines.append("| bodies | coordinates | generation (s) | s per coordinate | trunk_acc flops | flops per coordinate |")
    lines.append("|---|---|---|---|---|---|")
    rows = []
    for n in sizes:
        m = random_model(100 + n, n)
        t, gen = time_generation(m, 1)
        f = gen.ops["trunk_acc"].flops
        rows.append((n, m.nq, t, f))
        lines.append(f"| {n} | {m.nq} | {t:.1f} | {t / m.nq:.2f} | {f} | {f / m.nq:.0f} |")
    nq = np.array([r[1] for r in rows], float)
    for label, col in (("generation time", 2), ("operation count", 3)):
        y = np.array([r[col] for r in rows], float)
        slope, icpt = np.polyfit(nq, y, 1)
        resid = np.max(np.abs(np.polyval([slope, icpt], nq) - y) / y)
        loglog = np.polyfit(np.log(nq), np.log(y), 1)[0]
        lines.append("")
        lines.append(f"- {label}: linear fit in coordinates, largest relative residual {resid:.0%}; "
                     f"log-log slope {loglog:.2f} (1 = linear)")
    lines.append("")
    text = "\n".join(lines)
    print(text)
    if args.no_write:
        return 0
    write_section(BEGIN, END, "## Code generation and generated C\n\n"
                  f"Command: `.venv/bin/python benchmarks/bench_codegen.py`\n\n{text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
