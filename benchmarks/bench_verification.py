"""Figures of the verification kit (docs/verification.md): the errors of the double and float C
against the test vectors, a float flight against a double one, and how many tampered constants
the self-test catches.

Run: .venv/bin/python benchmarks/bench_verification.py [--seeds N] [--quick]
Writes the results into BENCHMARKS.md (the section between the verification markers) and
prints them.  The machine and versions are recorded.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import math
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_codegen import machine  # noqa: E402
from benchfile import write_section  # noqa: E402

from generator import algebra as A  # noqa: E402
from generator import build, registry  # noqa: E402
from generator import vectors as V  # noqa: E402
from generator.build import STRICT_FLAGS  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.model.random_tree import random_model  # noqa: E402
from generator.pipeline import generate  # noqa: E402
from generator.rotations import trunk_angles  # noqa: E402
from generator.simulate import motion_from_arrays  # noqa: E402
from generator.simulate.integrators import step_samples  # noqa: E402

BEGIN, END = "<!-- verification:begin -->", "<!-- verification:end -->"
CHAIN = str(ROOT / "tests" / "data" / "chain20.toml")
LITERAL = re.compile(r"(?<![\w.])(\d+\.\d+(?:e-?\d+)?)(f?)(?![\w.])")
FUNCTION = re.compile(r"^(?:static )?(?:void|int) (\w+)\(", re.M)


def model_of(name: str):
    if name.startswith("random:"):
        _, seed, n, flags = name.split(":")
        return random_model(int(seed), int(n), parametric="p" in flags, gravity="g" in flags)
    return load_model(name)


@functools.lru_cache(maxsize=None)
def generated(name: str, real: str):
    return generate(model_of(name), casadi=False, real=real)


def libraries(name: str, real: str):
    gen = generated(name, real)
    return build.load_with_integrators(gen.model, gen.files)


def worst_errors(model, libs, seeds: int) -> dict:
    """{real: {function: (largest relative error, largest error / tolerance)}} over the
    non-edge cases of ``seeds`` seeds of vectors."""
    worst = {real: {e.name: (0.0, 0.0) for e in registry.ENTRIES} for real in libs}
    for s in range(seeds):
        vec = V.make(model, seed=3000 + s)
        for real, (cm, ci) in libs.items():
            for e in registry.ENTRIES:
                lib = ci if e.family == "integrator" else cm
                for c in vec.cases[e.name]:
                    if c.scale == V.EDGE:
                        continue
                    res = lib.call(e.name, **{a.name: c.inputs[a.name] for a in e.inputs})
                    res = res if isinstance(res, tuple) else (res,)
                    if e.returns != "void":
                        assert res[0] == c.returns, (model.name, real, e.name, c.scale)
                        res = res[1:]
                    for a, got in zip(V.checked_outputs(e), res):
                        rel, _, _ = V.errors(got, c.outputs[a.name], V.part_ids(e, a.name, model, nsteps=V.NSTEPS))
                        r0, q0 = worst[real][e.name]
                        worst[real][e.name] = (max(r0, rel), max(q0, rel / c.tolerance(e.name, real)))
    return worst


def accuracy(names, seeds: int) -> tuple[str, dict]:
    results = {}
    for name in names:
        model = generated(name, "double").model
        libs = {real: libraries(name, real) for real in ("double", "float")}
        results[model.name] = worst_errors(model, libs, seeds)
    cols = list(results)
    lines = ["| function | " + " | ".join(f"double, {m}" for m in cols) + " | "
             + " | ".join(f"float, {m}" for m in cols) + " | float tolerance |",
             "|---|" + "---|" * (2 * len(cols) + 1)]
    for e in registry.ENTRIES:
        cells = [f"{results[m]['double'][e.name][0]:.1e}" for m in cols]
        cells += [f"{results[m]['float'][e.name][0]:.1e}" for m in cols]
        lines.append(f"| `{e.name}` | " + " | ".join(cells) + f" | {V.TOLERANCE['float'][e.name]:g} |")
    ratio = {real: max(results[m][real][e.name][1] for m in cols for e in registry.ENTRIES) for real in ("double",
                                                                                                         "float")}
    lines.append("")
    lines.append(f"Largest error relative to its case's tolerance: double {ratio['double']:.2f},"
                 f" float {ratio['float']:.2f} (1 would fail).")
    return "\n".join(lines), results


def gymnast_motion(model, T: float, dt: float):
    """A straight somersault with asymmetric arm motion: four joints moving sinusoidally."""
    t = np.arange(0.0, T + dt / 2, dt)
    amp, freq = np.zeros(model.nq), np.zeros(model.nq)
    for name, a, f in (("shoulder_l_abd", 1.2, 2.0), ("shoulder_r_abd", -0.9, 2.5), ("hip_l_flex", 0.4, 1.5),
                       ("elbow_r_flex", 0.6, 3.0)):
        j = model.coordinates.index(name)
        amp[j], freq[j] = a, f
    w = 2 * np.pi * freq
    return motion_from_arrays(model, t, amp * np.sin(np.outer(t, w)), amp * w * np.cos(np.outer(t, w)),
                              -amp * w * w * np.sin(np.outer(t, w)))


TAKE_OFF = np.array([0.3, 6.0, 0.2, 0.0, 0.0, 4.0])


def float_flight(T: float = 1.0, dt: float = 1e-3) -> str:
    """The flight through ``<name>_simulate`` of the double and the float integrators, called
    from Python (the float library takes and returns float32 arrays)."""
    model = generated("gymnast", "double").model
    motion = gymnast_motion(model, T, dt)
    n = int(round(T / dt))
    limb = step_samples(motion, n, dt)
    lines = ["| method | momentum drift, double | momentum drift, float | final rotation, float vs double |"
             " final position, float vs double | twist angle, float vs double | max abs(R^T R - 1), float |",
             "|---|---|---|---|---|---|---|"]
    for method in registry.METHODS:
        res = {}
        for real in ("double", "float"):
            rows, M, _ = libraries("gymnast", real)[1].simulate(method, np.eye(4), TAKE_OFF, limb, dt)
            rows = np.asarray(rows, float)
            h = rows[:, 21:24]
            R = rows[:, :12].reshape(-1, 3, 4)[:, :, :3]
            res[real] = (float(np.linalg.norm(h[-1] - h[0]) / np.linalg.norm(h[0])), np.asarray(M, float),
                         float(np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max()), R)
        (dd, Md, _, Rsd), (df, Mf, off, Rsf) = res["double"], res["float"]
        X = Md[:3, :3].T @ Mf[:3, :3]
        angle = math.degrees(np.linalg.norm(A.unskew3(X - X.T)) / 2)      # small angles: |axis sin|
        dpos = np.linalg.norm(Md[:3, 3] - Mf[:3, 3])
        dtwist = math.degrees(abs(trunk_angles(Rsd[-1:])[-1][2] - trunk_angles(Rsf[-1:])[-1][2]))
        lines.append(f"| {method} | {dd:.2e} | {df:.2e} | {angle:.2e} deg | {dpos * 1e3:.2e} mm | {dtwist:.2e} deg |"
                     f" {off:.1e} |")
    return "\n".join(lines)


def tamper_scan(name: str, real: str, factor: float, sample: int, work: Path) -> tuple[int, int, list[str]]:
    """(caught, tried, missed literals): the self-test run with each of ``sample`` float literals
    of <name>.c (evenly spread over the file's function bodies) times ``factor``."""
    gen = generated(name, real)
    model = gen.model
    for fname, text in gen.files.items():
        (work / fname).write_text(text)
    cc = shutil.which("gcc")
    objs = []
    for src in (f"{model.name}_integrators.c", f"{model.name}_selftest.c"):
        obj = work / (src + ".o")
        subprocess.run([cc, *STRICT_FLAGS, "-O0", "-c", str(work / src), "-o", str(obj)], check=True, cwd=work)
        objs.append(str(obj))
    text = gen.files[f"{model.name}.c"]
    start = text.index("{\n", text.index("#include"))
    found = [m for m in LITERAL.finditer(text, start) if float(m.group(1)) != 0.0]
    picks = found if len(found) <= sample else [found[int(k * len(found) / sample)] for k in range(sample)]
    caught, missed = 0, []
    for m in picks:
        new = f"{float(m.group(1)) * factor!r}{m.group(2)}"
        (work / "t.c").write_text(text[:m.start()] + new + text[m.end():])
        exe = work / "t"
        subprocess.run([cc, "-std=c99", "-O0", "-I", str(work), str(work / "t.c"), *objs, "-o", str(exe), "-lm"],
                       check=True)
        rc = subprocess.run([str(exe)], capture_output=True, text=True).returncode
        if rc == 1:
            caught += 1
        else:
            fn = FUNCTION.findall(text, 0, m.start())
            missed.append(f"{m.group(0)} in {fn[-1] if fn else '?'}")
    return caught, len(picks), missed


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20, help="seeds of vectors per model (default 20)")
    ap.add_argument("--quick", action="store_true", help="2 seeds, short scans")
    args = ap.parse_args()
    seeds = 2 if args.quick else args.seeds
    mach = machine()
    t0 = time.perf_counter()
    acc, _ = accuracy(["gymnast", CHAIN], seeds)
    fl = float_flight()
    scans = []
    with tempfile.TemporaryDirectory() as tmp:
        n = 12 if args.quick else 40
        for name, real, factor, sample in (("two_link", "double", 1 + 1e-10, 1000),
                                           ("two_link", "double", 1 + 1e-6, 1000),
                                           ("gymnast", "double", 1 + 1e-10, n), ("gymnast", "double", 1 + 1e-6, n),
                                           ("gymnast", "float", 1 + 1e-3, n), ("gymnast", "float", 1 + 1e-2, n)):
            work = Path(tmp) / f"{name}-{real}-{factor - 1:.0e}"
            work.mkdir()
            caught, tried, missed = tamper_scan(name, real, factor, sample, work)
            scans.append(f"| {name} | {real} | {factor - 1:.0e} | {caught} of {tried} |"
                         f" {'; '.join(missed[:6]) + ('; ...' if len(missed) > 6 else '') or '-'} |")
    body = f"""## Verification kit: accuracy of the generated C, float flight, tampered constants

Command: `.venv/bin/python benchmarks/bench_verification.py{' --quick' if args.quick else ''}`

Run on {datetime.date.today()}: {mach['cpu']}, {mach['cores']} cores, {mach['os']}; Python {mach['python']},
{mach['gcc']}, sympy {mach['sympy']}, numpy {mach['numpy']}; {time.perf_counter() - t0:.0f} s.

### Largest relative error against the test vectors

Over {seeds} seeds of vectors ({seeds * 6} random states per function and model, 2 per scale small, unit
and large, and the neutral pose), as `generator.vectors.errors` measures it; the double C's
tolerance is 1e-12 (more for an ill-conditioned trunk system, 10 cond(A) eps).

{acc}

### A 1 s gymnast flight at 1 ms through the float integrators

Take-off twist (0.3, 6, 0.2) rad/s and 4 m/s up, four joints moving sinusoidally; momentum drift
is |h(T) - h(0)| / |h(0)| of the angular momentum about the centre of mass.

{fl}

### Constants changed in the generated C, caught by the self-test

A float literal of `<name>.c` (spread evenly over the file's function bodies) times 1 + the change;
caught means the self-test program exits with 1.  (Each function carries its own copies of the
model's constants, so a literal changed in `trunk_acc` is seen by `trunk_acc` and the integrators.)

| model | C | change | caught | missed (literal) |
|---|---|---|---|---|
{chr(10).join(scans)}
"""
    write_section(BEGIN, END, body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
