"""Where the time of the generated ``trunk_acc`` goes: variants of one model's C, timed side by side.

Run: .venv/bin/python benchmarks/diagnose_trunk_acc.py [MODEL] [--rounds 15] [--no-write]

The same simplified functions are emitted and built several ways, and the
binaries (benchmarks/bench_trunk_acc.c, 64 seeded states) run interleaved;
each figure is the median over rounds of the median over repeats:

* ``shipped``: fewest-live statement order, gcc -O2 (what `spacegen generate` writes);
* ``depth-first order``: each value just before its first use (``CConfig(schedule="depth-first")``,
  what spacegen wrote before the fewest-live order);
* ``program order``: the statements in expansion order (``CConfig(schedule="program")``);
* ``no trig``: shipped, with sin and cos replaced by cheap polynomials, so the
  difference is the share of the 29 (on the gymnast) sincos calls;
* ``-march=native``: shipped, compiled for this CPU (FMA, AVX); the benchmarks
  against the libraries hold every code to baseline x86-64 -O2, so this is
  only what the hardware could give.

Also counts the instructions of the compiled function and those that touch the
stack (register spills), with objdump where it is installed.  Writes the section
between the diagnose markers of BENCHMARKS.md unless ``--no-write``.
"""

from __future__ import annotations

import argparse
import datetime
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_codegen import machine  # noqa: E402
from benchfile import write_section  # noqa: E402
from generator.emit import integrators  # noqa: E402
from generator.emit import c as emit_c  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.pipeline import generate  # noqa: E402

BEGIN, END = "<!-- diagnose:begin -->", "<!-- diagnose:end -->"

FAKE_TRIG = """#include <math.h>
static inline double diag_sin(double x) { return x - x * x * x * (1.0 / 6.0); }
static inline double diag_cos(double x) { return 1.0 - 0.5 * x * x; }
#define sin(x) diag_sin(x)
#define cos(x) diag_cos(x)
"""


def build_variant(d: Path, model, files: dict, flags: list[str], pre_include: Path | None) -> Path:
    src = d / "src"
    src.mkdir(exist_ok=True)
    for name, text in files.items():
        (src / name).write_text(text)
    up = model.name.upper()
    exe = d / "bench"
    obj = d / "trunk.o"
    common = ["gcc", "-std=c99", *flags, "-I", str(src)] + (["-include", str(pre_include)] if pre_include else [])
    subprocess.run(common + ["-c", str(src / f"{model.name}.c"), "-o", str(obj)], check=True)
    subprocess.run(["gcc", "-std=c99", "-O2", f"-DMODEL_HEADER=\"{model.name}.h\"",
                    f"-DTRUNK_ACC={model.name}_trunk_acc", f"-DNQ={up}_NQ", f"-DNP={up}_NP", "-I", str(src),
                    str(ROOT / "benchmarks" / "bench_trunk_acc.c"), str(obj), "-o", str(exe), "-lm"], check=True)
    return exe


def instructions(obj: Path, fname: str) -> tuple[int, int] | None:
    """(instructions, of which read or write the stack frame) of one function in an object file."""
    if not shutil.which("objdump"):
        return None
    out = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(obj)], capture_output=True, text=True).stdout
    m = re.search(rf"<{re.escape(fname)}>:\n(.*?)(?:\n\n|\Z)", out, re.S)
    if not m:
        return None
    lines = [ln for ln in m.group(1).splitlines() if ln.strip()]
    return len(lines), sum("(%rsp" in ln or "(%rbp" in ln for ln in lines)


SHIPPED = "shipped (fewest-live order, gcc -O2)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default="gymnast")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--calls", type=int, default=50000)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)

    model = load_model(args.model)
    print(f"generating {model.name} ...", flush=True)
    gen = generate(model, casadi=False)
    shipped = dict(emit_c.render(model, gen.functions))
    shipped.update(integrators.render_c(model))
    program = dict(emit_c.render(model, gen.functions, emit_c.CConfig(schedule="program")))
    deep = dict(emit_c.render(model, gen.functions, emit_c.CConfig(schedule="depth-first")))
    fname = f"{model.name}_trunk_acc"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fake = tmp / "fake_trig.h"
        fake.write_text(FAKE_TRIG)
        variants = {
            SHIPPED: (shipped, ["-O2"], None),
            "depth-first order, gcc -O2": (deep, ["-O2"], None),
            "program order, gcc -O2": (program, ["-O2"], None),
            "shipped, sin/cos replaced by polynomials, gcc -O2": (shipped, ["-O2"], fake),
            "shipped, gcc -O2 -march=native": (shipped, ["-O2", "-march=native"], None),
        }
        exes, counts = {}, {}
        for k, (name, (files, flags, pre)) in enumerate(variants.items()):
            d = tmp / f"v{k}"
            d.mkdir()
            exes[name] = build_variant(d, model, files, flags, pre)
            counts[name] = instructions(d / "trunk.o", fname)
        times: dict[str, list[float]] = {n: [] for n in variants}
        print(f"timing {len(variants)} variants, {args.rounds} interleaved rounds ...", flush=True)
        for _ in range(args.rounds):
            for name, exe in exes.items():
                out = subprocess.run([str(exe), str(args.calls), "5"], check=True, capture_output=True,
                                     text=True).stdout
                times[name].append(statistics.median(float(x) for x in out.split()))
    med = {n: statistics.median(v) for n, v in times.items()}
    base = med[SHIPPED]
    mach = machine()
    rows = ["| variant | ns per call | / shipped | instructions | of which on the stack |", "|---|---|---|---|---|"]
    for name in variants:
        c = counts[name]
        rows.append(f"| {name} | {med[name]:.0f} | {med[name] / base:.2f} | "
                    f"{c[0] if c else '-'} | {c[1] if c else '-'} |")
    ops = gen.ops["trunk_acc"]
    section = "\n".join([
        "## Diagnosis of the generated trunk_acc",
        "",
        "Command: `.venv/bin/python benchmarks/diagnose_trunk_acc.py`",
        "",
        f"Run on {datetime.date.today().isoformat()}: {mach['cpu']}, {mach['cores']} cores, {mach['os']}; "
        f"{mach['gcc']}. Model {model.name}: `trunk_acc` {ops.flops} flops, {ops.trig} sin/cos. "
        f"Medians over {args.rounds} interleaved rounds.",
        "",
        *rows,
        "",
        "The sin/cos share is the difference between the shipped row and the polynomials row. The last row is what "
        "this CPU's instruction set gives (VEX encoding, and where the CPU has AVX-512, 32 vector "
        "registers instead of 16, so fewer spills; `-std=c99` keeps multiplies and adds unfused). The "
        "main comparison with the libraries uses it for no code, its -march=native section for every code.",
        "",
    ])
    print(section)
    if not args.no_write:
        write_section(BEGIN, END, section)
        print("wrote BENCHMARKS.md (diagnose section)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
