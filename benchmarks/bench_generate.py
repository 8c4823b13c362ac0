"""Generation time, old code against new, side by side (issue 16).

Run: .venv/bin/python benchmarks/bench_generate.py [--old /tmp/old] [--repeats 3] [--sizes 10,20,40,80,100,160]
     [--no-talos] [--no-write]

``--old`` is a checkout of the code to compare with (``git worktree add /tmp/old fed1b97``).
Every run is a fresh process of this Python with an empty spacegen cache, the old
and the new code one after the other in each round:

* the gymnast: the command ``spacegen generate gymnast -o <folder>`` as a user runs
  it (wall time of the process: start-up and imports included);
* random trees (``generator.random_model``, seed 100 + bodies) and talos
  (example-robot-data, imported from its URDF): ``generate(model)``, C and CasADi,
  timed inside the process (the process's wall time is shown too).

An old run that takes more than ``--long`` seconds is not repeated (the new one is).
The new gymnast runs use different hash seeds, and their files are compared.
Writes the table into BENCHMARKS.md (the section between the generate markers).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from benchfile import host, write_section  # noqa: E402

BEGIN, END = "<!-- generate:begin -->", "<!-- generate:end -->"

DRIVER = """
import json, sys, time
t0 = time.perf_counter()
from generator.pipeline import generate
case = sys.argv[1]
kw = {} if len(sys.argv) < 3 else {"parallel": sys.argv[2] == "parallel"}
if case == "gymnast":
    from generator.model import load_model
    model = load_model("gymnast")
elif case == "talos":
    from generator.interop.pin_urdf import example_robot
    from generator.interop.urdf import import_urdf
    model = import_urdf(example_robot("talos")).model
else:
    try:
        from generator.model.random_tree import random_model
    except ImportError:  # the layout before issue 12
        from generator.random_model import random_model
    n = int(case)
    model = random_model(100 + n, n)
t1 = time.perf_counter()
g = generate(model, **kw)
t2 = time.perf_counter()
print(json.dumps({"generate": t2 - t1, "imports_and_model": t1 - t0, "nq": model.nq, "bodies": len(model.bodies),
                  "flops": g.ops["trunk_acc"].flops, "trig": g.ops["trunk_acc"].trig,
                  "timings": g.timings}))
"""


CPU: list[float] = []
"""Processor seconds (user + system, its own processes included) of each run, in order."""


def run(tree: Path, argv: list[str], seed: str = "0") -> tuple[float, str]:
    """(wall seconds, stdout) of ``python argv`` with ``tree`` first on the path, an empty cache;
    its processor seconds are appended to :data:`CPU`."""
    with tempfile.TemporaryDirectory(prefix="spacegen-cache-") as cache:
        env = dict(os.environ, PYTHONPATH=str(tree), SPACEGEN_CACHE=cache, PYTHONHASHSEED=seed)
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, *argv], cwd=tree, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        CPU.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    if res.returncode != 0:
        raise RuntimeError(f"{tree}: {' '.join(argv)} failed:\n{res.stderr[-3000:]}")
    return wall, res.stdout


def gymnast(tree: Path, out: Path, seed: str) -> tuple[float, dict]:
    wall, stdout = run(tree, ["-m", "generator.cli", "generate", "gymnast", "-o", str(out)], seed)
    flops = None
    for line in stdout.splitlines():
        if "gymnast_trunk_acc:" in line:
            flops = int(line.split(":")[1].split()[0])
    return wall, {"flops": flops, "files": {p.name: p.read_bytes() for p in sorted(out.iterdir())}}


def case(tree: Path, name: str, *extra: str) -> tuple[float, dict]:
    wall, stdout = run(tree, ["-c", DRIVER, name, *extra])
    return wall, json.loads(stdout.strip().splitlines()[-1])


def machine() -> str:
    h = host(("symengine", "casadi"))
    return (f"{h['cpu']}, {h['cores']} cores, {h['os']}; Python {h['python']}, "
            f"symengine {h['symengine']}, casadi {h['casadi']}")


def git_head(tree: Path) -> str:
    res = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", str(tree), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return res.stdout.strip() + (" with local changes" if dirty else "")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="/tmp/old", help="checkout of the old code (default /tmp/old)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each case (medians; default 3)")
    ap.add_argument("--long", type=float, default=60.0, help="an old run longer than this is not repeated")
    ap.add_argument("--sizes", default="10,20,40,80,100,160", help="random tree sizes, in bodies")
    ap.add_argument("--no-talos", action="store_true")
    ap.add_argument("--no-write", action="store_true", help="print only; leave BENCHMARKS.md alone")
    args = ap.parse_args()
    old, new = Path(args.old).resolve(), ROOT
    if not (old / "generator" / "pipeline.py").is_file():
        print(f"bench_generate: {old} is not a spacegen checkout (git worktree add {old} fed1b97)", file=sys.stderr)
        return 2
    load0 = os.getloadavg()[0]

    def say(msg):
        print(msg, file=sys.stderr, flush=True)

    # the gymnast, as a user runs the command
    times: dict[str, list[float]] = {"old": [], "new": []}
    cpus: dict[str, list[float]] = {}
    info: dict[str, dict] = {}
    seeds = ["0", "12345", "777", "4242", "99"]
    with tempfile.TemporaryDirectory() as work:
        for r in range(args.repeats):
            for label, tree in (("old", old), ("new", new)):
                out = Path(work) / f"{label}{r}"
                wall, res = gymnast(tree, out, seeds[r % len(seeds)])
                times[label].append(wall)
                cpus.setdefault(label, []).append(CPU[-1])
                info.setdefault(label, res)
                if label == "new" and res["files"] != info["new"]["files"]:
                    info["new"]["differ"] = True
                say(f"gymnast {label}: {wall:.2f} s (processor {CPU[-1]:.2f} s)")
    gym = {k: statistics.median(v) for k, v in times.items()}

    # one lever: the vectors and the CasADi files in other processes, or all in this one (new code, the gymnast, 100 bodies)
    lever: dict[tuple[str, str], list[float]] = {}
    for r in range(args.repeats):
        for name in ("gymnast", "100"):
            for mode in ("parallel", "sequential"):
                lever.setdefault((name, mode), []).append(case(new, name, mode)[0])
                say(f"{name} {mode}: {lever[name, mode][-1]:.2f} s")

    # random trees and talos
    names = [s.strip() for s in args.sizes.split(",") if s.strip()] + ([] if args.no_talos else ["talos"])
    rows = []
    for name in names:
        res: dict[str, list] = {"old": [], "new": []}
        for r in range(args.repeats):
            for label, tree in (("old", old), ("new", new)):
                if label == "old" and res["old"] and res["old"][0][1]["generate"] > args.long:
                    continue
                wall, out = case(tree, name)
                out["cpu"] = CPU[-1]
                res[label].append((wall, out))
                say(f"{name} {label}: generate {out['generate']:.2f} s (process {wall:.2f} s, "
                    f"processor {CPU[-1]:.2f} s)")
        rows.append((name, res))

    load1 = os.getloadavg()[0]
    lines = [f"Run on {time.strftime('%Y-%m-%d')}: {machine()}; old = {git_head(old)}, new = {git_head(new)}. "
             f"Fresh processes, empty caches, old and new alternating; medians of {args.repeats} runs (an old run "
             f"over {args.long:.0f} s was run once). The machine is shared: load average {load0:.1f} at the start, "
             f"{load1:.1f} at the end.", ""]
    differ = info["new"].get("differ", False)
    lines += ["### `spacegen generate gymnast` (C and CasADi, wall time of the command)", "",
              "| code | wall seconds (runs) | processor seconds | trunk_acc flops |", "|---|---|---|---|",
              f"| old | {gym['old']:.2f} ({', '.join(f'{t:.2f}' for t in times['old'])}) | "
              f"{statistics.median(cpus['old']):.2f} | {info['old']['flops']} |",
              f"| new | {gym['new']:.2f} ({', '.join(f'{t:.2f}' for t in times['new'])}) | "
              f"{statistics.median(cpus['new']):.2f} | {info['new']['flops']} |",
              "", f"Speed-up **{gym['old'] / gym['new']:.1f}×** in wall time, "
              f"{statistics.median(cpus['old']) / statistics.median(cpus['new']):.1f}× in processor time. "
              "The new runs, with hash seeds "
              f"{', '.join(seeds[:args.repeats])}, wrote {'DIFFERENT' if differ else 'byte-identical'} files.", ""]
    lines += ["### Scaling: random trees and talos (`generate(model)`, C and CasADi)", "",
              "| model | bodies | coordinates | old (s) | new (s) | speed-up | new process: wall, processor (s) "
              "| new s per coordinate | trunk_acc flops old | new |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    fit = []
    for name, res in rows:
        o = statistics.median(x[1]["generate"] for x in res["old"])
        n = statistics.median(x[1]["generate"] for x in res["new"])
        wall = statistics.median(x[0] for x in res["new"])
        cpu = statistics.median(x[1]["cpu"] for x in res["new"])
        meta = res["new"][0][1]
        label = "talos" if name == "talos" else f"random, {name} bodies"
        lines.append(f"| {label} | {meta['bodies']} | {meta['nq']} | {o:.1f} | {n:.2f} | {o / n:.1f}× | "
                     f"{wall:.2f}, {cpu:.2f} | "
                     f"{n / meta['nq']:.3f} | {res['old'][0][1]['flops']} | {meta['flops']} |")
        if name != "talos":
            fit.append((meta["nq"], n))
    if len(fit) >= 3:
        nq, t = np.array(fit, float).T
        slope = np.polyfit(np.log(nq), np.log(t), 1)[0]
        a, b = np.polyfit(nq, t, 1)
        resid = np.max(np.abs(np.polyval([a, b], nq) - t) / t)
        lines += ["", f"New generation time against coordinates (random trees): log-log slope {slope:.2f} "
                  f"(1 = linear); linear fit {a:.3f} s per coordinate + {b:.2f} s, largest relative residual "
                  f"{resid:.0%}."]
    lines += ["", "### The test vectors and the CasADi files in other processes (new code, `generate(model)`)", "",
              "Wall time of the process (`generate(model, parallel=...)`). The pipeline makes the second process "
              "only when the load of the last minute leaves a processor free.", "",
              "| model | vectors and CasADi alongside the C (s) | all in one process (s) |", "|---|---|---|"]
    for name in ("gymnast", "100"):
        label = "gymnast" if name == "gymnast" else f"random, {name} bodies"
        lines.append(f"| {label} | {statistics.median(lever[name, 'parallel']):.2f} | "
                     f"{statistics.median(lever[name, 'sequential']):.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.no_write:
        write_section(BEGIN, END, "## Generation time, old code against new\n\n"
                      "Command: `.venv/bin/python benchmarks/bench_generate.py` (old code: "
                      "`git worktree add /tmp/old fed1b97`)\n\n" + text)
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
